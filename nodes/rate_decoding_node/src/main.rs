//! ROS 2 node `rate_decoding`: campaniform afferents in, a haltere-measured
//! `sensor_msgs/Imu` out (REP-145).
//!
//! | direction | topic | type | QoS (free-run; `lockstep`: the lockstep profile) |
//! |---|---|---|---|
//! | in | `/haltere/right/afferents`, `/haltere/left/afferents` | `haltere_msgs/msg/HaltereAfferents` | best-effort, keep-last 100 (`reliable_afferents`: reliable) |
//! | out | `/haltere/imu` | `sensor_msgs/msg/Imu`, one per stroke cycle | reliable, keep-last 100 |
//! | out | `/haltere/rate_cycle` | `haltere_msgs/msg/HaltereRateCycle`, with each `/haltere/imu` | reliable, keep-last 100 |
//! | out | `/diagnostics` | `diagnostic_msgs/msg/DiagnosticArray`, about 1 Hz | reliable, keep-last 10 |
//! | out | `/lockstep/rate_decoding` (only with `lockstep`) | `haltere_msgs/msg/LockstepProgress` | lockstep |
//! | in | `/clock` (under `use_sim_time`) | `rosgraph_msgs/msg/Clock` | best-effort, keep-last 1 |
//!
//! A thin adapter around `rate_decoding::stage::DecodingStage` (which the
//! embedded closed loop of `flight_sim` calls with the same messages): the
//! decoder is calibrated at start-up (`rate_decoding::calibrate`, as the
//! embedded pipeline does), then the two sides of each stroke cycle are
//! paired, decoded and published.
//!
//! The decoder defaults to `calibrated` (the gyro a robot stack wants; the
//! dissertation's printed (4-6)/(4-7) is `decoder: campaniform`).
//!
//! The output Imu: `header.frame_id` = parameter `frame_id` (the robot's
//! frame, REP-103 FLU); `header.stamp` = the sim time of the middle of the
//! stroke cycle the estimate describes; `angular_velocity` = the decoded
//! body rates, converted once from the dissertation's FRD to FLU, then
//! rotated by `mounting_rpy` (`rate_decoding::stage::Mounting`); its
//! covariance is R Σ Rᵀ with Σ diagonal: the decoder's measured error
//! variance at the decoded rate and the change of the reading from the
//! previous cycle (`rate_decoding::covariance`, measured at
//! start-up after the calibration), or `angular_velocity_variance` when
//! that is ≥ 0; a cycle beyond the decoder's full-scale range has every
//! diagonal term raised by that axis's range squared and is counted as
//! saturated; `orientation_covariance[0] = -1` (not provided); `linear_acceleration` (when
//! `pass_linear_acceleration`) is the specific force the afferents carry,
//! otherwise marked not provided. `/haltere/rate_cycle` carries the same
//! estimate with the span of its stroke cycle and the stamp of the input Imu
//! from which it was available.
//!
//! **Ready**: once calibrated and subscribed the node publishes one
//! `LockstepProgress` with `inputs = outputs = 0` (stamp 0: "ready") on
//! `/lockstep/rate_decoding`, in both modes (the free-run plant's start
//! barrier waits for it).
//!
//! **Lockstep** (`lockstep: true`, `docs/lockstep.md`): lockstep QoS on the
//! loop topics; after the "ready",
//! after every complete afferent pair and its outputs, one stamped with the
//! pair's `input_stamp`, `inputs` = pairs decoded so far and `outputs` =
//! `/haltere/imu` samples published so far.
//!
//! **Diagnostics**: once a second (wall time) one `DiagnosticStatus` named
//! `rate_decoding: haltere gyro` (`rate_decoding::stage::DiagnosticsWindow`):
//! output and input rates, stroke cycles dropped, missing or late,
//! saturated cycles, refusals by reason, the decoder, its calibration id,
//! the settings hash, the full-scale range and the covariance source; level
//! OK, WARN (no afferents, cycles lost, cycles saturated) or ERROR
//! (afferents refused for their settings, or afferents in and no rate out).
//!
//! Malformed or non-finite afferents are rejected with a rate-limited log
//! line; the node keeps its state. Afferents whose `dt`, `num_sensilla`,
//! `beat_freq_hz` or `settings_hash` differ from the settings the decoder
//! was calibrated for are refused with an error naming the field. A `/clock` that jumps backwards (a plant
//! reset; under `use_sim_time`) restarts the decoder.

use std::time::Duration;

use futures::StreamExt;
use haltere_msgs::topics;
use haltere_msgs::{
    DiagnosticArray, HaltereAfferents, HaltereRateCycle, Header, Imu, LockstepProgress, Time,
};
use haltere_ros::clock::ClockJumps;
use haltere_ros::log::publish_logged;
use haltere_ros::node::{run_node, StartError};
use haltere_ros::params::FieldError;
use haltere_ros::shutdown::shutdown_signal;
use haltere_ros::{qos, NodeParams, RateLimited, RosNode};
use haltere_sensing::campaniform::CampaniformParams;
use haltere_sensing::HaltereParams;
use rate_decoding::stage::{AfferentsRejected, DecodingParams, DecodingStage, DiagnosticsWindow};
use rate_decoding::{calibrate, CalibrationSpec, DecoderKind};
use serde::{Deserialize, Serialize};

const ABOUT: &str = "rate_decoding: decodes body rates from haltere campaniform afferents \
(dissertation Ch. 4) and publishes them as a REP-145 sensor_msgs/Imu on /haltere/imu, with \
the decoder's measured error as covariance and /diagnostics.\n\n\
The decoder defaults to `calibrated` (spikes through an inverse map calibrated on combined \
rates); `-p decoder:=campaniform` gives the dissertation's printed eqs. (4-6)/(4-7), \
`midstroke` and `demod` the theta references (with include_deflection:=true on \
haltere_sensing). `-p mounting_rpy:=[r, p, y]` (rad) rotates the output into the robot's \
frame; `-p reliable_afferents:=true` repairs lost afferents on a lossy link. Parameters: docs/ros_gyro.md.";

/// Every parameter of the node: those of [`DecodingParams`], plus
/// `reliable_afferents` and `lockstep`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DecodingNodeParams {
    /// The haltere pair the afferents come from [`haltere.*`]; must equal the
    /// sensing node's (share them under `/**` in the params file).
    pub haltere: HaltereParams,
    /// The campaniform fields [`campaniform.*`], for the calibration.
    pub campaniform: CampaniformParams,
    /// `calibrated` (the default: spikes through the inverse map calibrated
    /// on combined rates), `campaniform` (alias `printed`: the dissertation's
    /// (4-6)/(4-7) as printed), `midstroke` (the ideal continuous mid-stroke
    /// decoder of Ch. 3) or `demod` (demodulation at ωh and 2ωh), calibrated
    /// as in the embedded pipeline; the last two decode the θ the afferents
    /// carry only when `haltere_sensing` runs with `include_deflection:
    /// true`. Read-only while the node runs.
    pub decoder: DecoderKind,
    /// Output the muscle-filtered estimate (§5.3.3) instead of the raw one.
    pub muscle_filter: bool,
    /// `header.frame_id` of `/haltere/imu` (REP-145: the sensor frame).
    pub frame_id: String,
    /// Diagonal of `angular_velocity_covariance`, (rad/s)², before the
    /// mounting rotation; < 0 (the default): the decoder's measured error
    /// at the decoded rate.
    pub angular_velocity_variance: f64,
    /// Pass on the input Imu's `linear_acceleration`, as carried by the
    /// afferents (from the Imu `haltere_sensing` subscribes to).
    pub pass_linear_acceleration: bool,
    /// Mounting rotation `[roll, pitch, yaw]`, rad (fixed axes x, y, z, as a
    /// URDF `rpy`): the gyro's orientation in the robot's frame `frame_id`;
    /// output rates and covariance are rotated by it. Finite; `[0, 0, 0]`:
    /// the identity.
    pub mounting_rpy: [f64; 3],
    /// Subscribe to the afferents reliably in free-run: a lost sample (or
    /// fragment) is repaired instead of losing its stroke cycle; costs a
    /// repair round trip per loss and the ACKNACK traffic. Matches
    /// `haltere_sensing` (whose afferents writer is reliable) but not a
    /// best-effort publisher. Lockstep is reliable anyway. Read-only.
    pub reliable_afferents: bool,
    /// Lockstep with the plant: lockstep QoS on the loop topics and progress
    /// on `/lockstep/rate_decoding` (`docs/lockstep.md`). Read-only.
    pub lockstep: bool,
}

impl Default for DecodingNodeParams {
    fn default() -> Self {
        let p = DecodingParams::default();
        Self {
            haltere: p.haltere,
            campaniform: p.campaniform,
            decoder: p.decoder,
            muscle_filter: p.muscle_filter,
            frame_id: p.frame_id,
            angular_velocity_variance: p.angular_velocity_variance,
            pass_linear_acceleration: p.pass_linear_acceleration,
            mounting_rpy: p.mounting_rpy,
            reliable_afferents: false,
            lockstep: false,
        }
    }
}

impl DecodingNodeParams {
    /// The stage's parameters.
    pub fn stage(&self) -> DecodingParams {
        DecodingParams {
            haltere: self.haltere,
            campaniform: self.campaniform,
            decoder: self.decoder,
            muscle_filter: self.muscle_filter,
            frame_id: self.frame_id.clone(),
            angular_velocity_variance: self.angular_velocity_variance,
            pass_linear_acceleration: self.pass_linear_acceleration,
            mounting_rpy: self.mounting_rpy,
        }
    }
}

impl NodeParams for DecodingNodeParams {
    fn validate(&self) -> Result<(), FieldError> {
        self.stage().validate()
    }

    fn read_only(name: &str) -> bool {
        // A new calibration takes seconds; these need a restart.
        name.starts_with("haltere.")
            || name.starts_with("campaniform.")
            || name == "decoder"
            || name == "pass_linear_acceleration"
            || name == "lockstep"
            || name == "reliable_afferents"
    }
}

async fn run(args: haltere_ros::NodeArgs) -> Result<(), StartError> {
    let mut ros = RosNode::<DecodingNodeParams>::start("rate_decoding", args)?;
    let params = ros.params.get();
    let lockstep = params.lockstep;
    let started = std::time::Instant::now();
    let cal = calibrate(
        params.decoder,
        &params.haltere,
        &params.campaniform,
        &CalibrationSpec::default(),
    )
    .map_err(|e| StartError::Ros(format!("calibration failed: {e}")))?;
    let calibrated_s = started.elapsed().as_secs_f64();
    let mut stage =
        DecodingStage::new(params.stage(), cal).map_err(|e| StartError::Ros(e.to_string()))?;
    let m = stage.error_model();
    let sigma = |w: f64| {
        m.variance(&[w, 0.0, 0.0])
            .map(|v| format!("{:.3}", v.sqrt()))
            .join("/")
    };
    ros.log.info(format!(
        "calibrated the {} decoder in {calibrated_s:.2} s, measured its error in {:.2} s: \
         RMS {} rad/s (roll/pitch/yaw), σ {} rad/s at rest, {} at 1 rad/s; full-scale \
         range ±{} rad/s; covariance {}",
        params.decoder.name(),
        started.elapsed().as_secs_f64() - calibrated_s,
        m.rms.map(|x| format!("{x:.3}")).join("/"),
        sigma(0.0),
        sigma(1.0),
        m.full_scale.map(|x| format!("{x:.2}")).join("/"),
        match params.angular_velocity_variance >= 0.0 {
            true => format!(
                "{} (rad/s)² (angular_velocity_variance)",
                params.angular_velocity_variance
            ),
            false => "measured".to_owned(),
        }
    ));

    let in_qos = match (lockstep, params.reliable_afferents) {
        (false, true) => qos::reliable_sensor_subscription(),
        _ => qos::loop_subscription(lockstep),
    };
    let out_qos = qos::loop_publisher(lockstep);
    let (sub_right, right_topic) =
        ros.subscription::<HaltereAfferents>(topics::HALTERE_RIGHT_AFFERENTS.name, &in_qos)?;
    let (sub_left, left_topic) =
        ros.subscription::<HaltereAfferents>(topics::HALTERE_LEFT_AFFERENTS.name, &in_qos)?;
    let (imu_pub, out_topic) = ros.publisher::<Imu>(topics::HALTERE_IMU.name, &out_qos)?;
    let (cycle_pub, cycle_topic) =
        ros.publisher::<HaltereRateCycle>(topics::HALTERE_RATE_CYCLE.name, &out_qos)?;
    let (diag_pub, _) =
        ros.publisher::<DiagnosticArray>(topics::DIAGNOSTICS.name, &qos::command_publisher())?;
    // In free-run only the "ready" goes out (transient-local, so that a
    // plant waiting at its start barrier gets it however late it matches).
    let progress = Some(ros.publisher::<LockstepProgress>(
        topics::LOCKSTEP_RATE_DECODING.name,
        &qos::lockstep_publisher(),
    )?);
    ros.log.info(format!(
        "decoding {right_topic} + {left_topic} into {out_topic} and {cycle_topic}{}",
        match (&progress, lockstep) {
            (Some((_, t)), true) => format!("; lockstep, progress on {t}"),
            (Some((_, t)), false) => format!("; ready on {t}"),
            (None, _) => String::new(),
        }
    ));

    let mut param_rx = ros.params.subscribe();
    let mut jumps = ClockJumps::new(&ros.clock);
    let shutdown = shutdown_signal().map_err(|e| StartError::Ros(format!("signals: {e}")))?;
    tokio::pin!(shutdown);
    let mut right = Box::pin(sub_right.async_stream());
    let mut left = Box::pin(sub_left.async_stream());
    let mut reject_log = RateLimited::new(Duration::from_secs(2));
    let mut time_log = RateLimited::new(Duration::from_secs(2));
    let mut note_log = RateLimited::new(Duration::from_secs(2));
    let mut deflection_log = RateLimited::new(Duration::from_secs(5));
    let mut mismatch_log = RateLimited::new(Duration::from_secs(5));
    let mut publish_log = RateLimited::new(Duration::from_secs(2));
    let mut saturation_log = RateLimited::new(Duration::from_secs(5));
    let mut published = 0u64;
    let name = ros
        .fully_qualified_name()
        .trim_start_matches('/')
        .to_owned();
    let progress_msg = |stamp: Time, stage: &DecodingStage, published: u64| LockstepProgress {
        header: Header::new(stamp, name.as_str()),
        inputs: stage.inputs(),
        outputs: published,
    };
    if let Some((p, _)) = &progress {
        // "Ready": calibrated and subscribed (the controller waits for it).
        let m = progress_msg(Time::ZERO, &stage, published);
        publish_logged(p, m, &mut publish_log, &ros.log, "lockstep progress").await;
    }

    let mut diag_tick = tokio::time::interval(Duration::from_secs(1));
    diag_tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut window = DiagnosticsWindow::default();
    let mut diag_log = RateLimited::new(Duration::from_secs(10));
    loop {
        let msg = tokio::select! {
            _ = diag_tick.tick() => {
                let status = window.status(&stage, started.elapsed().as_secs_f64());
                let m = DiagnosticArray {
                    header: Header::new(ros.clock.now().unwrap_or_default(), ""),
                    status: vec![status],
                };
                publish_logged(&diag_pub, m, &mut diag_log, &ros.log, topics::DIAGNOSTICS.name).await;
                continue;
            }
            sig = &mut shutdown => {
                ros.log.info(format!("{sig}: shutting down after {published} Imu messages"));
                break;
            }
            changed = param_rx.changed() => {
                if changed.is_ok() {
                    let p = param_rx.borrow_and_update().clone();
                    stage.set_muscle_filter(p.muscle_filter);
                    stage.set_frame_id(&p.frame_id);
                    stage.set_variance(p.angular_velocity_variance);
                    if let Err(e) = stage.set_mounting_rpy(p.mounting_rpy) {
                        // Validated before the set was applied; kept as it was.
                        ros.log.warn(format!("mounting_rpy not applied: {e}"));
                    }
                    ros.log.info(format!(
                        "parameters changed: frame_id {:?}, muscle_filter {}, \
                         angular_velocity_variance {}, mounting_rpy {:?}",
                        p.frame_id, p.muscle_filter, p.angular_velocity_variance, p.mounting_rpy
                    ));
                }
                continue;
            }
            Some(item) = right.next() => item,
            Some(item) = left.next() => item,
            else => break,
        };
        let m = match msg {
            Ok((m, _)) => m,
            Err(e) => {
                if let Some(n) = reject_log.allow() {
                    ros.log.warn(format!(
                        "malformed afferents rejected: {e:?} ({n} more suppressed)"
                    ));
                }
                continue;
            }
        };
        if jumps.jumped() {
            stage.reset();
            ros.log
                .info("/clock jumped backwards (a plant reset): the decoder restarts");
        }
        let input_stamp = m.input_stamp;
        let pairs_before = stage.inputs();
        let out = match stage.push(m) {
            Ok(out) => out,
            Err(e @ AfferentsRejected::NoDeflection(_)) => {
                if let Some(n) = deflection_log.allow() {
                    ros.log.error(format!("{e} ({n} more suppressed)"));
                }
                continue;
            }
            Err(e @ AfferentsRejected::Mismatch { .. }) => {
                if let Some(n) = mismatch_log.allow() {
                    ros.log.error(format!("{e} ({n} more suppressed)"));
                }
                continue;
            }
            Err(e @ AfferentsRejected::Time { .. }) => {
                if let Some(n) = time_log.allow() {
                    ros.log.warn(format!(
                        "{e} ({n} more suppressed); keeping the last good state"
                    ));
                }
                continue;
            }
            Err(AfferentsRejected::Invalid(e)) => {
                if let Some(n) = reject_log.allow() {
                    ros.log.warn(format!(
                        "afferents rejected: {e} ({n} more suppressed); keeping the last good state"
                    ));
                }
                continue;
            }
        };
        for note in out.notes {
            if let Some(n) = note_log.allow() {
                ros.log.warn(format!("{note} ({n} more suppressed)"));
            }
        }
        for c in out.cycles {
            if c.saturated {
                if let Some(n) = saturation_log.allow() {
                    let w = c.imu.angular_velocity;
                    ros.log.warn(format!(
                        "stroke cycle {} reads ({:.2}, {:.2}, {:.2}) rad/s, beyond the \
                         full-scale range: covariance raised ({n} more suppressed)",
                        c.cycle.stroke_cycle, w.x, w.y, w.z
                    ));
                }
            }
            if publish_logged(&imu_pub, c.imu, &mut publish_log, &ros.log, &out_topic).await {
                published += 1;
            }
            publish_logged(
                &cycle_pub,
                c.cycle,
                &mut publish_log,
                &ros.log,
                &cycle_topic,
            )
            .await;
        }
        if let (Some((p, _)), true) = (&progress, lockstep) {
            if stage.inputs() != pairs_before {
                let m = progress_msg(input_stamp, &stage, published);
                publish_logged(p, m, &mut publish_log, &ros.log, "lockstep progress").await;
            }
        }
    }
    ros.shutdown();
    Ok(())
}

fn main() {
    run_node("rate_decoding", ABOUT, run)
}
