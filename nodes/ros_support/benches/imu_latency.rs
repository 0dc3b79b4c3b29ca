//! Latency of one `sensor_msgs/Imu` hop at 1 kHz: Rust → Rust (ros2-client,
//! two DDS participants in this process, the project's sensor QoS presets)
//! and rclpy → rclpy (two Python processes, rclpy default QoS), in the same
//! run. Latency = receive wall time − `header.stamp` (wall time at publish).
//!
//! While each path runs, one probe thread per CPU (pinned to it) sleeps 1 ms
//! at a time and records every sleep that overran by more than 1 ms: a host
//! stall of that CPU, which no DDS stack can hide. The p99 is printed over
//! all samples (what the target is judged on) and, to show where the tail
//! comes from, over the samples that were not in flight during such a stall.
//!
//! `cargo bench -p haltere_ros --bench imu_latency` (needs the venv:
//! `scripts/setup_python.sh`). Environment: `IMU_LATENCY_N` (default 3000),
//! `IMU_LATENCY_DOMAIN` (default 130; rclpy uses the next one).

use std::path::PathBuf;
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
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

/// One received sample: wall time at publish and latency, ns.
type Sample = (i64, i64);

/// Host stalls seen by threads, one pinned to each CPU, that sleep 1 ms at
/// a time: the wall-time spans (ns) by which a sleep overran by more than
/// 1 ms.
struct StallProbe {
    stop: Arc<AtomicBool>,
    threads: Vec<std::thread::JoinHandle<Vec<(i64, i64)>>>,
}

impl StallProbe {
    const SLEEP: Duration = Duration::from_millis(1);
    const OVERRUN_NS: i64 = 1_000_000;

    fn start() -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
        let threads = (0..cpus)
            .map(|cpu| Self::spawn(cpu, stop.clone()))
            .collect();
        Self { stop, threads }
    }

    fn spawn(cpu: usize, flag: Arc<AtomicBool>) -> std::thread::JoinHandle<Vec<(i64, i64)>> {
        std::thread::spawn(move || {
            pin_to_cpu(cpu);
            let mut stalls = Vec::new();
            while !flag.load(Ordering::Relaxed) {
                let t0 = now_ns();
                std::thread::sleep(Self::SLEEP);
                let t1 = now_ns();
                let due = t0 + Self::SLEEP.as_nanos() as i64;
                if t1 - due > Self::OVERRUN_NS {
                    stalls.push((due, t1));
                }
            }
            stalls
        })
    }

    fn finish(self) -> Vec<(i64, i64)> {
        self.stop.store(true, Ordering::Relaxed);
        let mut all: Vec<(i64, i64)> = self
            .threads
            .into_iter()
            .flat_map(|t| t.join().unwrap())
            .collect();
        all.sort_unstable();
        all
    }
}

/// Pins the calling thread to `cpu` (best effort: unpinned if refused).
fn pin_to_cpu(cpu: usize) {
    // SAFETY: `set` is a plain bit set on the stack, passed with its size.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
    }
}

fn quantile_us(sorted: &[i64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() as f64 - 1.0) * p).round() as usize] as f64 * 1e-3
}

/// Prints the statistics of one path; returns (median, p99, p99 outside
/// host stalls), µs.
fn stats(name: &str, samples: &[Sample], sent: usize, stalls: &[(i64, i64)]) -> (f64, f64, f64) {
    let in_stall = |&(t, lat): &Sample| stalls.iter().any(|&(a, b)| a < t + lat && b > t);
    let mut all: Vec<i64> = samples.iter().map(|s| s.1).collect();
    let mut clear: Vec<i64> = samples
        .iter()
        .filter(|s| !in_stall(s))
        .map(|s| s.1)
        .collect();
    all.sort_unstable();
    clear.sort_unstable();
    let (med, p99, p99_clear) = (
        quantile_us(&all, 0.5),
        quantile_us(&all, 0.99),
        quantile_us(&clear, 0.99),
    );
    let slow = |s: &&Sample| s.1 > 1_000_000;
    let slow_total = samples.iter().filter(slow).count();
    let slow_in_stall = samples.iter().filter(slow).filter(|s| in_stall(s)).count();
    let longest = stalls.iter().map(|(a, b)| b - a).max().unwrap_or(0) as f64 * 1e-6;
    println!(
        "{name}: {} of {sent} received, loss {:.2} %, median {med:.0} µs, p99 {p99:.0} µs, max {:.0} µs",
        all.len(),
        100.0 * (sent - all.len()) as f64 / sent as f64,
        quantile_us(&all, 1.0)
    );
    println!(
        "  host stalls (a 1 ms sleep on some CPU overran by > 1 ms): {}, longest {longest:.1} ms; \
         {} samples in flight during one, {slow_in_stall} of the {slow_total} over 1 ms; \
         p99 of the other {}: {p99_clear:.0} µs",
        stalls.len(),
        all.len() - clear.len(),
        clear.len()
    );
    (med, p99, p99_clear)
}

async fn rust_to_rust(domain: u16, n: usize) -> Vec<Sample> {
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
                    let t = m.header.stamp.as_nanos();
                    lat.push((t, now_ns() - t));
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

fn rclpy_to_rclpy(domain: u16, n: usize) -> Vec<Sample> {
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
    let column = |k: &str| -> Vec<i64> {
        v[k].as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_i64().unwrap())
            .collect()
    };
    column("sent_ns")
        .into_iter()
        .zip(column("latency_ns"))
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
    let probe = StallProbe::start();
    let rust = rt.block_on(rust_to_rust(domain, n));
    let rust_stalls = probe.finish();
    rt.shutdown_timeout(Duration::from_millis(200));
    let (rm, rp, rp_clear) = stats("Rust -> Rust (ros2-client)", &rust, n, &rust_stalls);
    let probe = StallProbe::start();
    let py = rclpy_to_rclpy(domain + 1, n);
    let py_stalls = probe.finish();
    let (pm, _, _) = stats("rclpy -> rclpy", &py, n, &py_stalls);
    println!(
        "ratio of medians (Rust / rclpy): {:.2} (target <= 0.5); Rust p99 {rp:.0} µs (target < 1000; \
         {rp_clear:.0} µs outside host stalls)",
        rm / pm
    );
}
