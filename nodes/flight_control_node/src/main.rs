//! ROS 2 node `flight_control`: PD attitude control with haltere rate
//! damping and bank-to-turn (§5.2.3, §5.3.4), then control allocation
//! (App. C).
//!
//! ```text
//! flight_control [--params-file launch_configs/params/fly.params.yaml]
//!                [-p rate_feedback:=truth] [-p allocation:=contralateral] [-p lockstep:=true]
//! ```
//!
//! | direction | topic | type | QoS (free-run; `lockstep`: the lockstep profile) |
//! |---|---|---|---|
//! | in | `/fly/odom` | `nav_msgs/msg/Odometry` | best-effort, keep-last 100 |
//! | in | `/fly/cmd_vel` | `geometry_msgs/msg/Twist` (teleop, or the behaviour node) | best-effort, keep-last 100 |
//! | in | `/fly/nav_command` | `haltere_msgs/msg/NavCommand` (optional: its absence is harmless) | best-effort, keep-last 100 |
//! | in | `/haltere/imu` (`rate_feedback: haltere`) or `/fly/imu/truth` (`truth`) | `sensor_msgs/msg/Imu`, the rate for damping | best-effort, keep-last 100 |
//! | in | `/lockstep/haltere_sensing`, `/lockstep/rate_decoding` (lockstep with halteres) | `haltere_msgs/msg/LockstepProgress` | lockstep |
//! | out | `/fly/control_debug` | `haltere_msgs/msg/ControlDebug`, every step | reliable, keep-last 100 |
//! | out | `/fly/wrench` | `geometry_msgs/msg/WrenchStamped` (body FLU), every step, stamped with the odometry it answers | reliable, keep-last 100 |
//! | in | `/clock` (under `use_sim_time`) | `rosgraph_msgs/msg/Clock` | best-effort, keep-last 1 |
//!
//! A thin adapter around `flight_control::stage::ControlStage`, which the
//! embedded closed loop (`flight_sim`) calls with the same messages in the
//! same order. A NavCommand fresher than `command_timeout_s` is followed as
//! the dissertation's loop does; without one, a plain Twist steers (the
//! first non-zero Twist takes the fly off; see the stage's docs).
//!
//! * **Free-run**: the controller steps on every odometry with the latest
//!   inputs; a Twist is given the sim time of the latest odometry.
//! * **Lockstep** (`lockstep: true`, `docs/lockstep.md`): messages are
//!   buffered by stamp (progress by count), and the step for the odometry
//!   stamped `t_k` waits for the NavCommand stamped `t_k` (when
//!   `lockstep_wait_for_command`) and the rate feedback of step k:
//!   `haltere`: sensing's progress stamped `t_k` with `outputs = n`, a
//!   decoding progress with `inputs ≥ n` and as many `/haltere/imu` samples
//!   as that progress's `outputs`; `truth`: the truth Imu stamped `t_k`;
//!   `none`: nothing (with `lockstep_monitor_halteres`, the two progress
//!   conditions all the same, so that the halteres' output stays inside the
//!   barrier). It then applies the rate samples in stamp order, the
//!   odometry, the NavCommand and the latest Twist, and publishes
//!   `/fly/control_debug`, then `/fly/wrench`. A step that waits longer than
//!   a second is logged with the input it waits for.
//!
//! A rejected input (non-finite, a stamp that goes backwards) is logged
//! rate-limited and the last good one is kept. A `/clock` that jumps
//! backwards (a plant reset; under `use_sim_time`) resets the controller.
//! A controller (re)started under a fly already in the air answers no
//! odometry until a command has arrived (the plant's failsafe holds the
//! fly meanwhile). These rules and the lockstep barrier are
//! `flight_control::runtime`'s, unit-tested there without DDS.

mod params;

use std::time::{Duration, Instant};

use flight_control::runtime::{ControlRuntime, Input, Output, RateFeedback, Topics};
use futures::stream::LocalBoxStream;
use futures::StreamExt;
use haltere_msgs::topics;
use haltere_msgs::{
    ControlDebug, Imu, LockstepProgress, NavCommand, Odometry, Twist, WrenchStamped,
};
use haltere_ros::clock::ClockJumps;
use haltere_ros::log::publish_logged;
use haltere_ros::node::{run_node, StartError};
use haltere_ros::shutdown::shutdown_signal;
use haltere_ros::{qos, RateLimited, RosNode};
use ros2_client::Subscription;

pub use params::ControlNodeParams;

const ABOUT: &str = "flight_control: PD attitude control with haltere rate damping, bank-to-turn \
and control allocation (dissertation §5.2.3, App. C). Steps on /fly/odom with /fly/cmd_vel or \
/fly/nav_command and a rate Imu, and publishes /fly/wrench.";

/// A subscription's messages (or nothing, for one not made), with read
/// errors as text.
fn messages<'a, M: serde::de::DeserializeOwned + 'static>(
    sub: Option<&'a Subscription<M>>,
) -> LocalBoxStream<'a, Result<M, String>> {
    match sub {
        Some(s) => s
            .async_stream()
            .map(|r| r.map(|(m, _)| m).map_err(|e| format!("{e:?}")))
            .boxed_local(),
        None => futures::stream::pending().boxed_local(),
    }
}

async fn run(args: haltere_ros::NodeArgs) -> Result<(), StartError> {
    let mut ros = RosNode::<ControlNodeParams>::start("flight_control", args)?;
    let params = ros.params.get();
    let lockstep = params.lockstep;
    let in_qos = qos::loop_subscription(lockstep);
    let out_qos = qos::loop_publisher(lockstep);
    let (odom_sub, odom) = ros.subscription::<Odometry>(topics::FLY_ODOM.name, &in_qos)?;
    // In lockstep behind the behaviour node the NavCommand of each step is
    // always fresh and wins over a Twist, so /fly/cmd_vel is not read there
    // (one delivery a step less).
    let reads_twist = !(lockstep && params.lockstep_wait_for_command);
    let (twist_sub, twist) = if reads_twist {
        let (s, t) = ros.subscription::<Twist>(topics::FLY_CMD_VEL.name, &in_qos)?;
        (Some(s), t)
    } else {
        (None, ros.topic_name(topics::FLY_CMD_VEL.name))
    };
    let (nav_sub, nav) = ros.subscription::<NavCommand>(topics::FLY_NAV_COMMAND.name, &in_qos)?;
    let rate_default = match params.rate_feedback {
        RateFeedback::Haltere | RateFeedback::None => topics::HALTERE_IMU.name,
        RateFeedback::Truth => topics::FLY_IMU_TRUTH.name,
    };
    let rate_sub = match params.rate_feedback {
        RateFeedback::None => None,
        _ => Some(ros.subscription::<Imu>(rate_default, &in_qos)?),
    };
    let rate = ros.topic_name(rate_default);
    let waits = lockstep && params.runtime().waits_for_halteres();
    let (sensing_sub, decoding_sub) = if waits {
        let q = qos::lockstep_subscription();
        (
            Some(ros.subscription::<LockstepProgress>(topics::LOCKSTEP_HALTERE_SENSING.name, &q)?),
            Some(ros.subscription::<LockstepProgress>(topics::LOCKSTEP_RATE_DECODING.name, &q)?),
        )
    } else {
        (None, None)
    };
    let topics = Topics {
        odom,
        twist,
        nav,
        rate,
        sensing: ros.topic_name(topics::LOCKSTEP_HALTERE_SENSING.name),
        decoding: ros.topic_name(topics::LOCKSTEP_RATE_DECODING.name),
    };
    let (debug_pub, _) = ros.publisher::<ControlDebug>(topics::FLY_CONTROL_DEBUG.name, &out_qos)?;
    let (wrench_pub, wrench_topic) =
        ros.publisher::<WrenchStamped>(topics::FLY_WRENCH.name, &out_qos)?;
    let stage = params.build().map_err(|e| StartError::Ros(e.to_string()))?;
    ros.log.info(format!(
        "{}; rate feedback {:?}{}; allocation {:?}; stepping on {} with {} / {}, publishing {wrench_topic}",
        if lockstep { "lockstep" } else { "free-run" },
        params.rate_feedback,
        match params.rate_feedback {
            RateFeedback::None => String::new(),
            _ => format!(" from {}", topics.rate),
        },
        params.allocation,
        topics.odom,
        topics.nav,
        topics.twist,
    ));
    let mut ctl = ControlRuntime::new(stage, params.runtime(), topics);

    let mut jumps = ClockJumps::new(&ros.clock);
    let shutdown = shutdown_signal().map_err(|e| StartError::Ros(format!("signals: {e}")))?;
    tokio::pin!(shutdown);
    let mut odoms = messages(Some(&odom_sub));
    let mut twists = messages(twist_sub.as_ref());
    let mut navs = messages(Some(&nav_sub));
    let mut rates = messages(rate_sub.as_ref().map(|(s, _)| s));
    let mut sensing = messages(sensing_sub.as_ref().map(|(s, _)| s));
    let mut decoding = messages(decoding_sub.as_ref().map(|(s, _)| s));
    let mut publish_log = RateLimited::new(Duration::from_secs(2));
    let mut reject_log = RateLimited::new(Duration::from_secs(2));
    let mut last_step = Instant::now();
    let mut wait_log = RateLimited::new(Duration::from_secs(5));
    let mut watchdog = tokio::time::interval(Duration::from_millis(250));

    loop {
        let (input, what) = tokio::select! {
            sig = &mut shutdown => {
                ros.log.info(format!("{sig}: shutting down after {} steps", ctl.steps()));
                break;
            }
            _ = watchdog.tick(), if lockstep => {
                if last_step.elapsed() > Duration::from_secs(1) {
                    if let (Some(what), Some(n)) = (ctl.waiting_for(), wait_log.allow()) {
                        ros.log.warn(format!(
                            "lockstep: {:.1} s since the last step; waiting for {what} ({n} more suppressed)",
                            last_step.elapsed().as_secs_f64()
                        ));
                    }
                }
                continue;
            }
            Some(m) = odoms.next() => (m.map(Input::Odom), "odometry"),
            Some(m) = navs.next() => (m.map(Input::Nav), "NavCommand"),
            Some(m) = twists.next() => (m.map(Input::Twist), "Twist"),
            Some(m) = rates.next() => (m.map(Input::Rate), "Imu"),
            Some(m) = sensing.next() => (m.map(Input::Sensing), "sensing progress"),
            Some(m) = decoding.next() => (m.map(Input::Decoding), "decoding progress"),
        };
        if jumps.jumped() {
            ctl.reset();
            ros.log
                .info("/clock jumped backwards (a plant reset): the controller starts again");
        }
        let out = match input {
            Ok(i) => ctl.on_input(i),
            Err(e) => Output {
                rejected: vec![format!("malformed {what} rejected: {e}")],
                ..Default::default()
            },
        };
        for r in out.rejected {
            if let Some(n) = reject_log.allow() {
                ros.log.warn(format!(
                    "{r} ({n} more suppressed); keeping the last good one"
                ));
            }
        }
        for (wrench, debug) in out.steps {
            publish_logged(
                &debug_pub,
                debug,
                &mut publish_log,
                &ros.log,
                "control debug",
            )
            .await;
            publish_logged(&wrench_pub, wrench, &mut publish_log, &ros.log, "wrench").await;
            last_step = Instant::now();
        }
    }
    ros.shutdown();
    Ok(())
}

fn main() {
    run_node("flight_control", ABOUT, run)
}
