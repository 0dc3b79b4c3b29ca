//! The campaniform spike decoder, dissertation §4.3.2, eqs. (4-6) and (4-7).
//!
//! Per side and per stroke cycle, with R_up and R_down the composite spike
//! counts of the upstroke and downstroke halves (see [`crate::decoder`]):
//!
//! ```text
//! D  = R_up − R_down                         (4-6, lateral: antisymmetric part)
//! S  = R_up + R_down − |D|  (= 2 min(R_up, R_down))   (4-7, symmetric part)
//! Ω3 = k3 · D
//! Ω1 = sgn(ψ) · k1± · S
//! ```
//!
//! sgn(ψ) comes from the phase of the downstroke burst: the spike-weighted
//! mean cycle phase φ̄ of the downstroke spikes, compared with a calibrated
//! split phase φ*. A yaw rate of one sign fires early in the half-stroke, the
//! other late (Fig. 4-5c; the shift is "roughly constant and to large degree
//! independent of the magnitude"). With no downstroke spike there is no sign
//! (§4.4.5): Ω1 = 0 and the side reports [`YawSign::Unknown`].
//!
//! k3, k1+, k1− (rad/s per spike), φ* and the sign of early bursts are
//! calibration constants ([`CampaniformGains`]), found by
//! [`crate::calibration::calibrate_campaniform`]. Two yaw gains, one per sign,
//! because the 2ωh response of (3-12) is not sign-symmetric: its positive
//! lobes are ~14 % taller than its negative ones, and the tension-only field
//! sees only one of them.

use crate::decoder::{AfferentStep, SideDecoder, SideEstimate, SideSample, YawSign};
use haltere_sensing::StrokeForm;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Calibration constants of one side (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CampaniformGains {
    /// k3: Ω3 per spike of R_up − R_down, rad/s, eq. (4-6).
    pub lateral_per_spike: f64,
    /// k1+: |Ω1| per spike of R_up + R_down − |R_up − R_down| when sgn ψ = +1, rad/s, eq. (4-7).
    pub yaw_per_spike_positive: f64,
    /// k1−: the same when sgn ψ = −1, rad/s.
    pub yaw_per_spike_negative: f64,
    /// φ*: downstroke-centroid cycle phase separating the two yaw signs, rad in (π, 2π).
    pub yaw_phase_split: f64,
    /// sgn ψ of a downstroke burst whose centroid lies before φ*: +1 or −1.
    pub early_burst_sign: f64,
}

/// Calibration of the campaniform decoder for both sides.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CampaniformCalibration {
    /// The stroke form it was found for (ERRATA item 8: calibrate per form).
    pub stroke: StrokeForm,
    /// Sensilla per field it was found for.
    pub sensilla: usize,
    /// `[right, left]`.
    pub sides: [CampaniformGains; 2],
}

/// One side of the campaniform decoder.
#[derive(Debug, Clone)]
pub struct CampaniformSideDecoder {
    gains: CampaniformGains,
    r_up: u32,
    r_down: u32,
    /// Σ n·φ over downstroke spikes.
    phase_sum: f64,
    last_centroid: Option<f64>,
}

impl CampaniformSideDecoder {
    pub fn new(gains: CampaniformGains) -> Self {
        Self {
            gains,
            r_up: 0,
            r_down: 0,
            phase_sum: 0.0,
            last_centroid: None,
        }
    }

    /// Downstroke-burst centroid φ̄ of the last finished cycle, rad (None: no burst).
    pub fn last_centroid(&self) -> Option<f64> {
        self.last_centroid
    }
}

impl SideDecoder for CampaniformSideDecoder {
    #[inline]
    fn accumulate(&mut self, s: &SideSample, _step: &AfferentStep, phase: f64) {
        if s.spikes == 0 {
            return;
        }
        if phase < PI {
            self.r_up += s.spikes;
        } else {
            self.r_down += s.spikes;
            self.phase_sum += f64::from(s.spikes) * phase;
        }
    }

    fn finish(&mut self) -> SideEstimate {
        let (up, down) = (f64::from(self.r_up), f64::from(self.r_down));
        let d = up - down;
        let s = up + down - d.abs();
        let g = &self.gains;
        let (yaw_sign, omega1) = if self.r_down == 0 {
            self.last_centroid = None;
            (YawSign::Unknown, 0.0)
        } else {
            let centroid = self.phase_sum / down;
            self.last_centroid = Some(centroid);
            let sign = if centroid < g.yaw_phase_split {
                g.early_burst_sign
            } else {
                -g.early_burst_sign
            };
            let k = if sign > 0.0 {
                g.yaw_per_spike_positive
            } else {
                g.yaw_per_spike_negative
            };
            (YawSign::of(sign), sign * k * s)
        };
        let est = SideEstimate {
            omega1,
            omega3: g.lateral_per_spike * d,
            yaw_sign,
            raw: [up, down],
        };
        self.clear();
        est
    }

    fn clear(&mut self) {
        self.r_up = 0;
        self.r_down = 0;
        self.phase_sum = 0.0;
    }
}
