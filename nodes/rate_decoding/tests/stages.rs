//! The sensing and decoding stages (afferents framed per stroke cycle, as
//! the nodes exchange them) decode what the decoder computes when it is fed
//! every haltere step directly: bit for bit for the spike and mid-stroke
//! decoders; within 1e-12 for the demodulator, which reads the step times
//! that the decoding stage rebuilds from the stamp and stroke phase
//! (`c·T + φ₀/ωh + k·dt`, not the stream's own `k·dt`).

use haltere_frames::BodyFrd;
use haltere_msgs::DiagnosticStatus;
use haltere_msgs::{Header, Imu, Time, Vector3};
use haltere_sensing::campaniform::{CampaniformPair, CampaniformParams};
use haltere_sensing::stage::{SensingParams, SensingStage};
use haltere_sensing::streaming::{RateSample, RateStream, StreamParams};
use haltere_sensing::HaltereParams;
use rate_decoding::stage::{DecodingParams, DecodingStage, DiagnosticsWindow};
use rate_decoding::{
    build_decoder, calibrate, AfferentStep, CalibrationSpec, DecoderKind, SideSample,
};

/// Time-varying FLU rates, rad/s, sampled at 1 kHz for 0.3 s.
fn samples() -> Vec<(i64, [f64; 3])> {
    (0..=300)
        .map(|k| {
            let t = k as f64 * 1e-3;
            let w = [
                1.2 * (9.0 * t).sin(),
                -0.8 + 0.5 * (14.0 * t).cos(),
                0.9 * (6.0 * t).sin() + 0.3,
            ];
            (k * 1_000_000, w)
        })
        .collect()
}

fn imu(t_ns: i64, w: [f64; 3]) -> Imu {
    Imu {
        header: Header::new(Time::from_nanos(t_ns).unwrap(), "base_link"),
        angular_velocity: Vector3 {
            x: w[0],
            y: w[1],
            z: w[2],
        },
        ..Default::default()
    }
}

/// (stamp ns, FLU rates) of every estimate, decoder fed step by step.
fn direct(kind: DecoderKind) -> Vec<(i64, [f64; 3])> {
    let p = HaltereParams::default();
    let field = CampaniformParams::default();
    let cal = calibrate(kind, &p, &field, &CalibrationSpec::default()).unwrap();
    let mut decoder = build_decoder(&p, &cal, None).unwrap();
    let mut stream = RateStream::new(p, StreamParams::default()).unwrap();
    let mut fields = CampaniformPair::new(&field).unwrap();
    let mut out = Vec::new();
    for (t_ns, w) in samples() {
        let mut estimates = Vec::new();
        let v = Vector3 {
            x: w[0],
            y: w[1],
            z: w[2],
        };
        let s = RateSample {
            t_ns,
            w: v.to_body_frd(),
        };
        stream
            .push(s, |s| {
                let spikes = fields.step([s.end[0].theta, s.end[1].theta]);
                let step = AfferentStep {
                    t_start: s.t_start,
                    dt: s.dt,
                    sides: [0, 1].map(|i| SideSample {
                        spikes: spikes[i],
                        start: s.start[i],
                        end: s.end[i],
                    }),
                };
                estimates.extend(decoder.push(&step));
            })
            .unwrap();
        for e in estimates {
            let w = Vector3::from_body_frd(&BodyFrd::new(e.body[0], e.body[1], e.body[2]));
            let stamp = (0.5 * (e.t_start + e.t_end) * 1e9).round() as i64;
            out.push((stamp, [w.x, w.y, w.z]));
        }
    }
    out
}

fn staged(kind: DecoderKind) -> Vec<(i64, [f64; 3])> {
    let haltere = HaltereParams::default();
    let campaniform = CampaniformParams::default();
    let cal = calibrate(kind, &haltere, &campaniform, &CalibrationSpec::default()).unwrap();
    let mut sensing = SensingStage::new(SensingParams {
        haltere,
        campaniform,
        include_deflection: kind != DecoderKind::Campaniform,
        ..Default::default()
    })
    .unwrap();
    let mut decoding = DecodingStage::new(
        DecodingParams {
            haltere,
            campaniform,
            decoder: kind,
            ..Default::default()
        },
        cal,
    )
    .unwrap();
    let mut out = Vec::new();
    for (t_ns, w) in samples() {
        for side in sensing
            .push(&imu(t_ns, w))
            .unwrap()
            .afferents
            .into_iter()
            .flatten()
        {
            for c in decoding.push(side).unwrap().cycles {
                let v = c.imu.angular_velocity;
                assert_eq!(c.imu.header.stamp, c.cycle.header.stamp);
                assert!(c.cycle.start < c.cycle.end && c.cycle.end <= c.cycle.available);
                out.push((c.imu.header.stamp.as_nanos(), [v.x, v.y, v.z]));
            }
        }
    }
    out
}

#[test]
fn framing_the_steps_per_stroke_cycle_changes_no_estimate() {
    for kind in [
        DecoderKind::Campaniform,
        DecoderKind::Midstroke,
        DecoderKind::Demod,
    ] {
        let d = direct(kind);
        let s = staged(kind);
        // The stages hold back the last cycle until its afferents close.
        assert!(
            s.len() + 1 >= d.len() && s.len() <= d.len() && s.len() > 50,
            "{kind:?}"
        );
        for (a, b) in s.iter().zip(&d) {
            assert_eq!(a.0, b.0, "{kind:?}: stamps");
            if kind == DecoderKind::Demod {
                for i in 0..3 {
                    assert!(
                        (a.1[i] - b.1[i]).abs() <= 1e-12 * b.1[i].abs().max(1.0),
                        "{a:?} {b:?}"
                    );
                }
            } else {
                assert_eq!(a.1, b.1, "{kind:?}");
            }
        }
    }
}

/// The printed decoder calibrated for the default settings, its stage
/// parameters and a sensing stage with the same settings.
fn printed_decoding() -> (DecodingParams, rate_decoding::Calibration, SensingStage) {
    let haltere = HaltereParams::default();
    let campaniform = CampaniformParams::default();
    let kind = DecoderKind::Campaniform;
    let cal = calibrate(kind, &haltere, &campaniform, &CalibrationSpec::default()).unwrap();
    let params = DecodingParams {
        haltere,
        campaniform,
        decoder: kind,
        ..Default::default()
    };
    let sensing = SensingStage::new(SensingParams {
        haltere,
        campaniform,
        ..Default::default()
    })
    .unwrap();
    (params, cal, sensing)
}

/// Afferents from a sensing side with other settings than the decoder's
/// calibration are refused with the field named, counted, and leave the
/// stage decoding the matching ones as before.
#[test]
fn afferents_from_other_settings_are_refused_by_field_and_counted() {
    let (params, cal, mut sensing) = printed_decoding();
    let (haltere, campaniform) = (params.haltere, params.campaniform);
    let mut good = Vec::new();
    for (t_ns, w) in samples().into_iter().take(60) {
        good.extend(
            sensing
                .push(&imu(t_ns, w))
                .unwrap()
                .afferents
                .into_iter()
                .flatten(),
        );
    }
    assert!(good.len() >= 4, "{}", good.len());
    assert_ne!(good[0].settings_hash, 0);
    assert_eq!(good[0].beat_freq_hz, haltere.beat_freq_hz);
    let mut stage = DecodingStage::new(params.clone(), cal).unwrap();
    assert_eq!(stage.settings_hash(), good[0].settings_hash);
    let mut window = DiagnosticsWindow::default();
    assert_eq!(window.status(&stage, 0.0).level, DiagnosticStatus::WARN);

    let other = HaltereParams {
        damping_ratio: haltere.damping_ratio * 1.5,
        ..haltere
    };
    type Spoil = fn(&mut haltere_msgs::HaltereAfferents, u64);
    let cases: [(&str, Spoil); 4] = [
        ("dt", |m, _| m.dt *= 2.0),
        ("num_sensilla", |m, _| m.num_sensilla += 1),
        ("beat_freq_hz", |m, _| m.beat_freq_hz = 180.0),
        ("settings_hash", |m, h| m.settings_hash = h),
    ];
    let other_hash = haltere_sensing::stage::settings_hash(&other, &campaniform);
    assert_ne!(other_hash, stage.settings_hash());
    for (field, spoil) in cases {
        let mut m = good[0].clone();
        spoil(&mut m, other_hash);
        let e = stage.push(m).unwrap_err();
        assert!(e.to_string().contains(field), "{field}: {e}");
        assert_eq!(e.reason(), format!("mismatch_{field}"));
    }
    let r = *stage.refusals();
    assert_eq!(
        (
            r.mismatch_dt,
            r.mismatch_num_sensilla,
            r.mismatch_beat_freq_hz,
            r.mismatch_settings_hash,
            r.total()
        ),
        (1, 1, 1, 1, 4)
    );
    let status = window.status(&stage, 1.0);
    assert_eq!(status.level, DiagnosticStatus::ERROR, "{status:?}");
    let value = |s: &DiagnosticStatus, k: &str| {
        s.values
            .iter()
            .find(|v| v.key == k)
            .map(|v| v.value.clone())
            .unwrap()
    };
    assert_eq!(value(&status, "refused_mismatch_dt"), "1");
    assert_eq!(value(&status, "decoder"), "campaniform");
    assert_eq!(value(&status, "calibration_id").len(), 16);
    // The refusals changed nothing: the same afferents decode as in a fresh stage.
    let mut fresh = DecodingStage::new(params, cal).unwrap();
    for m in good {
        let a = stage.push(m.clone()).unwrap();
        let b = fresh.push(m).unwrap();
        assert_eq!(a, b);
    }
    // Unstated settings (0, e.g. a third-party sender) are not checked.
    assert_eq!(fresh.refusals().total(), 0);
    let status = window.status(&stage, 2.0);
    assert_eq!(status.level, DiagnosticStatus::OK, "{status:?}");
    assert_eq!(value(&status, "cycles_dropped"), "0");
    let outputs: f64 = value(&status, "output_rate_hz").parse().unwrap();
    assert_eq!(outputs, stage.outputs() as f64);
}

/// The time rules (issue 12 §1): strays stamped an hour ahead with a stroke
/// cycle of 4e9, empty messages and repeats, interleaved with a clean
/// stream, are refused and counted, and the clean stream decodes bit for bit
/// as without them; a real jump of 10 s is taken once 5 consecutive
/// messages of a side confirm it, and decoding resumes on the new base.
#[test]
fn strays_empties_and_repeats_are_refused_and_a_confirmed_jump_is_taken() {
    let (params, cal, mut sensing) = printed_decoding();
    let haltere = params.haltere;
    let good: Vec<_> = samples()
        .into_iter()
        .flat_map(|(t_ns, w)| sensing.push(&imu(t_ns, w)).unwrap().afferents)
        .flatten()
        .collect();
    assert!(good.len() > 100, "{}", good.len());
    let mut clean = DecodingStage::new(params.clone(), cal).unwrap();
    let mut hostile = DecodingStage::new(params, cal).unwrap();
    let mut window = DiagnosticsWindow::default();
    window.status(&hostile, 0.0);
    let hour_ns = 3_600_000_000_000;
    let mut refused = 0;
    for (k, m) in good.iter().enumerate() {
        let expected = clean.push(m.clone()).unwrap();
        assert_eq!(hostile.push(m.clone()).unwrap(), expected, "message {k}");
        if k < 4 {
            continue;
        }
        let mut stray = m.clone();
        stray.stroke_cycle = 4_000_000_000;
        stray.header.stamp = Time::from_nanos(m.header.stamp.as_nanos() + hour_ns).unwrap();
        let mut empty = m.clone();
        empty.spike_counts.clear();
        empty.stroke_phase.clear();
        for bad in [stray, empty, m.clone()] {
            assert!(hostile.push(bad).is_err(), "message {k}");
            refused += 1;
        }
    }
    let r = *hostile.refusals();
    assert_eq!(r.total(), refused);
    assert!(r.time > 0 && r.invalid > 0, "{r:?}");
    assert_eq!(hostile.assembly(), clean.assembly(), "no restart, no drop");
    // Refused in time or as malformed: a WARN, not the settings ERROR.
    let status = window.status(&hostile, 1.0);
    assert_eq!(status.level, DiagnosticStatus::WARN, "{status:?}");
    let time = status.values.iter().find(|v| v.key == "refused_time");
    assert_eq!(time.map(|v| v.value.clone()), Some(r.time.to_string()));

    // The same stream 10 s later (stamps and stroke cycles): refused until
    // 5 consecutive messages of a side confirm the jump, then decoded.
    let period_cycles = (10.0 / haltere.period()).round() as u32;
    let mut outputs_after = 0;
    let mut refused_jump = 0;
    for m in &good {
        let mut j = m.clone();
        j.stroke_cycle += period_cycles;
        j.header.stamp = Time::from_nanos(m.header.stamp.as_nanos() + 10_000_000_000).unwrap();
        match hostile.push(j) {
            Ok(o) => outputs_after += o.cycles.len(),
            Err(e) => {
                assert_eq!(e.reason(), "time", "{e}");
                refused_jump += 1;
            }
        }
    }
    assert_eq!(refused_jump, 2 * 4, "the first 4 messages of each side");
    assert!(
        outputs_after + 8 >= clean.outputs() as usize,
        "{outputs_after}"
    );
}
