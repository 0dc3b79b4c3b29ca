//! The embedded closed-loop runner: the five stages of the node graph —
//! plant with arena judgement (`fly_plant::stage`), haltere sensing
//! (`haltere_sensing::stage`), rate decoding (`rate_decoding::stage`),
//! behaviour (`behaviour::stage`) and control with allocation
//! (`flight_control::stage`) — called in one process with the messages the
//! nodes exchange over DDS. Deterministic for a given scenario and
//! configuration, and the same as the graph in lockstep.
//!
//! # Time stepping
//! The halteres and the decoder run at `haltere.dt` (5e-5 s, §4.2.3); the
//! plant at `plant_substeps` haltere steps (default 5: 2.5e-4 s); the loop
//! exchanges Imu, odometry, commands and the wrench every
//! `exchange_substeps` plant steps (default 4: 1 kHz), the wrench held in
//! between. The halteres see the true body rates as the straight line
//! between consecutive Imu samples (`haltere_sensing::streaming`), as they
//! would on any Imu source.
//!
//! # Order within one exchange step `[t_k, t_k+1]`
//! plant outputs at t_k → halteres and decoder up to t_k → behaviour →
//! controller (with the rate estimate available at t_k) → allocation →
//! plant over `[t_k, t_k+1]`, with the arena judged at every plant step.
//!
//! # Ends of a run
//! See `fly_plant::stage`: target, collision, leaving the arena, the
//! scenario's duration, or divergence (reported, never a panic).

use behaviour::stage::{BehaviourStage, BehaviourStageParams};
use behaviour::{BehaviourParams, Scenario};
use flight_control::allocation::{AllocationMode, WingGeometry};
use flight_control::stage::{ControlStage, ControlStageParams};
use flight_control::{SaccadeMode, SaccadeParams};
pub use fly_plant::stage::Outcome;
use fly_plant::stage::{PlantStage, PlantStageParams};
use fly_plant::{AttitudeLoopDesign, Integrator, Species};
pub use haltere_frames::FieldError as SimError;
use haltere_msgs::Imu;
use haltere_sensing::campaniform::CampaniformParams;
use haltere_sensing::stage::{SensingParams, SensingStage};
use haltere_sensing::streaming::StreamParams;
use haltere_sensing::HaltereParams;
use rate_decoding::stage::{DecodingParams, DecodingStage};
use rate_decoding::{calibrate, Calibration, CalibrationSpec, DecoderKind};
use serde::{Deserialize, Serialize};

use crate::record::FlightRecorder;
use crate::sensing::{chapter5_campaniform_params, chapter5_haltere_params};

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
    /// How large heading errors are turned: `implicit` (the dissertation's
    /// bank-to-turn, default) or `motor-program` (`flight_control::motor_program`,
    /// beyond the text; its settings are `saccade.motor_program`).
    pub saccades: SaccadeMode,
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
    /// Haltere steps per plant step (≥ 1; default 5: 2.5e-4 s).
    pub plant_substeps: u32,
    /// Plant steps per exchange of Imu, odometry, command and wrench (≥ 1;
    /// default 4: the loop runs at 1 kHz, as over DDS).
    pub exchange_substeps: u32,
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
            saccades: SaccadeMode::Implicit,
            feedback: FeedbackMode::Haltere,
            decoder: DecoderKind::Campaniform,
            campaniform: chapter5_campaniform_params(),
            calibration: CalibrationSpec::default(),
            allocation: AllocationMode::Ideal,
            wing: WingGeometry::default(),
            haltere: chapter5_haltere_params(),
            plant_substeps: 5,
            exchange_substeps: 4,
            integrator: Integrator::Abm4,
            record_interval_s: 1e-3,
            monitor_halteres: true,
            divergence_rate_factor: 20.0,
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
        .map_err(|e| e.within("haltere"))
    }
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
    /// The `angular_velocity_covariance` published with the estimate on
    /// `/haltere/imu`, turned into FRD (row-major 3 × 3, (rad/s)²); `None`
    /// when the Imu was not recorded (the node graph records the cycles only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub covariance_frd: Option<[f64; 9]>,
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

/// The parameters of the five stages for one configuration: what the
/// embedded run uses and what `haltere fly --graph` gives the nodes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LoopParams {
    pub plant: PlantStageParams,
    pub sensing: SensingParams,
    pub decoding: DecodingParams,
    pub behaviour: BehaviourStageParams,
    pub control: ControlStageParams,
    pub feedback: FeedbackMode,
}

impl LoopParams {
    pub fn from_config(cfg: &SimConfig) -> Result<Self, SimError> {
        validate(cfg)?;
        let step_s = cfg.haltere.dt * f64::from(cfg.plant_substeps);
        Ok(Self {
            plant: PlantStageParams {
                species: cfg.species.clone(),
                design: cfg.design,
                integrator: cfg.integrator,
                step_s,
                exchange_substeps: cfg.exchange_substeps,
                muscle_time_constant_s: 1.0 / cfg.haltere.beat_freq_hz,
                divergence_rate_factor: cfg.divergence_rate_factor,
                ..PlantStageParams::default()
            },
            sensing: SensingParams {
                haltere: cfg.haltere,
                campaniform: cfg.campaniform,
                stream: StreamParams::default(),
                include_deflection: cfg.decoder != DecoderKind::Campaniform,
                ..SensingParams::default()
            },
            decoding: DecodingParams {
                haltere: cfg.haltere,
                campaniform: cfg.campaniform,
                decoder: cfg.decoder,
                ..DecodingParams::default()
            },
            behaviour: BehaviourStageParams {
                behaviour: cfg.behaviour,
                ..BehaviourStageParams::default()
            },
            control: ControlStageParams {
                species: cfg.species.clone(),
                design: cfg.design,
                saccade: cfg.saccade,
                saccades: cfg.saccades,
                allocation: cfg.allocation,
                wing: cfg.wing,
                rate_feedback: cfg.feedback != FeedbackMode::None,
                haltere_setback_alpha: cfg.haltere.setback_alpha,
                ..ControlStageParams::default()
            },
            feedback: cfg.feedback,
        })
    }
}

/// Runs one flight. Refuses an invalid scenario or configuration with the
/// offending field; never panics on divergence.
pub fn fly(scenario: &Scenario, cfg: &SimConfig) -> Result<Flight, SimError> {
    let cal = HaltereCalibration::compute(cfg)?;
    fly_with_calibration(scenario, cfg, &cal)
}

fn validate(cfg: &SimConfig) -> Result<(), SimError> {
    cfg.species
        .validate()
        .map_err(|e| SimError::new("species", e.to_string()))?;
    cfg.behaviour
        .validate()
        .map_err(|e| e.within("behaviour"))?;
    cfg.wing.validate().map_err(|e| SimError::new("wing", e))?;
    if cfg.plant_substeps == 0 {
        return Err(SimError::new("plant_substeps", "must be at least 1"));
    }
    if cfg.exchange_substeps == 0 {
        return Err(SimError::new("exchange_substeps", "must be at least 1"));
    }
    haltere_frames::check_positive("record_interval_s", cfg.record_interval_s)?;
    if !(cfg.divergence_rate_factor.is_finite() && cfg.divergence_rate_factor > 1.0) {
        return Err(SimError::new(
            "divergence_rate_factor",
            "must be finite and > 1",
        ));
    }
    cfg.haltere.validate().map_err(|e| e.within("haltere"))?;
    let ns = cfg.haltere.dt * 1e9;
    if (ns - ns.round()).abs() > 1e-6 {
        return Err(SimError::new(
            "haltere.dt",
            "must be a whole number of nanoseconds (stamps are integer ns)",
        ));
    }
    Ok(())
}

/// The five stages, wired as the node graph wires them.
pub struct ClosedLoop {
    pub plant: PlantStage,
    /// Haltere sensing and decoding (`None` when they neither feed back nor
    /// monitor).
    pub halteres: Option<(SensingStage, DecodingStage)>,
    pub behaviour: BehaviourStage,
    pub control: ControlStage,
    pub feedback: FeedbackMode,
}

impl ClosedLoop {
    pub fn new(
        p: &LoopParams,
        scenario: &Scenario,
        cal: &Calibration,
        halteres: bool,
    ) -> Result<Self, SimError> {
        let halteres = if halteres || p.feedback == FeedbackMode::Haltere {
            Some((
                SensingStage::new(p.sensing.clone()).map_err(|e| e.within("sensing"))?,
                DecodingStage::new(p.decoding.clone(), *cal).map_err(|e| e.within("decoding"))?,
            ))
        } else {
            None
        };
        Ok(Self {
            plant: PlantStage::new(p.plant.clone(), scenario.clone())?,
            halteres,
            behaviour: BehaviourStage::new(p.behaviour, scenario.clone())?,
            control: ControlStage::new(p.control.clone()).map_err(|e| e.within("control"))?,
            feedback: p.feedback,
        })
    }

    /// The halteres and the decoder up to `imu`; the rate feedback they give.
    fn sense(&mut self, imu: &Imu, rec: &mut FlightRecorder) -> Result<(), String> {
        rec.truth(imu);
        if let Some((sensing, decoding)) = self.halteres.as_mut() {
            let out = sensing.push(imu).map_err(|e| format!("sensing: {e}"))?;
            for side in out.afferents.into_iter().flatten() {
                let decoded = decoding.push(side).map_err(|e| format!("decoding: {e}"))?;
                for c in decoded.cycles {
                    rec.haltere_cycle(&c.cycle);
                    rec.haltere_imu(&c.imu);
                    if self.feedback == FeedbackMode::Haltere {
                        self.control.set_rate(&c.imu).map_err(|e| e.to_string())?;
                    }
                }
            }
        }
        if self.feedback == FeedbackMode::Truth {
            self.control.set_rate(imu).map_err(|e| e.to_string())?;
        }
        Ok(())
    }

    /// One exchange step; `Some(outcome)` once the flight has ended.
    fn step(&mut self, rec: &mut FlightRecorder) -> Result<Option<Outcome>, String> {
        let odom = self.plant.odometry();
        rec.odometry(&odom);
        rec.status(&self.plant.status());
        self.sense(&self.plant.imu(), rec)?;
        let (twist, nav) = self.behaviour.step(&odom).map_err(|e| e.to_string())?;
        rec.nav_command(&nav);
        self.control
            .set_odometry(&odom)
            .map_err(|e| e.to_string())?;
        self.control
            .set_nav_command(&nav)
            .map_err(|e| e.to_string())?;
        self.control
            .set_twist(&twist, odom.header.stamp.as_nanos())
            .map_err(|e| e.to_string())?;
        let (wrench, debug) = self.control.step().map_err(|e| e.to_string())?;
        rec.control(&debug);
        let end = self
            .plant
            .step(&wrench)
            .map_err(|e| e.to_string())?
            .cloned();
        if end.is_some() {
            // The final state, as the plant node publishes it; the halteres
            // still sense it (their last cycle may close on it).
            rec.odometry(&self.plant.odometry());
            rec.status(&self.plant.status());
            self.sense(&self.plant.imu(), rec)?;
        }
        Ok(end)
    }
}

/// Exchange steps per recorded sample (`record_interval_s` on the exchange
/// grid of `period_ns`, at least 1); `haltere fly --graph` records with the same.
pub fn record_every(cfg: &SimConfig, period_ns: i64) -> u64 {
    let period_s = period_ns as f64 * 1e-9;
    ((cfg.record_interval_s / period_s).round() as u64).max(1)
}

/// Runs one flight with precomputed haltere calibration constants.
pub fn fly_with_calibration(
    scenario: &Scenario,
    cfg: &SimConfig,
    cal: &HaltereCalibration,
) -> Result<Flight, SimError> {
    let p = LoopParams::from_config(cfg)?;
    let mut lp = ClosedLoop::new(&p, scenario, &cal.0, cfg.monitor_halteres)?;
    let period_ns = p.plant.exchange_period_ns();
    let mut rec = FlightRecorder::new(scenario.clone(), period_ns, record_every(cfg, period_ns));
    loop {
        match lp.step(&mut rec) {
            Ok(None) => {}
            Ok(Some(_)) => break,
            Err(reason) => {
                // A stage refused what another produced: report, never panic.
                let mut status = lp.plant.status();
                status.outcome = Some(Outcome::Diverged { reason });
                rec.status(&status);
                break;
            }
        }
    }
    Ok(rec.finish(cfg.feedback, cfg.allocation))
}
