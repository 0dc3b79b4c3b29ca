//! `haltere launch FILE [--domain-id N] [--seed N | --scenario FILE]`: starts
//! the node processes of a graph description (`launch_configs/*.yaml`),
//! streams their output with a `[node] ` prefix, and on SIGINT/SIGTERM (or
//! when one node exits) stops them all with SIGINT, then SIGKILL after
//! `--grace-s`.
//!
//! A node with `respawn: true` is started again when it exits (SIGKILL,
//! a crash, or a clean exit, as ROS 2 launch does), after `respawn_delay`
//! (0.5 s) doubled after each consecutive *fast* failure (a run shorter
//! than `respawn_min_uptime`, 10 s) up to `respawn_max_delay` (10 s); after
//! `respawn_max_fast_failures` (5) fast failures in a row launch gives up
//! and stops the graph with exit 1. Each exit and restart is logged
//! (`[launch] NAME exited …; respawning in …`, `[launch] respawned NAME …,
//! pid P`). Invalid values stop `launch` at load time, naming the field.
//!
//! `--seed` and `--scenario` choose the arena of every node marked
//! `scenario: true` in the file (the plant and the behaviour node of
//! `fly.yaml`), through their `seed` and `scenario_file` parameters, so
//! that they all fly the same one.
//!
//! `--foxglove PORT` also serves the graph's topics to Foxglove over the
//! Foxglove WebSocket protocol (see [`super::foxglove`]) on 127.0.0.1:PORT,
//! or on `--foxglove-bind ADDR`; the server is up, or launch has failed
//! naming the port, before any node starts.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use clap::Args;
use serde::Deserialize;

use super::supervise::{self, NodeSet, Stopped};
use crate::output::{CliError, CliResult};

#[derive(Args)]
pub struct LaunchArgs {
    /// Graph description, e.g. launch_configs/haltere_gyro.yaml
    pub file: PathBuf,
    /// DDS domain of every node (sets ROS_DOMAIN_ID; 0..=232)
    #[arg(long)]
    pub domain_id: Option<u16>,
    /// Seconds to wait for the nodes to exit after SIGINT before killing them
    #[arg(long, default_value_t = 5.0)]
    pub grace_s: f64,
    /// Random arena of this seed (as `haltere fly --seed`) for every node
    /// marked `scenario: true` (sets their `seed`, clears `scenario_file`)
    #[arg(long, conflicts_with = "scenario")]
    pub seed: Option<u64>,
    /// Scenario YAML (launch_configs/scenarios/*.yaml) for every node marked
    /// `scenario: true` (sets their `scenario_file`)
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Write the ROS 2 launch file of FILE (frontend YAML, for `ros2 launch
    /// haltere_bringup NAME.launch.yaml`) to stdout and exit; the committed
    /// launch_configs/launch/*.launch.yaml are made this way
    #[arg(long, conflicts_with_all = ["seed", "scenario", "domain_id", "foxglove"])]
    pub emit_ros_launch: bool,
    /// Also serve the graph's topics to Foxglove on this port (Foxglove
    /// app: "Open connection", ws://localhost:PORT; 8765 is the usual one;
    /// 0: any free port, printed); docs/foxglove.md
    #[arg(long, value_name = "PORT")]
    pub foxglove: Option<u16>,
    /// Address the Foxglove server listens on. Anything but 127.0.0.1 lets
    /// everyone who can reach it read every served topic: the protocol has
    /// no authentication
    #[arg(long, value_name = "ADDR", default_value = super::foxglove::DEFAULT_BIND, requires = "foxglove")]
    pub foxglove_bind: String,
    /// A topic to serve to Foxglove (repeatable), TOPIC or
    /// TOPIC:pkg/msg/Type; default: /clock, /tf, /arena/markers, /fly/odom,
    /// /fly/imu/truth, /haltere/imu, /fly/state, /diagnostics and the other
    /// topics of the fly graph
    #[arg(long = "foxglove-topic", value_name = "TOPIC", requires = "foxglove")]
    pub foxglove_topics: Vec<String>,
}

/// A graph description.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct LaunchFile {
    /// ROS 2 params YAML for every node, relative to the launch file.
    pub(super) params_file: Option<PathBuf>,
    pub(super) nodes: Vec<NodeSpec>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct NodeSpec {
    /// Node name (`-r __node:=NAME`) and log prefix.
    pub(super) name: String,
    /// Executable: next to `haltere`, else `lib/<package>/<executable>` of
    /// the first `AMENT_PREFIX_PATH` entry that has it (a colcon install),
    /// else on PATH.
    pub(super) executable: String,
    /// The ROS package that installs the executable (`ros2 run PACKAGE
    /// EXECUTABLE`; the `pkg` of a ROS launch file's node).
    #[serde(default)]
    pub(super) package: Option<String>,
    /// Namespace (`-r __ns:=NAMESPACE`), e.g. `/left_fly`; none: `/`.
    #[serde(default)]
    pub(super) namespace: Option<String>,
    /// Topic remaps `from: to`.
    #[serde(default)]
    pub(super) remaps: BTreeMap<String, String>,
    /// Extra arguments.
    #[serde(default)]
    pub(super) args: Vec<String>,
    /// The node reads the scenario (`seed`, `scenario_file` parameters):
    /// `--seed` and `--scenario` apply to it.
    #[serde(default)]
    pub(super) scenario: bool,
    /// Start the node again whenever it exits (as ROS 2 launch's
    /// `respawn=True`), instead of stopping the graph.
    #[serde(default)]
    pub(super) respawn: bool,
    /// s before the first restart; doubled after each consecutive fast
    /// failure, up to `respawn_max_delay` (ROS 2 launch: a fixed delay, 0).
    #[serde(default = "default_respawn_delay")]
    pub(super) respawn_delay: f64,
    /// The longest delay of the back-off, s.
    #[serde(default = "default_respawn_max_delay")]
    respawn_max_delay: f64,
    /// A run shorter than this (s) is a fast failure; a longer run resets
    /// the back-off.
    #[serde(default = "default_respawn_min_uptime")]
    respawn_min_uptime: f64,
    /// After this many consecutive fast failures launch gives up on the
    /// node and stops the graph (exit 1).
    #[serde(default = "default_respawn_max_fast_failures")]
    respawn_max_fast_failures: u32,
}

fn default_respawn_delay() -> f64 {
    0.5
}
fn default_respawn_max_delay() -> f64 {
    10.0
}
fn default_respawn_min_uptime() -> f64 {
    10.0
}
fn default_respawn_max_fast_failures() -> u32 {
    5
}

impl NodeSpec {
    /// The respawn fields, each checked, naming the field.
    fn validate(&self) -> Result<(), String> {
        let non_negative = |field: &str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(format!("{field}: must be finite and ≥ 0 s, got {v}"))
            }
        };
        non_negative("respawn_delay", self.respawn_delay)?;
        non_negative("respawn_max_delay", self.respawn_max_delay)?;
        if self.respawn_max_delay < self.respawn_delay {
            return Err(format!(
                "respawn_max_delay: must be ≥ respawn_delay ({} s), got {}",
                self.respawn_delay, self.respawn_max_delay
            ));
        }
        if !(self.respawn_min_uptime.is_finite() && self.respawn_min_uptime > 0.0) {
            return Err(format!(
                "respawn_min_uptime: must be finite and > 0 s, got {}",
                self.respawn_min_uptime
            ));
        }
        if self.respawn_max_fast_failures == 0 {
            return Err("respawn_max_fast_failures: must be ≥ 1".into());
        }
        Ok(())
    }

    /// The delay before the restart that follows `fast` consecutive fast
    /// failures (0 after a long run): `respawn_delay · 2^(fast − 1)`, at most
    /// `respawn_max_delay`.
    fn backoff(&self, fast: u32) -> Duration {
        let d = self.respawn_delay * 2f64.powi(fast.saturating_sub(1).min(60) as i32);
        Duration::from_secs_f64(d.min(self.respawn_max_delay))
    }
}

/// The supervision state of a respawning node.
struct Respawn {
    started: Instant,
    /// Consecutive fast failures.
    fast: u32,
    /// Restarts so far.
    restarts: u32,
    /// When the pending restart is due.
    due: Option<Instant>,
}

/// `-p` arguments that give a node the arena of `--seed` or `--scenario`.
fn scenario_args(a: &LaunchArgs) -> Result<Vec<String>, CliError> {
    // YAML single quotes: the value stays a string whatever it looks like.
    let quoted = |s: &str| format!("'{}'", s.replace('\'', "''"));
    if let Some(seed) = a.seed {
        if seed > i64::MAX as u64 {
            return Err(CliError::Usage(format!(
                "invalid value for --seed: must fit in a ROS integer (int64), got {seed}"
            )));
        }
        return Ok(vec![
            "-p".into(),
            format!("seed:={seed}"),
            "-p".into(),
            format!("scenario_file:={}", quoted("")),
        ]);
    }
    if let Some(file) = &a.scenario {
        behaviour::Scenario::from_yaml_file(file)
            .map_err(|e| CliError::Usage(format!("invalid scenario {}: {e}", file.display())))?;
        let abs = file
            .canonicalize()
            .map_err(|e| CliError::Usage(format!("--scenario {}: {e}", file.display())))?;
        let path = abs.to_str().ok_or_else(|| {
            CliError::Usage(format!("--scenario {}: not valid unicode", file.display()))
        })?;
        return Ok(vec![
            "-p".into(),
            format!("scenario_file:={}", quoted(path)),
        ]);
    }
    Ok(Vec::new())
}

/// The program of node `n`: next to `haltere` (a cargo build), else in the
/// ament index (`<prefix>/lib/<package>/<executable>` for each entry of
/// `AMENT_PREFIX_PATH`, as `ros2 run` looks), else the bare name on PATH.
fn node_executable(n: &NodeSpec) -> PathBuf {
    let beside = supervise::executable(&n.executable);
    if beside.is_absolute() {
        return beside;
    }
    if let (Some(pkg), Some(prefixes)) = (&n.package, std::env::var_os("AMENT_PREFIX_PATH")) {
        if let Some(p) = std::env::split_paths(&prefixes)
            .map(|prefix| prefix.join("lib").join(pkg).join(&n.executable))
            .find(|p| p.is_file())
        {
            return p;
        }
    }
    beside
}

pub fn run(a: LaunchArgs) -> CliResult {
    let text = std::fs::read_to_string(&a.file)
        .map_err(|e| CliError::Usage(format!("cannot read {}: {e}", a.file.display())))?;
    let spec: LaunchFile = serde_norway::from_str(&text)
        .map_err(|e| CliError::Usage(format!("{}: {e}", a.file.display())))?;
    if spec.nodes.is_empty() {
        return Err(CliError::Usage(format!("{}: no nodes", a.file.display())));
    }
    for (i, n) in spec.nodes.iter().enumerate() {
        n.validate().map_err(|e| {
            CliError::Usage(format!(
                "{}: nodes[{i}] ({}): {e}",
                a.file.display(),
                n.name
            ))
        })?;
    }
    if a.emit_ros_launch {
        let in_pkg = super::ros_launch::dir_in_bringup(&a.file).map_err(CliError::Usage)?;
        let yaml = super::ros_launch::launch_yaml(&spec, &in_pkg, &a.file.display().to_string())
            .map_err(|e| CliError::Usage(format!("{}: {e}", a.file.display())))?;
        // Read back as the launch frontend reads it: the same nodes.
        let read = super::ros_launch::read_launch_yaml(&yaml)
            .map_err(|e| CliError::Failed(anyhow::anyhow!("generated launch file: {e}")))?;
        let want = super::ros_launch::launched_nodes(&spec, &in_pkg).map_err(CliError::Usage)?;
        if read != want {
            return Err(CliError::Failed(anyhow::anyhow!(
                "the generated launch file reads back as {read:?}, not {want:?}"
            )));
        }
        print!("{yaml}");
        return Ok(());
    }
    if let Some(d) = a.domain_id {
        if d > 232 {
            return Err(CliError::Usage(format!("--domain-id {d}: must be 0..=232")));
        }
    }
    if !(a.grace_s.is_finite() && a.grace_s >= 0.0) {
        return Err(CliError::Usage("--grace-s must be finite and ≥ 0".into()));
    }
    let scenario = scenario_args(&a)?;
    if !scenario.is_empty() && !spec.nodes.iter().any(|n| n.scenario) {
        return Err(CliError::Usage(format!(
            "--seed/--scenario: no node of {} reads the scenario (mark it `scenario: true`)",
            a.file.display()
        )));
    }
    let base = a.file.parent().unwrap_or(Path::new("."));
    let params = spec.params_file.as_ref().map(|p| base.join(p));
    if let Some(p) = &params {
        if !p.is_file() {
            return Err(CliError::Usage(format!(
                "params_file {} not found",
                p.display()
            )));
        }
    }
    let bridge = match a.foxglove {
        Some(port) => {
            let topics = super::foxglove::parse_topics(&a.foxglove_topics)?;
            let domain_id = haltere_bag::resolve_domain(a.domain_id)
                .map_err(|e| CliError::Usage(e.to_string()))?;
            let b = super::foxglove::Bridge::start(&super::foxglove::BridgeOptions {
                bind: a.foxglove_bind.clone(),
                port,
                topics,
                domain_id,
            })?;
            eprintln!(
                "[launch] foxglove: serving {} topics on {} (Foxglove: Open connection)",
                if a.foxglove_topics.is_empty() {
                    super::foxglove::DEFAULT_TOPICS.len()
                } else {
                    a.foxglove_topics.len()
                },
                b.url
            );
            Some(b)
        }
        None => None,
    };
    supervise::install_stop_handler();
    let command = |n: &NodeSpec| {
        let mut cmd = Command::new(node_executable(n));
        cmd.arg("--ros-args");
        if let Some(p) = &params {
            cmd.arg("--params-file").arg(p);
        }
        cmd.args(["-r", &format!("__node:={}", n.name)]);
        if let Some(ns) = &n.namespace {
            cmd.args(["-r", &format!("__ns:={ns}")]);
        }
        for (from, to) in &n.remaps {
            cmd.args(["-r", &format!("{from}:={to}")]);
        }
        cmd.args(&n.args);
        if n.scenario {
            cmd.args(&scenario);
        }
        if let Some(d) = a.domain_id {
            cmd.env("ROS_DOMAIN_ID", d.to_string());
        }
        cmd
    };
    let mut nodes = NodeSet::new(supervise::prefixing_sink());
    let mut supervised: BTreeMap<String, Respawn> = BTreeMap::new();
    let mut failed = false;
    for n in &spec.nodes {
        match nodes.spawn(&n.name, command(n)) {
            Ok(pid) => {
                eprintln!("[launch] started {} ({}), pid {pid}", n.name, n.executable);
                if n.respawn {
                    supervised.insert(
                        n.name.clone(),
                        Respawn {
                            started: Instant::now(),
                            fast: 0,
                            restarts: 0,
                            due: None,
                        },
                    );
                }
            }
            Err(e) => {
                eprintln!("[launch] cannot start {} ({}): {e}", n.name, n.executable);
                failed = true;
                break;
            }
        }
    }

    // Run until a signal or until a node that does not respawn exits (or
    // one that does gives up).
    'run: while !failed && !supervise::stop_requested() {
        for (name, status) in nodes.poll_exits() {
            let (Some(n), Some(r)) = (
                spec.nodes.iter().find(|n| n.name == name),
                supervised.get_mut(&name),
            ) else {
                eprintln!("[launch] {name} exited ({status}); stopping the others");
                failed = true;
                break 'run;
            };
            let up = r.started.elapsed();
            r.fast = if up.as_secs_f64() < n.respawn_min_uptime {
                r.fast + 1
            } else {
                0
            };
            if r.fast >= n.respawn_max_fast_failures {
                eprintln!(
                    "[launch] {name} exited ({status}) after {:.2} s: {} fast failures in a row \
                     (respawn_max_fast_failures), giving up; stopping the others",
                    up.as_secs_f64(),
                    r.fast
                );
                failed = true;
                break 'run;
            }
            let delay = n.backoff(r.fast);
            eprintln!(
                "[launch] {name} exited ({status}) after {:.2} s; respawning in {:.2} s \
                 ({} fast failures in a row of {})",
                up.as_secs_f64(),
                delay.as_secs_f64(),
                r.fast,
                n.respawn_max_fast_failures
            );
            r.due = Some(Instant::now() + delay);
        }
        for n in &spec.nodes {
            let Some(r) = supervised.get_mut(&n.name) else {
                continue;
            };
            if r.due.is_some_and(|t| Instant::now() >= t) {
                r.due = None;
                r.restarts += 1;
                match nodes.respawn(&n.name, command(n)) {
                    Ok(pid) => {
                        r.started = Instant::now();
                        eprintln!(
                            "[launch] respawned {} ({}), pid {pid} (restart {})",
                            n.name, n.executable, r.restarts
                        );
                    }
                    Err(e) => {
                        eprintln!("[launch] cannot respawn {} ({}): {e}", n.name, n.executable);
                        failed = true;
                        break 'run;
                    }
                }
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    for (name, end) in nodes.stop(Duration::from_secs_f64(a.grace_s)) {
        match end {
            Stopped::Exited(s) => {
                if !s.success() {
                    failed = true;
                }
                eprintln!("[launch] {name} stopped ({s})");
            }
            Stopped::Killed => {
                eprintln!("[launch] {name} ignored SIGINT for {} s: killed", a.grace_s);
                failed = true;
            }
        }
    }
    if let Some(b) = bridge {
        b.stop();
    }
    if failed {
        Err(CliError::Failed(anyhow::anyhow!(
            "a node failed or did not stop cleanly"
        )))
    } else {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn node(extra: &str) -> Result<NodeSpec, String> {
        let n: NodeSpec = serde_norway::from_str(&format!("name: a\nexecutable: b\n{extra}"))
            .map_err(|e| e.to_string())?;
        n.validate().map(|()| n)
    }

    #[test]
    fn respawn_fields_default_and_validate_naming_the_field() {
        let n = node("").unwrap();
        assert!(!n.respawn);
        assert_eq!(n.respawn_delay, 0.5);
        let n = node("respawn: true\nrespawn_delay: 0.2").unwrap();
        assert!(n.respawn);
        for (extra, field) in [
            ("respawn_delay: -1", "respawn_delay"),
            ("respawn_delay: .nan", "respawn_delay"),
            ("respawn_max_delay: 0.1", "respawn_max_delay"),
            ("respawn_min_uptime: 0", "respawn_min_uptime"),
            ("respawn_max_fast_failures: 0", "respawn_max_fast_failures"),
            ("respawn: maybe", "respawn"),
            ("respawn_dealy: 1", "respawn_dealy"),
        ] {
            let e = node(extra).unwrap_err();
            assert!(e.contains(field), "{extra}: {e}");
        }
    }

    #[test]
    fn the_back_off_doubles_up_to_the_cap() {
        let n = node("respawn: true\nrespawn_delay: 0.5\nrespawn_max_delay: 3").unwrap();
        let d: Vec<f64> = (0..6).map(|k| n.backoff(k).as_secs_f64()).collect();
        assert_eq!(d, [0.5, 0.5, 1.0, 2.0, 3.0, 3.0]);
    }
}
