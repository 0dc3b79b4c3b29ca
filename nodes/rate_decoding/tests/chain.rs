//! The sensing chain of Ch. 4: encoding, mirror symmetry, calibration,
//! quantisation-limited recovery, agreement of the decoders, determinism.

use haltere_frames::haltere::HaltereRates;
use haltere_frames::Side;
use haltere_sensing::campaniform::{
    CampaniformField, CampaniformPair, CampaniformParams, Redraw, StochasticThresholds,
    ThresholdNoise,
};
use haltere_sensing::{HalterePair, HaltereParams, Model};
use nalgebra::Vector3;
use rate_decoding::calibration::{calibrate_campaniform, drive_side};
use rate_decoding::campaniform::{CampaniformCalibration, CampaniformSideDecoder};
use rate_decoding::decoder::SideEstimate;
use rate_decoding::sim::{run, ConstantRates, SineRates};
use rate_decoding::{build_decoder, calibrate, Calibration, CalibrationSpec, DecoderKind};
use std::sync::OnceLock;

fn params() -> HaltereParams {
    HaltereParams::default()
}

fn cal() -> &'static CampaniformCalibration {
    static CAL: OnceLock<CampaniformCalibration> = OnceLock::new();
    CAL.get_or_init(|| {
        calibrate_campaniform(
            &params(),
            &CampaniformParams::default(),
            &CalibrationSpec::default(),
        )
        .unwrap()
    })
}

/// Mean body estimate (filtered) over the last `n` cycles of a constant-rate run.
fn steady_body(kind: DecoderKind, field: &CampaniformParams, w: Vector3<f64>) -> [f64; 3] {
    let p = params();
    let c = if kind == DecoderKind::Campaniform && *field == CampaniformParams::default() {
        Calibration::Campaniform(*cal())
    } else {
        calibrate(kind, &p, field, &CalibrationSpec::default()).unwrap()
    };
    let r = run(
        &p,
        field,
        build_decoder(&p, &c, None).unwrap(),
        &ConstantRates(w),
        0.15,
        false,
    )
    .unwrap();
    let last = &r.cycles[r.cycles.len() - 10..];
    let k = 1.0 / last.len() as f64;
    last.iter().fold([0.0; 3], |m, c| {
        [0, 1, 2].map(|a| m[a] + k * c.body_filtered[a])
    })
}

#[test]
fn spike_count_of_one_rise_is_the_number_of_thresholds_passed() {
    // From rest below zero, a rise to amplitude a crosses the thresholds
    // (i+1)Δ ≤ a: ⌊a/Δ⌋ spikes, saturating at N = 110. Monotone in a.
    let p = CampaniformParams::default();
    let delta = p.spacing();
    let mut last = 0;
    for k in 0..=140 {
        let a = (k as f64 + 0.5) * delta;
        let mut f = CampaniformField::new(&p, Side::Right).unwrap();
        f.reset(-1e-4);
        let mut n = 0;
        for j in 0..=100 {
            n += f.step(-1e-4 + (a + 1e-4) * j as f64 / 100.0);
        }
        let want = (k as u32).min(110);
        assert_eq!(n, want, "amplitude {a}");
        assert!(n >= last);
        last = n;
    }
}

#[test]
fn compression_and_relaxation_do_not_fire_and_re_arming_does() {
    let p = CampaniformParams::default();
    let mut f = CampaniformField::new(&p, Side::Right).unwrap();
    // Compression only.
    for j in 0..100 {
        assert_eq!(f.step(-5e-4 * (j as f64 / 10.0).sin().abs()), 0);
    }
    // Up to 0.5 mrad: 55 spikes; down to 0.25 mrad: none; up again: the 27
    // re-armed sensilla between 0.25 and 0.5 mrad fire again.
    f.reset(0.0);
    assert_eq!(f.step(0.5e-3 + 1e-9), 55);
    assert_eq!(f.step(0.25e-3 - 1e-9), 0);
    assert_eq!(f.step(0.5e-3 + 1e-9), 28);
}

#[test]
fn left_field_sees_the_mirrored_deflection() {
    let p = CampaniformParams::default();
    let r = CampaniformField::new(&p, Side::Right).unwrap();
    let l = CampaniformField::new(&p, Side::Left).unwrap();
    assert_eq!(r.strain(3e-4), 3e-4);
    assert_eq!(l.strain(3e-4), -3e-4);
}

/// Spike trains `[right, left]` under a constant body rate.
fn spike_trains(w: Vector3<f64>) -> [Vec<u32>; 2] {
    let mut pair = HalterePair::new(params()).unwrap();
    let mut fields = CampaniformPair::new(&CampaniformParams::default()).unwrap();
    let mut out = [Vec::new(), Vec::new()];
    for _ in 0..4000 {
        let x = pair.step_constant(&w);
        let s = fields.step([x[0].theta, x[1].theta]);
        out[0].push(s[0]);
        out[1].push(s[1]);
    }
    out
}

#[test]
fn mirror_symmetry_of_the_spike_trains() {
    // Pitch is mirror-symmetric: both sides fire identically. Roll and yaw are
    // reversed by the mirror: the left side under +W fires as the right under −W.
    for a in [0.6, -0.6] {
        let [r, l] = spike_trains(Vector3::new(0.0, a, 0.0));
        assert!(r.iter().sum::<u32>() > 0);
        assert_eq!(r, l, "pitch {a}");
        for axis in [0, 2] {
            let mut w = Vector3::zeros();
            w[axis] = a;
            let [_, l_plus] = spike_trains(w);
            let [r_minus, _] = spike_trains(-w);
            assert_eq!(l_plus.len(), 4000);
            assert!(
                l_plus.iter().sum::<u32>() > 0,
                "axis {axis}, rate {a}: no spikes"
            );
            assert_eq!(l_plus, r_minus, "axis {axis}, rate {a}");
        }
    }
}

#[test]
fn pure_rates_of_both_signs_decode_with_the_right_signs_on_both_sides() {
    let p = params();
    for axis in 0..3 {
        for a in [0.8, -0.8] {
            let mut w = Vector3::zeros();
            w[axis] = a;
            let r = run(
                &p,
                &CampaniformParams::default(),
                build_decoder(&p, &Calibration::Campaniform(*cal()), None).unwrap(),
                &ConstantRates(w),
                0.1,
                false,
            )
            .unwrap();
            let c = r.cycles.last().unwrap();
            // Expected haltere-frame components (3-8): Ω1 = −W3, Ω3 = −sW1 ± cW2.
            let frames = haltere_frames::haltere::HalterePairFrames::new(p.setback_alpha);
            for (i, f) in [frames.right, frames.left].iter().enumerate() {
                let o = f.from_body(&w);
                let e = &c.sides[i];
                for (got, want) in [(e.omega1, o.x), (e.omega3, o.z)] {
                    if want.abs() > 0.1 {
                        assert_eq!(
                            got.signum(),
                            want.signum(),
                            "axis {axis} rate {a} side {i}: {got} vs {want}"
                        );
                    } else {
                        assert!(got.abs() < 0.1, "axis {axis} side {i}: leak {got}");
                    }
                }
            }
            assert_eq!(c.body_filtered[axis].signum(), a.signum(), "axis {axis}");
        }
    }
}

#[test]
fn calibration_is_mirror_symmetric() {
    let [r, l] = cal().sides;
    assert!((r.lateral_per_spike + l.lateral_per_spike).abs() < 1e-12);
    assert!((r.yaw_per_spike_positive - l.yaw_per_spike_negative).abs() < 1e-12);
    assert_eq!(r.early_burst_sign, -l.early_burst_sign);
    // One spike of R_up − R_down is Δ / (peak tension per rad/s): Δ = 9.09 µrad
    // and the probe's Ω3 peak of ~0.33 mrad per rad/s give ~0.028 rad/s.
    assert!((0.02..0.04).contains(&r.lateral_per_spike.abs()), "{r:?}");
}

#[test]
fn constant_rates_are_recovered_within_the_quantisation() {
    // Tolerance from the quantisation: each of R_up, R_down is an integer
    // count, so D = R_up − R_down is off by < 1 spike and S = 2 min(R_up, R_down)
    // by < 2; the calibration gain, fitted to counts of ≥ 15 spikes, adds at
    // most one more spike's worth at these rates. Per side: 2 k3 for Ω3 and
    // 3 k1 for Ω1. Through (4-3)–(4-5): roll 2k3/sin α, pitch 2k3/cos α, yaw 3k1.
    let g = cal().sides[0];
    let alpha = params().setback_alpha;
    let k1 = g.yaw_per_spike_positive.max(g.yaw_per_spike_negative);
    let k3 = g.lateral_per_spike.abs();
    let tol = [2.0 * k3 / alpha.sin(), 2.0 * k3 / alpha.cos(), 3.0 * k1];
    for axis in 0..3 {
        for a in [0.7, -0.7, 1.2, -1.2] {
            let mut w = Vector3::zeros();
            w[axis] = a;
            let m = steady_body(DecoderKind::Campaniform, &CampaniformParams::default(), w);
            for b in 0..3 {
                let want = if b == axis { a } else { 0.0 };
                assert!(
                    (m[b] - want).abs() <= tol[b],
                    "input axis {axis} = {a}: axis {b} decoded {:.4}, want {want} ± {:.4}",
                    m[b],
                    tol[b]
                );
            }
        }
    }
}

/// One side of the campaniform decoder driven in its own frame.
fn side_estimate(omega: HaltereRates) -> SideEstimate {
    let p = params();
    let mut dec = CampaniformSideDecoder::new(cal().sides[0]);
    let mut last = None;
    drive_side(
        &p,
        Some(&CampaniformParams::default()),
        Side::Right,
        omega,
        &Default::default(),
        &mut dec,
        |e, _| last = Some(*e),
    )
    .unwrap();
    last.unwrap()
}

#[test]
fn dead_zone_is_one_threshold_spacing_of_peak_tension() {
    // Ω3 alone: θ(t) ≈ a3 Ω3 sin(ωh t − φ) with a3 the peak tension per rad/s,
    // so the first sensillum (at Δ) fires once a3 Ω3 ≥ Δ: Ω_min = Δ / a3.
    // a3 from the linear model (3-13) at 1 rad/s (exactly linear in Ω3).
    let p = HaltereParams {
        model: Model::Linear,
        ..params()
    };
    let mut h = haltere_sensing::Haltere::new(p).unwrap();
    let r = [haltere_sensing::dynamics::FrameRates {
        omega: HaltereRates::new(0.0, 0.0, 1.0),
        ..Default::default()
    }; 3];
    let mut a3: f64 = 0.0;
    for k in 0..4000 {
        let x = h.step(&r);
        if k > 2000 {
            a3 = a3.max(x.theta);
        }
    }
    let omega_min = CampaniformParams::default().spacing() / a3;
    assert!((0.02..0.04).contains(&omega_min), "{omega_min}");
    let below = side_estimate(HaltereRates::new(0.0, 0.0, 0.9 * omega_min));
    let above = side_estimate(HaltereRates::new(0.0, 0.0, 1.1 * omega_min));
    assert_eq!(below.raw, [0.0, 0.0], "{below:?}");
    assert_eq!(above.raw, [1.0, 0.0], "{above:?}");
}

#[test]
fn decoders_agree_on_slow_large_inputs() {
    // 1 Hz sines of 1.5 rad/s, one axis at a time: slow against the ~30 Hz
    // bandwidth and well inside the field's range (saturation near 3 rad/s).
    // The continuous decoders differ only by their calibrations (both exact for
    // 3-13), so they agree to 2 %; the campaniform decoder is within its
    // quantisation (a few spikes ≈ 0.1 rad/s) plus its yaw-sign dropouts.
    let p = params();
    let field = CampaniformParams::default();
    for axis in 0..3 {
        let src = SineRates {
            axis,
            amplitude: 1.5,
            freq_hz: 1.0,
        };
        let mut outs = Vec::new();
        for kind in DecoderKind::ALL {
            let c = if kind == DecoderKind::Campaniform {
                Calibration::Campaniform(*cal())
            } else {
                calibrate(kind, &p, &field, &CalibrationSpec::default()).unwrap()
            };
            let r = run(
                &p,
                &field,
                build_decoder(&p, &c, None).unwrap(),
                &src,
                1.0,
                false,
            )
            .unwrap();
            outs.push(
                r.cycles
                    .iter()
                    .map(|c| c.body_filtered[axis])
                    .collect::<Vec<_>>(),
            );
        }
        let rms_diff = |a: &[f64], b: &[f64]| {
            (a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>() / a.len() as f64).sqrt()
        };
        let cm = rms_diff(&outs[0], &outs[1]);
        let md = rms_diff(&outs[1], &outs[2]);
        assert!(md < 0.02 * 1.5, "axis {axis}: midstroke vs demod {md}");
        assert!(cm < 0.1, "axis {axis}: campaniform vs midstroke {cm}");
    }
}

#[test]
fn a_fixed_seed_gives_identical_output() {
    let p = params();
    for redraw in [Redraw::Never, Redraw::OnRearm] {
        let field = |seed| CampaniformParams {
            stochastic: Some(StochasticThresholds {
                noise: ThresholdNoise::Gaussian { std_dev: 2e-5 },
                redraw,
                seed,
            }),
            ..Default::default()
        };
        let go = |seed| {
            let f = field(seed);
            let c = Calibration::Campaniform(
                calibrate_campaniform(&p, &f, &CalibrationSpec::default()).unwrap(),
            );
            let r = run(
                &p,
                &f,
                build_decoder(&p, &c, None).unwrap(),
                &rate_decoding::sim::Ch4Case,
                0.1,
                true,
            )
            .unwrap();
            (
                r.steps.iter().map(|s| s.spikes).collect::<Vec<_>>(),
                r.cycles,
            )
        };
        let (a, ca) = go(7);
        let (b, cb) = go(7);
        assert_eq!(a, b, "{redraw:?}");
        assert_eq!(ca, cb, "{redraw:?}");
        let (c, _) = go(8);
        assert_ne!(a, c, "{redraw:?}: another seed must differ");
    }
}

#[test]
fn bad_field_parameters_are_rejected_by_name() {
    let p = params();
    let c = Calibration::Campaniform(*cal());
    for (field, name) in [
        (
            CampaniformParams {
                count: 0,
                ..Default::default()
            },
            "count",
        ),
        (
            CampaniformParams {
                threshold_min: 1e-3,
                threshold_max: 0.0,
                ..Default::default()
            },
            "threshold_max",
        ),
    ] {
        let e = run(
            &p,
            &field,
            build_decoder(&p, &c, None).unwrap(),
            &ConstantRates(Vector3::zeros()),
            0.01,
            false,
        )
        .err()
        .unwrap();
        assert_eq!(e.field, name, "{e}");
        let e = calibrate_campaniform(&p, &field, &CalibrationSpec::default()).unwrap_err();
        assert_eq!(e.field, name, "{e}");
    }
    // A calibration for the other stroke form is refused.
    let tri = HaltereParams {
        stroke: haltere_sensing::StrokeForm::Triangle,
        ..p
    };
    let e = build_decoder(&tri, &c, None).err().unwrap();
    assert_eq!(e.field, "stroke");
}
