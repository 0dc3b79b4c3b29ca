//! The decoding stage's afferents input on decoded but absurd messages
//! (issue 12 §1): the clean afferents of a sensing stage (0.1 s of 1 kHz
//! rates, 19 cycle pairs), with hostile afferents interleaved at random
//! positions, each a copy of the next valid message (same side) with one
//! field broken: `dt` NaN, ±Inf, 0, < 0 or 1e300; `num_sensilla`,
//! `beat_freq_hz` (NaN, ±Inf, 1e300) or `settings_hash` not the
//! calibration's; `spike_counts` and `stroke_phase` of different lengths,
//! or both empty; θ of another length or non-finite; a `stroke_phase` entry
//! NaN, ±Inf, ±1e300, −0.1 or 6.3 (outside the documented `[0, 2π)`;
//! a bug, fixed in `check_afferents`, which took any finite phase); a non-finite
//! linear acceleration or covariance; an unknown `side`; `header.stamp` or
//! `input_stamp` with `nanosec` ≥ 10⁹; a `header.stamp` or `stroke_cycle`
//! that repeats the side's last valid one, steps back, or jumps hours ahead
//! or back (at most 4 in a row, so a jump is never confirmed). Checked:
//! nothing panics, every hostile message is refused, and the outputs of the
//! valid ones are equal (`assert_eq!` on `DecodingOutput`) to those of a
//! stage fed only the valid ones.
//!
//! Not hostile here: a finite but huge linear acceleration (a pass-through
//! of the sensing node's input Imu, with no documented limit).
//!
//! `PROPTEST_CASES` cases (default 256, about 0.1 s in the test profile); 10⁴ cases (2 s):
//! `PROPTEST_CASES=10000 cargo test -p rate_decoding --test hostile_inputs`.

use haltere_msgs::{HaltereAfferents, Header, Imu, Time, Vector3};
use haltere_sensing::campaniform::CampaniformParams;
use haltere_sensing::stage::{SensingParams, SensingStage};
use haltere_sensing::HaltereParams;
use proptest::prelude::*;
use proptest::test_runner::Config;
use rate_decoding::stage::{DecodingOutput, DecodingParams, DecodingStage};
use rate_decoding::{calibrate, CalibrationSpec, DecoderKind};

const HOUR_NS: i64 = 3_600_000_000_000;
const GAP_NS: i64 = 1_000_000_000;

/// The afferents of 0.1 s of time-varying FLU rates at 1 kHz (right, left).
fn clean(haltere: HaltereParams, campaniform: CampaniformParams) -> Vec<HaltereAfferents> {
    let mut sensing = SensingStage::new(SensingParams {
        haltere,
        campaniform,
        ..Default::default()
    })
    .unwrap();
    (0..=100)
        .flat_map(|k| {
            let t = k as f64 * 1e-3;
            let imu = Imu {
                header: Header::new(Time::from_nanos(k * 1_000_000).unwrap(), "base_link"),
                angular_velocity: Vector3 {
                    x: 1.2 * (9.0 * t).sin(),
                    y: -0.8 + 0.5 * (14.0 * t).cos(),
                    z: 0.9 * (6.0 * t).sin() + 0.3,
                },
                ..Default::default()
            };
            sensing.push(&imu).unwrap().afferents
        })
        .flatten()
        .collect()
}

/// One hostile kind, applied to a copy of the next valid message.
#[derive(Debug, Clone)]
enum Hostile {
    Dt(f64),
    NumSensilla(u32),
    BeatFreq(f64),
    SettingsHash(u64),
    /// One more (true) or one less stroke phase than spike counts.
    Lengths(bool),
    Empty,
    /// θ and θ' one step short.
    ThetaLength,
    /// `theta[i % len] = value` (θ and θ' of the right length).
    Theta(usize, f64),
    StrokePhase(usize, f64),
    Accel(f64),
    AccelCovariance(usize, f64),
    Side(String),
    Nanosec(u32),
    InputNanosec(u32),
    /// The side's last valid stamp again / minus d ns / plus d ns (hours).
    Repeat,
    StepBack(i64),
    Jump(i64),
    /// The side's last valid stroke cycle again / minus d / plus d.
    CycleRepeat,
    CycleBack(u32),
    CycleJump(u32),
}

fn non_finite() -> impl Strategy<Value = f64> {
    prop::sample::select(vec![f64::NAN, f64::INFINITY, f64::NEG_INFINITY])
}

fn absurd() -> impl Strategy<Value = f64> {
    prop::sample::select(vec![
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
        1e300,
        -1e300,
    ])
}

/// Beyond the reset gap: hours (the stamp) or 10⁶ cycles or more (5000 s).
fn hours() -> impl Strategy<Value = i64> {
    (GAP_NS + 1..=24 * HOUR_NS, any::<bool>()).prop_map(|(d, a)| if a { d } else { -d })
}

fn hostile() -> impl Strategy<Value = Hostile> {
    prop_oneof![
        prop::sample::select(vec![
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            0.0,
            -0.0,
            -5e-5,
            1e300,
        ])
        .prop_map(Hostile::Dt),
        (0..u32::MAX).prop_map(|n| Hostile::NumSensilla(if n == 110 { 111 } else { n })),
        absurd().prop_map(Hostile::BeatFreq),
        (1..u64::MAX).prop_map(Hostile::SettingsHash),
        any::<bool>().prop_map(Hostile::Lengths),
        Just(Hostile::Empty),
        Just(Hostile::ThetaLength),
        (any::<usize>(), non_finite()).prop_map(|(i, v)| Hostile::Theta(i, v)),
        (
            any::<usize>(),
            prop_oneof![absurd(), prop::sample::select(vec![-0.1, 6.3])]
        )
            .prop_map(|(i, v)| Hostile::StrokePhase(i, v)),
        non_finite().prop_map(Hostile::Accel),
        (0..9usize, non_finite()).prop_map(|(i, v)| Hostile::AccelCovariance(i, v)),
        prop::sample::select(vec!["", "up", "Right ", "both"])
            .prop_map(|s| Hostile::Side(s.to_owned())),
        (1_000_000_000..=u32::MAX).prop_map(Hostile::Nanosec),
        (1_000_000_000..=u32::MAX).prop_map(Hostile::InputNanosec),
        Just(Hostile::Repeat),
        (1..=GAP_NS).prop_map(Hostile::StepBack),
        hours().prop_map(Hostile::Jump),
        Just(Hostile::CycleRepeat),
        (1..=200u32).prop_map(Hostile::CycleBack),
        (1_000_000..=u32::MAX / 2).prop_map(Hostile::CycleJump),
    ]
}

/// `next` broken by `h`; `last`: the last valid message of `next`'s side.
fn apply(h: &Hostile, next: &HaltereAfferents, last: &HaltereAfferents) -> HaltereAfferents {
    let mut m = next.clone();
    let last_ns = last.header.stamp.as_nanos();
    let stamp = |ns: i64| Time::from_nanos(ns).unwrap();
    let n = m.spike_counts.len();
    match h {
        Hostile::Dt(v) => m.dt = *v,
        Hostile::NumSensilla(v) => m.num_sensilla = *v,
        Hostile::BeatFreq(v) => m.beat_freq_hz = *v,
        Hostile::SettingsHash(v) => m.settings_hash = *v,
        Hostile::Lengths(true) => m.stroke_phase.push(0.0),
        Hostile::Lengths(false) => drop(m.stroke_phase.pop()),
        Hostile::Empty => {
            m.spike_counts.clear();
            m.stroke_phase.clear();
        }
        Hostile::ThetaLength => {
            m.theta = vec![0.0; n - 1];
            m.theta_dot = vec![0.0; n - 1];
        }
        Hostile::Theta(i, v) => {
            m.theta = vec![0.0; n];
            m.theta_dot = vec![0.0; n];
            m.theta[i % n] = *v;
        }
        Hostile::StrokePhase(i, v) => m.stroke_phase[i % n] = *v,
        Hostile::Accel(v) => m.linear_acceleration.y = *v,
        Hostile::AccelCovariance(i, v) => m.linear_acceleration_covariance[*i] = *v,
        Hostile::Side(s) => m.side = s.clone(),
        Hostile::Nanosec(v) => m.header.stamp.nanosec = *v,
        Hostile::InputNanosec(v) => m.input_stamp.nanosec = *v,
        Hostile::Repeat => m.header.stamp = last.header.stamp,
        Hostile::StepBack(d) => m.header.stamp = stamp(last_ns - d),
        Hostile::Jump(d) => m.header.stamp = stamp(last_ns + d),
        Hostile::CycleRepeat => m.stroke_cycle = last.stroke_cycle,
        Hostile::CycleBack(d) => m.stroke_cycle = last.stroke_cycle.saturating_sub(*d),
        Hostile::CycleJump(d) => m.stroke_cycle = last.stroke_cycle + d,
    }
    m
}

#[test]
fn hostile_afferents_are_refused_and_change_nothing() {
    let (haltere, campaniform) = (HaltereParams::default(), CampaniformParams::default());
    let kind = DecoderKind::Campaniform;
    let cal = calibrate(kind, &haltere, &campaniform, &CalibrationSpec::default()).unwrap();
    let params = DecodingParams {
        haltere,
        campaniform,
        decoder: kind,
        ..Default::default()
    };
    let good = clean(haltere, campaniform);
    assert_eq!(good.len(), 38);
    let stage = || DecodingStage::new(params.clone(), cal).unwrap();
    let mut reference = stage();
    let run = |s: &mut DecodingStage, m: &HaltereAfferents| -> DecodingOutput {
        s.push(m.clone()).expect("a valid message refused")
    };
    let expected: Vec<_> = good.iter().map(|m| run(&mut reference, m)).collect();
    assert!(expected.iter().map(|o| o.cycles.len()).sum::<usize>() > 10);
    // Per valid message after the first pair: up to 4 hostile ones before it.
    let plan = prop::collection::vec(
        prop::option::weighted(0.3, prop::collection::vec(hostile(), 1..=4)),
        good.len() - 2,
    );
    let config = Config {
        failure_persistence: None,
        ..Config::default()
    };
    proptest!(config, |(plan in plan)| {
        let mut s = stage();
        for k in 0..2 {
            prop_assert_eq!(&run(&mut s, &good[k]), &expected[k]);
        }
        for (j, bad) in plan.iter().enumerate() {
            let k = j + 2;
            let (last, next) = (&good[k - 2], &good[k]);
            prop_assert_eq!(&last.side, &next.side);
            for h in bad.iter().flatten() {
                let m = apply(h, next, last);
                prop_assert!(s.push(m).is_err(), "{:?} before message {} taken", h, k);
            }
            prop_assert_eq!(&run(&mut s, next), &expected[k], "message {}", k);
        }
    });
}
