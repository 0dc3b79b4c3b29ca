//! Our participants advertise no user-traffic multicast locator (SEDP reader
//! data and SPDP defaults), so writers reach their readers by unicast only;
//! a default RustDDS participant on the same host does advertise one, which
//! shows the check can tell the two apart. Domain 150 belongs to this test.

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use haltere_ros::domain::participant_builder;
use haltere_ros::DiscoveryRange;
use ros2_client::dds::rustdds::{
    discovery::DiscoveredReaderData, no_key::DataReader, policy, DomainParticipant,
    DomainParticipantBuilder, QosPolicyBuilder, TopicKind,
};
use serde::{Deserialize, Serialize};

const DOMAIN_ID: u16 = 150;

#[derive(Debug, Serialize, Deserialize)]
struct Probe {
    x: u32,
}

fn reader_on(participant: &DomainParticipant, topic: &str) -> DataReader<Probe> {
    let qos = QosPolicyBuilder::new()
        .reliability(policy::Reliability::BestEffort)
        .build();
    let topic = participant
        .create_topic(topic.to_owned(), "Probe".to_owned(), &qos, TopicKind::NoKey)
        .unwrap();
    participant
        .create_subscriber(&qos)
        .unwrap()
        .create_datareader_no_key_cdr::<Probe>(&topic, None)
        .unwrap()
}

/// The reader of `topic` as `observer` discovered it (waits up to 10 s).
fn discovered(observer: &DomainParticipant, topic: &str) -> DiscoveredReaderData {
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        if let Some(r) = observer
            .discovered_readers()
            .into_iter()
            .find(|r| r.subscription_topic_data.topic_name() == topic)
        {
            return r;
        }
        assert!(Instant::now() < deadline, "{topic}: reader not discovered");
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn our_readers_advertise_unicast_only() {
    let observer = DomainParticipantBuilder::new(DOMAIN_ID).build().unwrap();
    let ours = participant_builder(DOMAIN_ID, DiscoveryRange::Subnet)
        .build()
        .unwrap();
    let default = DomainParticipantBuilder::new(DOMAIN_ID).build().unwrap();
    let _r1 = reader_on(&ours, "ours");
    let _r2 = reader_on(&default, "default");

    let mine = discovered(&observer, "ours").reader_proxy;
    assert!(
        !mine.unicast_locator_list.is_empty(),
        "our reader must be reachable by unicast"
    );
    assert!(
        mine.multicast_locator_list.is_empty(),
        "our reader advertises multicast: {:?}",
        mine.multicast_locator_list
    );

    let theirs = discovered(&observer, "default").reader_proxy;
    assert!(
        theirs
            .multicast_locator_list
            .iter()
            .any(|l| SocketAddr::from(*l).ip().is_multicast()),
        "a default RustDDS reader advertises no multicast group here ({:?}), so this host \
         cannot show what user_traffic_multicast(false) changes",
        theirs.multicast_locator_list
    );
}
