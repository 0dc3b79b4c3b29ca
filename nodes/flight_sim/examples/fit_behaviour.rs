//! The fit of the behaviour gains that the dissertation leaves free, and
//! the look at the dithering that motivated it (docs/chapter5.md, "Saccades
//! and behaviour beyond the dissertation").
//!
//! ```text
//! cargo run --release -p flight_sim --example fit_behaviour -- diagnose SEED [preset]
//! cargo run --release -p flight_sim --example fit_behaviour -- grid ARENAS FIRST_SEED
//! cargo run --release -p flight_sim --example fit_behaviour -- refine ARENAS FIRST_SEED
//! cargo run --release -p flight_sim --example fit_behaviour -- search CANDIDATES ARENAS FIRST_SEED
//! cargo run --release -p flight_sim --example fit_behaviour -- eval ARENAS FIRST_SEED
//! ```
//!
//! * `diagnose`: one flight (haltere feedback, implicit saccades) with the
//!   preset `first-guess` (the gains before the fit) or the defaults: its
//!   yaw reversals and, around each, the heading command, Σσ_obs, speed and
//!   bank-to-turn.
//! * `grid`: every candidate of the grid below on the training arenas
//!   (haltere feedback, implicit saccades): success, time to target and
//!   dithering, the objective `J = 10 (1 − success) + 5 dithering + 0.1 T̄`
//!   (T̄ the mean time to target, s), and a bootstrap over the arenas
//!   (200 resamples) of which candidate minimises `J`.
//! * `search`: random candidates (fixed seed) in G1 ∈ [0.8, 2.5],
//!   K_threshold ∈ [2, 6] /s, G_obs ∈ [1, 3] s and the avoidance hold
//!   ∈ [0, 0.4] s, each flown on the training arenas with both saccade
//!   modes (the same gains serve both); the objective is the sum of `J`
//!   over the two modes, with the bootstrap as in `grid`.
//! * `eval`: the defaults and the `first-guess` preset on held-out arenas,
//!   with implicit and motor-program saccades.

use behaviour::{BehaviourParams, GeneratorParams, Scenario};
use flight_control::{SaccadeMode, SaccadeParams};
use flight_sim::campaign::{MeanCi, Proportion};
use flight_sim::saccade_stats::{run_stats, saccade_campaign, statistics};
use flight_sim::summary::{Dithering, SaccadeDetector};
use flight_sim::{fly_with_calibration, HaltereCalibration, SimConfig};
use rayon::prelude::*;

/// One candidate: behaviour gains and the avoidance hold of the controller.
#[derive(Debug, Clone, Copy)]
struct Candidate {
    behaviour: BehaviourParams,
    hold_time_s: f64,
}

fn config(c: &Candidate, mode: SaccadeMode) -> SimConfig {
    SimConfig {
        behaviour: c.behaviour,
        saccade: SaccadeParams {
            hold_time_s: c.hold_time_s,
            ..SaccadeParams::default()
        },
        saccades: mode,
        ..SimConfig::default()
    }
}

fn first_guess() -> Candidate {
    Candidate {
        behaviour: BehaviourParams::first_guess(),
        hold_time_s: 0.25,
    }
}

fn defaults() -> Candidate {
    Candidate {
        behaviour: BehaviourParams::default(),
        hold_time_s: SaccadeParams::default().hold_time_s,
    }
}

/// Per arena: reached, dithers, time to target (NaN if not reached).
fn per_arena(c: &Candidate, arenas: usize, seed: u64, mode: SaccadeMode) -> Vec<(bool, bool, f64)> {
    let cfg = config(c, mode);
    let cal = HaltereCalibration::compute(&cfg).expect("calibration");
    (0..arenas as u64)
        .into_par_iter()
        .map(|i| {
            let sc = Scenario::random(seed + i, &GeneratorParams::default());
            let f = fly_with_calibration(&sc, &cfg, &cal).expect("flight");
            let s = f.summary();
            (
                s.reached_target,
                s.dithering.dithers,
                s.time_to_target_s.unwrap_or(f64::NAN),
            )
        })
        .collect()
}

fn objective(rows: &[(bool, bool, f64)], idx: &[usize]) -> f64 {
    let n = idx.len() as f64;
    let succ = idx.iter().filter(|&&i| rows[i].0).count() as f64 / n;
    let dith = idx.iter().filter(|&&i| rows[i].1).count() as f64 / n;
    let times: Vec<f64> = idx
        .iter()
        .map(|&i| rows[i].2)
        .filter(|t| t.is_finite())
        .collect();
    let t = times.iter().sum::<f64>() / times.len().max(1) as f64;
    10.0 * (1.0 - succ) + 5.0 * dith + 0.1 * t
}

/// The coarse grid (`grid`) and its refinement around the best of it (`refine`).
fn grid(refine: bool) -> Vec<(String, Candidate)> {
    let (g1s, ks, gobss): (&[f64], &[f64], &[f64]) = if refine {
        (&[1.0, 1.5], &[2.5, 3.5], &[1.5, 2.0, 3.0])
    } else {
        (&[0.5, 1.0, 2.0], &[1.0, 1.5, 2.5], &[1.0, 2.0, 4.0])
    };
    let mut out = Vec::new();
    for &g1 in g1s {
        for &k in ks {
            for &gobs in gobss {
                let mut b = BehaviourParams::first_guess();
                b.g1 = g1;
                b.obstacle_threshold_per_s = k;
                b.g_obs_s = gobs;
                out.push((
                    format!("G1={g1} K_thr={k} G_obs={gobs} hold=0.25"),
                    Candidate {
                        behaviour: b,
                        hold_time_s: 0.25,
                    },
                ));
            }
        }
    }
    out
}

type Rows = Vec<(String, f64, Vec<(bool, bool, f64)>)>;

/// xorshift64 with a fixed seed (the fit is reproducible).
fn xorshift(mut state: u64) -> impl FnMut() -> u64 {
    move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    }
}

/// `n` random candidates flown with both saccade modes; rows hold the
/// implicit flights then the motor-program flights of each candidate.
fn search(n: usize, arenas: usize, seed: u64) -> Rows {
    let mut next = xorshift(0xD1B5_4A32_D192_ED03);
    let mut uniform =
        |lo: f64, hi: f64| lo + (hi - lo) * (next() >> 11) as f64 / (1u64 << 53) as f64;
    let mut rows = Vec::new();
    for k in 0..n {
        let mut b = BehaviourParams::default();
        let c = if k == 0 {
            defaults()
        } else {
            b.g1 = uniform(0.8, 2.5);
            b.obstacle_threshold_per_s = uniform(2.0, 6.0);
            b.g_obs_s = uniform(1.0, 3.0);
            Candidate {
                behaviour: b,
                hold_time_s: uniform(0.0, 0.4),
            }
        };
        let mut r = per_arena(&c, arenas, seed, SaccadeMode::Implicit);
        r.extend(per_arena(&c, arenas, seed, SaccadeMode::MotorProgram));
        let all: Vec<usize> = (0..r.len()).collect();
        let j = modes_j(&r, &all, arenas);
        let name = format!(
            "G1={:.2} K_thr={:.2} G_obs={:.2} hold={:.2}",
            c.behaviour.g1,
            c.behaviour.obstacle_threshold_per_s,
            c.behaviour.g_obs_s,
            c.hold_time_s
        );
        let dith = r.iter().filter(|x| x.1).count();
        let succ = r.iter().filter(|x| x.0).count();
        println!(
            "{k:3} {name:44} J {j:6.3}  success {succ}/{}  dithering {dith}/{}",
            r.len(),
            r.len()
        );
        rows.push((name, j, r));
    }
    rows
}

/// The best ten by `J`, with a bootstrap over the arenas (200 resamples) of
/// which candidate minimises it.
fn report(rows: &Rows, arenas: usize) {
    // Bootstrap of the arg-min over the arenas (xorshift64, fixed seed).
    let mut next = xorshift(0x9E37_79B9_7F4A_7C15);
    let mut wins = vec![0usize; rows.len()];
    for _ in 0..200 {
        let picks: Vec<usize> = (0..arenas)
            .map(|_| (next() % arenas as u64) as usize)
            .collect();
        // The same arenas in every mode a row holds.
        let modes = rows[0].2.len() / arenas;
        let idx: Vec<usize> = (0..modes)
            .flat_map(|m| picks.iter().map(move |i| m * arenas + i))
            .collect();
        let best = rows
            .iter()
            .enumerate()
            .map(|(k, (_, _, r))| (k, modes_j(r, &idx, arenas)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .expect("candidates")
            .0;
        wins[best] += 1;
    }
    let mut order: Vec<usize> = (0..rows.len()).collect();
    order.sort_by(|&a, &b| rows[a].1.total_cmp(&rows[b].1));
    println!("\nbest ten by J (bootstrap: share of 200 resamples in which it is the best):");
    for &k in order.iter().take(10) {
        let (name, j, r) = &rows[k];
        let s = Proportion::new(r.iter().filter(|x| x.0).count(), r.len());
        let d = Proportion::new(r.iter().filter(|x| x.1).count(), r.len());
        println!(
            "{name:40}  J {j:6.3}  success {:.3} [{:.3}, {:.3}]  dithering {:.3} [{:.3}, {:.3}]  bootstrap {:.2}",
            s.rate, s.ci95[0], s.ci95[1], d.rate, d.ci95[0], d.ci95[1],
            wins[k] as f64 / 200.0
        );
    }
}

/// `J` summed over the saccade modes a row holds.
fn modes_j(r: &[(bool, bool, f64)], idx: &[usize], arenas: usize) -> f64 {
    let modes = r.len() / arenas;
    (0..modes)
        .map(|m| {
            let sub: Vec<usize> = idx.iter().copied().filter(|i| i / arenas == m).collect();
            objective(r, &sub)
        })
        .sum()
}

fn diagnose(seed: u64, c: &Candidate) {
    let cfg = config(c, SaccadeMode::Implicit);
    let cal = HaltereCalibration::compute(&cfg).expect("calibration");
    let sc = Scenario::random(seed, &GeneratorParams::default());
    let f = fly_with_calibration(&sc, &cfg, &cal).expect("flight");
    let d = Dithering::of(&f.samples);
    println!(
        "seed {seed}: {} after {:.2} s; {} reversals, at most {} in 1 s, span {:?}",
        f.outcome.label(),
        f.end_time_s,
        d.reversals,
        d.max_reversals_in_window,
        d.dithering_span_s
    );
    let sac = SaccadeDetector::default().detect(&f.samples);
    println!("{} saccades", sac.len());
    for r in d.reversal_times_s.iter().take(12) {
        println!("reversal at {r:.3} s:");
        for s in f
            .samples
            .iter()
            .filter(|s| (s.t - r).abs() <= 0.08 && ((s.t * 1e3).round() as i64) % 20 == 0)
        {
            let v = s.vel_ned_m_s;
            println!(
                "  t {:.3}  yaw {:7.1}°  cmd {:7.1}°  Σσ_obs {:.2}  speed {:.2} m/s  course {:7.1}°  clearance {:.2} m  bank {}",
                s.t,
                s.euler_rad[2].to_degrees(),
                s.heading_cmd_rad.to_degrees(),
                s.sigma_obs,
                v[0].hypot(v[1]),
                v[1].atan2(v[0]).to_degrees(),
                s.clearance_m,
                u8::from(s.bank_to_turn)
            );
        }
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let cmd = args.first().map_or("eval", String::as_str);
    let num = |i: usize, d: u64| args.get(i).map_or(Ok(d), |a| a.parse::<u64>());
    match cmd {
        "diagnose" => {
            let c = if args.get(2).map(String::as_str) == Some("defaults") {
                defaults()
            } else {
                first_guess()
            };
            diagnose(num(1, 1)?, &c);
        }
        "grid" | "refine" => {
            let (arenas, seed) = (num(1, 40)? as usize, num(2, 1001)?);
            let cands = grid(cmd == "refine");
            let mut rows = Vec::new();
            for (name, c) in &cands {
                let r = per_arena(c, arenas, seed, SaccadeMode::Implicit);
                let all: Vec<usize> = (0..r.len()).collect();
                let j = objective(&r, &all);
                let succ = r.iter().filter(|x| x.0).count();
                let dith = r.iter().filter(|x| x.1).count();
                let t = MeanCi::of(&r.iter().map(|x| x.2).collect::<Vec<_>>());
                println!(
                    "{name:40}  J {j:6.3}  success {succ}/{arenas}  dithering {dith}/{arenas}  T {:.2} s",
                    t.mean
                );
                rows.push((name.clone(), j, r));
            }
            report(&rows, arenas);
        }
        "search" => {
            let (n, arenas, seed) = (num(1, 60)? as usize, num(2, 40)? as usize, num(3, 1001)?);
            let rows = search(n, arenas, seed);
            report(&rows, arenas);
        }
        _ => {
            let (arenas, seed) = (num(1, 120)? as usize, num(2, 2001)?);
            // EVAL_ONLY=motor-program|implicit restricts the saccade modes.
            let only = std::env::var("EVAL_ONLY").ok();
            for (label, c) in [("defaults", defaults()), ("first-guess", first_guess())] {
                for mode in [SaccadeMode::Implicit, SaccadeMode::MotorProgram] {
                    if only.as_deref().is_some_and(|o| o != mode.name()) {
                        continue;
                    }
                    let cfg = config(&c, mode);
                    let (runs, traces) =
                        saccade_campaign(arenas, seed, &GeneratorParams::default(), &cfg, &|| {})?;
                    let r = run_stats(&runs);
                    let st = statistics(&traces);
                    let no_dither = Proportion::new(r.runs - r.dithering.count, r.runs);
                    println!(
                        "{label:12} {:14} success {:.3} [{:.3}, {:.3}]  no dithering {:.3} [{:.3}, {:.3}]  T {:.2} s [{:.2}, {:.2}]  saccades {}  median duration {:.1} ms  < 50°: {:.3}",
                        mode.name(),
                        r.success.rate,
                        r.success.ci95[0],
                        r.success.ci95[1],
                        no_dither.rate,
                        no_dither.ci95[0],
                        no_dither.ci95[1],
                        r.time_to_target_s.mean,
                        r.time_to_target_s.ci95[0],
                        r.time_to_target_s.ci95[1],
                        st.count,
                        st.table_5_1.median_duration_ms,
                        st.table_5_1.fraction_angle_below_50_deg,
                    );
                }
            }
        }
    }
    Ok(())
}
