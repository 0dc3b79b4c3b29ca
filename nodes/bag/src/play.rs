//! Playback: republish a rosbag2 MCAP directory over ros2-client with its
//! original timing (log-time differences divided by the rate), optionally
//! publishing `/clock` (`rosgraph_msgs/msg/Clock`) with the bag time.
//!
//! Every topic is published with [`haltere_ros::qos::sensor_publisher`]
//! (reliable, volatile, keep-last 100), which matches rclpy's default and
//! sensor-data subscribers and the haltere nodes; a topic whose recorded
//! publishers were transient-local (`/arena/markers`) is published reliable
//! and transient-local, so that a viewer started later still gets it.
//! Topics of a type this crate has no mirror for are skipped with a warning.

use std::future::Future;
use std::path::PathBuf;
use std::time::Duration;

use ros2_client::{MessageTypeName, Name, Node, NodeName, NodeOptions, Publisher};

use crate::cdr::{from_cdr, with_msg_type};
use crate::writer::BagError;
use crate::{read_bag, MsgType};
use haltere_msgs::topics;

/// What to play.
#[derive(Debug, Clone)]
pub struct PlayOptions {
    pub dir: PathBuf,
    /// Playback speed factor (> 0); 2 plays twice as fast.
    pub rate: f64,
    /// Publish `/clock` from the bag's log times.
    pub clock: bool,
    /// Least bag-time interval between two `/clock` messages.
    pub clock_period: Duration,
    pub domain_id: u16,
    /// Wait before the first message, so that subscribers can match.
    pub delay: Duration,
    pub node_name: String,
}

/// What was played.
#[derive(Debug, Clone, PartialEq)]
pub struct PlaySummary {
    pub published: u64,
    pub skipped: u64,
    pub clock_messages: u64,
    /// Wall-clock time from the first to the last message.
    pub wall: Duration,
    /// Bag time from the first to the last message.
    pub bag: Duration,
    pub interrupted: bool,
}

trait CdrPublisher {
    fn publish_cdr(&self, cdr: &[u8]) -> Result<(), String>;
}

impl<T> CdrPublisher for Publisher<T>
where
    T: serde::Serialize + serde::de::DeserializeOwned,
{
    fn publish_cdr(&self, cdr: &[u8]) -> Result<(), String> {
        let m: T = from_cdr(cdr)?;
        self.publish(m).map_err(|e| format!("publish: {e}"))
    }
}

fn ros<E: std::fmt::Debug>(what: &str) -> impl FnOnce(E) -> BagError + '_ {
    move |e| BagError::Ros(format!("{what}: {e:?}"))
}

fn publisher(
    node: &mut Node,
    name: &str,
    msg_type: MsgType,
    qos: &ros2_client::QosProfile,
) -> Result<Box<dyn CdrPublisher>, BagError> {
    let parsed = Name::parse(name).map_err(|e| BagError::Ros(format!("topic {name:?}: {e}")))?;
    let (pkg, ty) = msg_type
        .ros_name()
        .split_once("/msg/")
        .ok_or_else(|| BagError::Invalid(msg_type.ros_name().into()))?;
    let topic = node
        .create_topic(&parsed, MessageTypeName::new(pkg, ty), qos)
        .map_err(ros("create topic"))?;
    with_msg_type!(msg_type, T => {
        let p = node
            .create_publisher::<T>(&topic, None)
            .map_err(ros("create publisher"))?;
        Ok(Box::new(p))
    })
}

/// Plays the bag until its end or until `stop` resolves. Call inside a
/// tokio runtime.
pub async fn play(
    opts: PlayOptions,
    stop: impl Future<Output = ()>,
) -> Result<PlaySummary, BagError> {
    if !(opts.rate.is_finite() && opts.rate > 0.0) {
        return Err(BagError::Invalid(format!(
            "--rate {} must be a positive number",
            opts.rate
        )));
    }
    let bag = read_bag(&opts.dir)?;
    let context = haltere_ros::dds_context(opts.domain_id).map_err(BagError::Ros)?;
    let mut node = context
        .new_node(
            NodeName::new("/", &opts.node_name).map_err(ros("node name"))?,
            NodeOptions::new().enable_rosout(false),
        )
        .map_err(ros("create the node"))?;
    tokio::spawn(node.spinner().map_err(ros("node spinner"))?.spin());

    let qos = haltere_ros::qos::sensor_publisher();
    let latched = qos
        .clone()
        .durability(ros2_client::qos::Durability::TransientLocal)
        .history(ros2_client::qos::History::KeepLast {
            depth: crate::record::LATCHED_DEPTH,
        });
    let mut pubs: Vec<Option<Box<dyn CdrPublisher>>> = Vec::new();
    for t in &bag.topics {
        let qos = if t.transient_local() { &latched } else { &qos };
        match t.msg_type {
            Some(ty) => pubs.push(Some(publisher(&mut node, &t.name, ty, qos)?)),
            None => {
                eprintln!(
                    "haltere play: skipping {} ({}): no message mirror for this type",
                    t.name, t.type_name
                );
                pubs.push(None);
            }
        }
    }
    let clock = if opts.clock {
        Some(publisher(
            &mut node,
            topics::CLOCK.name,
            MsgType::Clock,
            &haltere_ros::qos::clock_publisher(),
        )?)
    } else {
        None
    };

    tokio::pin!(stop);
    let mut summary = PlaySummary {
        published: 0,
        skipped: 0,
        clock_messages: 0,
        wall: Duration::ZERO,
        bag: Duration::ZERO,
        interrupted: false,
    };
    tokio::select! {
        _ = tokio::time::sleep(opts.delay) => {}
        _ = &mut stop => { summary.interrupted = true; }
    }
    let first = bag.messages.first().map_or(0, |m| m.log_time_ns);
    let start = tokio::time::Instant::now();
    let mut last_clock: Option<u64> = None;
    if !summary.interrupted {
        for m in &bag.messages {
            let offset = Duration::from_secs_f64((m.log_time_ns - first) as f64 * 1e-9 / opts.rate);
            let due = start + offset;
            if due > tokio::time::Instant::now() {
                tokio::select! {
                    _ = tokio::time::sleep_until(due) => {}
                    _ = &mut stop => { summary.interrupted = true; break; }
                }
            }
            if let Some(c) = &clock {
                let period = opts.clock_period.as_nanos() as u64;
                if last_clock.is_none_or(|l| m.log_time_ns >= l + period) {
                    let t = haltere_msgs::Time::from_nanos(m.log_time_ns as i64)
                        .unwrap_or(haltere_msgs::Time::ZERO);
                    let cdr = crate::cdr::to_cdr(&haltere_msgs::Clock { clock: t })
                        .map_err(BagError::Invalid)?;
                    c.publish_cdr(&cdr).map_err(BagError::Ros)?;
                    last_clock = Some(m.log_time_ns);
                    summary.clock_messages += 1;
                }
            }
            match &pubs[m.topic] {
                Some(p) => match p.publish_cdr(&m.data) {
                    Ok(()) => summary.published += 1,
                    Err(e) => {
                        eprintln!("haltere play: {}: {e}", bag.topics[m.topic].name);
                        summary.skipped += 1;
                    }
                },
                None => summary.skipped += 1,
            }
            summary.bag = Duration::from_nanos(m.log_time_ns - first);
        }
    }
    summary.wall = start.elapsed();
    // Let reliable writers deliver the last samples before the participant
    // goes away.
    tokio::time::sleep(Duration::from_millis(300)).await;
    node.stop_spinner();
    Ok(summary)
}
