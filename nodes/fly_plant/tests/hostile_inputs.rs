//! The plant stage's wrench input on decoded but absurd messages (issue 12
//! §1): a clean stream of wrenches (a fly lifting off and turning, 0.3 s of
//! 1 kHz exchange steps, as the free-run node holds the latest wrench) with
//! hostile wrenches interleaved at random positions, each a copy of the next
//! valid wrench with one or several force or torque components NaN, ±Inf,
//! or finite but absurd (±1e6, ±1e300: beyond `ABSURD_FACTOR` times the
//! species' flight envelope, a few N and mN·m for Calliphora). Checked: nothing panics, every hostile wrench is refused, and after
//! every valid step the stage's outputs (the step's outcome, odometry, Imu,
//! status) are equal (`assert_eq!`) to those of a stage fed only the valid
//! wrenches.
//!
//! Not hostile here:
//! * a large wrench within the bound: the plant flies it and judges the
//!   outcome (`diverged`, left the arena); the bound itself is checked in
//!   `fly_plant::stage`'s unit tests;
//! * the wrench stamp: `PlantStage::step` does not read it. The free-run
//!   time rules (not later than the plant's time, then
//!   `haltere_msgs::stamp_guard`) are applied by the node binary
//!   (`fly_plant::runtime::check_wrench_stamp`), outside this stage,
//!   so they cannot be exercised from here.
//!
//! `PROPTEST_CASES` cases (default 256, about 0.6 s in the test profile); 10⁴ cases (23 s):
//! `PROPTEST_CASES=10000 cargo test -p fly_plant --test hostile_inputs`.

use behaviour::Scenario;
use fly_plant::stage::{PlantStage, PlantStageParams};
use haltere_msgs::{Header, Time, Vector3, Wrench, WrenchStamped};
use proptest::prelude::*;
use proptest::test_runner::Config;

/// 300 wrenches (body FLU): 2 % more lift than the weight, a little forward
/// force and a slowly varying yaw and roll torque.
fn clean(weight_n: f64) -> Vec<WrenchStamped> {
    (0..300)
        .map(|k| {
            let t = k as f64 * 1e-3;
            WrenchStamped {
                header: Header::new(Time::from_nanos(1_000_000 * k).unwrap(), "base_link"),
                wrench: Wrench {
                    force: Vector3 {
                        x: 0.01 * weight_n,
                        y: 0.0,
                        z: 1.02 * weight_n,
                    },
                    torque: Vector3 {
                        x: 1e-9 * (30.0 * t).sin(),
                        y: 0.0,
                        z: 2e-9 * (10.0 * t).cos(),
                    },
                },
            }
        })
        .collect()
}

/// Components broken: (index 0..6 over force xyz, torque xyz, value).
type Hostile = Vec<(usize, f64)>;

fn hostile() -> impl Strategy<Value = Hostile> {
    let value = prop::sample::select(vec![
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
        1e6,
        -1e6,
        1e300,
        -1e300,
    ]);
    prop::collection::vec((0..6usize, value), 1..=3)
}

fn apply(h: &Hostile, next: &WrenchStamped) -> WrenchStamped {
    let mut m = next.clone();
    let (f, t) = (&mut m.wrench.force, &mut m.wrench.torque);
    for &(i, x) in h {
        *[&mut f.x, &mut f.y, &mut f.z, &mut t.x, &mut t.y, &mut t.z][i] = x;
    }
    m
}

/// One valid step and what the stage shows after it.
fn run(s: &mut PlantStage, w: &WrenchStamped) -> String {
    let outcome = s.step(w).expect("a valid wrench refused").cloned();
    assert_eq!(outcome, None, "the clean flight ended");
    // Debug text: every float bit for bit (the outputs hold no NaN).
    format!("{:?}", (s.odometry(), s.imu(), s.status()))
}

#[test]
fn hostile_wrenches_are_refused_and_change_nothing() {
    let fresh = PlantStage::new(PlantStageParams::default(), Scenario::empty_default()).unwrap();
    let good = clean(fresh.weight_n());
    let mut reference = fresh.clone();
    let expected: Vec<_> = good.iter().map(|w| run(&mut reference, w)).collect();
    assert!(reference.state().position_ned_m.z < -1e-4, "lifted off");
    assert!(!expected.iter().any(|e| e.contains("NaN")));
    let plan = prop::collection::vec(
        prop::option::weighted(0.3, prop::collection::vec(hostile(), 1..=4)),
        good.len(),
    );
    let config = Config {
        failure_persistence: None,
        ..Config::default()
    };
    proptest!(config, |(plan in plan)| {
        let mut s = fresh.clone();
        for (k, bad) in plan.iter().enumerate() {
            for h in bad.iter().flatten() {
                prop_assert!(s.step(&apply(h, &good[k])).is_err(), "{:?} before wrench {} taken", h, k);
            }
            prop_assert_eq!(&run(&mut s, &good[k]), &expected[k], "wrench {}", k);
        }
    });
}
