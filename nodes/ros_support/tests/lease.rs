//! A dead peer does not stall the living (issue 12 §2): the 3 s participant
//! lease every haltere participant announces (`haltere_ros::domain::
//! PARTICIPANT_LEASE`, the `participant_lease_duration` patch of
//! `vendor/rustdds/HALTERE.md`) and the writers' bounded blocking
//! (`haltere_ros::qos`, `max_blocking_time`).
//!
//! A reliable reader (the `command_subscription` preset) runs in a child
//! process (this test binary again) and is killed with SIGKILL. A writer
//! with the `sensor_publisher` preset (reliable, keep-last 100, a full
//! window would wait 20 ms) goes on writing at 1 kHz until the lease has
//! expired and the dead reader is unmatched. Measured: the time from the
//! kill to the unmatch, the longest write, the time spent in writes, the
//! writes refused. A keep-last writer does not wait for a dead reader's
//! acknowledgements (its oldest samples are replaced), so nothing blocks:
//! `max_blocking_time` bounds a write only when the unsent backlog is full
//! (the socket does not drain). Domain 65 belongs to this test.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use haltere_ros::domain::{participant_builder, PARTICIPANT_LEASE};
use haltere_ros::DiscoveryRange;
use ros2_client::dds::rustdds::{
    DataWriterStatus, DomainParticipant, QosPolicies, StatusEvented, TopicKind,
};
use serde::{Deserialize, Serialize};
use std::cell::Cell;

const DOMAIN_ID: u16 = 65;
const TOPIC: &str = "lease_probe";
const CHILD: &str = "HALTERE_LEASE_TEST_READER";
const TEST: &str = "a_killed_reliable_reader_is_unmatched_within_the_lease_and_writes_stay_bounded";

#[derive(Debug, Clone, Serialize, Deserialize)]
struct Probe {
    seq: u64,
}

fn participant() -> DomainParticipant {
    participant_builder(DOMAIN_ID, DiscoveryRange::Localhost)
        .build()
        .expect("participant")
}

fn topic(p: &DomainParticipant, qos: &QosPolicies) -> ros2_client::dds::rustdds::Topic {
    p.create_topic(TOPIC.into(), "lease::Probe".into(), qos, TopicKind::NoKey)
        .expect("topic")
}

/// The child: a reliable reader that acknowledges whatever arrives, until
/// it is killed.
fn reader_child() {
    let p = participant();
    let qos: QosPolicies = haltere_ros::qos::command_subscription().into();
    let _reader = p
        .create_subscriber(&qos)
        .unwrap()
        .create_datareader_no_key_cdr::<Probe>(&topic(&p, &qos), None)
        .unwrap();
    println!("reader ready");
    std::thread::sleep(Duration::from_secs(60));
}

#[test]
fn a_killed_reliable_reader_is_unmatched_within_the_lease_and_writes_stay_bounded() {
    if std::env::var_os(CHILD).is_some() {
        reader_child();
        return;
    }
    let p = participant();
    let qos: QosPolicies = haltere_ros::qos::sensor_publisher().into();
    let writer = p
        .create_publisher(&qos)
        .unwrap()
        .create_datawriter_no_key_cdr::<Probe>(&topic(&p, &qos), None)
        .unwrap();
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args(["--exact", TEST, "--nocapture", "--test-threads", "1"])
        .env(CHILD, "1")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    // Matched readers, from the writer's PublicationMatched status events.
    let current = Cell::new(0i32);
    let matched = || {
        while let Some(s) = writer.try_recv_status() {
            if let DataWriterStatus::PublicationMatched { current: c, .. } = s {
                current.set(c.count());
            }
        }
        current.get()
    };
    let deadline = Instant::now() + Duration::from_secs(20);
    while matched() == 0 {
        assert!(Instant::now() < deadline, "the reader never matched");
        std::thread::sleep(Duration::from_millis(10));
    }
    // 1 kHz writes; each one's duration, and whether it was admitted.
    let mut seq = 0u64;
    let mut write = |log: &mut Vec<(Duration, bool)>| {
        seq += 1;
        let t = Instant::now();
        let ok = writer.write(Probe { seq }, None).is_ok();
        log.push((t.elapsed(), ok));
    };
    let mut live = Vec::new();
    let start = Instant::now();
    for k in 0..300u32 {
        write(&mut live);
        let next = start + Duration::from_millis(u64::from(k) + 1);
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
    }
    unsafe {
        libc::kill(child.id() as i32, libc::SIGKILL);
    }
    let killed = Instant::now();
    let _ = child.wait();
    let mut dead = Vec::new();
    let mut unmatched = None;
    let mut k = 0u64;
    while killed.elapsed() < Duration::from_secs(10) {
        write(&mut dead);
        k += 1;
        if unmatched.is_none() && matched() == 0 {
            unmatched = Some(killed.elapsed());
        }
        if let Some(u) = unmatched {
            if killed.elapsed() > u + Duration::from_millis(300) {
                break;
            }
        }
        let next = killed + Duration::from_millis(k);
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
    }
    let unmatched = unmatched.expect("the dead reader was never unmatched (10 s)");
    let blocked: Vec<_> = dead
        .iter()
        .filter(|(d, ok)| !ok || *d > Duration::from_millis(5))
        .collect();
    let longest = dead.iter().map(|(d, _)| *d).max().unwrap();
    let total: Duration = dead.iter().map(|(d, _)| *d).sum();
    let failed = dead.iter().filter(|(_, ok)| !ok).count();
    let last: Vec<_> = dead.iter().rev().take(200).collect();
    let longest_after = last.iter().map(|(d, _)| *d).max().unwrap();
    eprintln!(
        "lease {:?}: dead reader unmatched {:.2} s after the kill; {} writes, {failed} refused \
         (window full), longest {:.1} ms, {:.2} s spent in writes; live: longest {:.2} ms; \
         last 200 writes: longest {:.2} ms",
        PARTICIPANT_LEASE,
        unmatched.as_secs_f64(),
        dead.len(),
        longest.as_secs_f64() * 1e3,
        total.as_secs_f64(),
        live.iter().map(|(d, _)| *d).max().unwrap().as_secs_f64() * 1e3,
        longest_after.as_secs_f64() * 1e3,
    );
    // The lease is 3 s from the last announcement (every 0.6 s), checked
    // every 0.6 s.
    let lease = PARTICIPANT_LEASE.as_secs_f64();
    assert!(
        (lease - 0.7..lease + 1.5).contains(&unmatched.as_secs_f64()),
        "unmatched {:.2} s after the kill, lease {lease} s",
        unmatched.as_secs_f64()
    );
    // The writer did not stall on its dead reader: a keep-last writer
    // (every preset of haltere_ros::qos is keep-last) replaces its oldest
    // unacknowledged sample rather than wait, so no write waited anything
    // like its max_blocking_time (20 ms), and none was refused.
    assert_eq!(
        failed, 0,
        "writes refused while the dead reader was matched"
    );
    assert!(
        longest < Duration::from_millis(20),
        "a write blocked {longest:?} (max_blocking_time 20 ms); {} writes over 5 ms",
        blocked.len()
    );
    // Once the dead reader is gone nothing blocks.
    assert!(
        last.iter().all(|(_, ok)| *ok),
        "writes still refused after the unmatch"
    );
}
