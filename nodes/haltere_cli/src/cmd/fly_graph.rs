//! `haltere fly --graph`: the flight of `haltere fly`, flown by the five
//! node processes over DDS in lockstep (`docs/lockstep.md`), collected and
//! written into the same output folder.
//!
//! 1. The scenario and `SimConfig` are loaded as for the embedded run, and
//!    [`LoopParams::from_config`] gives the five stages' parameters. They go
//!    into a ROS 2 params file, `<out>/graph/fly.params.yaml`, one section
//!    per node (the node parameter structs flatten their stage's parameters,
//!    so the nodes build exactly the embedded run's stages), with
//!    `lockstep: true` and the scenario written to `<out>/graph/scenario.yaml`.
//! 2. A collector node in this process subscribes with the lockstep QoS
//!    (reliable, transient-local, keep-last 1000) to everything the
//!    recorder needs; it exists before any node starts, and transient-local
//!    writers give it step 0 even when it matches late. The plant waits
//!    (`lockstep.wait_for_collector`) for its signal on
//!    `/lockstep/collector` before the first step, and lingers after the
//!    last until the collector stops it.
//! 3. The five nodes start on a private domain (`--domain-id`, else
//!    [`private_domain`]) with their output prefixed `[node]` into
//!    `<out>/graph/nodes.log` (warnings and errors also on the terminal).
//! 4. The run ends when `/fly/state` reports an outcome, every step's
//!    messages are in and the halteres are drained: sensing's progress for
//!    the final Imu says how many afferent pairs it sent, decoding's progress
//!    has decoded that many, and as many `/haltere/rate_cycle` as decoding
//!    published have arrived. Then the nodes get SIGINT (SIGKILL after
//!    `--grace-s`), and the messages go through `FlightRecorder`, which the
//!    embedded run feeds in-process, into `write_flight`.
//!
//! A node that exits before the end (e.g. `fly_plant` with exit code 3 and
//! an error naming the silent topic) ends the run with an error naming the
//! node and quoting its last error lines. Ctrl-C stops every node.

use std::collections::BTreeSet;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context as _};
use behaviour::Scenario;
use clap::Args;
use flight_sim::record::FlightRecorder;
use flight_sim::{FeedbackMode, Flight, LoopParams, SimConfig};
use fly_plant::stage::PlantStatus;
use futures::{stream::select_all, StreamExt};
use haltere_msgs::topics;
use haltere_msgs::{
    ControlDebug, DiagnosticStatus, HaltereRateCycle, Header, Imu, LockstepProgress, NavCommand,
    Odometry, RosType, Time,
};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use ros2_client::{Name, Node, NodeName, NodeOptions};
use serde_json::{json, Value as Json};

use super::supervise::{self, NodeSet, Stopped, Stream};
use crate::output::{CliError, CliResult};

/// Options of `haltere fly` that only matter with `--graph`.
#[derive(Args, Debug, Clone)]
pub struct GraphOptions {
    /// Fly over DDS: the five node processes (fly_plant, haltere_sensing,
    /// rate_decoding, behaviour, flight_control) in lockstep, collected into
    /// the same output folder as the embedded run (same trajectory.csv and
    /// summary.json for the same flags). The nodes are found next to the
    /// `haltere` binary, else on PATH. Their parameters and the scenario are
    /// written to <out>/graph/, their output to <out>/graph/nodes.log
    #[arg(long)]
    pub graph: bool,
    /// DDS domain of the graph run (0..=232; default: a private one,
    /// 210 + pid mod 23, so two runs do not cross; ROS_DOMAIN_ID is ignored)
    #[arg(long, requires = "graph")]
    pub domain_id: Option<u16>,
    /// Show every line the nodes log on the terminal (default: warnings and
    /// errors only; nodes.log always has all of them)
    #[arg(long, requires = "graph")]
    pub node_logs: bool,
    /// Seconds the plant waits for the first wrench (the decoder calibrates
    /// at start-up), then stops naming the silent topic
    #[arg(long, default_value_t = 60.0, requires = "graph")]
    pub start_timeout_s: f64,
    /// Seconds the plant waits for every later wrench
    #[arg(long, default_value_t = 5.0, requires = "graph")]
    pub step_timeout_s: f64,
    /// Seconds the nodes get to exit after SIGINT before SIGKILL
    #[arg(long, default_value_t = 5.0, requires = "graph")]
    pub grace_s: f64,
}

/// The five nodes: (node name, executable).
pub const NODES: [(&str, &str); 5] = [
    ("fly_plant", "fly_plant"),
    ("haltere_sensing", "haltere_sensing"),
    ("rate_decoding", "rate_decoding"),
    ("behaviour", "behaviour"),
    ("flight_control", "flight_control"),
];

/// The default domain of a graph run: 210 + pid mod 23, i.e. 210..=232,
/// above the domains the tests and benchmarks use (60–209), so that
/// concurrent runs of different processes rarely share one (pass
/// `--domain-id` to be sure).
pub fn private_domain() -> u16 {
    210 + (std::process::id() % 23) as u16
}

/// How long the halteres may take to drain after the plant's last step.
const DRAIN_TIMEOUT: Duration = Duration::from_secs(20);

/// Each node's stage parameters, flattened as its parameter struct
/// flattens them: `(node name, parameters)`, in [`NODES`] order.
pub fn stage_sections(p: &LoopParams) -> anyhow::Result<Vec<(&'static str, Map)>> {
    /// Unset options (`null`) are left out: they are not ROS parameters,
    /// and a node leaves them unset ([`unsupported`] refuses set ones).
    fn drop_nulls(v: &mut Json) {
        if let Json::Object(m) = v {
            m.retain(|_, x| !x.is_null());
            m.values_mut().for_each(drop_nulls);
        }
    }
    fn map(v: impl serde::Serialize) -> anyhow::Result<Map> {
        let mut v = serde_json::to_value(v)?;
        drop_nulls(&mut v);
        match v {
            Json::Object(m) => Ok(m),
            other => bail!("stage parameters are not a map: {other}"),
        }
    }
    Ok(vec![
        ("fly_plant", map(&p.plant)?),
        ("haltere_sensing", map(&p.sensing)?),
        ("rate_decoding", map(&p.decoding)?),
        ("behaviour", map(p.behaviour)?),
        ("flight_control", map(&p.control)?),
    ])
}

type Map = serde_json::Map<String, Json>;

/// The ROS 2 params file of the five nodes for `p` (a mapping keyed by node
/// name, `ros__parameters` inside): each node's [`stage_sections`], less
/// what its parameter struct takes in another form (the species as
/// `species_file`, the controller's `rate_feedback` as a name), plus what
/// the graph adds: lockstep, the scenario file, the time-outs.
pub fn params_file(
    p: &LoopParams,
    files: &GraphFiles,
    opts: &GraphOptions,
    monitor_halteres: bool,
) -> anyhow::Result<Json> {
    let scenario = json!(files.scenario.display().to_string());
    let species = json!(files.species.display().to_string());
    let mut file = Map::new();
    for (node, mut m) in stage_sections(p)? {
        match node {
            "fly_plant" => {
                m.remove("species");
                m.insert("species_file".into(), species.clone());
                m.insert("scenario_file".into(), scenario.clone());
                m.insert("mode".into(), json!("lockstep"));
                m.insert(
                    "lockstep".into(),
                    json!({
                        "start_timeout_s": opts.start_timeout_s,
                        "step_timeout_s": opts.step_timeout_s,
                        // The collector stops the plant once it has
                        // everything: until then the plant's transient-local
                        // writers must stay up, for a reader that matched
                        // late (a secured pair exchanges crypto tokens per
                        // pair of endpoints) or a sample still being repaired.
                        "end_linger_s": DRAIN_TIMEOUT.as_secs_f64(),
                        // ... and must not step before the collector is
                        // receiving, or a reader that matches late misses
                        // more than the writers' 1000-step history.
                        "wait_for_collector": true,
                    }),
                );
            }
            "behaviour" => {
                m.insert("scenario_file".into(), scenario.clone());
                m.insert("lockstep".into(), json!(true));
            }
            "flight_control" => {
                m.remove("species");
                m.insert("species_file".into(), species.clone());
                m.insert("rate_feedback".into(), json!(p.feedback.name()));
                m.insert("lockstep".into(), json!(true));
                m.insert("lockstep_wait_for_command".into(), json!(true));
                m.insert("lockstep_monitor_halteres".into(), json!(monitor_halteres));
            }
            _ => {
                m.insert("lockstep".into(), json!(true));
            }
        }
        file.insert(node.into(), json!({ "ros__parameters": Json::Object(m) }));
    }
    Ok(Json::Object(file))
}

/// The files a graph run writes for its nodes, in `<out>/graph/`.
pub struct GraphFiles {
    pub scenario: PathBuf,
    pub species: PathBuf,
    pub params: PathBuf,
    pub log: PathBuf,
    pub timing: PathBuf,
    /// The samples received of a flight that failed.
    pub partial: PathBuf,
}

impl GraphFiles {
    /// Creates `<out>/graph/` and writes the scenario, the species and the
    /// params file into it.
    fn write(
        out: &Path,
        scenario: &Scenario,
        cfg: &SimConfig,
        p: &LoopParams,
        opts: &GraphOptions,
    ) -> anyhow::Result<GraphFiles> {
        let dir = out.join("graph");
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        let dir = dir
            .canonicalize()
            .with_context(|| format!("resolving {}", dir.display()))?;
        let files = GraphFiles {
            scenario: dir.join("scenario.yaml"),
            species: dir.join("species.yaml"),
            params: dir.join("fly.params.yaml"),
            log: dir.join("nodes.log"),
            timing: dir.join("timing.json"),
            partial: dir.join("partial_trajectory.csv"),
        };
        // A partial trajectory of an earlier failed run in this folder.
        let _ = std::fs::remove_file(&files.partial);
        scenario
            .save_yaml(&files.scenario)
            .with_context(|| format!("writing {}", files.scenario.display()))?;
        let species = serde_norway::to_string(&cfg.species).context("species YAML")?;
        std::fs::write(&files.species, species)
            .with_context(|| format!("writing {}", files.species.display()))?;
        let params = params_file(p, &files, opts, cfg.monitor_halteres)?;
        std::fs::write(
            &files.params,
            format!(
                "# Written by `haltere fly --graph`: the stages of the embedded run, in lockstep.\n{}",
                serde_norway::to_string(&params).context("params YAML")?
            ),
        )
        .with_context(|| format!("writing {}", files.params.display()))?;
        Ok(files)
    }
}

/// What the graph can not reproduce of a configuration, if anything.
fn unsupported(cfg: &SimConfig) -> Option<String> {
    if cfg.calibration != rate_decoding::CalibrationSpec::default() {
        return Some(
            "calibration: the rate_decoding node calibrates with the default CalibrationSpec"
                .into(),
        );
    }
    if cfg.campaniform.stochastic.is_some() {
        return Some(
            "campaniform.stochastic: stochastic thresholds are not ROS parameters of the nodes"
                .into(),
        );
    }
    None
}

/// Everything the collector received.
#[derive(Default)]
struct Collected {
    odom: Vec<Odometry>,
    status: Vec<PlantStatus>,
    nav: Vec<NavCommand>,
    debug: Vec<ControlDebug>,
    cycles: Vec<HaltereRateCycle>,
    /// Sensing progress: (stamp ns, afferent pairs published).
    sensing: Vec<(i64, u64)>,
    /// Decoding progress with the most inputs: (pairs decoded, Imu published).
    decoding: (u64, u64),
    /// Any decoding progress arrived (its "ready" is `(0, 0)`).
    decoding_seen: bool,
    /// The first status with an outcome.
    end: Option<PlantStatus>,
    /// Latest plant time seen, ns.
    latest_ns: i64,
    /// Messages that did not decode, and the first reason.
    undecodable: u64,
    first_bad: Option<String>,
    /// When step 0's odometry and the final state arrived.
    first_odom_at: Option<Instant>,
    end_at: Option<Instant>,
}

/// One collected message (boxed where large).
enum In {
    Odom(Box<Odometry>),
    State(DiagnosticStatus),
    Nav(NavCommand),
    Debug(ControlDebug),
    Cycle(HaltereRateCycle),
    Sensing(LockstepProgress),
    Decoding(LockstepProgress),
    Bad(String),
}

impl Collected {
    fn take(&mut self, m: In) {
        match m {
            In::Odom(o) => {
                self.latest_ns = self.latest_ns.max(o.header.stamp.as_nanos());
                if o.header.stamp.as_nanos() == 0 {
                    self.first_odom_at.get_or_insert_with(Instant::now);
                }
                self.odom.push(*o);
            }
            In::State(d) => match PlantStatus::from_diagnostic(&d) {
                Some(s) => {
                    if s.outcome.is_some() && self.end.is_none() {
                        self.end = Some(s.clone());
                        self.end_at = Some(Instant::now());
                    }
                    self.status.push(s);
                }
                None => self.undecodable += 1,
            },
            In::Nav(n) => self.nav.push(n),
            In::Debug(d) => self.debug.push(d),
            In::Cycle(c) => self.cycles.push(c),
            In::Sensing(p) => self.sensing.push((p.header.stamp.as_nanos(), p.outputs)),
            In::Decoding(p) => {
                self.decoding_seen = true;
                if p.inputs >= self.decoding.0 {
                    self.decoding = (p.inputs, p.outputs);
                }
            }
            In::Bad(e) => {
                self.undecodable += 1;
                self.first_bad.get_or_insert(e);
            }
        }
    }

    /// Whether the collector receives from every node, so that the plant
    /// may take its first step: step 0's odometry, state, NavCommand and
    /// sensing progress, and decoding's "ready", are in (the first
    /// `/fly/control_debug` and `/haltere/rate_cycle` come only after the
    /// first step: `late_writers_matched` says their writers are matched).
    fn receiving(&self, late_writers_matched: bool) -> bool {
        late_writers_matched
            && self.odom.iter().any(|m| m.header.stamp.as_nanos() == 0)
            && self.status.iter().any(|s| s.t_ns == 0)
            && self.nav.iter().any(|m| m.header.stamp.as_nanos() == 0)
            && self.sensing.iter().any(|&(t, _)| t == 0)
            && self.decoding_seen
    }

    /// `Ok(())` once the flight is over and everything of it is in; else
    /// what is still missing.
    fn complete(&self, period_ns: i64) -> Result<(), String> {
        let end = self.end.as_ref().ok_or_else(|| {
            format!(
                "no /fly/state with an outcome ({} states received, the latest at t = {:.3} s; {} messages undecodable)",
                self.status.len(),
                self.status.iter().map(|s| s.t_ns).max().unwrap_or(0) as f64 * 1e-9,
                self.undecodable
            )
        })?;
        let t_end = end.t_ns;
        // Steps 0, P, 2P, … before the end, and the end itself.
        let steps = ((t_end + period_ns - 1) / period_ns) as usize;
        let distinct = |stamps: &mut dyn Iterator<Item = i64>, upto: i64| {
            stamps.filter(|&t| t <= upto).collect::<BTreeSet<_>>().len()
        };
        let before_end = t_end - 1;
        for (topic, have, want) in [
            (
                topics::FLY_ODOM.name,
                distinct(
                    &mut self.odom.iter().map(|m| m.header.stamp.as_nanos()),
                    t_end,
                ),
                steps + 1,
            ),
            (
                topics::FLY_STATE.name,
                distinct(&mut self.status.iter().map(|s| s.t_ns), t_end),
                steps + 1,
            ),
            (
                topics::FLY_NAV_COMMAND.name,
                distinct(
                    &mut self.nav.iter().map(|m| m.header.stamp.as_nanos()),
                    before_end,
                ),
                steps,
            ),
            (
                topics::FLY_CONTROL_DEBUG.name,
                distinct(
                    &mut self.debug.iter().map(|m| m.header.stamp.as_nanos()),
                    before_end,
                ),
                steps,
            ),
        ] {
            if have < want {
                return Err(format!("{topic}: {have} of {want} steps"));
            }
        }
        let sent = self
            .sensing
            .iter()
            .find(|(t, _)| *t == t_end)
            .map(|(_, n)| *n)
            .ok_or("/lockstep/haltere_sensing for the final Imu")?;
        let (decoded, published) = self.decoding;
        if sent > 0 && decoded < sent {
            return Err(format!(
                "/lockstep/rate_decoding: {decoded} of {sent} afferent pairs decoded"
            ));
        }
        let published = if sent == 0 { 0 } else { published };
        if (self.cycles.len() as u64) < published {
            return Err(format!(
                "/haltere/rate_cycle: {} of {published}",
                self.cycles.len()
            ));
        }
        Ok(())
    }

    /// The recorder fed with everything that belongs to the flight, as the
    /// embedded run feeds it: nothing stamped after the end, and no command
    /// or controller output answering the final state.
    fn into_flight(
        self,
        scenario: &Scenario,
        cfg: &SimConfig,
        period_ns: i64,
        record_every: u64,
        halteres: bool,
    ) -> Flight {
        let t_end = self.end.as_ref().map_or(i64::MAX, |s| s.t_ns);
        let mut rec = FlightRecorder::new(scenario.clone(), period_ns, record_every);
        for m in self
            .odom
            .iter()
            .filter(|m| m.header.stamp.as_nanos() <= t_end)
        {
            rec.odometry(m);
        }
        // The truth Imu's angular velocity is the odometry's twist: the plant
        // stage writes both from the same state with the same conversion
        // (`PlantStage::imu`, `PlantStage::odometry`), so the collector reads
        // only `/fly/odom` (one 1 kHz topic less on the 2 cores).
        for m in self
            .odom
            .iter()
            .filter(|m| m.header.stamp.as_nanos() <= t_end)
        {
            rec.truth(&Imu {
                header: m.header.clone(),
                angular_velocity: m.twist.twist.angular,
                ..Imu::default()
            });
        }
        for s in self.status.iter().filter(|s| s.t_ns <= t_end) {
            rec.status(s);
        }
        for m in self
            .nav
            .iter()
            .filter(|m| m.header.stamp.as_nanos() < t_end)
        {
            rec.nav_command(m);
        }
        for m in self
            .debug
            .iter()
            .filter(|m| m.header.stamp.as_nanos() < t_end)
        {
            rec.control(m);
        }
        if halteres {
            for c in &self.cycles {
                rec.haltere_cycle(c);
            }
        }
        rec.finish(cfg.feedback, cfg.allocation)
    }
}

/// A lockstep subscription of `T` on `topic`.
fn subscribe<T>(node: &mut Node, topic: &str) -> anyhow::Result<ros2_client::Subscription<T>>
where
    T: RosType + serde::de::DeserializeOwned + 'static,
{
    let name = Name::parse(topic).map_err(|e| anyhow!("topic {topic}: {e}"))?;
    let t = node
        .create_topic(
            &name,
            T::message_type_name(),
            &haltere_ros::qos::lockstep_subscription(),
        )
        .map_err(|e| anyhow!("create topic {topic}: {e:?}"))?;
    node.create_subscription::<T>(&t, None)
        .map_err(|e| anyhow!("subscribe {topic}: {e:?}"))
}

/// A lockstep publisher of `T` on `topic`.
fn publish<T>(node: &mut Node, topic: &str) -> anyhow::Result<ros2_client::Publisher<T>>
where
    T: RosType + serde::Serialize + 'static,
{
    let name = Name::parse(topic).map_err(|e| anyhow!("topic {topic}: {e}"))?;
    let t = node
        .create_topic(
            &name,
            T::message_type_name(),
            &haltere_ros::qos::lockstep_publisher(),
        )
        .map_err(|e| anyhow!("create topic {topic}: {e:?}"))?;
    node.create_publisher::<T>(&t, None)
        .map_err(|e| anyhow!("publisher {topic}: {e:?}"))
}

/// Runs the flight over the graph; returns it and the wall time, s.
pub fn fly(
    opts: &GraphOptions,
    out: &Path,
    scenario: &Scenario,
    cfg: &SimConfig,
) -> CliResult<(Flight, f64)> {
    if let Some(d) = opts.domain_id {
        if d > haltere_ros::domain::MAX_DOMAIN_ID {
            return Err(CliError::Usage(format!(
                "invalid value for --domain-id: must be 0..=232, got {d}"
            )));
        }
    }
    for (name, v) in [
        ("--start-timeout-s", opts.start_timeout_s),
        ("--step-timeout-s", opts.step_timeout_s),
        ("--grace-s", opts.grace_s),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(CliError::Usage(format!(
                "invalid value for {name}: must be finite and ≥ 0, got {v}"
            )));
        }
    }
    if let Some(why) = unsupported(cfg) {
        return Err(CliError::Usage(format!("--graph cannot fly this: {why}")));
    }
    let p = LoopParams::from_config(cfg).map_err(|e| CliError::Usage(e.to_string()))?;
    haltere_ros::domain::discovery_range_from_env().map_err(|e| CliError::Usage(e.to_string()))?;
    let domain = opts.domain_id.unwrap_or_else(private_domain);

    let files = GraphFiles::write(out, scenario, cfg, &p, opts)?;

    let period_ns = p.plant.exchange_period_ns();
    let record_every = flight_sim::record_every(cfg, period_ns);
    let halteres = cfg.monitor_halteres || cfg.feedback == FeedbackMode::Haltere;

    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("tokio runtime")?;
    let t0 = Instant::now();
    let collected = rt.block_on(run_graph(
        opts,
        domain,
        &files,
        scenario.duration_s,
        period_ns,
    ));
    rt.shutdown_timeout(Duration::from_millis(200));
    let (collected, failure) = collected?;
    let wall = t0.elapsed().as_secs_f64();
    let timing = Timing::of(&collected, t0, wall);
    crate::output::write_json(&files.timing, &timing)?;
    let flight = collected.into_flight(scenario, cfg, period_ns, record_every, halteres);
    match failure {
        None => Ok((flight, wall)),
        Some(e) => {
            let kept = keep_partial(&files.partial, &flight)?;
            Err(CliError::Failed(e.context(format!(
                "haltere fly --graph (logs: {}){kept}",
                files.log.display()
            ))))
        }
    }
}

/// A flight that failed keeps what the collector had: the steps received,
/// as `trajectory.csv` rows, in `path` (no summary: the flight did not end).
/// Returns the sentence for the error.
fn keep_partial(path: &Path, flight: &Flight) -> anyhow::Result<String> {
    let Some(last) = flight.samples.last() else {
        return Ok(String::new());
    };
    super::fly::write_csv(path, flight)?;
    Ok(format!(
        "; the {} samples received (to t = {:.3} s) are in {}",
        flight.samples.len(),
        last.t,
        path.display()
    ))
}

/// How long a graph run took (`<out>/graph/timing.json`, read by
/// `scripts/bench_fly_graph.sh`).
#[derive(serde::Serialize)]
struct Timing {
    /// Sim time flown, s.
    sim_s: f64,
    /// Wall time from the start of `haltere fly --graph` to the end of it, s.
    wall_total_s: f64,
    /// Wall time from the start until step 0 arrived (node start-up,
    /// discovery, calibration), s.
    wall_startup_s: f64,
    /// Wall time from step 0 to the final state, s.
    wall_flight_s: f64,
    /// `sim_s / wall_flight_s`: lockstep throughput.
    sim_s_per_wall_s: f64,
}

impl Timing {
    fn of(c: &Collected, t0: Instant, wall_total_s: f64) -> Timing {
        let sim_s = c.end.as_ref().map_or(0.0, |e| e.t_ns as f64 * 1e-9);
        let (start, end) = (
            c.first_odom_at.unwrap_or(t0),
            c.end_at.unwrap_or_else(Instant::now),
        );
        let wall_flight_s = end.saturating_duration_since(start).as_secs_f64();
        Timing {
            sim_s,
            wall_total_s,
            wall_startup_s: start.saturating_duration_since(t0).as_secs_f64(),
            wall_flight_s,
            sim_s_per_wall_s: sim_s / wall_flight_s.max(1e-9),
        }
    }
}

/// The terminal and log-file sink of the nodes' output.
fn log_sink(bar: &ProgressBar, log: std::fs::File, all: bool) -> supervise::LineSink {
    let bar = bar.clone();
    let log = Mutex::new(log);
    Arc::new(move |name: &str, line: &str, _stream: Stream| {
        if let Ok(mut f) = log.lock() {
            let _ = writeln!(f, "[{name}] {line}");
        }
        let shown = all || !line.starts_with("[INFO]");
        if shown {
            bar.suspend(|| eprintln!("[{name}] {line}"));
        }
    })
}

/// Starts the collector and the nodes, runs the flight, stops the nodes.
async fn run_graph(
    opts: &GraphOptions,
    domain: u16,
    files: &GraphFiles,
    duration_s: f64,
    period_ns: i64,
) -> CliResult<(Collected, Option<anyhow::Error>)> {
    // Under ROS_SECURITY_ENABLE=true each process has its own SROS2 enclave,
    // /haltere/<node name> (launch_configs/security/haltere_policy.xml).
    let ctx =
        haltere_ros::domain::dds_context_in_enclave(domain, Some("/haltere/haltere_fly_graph"))
            .map_err(|e| anyhow!(e))?;
    let mut node = ctx
        .new_node(
            NodeName::new("/", "haltere_fly_graph").map_err(|e| anyhow!("node name: {e}"))?,
            NodeOptions::new().enable_rosout(false),
        )
        .map_err(|e| anyhow!("collector node: {e:?}"))?;
    tokio::spawn(
        node.spinner()
            .map_err(|e| anyhow!("collector spinner: {e:?}"))?
            .spin(),
    );
    let odom = subscribe::<Odometry>(&mut node, topics::FLY_ODOM.name)?;
    let state = subscribe::<DiagnosticStatus>(&mut node, topics::FLY_STATE.name)?;
    let nav = subscribe::<NavCommand>(&mut node, topics::FLY_NAV_COMMAND.name)?;
    let debug = subscribe::<ControlDebug>(&mut node, topics::FLY_CONTROL_DEBUG.name)?;
    let cycle = subscribe::<HaltereRateCycle>(&mut node, topics::HALTERE_RATE_CYCLE.name)?;
    let sensing = subscribe::<LockstepProgress>(&mut node, topics::LOCKSTEP_HALTERE_SENSING.name)?;
    let decoding = subscribe::<LockstepProgress>(&mut node, topics::LOCKSTEP_RATE_DECODING.name)?;
    let start_signal = publish::<LockstepProgress>(&mut node, topics::LOCKSTEP_COLLECTOR.name)?;
    let mut start_sent = false;
    fn lift<T, E: std::fmt::Debug>(
        r: Result<(T, ros2_client::MessageInfo), E>,
        f: fn(T) -> In,
    ) -> In {
        match r {
            Ok((m, _)) => f(m),
            Err(e) => In::Bad(format!("{e:?}")),
        }
    }
    let mut inputs = select_all(vec![
        odom.async_stream()
            .map(|r| lift(r, |m| In::Odom(Box::new(m))))
            .boxed_local(),
        state
            .async_stream()
            .map(|r| lift(r, In::State))
            .boxed_local(),
        nav.async_stream().map(|r| lift(r, In::Nav)).boxed_local(),
        debug
            .async_stream()
            .map(|r| lift(r, In::Debug))
            .boxed_local(),
        cycle
            .async_stream()
            .map(|r| lift(r, In::Cycle))
            .boxed_local(),
        sensing
            .async_stream()
            .map(|r| lift(r, In::Sensing))
            .boxed_local(),
        decoding
            .async_stream()
            .map(|r| lift(r, In::Decoding))
            .boxed_local(),
    ]);

    let sim_ms = (duration_s * 1e3).ceil().max(1.0) as u64;
    let bar = ProgressBar::with_draw_target(Some(sim_ms), ProgressDrawTarget::stderr()).with_style(
        ProgressStyle::with_template(
            "{spinner} graph [{bar:30}] {pos}/{len} ms sim time, {elapsed} {msg}",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    bar.set_message("starting the nodes");
    let log_path = &files.log;
    let log = std::fs::File::create(log_path)
        .with_context(|| format!("creating {}", log_path.display()))?;
    supervise::install_stop_handler();
    let mut nodes = NodeSet::new(log_sink(&bar, log, opts.node_logs));
    for (name, exe) in NODES {
        let mut cmd = Command::new(supervise::executable(exe));
        cmd.arg("--ros-args")
            .arg("--params-file")
            .arg(&files.params)
            .args(["-r", &format!("__node:={name}")])
            .args(["--enclave", &format!("/haltere/{name}")])
            .env("ROS_DOMAIN_ID", domain.to_string());
        if let Err(e) = nodes.spawn(name, cmd) {
            nodes.stop(Duration::from_secs_f64(opts.grace_s));
            bar.finish_and_clear();
            return Err(CliError::Failed(anyhow!(
                "cannot start {name} ({}): {e}; build the node packages \
                 (cargo build --release -p fly_plant_node -p haltere_sensing_node \
                 -p rate_decoding_node -p behaviour_node -p flight_control_node)",
                supervise::executable(exe).display()
            )));
        }
    }
    bar.set_message(format!("domain {domain}"));

    let mut got = Collected::default();
    let mut tick = tokio::time::interval(Duration::from_millis(50));
    let mut plant_done: Option<Instant> = None;
    let mut ended_at: Option<Instant> = None;
    let failure: Option<anyhow::Error> = loop {
        tokio::select! {
            m = inputs.next() => match m {
                Some(m) => got.take(m),
                None => break Some(anyhow!("the collector's subscriptions closed")),
            },
            _ = tick.tick() => {
                bar.set_position((got.latest_ns as f64 * 1e-6) as u64);
                // On the tick, not on a message: the last condition may be
                // a writer's match, which no message announces.
                if !start_sent
                    && got.receiving(
                        debug.get_publisher_count(&node) > 0
                            && cycle.get_publisher_count(&node) > 0,
                    )
                {
                    let m = LockstepProgress {
                        header: Header::new(Time::ZERO, "haltere_fly_graph"),
                        inputs: 0,
                        outputs: 0,
                    };
                    start_sent = start_signal.async_publish(m).await.is_ok();
                    bar.set_message(format!("domain {domain}: flying"));
                }
                if supervise::stop_requested() {
                    break Some(anyhow!("interrupted"));
                }
                let mut failed = None;
                for (name, status) in nodes.poll_exits() {
                    if name == "fly_plant" && status.success() {
                        plant_done = Some(Instant::now());
                    } else {
                        failed = Some(node_failure(&nodes, &name, &status));
                        break;
                    }
                }
                if let Some(e) = failed {
                    break Some(e);
                }
                if got.end.is_some() && ended_at.is_none() {
                    ended_at = Some(Instant::now());
                    bar.set_message("draining the halteres");
                }
                match got.complete(period_ns) {
                    Ok(()) => break None,
                    Err(missing) => {
                        let since = ended_at.or(plant_done);
                        if since.is_some_and(|t| t.elapsed() > DRAIN_TIMEOUT) {
                            break Some(anyhow!(
                                "the flight ended but the graph did not deliver everything within {} s: {missing}",
                                DRAIN_TIMEOUT.as_secs()
                            ));
                        }
                    }
                }
            }
        }
    };
    // Which collector readers never matched a writer (secured discovery
    // matches each pair of endpoints on its own).
    let unmatched: Vec<&str> = [
        (topics::FLY_ODOM.name, odom.get_publisher_count(&node)),
        (topics::FLY_STATE.name, state.get_publisher_count(&node)),
        (topics::FLY_NAV_COMMAND.name, nav.get_publisher_count(&node)),
        (
            topics::FLY_CONTROL_DEBUG.name,
            debug.get_publisher_count(&node),
        ),
        (
            topics::HALTERE_RATE_CYCLE.name,
            cycle.get_publisher_count(&node),
        ),
        (
            topics::LOCKSTEP_HALTERE_SENSING.name,
            sensing.get_publisher_count(&node),
        ),
        (
            topics::LOCKSTEP_RATE_DECODING.name,
            decoding.get_publisher_count(&node),
        ),
    ]
    .into_iter()
    .filter_map(|(topic, n)| (n == 0).then_some(topic))
    .collect();
    let failure = failure.map(|e| match unmatched.is_empty() {
        true => e,
        false => anyhow!(
            "{e:#} (the collector has no matched publisher of {})",
            unmatched.join(", ")
        ),
    });
    bar.set_message("stopping the nodes");
    let grace = Duration::from_secs_f64(opts.grace_s);
    let ends = nodes.stop(grace);
    bar.finish_and_clear();
    for (name, end) in &ends {
        if let Stopped::Killed = end {
            eprintln!(
                "warning: {name} ignored SIGINT for {} s: killed",
                opts.grace_s
            );
        }
    }
    drop(inputs);
    node.stop_spinner();
    match failure {
        Some(e) => Ok((got, Some(e))),
        None => {
            if got.undecodable > 0 {
                eprintln!(
                    "warning: {} messages did not decode and were dropped (first: {})",
                    got.undecodable,
                    got.first_bad
                        .as_deref()
                        .unwrap_or("a /fly/state without the plant's keys")
                );
            }
            Ok((got, None))
        }
    }
}

/// The error for node `name` that exited with `status` before the end.
fn node_failure(nodes: &NodeSet, name: &str, status: &std::process::ExitStatus) -> anyhow::Error {
    // Let its last lines arrive.
    std::thread::sleep(Duration::from_millis(100));
    let tail = nodes.tail(name);
    let errors: Vec<&String> = tail
        .iter()
        .filter(|l| l.contains("ERROR") || l.contains("error") || l.contains("panicked"))
        .collect();
    let quoted = if errors.is_empty() {
        tail.iter().rev().take(3).rev().cloned().collect::<Vec<_>>()
    } else {
        errors.into_iter().cloned().collect()
    };
    anyhow!(
        "node {name} exited with {} before the flight ended{}",
        supervise::describe(status),
        if quoted.is_empty() {
            String::new()
        } else {
            format!(":\n  {}", quoted.join("\n  "))
        }
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use haltere_ros::params::{FieldError, Loaded, NodeParams};
    use serde::{Deserialize, Serialize};

    /// A stage's parameters as a node's parameter struct sees them.
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    #[serde(transparent)]
    struct Stage<P>(P);

    impl<P> NodeParams for Stage<P>
    where
        P: Serialize
            + serde::de::DeserializeOwned
            + Clone
            + Default
            + Send
            + Sync
            + std::fmt::Debug
            + 'static,
    {
        fn validate(&self) -> Result<(), FieldError> {
            Ok(())
        }
    }

    fn reload<P>(dir: &Path, node: &str, section: &Map) -> P
    where
        P: Serialize
            + serde::de::DeserializeOwned
            + Clone
            + Default
            + Send
            + Sync
            + std::fmt::Debug
            + 'static,
    {
        let file = dir.join(format!("{node}.yaml"));
        let yaml = json!({ node: { "ros__parameters": Json::Object(section.clone()) } });
        std::fs::write(&file, serde_norway::to_string(&yaml).unwrap()).unwrap();
        let mut loaded = Loaded::<Stage<P>>::default();
        loaded
            .apply_file(&file, node, &format!("/{node}"))
            .unwrap_or_else(|e| panic!("{node}: {e}"));
        loaded.params.0
    }

    /// The decoding section names its decoder for every decoder, so the
    /// node (whose own default is `calibrated`) decodes as the embedded run.
    #[test]
    fn the_decoder_is_always_written_explicitly() {
        for kind in rate_decoding::DecoderKind::ALL {
            let cfg = SimConfig {
                decoder: kind,
                ..SimConfig::default()
            };
            let s = stage_sections(&LoopParams::from_config(&cfg).unwrap()).unwrap();
            assert_eq!(s[2].0, "rate_decoding");
            assert_eq!(s[2].1["decoder"], kind.name());
        }
    }

    /// Every stage parameter survives the params file and the nodes' loader
    /// bit for bit, also away from the defaults; so does the species file.
    #[test]
    fn stage_parameters_survive_the_params_file() {
        let dir = tempfile::tempdir().unwrap();
        let mut cfg = SimConfig::default();
        cfg.species.mass_kg *= 1.0 + 1e-13;
        cfg.species.max_angular_velocity_rad_s = 0.1 + 0.2;
        cfg.haltere.beat_freq_hz = 151.37;
        cfg.haltere.natural_freq_hz = 300.0 + 1.0 / 3.0;
        cfg.design.damping_ratio = std::f64::consts::FRAC_1_SQRT_2 + 1e-15;
        cfg.campaniform.count = 97;
        cfg.allocation = flight_control::AllocationMode::Contralateral;
        cfg.decoder = rate_decoding::DecoderKind::Midstroke;
        cfg.plant_substeps = 3;
        cfg.exchange_substeps = 1;
        cfg.feedback = FeedbackMode::Truth;
        for cfg in [SimConfig::default(), cfg] {
            let p = LoopParams::from_config(&cfg).unwrap();
            let s = stage_sections(&p).unwrap();
            let d = dir.path();
            // The species goes to the nodes as a file (species_file).
            let mut plant: fly_plant::stage::PlantStageParams = reload(d, s[0].0, &s[0].1);
            let mut control: flight_control::stage::ControlStageParams = reload(d, s[4].0, &s[4].1);
            let species = d.join("species.yaml");
            std::fs::write(&species, serde_norway::to_string(&cfg.species).unwrap()).unwrap();
            let species = fly_plant::Species::from_yaml_file(&species).unwrap();
            assert_eq!(species, cfg.species);
            plant.species = species.clone();
            control.species = species;
            assert_eq!(plant, p.plant);
            assert_eq!(control, p.control);
            let sensing: haltere_sensing::stage::SensingParams = reload(d, s[1].0, &s[1].1);
            assert_eq!(sensing, p.sensing);
            let decoding: rate_decoding::stage::DecodingParams = reload(d, s[2].0, &s[2].1);
            assert_eq!(decoding, p.decoding);
            let behaviour: behaviour::stage::BehaviourStageParams = reload(d, s[3].0, &s[3].1);
            assert_eq!(behaviour, p.behaviour);
        }
    }
}
