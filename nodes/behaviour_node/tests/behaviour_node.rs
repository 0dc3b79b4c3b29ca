//! The `behaviour` binary as a process: start-up refusals (exit 2, naming
//! the parameter) and a NaN odometry that is rejected while the node goes
//! on answering good ones with a Twist and a NavCommand stamped like them.
//! Domains 167–168 belong to these tests.

use std::io::Read;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use futures::StreamExt;
use haltere_msgs::{Header, NavCommand, Odometry, Quaternion, RosType, Time, Twist};
use haltere_ros::qos;
use ros2_client::{Name, NodeName, NodeOptions};

const BEHAVIOUR: &str = env!("CARGO_BIN_EXE_behaviour");

fn behaviour(domain: u16, args: &[&str]) -> Child {
    Command::new(BEHAVIOUR)
        .arg("--ros-args")
        .args(args)
        .env("ROS_DOMAIN_ID", domain.to_string())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start behaviour")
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

#[test]
fn invalid_parameters_and_scenarios_exit_2_naming_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.yaml");
    std::fs::write(&bad, "start: {x_m: 1.0}\n").unwrap();
    let bad_arg = format!("scenario_file:={}", bad.display());
    for (arg, field) in [
        (bad_arg.as_str(), "scenario_file"),
        ("scenario_file:=/no/such/scenario.yaml", "scenario_file"),
        ("twist_speed_m_s:=0.0", "twist_speed_m_s"),
        ("seed:=-3", "seed"),
        ("behaviour.g1:=.nan", "behaviour.g1"),
    ] {
        let mut child = behaviour(167, &["-p", arg]);
        let (code, err) = wait_exit(&mut child, Duration::from_secs(20));
        assert_eq!(code, Some(2), "{arg}: {err}");
        assert!(err.contains(field), "{arg}: {err}");
    }
}

fn publisher<T: RosType + serde::Serialize>(
    node: &mut ros2_client::Node,
    topic: &str,
    q: &ros2_client::QosProfile,
) -> ros2_client::Publisher<T> {
    let t = node
        .create_topic(&Name::parse(topic).unwrap(), T::message_type_name(), q)
        .unwrap();
    node.create_publisher::<T>(&t, None).unwrap()
}

fn subscription<T: RosType + serde::de::DeserializeOwned + 'static>(
    node: &mut ros2_client::Node,
    topic: &str,
    q: &ros2_client::QosProfile,
) -> ros2_client::Subscription<T> {
    let t = node
        .create_topic(&Name::parse(topic).unwrap(), T::message_type_name(), q)
        .unwrap();
    node.create_subscription::<T>(&t, None).unwrap()
}

fn odom(t_ns: i64) -> Odometry {
    let mut m = Odometry {
        header: Header::new(Time::from_nanos(t_ns).unwrap(), "odom"),
        child_frame_id: "base_link".into(),
        ..Default::default()
    };
    m.pose.pose.position.x = 5.0;
    m.pose.pose.position.y = 1.0;
    m.pose.pose.orientation = Quaternion {
        w: 1.0,
        ..Default::default()
    };
    m
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_nan_odometry_is_rejected_and_the_next_one_answered() {
    let mut child = behaviour(168, &[]);
    let ctx = haltere_ros::dds_context(168).unwrap();
    let mut node = ctx
        .new_node(
            NodeName::new("/", "behaviour_test_peer").unwrap(),
            NodeOptions::new(),
        )
        .unwrap();
    tokio::spawn(node.spinner().unwrap().spin());
    let odom_pub = publisher::<Odometry>(&mut node, "/fly/odom", &qos::sensor_publisher());
    let q = qos::sensor_subscription();
    let nav_sub = subscription::<NavCommand>(&mut node, "/fly/nav_command", &q);
    let twist_sub = subscription::<Twist>(&mut node, "/fly/cmd_vel", &q);
    let mut navs = Box::pin(nav_sub.async_stream());
    let mut twists = Box::pin(twist_sub.async_stream());
    let deadline = Instant::now() + Duration::from_secs(10);
    while odom_pub.get_subscription_count(&node) == 0 && Instant::now() < deadline {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let mut bad = odom(1_000_000);
    bad.twist.twist.linear.x = f64::NAN;
    odom_pub.async_publish(bad).await.unwrap();
    // Repeat the good one until our readers have matched the node's writers.
    let mut answered = None;
    for k in 2..200 {
        odom_pub.async_publish(odom(k * 1_000_000)).await.unwrap();
        if let Ok(Some(Ok((m, _)))) =
            tokio::time::timeout(Duration::from_millis(50), navs.next()).await
        {
            answered = Some(m);
            break;
        }
    }
    let nav = answered.expect("a NavCommand for a good odometry");
    assert!(
        nav.header.stamp.as_nanos() >= 2_000_000,
        "stamped like a good odometry"
    );
    assert!(nav.direction.is_finite());
    let twist = tokio::time::timeout(Duration::from_secs(5), twists.next()).await;
    assert!(matches!(twist, Ok(Some(Ok(_)))), "and a Twist");
    unsafe {
        libc::kill(child.id() as i32, libc::SIGINT);
    }
    let (code, err) =
        tokio::task::spawn_blocking(move || wait_exit(&mut child, Duration::from_secs(10)))
            .await
            .unwrap();
    assert_eq!(code, Some(0), "{err}");
    assert!(err.contains("odometry rejected"), "{err}");
}
