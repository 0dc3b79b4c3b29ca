//! Sources of the rate damping signal (Fig. 5-2: "control loop damping is
//! proportional to the angular rates measured by the halteres").
//!
//! A [`RateFeedback`] is advanced once per haltere integration step with the
//! true body rates at the start, middle and end of the step (the input of
//! `haltere_sensing::HalterePair::step`) and returns the estimate the
//! controller should use now, or `None` when there is no active damping.
//! The haltere pipeline (campaniform encoding and spike decoding, Ch. 4)
//! implements this trait in the `flight_sim` crate.

use haltere_frames::haltere::HalterePairFrames;
use haltere_frames::{BodyFrd, BodyRates};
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

/// A rate-feedback source (truth, none, halteres).
pub trait RateFeedback: Send {
    /// Short name (`"truth"`, `"none"`, `"haltere"`).
    fn name(&self) -> &'static str;
    /// Advances by one integration step with the true rates at its start,
    /// middle and end; returns the estimate to use from the end of the step.
    fn step(&mut self, rates: &[BodyRates; 3]) -> Option<RateEstimate>;
}

/// Perfect gyros: the true rates at the end of the step.
#[derive(Debug, Clone)]
pub struct TruthFeedback {
    frames: HalterePairFrames,
}

impl TruthFeedback {
    /// `alpha`: haltere setback (only used to fill the per-side components).
    pub fn new(alpha: f64) -> Self {
        Self {
            frames: HalterePairFrames::new(alpha),
        }
    }
}

impl RateFeedback for TruthFeedback {
    fn name(&self) -> &'static str {
        "truth"
    }
    fn step(&mut self, rates: &[BodyRates; 3]) -> Option<RateEstimate> {
        Some(RateEstimate::exact(&rates[2].w, &self.frames))
    }
}

/// No active damping (halteres ablated): only aerodynamic damping remains.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoFeedback;

impl RateFeedback for NoFeedback {
    fn name(&self) -> &'static str {
        "none"
    }
    fn step(&mut self, _rates: &[BodyRates; 3]) -> Option<RateEstimate> {
        None
    }
}
