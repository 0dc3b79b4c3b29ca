//! `diagnostic_msgs`: node health (`/diagnostics`) and the plant's flight
//! state (`/fly/state`), in a type rclpy reads without our own bindings.

use serde::{Deserialize, Serialize};

use crate::{ros_type, Header};

/// [`diagnostic_msgs/msg/KeyValue`](https://github.com/ros2/common_interfaces/blob/rolling/diagnostic_msgs/msg/KeyValue.msg).
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct KeyValue {
    pub key: String,
    pub value: String,
}
ros_type!(
    KeyValue,
    "diagnostic_msgs",
    "KeyValue",
    "string key\nstring value\n"
);

/// [`diagnostic_msgs/msg/DiagnosticStatus`](https://github.com/ros2/common_interfaces/blob/rolling/diagnostic_msgs/msg/DiagnosticStatus.msg).
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct DiagnosticStatus {
    /// [`DiagnosticStatus::OK`], `WARN`, `ERROR` or `STALE`.
    pub level: u8,
    pub name: String,
    pub message: String,
    pub hardware_id: String,
    pub values: Vec<KeyValue>,
}
ros_type!(
    DiagnosticStatus,
    "diagnostic_msgs",
    "DiagnosticStatus",
    "byte OK=0\n\
byte WARN=1\n\
byte ERROR=2\n\
byte STALE=3\n\
byte level\n\
string name\n\
string message\n\
string hardware_id\n\
KeyValue[] values\n"
);

impl DiagnosticStatus {
    pub const OK: u8 = 0;
    pub const WARN: u8 = 1;
    pub const ERROR: u8 = 2;
    pub const STALE: u8 = 3;

    /// The value of `key`, if present.
    pub fn value(&self, key: &str) -> Option<&str> {
        self.values
            .iter()
            .find(|kv| kv.key == key)
            .map(|kv| kv.value.as_str())
    }

    /// Appends `key: value`.
    pub fn push(&mut self, key: &str, value: impl ToString) {
        self.values.push(KeyValue {
            key: key.to_owned(),
            value: value.to_string(),
        });
    }
}

/// [`diagnostic_msgs/msg/DiagnosticArray`](https://github.com/ros2/common_interfaces/blob/rolling/diagnostic_msgs/msg/DiagnosticArray.msg).
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct DiagnosticArray {
    pub header: Header,
    pub status: Vec<DiagnosticStatus>,
}
ros_type!(
    DiagnosticArray,
    "diagnostic_msgs",
    "DiagnosticArray",
    "std_msgs/Header header\nDiagnosticStatus[] status\n"
);
