use behaviour::{GeneratorParams, Scenario};
use flight_sim::{fly, FeedbackMode, SimConfig};
fn main() {
    let seed: u64 = std::env::args().nth(1).map_or(1, |s| s.parse().unwrap());
    let sc = Scenario::random(seed, &GeneratorParams::default());
    for mode in FeedbackMode::ALL {
        let cfg = SimConfig {
            feedback: mode,
            ..Default::default()
        };
        let t0 = std::time::Instant::now();
        let f = fly(&sc, &cfg).unwrap();
        let el = t0.elapsed();
        let s = f.summary();
        println!(
            "{:8} {:?} t={:.2} wall={:.3}s maxw={:.1} minclr={:.3} err={:?} sacc={} {:?}",
            mode.name(),
            f.outcome,
            f.end_time_s,
            el.as_secs_f64(),
            s.max_body_rate_rad_s,
            s.min_obstacle_clearance_m,
            s.haltere_rate_error.relative,
            s.saccades.count,
            flight_sim::compare_saccades(&s.saccades.list)
        );
    }
}
