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
//! # Type names and definitions
//! Each message implements [`RosType`]: its ROS package and type name
//! (`sensor_msgs` / `Imu`) and its `.msg` definition text
//! ([`RosType::DEFINITION`], what a rosbag2 `ros2msg` schema is made of;
//! [`definition`] looks one up by name). Service types implement
//! [`RosService`] (`std_srvs`).
//!
//! # Features
//! * `ros2` (off by default): `impl ros2_client::Message` for every mirror,
//!   [`RosType`] gets `ros2_client::Message` as a supertrait and
//!   `message_type_name()` (for `Node::create_topic`), [`RosService`] gets
//!   `service_type_name()`. Without it the crate depends on no DDS crate
//!   (no ros2-client, rustdds or tokio), so DDS-free libraries can use the
//!   mirrors; the node packages enable it.

pub mod builtin_interfaces;
pub mod convert;
pub mod diagnostic_msgs;
pub mod geometry_msgs;
pub mod haltere_loop;
pub mod haltere_msgs;
pub mod nav_msgs;
pub mod rosgraph_msgs;
pub mod sensor_msgs;
pub mod stamp_guard;
pub mod std_msgs;
pub mod std_srvs;
pub mod tf2_msgs;
pub mod topics;
pub mod validate;
pub mod visualization_msgs;

mod serde_array;

pub use builtin_interfaces::{Duration, Time};
pub use diagnostic_msgs::{DiagnosticArray, DiagnosticStatus, KeyValue};
pub use geometry_msgs::{
    Point, Pose, PoseWithCovariance, Quaternion, Transform, TransformStamped, Twist, TwistStamped,
    TwistWithCovariance, Vector3, Wrench, WrenchStamped,
};
pub use haltere_loop::{ControlDebug, HaltereRateCycle, LockstepProgress, NavCommand};
pub use haltere_msgs::{HaltereAfferents, HaltereState};
pub use nav_msgs::Odometry;
pub use rosgraph_msgs::Clock;
pub use sensor_msgs::{CompressedImage, Imu};
pub use std_msgs::{ColorRGBA, Header};
pub use tf2_msgs::TFMessage;
pub use visualization_msgs::{Marker, MarkerArray};

mod sealed {
    /// `ros2_client::Message` with the `ros2` feature, nothing without it.
    #[cfg(feature = "ros2")]
    pub trait MaybeMessage: ros2_client::Message {}
    #[cfg(feature = "ros2")]
    impl<T: ros2_client::Message> MaybeMessage for T {}

    /// `ros2_client::Message` with the `ros2` feature, nothing without it.
    #[cfg(not(feature = "ros2"))]
    pub trait MaybeMessage {}
    #[cfg(not(feature = "ros2"))]
    impl<T> MaybeMessage for T {}
}

/// The ROS 2 interface name and definition of a message type.
///
/// `PACKAGE/msg/NAME` is the name rclpy and `ros2 topic` show, e.g.
/// `sensor_msgs/msg/Imu`; on DDS the type is `PACKAGE::msg::dds_::NAME_`.
/// With the `ros2` feature, every `RosType` is a `ros2_client::Message`.
pub trait RosType: sealed::MaybeMessage {
    /// ROS package, e.g. `"sensor_msgs"`.
    const PACKAGE: &'static str;
    /// Message name within the package, e.g. `"Imu"`; `Trigger_Request`
    /// for the request part of a service.
    const NAME: &'static str;
    /// `"msg"`, or `"srv"` for the request and response of a service.
    const INTERFACE: &'static str = "msg";
    /// The type's `.msg` text (constants and fields, in wire order), as
    /// rosbag2 stores it in a `ros2msg` schema. Field types inside the same
    /// package may be written without the package (`KeyValue[] values`).
    /// Standard types carry their Kilted definition without comments; the
    /// project's own types the files in `msg/`.
    const DEFINITION: &'static str;

    /// The name in the form ros2-client's `Node::create_topic` takes.
    #[cfg(feature = "ros2")]
    fn message_type_name() -> ros2_client::MessageTypeName {
        ros2_client::MessageTypeName::new(Self::PACKAGE, Self::NAME)
    }

    /// `PACKAGE/msg/NAME`, as shown by rclpy's graph API and used by rosbag2.
    fn ros_type_name() -> String {
        format!("{}/{}/{}", Self::PACKAGE, Self::INTERFACE, Self::NAME)
    }
}

/// A ROS 2 service type: its name and its request and response mirrors.
///
/// ros2-client 0.12 has no service trait of its own: `Node::create_server`
/// and `create_client` take the two message types and a `ServiceTypeName`,
/// e.g. `node.create_server::<S::Request, S::Response>(ServiceMapping::Enhanced,
/// &name, &S::service_type_name(), qos.clone(), qos)`.
pub trait RosService {
    /// ROS package, e.g. `"std_srvs"`.
    const PACKAGE: &'static str;
    /// Service name within the package, e.g. `"Trigger"`.
    const NAME: &'static str;
    /// The request (`NAME_Request` on the wire).
    type Request: RosType;
    /// The response (`NAME_Response` on the wire).
    type Response: RosType;

    /// The name in the form ros2-client's `Node::create_server` takes.
    #[cfg(feature = "ros2")]
    fn service_type_name() -> ros2_client::ServiceTypeName {
        ros2_client::ServiceTypeName::new(Self::PACKAGE, Self::NAME)
    }

    /// `PACKAGE/srv/NAME`, as rclpy's graph API shows it.
    fn ros_type_name() -> String {
        format!("{}/srv/{}", Self::PACKAGE, Self::NAME)
    }
}

/// Implements [`RosType`] (and, with the `ros2` feature,
/// `ros2_client::Message`) for a mirror struct.
macro_rules! ros_type {
    ($t:ty, $package:literal, $name:literal, $definition:expr) => {
        $crate::ros_type!($t, $package, "msg", $name, $definition);
    };
    ($t:ty, $package:literal, $interface:literal, $name:literal, $definition:expr) => {
        #[cfg(feature = "ros2")]
        impl ros2_client::Message for $t {}
        impl $crate::RosType for $t {
            const PACKAGE: &'static str = $package;
            const NAME: &'static str = $name;
            const INTERFACE: &'static str = $interface;
            const DEFINITION: &'static str = $definition;
        }
    };
}
pub(crate) use ros_type;

/// `(PACKAGE, INTERFACE, NAME, DEFINITION)` of every message mirror.
macro_rules! table {
    ($($t:ty),* $(,)?) => {
        &[$((<$t>::PACKAGE, <$t>::INTERFACE, <$t>::NAME, <$t>::DEFINITION)),*]
    };
}

/// Every message type this crate mirrors, as `(package, "msg" or "srv",
/// name, definition)`.
pub const ALL_TYPES: &[(&str, &str, &str, &str)] = table![
    builtin_interfaces::Time,
    builtin_interfaces::Duration,
    std_msgs::Header,
    std_msgs::ColorRGBA,
    geometry_msgs::Vector3,
    geometry_msgs::Point,
    geometry_msgs::Quaternion,
    geometry_msgs::Pose,
    geometry_msgs::PoseWithCovariance,
    geometry_msgs::Twist,
    geometry_msgs::TwistWithCovariance,
    geometry_msgs::TwistStamped,
    geometry_msgs::Wrench,
    geometry_msgs::WrenchStamped,
    geometry_msgs::Transform,
    geometry_msgs::TransformStamped,
    sensor_msgs::Imu,
    sensor_msgs::CompressedImage,
    nav_msgs::Odometry,
    rosgraph_msgs::Clock,
    tf2_msgs::TFMessage,
    visualization_msgs::UVCoordinate,
    visualization_msgs::MeshFile,
    visualization_msgs::Marker,
    visualization_msgs::MarkerArray,
    diagnostic_msgs::KeyValue,
    diagnostic_msgs::DiagnosticStatus,
    diagnostic_msgs::DiagnosticArray,
    std_srvs::EmptyRequest,
    std_srvs::EmptyResponse,
    std_srvs::TriggerRequest,
    std_srvs::TriggerResponse,
    std_srvs::SetBoolRequest,
    std_srvs::SetBoolResponse,
    haltere_msgs::HaltereAfferents,
    haltere_msgs::HaltereState,
    haltere_loop::NavCommand,
    haltere_loop::ControlDebug,
    haltere_loop::LockstepProgress,
    haltere_loop::HaltereRateCycle,
];

/// The definition ([`RosType::DEFINITION`]) of a mirrored type, by
/// `pkg/msg/Name`, `pkg/srv/Name_Request` or `pkg/Name`.
pub fn definition(type_name: &str) -> Option<&'static str> {
    let parts: Vec<&str> = type_name.split('/').collect();
    let (package, interface, name) = match parts.as_slice() {
        [p, i, n] => (*p, Some(*i), *n),
        [p, n] => (*p, None, *n),
        _ => return None,
    };
    ALL_TYPES
        .iter()
        .find(|(p, i, n, _)| *p == package && *n == name && interface.is_none_or(|x| x == *i))
        .map(|(_, _, _, d)| *d)
}
