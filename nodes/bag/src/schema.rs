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
//! Readers (`ros2 bag`, `rosbags`, Foxglove's `mcap-ros2-support`) decode
//! the CDR payloads from these texts, so a type unknown to them
//! (`haltere_msgs/...`) still decodes. The texts are the mirrors'
//! [`RosType::DEFINITION`]s: for standard types their Kilted `.msg` without
//! comments (rosbag2 keeps comments; both forms parse the same), for the
//! project's own types the files in `msgs/msg/`. `haltere_msgs`' tests check
//! them against the Kilted files and the structs.

use haltere_msgs::topics;
use haltere_msgs::RosType;

/// A message type that can be recorded and played: one of the `haltere_msgs`
/// mirrors. Every type of the flight graph's topic contract is here.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum MsgType {
    Imu,
    HaltereAfferents,
    HaltereState,
    Clock,
    WrenchStamped,
    TwistStamped,
    Odometry,
    TFMessage,
    MarkerArray,
    Twist,
    DiagnosticArray,
    DiagnosticStatus,
    NavCommand,
    ControlDebug,
    LockstepProgress,
    HaltereRateCycle,
}

const SEPARATOR: &str =
    "================================================================================";

impl MsgType {
    /// Every supported type.
    pub const ALL: [MsgType; 16] = [
        MsgType::Imu,
        MsgType::HaltereAfferents,
        MsgType::HaltereState,
        MsgType::Clock,
        MsgType::WrenchStamped,
        MsgType::TwistStamped,
        MsgType::Odometry,
        MsgType::TFMessage,
        MsgType::MarkerArray,
        MsgType::Twist,
        MsgType::DiagnosticArray,
        MsgType::DiagnosticStatus,
        MsgType::NavCommand,
        MsgType::ControlDebug,
        MsgType::LockstepProgress,
        MsgType::HaltereRateCycle,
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
            MsgType::Odometry => "nav_msgs/msg/Odometry",
            MsgType::TFMessage => "tf2_msgs/msg/TFMessage",
            MsgType::MarkerArray => "visualization_msgs/msg/MarkerArray",
            MsgType::Twist => "geometry_msgs/msg/Twist",
            MsgType::DiagnosticArray => "diagnostic_msgs/msg/DiagnosticArray",
            MsgType::DiagnosticStatus => "diagnostic_msgs/msg/DiagnosticStatus",
            MsgType::NavCommand => "haltere_msgs/msg/NavCommand",
            MsgType::ControlDebug => "haltere_msgs/msg/ControlDebug",
            MsgType::LockstepProgress => "haltere_msgs/msg/LockstepProgress",
            MsgType::HaltereRateCycle => "haltere_msgs/msg/HaltereRateCycle",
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

    /// The type of a default topic of the flight graph (declared in
    /// [`haltere_msgs::topics`]), if it is one.
    pub fn of_known_topic(topic: &str) -> Option<MsgType> {
        topics::by_name(topic).and_then(|t| MsgType::from_ros_name(&t.ros_type_name()))
    }

    /// The type's `.msg` text ([`RosType::DEFINITION`] of its mirror).
    pub fn definition(self) -> &'static str {
        crate::cdr::with_msg_type!(self, T => <T as RosType>::DEFINITION)
    }

    /// The `ros2msg` schema text: the type's definition, then one
    /// `MSG: pkg/Name` block per message type it uses, depth first in the
    /// order of the fields, each once (as rosbag2 writes it).
    pub fn ros2msg_schema(self) -> String {
        let mut s = self.definition().trim_end().to_owned();
        s.push('\n');
        let (package, _) = self.ros_name().split_once('/').unwrap_or_default();
        let mut deps = Vec::new();
        dependencies(self.definition(), package, &mut deps);
        for (name, text) in deps {
            s.push_str(SEPARATOR);
            s.push_str("\nMSG: ");
            s.push_str(&name);
            s.push('\n');
            s.push_str(text.trim_end());
            s.push('\n');
        }
        s
    }
}

/// The primitive types of the `.msg` format.
const PRIMITIVES: [&str; 16] = [
    "bool", "byte", "char", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64",
    "uint64", "float32", "float64", "string", "wstring", "time",
];

/// Appends to `out`, depth first, each message type (`pkg/Name`, its
/// definition) that the fields of `definition` (a type of `package`) use,
/// unless already there.
fn dependencies(definition: &str, package: &str, out: &mut Vec<(String, &'static str)>) {
    for line in definition.lines() {
        let line = line.split('#').next().unwrap_or_default().trim();
        let mut words = line.split_whitespace();
        let (Some(ty), Some(name)) = (words.next(), words.next()) else {
            continue;
        };
        if name.contains('=') {
            continue; // a constant
        }
        let base = ty.split('[').next().unwrap_or(ty);
        let base = base.split("<=").next().unwrap_or(base);
        if PRIMITIVES.contains(&base) {
            continue;
        }
        let full = match base.split_once('/') {
            Some(_) => base.to_owned(),
            None => format!("{package}/{base}"),
        };
        if out.iter().any(|(n, _)| *n == full) {
            continue;
        }
        let text = haltere_msgs::definition(&full)
            .unwrap_or_else(|| panic!("{full}: no haltere_msgs mirror (used in {package})"));
        out.push((full.clone(), text));
        let dep_package = full.split('/').next().unwrap_or_default().to_owned();
        dependencies(text, &dep_package, out);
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
    fn names_round_trip_and_are_the_mirrors() {
        for t in MsgType::ALL {
            assert_eq!(MsgType::from_ros_name(t.ros_name()), Some(t));
            let mirror = crate::cdr::with_msg_type!(t, T => <T as RosType>::ros_type_name());
            assert_eq!(t.ros_name(), mirror);
        }
        assert_eq!(
            MsgType::from_ros_name("sensor_msgs/Imu"),
            Some(MsgType::Imu)
        );
        assert_eq!(MsgType::from_ros_name("sensor_msgs/msg/Image"), None);
    }

    #[test]
    fn every_contract_topic_has_its_type() {
        for (topic, t) in [
            ("/clock", MsgType::Clock),
            ("/fly/imu/truth", MsgType::Imu),
            ("/fly/odom", MsgType::Odometry),
            ("/tf", MsgType::TFMessage),
            ("/fly/state", MsgType::DiagnosticStatus),
            ("/haltere/left/afferents", MsgType::HaltereAfferents),
            ("/haltere/right/afferents", MsgType::HaltereAfferents),
            ("/haltere/imu", MsgType::Imu),
            ("/haltere/rate_cycle", MsgType::HaltereRateCycle),
            ("/diagnostics", MsgType::DiagnosticArray),
            ("/fly/cmd_vel", MsgType::Twist),
            ("/fly/nav_command", MsgType::NavCommand),
            ("/fly/control_debug", MsgType::ControlDebug),
            ("/fly/wrench", MsgType::WrenchStamped),
            ("/arena/markers", MsgType::MarkerArray),
            ("/lockstep/haltere_sensing", MsgType::LockstepProgress),
            ("/lockstep/rate_decoding", MsgType::LockstepProgress),
            ("/lockstep/collector", MsgType::LockstepProgress),
        ] {
            assert_eq!(MsgType::of_known_topic(topic), Some(t), "{topic}");
        }
        assert_eq!(MsgType::of_known_topic("/chatter"), None);
    }

    #[test]
    fn every_referenced_type_has_a_block() {
        // Each non-builtin field type named in a schema has its MSG block,
        // resolved in the package of the block that names it.
        for t in MsgType::ALL {
            let s = t.ros2msg_schema();
            let mut package = t.ros_name().split('/').next().unwrap().to_owned();
            for line in s.lines() {
                if let Some(name) = line.strip_prefix("MSG: ") {
                    package = name.split('/').next().unwrap().to_owned();
                    continue;
                }
                let mut words = line.split_whitespace();
                let (Some(ty), Some(name)) = (words.next(), words.next()) else {
                    continue;
                };
                let ty = ty.split('[').next().unwrap_or(ty);
                if line.starts_with('#') || name.contains('=') || PRIMITIVES.contains(&ty) {
                    continue;
                }
                let full = if ty.contains('/') {
                    ty.to_owned()
                } else {
                    format!("{package}/{ty}")
                };
                assert_eq!(
                    s.matches(&format!("MSG: {full}\n")).count(),
                    1,
                    "{t}: one block for {full}"
                );
            }
            assert!(!s.contains("\n\n================"), "{t}");
        }
        let imu = MsgType::Imu.ros2msg_schema();
        assert!(imu.starts_with("std_msgs/Header header\n"));
        assert_eq!(imu.matches(SEPARATOR).count(), 4);
        let markers = MsgType::MarkerArray.ros2msg_schema();
        for dep in [
            "visualization_msgs/Marker",
            "visualization_msgs/UVCoordinate",
            "visualization_msgs/MeshFile",
            "sensor_msgs/CompressedImage",
            "std_msgs/ColorRGBA",
            "builtin_interfaces/Duration",
            "geometry_msgs/Pose",
            "geometry_msgs/Point",
            "geometry_msgs/Quaternion",
        ] {
            assert!(markers.contains(&format!("\nMSG: {dep}\n")), "{dep}");
        }
    }
}
