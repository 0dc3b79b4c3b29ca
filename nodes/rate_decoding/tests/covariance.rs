//! The output covariance is the decoder's measured error, saturation beyond
//! full scale is flagged, and the mounting rotation turns rates and
//! covariance into the robot's frame (`rate_decoding::covariance`,
//! `rate_decoding::stage`).

use haltere_msgs::{DiagnosticStatus, Header, Imu, Time, Vector3};
use haltere_sensing::campaniform::CampaniformParams;
use haltere_sensing::stage::{SensingParams, SensingStage};
use haltere_sensing::HaltereParams;
use rate_decoding::accuracy::ConstantRateSpec;
use rate_decoding::covariance::{cycle_errors, ErrorModel, ErrorModelSpec};
use rate_decoding::stage::{DecodedCycle, DecodingParams, DecodingStage, DiagnosticsWindow};
use rate_decoding::{calibrate, CalibrationSpec, DecoderKind};

fn stage(kind: DecoderKind, variance: f64, rpy: [f64; 3]) -> DecodingStage {
    let (haltere, campaniform) = (HaltereParams::default(), CampaniformParams::default());
    let cal = calibrate(kind, &haltere, &campaniform, &CalibrationSpec::default()).unwrap();
    DecodingStage::new(
        DecodingParams {
            haltere,
            campaniform,
            decoder: kind,
            angular_velocity_variance: variance,
            mounting_rpy: rpy,
            ..Default::default()
        },
        cal,
    )
    .unwrap()
}

/// A constant FLU rate (rad/s) at 1 kHz for `ms` ms through the sensing
/// stage into `stage`: every decoded cycle.
fn feed(stage: &mut DecodingStage, w_flu: [f64; 3], ms: i64) -> Vec<DecodedCycle> {
    let mut sensing = SensingStage::new(SensingParams::default()).unwrap();
    let mut out = Vec::new();
    for k in 0..=ms {
        let imu = Imu {
            header: Header::new(Time::from_nanos(k * 1_000_000).unwrap(), "base_link"),
            angular_velocity: Vector3 {
                x: w_flu[0],
                y: w_flu[1],
                z: w_flu[2],
            },
            ..Default::default()
        };
        for side in sensing.push(&imu).unwrap().afferents.into_iter().flatten() {
            out.extend(stage.push(side).unwrap().cycles);
        }
    }
    out
}

fn diag(c: &[f64; 9]) -> [f64; 3] {
    [c[0], c[4], c[8]]
}

fn frd(v: &Vector3) -> [f64; 3] {
    [v.x, -v.y, -v.z]
}

/// Held out: the error model the stage measured (seed 1) against the errors
/// of other rates (seeds 2 and 3), per axis, as Σ e² / Σ σ²(ŵ) over the
/// unsaturated cycles. The mean of e² is carried by its tail (a few cycles
/// near full scale), so a 400-rate measurement pins it to a factor of about
/// two (seed 1 against 2 and 3 here: 0.38–0.55 for the calibrated decoder,
/// whose seed-1 table is the conservative one, 0.75–0.97 for the printed);
/// the test asks for a factor of three. That the variance grows with |ω| where the errors
/// do is checked on the table itself.
#[test]
fn the_covariance_is_the_measured_error_of_the_decoder_in_use() {
    let (haltere, field) = (HaltereParams::default(), CampaniformParams::default());
    for kind in [DecoderKind::Calibrated, DecoderKind::Campaniform] {
        let s = stage(kind, -1.0, [0.0; 3]);
        let m = s.error_model();
        assert_eq!(m.decoder, kind);
        for seed in [2, 3] {
            let rates = ConstantRateSpec {
                seed,
                ..ErrorModelSpec::default().rates
            };
            let errors =
                cycle_errors(&haltere, &field, s.calibration(), m.full_scale, &rates).unwrap();
            let kept: Vec<_> = errors.iter().filter(|(w, _)| !m.is_saturated(w)).collect();
            assert!(kept.len() > 1500, "{}", kept.len());
            for i in 0..3 {
                let e2: f64 = kept.iter().map(|(_, e)| e[i] * e[i]).sum();
                let v: f64 = kept.iter().map(|(w, _)| m.variance(w)[i]).sum();
                let ratio = e2 / v;
                eprintln!("{} seed {seed} axis {i}: Σe²/Σσ² = {ratio:.3}", kind.name());
                assert!(
                    (1.0 / 3.0..3.0).contains(&ratio),
                    "{} axis {i}: {ratio}",
                    kind.name()
                );
            }
        }
        // The printed decoder's error grows with |ω| (the bias of 4-7); the
        // table follows it from the slowest to the fastest bin.
        if kind == DecoderKind::Campaniform {
            let (lo, hi) = (&m.bins[0], &m.bins[m.bins.len() - 1]);
            for i in 0..3 {
                assert!(hi.variance[i] > 20.0 * lo.variance[i], "{:?}", m.bins);
            }
        }
    }
}

/// Recomputed from the same settings, the model is the same to the bit.
#[test]
fn the_error_model_is_deterministic() {
    let (haltere, field) = (HaltereParams::default(), CampaniformParams::default());
    let cal = calibrate(
        DecoderKind::Campaniform,
        &haltere,
        &field,
        &CalibrationSpec::default(),
    )
    .unwrap();
    let spec = ErrorModelSpec::default();
    let a = ErrorModel::measure(&haltere, &field, &cal, &spec).unwrap();
    let b = ErrorModel::measure(&haltere, &field, &cal, &spec).unwrap();
    assert_eq!(a, b);
    assert_eq!(a.bins.len(), rate_decoding::covariance::BINS);
}

/// Every Imu carries the model's variance at its decoded rate and the change
/// from the previous reading on the diagonal, the true error is within it,
/// and `angular_velocity_variance` ≥ 0 overrides it.
#[test]
fn the_imu_covariance_follows_the_model_and_the_parameter_overrides_it() {
    let w = [0.6, -0.5, 0.8];
    let mut s = stage(DecoderKind::Calibrated, -1.0, [0.0; 3]);
    let out = feed(&mut s, w, 150);
    assert!(out.len() >= 25, "{}", out.len());
    for pair in out[2..].windows(2) {
        let (prev, c) = (frd(&pair[0].imu.angular_velocity), &pair[1]);
        let got = frd(&c.imu.angular_velocity);
        let dw: [f64; 3] = std::array::from_fn(|i| got[i] - prev[i]);
        let (v, saturated) = s.variance_with_change(&got, &dw);
        assert!(!saturated && !c.saturated);
        let cov = c.imu.angular_velocity_covariance;
        assert_eq!(diag(&cov), v);
        assert!([1, 2, 3, 5, 6, 7].iter().all(|&k| cov[k] == 0.0), "{cov:?}");
        let truth = [w[0], -w[1], -w[2]];
        for i in 0..3 {
            let e = got[i] - truth[i];
            assert!(e * e < 16.0 * v[i], "axis {i}: error {e}, σ² {}", v[i]);
        }
    }
    let mut fixed = stage(DecoderKind::Calibrated, 0.0125, [0.0; 3]);
    let out = feed(&mut fixed, w, 60);
    // 60 ms at the 200 Hz beat: 12 stroke cycles, the first and last may stay open.
    assert!(out.len() >= 10, "{}", out.len());
    for c in &out[1..] {
        assert_eq!(diag(&c.imu.angular_velocity_covariance), [0.0125; 3]);
    }
}

/// A rate beyond full scale: every cycle saturated, its covariance raised by
/// the range², counted, and `/diagnostics` WARN with `saturated_cycles`;
/// then rates inside the range: no more saturated cycles, OK.
#[test]
fn cycles_beyond_full_scale_are_flagged_raised_and_counted() {
    for kind in [DecoderKind::Calibrated, DecoderKind::Campaniform] {
        let mut s = stage(kind, -1.0, [0.0; 3]);
        let fs = s.error_model().full_scale;
        let mut window = DiagnosticsWindow::default();
        window.status(&s, 0.0);
        // Roll at twice its range.
        let out = feed(&mut s, [2.0 * fs[0], 0.0, 0.0], 100);
        // 100 ms at the 200 Hz beat: 20 stroke cycles, at most two left open.
        assert!(out.len() >= 18, "{}: {}", kind.name(), out.len());
        let late = &out[3..];
        assert!(late.iter().all(|c| c.saturated), "{}", kind.name());
        for c in late {
            let d = diag(&c.imu.angular_velocity_covariance);
            assert!((0..3).all(|i| d[i] >= fs[i] * fs[i]), "{d:?}");
        }
        let n = out.iter().filter(|c| c.saturated).count() as u64;
        assert_eq!(s.saturated(), n);
        let status = window.status(&s, 1.0);
        let value = |st: &DiagnosticStatus, k: &str| {
            st.values.iter().find(|v| v.key == k).unwrap().value.clone()
        };
        assert_eq!(status.level, DiagnosticStatus::WARN, "{status:?}");
        assert!(status.message.contains("full scale"), "{}", status.message);
        assert_eq!(value(&status, "saturated_cycles"), n.to_string());
        // Inside the range (a fresh sensing start: the decoder restarts).
        s.reset();
        let out = feed(&mut s, [0.3 * fs[0], 0.2 * fs[1], -0.3 * fs[2]], 100);
        assert!(out.len() >= 18, "{}: {}", kind.name(), out.len());
        assert!(out.iter().all(|c| !c.saturated), "{}", kind.name());
        let status = window.status(&s, 2.0);
        assert_eq!(status.level, DiagnosticStatus::OK, "{status:?}");
        assert_eq!(value(&status, "saturated_cycles"), n.to_string());
    }
}

/// The mounting rotation: identity bit for bit, a yaw of +90° maps the
/// rates (x, y, z) to (−y, x, z) and the covariance diagonal with them, a
/// roll of 180° to (x, −y, −z); a general one rotates the covariance as
/// R Σ Rᵀ (symmetric, same trace).
#[test]
fn the_mounting_rotation_turns_rates_and_covariance_into_the_robot_frame() {
    use std::f64::consts::{FRAC_PI_2, PI};
    let w = [0.6, -0.5, 0.8];
    let base = feed(&mut stage(DecoderKind::Campaniform, -1.0, [0.0; 3]), w, 80);
    let plain = {
        let (haltere, campaniform) = (HaltereParams::default(), CampaniformParams::default());
        let cal = calibrate(
            DecoderKind::Campaniform,
            &haltere,
            &campaniform,
            &CalibrationSpec::default(),
        )
        .unwrap();
        let p = DecodingParams {
            decoder: DecoderKind::Campaniform,
            ..Default::default()
        };
        assert_eq!(p.mounting_rpy, [0.0; 3]);
        feed(&mut DecodingStage::new(p, cal).unwrap(), w, 80)
    };
    assert_eq!(base, plain, "the identity is bit-exact");
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * (1.0 + b.abs());
    let yawed = feed(
        &mut stage(DecoderKind::Campaniform, -1.0, [0.0, 0.0, FRAC_PI_2]),
        w,
        80,
    );
    let rolled = feed(
        &mut stage(DecoderKind::Campaniform, -1.0, [PI, 0.0, 0.0]),
        w,
        80,
    );
    let general = feed(
        &mut stage(DecoderKind::Campaniform, -1.0, [0.3, -0.7, 2.0]),
        w,
        80,
    );
    // 80 ms at the 200 Hz beat: 16 stroke cycles, at most two left open.
    assert!(base.len() >= 14, "{}", base.len());
    assert_eq!(base.len(), yawed.len());
    assert_eq!(base.len(), rolled.len());
    assert_eq!(base.len(), general.len());
    for (((b, y), r), g) in base.iter().zip(&yawed).zip(&rolled).zip(&general) {
        let (bw, yw, rw) = (
            &b.imu.angular_velocity,
            &y.imu.angular_velocity,
            &r.imu.angular_velocity,
        );
        assert!(close(yw.x, -bw.y) && close(yw.y, bw.x) && close(yw.z, bw.z));
        assert!(close(rw.x, bw.x) && close(rw.y, -bw.y) && close(rw.z, -bw.z));
        let (bc, yc, gc) = (
            b.imu.angular_velocity_covariance,
            y.imu.angular_velocity_covariance,
            g.imu.angular_velocity_covariance,
        );
        assert!(close(yc[0], bc[4]) && close(yc[4], bc[0]) && close(yc[8], bc[8]));
        assert!(yc[1].abs() < 1e-12 * bc[0]);
        let gw = &g.imu.angular_velocity;
        let norm = |v: &Vector3| (v.x * v.x + v.y * v.y + v.z * v.z).sqrt();
        assert!(close(norm(gw), norm(bw)));
        assert!(close(gc[0] + gc[4] + gc[8], bc[0] + bc[4] + bc[8]));
        assert!(close(gc[1], gc[3]) && close(gc[2], gc[6]) && close(gc[5], gc[7]));
        assert!(gc[1].abs() > 0.0, "off-diagonal terms appear: {gc:?}");
    }
}

/// A mounting angle that is not finite is refused by name.
#[test]
fn a_non_finite_mounting_angle_is_refused_naming_the_field() {
    for bad in [f64::NAN, f64::INFINITY] {
        let p = DecodingParams {
            mounting_rpy: [0.0, bad, 0.0],
            ..Default::default()
        };
        let e = p.validate().unwrap_err();
        assert_eq!(e.field, "mounting_rpy");
        assert!(e.to_string().contains("element 1"), "{e}");
    }
}
