//! `haltere launch FILE [--domain-id N] [--seed N | --scenario FILE]`: starts
//! the node processes of a graph description (`launch_configs/*.yaml`),
//! streams their output with a `[node] ` prefix, and on SIGINT/SIGTERM (or
//! when one node exits) stops them all with SIGINT, then SIGKILL after
//! `--grace-s`.
//!
//! `--seed` and `--scenario` choose the arena of every node marked
//! `scenario: true` in the file (the plant and the behaviour node of
//! `fly.yaml`), through their `seed` and `scenario_file` parameters, so
//! that they all fly the same one.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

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
}

/// A graph description.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct LaunchFile {
    /// ROS 2 params YAML for every node, relative to the launch file.
    params_file: Option<PathBuf>,
    nodes: Vec<NodeSpec>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct NodeSpec {
    /// Node name (`-r __node:=NAME`) and log prefix.
    name: String,
    /// Executable: next to `haltere`, else on PATH.
    executable: String,
    /// Topic remaps `from: to`.
    #[serde(default)]
    remaps: BTreeMap<String, String>,
    /// Extra arguments.
    #[serde(default)]
    args: Vec<String>,
    /// The node reads the scenario (`seed`, `scenario_file` parameters):
    /// `--seed` and `--scenario` apply to it.
    #[serde(default)]
    scenario: bool,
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

pub fn run(a: LaunchArgs) -> CliResult {
    let text = std::fs::read_to_string(&a.file)
        .map_err(|e| CliError::Usage(format!("cannot read {}: {e}", a.file.display())))?;
    let spec: LaunchFile = serde_norway::from_str(&text)
        .map_err(|e| CliError::Usage(format!("{}: {e}", a.file.display())))?;
    if spec.nodes.is_empty() {
        return Err(CliError::Usage(format!("{}: no nodes", a.file.display())));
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
    supervise::install_stop_handler();
    let mut nodes = NodeSet::new(supervise::prefixing_sink());
    let mut failed = false;
    for n in &spec.nodes {
        let mut cmd = Command::new(supervise::executable(&n.executable));
        cmd.arg("--ros-args");
        if let Some(p) = &params {
            cmd.arg("--params-file").arg(p);
        }
        cmd.args(["-r", &format!("__node:={}", n.name)]);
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
        match nodes.spawn(&n.name, cmd) {
            Ok(pid) => eprintln!("[launch] started {} ({}), pid {pid}", n.name, n.executable),
            Err(e) => {
                eprintln!("[launch] cannot start {} ({}): {e}", n.name, n.executable);
                failed = true;
                break;
            }
        }
    }

    // Run until a signal or until a node exits on its own.
    while !failed && !supervise::stop_requested() {
        if let Some((name, status)) = nodes.poll_exits().into_iter().next() {
            eprintln!("[launch] {name} exited ({status}); stopping the others");
            failed = true;
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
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
    if failed {
        Err(CliError::Failed(anyhow::anyhow!(
            "a node failed or did not stop cleanly"
        )))
    } else {
        Ok(())
    }
}
