//! The streaming decoder interface shared by all decoders: afferent steps in,
//! one body-rate estimate per stroke cycle out.
//!
//! # Stroke cycles
//! Both stroke forms (4-1), (4-2) have γ = −A (the stroke bottom, the red marks
//! of Fig. 4-4) at ωh t = −π/2 + 2πm. A cycle runs from one bottom to the next:
//! the **upstroke** (γ' > 0, cycle phase φ ∈ [0, π)) and then the
//! **downstroke** (γ' < 0, φ ∈ [π, 2π)), with
//!
//! ```text
//! φ = 2π · frac((t − t_b)/T),   t_b = −T/4,   T = 1/f_h
//! ```
//!
//! A step belongs to the cycle and half that contain its midpoint; a cycle is
//! complete with its last step, the one after which the next midpoint lies at
//! or past the closing bottom, and the estimate is emitted then. (When the
//! period is not a whole number of steps, e.g. 150 Hz at dt = 5e-5 s, i.e.
//! 133⅓ steps, that last step can end up to dt/2 *before* the bottom.) A
//! partial first cycle (the run starts at t = 0, a quarter period after a
//! bottom) is dropped.
//!
//! # Output
//! Each side decoder gives the two in-plane components it can measure, (Ω1, Ω3)
//! in its own haltere frame (rad/s). [`Bilateral`] combines right (b) and left
//! (c) into FRD body rates with (4-3)–(4-5) and passes them through the muscle
//! response of §5.3.3.

use haltere_frames::haltere::HalterePairFrames;
use haltere_frames::BodyFrd;
use haltere_sensing::{HaltereParams, HaltereState};
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

/// One haltere's data for one integration step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SideSample {
    /// Campaniform spikes during the step (§4.2.3).
    pub spikes: u32,
    /// θ, θ' at the start of the step (rad, rad/s, the haltere's own frame, eq. 3-12).
    pub start: HaltereState,
    /// θ, θ' at the end of the step.
    pub end: HaltereState,
}

/// One integration step of both halteres: the decoder input.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AfferentStep {
    /// Start of the step, s (the haltere clock: γ = A sin ωh t).
    pub t_start: f64,
    /// Step length, s.
    pub dt: f64,
    /// `[right, left]`.
    pub sides: [SideSample; 2],
}

impl AfferentStep {
    pub fn t_end(&self) -> f64 {
        self.t_start + self.dt
    }
    pub fn t_mid(&self) -> f64 {
        self.t_start + 0.5 * self.dt
    }
}

/// Bottom-to-bottom stroke-cycle clock (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleClock {
    period: f64,
    first_bottom: f64,
}

impl CycleClock {
    pub fn new(params: &HaltereParams) -> Self {
        let period = params.period();
        Self {
            period,
            first_bottom: -0.25 * period,
        }
    }
    /// Stroke period T, s.
    pub fn period(&self) -> f64 {
        self.period
    }
    /// Time of the bottom that opens cycle `m`, s.
    pub fn cycle_start(&self, m: i64) -> f64 {
        self.first_bottom + m as f64 * self.period
    }
    /// Cycle index and cycle phase φ ∈ [0, 2π) at time t.
    #[inline]
    pub fn locate(&self, t: f64) -> (i64, f64) {
        let x = (t - self.first_bottom) / self.period;
        let m = x.floor();
        (m as i64, TAU * (x - m))
    }
    /// Index of the last bottom at or before t (to a part in 1e-6 of a period).
    #[inline]
    pub fn bottoms_passed(&self, t: f64) -> i64 {
        ((t - self.first_bottom) / self.period + 1e-6).floor() as i64
    }
}

/// Sign of the yaw (vertical, Ω1) component of one side in one cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum YawSign {
    Positive,
    Negative,
    /// §4.4.5: no downstroke burst, so no phase to read the sign from; the yaw
    /// component of this side is set to zero.
    Unknown,
}

impl YawSign {
    pub fn of(x: f64) -> Self {
        if x < 0.0 {
            YawSign::Negative
        } else {
            YawSign::Positive
        }
    }
    pub fn sign(self) -> f64 {
        match self {
            YawSign::Positive => 1.0,
            YawSign::Negative => -1.0,
            YawSign::Unknown => 0.0,
        }
    }
}

/// One side's estimate for one cycle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SideEstimate {
    /// Vertical (yaw) in-plane component Ω1, rad/s, this haltere's frame.
    pub omega1: f64,
    /// Horizontal (lateral) in-plane component Ω3, rad/s.
    pub omega3: f64,
    pub yaw_sign: YawSign,
    /// The decoder's raw features: (R_up, R_down) spikes for the campaniform
    /// decoder, (⟨θ⟩ rad, ⟨dθ/dγ⟩) for the mid-stroke decoder, the ωh and
    /// 2ωh projections (rad) for the demodulator.
    pub raw: [f64; 2],
}

/// One stroke cycle's output.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CycleEstimate {
    /// Cycle index m: the cycle runs over [t_b + mT, t_b + (m+1)T).
    pub cycle: i64,
    /// Opening and closing stroke bottoms, s; the estimate is available at `t_end`.
    pub t_start: f64,
    pub t_end: f64,
    /// `[right, left]`.
    pub sides: [SideEstimate; 2],
    /// Body rates W (FRD, rad/s) by (4-3)–(4-5), before the muscle filter.
    pub body: [f64; 3],
    /// After the first-order muscle response (§5.3.3).
    pub body_filtered: [f64; 3],
}

/// One side's decoder: accumulates steps of a cycle, then gives its estimate.
pub trait SideDecoder: Send {
    /// Add one step; `phase` is the cycle phase φ of the step midpoint.
    fn accumulate(&mut self, sample: &SideSample, step: &AfferentStep, phase: f64);
    /// Estimate for the cycle just closed, and reset for the next one.
    fn finish(&mut self) -> SideEstimate;
    /// Drop the accumulated partial cycle.
    fn clear(&mut self);
    /// Decode the cycle just finished again, now that the bilateral
    /// combination gives this haltere's out-of-plane component Ω2 (rad/s, its
    /// own frame). `None`: this decoder does not use Ω2 (the default).
    fn refine(&mut self, _omega2: f64) -> Option<SideEstimate> {
        None
    }
}

/// Passes of [`SideDecoder::refine`] per cycle.
const REFINE_PASSES: usize = 2;

/// The interface all rate decoders share, for the experiments and the nodes.
pub trait RateDecoder: Send {
    /// Short name ("campaniform", "midstroke", "demod").
    fn name(&self) -> &'static str;
    /// Feed one integration step; returns an estimate when it closes a cycle.
    fn push(&mut self, step: &AfferentStep) -> Option<CycleEstimate>;
    /// Counters since construction.
    fn stats(&self) -> DecoderStats;
}

/// Cycle counters of a decoder.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct DecoderStats {
    /// Complete cycles emitted.
    pub cycles: u64,
    /// Cycles in which the side (`[right, left]`) had no yaw sign (§4.4.5).
    pub no_yaw_sign: [u64; 2],
    /// Cycles in which at least one side had no yaw sign.
    pub no_yaw_sign_any: u64,
}

impl DecoderStats {
    /// Fraction of side-cycles without a yaw sign (both sides pooled).
    pub fn fraction_no_yaw_sign(&self) -> f64 {
        if self.cycles == 0 {
            0.0
        } else {
            (self.no_yaw_sign[0] + self.no_yaw_sign[1]) as f64 / (2 * self.cycles) as f64
        }
    }
}

/// First-order muscle response of §5.3.3, "a time constant equal to the
/// oscillation period", applied once per cycle:
///
/// ```text
/// y_k = y_{k−1} + (1 − e^{−T/τ}) (x_k − y_{k−1}),   τ = T by default
/// ```
///
/// the exact response of τ y' = x − y over one period T to the cycle's
/// estimate x_k held constant (unit DC gain; y₀ = 0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MuscleFilter {
    alpha: f64,
    y: [f64; 3],
}

impl MuscleFilter {
    /// `period` T and time constant τ, both s.
    pub fn new(period: f64, tau: f64) -> Self {
        let alpha = if tau > 0.0 {
            1.0 - (-period / tau).exp()
        } else {
            1.0
        };
        Self { alpha, y: [0.0; 3] }
    }
    pub fn alpha(&self) -> f64 {
        self.alpha
    }
    pub fn update(&mut self, x: [f64; 3]) -> [f64; 3] {
        for (y, x) in self.y.iter_mut().zip(x) {
            *y += self.alpha * (x - *y);
        }
        self.y
    }
}

/// The cycle being accumulated.
#[derive(Debug, Clone, Copy, PartialEq)]
struct OpenCycle {
    m: i64,
    /// Opening and closing bottoms, s.
    start: f64,
    end: f64,
    /// Whether the first step began at the opening bottom.
    complete: bool,
}

/// Two side decoders combined bilaterally, (4-3)–(4-5), with the muscle filter.
#[derive(Debug, Clone)]
pub struct Bilateral<D> {
    name: &'static str,
    clock: CycleClock,
    frames: HalterePairFrames,
    sides: [D; 2],
    filter: MuscleFilter,
    current: Option<OpenCycle>,
    /// 2π/T, rad/s.
    phase_per_second: f64,
    stats: DecoderStats,
}

impl<D: SideDecoder> Bilateral<D> {
    /// `muscle_tau`: the muscle time constant τ, s (`None`: one stroke period).
    pub fn new(
        name: &'static str,
        params: &HaltereParams,
        sides: [D; 2],
        muscle_tau: Option<f64>,
    ) -> Self {
        let clock = CycleClock::new(params);
        Self {
            name,
            clock,
            frames: HalterePairFrames::new(params.setback_alpha),
            sides,
            filter: MuscleFilter::new(clock.period(), muscle_tau.unwrap_or(clock.period())),
            current: None,
            phase_per_second: TAU / clock.period(),
            stats: DecoderStats::default(),
        }
    }

    pub fn sides(&self) -> &[D; 2] {
        &self.sides
    }
}

impl<D: SideDecoder> RateDecoder for Bilateral<D> {
    fn name(&self) -> &'static str {
        self.name
    }

    fn push(&mut self, step: &AfferentStep) -> Option<CycleEstimate> {
        let t_mid = step.t_mid();
        // The cycle bookkeeping divides only once per cycle; per step it is
        // two comparisons and one multiply.
        let mut late = None;
        let open = match self.current {
            Some(c) if t_mid >= c.start && t_mid < c.end => c,
            prev => {
                // A complete cycle whose last step was not recognised (the
                // next midpoint rounded across the bottom): emit it now.
                late = prev
                    .filter(|c| c.complete && t_mid >= c.end)
                    .map(|c| self.finish(c.m, c.start, c.end));
                for s in &mut self.sides {
                    s.clear();
                }
                let (m, _) = self.clock.locate(t_mid);
                let start = self.clock.cycle_start(m);
                // Complete only if this step starts at the opening bottom.
                let complete = (step.t_start - start).abs() <= 0.5 * step.dt;
                let c = OpenCycle {
                    m,
                    start,
                    end: self.clock.cycle_start(m + 1),
                    complete,
                };
                self.current = Some(c);
                c
            }
        };
        let phase = (t_mid - open.start) * self.phase_per_second;
        for (d, s) in self.sides.iter_mut().zip(&step.sides) {
            d.accumulate(s, step, phase);
        }
        // The last step of the cycle is the one after which the next step's
        // midpoint is at or past the closing bottom.
        if t_mid + step.dt < open.end {
            return late;
        }
        self.current = None;
        if !open.complete {
            for s in &mut self.sides {
                s.clear();
            }
            return late;
        }
        // A cycle is longer than one step, so `late` is `None` here.
        Some(self.finish(open.m, open.start, open.end))
    }

    fn stats(&self) -> DecoderStats {
        self.stats
    }
}

impl<D: SideDecoder> Bilateral<D> {
    /// The estimate of the cycle `m` over `[start, end)` just accumulated.
    fn finish(&mut self, m: i64, start: f64, end: f64) -> CycleEstimate {
        let mut est = [self.sides[0].finish(), self.sides[1].finish()];
        let combine = |est: &[SideEstimate; 2]| -> BodyFrd {
            self.frames.body_from_in_plane(
                [est[0].omega1, est[0].omega3],
                [est[1].omega1, est[1].omega3],
            )
        };
        let mut w = combine(&est);
        for _ in 0..REFINE_PASSES {
            let omega2 = [
                self.frames.right.from_body(&w).y,
                self.frames.left.from_body(&w).y,
            ];
            let mut refined = false;
            for (i, o2) in omega2.into_iter().enumerate() {
                if let Some(e) = self.sides[i].refine(o2) {
                    est[i] = e;
                    refined = true;
                }
            }
            if !refined {
                break;
            }
            w = combine(&est);
        }
        let body = [w.x, w.y, w.z];
        let body_filtered = self.filter.update(body);
        self.stats.cycles += 1;
        let mut any = false;
        for (i, e) in est.iter().enumerate() {
            if e.yaw_sign == YawSign::Unknown {
                self.stats.no_yaw_sign[i] += 1;
                any = true;
            }
        }
        self.stats.no_yaw_sign_any += u64::from(any);
        CycleEstimate {
            cycle: m,
            t_start: start,
            t_end: end,
            sides: est,
            body,
            body_filtered,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clock_puts_bottoms_and_halves_where_the_stroke_has_them() {
        let p = HaltereParams::default();
        let c = CycleClock::new(&p);
        let stroke = haltere_sensing::stroke::Stroke::new(&p);
        // Bottom: γ = −A at the cycle start; top: γ = +A half a period later.
        let (g, _) = stroke.gamma(c.cycle_start(3));
        assert!((g + p.stroke_amplitude).abs() < 1e-12);
        let (g, _) = stroke.gamma(c.cycle_start(3) + 0.5 * c.period());
        assert!((g - p.stroke_amplitude).abs() < 1e-12);
        // Upstroke (γ' > 0) for φ < π.
        for k in 1..20 {
            let t = c.cycle_start(2) + k as f64 * c.period() / 20.0 - 1e-7;
            let (_, phase) = c.locate(t);
            let (_, gd) = stroke.gamma(t);
            assert_eq!(phase < std::f64::consts::PI, gd > 0.0, "t = {t}");
        }
    }

    /// Every cycle is emitted, also when the period is not a whole number of
    /// steps (150 Hz at dt = 5e-5 s: 133⅓ steps). Before this was fixed a
    /// cycle closed only on a step ending at or past its bottom, so 1 cycle
    /// in 3 was dropped (the bottom fell in the first half of the next step).
    #[test]
    fn every_cycle_is_emitted_for_a_fractional_number_of_steps_per_period() {
        use crate::sim::{run, ConstantRates};
        use crate::{build_decoder, calibrate, CalibrationSpec, DecoderKind};
        use haltere_sensing::campaniform::CampaniformParams;
        for (f, field_max) in [(150.0, 0.0125), (200.0, 0.001), (137.0, 0.0125)] {
            let p = HaltereParams {
                beat_freq_hz: f,
                natural_freq_hz: 2.0 * f,
                damping_ratio: 1.0,
                dt: 5e-5,
                ..HaltereParams::default()
            };
            let field = CampaniformParams {
                threshold_max: field_max,
                ..CampaniformParams::default()
            };
            let spec = CalibrationSpec::default();
            let cal = calibrate(DecoderKind::Campaniform, &p, &field, &spec).unwrap();
            let dec = build_decoder(&p, &cal, None).unwrap();
            let duration = 1.5;
            let w = ConstantRates(BodyFrd::new(1.0, -2.0, 3.0));
            let r = run(&p, &field, dec, &w, duration, false).unwrap();
            // Cycles [t_b + mT, t_b + (m+1)T) with t_b = −T/4: the first
            // complete one is m = 1 (m = 0 is cut by t = 0); the last is
            // the last whose closing bottom the run's final step midpoint
            // reaches: (m+1)T − T/4 ≤ duration − dt/2 + dt.
            let period = 1.0 / f;
            let last = ((duration + 0.5 * p.dt + 0.25 * period) / period).floor() as i64 - 1;
            let ms: Vec<i64> = r.cycles.iter().map(|c| c.cycle).collect();
            assert_eq!(ms, (1..=last).collect::<Vec<_>>(), "{f} Hz");
            for c in &r.cycles {
                assert!((c.t_end - c.t_start - period).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn muscle_filter_has_unit_dc_gain_and_the_period_time_constant() {
        let mut f = MuscleFilter::new(0.005, 0.005);
        let y1 = f.update([1.0, -2.0, 0.0]);
        assert!((y1[0] - (1.0 - (-1.0f64).exp())).abs() < 1e-15);
        for _ in 0..100 {
            f.update([1.0, -2.0, 0.0]);
        }
        let y = f.update([1.0, -2.0, 0.0]);
        assert!((y[0] - 1.0).abs() < 1e-12 && (y[1] + 2.0).abs() < 1e-12);
    }
}
