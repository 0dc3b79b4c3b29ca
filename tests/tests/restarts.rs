//! Crashes and restarts of the fly graph (issue 12 §2), over real DDS with a
//! real rclpy watcher (`tests/py/restart_watch.py`). Domains 60–61.
//!
//! * Free-run under `haltere launch` with `respawn: true` on every node:
//!   each node in turn is killed with SIGKILL during the flight; launch
//!   logs the exit and the restart, the restarted node's output resumes
//!   within 3 s of its start, the dead participant's publisher leaves the
//!   graph within its 3 s lease (+ the check period), the plant holds the
//!   fly in its failsafe while flight_control is gone (altitude within the
//!   bound derived below, `/fly/state` and the log say failsafe), and a
//!   restarted plant starts time at 0 and the others reset and follow.
//! * Lockstep: a node killed mid-flight makes the plant stop after its step
//!   time-out with exit code 3 and an error naming `/fly/wrench`, and
//!   flight_control names the topic it waits for; nothing hangs.
//!
//! Needs the venv (`scripts/setup_python.sh`) and the prebuilt binaries
//! (`scripts/test.sh`).

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use haltere_system_tests::{haltere_with_fly_nodes, python, repo_root};
use serde_json::Value;

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("haltere_restarts_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    let _ = std::fs::remove_file(&p);
    p
}

fn wall() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_secs_f64()
}

/// Polls `cond` every 10 ms until it gives a value or `timeout` passes.
fn wait_for<T>(timeout: Duration, mut cond: impl FnMut() -> Option<T>) -> Option<T> {
    let end = Instant::now() + timeout;
    loop {
        if let Some(v) = cond() {
            return Some(v);
        }
        if Instant::now() > end {
            return None;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// A process whose stdout and stderr go to a file; SIGKILLed on drop.
struct Proc {
    child: Option<Child>,
    log: PathBuf,
}

impl Proc {
    fn start(mut cmd: Command, log: PathBuf) -> Proc {
        let out = std::fs::File::create(&log).unwrap();
        let child = cmd
            .stdin(Stdio::null())
            .stdout(out.try_clone().unwrap())
            .stderr(out)
            .spawn()
            .expect("start");
        Proc {
            child: Some(child),
            log,
        }
    }

    fn text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    fn exited(&mut self) -> Option<std::process::ExitStatus> {
        self.child.as_mut().unwrap().try_wait().unwrap()
    }

    /// SIGINT; waits up to 10 s; the exit code.
    fn stop(&mut self) -> Option<i32> {
        let mut c = self.child.take().unwrap();
        unsafe {
            libc::kill(c.id() as i32, libc::SIGINT);
        }
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            if let Some(s) = c.try_wait().unwrap() {
                return s.code();
            }
            if Instant::now() > deadline {
                let _ = c.kill();
                let _ = c.wait();
                return None;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// The watcher's events so far.
fn events(path: &Path) -> Vec<Value> {
    let Ok(f) = std::fs::File::open(path) else {
        return Vec::new();
    };
    BufReader::new(f)
        .lines()
        .map_while(Result::ok)
        .filter_map(|l| serde_json::from_str(&l).ok())
        .collect()
}

/// The pid launch gave `node` last (`started` or `respawned` line).
fn launch_pid(log: &str, node: &str) -> Option<i32> {
    log.lines()
        .rfind(|l| {
            l.starts_with(&format!("[launch] started {node} ("))
                || l.starts_with(&format!("[launch] respawned {node} ("))
        })
        .and_then(|l| l.split("pid ").nth(1))
        .and_then(|s| s.split_whitespace().next())
        .and_then(|s| s.parse().ok())
}

/// The first event on `topic` after wall time `after` (s), in `ev`.
fn first_after<'a>(ev: &'a [Value], topic: &str, after: f64) -> Option<&'a Value> {
    ev.iter()
        .find(|e| e["topic"] == topic && e["wall"].as_f64().unwrap() > after)
}

/// What the restarted node publishes that rclpy can read (haltere_sensing's
/// afferents are our own type: its output is seen through rate_decoding's
/// `/haltere/imu`, which decodes nothing without them).
fn output_topic(node: &str) -> &'static str {
    match node {
        "fly_plant" => "/fly/odom",
        "behaviour" => "/fly/cmd_vel",
        "flight_control" => "/fly/wrench",
        "haltere_sensing" | "rate_decoding" => "/haltere/imu",
        _ => unreachable!(),
    }
}

/// The free-run graph of `fly.yaml` with `respawn: true` on every node;
/// flight_control waits 2.5 s before its restart, so the plant's failsafe
/// holds the fly meanwhile.
fn respawning_graph(dir: &Path) -> PathBuf {
    let params = repo_root().join("launch_configs/params/fly.params.yaml");
    let mut y = format!("params_file: {}\nnodes:\n", params.display());
    for (name, scenario, delay) in [
        ("fly_plant", true, 0.2),
        ("haltere_sensing", false, 0.2),
        ("rate_decoding", false, 0.2),
        ("behaviour", true, 0.2),
        ("flight_control", false, 2.5),
    ] {
        y += &format!(
            "  - name: {name}\n    executable: {name}\n    scenario: {scenario}\n    respawn: true\n    \
             respawn_delay: {delay}\n    respawn_max_delay: {delay}\n"
        );
        if name == "behaviour" {
            y += "    args: [\"-p\", \"behaviour.olfactory_range_m:=100.0\"]\n";
        }
    }
    let file = dir.join("fly_respawn.yaml");
    std::fs::write(&file, y).unwrap();
    file
}

/// Kill -9 each node of the free-run graph in turn; see the module docs.
#[test]
fn each_node_killed_in_free_run_is_respawned_and_the_graph_recovers() {
    let domain = 60;
    let t0 = Instant::now();
    let dir = tmp("graph").parent().unwrap().to_path_buf();
    let ev_path = tmp("events.jsonl");
    let mut watch = Proc::start(
        python(
            80,
            "restart_watch.py",
            &[ev_path.to_str().unwrap(), "60"],
            domain,
        ),
        tmp("watch.log"),
    );
    let mut launch = {
        let mut cmd = Command::new(haltere_with_fly_nodes());
        cmd.arg("launch")
            .arg(respawning_graph(&dir))
            .args(["--domain-id", &domain.to_string()])
            .arg("--scenario")
            .arg(repo_root().join("tests/data/long_arena.yaml"));
        Proc::start(cmd, tmp("launch.log"))
    };
    // Flying: the behaviour node took off and the watcher sees the wrench.
    wait_for(Duration::from_secs(20), || {
        (launch.text().contains("take-off at")
            && first_after(&events(&ev_path), "/fly/wrench", 0.0).is_some())
        .then_some(())
    })
    .unwrap_or_else(|| panic!("the graph did not fly:\n{}", launch.text()));
    std::thread::sleep(Duration::from_millis(500));

    let mut report = Vec::new();
    let mut kills: Vec<(&str, f64)> = Vec::new();
    for node in [
        "behaviour",
        "flight_control",
        "haltere_sensing",
        "rate_decoding",
        "fly_plant",
    ] {
        let log = launch.text();
        let pid = launch_pid(&log, node).unwrap_or_else(|| panic!("no pid of {node}:\n{log}"));
        let restarts_before = log.matches(&format!("[launch] respawned {node} (")).count();
        let killed = wall();
        unsafe {
            libc::kill(pid, libc::SIGKILL);
        }
        kills.push((node, killed));
        let started = wait_for(Duration::from_secs(10), || {
            (launch
                .text()
                .matches(&format!("[launch] respawned {node} ("))
                .count()
                > restarts_before)
                .then(wall)
        })
        .unwrap_or_else(|| panic!("launch did not respawn {node}:\n{}", launch.text()));
        let topic = output_topic(node);
        // Output again within 3 s of the start. After the plant's restart
        // the wrench must be of the new time base (the controller reset).
        let resumed = wait_for(Duration::from_secs(3), || {
            let ev = events(&ev_path);
            let e = first_after(&ev, topic, started)?;
            if node == "fly_plant" {
                let w = ev.iter().find(|e| {
                    e["topic"] == "/fly/wrench"
                        && e["wall"].as_f64().unwrap() > started
                        && e["t_ns"].as_i64().unwrap() < 3_000_000_000
                })?;
                let i = ev.iter().find(|e| {
                    e["topic"] == "/haltere/imu"
                        && e["wall"].as_f64().unwrap() > started
                        && e["t_ns"].as_i64().unwrap() < 3_000_000_000
                })?;
                let (a, b, c) = (
                    e["wall"].as_f64().unwrap(),
                    w["wall"].as_f64().unwrap(),
                    i["wall"].as_f64().unwrap(),
                );
                return Some(a.max(b).max(c));
            }
            e["wall"].as_f64()
        });
        let Some(resumed) = resumed else {
            panic!(
                "{node}'s {topic} did not resume within 3 s of its restart:\n{}",
                launch.text()
            );
        };
        report.push(format!(
            "{node}: restarted {:.2} s after the kill, {topic} again {:.2} s after the start",
            started - killed,
            resumed - started
        ));
        if node == "flight_control" {
            check_failsafe(&events(&ev_path), killed, started, &launch.text());
        }
        if node == "fly_plant" {
            // Time started again at 0, and every other node reset.
            let ev = events(&ev_path);
            let odom = first_after(&ev, "/fly/odom", started).unwrap();
            assert!(
                odom["t_ns"].as_i64().unwrap() < 3_000_000_000,
                "the restarted plant's time: {odom}"
            );
            let log = launch.text();
            for other in [
                "haltere_sensing",
                "rate_decoding",
                "behaviour",
                "flight_control",
            ] {
                assert!(
                    log.lines().any(|l| l.starts_with(&format!("[{other}]"))
                        && l.contains("/clock jumped backwards")),
                    "{other} did not reset on the plant's restart:\n{log}"
                );
            }
        }
        // Settle before the next kill: every output flowing.
        wait_for(Duration::from_secs(5), || {
            let ev = events(&ev_path);
            let now = wall() - 0.2;
            ["/fly/odom", "/fly/cmd_vel", "/fly/wrench", "/haltere/imu"]
                .iter()
                .all(|t| first_after(&ev, t, now).is_some())
                .then_some(())
        })
        .unwrap_or_else(|| panic!("the graph did not settle after {node}:\n{}", launch.text()));
    }
    // The last kill's lease runs out after the graph settled: wait for it
    // (3 s lease + 0.6 s check period, with a margin) before stopping, so
    // that every kill can be seen to leave the graph.
    let _ = wait_for(Duration::from_secs(8), || {
        (lease_detections(&events(&ev_path), &kills).len() == kills.len()).then_some(())
    });
    // Every node is still up (launch stops the graph when one gives up).
    assert!(
        launch.exited().is_none(),
        "launch ended:\n{}",
        launch.text()
    );
    let code = launch.stop();
    let log = launch.text();
    assert_eq!(code, Some(0), "{log}");
    // The lease: the dead participants' publishers left the graph. The
    // counts come from Fast DDS (rclpy), which applies the lease the dead
    // RustDDS participant announced.
    let ev = events(&ev_path);
    let lease = lease_detections(&ev, &kills);
    for (node, s) in &lease {
        report.push(format!(
            "{node}: the dead publisher left the graph {s:.2} s after the kill"
        ));
    }
    // The lease is 3 s, checked every 0.6 s by RustDDS (Fast DDS has its own
    // check period); the watcher polls every 50 ms.
    assert_eq!(kills.len(), 5);
    assert_eq!(
        lease.iter().map(|(n, _)| n.as_str()).collect::<Vec<_>>(),
        kills.iter().map(|(n, _)| *n).collect::<Vec<_>>(),
        "a lease expiry for every kill"
    );
    for (node, s) in &lease {
        assert!(
            (2.5..6.0).contains(s),
            "{node}'s dead publisher left {s:.2} s after the kill (lease 3 s)"
        );
    }
    let _ = watch.stop();
    eprintln!(
        "restarts ({:.1} s):\n  {}",
        t0.elapsed().as_secs_f64(),
        report.join("\n  ")
    );
}

/// For each node killed at `kills[i].1` (wall s): when the publisher count
/// of its output topic first went down after the kill. SIGKILL leaves no
/// time for a goodbye, so the dead writer stays in the graph until its
/// participant's lease expires; the count then drops from 2 to 1 when the
/// restarted node was already matched (0.2 s respawn delays), or from 1 to
/// 0 when it was not yet (flight_control's 2.5 s delay plus its start-up
/// can outlast the lease). The count comes from Fast DDS (rclpy), which
/// applies the lease the dead RustDDS participant announced (3 s); RustDDS
/// peers apply the same. Returns (node, s from the kill).
fn lease_detections(ev: &[Value], kills: &[(&str, f64)]) -> Vec<(String, f64)> {
    let counts: Vec<(f64, &Value)> = ev
        .iter()
        .filter(|e| e["topic"] == "count")
        .map(|e| (e["wall"].as_f64().unwrap(), &e["counts"]))
        .collect();
    let mut out = Vec::new();
    for &(node, killed) in kills {
        // haltere_sensing's own writers: its afferents (/haltere/imu is
        // rate_decoding's).
        let topic = match node {
            "haltere_sensing" => "/haltere/right/afferents",
            _ => output_topic(node),
        };
        let count = |c: &Value| c[topic].as_i64();
        // The count when the kill happened: the live node's writer.
        let Some(mut prev) = counts
            .iter()
            .rev()
            .find(|(w, _)| *w <= killed)
            .and_then(|(_, c)| count(c))
        else {
            continue;
        };
        for (w, c) in counts.iter().filter(|(w, _)| *w > killed) {
            let Some(n) = count(c) else { continue };
            if n < prev {
                out.push((node.to_owned(), w - killed));
                break;
            }
            prev = n;
        }
    }
    out
}

/// The plant's failsafe while flight_control was gone (killed at `killed`,
/// restarted at `started`, wall s).
///
/// After `wrench_timeout_s` (0.5 s) without a wrench the plant applies the
/// hover wrench of `fly_plant::failsafe` (thrust m·(g + a_h)/cos θ along
/// the body's −z, levelling torque), which holds the altitude the fly had
/// when the failsafe began (at least 0.2 m). Its altitude loop is
/// critically damped at ω_h = 4 rad/s: an error decays as
/// e^(−ω_h t)(1 + ω_h t), to below 2 % after 1.5 s. So: no ground contact
/// anywhere in the failsafe, and, once it has held 1.5 s, the altitude is
/// within 5 cm of the hold altitude and the tilt below 5° (the attitude
/// loop, at 30 rad/s, settles long before).
fn check_failsafe(ev: &[Value], killed: f64, started: f64, log: &str) {
    let on = ev
        .iter()
        .find(|e| {
            e["topic"] == "/fly/state"
                && e["failsafe"] == "true"
                && e["wall"].as_f64().unwrap() > killed
        })
        .unwrap_or_else(|| panic!("/fly/state never said failsafe after the kill:\n{log}"));
    let on_wall = on["wall"].as_f64().unwrap();
    let quiet = on_wall - killed;
    assert!(
        (0.45..1.5).contains(&quiet),
        "failsafe {quiet:.2} s after the kill (wrench_timeout_s 0.5)"
    );
    assert!(
        log.contains(&format!("failsafe, {}", fly_plant::stage::FAILSAFE_WHAT)),
        "no failsafe log line:\n{log}"
    );
    let off = ev
        .iter()
        .find(|e| {
            e["topic"] == "/fly/state"
                && e["failsafe"] == "false"
                && e["wall"].as_f64().unwrap() > on_wall
        })
        .map(|e| e["wall"].as_f64().unwrap())
        .unwrap_or(f64::INFINITY);
    assert!(
        off > started,
        "failsafe off before flight_control came back"
    );
    let window: Vec<&Value> = ev
        .iter()
        .filter(|e| {
            let w = e["wall"].as_f64().unwrap();
            e["topic"] == "/fly/odom" && w >= on_wall && w < off.min(started)
        })
        .collect();
    assert!(
        window.len() > 20,
        "too few odometry samples in the failsafe"
    );
    let f = |e: &Value, k: &str| e[k].as_f64().unwrap();
    let t_ns = |e: &Value| e["t_ns"].as_i64().unwrap();
    let (z_on, t_on) = (f(window[0], "z"), t_ns(window[0]));
    let hold = fly_plant::failsafe::hold_altitude(z_on);
    let lowest = window
        .iter()
        .map(|e| f(e, "z"))
        .fold(f64::INFINITY, f64::min);
    assert!(
        lowest > 0.0,
        "the fly hit the ground in its failsafe (lowest {lowest:.4} m)"
    );
    let settled: Vec<&&Value> = window
        .iter()
        .filter(|e| (t_ns(e) - t_on) as f64 * 1e-9 >= 1.5)
        .collect();
    assert!(
        !settled.is_empty(),
        "the failsafe held less than 1.5 s of sim time"
    );
    for e in &settled {
        let (z, tilt) = (f(e, "z"), f(e, "tilt"));
        assert!(
            (z - hold).abs() < 0.05 && tilt < 5f64.to_radians(),
            "failsafe at +{:.2} s: altitude {z:.4} m (hold {hold:.4} m), tilt {:.2}°",
            (t_ns(e) - t_on) as f64 * 1e-9,
            tilt.to_degrees()
        );
    }
    let span = (t_ns(window.last().unwrap()) - t_on) as f64 * 1e-9;
    eprintln!(
        "failsafe: on {quiet:.2} s after the kill, {span:.2} s held, lowest {lowest:.3} m, \
         hold altitude {hold:.3} m"
    );
}

/// The five nodes in lockstep as plain processes (no launcher that would
/// stop the others): kill -9 behaviour mid-flight; the plant stops after its
/// 1 s step time-out with exit code 3 naming /fly/wrench, flight_control
/// names /fly/nav_command, nothing hangs.
#[test]
fn a_node_killed_in_lockstep_stops_the_plant_after_its_step_timeout() {
    let domain = 61;
    haltere_with_fly_nodes();
    let bin = haltere_system_tests::profile_dir();
    let params = repo_root().join("launch_configs/params/fly.params.yaml");
    let scenario = repo_root().join("tests/data/open_arena.yaml");
    let mut procs = Vec::new();
    for (name, extra) in [
        (
            "fly_plant",
            vec!["-p", "mode:=lockstep", "-p", "lockstep.step_timeout_s:=1.0"],
        ),
        ("haltere_sensing", vec!["-p", "lockstep:=true"]),
        ("rate_decoding", vec!["-p", "lockstep:=true"]),
        ("behaviour", vec!["-p", "lockstep:=true"]),
        ("flight_control", vec!["-p", "lockstep:=true"]),
    ] {
        let mut cmd = Command::new(bin.join(name));
        cmd.arg("--ros-args")
            .arg("--params-file")
            .arg(&params)
            .args(extra)
            .env("ROS_DOMAIN_ID", domain.to_string());
        if matches!(name, "fly_plant" | "behaviour") {
            cmd.args(["-p", &format!("scenario_file:={}", scenario.display())]);
        }
        procs.push((name, Proc::start(cmd, tmp(&format!("lockstep_{name}.log")))));
    }
    let plant_log = |p: &Vec<(&str, Proc)>| p[0].1.text();
    // Mid-flight: the plant flies and sim time passed 0.3 s.
    wait_for(Duration::from_secs(60), || {
        plant_log(&procs)
            .contains("lockstep: first wrench")
            .then_some(())
    })
    .unwrap_or_else(|| panic!("lockstep did not start:\n{}", plant_log(&procs)));
    std::thread::sleep(Duration::from_millis(700));
    let pid = procs[3].1.child.as_ref().unwrap().id() as i32;
    let killed = Instant::now();
    unsafe {
        libc::kill(pid, libc::SIGKILL);
    }
    let status = wait_for(Duration::from_secs(15), || procs[0].1.exited())
        .unwrap_or_else(|| panic!("the plant hangs:\n{}", plant_log(&procs)));
    let after = killed.elapsed().as_secs_f64();
    let log = plant_log(&procs);
    assert_eq!(status.code(), Some(3), "{log}");
    assert!(
        log.contains("lockstep: no /fly/wrench stamped") && log.contains("step_timeout_s"),
        "{log}"
    );
    assert!(
        (1.0..6.0).contains(&after),
        "the plant stopped {after:.2} s after the kill (step_timeout_s 1)"
    );
    // flight_control says what it waits for (after 1 s without a step).
    let fc = &procs[4].1;
    wait_for(Duration::from_secs(5), || {
        fc.text()
            .contains("waiting for /fly/nav_command")
            .then_some(())
    })
    .unwrap_or_else(|| {
        panic!(
            "flight_control did not name its silent input:\n{}",
            fc.text()
        )
    });
    for (_, p) in procs.iter_mut().skip(1) {
        if p.child.is_some() && p.exited().is_none() {
            p.stop();
        }
    }
    eprintln!("lockstep kill: the plant exited 3 after {after:.2} s");
}
