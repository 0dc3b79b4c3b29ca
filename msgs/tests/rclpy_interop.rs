//! A ros2-client publisher of `sensor_msgs/Imu` (`examples/imu_talker.rs`) is
//! received, field for field and without a gap, by a real rclpy subscriber
//! with rclpy's default QoS (`tests/py/imu_listener.py`), on a private
//! `ROS_DOMAIN_ID`.
//!
//! Needs the venv: `scripts/setup_python.sh`.

mod common;

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// This test's DDS domain (60–79 belong to the msgs crate's tests).
const DOMAIN_ID: &str = "61";
const TOPIC: &str = "/haltere_msgs_test/imu";
const COUNT: &str = "50";

/// The example binary, as `cargo test -p haltere_msgs` builds it beside the
/// test binaries (`<target>/debug/examples/`). This test does not build it:
/// with `--test rclpy_interop` alone cargo builds no example, so it must be
/// built first (`scripts/test.sh` does).
fn talker_exe() -> PathBuf {
    let profile_dir = std::env::current_exe()
        .unwrap()
        .parent() // deps/
        .and_then(|p| p.parent())
        .unwrap()
        .to_path_buf();
    let exe = profile_dir.join("examples").join("imu_talker");
    assert!(
        exe.exists(),
        "{} not found: this test uses the prebuilt example.\n\
         Build it first with:  cargo build --profile test -p haltere_msgs --example imu_talker\n\
         (scripts/test.sh builds it, then runs the tests)",
        exe.display()
    );
    exe
}

fn wait_with_deadline(child: &mut Child, deadline: Instant, what: &str) -> ExitStatus {
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{what} did not finish in time and was killed");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn rclpy_default_subscriber_receives_ros2_client_imu() {
    let talker = talker_exe();
    let mut listener = common::python_command(
        45,
        &common::py_script("imu_listener.py"),
        &[TOPIC, COUNT, "30"],
    )
    .env("ROS_DOMAIN_ID", DOMAIN_ID)
    .stdout(Stdio::piped())
    .spawn()
    .expect("start the rclpy listener");

    // Forward the listener's lines; the first one, "ready", starts the talker.
    let (tx, rx) = mpsc::channel();
    let stdout = listener.stdout.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut lines = Vec::new();
        for line in BufReader::new(stdout).lines() {
            let line = line.unwrap();
            let _ = tx.send(line.clone());
            lines.push(line);
        }
        lines
    });
    let first = rx.recv_timeout(Duration::from_secs(30));
    assert_eq!(
        first.as_deref(),
        Ok("ready"),
        "the rclpy listener did not start"
    );

    let started = Instant::now();
    let mut talker = Command::new(talker)
        .args(["--topic", TOPIC, "--count", COUNT, "--rate-hz", "50"])
        .env("ROS_DOMAIN_ID", DOMAIN_ID)
        .spawn()
        .expect("start imu_talker");

    let deadline = Instant::now() + Duration::from_secs(60);
    let listener_status = wait_with_deadline(&mut listener, deadline, "the rclpy listener");
    let talker_status = wait_with_deadline(&mut talker, deadline, "imu_talker");
    let output = reader.join().unwrap().join("\n");
    eprintln!(
        "{output}\n(talker started to listener done: {:?})",
        started.elapsed()
    );

    assert!(
        listener_status.success(),
        "the rclpy listener failed ({listener_status}):\n{output}"
    );
    assert!(
        talker_status.success(),
        "imu_talker failed ({talker_status})"
    );
    assert!(
        output.contains(&format!("received {COUNT} of {COUNT}")),
        "{output}"
    );
}
