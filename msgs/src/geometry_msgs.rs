//! `geometry_msgs`.
//!
//! These types carry no frame of their own: their components are in the
//! frame named by the enclosing message (`header.frame_id`, or
//! `child_frame_id` for the twist of [`crate::Odometry`]). On the project's
//! topics that is body FLU (`base_link`) or world ENU (`odom`), REP-103.

use serde::{Deserialize, Serialize};

use crate::{ros_type, serde_array, Header};

/// The definition of `Vector3` and `Point`.
const XYZ: &str = "float64 x\nfloat64 y\nfloat64 z\n";

/// [`geometry_msgs/msg/Vector3`](https://github.com/ros2/common_interfaces/blob/rolling/geometry_msgs/msg/Vector3.msg):
/// a free vector. Its unit is that of the field holding it (rad/s, m/s², N, …).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Vector3 {
    /// x component, in the enclosing field's unit and frame.
    pub x: f64,
    /// y component, in the enclosing field's unit and frame.
    pub y: f64,
    /// z component, in the enclosing field's unit and frame.
    pub z: f64,
}
ros_type!(Vector3, "geometry_msgs", "Vector3", XYZ);

/// [`geometry_msgs/msg/Point`](https://github.com/ros2/common_interfaces/blob/rolling/geometry_msgs/msg/Point.msg):
/// a position.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Point {
    /// x coordinate, m, in the enclosing message's frame.
    pub x: f64,
    /// y coordinate, m, in the enclosing message's frame.
    pub y: f64,
    /// z coordinate, m, in the enclosing message's frame.
    pub z: f64,
}
ros_type!(Point, "geometry_msgs", "Point", XYZ);

/// [`geometry_msgs/msg/Quaternion`](https://github.com/ros2/common_interfaces/blob/rolling/geometry_msgs/msg/Quaternion.msg):
/// an orientation, Hamilton convention (the same as nalgebra's
/// `UnitQuaternion`, see `haltere_frames`). As an attitude it rotates body
/// (FLU) vectors into the world (ENU) frame. The default is the identity
/// (`w = 1`), as in ROS.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// Vector part, i component (dimensionless).
    pub x: f64,
    /// Vector part, j component (dimensionless).
    pub y: f64,
    /// Vector part, k component (dimensionless).
    pub z: f64,
    /// Scalar part (dimensionless).
    pub w: f64,
}
ros_type!(
    Quaternion,
    "geometry_msgs",
    "Quaternion",
    "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"
);

impl Default for Quaternion {
    fn default() -> Self {
        Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

/// [`geometry_msgs/msg/Pose`](https://github.com/ros2/common_interfaces/blob/rolling/geometry_msgs/msg/Pose.msg):
/// position and orientation of a child frame in a parent frame.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose {
    /// Origin of the child frame, m, in the parent frame (world ENU here).
    pub position: Point,
    /// Attitude, child (body FLU) → parent (world ENU).
    pub orientation: Quaternion,
}
ros_type!(
    Pose,
    "geometry_msgs",
    "Pose",
    "Point position\nQuaternion orientation\n"
);

/// [`geometry_msgs/msg/PoseWithCovariance`](https://github.com/ros2/common_interfaces/blob/rolling/geometry_msgs/msg/PoseWithCovariance.msg).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovariance {
    /// The pose, in the parent frame (world ENU here).
    pub pose: Pose,
    /// 6×6 covariance, row-major, of `(x, y, z, rot_x, rot_y, rot_z)`: m² for
    /// the position block, rad² for the rotation block (rotations about the
    /// parent frame's fixed axes), m·rad off-diagonal.
    #[serde(with = "serde_array")]
    pub covariance: [f64; 36],
}
ros_type!(
    PoseWithCovariance,
    "geometry_msgs",
    "PoseWithCovariance",
    "Pose pose\nfloat64[36] covariance\n"
);

impl Default for PoseWithCovariance {
    fn default() -> Self {
        PoseWithCovariance {
            pose: Pose::default(),
            covariance: [0.0; 36],
        }
    }
}

/// [`geometry_msgs/msg/Twist`](https://github.com/ros2/common_interfaces/blob/rolling/geometry_msgs/msg/Twist.msg):
/// linear and angular velocity.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Twist {
    /// Linear velocity, m/s, in the enclosing message's frame (body FLU here).
    pub linear: Vector3,
    /// Angular velocity, rad/s, in the enclosing message's frame (body FLU here).
    pub angular: Vector3,
}
ros_type!(
    Twist,
    "geometry_msgs",
    "Twist",
    "Vector3 linear\nVector3 angular\n"
);

/// [`geometry_msgs/msg/TwistWithCovariance`](https://github.com/ros2/common_interfaces/blob/rolling/geometry_msgs/msg/TwistWithCovariance.msg).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TwistWithCovariance {
    /// The twist, in the enclosing message's frame (body FLU here).
    pub twist: Twist,
    /// 6×6 covariance, row-major, of `(v_x, v_y, v_z, ω_x, ω_y, ω_z)`:
    /// (m/s)² for the linear block, (rad/s)² for the angular block,
    /// m·rad/s² off-diagonal.
    #[serde(with = "serde_array")]
    pub covariance: [f64; 36],
}
ros_type!(
    TwistWithCovariance,
    "geometry_msgs",
    "TwistWithCovariance",
    "Twist twist\nfloat64[36] covariance\n"
);

impl Default for TwistWithCovariance {
    fn default() -> Self {
        TwistWithCovariance {
            twist: Twist::default(),
            covariance: [0.0; 36],
        }
    }
}

/// [`geometry_msgs/msg/TwistStamped`](https://github.com/ros2/common_interfaces/blob/rolling/geometry_msgs/msg/TwistStamped.msg).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TwistStamped {
    /// Sample time and the frame of `twist` (body FLU `base_link` here).
    pub header: Header,
    /// Linear (m/s) and angular (rad/s) velocity in `header.frame_id`.
    pub twist: Twist,
}
ros_type!(
    TwistStamped,
    "geometry_msgs",
    "TwistStamped",
    "std_msgs/Header header\nTwist twist\n"
);

/// [`geometry_msgs/msg/Wrench`](https://github.com/ros2/common_interfaces/blob/rolling/geometry_msgs/msg/Wrench.msg):
/// force and torque.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Wrench {
    /// Force, N, in the enclosing message's frame (body FLU here).
    pub force: Vector3,
    /// Torque about the frame origin, N·m, in the enclosing message's frame
    /// (body FLU here).
    pub torque: Vector3,
}
ros_type!(
    Wrench,
    "geometry_msgs",
    "Wrench",
    "Vector3 force\nVector3 torque\n"
);

/// [`geometry_msgs/msg/WrenchStamped`](https://github.com/ros2/common_interfaces/blob/rolling/geometry_msgs/msg/WrenchStamped.msg).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct WrenchStamped {
    /// Sample time and the frame of `wrench` (body FLU `base_link` here).
    pub header: Header,
    /// Force (N) and torque (N·m) in `header.frame_id`.
    pub wrench: Wrench,
}
ros_type!(
    WrenchStamped,
    "geometry_msgs",
    "WrenchStamped",
    "std_msgs/Header header\nWrench wrench\n"
);

/// [`geometry_msgs/msg/Transform`](https://github.com/ros2/common_interfaces/blob/rolling/geometry_msgs/msg/Transform.msg):
/// the pose of a child frame in a parent frame, as used by tf2.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Transform {
    /// Origin of the child frame, m, in the parent frame (world ENU here).
    pub translation: Vector3,
    /// Attitude, child (body FLU) → parent (world ENU); it rotates child
    /// vectors into the parent frame.
    pub rotation: Quaternion,
}
ros_type!(
    Transform,
    "geometry_msgs",
    "Transform",
    "Vector3 translation\nQuaternion rotation\n"
);

/// [`geometry_msgs/msg/TransformStamped`](https://github.com/ros2/common_interfaces/blob/rolling/geometry_msgs/msg/TransformStamped.msg):
/// one edge of the tf2 tree, `header.frame_id` → `child_frame_id`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TransformStamped {
    /// Sample time (sim time) and the parent frame (world ENU `odom` here).
    pub header: Header,
    /// The child frame (body FLU `base_link` here).
    pub child_frame_id: String,
    /// Pose of `child_frame_id` in `header.frame_id`: translation m,
    /// rotation child → parent.
    pub transform: Transform,
}
ros_type!(
    TransformStamped,
    "geometry_msgs",
    "TransformStamped",
    "std_msgs/Header header\nstring child_frame_id\nTransform transform\n"
);
