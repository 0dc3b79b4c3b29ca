//! The project's own interfaces, mirrors of `msg/*.msg` in this crate (ROS
//! package `haltere_msgs`).

use haltere_frames::Side;
use serde::{Deserialize, Serialize};

use crate::{ros_type, Header, Imu, Time, Vector3};

/// `haltere_msgs/msg/HaltereAfferents` (`msg/HaltereAfferents.msg`): the
/// campaniform afferent spikes of one haltere over one stroke cycle, one
/// entry per integration step.
///
/// Step `k` is at sim time `header.stamp + k·dt`; `spike_counts` and
/// `stroke_phase` have the same length, `theta` and `theta_dot` too or are
/// both empty (the sensing node's default, `include_deflection: false`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HaltereAfferents {
    /// `stamp`: sim time of step 0; `frame_id`: `haltere_right` (frame b) or
    /// `haltere_left` (frame c).
    pub header: Header,
    /// Which haltere, `"left"` or `"right"` (see [`Self::side`]).
    pub side: String,
    /// Stroke cycle index, counted from 0 at the start of the run.
    pub stroke_cycle: u32,
    /// Integration step, s (> 0).
    pub dt: f64,
    /// Number of campaniform sensilla in the field.
    pub num_sensilla: u32,
    /// Wing-beat frequency of the halteres, Hz; 0: not stated.
    pub beat_freq_hz: f64,
    /// Hash of the haltere and field settings the afferents were produced
    /// with (`haltere_sensing::settings_hash`); 0: not stated.
    pub settings_hash: u64,
    /// Spikes fired by the whole field during each step (count per step).
    pub spike_counts: Vec<u16>,
    /// Stroke phase at each step, rad, in `[0, 2π)`: `ωh·t mod 2π`, the
    /// argument of the stroke profiles (4-1)/(4-2); 0 is mid-stroke on the
    /// upstroke (γ = 0, γ' > 0).
    pub stroke_phase: Vec<f64>,
    /// Deflection θ at the end of each step, rad, eq. (3-12), in the
    /// haltere's own frame (positive = anterior on the right, posterior on
    /// the left; as [`HaltereState::theta`]), before the left field's mirror.
    /// Empty when the sender does not include it.
    pub theta: Vec<f64>,
    /// dθ/dt at the end of each step, rad/s, own frame; empty with `theta`.
    pub theta_dot: Vec<f64>,
    /// Specific force of the latest input Imu, m/s², body FLU (REP-103); zero
    /// when that Imu did not provide it.
    pub linear_acceleration: Vector3,
    /// That Imu's `linear_acceleration_covariance`, (m/s²)², row-major FLU;
    /// `[0] = −1`: not provided ([`Imu::COVARIANCE_NOT_PROVIDED`], the
    /// [`Default`]).
    pub linear_acceleration_covariance: [f64; 9],
    /// Stamp of that Imu, the latest accepted when the message was published.
    pub input_stamp: Time,
}

impl Default for HaltereAfferents {
    fn default() -> Self {
        Self {
            header: Header::default(),
            side: String::new(),
            stroke_cycle: 0,
            dt: 0.0,
            num_sensilla: 0,
            beat_freq_hz: 0.0,
            settings_hash: 0,
            spike_counts: Vec::new(),
            stroke_phase: Vec::new(),
            theta: Vec::new(),
            theta_dot: Vec::new(),
            linear_acceleration: Vector3::default(),
            linear_acceleration_covariance: Imu::COVARIANCE_NOT_PROVIDED,
            input_stamp: Time::ZERO,
        }
    }
}
ros_type!(
    HaltereAfferents,
    "haltere_msgs",
    "HaltereAfferents",
    include_str!("../msg/HaltereAfferents.msg")
);

/// `haltere_msgs/msg/HaltereState` (`msg/HaltereState.msg`): the raw state
/// of one haltere at one integration step, for plotting.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct HaltereState {
    /// `stamp`: sim time of the sample; `frame_id`: `haltere_right` (frame b)
    /// or `haltere_left` (frame c), the frame of `omega1..3`.
    pub header: Header,
    /// Which haltere, `"left"` or `"right"` (see [`Self::side`]).
    pub side: String,
    /// Stroke angle γ, rad; 0 at mid-stroke.
    pub gamma: f64,
    /// Out-of-plane deflection θ, rad, eq. (3-12), in the haltere's own frame
    /// (positive = anterior on the right, posterior on the left).
    pub theta: f64,
    /// dθ/dt, rad/s.
    pub theta_dot: f64,
    /// Body rate along the haltere frame's 1-axis (vertical, in-plane), rad/s,
    /// eq. (3-8).
    pub omega1: f64,
    /// Body rate along the haltere frame's 2-axis (stroke-plane normal), rad/s.
    pub omega2: f64,
    /// Body rate along the haltere frame's 3-axis (mid-stroke direction), rad/s.
    pub omega3: f64,
}
ros_type!(
    HaltereState,
    "haltere_msgs",
    "HaltereState",
    include_str!("../msg/HaltereState.msg")
);

/// `frame_id` used for a haltere's frame: `haltere_right` (b) or
/// `haltere_left` (c).
pub fn haltere_frame_id(side: Side) -> &'static str {
    match side {
        Side::Right => "haltere_right",
        Side::Left => "haltere_left",
    }
}

/// Why a [`HaltereAfferents`] message is not usable.
#[derive(Debug, Clone, PartialEq)]
pub enum AfferentsError {
    /// `side` is neither `"left"` nor `"right"`.
    Side(String),
    /// `dt` is not a finite positive number.
    Dt(f64),
    /// `stroke_phase`, `theta` or `theta_dot` differs in length from
    /// `spike_counts`.
    Lengths {
        field: &'static str,
        spike_counts: usize,
        other: usize,
    },
}

impl std::fmt::Display for AfferentsError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            AfferentsError::Side(reason) => write!(f, "bad side: {reason}"),
            AfferentsError::Dt(dt) => write!(f, "dt must be finite and > 0 s, got {dt}"),
            AfferentsError::Lengths {
                field,
                spike_counts,
                other,
            } => write!(
                f,
                "spike_counts has {spike_counts} steps but {field} has {other}"
            ),
        }
    }
}

impl std::error::Error for AfferentsError {}

impl HaltereAfferents {
    /// The haltere side, parsed from [`Self::side`].
    pub fn side(&self) -> Result<Side, AfferentsError> {
        self.side.parse().map_err(AfferentsError::Side)
    }

    /// Number of integration steps in the message.
    pub fn len(&self) -> usize {
        self.spike_counts.len()
    }

    /// Whether the message holds no step.
    pub fn is_empty(&self) -> bool {
        self.spike_counts.is_empty()
    }

    /// Sim time of step `k`: `header.stamp + k·dt`, s.
    pub fn step_time_secs(&self, k: usize) -> f64 {
        self.header.stamp.as_secs_f64() + k as f64 * self.dt
    }

    /// Sim time of step `k`, rounded to the nanosecond; `None` if out of the
    /// `Time` range.
    pub fn step_time(&self, k: usize) -> Option<Time> {
        Time::from_secs_f64(self.step_time_secs(k))
    }

    /// Checks the invariants the `.msg` states: a known side, `dt > 0`, and
    /// one stroke phase per spike count, and θ, θ' either absent (both
    /// empty) or one per spike count too.
    pub fn validate(&self) -> Result<(), AfferentsError> {
        self.side()?;
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return Err(AfferentsError::Dt(self.dt));
        }
        let mut lengths = vec![("stroke_phase", self.stroke_phase.len())];
        if self.has_deflection() || !self.theta_dot.is_empty() {
            lengths.push(("theta", self.theta.len()));
            lengths.push(("theta_dot", self.theta_dot.len()));
        }
        for (field, other) in lengths {
            if other != self.spike_counts.len() {
                return Err(AfferentsError::Lengths {
                    field,
                    spike_counts: self.spike_counts.len(),
                    other,
                });
            }
        }
        Ok(())
    }

    /// Whether θ and θ' are included (`theta` not empty).
    pub fn has_deflection(&self) -> bool {
        !self.theta.is_empty()
    }

    /// The linear acceleration of the input Imu (m/s², FLU) and its
    /// covariance, if that Imu provided one.
    pub fn linear_acceleration(&self) -> Option<(Vector3, [f64; 9])> {
        (self.linear_acceleration_covariance[0] != -1.0).then_some((
            self.linear_acceleration,
            self.linear_acceleration_covariance,
        ))
    }

    /// Sets [`Self::linear_acceleration`] and its covariance; `None`: not
    /// provided.
    pub fn set_linear_acceleration(&mut self, a: Option<(Vector3, [f64; 9])>) {
        (
            self.linear_acceleration,
            self.linear_acceleration_covariance,
        ) = a.unwrap_or((Vector3::default(), Imu::COVARIANCE_NOT_PROVIDED));
    }
}

impl HaltereState {
    /// The haltere side, parsed from [`Self::side`].
    pub fn side(&self) -> Result<Side, String> {
        self.side.parse()
    }

    /// `(Ω1, Ω2, Ω3)`, rad/s, in the haltere frame, as the vector type of
    /// `haltere_frames::haltere`.
    pub fn rates(&self) -> haltere_frames::haltere::HaltereRates {
        nalgebra::Vector3::new(self.omega1, self.omega2, self.omega3)
    }

    /// Sets `omega1..3` from haltere-frame rates, rad/s.
    pub fn set_rates(&mut self, omega: &haltere_frames::haltere::HaltereRates) {
        self.omega1 = omega.x;
        self.omega2 = omega.y;
        self.omega3 = omega.z;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn afferents() -> HaltereAfferents {
        HaltereAfferents {
            header: Header::new(Time { sec: 2, nanosec: 0 }, haltere_frame_id(Side::Left)),
            side: Side::Left.name().to_owned(),
            stroke_cycle: 7,
            dt: 1e-4,
            num_sensilla: 20,
            beat_freq_hz: 200.0,
            settings_hash: 0x8000_0000_0000_0001,
            spike_counts: vec![0, 3, 5],
            stroke_phase: vec![0.0, 0.1, 0.2],
            theta: vec![0.0, 1e-4, 2e-4],
            theta_dot: vec![0.5, 0.4, 0.3],
            linear_acceleration: Vector3 {
                x: 0.0,
                y: 0.0,
                z: 9.80665,
            },
            linear_acceleration_covariance: [0.0; 9],
            input_stamp: Time { sec: 2, nanosec: 0 },
        }
    }

    #[test]
    fn valid_afferents_pass_and_step_times_follow_dt() {
        let a = afferents();
        a.validate().unwrap();
        assert_eq!(a.side().unwrap(), Side::Left);
        assert_eq!(
            a.step_time(2).unwrap(),
            Time {
                sec: 2,
                nanosec: 200_000
            }
        );
    }

    #[test]
    fn broken_afferents_are_refused_with_a_reason() {
        let mut a = afferents();
        a.side = "middle".into();
        assert!(matches!(a.validate(), Err(AfferentsError::Side(_))));
        let mut a = afferents();
        a.dt = 0.0;
        assert_eq!(a.validate(), Err(AfferentsError::Dt(0.0)));
        let mut a = afferents();
        a.stroke_phase.pop();
        assert!(a.validate().unwrap_err().to_string().contains("3 steps"));
        let mut a = afferents();
        a.theta_dot.push(0.0);
        assert!(a
            .validate()
            .unwrap_err()
            .to_string()
            .contains("theta_dot has 4"));
        // θ and θ' may be left out together, not one of them.
        let mut a = afferents();
        a.theta.clear();
        a.theta_dot.clear();
        assert!(a.validate().is_ok() && !a.has_deflection());
        a.theta_dot.push(0.0);
        assert!(a
            .validate()
            .unwrap_err()
            .to_string()
            .contains("theta has 0"));
        let mut a = afferents();
        assert_eq!(a.linear_acceleration().map(|(v, _)| v.z), Some(9.80665));
        a.set_linear_acceleration(None);
        assert_eq!(a.linear_acceleration(), None);
        assert_eq!(a.linear_acceleration.z, 0.0);
        assert_eq!(HaltereAfferents::default().linear_acceleration(), None);
    }
}
