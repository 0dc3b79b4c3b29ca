//! Saccade statistics by amplitude class and their mean time courses, laid
//! out as Fig. 5-13 (Schilstra and van Hateren 1999 [53]: averages of 10–20°,
//! 30–40° and 60–90° saccades), and campaigns that collect them.
//!
//! Each detected saccade ([`SaccadeDetector`]) gives a trace of the Euler
//! angles (ZYX yaw ψ, pitch θ, roll φ) from `TRACE_BEFORE_S` before its start
//! to `TRACE_AFTER_S` after, relative to their values at the start, mirrored
//! so that every turn is a turn of positive yaw: yaw "into the turn", roll
//! "towards the turn centre" (right wing down for a right turn is +φ in FRD)
//! and pitch nose up. Fig. 5-13 shows left turns; mirrored, the same signs.
//!
//! The Fig. 5-13 signature of a class is read off its mean trace:
//! * pitch up: the mean pitch over the turn (start to the class's median
//!   duration) is positive;
//! * roll towards the turn centre: the largest mean roll is positive and
//!   larger than the most negative one;
//! * roll asymmetry: the rise time (10 % → 90 % of the peak, before it) and
//!   the decay time (90 % → 10 %, after it); the text (§5.4) notes that the
//!   roll "decays back to zero much more slowly than the initial response".

use behaviour::{GeneratorParams, Scenario};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::campaign::{MeanCi, Proportion};
use crate::runner::{fly_with_calibration, HaltereCalibration, Sample, SimConfig, SimError};
use crate::summary::{compare_saccades, Saccade, SaccadeComparison};

/// The amplitude classes of Fig. 5-13, deg.
pub const CLASSES_DEG: [(f64, f64); 3] = [(10.0, 20.0), (30.0, 40.0), (60.0, 90.0)];
/// Trace window before the start of a saccade, s.
pub const TRACE_BEFORE_S: f64 = 0.02;
/// Trace window after the start of a saccade, s.
pub const TRACE_AFTER_S: f64 = 0.2;

/// One saccade's time course (see the module docs), one value per sample.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trace {
    pub saccade: Saccade,
    /// Sampling interval, s.
    pub dt_s: f64,
    /// Time of the first value relative to the start, s (≈ −TRACE_BEFORE_S).
    pub t0_s: f64,
    pub yaw_deg: Vec<f64>,
    pub pitch_deg: Vec<f64>,
    pub roll_deg: Vec<f64>,
    /// |heading error| `|ψ − ψ_cmd|` at the start, deg: what a motor
    /// program that fires there is commanded to turn (before its cap).
    #[serde(default)]
    pub commanded_deg: f64,
}

impl Trace {
    /// |heading change|, deg.
    pub fn amplitude_deg(&self) -> f64 {
        self.saccade.heading_change_rad.abs().to_degrees()
    }
}

/// The traces of `list` (detected on `samples`), those whose window lies
/// inside the flight. `samples` must be evenly spaced.
pub fn traces(samples: &[Sample], list: &[Saccade]) -> Vec<Trace> {
    if samples.len() < 3 {
        return Vec::new();
    }
    let dt = samples[1].t - samples[0].t;
    let nb = (TRACE_BEFORE_S / dt).round() as usize;
    let na = (TRACE_AFTER_S / dt).round() as usize;
    // Unwrapped yaw.
    let tau = std::f64::consts::TAU;
    let mut yaw = Vec::with_capacity(samples.len());
    let mut acc = samples[0].euler_rad[2];
    let mut prev = acc;
    for s in samples {
        let d = (s.euler_rad[2] - prev).rem_euclid(tau);
        acc += if d > std::f64::consts::PI { d - tau } else { d };
        prev = s.euler_rad[2];
        yaw.push(acc);
    }
    list.iter()
        .filter_map(|sac| {
            let i0 = samples.partition_point(|s| s.t < sac.start_s - 1e-9);
            if i0 < nb || i0 + na >= samples.len() {
                return None;
            }
            let sign = sac.heading_change_rad.signum();
            let at0 = samples[i0].euler_rad;
            let err = (at0[2] - samples[i0].heading_cmd_rad + std::f64::consts::PI).rem_euclid(tau)
                - std::f64::consts::PI;
            let range = i0 - nb..=i0 + na;
            Some(Trace {
                saccade: *sac,
                dt_s: dt,
                t0_s: samples[i0 - nb].t - samples[i0].t,
                yaw_deg: range
                    .clone()
                    .map(|k| (sign * (yaw[k] - yaw[i0])).to_degrees())
                    .collect(),
                pitch_deg: range
                    .clone()
                    .map(|k| (samples[k].euler_rad[1] - at0[1]).to_degrees())
                    .collect(),
                roll_deg: range
                    .map(|k| (sign * (samples[k].euler_rad[0] - at0[0])).to_degrees())
                    .collect(),
                commanded_deg: err.abs().to_degrees(),
            })
        })
        .collect()
}

/// The Fig. 5-13 signature of a mean trace (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Signature {
    /// Mean pitch over the turn, deg (> 0: nose up).
    pub pitch_during_turn_deg: f64,
    pub pitch_up: bool,
    /// Largest mean roll towards the turn centre, deg, and its time, ms.
    pub roll_peak_deg: f64,
    pub roll_peak_ms: f64,
    pub roll_towards_centre: bool,
    /// 10 % → 90 % of the roll peak, ms.
    pub roll_rise_ms: f64,
    /// 90 % → 10 % after the peak, ms (NaN when the roll has not decayed to
    /// 10 % within the window: then the decay is longer than the window).
    pub roll_decay_ms: f64,
    pub roll_decay_over_rise: f64,
}

/// Statistics of one amplitude class.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClassStats {
    pub lo_deg: f64,
    pub hi_deg: f64,
    pub count: usize,
    pub amplitude_deg: MeanCi,
    pub duration_ms: MeanCi,
    pub peak_yaw_rate_deg_s: MeanCi,
    /// Times of the mean trace relative to the start, ms.
    pub t_ms: Vec<f64>,
    pub mean_yaw_deg: Vec<f64>,
    pub mean_pitch_deg: Vec<f64>,
    pub mean_roll_deg: Vec<f64>,
    /// `None` for an empty class.
    pub signature: Option<Signature>,
}

/// All saccades of a set of flights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SaccadeStatistics {
    pub count: usize,
    /// Against Table 5-1 (`summary::compare_saccades`).
    pub table_5_1: SaccadeComparison,
    /// |heading change| over all saccades, deg.
    pub amplitude_deg: MeanCi,
    pub duration_ms: MeanCi,
    /// Least-squares slope of the peak yaw rate against the amplitude,
    /// (°/s) per degree (> 0: rising with amplitude).
    pub peak_rate_slope_deg_s_per_deg: f64,
    pub classes: Vec<ClassStats>,
}

fn crossing(v: &[f64], from: usize, level: f64, forward: bool) -> Option<f64> {
    // Fractional index where v crosses `level` going away from `from`.
    if forward {
        (from..v.len() - 1)
            .find(|&k| (v[k] - level) * (v[k + 1] - level) <= 0.0 && v[k] != v[k + 1])
            .map(|k| k as f64 + (level - v[k]) / (v[k + 1] - v[k]))
    } else {
        (1..=from)
            .rev()
            .find(|&k| (v[k] - level) * (v[k - 1] - level) <= 0.0 && v[k] != v[k - 1])
            .map(|k| k as f64 - (level - v[k]) / (v[k - 1] - v[k]))
    }
}

fn signature(t_ms: &[f64], pitch: &[f64], roll: &[f64], turn_ms: f64, dt_ms: f64) -> Signature {
    let turn: Vec<f64> = t_ms
        .iter()
        .zip(pitch)
        .filter(|(t, _)| **t >= 0.0 && **t <= turn_ms)
        .map(|(_, p)| *p)
        .collect();
    let pitch_during = turn.iter().sum::<f64>() / turn.len().max(1) as f64;
    let start = t_ms.partition_point(|t| *t < 0.0);
    let (ipk, peak) =
        roll.iter()
            .enumerate()
            .skip(start)
            .fold((start, f64::NEG_INFINITY), |a, (i, v)| {
                if *v > a.1 {
                    (i, *v)
                } else {
                    a
                }
            });
    let low = roll[start..].iter().copied().fold(f64::INFINITY, f64::min);
    let rise = match (
        crossing(roll, ipk, 0.1 * peak, false),
        crossing(roll, ipk, 0.9 * peak, false),
    ) {
        (Some(a), Some(b)) => (b - a) * dt_ms,
        _ => f64::NAN,
    };
    let decay = match (
        crossing(roll, ipk, 0.9 * peak, true),
        crossing(roll, ipk, 0.1 * peak, true),
    ) {
        (Some(a), Some(b)) => (b - a) * dt_ms,
        _ => f64::NAN,
    };
    Signature {
        pitch_during_turn_deg: pitch_during,
        pitch_up: pitch_during > 0.0,
        roll_peak_deg: peak,
        roll_peak_ms: t_ms[ipk],
        roll_towards_centre: peak > 0.0 && peak > -low,
        roll_rise_ms: rise,
        roll_decay_ms: decay,
        roll_decay_over_rise: decay / rise,
    }
}

fn mean_of(traces: &[&Trace], f: impl Fn(&Trace) -> &Vec<f64>) -> Vec<f64> {
    let n = traces.iter().map(|t| f(t).len()).min().unwrap_or(0);
    (0..n)
        .map(|k| traces.iter().map(|t| f(t)[k]).sum::<f64>() / traces.len() as f64)
        .collect()
}

/// Statistics of `traces` overall and per class of [`CLASSES_DEG`].
pub fn statistics(traces: &[Trace]) -> SaccadeStatistics {
    let list: Vec<Saccade> = traces.iter().map(|t| t.saccade).collect();
    let amp: Vec<f64> = traces.iter().map(Trace::amplitude_deg).collect();
    let dur: Vec<f64> = list.iter().map(|s| 1e3 * s.duration_s).collect();
    let rate: Vec<f64> = list
        .iter()
        .map(|s| s.peak_yaw_rate_rad_s.to_degrees())
        .collect();
    let n = amp.len() as f64;
    let (ma, mr) = (
        amp.iter().sum::<f64>() / n.max(1.0),
        rate.iter().sum::<f64>() / n.max(1.0),
    );
    let sxy: f64 = amp
        .iter()
        .zip(&rate)
        .map(|(a, r)| (a - ma) * (r - mr))
        .sum();
    let sxx: f64 = amp.iter().map(|a| (a - ma).powi(2)).sum();
    let classes = CLASSES_DEG
        .iter()
        .map(|&(lo, hi)| {
            let members: Vec<&Trace> = traces
                .iter()
                .filter(|t| (lo..=hi).contains(&t.amplitude_deg()))
                .collect();
            let pick = |f: &dyn Fn(&Trace) -> f64| members.iter().map(|t| f(t)).collect::<Vec<_>>();
            let duration = MeanCi::of(&pick(&|t| 1e3 * t.saccade.duration_s));
            let (t_ms, yaw, pitch, roll) = if members.is_empty() {
                (Vec::new(), Vec::new(), Vec::new(), Vec::new())
            } else {
                let yaw = mean_of(&members, |t| &t.yaw_deg);
                let dt_ms = 1e3 * members[0].dt_s;
                let t_ms = (0..yaw.len())
                    .map(|k| 1e3 * members[0].t0_s + k as f64 * dt_ms)
                    .collect();
                (
                    t_ms,
                    yaw,
                    mean_of(&members, |t| &t.pitch_deg),
                    mean_of(&members, |t| &t.roll_deg),
                )
            };
            let sig = (!members.is_empty())
                .then(|| signature(&t_ms, &pitch, &roll, duration.median, 1e3 * members[0].dt_s));
            ClassStats {
                lo_deg: lo,
                hi_deg: hi,
                count: members.len(),
                amplitude_deg: MeanCi::of(&pick(&|t| t.amplitude_deg())),
                duration_ms: duration,
                peak_yaw_rate_deg_s: MeanCi::of(&pick(&|t| {
                    t.saccade.peak_yaw_rate_rad_s.to_degrees()
                })),
                t_ms,
                mean_yaw_deg: yaw,
                mean_pitch_deg: pitch,
                mean_roll_deg: roll,
                signature: sig,
            }
        })
        .collect();
    SaccadeStatistics {
        count: list.len(),
        table_5_1: compare_saccades(&list),
        amplitude_deg: MeanCi::of(&amp),
        duration_ms: MeanCi::of(&dur),
        peak_rate_slope_deg_s_per_deg: if sxx > 0.0 { sxy / sxx } else { f64::NAN },
        classes,
    }
}

/// How much of its command a motor-program saccade turns: the measure of
/// Bender and Dickinson's finding at a fixed command (more haltere feedback,
/// smaller saccades). In closed loop the mean amplitude mixes this effect
/// with the commands the behaviour hands out, which the heading hold evens
/// out; the ratio to the command does not.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FeedbackEffect {
    /// Saccades that a program fired (commanded ≥ the trigger).
    pub count: usize,
    /// |heading change| / min(commanded, cap) per saccade.
    pub executed_over_commanded: MeanCi,
    /// |heading change| of the saccades commanded at or above the cap, deg
    /// (all of them were commanded the same turn).
    pub at_cap_amplitude_deg: MeanCi,
    /// The same, one value per saccade, deg.
    pub at_cap_amplitudes_deg: Vec<f64>,
}

/// Least-squares line `y = a + b x` through `points`: the slope `b` with its
/// 95 % interval (normal approximation, `b ± 1.96 s_b`,
/// `s_b² = Σr²/((n − 2) Σ(x − x̄)²)`). NaN for fewer than three points or
/// one x.
pub fn slope_ci(points: &[(f64, f64)]) -> (f64, [f64; 2]) {
    let n = points.len() as f64;
    if points.len() < 3 {
        return (f64::NAN, [f64::NAN; 2]);
    }
    let mx = points.iter().map(|p| p.0).sum::<f64>() / n;
    let my = points.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = points.iter().map(|p| (p.0 - mx).powi(2)).sum();
    if sxx <= 0.0 {
        return (f64::NAN, [f64::NAN; 2]);
    }
    let b = points.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum::<f64>() / sxx;
    let a = my - b * mx;
    let rss: f64 = points.iter().map(|p| (p.1 - a - b * p.0).powi(2)).sum();
    let sb = (rss / ((n - 2.0) * sxx)).sqrt();
    (b, [b - 1.96 * sb, b + 1.96 * sb])
}

/// [`FeedbackEffect`] of `traces` for a program with `trigger_deg` and
/// `cap_deg` (`MotorProgramParams::trigger_deg`, `max_amplitude_deg`).
pub fn feedback_effect(traces: &[Trace], trigger_deg: f64, cap_deg: f64) -> FeedbackEffect {
    let fired: Vec<&Trace> = traces
        .iter()
        .filter(|t| t.commanded_deg >= trigger_deg)
        .collect();
    let ratio: Vec<f64> = fired
        .iter()
        .map(|t| t.amplitude_deg() / t.commanded_deg.min(cap_deg))
        .collect();
    let at_cap: Vec<f64> = fired
        .iter()
        .filter(|t| t.commanded_deg >= cap_deg)
        .map(|t| t.amplitude_deg())
        .collect();
    FeedbackEffect {
        count: fired.len(),
        executed_over_commanded: MeanCi::of(&ratio),
        at_cap_amplitude_deg: MeanCi::of(&at_cap),
        at_cap_amplitudes_deg: at_cap,
    }
}

/// One flight of a saccade campaign, reduced.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SaccadeRun {
    pub arena_seed: u64,
    pub outcome: String,
    pub time_to_target_s: Option<f64>,
    pub saccades: usize,
    pub max_reversals_in_1_s: usize,
    pub dithers: bool,
}

/// Flights of `arenas` random arenas from `seed` with `config`: the runs
/// and every saccade's trace.
pub fn saccade_campaign(
    arenas: usize,
    seed: u64,
    generator: &GeneratorParams,
    config: &SimConfig,
    progress: &(dyn Fn() + Sync),
) -> Result<(Vec<SaccadeRun>, Vec<Trace>), SimError> {
    let cal = HaltereCalibration::compute(config)?;
    let out: Result<Vec<(SaccadeRun, Vec<Trace>)>, SimError> = (0..arenas as u64)
        .into_par_iter()
        .map(|i| {
            let scenario = Scenario::random(seed + i, generator);
            let flight = fly_with_calibration(&scenario, config, &cal)?;
            let s = flight.summary();
            let tr = traces(&flight.samples, &s.saccades.list);
            progress();
            Ok((
                SaccadeRun {
                    arena_seed: seed + i,
                    outcome: flight.outcome.label().to_owned(),
                    time_to_target_s: s.time_to_target_s,
                    saccades: s.saccades.count,
                    max_reversals_in_1_s: s.dithering.max_reversals_in_window,
                    dithers: s.dithering.dithers,
                },
                tr,
            ))
        })
        .collect();
    let (runs, traces): (Vec<_>, Vec<_>) = out?.into_iter().unzip();
    Ok((runs, traces.into_iter().flatten().collect()))
}

/// Success, time to target and dithering of a set of runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunStats {
    pub runs: usize,
    pub success: Proportion,
    pub time_to_target_s: MeanCi,
    pub dithering: Proportion,
}

pub fn run_stats(runs: &[SaccadeRun]) -> RunStats {
    let n = runs.len();
    RunStats {
        runs: n,
        success: Proportion::new(
            runs.iter()
                .filter(|r| r.outcome == "reached_target")
                .count(),
            n,
        ),
        time_to_target_s: MeanCi::of(
            &runs
                .iter()
                .map(|r| r.time_to_target_s.unwrap_or(f64::NAN))
                .collect::<Vec<_>>(),
        ),
        dithering: Proportion::new(runs.iter().filter(|r| r.dithers).count(), n),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_slope_of_a_known_line_and_its_interval() {
        // y = 2 − 0.5 x exactly: slope −0.5, zero-width interval.
        let exact: Vec<(f64, f64)> = (0..5)
            .map(|i| (f64::from(i), 2.0 - 0.5 * f64::from(i)))
            .collect();
        let (b, ci) = slope_ci(&exact);
        assert!((b + 0.5).abs() < 1e-12 && (ci[1] - ci[0]).abs() < 1e-9);
        // Residuals ±1 alternating at x = 0, 0, 1, 1: slope 0,
        // s_b² = 4 / (2 · 1) = 2.
        let noisy = [(0.0, 1.0), (0.0, -1.0), (1.0, 1.0), (1.0, -1.0)];
        let (b, ci) = slope_ci(&noisy);
        assert!(b.abs() < 1e-12);
        assert!((ci[1] - 1.96 * 2f64.sqrt()).abs() < 1e-12, "{ci:?}");
        assert!(slope_ci(&noisy[..2]).0.is_nan());
    }

    #[test]
    fn the_feedback_effect_counts_fired_saccades_and_the_capped_ones() {
        let trace = |amp: f64, cmd: f64| Trace {
            saccade: Saccade {
                start_s: 0.0,
                peak_yaw_rate_rad_s: 1.0,
                duration_s: 0.02,
                heading_change_rad: amp.to_radians(),
                peak_yaw_accel_rad_s2: 1.0,
            },
            dt_s: 1e-3,
            t0_s: -0.02,
            yaw_deg: Vec::new(),
            pitch_deg: Vec::new(),
            roll_deg: Vec::new(),
            commanded_deg: cmd,
        };
        // A wobble (command under the trigger), a 10° command turned 9°,
        // and two commands above the 45° cap turned 36° and 40.5°.
        let t = [
            trace(3.0, 2.0),
            trace(9.0, 10.0),
            trace(36.0, 60.0),
            trace(-40.5, 50.0),
        ];
        let e = feedback_effect(&t, 6.0, 45.0);
        assert_eq!(e.count, 3);
        assert_eq!(e.at_cap_amplitudes_deg.len(), 2);
        assert!((e.executed_over_commanded.mean - (0.9 + 0.8 + 0.9) / 3.0).abs() < 1e-12);
        assert!((e.at_cap_amplitude_deg.mean - 38.25).abs() < 1e-12);
    }

    #[test]
    fn the_signature_reads_rise_decay_and_signs_of_a_known_trace() {
        // Roll: linear rise 0 → 10° over 10 ms, then linear decay to 0 over
        // 50 ms; pitch +1° throughout. 10→90 % rise: 8 ms; 90→10 %: 40 ms.
        let t: Vec<f64> = (-20..=200).map(f64::from).collect();
        let roll: Vec<f64> = t
            .iter()
            .map(|&x| {
                if x < 0.0 {
                    0.0
                } else if x < 10.0 {
                    x
                } else {
                    (10.0 - (x - 10.0) / 5.0).max(0.0)
                }
            })
            .collect();
        let pitch = vec![1.0; t.len()];
        let s = signature(&t, &pitch, &roll, 25.0, 1.0);
        assert!(s.pitch_up && (s.pitch_during_turn_deg - 1.0).abs() < 1e-12);
        assert!(s.roll_towards_centre);
        assert!((s.roll_peak_deg - 10.0).abs() < 1e-12 && s.roll_peak_ms == 10.0);
        assert!((s.roll_rise_ms - 8.0).abs() < 1e-9, "{s:?}");
        assert!((s.roll_decay_ms - 40.0).abs() < 1e-9, "{s:?}");
        assert!((s.roll_decay_over_rise - 5.0).abs() < 1e-9);
        // Mirrored roll: away from the centre.
        let away: Vec<f64> = roll.iter().map(|r| -r).collect();
        assert!(!signature(&t, &pitch, &away, 25.0, 1.0).roll_towards_centre);
    }
}
