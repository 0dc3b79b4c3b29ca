//! The two reference decoders working on the continuous deflection θ, so that
//! the cost of the binary sensilla is visible.
//!
//! * [`MidstrokeSideDecoder`]: the ideal continuous mid-stroke decoder of Ch. 3
//!   (§3.3.4): per cycle, θ and the rectified slope dθ/dγ = θ'/γ' at the
//!   upstroke and downstroke mid-stroke crossings (γ = 0, t = kπ/ωh), averaged:
//!   Ω1 = ⟨θ⟩/c_m, Ω3 = ⟨dθ/dγ⟩/c_s, with the constants of
//!   [`MidstrokeCalibration`] (ERRATA item 7).
//! * [`DemodSideDecoder`]: frequency demodulation, the scheme §3.3.4 attributes
//!   to Wu and Wood. Ω3 drives θ at ωh (forcing 2γ'Ω3 cos γ, odd harmonics),
//!   Ω1 at 2ωh (2γ'Ω1 sin γ, even harmonics). Per cycle of n samples θⱼ at tⱼ:
//!
//! ```text
//! zₕ = (2/n) Σⱼ θⱼ e^{−i h ωh tⱼ},  h = 1, 2
//! Ω3 = Re(z₁ / c₁),   Ω1 = Re(z₂ / c₂)
//! ```
//!
//!   with c₁ = z₁ at Ω3 = 1 rad/s and c₂ = z₂ at Ω1 = 1 rad/s in the linear
//!   model (3-13) ([`DemodCalibration`]). Over whole periods the two
//!   projections are exactly decoupled in (3-13) by the half-period symmetry.
//!
//! Both use θ in the haltere's own frame (no mirroring), so one calibration
//! serves both sides.

use crate::decoder::{AfferentStep, SideDecoder, SideEstimate, SideSample, YawSign};
use haltere_sensing::midstroke::MidstrokeCalibration;
use haltere_sensing::stroke::Stroke;
use haltere_sensing::{HaltereParams, HaltereState, StrokeForm};
use serde::{Deserialize, Serialize};

/// The ideal continuous mid-stroke decoder (one side).
#[derive(Debug, Clone)]
pub struct MidstrokeSideDecoder {
    cal: MidstrokeCalibration,
    stroke: Stroke,
    half_period: f64,
    theta: f64,
    slope: f64,
    n: u32,
}

impl MidstrokeSideDecoder {
    pub fn new(params: &HaltereParams, cal: MidstrokeCalibration) -> Self {
        Self {
            cal,
            stroke: Stroke::new(params),
            half_period: 0.5 * params.period(),
            theta: 0.0,
            slope: 0.0,
            n: 0,
        }
    }
}

/// Cubic Hermite value and derivative at fraction `s` of a step of length `dt`
/// (error O(dt⁴), the order of RK4).
#[inline]
fn hermite(s: f64, dt: f64, a: &HaltereState, b: &HaltereState) -> (f64, f64) {
    let (s2, s3) = (s * s, s * s * s);
    let value = (2.0 * s3 - 3.0 * s2 + 1.0) * a.theta
        + (s3 - 2.0 * s2 + s) * dt * a.theta_dot
        + (-2.0 * s3 + 3.0 * s2) * b.theta
        + (s3 - s2) * dt * b.theta_dot;
    let deriv = ((6.0 * s2 - 6.0 * s) * a.theta + (-6.0 * s2 + 6.0 * s) * b.theta) / dt
        + (3.0 * s2 - 4.0 * s + 1.0) * a.theta_dot
        + (3.0 * s2 - 2.0 * s) * b.theta_dot;
    (value, deriv)
}

impl SideDecoder for MidstrokeSideDecoder {
    #[inline]
    fn accumulate(&mut self, s: &SideSample, step: &AfferentStep, _phase: f64) {
        // Crossing k at t_k = k·T/2 inside (t_start, t_end] (at most one).
        let k = (step.t_end() / self.half_period + 1e-9).floor();
        let tk = k * self.half_period;
        if tk <= step.t_start + 1e-9 * step.dt {
            return;
        }
        let frac = ((tk - step.t_start) / step.dt).min(1.0);
        let (theta, theta_dot) = if frac >= 1.0 - 1e-9 {
            (s.end.theta, s.end.theta_dot)
        } else {
            hermite(frac, step.dt, &s.start, &s.end)
        };
        let (_, gamma_dot) = self.stroke.gamma(tk);
        self.theta += theta;
        self.slope += theta_dot / gamma_dot;
        self.n += 1;
    }

    fn finish(&mut self) -> SideEstimate {
        let n = f64::from(self.n.max(1));
        let f = haltere_sensing::midstroke::MidstrokeFeatures {
            magnitude: self.theta / n,
            slope: self.slope / n,
            crossings: self.n,
        };
        let [omega1, omega3] = self.cal.decode(&f);
        self.clear();
        SideEstimate {
            omega1,
            omega3,
            yaw_sign: YawSign::of(omega1),
            raw: [f.magnitude, f.slope],
        }
    }

    fn clear(&mut self) {
        self.theta = 0.0;
        self.slope = 0.0;
        self.n = 0;
    }
}

/// Complex number as (re, im), for the serde parameter file.
pub type Phasor = [f64; 2];

/// Constants of the demodulation decoder: the responses (rad) at ωh to
/// Ω3 = 1 rad/s and at 2ωh to Ω1 = 1 rad/s, linear model (3-13).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DemodCalibration {
    pub stroke: StrokeForm,
    /// c₁ = z₁ per rad/s of Ω3.
    pub omega3_at_wh: Phasor,
    /// c₂ = z₂ per rad/s of Ω1.
    pub omega1_at_2wh: Phasor,
}

/// The frequency-demodulation decoder (one side).
#[derive(Debug, Clone)]
pub struct DemodSideDecoder {
    cal: DemodCalibration,
    omega_h: f64,
    z1: [f64; 2],
    z2: [f64; 2],
    n: u32,
    /// (sin, cos) of ωh·t at the last sample, advanced by one rotation per
    /// step and re-anchored exactly at the first sample of each cycle.
    sc: [f64; 2],
    /// (sin, cos) of ωh·dt and the dt it was computed for.
    rot: [f64; 2],
    rot_dt: f64,
}

impl DemodSideDecoder {
    pub fn new(params: &HaltereParams, cal: DemodCalibration) -> Self {
        Self {
            cal,
            omega_h: params.omega_h(),
            z1: [0.0; 2],
            z2: [0.0; 2],
            n: 0,
            sc: [0.0, 1.0],
            rot: [0.0, 1.0],
            rot_dt: f64::NAN,
        }
    }

    /// The cycle's projections z₁, z₂ so far (rad), normalised by 2/n.
    pub fn projections(&self) -> (Phasor, Phasor) {
        let k = 2.0 / f64::from(self.n.max(1));
        (
            [k * self.z1[0], k * self.z1[1]],
            [k * self.z2[0], k * self.z2[1]],
        )
    }
}

/// Re(z / c).
fn project(z: Phasor, c: Phasor) -> f64 {
    (z[0] * c[0] + z[1] * c[1]) / (c[0] * c[0] + c[1] * c[1])
}

impl SideDecoder for DemodSideDecoder {
    #[inline]
    fn accumulate(&mut self, s: &SideSample, step: &AfferentStep, _phase: f64) {
        let (sn, cs) = if self.n == 0 || step.dt != self.rot_dt {
            let (a, b) = (self.omega_h * step.dt).sin_cos();
            self.rot = [a, b];
            self.rot_dt = step.dt;
            (self.omega_h * step.t_end()).sin_cos()
        } else {
            // sin(x + d) = sin x cos d + cos x sin d; cos(x + d) = cos x cos d − sin x sin d.
            let [a, b] = self.rot;
            let [sx, cx] = self.sc;
            (sx * b + cx * a, cx * b - sx * a)
        };
        self.sc = [sn, cs];
        let th = s.end.theta;
        // e^{−iφ} = cos φ − i sin φ; e^{−2iφ} = cos 2φ − i sin 2φ.
        self.z1[0] += th * cs;
        self.z1[1] -= th * sn;
        self.z2[0] += th * (cs * cs - sn * sn);
        self.z2[1] -= th * 2.0 * sn * cs;
        self.n += 1;
    }

    fn finish(&mut self) -> SideEstimate {
        let (z1, z2) = self.projections();
        let omega3 = project(z1, self.cal.omega3_at_wh);
        let omega1 = project(z2, self.cal.omega1_at_2wh);
        self.clear();
        SideEstimate {
            omega1,
            omega3,
            yaw_sign: YawSign::of(omega1),
            raw: [z1[0], z2[0]],
        }
    }

    fn clear(&mut self) {
        self.z1 = [0.0; 2];
        self.z2 = [0.0; 2];
        self.n = 0;
    }
}
