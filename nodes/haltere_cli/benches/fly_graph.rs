//! Benchmark of the fly as a node graph (`docs/ros_benchmarks.md`; run it
//! with `scripts/bench_fly_graph.sh`, which builds the node binaries first):
//!
//! 1. **Lockstep throughput**, simulated seconds per wall second of
//!    `haltere fly --graph` (five node processes over DDS; the flight part,
//!    from step 0 to the final state, as `<out>/graph/timing.json` gives it)
//!    at the default 1 kHz exchange and at 4 kHz (`exchange_substeps: 1`),
//!    with the embedded run of the same flight (`flight_sim`, in this
//!    process, calibration excluded) in the same bench run, and the ratio.
//! 2. **Free-run** at `real_time_factor` 1 (`haltere launch
//!    launch_configs/fly.yaml`): total CPU of the five nodes (utime + stime
//!    from `/proc`) over the flight, and the worst lag of the plant's
//!    `/clock` behind wall time (a `/clock` subscriber in this process:
//!    the largest minus the smallest `(wall − wall₀) − (sim − sim₀)`).
//!
//! The flight is random arena 1 (`launch_configs/scenarios/arena_seed1.yaml`)
//! with a 6 mm capture radius (0.1 mm in free-run, whose flights differ
//! from run to run), so that the fly keeps flying: it searches the target
//! for the whole flight instead of reaching it at 7.7 s.
//!
//! Options (after `--`): `--reps N` (default 5), `--sim-s S` lockstep flight
//! length (default 10), `--free-run-s S` (default 30), `--free-run-reps N`
//! (default 3), `--skip-lockstep`, `--skip-free-run`, `--out DIR` (default
//! `target/bench_fly_graph`).

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use behaviour::Scenario;
use flight_sim::{fly_with_calibration, HaltereCalibration, SimConfig};
use futures::StreamExt;
use haltere_msgs::{Clock, RosType};
use ros2_client::{Name, NodeName, NodeOptions};
use serde_json::{json, Value};

struct Opts {
    reps: usize,
    sim_s: f64,
    free_run_s: f64,
    free_run_reps: usize,
    lockstep: bool,
    free_run: bool,
    out: PathBuf,
}

fn opts() -> Opts {
    let mut o = Opts {
        reps: 5,
        sim_s: 10.0,
        free_run_s: 30.0,
        free_run_reps: 3,
        lockstep: true,
        free_run: true,
        out: repo_root().join("target/bench_fly_graph"),
    };
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut i = 0;
    while i < args.len() {
        let next = |i: usize| -> &str { args.get(i + 1).map(String::as_str).unwrap_or("") };
        match args[i].as_str() {
            "--reps" => o.reps = next(i).parse().expect("--reps N"),
            "--sim-s" => o.sim_s = next(i).parse().expect("--sim-s S"),
            "--free-run-s" => o.free_run_s = next(i).parse().expect("--free-run-s S"),
            "--free-run-reps" => o.free_run_reps = next(i).parse().expect("--free-run-reps N"),
            "--out" => o.out = PathBuf::from(next(i)),
            "--skip-lockstep" => {
                o.lockstep = false;
                i += 1;
                continue;
            }
            "--skip-free-run" => {
                o.free_run = false;
                i += 1;
                continue;
            }
            _ => {
                // `cargo bench` passes `--bench`; anything else is ignored too.
                i += 1;
                continue;
            }
        }
        i += 2;
    }
    o
}

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .ancestors()
        .nth(2)
        .expect("nodes/haltere_cli is two levels down")
        .to_path_buf()
}

/// `haltere`, built by cargo for this bench, with the node binaries beside
/// it (`scripts/bench_fly_graph.sh` builds them).
fn haltere() -> PathBuf {
    let h = PathBuf::from(env!("CARGO_BIN_EXE_haltere"));
    let dir = h.parent().unwrap();
    for n in [
        "fly_plant",
        "haltere_sensing",
        "rate_decoding",
        "behaviour",
        "flight_control",
    ] {
        assert!(
            dir.join(n).is_file(),
            "{} missing: build the nodes with `cargo build --release -p fly_plant_node \
             -p haltere_sensing_node -p rate_decoding_node -p behaviour_node \
             -p flight_control_node` (scripts/bench_fly_graph.sh does)",
            dir.join(n).display()
        );
    }
    h
}

/// Median, min, max.
fn stats(xs: &[f64]) -> (f64, f64, f64) {
    let mut v = xs.to_vec();
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let n = v.len();
    let med = if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    };
    (med, v[0], v[n - 1])
}

fn fmt(xs: &[f64], digits: usize) -> String {
    let (m, lo, hi) = stats(xs);
    format!("{m:.digits$} [{lo:.digits$}, {hi:.digits$}]")
}

/// The bench scenario: arena 1 with a capture radius of `capture_m`,
/// `duration_s`.
fn scenario(dir: &Path, duration_s: f64, capture_m: f64) -> (Scenario, PathBuf) {
    let mut s =
        Scenario::from_yaml_file(repo_root().join("launch_configs/scenarios/arena_seed1.yaml"))
            .expect("arena_seed1.yaml");
    s.capture_radius_m = capture_m;
    s.duration_s = duration_s;
    s.name = format!(
        "arena 1, {} mm capture radius, {duration_s} s (bench)",
        capture_m * 1e3
    );
    let p = dir.join(format!("bench_scenario_{duration_s}s_{capture_m}m.yaml"));
    s.save_yaml(&p).unwrap();
    (s, p)
}

fn sim_config(exchange_substeps: u32, dir: &Path) -> (SimConfig, PathBuf) {
    let cfg = SimConfig {
        exchange_substeps,
        ..SimConfig::default()
    };
    let p = dir.join(format!("config_x{exchange_substeps}.yaml"));
    std::fs::write(&p, format!("exchange_substeps: {exchange_substeps}\n")).unwrap();
    (cfg, p)
}

/// One embedded flight: sim s per wall s (calibration excluded).
fn embedded(sc: &Scenario, cfg: &SimConfig, cal: &HaltereCalibration) -> (f64, f64) {
    let t0 = Instant::now();
    let f = fly_with_calibration(sc, cfg, cal).expect("embedded flight");
    let wall = t0.elapsed().as_secs_f64();
    (f.end_time_s / wall, f.end_time_s)
}

/// One `haltere fly --graph` flight: its timing.json.
/// Busy jiffies of the whole machine (user, nice, system, irq, softirq,
/// steal of `/proc/stat`).
fn machine_busy() -> u64 {
    let s = std::fs::read_to_string("/proc/stat").unwrap();
    let f: Vec<u64> = s
        .lines()
        .next()
        .unwrap()
        .split_whitespace()
        .skip(1)
        .map(|x| x.parse().unwrap())
        .collect();
    f[0] + f[1] + f[2] + f[5] + f[6] + f[7]
}

/// CPU time of every reaped descendant of this process, s.
fn children_cpu_s() -> f64 {
    let mut r: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_CHILDREN, &mut r) };
    let t = |v: libc::timeval| v.tv_sec as f64 + v.tv_usec as f64 * 1e-6;
    t(r.ru_utime) + t(r.ru_stime)
}

/// One `haltere fly --graph` flight: its timing.json, with `others_pct`
/// added: the CPU the rest of the machine used meanwhile (% of one core;
/// all but `haltere` and its nodes).
fn graph(scenario: &Path, config: &Path, domain: u16, out: &Path) -> Value {
    let _ = std::fs::remove_dir_all(out);
    let (busy0, ours0, t0) = (machine_busy(), children_cpu_s(), Instant::now());
    let mut cmd = Command::new(haltere());
    // SIGTERM when this bench dies (haltere then stops its nodes).
    unsafe {
        use std::os::unix::process::CommandExt;
        cmd.pre_exec(|| {
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
            Ok(())
        });
    }
    let o = cmd
        .arg("fly")
        .arg("--scenario")
        .arg(scenario)
        .arg("--config")
        .arg(config)
        .args(["--graph", "--domain-id", &domain.to_string(), "--out"])
        .arg(out)
        .stdin(Stdio::null())
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "haltere fly --graph failed:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let tick = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    let wall = t0.elapsed().as_secs_f64();
    let others = ((machine_busy() - busy0) as f64 / tick - (children_cpu_s() - ours0)) / wall;
    let mut t: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("graph/timing.json")).unwrap())
            .unwrap();
    t["others_pct"] = json!((others * 100.0).max(0.0));
    t
}

fn lockstep(o: &Opts, results: &mut Value) {
    let (sc, sc_path) = scenario(&o.out, o.sim_s, 0.006);
    println!(
        "## Lockstep throughput: {} s of {:?}, {} runs each (embedded and graph alternating)\n",
        o.sim_s, sc.name, o.reps
    );
    println!("| exchange | embedded (sim s / wall s) | graph (sim s / wall s) | embedded / graph | graph start-up (s) |");
    println!("|---|---|---|---|---|");
    for (label, substeps, domain) in [("1 kHz", 4u32, 196u16), ("4 kHz", 1, 197)] {
        let (cfg, cfg_path) = sim_config(substeps, &o.out);
        let cal = HaltereCalibration::compute(&cfg).unwrap();
        let (mut emb, mut gr, mut ratio, mut startup) = (vec![], vec![], vec![], vec![]);
        for rep in 0..o.reps {
            let (e, sim_e) = embedded(&sc, &cfg, &cal);
            let t = graph(
                &sc_path,
                &cfg_path,
                domain,
                &o.out.join(format!("graph_{substeps}_{rep}")),
            );
            let g = t["sim_s_per_wall_s"].as_f64().unwrap();
            let sim_g = t["sim_s"].as_f64().unwrap();
            assert!(
                (sim_g - sim_e).abs() < 1e-9,
                "the graph flew {sim_g} s, the embedded run {sim_e} s"
            );
            let others = t["others_pct"].as_f64().unwrap();
            eprintln!(
                "{label} run {rep}: embedded {e:.1}, graph {g:.3} sim s / wall s \
                 (other processes meanwhile: {others:.0} % of a core)"
            );
            emb.push(e);
            gr.push(g);
            ratio.push(e / g);
            startup.push(t["wall_startup_s"].as_f64().unwrap());
        }
        println!(
            "| {label} | {} | {} | {} | {} |",
            fmt(&emb, 1),
            fmt(&gr, 3),
            fmt(&ratio, 0),
            fmt(&startup, 2)
        );
        results[label] =
            json!({"embedded": emb, "graph": gr, "ratio": ratio, "startup_s": startup});
    }
    println!();
}

/// A `haltere launch` child, stopped with SIGINT (and reaped) on drop, on
/// a panic too.
struct Stopper(std::process::Child);

impl Stopper {
    fn stop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            unsafe {
                libc::kill(self.0.id() as i32, libc::SIGINT);
            }
        }
        let _ = self.0.wait();
    }
}

impl Drop for Stopper {
    fn drop(&mut self) {
        self.stop();
    }
}

/// utime + stime of `pid`, clock ticks.
fn cpu_ticks(pid: u32) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the command (which may hold spaces) start after ") ".
    let rest = &s[s.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    Some(f.get(11)?.parse::<u64>().ok()? + f.get(12)?.parse::<u64>().ok()?)
}

/// One free-run flight of `--free-run-s`, measured from 0.5 s of sim time
/// on: (CPU % of a core per node, total, worst /clock lag ms, the plant's
/// "behind real_time_factor" warnings).
fn free_run_once(
    o: &Opts,
    rt: &tokio::runtime::Runtime,
    scenario: &Path,
    domain: u16,
) -> (Vec<(String, f64)>, f64, f64, usize) {
    let mut cmd = Command::new(haltere());
    cmd.arg("launch")
        .arg(repo_root().join("launch_configs/fly.yaml"))
        .args(["--domain-id", &domain.to_string()])
        .arg("--scenario")
        .arg(scenario)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    // SIGTERM (which launch takes as SIGINT: it stops its nodes) when this
    // bench dies, so that no graph outlives it.
    unsafe {
        use std::os::unix::process::CommandExt;
        cmd.pre_exec(|| {
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
            Ok(())
        });
    }
    let mut launch = Stopper(cmd.spawn().unwrap());
    let lines = Arc::new(Mutex::new(Vec::<String>::new()));
    let err = launch.0.stderr.take().unwrap();
    let l2 = lines.clone();
    let reader = std::thread::spawn(move || {
        for line in BufReader::new(err).lines().map_while(Result::ok) {
            l2.lock().unwrap().push(line);
        }
    });
    // The nodes' pids, from launch's "started NAME (EXE), pid N" lines.
    let started = Instant::now();
    let pids: Vec<(String, u32)> = loop {
        let pids: Vec<(String, u32)> = lines
            .lock()
            .unwrap()
            .iter()
            .filter_map(|l| {
                let rest = l.strip_prefix("[launch] started ")?;
                let name = rest.split_whitespace().next()?.to_owned();
                let pid = rest.rsplit("pid ").next()?.trim().parse().ok()?;
                Some((name, pid))
            })
            .collect();
        if pids.len() == 5 {
            break pids;
        }
        assert!(
            started.elapsed() < Duration::from_secs(20),
            "haltere launch did not start five nodes: {:?}",
            lines.lock().unwrap()
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    let ticks = |pids: &[(String, u32)]| -> Vec<u64> {
        pids.iter()
            .map(|(_, p)| cpu_ticks(*p).unwrap_or(0))
            .collect()
    };
    let seconds = o.free_run_s;
    let (samples, cpu0, cpu1) = rt
        .block_on(async {
            let ctx = haltere_ros::dds_context(domain).unwrap();
            let mut node = ctx
                .new_node(
                    NodeName::new("/", "bench_clock").unwrap(),
                    NodeOptions::new().enable_rosout(false),
                )
                .unwrap();
            tokio::spawn(node.spinner().unwrap().spin());
            let topic = node
                .create_topic(
                    &Name::new("/", "clock").unwrap(),
                    Clock::message_type_name(),
                    &haltere_ros::qos::clock_subscription(),
                )
                .unwrap();
            let sub = node.create_subscription::<Clock>(&topic, None).unwrap();
            let mut stream = Box::pin(sub.async_stream());
            let mut out: Vec<(Instant, i64)> = Vec::new();
            let mut cpu0 = None;
            loop {
                let next = tokio::time::timeout(Duration::from_secs(30), stream.next()).await;
                let Ok(Some(Ok((m, _)))) = next else {
                    return None;
                };
                let now = Instant::now();
                let t = m.clock.as_nanos();
                if out.last().is_some_and(|&(_, last)| t <= last) {
                    continue;
                }
                // The flight starts with the first wrench: from 0.5 s of sim
                // time on, every node is up and the window is steady.
                if t >= 500_000_000 && cpu0.is_none() {
                    cpu0 = Some((now, ticks(&pids)));
                }
                if cpu0.is_some() {
                    out.push((now, t));
                }
                if t as f64 * 1e-9 >= seconds + 0.5 {
                    break;
                }
            }
            let cpu1 = (Instant::now(), ticks(&pids));
            node.stop_spinner();
            Some((out, cpu0.unwrap(), cpu1))
        })
        .unwrap_or_else(|| {
            launch.stop();
            panic!(
                "no /clock for 30 s (or it ended); haltere launch said:\n{}",
                lines.lock().unwrap().join("\n")
            )
        });
    launch.stop();
    let _ = reader.join();
    let tick = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    let window = cpu1.0.duration_since(cpu0.0).as_secs_f64();
    let per_node: Vec<(String, f64)> = pids
        .iter()
        .zip(cpu0.1.iter().zip(&cpu1.1))
        .map(|((name, _), (a, b))| (name.clone(), (b - a) as f64 / tick / window * 100.0))
        .collect();
    let total = per_node.iter().map(|(_, c)| c).sum();
    let (wall0, sim0) = samples[0];
    let lags: Vec<f64> = samples
        .iter()
        .map(|(w, t)| w.duration_since(wall0).as_secs_f64() - (t - sim0) as f64 * 1e-9)
        .collect();
    let lag = lags.iter().cloned().fold(f64::MIN, f64::max)
        - lags.iter().cloned().fold(f64::MAX, f64::min);
    let warnings = lines
        .lock()
        .unwrap()
        .iter()
        .filter(|l| l.contains("behind real_time_factor"))
        .count();
    (per_node, total, lag * 1e3, warnings)
}

fn free_run(o: &Opts, results: &mut Value) {
    // Free-run flights differ from run to run: with 6 mm the fly reached
    // the target at 8.7 s in one; 0.1 mm keeps it searching.
    let (_, sc_path) = scenario(&o.out, o.free_run_s + 10.0, 1e-4);
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap();
    let mut runs = Vec::new();
    for rep in 0..o.free_run_reps {
        // A fresh domain per run: no discovery state of the last one.
        let r = free_run_once(o, &rt, &sc_path, [198, 199, 195][rep % 3]);
        eprintln!("free-run {rep}: {r:?}");
        runs.push(r);
    }
    println!(
        "## Free-run at real_time_factor 1: {} s of flight, {} runs\n",
        o.free_run_s, o.free_run_reps
    );
    println!("| node | CPU (% of one core) |");
    println!("|---|---|");
    for (i, (name, _)) in runs[0].0.iter().enumerate() {
        let xs: Vec<f64> = runs.iter().map(|r| r.0[i].1).collect();
        println!("| {name} | {} |", fmt(&xs, 1));
    }
    let totals: Vec<f64> = runs.iter().map(|r| r.1).collect();
    let lags: Vec<f64> = runs.iter().map(|r| r.2).collect();
    println!("| **total** | **{}** |\n", fmt(&totals, 1));
    println!(
        "worst /clock lag behind wall time: {} ms; plant lag warnings (> 100 ms behind): {:?}\n",
        fmt(&lags, 1),
        runs.iter().map(|r| r.3).collect::<Vec<_>>()
    );
    results["free_run"] = json!(runs
        .iter()
        .map(|(nodes, total, lag, warn)| json!({
            "cpu_pct": nodes.iter().map(|(n, c)| json!({n.as_str(): c})).collect::<Vec<_>>(),
            "cpu_total_pct": total,
            "worst_lag_ms": lag,
            "lag_warnings": warn,
        }))
        .collect::<Vec<_>>());
}

fn main() {
    let o = opts();
    std::fs::create_dir_all(&o.out).unwrap();
    let mut results = json!({});
    if o.lockstep {
        lockstep(&o, &mut results);
    }
    if o.free_run {
        free_run(&o, &mut results);
    }
    std::fs::write(
        o.out.join("results.json"),
        serde_json::to_string_pretty(&results).unwrap(),
    )
    .unwrap();
    println!("results: {}", o.out.join("results.json").display());
}
