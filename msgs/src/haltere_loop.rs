//! The project's closed-loop interfaces, mirrors of `msg/NavCommand.msg`,
//! `msg/ControlDebug.msg`, `msg/LockstepProgress.msg` and
//! `msg/HaltereRateCycle.msg` (ROS package `haltere_msgs`). Field order is
//! the `.msg` order; each field's unit and frame is stated there and below.

use serde::{Deserialize, Serialize};

use crate::{ros_type, Header, Time, Vector3};

/// `haltere_msgs/msg/NavCommand`: what the behaviour wants beyond its Twist,
/// for the plant step it answers.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct NavCommand {
    /// `stamp`: the `/fly/odom` sample answered; `frame_id`: `odom` (ENU).
    pub header: Header,
    /// Desired flight direction, world ENU, a unit vector or zero.
    pub direction: Vector3,
    /// Σσ_obs of the three nearest obstacles, eq. (5-11).
    pub sigma_obs: f64,
    /// Range to the target, m.
    pub target_range: f64,
    /// Take-off: the fly has smelled the target (§5.2.4).
    pub active: bool,
}
ros_type!(
    NavCommand,
    "haltere_msgs",
    "NavCommand",
    include_str!("../msg/NavCommand.msg")
);

/// `haltere_msgs/msg/ControlDebug`: the controller's internals of one step.
/// Vectors are body FLU (REP-103).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct ControlDebug {
    /// `stamp`: the plant step answered; `frame_id`: `base_link`.
    pub header: Header,
    /// Flying (false: resting on the ground).
    pub active: bool,
    /// Commanded torque after the tanh limits, N·m.
    pub torque_command: Vector3,
    /// Damping part `−K_d ω̂`, N·m.
    pub torque_damping: Vector3,
    /// Rate estimate used by the damping, rad/s; NaN when none.
    pub rate_feedback: Vector3,
    /// Upward force applied minus commanded after allocation, N (body +z).
    pub force_up_error: f64,
    /// Bank-to-turn active.
    pub bank_to_turn: bool,
    /// Commanded heading, rad, ENU yaw.
    pub heading_command: f64,
    /// Commanded roll, rad, about body x.
    pub roll_command: f64,
}
ros_type!(
    ControlDebug,
    "haltere_msgs",
    "ControlDebug",
    include_str!("../msg/ControlDebug.msg")
);

/// `haltere_msgs/msg/LockstepProgress`: a loop node has finished with the
/// plant step `header.stamp` and has published `outputs` data messages.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct LockstepProgress {
    /// `stamp`: the plant step; `frame_id`: the node's name.
    pub header: Header,
    /// Input data messages processed since the start.
    pub inputs: u64,
    /// Data messages published since the start.
    pub outputs: u64,
}
ros_type!(
    LockstepProgress,
    "haltere_msgs",
    "LockstepProgress",
    include_str!("../msg/LockstepProgress.msg")
);

/// `haltere_msgs/msg/HaltereRateCycle`: one decoded stroke cycle with its span.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct HaltereRateCycle {
    /// `stamp`: mid-cycle (as `/haltere/imu`); `frame_id`: body FLU frame.
    pub header: Header,
    /// Stroke cycle index from the start of the run.
    pub stroke_cycle: u32,
    /// Sim time of the start of the cycle.
    pub start: Time,
    /// Sim time of the end of the cycle.
    pub end: Time,
    /// Stamp of the latest input Imu accepted when the afferents were sent.
    pub available: Time,
    /// Decoded body angular velocity, rad/s, body FLU.
    pub angular_velocity: Vector3,
}
ros_type!(
    HaltereRateCycle,
    "haltere_msgs",
    "HaltereRateCycle",
    include_str!("../msg/HaltereRateCycle.msg")
);
