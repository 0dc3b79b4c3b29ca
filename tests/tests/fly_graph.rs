//! `haltere fly --graph` (the five node processes over real DDS, in
//! lockstep) against `haltere fly` (the embedded run of the same stages).
//! Each test has its own ROS_DOMAIN_ID (180–189 belong to this file).
//!
//! Short flights keep CI fast: 2 s through random arenas whose first two
//! seconds pass close to a cylinder (seed 2: 0.23 m, 12 saccades; seed 3:
//! 0.30 m, 13 saccades with haltere feedback), and one that ends at the
//! target inside an exchange step.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

use haltere_system_tests::{haltere_with_fly_nodes, python, repo_root};
use serde_json::Value;

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("haltere_fly_graph_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn haltere(args: &[&str]) -> Output {
    Command::new(haltere_with_fly_nodes())
        .args(args)
        .stdin(Stdio::null())
        .output()
        .unwrap()
}

/// Pids of the processes with `arg` on their command line.
fn processes_with_arg(arg: &str) -> Vec<u32> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        if let Ok(cmd) = std::fs::read(e.path().join("cmdline")) {
            if cmd.split(|b| *b == 0).any(|a| a == arg.as_bytes()) {
                out.push(pid);
            }
        }
    }
    out
}

fn text(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned() + &String::from_utf8_lossy(&o.stdout)
}

/// `|a − b| ≤ 1e-9 · max(|a|, |b|)`, NaN equal to NaN, text fields equal.
fn close(a: &str, b: &str) -> Result<f64, String> {
    if a == b {
        return Ok(0.0);
    }
    match (a.parse::<f64>(), b.parse::<f64>()) {
        (Ok(x), Ok(y)) if x.is_nan() && y.is_nan() => Ok(0.0),
        (Ok(x), Ok(y)) => {
            let rel = (x - y).abs() / x.abs().max(y.abs());
            if rel <= 1e-9 {
                Ok(rel)
            } else {
                Err(format!("{a} vs {b} (relative {rel:.1e})"))
            }
        }
        _ => Err(format!("{a:?} vs {b:?}")),
    }
}

/// Whether the two trajectory CSVs are the same (bit-identical: `Ok(0)`),
/// else the largest relative difference, all within 1e-9.
fn compare_csv(embedded: &Path, graph: &Path) -> Result<f64, String> {
    let (a, b) = (
        std::fs::read_to_string(embedded).unwrap(),
        std::fs::read_to_string(graph).unwrap(),
    );
    if a == b {
        return Ok(0.0);
    }
    let (ra, rb): (Vec<&str>, Vec<&str>) = (a.lines().collect(), b.lines().collect());
    if ra.len() != rb.len() {
        return Err(format!("{} rows vs {}", ra.len(), rb.len()));
    }
    let header: Vec<&str> = ra[0].split(',').collect();
    let mut worst = 0.0f64;
    for (i, (la, lb)) in ra.iter().zip(&rb).enumerate() {
        for (k, (x, y)) in la.split(',').zip(lb.split(',')).enumerate() {
            worst = worst.max(close(x, y).map_err(|e| format!("row {i}, {}: {e}", header[k]))?);
        }
    }
    Ok(worst)
}

fn compare_json(a: &Value, b: &Value, at: &str, worst: &mut f64) -> Result<(), String> {
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            if x.len() != y.len() {
                return Err(format!("{at}: different keys"));
            }
            for (k, v) in x {
                let w = y.get(k).ok_or(format!("{at}.{k} missing"))?;
                compare_json(v, w, &format!("{at}.{k}"), worst)?;
            }
            Ok(())
        }
        (Value::Array(x), Value::Array(y)) => {
            if x.len() != y.len() {
                return Err(format!("{at}: {} items vs {}", x.len(), y.len()));
            }
            for (i, (v, w)) in x.iter().zip(y).enumerate() {
                compare_json(v, w, &format!("{at}[{i}]"), worst)?;
            }
            Ok(())
        }
        (Value::Number(x), Value::Number(y)) => {
            *worst =
                worst.max(close(&x.to_string(), &y.to_string()).map_err(|e| format!("{at}: {e}"))?);
            Ok(())
        }
        _ if a == b => Ok(()),
        _ => Err(format!("{at}: {a} vs {b}")),
    }
}

/// Both runs of one arena (`--seed N` or `--scenario FILE`) and feedback
/// mode; returns a report line.
fn equivalence(arena: &[&str], mode: &str, domain: u16) -> String {
    let name = Path::new(arena[1]).file_stem().unwrap().to_string_lossy();
    let seed = format!("{} {name}", arena[0]);
    let dir = tmp(&format!("{name}_{mode}"));
    let (emb, graph) = (dir.join("embedded"), dir.join("graph"));
    let common = [
        &["fly"][..],
        arena,
        &["--duration", "2", "--rate-feedback", mode],
    ]
    .concat();
    let o = haltere(&[&common[..], &["--out", emb.to_str().unwrap()]].concat());
    assert!(o.status.success(), "embedded run failed:\n{}", text(&o));
    let t0 = std::time::Instant::now();
    let o = haltere(
        &[
            &common[..],
            &[
                "--graph",
                "--domain-id",
                &domain.to_string(),
                "--out",
                graph.to_str().unwrap(),
            ],
        ]
        .concat(),
    );
    let wall = t0.elapsed().as_secs_f64();
    assert!(o.status.success(), "graph run failed:\n{}", text(&o));
    let traj = compare_csv(&emb.join("trajectory.csv"), &graph.join("trajectory.csv"))
        .unwrap_or_else(|e| panic!("{seed}, {mode}: trajectory.csv differs: {e}"));
    let read =
        |p: &Path| -> Value { serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap() };
    let (sa, sb) = (
        read(&emb.join("summary.json")),
        read(&graph.join("summary.json")),
    );
    let mut worst = 0.0;
    compare_json(&sa, &sb, "summary", &mut worst)
        .unwrap_or_else(|e| panic!("{seed}, {mode}: summary.json differs: {e}"));
    let (ra, rb) = (read(&emb.join("run.json")), read(&graph.join("run.json")));
    assert_eq!(ra["outcome"], rb["outcome"], "{seed}, {mode}: outcome");
    let same_bytes = std::fs::read(emb.join("summary.json")).unwrap()
        == std::fs::read(graph.join("summary.json")).unwrap();
    format!(
        "{seed}, {mode}: outcome {}; trajectory.csv {}; summary.json {}; graph run {wall:.1} s",
        rb["outcome"],
        if traj == 0.0 {
            "bit-identical".to_owned()
        } else {
            format!("max relative difference {traj:.1e}")
        },
        if same_bytes {
            "bit-identical".to_owned()
        } else {
            format!("max relative difference {worst:.1e}")
        },
    )
}

fn equivalence_on_arena(arena: &[&str], first_domain: u16) {
    for (i, mode) in ["haltere", "truth", "none"].into_iter().enumerate() {
        let line = equivalence(arena, mode, first_domain + i as u16);
        eprintln!("{line}");
    }
}

/// Random arena 2, haltere, truth and no rate feedback: the graph flies
/// the embedded run's trajectory (bit-identical, or within 1e-9 relative
/// with the same outcome; the report line says which).
#[test]
fn lockstep_graph_equals_the_embedded_run_on_arena_2() {
    equivalence_on_arena(&["--seed", "2"], 180);
}

/// The same on random arena 3.
#[test]
fn lockstep_graph_equals_the_embedded_run_on_arena_3() {
    equivalence_on_arena(&["--seed", "3"], 183);
}

/// Arena 2 with the target on the fly's path (tests/data): the flight ends
/// by reaching it inside an exchange step, and the final state of the graph
/// run is the embedded run's too.
#[test]
fn lockstep_graph_equals_the_embedded_run_when_the_target_is_reached() {
    let file = haltere_system_tests::repo_root().join("tests/data/arena2_target_on_path.yaml");
    equivalence_on_arena(&["--scenario", file.to_str().unwrap()], 187);
}

/// A graph whose loop cannot close in time (here: the plant waits only
/// 10 ms for the first wrench) ends with an error exit that names the node,
/// its exit code 3 and the silent topic, and leaves no node behind.
#[test]
fn a_silent_peer_ends_the_graph_run_with_the_plants_error() {
    let out = tmp("silent");
    let o = haltere(&[
        "fly",
        "--seed",
        "2",
        "--duration",
        "2",
        "--graph",
        "--domain-id",
        "186",
        "--start-timeout-s",
        "0.01",
        "--out",
        out.to_str().unwrap(),
    ]);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(1), "{t}");
    for needle in [
        "node fly_plant exited with exit code 3",
        "/fly/wrench",
        "nodes.log",
    ] {
        assert!(t.contains(needle), "no {needle:?} in:\n{t}");
    }
    assert!(
        !out.join("trajectory.csv").exists(),
        "a failed run wrote a trajectory"
    );
    let params = out.join("graph/fly.params.yaml").canonicalize().unwrap();
    let left = processes_with_arg(params.to_str().unwrap());
    assert!(left.is_empty(), "nodes left running: {left:?}");
    let log = std::fs::read_to_string(out.join("graph/nodes.log")).unwrap();
    for node in [
        "fly_plant",
        "haltere_sensing",
        "rate_decoding",
        "behaviour",
        "flight_control",
    ] {
        assert!(
            log.contains(&format!("[{node}]")),
            "no line of {node} in nodes.log:\n{log}"
        );
    }
}

/// A node killed (SIGKILL) mid-flight ends `haltere fly --graph` with an
/// error naming it and keeps what had arrived: `graph/partial_trajectory.csv`,
/// whose rows are the embedded run's first rows, within 1e-9 (all but the
/// last 10, whose haltere cycles may still have been in flight), and no
/// node is left behind.
#[test]
fn a_node_killed_mid_flight_ends_the_graph_run_and_keeps_the_samples_received() {
    let dir = tmp("killed");
    let (emb, graph) = (dir.join("embedded"), dir.join("graph"));
    let common = ["fly", "--seed", "2", "--duration", "4"];
    let o = haltere(&[&common[..], &["--out", emb.to_str().unwrap()]].concat());
    assert!(o.status.success(), "embedded run failed:\n{}", text(&o));
    let stderr = dir.join("graph_stderr.txt");
    let mut run = Command::new(haltere_with_fly_nodes())
        .args(common)
        .args(["--graph", "--domain-id", "188", "--out"])
        .arg(&graph)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&stderr).unwrap())
        .spawn()
        .unwrap();
    let log = graph.join("graph/nodes.log");
    let flying = (0..400).any(|_| {
        std::thread::sleep(std::time::Duration::from_millis(50));
        std::fs::read_to_string(&log).is_ok_and(|l| l.contains("lockstep: first wrench"))
    });
    assert!(flying, "the graph did not start flying");
    std::thread::sleep(std::time::Duration::from_millis(800));
    let params = graph.join("graph/fly.params.yaml").canonicalize().unwrap();
    let behaviour = processes_with_arg(params.to_str().unwrap())
        .into_iter()
        .find(|pid| {
            std::fs::read(format!("/proc/{pid}/cmdline"))
                .is_ok_and(|c| c.split(|b| *b == 0).any(|a| a == b"__node:=behaviour"))
        })
        .expect("the behaviour node's process");
    let killed = Command::new("kill")
        .args(["-9", &behaviour.to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let status = run.wait().unwrap();
    let t = std::fs::read_to_string(&stderr).unwrap();
    assert_eq!(status.code(), Some(1), "{t}");
    for needle in [
        "node behaviour exited with signal 9",
        "partial_trajectory.csv",
    ] {
        assert!(t.contains(needle), "no {needle:?} in:\n{t}");
    }
    assert!(processes_with_arg(params.to_str().unwrap()).is_empty());
    assert!(!graph.join("trajectory.csv").exists());
    let read = |p: &Path| std::fs::read_to_string(p).unwrap();
    let (full, part) = (
        read(&emb.join("trajectory.csv")),
        read(&graph.join("graph/partial_trajectory.csv")),
    );
    let (full, part): (Vec<&str>, Vec<&str>) = (full.lines().collect(), part.lines().collect());
    assert!(
        part.len() > 50 && part.len() < full.len(),
        "{} rows kept of {}",
        part.len(),
        full.len()
    );
    assert_eq!(part[0], full[0], "header");
    for i in 1..part.len() - 10 {
        for (x, y) in full[i].split(',').zip(part[i].split(',')) {
            close(x, y).unwrap_or_else(|e| panic!("row {i}: {e}"));
        }
    }
    eprintln!(
        "behaviour killed: exit 1, {} of {} rows kept",
        part.len() - 1,
        full.len() - 1
    );
}

/// The lockstep QoS gives a reader that joins late the steps it missed (how
/// the collector of `haltere fly --graph` gets step 0 whenever it matches):
/// the plant alone in lockstep publishes step 0 and waits for its wrench; an
/// rclpy reader with the lockstep QoS (reliable, transient-local, keep-last
/// 1000) started seconds later still receives step 0's odometry, Imu and
/// state.
#[test]
fn a_late_lockstep_reader_still_gets_step_0() {
    let domain = 189;
    let log = tmp("late_plant.log");
    let out = std::fs::File::create(&log).unwrap();
    let mut plant = Command::new(haltere_with_fly_nodes().with_file_name("fly_plant"))
        .arg("--ros-args")
        .arg("--params-file")
        .arg(repo_root().join("launch_configs/params/fly.params.yaml"))
        .args([
            "-p",
            "mode:=lockstep",
            "-p",
            "lockstep.start_timeout_s:=60.0",
        ])
        .arg("-p")
        .arg(format!(
            "scenario_file:={}",
            repo_root().join("tests/data/open_arena.yaml").display()
        ))
        .env("ROS_DOMAIN_ID", domain.to_string())
        .stdin(Stdio::null())
        .stdout(out.try_clone().unwrap())
        .stderr(out)
        .spawn()
        .unwrap();
    // Step 0 goes out right after this line; give it a second more.
    let t0 = std::time::Instant::now();
    while !std::fs::read_to_string(&log)
        .unwrap()
        .contains("lockstep mode")
    {
        assert!(t0.elapsed().as_secs() < 30, "the plant did not start");
        assert!(plant.try_wait().unwrap().is_none(), "the plant exited");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    std::thread::sleep(std::time::Duration::from_secs(2));
    let json = tmp("late.json");
    let o = python(
        60,
        "fly_teleop.py",
        &["late", json.to_str().unwrap(), "4"],
        domain,
    )
    .stdin(Stdio::null())
    .output()
    .unwrap();
    unsafe {
        libc::kill(plant.id() as i32, libc::SIGINT);
    }
    let status = plant.wait().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let v: Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    for topic in ["/fly/odom", "/fly/imu/truth", "/fly/state"] {
        assert_eq!(v[topic], serde_json::json!([0]), "{topic}: {v}");
    }
    assert_eq!(
        status.code(),
        Some(0),
        "{}",
        std::fs::read_to_string(&log).unwrap()
    );
}
