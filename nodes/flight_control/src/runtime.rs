//! The controller's runtime policy, without DDS: which input goes to the
//! [`ControlStage`] when, and when it steps (`docs/lockstep.md`).
//!
//! * **Free-run.** Every input is applied as it comes (a Twist at the sim
//!   time of the latest odometry), and every odometry is answered with one
//!   step. One exception, for a controller that (re)starts while the fly is
//!   in the air (a respawn after a crash): until a command has arrived
//!   (a NavCommand or a Twist), an odometry that shows the fly moving is not
//!   answered, so that the resting wrench of a controller that knows of no
//!   take-off does not drop a flying fly. The plant's failsafe holds it
//!   meanwhile, and the first command hands it to the controller, whose
//!   heading starts at the fly's own. A fly standing on the ground (its
//!   odometry's twist exactly zero: the plant does not integrate it there)
//!   is answered at once with the resting wrench, as before take-off.
//! * **Lockstep.** Inputs are buffered by stamp (progress by count) in
//!   [`Barrier`], and the step for the odometry stamped `t_k` is taken once
//!   [`Barrier::ready`] says so: the NavCommand stamped `t_k` (when
//!   `wait_for_command`), and the rate feedback of step k (`haltere`:
//!   sensing's progress stamped `t_k` with `outputs = n`, a decoding
//!   progress with `inputs ≥ n` and as many `/haltere/imu` samples as that
//!   progress's `outputs`; `truth`: the truth Imu stamped `t_k`; `none`:
//!   nothing, or with `monitor_halteres` the two progress conditions). It
//!   then applies the rate samples in stamp order, the odometry, the
//!   NavCommand and the latest Twist, and steps. Steps are taken oldest
//!   odometry first.

use std::collections::BTreeMap;

use haltere_msgs::topics;
use haltere_msgs::{
    ControlDebug, Imu, LockstepProgress, NavCommand, Odometry, Twist, WrenchStamped,
};
use serde::{Deserialize, Serialize};

use crate::stage::ControlStage;

/// Where the damping rate comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RateFeedback {
    /// `/haltere/imu` (the haltere gyro nodes).
    #[default]
    Haltere,
    /// `/fly/imu/truth` (perfect rate gyros).
    Truth,
    /// None (halteres ablated): aerodynamic damping only.
    None,
}

/// How the runtime runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RuntimeParams {
    pub rate_feedback: RateFeedback,
    /// Lockstep (else free-run).
    pub lockstep: bool,
    /// In lockstep, wait for the NavCommand of every step.
    pub wait_for_command: bool,
    /// In lockstep with `truth` or `none`, wait for the haltere nodes'
    /// progress anyway.
    pub monitor_halteres: bool,
}

impl RuntimeParams {
    /// Whether lockstep waits for the haltere nodes' progress.
    pub fn waits_for_halteres(&self) -> bool {
        self.rate_feedback == RateFeedback::Haltere || self.monitor_halteres
    }
}

/// The topic names, after remaps, for the runtime's messages.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Topics {
    pub odom: String,
    pub twist: String,
    pub nav: String,
    pub rate: String,
    pub sensing: String,
    pub decoding: String,
}

impl Default for Topics {
    fn default() -> Self {
        Self {
            odom: topics::FLY_ODOM.name.into(),
            twist: topics::FLY_CMD_VEL.name.into(),
            nav: topics::FLY_NAV_COMMAND.name.into(),
            rate: topics::HALTERE_IMU.name.into(),
            sensing: topics::LOCKSTEP_HALTERE_SENSING.name.into(),
            decoding: topics::LOCKSTEP_RATE_DECODING.name.into(),
        }
    }
}

/// One input message.
#[derive(Debug, Clone)]
#[allow(clippy::large_enum_variant)] // one at a time
pub enum Input {
    Odom(Odometry),
    Nav(NavCommand),
    Twist(Twist),
    /// The rate Imu (`/haltere/imu`, or the truth Imu for truth feedback).
    Rate(Imu),
    Sensing(LockstepProgress),
    Decoding(LockstepProgress),
}

/// What an input led to: the steps taken (control debug, then wrench, to
/// be published in this order) and the inputs refused (log lines, "… rejected: why").
#[derive(Debug, Default)]
pub struct Output {
    pub steps: Vec<(WrenchStamped, ControlDebug)>,
    pub rejected: Vec<String>,
}

/// What the step of odometry `t` still waits for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Ready {
    /// Everything is there: apply the haltere samples `rates[applied..upto]`
    /// (haltere feedback) or the truth Imu (truth feedback).
    Go {
        upto: usize,
    },
    Wait(String),
}

/// The inputs of lockstep steps not yet taken, by stamp (ns) or count.
#[derive(Debug, Default)]
pub struct Barrier {
    odoms: BTreeMap<i64, Odometry>,
    navs: BTreeMap<i64, NavCommand>,
    truth: BTreeMap<i64, Imu>,
    /// Sensing progress: Imu stamp → afferent pairs published.
    sensing: BTreeMap<i64, u64>,
    /// Decoding progress: pairs decoded → `/haltere/imu` samples published.
    decoding: BTreeMap<u64, u64>,
    /// `/haltere/imu` samples in arrival order, and how many were applied.
    rates: Vec<Imu>,
    applied: usize,
}

impl Barrier {
    /// What the step of the odometry stamped `t` waits for.
    pub fn ready(&self, t: i64, p: &RuntimeParams, topics: &Topics) -> Ready {
        if p.wait_for_command && !self.navs.contains_key(&t) {
            return Ready::Wait(format!("{} stamped {t} ns (behaviour)", topics.nav));
        }
        let mut upto = self.applied;
        if p.waits_for_halteres() {
            let Some(&n) = self.sensing.get(&t) else {
                return Ready::Wait(format!(
                    "{} stamped {t} ns (haltere_sensing)",
                    topics.sensing
                ));
            };
            let Some((_, &m)) = self.decoding.range(n..).next() else {
                return Ready::Wait(format!(
                    "{} with inputs ≥ {n} (rate_decoding; latest: {})",
                    topics.decoding,
                    self.decoding
                        .last_key_value()
                        .map_or("none yet, calibrating?".to_owned(), |(i, _)| format!(
                            "inputs {i}"
                        ))
                ));
            };
            if p.rate_feedback == RateFeedback::Haltere {
                let m = m as usize;
                if self.rates.len() < m {
                    return Ready::Wait(format!(
                        "{} sample {} of {m} (rate_decoding)",
                        topics.rate,
                        self.rates.len() + 1
                    ));
                }
                upto = m.max(self.applied);
            }
        }
        if p.rate_feedback == RateFeedback::Truth && !self.truth.contains_key(&t) {
            return Ready::Wait(format!("{} stamped {t} ns (fly_plant)", topics.rate));
        }
        Ready::Go { upto }
    }

    /// Drops what belongs to steps up to `t`.
    fn done(&mut self, t: i64) {
        self.navs = self.navs.split_off(&(t + 1));
        self.truth = self.truth.split_off(&(t + 1));
        self.sensing = self.sensing.split_off(&(t + 1));
    }
}

/// The controller and its input policy (see the module docs).
#[derive(Debug)]
pub struct ControlRuntime {
    stage: ControlStage,
    p: RuntimeParams,
    topics: Topics,
    barrier: Barrier,
    latest_twist: Option<Twist>,
    /// A command (NavCommand or Twist) has arrived since the (re)start.
    commanded: bool,
    /// Odometries left unanswered while waiting for a command (free-run).
    withheld: u64,
    steps: u64,
}

impl ControlRuntime {
    pub fn new(stage: ControlStage, p: RuntimeParams, topics: Topics) -> Self {
        Self {
            stage,
            p,
            topics,
            barrier: Barrier::default(),
            latest_twist: None,
            commanded: false,
            withheld: 0,
            steps: 0,
        }
    }

    pub fn stage(&self) -> &ControlStage {
        &self.stage
    }
    /// Steps taken since the start.
    pub fn steps(&self) -> u64 {
        self.steps
    }
    /// Free-run odometries not answered while no command had come.
    pub fn withheld(&self) -> u64 {
        self.withheld
    }

    /// A `/clock` jump back (a plant reset): everything starts again.
    pub fn reset(&mut self) {
        self.stage.reset();
        self.barrier = Barrier::default();
        self.latest_twist = None;
        self.commanded = false;
    }

    /// What the oldest lockstep step waits for (`None` in free-run).
    pub fn waiting_for(&self) -> Option<String> {
        if !self.p.lockstep {
            return None;
        }
        Some(match self.barrier.odoms.first_key_value() {
            None => format!("{} (fly_plant)", self.topics.odom),
            Some((&t, _)) => match self.barrier.ready(t, &self.p, &self.topics) {
                Ready::Wait(w) => w,
                Ready::Go { .. } => "nothing".into(),
            },
        })
    }

    /// One input.
    pub fn on_input(&mut self, input: Input) -> Output {
        let mut out = Output::default();
        let t = &self.topics;
        match input {
            Input::Odom(m) if self.p.lockstep => {
                self.barrier.odoms.insert(m.header.stamp.as_nanos(), m);
            }
            Input::Odom(m) => match self.stage.set_odometry(&m) {
                Ok(()) if !self.commanded && moving(&m) => self.withheld += 1,
                Ok(()) => self.step(&mut out),
                Err(e) => out
                    .rejected
                    .push(format!("odometry on {} rejected: {e}", t.odom)),
            },
            Input::Nav(m) if self.p.lockstep => {
                self.barrier.navs.insert(m.header.stamp.as_nanos(), m);
            }
            Input::Nav(m) => match self.stage.set_nav_command(&m) {
                Ok(()) => self.commanded = true,
                Err(e) => out
                    .rejected
                    .push(format!("NavCommand on {} rejected: {e}", t.nav)),
            },
            Input::Twist(m) => {
                if !(m.linear.is_finite() && m.angular.is_finite()) {
                    out.rejected.push(format!(
                        "Twist on {} rejected: a component is not finite",
                        t.twist
                    ));
                } else if self.p.lockstep {
                    self.latest_twist = Some(m);
                } else {
                    let now = self.stage.odometry_time_ns().unwrap_or(0);
                    match self.stage.set_twist(&m, now) {
                        Ok(()) => self.commanded = true,
                        Err(e) => out
                            .rejected
                            .push(format!("Twist on {} rejected: {e}", t.twist)),
                    }
                }
            }
            Input::Rate(m) if self.p.lockstep => match self.p.rate_feedback {
                RateFeedback::Truth => {
                    self.barrier.truth.insert(m.header.stamp.as_nanos(), m);
                }
                _ => self.barrier.rates.push(m),
            },
            Input::Rate(m) => {
                if let Err(e) = self.stage.set_rate(&m) {
                    out.rejected
                        .push(format!("rate Imu on {} rejected: {e}", t.rate));
                }
            }
            Input::Sensing(m) => {
                self.barrier
                    .sensing
                    .insert(m.header.stamp.as_nanos(), m.outputs);
            }
            Input::Decoding(m) => {
                self.barrier.decoding.insert(m.inputs, m.outputs);
            }
        }
        if self.p.lockstep {
            self.take_ready_steps(&mut out);
        }
        out
    }

    fn step(&mut self, out: &mut Output) {
        match self.stage.step() {
            Ok(s) => {
                self.steps += 1;
                out.steps.push(s);
            }
            Err(e) => out.rejected.push(format!("step rejected: {e}")),
        }
    }

    /// Lockstep: every step whose inputs are complete, oldest first.
    fn take_ready_steps(&mut self, out: &mut Output) {
        while let Some((&t, _)) = self.barrier.odoms.first_key_value() {
            let Ready::Go { upto } = self.barrier.ready(t, &self.p, &self.topics) else {
                break;
            };
            let (_, odom) = self.barrier.odoms.pop_first().expect("just seen");
            let topics = &self.topics;
            match self.p.rate_feedback {
                RateFeedback::Haltere => {
                    let b = &mut self.barrier;
                    let mut batch: Vec<Imu> = b.rates[b.applied..upto].to_vec();
                    batch.sort_by_key(|m| m.header.stamp.as_nanos());
                    for m in &batch {
                        if let Err(e) = self.stage.set_rate(m) {
                            out.rejected
                                .push(format!("rate Imu on {} rejected: {e}", topics.rate));
                        }
                    }
                    b.applied = upto;
                }
                RateFeedback::Truth => {
                    if let Some(m) = self.barrier.truth.get(&t) {
                        if let Err(e) = self.stage.set_rate(m) {
                            out.rejected
                                .push(format!("rate Imu on {} rejected: {e}", topics.rate));
                        }
                    }
                }
                RateFeedback::None => {}
            }
            if let Err(e) = self.stage.set_odometry(&odom) {
                out.rejected
                    .push(format!("odometry on {} rejected: {e}", topics.odom));
                self.barrier.done(t);
                continue;
            }
            if let Some(nav) = self.barrier.navs.get(&t) {
                if let Err(e) = self.stage.set_nav_command(nav) {
                    out.rejected
                        .push(format!("NavCommand on {} rejected: {e}", topics.nav));
                }
            }
            if let Some(tw) = &self.latest_twist {
                if let Err(e) = self.stage.set_twist(tw, t) {
                    out.rejected
                        .push(format!("Twist on {} rejected: {e}", topics.twist));
                }
            }
            self.step(out);
            self.barrier.done(t);
        }
    }
}

/// Whether an odometry shows the fly moving (a fly standing on the ground
/// has a twist of exactly zero).
fn moving(m: &Odometry) -> bool {
    let (v, w) = (&m.twist.twist.linear, &m.twist.twist.angular);
    [v.x, v.y, v.z, w.x, w.y, w.z].iter().any(|c| *c != 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stage::ControlStageParams;
    use haltere_msgs::{Header, Point, Quaternion, Time, Vector3};
    use nalgebra::{UnitQuaternion, Vector3 as V3};

    fn header(t_ns: i64) -> Header {
        Header::new(Time::from_nanos(t_ns).unwrap(), "odom")
    }

    fn odom(t_ns: i64, speed: f64) -> Odometry {
        let mut m = Odometry {
            header: header(t_ns),
            child_frame_id: "base_link".into(),
            ..Default::default()
        };
        m.pose.pose.position = Point::from_world_ned(&V3::new(1.0, 5.0, -0.3));
        m.pose.pose.orientation = Quaternion::from_attitude_frd_ned(&UnitQuaternion::identity());
        m.twist.twist.linear.x = speed;
        m
    }

    fn nav(t_ns: i64) -> NavCommand {
        NavCommand {
            header: header(t_ns),
            direction: Vector3 {
                x: 1.0,
                y: 0.0,
                z: 0.0,
            },
            sigma_obs: 0.0,
            target_range: 5.0,
            active: true,
        }
    }

    fn progress(t_ns: i64, inputs: u64, outputs: u64) -> LockstepProgress {
        LockstepProgress {
            header: header(t_ns),
            inputs,
            outputs,
        }
    }

    fn rate(t_ns: i64) -> Imu {
        Imu {
            header: header(t_ns),
            ..Default::default()
        }
    }

    fn runtime(p: RuntimeParams) -> ControlRuntime {
        let stage = ControlStage::new(ControlStageParams::default()).unwrap();
        ControlRuntime::new(stage, p, Topics::default())
    }

    const FREE: RuntimeParams = RuntimeParams {
        rate_feedback: RateFeedback::Haltere,
        lockstep: false,
        wait_for_command: true,
        monitor_halteres: false,
    };
    const LOCK: RuntimeParams = RuntimeParams {
        lockstep: true,
        ..FREE
    };

    #[test]
    fn free_run_answers_every_odometry_of_a_fly_on_the_ground() {
        let mut r = runtime(FREE);
        for k in 0..3 {
            let out = r.on_input(Input::Odom(odom(k * 1_000_000, 0.0)));
            assert_eq!(out.steps.len(), 1);
            assert!(!out.steps[0].1.active, "no command: the resting wrench");
        }
        assert_eq!(r.steps(), 3);
        assert_eq!(r.withheld(), 0);
    }

    #[test]
    fn a_controller_started_under_a_flying_fly_waits_for_a_command_before_it_steps() {
        let mut r = runtime(FREE);
        // A respawn in mid-flight: the fly moves, no command has come.
        for k in 0..5 {
            assert!(r
                .on_input(Input::Odom(odom(k * 1_000_000, 1.0)))
                .steps
                .is_empty());
        }
        assert_eq!(r.withheld(), 5);
        assert_eq!(r.stage().odometry_time_ns(), Some(4_000_000));
        assert!(r.on_input(Input::Nav(nav(4_000_000))).steps.is_empty());
        let out = r.on_input(Input::Odom(odom(5_000_000, 1.0)));
        assert_eq!(out.steps.len(), 1);
        assert!(out.steps[0].1.active, "the command flies it at once");
        // A reset forgets the command again; a Twist counts as one.
        r.reset();
        assert!(r.on_input(Input::Odom(odom(0, 1.0))).steps.is_empty());
        r.on_input(Input::Twist(Twist::default()));
        assert_eq!(r.on_input(Input::Odom(odom(1_000_000, 1.0))).steps.len(), 1);
    }

    #[test]
    fn a_non_finite_twist_or_odometry_is_refused_and_no_step_is_taken() {
        let mut r = runtime(FREE);
        let mut tw = Twist::default();
        tw.angular.z = f64::NAN;
        let out = r.on_input(Input::Twist(tw));
        assert_eq!(out.rejected.len(), 1);
        assert!(out.rejected[0].contains("/fly/cmd_vel"));
        let mut o = odom(0, 0.0);
        o.pose.pose.position.x = f64::INFINITY;
        let out = r.on_input(Input::Odom(o));
        assert!(out.steps.is_empty());
        assert_eq!(out.rejected.len(), 1);
        assert!(out.rejected[0].contains("odometry on /fly/odom"));
    }

    /// The inputs of steps 0 and 1 of a haltere-fed lockstep loop, the
    /// decoder's "ready" first; step 1 closes one cycle (one rate sample).
    fn lockstep_inputs() -> Vec<Input> {
        vec![
            Input::Decoding(progress(0, 0, 0)),
            Input::Odom(odom(0, 0.0)),
            Input::Nav(nav(0)),
            Input::Sensing(progress(0, 1, 0)),
            Input::Odom(odom(1_000_000, 0.0)),
            Input::Nav(nav(1_000_000)),
            Input::Sensing(progress(1_000_000, 2, 1)),
            Input::Rate(rate(1_000_000)),
            Input::Decoding(progress(1_000_000, 1, 1)),
        ]
    }

    #[test]
    fn lockstep_steps_once_each_input_of_the_step_is_in_and_names_what_it_waits_for() {
        let mut r = runtime(LOCK);
        assert_eq!(r.waiting_for().unwrap(), "/fly/odom (fly_plant)");
        let mut taken = Vec::new();
        let mut waits = Vec::new();
        for i in lockstep_inputs() {
            let out = r.on_input(i);
            taken.extend(out.steps.iter().map(|s| s.0.header.stamp.as_nanos()));
            waits.push(r.waiting_for().unwrap());
        }
        assert_eq!(taken, vec![0, 1_000_000]);
        assert_eq!(waits.len(), 9);
        assert!(
            waits[1].contains("/fly/nav_command stamped 0 ns"),
            "{waits:?}"
        );
        assert!(
            waits[2].contains("/lockstep/haltere_sensing stamped 0 ns"),
            "{waits:?}"
        );
        assert!(
            waits[6].contains("/lockstep/rate_decoding with inputs ≥ 1"),
            "{waits:?}"
        );
        assert!(
            waits[7].contains("/lockstep/rate_decoding with inputs ≥ 1"),
            "{waits:?}"
        );
        assert_eq!(waits[8], "/fly/odom (fly_plant)");
    }

    #[test]
    fn lockstep_waits_for_the_rate_samples_a_progress_announces() {
        let mut r = runtime(LOCK);
        let mut inputs = lockstep_inputs();
        let sample = inputs.remove(7);
        let mut n = 0;
        for i in inputs {
            n += r.on_input(i).steps.len();
        }
        assert_eq!(n, 1, "step 1 waits for its /haltere/imu sample");
        assert!(r
            .waiting_for()
            .unwrap()
            .contains("/haltere/imu sample 1 of 1"));
        assert_eq!(r.on_input(sample).steps.len(), 1);
    }

    #[test]
    fn lockstep_takes_the_same_steps_whatever_the_order_of_delivery() {
        let reference: Vec<_> = {
            let mut r = runtime(LOCK);
            lockstep_inputs()
                .into_iter()
                .flat_map(|i| r.on_input(i).steps)
                .map(|(w, _)| w)
                .collect()
        };
        assert_eq!(reference.len(), 2);
        // Everything else reversed and before the odometries (which the
        // plant publishes in step order, each after the previous wrench).
        let (odoms, mut inputs): (Vec<_>, Vec<_>) = lockstep_inputs()
            .into_iter()
            .partition(|i| matches!(i, Input::Odom(_)));
        inputs.reverse();
        inputs.extend(odoms);
        let mut r = runtime(LOCK);
        let got: Vec<_> = inputs
            .into_iter()
            .flat_map(|i| r.on_input(i).steps)
            .map(|(w, _)| w)
            .collect();
        assert_eq!(got, reference);
    }

    #[test]
    fn truth_feedback_waits_for_the_truth_imu_of_the_step_and_none_for_nothing() {
        let truth = RuntimeParams {
            rate_feedback: RateFeedback::Truth,
            ..LOCK
        };
        let mut r = runtime(truth);
        r.on_input(Input::Odom(odom(0, 0.0)));
        assert!(r.on_input(Input::Nav(nav(0))).steps.is_empty());
        assert!(r
            .waiting_for()
            .unwrap()
            .contains("stamped 0 ns (fly_plant)"));
        assert_eq!(r.on_input(Input::Rate(rate(0))).steps.len(), 1);
        let none = RuntimeParams {
            rate_feedback: RateFeedback::None,
            wait_for_command: false,
            ..LOCK
        };
        let mut r = runtime(none);
        assert_eq!(r.on_input(Input::Odom(odom(0, 0.0))).steps.len(), 1);
    }
}
