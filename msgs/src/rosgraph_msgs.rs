//! `rosgraph_msgs`.

use serde::{Deserialize, Serialize};

use crate::{ros_type, Time};

/// [`rosgraph_msgs/msg/Clock`](https://github.com/ros2/rcl_interfaces/blob/rolling/rosgraph_msgs/msg/Clock.msg),
/// published on `/clock` for `use_sim_time`.
///
/// ros2-client 0.12's built-in sim time subscribes `/clock` with the wrong
/// type (`builtin_interfaces/Time`), so nodes subscribe this type themselves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Clock {
    /// Current sim time (no frame).
    pub clock: Time,
}
ros_type!(
    Clock,
    "rosgraph_msgs",
    "Clock",
    "builtin_interfaces/Time clock\n"
);
