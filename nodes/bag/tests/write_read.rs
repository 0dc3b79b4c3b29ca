//! A bag written by [`BagWriter`] reads back with [`read_bag`]: same topics,
//! types, counts, payloads and times; `metadata.yaml` has the rosbag2
//! version 9 fields; the MCAP carries ros2msg schemas and cdr channels.

use haltere_bag::metadata::Qos;
use haltere_bag::{read_bag, BagWriter, MsgType};

fn payload(i: u8) -> Vec<u8> {
    vec![0, 1, 0, 0, i, i, i, i]
}

#[test]
fn written_bag_reads_back() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run1");
    let mut w = BagWriter::create(&dir).unwrap();
    let imu = w
        .add_topic(
            "/fly/imu/truth",
            MsgType::Imu,
            vec![Qos::reliable_volatile(10)],
        )
        .unwrap();
    let aff = w
        .add_topic("/haltere/left/afferents", MsgType::HaltereAfferents, vec![])
        .unwrap();
    assert!(w.add_topic("/fly/imu/truth", MsgType::Imu, vec![]).is_err());
    for i in 0..10u8 {
        let t = 1_000_000_000 + u64::from(i) * 1_000_000;
        w.write(imu, t, t, &payload(i)).unwrap();
        if i % 5 == 0 {
            w.write(aff, t + 1, t + 1, &payload(100 + i)).unwrap();
        }
    }
    w.flush().unwrap();
    let s = w.finish().unwrap();
    assert_eq!(s.message_count, 12);
    assert_eq!(s.duration_ns, 9_000_000);

    let meta = std::fs::read_to_string(dir.join("metadata.yaml")).unwrap();
    for key in [
        "rosbag2_bagfile_information:",
        "version: 9",
        "storage_identifier: mcap",
        "relative_file_paths:",
        "- run1_0.mcap",
        "nanoseconds_since_epoch: 1000000000",
        "type: sensor_msgs/msg/Imu",
        "serialization_format: cdr",
        "reliability: reliable",
        "message_count: 12",
    ] {
        assert!(meta.contains(key), "{key} missing from\n{meta}");
    }

    let bag = read_bag(&dir).unwrap();
    assert_eq!(bag.topics.len(), 2);
    assert_eq!(bag.topics[0].msg_type, Some(MsgType::Imu));
    assert_eq!(bag.topics[0].message_count, 10);
    assert_eq!(bag.topics[1].msg_type, Some(MsgType::HaltereAfferents));
    assert_eq!(bag.messages.len(), 12);
    assert!(bag
        .messages
        .windows(2)
        .all(|w| w[0].log_time_ns <= w[1].log_time_ns));
    let imus: Vec<_> = bag.messages.iter().filter(|m| m.topic == 0).collect();
    for (i, m) in imus.iter().enumerate() {
        assert_eq!(m.data, payload(i as u8));
    }

    let raw = std::fs::read(dir.join("run1_0.mcap")).unwrap();
    let summary = mcap::Summary::read(&raw).unwrap().unwrap();
    let schemas: Vec<_> = summary.schemas.values().collect();
    assert_eq!(schemas.len(), 2);
    for s in schemas {
        assert_eq!(s.encoding, "ros2msg");
        assert!(String::from_utf8_lossy(&s.data).contains("MSG: std_msgs/Header"));
    }
    for c in summary.channels.values() {
        assert_eq!(c.message_encoding, "cdr");
        assert!(c.metadata.contains_key("offered_qos_profiles"));
    }
}

#[test]
fn refuses_an_existing_directory() {
    let tmp = tempfile::tempdir().unwrap();
    assert!(BagWriter::create(tmp.path()).is_err());
}
