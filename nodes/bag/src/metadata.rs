//! `metadata.yaml` of a rosbag2 directory, format version 9 (ROS 2 Jazzy and
//! later; `rosbags` reads and writes it): QoS enums as lower-case names,
//! `offered_qos_profiles` as a YAML list.

use serde::{Deserialize, Serialize};

/// Format version written.
pub const VERSION: u32 = 9;

/// The whole file: one key, `rosbag2_bagfile_information`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MetadataFile {
    pub rosbag2_bagfile_information: BagInfo,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BagInfo {
    pub version: u32,
    pub storage_identifier: String,
    pub duration: Nanoseconds,
    pub starting_time: SinceEpoch,
    pub message_count: u64,
    pub topics_with_message_count: Vec<TopicWithCount>,
    #[serde(default)]
    pub compression_format: String,
    #[serde(default)]
    pub compression_mode: String,
    pub relative_file_paths: Vec<String>,
    #[serde(default)]
    pub files: Vec<FileInfo>,
    #[serde(default)]
    pub custom_data: Option<std::collections::BTreeMap<String, String>>,
    #[serde(default)]
    pub ros_distro: Option<String>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Nanoseconds {
    pub nanoseconds: u64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct SinceEpoch {
    pub nanoseconds_since_epoch: u64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TopicWithCount {
    pub topic_metadata: TopicMetadata,
    pub message_count: u64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TopicMetadata {
    pub name: String,
    #[serde(rename = "type")]
    pub type_name: String,
    pub serialization_format: String,
    /// A list in version 9; a YAML string in versions 4–8 (kept as read).
    #[serde(default)]
    pub offered_qos_profiles: serde_norway::Value,
    #[serde(default)]
    pub type_description_hash: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FileInfo {
    pub path: String,
    pub starting_time: SinceEpoch,
    pub duration: Nanoseconds,
    pub message_count: u64,
}

/// A QoS profile as rosbag2 stores it ("offered" by the recorded
/// publishers; `ros2 bag play` offers the same on playback).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Qos {
    /// `keep_last` or `keep_all`.
    pub history: String,
    pub depth: u32,
    /// `reliable` or `best_effort`.
    pub reliability: String,
    /// `volatile` or `transient_local`.
    pub durability: String,
    pub deadline: QosTime,
    pub lifespan: QosTime,
    /// `automatic`.
    pub liveliness: String,
    pub liveliness_lease_duration: QosTime,
    pub avoid_ros_namespace_conventions: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct QosTime {
    pub sec: u64,
    pub nsec: u64,
}

impl QosTime {
    /// rmw's "infinite" duration, as rosbag2 writes it.
    pub const INFINITE: QosTime = QosTime {
        sec: 9_223_372_036,
        nsec: 854_775_807,
    };
}

impl Qos {
    /// What the haltere sensor publishers offer (`haltere_ros::qos::sensor_publisher`):
    /// reliable, volatile, keep-last 10.
    pub fn reliable_volatile(depth: u32) -> Qos {
        Qos {
            history: "keep_last".into(),
            depth,
            reliability: "reliable".into(),
            durability: "volatile".into(),
            deadline: QosTime::INFINITE,
            lifespan: QosTime::INFINITE,
            liveliness: "automatic".into(),
            liveliness_lease_duration: QosTime::INFINITE,
            avoid_ros_namespace_conventions: false,
        }
    }

    /// What a latched publisher offers (`/arena/markers`): reliable,
    /// transient-local, keep-last `depth`.
    pub fn reliable_transient_local(depth: u32) -> Qos {
        Qos {
            durability: "transient_local".into(),
            ..Qos::reliable_volatile(depth)
        }
    }

    /// Whether this profile is transient-local.
    pub fn is_transient_local(&self) -> bool {
        self.durability == "transient_local"
    }
}
