//! The topics of the flight graph, each declared once: its default name, its
//! message type and the node that publishes it.
//!
//! The nodes, `haltere fly --graph`, `haltere record`, `haltere foxglove` and
//! the bag schema take their topic names from here, and a test
//! (`tests/topic_docs.rs`) checks the topic tables of `docs/lockstep.md` and
//! `docs/ros_gyro.md` against [`ALL`]. Every name is a default: a node's
//! `-r FROM:=TO` remaps it at run time.
//!
//! The type of a topic is a [`RosType`] mirror of this crate, so the name a
//! topic is declared with is the one its publisher uses on the wire
//! (`PACKAGE/msg/NAME`, [`Topic::ros_type_name`]).

use crate::{
    Clock, ControlDebug, DiagnosticArray, DiagnosticStatus, HaltereAfferents, HaltereRateCycle,
    HaltereState, Imu, LockstepProgress, MarkerArray, NavCommand, Odometry, RosType, TFMessage,
    Twist, WrenchStamped,
};

/// The node of the graph that publishes a topic.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Publisher {
    /// `fly_plant`: the 6DOF fly and the owner of sim time.
    FlyPlant,
    /// `haltere_sensing`: the halteres and their campaniform afferents.
    HaltereSensing,
    /// `rate_decoding`: the spike decoder, the haltere gyro's output.
    RateDecoding,
    /// `behaviour`: navigation.
    Behaviour,
    /// `flight_control`: the controller that closes the loop.
    FlightControl,
    /// A collector outside the five nodes (`haltere fly --graph`, a test).
    Collector,
}

impl Publisher {
    /// The node's default name (`fly_plant`, …); `collector` for a collector.
    pub const fn node_name(self) -> &'static str {
        match self {
            Publisher::FlyPlant => "fly_plant",
            Publisher::HaltereSensing => "haltere_sensing",
            Publisher::RateDecoding => "rate_decoding",
            Publisher::Behaviour => "behaviour",
            Publisher::FlightControl => "flight_control",
            Publisher::Collector => "collector",
        }
    }
}

/// One topic of the graph.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Topic {
    /// The default name, e.g. `/fly/odom`.
    pub name: &'static str,
    /// The ROS package of the message type, e.g. `nav_msgs`.
    pub package: &'static str,
    /// The message type within the package, e.g. `Odometry`.
    pub type_name: &'static str,
    /// The node that publishes it.
    pub publisher: Publisher,
}

impl Topic {
    /// A topic carrying message type `T`.
    pub const fn of<T: RosType>(name: &'static str, publisher: Publisher) -> Topic {
        Topic {
            name,
            package: T::PACKAGE,
            type_name: T::NAME,
            publisher,
        }
    }

    /// `PACKAGE/msg/NAME`, e.g. `nav_msgs/msg/Odometry`, as rclpy, `ros2
    /// topic` and rosbag2 write it.
    pub fn ros_type_name(&self) -> String {
        format!("{}/msg/{}", self.package, self.type_name)
    }

    /// Whether `T` is this topic's message type.
    pub fn carries<T: RosType>(&self) -> bool {
        T::PACKAGE == self.package && T::NAME == self.type_name && T::INTERFACE == "msg"
    }
}

use Publisher::*;

/// Sim time (`rosgraph_msgs/msg/Clock`).
pub const CLOCK: Topic = Topic::of::<Clock>("/clock", FlyPlant);
/// The true body angular velocity, specific force and orientation.
pub const FLY_IMU_TRUTH: Topic = Topic::of::<Imu>("/fly/imu/truth", FlyPlant);
/// Pose in the world frame, twist in the body frame.
pub const FLY_ODOM: Topic = Topic::of::<Odometry>("/fly/odom", FlyPlant);
/// The plant's status: flight phase, outcome, failsafe.
pub const FLY_STATE: Topic = Topic::of::<DiagnosticStatus>("/fly/state", FlyPlant);
/// World → body transform, for viewers.
pub const TF: Topic = Topic::of::<TFMessage>("/tf", FlyPlant);
/// Obstacles, target and bounds, transient-local, for viewers.
pub const ARENA_MARKERS: Topic = Topic::of::<MarkerArray>("/arena/markers", FlyPlant);
/// The right haltere's campaniform afferents, one message per stroke cycle.
pub const HALTERE_RIGHT_AFFERENTS: Topic =
    Topic::of::<HaltereAfferents>("/haltere/right/afferents", HaltereSensing);
/// The left haltere's campaniform afferents, one message per stroke cycle.
pub const HALTERE_LEFT_AFFERENTS: Topic =
    Topic::of::<HaltereAfferents>("/haltere/left/afferents", HaltereSensing);
/// The right haltere's state (with `publish_state`).
pub const HALTERE_RIGHT_STATE: Topic =
    Topic::of::<HaltereState>("/haltere/right/state", HaltereSensing);
/// The left haltere's state (with `publish_state`).
pub const HALTERE_LEFT_STATE: Topic =
    Topic::of::<HaltereState>("/haltere/left/state", HaltereSensing);
/// `haltere_sensing`'s lockstep progress.
pub const LOCKSTEP_HALTERE_SENSING: Topic =
    Topic::of::<LockstepProgress>("/lockstep/haltere_sensing", HaltereSensing);
/// The decoded body rates, one message per stroke cycle.
pub const HALTERE_IMU: Topic = Topic::of::<Imu>("/haltere/imu", RateDecoding);
/// The decoded rate with its stroke cycle, for collectors.
pub const HALTERE_RATE_CYCLE: Topic =
    Topic::of::<HaltereRateCycle>("/haltere/rate_cycle", RateDecoding);
/// `rate_decoding`'s readiness and lockstep progress.
pub const LOCKSTEP_RATE_DECODING: Topic =
    Topic::of::<LockstepProgress>("/lockstep/rate_decoding", RateDecoding);
/// The decoder's diagnostics, about 1 Hz of wall time.
pub const DIAGNOSTICS: Topic = Topic::of::<DiagnosticArray>("/diagnostics", RateDecoding);
/// The body-frame velocity command (REP-103).
pub const FLY_CMD_VEL: Topic = Topic::of::<Twist>("/fly/cmd_vel", Behaviour);
/// What a Twist cannot carry, stamped with the step it answers.
pub const FLY_NAV_COMMAND: Topic = Topic::of::<NavCommand>("/fly/nav_command", Behaviour);
/// The controller's internals, every step.
pub const FLY_CONTROL_DEBUG: Topic = Topic::of::<ControlDebug>("/fly/control_debug", FlightControl);
/// Body-frame force and torque, stamped with the odometry it answers.
pub const FLY_WRENCH: Topic = Topic::of::<WrenchStamped>("/fly/wrench", FlightControl);
/// A collector's start signal to the lockstep plant.
pub const LOCKSTEP_COLLECTOR: Topic =
    Topic::of::<LockstepProgress>("/lockstep/collector", Collector);

/// Every topic of the graph, in the order of the data flow.
pub const ALL: [Topic; 20] = [
    CLOCK,
    FLY_IMU_TRUTH,
    FLY_ODOM,
    FLY_STATE,
    TF,
    ARENA_MARKERS,
    HALTERE_RIGHT_AFFERENTS,
    HALTERE_LEFT_AFFERENTS,
    HALTERE_RIGHT_STATE,
    HALTERE_LEFT_STATE,
    LOCKSTEP_HALTERE_SENSING,
    HALTERE_IMU,
    HALTERE_RATE_CYCLE,
    LOCKSTEP_RATE_DECODING,
    DIAGNOSTICS,
    FLY_CMD_VEL,
    FLY_NAV_COMMAND,
    FLY_CONTROL_DEBUG,
    FLY_WRENCH,
    LOCKSTEP_COLLECTOR,
];

/// The topic of this default name, if it is one of [`ALL`].
pub fn by_name(name: &str) -> Option<Topic> {
    ALL.into_iter().find(|t| t.name == name)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashSet;

    #[test]
    fn names_are_unique_absolute_and_found() {
        assert_eq!(ALL.len(), 20);
        let names: HashSet<&str> = ALL.iter().map(|t| t.name).collect();
        assert_eq!(names.len(), ALL.len(), "a name declared twice");
        for t in ALL {
            assert!(t.name.starts_with('/'), "{}", t.name);
            assert!(!t.name.ends_with('/'), "{}", t.name);
            assert_eq!(by_name(t.name), Some(t));
        }
        assert_eq!(by_name("/chatter"), None);
    }

    #[test]
    fn type_names_are_the_mirrors() {
        assert_eq!(FLY_ODOM.ros_type_name(), "nav_msgs/msg/Odometry");
        assert_eq!(
            FLY_WRENCH.ros_type_name(),
            "geometry_msgs/msg/WrenchStamped"
        );
        assert_eq!(
            LOCKSTEP_COLLECTOR.ros_type_name(),
            "haltere_msgs/msg/LockstepProgress"
        );
        assert!(FLY_IMU_TRUTH.carries::<Imu>());
        assert!(!FLY_IMU_TRUTH.carries::<Odometry>());
        for t in ALL {
            assert!(
                crate::definition(&t.ros_type_name()).is_some(),
                "{}: no definition for {}",
                t.name,
                t.ros_type_name()
            );
        }
    }
}
