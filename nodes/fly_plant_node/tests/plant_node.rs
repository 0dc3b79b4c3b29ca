//! The `fly_plant` binary as a process: start-up refusals (exit 2), the
//! lockstep protocol (waits for the wrench stamped t_k, exit 3 naming
//! `/fly/wrench` when none comes) and free-run robustness (a NaN wrench is
//! rejected, the plant keeps flying). The test is the plant's only peer, a
//! ros2-client node in this process. Domains 160–163 and 169 belong to these
//! tests.

use std::io::Read;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use futures::{Stream, StreamExt};
use haltere_msgs::{
    DiagnosticStatus, Header, LockstepProgress, Odometry, RosType, Time, Vector3, WrenchStamped,
};
use haltere_ros::qos;
use ros2_client::{
    Context, Name, Node, NodeName, NodeOptions, Publisher, QosProfile, Subscription,
};

const PLANT: &str = env!("CARGO_BIN_EXE_fly_plant");

/// The plant with `args`, on `domain`, stderr to a pipe.
fn plant(domain: u16, args: &[&str]) -> Child {
    Command::new(PLANT)
        .arg("--ros-args")
        .args(args)
        .env("ROS_DOMAIN_ID", domain.to_string())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start fly_plant")
}

/// Waits up to `limit` for the process to exit; kills it after that.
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

fn sigint(child: &Child) {
    unsafe {
        libc::kill(child.id() as i32, libc::SIGINT);
    }
}

/// A ros2-client node on `domain` with its spinner running.
fn peer(domain: u16) -> (Context, Node) {
    let ctx = haltere_ros::dds_context(domain).unwrap();
    let mut node = ctx
        .new_node(
            NodeName::new("/", "plant_test_peer").unwrap(),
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

/// The next message of `s` within `secs` seconds.
async fn next<T>(s: &mut (impl Stream<Item = Option<T>> + Unpin), secs: f64) -> Option<T> {
    tokio::time::timeout(Duration::from_secs_f64(secs), s.next())
        .await
        .ok()
        .flatten()
        .flatten()
}

/// The resting wrench of the default fly scaled by `lift` (body FLU), at `t_ns`.
fn wrench(t_ns: i64, lift: f64) -> WrenchStamped {
    let weight =
        fly_plant::Species::calliphora_vicina().mass_kg * fly_plant::STANDARD_GRAVITY * lift;
    WrenchStamped {
        header: Header::new(Time::from_nanos(t_ns).unwrap(), "base_link"),
        wrench: haltere_msgs::Wrench {
            force: Vector3 {
                x: 0.0,
                y: 0.0,
                z: weight,
            },
            torque: Vector3::default(),
        },
    }
}

#[test]
fn invalid_parameters_and_files_exit_2_naming_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let bad_scenario = dir.path().join("bad_scenario.yaml");
    std::fs::write(
        &bad_scenario,
        "start: {x_m: 1.0, y_m: 5.0}\ntarget: {x_m: 14.0, y_m: 5.0, altitude_m: 1.0}\n\
         obstacles:\n- {x_m: 5.0, y_m: 5.0, radius_m: -0.2}\n",
    )
    .unwrap();
    let bad_species = dir.path().join("bad_species.yaml");
    std::fs::write(&bad_species, "name: nobody\nmass_kg: -1.0\n").unwrap();
    let scenario_arg = format!("scenario_file:={}", bad_scenario.display());
    let species_arg = format!("species_file:={}", bad_species.display());
    for (args, field) in [
        (vec!["-p", "real_time_factor:=-1.0"], "real_time_factor"),
        (vec!["-p", "mode:=sometimes"], "mode"),
        (
            vec!["-p", "lockstep.step_timeout_s:=0.0"],
            "lockstep.step_timeout_s",
        ),
        (vec!["-p", "step_s:=0.0"], "step_s"),
        (vec!["-p", &scenario_arg], "scenario_file"),
        (
            vec!["-p", "scenario_file:=/no/such/scenario.yaml"],
            "scenario_file",
        ),
        (vec!["-p", &species_arg], "species_file"),
    ] {
        let mut child = plant(160, &args);
        let (code, err) = wait_exit(&mut child, Duration::from_secs(20));
        assert_eq!(code, Some(2), "{args:?}: {err}");
        assert!(
            err.contains(&format!("'{field}'")),
            "{args:?}: no '{field}' in {err}"
        );
    }
    let out = Command::new(PLANT).arg("--help").output().unwrap();
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("Usage: fly_plant"));
}

/// Lockstep with no controller: the plant gives up after
/// `lockstep.start_timeout_s` with exit code 3 and names `/fly/wrench`.
#[test]
fn lockstep_without_a_controller_exits_3_naming_the_wrench_topic() {
    let started = Instant::now();
    let mut child = plant(
        161,
        &[
            "-p",
            "mode:=lockstep",
            "-p",
            "lockstep.start_timeout_s:=0.5",
        ],
    );
    let (code, err) = wait_exit(&mut child, Duration::from_secs(30));
    assert_eq!(code, Some(3), "{err}");
    assert!(err.contains("/fly/wrench"), "{err}");
    assert!(started.elapsed() < Duration::from_secs(20));
}

/// The test plays the controller in lockstep: a wrench with another stamp
/// does not step the plant, a NaN wrench of step k steps it with the last
/// good (here the resting) wrench, a good one steps it; then silence ends
/// the plant with exit code 3 after `lockstep.step_timeout_s`.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn lockstep_steps_only_on_the_wrench_of_the_step() {
    let mut child = plant(
        162,
        &[
            "-p",
            "mode:=lockstep",
            "-p",
            "lockstep.start_timeout_s:=30.0",
            "-p",
            "lockstep.step_timeout_s:=1.0",
        ],
    );
    let (_ctx, mut node) = peer(162);
    let odom = subscription::<Odometry>(&mut node, "/fly/odom", &qos::lockstep_subscription());
    let wrenches = publisher::<WrenchStamped>(&mut node, "/fly/wrench", &qos::lockstep_publisher());
    let mut odoms = Box::pin(
        odom.async_stream()
            .map(|r| r.ok().map(|(m, _)| m.header.stamp.as_nanos())),
    );
    assert_eq!(
        next(&mut odoms, 20.0).await,
        Some(0),
        "step 0 (transient-local)"
    );
    wrenches.async_publish(wrench(999, 1.0)).await.unwrap();
    assert_eq!(
        next(&mut odoms, 0.5).await,
        None,
        "a wrench of another stamp steps nothing"
    );
    let mut nan = wrench(0, 1.0);
    nan.wrench.torque.y = f64::NAN;
    wrenches.async_publish(nan).await.unwrap();
    assert_eq!(
        next(&mut odoms, 5.0).await,
        Some(1_000_000),
        "the NaN wrench is replaced by the last good one, not waited for"
    );
    wrenches
        .async_publish(wrench(1_000_000, 1.5))
        .await
        .unwrap();
    assert_eq!(next(&mut odoms, 5.0).await, Some(2_000_000));
    let (code, err) =
        tokio::task::spawn_blocking(move || wait_exit(&mut child, Duration::from_secs(20)))
            .await
            .unwrap();
    assert_eq!(code, Some(3), "{err}");
    assert!(
        err.contains("/fly/wrench") && err.contains("step_timeout_s"),
        "{err}"
    );
    assert!(err.contains("stamped 999 ns dropped"), "{err}");
    assert!(err.contains("torque is not finite"), "{err}");
}

/// `lockstep.wait_for_collector`: the wrench of step 0 alone does not step
/// the plant; without the collector's signal it exits 3 naming
/// `/lockstep/collector`, and with it (sent after the wrench) it steps.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn lockstep_waits_for_the_collector_when_asked() {
    let (_ctx, mut node) = peer(169);
    let odom = subscription::<Odometry>(&mut node, "/fly/odom", &qos::lockstep_subscription());
    let wrenches = publisher::<WrenchStamped>(&mut node, "/fly/wrench", &qos::lockstep_publisher());
    let collector =
        publisher::<LockstepProgress>(&mut node, "/lockstep/collector", &qos::lockstep_publisher());
    let mut odoms = Box::pin(
        odom.async_stream()
            .map(|r| r.ok().map(|(m, _)| m.header.stamp.as_nanos())),
    );
    let args = |timeout: &'static str| {
        [
            "-p",
            "mode:=lockstep",
            "-p",
            "lockstep.wait_for_collector:=true",
            "-p",
            timeout,
        ]
    };
    // No collector: exit 3 naming it, after the wrench of step 0 came.
    let mut child = plant(169, &args("lockstep.start_timeout_s:=3.0"));
    assert_eq!(next(&mut odoms, 20.0).await, Some(0));
    wrenches.async_publish(wrench(0, 1.0)).await.unwrap();
    let (code, err) =
        tokio::task::spawn_blocking(move || wait_exit(&mut child, Duration::from_secs(30)))
            .await
            .unwrap();
    assert_eq!(code, Some(3), "{err}");
    assert!(
        err.contains("/lockstep/collector") && err.contains("wait_for_collector"),
        "{err}"
    );
    assert!(
        !err.contains("first wrench"),
        "stepped without the collector:\n{err}"
    );
    // With the collector's signal the plant steps (the wrench of step 0
    // reaches it from the peer's transient-local history).
    let mut child = plant(169, &args("lockstep.start_timeout_s:=30.0"));
    assert_eq!(next(&mut odoms, 20.0).await, Some(0));
    assert_eq!(
        next(&mut odoms, 1.0).await,
        None,
        "stepped before the collector's signal"
    );
    let ready = LockstepProgress {
        header: Header::new(Time::ZERO, "test_collector"),
        inputs: 0,
        outputs: 0,
    };
    collector.async_publish(ready).await.unwrap();
    assert_eq!(next(&mut odoms, 10.0).await, Some(1_000_000));
    sigint(&child);
    let (code, err) =
        tokio::task::spawn_blocking(move || wait_exit(&mut child, Duration::from_secs(20)))
            .await
            .unwrap();
    assert_eq!(code, Some(0), "{err}");
    assert!(err.contains("the collector is receiving"), "{err}");
}

/// Free-run: NaN and absurd wrenches are rejected with a log line, the plant keeps
/// stepping, and a good wrench afterwards lifts the fly.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn free_run_rejects_a_nan_wrench_and_flies_on() {
    let mut child = plant(
        163,
        &["-p", "wrench_timeout_s:=30.0", "-p", "viewer_rate_hz:=50.0"],
    );
    let (_ctx, mut node) = peer(163);
    let state =
        subscription::<DiagnosticStatus>(&mut node, "/fly/state", &qos::sensor_subscription());
    let wrenches = publisher::<WrenchStamped>(&mut node, "/fly/wrench", &qos::sensor_publisher());
    let mut states = Box::pin(state.async_stream().map(|r| {
        let (m, _) = r.ok()?;
        Some((
            m.value("t_ns")?.parse::<i64>().ok()?,
            m.value("phase")?.to_owned(),
        ))
    }));
    let (t0, phase) = next(&mut states, 20.0).await.expect("a first /fly/state");
    assert_eq!(phase, "grounded");
    // Matched both ways: the plant's reader of our wrenches may take a moment.
    let deadline = Instant::now() + Duration::from_secs(10);
    while wrenches.get_subscription_count(&node) == 0 && Instant::now() < deadline {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    for _ in 0..5 {
        let mut nan = wrench(0, 1.5);
        nan.wrench.force.x = f64::NAN;
        wrenches.async_publish(nan).await.unwrap();
    }
    // Past the 2 s of the rate-limited log line: finite, but 10^303 times
    // the weight, absurd, refused as well.
    tokio::time::sleep(Duration::from_millis(2100)).await;
    for _ in 0..5 {
        let mut huge = wrench(0, 1.5);
        huge.wrench.force.z = 1e300;
        wrenches.async_publish(huge).await.unwrap();
    }
    tokio::time::sleep(Duration::from_millis(200)).await;
    let (t1, phase) = next(&mut states, 5.0).await.unwrap();
    assert!(t1 > t0, "time runs on");
    assert_eq!(phase, "grounded", "NaN and absurd wrenches are not applied");
    for _ in 0..5 {
        wrenches.async_publish(wrench(0, 1.5)).await.unwrap();
    }
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut flying = false;
    while Instant::now() < deadline && !flying {
        flying = next(&mut states, 5.0)
            .await
            .is_some_and(|(_, p)| p == "flying");
    }
    assert!(flying, "a good wrench after the NaNs lifts the fly");
    assert!(child.try_wait().unwrap().is_none(), "still running");
    sigint(&child);
    let (code, err) =
        tokio::task::spawn_blocking(move || wait_exit(&mut child, Duration::from_secs(10)))
            .await
            .unwrap();
    assert_eq!(code, Some(0), "{err}");
    assert!(err.contains("force is not finite"), "{err}");
    assert!(err.contains("wrench |force| = inf is absurd"), "{err}");
}
