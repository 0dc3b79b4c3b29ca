//! ROS 2 node `fly_plant`: the 6DOF fly of (5-1)–(5-4) in its arena
//! (§5.2.4). It owns sim time.
//!
//! ```text
//! fly_plant [--params-file launch_configs/params/fly.params.yaml] [-p seed:=3]
//!           [-p scenario_file:=launch_configs/scenarios/arena_seed1.yaml] [-p mode:=lockstep]
//! ```
//!
//! | direction | topic | type | QoS (free-run; `mode: lockstep`: the lockstep profile on the loop topics) |
//! |---|---|---|---|
//! | in | `/fly/wrench` | `geometry_msgs/msg/WrenchStamped` (body FLU, N, N·m) | best-effort, keep-last 100 (loop) |
//! | out | `/clock` | `rosgraph_msgs/msg/Clock`, every exchange step in free-run, `lockstep.clock_rate_hz` (100 Hz) in lockstep | reliable, keep-last 1 |
//! | out | `/fly/imu/truth` | `sensor_msgs/msg/Imu`: true body rates, attitude, specific force; every exchange step | reliable, keep-last 100 (loop) |
//! | out | `/fly/odom` | `nav_msgs/msg/Odometry`: pose in `odom` (ENU), twist in `base_link` (FLU); every exchange step | reliable, keep-last 100 (loop) |
//! | out | `/fly/state` | `diagnostic_msgs/msg/DiagnosticStatus` (`PlantStatus`) | reliable, keep-last 100 (loop) |
//! | out | `/tf` | `tf2_msgs/msg/TFMessage`: `odom` → `base_link` at `viewer_rate_hz` | reliable, keep-last 100 |
//! | out | `/arena/markers` | `visualization_msgs/msg/MarkerArray`: cylinders, target, bounds | reliable, transient-local, keep-last 1 |
//! | service | `~/reset` | `std_srvs/srv/Trigger`: the scenario again from t = 0 (free-run) | |
//! | service | `~/pause` | `std_srvs/srv/SetBool`: hold (true) or release (false) time (free-run) | |
//!
//! A thin adapter around `fly_plant::stage::PlantStage`, which the embedded
//! closed loop (`flight_sim`) calls with the same messages. Exchange step k
//! is at `t_k = k · step_s · exchange_substeps` (integer ns); each message
//! about step k is stamped `t_k`.
//!
//! * **Lockstep** (`mode: lockstep`, `docs/lockstep.md`): publish step k,
//!   wait for the `/fly/wrench` stamped `t_k` (other stamps are dropped with
//!   a log line), step, publish k + 1. The first wrench may take
//!   `lockstep.start_timeout_s`, every later one `lockstep.step_timeout_s`;
//!   a time-out ends the node with exit code 3 and an error naming
//!   `/fly/wrench`. With `lockstep.wait_for_collector` the first step also
//!   waits for a `LockstepProgress` on `/lockstep/collector` (a recorder
//!   that must have the whole flight is receiving). At the end of the flight it publishes the final
//!   odometry, Imu and state (outcome set), lingers
//!   `lockstep.end_linger_s` so that reliable readers get them, and exits 0.
//! * **Free-run** (`mode: free_run`): steps at `real_time_factor` × wall
//!   time with the latest wrench held, whatever its stamp. When no wrench
//!   has arrived for `wrench_timeout_s` of wall time it applies the
//!   failsafe: the resting wrench (the weight carried by the wings, no
//!   torque, no forward force), says so in its log and with `failsafe: true`
//!   on `/fly/state`. `~/reset` restarts the scenario at t = 0 (and
//!   re-publishes the markers), `~/pause` holds time. When the flight ends
//!   the node keeps publishing its final state until a reset or SIGINT.
//!
//! A non-finite wrench (or one with a bad stamp) is rejected with a
//! rate-limited log line and the last good one is kept. In free-run a
//! wrench's stamp must not be later than the plant's time and follows
//! `haltere_msgs::stamp_guard` (no repeat or step back; a jump of more than
//! 1 s only after 5 consecutive wrenches confirm it); rejected wrenches do
//! not hold off the failsafe. An invalid
//! parameter, scenario or species file stops the node at start-up with exit
//! code 2, naming the parameter.

use std::path::Path;
use std::time::{Duration, Instant};

use behaviour::{GeneratorParams, Scenario};
use fly_plant::stage::{Outcome, PlantStage, PlantStageParams, PlantStatus};
use fly_plant::{AttitudeLoopDesign, Integrator, Species};
use futures::StreamExt;
use haltere_msgs::stamp_guard::StampGuard;
use haltere_msgs::std_srvs::{
    SetBool, SetBoolRequest, SetBoolResponse, Trigger, TriggerRequest, TriggerResponse,
};
use haltere_msgs::{
    Clock, ColorRGBA, DiagnosticStatus, Header, Imu, LockstepProgress, Marker, MarkerArray,
    Odometry, Point, TFMessage, Time, TransformStamped, WrenchStamped,
};
use haltere_ros::log::publish_logged;
use haltere_ros::node::ServiceServer;
use haltere_ros::node::{run_node, StartError};
use haltere_ros::params::FieldError;
use haltere_ros::shutdown::shutdown_signal;
use haltere_ros::{qos, Logger, NodeParams, RateLimited, RosNode};
use nalgebra::Vector3 as V3;
use ros2_client::{Publisher, Subscription};
use serde::{Deserialize, Serialize};

const ABOUT: &str =
    "fly_plant: the 6DOF fly of dissertation Ch. 5 in its arena. It owns sim time: \
publishes /clock, /fly/imu/truth, /fly/odom, /fly/state, /tf and /arena/markers, and steps on \
/fly/wrench, in lockstep (mode:=lockstep) or paced at real_time_factor (mode:=free_run).";

/// Lockstep or free-run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// Each step waits for the wrench of the previous one (`docs/lockstep.md`).
    Lockstep,
    /// Paced at `real_time_factor`, the last wrench held.
    #[default]
    FreeRun,
}

/// The lockstep time-outs [`lockstep.*`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LockstepParams {
    /// Longest wait for the first wrench, s (the decoder calibrates first).
    pub start_timeout_s: f64,
    /// Longest wait for every later wrench, s.
    pub step_timeout_s: f64,
    /// Time to stay up after the final state, s, so that reliable readers
    /// receive (and acknowledge) it.
    pub end_linger_s: f64,
    /// `/clock` rate in lockstep, Hz of sim time (rounded to a whole number
    /// of exchange steps, at least one). The lockstep nodes go by the
    /// messages' stamps and use `/clock` only to see a restart (which
    /// publishes 0 at once), so 100 Hz is enough; every exchange step would
    /// cost four deliveries a step (one a node).
    pub clock_rate_hz: f64,
    /// Before the first step, also wait (within `start_timeout_s`) for a
    /// `LockstepProgress` on `/lockstep/collector`: a recorder that needs
    /// the whole flight (`haltere fly --graph`) says that it is receiving.
    pub wait_for_collector: bool,
}

impl Default for LockstepParams {
    fn default() -> Self {
        Self {
            start_timeout_s: 60.0,
            step_timeout_s: 5.0,
            end_linger_s: 1.0,
            clock_rate_hz: 100.0,
            wait_for_collector: false,
        }
    }
}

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
        }
    }
}

/// A finite, strictly positive value or the field's error.
/// The whole number of exchange steps of `period_ns` nearest to one period
/// of `rate_hz`, at least 1.
fn steps_per_period(rate_hz: f64, period_ns: i64) -> u64 {
    ((1e9 / rate_hz / period_ns as f64).round() as u64).max(1)
}

fn positive(field: &str, v: f64) -> Result<(), FieldError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(FieldError::new(
            field,
            format!("must be finite and > 0, got {v}"),
        ))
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

impl NodeParams for PlantNodeParams {
    fn validate(&self) -> Result<(), FieldError> {
        if self.seed > i64::MAX as u64 {
            return Err(FieldError::new("seed", "must fit in a ROS integer (int64)"));
        }
        positive("real_time_factor", self.real_time_factor)?;
        positive("viewer_rate_hz", self.viewer_rate_hz)?;
        positive("wrench_timeout_s", self.wrench_timeout_s)?;
        positive("lockstep.start_timeout_s", self.lockstep.start_timeout_s)?;
        positive("lockstep.step_timeout_s", self.lockstep.step_timeout_s)?;
        positive("lockstep.clock_rate_hz", self.lockstep.clock_rate_hz)?;
        let l = self.lockstep.end_linger_s;
        if !(l.is_finite() && l >= 0.0) {
            return Err(FieldError::new(
                "lockstep.end_linger_s",
                format!("must be finite and ≥ 0, got {l}"),
            ));
        }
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

/// The arena as markers in the world frame (ENU): a `DELETEALL`, then the
/// cylinders (grey), the target (green sphere of the capture radius) and
/// the box's edges (white lines).
fn arena_markers(scenario: &Scenario, world_frame: &str) -> MarkerArray {
    let header = Header::new(Time::ZERO, world_frame);
    let h = scenario.arena.height_m;
    let mut markers = vec![Marker::delete_all(header.clone(), "")];
    for (i, c) in scenario.obstacles.iter().enumerate() {
        markers.push(Marker::cylinder(
            header.clone(),
            "obstacles",
            i as i32,
            Point::from_world_ned(&V3::new(c.x_m, c.y_m, -0.5 * h)),
            c.radius_m,
            h,
            ColorRGBA::new(0.6, 0.6, 0.6, 0.9),
        ));
    }
    markers.push(Marker::sphere(
        header.clone(),
        "target",
        0,
        Point::from_world_ned(&scenario.target.ned()),
        scenario.capture_radius_m,
        ColorRGBA::new(0.1, 0.8, 0.2, 0.8),
    ));
    let a = scenario.arena;
    markers.push(Marker::line_strip_box(
        header,
        "arena",
        0,
        // Per-axis minimum and maximum in ENU: (0, 0, 0) and (W, L, H).
        Point::from_world_ned(&V3::new(0.0, 0.0, 0.0)),
        Point::from_world_ned(&V3::new(a.length_m, a.width_m, -a.height_m)),
        0.02,
        ColorRGBA::new(1.0, 1.0, 1.0, 0.6),
    ));
    MarkerArray { markers }
}

/// The plant's publishers.
struct Outputs {
    clock: Publisher<Clock>,
    imu: Publisher<Imu>,
    odom: Publisher<Odometry>,
    state: Publisher<DiagnosticStatus>,
    tf: Publisher<TFMessage>,
    markers: Publisher<MarkerArray>,
    log: RateLimited,
    /// `DiagnosticStatus.name` of `/fly/state`.
    name: String,
    /// `/clock` on every this many exchange steps (1 in free-run).
    clock_every: u64,
}

impl Outputs {
    async fn clock(&mut self, stage: &PlantStage, log: &Logger) {
        if !stage.step_index().is_multiple_of(self.clock_every) {
            return;
        }
        let m = Clock {
            clock: Time::from_nanos(stage.time_ns()).unwrap_or_default(),
        };
        publish_logged(&self.clock, m, &mut self.log, log, "/clock").await;
    }

    /// `/clock`, `/fly/imu/truth` and `/fly/odom` of the current state.
    async fn loop_topics(&mut self, stage: &PlantStage, log: &Logger) {
        self.clock(stage, log).await;
        publish_logged(&self.imu, stage.imu(), &mut self.log, log, "/fly/imu/truth").await;
        publish_logged(
            &self.odom,
            stage.odometry(),
            &mut self.log,
            log,
            "/fly/odom",
        )
        .await;
    }

    async fn state(&mut self, status: &PlantStatus, log: &Logger) {
        let m = status.to_diagnostic(&self.name);
        publish_logged(&self.state, m, &mut self.log, log, "/fly/state").await;
    }

    async fn tf(&mut self, stage: &PlantStage, log: &Logger) {
        let s = stage.state();
        let p = stage.params();
        let t = TransformStamped::world_to_body_from_ned(
            Time::from_nanos(stage.time_ns()).unwrap_or_default(),
            p.world_frame.as_str(),
            p.body_frame.as_str(),
            &s.position_ned_m,
            &s.attitude,
        );
        publish_logged(&self.tf, TFMessage::single(t), &mut self.log, log, "/tf").await;
    }

    async fn markers(&mut self, stage: &PlantStage, log: &Logger) {
        let m = arena_markers(stage.scenario(), &stage.params().world_frame);
        publish_logged(&self.markers, m, &mut self.log, log, "/arena/markers").await;
    }
}

/// What a wrench message is worth: `Ok` when usable (a valid stamp, and
/// what `PlantStage::check_wrench` takes: finite, not absurd).
fn check_wrench(stage: &PlantStage, w: &WrenchStamped) -> Result<(), String> {
    if w.header.stamp.nanosec >= 1_000_000_000 {
        return Err(format!(
            "header.stamp.nanosec = {} is not below 10^9",
            w.header.stamp.nanosec
        ));
    }
    stage.check_wrench(w).map_err(|e| e.to_string())
}

/// The free-run time rules of a wrench stamp: not later than the plant's
/// own time `now_ns` (a wrench answers an odometry the plant published; one
/// from the future is from an old run, e.g. of a controller that has not
/// seen this plant's restart yet), then `haltere_msgs::stamp_guard` (no
/// repeat, no step back, a jump past 1 s only once 5 wrenches confirm it).
fn check_wrench_stamp(
    guard: &mut StampGuard,
    w: &WrenchStamped,
    now_ns: i64,
) -> Result<(), String> {
    let t = w.header.stamp.as_nanos();
    if t > now_ns {
        return Err(format!(
            "header.stamp {t} ns is later than the plant's time ({now_ns} ns)"
        ));
    }
    guard
        .check(t)
        .map(|_| ())
        .map_err(|e| format!("header.stamp: {e}"))
}

fn outcome_line(o: &Outcome, stage: &PlantStage) -> String {
    let detail = o.detail();
    format!(
        "flight ended at t = {:.3} s (step {}): {}{}",
        stage.time_ns() as f64 * 1e-9,
        stage.step_index(),
        o.label(),
        if detail.is_empty() {
            String::new()
        } else {
            format!(" ({detail})")
        }
    )
}

/// The plant's two services, and the collector's start signal when
/// `lockstep.wait_for_collector` asks for it.
struct Services {
    reset: ServiceServer<Trigger>,
    reset_name: String,
    pause: ServiceServer<SetBool>,
    pause_name: String,
    collector: Option<Subscription<LockstepProgress>>,
}

/// The topic of the collector's start signal.
const COLLECTOR_TOPIC: &str = "/lockstep/collector";

async fn run(args: haltere_ros::NodeArgs) -> Result<(), StartError> {
    let mut ros = RosNode::<PlantNodeParams>::start("fly_plant", args)?;
    let params = ros.params.get();
    let lockstep = params.mode == Mode::Lockstep;
    let mut stage = params.build().map_err(|e| StartError::Ros(e.to_string()))?;

    let loop_qos = qos::loop_publisher(lockstep);
    let (wrench_sub, wrench_topic) =
        ros.subscription::<WrenchStamped>("/fly/wrench", &qos::loop_subscription(lockstep))?;
    let mut out = Outputs {
        clock: ros.publisher::<Clock>("/clock", &qos::clock_publisher())?.0,
        imu: ros.publisher::<Imu>("/fly/imu/truth", &loop_qos)?.0,
        odom: ros.publisher::<Odometry>("/fly/odom", &loop_qos)?.0,
        state: ros
            .publisher::<DiagnosticStatus>("/fly/state", &loop_qos)?
            .0,
        tf: ros
            .publisher::<TFMessage>("/tf", &qos::sensor_publisher())?
            .0,
        markers: ros
            .publisher::<MarkerArray>("/arena/markers", &qos::latched_publisher())?
            .0,
        log: RateLimited::new(Duration::from_secs(2)),
        name: ros
            .fully_qualified_name()
            .trim_start_matches('/')
            .to_owned(),
        clock_every: match lockstep {
            true => steps_per_period(
                params.lockstep.clock_rate_hz,
                stage.params().exchange_period_ns(),
            ),
            false => 1,
        },
    };
    let (reset, reset_name) = ros.private_server::<Trigger>("reset")?;
    let (pause, pause_name) = ros.private_server::<SetBool>("pause")?;
    let collector = match lockstep && params.lockstep.wait_for_collector {
        true => Some(
            ros.subscription::<LockstepProgress>(COLLECTOR_TOPIC, &qos::lockstep_subscription())?
                .0,
        ),
        false => None,
    };
    let services = Services {
        reset,
        reset_name,
        pause,
        pause_name,
        collector,
    };
    let sc = stage.scenario();
    ros.log.info(format!(
        "{} mode; scenario {:?} ({} cylinders, {:.1} s), exchange period {} ns; \
         stepping on {wrench_topic}; services {}, {}",
        if lockstep { "lockstep" } else { "free-run" },
        sc.name,
        sc.obstacles.len(),
        sc.duration_s,
        stage.params().exchange_period_ns(),
        services.reset_name,
        services.pause_name,
    ));
    out.markers(&stage, &ros.log).await;

    let shutdown = shutdown_signal().map_err(|e| StartError::Ros(format!("signals: {e}")))?;
    tokio::pin!(shutdown);
    let end = if lockstep {
        lockstep_run(
            &ros,
            &mut stage,
            &mut out,
            &wrench_sub,
            &wrench_topic,
            &services,
            shutdown,
        )
        .await
    } else {
        free_run(
            &ros,
            &mut stage,
            &mut out,
            &wrench_sub,
            &wrench_topic,
            &services,
            shutdown,
        )
        .await
    };
    if let Err(e) = &end {
        ros.log.error(e.to_string());
    }
    ros.shutdown();
    end
}

/// Lockstep (see the module docs): returns at the end of the flight, on a
/// signal, or with [`StartError::PeerTimeout`] naming `/fly/wrench`.
async fn lockstep_run(
    ros: &RosNode<PlantNodeParams>,
    stage: &mut PlantStage,
    out: &mut Outputs,
    wrench_sub: &Subscription<WrenchStamped>,
    wrench_topic: &str,
    services: &Services,
    mut shutdown: std::pin::Pin<
        &mut impl std::future::Future<Output = haltere_ros::shutdown::Signal>,
    >,
) -> Result<(), StartError> {
    let p = ros.params.get();
    let mut wrenches = Box::pin(wrench_sub.async_stream());
    let mut resets = Box::pin(services.reset.receive_request_stream());
    let mut pauses = Box::pin(services.pause.receive_request_stream());
    let mut reject_log = RateLimited::new(Duration::from_secs(2));
    let mut stale_log = RateLimited::new(Duration::from_secs(2));
    let period_ns = stage.params().exchange_period_ns();
    // /tf at viewer_rate_hz of sim time.
    let tf_every = steps_per_period(p.viewer_rate_hz, period_ns);
    let mut last_good: Option<WrenchStamped> = None;
    let started = Instant::now();
    loop {
        out.loop_topics(stage, &ros.log).await;
        out.state(&stage.status(), &ros.log).await;
        if stage.step_index().is_multiple_of(tf_every) {
            out.tf(stage, &ros.log).await;
        }
        let t_ns = stage.time_ns();
        let first = stage.step_index() == 0;
        let timeout = if first {
            p.lockstep.start_timeout_s
        } else {
            p.lockstep.step_timeout_s
        };
        let deadline = tokio::time::Instant::now() + Duration::from_secs_f64(timeout);
        let wrench = loop {
            tokio::select! {
                sig = &mut shutdown => {
                    ros.log.info(format!(
                        "{sig}: shutting down at step {} (t = {:.3} s) before the end of the flight",
                        stage.step_index(), t_ns as f64 * 1e-9
                    ));
                    return Ok(());
                }
                _ = tokio::time::sleep_until(deadline) => {
                    return Err(StartError::PeerTimeout(format!(
                        "lockstep: no {wrench_topic} stamped {t_ns} ns (step {}) within {timeout} s \
                         (lockstep.{}): is flight_control running in lockstep, and every node it waits for?",
                        stage.step_index(),
                        if first { "start_timeout_s" } else { "step_timeout_s" },
                    )));
                }
                item = wrenches.next() => {
                    let Some(item) = item else {
                        return Err(StartError::Ros(format!("{wrench_topic}: the subscription ended")));
                    };
                    let w = match item {
                        Ok((w, _)) => w,
                        Err(e) => {
                            if let Some(n) = reject_log.allow() {
                                ros.log.warn(format!("malformed wrench on {wrench_topic} rejected: {e:?} ({n} more suppressed)"));
                            }
                            continue;
                        }
                    };
                    if w.header.stamp.nanosec < 1_000_000_000 && w.header.stamp.as_nanos() == t_ns {
                        break w;
                    }
                    if let Some(n) = stale_log.allow() {
                        ros.log.warn(format!(
                            "wrench stamped {} ns dropped: waiting for the one of step {} ({t_ns} ns) ({n} more suppressed)",
                            w.header.stamp.as_nanos(), stage.step_index()
                        ));
                    }
                }
                Some(req) = resets.next() => {
                    if let Ok((id, _)) = req {
                        let r = TriggerResponse::failed("refused: the plant runs in lockstep (reset is a free-run service)");
                        let _ = services.reset.async_send_response(id, r).await;
                    }
                }
                Some(req) = pauses.next() => {
                    if let Ok((id, _)) = req {
                        let r = SetBoolResponse::failed("refused: the plant runs in lockstep (pause is a free-run service)");
                        let _ = services.pause.async_send_response(id, r).await;
                    }
                }
            }
        };
        // The first step also waits for the collector, within the same
        // time-out (the wrench does not depend on it).
        if let (true, Some(c)) = (first, &services.collector) {
            if !wait_for_collector(ros, c, deadline, timeout, &mut shutdown).await? {
                return Ok(());
            }
        }
        let wrench = match check_wrench(stage, &wrench) {
            Ok(()) => {
                last_good = Some(wrench.clone());
                wrench
            }
            Err(e) => {
                if let Some(n) = reject_log.allow() {
                    ros.log.warn(format!(
                        "wrench of step {} rejected: {e} ({n} more suppressed); holding the last good one",
                        stage.step_index()
                    ));
                }
                let stamp = wrench.header.stamp;
                last_good
                    .clone()
                    .unwrap_or_else(|| stage.resting_wrench(stamp))
            }
        };
        if first {
            ros.log.info(format!(
                "lockstep: first wrench after {:.2} s; flying",
                started.elapsed().as_secs_f64()
            ));
        }
        match stage.step(&wrench).map(|o| o.cloned()) {
            Ok(None) => {}
            Ok(Some(o)) => {
                ros.log.info(outcome_line(&o, stage));
                // The final state, as the embedded runner records it.
                out.loop_topics(stage, &ros.log).await;
                out.state(&stage.status(), &ros.log).await;
                out.tf(stage, &ros.log).await;
                let linger = Duration::from_secs_f64(p.lockstep.end_linger_s);
                tokio::select! {
                    _ = tokio::time::sleep(linger) => {}
                    _ = &mut shutdown => {}
                }
                ros.log.info(format!(
                    "lockstep run done: {} steps in {:.2} s of wall time",
                    stage.step_index(),
                    started.elapsed().as_secs_f64()
                ));
                return Ok(());
            }
            Err(e) => {
                // Unreachable: the wrench was checked and the flight had not ended.
                return Err(StartError::Ros(format!("plant step refused: {e}")));
            }
        }
    }
}

/// Waits for the collector's start signal: `Ok(true)` when it came,
/// `Ok(false)` on a signal, [`StartError::PeerTimeout`] at `deadline`.
async fn wait_for_collector(
    ros: &RosNode<PlantNodeParams>,
    collector: &Subscription<LockstepProgress>,
    deadline: tokio::time::Instant,
    timeout: f64,
    shutdown: &mut std::pin::Pin<
        &mut impl std::future::Future<Output = haltere_ros::shutdown::Signal>,
    >,
) -> Result<bool, StartError> {
    let started = Instant::now();
    let mut signals = Box::pin(collector.async_stream());
    loop {
        tokio::select! {
            sig = shutdown.as_mut() => {
                ros.log.info(format!("{sig}: shutting down before the first step"));
                return Ok(false);
            }
            _ = tokio::time::sleep_until(deadline) => {
                return Err(StartError::PeerTimeout(format!(
                    "lockstep: no {COLLECTOR_TOPIC} within {timeout} s (lockstep.start_timeout_s), \
                     and lockstep.wait_for_collector is set: is the collector running, on this domain?"
                )));
            }
            item = signals.next() => match item {
                Some(Ok(_)) => {
                    ros.log.info(format!(
                        "lockstep: the collector is receiving after {:.2} s",
                        started.elapsed().as_secs_f64()
                    ));
                    return Ok(true);
                }
                Some(Err(e)) => ros.log.warn(format!("malformed {COLLECTOR_TOPIC} rejected: {e:?}")),
                None => return Err(StartError::Ros(format!("{COLLECTOR_TOPIC}: the subscription ended"))),
            },
        }
    }
}

/// Free-run (see the module docs): returns on a signal.
async fn free_run(
    ros: &RosNode<PlantNodeParams>,
    stage: &mut PlantStage,
    out: &mut Outputs,
    wrench_sub: &Subscription<WrenchStamped>,
    wrench_topic: &str,
    services: &Services,
    mut shutdown: std::pin::Pin<
        &mut impl std::future::Future<Output = haltere_ros::shutdown::Signal>,
    >,
) -> Result<(), StartError> {
    let mut params = ros.params.get();
    let mut param_rx = ros.params.subscribe();
    let mut wrenches = Box::pin(wrench_sub.async_stream());
    let mut resets = Box::pin(services.reset.receive_request_stream());
    let mut pauses = Box::pin(services.pause.receive_request_stream());
    let mut reject_log = RateLimited::new(Duration::from_secs(2));
    let mut service_log = RateLimited::new(Duration::from_secs(2));
    let mut lag_log = RateLimited::new(Duration::from_secs(5));
    let (reset_name, pause_name) = (&services.reset_name, &services.pause_name);

    let period_ns = stage.params().exchange_period_ns();
    let wall_period = |rtf: f64| Duration::from_secs_f64(period_ns as f64 * 1e-9 / rtf);
    let viewer_period = |hz: f64| Duration::from_secs_f64(1.0 / hz);
    let mut dt_wall = wall_period(params.real_time_factor);
    // The pace: step `ticks` is due at anchor.0 + (ticks − anchor.1) · dt_wall.
    let mut anchor = (Instant::now(), 0u64);
    let mut ticks = 0u64;
    let mut paused = false;
    let mut last_wrench: Option<(WrenchStamped, Instant)> = None;
    let mut wrench_guard = StampGuard::default();
    let mut since = Instant::now();
    let mut received = 0u64;
    let mut viewer = tokio::time::interval(viewer_period(params.viewer_rate_hz));
    viewer.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut last_view = Instant::now();
    let mut last_status = stage.status();

    out.loop_topics(stage, &ros.log).await;
    out.state(&last_status, &ros.log).await;
    out.tf(stage, &ros.log).await;

    loop {
        let ended = stage.outcome().is_some();
        let next = anchor.0 + dt_wall.mul_f64((ticks + 1 - anchor.1) as f64);
        tokio::select! {
            sig = &mut shutdown => {
                ros.log.info(format!(
                    "{sig}: shutting down at t = {:.3} s after {received} wrenches",
                    stage.time_ns() as f64 * 1e-9
                ));
                return Ok(());
            }
            changed = param_rx.changed() => {
                if changed.is_err() { continue; }
                params = param_rx.borrow_and_update().clone();
                dt_wall = wall_period(params.real_time_factor);
                anchor = (Instant::now(), ticks);
                viewer = tokio::time::interval(viewer_period(params.viewer_rate_hz));
                viewer.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
                ros.log.info(format!(
                    "parameters changed: real_time_factor {}, viewer_rate_hz {}, wrench_timeout_s {}",
                    params.real_time_factor, params.viewer_rate_hz, params.wrench_timeout_s
                ));
            }
            _ = tokio::time::sleep_until(next.into()), if !paused && !ended => {
                ticks += 1;
                let now = Instant::now();
                if now > next + Duration::from_millis(100) {
                    if let Some(n) = lag_log.allow() {
                        ros.log.warn(format!(
                            "{:.0} ms behind real_time_factor {}: the pace restarts from now ({n} more suppressed)",
                            (now - next).as_secs_f64() * 1e3, params.real_time_factor
                        ));
                    }
                    anchor = (now, ticks);
                }
                let quiet = last_wrench.as_ref().map_or(since, |(_, t)| *t).elapsed();
                let failsafe = quiet.as_secs_f64() > params.wrench_timeout_s;
                if failsafe != last_status.failsafe {
                    if failsafe {
                        ros.log.warn(format!(
                            "no {wrench_topic} for {:.2} s (> wrench_timeout_s): failsafe, holding the resting wrench",
                            quiet.as_secs_f64()
                        ));
                    } else {
                        ros.log.info(format!("{wrench_topic} again: failsafe off"));
                    }
                }
                stage.set_failsafe(failsafe);
                let stamp = Time::from_nanos(stage.time_ns()).unwrap_or_default();
                let wrench = match (&last_wrench, failsafe) {
                    (Some((w, _)), false) => w.clone(),
                    _ => stage.resting_wrench(stamp),
                };
                if let Ok(Some(o)) = stage.step(&wrench).map(|o| o.cloned()) {
                    ros.log.info(outcome_line(&o, stage));
                }
                out.loop_topics(stage, &ros.log).await;
                let status = stage.status();
                let changed = status.phase != last_status.phase
                    || status.outcome != last_status.outcome
                    || status.failsafe != last_status.failsafe;
                if changed || last_view.elapsed() >= viewer_period(params.viewer_rate_hz) {
                    last_view = Instant::now();
                    out.state(&status, &ros.log).await;
                    out.tf(stage, &ros.log).await;
                }
                last_status = status;
            }
            _ = viewer.tick(), if paused || ended => {
                // Time stands still: keep viewers and collectors informed.
                last_status = stage.status();
                out.state(&last_status, &ros.log).await;
                out.tf(stage, &ros.log).await;
            }
            item = wrenches.next() => {
                let Some(item) = item else {
                    return Err(StartError::Ros(format!("{wrench_topic}: the subscription ended")));
                };
                match item {
                    Ok((w, _)) => match check_wrench(stage, &w).and_then(|()| {
                        check_wrench_stamp(&mut wrench_guard, &w, stage.time_ns())
                    }) {
                        Ok(()) => {
                            received += 1;
                            last_wrench = Some((w, Instant::now()));
                        }
                        Err(e) => {
                            if let Some(n) = reject_log.allow() {
                                ros.log.warn(format!(
                                    "wrench on {wrench_topic} rejected: {e} ({n} more suppressed); keeping the last good one"
                                ));
                            }
                        }
                    },
                    Err(e) => {
                        if let Some(n) = reject_log.allow() {
                            ros.log.warn(format!("malformed wrench on {wrench_topic} rejected: {e:?} ({n} more suppressed)"));
                        }
                    }
                }
            }
            Some(req) = resets.next() => match req {
                Ok((id, TriggerRequest { .. })) => {
                    stage.reset();
                    ticks = 0;
                    anchor = (Instant::now(), 0);
                    last_wrench = None;
                    wrench_guard.reset();
                    since = Instant::now();
                    last_status = stage.status();
                    out.markers(stage, &ros.log).await;
                    out.loop_topics(stage, &ros.log).await;
                    out.state(&last_status, &ros.log).await;
                    out.tf(stage, &ros.log).await;
                    ros.log.info("reset: the scenario restarts at t = 0");
                    let r = TriggerResponse::ok("the scenario restarted at t = 0");
                    if let Err(e) = services.reset.async_send_response(id, r).await {
                        ros.log.warn(format!("reply on {reset_name}: {e:?}"));
                    }
                }
                Err(e) => {
                    if let Some(n) = service_log.allow() {
                        ros.log.warn(format!("bad request on {reset_name}: {e:?} ({n} more suppressed)"));
                    }
                }
            },
            Some(req) = pauses.next() => match req {
                Ok((id, SetBoolRequest { data })) => {
                    if paused && !data {
                        // Time stood still: so did the wrench time-out.
                        let now = Instant::now();
                        anchor = (now, ticks);
                        since = now;
                        if let Some((_, t)) = last_wrench.as_mut() {
                            *t = now;
                        }
                    }
                    paused = data;
                    let what = if data { "paused: time holds" } else { "running again" };
                    ros.log.info(what);
                    if let Err(e) = services.pause.async_send_response(id, SetBoolResponse::ok(what)).await {
                        ros.log.warn(format!("reply on {pause_name}: {e:?}"));
                    }
                }
                Err(e) => {
                    if let Some(n) = service_log.allow() {
                        ros.log.warn(format!("bad request on {pause_name}: {e:?} ({n} more suppressed)"));
                    }
                }
            },
        }
    }
}

fn main() {
    run_node("fly_plant", ABOUT, run)
}
