//! Serde mirrors of the ROS 2 messages the haltere nodes use, and the
//! project's own interfaces.
//!
//! Every struct copies its `.msg` field for field, in the same order, because
//! CDR has no field names: the order *is* the wire format. Fixed-size arrays
//! (`float64[9]`, `float64[36]`) are `[f64; N]`, sequences are `Vec<T>`, strings
//! are `String`. A test (`tests/cdr_matches_rclpy.rs`) checks that the bytes
//! ros2-client puts on the wire equal what rclpy's
//! `rclpy.serialization.serialize_message` produces for the same values.
//!
//! # Frames and units
//! SI units throughout. The project's ROS topics use the REP-103 frames:
//! body `base_link` FLU (x forward, y left, z up) and world ENU. The physics
//! crates work in the dissertation's FRD/NED frames; the helpers in
//! [`convert`] go through [`haltere_frames`], the one place that converts
//! between the two. Nothing in this crate re-implements a frame conversion.
//!
//! # Type names
//! Each message implements [`RosType`], which carries its ROS package and
//! type name (`sensor_msgs` / `Imu`), and [`ros2_client::Message`].

pub mod builtin_interfaces;
pub mod convert;
pub mod geometry_msgs;
pub mod haltere_msgs;
pub mod nav_msgs;
pub mod rosgraph_msgs;
pub mod sensor_msgs;
pub mod std_msgs;

mod serde_array;

pub use builtin_interfaces::Time;
pub use geometry_msgs::{
    Point, Pose, PoseWithCovariance, Quaternion, Twist, TwistStamped, TwistWithCovariance, Vector3,
    Wrench, WrenchStamped,
};
pub use haltere_msgs::{HaltereAfferents, HaltereState};
pub use nav_msgs::Odometry;
pub use rosgraph_msgs::Clock;
pub use sensor_msgs::Imu;
pub use std_msgs::Header;

use ros2_client::MessageTypeName;

/// The ROS 2 interface name of a message type.
///
/// `PACKAGE/msg/NAME` is the name rclpy and `ros2 topic` show, e.g.
/// `sensor_msgs/msg/Imu`; on DDS the type is `PACKAGE::msg::dds_::NAME_`.
pub trait RosType: ros2_client::Message {
    /// ROS package, e.g. `"sensor_msgs"`.
    const PACKAGE: &'static str;
    /// Message name within the package, e.g. `"Imu"`.
    const NAME: &'static str;

    /// The name in the form ros2-client's `Node::create_topic` takes.
    fn message_type_name() -> MessageTypeName {
        MessageTypeName::new(Self::PACKAGE, Self::NAME)
    }

    /// `PACKAGE/msg/NAME`, as shown by rclpy's graph API and used by rosbag2.
    fn ros_type_name() -> String {
        format!("{}/msg/{}", Self::PACKAGE, Self::NAME)
    }
}

/// Implements [`RosType`] and [`ros2_client::Message`] for a mirror struct.
macro_rules! ros_type {
    ($t:ty, $package:literal, $name:literal) => {
        impl ros2_client::Message for $t {}
        impl $crate::RosType for $t {
            const PACKAGE: &'static str = $package;
            const NAME: &'static str = $name;
        }
    };
}
pub(crate) use ros_type;
