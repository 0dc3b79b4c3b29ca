//! Equations of motion (5-1)–(5-4) / (B-3), (B-4), (B-8), (B-9), plus drag and
//! the muscle lag, as one first-order system `ẋ = f(x, u)`.
//!
//! Frames and units: body frame FRD (x1 forward, x2 right, x3 down), world
//! frame NED, quaternion `e = (e0, ex, ey, ez)` body→world (`v_world = e ⊗ v_body ⊗ e*`),
//! SI units. Air is still, so airspeed is the inertial velocity.

use nalgebra::{Matrix3, SVector, Vector3};

use crate::plant::{PlantParams, RotationalDragLaw};

/// Length of the packed state vector.
pub(crate) const N: usize = 19;
/// Packed state: `[x y z | u v w | e0 ex ey ez | p q r | Fx Fy Fz | Tx Ty Tz]`
/// (NED position m, FRD velocity m/s, quaternion, FRD rates rad/s, applied FRD
/// force N, applied FRD torque N·m).
pub(crate) type X = SVector<f64, N>;

pub(crate) const POS: usize = 0;
pub(crate) const VEL: usize = 3;
pub(crate) const QUAT: usize = 6;
pub(crate) const RATE: usize = 10;
pub(crate) const FORCE: usize = 13;
pub(crate) const TORQUE: usize = 16;

#[inline]
pub(crate) fn v3(x: &X, i: usize) -> Vector3<f64> {
    Vector3::new(x[i], x[i + 1], x[i + 2])
}

#[inline]
pub(crate) fn set3(x: &mut X, i: usize, v: &Vector3<f64>) {
    x[i] = v.x;
    x[i + 1] = v.y;
    x[i + 2] = v.z;
}

/// The rotation matrix body→world of a (not necessarily unit) quaternion,
/// `R = (e0² − |e|²) 𝟙 + 2 e eᵀ + 2 e0 [e]ₓ`. For a unit quaternion this is the
/// rotation; its third row is the gravity direction of (5-1):
/// `(2(ex ez − ey e0), 2(ey ez + ex e0), ez² + e0² − ex² − ey²)`.
#[inline]
pub(crate) fn rotation_body_to_world(e0: f64, ex: f64, ey: f64, ez: f64) -> Matrix3<f64> {
    let (xx, yy, zz, ww) = (ex * ex, ey * ey, ez * ez, e0 * e0);
    let (xy, xz, yz) = (ex * ey, ex * ez, ey * ez);
    let (wx, wy, wz) = (e0 * ex, e0 * ey, e0 * ez);
    Matrix3::new(
        ww + xx - yy - zz,
        2.0 * (xy - wz),
        2.0 * (xz + wy),
        2.0 * (xy + wz),
        ww - xx + yy - zz,
        2.0 * (yz - wx),
        2.0 * (xz - wy),
        2.0 * (yz + wx),
        ww - xx - yy + zz,
    )
}

/// Aerodynamic drag force, body frame FRD, N (§5.2.3: quadratic, parallel to
/// the velocity): `F_d = −D ‖V‖ V`.
#[inline]
pub(crate) fn drag_force(d: f64, v_body: &Vector3<f64>) -> Vector3<f64> {
    -d * v_body.norm() * v_body
}

/// Aerodynamic drag torque, body frame FRD, N·m (§5.2.3: quadratic in the
/// angular rate). `VectorNorm`: `T_d,i = −C_i ‖ω‖ ω_i` (parallel to ω when the
/// `C_i` are equal); `PerAxis`: `T_d,i = −C_i |ω_i| ω_i`. Both give `C_i ω_max²`
/// for a rotation at `ω_max` about one body axis.
#[inline]
pub(crate) fn drag_torque(
    law: RotationalDragLaw,
    c: &Vector3<f64>,
    w: &Vector3<f64>,
) -> Vector3<f64> {
    match law {
        RotationalDragLaw::VectorNorm => -w.norm() * c.component_mul(w),
        RotationalDragLaw::PerAxis => -Vector3::new(
            c.x * w.x.abs() * w.x,
            c.y * w.y.abs() * w.y,
            c.z * w.z.abs() * w.z,
        ),
    }
}

/// The bracketed gyroscopic terms of (5-2) written out as printed, body frame
/// FRD, N·m (without the applied torque):
/// ```text
/// (Iyy − Izz) q r + Iyz (q² − r²) + Ixz p q − Ixy p r
/// (Izz − Ixx) p r + Ixz (r² − p²) + Ixy q r − Iyz p q
/// (Ixx − Iyy) p q + Ixy (p² − q²) + Iyz p r − Ixz q r
/// ```
/// This equals `−ω × (I_b ω)` with `I_b` of (B-6); the plant uses the matrix
/// form, and a test checks that the two agree.
pub fn gyroscopic_terms_5_2(inertia: &crate::params::Inertia, w: &Vector3<f64>) -> Vector3<f64> {
    let (p, q, r) = (w.x, w.y, w.z);
    let i = inertia;
    Vector3::new(
        (i.iyy - i.izz) * q * r + i.iyz * (q * q - r * r) + i.ixz * p * q - i.ixy * p * r,
        (i.izz - i.ixx) * p * r + i.ixz * (r * r - p * p) + i.ixy * q * r - i.iyz * p * q,
        (i.ixx - i.iyy) * p * q + i.ixy * (p * p - q * q) + i.iyz * p * r - i.ixz * q * r,
    )
}

/// Validated parameters with the constant matrices precomputed.
#[derive(Debug, Clone)]
pub(crate) struct Model {
    pub(crate) inv_mass: f64,
    pub(crate) inertia: Matrix3<f64>,
    pub(crate) inv_inertia: Matrix3<f64>,
    pub(crate) gravity: f64,
    pub(crate) drag: f64,
    pub(crate) rot_drag: Vector3<f64>,
    pub(crate) rot_drag_law: RotationalDragLaw,
    /// `1/τ` of the muscle lag, 1/s; `None` for τ = 0 (no lag).
    pub(crate) inv_tau: Option<f64>,
}

/// Accelerations of the rigid body at one state (all body frame FRD).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Accelerations {
    /// `(u̇, v̇, ẇ)` of (5-1), m/s².
    pub(crate) vel_dot: Vector3<f64>,
    /// `(ṗ, q̇, ṙ)` of (5-2), rad/s².
    pub(crate) rate_dot: Vector3<f64>,
    /// Non-gravitational acceleration `(F_wing + F_drag)/m`, m/s² (what an
    /// accelerometer at the centre of mass reads).
    pub(crate) specific_force: Vector3<f64>,
    pub(crate) drag_force: Vector3<f64>,
    pub(crate) drag_torque: Vector3<f64>,
}

impl Model {
    pub(crate) fn new(p: &PlantParams) -> Self {
        let inertia = p.inertia.matrix();
        // Positive definiteness was checked by validation, so the inverse exists.
        let inv_inertia = inertia
            .try_inverse()
            .expect("validated inertia is positive definite");
        let tau = p.muscle.time_constant_s;
        Self {
            inv_mass: 1.0 / p.mass_kg,
            inertia,
            inv_inertia,
            gravity: p.gravity_m_s2,
            drag: p.drag_coeff_n_per_m2_s2,
            rot_drag: p.rot_drag_coeff_n_m_per_rad2_s2.to_vector(),
            rot_drag_law: p.rot_drag_law,
            inv_tau: if tau > 0.0 { Some(1.0 / tau) } else { None },
        }
    }

    /// Translational (5-1) and rotational (5-2) accelerations:
    /// ```text
    /// V̇ = g Rᵀ k̂ + (F_wing + F_drag)/m − ω × V                 (5-1), (B-3)
    /// ω̇ = I_b⁻¹ (T_wing + T_drag − ω × (I_b ω))                 (5-2), (B-8)
    /// ```
    #[inline]
    pub(crate) fn accelerations(&self, x: &X) -> Accelerations {
        let v = v3(x, VEL);
        let w = v3(x, RATE);
        let (e0, ex, ey, ez) = (x[QUAT], x[QUAT + 1], x[QUAT + 2], x[QUAT + 3]);
        // Gravity in the body frame, g·(third row of R) as in (5-1).
        let g_body = self.gravity
            * Vector3::new(
                2.0 * (ex * ez - ey * e0),
                2.0 * (ey * ez + ex * e0),
                ez * ez + e0 * e0 - ex * ex - ey * ey,
            );
        let fd = drag_force(self.drag, &v);
        let specific_force = (v3(x, FORCE) + fd) * self.inv_mass;
        let vel_dot = g_body + specific_force - w.cross(&v);
        let td = drag_torque(self.rot_drag_law, &self.rot_drag, &w);
        let rate_dot = self.inv_inertia * (v3(x, TORQUE) + td - w.cross(&(self.inertia * w)));
        Accelerations {
            vel_dot,
            rate_dot,
            specific_force,
            drag_force: fd,
            drag_torque: td,
        }
    }

    /// Full right-hand side `ẋ = f(x, u)` with `u` the commanded wrench
    /// `(F_cmd, T_cmd)`, body frame FRD:
    /// * position, (5-3)/(B-5): `ẋ_NED = e ⊗ (0, V) ⊗ e* = R V`;
    /// * velocity and rates, (5-1) and (5-2), see [`Model::accelerations`];
    /// * quaternion, (5-4)/(B-9): `ė = ½ Ξ(e) ω`, i.e. `ė = ½ e ⊗ (0, ω)`;
    /// * muscle lag (§5.3.3): `τ Ḟ = F_cmd − F`, `τ Ṫ = T_cmd − T`
    ///   (zero when τ = 0: the applied wrench is then set to the command).
    #[inline]
    pub(crate) fn derivative(&self, x: &X, f_cmd: &Vector3<f64>, t_cmd: &Vector3<f64>) -> X {
        let a = self.accelerations(x);
        let v = v3(x, VEL);
        let w = v3(x, RATE);
        let (e0, ex, ey, ez) = (x[QUAT], x[QUAT + 1], x[QUAT + 2], x[QUAT + 3]);
        let pos_dot = rotation_body_to_world(e0, ex, ey, ez) * v;
        let (p, q, r) = (w.x, w.y, w.z);
        let mut d = X::zeros();
        set3(&mut d, POS, &pos_dot);
        set3(&mut d, VEL, &a.vel_dot);
        // (5-4)
        d[QUAT] = 0.5 * (-ex * p - ey * q - ez * r);
        d[QUAT + 1] = 0.5 * (e0 * p - ez * q + ey * r);
        d[QUAT + 2] = 0.5 * (ez * p + e0 * q - ex * r);
        d[QUAT + 3] = 0.5 * (-ey * p + ex * q + e0 * r);
        set3(&mut d, RATE, &a.rate_dot);
        if let Some(k) = self.inv_tau {
            set3(&mut d, FORCE, &((f_cmd - v3(x, FORCE)) * k));
            set3(&mut d, TORQUE, &((t_cmd - v3(x, TORQUE)) * k));
        }
        d
    }
}
