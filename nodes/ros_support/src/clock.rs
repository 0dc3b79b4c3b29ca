//! Node time, honouring `use_sim_time`.
//!
//! ros2-client 0.12's built-in sim time subscribes `/clock` as
//! `builtin_interfaces/msg/Time`, so it never matches a real
//! `rosgraph_msgs/msg/Clock` publisher and `Node::time_now()` stays 0 under
//! `use_sim_time`. [`NodeClock`] subscribes `/clock` with the right type
//! itself (RustDDS then logs a harmless "Inconsistent topic" error, since the
//! spinner created the same topic name with the other type).
//!
//! A `/clock` that jumps backwards (the plant restarted its scenario) is
//! counted ([`NodeClock::backward_jumps`]); a node compares the count before
//! each input and resets its stage when it grew.

use std::sync::atomic::{AtomicBool, AtomicI64, AtomicU64, Ordering};
use std::sync::Arc;

use futures::StreamExt;
use haltere_msgs::{Clock, RosType, Time};
use ros2_client::{Name, Node};

/// Sentinel: no `/clock` message received yet.
const NO_CLOCK: i64 = i64::MIN;

/// Wall time or the last `/clock` value, shared by a node's tasks.
#[derive(Debug, Clone)]
pub struct NodeClock {
    use_sim_time: Arc<AtomicBool>,
    sim_nanos: Arc<AtomicI64>,
    backward_jumps: Arc<AtomicU64>,
}

impl NodeClock {
    pub fn new(use_sim_time: bool) -> Self {
        Self {
            use_sim_time: Arc::new(AtomicBool::new(use_sim_time)),
            sim_nanos: Arc::new(AtomicI64::new(NO_CLOCK)),
            backward_jumps: Arc::new(AtomicU64::new(0)),
        }
    }

    pub fn use_sim_time(&self) -> bool {
        self.use_sim_time.load(Ordering::Relaxed)
    }

    pub fn set_use_sim_time(&self, on: bool) {
        self.use_sim_time.store(on, Ordering::Relaxed);
    }

    /// Records a `/clock` sample (and a backward jump, if it is one).
    pub fn update(&self, t: Time) {
        let n = t.as_nanos();
        let before = self.sim_nanos.swap(n, Ordering::Relaxed);
        if before != NO_CLOCK && n < before {
            self.backward_jumps.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// How often `/clock` has jumped backwards since the start (a plant
    /// reset). Only counted under `use_sim_time`, which subscribes `/clock`.
    pub fn backward_jumps(&self) -> u64 {
        self.backward_jumps.load(Ordering::Relaxed)
    }

    /// Current node time: the last `/clock` under `use_sim_time` (`None`
    /// before the first one), otherwise wall time since the Unix epoch.
    pub fn now(&self) -> Option<Time> {
        if self.use_sim_time() {
            match self.sim_nanos.load(Ordering::Relaxed) {
                NO_CLOCK => None,
                n => Time::from_nanos(n),
            }
        } else {
            let d = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .unwrap_or_default();
            Time::from_nanos(d.as_nanos() as i64)
        }
    }

    /// Subscribes `/clock` (`rosgraph_msgs/msg/Clock`, best-effort keep-last
    /// 1) on `node` and returns the task that feeds this clock; spawn it.
    pub fn subscribe(
        &self,
        node: &mut Node,
    ) -> Result<impl std::future::Future<Output = ()> + Send + 'static, String> {
        let topic = node
            .create_topic(
                &Name::new("/", "clock").map_err(|e| e.to_string())?,
                Clock::message_type_name(),
                &crate::qos::clock_subscription(),
            )
            .map_err(|e| format!("create /clock topic: {e:?}"))?;
        let sub = node
            .create_subscription::<Clock>(&topic, None)
            .map_err(|e| format!("subscribe /clock: {e:?}"))?;
        let clock = self.clone();
        Ok(async move {
            let mut stream = Box::pin(sub.async_stream());
            while let Some(item) = stream.next().await {
                if let Ok((msg, _info)) = item {
                    if msg.clock.nanosec < 1_000_000_000 {
                        clock.update(msg.clock);
                    }
                }
            }
        })
    }
}

/// Tells a node when `/clock` has jumped backwards since it last asked.
#[derive(Debug, Clone)]
pub struct ClockJumps {
    clock: NodeClock,
    seen: u64,
}

impl ClockJumps {
    pub fn new(clock: &NodeClock) -> Self {
        Self {
            seen: clock.backward_jumps(),
            clock: clock.clone(),
        }
    }

    /// Whether `/clock` jumped backwards since the last call (or `new`).
    pub fn jumped(&mut self) -> bool {
        let now = self.clock.backward_jumps();
        std::mem::replace(&mut self.seen, now) != now
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sim_time_comes_from_clock_messages_only() {
        let c = NodeClock::new(true);
        assert_eq!(c.now(), None);
        c.update(Time {
            sec: 12,
            nanosec: 5,
        });
        assert_eq!(
            c.now(),
            Some(Time {
                sec: 12,
                nanosec: 5
            })
        );
        assert_eq!(c.backward_jumps(), 0);
        let mut jumps = ClockJumps::new(&c);
        c.update(Time {
            sec: 12,
            nanosec: 6,
        });
        assert!(!jumps.jumped());
        c.update(Time { sec: 0, nanosec: 0 });
        assert_eq!(c.backward_jumps(), 1);
        assert!(jumps.jumped());
        assert!(!jumps.jumped());
        c.set_use_sim_time(false);
        assert!(c.now().unwrap().sec > 1_600_000_000);
    }
}
