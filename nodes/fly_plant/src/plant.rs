//! The 6DOF plant: parameters, state, wrench input and the stepping integrator.

use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use haltere_frames::{check_finite, check_non_negative, check_positive, BodyFrd, FieldError};

use crate::derived::{DerivedParams, PerAxis};
use crate::dynamics::{self, Model, FORCE, N, POS, QUAT, RATE, TORQUE, VEL, X};
use crate::params::{Inertia, Species, STANDARD_GRAVITY};

/// Time-integration scheme of [`FlyPlant::step`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Integrator {
    /// Classical 4th-order Runge–Kutta, 4 evaluations of `f` per step.
    Rk4,
    /// What the dissertation uses (§5.2, ref. [70]): 4th-order
    /// Adams–Bashforth predictor / Adams–Moulton corrector (PECE), started by
    /// three RK4 steps; 2 evaluations of `f` per step. The start is repeated
    /// whenever `dt` changes or the state is reset.
    #[default]
    Abm4,
}

/// Form of the quadratic rotational drag (§5.2.3 says only "quadratic
/// functions acting parallel to the ... angular rate vectors").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RotationalDragLaw {
    /// `T_d,i = −C_i ‖ω‖ ω_i`, FRD, N·m: parallel to ω for equal `C_i`, the
    /// rotational analogue of the translational `−D ‖V‖ V`.
    #[default]
    VectorNorm,
    /// `T_d,i = −C_i |ω_i| ω_i`, FRD, N·m: each axis on its own.
    PerAxis,
}

/// First-order muscle response between commanded and applied wrench (§5.3.3):
/// `τ dW/dt = W_cmd − W`, for force and torque alike.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MuscleResponse {
    /// Time constant `τ`, s. §5.3.3: "equal to the oscillation period of the
    /// wings/halteres", 1/150 Hz = 6.67 ms. `0` applies the command at once.
    pub time_constant_s: f64,
}

impl Default for MuscleResponse {
    fn default() -> Self {
        Self {
            time_constant_s: 1.0 / 150.0,
        }
    }
}

/// Everything the plant needs, SI units, body frame FRD.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantParams {
    /// Mass `m = W/g`, kg.
    pub mass_kg: f64,
    /// Inertia about the centre of mass, FRD, kg·m² (B-6).
    pub inertia: Inertia,
    /// Gravity `g` along +z of NED, m/s² (App. B: `g k̂`).
    #[serde(default = "default_gravity")]
    pub gravity_m_s2: f64,
    /// Translational drag `D` of `F_d = −D ‖V‖ V`, N/(m/s)².
    pub drag_coeff_n_per_m2_s2: f64,
    /// Rotational drag `C` per axis, N·m/(rad/s)², see [`RotationalDragLaw`].
    pub rot_drag_coeff_n_m_per_rad2_s2: PerAxis,
    /// Form of the rotational drag.
    #[serde(default)]
    pub rot_drag_law: RotationalDragLaw,
    /// Muscle lag between commanded and applied wrench.
    #[serde(default)]
    pub muscle: MuscleResponse,
    /// Integration scheme.
    #[serde(default)]
    pub integrator: Integrator,
}

fn default_gravity() -> f64 {
    STANDARD_GRAVITY
}

impl PlantParams {
    /// Plant of a species with the drag coefficients of Table 5-2, standard
    /// gravity, the §5.3.3 muscle lag (τ = 1/150 s) and the ABM4 integrator.
    pub fn from_species(species: &Species, derived: &DerivedParams) -> Self {
        Self {
            mass_kg: species.mass_kg,
            inertia: species.inertia,
            gravity_m_s2: STANDARD_GRAVITY,
            drag_coeff_n_per_m2_s2: derived.drag_coeff_n_per_m2_s2,
            rot_drag_coeff_n_m_per_rad2_s2: derived.rot_drag_coeff_n_m_per_rad2_s2,
            rot_drag_law: RotationalDragLaw::default(),
            muscle: MuscleResponse::default(),
            integrator: Integrator::default(),
        }
    }

    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), FieldError> {
        check_positive("mass_kg", self.mass_kg)?;
        self.inertia.validate("inertia")?;
        check_non_negative("gravity_m_s2", self.gravity_m_s2)?;
        check_non_negative("drag_coeff_n_per_m2_s2", self.drag_coeff_n_per_m2_s2)?;
        let c = &self.rot_drag_coeff_n_m_per_rad2_s2;
        check_non_negative("rot_drag_coeff_n_m_per_rad2_s2.roll", c.roll)?;
        check_non_negative("rot_drag_coeff_n_m_per_rad2_s2.pitch", c.pitch)?;
        check_non_negative("rot_drag_coeff_n_m_per_rad2_s2.yaw", c.yaw)?;
        check_non_negative("muscle.time_constant_s", self.muscle.time_constant_s)?;
        Ok(())
    }
}

/// Body-frame wrench, FRD: force in N and torque about the centre of mass in N·m.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Wrench {
    /// Force, body frame FRD, N.
    pub force_body_n: BodyFrd,
    /// Torque about the centre of mass, body frame FRD, N·m.
    pub torque_body_n_m: BodyFrd,
}

impl Wrench {
    /// Zero force and torque.
    pub fn zero() -> Self {
        Self::default()
    }

    /// A wrench from force (N) and torque (N·m), FRD.
    pub fn new(force_body_n: BodyFrd, torque_body_n_m: BodyFrd) -> Self {
        Self {
            force_body_n,
            torque_body_n_m,
        }
    }

    /// The first non-finite component, named `force.x` … `torque.z`.
    fn first_non_finite(&self) -> Option<(&'static str, f64)> {
        const NAMES: [&str; 6] = [
            "force.x", "force.y", "force.z", "torque.x", "torque.y", "torque.z",
        ];
        let vals = [
            self.force_body_n.x,
            self.force_body_n.y,
            self.force_body_n.z,
            self.torque_body_n_m.x,
            self.torque_body_n_m.y,
            self.torque_body_n_m.z,
        ];
        NAMES
            .iter()
            .zip(vals)
            .find(|(_, v)| !v.is_finite())
            .map(|(n, v)| (*n, v))
    }
}

/// Rigid-body state of the fly: the 13 states of (5-1)–(5-4).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RigidBodyState {
    /// Centre-of-mass position, world frame NED, m.
    pub position_ned_m: Vector3<f64>,
    /// Inertial velocity `(u, v, w)` in body frame FRD, m/s (as in (5-1)).
    pub velocity_body_m_s: BodyFrd,
    /// Attitude, body (FRD) → world (NED): `v_world = q * v_body`.
    pub attitude: UnitQuaternion<f64>,
    /// Inertial angular velocity `(p, q, r)` in body frame FRD, rad/s.
    pub body_rates_rad_s: BodyFrd,
}

impl Default for RigidBodyState {
    fn default() -> Self {
        Self::at_rest(Vector3::zeros())
    }
}

impl RigidBodyState {
    /// At rest at `position_ned_m`, level, facing north.
    pub fn at_rest(position_ned_m: Vector3<f64>) -> Self {
        Self {
            position_ned_m,
            velocity_body_m_s: BodyFrd::zeros(),
            attitude: UnitQuaternion::identity(),
            body_rates_rad_s: BodyFrd::zeros(),
        }
    }

    /// Inertial velocity in the world frame NED, m/s: `q * V_body`.
    pub fn velocity_ned_m_s(&self) -> Vector3<f64> {
        self.attitude * self.velocity_body_m_s
    }

    /// Angular momentum about the centre of mass in world frame NED,
    /// kg·m²/s: `L = q * (I_b ω)`.
    pub fn angular_momentum_ned(&self, inertia: &Inertia) -> Vector3<f64> {
        self.attitude * (inertia.matrix() * self.body_rates_rad_s)
    }

    /// Rotational kinetic energy `½ ωᵀ I_b ω`, J.
    pub fn rotational_energy_j(&self, inertia: &Inertia) -> f64 {
        0.5 * self
            .body_rates_rad_s
            .dot(&(inertia.matrix() * self.body_rates_rad_s))
    }

    fn validate(&self) -> Result<(), PlantError> {
        let q = self.attitude.quaternion();
        let checks: [(&'static str, &[f64]); 4] = [
            ("position_ned_m", self.position_ned_m.as_slice()),
            ("velocity_body_m_s", self.velocity_body_m_s.as_slice()),
            ("attitude", q.coords.as_slice()),
            ("body_rates_rad_s", self.body_rates_rad_s.as_slice()),
        ];
        for (field, vals) in checks {
            if let Some(&value) = vals.iter().find(|v| !v.is_finite()) {
                return Err(PlantError::NonFiniteState { field, value });
            }
        }
        Ok(())
    }

    fn pack(&self, applied: &Wrench) -> X {
        let mut x = X::zeros();
        dynamics::set3(&mut x, POS, &self.position_ned_m);
        dynamics::set3(&mut x, VEL, &self.velocity_body_m_s);
        // Renormalised here too: a deserialised `UnitQuaternion` is not checked.
        let q = self.attitude.quaternion().normalize();
        x[QUAT] = q.w;
        x[QUAT + 1] = q.i;
        x[QUAT + 2] = q.j;
        x[QUAT + 3] = q.k;
        dynamics::set3(&mut x, RATE, &self.body_rates_rad_s);
        dynamics::set3(&mut x, FORCE, &applied.force_body_n);
        dynamics::set3(&mut x, TORQUE, &applied.torque_body_n_m);
        x
    }

    fn unpack(x: &X) -> (Self, Wrench) {
        let q = Quaternion::new(x[QUAT], x[QUAT + 1], x[QUAT + 2], x[QUAT + 3]);
        (
            Self {
                position_ned_m: dynamics::v3(x, POS),
                velocity_body_m_s: dynamics::v3(x, VEL),
                attitude: UnitQuaternion::new_unchecked(q),
                body_rates_rad_s: dynamics::v3(x, RATE),
            },
            Wrench::new(dynamics::v3(x, FORCE), dynamics::v3(x, TORQUE)),
        )
    }
}

/// What one step returns: the new state and what acted on the body.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StepOutput {
    /// Simulation time of the new state, s.
    pub time_s: f64,
    /// State at `time_s`.
    pub state: RigidBodyState,
    /// Wing wrench actually applied at `time_s` (after the muscle lag), FRD.
    pub applied: Wrench,
    /// Non-gravitational acceleration `(F_wing + F_drag)/m`, FRD, m/s²: the
    /// specific force an accelerometer at the centre of mass reads.
    pub specific_force_body_m_s2: BodyFrd,
    /// `(ṗ, q̇, ṙ)` of (5-2) at `time_s`, FRD, rad/s².
    pub angular_acceleration_body_rad_s2: BodyFrd,
    /// Aerodynamic drag force at `time_s`, FRD, N.
    pub drag_force_body_n: BodyFrd,
    /// Aerodynamic drag torque at `time_s`, FRD, N·m.
    pub drag_torque_body_n_m: BodyFrd,
}

/// Errors of the plant. A failed step leaves the plant exactly as it was.
#[derive(Debug, thiserror::Error)]
pub enum PlantError {
    /// Invalid parameters.
    #[error("invalid plant parameters: {0}")]
    Params(#[from] FieldError),
    /// A commanded wrench component is NaN or ±∞.
    #[error("commanded wrench {field} is not finite ({value})")]
    NonFiniteInput { field: &'static str, value: f64 },
    /// `dt` is not finite and positive.
    #[error("time step dt must be finite and > 0, got {dt} s")]
    InvalidTimeStep { dt: f64 },
    /// A state given to the plant is not finite.
    #[error("state {field} is not finite ({value})")]
    NonFiniteState { field: &'static str, value: f64 },
    /// The integration produced a non-finite state; the step was discarded.
    #[error(
        "simulation diverged at t = {time_s} s (step to {time_s} + dt): {field} became non-finite"
    )]
    Diverged { time_s: f64, field: &'static str },
}

/// History of the multistep method: `f_n, f_{n−1}, f_{n−2}, f_{n−3}`.
#[derive(Debug, Clone)]
struct AbmHistory {
    f: [X; 4],
    /// How many consecutive entries are valid (0..=4).
    len: usize,
    dt: f64,
}

impl AbmHistory {
    fn new() -> Self {
        Self {
            f: [X::zeros(); 4],
            len: 0,
            dt: f64::NAN,
        }
    }

    fn clear(&mut self) {
        self.len = 0;
    }

    fn push(&mut self, f: X) {
        self.f[3] = self.f[2];
        self.f[2] = self.f[1];
        self.f[1] = self.f[0];
        self.f[0] = f;
        self.len = (self.len + 1).min(4);
    }
}

/// The 6DOF flight plant of the fly (§5.2, App. B).
///
/// Integrates the 13 rigid-body states of (5-1)–(5-4) plus the 6 states of the
/// muscle lag, with a zero-order hold on the commanded wrench over each step.
/// After every step the quaternion is renormalised, `e ← e/‖e‖`: the ODE (5-4)
/// keeps `‖e‖` constant only exactly, and a 4th-order scheme lets it drift by
/// O(dt⁵) per step; the projection removes that drift without lowering the
/// order. The sign of `e` is never flipped (that would break the multistep
/// history). [`FlyPlant::step`] allocates nothing.
#[derive(Debug, Clone)]
pub struct FlyPlant {
    params: PlantParams,
    model: Model,
    x: X,
    time_s: f64,
    history: AbmHistory,
}

impl FlyPlant {
    /// A plant at `initial`, with zero applied wrench, at time 0.
    pub fn new(params: PlantParams, initial: RigidBodyState) -> Result<Self, PlantError> {
        params.validate()?;
        initial.validate()?;
        let model = Model::new(&params);
        Ok(Self {
            x: initial.pack(&Wrench::zero()),
            params,
            model,
            time_s: 0.0,
            history: AbmHistory::new(),
        })
    }

    /// Puts the plant in `state` with the muscles already delivering
    /// `applied`, at `time_s`; restarts the multistep integrator.
    pub fn reset(
        &mut self,
        state: RigidBodyState,
        applied: Wrench,
        time_s: f64,
    ) -> Result<(), PlantError> {
        state.validate()?;
        if let Some((field, value)) = applied.first_non_finite() {
            return Err(PlantError::NonFiniteInput { field, value });
        }
        check_finite("time_s", time_s)?;
        self.x = state.pack(&applied);
        self.time_s = time_s;
        self.history.clear();
        Ok(())
    }

    /// The parameters (validated).
    pub fn params(&self) -> &PlantParams {
        &self.params
    }

    /// Current state, with the attitude a unit quaternion.
    pub fn state(&self) -> RigidBodyState {
        RigidBodyState::unpack(&self.x).0
    }

    /// Wrench the muscles currently apply, FRD.
    pub fn applied_wrench(&self) -> Wrench {
        RigidBodyState::unpack(&self.x).1
    }

    /// Current simulation time, s.
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// Advances by `dt` seconds with `command` held constant over the step.
    ///
    /// Rejects a non-finite command or `dt` and discards a step whose result is
    /// not finite; in every error case the plant keeps its last good state.
    pub fn step(&mut self, command: &Wrench, dt: f64) -> Result<StepOutput, PlantError> {
        if let Some((field, value)) = command.first_non_finite() {
            return Err(PlantError::NonFiniteInput { field, value });
        }
        if !(dt.is_finite() && dt > 0.0) {
            return Err(PlantError::InvalidTimeStep { dt });
        }
        let fc = command.force_body_n;
        let tc = command.torque_body_n_m;
        let mut x0 = self.x;
        if self.model.inv_tau.is_none() {
            dynamics::set3(&mut x0, FORCE, &fc);
            dynamics::set3(&mut x0, TORQUE, &tc);
        }
        if self.history.len > 0 && (dt - self.history.dt).abs() > 1e-12 * dt {
            self.history.clear();
        }
        let f0 = self.model.derivative(&x0, &fc, &tc);
        let mut hist = self.history.clone();
        hist.push(f0);
        hist.dt = dt;
        let use_abm = self.params.integrator == Integrator::Abm4 && hist.len == 4;
        let mut x1 = if use_abm {
            self.abm4(&x0, &hist.f, &fc, &tc, dt)
        } else {
            self.rk4(&x0, &f0, &fc, &tc, dt)
        };
        // Renormalise the quaternion (see the type docs).
        let qn = (x1[QUAT] * x1[QUAT]
            + x1[QUAT + 1] * x1[QUAT + 1]
            + x1[QUAT + 2] * x1[QUAT + 2]
            + x1[QUAT + 3] * x1[QUAT + 3])
            .sqrt();
        for k in QUAT..QUAT + 4 {
            x1[k] /= qn;
        }
        if let Some(i) = x1.iter().position(|v| !v.is_finite()) {
            self.history.clear();
            return Err(PlantError::Diverged {
                time_s: self.time_s,
                field: field_name(i),
            });
        }
        let acc = self.model.accelerations(&x1);
        if let Some(field) = [
            ("specific_force", &acc.specific_force),
            ("angular_acceleration", &acc.rate_dot),
        ]
        .iter()
        .find(|(_, v)| v.iter().any(|c| !c.is_finite()))
        .map(|(n, _)| *n)
        {
            self.history.clear();
            return Err(PlantError::Diverged {
                time_s: self.time_s,
                field,
            });
        }
        self.x = x1;
        self.history = hist;
        self.time_s += dt;
        let (state, applied) = RigidBodyState::unpack(&self.x);
        Ok(StepOutput {
            time_s: self.time_s,
            state,
            applied,
            specific_force_body_m_s2: acc.specific_force,
            angular_acceleration_body_rad_s2: acc.rate_dot,
            drag_force_body_n: acc.drag_force,
            drag_torque_body_n_m: acc.drag_torque,
        })
    }

    /// Classical RK4 step with `k1 = f0 = f(x0)`.
    #[inline]
    fn rk4(&self, x0: &X, f0: &X, fc: &Vector3<f64>, tc: &Vector3<f64>, h: f64) -> X {
        let m = &self.model;
        let k2 = m.derivative(&(x0 + f0 * (0.5 * h)), fc, tc);
        let k3 = m.derivative(&(x0 + k2 * (0.5 * h)), fc, tc);
        let k4 = m.derivative(&(x0 + k3 * h), fc, tc);
        x0 + (f0 + (k2 + k3) * 2.0 + k4) * (h / 6.0)
    }

    /// 4th-order Adams–Bashforth–Moulton PECE step (final E deferred to the
    /// start of the next step, where it is done with the new command):
    /// ```text
    /// x* = x_n + h/24 (55 f_n − 59 f_{n−1} + 37 f_{n−2} − 9 f_{n−3})   (AB4)
    /// x_{n+1} = x_n + h/24 (9 f(x*) + 19 f_n − 5 f_{n−1} + f_{n−2})    (AM4)
    /// ```
    #[inline]
    fn abm4(&self, x0: &X, f: &[X; 4], fc: &Vector3<f64>, tc: &Vector3<f64>, h: f64) -> X {
        let c = h / 24.0;
        let xp = x0 + (f[0] * 55.0 - f[1] * 59.0 + f[2] * 37.0 - f[3] * 9.0) * c;
        let fp = self.model.derivative(&xp, fc, tc);
        x0 + (fp * 9.0 + f[0] * 19.0 - f[1] * 5.0 + f[2]) * c
    }
}

/// Name of the packed-state component `i`, for diagnostics.
fn field_name(i: usize) -> &'static str {
    const NAMES: [&str; N] = [
        "position_ned_m.x",
        "position_ned_m.y",
        "position_ned_m.z",
        "velocity_body_m_s.x",
        "velocity_body_m_s.y",
        "velocity_body_m_s.z",
        "attitude.w",
        "attitude.i",
        "attitude.j",
        "attitude.k",
        "body_rates_rad_s.x",
        "body_rates_rad_s.y",
        "body_rates_rad_s.z",
        "applied.force.x",
        "applied.force.y",
        "applied.force.z",
        "applied.torque.x",
        "applied.torque.y",
        "applied.torque.z",
    ];
    NAMES[i]
}
