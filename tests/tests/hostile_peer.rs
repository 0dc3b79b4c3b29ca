//! A hostile peer on the input topics of the running graph (issue 12 §1):
//! a valid stream with invalid messages mixed in (NaN, Inf, 1e300, a stamp
//! whose nanosec is not below 10⁹, a zero quaternion, stamps repeated, a
//! step back, one hour ahead, a run of three two hours ahead) from a real
//! rclpy peer (`tests/py/hostile_peer.py`). Every node stays up and exits
//! cleanly on SIGINT; its output for the valid messages is what it is
//! without the invalid ones; each rejection is counted and logged, the log
//! lines rate-limited (one per 2 s per node and kind). Domains 62–64.
//!
//! * `/fly/imu/truth` into haltere_sensing → rate_decoding: every
//!   `/haltere/imu` sample equals (1e-9) the embedded gyro pipeline's on the
//!   valid samples alone, for the same stamp.
//! * `/fly/odom` into behaviour and flight_control: flight_control answers
//!   each odometry it takes with a wrench stamped like it, so the wrench
//!   stamps must be valid odometry stamps, each at most once, and no
//!   invalid one; behaviour answers each with a Twist.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use haltere_system_tests::{
    embedded_gyro, haltere_with_fly_nodes, profile_dir, python, repo_root, sent_rates, Graph,
};
use serde_json::Value;

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("haltere_hostile_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn read_json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap())
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn run_peer(mode: &str, out: &Path, domain: u16) {
    let o = python(
        90,
        "hostile_peer.py",
        &[mode, out.to_str().unwrap()],
        domain,
    )
    .stdin(Stdio::null())
    .output()
    .unwrap();
    assert!(
        o.status.success(),
        "hostile_peer.py {mode} failed:\n{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

/// Lines of `log` with `needle`, and the "(N more suppressed)" counts.
fn rejections(log: &str, needle: &str) -> (usize, u64) {
    let lines: Vec<&str> = log.lines().filter(|l| l.contains(needle)).collect();
    let suppressed = lines
        .iter()
        .filter_map(|l| {
            l.split(" more suppressed")
                .next()?
                .rsplit('(')
                .next()?
                .trim()
                .parse::<u64>()
                .ok()
        })
        .sum();
    (lines.len(), suppressed)
}

/// The "(N rejected)" count of a node's shutdown line.
fn rejected_at_shutdown(log: &str) -> u64 {
    log.lines()
        .filter(|l| l.contains("shutting down after"))
        .filter_map(|l| {
            l.split(" rejected)")
                .next()?
                .rsplit('(')
                .next()?
                .trim()
                .parse()
                .ok()
        })
        .next_back()
        .unwrap_or_else(|| panic!("no shutdown line with a rejected count:\n{log}"))
}

#[test]
fn hostile_imu_stream_into_the_gyro_leaves_its_output_as_without_it() {
    let domain = 62;
    let started = Instant::now();
    let logs = tmp("gyro");
    let mut graph = Graph::start_logged(domain, &[], &[], &logs);
    let out = tmp("gyro.json");
    run_peer("gyro", &out, domain);
    let codes = graph.stop();
    for (name, code) in &codes {
        assert_eq!(*code, Some(0), "{name} did not exit cleanly");
    }
    let v = read_json(&out);
    let sent = sent_rates(&v);
    let bad = v["bad"].as_array().unwrap().len() as u64;
    let received = v["received"].as_array().unwrap();
    let expected = embedded_gyro(&sent);
    // 0.6 s at 200 Hz: 120 stroke cycles, less the open one; a best-effort
    // hop may lose a valid sample or two of the output (never change one).
    assert!(
        received.len() + 5 >= expected.len() && received.len() <= expected.len(),
        "received {} of {} cycles",
        received.len(),
        expected.len()
    );
    for (i, r) in received.iter().enumerate() {
        let stamp = r["stamp_ns"].as_i64().unwrap();
        let e = expected
            .iter()
            .find(|e| (e.stamp_ns - stamp).abs() <= 1_000)
            .unwrap_or_else(|| panic!("output {i}: stamp {stamp} not in the clean run's"));
        for k in 0..3 {
            let got = r["w"][k].as_f64().unwrap();
            assert!(
                (got - e.w_flu[k]).abs() < 1e-9,
                "output {i} axis {k}: {got} vs the clean run's {}",
                e.w_flu[k]
            );
        }
    }
    let log = std::fs::read_to_string(logs.join("haltere_sensing.log")).unwrap();
    let rejected = rejected_at_shutdown(&log);
    // Every invalid sample that arrived was rejected, and no valid one (a
    // valid one rejected would have changed the output above).
    assert!(
        rejected <= bad && rejected * 10 >= bad * 9,
        "{rejected} of {bad} rejected:\n{log}"
    );
    let (lines, suppressed) = rejections(&log, "Imu rejected");
    let secs = started.elapsed().as_secs_f64();
    assert!(lines >= 1, "no rejection logged:\n{log}");
    assert!(
        lines as f64 <= secs / 2.0 + 1.0,
        "{lines} rejection lines in {secs:.1} s: not rate-limited"
    );
    eprintln!(
        "gyro: {} valid + {bad} invalid sent, {rejected} rejected, {} outputs equal to the clean run's; \
         {lines} log lines ({suppressed} suppressed), {secs:.1} s",
        sent.len(),
        received.len()
    );
}

#[test]
fn hostile_odometry_into_behaviour_and_control_answers_only_the_valid_ones() {
    let domain = 63;
    let started = Instant::now();
    haltere_with_fly_nodes();
    let params = repo_root().join("launch_configs/params/fly.params.yaml");
    let scenario = repo_root().join("tests/data/open_arena.yaml");
    let mut nodes = Vec::new();
    for name in ["behaviour", "flight_control"] {
        let log = tmp(&format!("{name}.log"));
        let f = std::fs::File::create(&log).unwrap();
        let mut cmd = Command::new(profile_dir().join(name));
        cmd.arg("--ros-args")
            .arg("--params-file")
            .arg(&params)
            .args(["-p", "use_sim_time:=false"])
            .env("ROS_DOMAIN_ID", domain.to_string())
            .stdin(Stdio::null())
            .stdout(f.try_clone().unwrap())
            .stderr(f);
        if name == "behaviour" {
            cmd.args(["-p", &format!("scenario_file:={}", scenario.display())]);
        }
        nodes.push((name, cmd.spawn().unwrap(), log));
    }
    let out = tmp("odom.json");
    run_peer("odom", &out, domain);
    let mut logs = Vec::new();
    for (name, mut child, log) in nodes {
        assert!(child.try_wait().unwrap().is_none(), "{name} stopped");
        unsafe {
            libc::kill(child.id() as i32, libc::SIGINT);
        }
        let deadline = Instant::now() + Duration::from_secs(10);
        let code = loop {
            if let Some(s) = child.try_wait().unwrap() {
                break s.code();
            }
            if Instant::now() > deadline {
                let _ = child.kill();
                break None;
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        let text = std::fs::read_to_string(&log).unwrap();
        assert_eq!(code, Some(0), "{name} did not exit cleanly:\n{text}");
        logs.push((name, text));
    }
    let v = read_json(&out);
    let sent: Vec<i64> = v["sent"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_i64().unwrap())
        .collect();
    let bad = v["bad"].as_array().unwrap().len() as u64;
    let wrench: Vec<i64> = v["wrench"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_i64().unwrap())
        .collect();
    let valid: std::collections::BTreeSet<i64> = sent.iter().copied().collect();
    let mut seen = std::collections::BTreeSet::new();
    for t in &wrench {
        assert!(
            valid.contains(t),
            "a wrench answers the invalid odometry stamped {t}"
        );
        assert!(seen.insert(*t), "two wrenches for the odometry stamped {t}");
    }
    assert!(
        wrench.len() * 100 >= sent.len() * 95,
        "{} wrenches for {} valid odometry",
        wrench.len(),
        sent.len()
    );
    let twists = v["twist"].as_u64().unwrap();
    assert!(
        twists as usize <= sent.len() && twists as usize * 100 >= sent.len() * 95,
        "{twists} Twists"
    );
    let mut report = Vec::new();
    for (name, text) in &logs {
        let needle = if *name == "behaviour" {
            "odometry rejected"
        } else {
            "odometry on /fly/odom rejected"
        };
        let (lines, suppressed) = rejections(text, needle);
        let secs = started.elapsed().as_secs_f64();
        assert!(lines >= 1, "{name} logged no rejection:\n{text}");
        assert!(
            lines as f64 <= secs / 2.0 + 1.0,
            "{name}: {lines} lines in {secs:.1} s"
        );
        report.push(format!(
            "{name}: {lines} log lines ({suppressed} suppressed)"
        ));
    }
    let rejected = rejected_at_shutdown(&logs[0].1);
    assert!(
        rejected <= bad && rejected * 10 >= bad * 9,
        "behaviour rejected {rejected} of {bad}"
    );
    eprintln!(
        "odom: {} valid + {bad} invalid sent, {} wrenches, all for valid stamps, {twists} Twists; \
         behaviour rejected {rejected}; {}; {:.1} s",
        sent.len(),
        wrench.len(),
        report.join(", "),
        started.elapsed().as_secs_f64()
    );
}

/// Invalid afferents (our own type: a plain Cyclone DDS peer with IDL types,
/// `tests/py/hostile_afferents.py`) on both sides' topics into rate_decoding
/// while the rclpy peer's hostile Imu stream drives haltere_sensing: the
/// gyro's output is still the embedded pipeline's on the valid Imu samples,
/// both nodes stay up, and rate_decoding logs its refusals rate-limited.
#[test]
fn hostile_afferents_into_rate_decoding_leave_the_gyro_output_as_without_them() {
    hostile_afferents(64, false);
}

/// The same with two more kinds: an empty cycle (no steps), and a
/// valid-looking stray cycle stamped one hour ahead with `stroke_cycle` 4e9
/// (`settings_hash` 0, "not stated"). rate_decoding refuses both (the empty
/// one as invalid, the stray one by its time rules: stamp and stroke cycle
/// each jump, and a jump is only taken once 5 cycles in a row confirm it), so
/// its `CycleAssembler` never restarts and no cycle of the valid stream is
/// lost (domain 67).
#[test]
fn a_stray_afferents_cycle_far_ahead_does_not_restart_rate_decoding() {
    hostile_afferents(67, true);
}

fn hostile_afferents(domain: u16, stray: bool) {
    let started = Instant::now();
    let logs = tmp(&format!("afferents_{domain}"));
    let mut graph = Graph::start_logged(domain, &[], &[], &logs);
    let cyc_out = tmp(&format!("afferents_cyclone_{domain}.json"));
    let mut cyclone = python(
        30,
        "hostile_afferents.py",
        &[
            cyc_out.to_str().unwrap(),
            "8",
            if stray { "stray" } else { "none" },
        ],
        domain,
    )
    .stdin(Stdio::null())
    .spawn()
    .unwrap();
    let out = tmp(&format!("afferents_gyro_{domain}.json"));
    run_peer("gyro", &out, domain);
    assert!(
        cyclone.wait().unwrap().success(),
        "the Cyclone DDS peer failed"
    );
    let codes = graph.stop();
    for (name, code) in &codes {
        assert_eq!(*code, Some(0), "{name} did not exit cleanly");
    }
    let v = read_json(&out);
    let sent = sent_rates(&v);
    let received = v["received"].as_array().unwrap();
    let expected = embedded_gyro(&sent);
    // No cycle lost to a decoder restart: the last one or two may still be
    // open at the end, one may be lost on the best-effort hop.
    let log = std::fs::read_to_string(logs.join("rate_decoding.log")).unwrap();
    assert!(
        received.len() + 2 >= expected.len() && received.len() <= expected.len(),
        "received {} of {} cycles:\n{log}",
        received.len(),
        expected.len()
    );
    assert!(
        !log.contains("decoder restarted"),
        "a hostile message restarted the decoder:\n{log}"
    );
    for (i, r) in received.iter().enumerate() {
        let stamp = r["stamp_ns"].as_i64().unwrap();
        let e = expected
            .iter()
            .find(|e| (e.stamp_ns - stamp).abs() <= 1_000)
            .unwrap_or_else(|| panic!("output {i}: stamp {stamp} not in the clean run's"));
        for k in 0..3 {
            let got = r["w"][k].as_f64().unwrap();
            assert!(
                (got - e.w_flu[k]).abs() < 1e-9,
                "output {i} axis {k}: {got} vs the clean run's {}",
                e.w_flu[k]
            );
        }
    }
    let cyc = read_json(&cyc_out);
    let bad = cyc["sent"].as_u64().unwrap();
    if stray {
        let strays = cyc["strays"].as_u64().unwrap();
        assert!(
            strays >= 20,
            "only {strays} empty or stray cycles were sent"
        );
        assert!(
            log.contains("afferents refused: header.stamp")
                || log.contains("afferents refused: stroke_cycle"),
            "no stray refused by the time rules:\n{log}"
        );
    }
    let lines = log
        .lines()
        .filter(|l| (l.contains("[WARN]") || l.contains("[ERROR]")) && l.contains("afferents"))
        .count();
    let secs = started.elapsed().as_secs_f64();
    assert!(lines >= 1, "rate_decoding logged no refusal:\n{log}");
    assert!(
        lines as f64 <= secs / 2.0 + 8.0,
        "{lines} refusal lines in {secs:.1} s: not rate-limited:\n{log}"
    );
    eprintln!(
        "afferents: {bad} invalid afferents sent, {} outputs equal to the clean run's; \
         rate_decoding: {lines} refusal lines, {secs:.1} s",
        received.len()
    );
}
