//! Helpers of the system tests: the Python venv, the node binaries, a running
//! gyro graph, and the embedded (DDS-free) gyro pipeline the graph must
//! reproduce.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use haltere_msgs::{Header, Imu, Time, Vector3};
use haltere_sensing::campaniform::CampaniformParams;
use haltere_sensing::stage::{SensingParams, SensingStage};
use haltere_sensing::HaltereParams;
use rate_decoding::stage::{DecodingParams, DecodingStage};
use rate_decoding::{calibrate, CalibrationSpec, DecoderKind};

/// The repository root (this package is `tests/` inside it).
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ has a parent")
        .to_path_buf()
}

/// The venv's Python; panics with what to do when it is missing, so the
/// tests fail (never skip) without real ROS 2.
pub fn venv_python() -> PathBuf {
    let python = repo_root().join(".venv").join("bin").join("python");
    assert!(
        python.exists(),
        "the Python venv with real rclpy is missing ({} not found).\n\
         Create it with:  scripts/setup_python.sh   (from the repository root)",
        python.display()
    );
    python
}

/// `python tests/py/SCRIPT ARGS...` with `scripts/ros_env.sh` sourced, under
/// `timeout -k 5 TIMEOUT_S`, on `domain`.
pub fn python(timeout_s: u32, script: &str, args: &[&str], domain: u16) -> Command {
    let py = venv_python();
    let mut cmd = Command::new("bash");
    cmd.arg("-c")
        .arg(r#"source "$1" && shift && exec timeout -k 5 "$@""#)
        .arg("bash")
        .arg(repo_root().join("scripts").join("ros_env.sh"))
        .arg(timeout_s.to_string())
        .arg(py)
        .arg(repo_root().join("tests").join("py").join(script))
        .args(args)
        .env("ROS_DOMAIN_ID", domain.to_string())
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .env("PYTHONUNBUFFERED", "1");
    cmd
}

/// The target profile directory these tests run from (`target/debug` under
/// `cargo test`): the parent of the test executable's `deps/`.
pub fn profile_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("the test executable's path");
    exe.parent()
        .and_then(|deps| deps.parent())
        .expect("the test executable sits in <target>/<profile>/deps/")
        .to_path_buf()
}

/// The `cargo build` profile option that writes into [`profile_dir`]
/// (`cargo test` and `--profile test` share `debug/`).
fn profile_option() -> String {
    match profile_dir().file_name().and_then(|n| n.to_str()) {
        None | Some("debug") => "--profile test".to_owned(),
        Some("release") => "--release".to_owned(),
        Some(custom) => format!("--profile {custom}"),
    }
}

/// `<profile dir>/<name>`, a binary of another package of the workspace,
/// built beforehand (these tests never run `cargo build` themselves).
/// Panics when it is missing, naming `cargo build <build_args>` and
/// `scripts/test.sh`, which builds every such binary first.
pub fn prebuilt(name: &str, build_args: &str) -> PathBuf {
    let path = profile_dir().join(name);
    assert!(
        path.is_file(),
        "{} not found: the system tests use prebuilt binaries.\n\
         Build them first with:  cargo build {} {build_args}\n\
         (scripts/test.sh builds every binary the tests need, then runs them)",
        path.display(),
        profile_option(),
    );
    path
}

/// The directory that holds the node binaries `haltere_sensing` and
/// `rate_decoding` (packages `haltere_sensing_node`, `rate_decoding_node`);
/// panics with the command that builds them when either is missing. They
/// are not rebuilt here: after editing a node, build it again (or run
/// `scripts/test.sh`).
pub fn node_bin_dir() -> PathBuf {
    const BUILD: &str = "-p haltere_sensing_node -p rate_decoding_node --bins";
    for name in ["haltere_sensing", "rate_decoding"] {
        prebuilt(name, BUILD);
    }
    profile_dir()
}

/// The build command of every binary the flight-graph tests start.
pub const FLY_GRAPH_BUILD: &str =
    "-p fly_plant_node -p haltere_sensing_node -p rate_decoding_node \
     -p behaviour_node -p flight_control_node -p haltere_cli --bins";

/// The `haltere` binary, with the five node binaries of the flight graph
/// (`fly_plant`, `haltere_sensing`, `rate_decoding`, `behaviour`,
/// `flight_control`) beside it, where `haltere fly --graph` and `haltere
/// launch` look for them; panics with the build command when one is
/// missing.
pub fn haltere_with_fly_nodes() -> PathBuf {
    for name in [
        "fly_plant",
        "haltere_sensing",
        "rate_decoding",
        "behaviour",
        "flight_control",
    ] {
        prebuilt(name, FLY_GRAPH_BUILD);
    }
    prebuilt("haltere", FLY_GRAPH_BUILD)
}

/// The two gyro nodes, running on one domain; SIGINT and reaped on drop.
pub struct Graph {
    children: Vec<(String, Child)>,
}

impl Graph {
    /// Starts `haltere_sensing` and `rate_decoding` with the committed params
    /// file, plus `extra` arguments for both.
    pub fn start(domain: u16, extra: &[&str]) -> Graph {
        Self::start_with(domain, extra, extra)
    }

    /// As [`Self::start`], with `sensing` arguments for `haltere_sensing`
    /// and `decoding` arguments for `rate_decoding` (e.g.
    /// `["-p", "decoder:=midstroke"]`).
    pub fn start_with(domain: u16, sensing: &[&str], decoding: &[&str]) -> Graph {
        Self::spawn(domain, sensing, decoding, None, &[])
    }

    /// As [`Self::start_with`], with extra environment variables for both
    /// nodes (e.g. `ROS_AUTOMATIC_DISCOVERY_RANGE`).
    pub fn start_in_env(
        domain: u16,
        sensing: &[&str],
        decoding: &[&str],
        env: &[(&str, &str)],
    ) -> Graph {
        Self::spawn(domain, sensing, decoding, None, env)
    }

    /// As [`Self::start_with`], with each node's stdout and stderr written
    /// to `log_dir/<node>.log` instead of the test's terminal.
    pub fn start_logged(domain: u16, sensing: &[&str], decoding: &[&str], log_dir: &Path) -> Graph {
        Self::spawn(domain, sensing, decoding, Some(log_dir), &[])
    }

    /// [`Self::start_logged`] with extra environment variables.
    pub fn start_logged_in_env(
        domain: u16,
        sensing: &[&str],
        decoding: &[&str],
        log_dir: &Path,
        env: &[(&str, &str)],
    ) -> Graph {
        Self::spawn(domain, sensing, decoding, Some(log_dir), env)
    }

    fn spawn(
        domain: u16,
        sensing: &[&str],
        decoding: &[&str],
        log_dir: Option<&Path>,
        env: &[(&str, &str)],
    ) -> Graph {
        let dir = node_bin_dir();
        let params = repo_root().join("launch_configs/params/haltere_gyro.params.yaml");
        let mut children = Vec::new();
        for (name, extra) in [("haltere_sensing", sensing), ("rate_decoding", decoding)] {
            let mut cmd = Command::new(dir.join(name));
            cmd.arg("--ros-args")
                .arg("--params-file")
                .arg(&params)
                .args(extra)
                .env("ROS_DOMAIN_ID", domain.to_string())
                .envs(env.iter().copied())
                .stdin(Stdio::null());
            if let Some(d) = log_dir {
                std::fs::create_dir_all(d).unwrap();
                let log = std::fs::File::create(d.join(format!("{name}.log"))).unwrap();
                cmd.stdout(log.try_clone().unwrap()).stderr(log);
            }
            let child = cmd.spawn().unwrap_or_else(|e| panic!("start {name}: {e}"));
            children.push((name.to_owned(), child));
        }
        Graph { children }
    }

    /// Sends SIGINT to every node and waits (5 s at most) for clean exits;
    /// returns the exit codes.
    pub fn stop(&mut self) -> Vec<(String, Option<i32>)> {
        for (_, c) in &self.children {
            unsafe {
                libc::kill(c.id() as i32, libc::SIGINT);
            }
        }
        let deadline = Instant::now() + Duration::from_secs(5);
        let mut out = Vec::new();
        for (name, c) in &mut self.children {
            let code = loop {
                if let Some(s) = c.try_wait().unwrap() {
                    break s.code();
                }
                if Instant::now() > deadline {
                    let _ = c.kill();
                    let _ = c.wait();
                    break None;
                }
                std::thread::sleep(Duration::from_millis(20));
            };
            out.push((name.clone(), code));
        }
        self.children.clear();
        out
    }
}

impl Drop for Graph {
    fn drop(&mut self) {
        if !self.children.is_empty() {
            self.stop();
        }
    }
}

/// One `/haltere/imu` output: stamp (ns), angular velocity (FLU, rad/s) and
/// its covariance ((rad/s)², row-major).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GyroOut {
    pub stamp_ns: i64,
    pub w_flu: [f64; 3],
    pub cov: [f64; 9],
}

/// The Imu samples an rclpy peer reports as sent (`"sent": [{"stamp_ns",
/// "w": [x, y, z]}…]`, FLU rad/s) as the embedded pipeline takes them.
pub fn sent_rates(report: &serde_json::Value) -> Vec<(i64, [f64; 3])> {
    stamped_rates(report["sent"].as_array().expect("a \"sent\" list"))
}

/// `(stamp_ns, w)` of each `{"stamp_ns", "w": [x, y, z]}` of a peer's report.
pub fn stamped_rates(list: &[serde_json::Value]) -> Vec<(i64, [f64; 3])> {
    list.iter()
        .map(|s| {
            let w = s["w"].as_array().unwrap();
            (
                s["stamp_ns"].as_i64().unwrap(),
                [0, 1, 2].map(|i| w[i].as_f64().unwrap()),
            )
        })
        .collect()
}

/// The embedded gyro pipeline with the default parameters (those of the
/// committed params file, decoder `calibrated`): the sensing and decoding stages the two nodes
/// wrap, fed the same `sensor_msgs/Imu` in-process, without DDS. Input:
/// `(stamp ns, angular velocity FLU)`. (That the stages' per-cycle framing
/// changes no estimate is `rate_decoding`'s test `stages.rs`.)
pub fn embedded_gyro(samples: &[(i64, [f64; 3])]) -> Vec<GyroOut> {
    embedded_gyro_with(DecoderKind::Calibrated, samples)
}

/// [`embedded_gyro`] with the decoder `kind`, calibrated as `rate_decoding`
/// calibrates it (`calibrate` with the default spec, then `build_decoder`).
pub fn embedded_gyro_with(kind: DecoderKind, samples: &[(i64, [f64; 3])]) -> Vec<GyroOut> {
    let haltere = HaltereParams::default();
    let campaniform = CampaniformParams::default();
    let cal = calibrate(kind, &haltere, &campaniform, &CalibrationSpec::default()).unwrap();
    let mut sensing = SensingStage::new(SensingParams {
        haltere,
        campaniform,
        include_deflection: kind.needs_deflection(),
        ..Default::default()
    })
    .unwrap();
    let decoding = DecodingParams {
        haltere,
        campaniform,
        decoder: kind,
        ..Default::default()
    };
    let mut decoding = DecodingStage::new(decoding, cal).unwrap();
    let mut out = Vec::new();
    for &(t_ns, w) in samples {
        let imu = Imu {
            header: Header::new(Time::from_nanos(t_ns).unwrap(), "base_link"),
            angular_velocity: Vector3 {
                x: w[0],
                y: w[1],
                z: w[2],
            },
            ..Default::default()
        };
        let afferents = sensing.push(&imu).unwrap().afferents;
        for side in afferents.into_iter().flatten() {
            for c in decoding.push(side).unwrap().cycles {
                let v = c.imu.angular_velocity;
                out.push(GyroOut {
                    stamp_ns: c.imu.header.stamp.as_nanos(),
                    w_flu: [v.x, v.y, v.z],
                    cov: c.imu.angular_velocity_covariance,
                });
            }
        }
    }
    out
}
