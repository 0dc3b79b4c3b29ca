//! The control stage's inputs on decoded but absurd messages (issue 12
//! §1): a clean 1 kHz stream (per tick: rate Imu, NavCommand, Twist,
//! odometry, then a control step), with hostile inputs interleaved at
//! random positions, each a copy of that tick's valid message with one
//! field broken:
//! * odometry: a position component NaN, ±Inf, ±1e300 or ±2e6 m (beyond
//!   `MAX_POSITION_M`), a linear or angular velocity component NaN or ±Inf,
//!   an orientation component NaN, ±Inf or ±1e300, the zero quaternion;
//! * NavCommand: a direction component NaN, ±Inf or ±1e300 (documented "a
//!   unit vector or zero"), `sigma_obs` or `target_range` NaN or ±Inf;
//! * rate Imu: an angular velocity component NaN, ±Inf, ±1e300 or ±2e4
//!   rad/s (beyond `MAX_RATE_RAD_S`);
//! * Twist: a linear or angular component NaN or ±Inf;
//! * the stamped three: `header.stamp.nanosec` ≥ 10⁹, or a stamp that
//!   repeats the input's last valid one, steps back, or jumps hours ahead or
//!   back (at most 4 in a row, so a jump is never confirmed).
//!
//! Checked: nothing panics, every hostile input is refused, and the output
//! of every step (WrenchStamped, ControlDebug) is equal to that of a stage
//! fed only the valid inputs (compared as `Debug` text, i.e. bit for bit:
//! the debug's NaN "no rate feedback" is unequal to itself).
//!
//! Bugs found and fixed in `flight_control::stage`: a stamp with
//! `nanosec` ≥ 10⁹ was taken on all three stamped inputs (`as_nanos` folds
//! it into the next second, within the reset gap); a rate of 1e300 rad/s
//! and a NavCommand direction of 1e300 were taken (only finiteness was
//! checked).
//!
//! Not hostile here (finite, no documented limit, taken by design): a huge
//! Twist, `sigma_obs` or `target_range`, odometry velocities (not read), or
//! a huge finite quaternion (normalised).
//!
//! `PROPTEST_CASES` cases (default 256, about 0.2 s in the test profile); 10⁴ cases (7 s):
//! `PROPTEST_CASES=10000 cargo test -p flight_control --test hostile_inputs`.

use flight_control::stage::{ControlStage, ControlStageParams, InputRejected};
use haltere_msgs::{Header, Imu, NavCommand, Odometry, Point, Quaternion, Time, Twist, Vector3};
use nalgebra::{UnitQuaternion, Vector3 as V3};
use proptest::prelude::*;
use proptest::test_runner::Config;

const HOUR_NS: i64 = 3_600_000_000_000;
const GAP_NS: i64 = 1_000_000_000;
const TICKS: i64 = 150;

/// The valid inputs of one tick.
#[derive(Debug, Clone)]
struct Tick {
    rate: Imu,
    nav: NavCommand,
    twist: Twist,
    odom: Odometry,
}

fn v(x: f64, y: f64, z: f64) -> Vector3 {
    Vector3 { x, y, z }
}

/// 0.15 s at 1 kHz: hovering, turning slowly, towards a turning direction.
fn clean() -> Vec<Tick> {
    (0..TICKS)
        .map(|k| {
            let t = k as f64 * 1e-3;
            let header = |frame| Header::new(Time::from_nanos(1_000_000 * k).unwrap(), frame);
            let mut odom = Odometry {
                header: header("odom"),
                child_frame_id: "base_link".into(),
                ..Default::default()
            };
            odom.pose.pose.position = Point::from_world_ned(&V3::new(0.1 * t, 0.0, -0.2));
            odom.pose.pose.orientation = Quaternion::from_attitude_frd_ned(
                &UnitQuaternion::from_euler_angles(0.01 * t, 0.0, 0.3 * t),
            );
            odom.twist.twist.linear = v(0.1, 0.0, 0.0);
            let rate = Imu {
                header: header("base_link"),
                angular_velocity: v(0.2 * (20.0 * t).sin(), 0.1, 0.3),
                ..Default::default()
            };
            let nav = NavCommand {
                header: header("odom"),
                direction: v((2.0 * t).cos(), (2.0 * t).sin(), 0.0),
                sigma_obs: 0.1,
                target_range: 5.0,
                active: k >= 20,
            };
            let twist = Twist {
                linear: v(0.3, 0.0, 0.1),
                angular: v(0.0, 0.0, 0.2),
            };
            Tick {
                rate,
                nav,
                twist,
                odom,
            }
        })
        .collect()
}

/// A broken stamp: `nanosec` ≥ 10⁹, or relative to the input's last valid
/// stamp: repeated, d ns back, d ns ahead or back (hours).
#[derive(Debug, Clone, Copy)]
enum Stamp {
    Nanosec(u32),
    Repeat,
    Back(i64),
    Jump(i64),
}

#[derive(Debug, Clone, Copy)]
enum Hostile {
    Position(usize, f64),
    OdomLinear(usize, f64),
    OdomAngular(usize, f64),
    Orientation(usize, f64),
    ZeroQuaternion,
    OdomStamp(Stamp),
    Direction(usize, f64),
    SigmaObs(f64),
    TargetRange(f64),
    NavStamp(Stamp),
    Rate(usize, f64),
    RateStamp(Stamp),
    TwistLinear(usize, f64),
    TwistAngular(usize, f64),
}

fn values(extra: &[f64]) -> impl Strategy<Value = f64> {
    let mut v = vec![f64::NAN, f64::INFINITY, f64::NEG_INFINITY];
    v.extend_from_slice(extra);
    prop::sample::select(v)
}

fn stamp() -> impl Strategy<Value = Stamp> {
    prop_oneof![
        (1_000_000_000..=u32::MAX).prop_map(Stamp::Nanosec),
        Just(Stamp::Repeat),
        (1..=GAP_NS).prop_map(Stamp::Back),
        (GAP_NS + 1..=24 * HOUR_NS, any::<bool>()).prop_map(|(d, a)| Stamp::Jump(if a {
            d
        } else {
            -d
        })),
    ]
}

fn hostile() -> impl Strategy<Value = Hostile> {
    let huge = [1e300, -1e300];
    prop_oneof![
        (0..3usize, values(&[1e300, -1e300, 2e6, -2e6])).prop_map(|(i, x)| Hostile::Position(i, x)),
        (0..3usize, values(&[])).prop_map(|(i, x)| Hostile::OdomLinear(i, x)),
        (0..3usize, values(&[])).prop_map(|(i, x)| Hostile::OdomAngular(i, x)),
        (0..4usize, values(&huge)).prop_map(|(i, x)| Hostile::Orientation(i, x)),
        Just(Hostile::ZeroQuaternion),
        stamp().prop_map(Hostile::OdomStamp),
        (0..3usize, values(&huge)).prop_map(|(i, x)| Hostile::Direction(i, x)),
        values(&[]).prop_map(Hostile::SigmaObs),
        values(&[]).prop_map(Hostile::TargetRange),
        stamp().prop_map(Hostile::NavStamp),
        (0..3usize, values(&[1e300, -1e300, 2e4, -2e4])).prop_map(|(i, x)| Hostile::Rate(i, x)),
        stamp().prop_map(Hostile::RateStamp),
        (0..3usize, values(&[])).prop_map(|(i, x)| Hostile::TwistLinear(i, x)),
        (0..3usize, values(&[])).prop_map(|(i, x)| Hostile::TwistAngular(i, x)),
    ]
}

fn set(v: &mut Vector3, i: usize, x: f64) {
    *[&mut v.x, &mut v.y, &mut v.z][i] = x;
}

fn restamp(t: &mut Time, s: Stamp, last: Time) {
    let at = |ns: i64| Time::from_nanos(last.as_nanos() + ns).unwrap();
    match s {
        Stamp::Nanosec(n) => t.nanosec = n,
        Stamp::Repeat => *t = last,
        Stamp::Back(d) => *t = at(-d),
        Stamp::Jump(d) => *t = at(d),
    }
}

/// Feeds `next` broken by `h` (`last`: the tick before) to `s`.
fn feed_hostile(
    s: &mut ControlStage,
    h: Hostile,
    next: &Tick,
    last: &Tick,
) -> Result<(), InputRejected> {
    let (mut odom, mut nav, mut rate, mut twist) = (
        next.odom.clone(),
        next.nav.clone(),
        next.rate.clone(),
        next.twist,
    );
    let q = &mut odom.pose.pose.orientation;
    let p = &mut odom.pose.pose.position;
    match h {
        Hostile::Position(i, x) => *[&mut p.x, &mut p.y, &mut p.z][i] = x,
        Hostile::OdomLinear(i, x) => set(&mut odom.twist.twist.linear, i, x),
        Hostile::OdomAngular(i, x) => set(&mut odom.twist.twist.angular, i, x),
        Hostile::Orientation(i, x) => *[&mut q.x, &mut q.y, &mut q.z, &mut q.w][i] = x,
        Hostile::ZeroQuaternion => {
            (q.x, q.y, q.z, q.w) = (0.0, 0.0, 0.0, 0.0);
        }
        Hostile::OdomStamp(st) => restamp(&mut odom.header.stamp, st, last.odom.header.stamp),
        Hostile::Direction(i, x) => set(&mut nav.direction, i, x),
        Hostile::SigmaObs(x) => nav.sigma_obs = x,
        Hostile::TargetRange(x) => nav.target_range = x,
        Hostile::NavStamp(st) => restamp(&mut nav.header.stamp, st, last.nav.header.stamp),
        Hostile::Rate(i, x) => set(&mut rate.angular_velocity, i, x),
        Hostile::RateStamp(st) => restamp(&mut rate.header.stamp, st, last.rate.header.stamp),
        Hostile::TwistLinear(i, x) => set(&mut twist.linear, i, x),
        Hostile::TwistAngular(i, x) => set(&mut twist.angular, i, x),
    }
    match h {
        Hostile::Position(..)
        | Hostile::OdomLinear(..)
        | Hostile::OdomAngular(..)
        | Hostile::Orientation(..)
        | Hostile::ZeroQuaternion
        | Hostile::OdomStamp(_) => s.set_odometry(&odom),
        Hostile::Direction(..)
        | Hostile::SigmaObs(_)
        | Hostile::TargetRange(_)
        | Hostile::NavStamp(_) => s.set_nav_command(&nav),
        Hostile::Rate(..) | Hostile::RateStamp(_) => s.set_rate(&rate),
        Hostile::TwistLinear(..) | Hostile::TwistAngular(..) => {
            s.set_twist(&twist, next.odom.header.stamp.as_nanos())
        }
    }
}

/// The valid inputs of `tick`, then a step: its output as `Debug` text.
fn feed(s: &mut ControlStage, tick: &Tick) -> String {
    s.set_rate(&tick.rate).expect("valid rate refused");
    s.set_nav_command(&tick.nav)
        .expect("valid NavCommand refused");
    s.set_twist(&tick.twist, tick.odom.header.stamp.as_nanos())
        .expect("valid Twist refused");
    s.set_odometry(&tick.odom).expect("valid odometry refused");
    format!("{:?}", s.step().expect("step refused"))
}

#[test]
fn hostile_inputs_are_refused_and_change_nothing() {
    let good = clean();
    let fresh = ControlStage::new(ControlStageParams {
        rate_feedback: true,
        ..Default::default()
    })
    .unwrap();
    let mut reference = fresh.clone();
    let expected: Vec<_> = good.iter().map(|t| feed(&mut reference, t)).collect();
    assert!(
        !expected[TICKS as usize - 1].contains("NaN"),
        "{}",
        expected[TICKS as usize - 1]
    );
    // Per tick after the first: up to 4 hostile inputs before its valid ones.
    let plan = prop::collection::vec(
        prop::option::weighted(0.3, prop::collection::vec(hostile(), 1..=4)),
        good.len() - 1,
    );
    let config = Config {
        failure_persistence: None,
        ..Config::default()
    };
    proptest!(config, |(plan in plan)| {
        let mut s = fresh.clone();
        prop_assert_eq!(&feed(&mut s, &good[0]), &expected[0]);
        for (k, bad) in plan.iter().enumerate() {
            let (last, next) = (&good[k], &good[k + 1]);
            for h in bad.iter().flatten() {
                prop_assert!(
                    feed_hostile(&mut s, *h, next, last).is_err(),
                    "{:?} before tick {} taken", h, k + 1
                );
            }
            prop_assert_eq!(&feed(&mut s, next), &expected[k + 1], "tick {}", k + 1);
        }
    });
}
