//! The `flight_control` binary as a process: start-up refusals (exit 2), the
//! lockstep wait rule of `docs/lockstep.md` (step k only once the odometry,
//! the NavCommand and the haltere rate of step k are in, counted by the
//! progress messages), and free-run robustness (a NaN Twist is rejected, the
//! controller steps on). The test plays every peer with a ros2-client node
//! in this process. Domains 164–166 belong to these tests.

use std::io::Read;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use futures::{Stream, StreamExt};
use haltere_msgs::{
    Header, Imu, LockstepProgress, NavCommand, Odometry, Quaternion, RosType, Time, Twist, Vector3,
    WrenchStamped,
};
use haltere_ros::qos;
use ros2_client::{
    Context, Name, Node, NodeName, NodeOptions, Publisher, QosProfile, Subscription,
};

const CONTROL: &str = env!("CARGO_BIN_EXE_flight_control");

fn control(domain: u16, args: &[&str]) -> Child {
    Command::new(CONTROL)
        .arg("--ros-args")
        .args(args)
        .env("ROS_DOMAIN_ID", domain.to_string())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start flight_control")
}

fn wait_exit(child: &mut Child, limit: Duration) -> (Option<i32>, String) {
    let deadline = Instant::now() + limit;
    let code = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s.code();
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut err = String::new();
    if let Some(mut e) = child.stderr.take() {
        let _ = e.read_to_string(&mut err);
    }
    (code, err)
}

/// SIGINT, then the exit code and stderr.
async fn stop(mut child: Child) -> (Option<i32>, String) {
    unsafe {
        libc::kill(child.id() as i32, libc::SIGINT);
    }
    tokio::task::spawn_blocking(move || wait_exit(&mut child, Duration::from_secs(10)))
        .await
        .unwrap()
}

fn peer(domain: u16) -> (Context, Node) {
    let ctx = haltere_ros::dds_context(domain).unwrap();
    let mut node = ctx
        .new_node(
            NodeName::new("/", "control_test_peer").unwrap(),
            NodeOptions::new(),
        )
        .unwrap();
    tokio::spawn(node.spinner().unwrap().spin());
    (ctx, node)
}

fn publisher<T: RosType + serde::Serialize>(
    node: &mut Node,
    topic: &str,
    q: &QosProfile,
) -> Publisher<T> {
    let t = node
        .create_topic(&Name::parse(topic).unwrap(), T::message_type_name(), q)
        .unwrap();
    node.create_publisher::<T>(&t, None).unwrap()
}

fn subscription<T: RosType + serde::de::DeserializeOwned + 'static>(
    node: &mut Node,
    topic: &str,
    q: &QosProfile,
) -> Subscription<T> {
    let t = node
        .create_topic(&Name::parse(topic).unwrap(), T::message_type_name(), q)
        .unwrap();
    node.create_subscription::<T>(&t, None).unwrap()
}

async fn next<T>(s: &mut (impl Stream<Item = Option<T>> + Unpin), secs: f64) -> Option<T> {
    tokio::time::timeout(Duration::from_secs_f64(secs), s.next())
        .await
        .ok()
        .flatten()
        .flatten()
}

/// Waits until `p` has a matched reader (at most 10 s).
async fn matched<T: serde::Serialize>(p: &Publisher<T>, node: &Node) {
    let deadline = Instant::now() + Duration::from_secs(10);
    while p.get_subscription_count(node) == 0 && Instant::now() < deadline {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

fn stamp(t_ns: i64) -> Time {
    Time::from_nanos(t_ns).unwrap()
}

/// The fly hovering 0.5 m up, heading north (ENU yaw π/2), at `t_ns`.
fn odom(t_ns: i64) -> Odometry {
    let mut m = Odometry {
        header: Header::new(stamp(t_ns), "odom"),
        child_frame_id: "base_link".into(),
        ..Default::default()
    };
    m.pose.pose.position.z = 0.5;
    m.pose.pose.orientation = Quaternion {
        x: 0.0,
        y: 0.0,
        z: std::f64::consts::FRAC_PI_4.sin(),
        w: std::f64::consts::FRAC_PI_4.cos(),
    };
    m
}

fn nav(t_ns: i64) -> NavCommand {
    NavCommand {
        header: Header::new(stamp(t_ns), "odom"),
        direction: Vector3 {
            x: 0.0,
            y: 1.0,
            z: 0.0,
        },
        active: true,
        ..Default::default()
    }
}

fn progress(t_ns: i64, inputs: u64, outputs: u64) -> LockstepProgress {
    LockstepProgress {
        header: Header::new(stamp(t_ns), "test"),
        inputs,
        outputs,
    }
}

#[test]
fn invalid_parameters_exit_2_naming_the_field() {
    for (arg, field) in [
        ("rate_feedback:=gyro", "rate_feedback"),
        ("haltere_setback_alpha:=2.0", "haltere_setback_alpha"),
        ("allocation:=magic", "allocation"),
        ("saccade.max_bank_deg:=95.0", "saccade.max_bank_deg"),
        ("species_file:=/no/such/species.yaml", "species_file"),
    ] {
        let mut child = control(164, &["-p", arg]);
        let (code, err) = wait_exit(&mut child, Duration::from_secs(20));
        assert_eq!(code, Some(2), "{arg}: {err}");
        assert!(err.contains(&format!("'{field}'")), "{arg}: {err}");
    }
    let out = Command::new(CONTROL).arg("--help").output().unwrap();
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("Usage: flight_control"));
}

/// With haltere feedback in lockstep, the step of `t_k` waits for the
/// odometry and NavCommand of `t_k`, sensing's progress of `t_k`, decoding's
/// progress with `inputs ≥ n` and its `outputs` many `/haltere/imu` samples;
/// the wrench is stamped `t_k` and comes after its debug message.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn lockstep_waits_for_every_input_of_the_step() {
    let child = control(
        165,
        &["-p", "lockstep:=true", "-p", "rate_feedback:=haltere"],
    );
    let (_ctx, mut node) = peer(165);
    let lq = qos::lockstep_publisher();
    let odom_pub = publisher::<Odometry>(&mut node, "/fly/odom", &lq);
    let nav_pub = publisher::<NavCommand>(&mut node, "/fly/nav_command", &lq);
    let rate_pub = publisher::<Imu>(&mut node, "/haltere/imu", &lq);
    let sensing_pub = publisher::<LockstepProgress>(&mut node, "/lockstep/haltere_sensing", &lq);
    let decoding_pub = publisher::<LockstepProgress>(&mut node, "/lockstep/rate_decoding", &lq);
    let wrench =
        subscription::<WrenchStamped>(&mut node, "/fly/wrench", &qos::lockstep_subscription());
    let mut wrenches = Box::pin(
        wrench
            .async_stream()
            .map(|r| r.ok().map(|(m, _)| m.header.stamp.as_nanos())),
    );
    matched(&odom_pub, &node).await;
    matched(&decoding_pub, &node).await;

    // Step 0: no afferent pair yet (n = 0), but the decoder must be ready.
    odom_pub.async_publish(odom(0)).await.unwrap();
    nav_pub.async_publish(nav(0)).await.unwrap();
    sensing_pub.async_publish(progress(0, 1, 0)).await.unwrap();
    assert_eq!(
        next(&mut wrenches, 0.5).await,
        None,
        "waits for the decoder's ready progress"
    );
    decoding_pub.async_publish(progress(0, 0, 0)).await.unwrap();
    assert_eq!(next(&mut wrenches, 10.0).await, Some(0));

    // Step 1: one afferent pair published; its decoded sample must be in.
    let t1 = 1_000_000;
    sensing_pub.async_publish(progress(t1, 2, 1)).await.unwrap();
    odom_pub.async_publish(odom(t1)).await.unwrap();
    assert_eq!(
        next(&mut wrenches, 0.5).await,
        None,
        "waits for the NavCommand"
    );
    nav_pub.async_publish(nav(t1)).await.unwrap();
    assert_eq!(
        next(&mut wrenches, 0.5).await,
        None,
        "waits for decoding's progress"
    );
    decoding_pub
        .async_publish(progress(t1, 1, 1))
        .await
        .unwrap();
    assert_eq!(
        next(&mut wrenches, 0.5).await,
        None,
        "waits for the /haltere/imu sample"
    );
    let mut rate = Imu {
        header: Header::new(stamp(500_000), "base_link"),
        ..Default::default()
    };
    rate.angular_velocity.z = 1.0;
    rate_pub.async_publish(rate).await.unwrap();
    assert_eq!(next(&mut wrenches, 10.0).await, Some(t1));

    let (code, err) = stop(child).await;
    assert_eq!(code, Some(0), "{err}");
    assert!(err.contains("lockstep"), "{err}");
}

/// Free-run: every odometry is answered; a NaN Twist is rejected with a log
/// line and the controller steps on, steered by the last good Twist.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn free_run_rejects_a_nan_twist_and_steps_on() {
    let child = control(166, &["-p", "rate_feedback:=none"]);
    let (_ctx, mut node) = peer(166);
    let sq = qos::sensor_publisher();
    let odom_pub = publisher::<Odometry>(&mut node, "/fly/odom", &sq);
    let twist_pub = publisher::<Twist>(&mut node, "/fly/cmd_vel", &sq);
    let wrench =
        subscription::<WrenchStamped>(&mut node, "/fly/wrench", &qos::sensor_subscription());
    let mut wrenches = Box::pin(wrench.async_stream().map(|r| r.ok().map(|(m, _)| m)));
    matched(&odom_pub, &node).await;
    matched(&twist_pub, &node).await;
    // Wait for the controller's wrench writer to reach us too.
    let mut t = 0;
    let first = loop {
        odom_pub.async_publish(odom(t)).await.unwrap();
        t += 1_000_000;
        if let Some(w) = next(&mut wrenches, 0.2).await {
            break w;
        }
        assert!(t < 50_000_000, "no wrench for 50 odometry samples");
    };
    assert_eq!(
        first.wrench.torque,
        Vector3::default(),
        "resting before take-off"
    );
    let forward = Twist {
        linear: Vector3 {
            x: 1.0,
            ..Default::default()
        },
        ..Default::default()
    };
    let mut nan = forward;
    nan.angular.z = f64::NAN;
    twist_pub.async_publish(nan).await.unwrap();
    twist_pub.async_publish(forward).await.unwrap();
    tokio::time::sleep(Duration::from_millis(100)).await;
    let mut forward_force = false;
    for _ in 0..20 {
        odom_pub.async_publish(odom(t)).await.unwrap();
        t += 1_000_000;
        if let Some(w) = next(&mut wrenches, 1.0).await {
            assert!(w.wrench.force.is_finite() && w.wrench.torque.is_finite());
            forward_force |= w.wrench.force.x > 0.0;
        }
    }
    assert!(forward_force, "the good Twist took the fly off, forward");
    let (code, err) = stop(child).await;
    assert_eq!(code, Some(0), "{err}");
    assert!(err.contains("Twist on /fly/cmd_vel rejected"), "{err}");
}
