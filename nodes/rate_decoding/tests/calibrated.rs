//! The calibrated spike decoder (issue 11): accuracy on held-out combined
//! rates in both field settings, against the printed (4-7); the Ch. 4 case;
//! cross-axis; the calibration file; the mirror symmetry of its tables;
//! refusing a calibration made for other settings.

use haltere_sensing::campaniform::CampaniformParams;
use haltere_sensing::{HaltereParams, StrokeForm};
use nalgebra::Vector3;
use rate_decoding::accuracy::{evaluate, ConstantRateSpec};
use rate_decoding::calibrated::{full_scale, CalibratedTables};
use rate_decoding::metrics::{body_metrics, Output};
use rate_decoding::sim::{run, Ch4Case, ConstantRates};
use rate_decoding::{build_decoder, calibrate, Calibration, CalibrationSpec, DecoderKind};
use std::sync::OnceLock;

/// The Ch. 5 preset of `flight_sim::sensing` (150/300 Hz, ζ = 1, 110
/// sensilla over (0, 12.5 mrad]); `haltere_cli`'s tests check that the two agree.
fn chapter5() -> (HaltereParams, CampaniformParams) {
    (
        HaltereParams {
            beat_freq_hz: 150.0,
            natural_freq_hz: 300.0,
            damping_ratio: 1.0,
            dt: 5e-5,
            ..HaltereParams::default()
        },
        CampaniformParams {
            threshold_max: 0.0125,
            ..CampaniformParams::default()
        },
    )
}

fn chapter4() -> (HaltereParams, CampaniformParams) {
    (HaltereParams::default(), CampaniformParams::default())
}

fn calibrated(p: &HaltereParams, f: &CampaniformParams) -> Calibration {
    calibrate(DecoderKind::Calibrated, p, f, &CalibrationSpec::default()).unwrap()
}

fn ch4_calibrated() -> &'static Calibration {
    static CAL: OnceLock<Calibration> = OnceLock::new();
    CAL.get_or_init(|| {
        let (p, f) = chapter4();
        calibrated(&p, &f)
    })
}

fn tables(c: &Calibration) -> &'static CalibratedTables {
    match c {
        Calibration::Calibrated(c) => c.tables(),
        other => panic!("not a calibrated decoder: {:?}", other.kind()),
    }
}

#[test]
fn calibrated_meets_the_constant_rate_targets_in_both_field_settings_and_the_printed_does_not() {
    // Targets of issue 11 on held-out combined rates (random directions, the
    // largest axis at 10–80 % of its own full scale): median per-axis error
    // < 3 % of |W|, 95th percentile < 10 %. The printed (4-7) subtracts the
    // lateral part twice and reads yaw low by a large part of |Ω3|: it misses
    // the yaw median by far.
    let spec = ConstantRateSpec {
        samples: 60,
        seed: 7,
        ..ConstantRateSpec::default()
    };
    for (name, (p, f)) in [("ch4", chapter4()), ("ch5", chapter5())] {
        let fs = full_scale(&p, &f).unwrap();
        let cal = if name == "ch4" {
            *ch4_calibrated()
        } else {
            calibrated(&p, &f)
        };
        let r = evaluate(&p, &f, &cal, fs, &spec, &|| {}).unwrap();
        assert_eq!(r.cycles, 60 * spec.measure_cycles as usize);
        for (axis, s) in ["roll", "pitch", "yaw"].iter().zip(&r.axes) {
            assert!(
                s.median < 0.03 && s.p95 < 0.10,
                "{name} {axis}: median {:.4}, p95 {:.4}",
                s.median,
                s.p95
            );
        }
        let printed = calibrate(
            DecoderKind::Campaniform,
            &p,
            &f,
            &CalibrationSpec::default(),
        )
        .unwrap();
        let r = evaluate(&p, &f, &printed, fs, &spec, &|| {}).unwrap();
        assert!(
            r.axes[2].median > 0.10,
            "{name}: printed yaw median {:.4}",
            r.axes[2].median
        );
    }
}

#[test]
fn full_scale_follows_the_saturation_of_the_field() {
    // θmax / (peak tension per rad/s) per component, through (3-8): roll
    // ÷ sin α, pitch ÷ cos α, so roll/pitch = cot 30° exactly; the range
    // scales with θmax (peak tension is linear in the rate up to the small
    // nonlinear terms of 3-12).
    let (p, f) = chapter4();
    let fs = full_scale(&p, &f).unwrap();
    assert!((fs[0] / fs[1] - 3f64.sqrt()).abs() < 1e-12, "{fs:?}");
    // §4.4: Ω3 saturates near 3 rad/s, Ω1 near 5 rad/s with the Ch. 4 field.
    assert!((2.5..3.5).contains(&(fs[0] * 0.5)), "{fs:?}");
    assert!((4.0..5.5).contains(&fs[2]), "{fs:?}");
    let wide = CampaniformParams {
        threshold_max: 0.002,
        ..f
    };
    let fs2 = full_scale(&p, &wide).unwrap();
    for k in 0..3 {
        assert!((fs2[k] / fs[k] - 2.0).abs() < 0.02, "{fs:?} {fs2:?}");
    }
}

#[test]
fn calibrated_tracks_the_ch4_case_within_1_5_times_the_midstroke_decoder() {
    // §4.3.1 case (roll sin 5πt, pitch sin 10πt, yaw sin 15πt), both stroke
    // forms: per-axis RMS error of the chain's output (after the muscle
    // filter, as `haltere decode` reports it) no worse than 1.5× the ideal
    // continuous mid-stroke decoder's.
    for stroke in [StrokeForm::Sine, StrokeForm::Triangle] {
        let p = HaltereParams {
            stroke,
            ..HaltereParams::default()
        };
        let f = CampaniformParams::default();
        let rms = |cal: &Calibration| {
            let r = run(
                &p,
                &f,
                build_decoder(&p, cal, None).unwrap(),
                &Ch4Case,
                Ch4Case::DURATION,
                false,
            )
            .unwrap();
            body_metrics(&r.cycles, &Ch4Case, Output::Filtered).map(|m| m.rms_error)
        };
        let cal = if stroke == StrokeForm::Sine {
            *ch4_calibrated()
        } else {
            calibrated(&p, &f)
        };
        let mid = calibrate(DecoderKind::Midstroke, &p, &f, &CalibrationSpec::default()).unwrap();
        let (c, m) = (rms(&cal), rms(&mid));
        for k in 0..3 {
            assert!(
                c[k] <= 1.5 * m[k],
                "{stroke:?} axis {k}: {c:?} vs midstroke {m:?}"
            );
        }
    }
}

#[test]
fn single_axis_rates_show_under_5_percent_cross_axis() {
    // At half the full scale on one axis, the other two axes read < 5 % of
    // it (the datasheet's cross-axis sensitivity), mean of 10 cycles after 5.
    let (p, f) = chapter4();
    let fs = full_scale(&p, &f).unwrap();
    let cal = ch4_calibrated();
    for axis in 0..3 {
        for sign in [1.0, -1.0] {
            let mut w = Vector3::zeros();
            w[axis] = sign * 0.5 * fs[axis];
            let r = run(
                &p,
                &f,
                build_decoder(&p, cal, None).unwrap(),
                &ConstantRates(w),
                16.0 * p.period(),
                false,
            )
            .unwrap();
            let last = &r.cycles[r.cycles.len() - 10..];
            let mean = |k: usize| last.iter().map(|c| c.body[k]).sum::<f64>() / 10.0;
            let own = mean(axis);
            assert!(
                (own / w[axis] - 1.0).abs() < 0.05,
                "axis {axis}: {own} for {}",
                w[axis]
            );
            for other in (0..3).filter(|&k| k != axis) {
                assert!(
                    mean(other).abs() < 0.05 * own.abs(),
                    "input axis {axis}: axis {other} reads {}",
                    mean(other)
                );
            }
        }
    }
}

#[test]
fn no_spikes_decode_to_zero() {
    // Below the first threshold on both half-strokes (the dead zone) there is
    // nothing to decode: exactly zero, not an interpolation artefact.
    let (p, f) = chapter4();
    for w in [Vector3::zeros(), Vector3::new(0.0, 0.005, 0.0)] {
        let r = run(
            &p,
            &f,
            build_decoder(&p, ch4_calibrated(), None).unwrap(),
            &ConstantRates(w),
            8.0 * p.period(),
            false,
        )
        .unwrap();
        // Eight stroke periods close at least seven cycles.
        assert!(r.cycles.len() >= 7, "{} cycles", r.cycles.len());
        for c in &r.cycles {
            assert_eq!(c.sides.len(), 2);
            for side in &c.sides {
                assert_eq!(side.raw, [0.0, 0.0], "{w:?}");
            }
            assert_eq!(c.body, [0.0; 3], "{w:?}");
        }
    }
}

#[test]
fn left_table_is_the_mirror_of_the_right() {
    // Eq. (3-12) is odd under (θ, Ω1, Ω3) → −(θ, Ω1, Ω3) with Ω2 unchanged,
    // and the left field sees −θ (mirror convention), so the left side at
    // (Ω1, Ω2, Ω3) fires exactly as the right at (−Ω1, Ω2, −Ω3): on the
    // symmetric grid, node (i, k, j) of the left is node (n1−1−i, k, n3−1−j)
    // of the right.
    let t = tables(ch4_calibrated());
    let [r, l] = &t.sides;
    let (n1, n2, n3) = (r.omega1.nodes, r.omega2.nodes, r.omega3.nodes);
    let idx = |k: usize, i: usize, j: usize| (k * n1 + i) * n3 + j;
    let mut worst: f64 = 0.0;
    for k in 0..n2 {
        for i in 0..n1 {
            for j in 0..n3 {
                let a = &l.features[idx(k, i, j)];
                let b = &r.features[idx(k, n1 - 1 - i, n3 - 1 - j)];
                for m in 0..a.len() {
                    worst = worst.max((a[m] - b[m]).abs() / b[m].abs().max(1.0));
                }
            }
        }
    }
    assert!(worst < 1e-6, "largest relative mismatch {worst}");
    // And the grid is not trivially empty: full scale fills the field.
    let top = r
        .features
        .iter()
        .map(|f| f[0].max(f[1]))
        .fold(0.0, f64::max);
    assert!(top >= t.sensilla as f64, "{top}");
}

#[test]
fn calibration_file_reloads_and_recomputation_matches_it_within_1e_9() {
    let (p, f) = chapter4();
    let cal = ch4_calibrated();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("calibrated.json");
    std::fs::write(&path, serde_json::to_string(cal).unwrap()).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(
        text.starts_with("{\"decoder\":\"calibrated\""),
        "{}",
        &text[..40]
    );
    let loaded = Calibration::from_json_file(&path).unwrap();
    // JSON keeps every number to within an ulp or so (serde_json's parser is
    // not correctly rounded); recomputing from the same haltere and field
    // parameters gives the same tables again.
    let again = calibrated(&p, &f);
    let close = |a: &CalibratedTables, b: &CalibratedTables| {
        assert_eq!(a.haltere, b.haltere);
        assert_eq!(a.sensilla, b.sensilla);
        for k in 0..3 {
            assert!((a.full_scale[k] - b.full_scale[k]).abs() <= 1e-9);
        }
        for s in 0..2 {
            assert_eq!(a.sides[s].omega1, b.sides[s].omega1);
            assert_eq!(a.sides[s].features.len(), b.sides[s].features.len());
            assert!(!a.sides[s].features.is_empty());
            for (x, y) in a.sides[s].features.iter().zip(&b.sides[s].features) {
                assert_eq!(x.len(), y.len(), "side {s}");
                assert!(!x.is_empty(), "side {s}");
                for m in 0..x.len() {
                    assert!((x[m] - y[m]).abs() <= 1e-9, "side {s}: {x:?} vs {y:?}");
                }
            }
        }
    };
    close(tables(&loaded), tables(&again));
    close(tables(&loaded), tables(cal));
    // Recomputation is deterministic: the very same table (interned once).
    assert!(std::ptr::eq(tables(&again), tables(cal)));
    // The loaded file decodes as the computed calibration.
    let w = ConstantRates(Vector3::new(1.0, -0.7, 0.9));
    let run_with = |c: &Calibration| {
        run(&p, &f, build_decoder(&p, c, None).unwrap(), &w, 0.05, false)
            .unwrap()
            .cycles
    };
    let (x, y) = (run_with(&loaded), run_with(cal));
    assert_eq!(x.len(), y.len());
    // 0.05 s at the 200 Hz beat: 10 stroke cycles, the last may stay open.
    assert!(x.len() >= 9, "{} cycles", x.len());
    for (a, b) in x.iter().zip(&y) {
        for k in 0..3 {
            assert!((a.body[k] - b.body[k]).abs() <= 1e-9, "{a:?} vs {b:?}");
        }
    }
}

#[test]
fn a_calibration_for_other_settings_is_refused_by_name() {
    let (p, _) = chapter4();
    let cal = ch4_calibrated();
    let err = |q: HaltereParams| match build_decoder(&q, cal, None) {
        Ok(_) => panic!("accepted {q:?}"),
        Err(e) => e,
    };
    let e = err(HaltereParams { dt: 2.5e-5, ..p });
    assert_eq!(e.field, "dt", "{e}");
    let e = err(HaltereParams {
        beat_freq_hz: 150.0,
        natural_freq_hz: 300.0,
        ..p
    });
    assert_eq!(e.field, "beat_freq_hz", "{e}");
    let e = err(HaltereParams {
        stroke: StrokeForm::Triangle,
        ..p
    });
    assert_eq!(e.field, "stroke", "{e}");
    // A field other than the calibration's is refused too.
    let t = tables(cal);
    let e = t
        .check_matches(
            &p,
            Some(&CampaniformParams {
                count: 22,
                ..CampaniformParams::default()
            }),
        )
        .unwrap_err();
    assert_eq!(e.field, "count", "{e}");
    assert!(t
        .check_matches(&p, Some(&CampaniformParams::default()))
        .is_ok());
}

/// The calibrated decoder reads only spikes: the decoding stage (what the
/// `rate_decoding` node and the embedded loop run) takes afferents without
/// the deflection θ for it and decodes the rate, while a decoder of θ still
/// refuses them.
#[test]
fn the_decoding_stage_takes_spike_only_afferents_for_the_calibrated_decoder() {
    use haltere_msgs::{Header, Imu, Time, Vector3 as V3};
    use haltere_sensing::stage::{SensingParams, SensingStage};
    use rate_decoding::stage::{AfferentsRejected, DecodingParams, DecodingStage};
    let (haltere, campaniform) = chapter4();
    let mut sensing = SensingStage::new(SensingParams {
        haltere,
        campaniform,
        include_deflection: false,
        ..Default::default()
    })
    .unwrap();
    let stage = |kind: DecoderKind, cal: Calibration| {
        DecodingStage::new(
            DecodingParams {
                haltere,
                campaniform,
                decoder: kind,
                ..Default::default()
            },
            cal,
        )
        .unwrap()
    };
    let mut cal_stage = stage(DecoderKind::Calibrated, *ch4_calibrated());
    let mid = calibrate(
        DecoderKind::Midstroke,
        &haltere,
        &campaniform,
        &CalibrationSpec::default(),
    )
    .unwrap();
    let mut mid_stage = stage(DecoderKind::Midstroke, mid);
    // A constant FLU rate (0.6, −0.5, 0.8) rad/s at 1 kHz for 0.1 s.
    let flu = [0.6, -0.5, 0.8];
    let mut last = None;
    for k in 0..=100i64 {
        let imu = Imu {
            header: Header::new(Time::from_nanos(k * 1_000_000).unwrap(), "base_link"),
            angular_velocity: V3 {
                x: flu[0],
                y: flu[1],
                z: flu[2],
            },
            ..Default::default()
        };
        for side in sensing.push(&imu).unwrap().afferents.into_iter().flatten() {
            assert!(matches!(
                mid_stage.push(side.clone()),
                Err(AfferentsRejected::NoDeflection(_))
            ));
            for c in cal_stage.push(side).unwrap().cycles {
                last = Some(c.imu.angular_velocity);
            }
        }
    }
    let v = last.expect("decoded cycles");
    let norm: f64 = flu[0] * flu[0] + flu[1] * flu[1] + flu[2] * flu[2];
    for (got, want) in [v.x, v.y, v.z].into_iter().zip(flu) {
        assert!((got - want).abs() < 0.10 * norm.sqrt(), "{v:?} vs {flu:?}");
    }
}
