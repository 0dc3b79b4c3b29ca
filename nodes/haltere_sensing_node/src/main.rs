//! ROS 2 node `haltere_sensing`: body rates in, campaniform afferents out.
//!
//! ```text
//! haltere_sensing [--params-file launch_configs/params/haltere_gyro.params.yaml]
//!                 [-p haltere.natural_freq_hz:=400.0] [-r /fly/imu/truth:=/imu]
//! ```
//!
//! | direction | topic | type | QoS (free-run; `lockstep`: the lockstep profile) |
//! |---|---|---|---|
//! | in | `/fly/imu/truth` | `sensor_msgs/msg/Imu` (REP-145, body FLU) | best-effort, keep-last 100 |
//! | out | `/haltere/right/afferents`, `/haltere/left/afferents` | `haltere_msgs/msg/HaltereAfferents`, one per stroke cycle | reliable, keep-last 100 |
//! | out | `/haltere/right/state`, `/haltere/left/state` (when `publish_state`) | `haltere_msgs/msg/HaltereState`, every `state_decimation` steps | reliable, keep-last 100 |
//! | out | `/lockstep/haltere_sensing` (only with `lockstep`) | `haltere_msgs/msg/LockstepProgress`, after every input Imu | lockstep |
//! | in | `/clock` (under `use_sim_time`) | `rosgraph_msgs/msg/Clock` | best-effort, keep-last 1 |
//!
//! The node is a thin adapter around `haltere_sensing::stage::SensingStage`,
//! the one place the sensing chain is assembled (the embedded closed loop of
//! `flight_sim` calls the same stage with the same messages): the angular
//! velocity of each Imu (REP-103 FLU, rad/s) is converted once to the
//! dissertation's FRD frame, both halteres are integrated on the straight
//! line between samples, and each step's deflections go through the
//! campaniform fields. Each afferents message carries the specific force of
//! the latest accepted input Imu, so `rate_decoding` needs no subscription to
//! the 1 kHz input; with `include_deflection` it also carries θ and dθ/dt.
//!
//! **Lockstep** (`lockstep: true`, `docs/lockstep.md`): the loop topics use
//! `haltere_ros::qos::lockstep_publisher` / `lockstep_subscription`, and
//! after the afferents of every input Imu the node publishes a
//! `LockstepProgress` stamped with that Imu's stamp, `outputs` = afferent
//! pairs published so far (also for a rejected Imu, so the loop never waits
//! for a sample that will not come).
//!
//! Stamps that go backwards, non-finite rates and undecodable messages are
//! rejected with a (rate-limited) log line; the node keeps its state. A
//! change of any parameter restarts the halteres at rest, and so does a
//! `/clock` that jumps backwards (a plant reset; under `use_sim_time`).

use std::time::Duration;

use futures::StreamExt;
use haltere_msgs::topics;
use haltere_msgs::{HaltereAfferents, HaltereState as StateMsg, Header, Imu, LockstepProgress};
use haltere_ros::clock::ClockJumps;
use haltere_ros::log::publish_logged;
use haltere_ros::node::{run_node, StartError};
use haltere_ros::params::FieldError;
use haltere_ros::shutdown::shutdown_signal;
use haltere_ros::{qos, NodeParams, RateLimited, RosNode};
use haltere_sensing::campaniform::CampaniformParams;
use haltere_sensing::stage::{SensingParams, SensingStage};
use haltere_sensing::streaming::{Accepted, StreamParams};
use haltere_sensing::HaltereParams;
use serde::{Deserialize, Serialize};

const ABOUT: &str = "haltere_sensing: integrates both halteres (dissertation Ch. 3) over the body \
rates of a sensor_msgs/Imu stream and publishes campaniform afferents per stroke cycle.";

/// Every parameter of the node (ROS names in brackets): those of
/// [`SensingParams`], plus `lockstep`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensingNodeParams {
    /// The haltere pair [`haltere.*`]: beat and natural frequency (Hz),
    /// damping, stroke amplitude and setback (rad), RK4 step `dt` (s),
    /// stroke form and model.
    pub haltere: HaltereParams,
    /// The campaniform fields [`campaniform.*`]: count, threshold range
    /// (rad), polarity. Stochastic thresholds are not exposed as ROS
    /// parameters.
    pub campaniform: CampaniformParams,
    /// Gap handling of the input stream [`stream.max_interp_gap`,
    /// `stream.reset_gap`], s.
    pub stream: StreamParams,
    /// Publish `HaltereState` on `/haltere/{left,right}/state` [`publish_state`].
    pub publish_state: bool,
    /// Publish the state every this many RK4 steps (≥ 1) [`state_decimation`].
    pub state_decimation: u32,
    /// Fill `theta` / `theta_dot` of the afferents [`include_deflection`], as
    /// the `midstroke` and `demod` decoders of `rate_decoding` need. Off by
    /// default: θ and θ' take a message from about 1.1 kB to 2.7 kB at the
    /// default 100 steps per cycle, which RustDDS then sends in fragments.
    pub include_deflection: bool,
    /// Lockstep with the plant [`lockstep`]: lockstep QoS on the loop topics
    /// and progress on `/lockstep/haltere_sensing` (`docs/lockstep.md`).
    /// Read-only while the node runs.
    pub lockstep: bool,
}

impl Default for SensingNodeParams {
    fn default() -> Self {
        Self::from_stage(&SensingParams::default(), false)
    }
}

impl SensingNodeParams {
    fn from_stage(p: &SensingParams, lockstep: bool) -> Self {
        Self {
            haltere: p.haltere,
            campaniform: p.campaniform,
            stream: p.stream,
            publish_state: p.publish_state,
            state_decimation: p.state_decimation,
            include_deflection: p.include_deflection,
            lockstep,
        }
    }

    /// The stage's parameters.
    pub fn stage(&self) -> SensingParams {
        SensingParams {
            haltere: self.haltere,
            campaniform: self.campaniform,
            stream: self.stream,
            publish_state: self.publish_state,
            state_decimation: self.state_decimation,
            include_deflection: self.include_deflection,
        }
    }
}

impl NodeParams for SensingNodeParams {
    fn validate(&self) -> Result<(), FieldError> {
        self.stage().validate()
    }

    fn read_only(name: &str) -> bool {
        // The QoS of the topics is chosen at start-up.
        name == "lockstep"
    }
}

async fn run(args: haltere_ros::NodeArgs) -> Result<(), StartError> {
    let mut ros = RosNode::<SensingNodeParams>::start("haltere_sensing", args)?;
    let mut params = ros.params.get();
    let lockstep = params.lockstep;
    let (imu_sub, imu_topic) = ros.subscription::<Imu>(
        topics::FLY_IMU_TRUTH.name,
        &qos::loop_subscription(lockstep),
    )?;
    let out_qos = qos::loop_publisher(lockstep);
    let (pub_right, _) =
        ros.publisher::<HaltereAfferents>(topics::HALTERE_RIGHT_AFFERENTS.name, &out_qos)?;
    let (pub_left, _) =
        ros.publisher::<HaltereAfferents>(topics::HALTERE_LEFT_AFFERENTS.name, &out_qos)?;
    let (state_right, _) =
        ros.publisher::<StateMsg>(topics::HALTERE_RIGHT_STATE.name, &qos::sensor_publisher())?;
    let (state_left, _) =
        ros.publisher::<StateMsg>(topics::HALTERE_LEFT_STATE.name, &qos::sensor_publisher())?;
    let progress = if lockstep {
        Some(ros.publisher::<LockstepProgress>(topics::LOCKSTEP_HALTERE_SENSING.name, &out_qos)?)
    } else {
        None
    };
    ros.log.info(format!(
        "subscribed to {imu_topic}{}",
        match &progress {
            Some((_, t)) => format!("; lockstep, progress on {t}"),
            None => String::new(),
        }
    ));

    let mut stage =
        SensingStage::new(params.stage()).map_err(|e| StartError::Ros(e.to_string()))?;
    let mut param_rx = ros.params.subscribe();
    let mut jumps = ClockJumps::new(&ros.clock);
    let shutdown = shutdown_signal().map_err(|e| StartError::Ros(format!("signals: {e}")))?;
    tokio::pin!(shutdown);
    let mut imu_stream = Box::pin(imu_sub.async_stream());

    let mut reject_log = RateLimited::new(Duration::from_secs(2));
    let mut gap_log = RateLimited::new(Duration::from_secs(2));
    let mut publish_log = RateLimited::new(Duration::from_secs(2));
    let (mut received, mut rejected, mut cycles) = (0u64, 0u64, 0u64);
    let name = ros
        .fully_qualified_name()
        .trim_start_matches('/')
        .to_owned();

    loop {
        tokio::select! {
            sig = &mut shutdown => {
                ros.log.info(format!(
                    "{sig}: shutting down after {received} Imu samples ({rejected} rejected), {cycles} stroke cycles published"
                ));
                break;
            }
            changed = param_rx.changed() => {
                if changed.is_err() { continue; }
                params = param_rx.borrow_and_update().clone();
                match SensingStage::new(params.stage()) {
                    Ok(s) => {
                        stage = s;
                        ros.log.info("parameters changed: the halteres restart at rest with the next sample");
                    }
                    Err(e) => ros.log.error(format!("parameters changed but unusable ({e}); keeping the old ones")),
                }
            }
            item = imu_stream.next() => {
                let (imu, _info) = match item {
                    Some(Ok(x)) => x,
                    Some(Err(e)) => {
                        rejected += 1;
                        if let Some(n) = reject_log.allow() {
                            ros.log.warn(format!("malformed Imu on {imu_topic} rejected: {e:?} ({n} more suppressed)"));
                        }
                        continue;
                    }
                    None => break,
                };
                received += 1;
                if jumps.jumped() {
                    stage.reset();
                    ros.log.info("/clock jumped backwards (a plant reset): the halteres restart at rest");
                }
                match stage.push(&imu) {
                    Err(e) => {
                        rejected += 1;
                        if let Some(n) = reject_log.allow() {
                            ros.log.warn(format!("Imu rejected: {e} ({n} more suppressed); keeping the last good state"));
                        }
                    }
                    Ok(out) => {
                        match out.accepted {
                            Some(Accepted::Held { gap, .. }) => {
                                if let Some(n) = gap_log.allow() {
                                    ros.log.warn(format!("gap of {gap:.3} s in {imu_topic} (> stream.max_interp_gap): held the last rate ({n} more suppressed)"));
                                }
                            }
                            Some(Accepted::Restarted { gap }) => {
                                ros.log.warn(format!("gap of {gap:.3} s in {imu_topic} (> stream.reset_gap): halteres restarted at rest"));
                            }
                            _ => {}
                        }
                        for [right, left] in out.states {
                            publish_logged(&state_right, right, &mut publish_log, &ros.log, "state").await;
                            publish_logged(&state_left, left, &mut publish_log, &ros.log, "state").await;
                        }
                        for [right, left] in out.afferents {
                            cycles += 1;
                            publish_logged(&pub_right, right, &mut publish_log, &ros.log, "afferents").await;
                            publish_logged(&pub_left, left, &mut publish_log, &ros.log, "afferents").await;
                        }
                    }
                }
                if let Some((p, _)) = &progress {
                    // A stamp that is no time (nanosec ≥ 10⁹) cannot name a step.
                    if imu.header.stamp.nanosec < 1_000_000_000 {
                        let m = LockstepProgress {
                            header: Header::new(imu.header.stamp, name.as_str()),
                            inputs: received,
                            outputs: stage.published(),
                        };
                        publish_logged(p, m, &mut publish_log, &ros.log, "lockstep progress").await;
                    }
                }
            }
        }
    }
    ros.shutdown();
    Ok(())
}

fn main() {
    run_node("haltere_sensing", ABOUT, run)
}
