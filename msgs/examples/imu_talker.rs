//! Publishes a deterministic `sensor_msgs/Imu` stream with ros2-client, for
//! the rclpy interop test (`tests/rclpy_interop.rs`, listener
//! `tests/py/imu_listener.py`).
//!
//! ```text
//! ROS_DOMAIN_ID=61 cargo run -p haltere_msgs --example imu_talker -- \
//!     [--topic /imu] [--count 50] [--rate-hz 50] [--match-timeout-s 20]
//! ```
//!
//! * ros2-client 0.12 ignores `ROS_DOMAIN_ID`; it is read here and passed to
//!   the `Context`.
//! * QoS: reliable, keep-last 10, volatile, the same as rclpy's default
//!   (`create_subscription(Imu, topic, cb, 10)`), so both default ends match.
//!   ros2-client's own default (best-effort) would not match a reliable rclpy
//!   subscriber. A full send window waits up to 100 ms.
//! * It waits until a subscriber has matched (about 1.2 s for an rclpy peer)
//!   before the first message, since a volatile reader misses what was
//!   published before it matched, then lingers so the reliable protocol can
//!   deliver the last samples.
//!
//! Message `i` (0-based) is [`sample`]`(i)`; the listener checks every field.

use std::time::Duration;

use anyhow::{bail, Context as _};
use haltere_msgs::{Header, Imu, Quaternion, RosType, Time, Vector3};
use ros2_client::{
    qos::{Durability, History, Reliability, WhenFull},
    Context, ContextOptions, Name, NodeName, NodeOptions, QosProfile,
};

/// Message `i` of the stream. `tests/py/imu_listener.py` computes the same.
fn sample(i: u32) -> Imu {
    let k = f64::from(i);
    Imu {
        header: Header::new(
            Time {
                sec: 1000,
                nanosec: i * 1_000_000,
            },
            "base_link",
        ),
        orientation: Quaternion {
            x: 0.1,
            y: -0.2,
            z: 0.3,
            w: 0.86f64.sqrt(),
        },
        orientation_covariance: std::array::from_fn(|j| 0.001 * (j as f64 + 1.0)),
        angular_velocity: Vector3 {
            x: 0.01 * k,
            y: -0.02 * k,
            z: 0.5 + k,
        },
        angular_velocity_covariance: std::array::from_fn(|j| 1e-4 * (j as f64) + k),
        linear_acceleration: Vector3 {
            x: 0.25,
            y: -0.125,
            z: 9.80665,
        },
        linear_acceleration_covariance: Imu::COVARIANCE_NOT_PROVIDED,
    }
}

/// `ROS_DOMAIN_ID`, 0 when unset, as rcl reads it.
fn domain_id_from_env() -> anyhow::Result<u16> {
    match std::env::var("ROS_DOMAIN_ID") {
        Err(std::env::VarError::NotPresent) => Ok(0),
        Err(e) => bail!("ROS_DOMAIN_ID: {e}"),
        Ok(s) if s.trim().is_empty() => Ok(0),
        Ok(s) => {
            let id: u16 = s
                .trim()
                .parse()
                .with_context(|| format!("ROS_DOMAIN_ID={s:?}"))?;
            if id > 232 {
                bail!("ROS_DOMAIN_ID={id} is out of the range 0..=232 ROS 2 allows");
            }
            Ok(id)
        }
    }
}

struct Args {
    topic: String,
    count: u32,
    rate_hz: f64,
    match_timeout: Duration,
}

fn parse_args() -> anyhow::Result<Args> {
    let mut args = Args {
        topic: "/imu".into(),
        count: 50,
        rate_hz: 50.0,
        match_timeout: Duration::from_secs(20),
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().with_context(|| format!("{flag} needs a value"));
        match flag.as_str() {
            "--topic" => args.topic = value()?,
            "--count" => args.count = value()?.parse()?,
            "--rate-hz" => args.rate_hz = value()?.parse()?,
            "--match-timeout-s" => args.match_timeout = Duration::from_secs_f64(value()?.parse()?),
            other => bail!("unknown argument {other:?}"),
        }
    }
    if !(args.rate_hz.is_finite() && args.rate_hz > 0.0) {
        bail!("--rate-hz must be > 0");
    }
    if args.count > 999 {
        bail!("--count must be at most 999 (the stamp's nanosec counts milliseconds)");
    }
    Ok(args)
}

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    let args = parse_args()?;
    let domain_id = domain_id_from_env()?;

    let context = Context::with_options(ContextOptions::new().domain_id(domain_id))
        .context("create DDS context")?;
    let mut node = context
        .new_node(
            NodeName::new("/", "imu_talker")?,
            NodeOptions::new().enable_rosout(true),
        )
        .context("create node")?;
    tokio::spawn(node.spinner()?.spin());

    let qos = QosProfile::publisher_default()
        .reliability(Reliability::Reliable {
            when_full: WhenFull::Wait(Duration::from_millis(100)),
        })
        .durability(Durability::Volatile)
        // Deep enough to hold every sample until the reader has acknowledged
        // it: with keep-last 10 a reader starved for 10 periods (seen under a
        // loaded CI machine) NACKs samples the writer has already replaced.
        .history(History::KeepLast { depth: 100 });
    let topic = node.create_topic(&Name::parse(&args.topic)?, Imu::message_type_name(), &qos)?;
    let publisher = node.create_publisher::<Imu>(&topic, None)?;

    eprintln!(
        "imu_talker: domain {domain_id}, {}, waiting for a subscriber",
        args.topic
    );
    tokio::time::timeout(args.match_timeout, publisher.wait_for_subscription(&node))
        .await
        .with_context(|| format!("no subscriber matched within {:?}", args.match_timeout))?;
    // The remote reader matches our writer at about the same time; give its
    // side of discovery a moment so the first sample is not sent too early.
    tokio::time::sleep(Duration::from_millis(300)).await;

    let mut ticker = tokio::time::interval(Duration::from_secs_f64(1.0 / args.rate_hz));
    for i in 0..args.count {
        ticker.tick().await;
        if let Err(e) = publisher.async_publish(sample(i)).await {
            bail!("publish {i}: {e:?}");
        }
    }
    eprintln!("imu_talker: published {} messages", args.count);
    // Let the reliable protocol repair and deliver the last samples.
    tokio::time::sleep(Duration::from_millis(1000)).await;
    Ok(())
}
