//! In-plane stroke profiles γ(t), eqs. (4-1) and (4-2).
//!
//! Both profiles are odd about t = 0 and satisfy γ(t + T/2) = −γ(t), so
//! γ = 0 (mid-stroke) exactly at t = k·π/ωh, with γ' > 0 for even k
//! (upstroke: the knob moves towards b1, dorsal) and γ' < 0 for odd k.

use crate::params::{HaltereParams, StrokeForm};

/// Coefficients of the triangle series (4-2): γ = A·N·(8/π²) Σ sₖ sin(nₖ ωh t)/nₖ².
const TRIANGLE_TERMS: [(f64, f64); 4] = [(1.0, 1.0), (3.0, -1.0), (5.0, 1.0), (7.0, -1.0)];

/// Normalisation N of (4-2), computed rather than copied: the truncated series
/// peaks at ωh t = π/2, where every term adds, so N = 1 / ((8/π²) Σ 1/nₖ²).
/// The text prints 1.0531 (ERRATA item 8).
pub fn triangle_normalisation() -> f64 {
    let sum: f64 = TRIANGLE_TERMS.iter().map(|(n, _)| 1.0 / (n * n)).sum();
    1.0 / (8.0 / std::f64::consts::PI.powi(2) * sum)
}

/// The stroke quantities eq. (3-12) needs at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StrokeSample {
    /// γ, rad.
    pub gamma: f64,
    /// sin γ.
    pub sin_gamma: f64,
    /// cos γ.
    pub cos_gamma: f64,
    /// γ' = dγ/dt, rad/s.
    pub gamma_dot: f64,
}

/// A stroke profile with its amplitude and beat frequency.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stroke {
    form: StrokeForm,
    amplitude: f64,
    omega_h: f64,
    /// A·N·8/π² for the series, A for the sine.
    scale: f64,
}

impl Stroke {
    pub fn new(params: &HaltereParams) -> Self {
        let amplitude = params.stroke_amplitude;
        let scale = match params.stroke {
            StrokeForm::Sine => amplitude,
            StrokeForm::Triangle => {
                amplitude * triangle_normalisation() * 8.0 / std::f64::consts::PI.powi(2)
            }
        };
        Self {
            form: params.stroke,
            amplitude,
            omega_h: params.omega_h(),
            scale,
        }
    }

    pub fn amplitude(&self) -> f64 {
        self.amplitude
    }

    pub fn omega_h(&self) -> f64 {
        self.omega_h
    }

    /// γ(t) and γ'(t), rad and rad/s.
    pub fn gamma(&self, t: f64) -> (f64, f64) {
        let phase = self.omega_h * t;
        match self.form {
            StrokeForm::Sine => {
                let (s, c) = phase.sin_cos();
                (self.scale * s, self.scale * self.omega_h * c)
            }
            StrokeForm::Triangle => {
                let (mut g, mut gd) = (0.0, 0.0);
                for (n, sign) in TRIANGLE_TERMS {
                    let (s, c) = (n * phase).sin_cos();
                    g += sign * s / (n * n);
                    gd += sign * c / n;
                }
                (self.scale * g, self.scale * self.omega_h * gd)
            }
        }
    }

    /// Everything (3-12) needs at time t.
    pub fn sample(&self, t: f64) -> StrokeSample {
        let (gamma, gamma_dot) = self.gamma(t);
        let (sin_gamma, cos_gamma) = gamma.sin_cos();
        StrokeSample {
            gamma,
            sin_gamma,
            cos_gamma,
            gamma_dot,
        }
    }
}

/// Stroke samples at every half step of one period, when the period is a
/// whole number of steps; shared by both halteres and every RK4 stage.
///
/// Entry `2j` is the sample at `t = j·dt`, entry `2j+1` at `t = (j+½)·dt`,
/// for `j = 0 … steps_per_period − 1`; the table repeats with the period.
#[derive(Debug, Clone)]
pub struct StrokeTable {
    samples: Vec<StrokeSample>,
    steps_per_period: usize,
}

impl StrokeTable {
    /// `None` when T/dt is not a whole number (to 1e-9 relative).
    pub fn new(stroke: &Stroke, dt: f64) -> Option<Self> {
        let period = std::f64::consts::TAU / stroke.omega_h();
        let ratio = period / dt;
        let n = ratio.round();
        if n < 1.0 || (ratio - n).abs() > 1e-9 * ratio {
            return None;
        }
        let steps_per_period = n as usize;
        // Sample on the exact grid of the period so the table is periodic.
        let h = period / n;
        let samples = (0..2 * steps_per_period)
            .map(|i| stroke.sample(0.5 * h * i as f64))
            .collect();
        Some(Self {
            samples,
            steps_per_period,
        })
    }

    pub fn steps_per_period(&self) -> usize {
        self.steps_per_period
    }

    /// Samples at the start, middle and end of step `step` (counted from t = 0).
    #[inline]
    pub fn stages(&self, step: u64) -> [StrokeSample; 3] {
        let j = (step % self.steps_per_period as u64) as usize;
        let end = if j + 1 == self.steps_per_period {
            0
        } else {
            2 * j + 2
        };
        [
            self.samples[2 * j],
            self.samples[2 * j + 1],
            self.samples[end],
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn triangle_normalisation_matches_the_printed_factor() {
        // (4-2) prints 1.0531: four decimals, so ±5e-5.
        assert!((triangle_normalisation() - 1.0531).abs() < 5e-5);
    }

    #[test]
    fn both_profiles_peak_at_the_amplitude_and_cross_zero_at_k_pi_over_omega() {
        for form in [StrokeForm::Sine, StrokeForm::Triangle] {
            let p = HaltereParams {
                stroke: form,
                ..Default::default()
            };
            let s = Stroke::new(&p);
            let w = p.omega_h();
            assert_relative_eq!(
                s.gamma(std::f64::consts::FRAC_PI_2 / w).0,
                p.stroke_amplitude,
                epsilon = 1e-12
            );
            let peak = (0..20_000)
                .map(|i| s.gamma(i as f64 * p.period() / 20_000.0).0.abs())
                .fold(0.0, f64::max);
            assert_relative_eq!(peak, p.stroke_amplitude, epsilon = 1e-9);
            for k in 0..6 {
                let (g, gd) = s.gamma(k as f64 * std::f64::consts::PI / w);
                assert!(g.abs() < 1e-12);
                assert_eq!(gd > 0.0, k % 2 == 0, "upstroke on even crossings");
            }
        }
    }

    #[test]
    fn gamma_dot_is_the_derivative_of_gamma() {
        for form in [StrokeForm::Sine, StrokeForm::Triangle] {
            let p = HaltereParams {
                stroke: form,
                ..Default::default()
            };
            let s = Stroke::new(&p);
            let h = 1e-7;
            for t in [1e-4, 7.3e-4, 2.2e-3] {
                let fd = (s.gamma(t + h).0 - s.gamma(t - h).0) / (2.0 * h);
                assert_relative_eq!(s.gamma(t).1, fd, max_relative = 1e-6);
            }
        }
    }

    #[test]
    fn triangle_mid_stroke_speed_is_0_618_a_omega() {
        // ERRATA item 8: about 0.618·A·ωh at mid-stroke, against A·ωh for the sine.
        let p = HaltereParams {
            stroke: StrokeForm::Triangle,
            ..Default::default()
        };
        let s = Stroke::new(&p);
        let ratio = s.gamma(0.0).1 / (p.stroke_amplitude * p.omega_h());
        assert!((ratio - 0.618).abs() < 5e-4, "{ratio}");
    }

    #[test]
    fn table_matches_direct_evaluation() {
        let p = HaltereParams::default();
        let s = Stroke::new(&p);
        let table = StrokeTable::new(&s, p.dt).unwrap();
        assert_eq!(table.steps_per_period(), 100);
        for step in [0u64, 1, 99, 100, 12345] {
            let t = step as f64 * p.dt;
            let [a, b, c] = table.stages(step);
            for (x, tt) in [(a, t), (b, t + 0.5 * p.dt), (c, t + p.dt)] {
                assert_relative_eq!(x.gamma, s.sample(tt).gamma, epsilon = 1e-9);
                assert_relative_eq!(x.gamma_dot, s.sample(tt).gamma_dot, epsilon = 1e-6);
            }
        }
        assert!(StrokeTable::new(&s, 3e-5).is_none());
    }
}
