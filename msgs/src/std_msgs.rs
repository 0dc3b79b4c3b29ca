//! `std_msgs`.

use serde::{Deserialize, Serialize};

use crate::{ros_type, Time};

/// [`std_msgs/msg/Header`](https://github.com/ros2/common_interfaces/blob/rolling/std_msgs/msg/Header.msg).
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Header {
    /// Time of the sample the message describes (sim time under
    /// `use_sim_time`), not the time it was published.
    pub stamp: Time,
    /// Frame the message's data is expressed in, e.g. `base_link` (body FLU,
    /// REP-103) or `odom` (world ENU).
    pub frame_id: String,
}
ros_type!(Header, "std_msgs", "Header");

impl Header {
    /// A header with `stamp` and `frame_id`.
    pub fn new(stamp: Time, frame_id: impl Into<String>) -> Header {
        Header {
            stamp,
            frame_id: frame_id.into(),
        }
    }
}
