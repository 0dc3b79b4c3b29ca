//! Quick look at one random arena in the three feedback modes:
//! `cargo run --release -p flight_sim --example probe -- SEED`.
use behaviour::{GeneratorParams, Scenario};
use flight_sim::summary::rate_error;
use flight_sim::{fly, FeedbackMode, SimConfig};

fn main() {
    let seed: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let sc = Scenario::random(seed, &GeneratorParams::default());
    for mode in FeedbackMode::ALL {
        let cfg = SimConfig {
            feedback: mode,
            ..Default::default()
        };
        let t0 = std::time::Instant::now();
        let f = fly(&sc, &cfg).expect("valid scenario");
        let wall = t0.elapsed().as_secs_f64();
        let s = f.summary();
        let (e, d) = rate_error(&f, 0.1);
        println!(
            "{:8} {:14} t={:5.2} s wall={:.3} s max|w|={:4.1} clr={:.2} rel.err cycle {:.3?} dyn {:.3} held {:.3} saccades {}",
            mode.name(),
            f.outcome.label(),
            f.end_time_s,
            wall,
            s.max_body_rate_rad_s,
            s.min_obstacle_clearance_m,
            e.relative.as_array(),
            d.relative_vector_dynamic,
            d.held_relative_vector,
            s.saccades.count
        );
    }
}
