//! The plant's runtime policy, as plain state machines that know nothing of
//! DDS: [`free_run::FreeRun`] (pacing against wall time, the wrench
//! time-out and failsafe, pause, reset, viewer decimation, the start
//! barrier) and [`lockstep::Lockstep`] (the step sequence of
//! `docs/lockstep.md`). They take events (a wrench arrived at wall time t,
//! the wake-up time came, a service call) and return [`Action`]s (publish
//! these topics, log this); the next wake-up time is theirs to say
//! (`wake_at`). The `fly_plant` node turns the actions into messages and
//! sleeps until the wake-up time; unit tests drive the machines with made-up
//! instants.

use std::time::Duration;

use haltere_msgs::stamp_guard::StampGuard;
use haltere_msgs::WrenchStamped;
use serde::{Deserialize, Serialize};

use crate::stage::{Outcome, PlantStage, PlantStatus};

pub mod free_run;
pub mod lockstep;
pub mod markers;

pub use free_run::{FreeRun, FreeRunParams, StartParams};
pub use lockstep::{Lockstep, LockstepParams};
pub use markers::arena_markers;

/// Lockstep or free-run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// Each step waits for the wrench of the previous one (`docs/lockstep.md`).
    Lockstep,
    /// Paced at `real_time_factor`, the last wrench held.
    #[default]
    FreeRun,
}

/// Severity of a [`Log`] line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    Info,
    Warn,
    Error,
}

/// A log line. With `limit`, lines of one key pass at most once per period
/// (the node counts and reports what it suppressed).
#[derive(Debug, Clone, PartialEq)]
pub struct Log {
    pub level: Level,
    pub text: String,
    pub limit: Option<(&'static str, Duration)>,
}

impl Log {
    pub fn info(text: impl Into<String>) -> Self {
        Self {
            level: Level::Info,
            text: text.into(),
            limit: None,
        }
    }
    pub fn warn(text: impl Into<String>) -> Self {
        Self {
            level: Level::Warn,
            text: text.into(),
            limit: None,
        }
    }
    /// A warning of kind `key`, at most once per `period`.
    pub fn warn_limited(key: &'static str, period: Duration, text: impl Into<String>) -> Self {
        Self {
            limit: Some((key, period)),
            ..Self::warn(text)
        }
    }
}

/// What the node is to do, in order.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// `/fly/imu/truth` and `/fly/odom` of the stage's current state,
    /// after `/clock` when `clock`.
    Loop {
        clock: bool,
    },
    /// `/fly/state` with this status.
    State(PlantStatus),
    /// `/tf` of the current state.
    Tf,
    /// `/arena/markers` (a reset publishes them again).
    Markers,
    Log(Log),
}

/// A service call's answer (`std_srvs` Trigger and SetBool alike).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Reply {
    pub success: bool,
    pub message: String,
}

/// Default rate limit of repeated warnings.
pub(crate) const LOG_PERIOD: Duration = Duration::from_secs(2);

/// The whole number of exchange steps of `period_ns` nearest to one period
/// of `rate_hz`, at least 1.
pub fn steps_per_period(rate_hz: f64, period_ns: i64) -> u64 {
    ((1e9 / rate_hz / period_ns as f64).round() as u64).max(1)
}

/// What a wrench message is worth: `Ok` when usable (a valid stamp, and
/// what `PlantStage::check_wrench` takes: finite, not absurd).
pub fn check_wrench(stage: &PlantStage, w: &WrenchStamped) -> Result<(), String> {
    if w.header.stamp.nanosec >= 1_000_000_000 {
        return Err(format!(
            "header.stamp.nanosec = {} is not below 10^9",
            w.header.stamp.nanosec
        ));
    }
    stage.check_wrench(w).map_err(|e| e.to_string())
}

/// The free-run time rules of a wrench stamp: not later than the plant's
/// own time `now_ns` (a wrench answers an odometry the plant published; one
/// from the future is from an old run, e.g. of a controller that has not
/// seen this plant's restart yet), then `haltere_msgs::stamp_guard` (no
/// repeat, no step back, a jump past 1 s only once 5 wrenches confirm it).
pub fn check_wrench_stamp(
    guard: &mut StampGuard,
    w: &WrenchStamped,
    now_ns: i64,
) -> Result<(), String> {
    let t = w.header.stamp.as_nanos();
    if t > now_ns {
        return Err(format!(
            "header.stamp {t} ns is later than the plant's time ({now_ns} ns)"
        ));
    }
    guard
        .check(t)
        .map(|_| ())
        .map_err(|e| format!("header.stamp: {e}"))
}

/// The log line of a flight's end.
pub fn outcome_line(o: &Outcome, stage: &PlantStage) -> String {
    let detail = o.detail();
    format!(
        "flight ended at t = {:.3} s (step {}): {}{}",
        stage.time_ns() as f64 * 1e-9,
        stage.step_index(),
        o.label(),
        if detail.is_empty() {
            String::new()
        } else {
            format!(" ({detail})")
        }
    )
}

#[cfg(test)]
pub(crate) mod test_support {
    use behaviour::Scenario;
    use haltere_msgs::{Header, Time, Vector3, Wrench, WrenchStamped};

    use super::Action;
    use crate::stage::{PlantStage, PlantStageParams};

    pub fn stage() -> PlantStage {
        PlantStage::new(PlantStageParams::default(), Scenario::empty_default()).unwrap()
    }

    /// A body-FLU wrench stamped `t_ns`: `lift` times the weight upward.
    pub fn wrench(stage: &PlantStage, t_ns: i64, lift: f64) -> WrenchStamped {
        WrenchStamped {
            header: Header::new(Time::from_nanos(t_ns).unwrap(), "base_link"),
            wrench: Wrench {
                force: Vector3 {
                    x: 0.0,
                    y: 0.0,
                    z: lift * stage.weight_n(),
                },
                torque: Vector3::default(),
            },
        }
    }

    pub fn logs(actions: &[Action]) -> Vec<String> {
        actions
            .iter()
            .filter_map(|a| match a {
                Action::Log(l) => Some(l.text.clone()),
                _ => None,
            })
            .collect()
    }

    pub fn count(actions: &[Action], f: impl Fn(&Action) -> bool) -> usize {
        actions.iter().filter(|a| f(a)).count()
    }
}
