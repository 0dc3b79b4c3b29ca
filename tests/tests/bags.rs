//! `haltere record` and `haltere play` against the gyro graph, rclpy and
//! `rosbags`. Domains 120–122 belong to these tests.
//!
//! Needs the venv: `scripts/setup_python.sh`.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use haltere_system_tests::{embedded_gyro, prebuilt, python, sent_rates, venv_python, Graph};
use serde_json::Value;

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("haltere_bag_tests_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    let _ = std::fs::remove_dir_all(&p);
    p
}

/// The `haltere` binary, prebuilt next to the node binaries.
fn haltere() -> PathBuf {
    prebuilt("haltere", "-p haltere_cli --bin haltere")
}

fn start_recorder(dir: &Path, domain: u16) -> Child {
    Command::new(haltere())
        .arg("record")
        .arg("-o")
        .arg(dir)
        .args(["--domain-id", &domain.to_string()])
        .stdin(Stdio::null())
        .spawn()
        .expect("start haltere record")
}

/// SIGINT, then wait (10 s at most) for exit 0.
fn interrupt(mut child: Child, what: &str) {
    unsafe {
        libc::kill(child.id() as i32, libc::SIGINT);
    }
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            assert_eq!(s.code(), Some(0), "{what} did not exit cleanly on SIGINT");
            return;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{what} did not exit within 10 s of SIGINT");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn read_bag_with_rosbags(dir: &Path) -> Value {
    let out = dir.with_extension("json");
    let status = python(
        60,
        "bag_tool.py",
        &["read", dir.to_str().unwrap(), out.to_str().unwrap()],
        0,
    )
    .status()
    .unwrap();
    assert!(status.success(), "rosbags could not read {}", dir.display());
    serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap()
}

fn stamp_ns(m: &Value) -> i64 {
    m["header"]["stamp"]["sec"].as_i64().unwrap() * 1_000_000_000
        + m["header"]["stamp"]["nanosec"].as_i64().unwrap()
}

fn vec3(v: &Value) -> [f64; 3] {
    ["x", "y", "z"].map(|k| v[k].as_f64().unwrap())
}

/// Every recorded truth message equals the one sent with its stamp.
fn check_truth(bag: &Value, sent: &[(i64, [f64; 3])]) -> usize {
    let recorded = bag["messages"]["/fly/imu/truth"].as_array().unwrap();
    for m in recorded {
        let t = stamp_ns(m);
        let s = sent
            .iter()
            .find(|s| s.0 == t)
            .unwrap_or_else(|| panic!("recorded stamp {t} was never sent"));
        assert_eq!(vec3(&m["angular_velocity"]), s.1, "stamp {t}");
        assert_eq!(vec3(&m["linear_acceleration"]), [0.0, 0.0, 9.80665]);
        assert_eq!(m["header"]["frame_id"], "base_link");
    }
    recorded.len()
}

/// (a) The graph fed by rclpy, recorded by `haltere record`: `rosbags` reads
/// the bag, the truth messages equal what rclpy sent, `/haltere/imu` equals
/// what rclpy received, the afferents decode.
#[test]
fn recorded_gyro_graph_bag_reads_back_with_rosbags() {
    venv_python();
    let domain = 120;
    let bag = tmp("graph_bag");
    let mut graph = Graph::start(domain, &[]);
    let recorder = start_recorder(&bag, domain);
    std::thread::sleep(Duration::from_millis(500));
    let feed_out = tmp("feed_a.json");
    let status = python(
        90,
        "gyro_peer.py",
        &["feed", feed_out.to_str().unwrap(), "1000", "0.3", "0.2"],
        domain,
    )
    .status()
    .unwrap();
    std::thread::sleep(Duration::from_millis(500));
    interrupt(recorder, "haltere record");
    graph.stop();
    assert!(status.success(), "the rclpy peer failed: {status}");
    let feed: Value = serde_json::from_str(&std::fs::read_to_string(&feed_out).unwrap()).unwrap();
    let sent = sent_rates(&feed);

    let v = read_bag_with_rosbags(&bag);
    for (topic, ty) in [
        ("/fly/imu/truth", "sensor_msgs/msg/Imu"),
        ("/haltere/imu", "sensor_msgs/msg/Imu"),
        (
            "/haltere/left/afferents",
            "haltere_msgs/msg/HaltereAfferents",
        ),
        (
            "/haltere/right/afferents",
            "haltere_msgs/msg/HaltereAfferents",
        ),
    ] {
        assert_eq!(v["topics"][topic]["type"], ty, "{topic}");
    }
    let n_truth = check_truth(&v, &sent);
    eprintln!("sent {}, recorded {n_truth}", sent.len());
    assert!(
        n_truth * 100 >= sent.len() * 98,
        "recorded {n_truth} of {} truth messages",
        sent.len()
    );

    // /haltere/imu as recorded equals what the rclpy peer received, and
    // the embedded pipeline's output for the same input.
    let received = feed["received"].as_array().unwrap();
    let expected = embedded_gyro(&sent);
    let gyro = v["messages"]["/haltere/imu"].as_array().unwrap();
    assert!(gyro.len() >= 90, "{} /haltere/imu recorded", gyro.len());
    assert!(received.len() >= 90, "rclpy received {}", received.len());
    let mut compared = 0;
    for m in gyro {
        let t = stamp_ns(m);
        let w = vec3(&m["angular_velocity"]);
        if let Some(r) = received.iter().find(|r| r["stamp_ns"].as_i64() == Some(t)) {
            let rw: Vec<f64> = r["w"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect();
            assert_eq!(w.to_vec(), rw, "stamp {t}: bag vs rclpy");
            compared += 1;
        }
        let e = expected
            .iter()
            .find(|e| (e.stamp_ns - t).abs() <= 1_000)
            .unwrap_or_else(|| panic!("/haltere/imu stamp {t} not in the embedded output"));
        for (k, (got, want)) in w.iter().zip(&e.w_flu).enumerate() {
            assert!((got - want).abs() < 1e-9, "stamp {t} axis {k}");
        }
        assert_eq!(m["orientation_covariance"][0].as_f64(), Some(-1.0));
    }
    // The recorder runs before and after the rclpy peer: (nearly) every
    // message rclpy received is in the bag, and was compared above.
    assert!(
        compared * 100 >= received.len() * 95,
        "{compared} of the {} messages rclpy received are in the bag",
        received.len()
    );
    for side in ["left", "right"] {
        let aff = v["messages"][format!("/haltere/{side}/afferents")]
            .as_array()
            .unwrap();
        assert!(aff.len() >= 90, "{side}: {} afferents", aff.len());
        for a in aff {
            assert_eq!(a["side"], side);
            assert_eq!(
                a["spike_counts"].as_array().unwrap().len(),
                a["stroke_phase"].as_array().unwrap().len()
            );
            assert!(a["dt"].as_f64().unwrap() > 0.0);
            // θ, θ' are left out by default (include_deflection: false).
            assert_eq!(a["theta"].as_array().unwrap().len(), 0);
            assert_eq!(a["theta_dot"].as_array().unwrap().len(), 0);
            // The rclpy feeder's Imu carries (0, 0, 9.80665) m/s², covariance
            // all zeros ("unknown", not the -1 of "not provided").
            assert_eq!(vec3(&a["linear_acceleration"]), [0.0, 0.0, 9.80665]);
            let cov = a["linear_acceleration_covariance"].as_array().unwrap();
            assert_eq!(cov.len(), 9);
            assert!(cov.iter().all(|c| c.as_f64() == Some(0.0)), "{cov:?}");
        }
    }
}

/// (b) A truth Imu bag written by `rosbags`, played by `haltere play` into
/// the gyro nodes, produces `/haltere/imu` (received by rclpy), equal to the
/// embedded pipeline's output for the bag's samples.
#[test]
fn rosbags_imu_bag_played_into_the_graph_produces_haltere_imu() {
    venv_python();
    let domain = 121;
    let bag = tmp("rosbags_imu");
    let status = python(
        60,
        "bag_tool.py",
        &["write", bag.to_str().unwrap(), "1000", "1000"],
        domain,
    )
    .status()
    .unwrap();
    assert!(status.success(), "rosbags could not write the bag");
    // Build (or find) the CLI before the listener starts its fixed window:
    // on a clean machine this build takes minutes.
    let haltere_bin = haltere();
    let mut graph = Graph::start(domain, &[]);
    let out = tmp("listen_b.json");
    let mut listener = python(
        60,
        "bag_tool.py",
        &["listen", out.to_str().unwrap(), "9"],
        domain,
    )
    .stdout(Stdio::piped())
    .spawn()
    .unwrap();
    wait_for_ready(&mut listener, Duration::from_secs(60));
    let play = Command::new(haltere_bin)
        .arg("play")
        .arg(&bag)
        .args([
            "--domain-id",
            &domain.to_string(),
            "--delay-s",
            "1",
            "--clock",
        ])
        .status()
        .unwrap();
    assert!(play.success(), "haltere play failed: {play}");
    let lst = listener.wait().unwrap();
    graph.stop();
    assert!(lst.success(), "the rclpy listener failed: {lst}");
    let v: Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let received = v["received"].as_array().unwrap();
    let samples: Vec<(i64, [f64; 3])> = (0..1000)
        .map(|k| (100_000_000_000 + k * 1_000_000, [0.8, 0.5, -1.2]))
        .collect();
    let expected = embedded_gyro(&samples);
    eprintln!(
        "received {} /haltere/imu, embedded {}",
        received.len(),
        expected.len()
    );
    assert!(received.len() >= 180, "{} received", received.len());
    for r in received {
        let t = r["stamp_ns"].as_i64().unwrap();
        assert!((100_000_000_000..101_000_000_000).contains(&t), "stamp {t}");
        let e = expected
            .iter()
            .find(|e| (e.stamp_ns - t).abs() <= 1_000)
            .unwrap_or_else(|| panic!("stamp {t} not in the embedded output"));
        for k in 0..3 {
            let got = r["w"][k].as_f64().unwrap();
            assert!((got - e.w_flu[k]).abs() < 1e-9, "stamp {t} axis {k}");
        }
        assert_eq!(r["a"][2].as_f64(), Some(9.80665));
    }
    let late = &expected[20].w_flu;
    assert!(late[0] > 0.0 && late[1] > 0.0 && late[2] < 0.0, "{late:?}");
}

/// (c) SIGINT while messages still arrive leaves a bag that `rosbags` reads,
/// with the messages received so far, and a `metadata.yaml` that counts them.
#[test]
fn sigint_during_recording_leaves_a_readable_bag() {
    venv_python();
    let domain = 122;
    let bag = tmp("interrupted");
    let mut graph = Graph::start(domain, &[]);
    let recorder = start_recorder(&bag, domain);
    let feed_out = tmp("feed_c.json");
    let mut feed = python(
        90,
        "gyro_peer.py",
        &["feed", feed_out.to_str().unwrap(), "1000", "0.3", "4.0"],
        domain,
    )
    .spawn()
    .unwrap();
    // Discovery (≈ 1–2 s) + the peer's 1.5 s settling, then ≈ 2 s of stream.
    std::thread::sleep(Duration::from_secs(6));
    interrupt(recorder, "haltere record");
    let status = feed.wait().unwrap();
    graph.stop();
    assert!(status.success(), "the rclpy peer failed: {status}");
    let fv: Value = serde_json::from_str(&std::fs::read_to_string(&feed_out).unwrap()).unwrap();
    let sent = sent_rates(&fv);

    let meta = std::fs::read_to_string(bag.join("metadata.yaml")).expect("metadata.yaml written");
    let v = read_bag_with_rosbags(&bag);
    let n = check_truth(&v, &sent);
    eprintln!("sent {}, recorded {n} before SIGINT", sent.len());
    assert!(n > 100, "only {n} messages recorded");
    assert!(
        n < sent.len(),
        "the recorder stopped after the stream ended"
    );
    assert_eq!(
        v["topics"]["/fly/imu/truth"]["count"].as_u64(),
        Some(n as u64)
    );
    assert!(meta.contains(&format!("message_count: {n}")), "{meta}");
}

/// Blocks until `child` prints a line `READY` on its stdout (piped), or panics
/// after `limit`. The rest of its output is drained in the background.
fn wait_for_ready(child: &mut Child, limit: Duration) {
    use std::io::{BufRead, BufReader};
    let stdout = child.stdout.take().expect("stdout piped");
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if line.trim() == "READY" {
                let _ = tx.send(());
            }
        }
    });
    rx.recv_timeout(limit)
        .unwrap_or_else(|_| panic!("the rclpy listener was not READY within {limit:?}"));
}
