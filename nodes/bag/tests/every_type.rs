//! One message of every recordable type, written with the DDS-free
//! [`BagWriter`] on its default topic, reads back equal: with
//! [`read_bag`] and our CDR decoder, with `rosbags` (its typestore built only
//! from the bag's ros2msg schemas) and with Foxglove's `mcap` +
//! `mcap-ros2-support` (which parses the schemas itself).
//!
//! Needs the venv: `scripts/setup_python.sh`.

use std::path::{Path, PathBuf};
use std::process::Command;

use haltere_bag::cdr::{from_cdr, to_cdr};
use haltere_bag::metadata::Qos;
use haltere_bag::record::{offered_qos, GRAPH_TOPICS};
use haltere_bag::{read_bag, BagWriter, MsgType};
use haltere_msgs::{
    Clock, ColorRGBA, ControlDebug, DiagnosticArray, DiagnosticStatus, HaltereAfferents,
    HaltereRateCycle, HaltereState, Header, Imu, LockstepProgress, Marker, MarkerArray, NavCommand,
    Odometry, Point, Quaternion, TFMessage, Time, TransformStamped, Twist, TwistStamped, Vector3,
    WrenchStamped,
};
use serde::{de::DeserializeOwned, Serialize};
use serde_json::Value;

fn stamp(k: u32) -> Time {
    Time {
        sec: 100 + k as i32,
        nanosec: 250_000_000 + k,
    }
}

fn v(x: f64, y: f64, z: f64) -> Vector3 {
    Vector3 { x, y, z }
}

fn p(x: f64, y: f64, z: f64) -> Point {
    Point { x, y, z }
}

/// Covariances with distinct entries.
fn cov<const N: usize>(k: f64) -> [f64; N] {
    std::array::from_fn(|i| k + 0.5 * i as f64)
}

/// One value of the mirror of `t`, with every field set to something
/// recognisable (floats exact in binary, so JSON compares exactly).
fn sample(t: MsgType) -> Value {
    fn j<T: Serialize>(v: T) -> Value {
        serde_json::to_value(v).unwrap()
    }
    let h = |k: u32, frame: &str| Header::new(stamp(k), frame);
    match t {
        MsgType::Imu => j(Imu {
            header: h(1, "base_link"),
            orientation: Quaternion {
                x: 0.5,
                y: -0.5,
                z: 0.5,
                w: 0.5,
            },
            orientation_covariance: cov(0.25),
            angular_velocity: v(1.5, -2.25, 3.125),
            angular_velocity_covariance: cov(1.0),
            linear_acceleration: v(-0.5, 0.75, 9.8125),
            linear_acceleration_covariance: cov(-1.0),
        }),
        MsgType::HaltereAfferents => j(HaltereAfferents {
            header: h(2, "haltere_left"),
            side: "left".into(),
            stroke_cycle: 17,
            dt: 5e-5,
            num_sensilla: 110,
            beat_freq_hz: 200.0,
            settings_hash: 0x8000_0000_0000_0001,
            spike_counts: vec![0, 3, 65_535],
            stroke_phase: vec![0.0, 0.5, 6.25],
            theta: vec![0.001, -0.002, 0.0],
            theta_dot: vec![1.5, -1.0, 0.25],
            linear_acceleration: v(0.0, 0.125, 9.75),
            linear_acceleration_covariance: cov(0.0),
            input_stamp: stamp(3),
        }),
        MsgType::HaltereState => j(HaltereState {
            header: h(3, "haltere_right"),
            side: "right".into(),
            gamma: 1.25,
            theta: -0.0625,
            theta_dot: 3.5,
            omega1: 0.5,
            omega2: -1.5,
            omega3: 2.5,
        }),
        MsgType::Clock => j(Clock { clock: stamp(4) }),
        MsgType::WrenchStamped => j(WrenchStamped {
            header: h(5, "base_link"),
            wrench: haltere_msgs::Wrench {
                force: v(1e-5, -2e-5, 1.25e-4),
                torque: v(-3.5e-9, 4.25e-9, 0.0),
            },
        }),
        MsgType::TwistStamped => j(TwistStamped {
            header: h(6, "base_link"),
            twist: Twist {
                linear: v(0.25, 0.0, -0.5),
                angular: v(0.0, 0.0, 1.75),
            },
        }),
        MsgType::Odometry => {
            let mut o = Odometry {
                header: h(7, "odom"),
                child_frame_id: "base_link".into(),
                ..Odometry::default()
            };
            o.pose.pose.position = p(1.0, -2.0, 0.5);
            o.pose.covariance = cov(0.125);
            o.twist.twist.angular = v(0.5, 0.25, -4.0);
            o.twist.covariance = cov(-3.0);
            j(o)
        }
        MsgType::TFMessage => j(TFMessage {
            transforms: vec![
                TransformStamped::world_to_body(
                    stamp(8),
                    "odom",
                    "base_link",
                    p(1.0, 2.0, 3.0),
                    Quaternion {
                        x: 0.0,
                        y: 0.0,
                        z: 0.6,
                        w: 0.8,
                    },
                ),
                TransformStamped::world_to_body(
                    stamp(9),
                    "base_link",
                    "haltere_left",
                    p(0.0, 0.5, 0.0),
                    Quaternion::default(),
                ),
            ],
        }),
        MsgType::MarkerArray => {
            let header = h(10, "odom");
            let red = ColorRGBA::new(1.0, 0.0, 0.0, 0.75);
            let mut cylinder = Marker::cylinder(
                header.clone(),
                "obstacles",
                4,
                p(2.0, -1.0, 0.5),
                0.125,
                1.0,
                red,
            );
            cylinder.text = "obstacle 4".into();
            cylinder.mesh_file.data = vec![1, 2, 3];
            cylinder.texture.data = vec![255, 0];
            cylinder.uv_coordinates =
                vec![haltere_msgs::visualization_msgs::UVCoordinate { u: 0.25, v: 0.5 }];
            j(MarkerArray {
                markers: vec![
                    Marker::delete_all(header.clone(), ""),
                    cylinder,
                    Marker::sphere(
                        header.clone(),
                        "target",
                        0,
                        p(5.0, 5.0, 0.25),
                        0.0625,
                        ColorRGBA::new(0.0, 1.0, 0.0, 1.0),
                    ),
                    Marker::line_strip_box(
                        header,
                        "bounds",
                        0,
                        p(-5.0, -5.0, 0.0),
                        p(5.0, 5.0, 2.0),
                        0.03125,
                        ColorRGBA::new(0.5, 0.5, 0.5, 1.0),
                    ),
                ],
            })
        }
        MsgType::Twist => j(Twist {
            linear: v(0.5, 0.0, 0.25),
            angular: v(0.0, 0.0, -0.75),
        }),
        MsgType::DiagnosticArray => {
            let mut s = DiagnosticStatus {
                level: DiagnosticStatus::WARN,
                name: "haltere_sensing: input".into(),
                message: "late samples".into(),
                hardware_id: "".into(),
                values: vec![],
            };
            s.push("rate_hz", 999.5);
            j(DiagnosticArray {
                header: h(11, ""),
                status: vec![s, DiagnosticStatus::default()],
            })
        }
        MsgType::DiagnosticStatus => {
            let mut s = DiagnosticStatus {
                level: DiagnosticStatus::OK,
                name: "fly_plant: flight".into(),
                message: "flying".into(),
                hardware_id: "fly".into(),
                values: vec![],
            };
            s.push("phase", "flying");
            s.push("failsafe", false);
            j(s)
        }
        MsgType::NavCommand => j(NavCommand {
            header: h(12, "odom"),
            direction: v(0.6, 0.8, 0.0),
            sigma_obs: 0.375,
            target_range: 12.5,
            active: true,
        }),
        MsgType::ControlDebug => j(ControlDebug {
            header: h(13, "base_link"),
            active: true,
            torque_command: v(1e-7, -2e-7, 0.0),
            torque_damping: v(0.0, 5e-8, -6e-8),
            rate_feedback: v(0.5, -0.25, 1.5),
            force_up_error: -1.25e-5,
            bank_to_turn: true,
            heading_command: 2.5,
            roll_command: -0.375,
        }),
        MsgType::LockstepProgress => j(LockstepProgress {
            header: h(14, "rate_decoding"),
            inputs: 1 << 40,
            outputs: 99,
        }),
        MsgType::HaltereRateCycle => j(HaltereRateCycle {
            header: h(15, "base_link"),
            stroke_cycle: 200,
            start: stamp(15),
            end: stamp(16),
            available: stamp(17),
            angular_velocity: v(0.25, -0.5, 4.0),
        }),
    }
}

/// The CDR payload of the mirror of `t` with the JSON value `value`, and a
/// check that a payload decodes back to it.
fn cdr_of(t: MsgType, value: &Value) -> Vec<u8> {
    fn go<T: Serialize + DeserializeOwned>(value: &Value) -> Vec<u8> {
        let m: T = serde_json::from_value(value.clone()).unwrap();
        to_cdr(&m).unwrap()
    }
    macro_rules! each {
        ($($v:ident => $T:ty),*) => {
            match t { $(MsgType::$v => go::<$T>(value),)* }
        };
    }
    use haltere_msgs as m;
    each!(
        Imu => m::Imu, HaltereAfferents => m::HaltereAfferents,
        HaltereState => m::HaltereState, Clock => m::Clock,
        WrenchStamped => m::WrenchStamped, TwistStamped => m::TwistStamped,
        Odometry => m::Odometry, TFMessage => m::TFMessage,
        MarkerArray => m::MarkerArray, Twist => m::Twist,
        DiagnosticArray => m::DiagnosticArray, DiagnosticStatus => m::DiagnosticStatus,
        NavCommand => m::NavCommand, ControlDebug => m::ControlDebug,
        LockstepProgress => m::LockstepProgress, HaltereRateCycle => m::HaltereRateCycle
    )
}

fn decode(t: MsgType, cdr: &[u8]) -> Value {
    fn go<T: Serialize + DeserializeOwned>(cdr: &[u8]) -> Value {
        serde_json::to_value(from_cdr::<T>(cdr).unwrap()).unwrap()
    }
    macro_rules! each {
        ($($v:ident => $T:ty),*) => {
            match t { $(MsgType::$v => go::<$T>(cdr),)* }
        };
    }
    use haltere_msgs as m;
    each!(
        Imu => m::Imu, HaltereAfferents => m::HaltereAfferents,
        HaltereState => m::HaltereState, Clock => m::Clock,
        WrenchStamped => m::WrenchStamped, TwistStamped => m::TwistStamped,
        Odometry => m::Odometry, TFMessage => m::TFMessage,
        MarkerArray => m::MarkerArray, Twist => m::Twist,
        DiagnosticArray => m::DiagnosticArray, DiagnosticStatus => m::DiagnosticStatus,
        NavCommand => m::NavCommand, ControlDebug => m::ControlDebug,
        LockstepProgress => m::LockstepProgress, HaltereRateCycle => m::HaltereRateCycle
    )
}

/// A default topic of type `t`: the first of the graph's, or the one
/// outside the graph contract (`TwistStamped`).
fn topic_of(t: MsgType) -> String {
    GRAPH_TOPICS
        .iter()
        .find(|n| MsgType::of_known_topic(n) == Some(t))
        .map(|n| n.to_string())
        .unwrap_or_else(|| format!("/test/{}", t.ros_name().replace('/', "_")))
}

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .ancestors()
        .nth(2)
        .unwrap()
        .to_path_buf()
}

/// `read_bag.py DIR` with the venv's Python (fails, never skips, without it).
fn python_read(dir: &Path) -> Value {
    let python = repo_root().join(".venv/bin/python");
    assert!(
        python.exists(),
        "the Python venv is missing ({} not found); create it with scripts/setup_python.sh",
        python.display()
    );
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/py/read_bag.py");
    let out = Command::new("timeout")
        .args(["-k", "5", "120"])
        .arg(python)
        .arg(script)
        .arg(dir)
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .output()
        .expect("run Python");
    assert!(
        out.status.success(),
        "read_bag.py failed ({}):\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn one_message_of_every_type_reads_back_in_rosbags_and_foxglove() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("every_type");
    let mut w = BagWriter::create(&dir).unwrap();
    let mut expected = Vec::new();
    for (i, t) in MsgType::ALL.into_iter().enumerate() {
        let topic = topic_of(t);
        let id = w.add_topic(&topic, t, vec![offered_qos(&topic)]).unwrap();
        let value = sample(t);
        let cdr = cdr_of(t, &value);
        let time = 1_700_000_000_000_000_000 + i as u64 * 1_000_000;
        w.write(id, time, time, &cdr).unwrap();
        expected.push((topic, t, value));
    }
    w.finish().unwrap();

    // Ours, DDS-free.
    let bag = read_bag(&dir).unwrap();
    assert_eq!(bag.messages.len(), MsgType::ALL.len());
    for (topic, t, value) in &expected {
        let i = bag.topics.iter().position(|x| &x.name == topic).unwrap();
        assert_eq!(bag.topics[i].msg_type, Some(*t));
        assert_eq!(
            bag.topics[i].transient_local(),
            topic == "/arena/markers",
            "{topic}: offered durability"
        );
        let m = bag.messages.iter().find(|m| m.topic == i).unwrap();
        assert_eq!(&decode(*t, &m.data), value, "{topic}: read_bag + from_cdr");
    }

    // Both Python readers, from the schemas in the bag.
    let py = python_read(&dir);
    for reader in ["rosbags", "mcap"] {
        for (topic, t, value) in &expected {
            let entry = &py[reader][topic];
            assert_eq!(entry["type"], t.ros_name(), "{reader}: {topic}");
            let messages = entry["messages"].as_array().unwrap();
            assert_eq!(messages.len(), 1, "{reader}: {topic}");
            assert_eq!(
                &messages[0], value,
                "{reader}: {topic} ({t}) decodes to other values"
            );
        }
    }
    eprintln!(
        "{} types read back equal by read_bag, rosbags and mcap-ros2-support",
        expected.len()
    );
}

#[test]
fn the_latched_topic_is_stored_transient_local() {
    assert_eq!(
        offered_qos("/arena/markers"),
        Qos::reliable_transient_local(haltere_bag::record::LATCHED_DEPTH as u32)
    );
    assert!(!offered_qos("/fly/odom").is_transient_local());
    for t in GRAPH_TOPICS {
        assert!(MsgType::of_known_topic(t).is_some(), "{t}");
    }
}
