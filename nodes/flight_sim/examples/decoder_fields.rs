//! The Ch. 5 campaign's haltere rate error for each spike decoder and field
//! (docs/chapter5.md, "Why the printed decoder misses it"): 100 arenas
//! (seeds 1–100), haltere feedback, the cycle-aligned vector error over
//! |ω| > 50 °/s (`summary::rate_error`), mean over the flights, with the
//! per-axis means and the success count.
//!
//! `cargo run --release -p flight_sim --example decoder_fields [arenas]`

use behaviour::{GeneratorParams, Scenario};
use flight_sim::summary::rate_error;
use flight_sim::{fly_with_calibration, HaltereCalibration, SimConfig};
use rate_decoding::DecoderKind;
use rayon::prelude::*;

fn main() {
    let arenas: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(100);
    // (θmax rad, sensilla); the first row is the Ch. 5 preset.
    let fields = [
        (0.0125, 110),
        (0.0125, 11_000),
        (0.025, 110),
        (0.00625, 110),
    ];
    println!("| field thresholds | sensilla | decoder | rate error [95 %] | roll / pitch / yaw | success |");
    println!("|---|---|---|---|---|---|");
    for (i, (threshold_max, count)) in fields.into_iter().enumerate() {
        let kinds: &[DecoderKind] = if i == 0 {
            &[
                DecoderKind::Midstroke,
                DecoderKind::Campaniform,
                DecoderKind::Calibrated,
            ]
        } else {
            // The mid-stroke decoder reads θ: the field does not change it.
            &[DecoderKind::Campaniform, DecoderKind::Calibrated]
        };
        for &decoder in kinds {
            let mut cfg = SimConfig {
                decoder,
                ..SimConfig::default()
            };
            cfg.campaniform.threshold_max = threshold_max;
            cfg.campaniform.count = count;
            let cal = HaltereCalibration::compute(&cfg).expect("calibration");
            let runs: Vec<(bool, f64, [f64; 3])> = (1..=arenas)
                .into_par_iter()
                .map(|seed| {
                    let scenario = Scenario::random(seed, &GeneratorParams::default());
                    let f = fly_with_calibration(&scenario, &cfg, &cal).expect("flight");
                    let (_, d) = rate_error(&f, 0.1);
                    (
                        f.outcome.label() == "reached_target",
                        d.relative_vector_dynamic,
                        d.relative_dynamic.as_array(),
                    )
                })
                .collect();
            let n = runs.len() as f64;
            let mean = runs.iter().map(|r| r.1).sum::<f64>() / n;
            let sd = (runs.iter().map(|r| (r.1 - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
            let half = 1.96 * sd / n.sqrt();
            let axis = |k: usize| {
                let v: Vec<f64> = runs
                    .iter()
                    .map(|r| r.2[k])
                    .filter(|x| x.is_finite())
                    .collect();
                v.iter().sum::<f64>() / v.len().max(1) as f64
            };
            println!(
                "| (0, {:.2} mrad] | {count} | {} | {mean:.3} [{:.3}, {:.3}] | {:.2} / {:.2} / {:.2} | {}/{} |",
                threshold_max * 1e3,
                decoder.name(),
                mean - half,
                mean + half,
                axis(0),
                axis(1),
                axis(2),
                runs.iter().filter(|r| r.0).count(),
                runs.len()
            );
        }
    }
}
