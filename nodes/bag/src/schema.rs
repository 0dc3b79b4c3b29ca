//! The message types a haltere bag can hold, and their `ros2msg` schemas.
//!
//! rosbag2's MCAP storage (`rosbag2_storage_mcap`) stores one schema per
//! type: encoding `ros2msg`, name `pkg/msg/Name`, data = the type's `.msg`
//! text followed by every type it depends on, each in a block
//!
//! ```text
//! ================================================================================
//! MSG: pkg/Name
//! <that type's .msg text>
//! ```
//!
//! Readers (`ros2 bag`, `rosbags`, Foxglove) decode the CDR payloads from
//! these texts, so a type unknown to them (`haltere_msgs/...`) still decodes.
//! The standard types' texts are their `.msg` fields without comments
//! (rosbag2 keeps comments; both forms parse the same). The project's own
//! types come from `msgs/msg/*.msg`, the files the ROS interface package
//! builds.

/// A message type that can be recorded and played: one of the `haltere_msgs`
/// mirrors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum MsgType {
    Imu,
    HaltereAfferents,
    HaltereState,
    Clock,
    WrenchStamped,
    TwistStamped,
}

const SEPARATOR: &str =
    "================================================================================";

const TIME: &str = "int32 sec\nuint32 nanosec\n";
const HEADER: &str = "builtin_interfaces/Time stamp\nstring frame_id\n";
const VECTOR3: &str = "float64 x\nfloat64 y\nfloat64 z\n";
const QUATERNION: &str = "float64 x\nfloat64 y\nfloat64 z\nfloat64 w\n";
const IMU: &str = "std_msgs/Header header\n\
geometry_msgs/Quaternion orientation\n\
float64[9] orientation_covariance\n\
geometry_msgs/Vector3 angular_velocity\n\
float64[9] angular_velocity_covariance\n\
geometry_msgs/Vector3 linear_acceleration\n\
float64[9] linear_acceleration_covariance\n";
const CLOCK: &str = "builtin_interfaces/Time clock\n";
const WRENCH: &str = "geometry_msgs/Vector3 force\ngeometry_msgs/Vector3 torque\n";
const WRENCH_STAMPED: &str = "std_msgs/Header header\ngeometry_msgs/Wrench wrench\n";
const TWIST: &str = "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n";
const TWIST_STAMPED: &str = "std_msgs/Header header\ngeometry_msgs/Twist twist\n";
const AFFERENTS: &str = include_str!("../../../msgs/msg/HaltereAfferents.msg");
const STATE: &str = include_str!("../../../msgs/msg/HaltereState.msg");

impl MsgType {
    /// Every supported type.
    pub const ALL: [MsgType; 6] = [
        MsgType::Imu,
        MsgType::HaltereAfferents,
        MsgType::HaltereState,
        MsgType::Clock,
        MsgType::WrenchStamped,
        MsgType::TwistStamped,
    ];

    /// `pkg/msg/Name`, the type name rosbag2 stores.
    pub fn ros_name(self) -> &'static str {
        match self {
            MsgType::Imu => "sensor_msgs/msg/Imu",
            MsgType::HaltereAfferents => "haltere_msgs/msg/HaltereAfferents",
            MsgType::HaltereState => "haltere_msgs/msg/HaltereState",
            MsgType::Clock => "rosgraph_msgs/msg/Clock",
            MsgType::WrenchStamped => "geometry_msgs/msg/WrenchStamped",
            MsgType::TwistStamped => "geometry_msgs/msg/TwistStamped",
        }
    }

    /// Parses `pkg/msg/Name` (or `pkg/Name`).
    pub fn from_ros_name(name: &str) -> Option<MsgType> {
        let full = match name.split('/').collect::<Vec<_>>().as_slice() {
            [pkg, n] => format!("{pkg}/msg/{n}"),
            _ => name.to_owned(),
        };
        MsgType::ALL.into_iter().find(|t| t.ros_name() == full)
    }

    /// The type of a default haltere topic, if it is one.
    pub fn of_known_topic(topic: &str) -> Option<MsgType> {
        match topic {
            "/fly/imu/truth" | "/haltere/imu" => Some(MsgType::Imu),
            "/haltere/left/afferents" | "/haltere/right/afferents" => {
                Some(MsgType::HaltereAfferents)
            }
            "/haltere/left/state" | "/haltere/right/state" => Some(MsgType::HaltereState),
            "/clock" => Some(MsgType::Clock),
            _ => None,
        }
    }

    /// The type's own `.msg` text and its dependencies, each as
    /// (`pkg/Name`, text), in the order rosbag2 writes them (depth first, each
    /// once).
    fn parts(self) -> (&'static str, Vec<(&'static str, &'static str)>) {
        let header = [
            ("std_msgs/Header", HEADER),
            ("builtin_interfaces/Time", TIME),
        ];
        match self {
            MsgType::Imu => (
                IMU,
                [
                    &header[..],
                    &[
                        ("geometry_msgs/Quaternion", QUATERNION),
                        ("geometry_msgs/Vector3", VECTOR3),
                    ],
                ]
                .concat(),
            ),
            MsgType::HaltereAfferents => (
                AFFERENTS,
                [&header[..], &[("geometry_msgs/Vector3", VECTOR3)]].concat(),
            ),
            MsgType::HaltereState => (STATE, header.to_vec()),
            MsgType::Clock => (CLOCK, vec![("builtin_interfaces/Time", TIME)]),
            MsgType::WrenchStamped => (
                WRENCH_STAMPED,
                [
                    &header[..],
                    &[
                        ("geometry_msgs/Wrench", WRENCH),
                        ("geometry_msgs/Vector3", VECTOR3),
                    ],
                ]
                .concat(),
            ),
            MsgType::TwistStamped => (
                TWIST_STAMPED,
                [
                    &header[..],
                    &[
                        ("geometry_msgs/Twist", TWIST),
                        ("geometry_msgs/Vector3", VECTOR3),
                    ],
                ]
                .concat(),
            ),
        }
    }

    /// The `ros2msg` schema text: the type's definition, then one
    /// `MSG: pkg/Name` block per dependency.
    pub fn ros2msg_schema(self) -> String {
        let (own, deps) = self.parts();
        let mut s = own.trim_end().to_owned();
        s.push('\n');
        for (name, text) in deps {
            s.push_str(SEPARATOR);
            s.push_str("\nMSG: ");
            s.push_str(name);
            s.push('\n');
            s.push_str(text.trim_end());
            s.push('\n');
        }
        s
    }
}

impl std::fmt::Display for MsgType {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.ros_name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for t in MsgType::ALL {
            assert_eq!(MsgType::from_ros_name(t.ros_name()), Some(t));
        }
        assert_eq!(
            MsgType::from_ros_name("sensor_msgs/Imu"),
            Some(MsgType::Imu)
        );
        assert_eq!(MsgType::from_ros_name("sensor_msgs/msg/Image"), None);
    }

    #[test]
    fn every_referenced_type_has_a_block() {
        // Each non-builtin field type named in a schema has its MSG block.
        for t in MsgType::ALL {
            let s = t.ros2msg_schema();
            for line in s.lines() {
                let Some(ty) = line.split_whitespace().next() else {
                    continue;
                };
                let ty = ty.split('[').next().unwrap_or(ty);
                if ty.contains('/') && !line.starts_with("MSG:") && !line.starts_with('#') {
                    assert!(
                        s.contains(&format!("MSG: {ty}\n")),
                        "{t}: no block for {ty}"
                    );
                }
            }
            assert!(!s.contains("\n\n================"), "{t}");
        }
        let imu = MsgType::Imu.ros2msg_schema();
        assert!(imu.starts_with("std_msgs/Header header\n"));
        assert_eq!(imu.matches(SEPARATOR).count(), 4);
    }
}
