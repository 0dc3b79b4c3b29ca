//! The sensing stage's Imu input on decoded but absurd messages (issue 12
//! §1): a clean 1 kHz Imu stream with hostile Imus interleaved at random
//! positions, each a copy of the next valid sample with one field broken:
//! an angular velocity component NaN, ±Inf, ±1e300 or ±2e4 rad/s (beyond
//! `MAX_BODY_RATE_RAD_S`), `header.stamp.nanosec` ≥ 10⁹, or a stamp that
//! repeats the last valid one, steps back, or jumps hours ahead or back (at
//! most 4 in a row, so a jump is never confirmed). Checked: nothing panics,
//! every hostile sample is refused, and the outputs of the valid samples are
//! equal (`assert_eq!` on `SensingOutput`) to those of a stage fed only the
//! valid ones.
//!
//! Not hostile here: a non-finite `linear_acceleration`, which is documented
//! as reported ("not provided" in the afferents), not refused
//! (`haltere_msgs::validate::check_imu_rates`).
//!
//! `PROPTEST_CASES` cases (default 256, about 0.2 s in the test profile); 10⁴ cases (7 s):
//! `PROPTEST_CASES=10000 cargo test -p haltere_sensing --test hostile_inputs`.

use haltere_msgs::{Header, Imu, Time, Vector3};
use haltere_sensing::stage::{SensingOutput, SensingParams, SensingStage};
use proptest::prelude::*;
use proptest::test_runner::Config;

const HOUR_NS: i64 = 3_600_000_000_000;
/// `stream.reset_gap` (1 s by default): a step back of at most this is a
/// repeat, a jump beyond it a candidate new base.
const GAP_NS: i64 = 1_000_000_000;

/// 0.1 s of time-varying FLU rates at 1 kHz (as in the decoding tests).
fn clean() -> Vec<Imu> {
    (0..=100)
        .map(|k| {
            let t = k as f64 * 1e-3;
            Imu {
                header: Header::new(Time::from_nanos(k * 1_000_000).unwrap(), "base_link"),
                angular_velocity: Vector3 {
                    x: 1.2 * (9.0 * t).sin(),
                    y: -0.8 + 0.5 * (14.0 * t).cos(),
                    z: 0.9 * (6.0 * t).sin() + 0.3,
                },
                ..Default::default()
            }
        })
        .collect()
}

/// One hostile kind, applied to a copy of the next valid sample.
#[derive(Debug, Clone)]
enum Hostile {
    /// `angular_velocity[axis] = value`.
    Rate(usize, f64),
    /// `header.stamp.nanosec` ≥ 10⁹.
    Nanosec(u32),
    /// The last valid stamp again.
    Repeat,
    /// The last valid stamp minus 1 ns ..= the reset gap.
    StepBack(i64),
    /// The last valid stamp ± this many ns (hours).
    Jump(i64),
}

fn absurd() -> impl Strategy<Value = f64> {
    prop::sample::select(vec![
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
        1e300,
        -1e300,
        2e4,
        -2e4,
    ])
}

fn hostile() -> impl Strategy<Value = Hostile> {
    prop_oneof![
        (0..3usize, absurd()).prop_map(|(a, v)| Hostile::Rate(a, v)),
        (1_000_000_000..=u32::MAX).prop_map(Hostile::Nanosec),
        Just(Hostile::Repeat),
        (1..=GAP_NS).prop_map(Hostile::StepBack),
        (1..=24 * HOUR_NS, any::<bool>()).prop_map(|(d, ahead)| Hostile::Jump(if ahead {
            d.max(GAP_NS + 1)
        } else {
            -d.max(GAP_NS + 1)
        })),
    ]
}

fn apply(h: &Hostile, next: &Imu, last_ns: i64) -> Imu {
    let mut m = next.clone();
    let stamp = |ns: i64| Time::from_nanos(ns).unwrap();
    match *h {
        Hostile::Rate(0, v) => m.angular_velocity.x = v,
        Hostile::Rate(1, v) => m.angular_velocity.y = v,
        Hostile::Rate(_, v) => m.angular_velocity.z = v,
        Hostile::Nanosec(n) => m.header.stamp.nanosec = n,
        Hostile::Repeat => m.header.stamp = stamp(last_ns),
        Hostile::StepBack(d) => m.header.stamp = stamp(last_ns - d),
        Hostile::Jump(d) => m.header.stamp = stamp(last_ns + d),
    }
    m
}

fn run(stage: &mut SensingStage, m: &Imu) -> SensingOutput {
    stage.push(m).expect("a valid sample refused")
}

#[test]
fn hostile_imus_are_refused_and_change_nothing() {
    let good = clean();
    let mut reference = SensingStage::new(SensingParams::default()).unwrap();
    let expected: Vec<_> = good.iter().map(|m| run(&mut reference, m)).collect();
    assert!(expected.iter().map(|o| o.afferents.len()).sum::<usize>() > 10);
    let fresh = SensingStage::new(SensingParams::default()).unwrap();
    // Per valid sample after the first: up to 4 hostile ones before it.
    let plan = prop::collection::vec(
        prop::option::weighted(0.3, prop::collection::vec(hostile(), 1..=4)),
        good.len() - 1,
    );
    let config = Config {
        failure_persistence: None,
        ..Config::default()
    };
    proptest!(config, |(plan in plan)| {
        let mut stage = fresh.clone();
        prop_assert_eq!(&run(&mut stage, &good[0]), &expected[0]);
        for (k, bad) in plan.iter().enumerate() {
            let (last, next) = (&good[k], &good[k + 1]);
            for h in bad.iter().flatten() {
                let m = apply(h, next, last.header.stamp.as_nanos());
                prop_assert!(stage.push(&m).is_err(), "{:?} before sample {} taken", h, k + 1);
            }
            prop_assert_eq!(&run(&mut stage, next), &expected[k + 1], "sample {}", k + 1);
        }
    });
}
