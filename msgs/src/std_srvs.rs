//! `std_srvs`: `Empty`, `Trigger` and `SetBool` (e.g. the plant's `~/reset`
//! and `~/pause`), as [`RosService`] types with their request and response
//! mirrors.
//!
//! A request or response without fields is, on the wire, one `uint8`
//! (`structure_needs_at_least_one_member`, 0), as rosidl generates it for
//! every empty structure; the mirrors carry it as a field.

use serde::{Deserialize, Serialize};

use crate::{ros_type, RosService};

/// `std_srvs/srv/Empty_Request`: no data.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct EmptyRequest {
    /// rosidl's placeholder of an empty structure; always 0.
    pub structure_needs_at_least_one_member: u8,
}
ros_type!(EmptyRequest, "std_srvs", "srv", "Empty_Request", "");

/// `std_srvs/srv/Empty_Response`: no data.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct EmptyResponse {
    /// rosidl's placeholder of an empty structure; always 0.
    pub structure_needs_at_least_one_member: u8,
}
ros_type!(EmptyResponse, "std_srvs", "srv", "Empty_Response", "");

/// [`std_srvs/srv/Empty`](https://github.com/ros2/common_interfaces/blob/rolling/std_srvs/srv/Empty.srv).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Empty;

impl RosService for Empty {
    const PACKAGE: &'static str = "std_srvs";
    const NAME: &'static str = "Empty";
    type Request = EmptyRequest;
    type Response = EmptyResponse;
}

/// `std_srvs/srv/Trigger_Request`: no data.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct TriggerRequest {
    /// rosidl's placeholder of an empty structure; always 0.
    pub structure_needs_at_least_one_member: u8,
}
ros_type!(TriggerRequest, "std_srvs", "srv", "Trigger_Request", "");

/// `std_srvs/srv/Trigger_Response`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct TriggerResponse {
    /// Whether the triggered action succeeded.
    pub success: bool,
    /// Informational text, e.g. why it failed.
    pub message: String,
}
ros_type!(
    TriggerResponse,
    "std_srvs",
    "srv",
    "Trigger_Response",
    "bool success\nstring message\n"
);

/// [`std_srvs/srv/Trigger`](https://github.com/ros2/common_interfaces/blob/rolling/std_srvs/srv/Trigger.srv).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Trigger;

impl RosService for Trigger {
    const PACKAGE: &'static str = "std_srvs";
    const NAME: &'static str = "Trigger";
    type Request = TriggerRequest;
    type Response = TriggerResponse;
}

/// `std_srvs/srv/SetBool_Request`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct SetBoolRequest {
    /// The value to set, e.g. `true` to pause.
    pub data: bool,
}
ros_type!(
    SetBoolRequest,
    "std_srvs",
    "srv",
    "SetBool_Request",
    "bool data\n"
);

/// `std_srvs/srv/SetBool_Response`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct SetBoolResponse {
    /// Whether the value was set.
    pub success: bool,
    /// Informational text, e.g. why it was refused.
    pub message: String,
}
ros_type!(
    SetBoolResponse,
    "std_srvs",
    "srv",
    "SetBool_Response",
    "bool success\nstring message\n"
);

/// [`std_srvs/srv/SetBool`](https://github.com/ros2/common_interfaces/blob/rolling/std_srvs/srv/SetBool.srv).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SetBool;

impl RosService for SetBool {
    const PACKAGE: &'static str = "std_srvs";
    const NAME: &'static str = "SetBool";
    type Request = SetBoolRequest;
    type Response = SetBoolResponse;
}

impl TriggerResponse {
    /// `success: true` with `message`.
    pub fn ok(message: impl Into<String>) -> Self {
        Self {
            success: true,
            message: message.into(),
        }
    }

    /// `success: false` with the reason.
    pub fn failed(reason: impl Into<String>) -> Self {
        Self {
            success: false,
            message: reason.into(),
        }
    }
}

impl SetBoolResponse {
    /// `success: true` with `message`.
    pub fn ok(message: impl Into<String>) -> Self {
        Self {
            success: true,
            message: message.into(),
        }
    }

    /// `success: false` with the reason.
    pub fn failed(reason: impl Into<String>) -> Self {
        Self {
            success: false,
            message: reason.into(),
        }
    }
}
