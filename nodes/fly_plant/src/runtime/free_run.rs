//! Free-run: the plant paced against wall time (`docs/lockstep.md`, Free-run).
//!
//! * **Pace.** Exchange step k is due at `anchor + (k − k_anchor) · period
//!   / real_time_factor` of wall time. A tick more than 100 ms late logs it
//!   and re-anchors the pace at now: the plant does not race to catch up.
//! * **Wrench.** The latest accepted wrench is held, whatever its stamp. A
//!   wrench is accepted when [`check_wrench`] and [`check_wrench_stamp`]
//!   take it; a refused one is logged (rate-limited) and does not hold off
//!   the failsafe.
//! * **Failsafe.** After `wrench_timeout_s` of wall time without an
//!   accepted wrench the plant applies [`PlantStage::failsafe_wrench`] and
//!   says `failsafe: true` on `/fly/state`; the next accepted wrench ends it.
//! * **Viewers.** `/fly/state` and `/tf` at `viewer_rate_hz` of wall time and
//!   on every change of phase, outcome or failsafe; while paused or ended
//!   they go on at that rate with time standing still.
//! * **Pause, reset.** A pause holds time (no step, no `/clock`); the pace
//!   and the wrench time-out restart at the release. A reset restarts the
//!   scenario at t = 0, forgets the wrench and its time base, and publishes
//!   the markers again.
//! * **Start barrier** (`start.barrier`). The clock waits at t = 0 until the
//!   graph is up: the first accepted wrench has arrived and, with
//!   `start.wait_for_decoder`, the rate decoder has said it is ready. Until
//!   the first wrench, the state of t = 0 is published again every
//!   `start.republish_s`, so that a controller that matched after the first
//!   one still gets an odometry to answer. After `start.timeout_s` the
//!   clock starts anyway, with a warning naming what was missing.

use std::time::{Duration, Instant};

use haltere_msgs::stamp_guard::StampGuard;
use haltere_msgs::{Time, WrenchStamped};
use serde::{Deserialize, Serialize};

use super::{check_wrench, check_wrench_stamp, outcome_line, Action, Log, Reply, LOG_PERIOD};
use crate::stage::{PlantStage, PlantStatus};

/// The start barrier of free-run [`start.*`] (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StartParams {
    /// Hold the clock at t = 0 until the graph is up.
    pub barrier: bool,
    /// Also wait for the rate decoder's "ready" (a `LockstepProgress`
    /// stamped 0 with `inputs = outputs = 0` on `/lockstep/rate_decoding`).
    pub wait_for_decoder: bool,
    /// Longest wait, s of wall time; then the clock starts anyway (logged).
    pub timeout_s: f64,
    /// Until the first wrench, the state of t = 0 again every this many s.
    pub republish_s: f64,
}

impl Default for StartParams {
    fn default() -> Self {
        Self {
            barrier: false,
            wait_for_decoder: true,
            timeout_s: 10.0,
            republish_s: 0.1,
        }
    }
}

/// What free-run is paced by (the node's settable parameters and its start
/// barrier).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FreeRunParams {
    /// Sim seconds per wall second.
    pub real_time_factor: f64,
    /// `/fly/state` and `/tf`, Hz of wall time.
    pub viewer_rate_hz: f64,
    /// The failsafe after this long without an accepted wrench, s of wall time.
    pub wrench_timeout_s: f64,
    pub start: StartParams,
}

impl Default for FreeRunParams {
    fn default() -> Self {
        Self {
            real_time_factor: 1.0,
            viewer_rate_hz: 100.0,
            wrench_timeout_s: 0.5,
            start: StartParams::default(),
        }
    }
}

/// The barrier's progress.
#[derive(Debug, Clone, Copy)]
struct Start {
    since: Instant,
    wrench: bool,
    decoder: bool,
    next_republish: Instant,
}

/// The free-run plant (see the module docs).
#[derive(Debug)]
pub struct FreeRun {
    stage: PlantStage,
    p: FreeRunParams,
    wrench_topic: String,
    /// Step `ticks` is due at `anchor.0 + (ticks − anchor.1) · dt_wall`.
    anchor: (Instant, u64),
    ticks: u64,
    paused: bool,
    last_wrench: Option<(WrenchStamped, Instant)>,
    guard: StampGuard,
    /// Start of the current wrench time-out when no wrench came yet.
    since: Instant,
    received: u64,
    last_view: Instant,
    last_status: PlantStatus,
    start: Option<Start>,
    decoder_ready: bool,
}

impl FreeRun {
    /// The plant at `now`; the actions publish its first state.
    /// `wrench_topic` names the wrench in log lines.
    pub fn new(
        stage: PlantStage,
        p: FreeRunParams,
        wrench_topic: impl Into<String>,
        now: Instant,
    ) -> (Self, Vec<Action>) {
        let last_status = stage.status();
        let mut s = Self {
            stage,
            p,
            wrench_topic: wrench_topic.into(),
            anchor: (now, 0),
            ticks: 0,
            paused: false,
            last_wrench: None,
            guard: StampGuard::default(),
            since: now,
            received: 0,
            last_view: now,
            last_status,
            start: None,
            decoder_ready: false,
        };
        s.arm_start(now);
        let mut out = vec![
            Action::Loop { clock: true },
            Action::State(s.last_status.clone()),
            Action::Tf,
        ];
        if s.start.is_some() {
            out.push(Action::Log(Log::info(format!(
                "start barrier: the clock holds at t = 0 until the first {}{} (start.timeout_s {} s)",
                s.wrench_topic,
                if p.start.wait_for_decoder {
                    " and the decoder's ready"
                } else {
                    ""
                },
                p.start.timeout_s
            ))));
        }
        (s, out)
    }

    pub fn stage(&self) -> &PlantStage {
        &self.stage
    }
    pub fn params(&self) -> &FreeRunParams {
        &self.p
    }
    /// Wrenches accepted so far.
    pub fn received(&self) -> u64 {
        self.received
    }
    pub fn paused(&self) -> bool {
        self.paused
    }
    /// Whether the start barrier still holds the clock.
    pub fn starting(&self) -> bool {
        self.start.is_some()
    }

    fn arm_start(&mut self, now: Instant) {
        self.start = self.p.start.barrier.then_some(Start {
            since: now,
            wrench: false,
            decoder: self.decoder_ready,
            next_republish: now + secs(self.p.start.republish_s),
        });
    }

    fn dt_wall(&self) -> Duration {
        secs(self.stage.params().exchange_period_ns() as f64 * 1e-9 / self.p.real_time_factor)
    }
    fn viewer_period(&self) -> Duration {
        secs(1.0 / self.p.viewer_rate_hz)
    }
    fn next_step_due(&self) -> Instant {
        self.anchor.0
            + self
                .dt_wall()
                .mul_f64((self.ticks + 1 - self.anchor.1) as f64)
    }

    /// When the node should call [`FreeRun::on_wake`] next.
    pub fn wake_at(&self) -> Instant {
        if let Some(s) = &self.start {
            let deadline = s.since + secs(self.p.start.timeout_s);
            return if s.wrench {
                deadline
            } else {
                deadline.min(s.next_republish)
            };
        }
        if self.paused || self.stage.outcome().is_some() {
            return self.last_view + self.viewer_period();
        }
        self.next_step_due()
    }

    /// The wake-up time came (early calls do nothing).
    pub fn on_wake(&mut self, now: Instant) -> Vec<Action> {
        let mut out = Vec::new();
        if let Some(s) = self.start.as_mut() {
            if now >= s.since + secs(self.p.start.timeout_s) {
                let missing: Vec<String> = [
                    (!s.wrench).then(|| format!("no {}", self.wrench_topic)),
                    (self.p.start.wait_for_decoder && !s.decoder)
                        .then(|| "no ready from the decoder".to_owned()),
                ]
                .into_iter()
                .flatten()
                .collect();
                out.push(Action::Log(Log::warn(format!(
                    "start barrier: {} within {} s (start.timeout_s); the clock starts anyway",
                    missing.join(" and "),
                    self.p.start.timeout_s
                ))));
                self.open(now);
            } else if !s.wrench && now >= s.next_republish {
                s.next_republish = now + secs(self.p.start.republish_s);
                out.push(Action::Loop { clock: true });
            }
            return out;
        }
        if self.paused || self.stage.outcome().is_some() {
            if now >= self.last_view + self.viewer_period() {
                // Time stands still: keep viewers and collectors informed.
                self.last_view = now;
                self.last_status = self.stage.status();
                out.push(Action::State(self.last_status.clone()));
                out.push(Action::Tf);
            }
            return out;
        }
        let next = self.next_step_due();
        if now < next {
            return out;
        }
        self.ticks += 1;
        if now > next + Duration::from_millis(100) {
            out.push(Action::Log(Log::warn_limited(
                "lag",
                Duration::from_secs(5),
                format!(
                    "{:.0} ms behind real_time_factor {}: the pace restarts from now",
                    (now - next).as_secs_f64() * 1e3,
                    self.p.real_time_factor
                ),
            )));
            self.anchor = (now, self.ticks);
        }
        let quiet = now
            .saturating_duration_since(self.last_wrench.as_ref().map_or(self.since, |(_, t)| *t));
        let failsafe = quiet.as_secs_f64() > self.p.wrench_timeout_s;
        if failsafe != self.last_status.failsafe {
            out.push(Action::Log(if failsafe {
                Log::warn(format!(
                    "no {} for {:.2} s (> wrench_timeout_s): failsafe, {}",
                    self.wrench_topic,
                    quiet.as_secs_f64(),
                    crate::stage::FAILSAFE_WHAT
                ))
            } else {
                Log::info(format!("{} again: failsafe off", self.wrench_topic))
            }));
        }
        self.stage.set_failsafe(failsafe);
        let stamp = Time::from_nanos(self.stage.time_ns()).unwrap_or_default();
        let wrench = match (&self.last_wrench, failsafe) {
            (Some((w, _)), false) => w.clone(),
            _ => self.stage.failsafe_wrench(stamp),
        };
        if let Ok(Some(o)) = self.stage.step(&wrench).map(|o| o.cloned()) {
            out.push(Action::Log(Log::info(outcome_line(&o, &self.stage))));
        }
        out.push(Action::Loop { clock: true });
        let status = self.stage.status();
        let changed = status.phase != self.last_status.phase
            || status.outcome != self.last_status.outcome
            || status.failsafe != self.last_status.failsafe;
        if changed || now.saturating_duration_since(self.last_view) >= self.viewer_period() {
            self.last_view = now;
            out.push(Action::State(status.clone()));
            out.push(Action::Tf);
        }
        self.last_status = status;
        out
    }

    /// Opens the start barrier at `now`: the clock runs from t = 0.
    fn open(&mut self, now: Instant) {
        self.start = None;
        self.anchor = (now, self.ticks);
        self.since = now;
        self.last_view = now;
        if let Some((_, t)) = self.last_wrench.as_mut() {
            *t = now;
        }
    }

    /// Opens the barrier when everything it waits for is there.
    fn maybe_open(&mut self, now: Instant, out: &mut Vec<Action>) {
        let Some(s) = self.start else { return };
        if s.wrench && (s.decoder || !self.p.start.wait_for_decoder) {
            out.push(Action::Log(Log::info(format!(
                "start barrier: the graph is up after {:.2} s (first {}{}); the clock runs",
                now.saturating_duration_since(s.since).as_secs_f64(),
                self.wrench_topic,
                if self.p.start.wait_for_decoder {
                    ", decoder ready"
                } else {
                    ""
                }
            ))));
            self.open(now);
        }
    }

    /// A wrench arrived at `now`.
    pub fn on_wrench(&mut self, w: WrenchStamped, now: Instant) -> Vec<Action> {
        let mut out = Vec::new();
        match check_wrench(&self.stage, &w)
            .and_then(|()| check_wrench_stamp(&mut self.guard, &w, self.stage.time_ns()))
        {
            Ok(()) => {
                self.received += 1;
                self.last_wrench = Some((w, now));
                if let Some(s) = self.start.as_mut() {
                    s.wrench = true;
                }
                self.maybe_open(now, &mut out);
            }
            Err(e) => out.push(Action::Log(Log::warn_limited(
                "reject",
                LOG_PERIOD,
                format!(
                    "wrench on {} rejected: {e}; keeping the last good one",
                    self.wrench_topic
                ),
            ))),
        }
        out
    }

    /// A wrench that could not be read.
    pub fn on_malformed_wrench(&mut self, e: impl std::fmt::Display) -> Vec<Action> {
        vec![Action::Log(Log::warn_limited(
            "reject",
            LOG_PERIOD,
            format!("malformed wrench on {} rejected: {e}", self.wrench_topic),
        ))]
    }

    /// The rate decoder said it is ready (calibrated and subscribed).
    pub fn on_decoder_ready(&mut self, now: Instant) -> Vec<Action> {
        let mut out = Vec::new();
        self.decoder_ready = true;
        if let Some(s) = self.start.as_mut() {
            s.decoder = true;
        }
        self.maybe_open(now, &mut out);
        out
    }

    /// New settable parameters (`real_time_factor`, `viewer_rate_hz`,
    /// `wrench_timeout_s`) at `now`: the pace restarts from now.
    pub fn set_params(
        &mut self,
        real_time_factor: f64,
        viewer_rate_hz: f64,
        wrench_timeout_s: f64,
        now: Instant,
    ) -> Vec<Action> {
        self.p.real_time_factor = real_time_factor;
        self.p.viewer_rate_hz = viewer_rate_hz;
        self.p.wrench_timeout_s = wrench_timeout_s;
        self.anchor = (now, self.ticks);
        vec![Action::Log(Log::info(format!(
            "parameters changed: real_time_factor {real_time_factor}, viewer_rate_hz {viewer_rate_hz}, \
             wrench_timeout_s {wrench_timeout_s}"
        )))]
    }

    /// `~/reset` at `now`: the scenario again from t = 0.
    pub fn on_reset(&mut self, now: Instant) -> (Reply, Vec<Action>) {
        self.stage.reset();
        self.ticks = 0;
        self.anchor = (now, 0);
        self.last_wrench = None;
        self.guard.reset();
        self.since = now;
        self.last_view = now;
        self.last_status = self.stage.status();
        self.arm_start(now);
        let out = vec![
            Action::Markers,
            Action::Loop { clock: true },
            Action::State(self.last_status.clone()),
            Action::Tf,
            Action::Log(Log::info("reset: the scenario restarts at t = 0")),
        ];
        let reply = Reply {
            success: true,
            message: "the scenario restarted at t = 0".into(),
        };
        (reply, out)
    }

    /// `~/pause` (true holds time, false releases it) at `now`.
    pub fn on_pause(&mut self, on: bool, now: Instant) -> (Reply, Vec<Action>) {
        if self.paused && !on {
            // Time stood still: so did the wrench time-out.
            self.anchor = (now, self.ticks);
            self.since = now;
            if let Some((_, t)) = self.last_wrench.as_mut() {
                *t = now;
            }
        }
        self.paused = on;
        let what = if on {
            "paused: time holds"
        } else {
            "running again"
        };
        let reply = Reply {
            success: true,
            message: what.into(),
        };
        (reply, vec![Action::Log(Log::info(what))])
    }

    /// The shutdown line.
    pub fn shutdown_line(&self, signal: impl std::fmt::Display) -> String {
        format!(
            "{signal}: shutting down at t = {:.3} s after {} wrenches",
            self.stage.time_ns() as f64 * 1e-9,
            self.received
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
    use crate::stage::Phase;

    const MS: Duration = Duration::from_millis(1);

    fn free_run(p: FreeRunParams) -> (FreeRun, Instant) {
        let t0 = Instant::now();
        let (fr, first) = FreeRun::new(stage(), p, "/fly/wrench", t0);
        assert_eq!(
            first,
            vec![
                Action::Loop { clock: true },
                Action::State(fr.stage().status()),
                Action::Tf
            ]
        );
        (fr, t0)
    }

    /// Wakes the machine at each of its wake-up times up to `until`;
    /// returns every action.
    fn run_until(fr: &mut FreeRun, until: Instant) -> Vec<Action> {
        let mut out = Vec::new();
        while fr.wake_at() <= until {
            let t = fr.wake_at();
            out.extend(fr.on_wake(t));
        }
        out
    }

    fn failsafe_logs(out: &[Action]) -> Vec<String> {
        logs(out)
            .into_iter()
            .filter(|l| l.contains("failsafe"))
            .collect()
    }

    #[test]
    fn steps_are_paced_at_the_real_time_factor_and_an_early_wake_does_nothing() {
        let (mut fr, t0) = free_run(FreeRunParams::default());
        // 1 ms exchange period at real_time_factor 1.
        assert_eq!(fr.wake_at(), t0 + MS);
        assert!(fr.on_wake(t0 + MS / 2).is_empty());
        assert_eq!(fr.stage().time_ns(), 0);
        let out = fr.on_wake(t0 + MS);
        assert_eq!(fr.stage().time_ns(), 1_000_000);
        assert_eq!(out[0], Action::Loop { clock: true });
        // 100 steps in 100 ms of wall time, /fly/state at 100 Hz of wall time.
        let out = run_until(&mut fr, t0 + 101 * MS);
        assert_eq!(fr.stage().time_ns(), 101_000_000);
        assert_eq!(count(&out, |a| matches!(a, Action::Loop { .. })), 100);
        assert_eq!(count(&out, |a| matches!(a, Action::State(_))), 10);
        assert_eq!(count(&out, |a| *a == Action::Tf), 10);
        // Twice as fast: the next step is due after half a period.
        let now = fr.wake_at() - MS;
        fr.set_params(2.0, 100.0, 0.5, now);
        assert_eq!(fr.wake_at(), now + MS / 2);
    }

    #[test]
    fn the_failsafe_comes_after_the_time_out_and_goes_with_the_next_wrench() {
        let (mut fr, t0) = free_run(FreeRunParams::default());
        let lift = wrench(fr.stage(), 0, 1.2);
        assert!(fr.on_wrench(lift, t0).is_empty());
        // Up to 0.5 s after that wrench (wrench_timeout_s): no failsafe.
        let out = run_until(&mut fr, t0 + 500 * MS);
        assert!(failsafe_logs(&out).is_empty(), "{out:?}");
        assert!(!fr.stage().status().failsafe);
        assert_eq!(fr.stage().status().phase, Phase::Flying);
        // The first step after it: failsafe, said at once on /fly/state.
        let out = run_until(&mut fr, t0 + 501 * MS);
        let f = failsafe_logs(&out);
        assert_eq!(f.len(), 1);
        assert!(
            f[0].contains("no /fly/wrench for 0.50 s")
                && f[0].contains(crate::stage::FAILSAFE_WHAT)
        );
        assert!(fr.stage().status().failsafe);
        assert!(out
            .iter()
            .any(|a| matches!(a, Action::State(s) if s.failsafe)));
        // It holds while no wrench comes.
        let out = run_until(&mut fr, t0 + 900 * MS);
        assert!(failsafe_logs(&out).is_empty());
        assert!(fr.stage().status().failsafe);
        // A wrench answering the current odometry ends it at the next step.
        let now = t0 + 900 * MS;
        let w = wrench(fr.stage(), fr.stage().time_ns(), 1.0);
        assert!(fr.on_wrench(w, now).is_empty());
        let out = run_until(&mut fr, now + MS);
        assert_eq!(failsafe_logs(&out), vec!["/fly/wrench again: failsafe off"]);
        assert!(out
            .iter()
            .any(|a| matches!(a, Action::State(s) if !s.failsafe)));
        assert_eq!(fr.received(), 2);
    }

    #[test]
    fn with_no_wrench_at_all_the_failsafe_counts_from_the_start() {
        let (mut fr, t0) = free_run(FreeRunParams {
            wrench_timeout_s: 0.2,
            ..Default::default()
        });
        run_until(&mut fr, t0 + 200 * MS);
        assert!(!fr.stage().status().failsafe);
        run_until(&mut fr, t0 + 201 * MS);
        assert!(fr.stage().status().failsafe);
        // On the ground the failsafe holds the fly where it stands.
        assert_eq!(fr.stage().status().phase, Phase::Grounded);
    }

    #[test]
    fn a_refused_wrench_is_logged_kept_out_and_does_not_hold_off_the_failsafe() {
        let (mut fr, t0) = free_run(FreeRunParams::default());
        let good = wrench(fr.stage(), 0, 1.2);
        fr.on_wrench(good, t0);
        run_until(&mut fr, t0 + 300 * MS);
        let t = fr.stage().time_ns();
        let mut nan = wrench(fr.stage(), t, 1.0);
        nan.wrench.torque.x = f64::NAN;
        let out = fr.on_wrench(nan, t0 + 300 * MS);
        let l = logs(&out);
        assert_eq!(l.len(), 1);
        assert!(
            l[0].contains("torque is not finite") && l[0].contains("keeping the last good one")
        );
        assert!(matches!(
            &out[0],
            Action::Log(Log {
                limit: Some(("reject", _)),
                ..
            })
        ));
        // One from the future (an old run's controller) and a nanosec ≥ 1e9.
        let future = wrench(fr.stage(), t + 5_000_000, 1.0);
        assert!(
            logs(&fr.on_wrench(future, t0 + 300 * MS))[0].contains("later than the plant's time")
        );
        let mut bad = wrench(fr.stage(), t, 1.0);
        bad.header.stamp.nanosec = 1_000_000_000;
        assert!(logs(&fr.on_wrench(bad, t0 + 300 * MS))[0].contains("not below 10^9"));
        assert_eq!(fr.received(), 1);
        // The failsafe comes 0.5 s after the good one all the same.
        run_until(&mut fr, t0 + 500 * MS);
        assert!(!fr.stage().status().failsafe);
        run_until(&mut fr, t0 + 501 * MS);
        assert!(fr.stage().status().failsafe);
    }

    #[test]
    fn a_late_wrench_with_an_old_stamp_is_refused_and_a_late_tick_restarts_the_pace() {
        let (mut fr, t0) = free_run(FreeRunParams::default());
        run_until(&mut fr, t0 + 20 * MS);
        let w = wrench(fr.stage(), 20_000_000, 1.2);
        assert!(fr.on_wrench(w, t0 + 20 * MS).is_empty());
        // A wrench answering an older odometry, arriving after it: a step back.
        let old = wrench(fr.stage(), 10_000_000, 1.2);
        let l = logs(&fr.on_wrench(old, t0 + 21 * MS));
        assert_eq!(l.len(), 1);
        assert!(l[0].contains("header.stamp"), "{l:?}");
        assert_eq!(fr.received(), 1);
        // A tick 300 ms late (the machine was starved): one step, a warning,
        // and the pace restarts from now instead of racing 300 steps.
        let due = fr.wake_at();
        let late = due + 300 * MS;
        let out = fr.on_wake(late);
        let l = logs(&out);
        assert_eq!(l.len(), 1);
        assert!(l[0].contains("300 ms behind real_time_factor 1"), "{l:?}");
        assert_eq!(fr.stage().time_ns(), 21_000_000);
        assert_eq!(fr.wake_at(), late + MS);
    }

    #[test]
    fn pause_holds_time_and_the_time_out_and_resume_restarts_both_from_now() {
        let (mut fr, t0) = free_run(FreeRunParams::default());
        fr.on_wrench(wrench(fr.stage(), 0, 1.2), t0);
        run_until(&mut fr, t0 + 100 * MS);
        let t_paused = fr.stage().time_ns();
        let (r, _) = fr.on_pause(true, t0 + 100 * MS);
        assert!(r.success && r.message.contains("paused"));
        assert!(fr.paused());
        // 2 s paused: no step, but /fly/state and /tf at the viewer rate.
        let out = run_until(&mut fr, t0 + 2100 * MS);
        assert_eq!(fr.stage().time_ns(), t_paused);
        assert_eq!(count(&out, |a| matches!(a, Action::Loop { .. })), 0);
        let states = count(&out, |a| matches!(a, Action::State(_)));
        assert!(
            (199..=201).contains(&states),
            "{states} states in 2 s at 100 Hz"
        );
        assert!(!fr.stage().status().failsafe);
        // Released: stepping again from now, and the last wrench counts as
        // fresh (time stood still), so no failsafe for another 0.5 s.
        let now = t0 + 2100 * MS;
        let (r, _) = fr.on_pause(false, now);
        assert!(r.success && !fr.paused());
        assert_eq!(fr.wake_at(), now + MS);
        run_until(&mut fr, now + 500 * MS);
        assert!(!fr.stage().status().failsafe);
        assert_eq!(fr.stage().time_ns(), t_paused + 500_000_000);
        run_until(&mut fr, now + 501 * MS);
        assert!(fr.stage().status().failsafe);
    }

    #[test]
    fn reset_restarts_at_zero_with_markers_and_refuses_the_old_runs_wrenches() {
        let (mut fr, t0) = free_run(FreeRunParams::default());
        fr.on_wrench(wrench(fr.stage(), 0, 1.2), t0);
        run_until(&mut fr, t0 + 50 * MS);
        assert_eq!(fr.stage().status().phase, Phase::Flying);
        let now = t0 + 50 * MS;
        let (r, out) = fr.on_reset(now);
        assert!(r.success);
        assert_eq!(out[0], Action::Markers);
        assert!(out.contains(&Action::Loop { clock: true }));
        assert_eq!(fr.stage().time_ns(), 0);
        assert_eq!(fr.stage().status().phase, Phase::Grounded);
        assert_eq!(fr.wake_at(), now + MS);
        // The old run's controller answers an odometry of 40 ms: from the future.
        let l = logs(&fr.on_wrench(wrench(fr.stage(), 40_000_000, 1.2), now));
        assert!(l[0].contains("later than the plant's time"), "{l:?}");
        // The new run's first wrench is taken (the stamp guard was reset).
        assert!(fr.on_wrench(wrench(fr.stage(), 0, 1.2), now).is_empty());
        // The wrench time-out counts from the reset.
        run_until(&mut fr, now + 400 * MS);
        assert!(!fr.stage().status().failsafe);
    }

    #[test]
    fn an_ended_flight_keeps_publishing_its_final_state_until_a_reset() {
        let mut s = stage();
        let mut sc = s.scenario().clone();
        sc.duration_s = 0.01;
        s = PlantStage::new(s.params().clone(), sc).unwrap();
        let t0 = Instant::now();
        let (mut fr, _) = FreeRun::new(s, FreeRunParams::default(), "/fly/wrench", t0);
        let out = run_until(&mut fr, t0 + 10 * MS);
        assert!(fr.stage().outcome().is_some());
        assert!(logs(&out)
            .iter()
            .any(|l| l.contains("flight ended at t = 0.010 s")));
        let out = run_until(&mut fr, t0 + 110 * MS);
        assert_eq!(count(&out, |a| matches!(a, Action::Loop { .. })), 0);
        assert_eq!(
            count(
                &out,
                |a| matches!(a, Action::State(s) if s.outcome.is_some())
            ),
            10
        );
        fr.on_reset(t0 + 110 * MS);
        assert!(fr.stage().outcome().is_none());
    }

    fn barrier(wait_for_decoder: bool) -> FreeRunParams {
        FreeRunParams {
            start: StartParams {
                barrier: true,
                wait_for_decoder,
                timeout_s: 2.0,
                republish_s: 0.1,
            },
            ..Default::default()
        }
    }

    #[test]
    fn the_start_barrier_holds_t_0_republishing_until_wrench_and_decoder() {
        let t0 = Instant::now();
        let (mut fr, first) = FreeRun::new(stage(), barrier(true), "/fly/wrench", t0);
        assert!(logs(&first)[0].contains("start barrier"));
        assert!(fr.starting());
        // 1 s: time holds at 0, the t = 0 state again every 0.1 s, no failsafe.
        let out = run_until(&mut fr, t0 + 1000 * MS);
        assert_eq!(fr.stage().time_ns(), 0);
        assert_eq!(count(&out, |a| *a == Action::Loop { clock: true }), 10);
        assert!(!fr.stage().status().failsafe);
        // The first wrench: no more republishing, but the decoder is not ready.
        assert!(fr
            .on_wrench(wrench(fr.stage(), 0, 1.0), t0 + 1000 * MS)
            .is_empty());
        assert!(fr.starting());
        let out = run_until(&mut fr, t0 + 1500 * MS);
        assert!(out.is_empty(), "{out:?}");
        // The decoder's ready opens it: the clock runs from now.
        let now = t0 + 1500 * MS;
        let l = logs(&fr.on_decoder_ready(now));
        assert!(l[0].contains("the graph is up after 1.50 s"), "{l:?}");
        assert!(!fr.starting());
        assert_eq!(fr.wake_at(), now + MS);
        // The wrench time-out counts from the opening, not from the wrench.
        run_until(&mut fr, now + 500 * MS);
        assert!(!fr.stage().status().failsafe);
        assert_eq!(fr.stage().time_ns(), 500_000_000);
    }

    #[test]
    fn the_start_barrier_gives_up_after_its_time_out_naming_what_was_missing() {
        let t0 = Instant::now();
        let (mut fr, _) = FreeRun::new(stage(), barrier(true), "/fly/wrench", t0);
        fr.on_decoder_ready(t0 + 100 * MS);
        assert!(fr.starting());
        let out = run_until(&mut fr, t0 + 2000 * MS);
        let l = logs(&out);
        assert_eq!(l.len(), 1, "{l:?}");
        assert!(
            l[0].contains("no /fly/wrench within 2 s (start.timeout_s)"),
            "{l:?}"
        );
        assert!(!l[0].contains("decoder"));
        assert!(!fr.starting());
        run_until(&mut fr, t0 + 2010 * MS);
        assert_eq!(fr.stage().time_ns(), 10_000_000);
        // Without the decoder condition a wrench alone opens it.
        let (mut fr, _) = FreeRun::new(stage(), barrier(false), "/fly/wrench", t0);
        fr.on_wrench(wrench(fr.stage(), 0, 1.0), t0 + 300 * MS);
        assert!(!fr.starting());
    }
}
