//! Options shared by several subcommands, and the mapping from library
//! parameter names to the option a user typed.

use crate::output::CliError;
use clap::{Args, ValueEnum};
use haltere_frames::FieldError;
use haltere_sensing::midstroke::AveragingWindow;
use haltere_sensing::{HaltereParams, Model, StrokeForm};
use nalgebra::Vector3;

/// Haltere model parameters (defaults: §3.3.5 and §4.2).
#[derive(Args, Debug, Clone)]
pub struct HaltereArgs {
    /// Haltere beat frequency f_h, Hz (ωh = 2π f_h)
    #[arg(long, default_value_t = 200.0, allow_negative_numbers = true)]
    pub beat_freq_hz: f64,
    /// Out-of-plane natural frequency f_n, Hz (ωn = 2π f_n)
    #[arg(long, default_value_t = 400.0, allow_negative_numbers = true)]
    pub natural_freq_hz: f64,
    /// Out-of-plane damping ratio ζ
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    pub damping: f64,
    /// Stroke amplitude A, rad (π/2 = ±90°)
    #[arg(long, default_value_t = std::f64::consts::FRAC_PI_2, allow_negative_numbers = true)]
    pub amplitude: f64,
    /// Stroke-plane setback α, degrees
    #[arg(long, default_value_t = 30.0, allow_negative_numbers = true)]
    pub alpha_deg: f64,
    /// Integration time step, s
    #[arg(long, default_value_t = 5e-5, allow_negative_numbers = true)]
    pub dt: f64,
    /// Stroke profile: sine (4-1) or triangle series (4-2)
    #[arg(long, value_enum, default_value_t = StrokeArg::Sine)]
    pub stroke: StrokeArg,
}

#[derive(ValueEnum, Debug, Clone, Copy)]
pub enum StrokeArg {
    Sine,
    Triangle,
}

#[derive(ValueEnum, Debug, Clone, Copy, PartialEq)]
pub enum ModelArg {
    /// Eq. (3-12), full nonlinear
    Nonlinear,
    /// Eq. (3-13), linear with stiffness ωn² + γ'²
    Linear,
    /// Eq. (3-14), spring–mass–damper
    LinearSimple,
}

impl From<ModelArg> for Model {
    fn from(m: ModelArg) -> Self {
        match m {
            ModelArg::Nonlinear => Model::Nonlinear,
            ModelArg::Linear => Model::Linear,
            ModelArg::LinearSimple => Model::LinearSimple,
        }
    }
}

impl HaltereArgs {
    /// Validated parameters for `model`; a bad value names its option.
    pub fn params(&self, model: Model) -> Result<HaltereParams, CliError> {
        HaltereParams {
            beat_freq_hz: self.beat_freq_hz,
            natural_freq_hz: self.natural_freq_hz,
            damping_ratio: self.damping,
            stroke_amplitude: self.amplitude,
            setback_alpha: self.alpha_deg.to_radians(),
            dt: self.dt,
            stroke: match self.stroke {
                StrokeArg::Sine => StrokeForm::Sine,
                StrokeArg::Triangle => StrokeForm::Triangle,
            },
            model,
        }
        .validated()
        .map_err(usage)
    }
}

/// Cycles to simulate and to average.
#[derive(Args, Debug, Clone)]
pub struct WindowArgs {
    /// Stroke cycles to simulate
    #[arg(long, default_value_t = 40)]
    pub cycles: u32,
    /// Final cycles to average (and to plot)
    #[arg(long, default_value_t = 20)]
    pub average_cycles: u32,
}

impl WindowArgs {
    pub fn window(&self) -> Result<AveragingWindow, CliError> {
        let w = AveragingWindow {
            cycles: self.cycles,
            averaged_cycles: self.average_cycles,
        };
        w.validate().map_err(usage)?;
        Ok(w)
    }
}

/// The command-line option behind a library parameter name.
fn option_name(field: &str) -> String {
    let flag = match field {
        "damping_ratio" => "damping",
        "stroke_amplitude" => "amplitude",
        "setback_alpha" => "alpha-deg",
        "averaged_cycles" => "average-cycles",
        other => return format!("--{}", other.replace('_', "-")),
    };
    format!("--{flag}")
}

/// A parameter error as a usage error naming the option.
pub fn usage(e: FieldError) -> CliError {
    CliError::Usage(format!(
        "invalid value for {}: {}",
        option_name(&e.field),
        e.reason
    ))
}

/// Parses "a,b,c" into a 3-vector of finite numbers.
pub fn parse_vec3(s: &str) -> Result<Vector3<f64>, String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(format!("expected three comma-separated numbers, got '{s}'"));
    }
    let mut v = [0.0; 3];
    for (x, p) in v.iter_mut().zip(&parts) {
        *x = p
            .parse::<f64>()
            .map_err(|_| format!("'{p}' is not a number"))?;
        if !x.is_finite() {
            return Err(format!("'{p}' is not finite"));
        }
    }
    Ok(Vector3::from(v))
}
