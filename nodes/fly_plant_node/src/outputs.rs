//! The plant's publishers, and the runtime's [`Action`]s carried out on them.

use std::collections::HashMap;
use std::time::Duration;

use fly_plant::runtime::{arena_markers, Action, Level, Log};
use fly_plant::stage::{PlantStage, PlantStatus};
use haltere_msgs::topics;
use haltere_msgs::{
    Clock, DiagnosticStatus, Imu, MarkerArray, Odometry, TFMessage, Time, TransformStamped,
};
use haltere_ros::log::publish_logged;
use haltere_ros::{Logger, RateLimited};
use ros2_client::Publisher;

/// The plant's publishers.
pub struct Outputs {
    pub clock: Publisher<Clock>,
    pub imu: Publisher<Imu>,
    pub odom: Publisher<Odometry>,
    pub state: Publisher<DiagnosticStatus>,
    pub tf: Publisher<TFMessage>,
    pub markers: Publisher<MarkerArray>,
    pub log: RateLimited,
    /// `DiagnosticStatus.name` of `/fly/state`.
    pub name: String,
    /// The rate limits of the runtime's log lines, by key.
    pub limits: HashMap<&'static str, RateLimited>,
}

impl Outputs {
    /// Carries out `actions` in order, the messages made from `stage`.
    pub async fn apply(&mut self, stage: &PlantStage, actions: Vec<Action>, log: &Logger) {
        for a in actions {
            match a {
                Action::Loop { clock } => self.loop_topics(stage, clock, log).await,
                Action::State(s) => self.state(&s, log).await,
                Action::Tf => self.tf(stage, log).await,
                Action::Markers => self.markers(stage, log).await,
                Action::Log(l) => self.log_line(l, log),
            }
        }
    }

    fn log_line(&mut self, l: Log, log: &Logger) {
        let text = match l.limit {
            None => l.text,
            Some((key, period)) => {
                let limit = self
                    .limits
                    .entry(key)
                    .or_insert_with(|| RateLimited::new(period));
                match limit.allow() {
                    Some(n) => format!("{} ({n} more suppressed)", l.text),
                    None => return,
                }
            }
        };
        match l.level {
            Level::Info => log.info(text),
            Level::Warn => log.warn(text),
            Level::Error => log.error(text),
        }
    }

    /// `/clock` (when `clock`), `/fly/imu/truth` and `/fly/odom` of the current state.
    async fn loop_topics(&mut self, stage: &PlantStage, clock: bool, log: &Logger) {
        if clock {
            let m = Clock {
                clock: Time::from_nanos(stage.time_ns()).unwrap_or_default(),
            };
            publish_logged(&self.clock, m, &mut self.log, log, topics::CLOCK.name).await;
        }
        publish_logged(
            &self.imu,
            stage.imu(),
            &mut self.log,
            log,
            topics::FLY_IMU_TRUTH.name,
        )
        .await;
        let odom = stage.odometry();
        publish_logged(&self.odom, odom, &mut self.log, log, topics::FLY_ODOM.name).await;
    }

    async fn state(&mut self, status: &PlantStatus, log: &Logger) {
        let m = status.to_diagnostic(&self.name);
        publish_logged(&self.state, m, &mut self.log, log, topics::FLY_STATE.name).await;
    }

    async fn tf(&mut self, stage: &PlantStage, log: &Logger) {
        let s = stage.state();
        let p = stage.params();
        let t = TransformStamped::world_to_body_from_ned(
            Time::from_nanos(stage.time_ns()).unwrap_or_default(),
            p.world_frame.as_str(),
            p.body_frame.as_str(),
            &s.position_ned_m,
            &s.attitude,
        );
        publish_logged(
            &self.tf,
            TFMessage::single(t),
            &mut self.log,
            log,
            topics::TF.name,
        )
        .await;
    }

    async fn markers(&mut self, stage: &PlantStage, log: &Logger) {
        let m = arena_markers(stage.scenario(), &stage.params().world_frame);
        publish_logged(
            &self.markers,
            m,
            &mut self.log,
            log,
            topics::ARENA_MARKERS.name,
        )
        .await;
    }
}

/// A fresh publish-error limiter.
pub fn publish_limit() -> RateLimited {
    RateLimited::new(Duration::from_secs(2))
}

impl Outputs {
    /// `/arena/markers` now (at start-up).
    pub async fn markers_now(&mut self, stage: &PlantStage, log: &Logger) {
        self.apply(stage, vec![Action::Markers], log).await;
    }
}
