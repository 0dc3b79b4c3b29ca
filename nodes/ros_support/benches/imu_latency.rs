//! Latency of one `sensor_msgs/Imu` hop at 1 kHz: Rust → Rust (ros2-client,
//! two DDS participants in this process, the project's sensor QoS presets)
//! and rclpy → rclpy (two Python processes, rclpy default QoS), in the same
//! run. Latency = receive wall time − `header.stamp` (wall time at publish).
//!
//! `cargo bench -p haltere_ros --bench imu_latency` (needs the venv:
//! `scripts/setup_python.sh`). Environment: `IMU_LATENCY_N` (default 3000),
//! `IMU_LATENCY_DOMAIN` (default 130; rclpy uses the next one).

use std::path::PathBuf;
use std::process::Command;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use futures::StreamExt;
use haltere_msgs::{Imu, RosType, Time};
use ros2_client::{Name, NodeName, NodeOptions};

fn now_ns() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_nanos() as i64
}

fn stats(name: &str, mut lat: Vec<i64>, sent: usize) -> (f64, f64) {
    lat.sort_unstable();
    let q = |p: f64| lat[((lat.len() as f64 - 1.0) * p).round() as usize] as f64 * 1e-3;
    let (med, p99) = (q(0.5), q(0.99));
    println!(
        "{name}: {} of {sent} received, loss {:.2} %, median {med:.0} µs, p99 {p99:.0} µs, max {:.0} µs",
        lat.len(),
        100.0 * (sent - lat.len()) as f64 / sent as f64,
        q(1.0)
    );
    (med, p99)
}

async fn rust_to_rust(domain: u16, n: usize) -> Vec<i64> {
    // As the nodes make theirs: ROS_AUTOMATIC_DISCOVERY_RANGE applies.
    let ctx_p = haltere_ros::dds_context(domain).unwrap();
    let ctx_s = haltere_ros::dds_context(domain).unwrap();
    let mut np = ctx_p
        .new_node(NodeName::new("/", "lat_pub").unwrap(), NodeOptions::new())
        .unwrap();
    let mut ns = ctx_s
        .new_node(NodeName::new("/", "lat_sub").unwrap(), NodeOptions::new())
        .unwrap();
    tokio::spawn(np.spinner().unwrap().spin());
    tokio::spawn(ns.spinner().unwrap().spin());
    let name = Name::new("/bench", "imu").unwrap();
    let tp = np
        .create_topic(
            &name,
            Imu::message_type_name(),
            &haltere_ros::qos::sensor_publisher(),
        )
        .unwrap();
    let ts = ns
        .create_topic(
            &name,
            Imu::message_type_name(),
            &haltere_ros::qos::sensor_subscription(),
        )
        .unwrap();
    let publisher = np.create_publisher::<Imu>(&tp, None).unwrap();
    let sub = ns.create_subscription::<Imu>(&ts, None).unwrap();
    let receiver = tokio::spawn(async move {
        let mut lat = Vec::with_capacity(n);
        let mut stream = Box::pin(sub.async_stream());
        loop {
            match tokio::time::timeout(Duration::from_secs(3), stream.next()).await {
                Ok(Some(Ok((m, _)))) => {
                    lat.push(now_ns() - m.header.stamp.as_nanos());
                    if lat.len() == n {
                        break;
                    }
                }
                Ok(Some(Err(_))) => {}
                _ => break,
            }
        }
        lat
    });
    tokio::time::timeout(
        Duration::from_secs(10),
        publisher.wait_for_subscription(&np),
    )
    .await
    .expect("the subscriber matched");
    tokio::time::sleep(Duration::from_millis(500)).await;
    let mut m = Imu::default();
    m.header.frame_id = "base_link".into();
    let t0 = Instant::now();
    for k in 0..n {
        let due = t0 + Duration::from_micros(1000 * k as u64);
        tokio::time::sleep_until(due.into()).await;
        m.header.stamp = Time::from_nanos(now_ns()).unwrap();
        m.angular_velocity.x = k as f64;
        let _ = publisher.publish(m.clone());
    }
    receiver.await.unwrap()
}

fn rclpy_to_rclpy(domain: u16, n: usize) -> Vec<i64> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let py = root.join(".venv/bin/python");
    assert!(
        py.exists(),
        "the Python venv is missing; run scripts/setup_python.sh"
    );
    let script = root.join("tests/py/imu_latency.py");
    let out = std::env::temp_dir().join(format!("imu_latency_{}.json", std::process::id()));
    let run = |args: &[String]| {
        let mut c = Command::new("timeout");
        c.args(["-k", "5", "120"])
            .arg(&py)
            .arg(&script)
            .args(args)
            .env("ROS_DOMAIN_ID", domain.to_string());
        c
    };
    let mut sub = run(&["sub".into(), n.to_string(), out.display().to_string()])
        .spawn()
        .unwrap();
    let pubs = run(&["pub".into(), n.to_string(), "1000".into()])
        .status()
        .unwrap();
    assert!(pubs.success(), "rclpy publisher failed");
    assert!(sub.wait().unwrap().success(), "rclpy subscriber failed");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    v["latency_ns"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_i64().unwrap())
        .collect()
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    let n: usize = std::env::var("IMU_LATENCY_N")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3000);
    let domain: u16 = std::env::var("IMU_LATENCY_DOMAIN")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(130);
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let rust = rt.block_on(rust_to_rust(domain, n));
    rt.shutdown_timeout(Duration::from_millis(200));
    let (rm, rp) = stats("Rust -> Rust (ros2-client)", rust, n);
    let py = rclpy_to_rclpy(domain + 1, n);
    let (pm, _) = stats("rclpy -> rclpy", py, n);
    println!(
        "ratio of medians (Rust / rclpy): {:.2} (target <= 0.5); Rust p99 {rp:.0} µs (target < 1000)",
        rm / pm
    );
}
