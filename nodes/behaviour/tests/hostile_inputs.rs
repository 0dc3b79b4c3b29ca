//! The behaviour stage's odometry input on decoded but absurd messages
//! (issue 12 §1): a clean 1 kHz odometry stream (a fly climbing and
//! turning from the start of the empty default arena), with hostile
//! odometry interleaved at random positions, each a copy of the next valid
//! sample with one field broken: a position component NaN, ±Inf, ±1e300 or
//! ±2e6 m (beyond `MAX_POSITION_M`); a linear velocity component NaN, ±Inf,
//! ±1e300 or ±1e4 m/s (beyond `MAX_SPEED_M_S`); an angular velocity
//! component NaN or ±Inf; an orientation component NaN, ±Inf or ±1e300, or
//! the zero quaternion; `header.stamp.nanosec` ≥ 10⁹; a stamp that repeats
//! the last valid one, steps back, or jumps hours ahead or back (at most 4
//! in a row, so a jump is never confirmed). Checked: nothing panics, every
//! hostile sample is refused, and the outputs (Twist, NavCommand) of the
//! valid samples are equal (`assert_eq!`) to those of a stage fed only the
//! valid ones.
//!
//! A stamp with `nanosec` ≥ 10⁹ was taken (`as_nanos` folds it into the
//! next seconds, within the reset gap): a bug, fixed in `BehaviourStage::step`.
//!
//! Not hostile here: a finite but huge angular velocity (the stage does not
//! read it and documents no limit), or a huge finite quaternion (it is
//! normalised).
//!
//! `PROPTEST_CASES` cases (default 256, about 0.1 s in the test profile); 10⁴ cases (3 s):
//! `PROPTEST_CASES=10000 cargo test -p behaviour --test hostile_inputs`.

use behaviour::stage::{BehaviourStage, BehaviourStageParams};
use behaviour::Scenario;
use haltere_msgs::{Header, Odometry, Point, Quaternion, Time, Vector3};
use nalgebra::{UnitQuaternion, Vector3 as V3};
use proptest::prelude::*;
use proptest::test_runner::Config;

const HOUR_NS: i64 = 3_600_000_000_000;
const GAP_NS: i64 = 1_000_000_000;

/// 0.2 s at 1 kHz: climbing at 0.5 m/s and turning at 1 rad/s from the start.
fn clean(scenario: &Scenario) -> Vec<Odometry> {
    (0..200)
        .map(|k| {
            let t = k as f64 * 1e-3;
            let p = scenario.start_ned() + V3::new(0.3 * t, 0.1 * t, -0.05 - 0.5 * t);
            let attitude = UnitQuaternion::from_euler_angles(0.0, 0.0, t);
            let mut m = Odometry {
                header: Header::new(Time::from_nanos(1_000_000 * k).unwrap(), "odom"),
                child_frame_id: "base_link".into(),
                ..Default::default()
            };
            m.pose.pose.position = Point::from_world_ned(&p);
            m.pose.pose.orientation = Quaternion::from_attitude_frd_ned(&attitude);
            m.twist.twist.linear = Vector3 {
                x: 0.3,
                y: 0.0,
                z: 0.5,
            };
            m.twist.twist.angular.z = 1.0;
            m
        })
        .collect()
}

/// One hostile kind, applied to a copy of the next valid sample.
#[derive(Debug, Clone)]
enum Hostile {
    Position(usize, f64),
    Linear(usize, f64),
    Angular(usize, f64),
    Orientation(usize, f64),
    ZeroQuaternion,
    Nanosec(u32),
    /// The last valid stamp again / minus d ns / plus d ns (hours).
    Repeat,
    StepBack(i64),
    Jump(i64),
}

fn values(extra: &[f64]) -> impl Strategy<Value = f64> {
    let mut v = vec![f64::NAN, f64::INFINITY, f64::NEG_INFINITY];
    v.extend_from_slice(extra);
    prop::sample::select(v)
}

fn hostile() -> impl Strategy<Value = Hostile> {
    prop_oneof![
        (0..3usize, values(&[1e300, -1e300, 2e6, -2e6])).prop_map(|(i, v)| Hostile::Position(i, v)),
        (0..3usize, values(&[1e300, -1e300, 1e4, -1e4])).prop_map(|(i, v)| Hostile::Linear(i, v)),
        (0..3usize, values(&[])).prop_map(|(i, v)| Hostile::Angular(i, v)),
        (0..4usize, values(&[1e300, -1e300])).prop_map(|(i, v)| Hostile::Orientation(i, v)),
        Just(Hostile::ZeroQuaternion),
        (1_000_000_000..=u32::MAX).prop_map(Hostile::Nanosec),
        Just(Hostile::Repeat),
        (1..=GAP_NS).prop_map(Hostile::StepBack),
        (GAP_NS + 1..=24 * HOUR_NS, any::<bool>()).prop_map(|(d, a)| Hostile::Jump(if a {
            d
        } else {
            -d
        })),
    ]
}

fn set(v: &mut [&mut f64], i: usize, x: f64) {
    *v[i] = x;
}

fn apply(h: &Hostile, next: &Odometry, last_ns: i64) -> Odometry {
    let mut m = next.clone();
    let stamp = |ns: i64| Time::from_nanos(ns).unwrap();
    let (pose, twist) = (&mut m.pose.pose, &mut m.twist.twist);
    let (p, q) = (&mut pose.position, &mut pose.orientation);
    let (l, a) = (&mut twist.linear, &mut twist.angular);
    match *h {
        Hostile::Position(i, x) => set(&mut [&mut p.x, &mut p.y, &mut p.z], i, x),
        Hostile::Linear(i, x) => set(&mut [&mut l.x, &mut l.y, &mut l.z], i, x),
        Hostile::Angular(i, x) => set(&mut [&mut a.x, &mut a.y, &mut a.z], i, x),
        Hostile::Orientation(i, x) => set(&mut [&mut q.x, &mut q.y, &mut q.z, &mut q.w], i, x),
        Hostile::ZeroQuaternion => {
            *q = Quaternion {
                x: 0.0,
                y: 0.0,
                z: 0.0,
                w: 0.0,
            }
        }
        Hostile::Nanosec(n) => m.header.stamp.nanosec = n,
        Hostile::Repeat => m.header.stamp = stamp(last_ns),
        Hostile::StepBack(d) => m.header.stamp = stamp(last_ns - d),
        Hostile::Jump(d) => m.header.stamp = stamp(last_ns + d),
    }
    m
}

#[test]
fn hostile_odometry_is_refused_and_changes_nothing() {
    let scenario = Scenario::empty_default();
    let good = clean(&scenario);
    let fresh = BehaviourStage::new(BehaviourStageParams::default(), scenario).unwrap();
    let mut reference = fresh.clone();
    let expected: Vec<_> = good.iter().map(|m| reference.step(m).unwrap()).collect();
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
        prop_assert_eq!(&stage.step(&good[0]).unwrap(), &expected[0]);
        for (k, bad) in plan.iter().enumerate() {
            let (last, next) = (&good[k], &good[k + 1]);
            for h in bad.iter().flatten() {
                let m = apply(h, next, last.header.stamp.as_nanos());
                prop_assert!(stage.step(&m).is_err(), "{:?} before sample {} taken", h, k + 1);
            }
            let out = stage.step(next).expect("a valid sample refused");
            prop_assert_eq!(&out, &expected[k + 1], "sample {}", k + 1);
        }
    });
}
