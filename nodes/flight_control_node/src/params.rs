//! The node's parameters (one serde struct, validated at start-up).

use flight_control::allocation::{AllocationMode, WingGeometry};
use flight_control::runtime::{RateFeedback, RuntimeParams};
use flight_control::stage::{ControlStage, ControlStageParams};
use flight_control::{SaccadeMode, SaccadeParams};
use fly_plant::{AttitudeLoopDesign, Species};
use haltere_ros::params::FieldError;
use haltere_ros::NodeParams;
use serde::{Deserialize, Serialize};

/// Every parameter of the node.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControlNodeParams {
    /// Species preset YAML (`fly_plant::Species`); empty: Calliphora vicina
    /// (Table 5-1). Must be the plant's.
    pub species_file: String,
    /// The attitude-loop design behind the gains (Table 5-2) [`design.*`].
    pub design: AttitudeLoopDesign,
    /// Bank-to-turn and motor-program settings [`saccade.*`], degrees and seconds.
    pub saccade: SaccadeParams,
    /// `implicit` (the dissertation's bank-to-turn) | `motor-program` (the
    /// feed-forward saccade of `flight_control::motor_program`).
    pub saccades: SaccadeMode,
    /// `ideal` | `contralateral` | `ipsilateral-abduction` | `ipsilateral-moment`.
    pub allocation: AllocationMode,
    /// Wing geometry of Fig. 5-5 [`wing.*`], m and rad.
    pub wing: WingGeometry,
    /// Haltere setback α, rad, for the per-side rate components.
    pub haltere_setback_alpha: f64,
    /// A NavCommand older than this (sim time) yields to the Twist, s.
    pub command_timeout_s: f64,
    /// `frame_id` of the wrench (body FLU).
    pub body_frame: String,
    /// `haltere` (`/haltere/imu`), `truth` (`/fly/imu/truth`) or `none`.
    pub rate_feedback: RateFeedback,
    /// Lockstep with the plant (`docs/lockstep.md`). Read-only.
    pub lockstep: bool,
    /// In lockstep, wait for the NavCommand of every step (false: steer by
    /// the latest Twist/NavCommand, e.g. teleop in lockstep).
    pub lockstep_wait_for_command: bool,
    /// In lockstep with `rate_feedback` `truth` or `none`, wait for the
    /// haltere nodes' progress anyway (they run as a monitor, as in
    /// `haltere fly`), so that their `/haltere/rate_cycle` is inside the
    /// barrier.
    pub lockstep_monitor_halteres: bool,
}

impl Default for ControlNodeParams {
    fn default() -> Self {
        let p = ControlStageParams::default();
        Self {
            species_file: String::new(),
            design: p.design,
            saccade: p.saccade,
            saccades: p.saccades,
            allocation: p.allocation,
            wing: p.wing,
            haltere_setback_alpha: p.haltere_setback_alpha,
            command_timeout_s: p.command_timeout_s,
            body_frame: p.body_frame,
            rate_feedback: RateFeedback::Haltere,
            lockstep: false,
            lockstep_wait_for_command: true,
            lockstep_monitor_halteres: false,
        }
    }
}

impl ControlNodeParams {
    /// The stage's parameters (reads `species_file`).
    pub fn stage_params(&self) -> Result<ControlStageParams, FieldError> {
        let species = if self.species_file.trim().is_empty() {
            Species::calliphora_vicina()
        } else {
            Species::from_yaml_file(&self.species_file).map_err(|e| {
                FieldError::new("species_file", format!("{}: {e}", self.species_file))
            })?
        };
        Ok(ControlStageParams {
            species,
            design: self.design,
            saccade: self.saccade,
            saccades: self.saccades,
            allocation: self.allocation,
            wing: self.wing,
            rate_feedback: self.rate_feedback != RateFeedback::None,
            haltere_setback_alpha: self.haltere_setback_alpha,
            command_timeout_s: self.command_timeout_s,
            body_frame: self.body_frame.clone(),
        })
    }

    pub fn build(&self) -> Result<ControlStage, FieldError> {
        ControlStage::new(self.stage_params()?).map_err(|e| {
            if e.field == "species" {
                e.within("species_file")
            } else if let Some(f) = e.field.strip_prefix("control.") {
                // The controller's own names: the saccade's are ours.
                FieldError::new(f.to_owned(), e.reason)
            } else {
                e
            }
        })
    }

    /// The runtime's parameters.
    pub fn runtime(&self) -> RuntimeParams {
        RuntimeParams {
            rate_feedback: self.rate_feedback,
            lockstep: self.lockstep,
            wait_for_command: self.lockstep_wait_for_command,
            monitor_halteres: self.lockstep_monitor_halteres,
        }
    }
}

impl NodeParams for ControlNodeParams {
    fn validate(&self) -> Result<(), FieldError> {
        self.build().map(|_| ())
    }

    fn read_only(name: &str) -> bool {
        // The subscriptions and their QoS are made at start-up.
        name == "rate_feedback" || name.starts_with("lockstep") || name == "species_file"
    }
}
