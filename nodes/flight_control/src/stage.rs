//! The flight-control stage: PD attitude control with haltere damping and
//! bank-to-turn (§5.2.3, §5.3.4), then control allocation (App. C).
//! `nav_msgs/Odometry`, the navigation command and a rate-feedback
//! `sensor_msgs/Imu` in; `geometry_msgs/WrenchStamped` and
//! `haltere_msgs/ControlDebug` out, once per step.
//!
//! The `flight_control` node wraps it for DDS and the embedded closed loop
//! (`flight_sim`) calls it in-process with the same messages.
//!
//! # Commands
//! * A `haltere_msgs/NavCommand` (the behaviour's exact direction, σ_obs and
//!   take-off) is followed as the dissertation's loop does. It wins while it
//!   is fresher than `command_timeout_s`.
//! * Otherwise a plain `geometry_msgs/Twist` steers (teleop, rclpy): the
//!   first Twist with a non-zero component takes the fly off. Its heading
//!   starts at the fly's and turns at `angular.z` (ENU yaw rate, positive
//!   left); the direction flown is `linear.x` along that heading,
//!   `linear.y` to its left and `linear.z` up, normalised by the controller,
//!   so the Twist sets a direction, not a speed. A zero Twist hovers.
//! * Before take-off the stage sends the resting wrench (the weight carried
//!   by the wings, no torque), which the plant's ground holds.
//!
//! # Rate feedback
//! The latest rate Imu (`/haltere/imu`, or `/fly/imu/truth` for truth
//! feedback) is held until the next; `rate_feedback: false` ignores it
//! (halteres ablated). The per-haltere components the ipsilateral
//! allocation modes need are those of a perfect haltere pair for that body
//! rate (`RateEstimate::exact`, eq. 3-8).

use fly_plant::{AttitudeLoopDesign, PerAxis, Species, Wrench, STANDARD_GRAVITY};
use haltere_frames::haltere::HalterePairFrames;
use haltere_frames::{check_positive, BodyFrd, FieldError};
use haltere_msgs::stamp_guard::{StampGuard, StampRejected};
use haltere_msgs::{
    ControlDebug, Header, Imu, NavCommand, Odometry, Time, Twist, Vector3, WrenchStamped,
};
use nalgebra::{UnitQuaternion, Vector3 as V3};
use serde::{Deserialize, Serialize};

use crate::allocation::{allocate, AllocationMode, WingGeometry};
use crate::attitude::body_model;
use crate::motor_program::BodyModel;
use crate::{
    AttitudeController, ControlParams, RateEstimate, SaccadeMode, SaccadeParams, TurnMode,
};

/// Parameters of the control stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControlStageParams {
    /// The fly (Table 5-1) and the loop design (Table 5-2) behind the gains.
    pub species: Species,
    pub design: AttitudeLoopDesign,
    pub saccade: SaccadeParams,
    /// `implicit` (the dissertation's bank-to-turn, default) or
    /// `motor-program` (`crate::motor_program`, with `saccade.motor_program`).
    pub saccades: SaccadeMode,
    pub allocation: AllocationMode,
    pub wing: WingGeometry,
    /// Use the rate Imu for damping (false: no active damping).
    pub rate_feedback: bool,
    /// Haltere setback α, rad, for the per-side rate components.
    pub haltere_setback_alpha: f64,
    /// A NavCommand older than this (sim time) yields to the Twist, s.
    pub command_timeout_s: f64,
    /// `frame_id` of the wrench (body FLU).
    pub body_frame: String,
}

impl Default for ControlStageParams {
    fn default() -> Self {
        Self {
            species: Species::calliphora_vicina(),
            design: AttitudeLoopDesign::default(),
            saccade: SaccadeParams::default(),
            saccades: SaccadeMode::Implicit,
            allocation: AllocationMode::Ideal,
            wing: WingGeometry::default(),
            rate_feedback: true,
            haltere_setback_alpha: 30f64.to_radians(),
            command_timeout_s: 0.5,
            body_frame: "base_link".into(),
        }
    }
}

impl ControlStageParams {
    pub fn validate(&self) -> Result<(), FieldError> {
        self.species
            .validate()
            .map_err(|e| FieldError::new("species", e.to_string()))?;
        self.wing
            .validate()
            .map_err(|e| FieldError::new("wing", e))?;
        let a = self.haltere_setback_alpha;
        if !(a.is_finite() && a > 0.0 && a < std::f64::consts::FRAC_PI_2) {
            return Err(FieldError::new(
                "haltere_setback_alpha",
                format!("must lie strictly between 0 and π/2 rad, got {a}"),
            ));
        }
        check_positive("command_timeout_s", self.command_timeout_s)?;
        if self.body_frame.trim().is_empty() {
            return Err(FieldError::new("body_frame", "must not be empty"));
        }
        Ok(())
    }
}

/// Largest odometry position taken, m per axis (1e300 is an error).
pub const MAX_POSITION_M: f64 = 1.0e6;

/// Largest body rate taken from the rate Imu, rad/s per axis (as
/// `haltere_sensing::stage::MAX_BODY_RATE_RAD_S`; 1e300 is an error).
pub const MAX_RATE_RAD_S: f64 = 1.0e4;

/// Why an input was refused; the stage keeps its last good value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InputRejected {
    #[error("{0} is not finite")]
    NonFinite(&'static str),
    /// The stamp broke the time rules of `haltere_msgs::stamp_guard` (a
    /// repeat, a step back, an unconfirmed jump past 1 s).
    #[error("{what} header.stamp: {source}")]
    Stamp {
        what: &'static str,
        source: StampRejected,
    },
    #[error("{0} header.stamp has nanosec = {1}, which is not below 10^9")]
    BadStamp(&'static str, u32),
    #[error("{0} is beyond ±{1}")]
    Absurd(&'static str, f64),
    #[error("odometry orientation is not a rotation")]
    BadOrientation,
    #[error("no odometry yet")]
    NoOdometry,
}

/// The fly as the controller sees it.
#[derive(Debug, Clone, Copy)]
struct Seen {
    t_ns: i64,
    attitude: UnitQuaternion<f64>,
}

/// The Twist path's own heading (see the module docs).
#[derive(Debug, Clone, Copy)]
struct Teleop {
    heading: f64,
    t_ns: i64,
}

/// Controller, allocation and their inputs (see the module docs).
#[derive(Debug, Clone)]
pub struct ControlStage {
    params: ControlStageParams,
    control: ControlParams,
    /// The motor program's internal model (`saccades: motor-program`).
    program: Option<BodyModel>,
    kd: PerAxis,
    frames: HalterePairFrames,
    resting: Wrench,
    controller: Option<AttitudeController>,
    seen: Option<Seen>,
    nav: Option<NavCommand>,
    twist: Option<(Twist, i64)>,
    teleop: Option<Teleop>,
    rate: Option<(BodyFrd, i64)>,
    /// The time rules of each stamped input (default policy: 1 s reset
    /// gap, 5 samples to confirm a jump).
    odom_guard: StampGuard,
    rate_guard: StampGuard,
    nav_guard: StampGuard,
}

/// `guard.check(t)` as an [`InputRejected`] of input `what` (and
/// `t.nanosec` below 10⁹).
fn check_stamp(guard: &mut StampGuard, what: &'static str, t: &Time) -> Result<(), InputRejected> {
    if t.nanosec >= 1_000_000_000 {
        return Err(InputRejected::BadStamp(what, t.nanosec));
    }
    guard
        .check(t.as_nanos())
        .map(|_| ())
        .map_err(|source| InputRejected::Stamp { what, source })
}

fn finite(what: &'static str, v: &Vector3) -> Result<(), InputRejected> {
    v.is_finite()
        .then_some(())
        .ok_or(InputRejected::NonFinite(what))
}

impl ControlStage {
    pub fn new(params: ControlStageParams) -> Result<Self, FieldError> {
        params.validate()?;
        let derived = params
            .species
            .derive(&params.design)
            .map_err(|e| FieldError::new("design", e.to_string()))?;
        let mut control = ControlParams::from_derived(&params.species, &derived);
        control.saccade = params.saccade;
        // Validates the saccade and gains now, with the field names.
        AttitudeController::new(control, 0.0).map_err(|e| e.within("control"))?;
        let weight = params.species.mass_kg * STANDARD_GRAVITY;
        let program = (params.saccades == SaccadeMode::MotorProgram)
            .then(|| body_model(&params.species, &derived, &params.saccade.motor_program));
        Ok(Self {
            program,
            kd: derived.rate_gain_n_m_per_rad_s,
            frames: HalterePairFrames::new(params.haltere_setback_alpha),
            resting: Wrench::new(BodyFrd::new(0.0, 0.0, -weight), BodyFrd::zeros()),
            control,
            params,
            controller: None,
            seen: None,
            nav: None,
            twist: None,
            teleop: None,
            rate: None,
            odom_guard: StampGuard::default(),
            rate_guard: StampGuard::default(),
            nav_guard: StampGuard::default(),
        })
    }

    pub fn params(&self) -> &ControlStageParams {
        &self.params
    }

    /// Forgets every input and the controller's state (a `/clock` jump back).
    pub fn reset(&mut self) {
        *self = Self::new(self.params.clone()).expect("parameters were validated");
    }

    /// Sim time of the latest odometry, ns.
    pub fn odometry_time_ns(&self) -> Option<i64> {
        self.seen.map(|s| s.t_ns)
    }

    pub fn set_odometry(&mut self, m: &Odometry) -> Result<(), InputRejected> {
        let p = &m.pose.pose.position;
        if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
            return Err(InputRejected::NonFinite("pose.position"));
        }
        finite("twist.linear", &m.twist.twist.linear)?;
        finite("twist.angular", &m.twist.twist.angular)?;
        if [p.x, p.y, p.z].iter().any(|c| c.abs() > MAX_POSITION_M) {
            return Err(InputRejected::Absurd("pose.position", MAX_POSITION_M));
        }
        let attitude = m
            .pose
            .pose
            .orientation
            .to_attitude_frd_ned()
            .ok_or(InputRejected::BadOrientation)?;
        let t_ns = m.header.stamp.as_nanos();
        check_stamp(&mut self.odom_guard, "odometry", &m.header.stamp)?;
        if self.controller.is_none() {
            // The fly's heading is the controller's first heading command.
            let (_, _, yaw) = attitude.euler_angles();
            let c = AttitudeController::new(self.control, yaw).expect("validated in new");
            self.controller = Some(match self.program {
                Some(model) => c.with_motor_program(model),
                None => c,
            });
        }
        self.seen = Some(Seen { t_ns, attitude });
        Ok(())
    }

    pub fn set_nav_command(&mut self, m: &NavCommand) -> Result<(), InputRejected> {
        finite("direction", &m.direction)?;
        if !(m.sigma_obs.is_finite() && m.target_range.is_finite()) {
            return Err(InputRejected::NonFinite("sigma_obs or target_range"));
        }
        // "A unit vector or zero" (the controller normalises it).
        if m.direction.x.hypot(m.direction.y).hypot(m.direction.z) > 1.0 + 1e-6 {
            return Err(InputRejected::Absurd("direction (norm)", 1.0));
        }
        check_stamp(&mut self.nav_guard, "NavCommand", &m.header.stamp)?;
        self.nav = Some(m.clone());
        Ok(())
    }

    /// A plain Twist, received at sim time `t_ns` (its own stamp-less time).
    pub fn set_twist(&mut self, m: &Twist, t_ns: i64) -> Result<(), InputRejected> {
        finite("linear", &m.linear)?;
        finite("angular", &m.angular)?;
        self.twist = Some((*m, t_ns));
        Ok(())
    }

    pub fn set_rate(&mut self, m: &Imu) -> Result<(), InputRejected> {
        finite("angular_velocity", &m.angular_velocity)?;
        let w = &m.angular_velocity;
        if [w.x, w.y, w.z].iter().any(|c| c.abs() > MAX_RATE_RAD_S) {
            return Err(InputRejected::Absurd("angular_velocity", MAX_RATE_RAD_S));
        }
        let t_ns = m.header.stamp.as_nanos();
        check_stamp(&mut self.rate_guard, "rate", &m.header.stamp)?;
        self.rate = Some((m.angular_velocity.to_body_frd(), t_ns));
        Ok(())
    }

    /// The NavCommand to follow now, if it is fresh.
    fn fresh_nav(&self, t_ns: i64) -> Option<&NavCommand> {
        let timeout = (self.params.command_timeout_s * 1e9) as i64;
        self.nav
            .as_ref()
            .filter(|n| t_ns - n.header.stamp.as_nanos() <= timeout)
    }

    /// Direction (NED), σ_obs and take-off of the Twist path.
    fn teleop_command(&mut self, t_ns: i64, yaw: f64) -> (V3<f64>, f64, bool) {
        let Some((twist, _)) = &self.twist else {
            return (V3::zeros(), 0.0, self.teleop.is_some());
        };
        let (l, a) = (&twist.linear, &twist.angular);
        let moving = [l.x, l.y, l.z, a.x, a.y, a.z].iter().any(|c| *c != 0.0);
        let tel = match self.teleop.as_mut() {
            Some(t) => t,
            None if moving => self.teleop.insert(Teleop { heading: yaw, t_ns }),
            None => return (V3::zeros(), 0.0, false),
        };
        // ENU yaw rate +z (left) turns the NED heading towards −.
        tel.heading -= a.z * (t_ns - tel.t_ns) as f64 * 1e-9;
        tel.t_ns = t_ns;
        let (s, c) = tel.heading.sin_cos();
        let dir = V3::new(c, s, 0.0) * l.x + V3::new(-s, c, 0.0) * (-l.y) + V3::new(0.0, 0.0, -l.z);
        (dir, 0.0, true)
    }

    /// One control step at the latest odometry's time.
    pub fn step(&mut self) -> Result<(WrenchStamped, ControlDebug), InputRejected> {
        let seen = self.seen.ok_or(InputRejected::NoOdometry)?;
        let t_ns = seen.t_ns;
        let (_, _, yaw) = seen.attitude.euler_angles();
        let (direction, sigma_obs, active) = match self.fresh_nav(t_ns) {
            Some(n) => (n.direction.to_world_ned(), n.sigma_obs, n.active),
            None => self.teleop_command(t_ns, yaw),
        };
        let rate = self.rate.filter(|_| self.params.rate_feedback).map(|r| r.0);
        let controller = self.controller.as_mut().expect("set with the odometry");
        let stamp = Time::from_nanos(t_ns).unwrap_or_default();
        let header = Header::new(stamp, self.params.body_frame.as_str());
        let mut debug = ControlDebug {
            header: header.clone(),
            active,
            rate_feedback: rate.map_or(
                Vector3 {
                    x: f64::NAN,
                    y: f64::NAN,
                    z: f64::NAN,
                },
                |w| Vector3::from_body_frd(&w),
            ),
            heading_command: haltere_frames::yaw_ned_to_enu(controller.heading_command()),
            ..Default::default()
        };
        let applied = if active {
            let out = controller.step(
                t_ns as f64 * 1e-9,
                &seen.attitude,
                rate.as_ref(),
                &direction,
                sigma_obs,
            );
            let estimate = rate.map(|w| RateEstimate::exact(&w, &self.frames));
            let (_, applied) = allocate(
                self.params.allocation,
                &self.params.wing,
                &self.kd,
                &out.wrench,
                &out.torque_d_n_m,
                estimate.as_ref(),
            );
            debug.torque_command = Vector3::from_body_frd(&out.wrench.torque_body_n_m);
            debug.torque_damping = Vector3::from_body_frd(&out.torque_d_n_m);
            debug.force_up_error = -(applied.force_body_n.z - out.wrench.force_body_n.z);
            // Bank-to-turn, or a motor-program saccade running.
            debug.bank_to_turn = out.mode != TurnMode::SkidToTurn;
            debug.heading_command = haltere_frames::yaw_ned_to_enu(out.heading_cmd_rad);
            debug.roll_command = out.roll_cmd_rad;
            applied
        } else {
            self.resting
        };
        let wrench = WrenchStamped {
            header,
            wrench: haltere_msgs::Wrench::from_body_frd(
                &applied.force_body_n,
                &applied.torque_body_n_m,
            ),
        };
        Ok((wrench, debug))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use haltere_msgs::{Point, Quaternion};

    fn odom(t_ns: i64, heading_ned: f64) -> Odometry {
        let mut m = Odometry {
            header: Header::new(Time::from_nanos(t_ns).unwrap(), "odom"),
            child_frame_id: "base_link".into(),
            ..Default::default()
        };
        m.pose.pose.position = Point::from_world_ned(&V3::new(0.0, 0.0, -0.2));
        m.pose.pose.orientation = Quaternion::from_attitude_frd_ned(
            &UnitQuaternion::from_euler_angles(0.0, 0.0, heading_ned),
        );
        m
    }

    fn stage() -> ControlStage {
        ControlStage::new(ControlStageParams::default()).unwrap()
    }

    #[test]
    fn without_a_command_it_sends_the_resting_wrench() {
        let mut s = stage();
        assert_eq!(s.step().unwrap_err(), InputRejected::NoOdometry);
        s.set_odometry(&odom(0, 0.0)).unwrap();
        let (w, d) = s.step().unwrap();
        let weight = s.params.species.mass_kg * STANDARD_GRAVITY;
        assert_eq!(w.wrench.force.z, weight, "FLU +z carries the weight");
        assert_eq!(w.wrench.torque, Vector3::default());
        assert!(!d.active);
    }

    #[test]
    fn a_left_turn_twist_takes_off_and_commands_a_left_yaw_torque() {
        let mut s = stage();
        s.set_odometry(&odom(0, 0.0)).unwrap();
        let twist = Twist {
            linear: Vector3 {
                x: 1.0,
                ..Default::default()
            },
            angular: Vector3 {
                z: 1.0,
                ..Default::default()
            },
        };
        s.set_twist(&twist, 0).unwrap();
        s.step().unwrap();
        s.set_odometry(&odom(100_000_000, 0.0)).unwrap();
        let (w, d) = s.step().unwrap();
        assert!(d.active);
        // After 0.1 s at +1 rad/s (ENU) the heading command is 0.1 rad left:
        // ENU yaw π/2 + 0.1, and the yaw torque turns left (FLU +z).
        assert!((d.heading_command - (std::f64::consts::FRAC_PI_2 + 0.1)).abs() < 1e-9);
        assert!(w.wrench.torque.z > 0.0, "{:?}", w.wrench.torque);
        assert!(w.wrench.force.x > 0.0, "forward force");
    }

    #[test]
    fn bad_inputs_are_refused_and_change_nothing() {
        let mut a = stage();
        a.set_odometry(&odom(1_000_000, 0.2)).unwrap();
        let mut b = a.clone();
        let mut nan = Imu::default();
        nan.angular_velocity.x = f64::NAN;
        assert!(b.set_rate(&nan).is_err());
        assert!(b.set_odometry(&odom(0, 0.0)).is_err(), "backwards");
        let mut huge = odom(2_000_000, 0.2);
        huge.pose.pose.position.y = 1e300;
        assert!(b.set_odometry(&huge).is_err(), "1e300 m");
        let mut inf = odom(2_000_000, 0.2);
        inf.twist.twist.angular.z = f64::INFINITY;
        assert!(b.set_odometry(&inf).is_err(), "Inf twist");
        let mut nav = NavCommand {
            active: true,
            ..Default::default()
        };
        nav.direction.y = f64::INFINITY;
        assert!(b.set_nav_command(&nav).is_err());
        // Debug text: the NaN of "no rate feedback" compares unequal to itself.
        assert_eq!(format!("{:?}", a.step()), format!("{:?}", b.step()));
    }

    #[test]
    fn damping_follows_the_rate_only_with_rate_feedback() {
        let w = Imu {
            angular_velocity: Vector3 {
                x: 2.0,
                ..Default::default()
            },
            ..Default::default()
        };
        let nav = NavCommand {
            direction: Vector3 {
                y: 1.0,
                ..Default::default()
            },
            active: true,
            ..Default::default()
        };
        for on in [true, false] {
            let mut s = ControlStage::new(ControlStageParams {
                rate_feedback: on,
                ..Default::default()
            })
            .unwrap();
            s.set_odometry(&odom(0, std::f64::consts::FRAC_PI_2))
                .unwrap();
            s.set_nav_command(&nav).unwrap();
            s.set_rate(&w).unwrap();
            let (_, d) = s.step().unwrap();
            let kd = s.kd.roll;
            let expect = if on { -kd * 2.0 } else { 0.0 };
            assert!(
                (d.torque_damping.x - expect).abs() <= 1e-12 * kd,
                "{on}: {:?}",
                d
            );
        }
    }
}
