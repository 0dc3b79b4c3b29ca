//! Recording: subscribe topics over ros2-client, write what arrives into a
//! [`BagWriter`], finish the bag when told to stop (SIGINT/SIGTERM in
//! `haltere record`).
//!
//! Each topic is subscribed best-effort with a keep-last [`RECORDER_DEPTH`]
//! history: it matches reliable and best-effort
//! publishers alike, as `ros2 bag record` does by adapting to the offers.
//! The latched topics ([`LATCHED_TOPICS`], `/arena/markers`, published once
//! and transient-local) are subscribed reliable and transient-local instead,
//! so the recorder also gets what was published before it started; such a
//! subscription matches transient-local publishers only.
//! A receive-side task per topic re-serialises the typed message (see the
//! crate docs, "Payload bytes") and hands it to the writer loop, which
//! stamps nothing itself: the log time is the wall-clock receive time, as in
//! rosbag2.
//!
//! # What a crash loses
//! The writer closes a chunk when it reaches [`RecordOptions::settings`]'
//! chunk size, and the loop here closes the open one every
//! [`RecordOptions::flush_interval`]; a closed chunk is written to the file
//! whole and handed to the OS at once (see [`crate::writer`]). So a
//! `kill -9` (or any other death of the process) loses the open chunk: the
//! messages received in the last `min(flush interval, time to fill a
//! chunk)`, plus the few still queued between the DDS receive tasks and the
//! writer. The file is then left without a summary; `haltere reindex`
//! rebuilds it. Every [`RecordOptions::fsync_interval`] the file is also
//! fsynced, which bounds what a power loss or kernel crash loses to that
//! interval plus the open chunk.

use std::future::Future;
use std::path::PathBuf;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use futures::StreamExt;
use ros2_client::{MessageTypeName, Name, Node, NodeName, NodeOptions};
use tokio::sync::mpsc;

use crate::cdr::{to_cdr, with_msg_type};
use crate::metadata::Qos;
use crate::writer::{BagError, BagSummary, BagWriter, WriteSettings};
use crate::MsgType;
use haltere_msgs::topics;

/// Default of [`RecordOptions::flush_interval`]: how often the open chunk
/// is closed and written out while recording.
pub const FLUSH_PERIOD: Duration = Duration::from_millis(500);

/// Default of [`RecordOptions::fsync_interval`].
pub const FSYNC_PERIOD: Duration = Duration::from_secs(1);

/// The gyro topics recorded by default.
pub const DEFAULT_TOPICS: [&str; 4] = [
    topics::FLY_IMU_TRUTH.name,
    topics::HALTERE_IMU.name,
    topics::HALTERE_LEFT_AFFERENTS.name,
    topics::HALTERE_RIGHT_AFFERENTS.name,
];

/// Every default topic of the flight graph (the topic table of
/// `docs/lockstep.md`, plus `/diagnostics` and the haltere state topics),
/// each of the type [`MsgType::of_known_topic`] gives.
pub const GRAPH_TOPICS: [&str; 19] = [
    topics::CLOCK.name,
    topics::FLY_IMU_TRUTH.name,
    topics::FLY_ODOM.name,
    topics::TF.name,
    topics::FLY_STATE.name,
    topics::HALTERE_LEFT_AFFERENTS.name,
    topics::HALTERE_RIGHT_AFFERENTS.name,
    topics::HALTERE_LEFT_STATE.name,
    topics::HALTERE_RIGHT_STATE.name,
    topics::HALTERE_IMU.name,
    topics::HALTERE_RATE_CYCLE.name,
    topics::DIAGNOSTICS.name,
    topics::FLY_CMD_VEL.name,
    topics::FLY_NAV_COMMAND.name,
    topics::FLY_CONTROL_DEBUG.name,
    topics::FLY_WRENCH.name,
    topics::ARENA_MARKERS.name,
    topics::LOCKSTEP_HALTERE_SENSING.name,
    topics::LOCKSTEP_RATE_DECODING.name,
];

/// Topics published once, reliable and transient-local (latched), recorded
/// with a reliable transient-local subscription.
pub const LATCHED_TOPICS: [&str; 1] = [topics::ARENA_MARKERS.name];

/// What to record.
#[derive(Debug, Clone)]
pub struct RecordOptions {
    /// Output directory (must not exist).
    pub dir: PathBuf,
    /// (topic, type).
    pub topics: Vec<(String, MsgType)>,
    pub domain_id: u16,
    /// Node name of the recorder.
    pub node_name: String,
    /// Chunking, compression, splitting.
    pub settings: WriteSettings,
    /// Close the open chunk (write it out) this often.
    pub flush_interval: Duration,
    /// fsync the file this often (None: never; the OS writes back on its
    /// own).
    pub fsync_interval: Option<Duration>,
    /// Print a line to stderr each time chunks are written out: how many
    /// messages are in the file, and the last log time among them.
    pub log_flushes: bool,
}

impl RecordOptions {
    /// Recording of `topics` into `dir` with the default settings.
    pub fn new(dir: PathBuf, topics: Vec<(String, MsgType)>, domain_id: u16) -> RecordOptions {
        RecordOptions {
            dir,
            topics,
            domain_id,
            node_name: "haltere_record".into(),
            settings: WriteSettings::default(),
            flush_interval: FLUSH_PERIOD,
            fsync_interval: Some(FSYNC_PERIOD),
            log_flushes: false,
        }
    }
}

/// Parses `TOPIC` (a known haltere topic) or `TOPIC:pkg/msg/Type`.
pub fn parse_topic_arg(arg: &str) -> Result<(String, MsgType), String> {
    let (topic, ty) = match arg.split_once(':') {
        Some((t, ty)) => (
            t,
            Some(MsgType::from_ros_name(ty).ok_or_else(|| {
                format!(
                    "{arg}: unsupported type {ty:?}; supported: {}",
                    MsgType::ALL.map(|t| t.ros_name()).join(", ")
                )
            })?),
        ),
        None => (arg, None),
    };
    let topic = if topic.starts_with('/') {
        topic.to_owned()
    } else {
        format!("/{topic}")
    };
    let ty = match ty.or_else(|| MsgType::of_known_topic(&topic)) {
        Some(t) => t,
        None => {
            return Err(format!(
                "{topic}: unknown type; give it as {topic}:pkg/msg/Type"
            ))
        }
    };
    Ok((topic, ty))
}

/// Reader history of the recorder: 1 s at 1 kHz, so a stall of the
/// recording process (a busy machine) does not overwrite unread samples.
pub const RECORDER_DEPTH: usize = 1000;

/// Depth of the latched topics' histories (recorder and player).
pub const LATCHED_DEPTH: usize = 10;

/// Whether `topic` is one of the [`LATCHED_TOPICS`].
pub fn is_latched(topic: &str) -> bool {
    LATCHED_TOPICS.contains(&topic)
}

/// The recorder's subscription QoS for `topic`:
/// [`haltere_ros::qos::sensor_subscription`] with a [`RECORDER_DEPTH`]
/// history, or reliable transient-local keep-last [`LATCHED_DEPTH`] for a
/// latched topic.
pub fn recorder_qos(topic: &str) -> ros2_client::QosProfile {
    use ros2_client::qos::{Durability, History, Reliability};
    if is_latched(topic) {
        return ros2_client::QosProfile::subscription_default()
            .reliability(Reliability::Reliable {
                when_full: ros2_client::qos::WhenFull::DEFAULT,
            })
            .durability(Durability::TransientLocal)
            .history(History::KeepLast {
                depth: LATCHED_DEPTH,
            });
    }
    haltere_ros::qos::sensor_subscription().history(History::KeepLast {
        depth: RECORDER_DEPTH,
    })
}

/// The QoS stored as "offered" for `topic` in the bag (what `ros2 bag play`
/// and [`crate::play`] offer again): the publishers' preset, or reliable
/// transient-local for a latched topic.
pub fn offered_qos(topic: &str) -> Qos {
    if is_latched(topic) {
        Qos::reliable_transient_local(LATCHED_DEPTH as u32)
    } else {
        Qos::reliable_volatile(haltere_ros::qos::SENSOR_PUBLISHER_DEPTH as u32)
    }
}

fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

fn ros<E: std::fmt::Debug>(what: &str) -> impl FnOnce(E) -> BagError + '_ {
    move |e| BagError::Ros(format!("{what}: {e:?}"))
}

/// One message as it arrived on a subscription of [`subscribe_cdr`]: the key
/// given there, the wall-clock receive time and the payload (see the crate
/// docs, "Payload bytes").
#[derive(Debug, Clone)]
pub struct CdrSample<K> {
    pub key: K,
    /// ns since the Unix epoch, wall clock, when the sample was taken.
    pub receive_time_ns: u64,
    /// CDR payload with its encapsulation header, as the publisher sent it.
    pub cdr: Vec<u8>,
}

/// A node for recording-like subscribers (the recorder, the Foxglove
/// bridge of `haltere launch --foxglove`) on `domain_id`, without rosout;
/// its spinner runs on the current tokio runtime. Call inside one.
pub fn subscriber_node(domain_id: u16, node_name: &str) -> Result<Node, BagError> {
    let context = haltere_ros::dds_context(domain_id).map_err(BagError::Ros)?;
    let mut node = context
        .new_node(
            NodeName::new("/", node_name).map_err(ros("node name"))?,
            NodeOptions::new().enable_rosout(false),
        )
        .map_err(ros("create the node"))?;
    tokio::spawn(node.spinner().map_err(ros("node spinner"))?.spin());
    Ok(node)
}

/// Subscribes `name` as type `msg_type` with [`recorder_qos`] and sends
/// every message that arrives, re-serialised to CDR, to `tx` tagged with
/// `key`. The receive task ends when `tx`'s receiver is dropped. A message
/// that cannot be received or re-serialised is reported on stderr, after
/// `who: `, and skipped. Call inside a tokio runtime.
pub fn subscribe_cdr<K: Copy + Send + 'static>(
    who: &'static str,
    node: &mut Node,
    name: &str,
    msg_type: MsgType,
    key: K,
    tx: mpsc::UnboundedSender<CdrSample<K>>,
) -> Result<(), BagError> {
    let parsed = Name::parse(name).map_err(|e| BagError::Ros(format!("topic {name:?}: {e}")))?;
    let (pkg, ty) = msg_type
        .ros_name()
        .split_once("/msg/")
        .ok_or_else(|| BagError::Invalid(msg_type.ros_name().into()))?;
    let topic = node
        .create_topic(&parsed, MessageTypeName::new(pkg, ty), &recorder_qos(name))
        .map_err(ros("create topic"))?;
    with_msg_type!(msg_type, T => {
        let sub = node
            .create_subscription::<T>(&topic, None)
            .map_err(ros("create subscription"))?;
        let name = name.to_owned();
        tokio::spawn(async move {
            let mut stream = Box::pin(sub.async_stream());
            while let Some(r) = stream.next().await {
                let receive_time_ns = now_ns();
                match r.map_err(|e| format!("{e:?}")).and_then(|(m, _)| to_cdr(&m)) {
                    Ok(cdr) => {
                        if tx.send(CdrSample { key, receive_time_ns, cdr }).is_err() {
                            break;
                        }
                    }
                    Err(e) => eprintln!("{who}: {name}: {e}"),
                }
            }
        });
    });
    Ok(())
}

/// Records until `stop` resolves, then finishes the bag (MCAP summary,
/// `metadata.yaml`). Call inside a tokio runtime.
pub async fn record(
    opts: RecordOptions,
    stop: impl Future<Output = ()>,
) -> Result<BagSummary, BagError> {
    if opts.topics.is_empty() {
        return Err(BagError::Invalid("no topics to record".into()));
    }
    if opts.flush_interval.is_zero() {
        return Err(BagError::Invalid("flush interval 0: must be > 0".into()));
    }
    if opts.fsync_interval.is_some_and(|d| d.is_zero()) {
        return Err(BagError::Invalid(
            "fsync interval 0: leave it unset not to fsync".into(),
        ));
    }
    let mut writer = BagWriter::create_with(&opts.dir, opts.settings.clone())?;
    let mut node = subscriber_node(opts.domain_id, &opts.node_name)?;

    let (tx, mut rx) = mpsc::unbounded_channel();
    for (name, ty) in &opts.topics {
        let id = writer.add_topic(name, *ty, vec![offered_qos(name)])?;
        subscribe_cdr("haltere record", &mut node, name, *ty, id, tx.clone())?;
    }
    drop(tx);

    tokio::pin!(stop);
    let mut flush = tokio::time::interval(opts.flush_interval);
    flush.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    // A period that never fires when fsync is off.
    let mut fsync = tokio::time::interval(opts.fsync_interval.unwrap_or(Duration::from_secs(3600)));
    fsync.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut dirty = false;
    let mut synced = 0;
    let mut logged = 0;
    let log = |w: &BagWriter, logged: &mut u64| {
        if opts.log_flushes && w.closed_message_count() != *logged {
            *logged = w.closed_message_count();
            eprintln!(
                "haltere record: flushed {} messages, last log time {} ns, file {}",
                logged,
                w.closed_last_log_time_ns().unwrap_or(0),
                w.file_names().last().map(String::as_str).unwrap_or("")
            );
        }
    };
    loop {
        tokio::select! {
            _ = &mut stop => break,
            r = rx.recv() => match r {
                Some(m) => {
                    writer.write(m.key, m.receive_time_ns, m.receive_time_ns, &m.cdr)?;
                    dirty = true;
                    log(&writer, &mut logged);
                }
                None => break,
            },
            _ = flush.tick() => {
                if dirty {
                    writer.flush()?;
                    dirty = false;
                    log(&writer, &mut logged);
                }
            }
            _ = fsync.tick() => {
                if opts.fsync_interval.is_some() && writer.closed_message_count() != synced {
                    synced = writer.closed_message_count();
                    writer.sync()?;
                }
            }
        }
    }
    // What already arrived is kept.
    while let Ok(m) = rx.try_recv() {
        writer.write(m.key, m.receive_time_ns, m.receive_time_ns, &m.cdr)?;
    }
    let summary = writer.finish()?;
    node.stop_spinner();
    Ok(summary)
}
