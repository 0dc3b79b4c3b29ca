//! Lockstep: the plant's step sequence of `docs/lockstep.md`.
//!
//! Publish step k (odometry, Imu, state; `/clock` every
//! `clock_rate_hz`, `/tf` every `viewer_rate_hz` of sim time), wait for the
//! wrench stamped `t_k` (others are dropped with a log line), step, publish
//! k + 1. A wrench stamped `t_k` that the stage refuses (not finite, absurd)
//! is replaced by the last good one (the resting wrench before the first).
//! The first wrench may take `start_timeout_s`, every later one
//! `step_timeout_s`; with `wait_for_collector` the first step also waits,
//! within the same time-out, for the collector's signal. At the end the
//! final state is published and the plant lingers `end_linger_s`.

use std::time::{Duration, Instant};

use haltere_msgs::WrenchStamped;
use serde::{Deserialize, Serialize};

use super::{check_wrench, outcome_line, steps_per_period, Action, Log, Reply, LOG_PERIOD};
use crate::stage::PlantStage;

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

/// Where the sequence is.
#[derive(Debug, Clone, PartialEq)]
enum Phase {
    /// Waiting for the wrench of the current step (and, before the first
    /// step, for the collector).
    Waiting { wrench: Option<WrenchStamped> },
    /// The flight ended; lingering until the deadline.
    Lingering,
    /// Done: the node exits 0.
    Done,
}

/// The lockstep plant (see the module docs).
#[derive(Debug)]
pub struct Lockstep {
    stage: PlantStage,
    p: LockstepParams,
    wrench_topic: String,
    collector_topic: String,
    tf_every: u64,
    clock_every: u64,
    last_good: Option<WrenchStamped>,
    collector: bool,
    phase: Phase,
    deadline: Instant,
    started: Instant,
}

impl Lockstep {
    /// The plant at `now`, `/tf` at `viewer_rate_hz` of sim time; the
    /// actions publish step 0. The topic names are for log lines.
    pub fn new(
        stage: PlantStage,
        p: LockstepParams,
        viewer_rate_hz: f64,
        wrench_topic: impl Into<String>,
        collector_topic: impl Into<String>,
        now: Instant,
    ) -> (Self, Vec<Action>) {
        let period_ns = stage.params().exchange_period_ns();
        let s = Self {
            tf_every: steps_per_period(viewer_rate_hz, period_ns),
            clock_every: steps_per_period(p.clock_rate_hz, period_ns),
            stage,
            wrench_topic: wrench_topic.into(),
            collector_topic: collector_topic.into(),
            last_good: None,
            collector: !p.wait_for_collector,
            phase: Phase::Waiting { wrench: None },
            deadline: now + secs(p.start_timeout_s),
            started: now,
            p,
        };
        let out = s.publish_step();
        (s, out)
    }

    pub fn stage(&self) -> &PlantStage {
        &self.stage
    }
    /// When the node should call [`Lockstep::on_wake`]: the current time-out,
    /// or the end of the linger.
    pub fn wake_at(&self) -> Instant {
        self.deadline
    }
    /// The run is over (exit 0).
    pub fn done(&self) -> bool {
        self.phase == Phase::Done
    }
    /// `/clock` on every this many exchange steps.
    pub fn clock_every(&self) -> u64 {
        self.clock_every
    }

    fn first(&self) -> bool {
        self.stage.step_index() == 0
    }

    fn publish_step(&self) -> Vec<Action> {
        let k = self.stage.step_index();
        let mut out = vec![
            Action::Loop {
                clock: k.is_multiple_of(self.clock_every),
            },
            Action::State(self.stage.status()),
        ];
        if k.is_multiple_of(self.tf_every) {
            out.push(Action::Tf);
        }
        out
    }

    /// The deadline came: `Err` with the time-out's error (the node exits
    /// 3), or the end of the linger (then [`Lockstep::done`]).
    pub fn on_wake(&mut self, now: Instant) -> Result<Vec<Action>, String> {
        if now < self.deadline {
            return Ok(Vec::new());
        }
        match &self.phase {
            Phase::Done => Ok(Vec::new()),
            Phase::Lingering => {
                self.phase = Phase::Done;
                Ok(vec![Action::Log(Log::info(format!(
                    "lockstep run done: {} steps in {:.2} s of wall time",
                    self.stage.step_index(),
                    now.saturating_duration_since(self.started).as_secs_f64()
                )))])
            }
            Phase::Waiting { wrench: Some(_) } => Err(format!(
                "lockstep: no {} within {} s (lockstep.start_timeout_s), \
                 and lockstep.wait_for_collector is set: is the collector running, on this domain?",
                self.collector_topic, self.p.start_timeout_s
            )),
            Phase::Waiting { wrench: None } => {
                let first = self.first();
                Err(format!(
                    "lockstep: no {} stamped {} ns (step {}) within {} s \
                     (lockstep.{}): is flight_control running in lockstep, and every node it waits for?",
                    self.wrench_topic,
                    self.stage.time_ns(),
                    self.stage.step_index(),
                    if first { self.p.start_timeout_s } else { self.p.step_timeout_s },
                    if first { "start_timeout_s" } else { "step_timeout_s" },
                ))
            }
        }
    }

    /// A wrench arrived at `now`.
    pub fn on_wrench(&mut self, w: WrenchStamped, now: Instant) -> Vec<Action> {
        let t_ns = self.stage.time_ns();
        if !matches!(self.phase, Phase::Waiting { wrench: None }) {
            return Vec::new();
        }
        if !(w.header.stamp.nanosec < 1_000_000_000 && w.header.stamp.as_nanos() == t_ns) {
            return vec![Action::Log(Log::warn_limited(
                "stale",
                LOG_PERIOD,
                format!(
                    "wrench stamped {} ns dropped: waiting for the one of step {} ({t_ns} ns)",
                    w.header.stamp.as_nanos(),
                    self.stage.step_index()
                ),
            ))];
        }
        if self.first() && !self.collector {
            // The first step also waits for the collector, within the same
            // time-out (the wrench does not depend on it).
            self.phase = Phase::Waiting { wrench: Some(w) };
            return Vec::new();
        }
        self.take_step(w, now)
    }

    /// A wrench that could not be read.
    pub fn on_malformed_wrench(&mut self, e: impl std::fmt::Display) -> Vec<Action> {
        vec![Action::Log(Log::warn_limited(
            "reject",
            LOG_PERIOD,
            format!("malformed wrench on {} rejected: {e}", self.wrench_topic),
        ))]
    }

    /// The collector's start signal arrived at `now`.
    pub fn on_collector(&mut self, now: Instant) -> Vec<Action> {
        if self.collector {
            return Vec::new();
        }
        self.collector = true;
        let mut out = vec![Action::Log(Log::info(format!(
            "lockstep: the collector is receiving after {:.2} s",
            now.saturating_duration_since(self.started).as_secs_f64()
        )))];
        if let Phase::Waiting { wrench: Some(w) } = &self.phase {
            let w = w.clone();
            self.phase = Phase::Waiting { wrench: None };
            out.extend(self.take_step(w, now));
        }
        out
    }

    fn take_step(&mut self, w: WrenchStamped, now: Instant) -> Vec<Action> {
        let mut out = Vec::new();
        let wrench = match check_wrench(&self.stage, &w) {
            Ok(()) => {
                self.last_good = Some(w.clone());
                w
            }
            Err(e) => {
                out.push(Action::Log(Log::warn_limited(
                    "reject",
                    LOG_PERIOD,
                    format!(
                        "wrench of step {} rejected: {e}; holding the last good one",
                        self.stage.step_index()
                    ),
                )));
                let stamp = w.header.stamp;
                self.last_good
                    .clone()
                    .unwrap_or_else(|| self.stage.resting_wrench(stamp))
            }
        };
        if self.first() {
            out.push(Action::Log(Log::info(format!(
                "lockstep: first wrench after {:.2} s; flying",
                now.saturating_duration_since(self.started).as_secs_f64()
            ))));
        }
        match self.stage.step(&wrench).map(|o| o.cloned()) {
            Ok(None) => {
                out.extend(self.publish_step());
                self.deadline = now + secs(self.p.step_timeout_s);
            }
            Ok(Some(o)) => {
                out.push(Action::Log(Log::info(outcome_line(&o, &self.stage))));
                // The final state, as the embedded runner records it.
                out.push(Action::Loop {
                    clock: self.stage.step_index().is_multiple_of(self.clock_every),
                });
                out.push(Action::State(self.stage.status()));
                out.push(Action::Tf);
                self.phase = Phase::Lingering;
                self.deadline = now + secs(self.p.end_linger_s);
            }
            Err(e) => {
                // Unreachable: the wrench was checked and the flight had not ended.
                out.push(Action::Log(Log {
                    level: super::Level::Error,
                    text: format!("plant step refused: {e}"),
                    limit: None,
                }));
                self.deadline = now + secs(self.p.step_timeout_s);
            }
        }
        out
    }

    /// The answer to `~/reset` and `~/pause`: refused in lockstep.
    pub fn refuse(service: &str) -> Reply {
        Reply {
            success: false,
            message: format!(
                "refused: the plant runs in lockstep ({service} is a free-run service)"
            ),
        }
    }

    /// The shutdown line.
    pub fn shutdown_line(&self, signal: impl std::fmt::Display) -> String {
        format!(
            "{signal}: shutting down at step {} (t = {:.3} s) before the end of the flight",
            self.stage.step_index(),
            self.stage.time_ns() as f64 * 1e-9
        )
    }
}

fn secs(s: f64) -> Duration {
    Duration::from_secs_f64(s.max(0.0))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::runtime::test_support::{count, logs, stage, wrench};
    use crate::stage::Outcome;

    const MS: Duration = Duration::from_millis(1);

    fn lockstep(p: LockstepParams, stage: PlantStage) -> (Lockstep, Instant, Vec<Action>) {
        let t0 = Instant::now();
        let (ls, out) = Lockstep::new(stage, p, 100.0, "/fly/wrench", "/lockstep/collector", t0);
        (ls, t0, out)
    }

    #[test]
    fn it_steps_only_on_the_wrench_stamped_with_the_current_step() {
        let (mut ls, t0, first) = lockstep(LockstepParams::default(), stage());
        // Step 0: /clock, loop topics, state, /tf.
        assert_eq!(first.len(), 3);
        assert_eq!(first[0], Action::Loop { clock: true });
        assert_eq!(ls.wake_at(), t0 + Duration::from_secs(60));
        // A wrench of another step is dropped with a line, and nothing moves.
        let l = logs(&ls.on_wrench(wrench(ls.stage(), 999, 1.2), t0));
        assert!(l[0].contains("stamped 999 ns dropped"), "{l:?}");
        assert_eq!(ls.stage().step_index(), 0);
        let out = ls.on_wrench(wrench(ls.stage(), 0, 1.2), t0 + 5 * MS);
        assert!(logs(&out)[0].contains("lockstep: first wrench after 0.01 s"));
        assert_eq!(ls.stage().step_index(), 1);
        // Step 1 is published, /clock only every 10 steps (100 Hz), and the
        // next wait is the step time-out.
        assert_eq!(
            out.iter()
                .filter(|a| matches!(a, Action::Loop { clock: false }))
                .count(),
            1
        );
        assert_eq!(ls.wake_at(), t0 + 5 * MS + Duration::from_secs(5));
        let mut clocks = 0;
        let mut tfs = 0;
        for k in 1..=20 {
            let out = ls.on_wrench(wrench(ls.stage(), k * 1_000_000, 1.2), t0);
            assert_eq!(count(&out, |a| matches!(a, Action::State(_))), 1);
            clocks += count(&out, |a| *a == Action::Loop { clock: true });
            tfs += count(&out, |a| *a == Action::Tf);
        }
        assert_eq!(ls.stage().step_index(), 21);
        assert_eq!((clocks, tfs), (2, 2));
    }

    #[test]
    fn a_refused_wrench_of_the_step_is_replaced_by_the_last_good_one() {
        let (mut ls, t0, _) = lockstep(LockstepParams::default(), stage());
        // The first is NaN: replaced by the resting wrench, the fly stays down.
        let mut nan = wrench(ls.stage(), 0, 1.2);
        nan.wrench.torque.z = f64::NAN;
        let out = ls.on_wrench(nan, t0);
        assert!(logs(&out)[0].contains("torque is not finite"));
        assert_eq!(ls.stage().step_index(), 1);
        assert_eq!(
            ls.stage().state().position_ned_m,
            ls.stage().scenario().start_ned()
        );
        // A good lift, then a NaN: the lift is held and the fly climbs on.
        ls.on_wrench(wrench(ls.stage(), 1_000_000, 1.5), t0);
        let z1 = ls.stage().state().position_ned_m.z;
        let mut nan = wrench(ls.stage(), 2_000_000, 1.5);
        nan.wrench.force.x = f64::INFINITY;
        let l = logs(&ls.on_wrench(nan, t0));
        assert!(l[0].contains("holding the last good one"), "{l:?}");
        assert_eq!(ls.stage().step_index(), 3);
        assert!(
            ls.stage().state().position_ned_m.z < z1,
            "climbing (NED z down)"
        );
    }

    #[test]
    fn time_outs_name_the_wrench_and_the_parameter() {
        let p = LockstepParams {
            start_timeout_s: 2.0,
            step_timeout_s: 0.5,
            ..Default::default()
        };
        let (mut ls, t0, _) = lockstep(p, stage());
        assert!(ls.on_wake(t0 + 1999 * MS).unwrap().is_empty());
        let e = ls.on_wake(t0 + 2000 * MS).unwrap_err();
        assert!(
            e.contains("/fly/wrench stamped 0 ns (step 0) within 2 s (lockstep.start_timeout_s)"),
            "{e}"
        );
        ls.on_wrench(wrench(ls.stage(), 0, 1.0), t0 + 100 * MS);
        let e = ls.on_wake(t0 + 600 * MS).unwrap_err();
        assert!(
            e.contains("stamped 1000000 ns (step 1) within 0.5 s (lockstep.step_timeout_s)"),
            "{e}"
        );
    }

    #[test]
    fn with_wait_for_collector_the_first_step_waits_for_it_either_way_round() {
        let p = LockstepParams {
            wait_for_collector: true,
            start_timeout_s: 1.0,
            ..Default::default()
        };
        // Wrench first: held until the collector says it receives.
        let (mut ls, t0, _) = lockstep(p, stage());
        assert!(ls.on_wrench(wrench(ls.stage(), 0, 1.0), t0).is_empty());
        assert_eq!(ls.stage().step_index(), 0);
        let e = ls.on_wake(t0 + 1000 * MS).unwrap_err();
        assert!(
            e.contains("/lockstep/collector") && e.contains("wait_for_collector"),
            "{e}"
        );
        let l = logs(&ls.on_collector(t0 + 500 * MS));
        assert!(l[0].contains("the collector is receiving after 0.50 s"));
        assert!(l[1].contains("first wrench"));
        assert_eq!(ls.stage().step_index(), 1);
        // Collector first: the wrench steps at once.
        let (mut ls, t0, _) = lockstep(p, stage());
        ls.on_collector(t0);
        ls.on_wrench(wrench(ls.stage(), 0, 1.0), t0);
        assert_eq!(ls.stage().step_index(), 1);
    }

    #[test]
    fn the_end_publishes_the_final_state_lingers_and_is_done() {
        let mut s = stage();
        let mut sc = s.scenario().clone();
        sc.duration_s = 0.005;
        s = PlantStage::new(s.params().clone(), sc).unwrap();
        let p = LockstepParams {
            end_linger_s: 0.3,
            ..Default::default()
        };
        let (mut ls, t0, _) = lockstep(p, s);
        let mut last = Vec::new();
        for k in 0..5 {
            last = ls.on_wrench(wrench(ls.stage(), k * 1_000_000, 1.0), t0);
        }
        assert_eq!(ls.stage().outcome(), Some(&Outcome::NeverActivated));
        assert!(logs(&last)[0].contains("flight ended at t = 0.005 s (step 5): never_activated"));
        assert!(last
            .iter()
            .any(|a| matches!(a, Action::State(s) if s.outcome.is_some())));
        assert!(last.contains(&Action::Tf));
        // Nothing more is stepped; the linger ends the run.
        assert!(ls
            .on_wrench(wrench(ls.stage(), 5_000_000, 1.0), t0)
            .is_empty());
        assert_eq!(ls.wake_at(), t0 + 300 * MS);
        assert!(!ls.done());
        let l = logs(&ls.on_wake(t0 + 300 * MS).unwrap());
        assert!(l[0].contains("lockstep run done: 5 steps"), "{l:?}");
        assert!(ls.done());
    }

    #[test]
    fn services_are_refused_in_lockstep() {
        let r = Lockstep::refuse("reset");
        assert!(!r.success && r.message.contains("lockstep"));
    }
}
