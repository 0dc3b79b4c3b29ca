//! Typed, validated parameters of the haltere model.

use haltere_frames::{check_non_negative, check_positive, hz_to_rad_s, FieldError};
use serde::{Deserialize, Serialize};

/// Which equation of motion to integrate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Model {
    /// The full nonlinear eq. (3-12), dΩ/dt terms included.
    #[default]
    Nonlinear,
    /// The linear form (3-13): stiffness ωn² + γ'², Coriolis forcing only.
    Linear,
    /// The spring–mass–damper (3-14): stiffness ωn², Coriolis forcing only.
    LinearSimple,
}

impl Model {
    pub const ALL: [Model; 3] = [Model::Nonlinear, Model::Linear, Model::LinearSimple];

    pub fn name(self) -> &'static str {
        match self {
            Model::Nonlinear => "nonlinear",
            Model::Linear => "linear",
            Model::LinearSimple => "linear-simple",
        }
    }

    /// The dissertation's equation number.
    pub fn equation(self) -> &'static str {
        match self {
            Model::Nonlinear => "3-12",
            Model::Linear => "3-13",
            Model::LinearSimple => "3-14",
        }
    }
}

/// In-plane stroke profile γ(t).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum StrokeForm {
    /// γ = A sin(ωh t), eq. (4-1).
    #[default]
    Sine,
    /// The four-term triangle-wave series of eq. (4-2).
    Triangle,
}

impl StrokeForm {
    /// Highest harmonic of ωh in the profile (1 for the sine, 7 for the series).
    pub fn highest_harmonic(self) -> f64 {
        match self {
            StrokeForm::Sine => 1.0,
            StrokeForm::Triangle => 7.0,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            StrokeForm::Sine => "sine",
            StrokeForm::Triangle => "triangle",
        }
    }
}

/// Largest `ω_fast · dt` accepted; see [`HaltereParams::validate`].
pub const MAX_OMEGA_DT: f64 = 1.0;

/// Parameters of one haltere pair (both sides share them).
///
/// Frequencies are in Hz as in the text; every one of them means the angular
/// frequency 2π·f in the equations (ERRATA item 3).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HaltereParams {
    /// Beat frequency f_h, Hz (ωh = 2π f_h). §3.2: 200 Hz.
    pub beat_freq_hz: f64,
    /// Out-of-plane natural frequency f_n, Hz (ωn = 2π f_n). §3.3.5: 400 Hz.
    pub natural_freq_hz: f64,
    /// Out-of-plane damping ratio ζ, dimensionless. §3.3.5: 1 (critical).
    pub damping_ratio: f64,
    /// Stroke amplitude A, rad. §3.2 and (4-1): π/2.
    pub stroke_amplitude: f64,
    /// Setback of the stroke planes α, rad. §4.2.1: 30°.
    pub setback_alpha: f64,
    /// Integration time step, s. §4.2.3: 5e-5 s.
    pub dt: f64,
    /// Stroke profile, (4-1) or (4-2).
    pub stroke: StrokeForm,
    /// Equation of motion, (3-12), (3-13) or (3-14).
    pub model: Model,
}

impl Default for HaltereParams {
    fn default() -> Self {
        Self {
            beat_freq_hz: 200.0,
            natural_freq_hz: 400.0,
            damping_ratio: 1.0,
            stroke_amplitude: std::f64::consts::FRAC_PI_2,
            setback_alpha: 30f64.to_radians(),
            dt: 5e-5,
            stroke: StrokeForm::Sine,
            model: Model::Nonlinear,
        }
    }
}

impl HaltereParams {
    /// ωh, rad/s.
    pub fn omega_h(&self) -> f64 {
        hz_to_rad_s(self.beat_freq_hz)
    }

    /// ωn, rad/s.
    pub fn omega_n(&self) -> f64 {
        hz_to_rad_s(self.natural_freq_hz)
    }

    /// Stroke period T = 1/f_h, s.
    pub fn period(&self) -> f64 {
        1.0 / self.beat_freq_hz
    }

    /// The fastest rate the integrator must resolve, rad/s:
    /// the largest of the stroke's highest harmonic k·ωh and the spectral
    /// radius of the linear part, ωe (ζ + √(ζ²−1)) for ζ ≥ 1 and ωe for ζ < 1,
    /// with ωe² = ωn² + (A ωh k)² the stiffest form (3-13) takes.
    pub fn fastest_rate(&self) -> f64 {
        let k = self.stroke.highest_harmonic();
        let peak_stroke_rate = self.stroke_amplitude * self.omega_h() * k;
        let omega_e = (self.omega_n().powi(2) + peak_stroke_rate.powi(2)).sqrt();
        let zeta = self.damping_ratio;
        let radius = if zeta >= 1.0 {
            omega_e * (zeta + (zeta * zeta - 1.0).sqrt())
        } else {
            omega_e
        };
        radius.max(k * self.omega_h())
    }

    /// Checks every field; the error names the first bad one.
    ///
    /// The step must satisfy `fastest_rate · dt ≤ 1`: RK4 is stable to 2.8 on
    /// both axes, and at 1 its per-step amplitude error is below 1 % (ωdt)⁶/144.
    pub fn validate(&self) -> Result<(), FieldError> {
        check_positive("beat_freq_hz", self.beat_freq_hz)?;
        check_positive("natural_freq_hz", self.natural_freq_hz)?;
        check_positive("stroke_amplitude", self.stroke_amplitude)?;
        check_positive("dt", self.dt)?;
        check_non_negative("damping_ratio", self.damping_ratio)?;
        if !(self.setback_alpha.is_finite()
            && self.setback_alpha > 0.0
            && self.setback_alpha < std::f64::consts::FRAC_PI_2)
        {
            return Err(FieldError::new(
                "setback_alpha",
                format!(
                    "must lie strictly between 0 and π/2 rad so that (3-9)–(3-10) are defined, got {}",
                    self.setback_alpha
                ),
            ));
        }
        let omega_dt = self.fastest_rate() * self.dt;
        if omega_dt > MAX_OMEGA_DT {
            return Err(FieldError::new(
                "dt",
                format!(
                    "{} s is too large: the fastest rate of the model is {:.1} rad/s \
                     (natural frequency, damping and stroke), so dt must be ≤ {:.3e} s",
                    self.dt,
                    self.fastest_rate(),
                    MAX_OMEGA_DT / self.fastest_rate()
                ),
            ));
        }
        Ok(())
    }

    /// Returns `self` if valid.
    pub fn validated(self) -> Result<Self, FieldError> {
        self.validate().map(|()| self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid() {
        HaltereParams::default().validate().unwrap();
    }

    #[test]
    fn each_bad_field_is_named() {
        let base = HaltereParams::default();
        let cases: Vec<(HaltereParams, &str)> = vec![
            (
                HaltereParams {
                    beat_freq_hz: -1.0,
                    ..base
                },
                "beat_freq_hz",
            ),
            (
                HaltereParams {
                    natural_freq_hz: f64::NAN,
                    ..base
                },
                "natural_freq_hz",
            ),
            (
                HaltereParams {
                    damping_ratio: -0.1,
                    ..base
                },
                "damping_ratio",
            ),
            (
                HaltereParams {
                    stroke_amplitude: 0.0,
                    ..base
                },
                "stroke_amplitude",
            ),
            (
                HaltereParams {
                    setback_alpha: 0.0,
                    ..base
                },
                "setback_alpha",
            ),
            (HaltereParams { dt: 1e-3, ..base }, "dt"),
            (
                HaltereParams {
                    dt: f64::INFINITY,
                    ..base
                },
                "dt",
            ),
        ];
        for (p, field) in cases {
            assert_eq!(p.validate().unwrap_err().field, field);
        }
    }

    #[test]
    fn stiffer_halteres_need_smaller_steps() {
        let soft = HaltereParams {
            dt: 1e-4,
            ..Default::default()
        };
        soft.validate().unwrap();
        let stiff = HaltereParams {
            natural_freq_hz: 3000.0,
            ..soft
        };
        assert_eq!(stiff.validate().unwrap_err().field, "dt");
        let heavily_damped = HaltereParams {
            damping_ratio: 20.0,
            ..soft
        };
        assert_eq!(heavily_damped.validate().unwrap_err().field, "dt");
    }
}
