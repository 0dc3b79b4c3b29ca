//! ROS 2 node `behaviour`: the fly's navigation (§5.2.1, eqs. 5-5 to 5-14).
//!
//! ```text
//! behaviour [--params-file launch_configs/params/fly.params.yaml] [-p seed:=3]
//!           [-p scenario_file:=launch_configs/scenarios/arena_seed1.yaml] [-p lockstep:=true]
//! ```
//!
//! | direction | topic | type | QoS (free-run; `lockstep`: the lockstep profile) |
//! |---|---|---|---|
//! | in | `/fly/odom` | `nav_msgs/msg/Odometry` (pose ENU, twist body FLU) | best-effort, keep-last 100 |
//! | out | `/fly/cmd_vel` | `geometry_msgs/msg/Twist` (REP-103 body: `linear.x` forward, `linear.z` climb, `angular.z` yaw rate, + = left), one per odometry | reliable, keep-last 100 |
//! | out | `/fly/nav_command` | `haltere_msgs/msg/NavCommand` (world ENU direction, σ_obs, take-off), one per odometry, stamped like it | reliable, keep-last 100 |
//! | in | `/clock` (under `use_sim_time`) | `rosgraph_msgs/msg/Clock` | best-effort, keep-last 1 |
//!
//! A thin adapter around `behaviour::stage::BehaviourStage`, which the
//! embedded closed loop (`flight_sim`) calls with the same messages. The
//! node reads the same scenario as the plant: give both the same
//! `scenario_file`, or the same `seed` (`Scenario::random(seed,
//! GeneratorParams::default())`, as `haltere fly --seed`); `haltere launch
//! --seed/--scenario` passes it to both.
//!
//! Every odometry is answered with a Twist, then a NavCommand (in lockstep
//! too: the node never waits, `docs/lockstep.md`). A non-finite odometry is
//! rejected with a rate-limited log line and the brain keeps its state. A
//! `/clock` that jumps backwards (a plant reset; under `use_sim_time`) puts
//! the fly back on the ground, not activated.

use std::time::Duration;

use behaviour::stage::{BehaviourStage, BehaviourStageParams};
use behaviour::{BehaviourParams, GeneratorParams, Scenario};
use futures::StreamExt;
use haltere_msgs::topics;
use haltere_msgs::{NavCommand, Odometry, Twist};
use haltere_ros::clock::ClockJumps;
use haltere_ros::log::publish_logged;
use haltere_ros::node::{run_node, StartError};
use haltere_ros::params::FieldError;
use haltere_ros::shutdown::shutdown_signal;
use haltere_ros::{qos, NodeParams, RateLimited, RosNode};
use serde::{Deserialize, Serialize};

const ABOUT: &str = "behaviour: the fly's navigation of dissertation §5.2.1 (olfactory take-off, \
target attraction, looming obstacle avoidance). Answers every /fly/odom with a \
geometry_msgs/Twist on /fly/cmd_vel and a haltere_msgs/NavCommand on /fly/nav_command.";

/// Every parameter of the node: the scenario (as the plant's), those of
/// [`BehaviourStageParams`], and `lockstep`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BehaviourNodeParams {
    /// Scenario YAML (`behaviour::Scenario`); empty: the random arena of
    /// `seed`. Must be the plant's.
    pub scenario_file: String,
    /// Seed of the random arena, when `scenario_file` is empty. Must be the
    /// plant's.
    pub seed: u64,
    /// The decision logic of §5.2.1 [`behaviour.*`].
    pub behaviour: BehaviourParams,
    /// Speed a unit direction maps to in the Twist, m/s.
    pub twist_speed_m_s: f64,
    /// Gain from heading error to the Twist's yaw rate, 1/s.
    pub twist_yaw_gain_per_s: f64,
    /// Lockstep QoS on `/fly/odom`, `/fly/cmd_vel` and `/fly/nav_command`
    /// (`docs/lockstep.md`). Read-only.
    pub lockstep: bool,
}

impl Default for BehaviourNodeParams {
    fn default() -> Self {
        let p = BehaviourStageParams::default();
        Self {
            scenario_file: String::new(),
            seed: 1,
            behaviour: p.behaviour,
            twist_speed_m_s: p.twist_speed_m_s,
            twist_yaw_gain_per_s: p.twist_yaw_gain_per_s,
            lockstep: false,
        }
    }
}

impl BehaviourNodeParams {
    pub fn stage_params(&self) -> BehaviourStageParams {
        BehaviourStageParams {
            behaviour: self.behaviour,
            twist_speed_m_s: self.twist_speed_m_s,
            twist_yaw_gain_per_s: self.twist_yaw_gain_per_s,
        }
    }

    /// The scenario of `scenario_file`, or the random arena of `seed`.
    pub fn scenario(&self) -> Result<Scenario, FieldError> {
        if self.scenario_file.trim().is_empty() {
            return Ok(Scenario::random(self.seed, &GeneratorParams::default()));
        }
        Scenario::from_yaml_file(&self.scenario_file)
            .map_err(|e| FieldError::new("scenario_file", format!("{}: {e}", self.scenario_file)))
    }

    /// The stage, with its scenario read and validated.
    pub fn build(&self) -> Result<BehaviourStage, FieldError> {
        let scenario = self.scenario()?;
        BehaviourStage::new(self.stage_params(), scenario).map_err(|e| {
            let f = e.field.as_str();
            if f.starts_with("behaviour") || f.starts_with("twist_") {
                e
            } else if self.scenario_file.trim().is_empty() {
                e.within("seed")
            } else {
                e.within("scenario_file")
            }
        })
    }
}

impl NodeParams for BehaviourNodeParams {
    fn validate(&self) -> Result<(), FieldError> {
        if self.seed > i64::MAX as u64 {
            return Err(FieldError::new("seed", "must fit in a ROS integer (int64)"));
        }
        // Reads the scenario file: a bad one stops the node at start-up.
        self.build().map(|_| ())
    }

    fn read_only(name: &str) -> bool {
        // The scenario must stay the plant's; the QoS is set at start-up.
        matches!(name, "scenario_file" | "seed" | "lockstep")
    }
}

async fn run(args: haltere_ros::NodeArgs) -> Result<(), StartError> {
    let mut ros = RosNode::<BehaviourNodeParams>::start("behaviour", args)?;
    let params = ros.params.get();
    let lockstep = params.lockstep;
    let mut stage = params.build().map_err(|e| StartError::Ros(e.to_string()))?;
    let (odom_sub, odom_topic) =
        ros.subscription::<Odometry>(topics::FLY_ODOM.name, &qos::loop_subscription(lockstep))?;
    let out_qos = qos::loop_publisher(lockstep);
    let (twist_pub, twist_topic) = ros.publisher::<Twist>(topics::FLY_CMD_VEL.name, &out_qos)?;
    let (nav_pub, nav_topic) =
        ros.publisher::<NavCommand>(topics::FLY_NAV_COMMAND.name, &out_qos)?;
    ros.log.info(format!(
        "scenario {:?} ({} cylinders); answering {odom_topic} on {twist_topic} and {nav_topic}{}",
        stage.scenario().name,
        stage.scenario().obstacles.len(),
        if lockstep { " (lockstep QoS)" } else { "" }
    ));

    let mut param_rx = ros.params.subscribe();
    let mut jumps = ClockJumps::new(&ros.clock);
    let shutdown = shutdown_signal().map_err(|e| StartError::Ros(format!("signals: {e}")))?;
    tokio::pin!(shutdown);
    let mut odoms = Box::pin(odom_sub.async_stream());
    let mut reject_log = RateLimited::new(Duration::from_secs(2));
    let mut publish_log = RateLimited::new(Duration::from_secs(2));
    let (mut received, mut rejected) = (0u64, 0u64);
    let mut active = false;

    loop {
        tokio::select! {
            sig = &mut shutdown => {
                ros.log.info(format!("{sig}: shutting down after {received} odometry samples ({rejected} rejected)"));
                break;
            }
            changed = param_rx.changed() => {
                if changed.is_err() { continue; }
                let p = param_rx.borrow_and_update().clone();
                match p.build() {
                    Ok(s) => {
                        stage = s;
                        active = false;
                        ros.log.info("parameters changed: the fly's brain starts again (on the ground)");
                    }
                    Err(e) => ros.log.error(format!("parameters changed but unusable ({e}); keeping the old ones")),
                }
            }
            item = odoms.next() => {
                let odom = match item {
                    Some(Ok((m, _))) => m,
                    Some(Err(e)) => {
                        rejected += 1;
                        if let Some(n) = reject_log.allow() {
                            ros.log.warn(format!("malformed odometry on {odom_topic} rejected: {e:?} ({n} more suppressed)"));
                        }
                        continue;
                    }
                    None => break,
                };
                received += 1;
                if jumps.jumped() {
                    stage.reset();
                    active = false;
                    ros.log.info("/clock jumped backwards (a plant reset): the brain starts again");
                }
                match stage.step(&odom) {
                    Ok((twist, nav)) => {
                        if nav.active && !active {
                            ros.log.info(format!(
                                "take-off at t = {:.3} s: the fly smells the target ({:.2} m away)",
                                odom.header.stamp.as_secs_f64(), nav.target_range
                            ));
                        }
                        active = nav.active;
                        publish_logged(&twist_pub, twist, &mut publish_log, &ros.log, &twist_topic).await;
                        publish_logged(&nav_pub, nav, &mut publish_log, &ros.log, &nav_topic).await;
                    }
                    Err(e) => {
                        rejected += 1;
                        if let Some(n) = reject_log.allow() {
                            ros.log.warn(format!("{e} ({n} more suppressed); keeping the last good state"));
                        }
                    }
                }
            }
        }
    }
    ros.shutdown();
    Ok(())
}

fn main() {
    run_node("behaviour", ABOUT, run)
}
