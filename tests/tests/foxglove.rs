//! `haltere launch FILE --foxglove PORT` against Foxglove's own client
//! libraries (Node.js: `@foxglove/ws-protocol`, `@foxglove/rosmsg`,
//! `@foxglove/rosmsg2-serialization`; `tests/foxglove_client/`). Each test
//! has its own ROS_DOMAIN_ID (230–232 belong to this file).
//!
//! Needs Node.js ≥ 20 and the client's packages: `scripts/setup_node.sh`.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use haltere_msgs::Odometry;
use haltere_system_tests::{haltere_with_fly_nodes, repo_root};
use serde_json::Value;

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("haltere_foxglove_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    let _ = std::fs::remove_dir_all(&p);
    p
}

/// The client script, with its packages installed (panics naming the setup
/// script otherwise, so the test fails rather than skips).
fn client_script() -> PathBuf {
    let dir = repo_root().join("tests/foxglove_client");
    assert!(
        dir.join("node_modules/@foxglove/ws-protocol").is_dir(),
        "the Foxglove client's npm packages are missing ({} has no node_modules).\n\
         Install them with:  scripts/setup_node.sh   (from the repository root)",
        dir.display()
    );
    dir.join("client.mjs")
}

/// SIGINT, then wait up to 10 s (SIGKILL after); the exit code.
fn interrupt(c: &mut Child) -> Option<i32> {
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

/// Kills the child on drop (a failed assertion must not leave a graph).
struct Killed(Option<Child>);

impl Drop for Killed {
    fn drop(&mut self) {
        if let Some(mut c) = self.0.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// The `ws://` address `haltere launch` prints once its Foxglove server
/// listens, read from its log; panics with the log after `timeout`.
fn served_url(log: &Path, timeout: Duration) -> String {
    let deadline = Instant::now() + timeout;
    loop {
        let text = std::fs::read_to_string(log).unwrap_or_default();
        if let Some(url) = text
            .lines()
            .find(|l| l.starts_with("[launch] foxglove: serving"))
            .and_then(|l| l.split_whitespace().find(|w| w.starts_with("ws://")))
        {
            return url.to_owned();
        }
        assert!(
            Instant::now() < deadline,
            "haltere launch printed no ws:// address:\n{text}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn stamp_ns(v: &Value) -> i64 {
    v["sec"].as_i64().unwrap() * 1_000_000_000 + v["nanosec"].as_i64().unwrap()
}

fn xyz(v: &Value) -> [f64; 3] {
    ["x", "y", "z"].map(|k| v[k].as_f64().unwrap())
}

/// `v` (body frame) rotated into the world frame by the unit quaternion
/// `q` = (x, y, z, w), body → world (nav_msgs/Odometry's convention).
fn rotate(q: &Value, v: [f64; 3]) -> [f64; 3] {
    let [x, y, z] = xyz(q);
    let w = q["w"].as_f64().unwrap();
    // v + 2w (u × v) + 2 u × (u × v), u = (x, y, z).
    let t = [
        2.0 * (y * v[2] - z * v[1]),
        2.0 * (z * v[0] - x * v[2]),
        2.0 * (x * v[1] - y * v[0]),
    ];
    [
        v[0] + w * t[0] + (y * t[2] - z * t[1]),
        v[1] + w * t[1] + (z * t[0] - x * t[2]),
        v[2] + w * t[2] + (x * t[1] - y * t[0]),
    ]
}

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// The fly graph (`launch_configs/fly.yaml`, arena of seed 1) with
/// `--foxglove 0` while `haltere record` stores `/fly/odom`; Foxglove's
/// client subscribes to `/fly/odom` and `/arena/markers` and decodes them
/// from the advertised `ros2msg` schemas. Checked:
/// * the channels are `cdr` + `ros2msg` of the right types, and the issue's
///   viewer topics are all advertised;
/// * the markers: a DELETEALL, one cylinder per obstacle of the arena, the
///   target and the box;
/// * the odometry: stamps increasing, log times the sim time (the header
///   stamps), every decoded sample equal field for
///   field to the one the recorder got over DDS, and the fly moving as its
///   own twist says: the finite-difference velocity of the decoded
///   positions equals the body-frame twist rotated by the decoded attitude.
#[test]
fn foxglove_client_decodes_the_live_odometry_and_markers_of_a_flight() {
    let domain = 230;
    let script = client_script();
    let bag = tmp("odom_bag");
    let mut rec = Killed(Some(
        Command::new(haltere_with_fly_nodes())
            .args(["record", "-o"])
            .arg(&bag)
            .args(["/fly/odom", "--domain-id", &domain.to_string()])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("start haltere record"),
    ));
    let log = tmp("launch.log");
    let out = std::fs::File::create(&log).unwrap();
    let mut graph = Killed(Some(
        Command::new(haltere_with_fly_nodes())
            .arg("launch")
            .arg(repo_root().join("launch_configs/fly.yaml"))
            .args(["--domain-id", &domain.to_string(), "--seed", "1"])
            .args(["--foxglove", "0"])
            .stdin(Stdio::null())
            .stdout(out.try_clone().unwrap())
            .stderr(out)
            .spawn()
            .expect("start haltere launch"),
    ));
    let url = served_url(&log, Duration::from_secs(20));
    assert!(
        url.starts_with("ws://127.0.0.1:"),
        "{url}: not on localhost"
    );

    let client: Output = Command::new("timeout")
        .args(["-k", "5", "60", "node"])
        .arg(&script)
        .args([&url, "3", "/fly/odom", "/arena/markers"])
        .stdin(Stdio::null())
        .output()
        .expect("run node (Node.js >= 20 must be on PATH)");
    let log_text = || std::fs::read_to_string(&log).unwrap_or_default();
    assert!(
        client.status.success(),
        "the Foxglove client failed: {}\nlaunch:\n{}",
        String::from_utf8_lossy(&client.stderr),
        log_text()
    );
    let code = interrupt(graph.0.as_mut().unwrap());
    graph.0 = None;
    assert_eq!(
        code,
        Some(0),
        "haltere launch did not stop cleanly:\n{}",
        log_text()
    );
    assert_eq!(
        interrupt(rec.0.as_mut().unwrap()),
        Some(0),
        "haltere record failed"
    );
    rec.0 = None;
    let v: Value = serde_json::from_slice(&client.stdout).expect("the client's JSON");

    // The handshake and the channels.
    assert_eq!(v["subprotocol"], "foxglove.sdk.v1");
    assert!(
        v["serverInfo"]["capabilities"]
            .as_array()
            .unwrap()
            .contains(&Value::from("time")),
        "{}",
        v["serverInfo"]
    );
    for (topic, ty) in [
        ("/tf", "tf2_msgs/msg/TFMessage"),
        ("/arena/markers", "visualization_msgs/msg/MarkerArray"),
        ("/fly/odom", "nav_msgs/msg/Odometry"),
        ("/fly/imu/truth", "sensor_msgs/msg/Imu"),
        ("/haltere/imu", "sensor_msgs/msg/Imu"),
        ("/fly/state", "diagnostic_msgs/msg/DiagnosticStatus"),
        ("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray"),
    ] {
        let ch = &v["channels"][topic];
        assert_eq!(ch["encoding"], "cdr", "{topic}: {ch}");
        assert_eq!(ch["schemaEncoding"], "ros2msg", "{topic}: {ch}");
        assert_eq!(ch["schemaName"], ty, "{topic}: {ch}");
    }

    // The markers of the arena of seed 1 (the plant's `arena_markers`).
    let scenario = behaviour::Scenario::random(1, &behaviour::GeneratorParams::default());
    let n_obstacles = scenario.obstacles.len();
    assert!(n_obstacles > 0);
    let arrays = v["messages"]["/arena/markers"].as_array().unwrap();
    assert!(!arrays.is_empty(), "no /arena/markers message");
    for a in arrays {
        let markers = a["msg"]["markers"].as_array().unwrap();
        assert_eq!(markers.len(), n_obstacles + 3, "{a}");
        let count = |ns: &str| markers.iter().filter(|m| m["ns"] == ns).count();
        assert_eq!(markers[0]["action"], 3, "the first marker is a DELETEALL");
        assert_eq!(count("obstacles"), n_obstacles);
        assert_eq!(count("target"), 1);
        assert_eq!(count("arena"), 1);
        // Cylinder radius (scale x is the diameter) and height of the arena.
        let mut radii: Vec<f64> = markers
            .iter()
            .filter(|m| m["ns"] == "obstacles")
            .map(|m| m["scale"]["x"].as_f64().unwrap() / 2.0)
            .collect();
        let mut want: Vec<f64> = scenario.obstacles.iter().map(|c| c.radius_m).collect();
        radii.sort_by(f64::total_cmp);
        want.sort_by(f64::total_cmp);
        assert_eq!(radii.len(), want.len());
        for (r, w) in radii.iter().zip(&want) {
            assert!((r - w).abs() <= 1e-12, "radius {r} vs {w}");
        }
    }

    // The odometry.
    let odom = v["messages"]["/fly/odom"].as_array().unwrap();
    assert!(odom.len() >= 500, "{} odometry messages in 3 s", odom.len());
    let mut last = i64::MIN;
    for o in odom {
        let m = &o["msg"];
        assert_eq!(m["frame_id"], "odom");
        assert_eq!(m["child_frame_id"], "base_link");
        let t = stamp_ns(&m["stamp"]);
        assert!(t > last, "stamps not increasing: {t} after {last}");
        last = t;
        // Log time = the sim time of the sample, its header stamp.
        assert_eq!(o["logTime"].as_i64(), Some(t), "log time is not the stamp");
    }

    // Equal to what the recorder got over DDS, at the same stamps.
    let recorded = haltere_bag::read_bag(&bag).expect("the reference bag");
    let by_stamp: std::collections::HashMap<i64, Odometry> = recorded
        .messages
        .iter()
        .map(|m| {
            let o: Odometry = haltere_bag::cdr::from_cdr(&m.data).unwrap();
            (o.header.stamp.as_nanos(), o)
        })
        .collect();
    assert!(
        by_stamp.len() >= 500,
        "{} recorded odometry messages",
        by_stamp.len()
    );
    let mut matched = 0;
    for o in odom {
        let m = &o["msg"];
        let Some(r) = by_stamp.get(&stamp_ns(&m["stamp"])) else {
            continue;
        };
        matched += 1;
        let p = &r.pose.pose;
        let tw = &r.twist.twist;
        let q = &m["orientation"];
        let decoded = [
            xyz(&m["position"]),
            xyz(q),
            xyz(&m["linear"]),
            xyz(&m["angular"]),
        ]
        .concat()
        .into_iter()
        .chain([q["w"].as_f64().unwrap()]);
        let sent = [
            p.position.x,
            p.position.y,
            p.position.z,
            p.orientation.x,
            p.orientation.y,
            p.orientation.z,
            tw.linear.x,
            tw.linear.y,
            tw.linear.z,
            tw.angular.x,
            tw.angular.y,
            tw.angular.z,
            p.orientation.w,
        ];
        let mut n = 0;
        for (d, s) in decoded.zip(sent) {
            // Node prints the shortest round-trip decimal; serde_json
            // (without float_roundtrip) may read it back 1 ulp off.
            assert!(
                (d - s).abs() <= 2.0 * f64::EPSILON * s.abs(),
                "decoded {d} vs sent {s} at {}",
                m["stamp"]
            );
            n += 1;
        }
        assert_eq!(n, 13);
    }
    // Best-effort delivery may drop a few samples on either side.
    assert!(
        matched * 10 >= odom.len() * 9,
        "only {matched} of {} decoded samples are in the recorded bag",
        odom.len()
    );

    // The motion: dp/dt over consecutive samples ≤ 20 ms apart against the
    // mean of the two twists in the world frame (second-order accurate:
    // the error is O(a'·dt²), far below the tolerance at 1 kHz).
    let mut pairs = 0;
    let mut speed_max: f64 = 0.0;
    for w in odom.windows(2) {
        let (a, b) = (&w[0]["msg"], &w[1]["msg"]);
        let dt = (stamp_ns(&b["stamp"]) - stamp_ns(&a["stamp"])) as f64 * 1e-9;
        if dt > 0.02 {
            continue;
        }
        let (pa, pb) = (xyz(&a["position"]), xyz(&b["position"]));
        let fd = [0, 1, 2].map(|i| (pb[i] - pa[i]) / dt);
        let (va, vb) = (
            rotate(&a["orientation"], xyz(&a["linear"])),
            rotate(&b["orientation"], xyz(&b["linear"])),
        );
        let v_mean = [0, 1, 2].map(|i| 0.5 * (va[i] + vb[i]));
        let err = norm([0, 1, 2].map(|i| fd[i] - v_mean[i]));
        assert!(
            err <= 1e-3 * norm(v_mean) + 1e-3,
            "dp/dt {fd:?} vs rotated twist {v_mean:?} at {}",
            a["stamp"]
        );
        speed_max = speed_max.max(norm(v_mean));
        pairs += 1;
    }
    assert!(
        pairs * 2 >= odom.len(),
        "{pairs} usable pairs of {}",
        odom.len()
    );
    assert!(
        speed_max > 0.5,
        "the fly hardly moves: {speed_max} m/s at most"
    );
}

/// A port already in use stops `haltere launch --foxglove` before any node
/// starts, with an error naming the port (exit 2).
#[test]
fn a_foxglove_port_in_use_is_an_error_naming_it() {
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = taken.local_addr().unwrap().port();
    let o = Command::new(haltere_with_fly_nodes())
        .arg("launch")
        .arg(repo_root().join("launch_configs/fly.yaml"))
        .args(["--domain-id", "231", "--foxglove", &port.to_string()])
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains(&format!("port {port} is already in use")),
        "{err}"
    );
    assert!(!err.contains("[launch] started"), "a node started:\n{err}");
    drop(taken);
}

/// A topic whose type (so its schema) is unknown, or a type without a
/// schema, is refused at start-up, naming it (exit 2).
#[test]
fn a_foxglove_topic_of_unknown_schema_is_an_error_naming_it() {
    for (arg, named) in [
        ("/my/topic", "/my/topic: unknown type"),
        (
            "/x:foo_msgs/msg/Bar",
            "unsupported type \"foo_msgs/msg/Bar\"",
        ),
    ] {
        let o = Command::new(haltere_with_fly_nodes())
            .arg("launch")
            .arg(repo_root().join("launch_configs/fly.yaml"))
            .args(["--domain-id", "232", "--foxglove", "0"])
            .args(["--foxglove-topic", "/fly/odom", "--foxglove-topic", arg])
            .stdin(Stdio::null())
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{arg}: {err}");
        assert!(err.contains(named), "{arg}: {err}");
        assert!(err.contains("schema"), "{arg}: {err}");
        assert!(
            !err.contains("[launch] started"),
            "{arg}: a node started:\n{err}"
        );
    }
}
