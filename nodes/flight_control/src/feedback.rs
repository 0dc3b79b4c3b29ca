//! The rate damping signal (Fig. 5-2: "control loop damping is proportional
//! to the angular rates measured by the halteres"): a body-rate estimate with
//! what each haltere measured. Where it comes from (the haltere gyro, truth,
//! none) is the control stage's rate input (`crate::stage`).

use haltere_frames::haltere::HalterePairFrames;
use haltere_frames::BodyFrd;
use serde::{Deserialize, Serialize};

/// A body-rate estimate with what each haltere measured.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RateEstimate {
    /// Body rates `(p, q, r)`, FRD, rad/s.
    pub body: BodyFrd,
    /// Right haltere in-plane components `(Ωb1, Ωb3)`, frame b, rad/s.
    pub right: [f64; 2],
    /// Left haltere in-plane components `(Ωc1, Ωc3)`, frame c, rad/s.
    pub left: [f64; 2],
    /// Time span the estimate describes (a stroke cycle for the halteres), s;
    /// NaN for an instantaneous source.
    pub span_s: [f64; 2],
}

impl RateEstimate {
    /// The estimate a perfect pair of halteres would give for body rates `w`:
    /// `Ω = rows · W` (3-8) in each frame.
    pub fn exact(w: &BodyFrd, frames: &HalterePairFrames) -> Self {
        let b = frames.right.from_body(w);
        let c = frames.left.from_body(w);
        Self {
            body: *w,
            right: [b.x, b.z],
            left: [c.x, c.z],
            span_s: [f64::NAN; 2],
        }
    }
}
