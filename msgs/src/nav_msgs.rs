//! `nav_msgs`.

use serde::{Deserialize, Serialize};

use crate::{ros_type, Header, PoseWithCovariance, TwistWithCovariance};

/// [`nav_msgs/msg/Odometry`](https://github.com/ros2/common_interfaces/blob/rolling/nav_msgs/msg/Odometry.msg):
/// pose in the world frame, twist in the body frame.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Odometry {
    /// Sample time, and the frame of `pose` (world ENU, `odom` here).
    pub header: Header,
    /// Frame of `twist` (body FLU, `base_link` here).
    pub child_frame_id: String,
    /// Pose of `child_frame_id` in `header.frame_id`: position m, attitude
    /// body (FLU) → world (ENU).
    pub pose: PoseWithCovariance,
    /// Velocity of the body in `child_frame_id`: linear m/s, angular rad/s.
    pub twist: TwistWithCovariance,
}
ros_type!(
    Odometry,
    "nav_msgs",
    "Odometry",
    "std_msgs/Header header\n\
string child_frame_id\n\
geometry_msgs/PoseWithCovariance pose\n\
geometry_msgs/TwistWithCovariance twist\n"
);
