//! The haltere gyro graph (both node processes, real DDS) against real ROS 2
//! peers: rclpy (Kilted, Fast DDS) and a plain Cyclone DDS participant.
//! Each test has its own ROS_DOMAIN_ID (80–119 belong to these tests).
//!
//! Needs the venv: `scripts/setup_python.sh`.

use std::process::Stdio;
use std::time::Instant;

use haltere_system_tests::{
    embedded_gyro_with, node_bin_dir, python, sent_rates, stamped_rates, Graph, GyroOut,
};
use rate_decoding::DecoderKind;
use serde_json::Value;

fn read_json(path: &std::path::Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn tmp(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("haltere_system_tests_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// The parameter names the rclpy peer listed for `node`.
fn param_names<'a>(v: &'a Value, node: &str) -> Vec<&'a str> {
    v[node]["names"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n.as_str().unwrap())
        .collect()
}

fn assert_clean_exit(graph: &mut Graph) {
    for (name, code) in graph.stop() {
        assert_eq!(code, Some(0), "{name} did not exit cleanly on SIGINT");
    }
}

/// (a) rclpy publishes truth Imu at 1 kHz (constant rates for 0.3 s, then
/// the Ch. 4 case for 0.2 s) and receives `/haltere/imu`; every decoded rate
/// and its covariance equal the embedded pipeline's for the same samples
/// (the default decoder, `calibrated`).
#[test]
fn rclpy_truth_imu_in_haltere_imu_out_equals_the_embedded_pipeline() {
    let received = feed_and_compare(80, DecoderKind::Calibrated, &[]);
    // The launched gyro reads the combined constant rate within the
    // constant-rate targets of docs/chapter4.md (median < 3 % of |ω|).
    let err = constant_phase_median_errors(&received);
    eprintln!("calibrated, median error per axis (% of |ω|): {err:.2?}");
    assert!(err.iter().all(|e| *e < 3.0), "{err:?}");
}

/// (a) with the dissertation's printed decoder, `decoder:=campaniform`.
#[test]
fn printed_decoder_over_the_graph_equals_the_embedded_pipeline() {
    let received = feed_and_compare(91, DecoderKind::Campaniform, &[]);
    // The printed (4-7) subtracts |Ω3| twice under combined rates: yaw is
    // biased low (docs/chapter4.md), which the calibrated decoder removes.
    let err = constant_phase_median_errors(&received);
    eprintln!("printed (4-7), median error per axis (% of |ω|): {err:.2?}");
    assert!(err[2] > 10.0, "{err:?}");
}

/// The constant truth of `gyro_peer.py feed` (`CONSTANT_FRD` (0.8, −0.5,
/// 1.2) rad/s), in FLU as on the wire.
const CONSTANT_FLU: [f64; 3] = [0.8, 0.5, -1.2];

/// Median |ω̂ᵢ − ωᵢ| / |ω| per FLU axis, %, over the outputs stamped
/// 0.05–0.28 s into the 0.3 s constant phase (past the first cycles and
/// the decoder's latency, before the Ch. 4 case begins).
fn constant_phase_median_errors(received: &[(i64, [f64; 3])]) -> [f64; 3] {
    let t0 = 100_000_000_000; // gyro_peer.py's BASE_SEC: t = 0 of the feed
    let norm = CONSTANT_FLU.iter().map(|w| w * w).sum::<f64>().sqrt();
    let settled: Vec<&[f64; 3]> = received
        .iter()
        .filter(|(t, _)| (50_000_000..280_000_000).contains(&(t - t0)))
        .map(|(_, w)| w)
        .collect();
    assert!(settled.len() >= 30, "{} settled outputs", settled.len());
    [0, 1, 2].map(|k| {
        let mut e: Vec<f64> = settled
            .iter()
            .map(|w| (w[k] - CONSTANT_FLU[k]).abs() / norm * 100.0)
            .collect();
        e.sort_by(f64::total_cmp);
        e[e.len() / 2]
    })
}

/// (a) with `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST` for both nodes and the
/// rclpy peer: our participants advertise loopback only, and rclpy still
/// finds them and gets the same rates.
#[test]
fn the_localhost_discovery_range_talks_to_rclpy() {
    let _ = feed_and_compare(
        88,
        DecoderKind::Calibrated,
        &[("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")],
    );
}

/// `ROS_AUTOMATIC_DISCOVERY_RANGE=OFF` has no RustDDS equivalent: the node
/// refuses to start and names the variable (exit code 2).
#[test]
fn an_unsupported_discovery_range_is_refused_at_start_up() {
    let params =
        haltere_system_tests::repo_root().join("launch_configs/params/haltere_gyro.params.yaml");
    let out = std::process::Command::new(node_bin_dir().join("haltere_sensing"))
        .args(["--ros-args", "--params-file"])
        .arg(&params)
        .env("ROS_DOMAIN_ID", "89")
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "OFF")
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{text}");
    assert!(
        text.contains("ROS_AUTOMATIC_DISCOVERY_RANGE=\"OFF\""),
        "{text}"
    );
}

/// (a) with `decoder:=midstroke` (and `include_deflection:=true` on the
/// sensing node): the θ the afferents carry is decoded as in the embedded
/// pipeline.
#[test]
fn midstroke_decoder_over_the_graph_equals_the_embedded_pipeline() {
    let _ = feed_and_compare(84, DecoderKind::Midstroke, &[]);
}

/// (a) with `decoder:=demod`.
#[test]
fn demod_decoder_over_the_graph_equals_the_embedded_pipeline() {
    let _ = feed_and_compare(85, DecoderKind::Demod, &[]);
}

/// An unknown decoder name fails `rate_decoding` at start-up, naming the
/// parameter.
#[test]
fn an_invalid_decoder_name_is_refused_at_start_up() {
    let params =
        haltere_system_tests::repo_root().join("launch_configs/params/haltere_gyro.params.yaml");
    let out = std::process::Command::new(node_bin_dir().join("rate_decoding"))
        .arg("--ros-args")
        .arg("--params-file")
        .arg(&params)
        .args(["-p", "decoder:=kalman"])
        .env("ROS_DOMAIN_ID", "86")
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let text =
        String::from_utf8_lossy(&out.stderr).into_owned() + &String::from_utf8_lossy(&out.stdout);
    assert!(!out.status.success(), "decoder:=kalman accepted:\n{text}");
    assert!(
        text.contains("decoder"),
        "no reason naming the parameter:\n{text}"
    );
}

/// `decoder:=midstroke` while `haltere_sensing` leaves θ out of the afferents
/// (its default): `rate_decoding` says what to set, publishes nothing it
/// cannot decode, and keeps running (clean exit on SIGINT).
#[test]
fn a_theta_decoder_without_theta_in_the_afferents_says_how_to_enable_it() {
    let domain = 87;
    let logs = tmp("no_deflection_logs");
    let mut graph = Graph::start_logged(domain, &[], &["-p", "decoder:=midstroke"], &logs);
    let out = tmp("feed_no_deflection.json");
    let status = python(
        90,
        "gyro_peer.py",
        &["feed", out.to_str().unwrap(), "1000", "0.3", "0"],
        domain,
    )
    .status()
    .unwrap();
    assert_clean_exit(&mut graph);
    assert!(status.success(), "the rclpy peer failed: {status}");
    let v = read_json(&out);
    assert_eq!(v["sent"].as_array().unwrap().len(), 301);
    assert_eq!(v["received"].as_array().unwrap().len(), 0);
    let log = std::fs::read_to_string(logs.join("rate_decoding.log")).unwrap();
    assert!(
        log.contains("decoder 'midstroke' decodes the deflection")
            && log.contains("include_deflection:=true"),
        "rate_decoding log:\n{log}"
    );
}

/// Feeds the graph (rate_decoding with `decoder`; haltere_sensing with
/// `include_deflection` when the decoder reads θ) from rclpy and checks every
/// output against [`embedded_gyro_with`]; `env` goes to the nodes and to rclpy.
fn feed_and_compare(
    domain: u16,
    decoder: DecoderKind,
    env: &[(&str, &str)],
) -> Vec<(i64, [f64; 3])> {
    let started = Instant::now();
    let arg = format!("decoder:={}", decoder.name());
    let sensing: &[&str] = match decoder.needs_deflection() {
        false => &[],
        true => &["-p", "include_deflection:=true"],
    };
    let mut graph = Graph::start_in_env(domain, sensing, &["-p", &arg], env);
    let out = tmp(&format!("feed_{}_{domain}.json", decoder.name()));
    let status = python(
        90,
        "gyro_peer.py",
        &["feed", out.to_str().unwrap(), "1000", "0.3", "0.2"],
        domain,
    )
    .envs(env.iter().copied())
    .status()
    .unwrap();
    assert_clean_exit(&mut graph);
    assert!(status.success(), "the rclpy peer failed: {status}");
    let v = read_json(&out);
    let sent = sent_rates(&v);
    let received = v["received"].as_array().unwrap();
    let expected = embedded_gyro_with(decoder, &sent);
    eprintln!(
        "{}: sent {}, received {}, embedded {} ({:?})",
        decoder.name(),
        sent.len(),
        received.len(),
        expected.len(),
        started.elapsed()
    );
    // 0.5 s = 100 stroke cycles; the embedded run may close one or two more
    // at the end (the node publishes a cycle's afferents when the next starts).
    // A best-effort hop may lose a sample or two; each one received is matched
    // to the embedded output of the same stamp.
    assert!(
        received.len() >= 95 && received.len() <= expected.len(),
        "{} vs {}",
        received.len(),
        expected.len()
    );
    let mut last_stamp = i64::MIN;
    for (i, r) in received.iter().enumerate() {
        let stamp = r["stamp_ns"].as_i64().unwrap();
        assert!(stamp > last_stamp, "output {i}: stamps not increasing");
        last_stamp = stamp;
        let e = expected
            .iter()
            .find(|e| (stamp - e.stamp_ns).abs() <= 1_000)
            .unwrap_or_else(|| panic!("output {i}: stamp {stamp} not in the embedded output"));
        let w: Vec<f64> = r["w"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        for (k, (got, want)) in w.iter().zip(&e.w_flu).enumerate() {
            assert!(
                (got - want).abs() < 1e-9,
                "output {i} axis {k}: {got} vs {want}"
            );
        }
        assert_eq!(r["frame_id"], "base_link");
        assert_eq!(r["orientation_cov0"].as_f64(), Some(-1.0));
        assert_covariance(r, e, i);
        assert_eq!(
            r["a"][2].as_f64(),
            Some(9.80665),
            "linear acceleration passed through"
        );
    }
    // The constant part is decoded to the right sign on every axis.
    let first = &expected[20].w_flu;
    assert!(
        first[0] > 0.0 && first[1] > 0.0 && first[2] < 0.0,
        "{first:?}"
    );
    stamped_rates(received)
}

/// The received covariance is the embedded one (the measured error model
/// at the decoded rate), diagonal and positive.
fn assert_covariance(r: &Value, e: &GyroOut, i: usize) {
    let cov: Vec<f64> = r["w_cov"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    for (k, (got, want)) in cov.iter().zip(&e.cov).enumerate() {
        assert!(
            (got - want).abs() <= 1e-9 * want.abs().max(1e-12),
            "output {i} covariance[{k}]: {got} vs {want}"
        );
    }
    assert!([0, 4, 8].iter().all(|&k| cov[k] > 0.0), "{cov:?}");
}

/// rclpy feeds a constant roll of 12 rad/s FRD, beyond the calibrated
/// decoder's full-scale range (±4.89 rad/s roll for these settings): every
/// `/haltere/imu` carries the embedded covariance, raised past the range²,
/// and `/diagnostics` reports `saturated_cycles` at WARN.
#[test]
fn a_rate_beyond_full_scale_raises_the_covariance_and_is_reported_saturated() {
    let domain = 92;
    let mut graph = Graph::start(domain, &[]);
    let out = tmp("feed_saturated.json");
    let status = python(
        90,
        "gyro_peer.py",
        &[
            "feed",
            out.to_str().unwrap(),
            "1000",
            "1.5",
            "0",
            "12.0,0.0,0.0",
        ],
        domain,
    )
    .status()
    .unwrap();
    assert_clean_exit(&mut graph);
    assert!(status.success(), "the rclpy peer failed: {status}");
    let v = read_json(&out);
    let sent = sent_rates(&v);
    let expected = embedded_gyro_with(DecoderKind::Calibrated, &sent);
    let received = v["received"].as_array().unwrap();
    assert!(received.len() >= 250, "{} received", received.len());
    for (i, r) in received.iter().enumerate().skip(5) {
        let stamp = r["stamp_ns"].as_i64().unwrap();
        let e = expected
            .iter()
            .find(|e| (stamp - e.stamp_ns).abs() <= 1_000)
            .unwrap_or_else(|| panic!("output {i}: stamp {stamp} not in the embedded output"));
        assert_covariance(r, e, i);
        // Raised by at least the roll range², (0.8 · 6.11 rad/s)².
        assert!(r["w_cov"][0].as_f64().unwrap() > 23.0, "{r}");
    }
    let ours: Vec<&Value> = v["diagnostics"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|d| d["name"] == "rate_decoding: haltere gyro")
        .collect();
    let saturated = |d: &Value| {
        d["values"]["saturated_cycles"]
            .as_str()
            .unwrap()
            .parse::<u64>()
            .unwrap()
    };
    assert!(
        ours.iter().any(|d| d["level"] == 1
            && saturated(d) > 0
            && d["message"].as_str().unwrap().contains("full scale")),
        "{ours:?}"
    );
    let last = ours.last().unwrap();
    assert!(saturated(last) as usize >= received.len() - 10, "{last}");
}

/// `mounting_rpy:=[0, 0, π/2]` (the gyro yawed +90° on the robot): every
/// `/haltere/imu` is the embedded (unrotated) output turned into the
/// robot's frame, (x, y, z) → (−y, x, z), and its covariance diagonal with it.
#[test]
fn the_mounting_rotation_turns_the_output_into_the_robot_frame() {
    let domain = 94;
    let mut graph = Graph::start_with(
        domain,
        &[],
        &["-p", "mounting_rpy:=[0.0, 0.0, 1.5707963267948966]"],
    );
    let out = tmp("feed_mounting.json");
    let status = python(
        90,
        "gyro_peer.py",
        &["feed", out.to_str().unwrap(), "1000", "0.3", "0.2"],
        domain,
    )
    .status()
    .unwrap();
    assert_clean_exit(&mut graph);
    assert!(status.success(), "the rclpy peer failed: {status}");
    let v = read_json(&out);
    let sent = sent_rates(&v);
    let expected = embedded_gyro_with(DecoderKind::Calibrated, &sent);
    let received = v["received"].as_array().unwrap();
    assert!(received.len() >= 95, "{} received", received.len());
    let f = |r: &Value, k: &str, i: usize| r[k][i].as_f64().unwrap();
    for r in received {
        let stamp = r["stamp_ns"].as_i64().unwrap();
        let e = expected
            .iter()
            .find(|e| (stamp - e.stamp_ns).abs() <= 1_000)
            .unwrap_or_else(|| panic!("stamp {stamp} not in the embedded output"));
        let want = [-e.w_flu[1], e.w_flu[0], e.w_flu[2]];
        for (k, want) in want.iter().enumerate() {
            assert!((f(r, "w", k) - want).abs() < 1e-9, "{stamp} axis {k}: {r}");
        }
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs();
        assert!(close(f(r, "w_cov", 0), e.cov[4]), "{r}");
        assert!(close(f(r, "w_cov", 4), e.cov[0]), "{r}");
        assert!(close(f(r, "w_cov", 8), e.cov[8]), "{r}");
        assert!(f(r, "w_cov", 1).abs() <= 1e-12 * e.cov[0], "{r}");
    }
}

/// A mounting rotation that is not finite stops `rate_decoding` at
/// start-up with exit code 2, naming the parameter (no DDS traffic).
#[test]
fn a_non_finite_mounting_rotation_is_refused_at_start_up() {
    let params =
        haltere_system_tests::repo_root().join("launch_configs/params/haltere_gyro.params.yaml");
    let out = std::process::Command::new(node_bin_dir().join("rate_decoding"))
        .args(["--ros-args", "--params-file"])
        .arg(&params)
        .args(["-p", "mounting_rpy:=[0.0, .nan, 0.0]"])
        .env("ROS_DOMAIN_ID", "93")
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let text =
        String::from_utf8_lossy(&out.stderr).into_owned() + &String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(2), "{text}");
    assert!(text.contains("mounting_rpy"), "{text}");
}

/// (b) rclpy's graph API sees our nodes, topics and their types.
#[test]
fn rclpy_graph_api_sees_nodes_topics_and_types() {
    let mut graph = Graph::start(81, &[]);
    let out = tmp("graph.json");
    let status = python(60, "gyro_peer.py", &["graph", out.to_str().unwrap()], 81)
        .status()
        .unwrap();
    assert_clean_exit(&mut graph);
    let v = read_json(&out);
    assert!(status.success(), "graph incomplete: {v}");
    let topics = &v["topics"];
    assert!(topics["/haltere/imu"]
        .as_array()
        .unwrap()
        .iter()
        .any(|t| t == "sensor_msgs/msg/Imu"));
    assert!(topics["/haltere/left/afferents"]
        .as_array()
        .unwrap()
        .iter()
        .any(|t| t == "haltere_msgs/msg/HaltereAfferents"));
}

/// (c) rclpy lists, gets and sets our parameters; invalid values are refused
/// with a reason and change nothing.
#[test]
fn rclpy_lists_gets_and_sets_parameters_and_invalid_values_are_refused() {
    let mut graph = Graph::start(82, &[]);
    let out = tmp("params.json");
    let status = python(90, "gyro_peer.py", &["params", out.to_str().unwrap()], 82)
        .status()
        .unwrap();
    assert_clean_exit(&mut graph);
    assert!(status.success(), "the rclpy parameter client failed");
    let v = read_json(&out);
    let names = param_names(&v, "haltere_sensing");
    for want in [
        "haltere.beat_freq_hz",
        "haltere.dt",
        "campaniform.count",
        "stream.max_interp_gap",
        "publish_state",
        "use_sim_time",
    ] {
        assert!(names.contains(&want), "{want} not in {names:?}");
    }
    let names = param_names(&v, "rate_decoding");
    for want in [
        "decoder",
        "frame_id",
        "angular_velocity_variance",
        "mounting_rpy",
        "haltere.natural_freq_hz",
    ] {
        assert!(names.contains(&want), "{want} not in {names:?}");
    }
    assert_eq!(
        v["sensing_get"],
        serde_json::json!([200.0, "nonlinear", 110, false])
    );
    assert_eq!(v["set_valid"]["successful"], true);
    assert_eq!(v["after_valid"], serde_json::json!([380.0]));
    for bad in [
        "set_negative",
        "set_bad_enum",
        "set_wrong_type",
        "set_zero_count",
        "set_bad_decoder",
        "set_decoder_running",
    ] {
        assert_eq!(v[bad]["successful"], false, "{bad}: {}", v[bad]);
        assert!(
            !v[bad]["reason"].as_str().unwrap().is_empty(),
            "{bad} has no reason"
        );
    }
    assert!(
        v["set_negative"]["reason"]
            .as_str()
            .unwrap()
            .contains("natural_freq_hz"),
        "{}",
        v["set_negative"]
    );
    assert_eq!(
        v["after_invalid"],
        serde_json::json!([380.0, "nonlinear", 110])
    );
    // A valid decoder needs a new calibration: set at start-up only.
    assert!(
        v["set_decoder_running"]["reason"]
            .as_str()
            .unwrap()
            .contains("read-only"),
        "{}",
        v["set_decoder_running"]
    );
    assert_eq!(v["set_frame_id"]["successful"], true);
    // The mounting rotation can be set while running; a NaN angle is refused
    // naming it and changes nothing.
    assert_eq!(
        v["set_mounting_bad"]["successful"], false,
        "{}",
        v["set_mounting_bad"]
    );
    assert!(
        v["set_mounting_bad"]["reason"]
            .as_str()
            .unwrap()
            .contains("mounting_rpy"),
        "{}",
        v["set_mounting_bad"]
    );
    assert_eq!(
        v["set_mounting"]["successful"], true,
        "{}",
        v["set_mounting"]
    );
    assert_eq!(v["mounting_after"], serde_json::json!([0.0, 0.0, 0.5]));
    assert_eq!(
        v["decoder_after"],
        serde_json::json!(["imu_link", "calibrated"])
    );
}

/// (d) A plain Cyclone DDS participant (no ROS) receives `/haltere/imu`.
#[test]
fn cyclone_dds_participant_receives_haltere_imu() {
    let mut graph = Graph::start(83, &[]);
    let cyclone = python(60, "cyclone_imu_reader.py", &["20", "45"], 83)
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let out = tmp("feed_cyclone.json");
    let feed = python(
        90,
        "gyro_peer.py",
        &["feed", out.to_str().unwrap(), "1000", "1.0", "0.0"],
        83,
    )
    .status()
    .unwrap();
    let cyclone = cyclone.wait_with_output().unwrap();
    assert_clean_exit(&mut graph);
    let text = String::from_utf8_lossy(&cyclone.stdout);
    eprintln!("{text}");
    assert!(feed.success(), "the rclpy feeder failed");
    assert!(
        cyclone.status.success(),
        "the Cyclone DDS reader failed:\n{text}"
    );
}

/// An rclpy subscriber reads `/diagnostics` from `rate_decoding` while the
/// graph decodes: about 1 Hz, the gyro's status named, OK while afferents
/// flow, with its input and output rates, the decoder, its calibration id
/// and no refusals.
#[test]
fn rclpy_reads_the_gyro_diagnostics() {
    let domain = 90;
    let mut graph = Graph::start(domain, &[]);
    let out = tmp("feed_diagnostics.json");
    let status = python(
        90,
        "gyro_peer.py",
        &["feed", out.to_str().unwrap(), "1000", "3.0", "0"],
        domain,
    )
    .status()
    .unwrap();
    assert_clean_exit(&mut graph);
    assert!(status.success(), "the rclpy peer failed: {status}");
    let v = read_json(&out);
    let diagnostics = v["diagnostics"].as_array().unwrap();
    let ours: Vec<&Value> = diagnostics
        .iter()
        .filter(|d| d["name"] == "rate_decoding: haltere gyro")
        .collect();
    eprintln!("{} statuses: {ours:?}", ours.len());
    // 1.5 s of matching, 3 s of stream and 2 s after it: about 6.
    assert!(ours.len() >= 3, "{diagnostics:?}");
    let ok: Vec<&&Value> = ours.iter().filter(|d| d["level"] == 0).collect();
    assert!(!ok.is_empty(), "no OK status: {ours:?}");
    let rate = |d: &Value, k: &str| d["values"][k].as_str().unwrap().parse::<f64>().unwrap();
    // The rates are what the nodes keep up with (200 Hz when they keep pace
    // with the 1 kHz input; far less with debug builds on a loaded machine).
    assert!(
        ok.iter()
            .any(|d| rate(d, "output_rate_hz") > 0.0 && rate(d, "input_rate_hz") > 0.0),
        "{ok:?}"
    );
    for d in &ours {
        let values = &d["values"];
        assert!(!values["decoder"].as_str().unwrap().is_empty());
        assert_eq!(values["calibration_id"].as_str().unwrap().len(), 16);
        for k in [
            "refused_invalid",
            "refused_mismatch_dt",
            "refused_mismatch_settings_hash",
        ] {
            assert_eq!(values[k], "0", "{k}: {d:?}");
        }
        assert!(
            [0, 1].contains(&d["level"].as_u64().unwrap()),
            "an ERROR status: {d:?}"
        );
    }
}
