//! `kill -9` of a real `haltere record` while an rclpy publisher streams
//! 1 kHz `sensor_msgs/Imu` into it (issue 12 §4). After `haltere reindex`,
//! `rosbags` and `mcap` + `mcap-ros2-support` read the bag: every message
//! the recorder reported flushed before it died is there, every message is
//! exactly the one sent with its stamp, and metadata.yaml, rosbags and the
//! MCAP statistics count the same. Prints what the kill lost.
//! Domain 205 belongs to this test.
//!
//! Needs the venv: `scripts/setup_python.sh`.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use haltere_system_tests::{prebuilt, python, repo_root, venv_python};
use serde_json::Value;

const DOMAIN: u16 = 205;
const RATE_HZ: f64 = 1000.0;
const FLUSH_S: f64 = 0.2;
const CHUNK: u64 = 16 * 1024;

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("haltere_bag_kill_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    let _ = std::fs::remove_dir_all(&p);
    p
}

fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64
}

/// "haltere record: flushed N messages, last log time T ns, ..." → (N, T).
fn flushed(line: &str) -> Option<(u64, u64)> {
    let rest = line.strip_prefix("haltere record: flushed ")?;
    let (n, rest) = rest.split_once(" messages, last log time ")?;
    let (t, _) = rest.split_once(" ns")?;
    Some((n.parse().ok()?, t.parse().ok()?))
}

fn read_with_python(dir: &Path) -> Value {
    let script = repo_root().join("nodes/bag/tests/py/read_bag.py");
    let out = Command::new("timeout")
        .args(["-k", "5", "120"])
        .arg(venv_python())
        .arg(script)
        .arg(dir)
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "read_bag.py: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn sigkill_during_recording_keeps_every_flushed_message() {
    venv_python();
    let haltere = prebuilt("haltere", "-p haltere_cli --bin haltere");
    let bag = tmp("killed");
    let mut recorder = Command::new(&haltere)
        .arg("record")
        .arg("-o")
        .arg(&bag)
        .args(["--domain-id", &DOMAIN.to_string()])
        .args(["--chunk-size", &CHUNK.to_string()])
        .args(["--flush-interval-s", &FLUSH_S.to_string()])
        .arg("--log-flushes")
        .arg("/fly/imu/truth")
        .stdin(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start haltere record");
    let (tx, rx) = mpsc::channel::<(u64, u64)>();
    let stderr = recorder.stderr.take().unwrap();
    let log = std::thread::spawn(move || {
        let mut lines = Vec::new();
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if let Some(f) = flushed(&line) {
                let _ = tx.send(f);
            }
            lines.push(line);
        }
        lines
    });

    let sent_json = tmp("sent.json");
    let mut stream = python(
        60,
        "imu_stream.py",
        &[sent_json.to_str().unwrap(), &RATE_HZ.to_string(), "5"],
        DOMAIN,
    )
    .stdout(Stdio::piped())
    .spawn()
    .unwrap();
    let stdout = stream.stdout.take().unwrap();
    let (ready_tx, ready_rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if line.trim() == "streaming" {
                let _ = ready_tx.send(());
            }
        }
    });
    if ready_rx.recv_timeout(Duration::from_secs(45)).is_err() {
        let _ = recorder.kill();
        let _ = stream.kill();
        panic!("the rclpy stream never matched the recorder");
    }
    // 2.5 s into the 5 s stream: SIGKILL, no chance to finish the bag.
    std::thread::sleep(Duration::from_millis(2500));
    let last_before: Vec<(u64, u64)> = rx.try_iter().collect();
    let kill_ns = now_ns();
    unsafe {
        libc::kill(recorder.id() as i32, libc::SIGKILL);
    }
    let status = recorder.wait().unwrap();
    assert_eq!(status.code(), None, "killed by a signal");
    let lines = log.join().unwrap();
    // A report printed between the two reads above still counts: it was
    // on disk before the kill.
    let last_before: Vec<(u64, u64)> = last_before.into_iter().chain(rx.try_iter()).collect();
    let deadline = Instant::now() + Duration::from_secs(30);
    let st = loop {
        if let Some(s) = stream.try_wait().unwrap() {
            break s;
        }
        assert!(Instant::now() < deadline, "the rclpy stream did not end");
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(st.success(), "the rclpy stream failed: {st}");
    let (flushed_n, flushed_t) = *last_before
        .last()
        .unwrap_or_else(|| panic!("no flush reported before the kill:\n{}", lines.join("\n")));
    assert!(
        !bag.join("metadata.yaml").exists(),
        "a killed recorder wrote metadata.yaml"
    );

    let o = Command::new(&haltere)
        .arg("reindex")
        .arg(&bag)
        .output()
        .unwrap();
    let report = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        o.status.success(),
        "reindex failed: {report}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    eprintln!("haltere reindex:\n{report}");

    let sent: Value = serde_json::from_str(&std::fs::read_to_string(&sent_json).unwrap()).unwrap();
    let sent = sent["sent"].as_array().unwrap();
    let py = read_with_python(&bag);
    let mut counts = Vec::new();
    for reader in ["rosbags", "mcap"] {
        let msgs = py[reader]["/fly/imu/truth"]["messages"].as_array().unwrap();
        let mut last_k = None;
        for m in msgs {
            let ns = m["header"]["stamp"]["sec"].as_u64().unwrap() * 1_000_000_000
                + m["header"]["stamp"]["nanosec"].as_u64().unwrap();
            let k = ((ns - 100_000_000_000) as f64 * RATE_HZ * 1e-9).round() as u64;
            assert_eq!(sent[k as usize]["stamp_ns"].as_u64(), Some(ns), "{reader}");
            assert_eq!(
                m["angular_velocity"]["x"].as_f64(),
                Some((k % 1021) as f64 / 256.0),
                "{reader} k={k}"
            );
            assert_eq!(
                m["angular_velocity"]["y"].as_f64(),
                Some((k % 1009) as f64 / 256.0)
            );
            assert_eq!(
                m["angular_velocity"]["z"].as_f64(),
                Some(-((k % 4093) as f64) / 4096.0)
            );
            assert_eq!(m["linear_acceleration"]["z"].as_f64(), Some(9.80665));
            assert_eq!(m["header"]["frame_id"], "base_link");
            assert!(
                last_k.is_none_or(|l| k > l),
                "{reader}: out of order at {k}"
            );
            last_k = Some(k);
        }
        counts.push(msgs.len() as u64);
    }
    let n = counts[0];
    assert_eq!(counts[1], n, "rosbags and mcap read the same messages");
    assert!(
        n >= flushed_n,
        "{n} messages recovered, {flushed_n} were reported on disk before the kill"
    );
    let meta = std::fs::read_to_string(bag.join("metadata.yaml")).unwrap();
    assert!(meta.contains(&format!("message_count: {n}")), "{meta}");
    assert_eq!(py["rosbags_info"]["message_count"], n);
    assert_eq!(py["mcap_info"][0]["message_count"], n);
    assert_eq!(
        py["mcap_info"][0]["with_message_indexes"],
        py["mcap_info"][0]["chunk_count"]
    );

    // What the kill lost: sent before it, not in the bag.
    let first_k = {
        let m = &py["rosbags"]["/fly/imu/truth"]["messages"][0];
        let ns = m["header"]["stamp"]["sec"].as_u64().unwrap() * 1_000_000_000
            + m["header"]["stamp"]["nanosec"].as_u64().unwrap();
        ((ns - 100_000_000_000) as f64 * RATE_HZ * 1e-9).round() as usize
    };
    let sent_before = sent
        .iter()
        .filter(|s| s["wall_ns"].as_u64().unwrap() < kill_ns)
        .count();
    let lost = (sent_before - first_k) as u64 - n;
    let after_flush_ms = (kill_ns - flushed_t) as f64 * 1e-6;
    eprintln!(
        "kill -9 after {sent_before} messages sent: {n} recovered ({flushed_n} reported flushed, \
         the last {after_flush_ms:.0} ms before the kill), {lost} lost = {:.0} ms at {RATE_HZ} Hz \
         (flush interval {FLUSH_S} s, chunk {CHUNK} B)",
        lost as f64 / RATE_HZ * 1e3
    );
    // At most the open chunk (one flush interval at most) plus what was
    // in flight.
    assert!(
        (lost as f64) <= (FLUSH_S + 0.1) * RATE_HZ,
        "{lost} messages lost"
    );
}
