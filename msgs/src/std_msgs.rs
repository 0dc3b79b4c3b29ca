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
ros_type!(
    Header,
    "std_msgs",
    "Header",
    "builtin_interfaces/Time stamp\nstring frame_id\n"
);

impl Header {
    /// A header with `stamp` and `frame_id`.
    pub fn new(stamp: Time, frame_id: impl Into<String>) -> Header {
        Header {
            stamp,
            frame_id: frame_id.into(),
        }
    }
}

/// [`std_msgs/msg/ColorRGBA`](https://github.com/ros2/common_interfaces/blob/rolling/std_msgs/msg/ColorRGBA.msg):
/// a colour for viewers (RViz, Foxglove).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ColorRGBA {
    /// Red, in `[0, 1]` (dimensionless).
    pub r: f32,
    /// Green, in `[0, 1]` (dimensionless).
    pub g: f32,
    /// Blue, in `[0, 1]` (dimensionless).
    pub b: f32,
    /// Opacity, in `[0, 1]`: 0 transparent (invisible in RViz), 1 opaque.
    pub a: f32,
}
ros_type!(
    ColorRGBA,
    "std_msgs",
    "ColorRGBA",
    "float32 r\nfloat32 g\nfloat32 b\nfloat32 a\n"
);

impl ColorRGBA {
    /// A colour from its components, each in `[0, 1]`.
    pub const fn new(r: f32, g: f32, b: f32, a: f32) -> ColorRGBA {
        ColorRGBA { r, g, b, a }
    }
}
