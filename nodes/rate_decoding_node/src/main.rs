//! ROS 2 node `rate_decoding`: campaniform afferents in, a haltere-measured
//! `sensor_msgs/Imu` out (REP-145).
//!
//! | direction | topic | type | QoS |
//! |---|---|---|---|
//! | in | `/haltere/right/afferents`, `/haltere/left/afferents` | `haltere_msgs/msg/HaltereAfferents` | best-effort, keep-last 100 |
//! | out | `/haltere/imu` | `sensor_msgs/msg/Imu`, one per stroke cycle | reliable, keep-last 10 |
//!
//! The output Imu: `header.frame_id` = parameter `frame_id` (body FLU,
//! REP-103); `header.stamp` = the sim time of the middle of the stroke cycle
//! the estimate describes; `angular_velocity` = the decoded body rates,
//! converted once from the dissertation's FRD to FLU; its covariance is
//! diagonal, `angular_velocity_variance` or, when that is negative, the
//! quantisation variance of the calibration (one spike's worth of rate,
//! squared, over 12); `orientation_covariance[0] = -1` (not provided);
//! `linear_acceleration` (when `pass_linear_acceleration`) is the specific
//! force the afferents carry, i.e. that of the latest input Imu the sensing
//! node had accepted when it published the stroke cycle, with that Imu's
//! `linear_acceleration_covariance`; when the input had none or the
//! parameter is false, it is marked not provided
//! (`linear_acceleration_covariance[0] = -1`). The node does not subscribe
//! to the 1 kHz input Imu itself.
//!
//! The decoder streams integration steps; each afferent message pair (right,
//! left) of one stroke cycle is turned back into steps with
//! `t = stroke_cycle·T + stroke_phase₀/ωh + k·dt` on the haltere clock. The
//! state at the end of step k is `(theta[k], theta_dot[k])` (own haltere
//! frame, as the `midstroke` and `demod` decoders expect); the state at its
//! start is that at the end of step k − 1, across messages of consecutive
//! cycles too (at rest before cycle 0). So all three decoders see the same
//! steps as in the embedded pipeline (`rate_decoding::sim`).

use std::collections::BTreeMap;
use std::time::Duration;

use futures::StreamExt;
use haltere_frames::BodyFrd;
use haltere_msgs::{HaltereAfferents, Header, Imu, Time, Vector3};
use haltere_ros::node::{run_node, StartError};
use haltere_ros::params::FieldError;
use haltere_ros::shutdown::shutdown_signal;
use haltere_ros::{qos, NodeParams, RateLimited, RosNode};
use haltere_sensing::campaniform::CampaniformParams;
use haltere_sensing::{HaltereParams, HaltereState};
use rate_decoding::{
    build_decoder, calibrate, AfferentStep, Calibration, CalibrationSpec, CycleEstimate,
    DecoderKind, RateDecoder, SideSample,
};
use serde::{Deserialize, Serialize};

const ABOUT: &str = "rate_decoding: decodes body rates from haltere campaniform afferents \
(dissertation Ch. 4) and publishes them as a REP-145 sensor_msgs/Imu on /haltere/imu.";

/// Every parameter of the node.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DecodingNodeParams {
    /// The haltere pair the afferents come from [`haltere.*`]; must equal the
    /// sensing node's (share them under `/**` in the params file).
    pub haltere: HaltereParams,
    /// The campaniform fields [`campaniform.*`], for the calibration.
    pub campaniform: CampaniformParams,
    /// `campaniform` (spikes, eqs. 4-6/4-7), `midstroke` (the ideal
    /// continuous mid-stroke decoder of Ch. 3) or `demod` (demodulation at ωh
    /// and 2ωh), calibrated as in the embedded pipeline; the last two decode
    /// the θ the afferents carry only when `haltere_sensing` runs with
    /// `include_deflection: true`. Read-only while the node runs.
    pub decoder: DecoderKind,
    /// Output the muscle-filtered estimate (§5.3.3) instead of the raw one.
    pub muscle_filter: bool,
    /// `header.frame_id` of `/haltere/imu` (REP-145: the sensor frame).
    pub frame_id: String,
    /// Diagonal of `angular_velocity_covariance`, (rad/s)²; < 0: from the
    /// calibration.
    pub angular_velocity_variance: f64,
    /// Pass on the input Imu's `linear_acceleration`, as carried by the
    /// afferents (from the Imu `haltere_sensing` subscribes to).
    pub pass_linear_acceleration: bool,
}

impl Default for DecodingNodeParams {
    fn default() -> Self {
        Self {
            haltere: HaltereParams::default(),
            campaniform: CampaniformParams::default(),
            decoder: DecoderKind::Campaniform,
            muscle_filter: false,
            frame_id: "base_link".into(),
            angular_velocity_variance: -1.0,
            pass_linear_acceleration: true,
        }
    }
}

impl NodeParams for DecodingNodeParams {
    fn validate(&self) -> Result<(), FieldError> {
        self.haltere
            .validate()
            .map_err(FieldError::nested("haltere"))?;
        self.campaniform
            .validate()
            .map_err(FieldError::nested("campaniform"))?;
        if self.frame_id.trim().is_empty() {
            return Err(FieldError::new("frame_id", "must not be empty (REP-145)"));
        }
        if !self.angular_velocity_variance.is_finite() {
            return Err(FieldError::new(
                "angular_velocity_variance",
                "must be finite",
            ));
        }
        Ok(())
    }

    fn read_only(name: &str) -> bool {
        // A new calibration takes seconds; these need a restart.
        name.starts_with("haltere.")
            || name.starts_with("campaniform.")
            || name == "decoder"
            || name == "pass_linear_acceleration"
    }
}

/// The quantisation variance of a calibration, (rad/s)²: one spike's worth
/// of rate, squared, over 12, on every axis (the largest gain of both sides).
fn calibration_variance(cal: &Calibration) -> f64 {
    match cal {
        Calibration::Campaniform(c) => {
            let k = c
                .sides
                .iter()
                .flat_map(|g| {
                    [
                        g.lateral_per_spike.abs(),
                        g.yaw_per_spike_positive.abs(),
                        g.yaw_per_spike_negative.abs(),
                    ]
                })
                .fold(0.0, f64::max);
            k * k / 12.0
        }
        _ => 0.0,
    }
}

/// Afferents of one cycle waiting for the other side.
#[derive(Default)]
struct Pending {
    sides: [Option<HaltereAfferents>; 2],
}

/// Linear acceleration (m/s², FLU) and its covariance, as `sensor_msgs/Imu`
/// carries them.
type SpecificForce = (Vector3, [f64; 9]);

/// The decoding state: the decoder, and where the haltere clock's zero is.
struct Decoding {
    params: HaltereParams,
    cal: Calibration,
    muscle_filter: bool,
    decoder: Box<dyn RateDecoder>,
    origin_ns: Option<i64>,
    last_cycle: Option<u32>,
    pending: BTreeMap<u32, Pending>,
    /// State at the end of the last step decoded, `[right, left]` (None
    /// after a restart: a cycle other than 0 then starts from its own first
    /// step's end state, which only a mid-step crossing in that step sees).
    last_end: [Option<HaltereState>; 2],
}

impl Decoding {
    fn new(p: &DecodingNodeParams, cal: Calibration) -> Result<Self, String> {
        Ok(Self {
            params: p.haltere,
            decoder: build_decoder(&p.haltere, &cal, None).map_err(|e| e.to_string())?,
            cal,
            muscle_filter: p.muscle_filter,
            origin_ns: None,
            last_cycle: None,
            pending: BTreeMap::new(),
            last_end: [None; 2],
        })
    }

    fn reset(&mut self) {
        if let Ok(d) = build_decoder(&self.params, &self.cal, None) {
            self.decoder = d;
        }
        self.origin_ns = None;
        self.last_cycle = None;
        self.last_end = [None; 2];
    }

    /// Haltere time of step 0 of a message: `c·T + φ₀/ωh`.
    fn t_h0(&self, m: &HaltereAfferents) -> f64 {
        let mut phase0 = m.stroke_phase.first().copied().unwrap_or(0.0);
        if phase0 > std::f64::consts::PI {
            phase0 -= std::f64::consts::TAU; // rounding just below a cycle start
        }
        f64::from(m.stroke_cycle) * self.params.period() + phase0 / self.params.omega_h()
    }

    /// Adds one side's message; returns the estimates (with their sim-time
    /// origin) of a now complete cycle with the specific force it carried,
    /// and notes about what was dropped.
    fn push(
        &mut self,
        m: HaltereAfferents,
        notes: &mut Vec<String>,
    ) -> (Vec<(CycleEstimate, i64)>, Option<SpecificForce>) {
        let side = match m.side() {
            Ok(s) => haltere_sensing::integrator::side_index(s),
            Err(_) => return (Vec::new(), None),
        };
        let cycle = m.stroke_cycle;
        if let Some(last) = self.last_cycle {
            if cycle <= last {
                // The sensing node restarted (a long gap or new parameters).
                notes.push(format!(
                    "stroke cycle went from {last} to {cycle}: decoder restarted"
                ));
                self.reset();
                self.pending.retain(|c, _| *c >= cycle);
            }
        }
        self.pending.entry(cycle).or_default().sides[side] = Some(m);
        let complete = self
            .pending
            .get(&cycle)
            .is_some_and(|p| p.sides.iter().all(Option::is_some));
        if !complete {
            return (Vec::new(), None);
        }
        // Older incomplete cycles will never complete.
        let stale: Vec<u32> = self.pending.range(..cycle).map(|(c, _)| *c).collect();
        for c in stale {
            self.pending.remove(&c);
            notes.push(format!(
                "afferents of stroke cycle {c} lost on one side: skipped"
            ));
        }
        let Pending {
            sides: [Some(r), Some(l)],
        } = self.pending.remove(&cycle).unwrap_or_default()
        else {
            return (Vec::new(), None);
        };
        if r.len() != l.len() || (r.dt - l.dt).abs() > 1e-15 || r.header.stamp != l.header.stamp {
            notes.push(format!(
                "stroke cycle {cycle}: left and right afferents disagree; skipped"
            ));
            return (Vec::new(), None);
        }
        if let Some(last) = self.last_cycle {
            if cycle != last + 1 {
                notes.push(format!(
                    "stroke cycles {}..{} missing: decoder restarted",
                    last + 1,
                    cycle - 1
                ));
                self.reset();
            }
        }
        let t_h0 = self.t_h0(&r);
        let origin = r.header.stamp.as_nanos() - (t_h0 * 1e9).round() as i64;
        self.origin_ns = Some(origin);
        self.last_cycle = Some(cycle);
        let mut out = Vec::new();
        let msgs = [&r, &l];
        // Without θ in the message (the campaniform decoder reads only
        // spikes) the state is left at rest.
        let end = |i: usize, k: usize| match msgs[i].has_deflection() {
            true => HaltereState {
                theta: msgs[i].theta[k],
                theta_dot: msgs[i].theta_dot[k],
            },
            false => HaltereState::default(),
        };
        for k in 0..r.len() {
            let sides = [0, 1].map(|i| SideSample {
                spikes: u32::from(msgs[i].spike_counts[k]),
                start: if k > 0 {
                    end(i, k - 1)
                } else {
                    match self.last_end[i] {
                        Some(s) => s,
                        // The halteres start at rest with cycle 0.
                        None if cycle == 0 => HaltereState::default(),
                        None => end(i, 0),
                    }
                },
                end: end(i, k),
            });
            let step = AfferentStep {
                t_start: t_h0 + k as f64 * r.dt,
                dt: r.dt,
                sides,
            };
            if let Some(e) = self.decoder.push(&step) {
                out.push((e, origin));
            }
        }
        if let Some(k) = r.len().checked_sub(1) {
            self.last_end = [end(0, k), end(1, k)].map(Some);
        }
        (out, r.linear_acceleration())
    }
}

/// The REP-145 Imu of one estimate.
fn imu_of(
    e: &CycleEstimate,
    origin_ns: i64,
    muscle_filter: bool,
    frame_id: &str,
    variance: f64,
    accel: Option<SpecificForce>,
) -> Imu {
    let body = if muscle_filter {
        e.body_filtered
    } else {
        e.body
    };
    let w = BodyFrd::new(body[0], body[1], body[2]);
    let t_mid = 0.5 * (e.t_start + e.t_end);
    let mut m = Imu {
        header: Header::new(
            Time::from_nanos(origin_ns + (t_mid * 1e9).round() as i64).unwrap_or_default(),
            frame_id,
        ),
        angular_velocity: Vector3::from_body_frd(&w),
        angular_velocity_covariance: [variance, 0.0, 0.0, 0.0, variance, 0.0, 0.0, 0.0, variance],
        ..Default::default()
    };
    m.mark_orientation_unknown();
    match accel {
        Some((a, c)) => {
            m.linear_acceleration = a;
            m.linear_acceleration_covariance = c;
        }
        None => m.linear_acceleration_covariance = Imu::COVARIANCE_NOT_PROVIDED,
    }
    m
}

async fn run(args: haltere_ros::NodeArgs) -> Result<(), StartError> {
    let mut ros = RosNode::<DecodingNodeParams>::start("rate_decoding", args)?;
    let mut params = ros.params.get();
    let started = std::time::Instant::now();
    let cal = calibrate(
        params.decoder,
        &params.haltere,
        &params.campaniform,
        &CalibrationSpec::default(),
    )
    .map_err(|e| StartError::Ros(format!("calibration failed: {e}")))?;
    let mut variance = if params.angular_velocity_variance < 0.0 {
        calibration_variance(&cal)
    } else {
        params.angular_velocity_variance
    };
    ros.log.info(format!(
        "calibrated the {} decoder in {:.2} s; angular_velocity variance {variance:.3e} (rad/s)²",
        params.decoder.name(),
        started.elapsed().as_secs_f64()
    ));
    let mut decoding = Decoding::new(&params, cal).map_err(StartError::Ros)?;

    let (sub_right, right_topic) = ros.subscription::<HaltereAfferents>(
        "/haltere/right/afferents",
        &qos::sensor_subscription(),
    )?;
    let (sub_left, left_topic) = ros
        .subscription::<HaltereAfferents>("/haltere/left/afferents", &qos::sensor_subscription())?;
    let (imu_pub, out_topic) = ros.publisher::<Imu>("/haltere/imu", &qos::sensor_publisher())?;
    ros.log.info(format!(
        "decoding {right_topic} + {left_topic} into {out_topic}"
    ));

    let mut param_rx = ros.params.subscribe();
    let shutdown = shutdown_signal().map_err(|e| StartError::Ros(format!("signals: {e}")))?;
    tokio::pin!(shutdown);
    let mut right = Box::pin(sub_right.async_stream());
    let mut left = Box::pin(sub_left.async_stream());
    let mut reject_log = RateLimited::new(Duration::from_secs(2));
    let mut note_log = RateLimited::new(Duration::from_secs(2));
    let mut deflection_log = RateLimited::new(Duration::from_secs(5));
    let mut notes = Vec::new();
    let mut published = 0u64;

    loop {
        let msg = tokio::select! {
            sig = &mut shutdown => {
                ros.log.info(format!("{sig}: shutting down after {published} Imu messages"));
                break;
            }
            changed = param_rx.changed() => {
                if changed.is_ok() {
                    params = param_rx.borrow_and_update().clone();
                    decoding.muscle_filter = params.muscle_filter;
                    if params.angular_velocity_variance >= 0.0 {
                        variance = params.angular_velocity_variance;
                    } else {
                        variance = calibration_variance(&decoding.cal);
                    }
                    ros.log.info(format!("parameters changed: frame_id {:?}, muscle_filter {}, variance {variance:.3e}", params.frame_id, params.muscle_filter));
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
        if let Err(e) = m
            .validate()
            .map_err(|e| e.to_string())
            .and_then(|()| {
                haltere_ros::validate::check_stamp(&m.header.stamp).map_err(|e| e.to_string())
            })
            .and_then(|()| {
                if m.stroke_phase.iter().all(|p| p.is_finite()) {
                    Ok(())
                } else {
                    Err("stroke_phase is not finite".into())
                }
            })
            .and_then(|()| {
                if m.theta.iter().chain(&m.theta_dot).all(|x| x.is_finite()) {
                    Ok(())
                } else {
                    Err("theta or theta_dot is not finite".into())
                }
            })
            .and_then(|()| {
                if m.linear_acceleration.is_finite()
                    && m.linear_acceleration_covariance
                        .iter()
                        .all(|c| c.is_finite())
                {
                    Ok(())
                } else {
                    Err("linear_acceleration or its covariance is not finite".into())
                }
            })
        {
            if let Some(n) = reject_log.allow() {
                ros.log.warn(format!(
                    "afferents rejected: {e} ({n} more suppressed); keeping the last good state"
                ));
            }
            continue;
        }
        if params.decoder != DecoderKind::Campaniform && !m.has_deflection() {
            if let Some(n) = deflection_log.allow() {
                ros.log.error(format!(
                    "decoder '{}' decodes the deflection θ, but the afferents carry none: \
                     start haltere_sensing with include_deflection:=true ({n} more suppressed)",
                    params.decoder.name()
                ));
            }
            continue;
        }
        let (estimates, accel) = decoding.push(m, &mut notes);
        for note in notes.drain(..) {
            if let Some(n) = note_log.allow() {
                ros.log.warn(format!("{note} ({n} more suppressed)"));
            }
        }
        for (e, origin) in estimates {
            let body = if decoding.muscle_filter {
                e.body_filtered
            } else {
                e.body
            };
            if body.iter().any(|x| !x.is_finite()) {
                if let Some(n) = reject_log.allow() {
                    ros.log.warn(format!(
                        "non-finite estimate for cycle {} dropped ({n} more suppressed)",
                        e.cycle
                    ));
                }
                continue;
            }
            let a = if params.pass_linear_acceleration {
                accel
            } else {
                None
            };
            let imu = imu_of(
                &e,
                origin,
                decoding.muscle_filter,
                &params.frame_id,
                variance,
                a,
            );
            if let Err(err) = imu_pub.async_publish(imu).await {
                if let Some(n) = reject_log.allow() {
                    ros.log.warn(format!(
                        "publish /haltere/imu failed: {err:?} ({n} more suppressed)"
                    ));
                }
            } else {
                published += 1;
            }
        }
    }
    ros.shutdown();
    Ok(())
}

fn main() {
    run_node("rate_decoding", ABOUT, run)
}
