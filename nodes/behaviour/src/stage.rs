//! The behaviour stage: `nav_msgs/Odometry` in, the navigation command out,
//! both as a plain `geometry_msgs/Twist` (what teleop tools send) and as the
//! exact `haltere_msgs/NavCommand` the controller of the dissertation's loop
//! follows (§5.2.1, Fig. 5-1).
//!
//! The `behaviour` node wraps it for DDS and the embedded closed loop
//! (`flight_sim`) calls it in-process with the same messages.
//!
//! # The Twist (REP-103 body frame, as `cmd_vel`)
//! With `d` the brain's NED unit direction and ψ the fly's heading:
//! `linear.x = v·(d_h · forward)`, `linear.y = v·(d_h · left)`,
//! `linear.z = v·(−d_z)` (climb), with `v = twist_speed_m_s`, and
//! `angular.z = k·wrap(ψ − ψ_d)` (ENU yaw rate, positive = left turn), with
//! ψ_d = atan2(d_e, d_n) and `k = twist_yaw_gain_per_s`. It says what the
//! fly wants; the controller reads the Twist only when no NavCommand comes.

use haltere_frames::{check_positive, FieldError};
use haltere_msgs::stamp_guard::StampGuard;
use haltere_msgs::validate::check_stamp;
use haltere_msgs::{Header, NavCommand, Odometry, Twist, Vector3};
use nalgebra::Vector3 as V3;
use serde::{Deserialize, Serialize};

use crate::{BehaviourParams, Brain, Scenario};

/// Parameters of the behaviour stage.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BehaviourStageParams {
    /// The decision logic of §5.2.1.
    pub behaviour: BehaviourParams,
    /// Speed that a unit direction maps to in the Twist, m/s.
    pub twist_speed_m_s: f64,
    /// Gain from heading error to the Twist's yaw rate, 1/s.
    pub twist_yaw_gain_per_s: f64,
}

impl Default for BehaviourStageParams {
    fn default() -> Self {
        Self {
            behaviour: BehaviourParams::default(),
            twist_speed_m_s: 1.0,
            twist_yaw_gain_per_s: 2.0,
        }
    }
}

impl BehaviourStageParams {
    pub fn validate(&self) -> Result<(), FieldError> {
        self.behaviour
            .validate()
            .map_err(|e| e.within("behaviour"))?;
        for (field, v) in [
            ("twist_speed_m_s", self.twist_speed_m_s),
            ("twist_yaw_gain_per_s", self.twist_yaw_gain_per_s),
        ] {
            check_positive(field, v)?;
        }
        Ok(())
    }
}

/// Largest position (m, per axis) and speed (m/s, per axis) of an odometry
/// taken: absurd beyond any arena and any fly (1e300 is an error).
pub const MAX_POSITION_M: f64 = 1.0e6;
pub const MAX_SPEED_M_S: f64 = 1.0e3;

/// Why an odometry sample was refused; the stage keeps its state.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("odometry rejected: {0}")]
pub struct OdometryRejected(pub String);

/// The brain and its scenario (see the module docs).
#[derive(Debug, Clone)]
pub struct BehaviourStage {
    params: BehaviourStageParams,
    scenario: Scenario,
    brain: Brain,
    /// The time rules of the odometry stamps (`haltere_msgs::stamp_guard`,
    /// default policy).
    guard: StampGuard,
}

/// What the fly's odometry says, in the dissertation's frames.
#[derive(Debug, Clone, Copy)]
pub struct Pose {
    /// Position, NED, m.
    pub position_ned: V3<f64>,
    /// Velocity, NED, m/s.
    pub velocity_ned: V3<f64>,
    /// Attitude, body FRD → world NED.
    pub attitude: nalgebra::UnitQuaternion<f64>,
}

impl Pose {
    /// From an Odometry message (pose ENU, twist body FLU); `None` when a
    /// field is not finite or the quaternion is degenerate.
    pub fn from_odometry(m: &Odometry) -> Option<Pose> {
        let p = &m.pose.pose;
        let v = &m.twist.twist.linear;
        let finite = [p.position.x, p.position.y, p.position.z]
            .iter()
            .all(|c| c.is_finite())
            && v.is_finite()
            && m.twist.twist.angular.is_finite();
        if !finite {
            return None;
        }
        let attitude = p.orientation.to_attitude_frd_ned()?;
        Some(Pose {
            position_ned: p.position.to_world_ned(),
            velocity_ned: attitude * v.to_body_frd(),
            attitude,
        })
    }
}

impl BehaviourStage {
    pub fn new(params: BehaviourStageParams, scenario: Scenario) -> Result<Self, FieldError> {
        params.validate()?;
        scenario.validate().map_err(|e| {
            FieldError::new(e.field().unwrap_or("scenario").to_owned(), e.to_string())
        })?;
        Ok(Self {
            brain: Brain::new(params.behaviour).map_err(|e| e.within("behaviour"))?,
            params,
            scenario,
            guard: StampGuard::default(),
        })
    }

    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// On the ground again, not activated (a `/clock` jump backwards).
    pub fn reset(&mut self) {
        self.brain = Brain::new(self.params.behaviour).expect("parameters were validated");
        self.guard.reset();
    }

    /// One decision from one odometry sample.
    pub fn step(&mut self, odom: &Odometry) -> Result<(Twist, NavCommand), OdometryRejected> {
        let pose = Pose::from_odometry(odom)
            .ok_or_else(|| OdometryRejected("a field is not finite".into()))?;
        let p = &pose.position_ned;
        if p.amax() > MAX_POSITION_M || pose.velocity_ned.amax() > MAX_SPEED_M_S {
            return Err(OdometryRejected(format!(
                "pose.pose.position {:?} m or twist.twist.linear beyond ±{MAX_POSITION_M} m, \
                 ±{MAX_SPEED_M_S} m/s",
                [p.x, p.y, p.z]
            )));
        }
        check_stamp(&odom.header.stamp).map_err(|e| OdometryRejected(e.to_string()))?;
        self.guard
            .check(odom.header.stamp.as_nanos())
            .map_err(|e| OdometryRejected(format!("header.stamp: {e}")))?;
        let nav = self
            .brain
            .step(&self.scenario, &pose.position_ned, &pose.velocity_ned);
        let command = NavCommand {
            header: Header::new(odom.header.stamp, odom.header.frame_id.as_str()),
            direction: Vector3::from_world_ned(&nav.direction),
            sigma_obs: nav.sigma_obs_sum,
            target_range: nav.target_range_m,
            active: nav.active,
        };
        Ok((self.twist(&nav.direction, &pose), command))
    }

    /// The Twist that says the same as `d` (see the module docs).
    fn twist(&self, d: &V3<f64>, pose: &Pose) -> Twist {
        let (_, _, psi) = pose.attitude.euler_angles();
        let forward = V3::new(psi.cos(), psi.sin(), 0.0);
        let right = V3::new(-psi.sin(), psi.cos(), 0.0);
        let v = self.params.twist_speed_m_s;
        let yaw_rate = if d.x.hypot(d.y) > 1e-9 {
            let err = psi - d.y.atan2(d.x);
            self.params.twist_yaw_gain_per_s * err.sin().atan2(err.cos())
        } else {
            0.0
        };
        Twist {
            linear: Vector3 {
                x: v * d.dot(&forward),
                y: -v * d.dot(&right),
                z: -v * d.z,
            },
            angular: Vector3 {
                x: 0.0,
                y: 0.0,
                z: yaw_rate,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use haltere_msgs::{Point, Quaternion, Time};
    use nalgebra::UnitQuaternion;

    fn odom_at(p_ned: V3<f64>, heading: f64) -> Odometry {
        let mut m = Odometry {
            header: Header::new(Time::from_nanos(1_000_000).unwrap(), "odom"),
            child_frame_id: "base_link".into(),
            ..Default::default()
        };
        m.pose.pose.position = Point::from_world_ned(&p_ned);
        m.pose.pose.orientation = Quaternion::from_attitude_frd_ned(
            &UnitQuaternion::from_euler_angles(0.0, 0.0, heading),
        );
        m
    }

    #[test]
    fn the_command_answers_the_odometry_stamp_and_points_at_the_target() {
        let sc = Scenario::empty_default();
        let mut s = BehaviourStage::new(BehaviourStageParams::default(), sc.clone()).unwrap();
        let start = sc.start_ned() + V3::new(0.0, 0.0, -0.5);
        let (twist, nav) = s.step(&odom_at(start, 0.0)).unwrap();
        assert_eq!(nav.header.stamp.as_nanos(), 1_000_000);
        let d = nav.direction.to_world_ned();
        let to_target = sc.target.ned() - start;
        // Half a metre up, in an arena without obstacles, the brain is active.
        assert!(nav.active, "{nav:?}");
        assert!(d.norm() > 0.99 && d.norm() < 1.01);
        // Horizontal part points towards the target (no obstacles).
        let h = V3::new(to_target.x, to_target.y, 0.0).normalize();
        assert!(V3::new(d.x, d.y, 0.0).normalize().dot(&h) > 0.99, "{d:?}");
        // Twist: forward part = v · (d · heading north).
        assert!((twist.linear.x - d.x).abs() < 1e-12);
    }

    #[test]
    fn a_non_finite_odometry_is_refused_without_changing_the_brain() {
        let sc = Scenario::empty_default();
        let mut s = BehaviourStage::new(BehaviourStageParams::default(), sc.clone()).unwrap();
        let mut bad = odom_at(sc.start_ned(), 0.0);
        bad.twist.twist.linear.x = f64::INFINITY;
        assert!(s.step(&bad).is_err());
        let mut fresh = BehaviourStage::new(BehaviourStageParams::default(), sc.clone()).unwrap();
        let good = odom_at(sc.start_ned(), 0.3);
        assert_eq!(s.step(&good).unwrap(), fresh.step(&good).unwrap());
    }

    #[test]
    fn odometry_stamped_back_or_far_ahead_is_rejected_and_changes_nothing() {
        let sc = Scenario::empty_default();
        let mut a = BehaviourStage::new(BehaviourStageParams::default(), sc).unwrap();
        let mut b = a.clone();
        let mut m = odom_at(V3::new(0.1, 0.2, -0.3), 0.4);
        let (mut out_a, mut out_b) = (Vec::new(), Vec::new());
        for k in 1..50 {
            m.header.stamp = Time::from_nanos(k * 1_000_000).unwrap();
            out_a.push(format!("{:?}", a.step(&m).unwrap()));
            out_b.push(format!("{:?}", b.step(&m).unwrap()));
            let mut bad = m.clone();
            let mut huge = m.clone();
            huge.header.stamp = Time::from_nanos(k * 1_000_000 + 500_000).unwrap();
            huge.pose.pose.position.x = 1e300;
            assert!(b.step(&huge).is_err(), "1e300 m taken");
            for t in [
                k * 1_000_000,
                (k - 1) * 1_000_000,
                k * 1_000_000 + 3_600_000_000_000,
            ] {
                bad.header.stamp = Time::from_nanos(t).unwrap();
                let e = b.step(&bad).unwrap_err();
                assert!(e.to_string().contains("header.stamp"), "{e}");
            }
        }
        assert_eq!(out_a, out_b);
    }
}
