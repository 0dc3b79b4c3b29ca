//! Control allocation to the wings, dissertation §5.3.2 and Appendix C.
//!
//! # Geometry (Fig. 5-5, Table 5-3)
//! Body frame FRD. Each wing's stroke-averaged force acts at its centre of
//! pressure (CP), in the plane z = 0 through the centre of gravity (CG):
//! ```text
//! R_R = (d − L sin(α0 + δ_R),  +(w + L cos(α0 + δ_R)), 0)
//! R_L = (d − L sin(α0 + δ_L),  −(w + L cos(α0 + δ_L)), 0)
//! F_R = (F_xd/2 + ΔF_Rx, ΔF_Ry, F_zd/2 + ΔF_Rz),  F_L likewise
//! ```
//! with the trim `d = L sin α0` (App. C: `d − L sin α0 = 0`): at zero abduction
//! deviation the CPs sit abeam the CG. Torques are `T = R_R×F_R + R_L×F_L +
//! (0, M_R + M_L, 0)` (C-1)–(C-3); [`wing_wrench`] evaluates this exactly. Lift
//! is along −z (FRD), so a hovering `F_zd = −m g` is negative; every formula
//! below holds for either sign of `F_zd`.
//!
//! Haltere measurements: `Ω_b = (Ωb1, Ωb3)` (right, frame b) and `Ω_c =
//! (Ωc1, Ωc3)` (left, frame c) with, for the ERRATA frames and `η = α`,
//! `p = −(Ωb3 + Ωc3)/(2 sin η)`, `q = (Ωb3 − Ωc3)/(2 cos η)`, `r = −Ωb1 = −Ωc1`.
//!
//! # Modes
//! * [`contralateral`], (5-34)–(5-38): body rates known; symmetric commands,
//!   net force exactly the desired one.
//! * [`ipsilateral_abduction`], (5-45)–(5-55): each wing sees only its own
//!   haltere; pitch from the abduction deviation. The net z-force differs from
//!   `F_zd` by `ΔF_Rz + ΔF_Lz` (5-60).
//! * [`ipsilateral_moment`], (5-64)–(5-69): pitch from a wing moment, the
//!   abduction trimmed to zero; torques exact, the same z-force error (5-72).
//!
//! The text writes the yaw term of the ipsilateral modes with one common Ω1;
//! being ipsilateral, each wing here uses its own haltere's Ω1 (Ωb1 right, Ωc1
//! left), which are equal for a rigid body (3-11).

use fly_plant::{PerAxis, Wrench};
use haltere_frames::BodyFrd;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::feedback::RateEstimate;

/// Wing geometry of Fig. 5-5, m and rad.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WingGeometry {
    /// `w`: lateral offset of the wing hinge from the CG, m.
    pub hinge_offset_m: f64,
    /// `L`: hinge-to-CP distance along the wing, m.
    pub cp_distance_m: f64,
    /// `α0`: nominal abduction (sweep) angle from the lateral axis, rad.
    pub abduction_rad: f64,
    /// `η`: haltere stroke-plane setback from the lateral axis, rad (= α of Ch. 3).
    pub haltere_setback_rad: f64,
}

impl Default for WingGeometry {
    /// A blowfly-sized guess (the dissertation gives no numbers): wing length
    /// ≈ 9 mm with the CP at 5 mm, hinge 1.5 mm off the midline, 20° sweep,
    /// haltere setback 30°.
    fn default() -> Self {
        Self {
            hinge_offset_m: 1.5e-3,
            cp_distance_m: 5e-3,
            abduction_rad: 20f64.to_radians(),
            haltere_setback_rad: 30f64.to_radians(),
        }
    }
}

impl WingGeometry {
    /// `d = L sin α0`, m: the hinge's forward offset that trims the CP abeam the CG.
    pub fn hinge_forward_m(&self) -> f64 {
        self.cp_distance_m * self.abduction_rad.sin()
    }
    /// Lateral lever `w + L cos(α0 + δ)`, m.
    #[inline]
    pub fn lever(&self, delta: f64) -> f64 {
        self.hinge_offset_m + self.cp_distance_m * (self.abduction_rad + delta).cos()
    }
    /// Checks every field (finite, lengths > 0, angles in (0, π/2)).
    pub fn validate(&self) -> Result<(), String> {
        for (f, v) in [
            ("wing.hinge_offset_m", self.hinge_offset_m),
            ("wing.cp_distance_m", self.cp_distance_m),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{f}: must be finite and > 0, got {v}"));
            }
        }
        for (f, v) in [
            ("wing.abduction_rad", self.abduction_rad),
            ("wing.haltere_setback_rad", self.haltere_setback_rad),
        ] {
            if !(v.is_finite() && v > 0.0 && v < std::f64::consts::FRAC_PI_2) {
                return Err(format!("{f}: must be in (0, π/2), got {v}"));
            }
        }
        Ok(())
    }
}

/// Control deviations of both wings (Table 5-3), SI.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct WingCommand {
    /// `ΔF_R` (x, y, z), FRD, N: right wing force minus half the desired body force.
    pub d_force_right_n: Vector3<f64>,
    /// `ΔF_L`, FRD, N.
    pub d_force_left_n: Vector3<f64>,
    /// `δ_αR`, rad.
    pub d_abduction_right_rad: f64,
    /// `δ_αL`, rad.
    pub d_abduction_left_rad: f64,
    /// `M_R` about body y, N·m.
    pub moment_right_n_m: f64,
    /// `M_L` about body y, N·m.
    pub moment_left_n_m: f64,
}

impl std::ops::Add for WingCommand {
    type Output = WingCommand;
    fn add(self, o: WingCommand) -> WingCommand {
        WingCommand {
            d_force_right_n: self.d_force_right_n + o.d_force_right_n,
            d_force_left_n: self.d_force_left_n + o.d_force_left_n,
            d_abduction_right_rad: self.d_abduction_right_rad + o.d_abduction_right_rad,
            d_abduction_left_rad: self.d_abduction_left_rad + o.d_abduction_left_rad,
            moment_right_n_m: self.moment_right_n_m + o.moment_right_n_m,
            moment_left_n_m: self.moment_left_n_m + o.moment_left_n_m,
        }
    }
}

/// The exact wrench of a wing command about the CG, (C-1)–(C-3) plus the wing
/// moments of §5.3.2.3; FRD, N and N·m. `f_xd`, `f_zd`: desired body forces, N.
pub fn wing_wrench(g: &WingGeometry, f_xd: f64, f_zd: f64, c: &WingCommand) -> Wrench {
    let d = g.hinge_forward_m();
    let (l, a0) = (g.cp_distance_m, g.abduction_rad);
    let rr = Vector3::new(
        d - l * (a0 + c.d_abduction_right_rad).sin(),
        g.lever(c.d_abduction_right_rad),
        0.0,
    );
    let rl = Vector3::new(
        d - l * (a0 + c.d_abduction_left_rad).sin(),
        -g.lever(c.d_abduction_left_rad),
        0.0,
    );
    let half = Vector3::new(0.5 * f_xd, 0.0, 0.5 * f_zd);
    let fr = half + c.d_force_right_n;
    let fl = half + c.d_force_left_n;
    let torque = rr.cross(&fr)
        + rl.cross(&fl)
        + Vector3::new(0.0, c.moment_right_n_m + c.moment_left_n_m, 0.0);
    Wrench::new(fr + fl, torque)
}

/// Contralateral allocation of a desired torque `T` (FRD, N·m), the
/// generalisation of (5-34)–(5-38) with `−K_x p → T_x`, `−K_y q → T_y`,
/// `−K_z r → T_z`:
/// ```text
/// δ_α  ≈ T_y / (F_zd L cos α0)                       (5-34)
/// ΔF_Rz = T_x / (2 (w + L cos(α0 + δ_α))) = −ΔF_Lz    (5-35), (5-38)
/// ΔF_Rx = −T_z / (2 (w + L cos(α0 + δ_α))) = −ΔF_Lx   (5-36), (5-37)
/// ```
/// `f_zd` must be non-zero (pitch by abduction needs lift).
pub fn contralateral_torque(g: &WingGeometry, torque: &BodyFrd, f_zd: f64) -> WingCommand {
    let delta = torque.y / (f_zd * g.cp_distance_m * g.abduction_rad.cos());
    let lever = g.lever(delta);
    let dfz = torque.x / (2.0 * lever);
    let dfx = -torque.z / (2.0 * lever);
    WingCommand {
        d_force_right_n: Vector3::new(dfx, 0.0, dfz),
        d_force_left_n: Vector3::new(-dfx, 0.0, -dfz),
        d_abduction_right_rad: delta,
        d_abduction_left_rad: delta,
        ..Default::default()
    }
}

/// Contralateral rate damping, (5-34)–(5-38): `T = −K ω` with body rates
/// `ω = (p, q, r)` (FRD, rad/s) and gains `K` (N·m/(rad/s)).
pub fn contralateral(g: &WingGeometry, k: &PerAxis, w: &BodyFrd, f_zd: f64) -> WingCommand {
    contralateral_torque(g, &(-k.to_vector().component_mul(w)), f_zd)
}

/// Ipsilateral rate damping with abduction, (5-45)–(5-55):
/// ```text
/// C1 = K_y sin η (w + L cos α0)
/// C2 = (K_y sin η sin α0 − K_x cos η cos α0) L
/// C3 = sin η (w + L cos α0) cos η cos α0 L
/// δ_αR ≈ C1 Ωb3 / (C2 Ωb3 − C3 F_zd),   δ_αL ≈ C1 Ωc3 / (C2 Ωc3 + C3 F_zd)
/// ΔF_Rx = −K_z Ωb1 / (2 (w + L cos(α0 + δ_αR))),  ΔF_Lx = K_z Ωc1 / (2 (w + L cos(α0 + δ_αL)))
/// ΔF_Rz = K_x Ωb3 / (2 sin η (w + L cos(α0 + δ_αR))),  ΔF_Lz = −K_x Ωc3 / (2 sin η (w + L cos(α0 + δ_αL)))
/// ```
/// `right = (Ωb1, Ωb3)`, `left = (Ωc1, Ωc3)`, rad/s.
pub fn ipsilateral_abduction(
    g: &WingGeometry,
    k: &PerAxis,
    right: [f64; 2],
    left: [f64; 2],
    f_zd: f64,
) -> WingCommand {
    let (se, ce) = g.haltere_setback_rad.sin_cos();
    let (sa, ca) = g.abduction_rad.sin_cos();
    let l = g.cp_distance_m;
    let lever0 = g.lever(0.0);
    let c1 = k.pitch * se * lever0;
    let c2 = (k.pitch * se * sa - k.roll * ce * ca) * l;
    let c3 = se * lever0 * ce * ca * l;
    let [b1, b3] = right;
    let [c1m, c3m] = left;
    let dr = c1 * b3 / (c2 * b3 - c3 * f_zd);
    let dl = c1 * c3m / (c2 * c3m + c3 * f_zd);
    let (lr, ll) = (g.lever(dr), g.lever(dl));
    WingCommand {
        d_force_right_n: Vector3::new(-k.yaw * b1 / (2.0 * lr), 0.0, k.roll * b3 / (2.0 * se * lr)),
        d_force_left_n: Vector3::new(
            k.yaw * c1m / (2.0 * ll),
            0.0,
            -k.roll * c3m / (2.0 * se * ll),
        ),
        d_abduction_right_rad: dr,
        d_abduction_left_rad: dl,
        ..Default::default()
    }
}

/// Ipsilateral rate damping with a wing moment for pitch, (5-64)–(5-69),
/// abduction trimmed to zero:
/// ```text
/// ΔF_Rz =  K_x Ωb3 / (2 sin η (w + L cos α0)),  ΔF_Lz = −K_x Ωc3 / (2 sin η (w + L cos α0))
/// M_R   = −K_y Ωb3 / (2 cos η),                 M_L   =  K_y Ωc3 / (2 cos η)
/// ΔF_Rx = −K_z Ωb1 / (2 (w + L cos α0)),        ΔF_Lx =  K_z Ωc1 / (2 (w + L cos α0))
/// ```
pub fn ipsilateral_moment(
    g: &WingGeometry,
    k: &PerAxis,
    right: [f64; 2],
    left: [f64; 2],
) -> WingCommand {
    let (se, ce) = g.haltere_setback_rad.sin_cos();
    let lever = g.lever(0.0);
    let [b1, b3] = right;
    let [c1, c3] = left;
    WingCommand {
        d_force_right_n: Vector3::new(
            -k.yaw * b1 / (2.0 * lever),
            0.0,
            k.roll * b3 / (2.0 * se * lever),
        ),
        d_force_left_n: Vector3::new(
            k.yaw * c1 / (2.0 * lever),
            0.0,
            -k.roll * c3 / (2.0 * se * lever),
        ),
        moment_right_n_m: -k.pitch * b3 / (2.0 * ce),
        moment_left_n_m: k.pitch * c3 / (2.0 * ce),
        ..Default::default()
    }
}

/// How the commanded wrench reaches the body in the closed loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AllocationMode {
    /// The commanded wrench is applied exactly, as in the dissertation's 6DOF
    /// runs (§5.3.3: "as if bilateral combination were allowed", (5-39)–(5-44)).
    #[default]
    Ideal,
    /// Through the wings with contralateral (bilateral) commands, (5-34)–(5-38).
    Contralateral,
    /// Damping through ipsilateral abduction, (5-45)–(5-55).
    IpsilateralAbduction,
    /// Damping through ipsilateral wing moments, (5-64)–(5-69).
    IpsilateralMoment,
}

impl AllocationMode {
    pub const ALL: [AllocationMode; 4] = [
        AllocationMode::Ideal,
        AllocationMode::Contralateral,
        AllocationMode::IpsilateralAbduction,
        AllocationMode::IpsilateralMoment,
    ];
    pub fn name(self) -> &'static str {
        match self {
            AllocationMode::Ideal => "ideal",
            AllocationMode::Contralateral => "contralateral",
            AllocationMode::IpsilateralAbduction => "ipsilateral-abduction",
            AllocationMode::IpsilateralMoment => "ipsilateral-moment",
        }
    }
}

/// The wing command and the wrench it really produces for a commanded wrench.
///
/// `commanded`: the controller's wrench (force `F_xd`, 0, `F_zd`; torque `T`,
/// after the tanh limits); `damping`: its linear damping part `−K_d ω̂` (FRD,
/// N·m) and `estimate` the rates behind it. For the ipsilateral modes the
/// damping goes through the ipsilateral formulas with each side's haltere
/// components and gains `K_d`, and the rest of the torque (the visual steering
/// part, `T − damping`) through contralateral commands; the contralateral mode
/// allocates all of `T` contralaterally. The returned wrench is exact (C-3).
pub fn allocate(
    mode: AllocationMode,
    g: &WingGeometry,
    kd: &PerAxis,
    commanded: &Wrench,
    damping: &BodyFrd,
    estimate: Option<&RateEstimate>,
) -> (WingCommand, Wrench) {
    let f_xd = commanded.force_body_n.x;
    let f_zd = commanded.force_body_n.z;
    let t = commanded.torque_body_n_m;
    let cmd = match (mode, estimate) {
        (AllocationMode::Ideal, _) => return (WingCommand::default(), *commanded),
        (AllocationMode::Contralateral, _) | (_, None) => contralateral_torque(g, &t, f_zd),
        (AllocationMode::IpsilateralAbduction, Some(e)) => {
            contralateral_torque(g, &(t - damping), f_zd)
                + ipsilateral_abduction(g, kd, e.right, e.left, f_zd)
        }
        (AllocationMode::IpsilateralMoment, Some(e)) => {
            contralateral_torque(g, &(t - damping), f_zd)
                + ipsilateral_moment(g, kd, e.right, e.left)
        }
    };
    let wrench = wing_wrench(g, f_xd, f_zd, &cmd);
    (cmd, wrench)
}
