//! The haltere rate error of Ch. 5 flights under each reasonable definition,
//! to set against the "< 10 % in general" of §5.4 (read off Fig. 5-6).
//!
//! `cargo run --release -p flight_sim --example rate_error_definitions [ARENAS] [FIRST_SEED]`
//!
//! Haltere-feedback flights of random arenas (default 10 from seed 1),
//! trajectory recorded at every plant step (2.5e-4 s). Definitions, all over
//! t ≥ 0.1 s:
//! * A: cycle-aligned (summary.json): each cycle's estimate against the true
//!   rate averaged over the same stroke cycle; RMS error / RMS truth, per
//!   axis and vector form;
//! * B: A restricted to cycles with |ω| > 50 °/s (vector; docs/chapter5.md);
//! * C: A with the truth window shifted by the lag τ ∈ [−5, +5] ms that
//!   minimises the vector error (does the estimate describe another window?);
//! * D: the held estimate the controller uses against the instantaneous
//!   rate, every plant step (delay included);
//! * E: A's RMS error divided by the flight's largest |ω| (error as a share
//!   of the plotted range, how a figure reads);
//! * F: per-cycle ‖ω̂ − ω̄‖ / ‖ω̄‖ over cycles with |ω| > 50 °/s: median, and
//!   the fraction of cycles below 10 %.

use behaviour::{GeneratorParams, Scenario};
use flight_sim::{fly_with_calibration, Flight, HaltereCalibration, SimConfig};

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// Mean true rate over `[a, b]` from the recorded samples (trapezoid,
/// linear interpolation at the ends); `None` outside the record.
fn truth_mean(f: &Flight, a: f64, b: f64) -> Option<[f64; 3]> {
    let s = &f.samples;
    if a < s[0].t || b > s[s.len() - 1].t {
        return None;
    }
    let at = |t: f64| -> [f64; 3] {
        let i = s.partition_point(|x| x.t < t).clamp(1, s.len() - 1);
        let (x0, x1) = (&s[i - 1], &s[i]);
        let u = ((t - x0.t) / (x1.t - x0.t)).clamp(0.0, 1.0);
        [0, 1, 2].map(|k| x0.rate_true_rad_s[k] * (1.0 - u) + x1.rate_true_rad_s[k] * u)
    };
    let n = 64;
    let h = (b - a) / n as f64;
    let mut acc = [0.0; 3];
    for j in 0..=n {
        let w = if j == 0 || j == n { 0.5 } else { 1.0 };
        let r = at(a + j as f64 * h);
        for k in 0..3 {
            acc[k] += w * r[k] * h;
        }
    }
    Some(acc.map(|v| v / (b - a)))
}

#[derive(Default)]
struct Acc {
    e: [f64; 3],
    t: [f64; 3],
    n: usize,
}

impl Acc {
    fn add(&mut self, est: [f64; 3], tru: [f64; 3]) {
        for k in 0..3 {
            self.e[k] += (est[k] - tru[k]).powi(2);
            self.t[k] += tru[k].powi(2);
        }
        self.n += 1;
    }
    fn rel(&self) -> [f64; 3] {
        [0, 1, 2].map(|k| (self.e[k] / self.t[k]).sqrt())
    }
    fn rel_vec(&self) -> f64 {
        (self.e.iter().sum::<f64>() / self.t.iter().sum::<f64>()).sqrt()
    }
    fn rms_vec(&self) -> f64 {
        (self.e.iter().sum::<f64>() / self.n.max(1) as f64).sqrt()
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let arenas: u64 = args.get(1).and_then(|a| a.parse().ok()).unwrap_or(10);
    let first: u64 = args.get(2).and_then(|a| a.parse().ok()).unwrap_or(1);
    let cfg = SimConfig {
        record_interval_s: 2.5e-4,
        ..Default::default()
    };
    let cal = HaltereCalibration::compute(&cfg).expect("calibration");
    let thr = 50f64.to_radians();
    let lags: Vec<f64> = (-20..=20).map(|i| i as f64 * 2.5e-4).collect();
    let (mut a, mut b, mut d) = (Acc::default(), Acc::default(), Acc::default());
    let mut c: Vec<Acc> = lags.iter().map(|_| Acc::default()).collect();
    let mut per_cycle = Vec::new();
    let mut wmax_sum = 0.0;
    let mut e_over_max = Vec::new();
    let mut cycles_per_s = Vec::new();
    for seed in first..first + arenas {
        let sc = Scenario::random(seed, &GeneratorParams::default());
        let f = fly_with_calibration(&sc, &cfg, &cal).expect("flight");
        let mut fa = Acc::default();
        let wmax = f
            .samples
            .iter()
            .map(|s| norm(s.rate_true_rad_s))
            .fold(0.0, f64::max);
        wmax_sum += wmax;
        let cyc: Vec<_> = f.cycles.iter().filter(|x| x.t_end_s >= 0.1).collect();
        cycles_per_s.push(f.cycles.len() as f64 / f.end_time_s);
        for x in &cyc {
            a.add(x.estimate_rad_s, x.truth_mean_rad_s);
            fa.add(x.estimate_rad_s, x.truth_mean_rad_s);
            let wn = norm(x.truth_mean_rad_s);
            if wn > thr {
                b.add(x.estimate_rad_s, x.truth_mean_rad_s);
                let e = [0, 1, 2].map(|k| x.estimate_rad_s[k] - x.truth_mean_rad_s[k]);
                per_cycle.push(norm(e) / wn);
            }
            let t0 = x.t_end_s - 1.0 / cfg.haltere.beat_freq_hz;
            for (acc, lag) in c.iter_mut().zip(&lags) {
                if let Some(m) = truth_mean(&f, t0 - lag, x.t_end_s - lag) {
                    acc.add(x.estimate_rad_s, m);
                }
            }
        }
        e_over_max.push(fa.rms_vec() / wmax);
        for s in f.samples.iter().filter(|s| s.t >= 0.1) {
            if s.rate_haltere_rad_s.iter().all(|v| v.is_finite()) {
                d.add(s.rate_haltere_rad_s, s.rate_true_rad_s);
            }
        }
        eprintln!(
            "seed {seed}: {} after {:.2} s, {} cycles ({:.1}/s), max |ω| {wmax:.1} rad/s",
            f.outcome.label(),
            f.end_time_s,
            f.cycles.len(),
            f.cycles.len() as f64 / f.end_time_s
        );
    }
    let (ibest, best) = c
        .iter()
        .enumerate()
        .min_by(|x, y| x.1.rel_vec().total_cmp(&y.1.rel_vec()))
        .expect("lags");
    per_cycle.sort_by(f64::total_cmp);
    let median = per_cycle[per_cycle.len() / 2];
    let below = per_cycle.iter().filter(|v| **v < 0.1).count() as f64 / per_cycle.len() as f64;
    let r = a.rel();
    println!(
        "{arenas} arenas from seed {first}, haltere feedback; {:.1} cycles/s (beat {} Hz)",
        cycles_per_s.iter().sum::<f64>() / cycles_per_s.len() as f64,
        cfg.haltere.beat_freq_hz
    );
    println!(
        "A cycle-aligned, all cycles: roll {:.3} pitch {:.3} yaw {:.3}, vector {:.3} ({} cycles)",
        r[0],
        r[1],
        r[2],
        a.rel_vec(),
        a.n
    );
    println!(
        "B cycle-aligned, |ω| > 50 °/s: vector {:.3} ({} cycles)",
        b.rel_vec(),
        b.n
    );
    println!(
        "C best truth-window lag {:+.2} ms: vector {:.3} (lag 0: {:.3})",
        1e3 * lags[ibest],
        best.rel_vec(),
        c[lags.len() / 2].rel_vec()
    );
    let rd = d.rel();
    println!(
        "D held vs instantaneous: roll {:.3} pitch {:.3} yaw {:.3}, vector {:.3}",
        rd[0],
        rd[1],
        rd[2],
        d.rel_vec()
    );
    println!(
        "E RMS error / max |ω| per flight: mean {:.3} (mean max |ω| {:.1} rad/s)",
        e_over_max.iter().sum::<f64>() / e_over_max.len() as f64,
        wmax_sum / arenas as f64
    );
    println!(
        "F per-cycle relative error, |ω| > 50 °/s: median {median:.3}, {:.0} % of cycles below 10 %",
        100.0 * below
    );
}
