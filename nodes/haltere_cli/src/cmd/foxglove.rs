//! The live view of `haltere launch FILE --foxglove PORT` (and of
//! `haltere foxglove`): a Foxglove WebSocket server (the Foxglove SDK's,
//! the `foxglove` crate) that serves the graph's topics as `foxglove_bridge`
//! does, one channel per topic with `cdr` payloads and a `ros2msg` schema.
//!
//! * **Subscriptions** are the recorder's ([`haltere_bag::record::subscribe_cdr`]):
//!   best-effort keep-last histories that match reliable and best-effort
//!   publishers, reliable transient-local for the latched `/arena/markers`.
//!   The payload is the publisher's CDR, encapsulation header included, as a
//!   rosbag2 MCAP stores it.
//! * **Schemas** are the bag writer's ([`haltere_bag::MsgType::ros2msg_schema`]):
//!   the type's `.msg` text followed by its dependencies, each in a
//!   `MSG: pkg/Name` block, as in MCAP. A topic of a type the bag crate
//!   does not know is refused at start-up, naming it.
//! * **Time**: every message is stamped (its Foxglove log time) with the
//!   sim time of the sample it describes, its `header.stamp` (the first
//!   transform's for `/tf`, the time itself for `/clock`). A message
//!   without one (a Twist, `/fly/state`, the markers, which the plant
//!   stamps 0) gets the sim time of the latest `/clock`. The server
//!   announces that time to clients (capability `time`), as
//!   `foxglove_bridge` does with `use_sim_time`. Before the first `/clock`
//!   (and in a graph without one) the wall clock stands in for it.
//! * **Latched topics** (`/arena/markers`, published once at start-up) are
//!   sent again to each client when it subscribes, as a transient-local
//!   subscription would get them.
//! * **Binding**: 127.0.0.1 unless another address is asked for. The
//!   protocol has no authentication: anyone who can reach the port can read
//!   every served topic (docs/foxglove.md).

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::{SystemTime, UNIX_EPOCH};

use clap::Args;
use foxglove::websocket::{Capability, ChannelView, Client, ServerListener};
use foxglove::{
    ChannelBuilder, ChannelId, Context, PartialMetadata, RawChannel, Schema, WebSocketServer,
    WebSocketServerHandle,
};
use haltere_bag::record::{is_latched, parse_topic_arg, subscribe_cdr, subscriber_node, CdrSample};
use haltere_bag::MsgType;
use tokio::sync::mpsc;

use crate::output::{CliError, CliResult};
use haltere_msgs::topics;

/// The Foxglove WebSocket protocol's usual port (Foxglove's
/// "Open connection" dialog proposes ws://localhost:8765).
pub const DEFAULT_PORT: u16 = 8765;

/// The address served unless `--foxglove-bind` says otherwise.
pub const DEFAULT_BIND: &str = "127.0.0.1";

/// The topics served by default: `/clock` and the viewer and loop topics of
/// the fly graph, every one of a type with a known schema.
pub const DEFAULT_TOPICS: [&str; 16] = [
    topics::CLOCK.name,
    topics::TF.name,
    topics::ARENA_MARKERS.name,
    topics::FLY_ODOM.name,
    topics::FLY_IMU_TRUTH.name,
    topics::HALTERE_IMU.name,
    topics::FLY_STATE.name,
    topics::DIAGNOSTICS.name,
    topics::FLY_CMD_VEL.name,
    topics::FLY_NAV_COMMAND.name,
    topics::FLY_CONTROL_DEBUG.name,
    topics::FLY_WRENCH.name,
    topics::HALTERE_LEFT_AFFERENTS.name,
    topics::HALTERE_RIGHT_AFFERENTS.name,
    topics::HALTERE_LEFT_STATE.name,
    topics::HALTERE_RIGHT_STATE.name,
];

/// The prefix of the bridge's messages on stderr.
const WHO: &str = "haltere foxglove";

/// The server's announced time is refreshed at most this often, ns of sim
/// time.
const TIME_BROADCAST_PERIOD_NS: u64 = 10_000_000;

/// What to serve, where.
#[derive(Debug, Clone)]
pub struct BridgeOptions {
    /// Address to listen on.
    pub bind: String,
    /// TCP port; 0: any free port (the one taken is printed).
    pub port: u16,
    /// (topic, type), each served as one channel.
    pub topics: Vec<(String, MsgType)>,
    /// DDS domain to subscribe on.
    pub domain_id: u16,
}

/// The topics of `--foxglove-topic` arguments (`TOPIC` of the graph's topic
/// contract, or `TOPIC:pkg/msg/Type`), or [`DEFAULT_TOPICS`] when there are
/// none. A topic of unknown type, or of a type without a known schema, is an
/// error naming it.
pub fn parse_topics(args: &[String]) -> CliResult<Vec<(String, MsgType)>> {
    let parse = |t: &str| {
        parse_topic_arg(t).map_err(|e| {
            CliError::Usage(format!(
                "--foxglove-topic {e} (no ros2msg schema is known for it, so Foxglove \
                 could not decode it)"
            ))
        })
    };
    let topics: Vec<(String, MsgType)> = if args.is_empty() {
        DEFAULT_TOPICS
            .iter()
            .map(|t| parse(t))
            .collect::<Result<_, _>>()?
    } else {
        args.iter().map(|t| parse(t)).collect::<Result<_, _>>()?
    };
    for (i, (t, _)) in topics.iter().enumerate() {
        if topics[..i].iter().any(|(u, _)| u == t) {
            return Err(CliError::Usage(format!(
                "--foxglove-topic {t}: given twice"
            )));
        }
    }
    Ok(topics)
}

/// Where the sample time of a `ty` message sits in its CDR payload (bytes
/// from the start, the 4-byte encapsulation header included): the
/// `builtin_interfaces/Time` that opens the message (`header.stamp`, or a
/// Clock's `clock`), or, in a TFMessage, the one that opens its first
/// transform, after the sequence's u32 length. None for the types without a
/// stamp, and for MarkerArray (each marker has its own; the plant's are 0).
fn stamp_offset(ty: MsgType) -> Option<usize> {
    match ty {
        MsgType::Twist | MsgType::DiagnosticStatus | MsgType::MarkerArray => None,
        MsgType::TFMessage => Some(8),
        _ => Some(4),
    }
}

/// The sample time of a `ty` payload, ns (see [`stamp_offset`]); None
/// without one, for an empty TFMessage, and for a zero or negative time.
fn sample_time_ns(ty: MsgType, cdr: &[u8]) -> Option<u64> {
    let at = stamp_offset(ty)?;
    let little = match cdr.get(..2)? {
        [0, 1] | [0, 3] => true,
        [0, 0] | [0, 2] => false,
        _ => return None,
    };
    let word = |i: usize| -> Option<[u8; 4]> { cdr.get(i..i + 4)?.try_into().ok() };
    let u32_at = |i: usize| {
        word(i).map(|b| {
            if little {
                u32::from_le_bytes(b)
            } else {
                u32::from_be_bytes(b)
            }
        })
    };
    if ty == MsgType::TFMessage && u32_at(4)? == 0 {
        return None;
    }
    let sec = u32_at(at)? as i32 as i64;
    let nanosec = u32_at(at + 4)? as i64;
    let ns = sec * 1_000_000_000 + nanosec;
    (ns > 0).then_some(ns as u64)
}

fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

/// The sim time of the latest `/clock`, and the latched topics' last
/// payloads.
#[derive(Default)]
struct Shared {
    sim_time_ns: Option<u64>,
    latched: HashMap<ChannelId, Vec<u8>>,
}

impl Shared {
    fn log_time(&self) -> u64 {
        self.sim_time_ns.unwrap_or_else(now_ns)
    }
}

/// Sends the latched topics' last message to each new subscriber.
struct Listener {
    shared: Arc<Mutex<Shared>>,
    channels: HashMap<ChannelId, Arc<RawChannel>>,
}

impl ServerListener for Listener {
    fn on_subscribe(&self, client: Client, channel: ChannelView) {
        let (Some(ch), Ok(shared)) = (self.channels.get(&channel.id()), self.shared.lock()) else {
            return;
        };
        if let Some(msg) = shared.latched.get(&channel.id()) {
            let meta = PartialMetadata::with_log_time(shared.log_time());
            ch.log_with_meta_to_sink(msg, meta, client.sink_id());
        }
    }
}

/// A running bridge: the WebSocket server and the DDS subscriptions on their
/// own tokio runtime. [`Bridge::stop`] ends both.
pub struct Bridge {
    runtime: tokio::runtime::Runtime,
    server: SharedServer,
    /// The channels' context; the server holds it weakly only.
    _context: Arc<Context>,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    /// The address served, `ws://HOST:PORT`.
    pub url: String,
}

impl Bridge {
    /// Binds `opts.bind:opts.port` (a port in use is an error naming it),
    /// then subscribes every topic on `opts.domain_id`.
    pub fn start(opts: &BridgeOptions) -> CliResult<Bridge> {
        if opts.topics.is_empty() {
            return Err(CliError::Usage("--foxglove: no topics to serve".into()));
        }
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .thread_name("foxglove")
            .enable_all()
            .build()
            .map_err(|e| CliError::Failed(anyhow::anyhow!("tokio runtime: {e}")))?;
        let context = Context::new();
        let mut channels = HashMap::new();
        let mut by_topic = Vec::new();
        for (topic, ty) in &opts.topics {
            let schema = Schema::new(ty.ros_name(), "ros2msg", ty.ros2msg_schema().into_bytes());
            let ch = ChannelBuilder::new(topic)
                .message_encoding("cdr")
                .schema(schema)
                .context(&context)
                .build_raw()
                .map_err(|e| CliError::Failed(anyhow::anyhow!("Foxglove channel {topic}: {e}")))?;
            channels.insert(ch.id(), ch.clone());
            by_topic.push((topic.clone(), *ty, ch));
        }
        let shared = Arc::new(Mutex::new(Shared::default()));
        let listener = Arc::new(Listener {
            shared: shared.clone(),
            channels,
        });
        let server = WebSocketServer::new()
            .name("haltere")
            .bind(opts.bind.clone(), opts.port)
            .capabilities([Capability::Time])
            .listener(listener)
            .context(&context)
            .tokio_runtime(runtime.handle());
        let server = runtime
            .block_on(server.start())
            .map_err(|e| bind_error(opts, e))?;
        let url = format!("ws://{}", host_port(&opts.bind, server.port()));

        let (stop_tx, stop_rx) = tokio::sync::oneshot::channel();
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let domain_id = opts.domain_id;
        let server: SharedServer = Arc::new(Mutex::new(Some(server)));
        let for_task = server.clone();
        runtime.spawn(async move {
            let r = forward(domain_id, by_topic, shared, for_task, stop_rx, &ready_tx).await;
            if let Err(e) = r {
                let _ = ready_tx.send(Err(e));
            }
        });
        match ready_rx.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => {
                if let Some(h) = server.lock().ok().and_then(|mut s| s.take()) {
                    h.stop().detach_all();
                }
                return Err(CliError::Failed(anyhow::anyhow!("Foxglove bridge: {e}")));
            }
            Err(_) => {
                return Err(CliError::Failed(anyhow::anyhow!(
                    "Foxglove bridge: the subscriber task ended before it started"
                )))
            }
        }
        Ok(Bridge {
            runtime,
            server,
            _context: context,
            stop: Some(stop_tx),
            url,
        })
    }

    /// Closes the clients' connections and the subscriptions.
    pub fn stop(mut self) {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        let server = self.server.lock().ok().and_then(|mut s| s.take());
        if let Some(server) = server {
            let h = server.stop();
            self.runtime.block_on(h.wait());
        }
        // ros2-client's background tasks log harmless errors while torn down.
        self.runtime
            .shutdown_timeout(std::time::Duration::from_millis(200));
    }
}

/// A port in use (or an address that cannot be bound) as an error naming
/// both.
fn bind_error(opts: &BridgeOptions, e: foxglove::FoxgloveError) -> CliError {
    let addr = host_port(&opts.bind, opts.port);
    match e {
        foxglove::FoxgloveError::Bind(io) if io.kind() == std::io::ErrorKind::AddrInUse => {
            CliError::Usage(format!(
                "Foxglove server: port {} is already in use on {} ({io}); another Foxglove \
                 bridge or `haltere launch --foxglove` may be running: stop it or choose \
                 another port",
                opts.port, opts.bind
            ))
        }
        foxglove::FoxgloveError::Bind(io) => CliError::Usage(format!(
            "Foxglove server: cannot listen on {addr} ({io}); check the bind address"
        )),
        e => CliError::Failed(anyhow::anyhow!("Foxglove server on {addr}: {e}")),
    }
}

/// `HOST:PORT`, an IPv6 address in brackets.
fn host_port(host: &str, port: u16) -> String {
    if host.contains(':') {
        format!("[{host}]:{port}")
    } else {
        format!("{host}:{port}")
    }
}

/// The server, shared by the bridge (which stops it) and the forwarding
/// task (which announces the time).
type SharedServer = Arc<Mutex<Option<WebSocketServerHandle>>>;

/// Subscribes every topic and logs what arrives on its channel until `stop`.
async fn forward(
    domain_id: u16,
    topics: Vec<(String, MsgType, Arc<RawChannel>)>,
    shared: Arc<Mutex<Shared>>,
    server: SharedServer,
    mut stop: tokio::sync::oneshot::Receiver<()>,
    ready: &std::sync::mpsc::Sender<Result<(), String>>,
) -> Result<(), String> {
    let mut node = subscriber_node(domain_id, "haltere_foxglove").map_err(|e| e.to_string())?;
    let (tx, mut rx) = mpsc::unbounded_channel::<CdrSample<usize>>();
    // /clock drives the log time even when it is not served.
    const CLOCK: usize = usize::MAX;
    if !topics.iter().any(|(t, _, _)| t == topics::CLOCK.name) {
        subscribe_cdr(
            WHO,
            &mut node,
            topics::CLOCK.name,
            MsgType::Clock,
            CLOCK,
            tx.clone(),
        )
        .map_err(|e| e.to_string())?;
    }
    for (i, (name, ty, _)) in topics.iter().enumerate() {
        subscribe_cdr(WHO, &mut node, name, *ty, i, tx.clone())
            .map_err(|e| format!("{name}: {e}"))?;
    }
    drop(tx);
    let _ = ready.send(Ok(()));
    let mut announced: Option<u64> = None;
    loop {
        let m = tokio::select! {
            _ = &mut stop => break,
            m = rx.recv() => match m { Some(m) => m, None => break },
        };
        let is_clock = m.key == CLOCK
            || topics
                .get(m.key)
                .is_some_and(|(t, _, _)| t == topics::CLOCK.name);
        if is_clock {
            if let Ok(c) = haltere_bag::cdr::from_cdr::<haltere_msgs::Clock>(&m.cdr) {
                let ns = c.clock.as_nanos().max(0) as u64;
                if let Ok(mut s) = shared.lock() {
                    s.sim_time_ns = Some(ns);
                }
                // A jump backwards (a restart) is announced at once.
                if announced.is_none_or(|a| ns < a || ns - a >= TIME_BROADCAST_PERIOD_NS) {
                    if let Some(h) = server.lock().ok().as_deref().and_then(Option::as_ref) {
                        h.broadcast_time(ns);
                    }
                    announced = Some(ns);
                }
            }
        }
        let Some((name, ty, ch)) = topics.get(m.key) else {
            continue;
        };
        let latest = match shared.lock() {
            Ok(mut s) => {
                if is_latched(name) {
                    s.latched.insert(ch.id(), m.cdr.clone());
                }
                s.log_time()
            }
            Err(_) => now_ns(),
        };
        let log_time = sample_time_ns(*ty, &m.cdr).unwrap_or(latest);
        ch.log_with_meta(&m.cdr, PartialMetadata::with_log_time(log_time));
    }
    node.stop_spinner();
    Ok(())
}

/// `haltere foxglove`: the bridge alone, for a graph started otherwise.
#[derive(Args)]
pub struct FoxgloveArgs {
    /// TCP port to serve (0: any free port, printed)
    #[arg(long, default_value_t = DEFAULT_PORT)]
    pub port: u16,
    /// Address to listen on; anything but 127.0.0.1 lets everyone who can
    /// reach it read every served topic (the protocol has no authentication)
    #[arg(long, default_value = DEFAULT_BIND)]
    pub bind: String,
    /// Topic to serve (repeatable), TOPIC or TOPIC:pkg/msg/Type; default:
    /// the fly graph's viewer and loop topics
    #[arg(long = "topic")]
    pub topics: Vec<String>,
    /// DDS domain (default: ROS_DOMAIN_ID, else 0)
    #[arg(long)]
    pub domain_id: Option<u16>,
}

pub fn run(a: FoxgloveArgs) -> CliResult {
    let topics = parse_topics(&a.topics)?;
    let domain_id =
        haltere_bag::resolve_domain(a.domain_id).map_err(|e| CliError::Usage(e.to_string()))?;
    let bridge = Bridge::start(&BridgeOptions {
        bind: a.bind,
        port: a.port,
        topics,
        domain_id,
    })?;
    eprintln!(
        "[foxglove] serving on {} (domain {domain_id}); SIGINT to stop",
        bridge.url
    );
    super::supervise::install_stop_handler();
    while !super::supervise::stop_requested() {
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    bridge.stop();
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_topics_have_schemas_and_include_the_viewer_topics() {
        let topics = parse_topics(&[]).unwrap();
        assert_eq!(topics.len(), DEFAULT_TOPICS.len());
        for t in [
            "/tf",
            "/arena/markers",
            "/fly/odom",
            "/fly/imu/truth",
            "/haltere/imu",
            "/fly/state",
            "/diagnostics",
        ] {
            assert!(topics.iter().any(|(u, _)| u == t), "{t} not served");
        }
        for (t, ty) in &topics {
            let schema = ty.ros2msg_schema();
            assert!(!schema.trim().is_empty(), "{t}: empty schema");
        }
    }

    #[test]
    fn unknown_or_repeated_topics_are_refused_naming_them() {
        let err = |args: &[&str]| {
            let args: Vec<String> = args.iter().map(|s| s.to_string()).collect();
            match parse_topics(&args) {
                Err(CliError::Usage(e)) => e,
                other => panic!("{args:?}: {:?}", other.map(|t| t.len())),
            }
        };
        assert!(err(&["/nope"]).contains("/nope: unknown type"));
        assert!(err(&["/a:foo_msgs/msg/Bar"]).contains("foo_msgs/msg/Bar"));
        assert!(err(&["/fly/odom", "/fly/odom"]).contains("/fly/odom: given twice"));
        let ok = parse_topics(&["/x:sensor_msgs/msg/Imu".into()]).unwrap();
        assert_eq!(ok, vec![("/x".to_owned(), MsgType::Imu)]);
    }

    /// The sample time is where [`stamp_offset`] says for every type: the
    /// first field of the definition is the stamp (a Header or a Time), or
    /// the first transform's; and it reads back from real payloads.
    #[test]
    fn the_sample_time_is_read_from_the_stamp_of_every_type() {
        assert_eq!(MsgType::ALL.len(), 16);
        for ty in MsgType::ALL {
            // The first field: the first line that is not a comment.
            let first = ty
                .definition()
                .lines()
                .map(str::trim)
                .find(|l| !l.is_empty() && !l.starts_with('#'))
                .unwrap_or("");
            let want = if first.starts_with("std_msgs/Header ")
                || first.starts_with("builtin_interfaces/Time ")
            {
                Some(4)
            } else if first.starts_with("geometry_msgs/TransformStamped[] ") {
                Some(8)
            } else {
                None
            };
            // The markers carry per-marker stamps only.
            let want = if ty == MsgType::MarkerArray {
                None
            } else {
                want
            };
            assert_eq!(stamp_offset(ty), want, "{}: {first}", ty.ros_name());
        }
        use haltere_bag::cdr::to_cdr;
        use haltere_msgs::{Header, Time};
        let t = Time {
            sec: 3,
            nanosec: 250_000_001,
        };
        let ns = 3_250_000_001;
        let header = Header::new(t, "odom");
        let imu = haltere_msgs::Imu {
            header: header.clone(),
            ..Default::default()
        };
        assert_eq!(
            sample_time_ns(MsgType::Imu, &to_cdr(&imu).unwrap()),
            Some(ns)
        );
        let odom = haltere_msgs::Odometry {
            header: header.clone(),
            ..Default::default()
        };
        assert_eq!(
            sample_time_ns(MsgType::Odometry, &to_cdr(&odom).unwrap()),
            Some(ns)
        );
        let clock = haltere_msgs::Clock { clock: t };
        assert_eq!(
            sample_time_ns(MsgType::Clock, &to_cdr(&clock).unwrap()),
            Some(ns)
        );
        let mut tf = haltere_msgs::TFMessage::default();
        assert_eq!(
            sample_time_ns(MsgType::TFMessage, &to_cdr(&tf).unwrap()),
            None
        );
        tf.transforms.push(haltere_msgs::TransformStamped {
            header,
            ..Default::default()
        });
        assert_eq!(
            sample_time_ns(MsgType::TFMessage, &to_cdr(&tf).unwrap()),
            Some(ns)
        );
        let zero = haltere_msgs::Imu::default();
        assert_eq!(sample_time_ns(MsgType::Imu, &to_cdr(&zero).unwrap()), None);
    }

    /// The committed layout reads topics the bridge serves, and plots each
    /// haltere rate axis against the truth.
    #[test]
    fn the_layout_uses_served_topics_and_plots_haltere_against_truth() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../launch_configs/foxglove/haltere_layout.json"
        );
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
        let panels = v["configById"].as_object().unwrap();
        let served = |path: &str| {
            DEFAULT_TOPICS
                .iter()
                .any(|t| path.split('.').next() == Some(t))
        };
        let topics_3d: Vec<&String> = panels["3D!arena"]["topics"]
            .as_object()
            .unwrap()
            .keys()
            .collect();
        assert_eq!(topics_3d.len(), 3);
        for t in topics_3d {
            assert!(served(t), "3D panel topic {t} is not served");
        }
        let mut plots = 0;
        for axis in ["x", "y", "z"] {
            let p = panels
                .values()
                .find(|p| p["paths"][0]["value"] == format!("/haltere/imu.angular_velocity.{axis}"))
                .unwrap_or_else(|| panic!("no plot of /haltere/imu axis {axis}"));
            let paths = p["paths"].as_array().unwrap();
            assert_eq!(paths.len(), 2);
            assert_eq!(
                paths[1]["value"],
                format!("/fly/imu/truth.angular_velocity.{axis}")
            );
            for q in paths {
                assert!(served(q["value"].as_str().unwrap()));
            }
            plots += 1;
        }
        assert_eq!(plots, 3);
        // Every panel of the tree is configured.
        fn leaves<'a>(n: &'a serde_json::Value, out: &mut Vec<&'a str>) {
            match n {
                serde_json::Value::String(s) => out.push(s),
                _ => {
                    leaves(&n["first"], out);
                    leaves(&n["second"], out);
                }
            }
        }
        let mut ids = Vec::new();
        leaves(&v["layout"], &mut ids);
        assert_eq!(ids.len(), panels.len());
        for id in ids {
            assert!(panels.contains_key(id), "layout names {id}, not configured");
        }
    }
}
