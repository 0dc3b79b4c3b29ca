//! Recording a flight from the messages its stages exchange.
//!
//! [`FlightRecorder`] takes the same messages in the embedded run (in
//! process) and in the node graph (`haltere fly --graph` collects them over
//! DDS), in any order, and builds the [`Flight`] only at the end, keyed by
//! stamps. So `trajectory.csv`, `run.json` and `summary.json` come out the
//! same from both runners.
//!
//! * Sample k (every `record_every` exchange steps) joins the odometry, the
//!   plant status, the navigation command and the controller's internals
//!   stamped `t_k`, and the latest haltere cycle whose estimate was
//!   available at `t_k`.
//! * Each haltere cycle is compared with the true rate averaged over its
//!   span: the integral of the straight lines between the truth Imu samples,
//!   i.e. exactly the rate the halteres were driven with
//!   (`haltere_sensing::streaming`). A cycle that ends after the last truth
//!   sample is left out.

use std::collections::BTreeMap;

use behaviour::stage::Pose;
use behaviour::Scenario;
use fly_plant::stage::{Outcome, PlantStatus};
use haltere_frames::{yaw_enu_to_ned, BodyFrd};
use haltere_msgs::{ControlDebug, HaltereRateCycle, Imu, NavCommand, Odometry};

use crate::runner::{CycleSample, FeedbackMode, Flight, Sample};
use flight_control::allocation::AllocationMode;

/// Everything a sample needs from one exchange step's messages, taken when
/// they arrive (a few hundred bytes without heap, instead of four whole
/// messages with their frame-id strings; the same functions of the same
/// fields as when the whole messages were kept, so the same bits).
#[derive(Debug, Clone, Copy, Default)]
struct Step {
    odom: Option<OdomPart>,
    /// The aerodynamic drag torque of the plant status, FRD, N·m.
    drag_torque_frd: Option<[f64; 3]>,
    nav: Option<NavPart>,
    debug: Option<DebugPart>,
}

/// Of an `Odometry`: the pose (`None` if it is not finite) and the true rate.
#[derive(Debug, Clone, Copy)]
struct OdomPart {
    pose: Option<Pose>,
    rate_true_frd: [f64; 3],
}

/// Of a `NavCommand`.
#[derive(Debug, Clone, Copy)]
struct NavPart {
    sigma_obs: f64,
    target_range: f64,
}

/// Of a `ControlDebug`, FRD.
#[derive(Debug, Clone, Copy)]
struct DebugPart {
    rate_feedback: [f64; 3],
    torque_command: [f64; 3],
    torque_damping: [f64; 3],
    force_up_error: f64,
    bank_to_turn: bool,
    heading_command: f64,
    roll_command: f64,
}

impl DebugPart {
    fn of(m: &ControlDebug) -> Self {
        Self {
            rate_feedback: frd(&m.rate_feedback),
            torque_command: frd(&m.torque_command),
            torque_damping: frd(&m.torque_damping),
            force_up_error: m.force_up_error,
            bank_to_turn: m.bank_to_turn,
            heading_command: m.heading_command,
            roll_command: m.roll_command,
        }
    }
}

impl NavPart {
    fn of(m: &NavCommand) -> Self {
        Self {
            sigma_obs: m.sigma_obs,
            target_range: m.target_range,
        }
    }
}

/// Collects a flight's messages (see the module docs).
#[derive(Debug, Clone)]
pub struct FlightRecorder {
    scenario: Scenario,
    period_ns: i64,
    record_every: u64,
    /// By stamp (ns), ascending: the embedded run appends, the graph's
    /// messages may arrive out of order and are inserted.
    steps: Vec<(i64, Step)>,
    /// The status with the latest stamp (the last one given for that stamp).
    latest_status: Option<PlantStatus>,
    truth: Vec<(i64, BodyFrd)>,
    cycles: Vec<HaltereRateCycle>,
    /// The published covariance of each haltere Imu, by its stamp (ns).
    covariances: BTreeMap<i64, [f64; 9]>,
}

fn frd(v: &haltere_msgs::Vector3) -> [f64; 3] {
    v.to_body_frd().into()
}

impl FlightRecorder {
    /// `period_ns`: the exchange period; a sample every `record_every` steps.
    pub fn new(scenario: Scenario, period_ns: i64, record_every: u64) -> Self {
        // One step per exchange period of the scenario's duration (a hint:
        // the vectors still grow past it).
        let steps =
            (scenario.duration_s / (period_ns.max(1) as f64 * 1e-9)).clamp(0.0, 1e7) as usize + 2;
        Self {
            steps: Vec::with_capacity(steps),
            truth: Vec::with_capacity(steps),
            scenario,
            period_ns,
            record_every: record_every.max(1),
            latest_status: None,
            cycles: Vec::new(),
            covariances: BTreeMap::new(),
        }
    }

    fn at(&mut self, stamp: &haltere_msgs::Time) -> &mut Step {
        self.at_ns(stamp.as_nanos())
    }

    fn at_ns(&mut self, t: i64) -> &mut Step {
        let k = match self.steps.last() {
            Some(&(last, _)) if last == t => self.steps.len() - 1,
            Some(&(last, _)) if last > t => {
                match self.steps.binary_search_by_key(&t, |(s, _)| *s) {
                    Ok(k) => k,
                    Err(k) => {
                        self.steps.insert(k, (t, Step::default()));
                        k
                    }
                }
            }
            _ => {
                self.steps.push((t, Step::default()));
                self.steps.len() - 1
            }
        };
        &mut self.steps[k].1
    }

    fn step_at(&self, t: i64) -> Option<&Step> {
        self.steps
            .binary_search_by_key(&t, |(s, _)| *s)
            .ok()
            .map(|k| &self.steps[k].1)
    }

    pub fn truth(&mut self, m: &Imu) {
        self.truth
            .push((m.header.stamp.as_nanos(), m.angular_velocity.to_body_frd()));
    }
    pub fn odometry(&mut self, m: &Odometry) {
        self.at(&m.header.stamp).odom = Some(OdomPart {
            pose: Pose::from_odometry(m),
            rate_true_frd: frd(&m.twist.twist.angular),
        });
    }
    pub fn status(&mut self, s: &PlantStatus) {
        let t = haltere_msgs::Time::from_nanos(s.t_ns).unwrap_or_default();
        let t_ns = t.as_nanos();
        self.at_ns(t_ns).drag_torque_frd = Some(s.drag_torque_frd.into());
        let newer = self.latest_status.as_ref().is_none_or(|l| {
            haltere_msgs::Time::from_nanos(l.t_ns)
                .unwrap_or_default()
                .as_nanos()
                <= t_ns
        });
        if newer {
            self.latest_status = Some(s.clone());
        }
    }
    pub fn nav_command(&mut self, m: &NavCommand) {
        self.at(&m.header.stamp).nav = Some(NavPart::of(m));
    }
    pub fn control(&mut self, m: &ControlDebug) {
        self.at(&m.header.stamp).debug = Some(DebugPart::of(m));
    }
    pub fn haltere_cycle(&mut self, m: &HaltereRateCycle) {
        self.cycles.push(m.clone());
    }
    /// The haltere gyro's Imu of a cycle (same stamp as its
    /// `HaltereRateCycle`): its angular-velocity covariance, FLU → FRD
    /// (S C S with S = diag(1, −1, −1), `haltere_frames`).
    pub fn haltere_imu(&mut self, m: &Imu) {
        let c = m.angular_velocity_covariance;
        let s = [1.0, -1.0, -1.0];
        let frd = std::array::from_fn(|k| s[k / 3] * c[k] * s[k % 3]);
        self.covariances.insert(m.header.stamp.as_nanos(), frd);
    }

    /// The latest status seen (the end of the flight once it is over).
    pub fn last_status(&self) -> Option<&PlantStatus> {
        self.latest_status.as_ref()
    }

    fn sample(&self, t_ns: i64, s: &Step, haltere: Option<&HaltereRateCycle>) -> Option<Sample> {
        let odom = s.odom.as_ref()?;
        let pose = odom.pose?;
        let (r, p, y) = pose.attitude.euler_angles();
        // The step is sampled only with its debug message; its nav command
        // may be missing (the fields of a default `NavCommand` then).
        let debug = s
            .debug
            .unwrap_or_else(|| DebugPart::of(&ControlDebug::default()));
        let nav = s.nav.unwrap_or_else(|| NavPart::of(&NavCommand::default()));
        Some(Sample {
            t: t_ns as f64 * 1e-9,
            pos_ned_m: pose.position_ned.into(),
            vel_ned_m_s: pose.velocity_ned.into(),
            euler_rad: [r, p, y],
            rate_true_rad_s: odom.rate_true_frd,
            rate_feedback_rad_s: debug.rate_feedback,
            rate_haltere_rad_s: haltere.map_or([f64::NAN; 3], |c| frd(&c.angular_velocity)),
            torque_cmd_n_m: debug.torque_command,
            torque_damping_n_m: debug.torque_damping,
            torque_drag_n_m: s.drag_torque_frd.unwrap_or([0.0; 3]),
            force_z_error_n: -debug.force_up_error,
            bank_to_turn: debug.bank_to_turn,
            heading_cmd_rad: yaw_enu_to_ned(debug.heading_command),
            roll_cmd_rad: debug.roll_command,
            sigma_obs: nav.sigma_obs,
            target_range_m: nav.target_range,
            clearance_m: self.scenario.clearance(&pose.position_ned).0,
        })
    }

    /// Mean true rate over `[a, b]` (ns) from the piecewise-linear truth.
    fn truth_mean(&self, a: i64, b: i64) -> Option<[f64; 3]> {
        let last = self.truth.last()?.0;
        if b > last || b <= a || self.truth.first()?.0 > a {
            return None;
        }
        let mut integral = BodyFrd::zeros();
        // Only the segments that overlap [a, b] add anything: start at the
        // last sample at or before a (the truth is sorted) and stop after b,
        // which sums the same terms in the same order as scanning them all.
        let first = self
            .truth
            .partition_point(|(t, _)| *t <= a)
            .saturating_sub(1);
        let end = self.truth.partition_point(|(t, _)| *t < b) + 1;
        for w in self.truth[first..end.min(self.truth.len())].windows(2) {
            let ((t0, w0), (t1, w1)) = (w[0], w[1]);
            let (lo, hi) = (t0.max(a), t1.min(b));
            if hi <= lo {
                continue;
            }
            let at = |t: i64| w0 + (w1 - w0) * ((t - t0) as f64 / (t1 - t0) as f64);
            integral += (at(lo) + at(hi)) * (0.5 * (hi - lo) as f64 * 1e-9);
        }
        Some((integral / ((b - a) as f64 * 1e-9)).into())
    }

    /// The flight, from everything collected.
    pub fn finish(mut self, feedback: FeedbackMode, allocation: AllocationMode) -> Flight {
        self.truth.sort_by_key(|(t, _)| *t);
        self.truth.dedup_by_key(|(t, _)| *t);
        self.cycles.sort_by_key(|c| c.end.as_nanos());
        let end = self.last_status().cloned();
        let end_ns = end.as_ref().map_or(0, |s| s.t_ns);
        let outcome = end.and_then(|s| s.outcome).unwrap_or(Outcome::Diverged {
            reason: "the flight's end was not recorded".into(),
        });
        let mut samples = Vec::new();
        let mut next_cycle = 0;
        let mut haltere: Option<&HaltereRateCycle> = None;
        for (t_ns, s) in &self.steps {
            let t_ns = *t_ns;
            while let Some(c) = self.cycles.get(next_cycle) {
                if c.available.as_nanos() > t_ns {
                    break;
                }
                haltere = Some(c);
                next_cycle += 1;
            }
            let on_grid = t_ns % self.period_ns == 0
                && ((t_ns / self.period_ns) as u64).is_multiple_of(self.record_every);
            if on_grid && s.debug.is_some() {
                samples.extend(self.sample(t_ns, s, haltere));
            }
        }
        self.push_final_sample(&mut samples, end_ns);
        let mut last_end = i64::MIN;
        let cycles = self
            .cycles
            .iter()
            .filter_map(|c| {
                let (a, b) = (c.start.as_nanos(), c.end.as_nanos());
                if b <= last_end {
                    return None;
                }
                let mean = self.truth_mean(a, b)?;
                last_end = b;
                Some(CycleSample {
                    t_end_s: b as f64 * 1e-9,
                    estimate_rad_s: frd(&c.angular_velocity),
                    truth_mean_rad_s: mean,
                    covariance_frd: self.covariances.get(&c.header.stamp.as_nanos()).copied(),
                })
            })
            .collect();
        Flight {
            feedback,
            allocation,
            outcome,
            end_time_s: end_ns as f64 * 1e-9,
            samples,
            cycles,
        }
    }

    /// The last sample again, with the state at the end of the flight.
    fn push_final_sample(&self, samples: &mut Vec<Sample>, end_ns: i64) {
        let Some(mut s) = samples.last().copied() else {
            return;
        };
        let Some((pose, odom)) = self
            .step_at(end_ns)
            .and_then(|st| st.odom.as_ref())
            .and_then(|o| o.pose.map(|p| (p, o)))
        else {
            return;
        };
        let (r, p, y) = pose.attitude.euler_angles();
        s.t = end_ns as f64 * 1e-9;
        s.pos_ned_m = pose.position_ned.into();
        s.vel_ned_m_s = pose.velocity_ned.into();
        s.euler_rad = [r, p, y];
        s.rate_true_rad_s = odom.rate_true_frd;
        s.clearance_m = self.scenario.clearance(&pose.position_ned).0;
        s.target_range_m = (self.scenario.target.ned() - pose.position_ned).norm();
        if s.t > samples.last().map_or(-1.0, |l| l.t) {
            samples.push(s);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use behaviour::GeneratorParams;
    use fly_plant::stage::Phase;
    use haltere_msgs::{Header, Time, Vector3};

    enum Msg {
        Odom(Box<Odometry>),
        Status(PlantStatus),
        Nav(NavCommand),
        Debug(ControlDebug),
    }

    const PERIOD_NS: i64 = 1_000_000;

    /// The four messages of each of `n` exchange steps, every field different
    /// from step to step; the last status ends the flight.
    fn messages(n: i64) -> Vec<Msg> {
        let mut out = Vec::new();
        for k in 0..n {
            let x = k as f64;
            let header = Header {
                stamp: Time::from_nanos(k * PERIOD_NS).unwrap(),
                frame_id: "odom".into(),
            };
            let v = |a: f64| Vector3 {
                x: a + 0.1 * x,
                y: a - 0.2 * x,
                z: a + 0.3 * x,
            };
            let mut o = Odometry {
                header: header.clone(),
                ..Default::default()
            };
            o.pose.pose.position.x = 0.01 * x;
            o.pose.pose.position.z = 1.0 + 0.001 * x;
            let half = 0.005 * x;
            o.pose.pose.orientation.z = half.sin();
            o.pose.pose.orientation.w = half.cos();
            o.twist.twist.linear = v(0.5);
            o.twist.twist.angular = v(-1.0);
            out.push(Msg::Odom(Box::new(o)));
            out.push(Msg::Status(PlantStatus {
                t_ns: k * PERIOD_NS,
                step: k as u64,
                phase: Phase::Flying,
                outcome: (k == n - 1).then_some(Outcome::TimedOut),
                failsafe: false,
                drag_torque_frd: BodyFrd::new(1e-9 * x, -2e-9 * x, 3e-9),
            }));
            out.push(Msg::Nav(NavCommand {
                header: header.clone(),
                sigma_obs: 0.1 * x,
                target_range: 20.0 - 0.1 * x,
                ..Default::default()
            }));
            out.push(Msg::Debug(ControlDebug {
                header,
                torque_command: v(1e-8),
                torque_damping: v(-1e-8),
                rate_feedback: v(0.2),
                force_up_error: 1e-6 * x,
                bank_to_turn: k % 3 == 0,
                heading_command: 0.01 * x,
                roll_command: -0.02 * x,
                ..Default::default()
            }));
        }
        out
    }

    fn record(msgs: &[Msg], order: &[usize]) -> Flight {
        let scenario = Scenario::random(3, &GeneratorParams::default());
        let mut rec = FlightRecorder::new(scenario, PERIOD_NS, 2);
        for &i in order {
            match &msgs[i] {
                Msg::Odom(m) => rec.odometry(m),
                Msg::Status(m) => rec.status(m),
                Msg::Nav(m) => rec.nav_command(m),
                Msg::Debug(m) => rec.control(m),
            }
        }
        rec.finish(FeedbackMode::Truth, AllocationMode::Ideal)
    }

    /// The node graph delivers the messages in any order; the flight is the
    /// one of the embedded run's order, to the bit.
    #[test]
    fn messages_in_any_order_give_the_same_flight() {
        let n = 40;
        let msgs = messages(n);
        assert_eq!(msgs.len(), 4 * n as usize);
        let in_order: Vec<usize> = (0..msgs.len()).collect();
        let reversed: Vec<usize> = in_order.iter().rev().copied().collect();
        // 37 is prime to 160: every message once, the steps interleaved.
        let strided: Vec<usize> = (0..msgs.len()).map(|i| (i * 37) % msgs.len()).collect();
        let a = record(&msgs, &in_order);
        // Steps 0, 2, …, 38 on the grid, then the final state at step 39.
        assert_eq!(a.samples.len(), 21);
        assert_eq!(a.outcome, Outcome::TimedOut);
        let t_end = (39 * PERIOD_NS) as f64 * 1e-9;
        assert_eq!(a.end_time_s, t_end);
        let last = a.samples.last().unwrap();
        assert_eq!(last.t, t_end);
        // ENU x, 0.01 · 39 m east, is NED y.
        assert_eq!(last.pos_ned_m[1], 0.01 * 39.0);
        for (k, s) in a.samples[..20].iter().enumerate() {
            let x = 2.0 * k as f64;
            assert_eq!(s.t, (2 * k as i64 * PERIOD_NS) as f64 * 1e-9);
            assert_eq!(s.sigma_obs, 0.1 * x);
            assert_eq!(s.torque_drag_n_m, [1e-9 * x, -2e-9 * x, 3e-9]);
            assert_eq!(s.bank_to_turn, (2 * k) % 3 == 0);
        }
        for order in [&reversed, &strided] {
            let b = record(&msgs, order);
            assert_eq!(b.outcome, a.outcome);
            assert_eq!(b.end_time_s.to_bits(), a.end_time_s.to_bits());
            assert_eq!(format!("{:?}", b.samples), format!("{:?}", a.samples));
        }
    }
}
