//! Conversions between the message mirrors and nalgebra types.
//!
//! Two kinds of helpers:
//! * **Plain** conversions (`From` impls, [`Quaternion::to_unit_quaternion`],
//!   the covariance helpers) copy components and change no frame.
//! * **Frame-changing** helpers, named after the frame they take or give
//!   (`from_body_frd`, `to_world_ned`, …), convert between the dissertation's
//!   FRD/NED frames, used by the physics crates, and the REP-103 FLU/ENU frames
//!   of the messages. They call [`haltere_frames`], the one place that defines
//!   those conversions.

use haltere_frames::{
    attitude_flu_enu_to_frd_ned, attitude_frd_ned_to_flu_enu, enu_to_ned, flu_to_frd, frd_to_flu,
    ned_to_enu, BodyFrd,
};
use nalgebra::{Matrix3, Matrix6, Point3, UnitQuaternion};

use crate::{Header, Point, Pose, Quaternion, Time, Transform, TransformStamped, Vector3, Wrench};

impl From<nalgebra::Vector3<f64>> for Vector3 {
    fn from(v: nalgebra::Vector3<f64>) -> Self {
        Vector3 {
            x: v.x,
            y: v.y,
            z: v.z,
        }
    }
}

impl From<Vector3> for nalgebra::Vector3<f64> {
    fn from(v: Vector3) -> Self {
        nalgebra::Vector3::new(v.x, v.y, v.z)
    }
}

impl From<Point3<f64>> for Point {
    fn from(p: Point3<f64>) -> Self {
        Point {
            x: p.x,
            y: p.y,
            z: p.z,
        }
    }
}

impl From<Point> for Point3<f64> {
    fn from(p: Point) -> Self {
        Point3::new(p.x, p.y, p.z)
    }
}

impl From<nalgebra::Vector3<f64>> for Point {
    /// A position vector (from the frame origin) as a point.
    fn from(v: nalgebra::Vector3<f64>) -> Self {
        Point {
            x: v.x,
            y: v.y,
            z: v.z,
        }
    }
}

impl From<Point> for nalgebra::Vector3<f64> {
    /// A point as its position vector from the frame origin.
    fn from(p: Point) -> Self {
        nalgebra::Vector3::new(p.x, p.y, p.z)
    }
}

impl From<UnitQuaternion<f64>> for Quaternion {
    fn from(q: UnitQuaternion<f64>) -> Self {
        Quaternion {
            x: q.i,
            y: q.j,
            z: q.k,
            w: q.w,
        }
    }
}

impl From<Quaternion> for nalgebra::Quaternion<f64> {
    /// The raw quaternion, not normalised (`new(w, i, j, k)` order).
    fn from(q: Quaternion) -> Self {
        nalgebra::Quaternion::new(q.w, q.x, q.y, q.z)
    }
}

impl Quaternion {
    /// Normalised into a `UnitQuaternion`. `None` when a component is not
    /// finite or the norm is below 1e-9 (e.g. an all-zero quaternion from a
    /// publisher that left it unset).
    pub fn to_unit_quaternion(&self) -> Option<UnitQuaternion<f64>> {
        let q = nalgebra::Quaternion::from(*self);
        let norm = q.norm();
        if !norm.is_finite() || norm < 1e-9 {
            return None;
        }
        Some(UnitQuaternion::from_quaternion(q))
    }

    /// The message attitude (body FLU → world ENU) from a dissertation attitude
    /// `q` (body FRD → world NED), via
    /// [`haltere_frames::attitude_frd_ned_to_flu_enu`].
    pub fn from_attitude_frd_ned(q: &UnitQuaternion<f64>) -> Quaternion {
        attitude_frd_ned_to_flu_enu(q).into()
    }

    /// This message attitude (body FLU → world ENU) as a dissertation attitude
    /// (body FRD → world NED), via
    /// [`haltere_frames::attitude_flu_enu_to_frd_ned`]. `None` as for
    /// [`Self::to_unit_quaternion`].
    pub fn to_attitude_frd_ned(&self) -> Option<UnitQuaternion<f64>> {
        self.to_unit_quaternion()
            .map(|q| attitude_flu_enu_to_frd_ned(&q))
    }
}

impl Vector3 {
    /// A body-frame FLU message vector from FRD components, via
    /// [`haltere_frames::frd_to_flu`].
    pub fn from_body_frd(v: &BodyFrd) -> Vector3 {
        frd_to_flu(v).into()
    }

    /// This body-frame FLU message vector in FRD components, via
    /// [`haltere_frames::flu_to_frd`].
    pub fn to_body_frd(&self) -> BodyFrd {
        flu_to_frd(&(*self).into())
    }

    /// A world-frame ENU message vector from NED components, via
    /// [`haltere_frames::ned_to_enu`].
    pub fn from_world_ned(v: &nalgebra::Vector3<f64>) -> Vector3 {
        ned_to_enu(v).into()
    }

    /// This world-frame ENU message vector in NED components, via
    /// [`haltere_frames::enu_to_ned`].
    pub fn to_world_ned(&self) -> nalgebra::Vector3<f64> {
        enu_to_ned(&(*self).into())
    }

    /// Whether every component is finite.
    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.z.is_finite()
    }
}

impl Point {
    /// A world ENU position (m) from NED coordinates, via
    /// [`haltere_frames::ned_to_enu`].
    pub fn from_world_ned(p: &nalgebra::Vector3<f64>) -> Point {
        ned_to_enu(p).into()
    }

    /// This world ENU position (m) in NED coordinates, via
    /// [`haltere_frames::enu_to_ned`].
    pub fn to_world_ned(&self) -> nalgebra::Vector3<f64> {
        enu_to_ned(&(*self).into())
    }
}

impl Wrench {
    /// A body FLU wrench from FRD force (N) and torque (N·m), via
    /// [`haltere_frames::frd_to_flu`].
    pub fn from_body_frd(force: &BodyFrd, torque: &BodyFrd) -> Wrench {
        Wrench {
            force: Vector3::from_body_frd(force),
            torque: Vector3::from_body_frd(torque),
        }
    }

    /// `(force N, torque N·m)` of this body FLU wrench in FRD components, via
    /// [`haltere_frames::flu_to_frd`].
    pub fn to_body_frd(&self) -> (BodyFrd, BodyFrd) {
        (self.force.to_body_frd(), self.torque.to_body_frd())
    }
}

impl From<Pose> for Transform {
    /// The transform that places a child frame at `pose` (no frame change).
    fn from(p: Pose) -> Self {
        Transform {
            translation: Vector3 {
                x: p.position.x,
                y: p.position.y,
                z: p.position.z,
            },
            rotation: p.orientation,
        }
    }
}

impl From<Transform> for Pose {
    /// The pose of the child frame (no frame change).
    fn from(t: Transform) -> Self {
        Pose {
            position: Point {
                x: t.translation.x,
                y: t.translation.y,
                z: t.translation.z,
            },
            orientation: t.rotation,
        }
    }
}

impl TransformStamped {
    /// The tf edge `world_frame` → `body_frame` at `stamp`, from the body's
    /// position (m, world ENU) and attitude (body FLU → world ENU), both
    /// already in the message frames.
    pub fn world_to_body(
        stamp: Time,
        world_frame: impl Into<String>,
        body_frame: impl Into<String>,
        position_enu: Point,
        attitude_flu_enu: Quaternion,
    ) -> TransformStamped {
        TransformStamped {
            header: Header::new(stamp, world_frame),
            child_frame_id: body_frame.into(),
            transform: Pose {
                position: position_enu,
                orientation: attitude_flu_enu,
            }
            .into(),
        }
    }

    /// The same edge from the dissertation's state: position (m, world NED)
    /// and attitude (body FRD → world NED), converted by
    /// [`Point::from_world_ned`] and [`Quaternion::from_attitude_frd_ned`]
    /// (`haltere_frames`).
    pub fn world_to_body_from_ned(
        stamp: Time,
        world_frame: impl Into<String>,
        body_frame: impl Into<String>,
        position_ned: &nalgebra::Vector3<f64>,
        attitude_frd_ned: &UnitQuaternion<f64>,
    ) -> TransformStamped {
        TransformStamped::world_to_body(
            stamp,
            world_frame,
            body_frame,
            Point::from_world_ned(position_ned),
            Quaternion::from_attitude_frd_ned(attitude_frd_ned),
        )
    }
}

/// A 3×3 matrix as a row-major `float64[9]` covariance.
pub fn matrix3_to_row_major(m: &Matrix3<f64>) -> [f64; 9] {
    std::array::from_fn(|i| m[(i / 3, i % 3)])
}

/// A row-major `float64[9]` covariance as a 3×3 matrix.
pub fn row_major_to_matrix3(c: &[f64; 9]) -> Matrix3<f64> {
    Matrix3::from_row_slice(c)
}

/// A 6×6 matrix as a row-major `float64[36]` covariance.
pub fn matrix6_to_row_major(m: &Matrix6<f64>) -> [f64; 36] {
    std::array::from_fn(|i| m[(i / 6, i % 6)])
}

/// A row-major `float64[36]` covariance as a 6×6 matrix.
pub fn row_major_to_matrix6(c: &[f64; 36]) -> Matrix6<f64> {
    Matrix6::from_row_slice(c)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn quaternion_convention_is_nalgebras() {
        let q = UnitQuaternion::from_euler_angles(0.2, -0.3, 1.4);
        let m = Quaternion::from(q);
        assert_eq!((m.x, m.y, m.z, m.w), (q.i, q.j, q.k, q.w));
        assert_relative_eq!(m.to_unit_quaternion().unwrap(), q, epsilon = 1e-15);
        assert_eq!(
            Quaternion {
                x: 0.0,
                y: 0.0,
                z: 0.0,
                w: 0.0
            }
            .to_unit_quaternion(),
            None
        );
        assert_eq!(
            Quaternion {
                w: f64::NAN,
                ..Default::default()
            }
            .to_unit_quaternion(),
            None
        );
    }

    #[test]
    fn frame_helpers_agree_with_haltere_frames() {
        let w_frd = nalgebra::Vector3::new(0.5, -1.5, 2.5);
        let m = Vector3::from_body_frd(&w_frd);
        assert_eq!(nalgebra::Vector3::from(m), frd_to_flu(&w_frd));
        assert_eq!(m.to_body_frd(), w_frd);

        let q = UnitQuaternion::from_euler_angles(0.3, 0.1, -0.7);
        let back = Quaternion::from_attitude_frd_ned(&q)
            .to_attitude_frd_ned()
            .unwrap();
        assert_relative_eq!(back, q, epsilon = 1e-12);

        // A body vector rotated into the world must agree in both conventions.
        let v_world_enu = Quaternion::from_attitude_frd_ned(&q)
            .to_unit_quaternion()
            .unwrap()
            * nalgebra::Vector3::from(Vector3::from_body_frd(&w_frd));
        assert_relative_eq!(
            Vector3::from(v_world_enu).to_world_ned(),
            q * w_frd,
            epsilon = 1e-12
        );

        let p = nalgebra::Vector3::new(1.0, 2.0, -3.0);
        assert_eq!(Point::from_world_ned(&p).to_world_ned(), p);
        let (f, t) = Wrench::from_body_frd(&w_frd, &p).to_body_frd();
        assert_eq!((f, t), (w_frd, p));
    }

    #[test]
    fn world_to_body_transform_maps_body_points_like_the_attitude() {
        let q = UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1);
        let p_ned = nalgebra::Vector3::new(2.0, -1.0, -0.5);
        let t = TransformStamped::world_to_body_from_ned(
            Time { sec: 3, nanosec: 5 },
            "odom",
            "base_link",
            &p_ned,
            &q,
        );
        assert_eq!(t.header.frame_id, "odom");
        assert_eq!(t.child_frame_id, "base_link");
        assert_eq!(t.transform.translation.z, 0.5, "ENU up = -NED down");
        // A point fixed in the body, in FLU, lands where the NED state puts it.
        let x_frd = nalgebra::Vector3::new(0.1, 0.2, 0.3);
        let r = t.transform.rotation.to_unit_quaternion().unwrap();
        let tr = nalgebra::Vector3::from(t.transform.translation);
        let world_enu = r * nalgebra::Vector3::from(Vector3::from_body_frd(&x_frd)) + tr;
        assert_relative_eq!(
            Vector3::from(world_enu).to_world_ned(),
            q * x_frd + p_ned,
            epsilon = 1e-12
        );
        let pose = Pose::from(t.transform);
        assert_eq!(Transform::from(pose), t.transform);
    }

    #[test]
    fn covariances_are_row_major() {
        let m = Matrix3::new(1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0);
        assert_eq!(
            matrix3_to_row_major(&m),
            [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]
        );
        assert_eq!(row_major_to_matrix3(&matrix3_to_row_major(&m)), m);
        let c: [f64; 36] = std::array::from_fn(|i| i as f64);
        let m6 = row_major_to_matrix6(&c);
        assert_eq!(m6[(1, 0)], 6.0);
        assert_eq!(matrix6_to_row_major(&m6), c);
    }
}
