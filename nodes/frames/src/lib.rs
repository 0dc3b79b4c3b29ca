//! Frames, units and the quaternion convention of the whole project.
//!
//! This crate is the one place that says which way the axes point. Every other
//! crate takes its vectors in the frames named here and converts only at its
//! edge, through the functions below.
//!
//! # Frames
//! * **Dissertation body frame, FRD** ([`BodyFrd`]): x1 roll axis forward,
//!   x2 pitch axis to the right, x3 yaw axis down (App. B, gravity = +g·k̂).
//!   Body rates `(W1, W2, W3)` of eq. (3-7) are components in this frame.
//!   All the physics crates (haltere dynamics, plant, behaviour, control) work
//!   in this frame, so their code reads like the equations.
//! * **Dissertation world frame, NED**: x north, y east, z down, gravity +g ẑ.
//! * **ROS body frame, FLU** (REP-103 `base_link`): x forward, y left, z up.
//! * **ROS world frame, ENU** (REP-103 `odom`/`map`): x east, y north, z up.
//! * **Haltere frames** `b` (right) and `c` (left), see [`haltere`].
//!
//! FRD ↔ FLU is the rotation by π about x: `(x, y, z) ↦ (x, −y, −z)`.
//! NED ↔ ENU swaps x and y and negates z: `(n, e, d) ↦ (e, n, −d)`.
//! These conversions happen only where a ROS message is read or written.
//!
//! # Quaternion convention
//! nalgebra's `UnitQuaternion` (Hamilton, scalar `w` first in `new(w, i, j, k)`,
//! stored `[i, j, k, w]`), with `q` the rotation **from body to world**:
//! `v_world = q * v_body`. `geometry_msgs/Quaternion` uses the same Hamilton
//! convention with fields `x, y, z, w`.
//!
//! # Units
//! SI throughout: s, m, kg, rad, rad/s, N, N·m. Frequencies given in Hz in
//! parameter files are converted to angular frequency `ω = 2π f` once, when the
//! parameters are read (ERRATA item 3).
//!
//! # Shared types
//! [`BodyRates`] (W and dW/dt, FRD) is the input of every haltere model;
//! [`FieldError`] is the one validation error of every parameter struct;
//! [`check_finite`], [`check_positive`], [`check_non_negative`] and
//! [`check_range`] are the "finite and in range" checks that make one.

pub mod haltere;

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// A 3-vector with components in the dissertation's FRD body frame.
pub type BodyFrd = Vector3<f64>;
/// A 3-vector with components in the ROS REP-103 FLU body frame.
pub type BodyFlu = Vector3<f64>;

/// Body rate W (FRD, rad/s) and dW/dt (rad/s²) at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BodyRates {
    pub w: BodyFrd,
    pub w_dot: BodyFrd,
}

impl BodyRates {
    /// A constant rate: `w` with dW/dt = 0.
    pub fn constant(w: BodyFrd) -> Self {
        Self {
            w,
            w_dot: BodyFrd::zeros(),
        }
    }
}

/// A value that failed validation: the field's (dotted) name and why.
///
/// The one `{field, reason}` error of the workspace. A library names the
/// field as its own struct calls it (`natural_freq_hz`); whoever nests that
/// struct prefixes the name with [`FieldError::within`]
/// (`haltere.natural_freq_hz`), so the full path is built where it is known.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{field}: {reason}")]
pub struct FieldError {
    /// The field's name, dotted for nested structs (`haltere.dt`).
    pub field: String,
    /// Why the value was refused, e.g. `must be finite and > 0, got -1`.
    pub reason: String,
}

impl FieldError {
    pub fn new(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            reason: reason.into(),
        }
    }

    /// The same error one level down: field `x` becomes `prefix.x`.
    pub fn within(self, prefix: &str) -> Self {
        Self {
            field: format!("{prefix}.{}", self.field),
            reason: self.reason,
        }
    }

    /// [`FieldError::within`] as a function, for `map_err`:
    /// `haltere.validate().map_err(FieldError::nested("haltere"))`.
    pub fn nested(prefix: &str) -> impl Fn(FieldError) -> FieldError + '_ {
        move |e| e.within(prefix)
    }
}

/// `v` finite (not NaN, not ±∞), or `field: must be finite, got {v}`.
pub fn check_finite(field: &str, v: f64) -> Result<(), FieldError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(FieldError::new(field, format!("must be finite, got {v}")))
    }
}

/// `v` finite and `> 0`, or `field: must be finite and > 0, got {v}`.
pub fn check_positive(field: &str, v: f64) -> Result<(), FieldError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(FieldError::new(
            field,
            format!("must be finite and > 0, got {v}"),
        ))
    }
}

/// `v` finite and `≥ 0`, or `field: must be finite and ≥ 0, got {v}`.
pub fn check_non_negative(field: &str, v: f64) -> Result<(), FieldError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(FieldError::new(
            field,
            format!("must be finite and ≥ 0, got {v}"),
        ))
    }
}

/// `v` finite and in the closed interval `[lo, hi]`, or
/// `field: must be finite and in [lo, hi], got {v}`.
pub fn check_range(
    field: &str,
    v: f64,
    range: std::ops::RangeInclusive<f64>,
) -> Result<(), FieldError> {
    if v.is_finite() && range.contains(&v) {
        Ok(())
    } else {
        Err(FieldError::new(
            field,
            format!(
                "must be finite and in [{}, {}], got {v}",
                range.start(),
                range.end()
            ),
        ))
    }
}

/// Hz → rad/s: `ω = 2π f`.
#[inline]
pub fn hz_to_rad_s(f_hz: f64) -> f64 {
    std::f64::consts::TAU * f_hz
}

/// Body-frame vector FRD → FLU: `(x, y, z) ↦ (x, −y, −z)`.
#[inline]
pub fn frd_to_flu(v: &BodyFrd) -> BodyFlu {
    Vector3::new(v.x, -v.y, -v.z)
}

/// Body-frame vector FLU → FRD: `(x, y, z) ↦ (x, −y, −z)` (its own inverse).
#[inline]
pub fn flu_to_frd(v: &BodyFlu) -> BodyFrd {
    Vector3::new(v.x, -v.y, -v.z)
}

/// World vector NED → ENU: `(n, e, d) ↦ (e, n, −d)`.
#[inline]
pub fn ned_to_enu(v: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(v.y, v.x, -v.z)
}

/// World vector ENU → NED: `(e, n, u) ↦ (n, e, −u)`.
#[inline]
pub fn enu_to_ned(v: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(v.y, v.x, -v.z)
}

/// The constant rotation matrices behind the conversions above.
fn frd_flu_matrix() -> Matrix3<f64> {
    Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0))
}
fn ned_enu_matrix() -> Matrix3<f64> {
    Matrix3::new(0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0)
}

/// Heading (yaw) NED → ENU: an azimuth ψ clockwise from north becomes the
/// ENU yaw π/2 − ψ, counter-clockwise from east (not wrapped).
#[inline]
pub fn yaw_ned_to_enu(psi: f64) -> f64 {
    std::f64::consts::FRAC_PI_2 - psi
}

/// ENU yaw → NED heading, `ψ = π/2 − yaw` (not wrapped).
#[inline]
pub fn yaw_enu_to_ned(yaw: f64) -> f64 {
    std::f64::consts::FRAC_PI_2 - yaw
}

/// Attitude body(FRD)→world(NED) into body(FLU)→world(ENU):
/// `R_enu_flu = M_ned→enu · R_ned_frd · M_flu→frd`.
pub fn attitude_frd_ned_to_flu_enu(q: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    let r = ned_enu_matrix() * q.to_rotation_matrix().matrix() * frd_flu_matrix();
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r))
}

/// Attitude body(FLU)→world(ENU) into body(FRD)→world(NED), the inverse of
/// [`attitude_frd_ned_to_flu_enu`].
pub fn attitude_flu_enu_to_frd_ned(q: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    let r = ned_enu_matrix() * q.to_rotation_matrix().matrix() * frd_flu_matrix();
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r))
}

/// Which haltere. The right haltere carries frame `b`, the left frame `c`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    Right,
    Left,
}

impl Side {
    pub const BOTH: [Side; 2] = [Side::Right, Side::Left];

    /// The other side.
    pub fn mirror(self) -> Side {
        match self {
            Side::Right => Side::Left,
            Side::Left => Side::Right,
        }
    }

    /// Lower-case name, as used in topic names (`/haltere/right/...`).
    pub fn name(self) -> &'static str {
        match self {
            Side::Right => "right",
            Side::Left => "left",
        }
    }
}

impl std::str::FromStr for Side {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "right" | "r" | "b" => Ok(Side::Right),
            "left" | "l" | "c" => Ok(Side::Left),
            other => Err(format!(
                "unknown side '{other}', expected 'right' or 'left'"
            )),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn field_error_nests_names() {
        let e = FieldError::new("dt", "must be > 0");
        assert_eq!(e.to_string(), "dt: must be > 0");
        let e = e.within("haltere").within("sensing");
        assert_eq!(e.field, "sensing.haltere.dt");
        assert_eq!(e.to_string(), "sensing.haltere.dt: must be > 0");
        let r: Result<(), FieldError> = Err(FieldError::new("count", "must be ≥ 1"));
        assert_eq!(
            r.map_err(FieldError::nested("campaniform"))
                .unwrap_err()
                .field,
            "campaniform.count"
        );
    }

    #[test]
    fn checks_accept_the_bounds_and_refuse_nan_and_infinities() {
        let bad = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY];
        assert_eq!(bad.len(), 3);
        for v in bad {
            for e in [
                check_finite("x", v),
                check_positive("x", v),
                check_non_negative("x", v),
                check_range("x", v, f64::NEG_INFINITY..=f64::INFINITY),
            ] {
                let e = e.unwrap_err();
                assert_eq!(e.field, "x");
                assert!(e.reason.contains(&v.to_string()), "{e}");
            }
        }
        assert_eq!(check_finite("x", -1e300), Ok(()));

        assert_eq!(check_positive("p", f64::MIN_POSITIVE), Ok(()));
        let e = check_positive("p", 0.0).unwrap_err();
        assert_eq!(e.to_string(), "p: must be finite and > 0, got 0");
        assert!(check_positive("p", -1.0).is_err());

        assert_eq!(check_non_negative("n", 0.0), Ok(()));
        assert_eq!(check_non_negative("n", -0.0), Ok(()));
        let e = check_non_negative("n", -1e-300).unwrap_err();
        assert_eq!(e.field, "n");
        assert!(e.reason.starts_with("must be finite and ≥ 0"), "{e}");

        assert_eq!(check_range("r", 0.0, 0.0..=1.0), Ok(()));
        assert_eq!(check_range("r", 1.0, 0.0..=1.0), Ok(()));
        assert!(check_range("r", -1e-12, 0.0..=1.0).is_err());
        let e = check_range("r", 1.5, 0.0..=1.0).unwrap_err();
        assert_eq!(e.to_string(), "r: must be finite and in [0, 1], got 1.5");
    }

    #[test]
    fn frd_flu_round_trip() {
        let v = Vector3::new(0.3, -1.2, 4.5);
        assert_eq!(flu_to_frd(&frd_to_flu(&v)), v);
        assert_eq!(enu_to_ned(&ned_to_enu(&v)), v);
    }

    #[test]
    fn attitude_conversion_matches_vector_conversion() {
        let q = UnitQuaternion::from_euler_angles(0.3, -0.4, 1.1);
        let q_ros = attitude_frd_ned_to_flu_enu(&q);
        let v_frd = Vector3::new(1.0, 2.0, -0.5);
        // Rotating then converting equals converting then rotating.
        let a = ned_to_enu(&(q * v_frd));
        let b = q_ros * frd_to_flu(&v_frd);
        assert_relative_eq!(a, b, epsilon = 1e-12);
        let back = attitude_flu_enu_to_frd_ned(&q_ros);
        assert_relative_eq!(back.angle_to(&q), 0.0, epsilon = 1e-9);
    }

    #[test]
    fn identity_attitude_is_a_fly_facing_north_level() {
        // FRD body aligned with NED is, in ROS terms, FLU facing north (ENU yaw +90°).
        let q_ros = attitude_frd_ned_to_flu_enu(&UnitQuaternion::identity());
        let forward = q_ros * Vector3::x();
        assert_relative_eq!(forward, Vector3::y(), epsilon = 1e-12);
        let up = q_ros * Vector3::z();
        assert_relative_eq!(up, Vector3::z(), epsilon = 1e-12);
    }
}
