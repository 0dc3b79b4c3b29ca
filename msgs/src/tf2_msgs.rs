//! `tf2_msgs`: the transform tree (`/tf`, `/tf_static`).

use serde::{Deserialize, Serialize};

use crate::{ros_type, TransformStamped};

/// [`tf2_msgs/msg/TFMessage`](https://github.com/ros2/geometry2/blob/rolling/tf2_msgs/msg/TFMessage.msg):
/// the transforms published together on `/tf`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TFMessage {
    /// Each a parent → child edge with its own stamp (sim time); here world
    /// ENU `odom` → body FLU `base_link`.
    pub transforms: Vec<TransformStamped>,
}
ros_type!(
    TFMessage,
    "tf2_msgs",
    "TFMessage",
    "geometry_msgs/TransformStamped[] transforms\n"
);

impl TFMessage {
    /// A message holding the one transform `t`.
    pub fn single(t: TransformStamped) -> TFMessage {
        TFMessage {
            transforms: vec![t],
        }
    }
}
