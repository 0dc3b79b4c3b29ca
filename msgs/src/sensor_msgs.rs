//! `sensor_msgs`.

use serde::{Deserialize, Serialize};

use crate::{ros_type, Header, Quaternion, Vector3};

const IMU: &str = "std_msgs/Header header\n\
geometry_msgs/Quaternion orientation\n\
float64[9] orientation_covariance\n\
geometry_msgs/Vector3 angular_velocity\n\
float64[9] angular_velocity_covariance\n\
geometry_msgs/Vector3 linear_acceleration\n\
float64[9] linear_acceleration_covariance\n";

/// [`sensor_msgs/msg/Imu`](https://github.com/ros2/common_interfaces/blob/rolling/sensor_msgs/msg/Imu.msg),
/// used as REP-145 says: `frame_id` set, stamp = sample time, each covariance
/// filled, all zero ("unknown covariance"), or with element 0 = −1 ("this
/// quantity is not provided", see [`Imu::COVARIANCE_NOT_PROVIDED`]).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Imu {
    /// Sample time and the sensor frame (body FLU `base_link` here).
    pub header: Header,
    /// Attitude, sensor frame → world (ENU), Hamilton convention.
    pub orientation: Quaternion,
    /// 3×3 covariance of the orientation, row-major, rad², about the world's
    /// fixed x, y, z axes. Element 0 = −1 when no orientation is provided.
    pub orientation_covariance: [f64; 9],
    /// Angular velocity of the body, rad/s, in `header.frame_id`.
    pub angular_velocity: Vector3,
    /// 3×3 covariance of `angular_velocity`, row-major, (rad/s)².
    pub angular_velocity_covariance: [f64; 9],
    /// Specific force (acceleration minus gravity, so +9.81 m/s² up at rest),
    /// m/s², in `header.frame_id`.
    pub linear_acceleration: Vector3,
    /// 3×3 covariance of `linear_acceleration`, row-major, (m/s²)².
    pub linear_acceleration_covariance: [f64; 9],
}
ros_type!(Imu, "sensor_msgs", "Imu", IMU);

impl Imu {
    /// REP-145 / `sensor_msgs/Imu`: a covariance whose element 0 is −1 marks
    /// that quantity as not provided.
    pub const COVARIANCE_NOT_PROVIDED: [f64; 9] = [-1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];

    /// Marks the orientation as not provided: identity quaternion and
    /// `orientation_covariance[0] = −1`.
    pub fn mark_orientation_unknown(&mut self) {
        self.orientation = Quaternion::default();
        self.orientation_covariance = Self::COVARIANCE_NOT_PROVIDED;
    }

    /// Whether the orientation is marked as not provided.
    pub fn orientation_unknown(&self) -> bool {
        self.orientation_covariance[0] == -1.0
    }

    /// Whether the linear acceleration is marked as not provided.
    pub fn linear_acceleration_unknown(&self) -> bool {
        self.linear_acceleration_covariance[0] == -1.0
    }
}

/// [`sensor_msgs/msg/CompressedImage`](https://github.com/ros2/common_interfaces/blob/rolling/sensor_msgs/msg/CompressedImage.msg):
/// an encoded image (here only as [`crate::Marker::texture`], left empty).
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct CompressedImage {
    /// Acquisition time and the camera's optical frame.
    pub header: Header,
    /// Encoding, e.g. `"jpeg"` or `"png"`; empty for no image.
    pub format: String,
    /// The encoded image file, bytes.
    pub data: Vec<u8>,
}
ros_type!(
    CompressedImage,
    "sensor_msgs",
    "CompressedImage",
    "std_msgs/Header header\nstring format\nuint8[] data\n"
);
