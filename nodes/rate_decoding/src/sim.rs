//! The Ch. 4 experiment driver: analytic body rates W(t), dW/dt → haltere
//! pair (3-12) → campaniform fields (§4.2.2) → a decoder → one estimate per
//! cycle, with no sampling and no messages in between.
//!
//! It is the reference for the Ch. 4 figures, calibration and datasheets,
//! which drive the halteres with exact rates at every RK4 stage. Sampled
//! input (a plant, an IMU, a bag) goes through the stages instead
//! (`haltere_sensing::stage` → [`crate::stage`]), which the nodes and the
//! closed loop share; `tests/stages.rs` shows that their per-cycle framing
//! changes no estimate.

use crate::decoder::{AfferentStep, CycleEstimate, DecoderStats, RateDecoder, SideSample};
use haltere_frames::{check_positive, BodyFrd, FieldError};
use haltere_sensing::campaniform::{CampaniformPair, CampaniformParams};
use haltere_sensing::{BodyRates, HalterePair, HaltereParams};
use nalgebra::Vector3;
use std::f64::consts::PI;

/// A body-rate history W(t) (FRD, rad/s) with dW/dt (rad/s²).
pub trait RateSource: Sync {
    fn at(&self, t: f64) -> BodyRates;
}

/// Constant body rate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConstantRates(pub BodyFrd);

impl RateSource for ConstantRates {
    fn at(&self, _t: f64) -> BodyRates {
        BodyRates::constant(self.0)
    }
}

/// The §4.3.1 test case: W1 = sin 5πt, W2 = sin 10πt, W3 = sin 15πt (rad/s).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Ch4Case;

impl Ch4Case {
    /// Its duration in the text, s (40 stroke cycles at 200 Hz).
    pub const DURATION: f64 = 0.2;
}

impl RateSource for Ch4Case {
    fn at(&self, t: f64) -> BodyRates {
        let w = [5.0 * PI, 10.0 * PI, 15.0 * PI];
        BodyRates {
            w: Vector3::new((w[0] * t).sin(), (w[1] * t).sin(), (w[2] * t).sin()),
            w_dot: Vector3::new(
                w[0] * (w[0] * t).cos(),
                w[1] * (w[1] * t).cos(),
                w[2] * (w[2] * t).cos(),
            ),
        }
    }
}

/// A sinusoid on one body axis: W_axis = A sin(2π f t).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SineRates {
    pub axis: usize,
    pub amplitude: f64,
    pub freq_hz: f64,
}

impl RateSource for SineRates {
    fn at(&self, t: f64) -> BodyRates {
        let w = 2.0 * PI * self.freq_hz;
        let mut b = BodyRates::default();
        b.w[self.axis] = self.amplitude * (w * t).sin();
        b.w_dot[self.axis] = self.amplitude * w * (w * t).cos();
        b
    }
}

/// A step on one body axis: W_axis = A for t ≥ t_step (dW/dt = 0: an ideal step).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepRates {
    pub axis: usize,
    pub amplitude: f64,
    pub t_step: f64,
}

impl RateSource for StepRates {
    fn at(&self, t: f64) -> BodyRates {
        let mut b = BodyRates::default();
        if t >= self.t_step {
            b.w[self.axis] = self.amplitude;
        }
        b
    }
}

/// One recorded integration step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepRecord {
    /// End of the step, s.
    pub t: f64,
    /// γ at `t`, rad.
    pub gamma: f64,
    /// θ of `[right, left]`, rad, own frames.
    pub theta: [f64; 2],
    /// Spikes of `[right, left]` during the step.
    pub spikes: [u32; 2],
}

/// The whole chain, steppable.
pub struct Chain {
    pair: HalterePair,
    fields: CampaniformPair,
    decoder: Box<dyn RateDecoder>,
    dt: f64,
    last_theta: [f64; 2],
    last_spikes: [u32; 2],
}

impl Chain {
    pub fn new(
        params: &HaltereParams,
        field: &CampaniformParams,
        decoder: Box<dyn RateDecoder>,
    ) -> Result<Self, FieldError> {
        Ok(Self {
            pair: HalterePair::new(*params)?,
            fields: CampaniformPair::new(field)?,
            decoder,
            dt: params.dt,
            last_theta: [0.0; 2],
            last_spikes: [0; 2],
        })
    }

    pub fn time(&self) -> f64 {
        self.pair.time()
    }
    pub fn pair(&self) -> &HalterePair {
        &self.pair
    }
    pub fn decoder(&self) -> &dyn RateDecoder {
        self.decoder.as_ref()
    }

    /// The record of the last step (γ, θ and spikes at its end).
    pub fn record(&self) -> StepRecord {
        StepRecord {
            t: self.pair.time(),
            gamma: self.pair.stroke_now().gamma,
            theta: self.last_theta,
            spikes: self.last_spikes,
        }
    }

    /// One step with body rates at its start, middle and end; returns the
    /// estimate when the step closes a cycle ([`Self::record`] has the step).
    #[inline]
    pub fn step(&mut self, rates: &[BodyRates; 3]) -> Option<CycleEstimate> {
        let t_start = self.pair.time();
        let s0 = self.pair.state(haltere_frames::Side::Right);
        let s1 = self.pair.state(haltere_frames::Side::Left);
        let [e0, e1] = self.pair.step(rates);
        let spikes = self.fields.step([e0.theta, e1.theta]);
        let step = AfferentStep {
            t_start,
            dt: self.dt,
            sides: [
                SideSample {
                    spikes: spikes[0],
                    start: s0,
                    end: e0,
                },
                SideSample {
                    spikes: spikes[1],
                    start: s1,
                    end: e1,
                },
            ],
        };
        self.last_theta = [e0.theta, e1.theta];
        self.last_spikes = spikes;
        self.decoder.push(&step)
    }
}

/// Result of [`run`].
#[derive(Debug, Clone, Default)]
pub struct Run {
    /// Every step, when recording was asked for.
    pub steps: Vec<StepRecord>,
    pub cycles: Vec<CycleEstimate>,
    pub stats: DecoderStats,
}

/// Run the chain for `duration` s under `source`.
pub fn run(
    params: &HaltereParams,
    field: &CampaniformParams,
    decoder: Box<dyn RateDecoder>,
    source: &dyn RateSource,
    duration: f64,
    record_steps: bool,
) -> Result<Run, FieldError> {
    check_positive("duration", duration)?;
    let mut chain = Chain::new(params, field, decoder)?;
    let dt = params.dt;
    let n = (duration / dt).round() as u64;
    let mut out = Run::default();
    if record_steps {
        out.steps.reserve(n as usize);
    }
    for _ in 0..n {
        let t = chain.time();
        let rates = [source.at(t), source.at(t + 0.5 * dt), source.at(t + dt)];
        let est = chain.step(&rates);
        if record_steps {
            out.steps.push(chain.record());
        }
        if let Some(e) = est {
            out.cycles.push(e);
        }
    }
    out.stats = chain.decoder.stats();
    Ok(out)
}
