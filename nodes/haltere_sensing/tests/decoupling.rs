//! Mid-stroke rate decoupling (§3.3.4), the sign conventions of both halteres,
//! and the error maps of §3.3.5.

use haltere_frames::haltere::{mirrored_deflection, HaltereRates};
use haltere_frames::Side;
use haltere_sensing::error_map::{compute, ErrorMapSpec};
use haltere_sensing::midstroke::{
    haltere_features, pair_features, AveragingWindow, MidstrokeCalibration,
};
use haltere_sensing::{HaltereParams, Model, StrokeForm};
use nalgebra::Vector3;

fn window() -> AveragingWindow {
    AveragingWindow::default()
}

#[test]
fn omega1_moves_only_the_magnitude_and_omega3_only_the_slope() {
    // Exact by the half-period symmetry, in (3-13) and, for one in-plane
    // component at a time with Ω2 = 0, in (3-12) too.
    for model in [Model::Nonlinear, Model::Linear] {
        for stroke in [StrokeForm::Sine, StrokeForm::Triangle] {
            let p = HaltereParams {
                model,
                stroke,
                ..Default::default()
            };
            let cal = MidstrokeCalibration::from_linear_model(&p, &window()).unwrap();
            let f1 = haltere_features(&p, &HaltereRates::new(7.0, 0.0, 0.0), &window()).unwrap();
            let f3 = haltere_features(&p, &HaltereRates::new(0.0, 0.0, -7.0), &window()).unwrap();
            assert_eq!(f1.crossings, 40);
            let [o1, o3_from_1] = cal.decode(&f1);
            let [o1_from_3, o3] = cal.decode(&f3);
            assert!(
                o3_from_1.abs() < 1e-9,
                "{model:?}/{stroke:?}: Ω1 leaks {o3_from_1} into Ω3"
            );
            assert!(
                o1_from_3.abs() < 1e-9,
                "{model:?}/{stroke:?}: Ω3 leaks {o1_from_3} into Ω1"
            );
            let tol = if model == Model::Linear { 1e-9 } else { 0.01 };
            assert!(
                (o1 - 7.0).abs() < tol * 7.0,
                "{model:?}/{stroke:?}: Ω1 {o1}"
            );
            assert!(
                (o3 + 7.0).abs() < tol * 7.0,
                "{model:?}/{stroke:?}: Ω3 {o3}"
            );
        }
    }
}

#[test]
fn linear_model_decodes_combined_in_plane_rates_exactly() {
    let p = HaltereParams {
        model: Model::Linear,
        ..Default::default()
    };
    let cal = MidstrokeCalibration::from_linear_model(&p, &window()).unwrap();
    let f = haltere_features(&p, &HaltereRates::new(-13.0, 4.0, 17.0), &window()).unwrap();
    let [o1, o3] = cal.decode(&f);
    // (3-13) ignores Ω2 and is linear, so the calibration is exact.
    assert!(
        (o1 + 13.0).abs() < 1e-8 && (o3 - 17.0).abs() < 1e-8,
        "({o1}, {o3})"
    );
}

#[test]
fn stroke_forms_need_their_own_calibration() {
    // ERRATA item 8: the triangle's mid-stroke speed is ~0.618 of the sine's.
    let sine =
        MidstrokeCalibration::from_linear_model(&HaltereParams::default(), &window()).unwrap();
    let tri = MidstrokeCalibration::from_linear_model(
        &HaltereParams {
            stroke: StrokeForm::Triangle,
            ..Default::default()
        },
        &window(),
    )
    .unwrap();
    // Decoding triangle strokes with the sine constants would be off by more
    // than 5 % in magnitude (measured: 13 %) and 2 % in slope (measured: 4 %).
    assert!(
        (tri.magnitude_per_rate / sine.magnitude_per_rate - 1.0).abs() > 0.05,
        "{sine:?} vs {tri:?}"
    );
    assert!(
        (tri.slope_per_rate / sine.slope_per_rate - 1.0).abs() > 0.02,
        "{sine:?} vs {tri:?}"
    );
}

/// Sign of x, with small values (relative to `scale`) reported as 0.
fn sign(x: f64, scale: f64) -> i32 {
    if x.abs() < 1e-2 * scale {
        0
    } else if x > 0.0 {
        1
    } else {
        -1
    }
}

#[test]
fn pure_roll_pitch_and_yaw_give_the_predicted_sign_patterns() {
    // With b1 = c1 = −x3, b3 = −s x1 + c x2, c3 = −s x1 − c x2 (haltere_frames):
    //   yaw   W3: Ωb1 = Ωc1 = −W3         → magnitudes alike on both sides
    //   pitch W2: Ωb3 = c W2, Ωc3 = −c W2  → slopes opposite
    //   roll  W1: Ωb3 = Ωc3 = −s W1        → slopes alike
    // The predicted feature is (calibration constant) × (frame component).
    // In the mirrored convention of Ch. 4 the left side flips: pitch alike,
    // roll and yaw opposite (ERRATA, Frames).
    let p = HaltereParams::default();
    let cal = MidstrokeCalibration::from_linear_model(&p, &window()).unwrap();
    let (s, c) = p.setback_alpha.sin_cos();
    let rate = 8.0;
    for sgn in [1.0, -1.0] {
        let cases = [
            (
                "roll",
                Vector3::new(sgn * rate, 0.0, 0.0),
                [0.0, -s * sgn * rate],
                [0.0, -s * sgn * rate],
            ),
            (
                "pitch",
                Vector3::new(0.0, sgn * rate, 0.0),
                [0.0, c * sgn * rate],
                [0.0, -c * sgn * rate],
            ),
            (
                "yaw",
                Vector3::new(0.0, 0.0, sgn * rate),
                [-sgn * rate, 0.0],
                [-sgn * rate, 0.0],
            ),
        ];
        for (name, w, right, left) in cases {
            let [fr, fl] = pair_features(&p, &w, &window()).unwrap();
            let m_scale = (cal.magnitude_per_rate * rate).abs();
            let s_scale = (cal.slope_per_rate * rate).abs();
            for (side, f, pred) in [(Side::Right, fr, right), (Side::Left, fl, left)] {
                let want_m = sign(cal.magnitude_per_rate * pred[0], m_scale);
                let want_s = sign(cal.slope_per_rate * pred[1], s_scale);
                assert_eq!(
                    sign(f.magnitude, m_scale),
                    want_m,
                    "{name} {sgn:+}: {side:?} magnitude {}",
                    f.magnitude
                );
                assert_eq!(
                    sign(f.slope, s_scale),
                    want_s,
                    "{name} {sgn:+}: {side:?} slope {}",
                    f.slope
                );
            }
            // Mirrored convention: same-sign features on both sides for pitch,
            // opposite for roll and yaw.
            let mirrored = |side, x| mirrored_deflection(side, x);
            let (mr, ml) = (
                mirrored(Side::Right, fr.magnitude),
                mirrored(Side::Left, fl.magnitude),
            );
            let (sr, sl) = (
                mirrored(Side::Right, fr.slope),
                mirrored(Side::Left, fl.slope),
            );
            match name {
                "pitch" => assert!(sr * sl > 0.0, "pitch mirrored slopes {sr} {sl}"),
                "roll" => assert!(sr * sl < 0.0, "roll mirrored slopes {sr} {sl}"),
                _ => assert!(mr * ml < 0.0, "yaw mirrored magnitudes {mr} {ml}"),
            }
        }
    }
}

#[test]
fn error_map_of_the_linear_model_is_zero() {
    // The pipeline (transform, decode, bilateral combination) is exact when the
    // dynamics are the calibration model itself.
    let spec = ErrorMapSpec {
        params: HaltereParams {
            model: Model::Linear,
            ..Default::default()
        },
        roll: 5.0,
        points: 5,
        ..Default::default()
    };
    let map = compute(&spec, || {}).unwrap();
    let m = map.max_abs_error;
    assert!(m.roll < 1e-8 && m.pitch < 1e-8 && m.yaw < 1e-8, "{m:?}");
}

fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
    let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
    cov / (va * vb).sqrt()
}

#[test]
fn roll_rate_couples_pitch_into_yaw_error_and_yaw_into_pitch_error() {
    // §3.3.5 on Fig. 3-11: with roll = 5 rad/s the yaw error is proportional to
    // the pitch rate and the pitch error to the yaw rate (the Ω2Ω3 cos γ and
    // Ω1Ω2 sin γ terms of (3-15)); the roll error hardly changes with roll.
    let n = 9;
    let spec = |roll| ErrorMapSpec {
        roll,
        points: n,
        ..Default::default()
    };
    let m5 = compute(&spec(5.0), || {}).unwrap();
    let m0 = compute(&spec(0.0), || {}).unwrap();
    let pitch_at: Vec<f64> = (0..n * n).map(|i| m5.pitch[i % n]).collect();
    let yaw_at: Vec<f64> = (0..n * n).map(|i| m5.yaw[i / n]).collect();
    let r_yaw = correlation(&m5.error[2], &pitch_at);
    let r_pitch = correlation(&m5.error[1], &yaw_at);
    assert!(r_yaw.abs() > 0.95, "yaw error vs pitch rate: r = {r_yaw}");
    assert!(
        r_pitch.abs() > 0.95,
        "pitch error vs yaw rate: r = {r_pitch}"
    );
    // Roll raises these errors well above their roll = 0 level …
    assert!(m5.rms_abs_error.yaw > 10.0 * m0.rms_abs_error.yaw);
    assert!(m5.rms_abs_error.pitch > 10.0 * m0.rms_abs_error.pitch);
    // … while the roll error map stays the same (the two halteres' errors cancel).
    let rel = (m5.rms_abs_error.roll / m0.rms_abs_error.roll - 1.0).abs();
    assert!(rel < 0.05, "roll error changed by {rel}");
}

#[test]
fn zero_rate_gives_zero_error_and_bad_specs_are_refused() {
    let spec = ErrorMapSpec {
        max_rate: 1e-12,
        points: 2,
        ..Default::default()
    };
    let map = compute(&spec, || {}).unwrap();
    assert!(map.max_abs_error.roll < 1e-9);
    for (bad, field) in [
        (
            ErrorMapSpec {
                points: 1,
                ..Default::default()
            },
            "points",
        ),
        (
            ErrorMapSpec {
                roll: f64::NAN,
                ..Default::default()
            },
            "roll",
        ),
        (
            ErrorMapSpec {
                window: AveragingWindow {
                    cycles: 0,
                    averaged_cycles: 0,
                },
                ..Default::default()
            },
            "cycles",
        ),
        (
            ErrorMapSpec {
                window: AveragingWindow {
                    cycles: 10,
                    averaged_cycles: 11,
                },
                ..Default::default()
            },
            "averaged_cycles",
        ),
    ] {
        assert_eq!(compute(&bad, || {}).unwrap_err().field, field);
    }
}
