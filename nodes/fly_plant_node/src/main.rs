//! ROS 2 node `fly_plant`: the 6DOF fly of (5-1)–(5-4) in its arena
//! (§5.2.4). It owns sim time.
//!
//! ```text
//! fly_plant [--params-file launch_configs/params/fly.params.yaml] [-p seed:=3]
//!           [-p scenario_file:=launch_configs/scenarios/arena_seed1.yaml] [-p mode:=lockstep]
//! ```
//!
//! | direction | topic | type | QoS (free-run; `mode: lockstep`: the lockstep profile on the loop topics) |
//! |---|---|---|---|
//! | in | `/fly/wrench` | `geometry_msgs/msg/WrenchStamped` (body FLU, N, N·m) | best-effort, keep-last 100 (loop) |
//! | out | `/clock` | `rosgraph_msgs/msg/Clock`, every exchange step in free-run, `lockstep.clock_rate_hz` (100 Hz) in lockstep | reliable, keep-last 1 |
//! | out | `/fly/imu/truth` | `sensor_msgs/msg/Imu`: true body rates, attitude, specific force; every exchange step | reliable, keep-last 100 (loop) |
//! | out | `/fly/odom` | `nav_msgs/msg/Odometry`: pose in `odom` (ENU), twist in `base_link` (FLU); every exchange step | reliable, keep-last 100 (loop) |
//! | out | `/fly/state` | `diagnostic_msgs/msg/DiagnosticStatus` (`PlantStatus`) | reliable, keep-last 100 (loop) |
//! | out | `/tf` | `tf2_msgs/msg/TFMessage`: `odom` → `base_link` at `viewer_rate_hz` | reliable, keep-last 100 |
//! | out | `/arena/markers` | `visualization_msgs/msg/MarkerArray`: cylinders, target, bounds | reliable, transient-local, keep-last 1 |
//! | service | `~/reset` | `std_srvs/srv/Trigger`: the scenario again from t = 0 (free-run) | |
//! | service | `~/pause` | `std_srvs/srv/SetBool`: hold (true) or release (false) time (free-run) | |
//!
//! A thin adapter around `fly_plant::stage::PlantStage`, which the embedded
//! closed loop (`flight_sim`) calls with the same messages. Exchange step k
//! is at `t_k = k · step_s · exchange_substeps` (integer ns); each message
//! about step k is stamped `t_k`.
//!
//! * **Lockstep** (`mode: lockstep`, `docs/lockstep.md`): publish step k,
//!   wait for the `/fly/wrench` stamped `t_k` (other stamps are dropped with
//!   a log line), step, publish k + 1. The first wrench may take
//!   `lockstep.start_timeout_s`, every later one `lockstep.step_timeout_s`;
//!   a time-out ends the node with exit code 3 and an error naming
//!   `/fly/wrench`. With `lockstep.wait_for_collector` the first step also
//!   waits for a `LockstepProgress` on `/lockstep/collector` (a recorder
//!   that must have the whole flight is receiving). At the end of the flight it publishes the final
//!   odometry, Imu and state (outcome set), lingers
//!   `lockstep.end_linger_s` so that reliable readers get them, and exits 0.
//! * **Free-run** (`mode: free_run`): steps at `real_time_factor` × wall
//!   time with the latest wrench held, whatever its stamp. When no wrench
//!   has arrived for `wrench_timeout_s` of wall time it applies the
//!   failsafe: the resting wrench (the weight carried by the wings, no
//!   torque, no forward force), says so in its log and with `failsafe: true`
//!   on `/fly/state`. `~/reset` restarts the scenario at t = 0 (and
//!   re-publishes the markers), `~/pause` holds time. When the flight ends
//!   the node keeps publishing its final state until a reset or SIGINT.
//!
//! A non-finite wrench (or one with a bad stamp) is rejected with a
//! rate-limited log line and the last good one is kept. In free-run a
//! wrench's stamp must not be later than the plant's time and follows
//! `haltere_msgs::stamp_guard` (no repeat or step back; a jump of more than
//! 1 s only after 5 consecutive wrenches confirm it); rejected wrenches do
//! not hold off the failsafe. An invalid
//! parameter, scenario or species file stops the node at start-up with exit
//! code 2, naming the parameter.

mod loops;
mod outputs;
mod params;

use std::collections::HashMap;
use std::time::Instant;

use fly_plant::runtime::{FreeRun, Lockstep, Mode};
use haltere_msgs::std_srvs::{SetBool, Trigger};
use haltere_msgs::topics;
use haltere_msgs::{
    Clock, DiagnosticStatus, Imu, LockstepProgress, MarkerArray, Odometry, TFMessage, WrenchStamped,
};
use haltere_ros::node::{run_node, ServiceServer, StartError};
use haltere_ros::shutdown::shutdown_signal;
use haltere_ros::{qos, RosNode};
use ros2_client::Subscription;

use loops::{free_run, lockstep_run};
use outputs::{publish_limit, Outputs};
pub use params::{load_scenario, load_species, PlantNodeParams};

const ABOUT: &str =
    "fly_plant: the 6DOF fly of dissertation Ch. 5 in its arena. It owns sim time: \
publishes /clock, /fly/imu/truth, /fly/odom, /fly/state, /tf and /arena/markers, and steps on \
/fly/wrench, in lockstep (mode:=lockstep) or paced at real_time_factor (mode:=free_run).";

/// The plant's inputs besides the wrench.
pub(crate) struct Inputs {
    pub wrench: Subscription<WrenchStamped>,
    pub reset: ServiceServer<Trigger>,
    pub pause: ServiceServer<SetBool>,
    /// The collector's start signal (lockstep, `lockstep.wait_for_collector`)
    /// or the decoder's progress (free-run, `start.wait_for_decoder`).
    pub progress: Option<Subscription<LockstepProgress>>,
}

async fn run(args: haltere_ros::NodeArgs) -> Result<(), StartError> {
    let mut ros = RosNode::<PlantNodeParams>::start("fly_plant", args)?;
    let params = ros.params.get();
    let lockstep = params.mode == Mode::Lockstep;
    let stage = params.build().map_err(|e| StartError::Ros(e.to_string()))?;

    let loop_qos = qos::loop_publisher(lockstep);
    let (wrench, wrench_topic) = ros.subscription::<WrenchStamped>(
        topics::FLY_WRENCH.name,
        &qos::loop_subscription(lockstep),
    )?;
    let mut out = Outputs {
        clock: ros
            .publisher::<Clock>(topics::CLOCK.name, &qos::clock_publisher())?
            .0,
        imu: ros
            .publisher::<Imu>(topics::FLY_IMU_TRUTH.name, &loop_qos)?
            .0,
        odom: ros
            .publisher::<Odometry>(topics::FLY_ODOM.name, &loop_qos)?
            .0,
        state: ros
            .publisher::<DiagnosticStatus>(topics::FLY_STATE.name, &loop_qos)?
            .0,
        tf: ros
            .publisher::<TFMessage>(topics::TF.name, &qos::sensor_publisher())?
            .0,
        markers: ros
            .publisher::<MarkerArray>(topics::ARENA_MARKERS.name, &qos::latched_publisher())?
            .0,
        log: publish_limit(),
        name: ros
            .fully_qualified_name()
            .trim_start_matches('/')
            .to_owned(),
        limits: HashMap::new(),
    };
    let (reset, reset_name) = ros.private_server::<Trigger>("reset")?;
    let (pause, pause_name) = ros.private_server::<SetBool>("pause")?;
    let progress_topic = match lockstep {
        true if params.lockstep.wait_for_collector => Some(topics::LOCKSTEP_COLLECTOR.name),
        false if params.start.barrier && params.start.wait_for_decoder => {
            Some(topics::LOCKSTEP_RATE_DECODING.name)
        }
        _ => None,
    };
    let progress = match progress_topic {
        Some(t) => Some(
            ros.subscription::<LockstepProgress>(t, &qos::lockstep_subscription())?
                .0,
        ),
        None => None,
    };
    let inputs = Inputs {
        wrench,
        reset,
        pause,
        progress,
    };
    let sc = stage.scenario();
    ros.log.info(format!(
        "{} mode; scenario {:?} ({} cylinders, {:.1} s), exchange period {} ns; \
         stepping on {wrench_topic}; services {reset_name}, {pause_name}",
        if lockstep { "lockstep" } else { "free-run" },
        sc.name,
        sc.obstacles.len(),
        sc.duration_s,
        stage.params().exchange_period_ns(),
    ));
    out.markers_now(&stage, &ros.log).await;

    let shutdown = shutdown_signal().map_err(|e| StartError::Ros(format!("signals: {e}")))?;
    let mut shutdown = Box::pin(shutdown);
    let end = if lockstep {
        let collector = ros.topic_name(topics::LOCKSTEP_COLLECTOR.name);
        let (m, first) = Lockstep::new(
            stage,
            params.lockstep,
            params.viewer_rate_hz,
            &wrench_topic,
            collector,
            Instant::now(),
        );
        lockstep_run(&ros, m, first, &mut out, &inputs, shutdown.as_mut()).await
    } else {
        let (m, first) = FreeRun::new(stage, params.free_run(), &wrench_topic, Instant::now());
        free_run(&ros, m, first, &mut out, &inputs, shutdown.as_mut()).await
    };
    if let Err(e) = &end {
        ros.log.error(e.to_string());
    }
    ros.shutdown();
    end
}

fn main() {
    run_node("fly_plant", ABOUT, run)
}
