//! The fly graph in free-run (`haltere launch`) with real rclpy peers:
//! steered by a plain Twist, watched by viewers, a node swapped for an
//! rclpy stand-in, bad input on the new subscriptions. Each test has its own
//! ROS_DOMAIN_ID (190–194 belong to this file). The arena is
//! `tests/data/open_arena.yaml` (no cylinders), so nothing ends the flights.
//!
//! Needs the venv: `scripts/setup_python.sh`.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use haltere_system_tests::{haltere_with_fly_nodes, python, repo_root};
use serde_json::Value;

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("haltere_fly_teleop_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    let _ = std::fs::remove_dir_all(&p);
    p
}

fn read_json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap())
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// A running `haltere launch` (its output in a file); SIGKILLed on drop,
/// which takes its nodes with it (PR_SET_PDEATHSIG).
struct Launch {
    child: Option<Child>,
    log: PathBuf,
}

impl Launch {
    fn start(file: &Path, domain: u16, log: PathBuf) -> Launch {
        let scenario = repo_root().join("tests/data/open_arena.yaml");
        let out = std::fs::File::create(&log).unwrap();
        let child = Command::new(haltere_with_fly_nodes())
            .arg("launch")
            .arg(file)
            .args(["--domain-id", &domain.to_string()])
            .arg("--scenario")
            .arg(&scenario)
            .stdin(Stdio::null())
            .stdout(out.try_clone().unwrap())
            .stderr(out)
            .spawn()
            .expect("start haltere launch");
        Launch {
            child: Some(child),
            log,
        }
    }

    fn text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    /// Whether every node is still running (launch exits when one stops).
    fn alive(&mut self) -> bool {
        let c = self.child.as_mut().unwrap();
        c.try_wait().unwrap().is_none()
    }

    /// SIGINT; waits up to 10 s; returns the exit code and the output.
    fn stop(&mut self) -> (Option<i32>, String) {
        let mut c = self.child.take().unwrap();
        unsafe {
            libc::kill(c.id() as i32, libc::SIGINT);
        }
        let deadline = Instant::now() + Duration::from_secs(10);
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
        (code, self.text())
    }
}

impl Drop for Launch {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Runs `tests/py/fly_teleop.py MODE OUT ARGS` on `domain`; its output.
fn peer(mode: &str, out: &Path, args: &[&str], domain: u16) -> Value {
    let o = python(
        90,
        "fly_teleop.py",
        &[&[mode, out.to_str().unwrap()][..], args].concat(),
        domain,
    )
    .stdin(Stdio::null())
    .output()
    .unwrap();
    assert!(
        o.status.success(),
        "fly_teleop.py {mode} failed:\n{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    read_json(out)
}

/// The odometry samples of one phase: (stamp ns, ENU position, ENU yaw).
fn phase(v: &Value, name: &str) -> Vec<(i64, [f64; 3], f64)> {
    v["odom"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|o| o["phase"] == name)
        .map(|o| {
            let p: Vec<f64> = o["enu"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect();
            (
                o["t_ns"].as_i64().unwrap(),
                [p[0], p[1], p[2]],
                o["yaw_enu"].as_f64().unwrap(),
            )
        })
        .collect()
}

/// The yaw change along `samples`, unwrapped, rad.
fn yaw_change(samples: &[(i64, [f64; 3], f64)]) -> f64 {
    let mut total = 0.0;
    for w in samples.windows(2) {
        let mut d = w[1].2 - w[0].2;
        while d > std::f64::consts::PI {
            d -= 2.0 * std::f64::consts::PI;
        }
        while d < -std::f64::consts::PI {
            d += 2.0 * std::f64::consts::PI;
        }
        total += d;
    }
    total
}

/// `haltere record` of `topics` into `dir` on `domain`, until SIGINT.
fn recorder(dir: &Path, topics: &[&str], domain: u16) -> Child {
    Command::new(haltere_with_fly_nodes())
        .arg("record")
        .arg("-o")
        .arg(dir)
        .args(topics)
        .args(["--domain-id", &domain.to_string()])
        .stdin(Stdio::null())
        .spawn()
        .expect("start haltere record")
}

/// With `fly_teleop.yaml` (no behaviour node) an rclpy script's plain
/// Twist flies the fly forward (north, ENU +y) and up, then a left turn raises its
/// ENU yaw; rclpy gets `/arena/markers` (transient-local) and `/clock` with
/// their types, and `/tf` recorded by `haltere record` reads back with
/// `rosbags` as odom → base_link, stamped in sim time.
#[test]
fn a_plain_twist_from_rclpy_steers_the_fly_and_viewers_get_markers_clock_and_tf() {
    let domain = 190;
    let bag = tmp("tf_bag");
    let mut rec = recorder(&bag, &["/tf"], domain);
    let mut graph = Launch::start(
        &repo_root().join("launch_configs/fly_teleop.yaml"),
        domain,
        tmp("teleop.log"),
    );
    let out = tmp("teleop.json");
    let v = peer("teleop", &out, &["2.0", "2.5"], domain);
    assert!(graph.alive(), "a node stopped:\n{}", graph.text());
    unsafe {
        libc::kill(rec.id() as i32, libc::SIGINT);
    }
    let rec_status = rec.wait().unwrap();
    let (code, log) = graph.stop();
    assert_eq!(code, Some(0), "haltere launch did not stop cleanly:\n{log}");
    assert!(rec_status.success(), "haltere record failed");

    let fwd = phase(&v, "forward");
    let turn = phase(&v, "turn");
    assert!(
        fwd.len() > 100 && turn.len() > 100,
        "too few odometry samples"
    );
    let (a, b) = (fwd.first().unwrap(), fwd.last().unwrap());
    let north = b.1[1] - a.1[1];
    assert!(
        north > 0.2,
        "forward: the fly moved {north:.3} m north (ENU y)\n{log}"
    );
    assert!(
        b.1[2] > 0.05,
        "forward: the fly did not take off (altitude {:.3} m)",
        b.1[2]
    );
    assert!(b.0 > a.0, "odometry stamps do not advance");
    let dyaw = yaw_change(&turn);
    assert!(
        dyaw > 0.3,
        "left turn: ENU yaw changed by {dyaw:.3} rad\n{log}"
    );
    eprintln!(
        "teleop: {north:.2} m forward in {:.1} s, then {:.2} rad of left turn in {:.1} s",
        (b.0 - a.0) as f64 * 1e-9,
        dyaw,
        (turn.last().unwrap().0 - turn[0].0) as f64 * 1e-9
    );

    // DELETEALL, the target and the arena box (no cylinders here).
    assert_eq!(v["markers"], 3, "{v:#}");
    assert_eq!(
        v["marker_namespaces"],
        serde_json::json!(["", "arena", "target"])
    );
    assert!(v["marker_type"].as_str().unwrap().ends_with("MarkerArray"));
    assert!(
        v["clock_count"].as_u64().unwrap() > 100,
        "{}",
        v["clock_count"]
    );
    assert!(v["clock_type"].as_str().unwrap().ends_with("Clock"));

    let json = bag.with_extension("json");
    let o = python(
        60,
        "bag_tool.py",
        &["read", bag.to_str().unwrap(), json.to_str().unwrap()],
        domain,
    )
    .output()
    .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let b = read_json(&json);
    assert_eq!(b["topics"]["/tf"]["type"], "tf2_msgs/msg/TFMessage");
    let tf = b["messages"]["/tf"].as_array().unwrap();
    assert!(tf.len() > 100, "{} /tf messages", tf.len());
    let mut last = -1i64;
    for m in tf {
        let t = &m["transforms"][0];
        assert_eq!(t["header"]["frame_id"], "odom");
        assert_eq!(t["child_frame_id"], "base_link");
        let s = &t["header"]["stamp"];
        let ns = s["sec"].as_i64().unwrap() * 1_000_000_000 + s["nanosec"].as_i64().unwrap();
        assert!(ns >= last, "/tf stamps go backwards");
        last = ns;
    }
    // Sim time: the last transform is no later than the flight so far.
    let odom_last = turn.last().unwrap().0;
    assert!(
        last > 0 && last <= odom_last + 2_000_000_000,
        "{last} vs {odom_last}"
    );
}

/// flight_control replaced by an rclpy stand-in that answers every
/// odometry with an upward force of 1.05 m·g: the fly climbs. (The plant's
/// failsafe, the resting wrench, would only hold it.)
#[test]
fn an_rclpy_controller_in_place_of_flight_control_makes_the_fly_climb() {
    let domain = 191;
    let dir = tmp("swap");
    std::fs::create_dir_all(&dir).unwrap();
    let params = repo_root().join("launch_configs/params/fly.params.yaml");
    let file = dir.join("fly_no_control.yaml");
    std::fs::write(
        &file,
        format!(
            "params_file: {}\nnodes:\n  - name: fly_plant\n    executable: fly_plant\n    scenario: true\n  \
             - name: haltere_sensing\n    executable: haltere_sensing\n  \
             - name: rate_decoding\n    executable: rate_decoding\n",
            params.display()
        ),
    )
    .unwrap();
    let mut graph = Launch::start(&file, domain, dir.join("launch.log"));
    let mass = fly_plant::Species::calliphora_vicina().mass_kg;
    let force = 1.05 * mass * fly_plant::STANDARD_GRAVITY;
    let out = dir.join("climb.json");
    let v = peer("climb", &out, &[&force.to_string(), "2.5"], domain);
    assert!(graph.alive(), "a node stopped:\n{}", graph.text());
    let (code, log) = graph.stop();
    assert_eq!(code, Some(0), "{log}");
    let c = phase(&v, "climb");
    assert!(c.len() > 100, "too few odometry samples");
    let (z0, z1) = (c[0].1[2], c.last().unwrap().1[2]);
    assert!(z1 - z0 > 0.2, "the fly rose {:.3} m\n{log}", z1 - z0);
    let half = c[c.len() / 2].1[2];
    assert!(
        half > z0 && z1 > half,
        "not a climb: {z0:.3}, {half:.3}, {z1:.3} m"
    );
    eprintln!(
        "swap: climbed {:.2} m in {:.1} s",
        z1 - z0,
        (c.last().unwrap().0 - c[0].0) as f64 * 1e-9
    );
}

/// Bad input on the new subscriptions while a teleoperated fly flies: a
/// NaN Twist (flight_control), a NaN wrench (fly_plant), an odometry
/// stamped 1 s back (flight_control) and an Imu stamped 1 s back
/// (haltere_sensing) are each rejected with a log line, and the flight goes
/// on: odometry keeps coming, the fly keeps flying forward, no node stops.
#[test]
fn bad_input_on_each_new_subscription_is_rejected_and_the_flight_goes_on() {
    let domain = 192;
    let mut graph = Launch::start(
        &repo_root().join("launch_configs/fly_teleop.yaml"),
        domain,
        tmp("bad.log"),
    );
    let out = tmp("bad.json");
    let v = peer("bad", &out, &[], domain);
    assert!(graph.alive(), "a node stopped:\n{}", graph.text());
    let (code, log) = graph.stop();
    assert_eq!(code, Some(0), "{log}");
    for (node, needle) in [
        ("flight_control", "Twist on /fly/cmd_vel rejected"),
        ("fly_plant", "rejected"),
        ("flight_control", "odometry on /fly/odom rejected"),
        ("haltere_sensing", "Imu rejected"),
    ] {
        assert!(
            log.lines()
                .any(|l| l.starts_with(&format!("[{node}]")) && l.contains(needle)),
            "no [{node}] line with {needle:?}:\n{log}"
        );
    }
    // The flight went on, forward, after the last bad input.
    let after = phase(&v, "old_stamps");
    let sent = v["sent"]["old_stamps"].as_i64().unwrap();
    let after: Vec<_> = after.into_iter().filter(|s| s.0 > sent).collect();
    assert!(after.len() > 100, "odometry stopped after the bad input");
    let (a, b) = (after[0], *after.last().unwrap());
    assert!(
        b.1[1] - a.1[1] > 0.1,
        "the fly stopped flying forward: {a:?} → {b:?}"
    );
    assert!(b.1[2] > 0.05, "the fly came down: {b:?}");
    // The plant may hold its failsafe until the controller's first wrench;
    // it must not fall back to it later.
    let on = log.matches("failsafe, holding").count();
    let off = log.matches("failsafe off").count();
    assert!(
        on <= 1 && off >= on,
        "the plant fell back to its failsafe:\n{log}"
    );
}
