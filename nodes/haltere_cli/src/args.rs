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

/// The haltere and field settings of a dissertation chapter.
#[derive(ValueEnum, Debug, Clone, Copy, PartialEq)]
pub enum ChapterArg {
    /// Ch. 4 (§4.2): f_h = 200 Hz, f_n = 400 Hz, ζ = 1, dt = 5e-5 s, thresholds over (0, 1 mrad]
    #[value(name = "4")]
    Four,
    /// Ch. 5 (§5.3.3, the flights): f_h = 150 Hz, f_n = 300 Hz, ζ = 1, dt = 5e-5 s, thresholds over (0, 12.5 mrad]
    #[value(name = "5")]
    Five,
}

impl ChapterArg {
    /// `p` and `f` with this chapter's f_h, f_n, ζ, dt and θmax; the other
    /// settings (stroke, setback, sensilla, polarity, …) are kept.
    pub fn apply(
        self,
        p: HaltereParams,
        f: haltere_sensing::campaniform::CampaniformParams,
    ) -> (
        HaltereParams,
        haltere_sensing::campaniform::CampaniformParams,
    ) {
        let (hp, fp) = match self {
            ChapterArg::Four => (HaltereParams::default(), Default::default()),
            ChapterArg::Five => (
                flight_sim::sensing::chapter5_haltere_params(),
                flight_sim::sensing::chapter5_campaniform_params(),
            ),
        };
        (
            HaltereParams {
                beat_freq_hz: hp.beat_freq_hz,
                natural_freq_hz: hp.natural_freq_hz,
                damping_ratio: hp.damping_ratio,
                dt: hp.dt,
                ..p
            },
            haltere_sensing::campaniform::CampaniformParams {
                threshold_max: fp.threshold_max,
                ..f
            },
        )
    }
}

/// The help text of `--chapter`.
pub const CHAPTER_HELP: &str =
    "Haltere and field of a chapter: 4 (f_h 200 Hz, f_n 400 Hz, ζ 1, θmax 1 mrad) \
or 5 (f_h 150 Hz, f_n 300 Hz, ζ 1, θmax 12.5 mrad: the Ch. 5 flights); overrides --beat-freq-hz, \
--natural-freq-hz, --damping, --dt and --threshold-max";

#[cfg(test)]
mod tests {
    use super::*;

    /// `--chapter 5` is the preset of the Ch. 5 flights (`flight_sim::sensing`),
    /// the one `rate_decoding`'s tests of the calibrated decoder spell out.
    #[test]
    fn chapter_presets_are_the_chapters_settings() {
        let (p, f) = ChapterArg::Five.apply(HaltereParams::default(), Default::default());
        assert_eq!(
            (p.beat_freq_hz, p.natural_freq_hz, p.damping_ratio, p.dt),
            (150.0, 300.0, 1.0, 5e-5)
        );
        assert_eq!(
            (f.count, f.threshold_min, f.threshold_max),
            (110, 0.0, 0.0125)
        );
        assert_eq!(p, flight_sim::sensing::chapter5_haltere_params());
        assert_eq!(f, flight_sim::sensing::chapter5_campaniform_params());
        let (p, f) = ChapterArg::Four.apply(p, f);
        assert_eq!(p, HaltereParams::default());
        assert_eq!(f, Default::default());
    }
}
