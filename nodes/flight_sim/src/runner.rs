//! The embedded closed-loop runner: plant (5-1)–(5-4) + halteres + decoder +
//! behaviour (§5.2.1) + control (§5.2.3) + allocation (§5.3.2) in one
//! process, deterministic for a given scenario and configuration.
//!
//! # Time stepping
//! The halteres and the decoder run at `haltere.dt` (5e-5 s, §4.2.3). The
//! plant, the brain and the controller run every `plant_substeps` haltere
//! steps (default 5, i.e. 2.5e-4 s: 27 plant steps per stroke cycle at 150 Hz
//! and 800 per attitude-loop period at 5 Hz). Over each plant step the
//! command is held; the body rates the halteres see at the start, middle and
//! end of every haltere step are the cubic Hermite interpolant of the plant's
//! `(ω, ω̇)` at the two ends of the plant step (error O(dt⁴) like the RK4
//! underneath). `plant_substeps = 1` runs everything at 5e-5 s.
//!
//! # Order within one plant step `[t, t + Δ]`
//! brain → controller (with the rate estimate available at t) → allocation →
//! plant → halteres and decoder over `[t, t + Δ]` → arena check at `t + Δ`.
//!
//! # Ends of a run
//! reaching the target, a collision, leaving the arena (ground included,
//! below a 5 mm tolerance), the scenario's duration, or divergence: a plant
//! step that becomes non-finite or a body rate above `divergence_rate_factor
//! × ω_max`. A diverging run stops with `diverged = true` and the time; it
//! never panics.

use behaviour::{Arena, ArenaEvent, BehaviourParams, Brain, Scenario};
use flight_control::allocation::{allocate, AllocationMode, WingGeometry};
use flight_control::{
    AttitudeController, ControlParams, NoFeedback, RateEstimate, RateFeedback, SaccadeParams,
    TruthFeedback, TurnMode,
};
use fly_plant::{
    AttitudeLoopDesign, FlyPlant, Integrator, PlantParams, RigidBodyState, Species, Wrench,
    STANDARD_GRAVITY,
};
use haltere_frames::BodyFrd;
use haltere_sensing::campaniform::CampaniformParams;
use haltere_sensing::{BodyRates, HaltereParams};
use nalgebra::{UnitQuaternion, Vector3};
use rate_decoding::{calibrate, Calibration, CalibrationSpec, DecoderKind};
use serde::{Deserialize, Serialize};

use crate::sensing::{chapter5_campaniform_params, chapter5_haltere_params, HaltereFeedback};

/// Where the controller's rate damping comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FeedbackMode {
    /// The haltere pair with its decoder (see [`HaltereDecoder`]).
    #[default]
    Haltere,
    /// Perfect rate gyros.
    Truth,
    /// No active damping (halteres ablated); aerodynamic damping only.
    None,
}

impl FeedbackMode {
    pub const ALL: [FeedbackMode; 3] = [
        FeedbackMode::Haltere,
        FeedbackMode::Truth,
        FeedbackMode::None,
    ];
    pub fn name(self) -> &'static str {
        match self {
            FeedbackMode::Haltere => "haltere",
            FeedbackMode::Truth => "truth",
            FeedbackMode::None => "none",
        }
    }
}

/// Everything a flight needs besides the scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    pub species: Species,
    pub design: AttitudeLoopDesign,
    pub behaviour: BehaviourParams,
    pub saccade: SaccadeParams,
    pub feedback: FeedbackMode,
    /// Decoder of the haltere pipeline: the campaniform spike decoder of
    /// Ch. 4 (default) or a continuous reference decoder.
    pub decoder: DecoderKind,
    /// The campaniform field on each haltere (§4.2.2: 110 sensilla; range see
    /// [`chapter5_campaniform_params`]).
    pub campaniform: CampaniformParams,
    /// How the decoder is calibrated (§5.3.3: "forcing the simulated insect
    /// to move with known angular rates").
    pub calibration: CalibrationSpec,
    pub allocation: AllocationMode,
    pub wing: WingGeometry,
    pub haltere: HaltereParams,
    /// Haltere steps per plant/control step (≥ 1).
    pub plant_substeps: u32,
    pub integrator: Integrator,
    /// Sampling interval of the recorded trajectory, s.
    pub record_interval_s: f64,
    /// Run the halteres as a monitor even when they do not feed back, so the
    /// haltere rate error is known in every mode.
    pub monitor_halteres: bool,
    /// A body rate above this many `ω_max` counts as divergence.
    pub divergence_rate_factor: f64,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            species: Species::calliphora_vicina(),
            design: AttitudeLoopDesign::default(),
            behaviour: BehaviourParams::default(),
            saccade: SaccadeParams::default(),
            feedback: FeedbackMode::Haltere,
            decoder: DecoderKind::Campaniform,
            campaniform: chapter5_campaniform_params(),
            calibration: CalibrationSpec::default(),
            allocation: AllocationMode::Ideal,
            wing: WingGeometry::default(),
            haltere: chapter5_haltere_params(),
            plant_substeps: 5,
            integrator: Integrator::Abm4,
            record_interval_s: 1e-3,
            monitor_halteres: true,
            divergence_rate_factor: 20.0,
        }
    }
}

/// A configuration or scenario the runner refuses; `field` names it.
#[derive(Debug, thiserror::Error)]
#[error("{field}: {reason}")]
pub struct SimError {
    pub field: String,
    pub reason: String,
}

impl SimError {
    fn new(field: impl Into<String>, reason: impl std::fmt::Display) -> Self {
        Self {
            field: field.into(),
            reason: reason.to_string(),
        }
    }
}

/// Decoder calibration constants shared by many runs (computed once; each
/// costs a few haltere runs at known rates).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HaltereCalibration(pub Calibration);

impl HaltereCalibration {
    /// Calibrates the configured decoder for the configured halteres and field.
    pub fn compute(cfg: &SimConfig) -> Result<Self, SimError> {
        calibrate(
            cfg.decoder,
            &cfg.haltere,
            &cfg.campaniform,
            &cfg.calibration,
        )
        .map(HaltereCalibration)
        .map_err(|e| SimError::new(format!("haltere.{}", e.field), e.reason))
    }
}

fn haltere_source(
    cfg: &SimConfig,
    cal: &HaltereCalibration,
) -> Result<Box<dyn RateFeedback>, SimError> {
    Ok(Box::new(
        HaltereFeedback::new(&cfg.haltere, &cfg.campaniform, &cal.0)
            .map_err(|e| SimError::new(format!("haltere.{}", e.field), e.reason))?,
    ))
}

/// One recorded sample (every `record_interval_s`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Sample {
    /// Time, s.
    pub t: f64,
    /// Position, NED, m.
    pub pos_ned_m: [f64; 3],
    /// Velocity, NED, m/s.
    pub vel_ned_m_s: [f64; 3],
    /// ZYX Euler angles (roll, pitch, yaw), rad.
    pub euler_rad: [f64; 3],
    /// True body rates (p, q, r), FRD, rad/s.
    pub rate_true_rad_s: [f64; 3],
    /// Rate estimate used for damping (NaN without feedback), FRD, rad/s.
    pub rate_feedback_rad_s: [f64; 3],
    /// Haltere estimate (feedback or monitor; NaN if none yet), FRD, rad/s.
    pub rate_haltere_rad_s: [f64; 3],
    /// Commanded torque after the tanh limits, FRD, N·m.
    pub torque_cmd_n_m: [f64; 3],
    /// Active damping part `−K_d ω̂`, FRD, N·m.
    pub torque_damping_n_m: [f64; 3],
    /// Aerodynamic drag torque, FRD, N·m.
    pub torque_drag_n_m: [f64; 3],
    /// Net body force from the wings minus the commanded one, z (FRD), N.
    pub force_z_error_n: f64,
    /// Bank-to-turn active.
    pub bank_to_turn: bool,
    /// Commanded heading and roll, rad.
    pub heading_cmd_rad: f64,
    pub roll_cmd_rad: f64,
    /// Σσ_obs of the three nearest obstacles.
    pub sigma_obs: f64,
    /// Range to the target, m.
    pub target_range_m: f64,
    /// Clearance to the nearest cylinder surface, m.
    pub clearance_m: f64,
}

/// One haltere estimate against the true rate averaged over the stroke
/// cycle it describes (the decoder's own window).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CycleSample {
    /// End of the cycle (when the estimate became available), s.
    pub t_end_s: f64,
    /// Haltere estimate, FRD, rad/s.
    pub estimate_rad_s: [f64; 3],
    /// Mean true body rate over the cycle, FRD, rad/s.
    pub truth_mean_rad_s: [f64; 3],
}

/// Running integral of the true rate at haltere steps, for cycle means.
struct TruthIntegral {
    ring: std::collections::VecDeque<(f64, Vector3<f64>)>,
    total: Vector3<f64>,
    last_end: f64,
}

impl TruthIntegral {
    fn new() -> Self {
        let mut ring = std::collections::VecDeque::with_capacity(1024);
        ring.push_back((0.0, Vector3::zeros()));
        Self {
            ring,
            total: Vector3::zeros(),
            last_end: f64::NEG_INFINITY,
        }
    }
    /// Adds one step `[t0, t1]` with the trapezoid of the rates at its ends.
    fn push(&mut self, t1: f64, dt: f64, w0: &Vector3<f64>, w1: &Vector3<f64>) {
        self.total += (w0 + w1) * (0.5 * dt);
        if self.ring.len() == 1024 {
            self.ring.pop_front();
        }
        self.ring.push_back((t1, self.total));
    }
    fn at(&self, t: f64) -> Option<Vector3<f64>> {
        let i = self.ring.iter().position(|(ti, _)| *ti >= t)?;
        if i == 0 {
            return (self.ring[0].0 <= t).then_some(self.ring[0].1);
        }
        let (ta, ia) = self.ring[i - 1];
        let (tb, ib) = self.ring[i];
        let s = if tb > ta { (t - ta) / (tb - ta) } else { 1.0 };
        Some(ia + (ib - ia) * s)
    }
    /// The cycle sample of a new estimate, once per cycle. The decoder can
    /// close a cycle on a step that ends up to half a step before the
    /// closing bottom `b`; the sample then waits for the next step, when the
    /// integral reaches `b`.
    fn observe(&mut self, e: &RateEstimate) -> Option<CycleSample> {
        let [a, b] = e.span_s;
        if !(b.is_finite() && b > self.last_end && b > a) {
            return None;
        }
        let latest = self.ring.back().map_or(f64::NEG_INFINITY, |r| r.0);
        if b > latest {
            return None;
        }
        self.last_end = b;
        let mean = (self.at(b)? - self.at(a)?) / (b - a);
        Some(CycleSample {
            t_end_s: b,
            estimate_rad_s: e.body.into(),
            truth_mean_rad_s: mean.into(),
        })
    }
}

/// How a run ended.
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
}

/// The full result of one flight.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Flight {
    pub feedback: FeedbackMode,
    pub allocation: AllocationMode,
    pub outcome: Outcome,
    /// Time at the end of the run, s.
    pub end_time_s: f64,
    pub samples: Vec<Sample>,
    /// Every haltere cycle estimate (feedback or monitor) with the true cycle mean.
    pub cycles: Vec<CycleSample>,
}

/// Runs one flight. Refuses an invalid scenario or configuration with the
/// offending field; never panics on divergence.
pub fn fly(scenario: &Scenario, cfg: &SimConfig) -> Result<Flight, SimError> {
    let cal = HaltereCalibration::compute(cfg)?;
    fly_with_calibration(scenario, cfg, &cal)
}

fn validate(scenario: &Scenario, cfg: &SimConfig) -> Result<(), SimError> {
    scenario
        .validate()
        .map_err(|e| SimError::new(e.field().unwrap_or("scenario").to_owned(), e))?;
    cfg.species
        .validate()
        .map_err(|e| SimError::new("species", e))?;
    cfg.behaviour
        .validate()
        .map_err(|e| SimError::new(format!("behaviour.{}", e.field), e.reason))?;
    cfg.wing.validate().map_err(|e| SimError::new("wing", e))?;
    if cfg.plant_substeps == 0 {
        return Err(SimError::new("plant_substeps", "must be at least 1"));
    }
    if !(cfg.record_interval_s.is_finite() && cfg.record_interval_s > 0.0) {
        return Err(SimError::new("record_interval_s", "must be finite and > 0"));
    }
    if !(cfg.divergence_rate_factor.is_finite() && cfg.divergence_rate_factor > 1.0) {
        return Err(SimError::new(
            "divergence_rate_factor",
            "must be finite and > 1",
        ));
    }
    cfg.haltere
        .validate()
        .map_err(|e| SimError::new(format!("haltere.{}", e.field), e.reason))?;
    Ok(())
}

/// Cubic Hermite interpolation of `(ω, ω̇)` between the two ends of a plant
/// step of length `h`, at fraction `s`.
#[inline]
fn hermite_rates(s: f64, h: f64, a: &BodyRates, b: &BodyRates) -> BodyRates {
    let (s2, s3) = (s * s, s * s * s);
    let w = a.w * (2.0 * s3 - 3.0 * s2 + 1.0)
        + a.w_dot * (h * (s3 - 2.0 * s2 + s))
        + b.w * (-2.0 * s3 + 3.0 * s2)
        + b.w_dot * (h * (s3 - s2));
    let w_dot = (a.w - b.w) * ((6.0 * s2 - 6.0 * s) / h)
        + a.w_dot * (3.0 * s2 - 4.0 * s + 1.0)
        + b.w_dot * (3.0 * s2 - 2.0 * s);
    BodyRates { w, w_dot }
}

fn nan3() -> [f64; 3] {
    [f64::NAN; 3]
}

/// Runs one flight with precomputed haltere calibration constants.
pub fn fly_with_calibration(
    scenario: &Scenario,
    cfg: &SimConfig,
    cal: &HaltereCalibration,
) -> Result<Flight, SimError> {
    validate(scenario, cfg)?;
    let derived = cfg
        .species
        .derive(&cfg.design)
        .map_err(|e| SimError::new("design", e))?;
    let mut plant_params = PlantParams::from_species(&cfg.species, &derived);
    plant_params.integrator = cfg.integrator;
    plant_params.muscle.time_constant_s = 1.0 / cfg.haltere.beat_freq_hz;
    let mut control = ControlParams::from_derived(&cfg.species, &derived);
    control.saccade = cfg.saccade;
    let heading0 = scenario.start_heading_deg.to_radians();
    let mut controller = AttitudeController::new(control, heading0)
        .map_err(|e| SimError::new(format!("control.{}", e.field), e.reason))?;
    let mut brain = Brain::new(cfg.behaviour)
        .map_err(|e| SimError::new(format!("behaviour.{}", e.field), e.reason))?;
    let alpha = cfg.haltere.setback_alpha;
    let mut feedback: Box<dyn RateFeedback> = match cfg.feedback {
        FeedbackMode::Haltere => haltere_source(cfg, cal)?,
        FeedbackMode::Truth => Box::new(TruthFeedback::new(alpha)),
        FeedbackMode::None => Box::new(NoFeedback),
    };
    let mut monitor: Option<Box<dyn RateFeedback>> =
        if cfg.monitor_halteres && cfg.feedback != FeedbackMode::Haltere {
            Some(haltere_source(cfg, cal)?)
        } else {
            None
        };
    let weight = cfg.species.mass_kg * STANDARD_GRAVITY;
    let start = RigidBodyState {
        attitude: UnitQuaternion::from_euler_angles(0.0, 0.0, heading0),
        ..RigidBodyState::at_rest(scenario.start_ned())
    };
    // On the ground the legs carry the weight: start with the wings already
    // supporting it so that the muscle lag does not drop the fly through the floor.
    let support = Wrench::new(BodyFrd::new(0.0, 0.0, -weight), BodyFrd::zeros());
    let mut plant = FlyPlant::new(plant_params, start).map_err(|e| SimError::new("plant", e))?;
    plant
        .reset(start, support, 0.0)
        .map_err(|e| SimError::new("plant", e))?;

    let dt_h = cfg.haltere.dt;
    let n_sub = cfg.plant_substeps;
    let dt_p = dt_h * f64::from(n_sub);
    let steps = (scenario.duration_s / dt_p).ceil() as u64;
    let record_every = ((cfg.record_interval_s / dt_p).round() as u64).max(1);
    let rate_limit = cfg.divergence_rate_factor * cfg.species.max_angular_velocity_rad_s;
    let kd = derived.rate_gain_n_m_per_rad_s;
    let mut samples = Vec::with_capacity((steps / record_every + 2) as usize);

    let mut state = plant.state();
    let mut rates = BodyRates::constant(state.body_rates_rad_s);
    let mut estimate: Option<RateEstimate> = None;
    let mut haltere_est: Option<RateEstimate> = None;
    let mut drag_torque = BodyFrd::zeros();
    let mut outcome = Outcome::TimedOut;
    let mut t = 0.0;
    let mut took_off = false;
    let mut integral = TruthIntegral::new();
    let mut cycles = Vec::new();
    for step in 0..steps {
        t = step as f64 * dt_p;
        let vel_ned = state.velocity_ned_m_s();
        let nav = brain.step(scenario, &state.position_ned_m, &vel_ned);
        let active = nav.active;
        took_off |= active;
        let (out, applied, fz_err) = if active {
            let est_body = estimate.map(|e| e.body);
            let out = controller.step(
                t,
                &state.attitude,
                est_body.as_ref(),
                &nav.direction,
                nav.sigma_obs_sum,
            );
            let (_, applied) = allocate(
                cfg.allocation,
                &cfg.wing,
                &kd,
                &out.wrench,
                &out.torque_d_n_m,
                estimate.as_ref(),
            );
            let fz_err = applied.force_body_n.z - out.wrench.force_body_n.z;
            (Some(out), applied, fz_err)
        } else {
            (None, support, 0.0)
        };
        if step % record_every == 0 {
            let (clearance, _) = scenario.clearance(&state.position_ned_m);
            let (r, p, y) = state.attitude.euler_angles();
            samples.push(Sample {
                t,
                pos_ned_m: state.position_ned_m.into(),
                vel_ned_m_s: vel_ned.into(),
                euler_rad: [r, p, y],
                rate_true_rad_s: state.body_rates_rad_s.into(),
                rate_feedback_rad_s: estimate.map_or(nan3(), |e| e.body.into()),
                rate_haltere_rad_s: haltere_est.map_or(nan3(), |e| e.body.into()),
                torque_cmd_n_m: out.map_or([0.0; 3], |o| o.wrench.torque_body_n_m.into()),
                torque_damping_n_m: out.map_or([0.0; 3], |o| o.torque_d_n_m.into()),
                torque_drag_n_m: drag_torque.into(),
                force_z_error_n: fz_err,
                bank_to_turn: out.is_some_and(|o| o.mode == TurnMode::BankToTurn),
                heading_cmd_rad: out.map_or(heading0, |o| o.heading_cmd_rad),
                roll_cmd_rad: out.map_or(0.0, |o| o.roll_cmd_rad),
                sigma_obs: nav.sigma_obs_sum,
                target_range_m: nav.target_range_m,
                clearance_m: clearance,
            });
        }
        // Plant (only once airborne; on the ground the fly sits still).
        let next_rates = if active {
            match plant.step(&applied, dt_p) {
                Ok(o) => {
                    state = o.state;
                    drag_torque = o.drag_torque_body_n_m;
                    BodyRates {
                        w: o.state.body_rates_rad_s,
                        w_dot: o.angular_acceleration_body_rad_s2,
                    }
                }
                Err(e) => {
                    outcome = Outcome::Diverged {
                        reason: e.to_string(),
                    };
                    t += dt_p;
                    break;
                }
            }
        } else {
            rates
        };
        // Halteres and decoder over the same interval.
        for k in 0..n_sub {
            let s0 = f64::from(k) / f64::from(n_sub);
            let s1 = f64::from(k + 1) / f64::from(n_sub);
            let sm = 0.5 * (s0 + s1);
            let r3 = [
                hermite_rates(s0, dt_p, &rates, &next_rates),
                hermite_rates(sm, dt_p, &rates, &next_rates),
                hermite_rates(s1, dt_p, &rates, &next_rates),
            ];
            estimate = feedback.step(&r3);
            if let Some(m) = monitor.as_mut() {
                haltere_est = m.step(&r3);
            }
            let th = t + s1 * dt_p;
            integral.push(th, dt_h, &r3[0].w, &r3[2].w);
            let h = if cfg.feedback == FeedbackMode::Haltere {
                estimate
            } else {
                haltere_est
            };
            if let Some(c) = h.as_ref().and_then(|e| integral.observe(e)) {
                cycles.push(c);
            }
        }
        if cfg.feedback == FeedbackMode::Haltere {
            haltere_est = estimate;
        }
        rates = next_rates;
        let w = state.body_rates_rad_s.norm();
        if w.is_nan() || w > rate_limit {
            outcome = Outcome::Diverged {
                reason: format!(
                    "body rate {w:.3e} rad/s exceeds {} × ω_max = {rate_limit:.1} rad/s",
                    cfg.divergence_rate_factor
                ),
            };
            t += dt_p;
            break;
        }
        if active {
            let p = state.position_ned_m;
            let below = Arena::altitude(&p) < 0.0 && Arena::altitude(&p) >= -5e-3;
            let probe = if below {
                Vector3::new(p.x, p.y, 0.0)
            } else {
                p
            };
            match scenario.check(&probe) {
                ArenaEvent::Clear => {}
                ArenaEvent::ReachedTarget => {
                    outcome = Outcome::ReachedTarget;
                    t += dt_p;
                    break;
                }
                ArenaEvent::Collided { index } => {
                    outcome = Outcome::Collided { obstacle: index };
                    t += dt_p;
                    break;
                }
                ArenaEvent::LeftArena => {
                    outcome = Outcome::LeftArena {
                        face: scenario.arena.exit_face(&p).to_owned(),
                    };
                    t += dt_p;
                    break;
                }
            }
        }
        t = (step + 1) as f64 * dt_p;
    }
    if !took_off && outcome == Outcome::TimedOut {
        outcome = Outcome::NeverActivated;
    }
    // Final sample at the end state.
    let (clearance, _) = scenario.clearance(&state.position_ned_m);
    let (r, p, y) = state.attitude.euler_angles();
    let last = samples.last().copied();
    if let Some(mut s) = last {
        s.t = t;
        s.pos_ned_m = state.position_ned_m.into();
        s.vel_ned_m_s = state.velocity_ned_m_s().into();
        s.euler_rad = [r, p, y];
        s.rate_true_rad_s = state.body_rates_rad_s.into();
        s.clearance_m = clearance;
        s.target_range_m = (scenario.target.ned() - state.position_ned_m).norm();
        if s.t > samples.last().map_or(-1.0, |l| l.t) {
            samples.push(s);
        }
    }
    Ok(Flight {
        feedback: cfg.feedback,
        allocation: cfg.allocation,
        outcome,
        end_time_s: t,
        samples,
        cycles,
    })
}
