//! The plant stage: the 6DOF fly of (5-1)–(5-4) in its arena (§5.2.4), with
//! the judgement of how a flight ends. `geometry_msgs/WrenchStamped` in,
//! `sensor_msgs/Imu` (truth), `nav_msgs/Odometry` and a [`PlantStatus`] out.
//!
//! The `fly_plant` node wraps it for DDS and the embedded closed loop
//! (`flight_sim`) calls it in-process with the same messages.
//!
//! # Time
//! The plant owns time. Exchange step k is at `t_k = k · exchange_period`
//! (integer nanoseconds). One exchange advances `exchange_substeps` plant
//! steps of `step_s` with the wrench held (default 4 × 2.5e-4 s, i.e. the
//! loop exchanges Imu, odometry and wrench at 1 kHz).
//!
//! # Ground
//! The fly starts at rest on the ground. The ground holds it (the plant does
//! not integrate) while the commanded wrench cannot lift it: no torque, no
//! horizontal force and an upward force of at most its weight (the resting
//! wrench a controller sends before take-off). Any other wrench lifts it off;
//! from then on the plant integrates and the arena judges every plant step.
//!
//! # Ends of a flight
//! Reaching the target, a collision, leaving the arena (the floor included,
//! below a 5 mm tolerance), the scenario's duration (`timed_out`, or
//! `never_activated` if the fly never left the ground), or divergence: a
//! plant step that becomes non-finite or a body rate above
//! `divergence_rate_factor × ω_max`.
//!
//! # Frames
//! Messages are REP-103 (body FLU `base_link`, world ENU `odom`); the plant
//! works in FRD/NED. Conversions go through `haltere_msgs` → `haltere_frames`.

use behaviour::{Arena, ArenaEvent, Scenario};
use haltere_frames::{check_non_negative, BodyFrd, FieldError};
use haltere_msgs::{
    DiagnosticStatus, Header, Imu, Odometry, Point, Pose, PoseWithCovariance, Quaternion, Time,
    Twist, TwistWithCovariance, Vector3, WrenchStamped,
};
use nalgebra::{UnitQuaternion, Vector3 as V3};
use serde::{Deserialize, Serialize};

use crate::{
    AttitudeLoopDesign, FlyPlant, Integrator, PlantParams, RigidBodyState, Species, StepOutput,
    Wrench, STANDARD_GRAVITY,
};

/// Parameters of the plant stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlantStageParams {
    /// The fly (Table 5-1).
    pub species: Species,
    /// The attitude-loop design behind the drag coefficients (Table 5-2).
    pub design: AttitudeLoopDesign,
    pub integrator: Integrator,
    /// Plant integration step, s (default 2.5e-4 s = 5 haltere steps).
    pub step_s: f64,
    /// Plant steps per exchange (default 4: Imu, odometry, wrench at 1 kHz).
    pub exchange_substeps: u32,
    /// First-order muscle response of the wing wrench, s (§5.3.3: one wing
    /// beat, 1/150 s).
    pub muscle_time_constant_s: f64,
    /// A body rate above this many `ω_max` counts as divergence.
    pub divergence_rate_factor: f64,
    /// `frame_id` of the world frame (ENU) and of the body (FLU).
    pub world_frame: String,
    pub body_frame: String,
}

impl Default for PlantStageParams {
    fn default() -> Self {
        Self {
            species: Species::calliphora_vicina(),
            design: AttitudeLoopDesign::default(),
            integrator: Integrator::Abm4,
            step_s: 2.5e-4,
            exchange_substeps: 4,
            muscle_time_constant_s: 1.0 / 150.0,
            divergence_rate_factor: 20.0,
            world_frame: "odom".into(),
            body_frame: "base_link".into(),
        }
    }
}

/// What the failsafe applies, for log lines.
pub const FAILSAFE_WHAT: &str =
    "hovering: levelling the fly and holding its altitude (on the ground: the resting wrench)";

/// Floor tolerance, m: a fly up to this far below the floor still flies.
pub const GROUND_TOLERANCE_M: f64 = 5e-3;

impl PlantStageParams {
    /// The plant step in whole nanoseconds.
    pub fn step_ns(&self) -> i64 {
        (self.step_s * 1e9).round() as i64
    }
    /// The exchange period, ns.
    pub fn exchange_period_ns(&self) -> i64 {
        self.step_ns() * i64::from(self.exchange_substeps)
    }

    pub fn validate(&self) -> Result<(), FieldError> {
        self.species
            .validate()
            .map_err(|e| FieldError::new("species", e.to_string()))?;
        let ns = self.step_s * 1e9;
        if !(self.step_s.is_finite() && self.step_s > 0.0 && (ns - ns.round()).abs() < 1e-6) {
            return Err(FieldError::new(
                "step_s",
                format!(
                    "must be > 0 and a whole number of nanoseconds, got {}",
                    self.step_s
                ),
            ));
        }
        if self.exchange_substeps == 0 {
            return Err(FieldError::new("exchange_substeps", "must be ≥ 1"));
        }
        check_non_negative("muscle_time_constant_s", self.muscle_time_constant_s)?;
        if !(self.divergence_rate_factor.is_finite() && self.divergence_rate_factor > 1.0) {
            return Err(FieldError::new(
                "divergence_rate_factor",
                "must be finite and > 1",
            ));
        }
        for (field, v) in [
            ("world_frame", &self.world_frame),
            ("body_frame", &self.body_frame),
        ] {
            if v.trim().is_empty() {
                return Err(FieldError::new(field, "must not be empty"));
            }
        }
        Ok(())
    }
}

/// How a flight ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    ReachedTarget,
    Collided { obstacle: usize },
    LeftArena { face: String },
    TimedOut,
    NeverActivated,
    Diverged { reason: String },
}

impl Outcome {
    pub fn label(&self) -> &'static str {
        match self {
            Outcome::ReachedTarget => "reached_target",
            Outcome::Collided { .. } => "collided",
            Outcome::LeftArena { .. } => "left_arena",
            Outcome::TimedOut => "timed_out",
            Outcome::NeverActivated => "never_activated",
            Outcome::Diverged { .. } => "diverged",
        }
    }

    /// The detail beside the label: obstacle index, face or reason.
    pub fn detail(&self) -> String {
        match self {
            Outcome::Collided { obstacle } => obstacle.to_string(),
            Outcome::LeftArena { face } => face.clone(),
            Outcome::Diverged { reason } => reason.clone(),
            _ => String::new(),
        }
    }

    /// The inverse of ([`Self::label`], [`Self::detail`]).
    pub fn parse(label: &str, detail: &str) -> Option<Outcome> {
        Some(match label {
            "reached_target" => Outcome::ReachedTarget,
            "collided" => Outcome::Collided {
                obstacle: detail.parse().ok()?,
            },
            "left_arena" => Outcome::LeftArena {
                face: detail.to_owned(),
            },
            "timed_out" => Outcome::TimedOut,
            "never_activated" => Outcome::NeverActivated,
            "diverged" => Outcome::Diverged {
                reason: detail.to_owned(),
            },
            _ => return None,
        })
    }
}

/// Flight phase.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    Grounded,
    Flying,
    Ended,
}

impl Phase {
    pub fn name(self) -> &'static str {
        match self {
            Phase::Grounded => "grounded",
            Phase::Flying => "flying",
            Phase::Ended => "ended",
        }
    }
    fn parse(s: &str) -> Option<Phase> {
        [Phase::Grounded, Phase::Flying, Phase::Ended]
            .into_iter()
            .find(|p| p.name() == s)
    }
}

/// The plant's state of the flight, published as `diagnostic_msgs/DiagnosticStatus`
/// on `/fly/state` ([`Self::to_diagnostic`]; values are written so that
/// [`Self::from_diagnostic`] reads them back exactly).
#[derive(Debug, Clone, PartialEq)]
pub struct PlantStatus {
    /// Sim time of the state, ns.
    pub t_ns: i64,
    /// Exchange step index of the state (the last one after an end).
    pub step: u64,
    pub phase: Phase,
    /// Set once the flight has ended.
    pub outcome: Option<Outcome>,
    /// The plant is holding a failsafe wrench (free-run only).
    pub failsafe: bool,
    /// Aerodynamic drag torque at `t_ns`, FRD, N·m.
    pub drag_torque_frd: BodyFrd,
}

impl PlantStatus {
    pub fn to_diagnostic(&self, name: &str) -> DiagnosticStatus {
        let (level, message) = match (&self.outcome, self.failsafe) {
            (Some(Outcome::Diverged { reason }), _) => {
                (DiagnosticStatus::ERROR, format!("diverged: {reason}"))
            }
            (Some(o), _) => (DiagnosticStatus::OK, format!("ended: {}", o.label())),
            (None, true) => (DiagnosticStatus::WARN, "failsafe: no wrench".to_owned()),
            (None, false) => (DiagnosticStatus::OK, self.phase.name().to_owned()),
        };
        let mut d = DiagnosticStatus {
            level,
            name: name.to_owned(),
            message,
            hardware_id: "haltere fly_plant".into(),
            values: Vec::new(),
        };
        d.push("t_ns", self.t_ns);
        d.push("step", self.step);
        d.push("phase", self.phase.name());
        d.push(
            "outcome",
            self.outcome.as_ref().map_or("running", Outcome::label),
        );
        d.push(
            "outcome_detail",
            self.outcome
                .as_ref()
                .map(Outcome::detail)
                .unwrap_or_default(),
        );
        d.push("failsafe", self.failsafe);
        // Rust's float formatting is the shortest text that parses back exactly.
        for (k, v) in ["x", "y", "z"].iter().zip(self.drag_torque_frd.iter()) {
            d.push(&format!("drag_torque_frd_{k}"), v);
        }
        d
    }

    pub fn from_diagnostic(d: &DiagnosticStatus) -> Option<PlantStatus> {
        let f = |k: &str| d.value(k)?.parse::<f64>().ok();
        let outcome = match d.value("outcome")? {
            "running" => None,
            label => Some(Outcome::parse(label, d.value("outcome_detail")?)?),
        };
        Some(PlantStatus {
            t_ns: d.value("t_ns")?.parse().ok()?,
            step: d.value("step")?.parse().ok()?,
            phase: Phase::parse(d.value("phase")?)?,
            outcome,
            failsafe: d.value("failsafe")?.parse().ok()?,
            drag_torque_frd: BodyFrd::new(
                f("drag_torque_frd_x")?,
                f("drag_torque_frd_y")?,
                f("drag_torque_frd_z")?,
            ),
        })
    }
}

/// How far beyond the species' flight envelope (Table 5-1) a wrench is
/// refused as absurd rather than flown: a force beyond `ABSURD_FACTOR ·
/// m · (g + max(a_h,max, a_v,max))`, or a torque component beyond
/// `ABSURD_FACTOR · I_ii · α_max` (body FRD, diagonal inertia). Below it
/// the plant flies whatever it gets and judges the outcome (`diverged`).
pub const ABSURD_FACTOR: f64 = 1000.0;

/// Why a wrench was refused; the plant keeps its state.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WrenchRejected {
    #[error("wrench {0} is not finite")]
    NonFinite(&'static str),
    /// Beyond [`ABSURD_FACTOR`] times the species' flight envelope.
    #[error("wrench {0} = {1:.3e} is absurd: beyond {2:.3e} ({ABSURD_FACTOR}× the species' flight envelope)")]
    Absurd(&'static str, f64, f64),
    #[error("the flight has ended")]
    Ended,
}

/// The fly in its arena (see the module docs).
#[derive(Debug, Clone)]
pub struct PlantStage {
    params: PlantStageParams,
    scenario: Scenario,
    plant: FlyPlant,
    start: RigidBodyState,
    support: Wrench,
    weight_n: f64,
    rate_limit: f64,
    total_steps: u64,
    step: u64,
    t_ns: i64,
    last: Option<StepOutput>,
    lifted_off: bool,
    outcome: Option<Outcome>,
    failsafe: bool,
    /// The altitude the failsafe holds, m.
    hold_altitude_m: f64,
}

impl PlantStage {
    pub fn new(params: PlantStageParams, scenario: Scenario) -> Result<Self, FieldError> {
        params.validate()?;
        scenario.validate().map_err(|e| {
            FieldError::new(e.field().unwrap_or("scenario").to_owned(), e.to_string())
        })?;
        let derived = params
            .species
            .derive(&params.design)
            .map_err(|e| FieldError::new("design", e.to_string()))?;
        let mut plant_params = PlantParams::from_species(&params.species, &derived);
        plant_params.integrator = params.integrator;
        plant_params.muscle.time_constant_s = params.muscle_time_constant_s;
        let heading0 = scenario.start_heading_deg.to_radians();
        let start = RigidBodyState {
            attitude: UnitQuaternion::from_euler_angles(0.0, 0.0, heading0),
            ..RigidBodyState::at_rest(scenario.start_ned())
        };
        let weight_n = params.species.mass_kg * STANDARD_GRAVITY;
        // On the ground the legs carry the weight: start with the wings already
        // supporting it so that the muscle lag does not drop the fly through the floor.
        let support = Wrench::new(BodyFrd::new(0.0, 0.0, -weight_n), BodyFrd::zeros());
        let plant = FlyPlant::new(plant_params, start)
            .map_err(|e| FieldError::new("plant", e.to_string()))?;
        let period = params.exchange_period_ns() as f64 * 1e-9;
        let mut s = Self {
            rate_limit: params.divergence_rate_factor * params.species.max_angular_velocity_rad_s,
            total_steps: (scenario.duration_s / period).ceil() as u64,
            params,
            scenario,
            plant,
            start,
            support,
            weight_n,
            step: 0,
            t_ns: 0,
            last: None,
            lifted_off: false,
            outcome: None,
            failsafe: false,
            hold_altitude_m: 0.0,
        };
        s.reset();
        Ok(s)
    }

    /// Back to the start of the scenario at t = 0.
    pub fn reset(&mut self) {
        self.plant
            .reset(self.start, self.support, 0.0)
            .expect("the start state is finite");
        self.step = 0;
        self.t_ns = 0;
        self.last = None;
        self.lifted_off = false;
        self.outcome = None;
        self.failsafe = false;
    }

    pub fn params(&self) -> &PlantStageParams {
        &self.params
    }
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }
    /// Exchange step of the current state.
    pub fn step_index(&self) -> u64 {
        self.step
    }
    /// Sim time of the current state, ns.
    pub fn time_ns(&self) -> i64 {
        self.t_ns
    }
    /// Exchange steps the scenario lasts.
    pub fn total_steps(&self) -> u64 {
        self.total_steps
    }
    pub fn outcome(&self) -> Option<&Outcome> {
        self.outcome.as_ref()
    }
    pub fn state(&self) -> RigidBodyState {
        self.plant.state()
    }
    /// Weight m·g, N.
    pub fn weight_n(&self) -> f64 {
        self.weight_n
    }
    /// The wrench that holds the fly at rest (force −m·g ẑ FRD, no torque),
    /// as the body-FLU message a controller sends before take-off.
    pub fn resting_wrench(&self, stamp: Time) -> WrenchStamped {
        WrenchStamped {
            header: Header::new(stamp, self.params.body_frame.as_str()),
            wrench: haltere_msgs::Wrench::from_body_frd(
                &self.support.force_body_n,
                &self.support.torque_body_n_m,
            ),
        }
    }
    /// Marks the failsafe in the status (the runtime decides when). Turned
    /// on in flight, it holds the altitude of that moment
    /// ([`crate::failsafe::hold_altitude`]).
    pub fn set_failsafe(&mut self, on: bool) {
        if on && !self.failsafe {
            self.hold_altitude_m =
                crate::failsafe::hold_altitude(Arena::altitude(&self.plant.state().position_ned_m));
        }
        self.failsafe = on;
    }

    /// The wrench the plant applies under its failsafe, as a body-FLU
    /// message: on the ground the resting wrench (the ground holds the fly);
    /// in flight the hover wrench of [`crate::failsafe::hover_wrench`] for
    /// the current state, which levels the fly and holds the altitude at
    /// which the failsafe began.
    pub fn failsafe_wrench(&self, stamp: Time) -> WrenchStamped {
        if !self.lifted_off {
            return self.resting_wrench(stamp);
        }
        let w = crate::failsafe::hover_wrench(
            &self.params.species,
            &self.plant.state(),
            self.hold_altitude_m,
        );
        WrenchStamped {
            header: Header::new(stamp, self.params.body_frame.as_str()),
            wrench: haltere_msgs::Wrench::from_body_frd(&w.force_body_n, &w.torque_body_n_m),
        }
    }

    fn stamp(&self) -> Time {
        Time::from_nanos(self.t_ns).unwrap_or_default()
    }

    /// The true body rates, attitude and specific force at the current state
    /// (REP-145: covariances zero, i.e. exact).
    pub fn imu(&self) -> Imu {
        let s = self.plant.state();
        let specific_force = self.last.map_or_else(
            || self.support.force_body_n / self.params.species.mass_kg,
            |o| o.specific_force_body_m_s2,
        );
        Imu {
            header: Header::new(self.stamp(), self.params.body_frame.as_str()),
            orientation: Quaternion::from_attitude_frd_ned(&s.attitude),
            angular_velocity: Vector3::from_body_frd(&s.body_rates_rad_s),
            linear_acceleration: Vector3::from_body_frd(&specific_force),
            ..Default::default()
        }
    }

    /// Pose in the world (ENU) and twist in the body (FLU).
    pub fn odometry(&self) -> Odometry {
        let s = self.plant.state();
        Odometry {
            header: Header::new(self.stamp(), self.params.world_frame.as_str()),
            child_frame_id: self.params.body_frame.clone(),
            pose: PoseWithCovariance {
                pose: Pose {
                    position: Point::from_world_ned(&s.position_ned_m),
                    orientation: Quaternion::from_attitude_frd_ned(&s.attitude),
                },
                ..Default::default()
            },
            twist: TwistWithCovariance {
                twist: Twist {
                    linear: Vector3::from_body_frd(&s.velocity_body_m_s),
                    angular: Vector3::from_body_frd(&s.body_rates_rad_s),
                },
                ..Default::default()
            },
        }
    }

    pub fn status(&self) -> PlantStatus {
        PlantStatus {
            t_ns: self.t_ns,
            step: self.step,
            phase: match (&self.outcome, self.lifted_off) {
                (Some(_), _) => Phase::Ended,
                (None, true) => Phase::Flying,
                (None, false) => Phase::Grounded,
            },
            outcome: self.outcome.clone(),
            failsafe: self.failsafe,
            drag_torque_frd: self
                .last
                .map_or(BodyFrd::zeros(), |o| o.drag_torque_body_n_m),
        }
    }

    /// Whether the ground still holds the fly under `w` (see the module docs).
    fn held_by_ground(&self, w: &Wrench) -> bool {
        let f = w.force_body_n;
        !self.lifted_off
            && w.torque_body_n_m == BodyFrd::zeros()
            && f.x == 0.0
            && f.y == 0.0
            && -f.z <= self.weight_n
    }

    /// Whether [`PlantStage::step`] would take `wrench`: finite, and within
    /// [`ABSURD_FACTOR`] of the flight envelope (the flight's end aside).
    pub fn check_wrench(&self, wrench: &WrenchStamped) -> Result<(), WrenchRejected> {
        let w = &wrench.wrench;
        if !w.force.is_finite() {
            return Err(WrenchRejected::NonFinite("force"));
        }
        if !w.torque.is_finite() {
            return Err(WrenchRejected::NonFinite("torque"));
        }
        let sp = &self.params.species;
        let a = STANDARD_GRAVITY
            + sp.max_horizontal_acceleration_m_s2
                .max(sp.max_vertical_acceleration_m_s2);
        let max_force = ABSURD_FACTOR * sp.mass_kg * a;
        let (force, torque) = w.to_body_frd();
        if force.norm() > max_force {
            return Err(WrenchRejected::Absurd("|force|", force.norm(), max_force));
        }
        let i = &sp.inertia;
        for (name, t, i_ii) in [
            ("torque x", torque.x, i.ixx),
            ("torque y", torque.y, i.iyy),
            ("torque z", torque.z, i.izz),
        ] {
            let max = ABSURD_FACTOR * i_ii * sp.max_angular_acceleration_rad_s2;
            if t.abs() > max {
                return Err(WrenchRejected::Absurd(name, t, max));
            }
        }
        Ok(())
    }

    /// Advances one exchange period with `wrench` (body FLU) held. Returns
    /// the outcome when the flight ends within it.
    pub fn step(&mut self, wrench: &WrenchStamped) -> Result<Option<&Outcome>, WrenchRejected> {
        if self.outcome.is_some() {
            return Err(WrenchRejected::Ended);
        }
        self.check_wrench(wrench)?;
        let (force, torque) = wrench.wrench.to_body_frd();
        let command = Wrench::new(force, torque);
        let step_ns = self.params.step_ns();
        for _ in 0..self.params.exchange_substeps {
            if !self.held_by_ground(&command) {
                self.lifted_off = true;
                self.substep(&command);
            }
            self.t_ns += step_ns;
            if self.outcome.is_some() {
                return Ok(self.outcome.as_ref());
            }
        }
        self.step += 1;
        if self.step >= self.total_steps {
            self.outcome = Some(if self.lifted_off {
                Outcome::TimedOut
            } else {
                Outcome::NeverActivated
            });
        }
        Ok(self.outcome.as_ref())
    }

    /// One plant step, then the divergence and arena judgement.
    fn substep(&mut self, command: &Wrench) {
        match self.plant.step(command, self.params.step_s) {
            Ok(o) => self.last = Some(o),
            Err(e) => {
                self.outcome = Some(Outcome::Diverged {
                    reason: e.to_string(),
                });
                return;
            }
        }
        let state = self.plant.state();
        let w = state.body_rates_rad_s.norm();
        if w.is_nan() || w > self.rate_limit {
            self.outcome = Some(Outcome::Diverged {
                reason: format!(
                    "body rate {w:.3e} rad/s exceeds {} × ω_max = {:.1} rad/s",
                    self.params.divergence_rate_factor, self.rate_limit
                ),
            });
            return;
        }
        self.outcome = self.judge(&state.position_ned_m);
    }

    /// The arena's verdict on an NED position (floor within the tolerance).
    fn judge(&self, p: &V3<f64>) -> Option<Outcome> {
        let altitude = Arena::altitude(p);
        let below = (-GROUND_TOLERANCE_M..0.0).contains(&altitude);
        let probe = if below { V3::new(p.x, p.y, 0.0) } else { *p };
        match self.scenario.check(&probe) {
            ArenaEvent::Clear => None,
            ArenaEvent::ReachedTarget => Some(Outcome::ReachedTarget),
            ArenaEvent::Collided { index } => Some(Outcome::Collided { obstacle: index }),
            ArenaEvent::LeftArena => Some(Outcome::LeftArena {
                face: self.scenario.arena.exit_face(p).to_owned(),
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stage() -> PlantStage {
        PlantStage::new(PlantStageParams::default(), Scenario::empty_default()).unwrap()
    }

    #[test]
    fn the_resting_wrench_holds_the_fly_and_time_runs_on_the_grid() {
        let mut p = stage();
        let rest = p.resting_wrench(Time::ZERO);
        let start = p.odometry();
        for k in 1..=10 {
            assert!(p.step(&rest).unwrap().is_none());
            assert_eq!(p.time_ns(), k * 1_000_000);
        }
        let now = p.odometry();
        assert_eq!(now.pose, start.pose);
        assert_eq!(p.status().phase, Phase::Grounded);
        // Specific force of a fly standing on the floor: +g up (FLU z).
        let a = p.imu().linear_acceleration;
        assert!((a.z - STANDARD_GRAVITY).abs() < 1e-12 && a.x == 0.0 && a.y == 0.0);
    }

    #[test]
    fn a_wrench_beyond_the_envelope_bound_is_refused_and_one_within_is_flown() {
        let sp = Species::calliphora_vicina();
        let max_force = ABSURD_FACTOR
            * sp.mass_kg
            * (STANDARD_GRAVITY
                + sp.max_horizontal_acceleration_m_s2
                    .max(sp.max_vertical_acceleration_m_s2));
        let max_roll = ABSURD_FACTOR * sp.inertia.ixx * sp.max_angular_acceleration_rad_s2;
        let mut p = stage();
        let mut w = p.resting_wrench(Time::ZERO);
        w.wrench.force.z = 1.001 * max_force;
        assert!(matches!(
            p.step(&w),
            Err(WrenchRejected::Absurd("|force|", ..))
        ));
        let mut t = p.resting_wrench(Time::ZERO);
        t.wrench.torque.x = -1.001 * max_roll;
        assert!(matches!(
            p.step(&t),
            Err(WrenchRejected::Absurd("torque x", ..))
        ));
        assert_eq!(p.time_ns(), 0, "a refused wrench changes nothing");
        w.wrench.force.z = 0.999 * max_force;
        assert!(p.step(&w).is_ok(), "within the bound the plant flies it");
        t.wrench.torque.x = -0.999 * max_roll;
        assert!(p.check_wrench(&t).is_ok());
    }

    #[test]
    fn more_than_its_weight_lifts_the_fly_and_nan_is_refused() {
        let mut p = stage();
        let mut up = p.resting_wrench(Time::ZERO);
        up.wrench.force.z *= 1.5;
        let mut nan = up.clone();
        nan.wrench.torque.y = f64::NAN;
        assert_eq!(p.step(&nan), Err(WrenchRejected::NonFinite("torque")));
        assert_eq!(p.time_ns(), 0, "a refused wrench changes nothing");
        for _ in 0..100 {
            p.step(&up).unwrap();
        }
        // Net upward acceleration 0.5 g (minus the muscle lag and drag): it rose.
        let z = p.odometry().pose.pose.position.z;
        assert!(
            z > 0.0 && z < 0.5 * 0.5 * STANDARD_GRAVITY * 0.1f64.powi(2),
            "{z}"
        );
        assert_eq!(p.status().phase, Phase::Flying);
    }

    #[test]
    fn the_status_survives_its_diagnostic_text_exactly() {
        let mut p = stage();
        let mut up = p.resting_wrench(Time::ZERO);
        up.wrench.force.z *= 1.2;
        up.wrench.torque.x = 1e-9;
        for _ in 0..20 {
            p.step(&up).unwrap();
        }
        let s = p.status();
        assert_ne!(s.drag_torque_frd, BodyFrd::zeros());
        assert_eq!(
            PlantStatus::from_diagnostic(&s.to_diagnostic("fly")),
            Some(s)
        );
        for o in [
            Outcome::Collided { obstacle: 3 },
            Outcome::LeftArena {
                face: "floor".into(),
            },
            Outcome::Diverged {
                reason: "x: y".into(),
            },
            Outcome::NeverActivated,
        ] {
            assert_eq!(Outcome::parse(o.label(), &o.detail()), Some(o));
        }
    }

    #[test]
    fn a_grounded_fly_ends_never_activated_at_the_scenario_duration() {
        let mut sc = Scenario::empty_default();
        sc.duration_s = 0.0105;
        let mut p = PlantStage::new(PlantStageParams::default(), sc).unwrap();
        let rest = p.resting_wrench(Time::ZERO);
        assert_eq!(p.total_steps(), 11);
        let mut end = None;
        for _ in 0..11 {
            end = p.step(&rest).unwrap().cloned();
        }
        assert_eq!(end, Some(Outcome::NeverActivated));
        assert_eq!(p.step(&rest), Err(WrenchRejected::Ended));
    }

    #[test]
    fn bad_parameters_name_their_field() {
        let bad = PlantStageParams {
            step_s: 2.5e-10 * 1.5,
            ..Default::default()
        };
        let e = PlantStage::new(bad, Scenario::empty_default()).unwrap_err();
        assert_eq!(e.field, "step_s");
        let bad = PlantStageParams {
            exchange_substeps: 0,
            ..Default::default()
        };
        assert_eq!(
            PlantStage::new(bad, Scenario::empty_default())
                .unwrap_err()
                .field,
            "exchange_substeps"
        );
    }
}
