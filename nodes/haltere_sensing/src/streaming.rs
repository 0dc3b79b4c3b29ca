//! Streaming integration of the haltere pair from sampled body rates, for the
//! `haltere_sensing` node and any other sampled source (a bag, a real IMU).
//!
//! # Interpolation
//! Samples `(tᵢ, Wᵢ)` (body FRD rates, rad/s) arrive at any rate (100 Hz to
//! 2 kHz and beyond), at irregular intervals. Between two samples the rate is
//! the straight line through them, and the angular acceleration is its slope,
//! taken from the same two samples:
//!
//! ```text
//! W(τ) = Wᵢ + (τ − tᵢ)·Ẇᵢ,   Ẇᵢ = (Wᵢ₊₁ − Wᵢ)/(tᵢ₊₁ − tᵢ),   tᵢ ≤ τ ≤ tᵢ₊₁
//! ```
//!
//! so `(W, Ẇ)` is consistent (Ẇ is the derivative of the W that is fed) and a
//! piecewise-linear input is reproduced exactly. The halteres are integrated
//! with the fixed RK4 step `dt` of [`HaltereParams`] on the grid
//! `t₀ + k·dt` (t₀ = the first sample), with W and Ẇ evaluated at each RK4
//! stage time (start, middle, end of the step), so a step that straddles a
//! sample uses each side's segment. A step is taken as soon as its end is
//! covered by a sample, so the stream adds no latency beyond one sample.
//!
//! # Irregular input
//! * A stamp that is not later than the previous one is rejected
//!   ([`Rejected::NotIncreasing`]) and the stream keeps its state.
//! * A non-finite rate is rejected ([`Rejected::NonFinite`]).
//! * A gap longer than [`StreamParams::max_interp_gap`] is not interpolated:
//!   the last rate is held (Ẇ = 0) until the new sample, where it steps.
//! * A gap longer than [`StreamParams::reset_gap`] restarts the stream: the
//!   halteres start again at rest, with t₀ = the new sample (a paused bag,
//!   a sim-time reset).
//!
//! The haltere clock `t = (stamp − t₀)` drives the stroke γ = A sin(ωh t).

use crate::integrator::{HalterePair, HaltereState};
use crate::params::HaltereParams;
use haltere_frames::{check_positive, BodyFrd, BodyRates, FieldError};
use std::f64::consts::TAU;

/// One rate sample: sim time (ns) and the body rate (FRD, rad/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RateSample {
    pub t_ns: i64,
    pub w: BodyFrd,
}

/// Gap handling of a [`RateStream`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StreamParams {
    /// Longest gap between samples that is interpolated, s. Default 0.05 s
    /// (5 periods of the slowest 100 Hz source).
    pub max_interp_gap: f64,
    /// A longer gap restarts the stream, s. Default 1 s.
    pub reset_gap: f64,
}

impl Default for StreamParams {
    fn default() -> Self {
        Self {
            max_interp_gap: 0.05,
            reset_gap: 1.0,
        }
    }
}

impl StreamParams {
    pub fn validate(&self) -> Result<(), FieldError> {
        check_positive("max_interp_gap", self.max_interp_gap)?;
        if !(self.reset_gap.is_finite() && self.reset_gap >= self.max_interp_gap) {
            return Err(FieldError::new(
                "reset_gap",
                format!(
                    "must be finite and ≥ max_interp_gap ({} s), got {}",
                    self.max_interp_gap, self.reset_gap
                ),
            ));
        }
        Ok(())
    }
}

/// What [`RateStream::push`] did with an accepted sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Accepted {
    /// The first sample: it sets t₀; nothing is integrated yet.
    Started,
    /// Interpolated from the previous sample; `steps` RK4 steps were taken.
    Integrated { steps: u64 },
    /// The gap (s) exceeded `max_interp_gap`: the last rate was held.
    Held { gap: f64, steps: u64 },
    /// The gap (s) exceeded `reset_gap`: the stream restarted at this sample.
    Restarted { gap: f64 },
}

/// Why a sample was rejected; the stream's state is unchanged.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum Rejected {
    #[error("angular velocity is not finite ({0:?})")]
    NonFinite([f64; 3]),
    #[error("stamp {t_ns} ns is not later than the previous sample's {prev_ns} ns")]
    NotIncreasing { prev_ns: i64, t_ns: i64 },
}

/// One RK4 step of both halteres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOut {
    /// Step index since t₀.
    pub step: u64,
    /// Haltere-clock time of the start of the step, s (`step · dt`).
    pub t_start: f64,
    /// Sim time of the start of the step, ns.
    pub t_start_ns: i64,
    /// Step length, s.
    pub dt: f64,
    /// `[right, left]` at the start and the end of the step.
    pub start: [HaltereState; 2],
    pub end: [HaltereState; 2],
}

/// `W(τ) = w_end + slope·(τ − t_end)` for τ up to `t_end` (haltere clock, s).
#[derive(Debug, Clone, Copy)]
struct Segment {
    t_end: f64,
    w_end: BodyFrd,
    slope: BodyFrd,
}

impl Segment {
    fn at(&self, tau: f64) -> BodyRates {
        BodyRates {
            w: self.w_end + self.slope * (tau - self.t_end),
            w_dot: self.slope,
        }
    }
}

/// The haltere pair driven by a stream of rate samples (see the module docs).
#[derive(Debug, Clone)]
pub struct RateStream {
    params: HaltereParams,
    stream: StreamParams,
    pair: HalterePair,
    origin_ns: Option<i64>,
    last_ns: i64,
    /// The segment ending at the latest sample, and the one before it.
    current: Option<Segment>,
    previous: Option<Segment>,
    restarts: u64,
}

impl RateStream {
    pub fn new(params: HaltereParams, stream: StreamParams) -> Result<Self, FieldError> {
        stream.validate()?;
        Ok(Self {
            pair: HalterePair::new(params)?,
            params,
            stream,
            origin_ns: None,
            last_ns: i64::MIN,
            current: None,
            previous: None,
            restarts: 0,
        })
    }

    pub fn params(&self) -> &HaltereParams {
        &self.params
    }
    pub fn pair(&self) -> &HalterePair {
        &self.pair
    }
    /// Sim time t₀ of the haltere clock's zero, ns (`None` before a sample).
    pub fn origin_ns(&self) -> Option<i64> {
        self.origin_ns
    }
    /// How many times a long gap restarted the stream.
    pub fn restarts(&self) -> u64 {
        self.restarts
    }

    fn rel(&self, t_ns: i64) -> f64 {
        (t_ns - self.origin_ns.unwrap_or(t_ns)) as f64 * 1e-9
    }

    fn rates_at(&self, tau: f64) -> BodyRates {
        match (self.previous, self.current) {
            (Some(p), Some(_)) if tau < p.t_end => p.at(tau),
            (_, Some(c)) => c.at(tau),
            _ => BodyRates::default(),
        }
    }

    fn start_at(&mut self, s: &RateSample) {
        self.pair = HalterePair::new(self.params).expect("parameters were validated");
        self.origin_ns = Some(s.t_ns);
        self.last_ns = s.t_ns;
        self.previous = None;
        // A zero-length segment that only records the first sample.
        self.current = Some(Segment {
            t_end: 0.0,
            w_end: s.w,
            slope: BodyFrd::zeros(),
        });
    }

    /// Feeds one sample; `on_step` is called for every RK4 step it completes,
    /// in order.
    pub fn push(
        &mut self,
        s: RateSample,
        mut on_step: impl FnMut(&StepOut),
    ) -> Result<Accepted, Rejected> {
        if !(s.w.x.is_finite() && s.w.y.is_finite() && s.w.z.is_finite()) {
            return Err(Rejected::NonFinite([s.w.x, s.w.y, s.w.z]));
        }
        let Some(cur) = self.current else {
            self.start_at(&s);
            return Ok(Accepted::Started);
        };
        if s.t_ns <= self.last_ns {
            return Err(Rejected::NotIncreasing {
                prev_ns: self.last_ns,
                t_ns: s.t_ns,
            });
        }
        let gap = (s.t_ns - self.last_ns) as f64 * 1e-9;
        if gap > self.stream.reset_gap {
            self.start_at(&s);
            self.restarts += 1;
            return Ok(Accepted::Restarted { gap });
        }
        let t1 = self.rel(s.t_ns);
        let held = gap > self.stream.max_interp_gap;
        let seg = if held {
            Segment {
                t_end: t1,
                w_end: cur.w_end,
                slope: BodyFrd::zeros(),
            }
        } else {
            Segment {
                t_end: t1,
                w_end: s.w,
                slope: (s.w - cur.w_end) / (t1 - cur.t_end),
            }
        };
        self.previous = Some(cur);
        self.current = Some(seg);
        let steps = self.integrate_to(t1, &mut on_step);
        if held {
            // The new sample's value starts the next segment: from t1 on the
            // rate is s.w (a step), then interpolated towards the next sample.
            self.previous = Some(seg);
            self.current = Some(Segment {
                t_end: t1,
                w_end: s.w,
                slope: BodyFrd::zeros(),
            });
        }
        self.last_ns = s.t_ns;
        Ok(if held {
            Accepted::Held { gap, steps }
        } else {
            Accepted::Integrated { steps }
        })
    }

    /// Takes every step that ends at or before `t_end` (haltere clock, s).
    fn integrate_to(&mut self, t_end: f64, on_step: &mut impl FnMut(&StepOut)) -> u64 {
        let dt = self.params.dt;
        let origin = self.origin_ns.unwrap_or(0);
        let mut n = 0;
        loop {
            let k = self.pair.steps_taken();
            let t0 = k as f64 * dt;
            // A tolerance of 1e-9 dt absorbs the rounding of k·dt, so a step
            // ending exactly on a sample is taken with that sample.
            if t0 + dt > t_end + 1e-9 * dt {
                break;
            }
            let rates = [
                self.rates_at(t0),
                self.rates_at(t0 + 0.5 * dt),
                self.rates_at(t0 + dt),
            ];
            let start = [
                self.pair.state(haltere_frames::Side::Right),
                self.pair.state(haltere_frames::Side::Left),
            ];
            let end = self.pair.step(&rates);
            on_step(&StepOut {
                step: k,
                t_start: t0,
                t_start_ns: origin + (t0 * 1e9).round() as i64,
                dt,
                start,
                end,
            });
            n += 1;
        }
        n
    }
}

/// One stroke cycle's afferent data of both halteres, as the node publishes
/// it (`haltere_msgs/HaltereAfferents`, one message per side).
#[derive(Debug, Clone, PartialEq)]
pub struct CycleBatch {
    /// Stroke cycle since t₀: steps whose start lies in `[cT, (c+1)T)`.
    pub cycle: u64,
    /// Index and sim time (ns) of the first step.
    pub first_step: u64,
    pub t0_ns: i64,
    /// Step length, s.
    pub dt: f64,
    /// Spikes per step, `[right, left]`.
    pub spikes: [Vec<u16>; 2],
    /// Stroke phase ωh·t mod 2π at the start of each step, rad.
    pub phase: Vec<f64>,
    /// θ at the end of each step, rad, own frames, `[right, left]`; empty
    /// unless the batcher keeps the deflection
    /// ([`CycleBatcher::with_deflection`]).
    pub theta: [Vec<f64>; 2],
    /// dθ/dt at the end of each step, rad/s, own frames, `[right, left]`;
    /// empty with `theta`.
    pub theta_dot: [Vec<f64>; 2],
}

/// Groups steps into stroke cycles `[cT, (c+1)T)` of the haltere clock.
#[derive(Debug, Clone)]
pub struct CycleBatcher {
    omega_h: f64,
    period: f64,
    deflection: bool,
    open: Option<CycleBatch>,
}

impl CycleBatcher {
    pub fn new(params: &HaltereParams) -> Self {
        Self {
            omega_h: params.omega_h(),
            period: params.period(),
            deflection: false,
            open: None,
        }
    }

    /// Also keep θ and dθ/dt of every step in the batches (off by default).
    pub fn with_deflection(mut self, keep: bool) -> Self {
        self.deflection = keep;
        self
    }

    /// Cycle index of a step starting at haltere time `t` (1e-9 of a step of
    /// rounding tolerance at the boundary).
    fn cycle_of(&self, t: f64, dt: f64) -> u64 {
        ((t + 1e-9 * dt) / self.period).floor().max(0.0) as u64
    }

    /// Adds a step with its spike counts `[right, left]`; returns the batch
    /// of the cycle this step closed, if any.
    pub fn push(&mut self, step: &StepOut, spikes: [u32; 2]) -> Option<CycleBatch> {
        let cycle = self.cycle_of(step.t_start, step.dt);
        let done = match &self.open {
            Some(b) if b.cycle != cycle => self.open.take(),
            _ => None,
        };
        let deflection = self.deflection;
        // Room for the whole cycle at once (⌈T/dt⌉ + 1 steps), rather than
        // growing each vector step by step.
        let n = ((self.period / step.dt).ceil().clamp(0.0, 1e6) as usize) + 1;
        let with = |keep: bool| Vec::with_capacity(if keep { n } else { 0 });
        let b = self.open.get_or_insert_with(|| CycleBatch {
            cycle,
            first_step: step.step,
            t0_ns: step.t_start_ns,
            dt: step.dt,
            spikes: [Vec::with_capacity(n), Vec::with_capacity(n)],
            phase: Vec::with_capacity(n),
            theta: [with(deflection), with(deflection)],
            theta_dot: [with(deflection), with(deflection)],
        });
        for (i, s) in spikes.into_iter().enumerate() {
            b.spikes[i].push(s.min(u32::from(u16::MAX)) as u16);
            if self.deflection {
                b.theta[i].push(step.end[i].theta);
                b.theta_dot[i].push(step.end[i].theta_dot);
            }
        }
        let x = self.omega_h * (step.t_start - cycle as f64 * self.period);
        // `rem_euclid` returns x itself on [0, 2π); only the rest needs fmod.
        let phase = if (0.0..TAU).contains(&x) {
            x
        } else {
            x.rem_euclid(TAU)
        };
        b.phase.push(phase);
        done
    }

    /// Drops the open cycle (after a restart).
    pub fn clear(&mut self) {
        self.open = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use haltere_frames::Side;

    fn params() -> HaltereParams {
        HaltereParams::default()
    }

    fn run(stream: &mut RateStream, samples: &[RateSample]) -> Vec<StepOut> {
        let mut out = Vec::new();
        for s in samples {
            stream.push(*s, |o| out.push(*o)).unwrap();
        }
        out
    }

    #[test]
    fn constant_rates_match_the_direct_integrator_exactly() {
        let w = BodyFrd::new(1.0, -2.0, 3.0);
        let samples: Vec<_> = (0..=50)
            .map(|i| RateSample {
                t_ns: 5_000_000_000 + i * 1_000_000,
                w,
            })
            .collect();
        let mut s = RateStream::new(params(), StreamParams::default()).unwrap();
        let out = run(&mut s, &samples);
        assert_eq!(out.len(), 1000); // 50 ms at dt = 50 µs
        let mut direct = HalterePair::new(params()).unwrap();
        for o in &out {
            assert_eq!(o.end, direct.step_constant(&w));
        }
        assert_eq!(out[20].t_start_ns, 5_001_000_000);
    }

    #[test]
    fn irregular_samples_of_a_ramp_reproduce_the_ramp() {
        // W(t) = a + b t is reproduced exactly by the linear interpolation,
        // whatever the sample times.
        let a = BodyFrd::new(0.5, 1.0, -1.5);
        let b = BodyFrd::new(20.0, -10.0, 5.0);
        let times_us = [0i64, 700, 1300, 3000, 3100, 3150, 5000, 9400, 10_000];
        let samples: Vec<_> = times_us
            .iter()
            .map(|&us| RateSample {
                t_ns: us * 1000,
                w: a + b * (us as f64 * 1e-6),
            })
            .collect();
        let mut s = RateStream::new(params(), StreamParams::default()).unwrap();
        let out = run(&mut s, &samples);
        assert_eq!(out.len(), 200);
        let mut direct = HalterePair::new(params()).unwrap();
        let dt = params().dt;
        for o in &out {
            let t = o.t_start;
            let r = |tau: f64| BodyRates {
                w: a + b * tau,
                w_dot: b,
            };
            let want = direct.step(&[r(t), r(t + 0.5 * dt), r(t + dt)]);
            for (got, want) in o.end.iter().zip(&want) {
                assert!(
                    (got.theta - want.theta).abs() < 1e-12 * want.theta.abs().max(1e-6),
                    "step {}: {} vs {}",
                    o.step,
                    got.theta,
                    want.theta
                );
                assert!((got.theta_dot - want.theta_dot).abs() < 1e-10);
            }
        }
    }

    #[test]
    fn input_rates_from_100_hz_to_2_khz_give_the_same_step_count() {
        for rate_hz in [100i64, 250, 1000, 2000] {
            let period_ns = 1_000_000_000 / rate_hz;
            let samples: Vec<_> = (0..=rate_hz / 10)
                .map(|i| RateSample {
                    t_ns: i * period_ns,
                    w: BodyFrd::new(1.0, 0.0, 0.0),
                })
                .collect();
            let mut s = RateStream::new(params(), StreamParams::default()).unwrap();
            assert_eq!(run(&mut s, &samples).len(), 2000, "{rate_hz} Hz");
        }
    }

    #[test]
    fn backwards_duplicate_and_non_finite_samples_are_rejected_without_effect() {
        let mut s = RateStream::new(params(), StreamParams::default()).unwrap();
        let w = BodyFrd::new(1.0, 1.0, 1.0);
        let mut n = 0;
        s.push(RateSample { t_ns: 0, w }, |_| n += 1).unwrap();
        s.push(RateSample { t_ns: 1_000_000, w }, |_| n += 1)
            .unwrap();
        let before = (s.pair().state(Side::Right), s.pair().steps_taken());
        let back = s.push(RateSample { t_ns: 500_000, w }, |_| n += 1);
        assert!(matches!(back, Err(Rejected::NotIncreasing { .. })));
        let dup = s.push(RateSample { t_ns: 1_000_000, w }, |_| n += 1);
        assert!(matches!(dup, Err(Rejected::NotIncreasing { .. })));
        let nan = s.push(
            RateSample {
                t_ns: 2_000_000,
                w: BodyFrd::new(f64::NAN, 0.0, 0.0),
            },
            |_| n += 1,
        );
        assert!(matches!(nan, Err(Rejected::NonFinite(_))));
        assert_eq!(
            (s.pair().state(Side::Right), s.pair().steps_taken()),
            before
        );
        assert_eq!(n, 20);
        // The stream goes on from the last good sample.
        s.push(RateSample { t_ns: 2_000_000, w }, |_| n += 1)
            .unwrap();
        assert_eq!(n, 40);
    }

    #[test]
    fn gaps_are_held_or_restart_the_stream() {
        let mut s = RateStream::new(params(), StreamParams::default()).unwrap();
        let w0 = BodyFrd::new(1.0, 0.0, 0.0);
        let w1 = BodyFrd::new(3.0, 0.0, 0.0);
        let mut last = Vec::new();
        s.push(RateSample { t_ns: 0, w: w0 }, |_| {}).unwrap();
        let r = s
            .push(
                RateSample {
                    t_ns: 100_000_000,
                    w: w1,
                },
                |o| last.push(*o),
            )
            .unwrap();
        assert_eq!(
            r,
            Accepted::Held {
                gap: 0.1,
                steps: 2000
            }
        );
        // Held: identical to a constant w0 over the gap.
        let mut direct = HalterePair::new(params()).unwrap();
        assert_eq!(last.len(), 2000, "one output per held step");
        for o in &last {
            assert_eq!(o.end, direct.step_constant(&w0));
        }
        let r = s
            .push(
                RateSample {
                    t_ns: 2_200_000_000,
                    w: w1,
                },
                |_| {},
            )
            .unwrap();
        assert_eq!(r, Accepted::Restarted { gap: 2.1 });
        assert_eq!(s.origin_ns(), Some(2_200_000_000));
        assert_eq!(s.pair().steps_taken(), 0);
        assert_eq!(s.restarts(), 1);
    }

    #[test]
    fn batches_hold_one_stroke_cycle_with_phases() {
        let p = params();
        let mut s = RateStream::new(p, StreamParams::default()).unwrap();
        let mut b = CycleBatcher::new(&p).with_deflection(true);
        let mut spikes_only = CycleBatcher::new(&p);
        let (mut batches, mut batches_spikes_only) = (Vec::new(), Vec::new());
        for i in 0..=12 {
            s.push(
                RateSample {
                    t_ns: i * 1_000_000,
                    w: BodyFrd::zeros(),
                },
                |o| {
                    batches.extend(b.push(o, [1, 2]));
                    batches_spikes_only.extend(spikes_only.push(o, [1, 2]));
                },
            )
            .unwrap();
        }
        // 12 ms = 2.4 cycles of 5 ms: two complete cycles.
        assert_eq!(batches.len(), 2);
        assert_eq!(batches[1].cycle, 1);
        assert_eq!(batches[1].first_step, 100);
        assert_eq!(batches[1].t0_ns, 5_000_000);
        assert_eq!(batches[1].spikes[0].len(), 100);
        assert_eq!(batches[1].spikes[1][0], 2);
        assert!(batches[1].phase[0].abs() < 1e-9);
        assert!((batches[1].phase[50] - std::f64::consts::PI).abs() < 1e-9);
        assert_eq!(batches[1].theta[0].len(), 100);
        assert_eq!(batches[1].theta_dot[1].len(), 100);
        // By default the deflection is not kept; the rest is the same.
        let d = &batches_spikes_only[1];
        assert!(d.theta.iter().chain(&d.theta_dot).all(Vec::is_empty));
        assert_eq!(
            (&d.spikes, &d.phase),
            (&batches[1].spikes, &batches[1].phase)
        );
    }
}
