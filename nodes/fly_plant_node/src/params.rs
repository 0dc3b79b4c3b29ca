//! The node's parameters: one serde struct, validated at start-up (the
//! scenario and species files are read then, so a bad one stops the node
//! with exit code 2 naming the parameter).

use std::path::Path;

use behaviour::{GeneratorParams, Scenario};
use fly_plant::runtime::{FreeRunParams, LockstepParams, Mode, StartParams};
use fly_plant::stage::{PlantStage, PlantStageParams};
use fly_plant::{AttitudeLoopDesign, Integrator, Species};
use haltere_ros::params::{check_non_negative, check_positive, FieldError};
use haltere_ros::NodeParams;
use serde::{Deserialize, Serialize};

/// Every parameter of the node (ROS names are the field names; nested
/// structs give dotted names, e.g. `design.natural_frequency_hz`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlantNodeParams {
    /// Scenario YAML (`behaviour::Scenario`, e.g.
    /// `launch_configs/scenarios/arena_seed1.yaml`); empty: the random
    /// arena of `seed`. The behaviour node must get the same scenario.
    pub scenario_file: String,
    /// Seed of the random arena (`Scenario::random(seed,
    /// GeneratorParams::default())`, as `haltere fly --seed`), when
    /// `scenario_file` is empty.
    pub seed: u64,
    /// Species preset YAML (`fly_plant::Species`,
    /// `launch_configs/species/*.yaml`); empty: Calliphora vicina
    /// (Table 5-1). flight_control must get the same.
    pub species_file: String,
    /// The attitude-loop design behind the drag coefficients (Table 5-2).
    pub design: AttitudeLoopDesign,
    /// `abm4` (the dissertation's) or `rk4`.
    pub integrator: Integrator,
    /// Plant integration step, s (a whole number of ns).
    pub step_s: f64,
    /// Plant steps per exchange step (default 4 × 2.5e-4 s: 1 kHz).
    pub exchange_substeps: u32,
    /// First-order muscle response of the wing wrench, s (§5.3.3).
    pub muscle_time_constant_s: f64,
    /// A body rate above this many ω_max counts as divergence.
    pub divergence_rate_factor: f64,
    /// `frame_id` of the world (ENU) and of the body (FLU).
    pub world_frame: String,
    pub body_frame: String,
    /// `lockstep` or `free_run`.
    pub mode: Mode,
    /// Free-run pace: sim seconds per wall second.
    pub real_time_factor: f64,
    /// Rate of `/tf` (and of `/fly/state` in free-run), Hz: wall time in
    /// free-run, sim time in lockstep.
    pub viewer_rate_hz: f64,
    /// Free-run failsafe: the resting wrench after this long without a
    /// wrench, s of wall time.
    pub wrench_timeout_s: f64,
    /// Lockstep time-outs.
    pub lockstep: LockstepParams,
    /// Free-run start barrier [`start.*`]: the clock waits at t = 0 for the
    /// graph (`fly_plant::runtime::free_run`).
    pub start: StartParams,
}

impl Default for PlantNodeParams {
    fn default() -> Self {
        let p = PlantStageParams::default();
        Self {
            scenario_file: String::new(),
            seed: 1,
            species_file: String::new(),
            design: p.design,
            integrator: p.integrator,
            step_s: p.step_s,
            exchange_substeps: p.exchange_substeps,
            muscle_time_constant_s: p.muscle_time_constant_s,
            divergence_rate_factor: p.divergence_rate_factor,
            world_frame: p.world_frame,
            body_frame: p.body_frame,
            mode: Mode::FreeRun,
            real_time_factor: 1.0,
            viewer_rate_hz: 100.0,
            wrench_timeout_s: 0.5,
            lockstep: LockstepParams::default(),
            start: StartParams::default(),
        }
    }
}

/// The scenario of `scenario_file`, or the random arena of `seed`.
pub fn load_scenario(scenario_file: &str, seed: u64) -> Result<Scenario, FieldError> {
    if scenario_file.trim().is_empty() {
        return Ok(Scenario::random(seed, &GeneratorParams::default()));
    }
    Scenario::from_yaml_file(Path::new(scenario_file))
        .map_err(|e| FieldError::new("scenario_file", format!("{scenario_file}: {e}")))
}

/// The species of `species_file`, or Calliphora vicina.
pub fn load_species(species_file: &str) -> Result<Species, FieldError> {
    if species_file.trim().is_empty() {
        return Ok(Species::calliphora_vicina());
    }
    Species::from_yaml_file(Path::new(species_file))
        .map_err(|e| FieldError::new("species_file", format!("{species_file}: {e}")))
}

impl PlantNodeParams {
    /// The stage's parameters (reads `species_file`).
    pub fn stage_params(&self) -> Result<PlantStageParams, FieldError> {
        Ok(PlantStageParams {
            species: load_species(&self.species_file)?,
            design: self.design,
            integrator: self.integrator,
            step_s: self.step_s,
            exchange_substeps: self.exchange_substeps,
            muscle_time_constant_s: self.muscle_time_constant_s,
            divergence_rate_factor: self.divergence_rate_factor,
            world_frame: self.world_frame.clone(),
            body_frame: self.body_frame.clone(),
        })
    }

    /// The stage, with its scenario and species read and validated.
    pub fn build(&self) -> Result<PlantStage, FieldError> {
        let scenario = load_scenario(&self.scenario_file, self.seed)?;
        let params = self.stage_params()?;
        PlantStage::new(params, scenario).map_err(|e| match e.field.as_str() {
            "species" => e.within("species_file"),
            "step_s"
            | "exchange_substeps"
            | "muscle_time_constant_s"
            | "divergence_rate_factor"
            | "world_frame"
            | "body_frame"
            | "plant" => e,
            f if f.starts_with("design") => e,
            // Everything else is a field of the scenario.
            _ if self.scenario_file.trim().is_empty() => e.within("seed"),
            _ => e.within("scenario_file"),
        })
    }
}

impl PlantNodeParams {
    /// The free-run machine's parameters.
    pub fn free_run(&self) -> FreeRunParams {
        FreeRunParams {
            real_time_factor: self.real_time_factor,
            viewer_rate_hz: self.viewer_rate_hz,
            wrench_timeout_s: self.wrench_timeout_s,
            start: self.start,
        }
    }
}

impl NodeParams for PlantNodeParams {
    fn validate(&self) -> Result<(), FieldError> {
        if self.seed > i64::MAX as u64 {
            return Err(FieldError::new("seed", "must fit in a ROS integer (int64)"));
        }
        check_positive("real_time_factor", self.real_time_factor)?;
        check_positive("viewer_rate_hz", self.viewer_rate_hz)?;
        check_positive("wrench_timeout_s", self.wrench_timeout_s)?;
        check_positive("lockstep.start_timeout_s", self.lockstep.start_timeout_s)?;
        check_positive("lockstep.step_timeout_s", self.lockstep.step_timeout_s)?;
        check_positive("lockstep.clock_rate_hz", self.lockstep.clock_rate_hz)?;
        check_positive("start.timeout_s", self.start.timeout_s)?;
        check_positive("start.republish_s", self.start.republish_s)?;
        check_non_negative("lockstep.end_linger_s", self.lockstep.end_linger_s)?;
        // Reads the scenario and species files: a bad file stops the node
        // at start-up, naming the parameter.
        self.build().map(|_| ())
    }

    fn read_only(name: &str) -> bool {
        !matches!(
            name,
            "real_time_factor" | "viewer_rate_hz" | "wrench_timeout_s"
        )
    }
}
