//! `haltere launch FILE [--domain-id N]`: starts the node processes of a
//! graph description (`launch_configs/*.yaml`), streams their output with a
//! `[node] ` prefix, and on SIGINT/SIGTERM (or when one node exits) stops
//! them all with SIGINT, then SIGKILL after `--grace-s`.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::Args;
use serde::Deserialize;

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
}

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    STOP.store(true, Ordering::SeqCst);
}

fn executable(name: &str) -> PathBuf {
    if let Some(dir) = std::env::current_exe()
        .ok()
        .and_then(|e| e.parent().map(Path::to_path_buf))
    {
        let p = dir.join(name);
        if p.is_file() {
            return p;
        }
    }
    PathBuf::from(name)
}

fn pump(prefix: String, stream: impl std::io::Read + Send + 'static, to_stderr: bool) {
    std::thread::spawn(move || {
        for line in BufReader::new(stream).lines().map_while(Result::ok) {
            if to_stderr {
                let _ = writeln!(std::io::stderr().lock(), "[{prefix}] {line}");
            } else {
                let _ = writeln!(std::io::stdout().lock(), "[{prefix}] {line}");
            }
        }
    });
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
    unsafe {
        libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
        libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
    }

    let mut children: Vec<(String, Child)> = Vec::new();
    for n in &spec.nodes {
        let mut cmd = Command::new(executable(&n.executable));
        cmd.arg("--ros-args");
        if let Some(p) = &params {
            cmd.arg("--params-file").arg(p);
        }
        cmd.args(["-r", &format!("__node:={}", n.name)]);
        for (from, to) in &n.remaps {
            cmd.args(["-r", &format!("{from}:={to}")]);
        }
        cmd.args(&n.args)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        if let Some(d) = a.domain_id {
            cmd.env("ROS_DOMAIN_ID", d.to_string());
        }
        match cmd.spawn() {
            Ok(mut c) => {
                pump(n.name.clone(), c.stdout.take().unwrap(), false);
                pump(n.name.clone(), c.stderr.take().unwrap(), true);
                eprintln!(
                    "[launch] started {} ({}), pid {}",
                    n.name,
                    n.executable,
                    c.id()
                );
                children.push((n.name.clone(), c));
            }
            Err(e) => {
                STOP.store(true, Ordering::SeqCst);
                eprintln!("[launch] cannot start {} ({}): {e}", n.name, n.executable);
                break;
            }
        }
    }

    // Run until a signal or until a node exits on its own.
    let mut failed = children.len() < spec.nodes.len();
    'watch: while !STOP.load(Ordering::SeqCst) {
        for (name, c) in &mut children {
            if let Some(status) = c.try_wait().context("wait for a node")? {
                eprintln!("[launch] {name} exited ({status}); stopping the others");
                failed = true;
                break 'watch;
            }
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    for (_, c) in &children {
        unsafe {
            libc::kill(c.id() as libc::pid_t, libc::SIGINT);
        }
    }
    let deadline = Instant::now() + Duration::from_secs_f64(a.grace_s);
    for (name, c) in &mut children {
        let status = loop {
            if let Some(s) = c.try_wait().context("wait for a node")? {
                break Some(s);
            }
            if Instant::now() > deadline {
                eprintln!("[launch] {name} ignored SIGINT for {} s: killed", a.grace_s);
                let _ = c.kill();
                let _ = c.wait();
                failed = true;
                break None;
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        if let Some(s) = status {
            if !s.success() {
                failed = true;
            }
            eprintln!("[launch] {name} stopped ({s})");
        }
    }
    // Let the pump threads flush the last lines.
    std::thread::sleep(Duration::from_millis(100));
    if failed {
        Err(CliError::Failed(anyhow::anyhow!(
            "a node failed or did not stop cleanly"
        )))
    } else {
        Ok(())
    }
}
