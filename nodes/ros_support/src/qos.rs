//! QoS presets of the haltere nodes.
//!
//! ROS 2 matches a publisher with a subscription only when the offer is at
//! least as strong as the request: a *reliable* writer serves both reliable
//! and best-effort readers, a *best-effort* reader accepts both reliable and
//! best-effort writers. rclpy's defaults (`create_publisher(T, topic, 10)`,
//! `create_subscription(T, topic, cb, 10)`) are reliable, volatile,
//! keep-last 10; `qos_profile_sensor_data` is best-effort, volatile,
//! keep-last 5. ros2-client's own subscription default is best-effort
//! keep-last **1**, which drops samples at 1 kHz.
//!
//! | preset | reliability | durability | history | matches |
//! |---|---|---|---|---|
//! | [`sensor_publisher`] | reliable (full window: wait 20 ms) | volatile | keep-last 100 | rclpy default *and* sensor-data subscribers |
//! | [`sensor_subscription`] | best-effort | volatile | keep-last 100 | rclpy default *and* sensor-data publishers |
//! | [`reliable_sensor_subscription`] | reliable | volatile | keep-last 100 | reliable publishers only ([`sensor_publisher`], rclpy default): a lost sample is repaired |
//! | [`command_publisher`] | reliable (wait 100 ms) | volatile | keep-last 10 | rclpy default subscribers |
//! | [`command_subscription`] | reliable | volatile | keep-last 10 | rclpy default publishers (not best-effort ones) |
//! | [`clock_subscription`] | best-effort | volatile | keep-last 1 | any `/clock` publisher (rclpy's time source is best-effort depth 1) |
//! | [`clock_publisher`] | reliable | volatile | keep-last 1 | rclpy's time source |
//! | [`lockstep_publisher`] | reliable (full window: wait 1 s) | transient-local | keep-last 1000 | lockstep readers (below); reliable volatile readers too |
//! | [`lockstep_subscription`] | reliable | transient-local | keep-last 1000 | lockstep writers only |
//! | [`latched_publisher`] | reliable (wait 100 ms) | transient-local | keep-last 1 | `/arena/markers`: rclpy, RViz and Foxglove, also when they join late |
//!
//! So sensor streams (`/fly/imu/truth`, afferents, `/haltere/imu`) are
//! "SensorDataQoS-compatible" on the input side and still reach an rclpy
//! subscriber that left its QoS at the default. The deep reader history
//! (100) keeps bursts (bag playback, a GC pause in a Python publisher) from
//! overwriting samples before the node reads them. The deep writer history
//! (100) does the same on the sending side: a sample waits there until the
//! RustDDS event-loop thread sends it, and a host that pauses that thread's
//! CPU for tens of ms made keep-last 10 overwrite 1.5–6.1 % of a 1 kHz stream
//! in the latency bench (keep-last 100: none; `docs/ros_benchmarks.md`).
//!
//! **Lockstep** (`docs/lockstep.md`): in a lockstep run every loop topic uses
//! [`lockstep_publisher`] and [`lockstep_subscription`]. Reliable delivery
//! with a history deep enough that nothing is overwritten (the plant waits
//! for each step's wrench, so at most a few steps are ever in flight), and
//! transient-local durability on *both* ends: a writer keeps its last 1000
//! samples and sends them to a reader that matches late, so a node that
//! starts (or calibrates) after the plant has published step 0 still gets
//! step 0. DDS delivers that history only to readers that request
//! transient-local themselves; such a reader does not match a volatile
//! writer (an rclpy default publisher), which is why lockstep is opt-in.

use std::time::Duration;

use ros2_client::qos::{Durability, History, Reliability, WhenFull};
use ros2_client::QosProfile;

/// Depth of the reader history on sensor streams.
pub const SENSOR_SUBSCRIPTION_DEPTH: usize = 100;

/// Depth of the writer history on sensor streams: 100 ms at 1 kHz, 0.5 s at
/// the 200 Hz of the afferents and `/haltere/imu`.
pub const SENSOR_PUBLISHER_DEPTH: usize = 100;

/// Reliable, volatile, keep-last 100; a full send window waits 20 ms, then
/// the sample is dropped (a sensor stream must not stall its producer).
pub fn sensor_publisher() -> QosProfile {
    QosProfile::publisher_default()
        .reliability(Reliability::Reliable {
            when_full: WhenFull::Wait(Duration::from_millis(20)),
        })
        .durability(Durability::Volatile)
        .history(History::KeepLast {
            depth: SENSOR_PUBLISHER_DEPTH,
        })
}

/// Best-effort, volatile, keep-last 100.
pub fn sensor_subscription() -> QosProfile {
    QosProfile::subscription_default()
        .reliability(Reliability::BestEffort)
        .durability(Durability::Volatile)
        .history(History::KeepLast {
            depth: SENSOR_SUBSCRIPTION_DEPTH,
        })
}

/// Reliable, volatile, keep-last 100: a sensor stream whose losses the
/// reader wants repaired (`rate_decoding`'s `reliable_afferents`). Matches
/// [`sensor_publisher`], whose full window waits 20 ms and then drops, so a
/// slow reader still cannot stall the producer for long.
pub fn reliable_sensor_subscription() -> QosProfile {
    sensor_subscription().reliability(Reliability::Reliable {
        when_full: WhenFull::Wait(Duration::from_millis(20)),
    })
}

/// Reliable, volatile, keep-last 10, waiting up to 100 ms on a full window.
pub fn command_publisher() -> QosProfile {
    QosProfile::publisher_default()
        .reliability(Reliability::Reliable {
            when_full: WhenFull::Wait(Duration::from_millis(100)),
        })
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 10 })
}

/// Reliable, volatile, keep-last 10 (rclpy's default).
pub fn command_subscription() -> QosProfile {
    command_publisher()
}

/// Best-effort, volatile, keep-last 1.
pub fn clock_subscription() -> QosProfile {
    QosProfile::subscription_default()
        .reliability(Reliability::BestEffort)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 1 })
}

/// Reliable, volatile, keep-last 1.
pub fn clock_publisher() -> QosProfile {
    QosProfile::publisher_default()
        .reliability(Reliability::Reliable {
            when_full: WhenFull::Wait(Duration::from_millis(10)),
        })
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 1 })
}

/// Depth of the lockstep writer and reader histories.
pub const LOCKSTEP_DEPTH: usize = 1000;

/// Reliable, transient-local, keep-last 1000: a lockstep loop topic's
/// writer. A full send window waits up to 1 s (a lockstep producer must not
/// drop a sample; its peers are waiting for it anyway).
pub fn lockstep_publisher() -> QosProfile {
    QosProfile::publisher_default()
        .reliability(Reliability::Reliable {
            when_full: WhenFull::Wait(Duration::from_secs(1)),
        })
        .durability(Durability::TransientLocal)
        .history(History::KeepLast {
            depth: LOCKSTEP_DEPTH,
        })
}

/// Reliable, transient-local, keep-last 1000: a lockstep loop topic's
/// reader (it gets the writer's history when it matches late).
pub fn lockstep_subscription() -> QosProfile {
    QosProfile::subscription_default()
        .reliability(Reliability::Reliable {
            when_full: WhenFull::Wait(Duration::from_secs(1)),
        })
        .durability(Durability::TransientLocal)
        .history(History::KeepLast {
            depth: LOCKSTEP_DEPTH,
        })
}

/// Reliable, transient-local, keep-last 1: a "latched" topic such as
/// `/arena/markers`, published once (and again after a reset); viewers that
/// join later still get the last message if they ask for transient-local
/// (RViz's marker display and Foxglove do), and volatile readers match too.
pub fn latched_publisher() -> QosProfile {
    QosProfile::publisher_default()
        .reliability(Reliability::Reliable {
            when_full: WhenFull::Wait(Duration::from_millis(100)),
        })
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth: 1 })
}

/// The loop-topic writer QoS of a node: [`lockstep_publisher`] in lockstep,
/// else [`sensor_publisher`].
pub fn loop_publisher(lockstep: bool) -> QosProfile {
    if lockstep {
        lockstep_publisher()
    } else {
        sensor_publisher()
    }
}

/// The loop-topic reader QoS of a node: [`lockstep_subscription`] in
/// lockstep, else [`sensor_subscription`].
pub fn loop_subscription(lockstep: bool) -> QosProfile {
    if lockstep {
        lockstep_subscription()
    } else {
        sensor_subscription()
    }
}
