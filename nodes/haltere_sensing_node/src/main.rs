//! ROS 2 node `haltere_sensing`: body rates in, campaniform afferents out.
//!
//! ```text
//! haltere_sensing [--params-file launch_configs/params/haltere_gyro.params.yaml]
//!                 [-p haltere.natural_freq_hz:=400.0] [-r /fly/imu/truth:=/imu]
//! ```
//!
//! | direction | topic | type | QoS |
//! |---|---|---|---|
//! | in | `/fly/imu/truth` | `sensor_msgs/msg/Imu` (REP-145, body FLU) | best-effort, keep-last 100 |
//! | out | `/haltere/right/afferents`, `/haltere/left/afferents` | `haltere_msgs/msg/HaltereAfferents`, one per stroke cycle | reliable, keep-last 10 |
//! | out | `/haltere/right/state`, `/haltere/left/state` (when `publish_state`) | `haltere_msgs/msg/HaltereState`, every `state_decimation` steps | reliable, keep-last 10 |
//!
//! The angular velocity of each Imu (REP-103 FLU, rad/s) is converted once to
//! the dissertation's FRD frame (`haltere_frames::flu_to_frd`) and fed to
//! `haltere_sensing::streaming::RateStream`, which interpolates between
//! samples and integrates both halteres; each step's deflections go through
//! the campaniform fields.
//!
//! Each afferents message also carries the specific force of the latest
//! accepted input Imu (`linear_acceleration`, FLU m/s², and its covariance,
//! `[0] = −1` when that Imu marked it not provided), so `rate_decoding`
//! needs no subscription to the 1 kHz input. With `include_deflection` it
//! also carries θ and dθ/dt at the end of every step (own haltere frame),
//! for the `midstroke` and `demod` decoders of `rate_decoding`.
//!
//! Everything but the message plumbing is in the library. Stamps that go
//! backwards, non-finite rates and undecodable messages are rejected with a
//! (rate-limited) log line; the node keeps its state. A change of any
//! parameter restarts the halteres at rest.

use std::time::Duration;

use futures::StreamExt;
use haltere_frames::Side;
use haltere_msgs::haltere_msgs::haltere_frame_id;
use haltere_msgs::{HaltereAfferents, HaltereState as StateMsg, Header, Imu, Time, Vector3};
use haltere_ros::node::{run_node, StartError};
use haltere_ros::params::FieldError;
use haltere_ros::shutdown::shutdown_signal;
use haltere_ros::{qos, NodeParams, RateLimited, RosNode};
use haltere_sensing::campaniform::{CampaniformPair, CampaniformParams};
use haltere_sensing::streaming::{
    Accepted, CycleBatch, CycleBatcher, RateSample, RateStream, StepOut, StreamParams,
};
use haltere_sensing::HaltereParams;
use ros2_client::Publisher;
use serde::{Deserialize, Serialize};

const ABOUT: &str = "haltere_sensing: integrates both halteres (dissertation Ch. 3) over the body \
rates of a sensor_msgs/Imu stream and publishes campaniform afferents per stroke cycle.";

/// Every parameter of the node (ROS names in brackets).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensingNodeParams {
    /// The haltere pair [`haltere.*`]: beat and natural frequency (Hz),
    /// damping, stroke amplitude and setback (rad), RK4 step `dt` (s),
    /// stroke form and model.
    pub haltere: HaltereParams,
    /// The campaniform fields [`campaniform.*`]: count, threshold range
    /// (rad), polarity. Stochastic thresholds are not exposed as ROS
    /// parameters.
    pub campaniform: CampaniformParams,
    /// Gap handling of the input stream [`stream.max_interp_gap`,
    /// `stream.reset_gap`], s.
    pub stream: StreamParams,
    /// Publish `HaltereState` on `/haltere/{left,right}/state` [`publish_state`].
    pub publish_state: bool,
    /// Publish the state every this many RK4 steps (≥ 1) [`state_decimation`].
    pub state_decimation: u32,
    /// Fill `theta` / `theta_dot` of the afferents [`include_deflection`], as
    /// the `midstroke` and `demod` decoders of `rate_decoding` need. Off by
    /// default: θ and θ' take a message from about 1.1 kB to 2.7 kB at the
    /// default 100 steps per cycle, which RustDDS then sends in fragments.
    pub include_deflection: bool,
}

impl Default for SensingNodeParams {
    fn default() -> Self {
        Self {
            haltere: HaltereParams::default(),
            campaniform: CampaniformParams::default(),
            stream: StreamParams::default(),
            publish_state: false,
            state_decimation: 20,
            include_deflection: false,
        }
    }
}

impl NodeParams for SensingNodeParams {
    fn validate(&self) -> Result<(), FieldError> {
        self.haltere
            .validate()
            .map_err(FieldError::nested("haltere"))?;
        self.campaniform
            .validate()
            .map_err(FieldError::nested("campaniform"))?;
        self.stream
            .validate()
            .map_err(FieldError::nested("stream"))?;
        if self.state_decimation == 0 {
            return Err(FieldError::new("state_decimation", "must be ≥ 1"));
        }
        Ok(())
    }
}

/// The node's state: stream, fields and batcher, rebuilt on a restart.
struct Sensing {
    stream: RateStream,
    fields: CampaniformPair,
    batcher: CycleBatcher,
    num_sensilla: u32,
}

impl Sensing {
    fn new(p: &SensingNodeParams) -> Result<Self, String> {
        let p = SensingNodeParams {
            state_decimation: p.state_decimation.max(1),
            ..p.clone()
        };
        Ok(Self {
            stream: RateStream::new(p.haltere, p.stream).map_err(|e| e.to_string())?,
            fields: CampaniformPair::new(&p.campaniform).map_err(|e| e.to_string())?,
            batcher: CycleBatcher::new(&p.haltere).with_deflection(p.include_deflection),
            num_sensilla: p.campaniform.count as u32,
        })
    }

    fn restart_fields(&mut self, p: &SensingNodeParams) {
        if let Ok(f) = CampaniformPair::new(&p.campaniform) {
            self.fields = f;
        }
        self.batcher.clear();
    }
}

/// The afferents `[right, left]` of `batch`; `accel`: the specific force of
/// the latest input Imu (m/s², FLU) with its covariance, if it had one. θ and
/// θ' are those the batch kept (none unless `include_deflection`).
fn afferents(
    batch: CycleBatch,
    num_sensilla: u32,
    accel: Option<(Vector3, [f64; 9])>,
) -> [HaltereAfferents; 2] {
    let CycleBatch {
        cycle,
        t0_ns,
        dt,
        spikes,
        phase,
        theta,
        theta_dot,
        ..
    } = batch;
    // The batch's per-side vectors are `[right, left]`.
    let ([sr, sl], [tr, tl], [dr, dl]) = (spikes, theta, theta_dot);
    let message = |side: Side, spike_counts, theta, theta_dot| {
        let mut m = HaltereAfferents {
            header: Header::new(
                Time::from_nanos(t0_ns).unwrap_or_default(),
                haltere_frame_id(side),
            ),
            side: side.name().to_owned(),
            stroke_cycle: cycle.min(u64::from(u32::MAX)) as u32,
            dt,
            num_sensilla,
            spike_counts,
            stroke_phase: phase.clone(),
            theta,
            theta_dot,
            ..Default::default()
        };
        m.set_linear_acceleration(accel);
        m
    };
    [
        message(Side::Right, sr, tr, dr),
        message(Side::Left, sl, tl, dl),
    ]
}

/// The state of one haltere at the end of `step`, with the body rate `w`
/// (FRD, rad/s) of the latest sample expressed in the haltere frame.
fn state_msg(
    step: &StepOut,
    side: Side,
    stream: &RateStream,
    w: &haltere_frames::BodyFrd,
) -> StateMsg {
    let i = haltere_sensing::integrator::side_index(side);
    let pair = stream.pair();
    let frame = match side {
        Side::Right => &pair.frames().right,
        Side::Left => &pair.frames().left,
    };
    let mut m = StateMsg {
        header: Header::new(
            Time::from_nanos(step.t_start_ns + (step.dt * 1e9).round() as i64).unwrap_or_default(),
            haltere_frame_id(side),
        ),
        side: side.name().to_owned(),
        gamma: pair.stroke().sample(step.t_start + step.dt).gamma,
        theta: step.end[i].theta,
        theta_dot: step.end[i].theta_dot,
        ..Default::default()
    };
    m.set_rates(&frame.from_body(w));
    m
}

async fn publish<T: serde::Serialize + Clone + std::fmt::Debug>(
    p: &Publisher<T>,
    msg: T,
    limiter: &mut RateLimited,
    log: &haltere_ros::Logger,
    what: &str,
) {
    if let Err(e) = p.async_publish(msg).await {
        if let Some(n) = limiter.allow() {
            log.warn(format!(
                "publish {what} failed: {e:?} ({n} more suppressed)"
            ));
        }
    }
}

async fn run(args: haltere_ros::NodeArgs) -> Result<(), StartError> {
    let mut ros = RosNode::<SensingNodeParams>::start("haltere_sensing", args)?;
    let (imu_sub, imu_topic) =
        ros.subscription::<Imu>("/fly/imu/truth", &qos::sensor_subscription())?;
    let (pub_right, _) =
        ros.publisher::<HaltereAfferents>("/haltere/right/afferents", &qos::sensor_publisher())?;
    let (pub_left, _) =
        ros.publisher::<HaltereAfferents>("/haltere/left/afferents", &qos::sensor_publisher())?;
    let (state_right, _) =
        ros.publisher::<StateMsg>("/haltere/right/state", &qos::sensor_publisher())?;
    let (state_left, _) =
        ros.publisher::<StateMsg>("/haltere/left/state", &qos::sensor_publisher())?;
    ros.log.info(format!("subscribed to {imu_topic}"));

    let mut params = ros.params.get();
    let mut sensing = Sensing::new(&params).map_err(StartError::Ros)?;
    let mut param_rx = ros.params.subscribe();
    let shutdown = shutdown_signal().map_err(|e| StartError::Ros(format!("signals: {e}")))?;
    tokio::pin!(shutdown);
    let mut imu_stream = Box::pin(imu_sub.async_stream());

    let mut reject_log = RateLimited::new(Duration::from_secs(2));
    let mut gap_log = RateLimited::new(Duration::from_secs(2));
    let mut publish_log = RateLimited::new(Duration::from_secs(2));
    let mut batches: Vec<CycleBatch> = Vec::new();
    let mut states: Vec<(StepOut, [haltere_sensing::HaltereState; 2])> = Vec::new();
    let (mut received, mut rejected, mut cycles) = (0u64, 0u64, 0u64);

    loop {
        tokio::select! {
            sig = &mut shutdown => {
                ros.log.info(format!(
                    "{sig}: shutting down after {received} Imu samples ({rejected} rejected), {cycles} stroke cycles published"
                ));
                break;
            }
            changed = param_rx.changed() => {
                if changed.is_err() { continue; }
                params = param_rx.borrow_and_update().clone();
                match Sensing::new(&params) {
                    Ok(s) => {
                        sensing = s;
                        ros.log.info("parameters changed: the halteres restart at rest with the next sample");
                    }
                    Err(e) => ros.log.error(format!("parameters changed but unusable ({e}); keeping the old ones")),
                }
            }
            item = imu_stream.next() => {
                let (imu, _info) = match item {
                    Some(Ok(x)) => x,
                    Some(Err(e)) => {
                        rejected += 1;
                        if let Some(n) = reject_log.allow() {
                            ros.log.warn(format!("malformed Imu on {imu_topic} rejected: {e:?} ({n} more suppressed)"));
                        }
                        continue;
                    }
                    None => break,
                };
                received += 1;
                if let Err(e) = haltere_ros::validate::check_imu_rates(&imu) {
                    rejected += 1;
                    if let Some(n) = reject_log.allow() {
                        ros.log.warn(format!("Imu rejected: {e} ({n} more suppressed); keeping the last good state"));
                    }
                    continue;
                }
                let sample = RateSample {
                    t_ns: imu.header.stamp.as_nanos(),
                    w: imu.angular_velocity.to_body_frd(),
                };
                let decimation = u64::from(params.state_decimation.max(1));
                let publish_state = params.publish_state;
                let Sensing { stream, fields, batcher, .. } = &mut sensing;
                let result = stream.push(sample, |step| {
                    let spikes = fields.step([step.end[0].theta, step.end[1].theta]);
                    if let Some(b) = batcher.push(step, spikes) {
                        batches.push(b);
                    }
                    if publish_state && (step.step + 1) % decimation == 0 {
                        states.push((*step, step.end));
                    }
                });
                match result {
                    Err(e) => {
                        rejected += 1;
                        if let Some(n) = reject_log.allow() {
                            ros.log.warn(format!("Imu rejected: {e} ({n} more suppressed); keeping the last good state"));
                        }
                        continue;
                    }
                    Ok(Accepted::Held { gap, .. }) => {
                        if let Some(n) = gap_log.allow() {
                            ros.log.warn(format!("gap of {gap:.3} s in {imu_topic} (> stream.max_interp_gap): held the last rate ({n} more suppressed)"));
                        }
                    }
                    Ok(Accepted::Restarted { gap }) => {
                        ros.log.warn(format!("gap of {gap:.3} s in {imu_topic} (> stream.reset_gap): halteres restarted at rest"));
                        sensing.restart_fields(&params);
                    }
                    Ok(_) => {}
                }
                // Specific force of this, the latest accepted Imu (None: it had none).
                let accel = haltere_ros::validate::imu_linear_acceleration(&imu);
                for (step, _) in states.drain(..) {
                    for side in [Side::Right, Side::Left] {
                        let m = state_msg(&step, side, &sensing.stream, &sample.w);
                        let p = if side == Side::Right { &state_right } else { &state_left };
                        publish(p, m, &mut publish_log, &ros.log, "state").await;
                    }
                }
                for b in batches.drain(..) {
                    cycles += 1;
                    let [right, left] = afferents(b, sensing.num_sensilla, accel);
                    publish(&pub_right, right, &mut publish_log, &ros.log, "afferents").await;
                    publish(&pub_left, left, &mut publish_log, &ros.log, "afferents").await;
                }
            }
        }
    }
    ros.shutdown();
    Ok(())
}

fn main() {
    run_node("haltere_sensing", ABOUT, run)
}
