//! A hostile peer's DATA_FRAG cannot make a RustDDS reader allocate what it
//! announces (the fragment-assembler patch, `vendor/rustdds/HALTERE.md`).
//!
//! Crafted RTPS datagrams go over UDP to the unicast locator of a reader in
//! this process, some with the GUID prefix of the writer the reader has
//! matched (GUIDs are public: discovery announces them), some from a writer
//! GUID nobody announced:
//! * sample sizes of 2³²−1 and 64 MiB, above the 1 MiB cap;
//! * 200 samples of exactly 1 MiB (allowed) that never complete, against the
//!   128-buffer and 8 MiB-per-writer bounds.
//!
//! A counting global allocator takes the process's peak: it must stay within
//! 16 MiB of where it was (unpatched, the first datagram alone allocates and
//! zeroes 4 GiB). Then the reader still takes a later valid sample of the real
//! writer, and a valid two-fragment sample crafted the same way, which shows
//! that the crafted datagrams do reach its fragment assembler.
//! Domain 151 belongs to this test.

use std::alloc::{GlobalAlloc, Layout, System};
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use haltere_ros::domain::participant_builder;
use haltere_ros::DiscoveryRange;
use ros2_client::dds::rustdds::{
    no_key::{DataReader, DataWriter},
    policy, DomainParticipant, QosPolicies, QosPolicyBuilder, RTPSEntity, TopicKind, GUID,
};
use serde::{Deserialize, Serialize};

// ---------------------------------------------------------------------------
// Process-wide live and peak heap bytes.

struct Counting;

static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

fn grow(bytes: usize) {
    let now = LIVE.fetch_add(bytes, Ordering::Relaxed) + bytes;
    PEAK.fetch_max(now, Ordering::Relaxed);
}

// SAFETY: every call goes to `System`; the counters are atomics.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            grow(layout.size());
        }
        p
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc_zeroed(layout) };
        if !p.is_null() {
            grow(layout.size());
        }
        p
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) };
        LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        if !p.is_null() {
            grow(new_size);
            LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
        }
        p
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

const MIB: usize = 1 << 20;
const DOMAIN_ID: u16 = 151;
const TOPIC: &str = "fragment_cap_probe";

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Probe {
    seq: u32,
    pad: Vec<u8>,
}

// ---------------------------------------------------------------------------
// Crafted RTPS.

/// An RTPS message from `source` (its GUID prefix) with one DATA_FRAG
/// submessage (little endian, no inline QoS) for `reader`.
#[allow(clippy::too_many_arguments)]
fn data_frag(
    source: &GUID,
    reader: &GUID,
    sn: u64,
    first_fragment: u32,
    fragments: u16,
    fragment_size: u16,
    sample_size: u32,
    payload: &[u8],
) -> Vec<u8> {
    let src = source.to_bytes();
    let dst = reader.to_bytes();
    let mut m = Vec::with_capacity(64 + payload.len());
    m.extend_from_slice(b"RTPS");
    m.extend_from_slice(&[2, 4]); // protocol version
    m.extend_from_slice(&[0x01, 0x12]); // vendor id: none of the known ones
    m.extend_from_slice(&src[..12]); // GUID prefix of the sender
    m.push(0x16); // DATA_FRAG
    m.push(0x01); // flags: little endian
    m.extend_from_slice(&u16::try_from(32 + payload.len()).unwrap().to_le_bytes());
    m.extend_from_slice(&0u16.to_le_bytes()); // extra flags
    m.extend_from_slice(&28u16.to_le_bytes()); // octets to inline QoS
    m.extend_from_slice(&dst[12..]); // reader entity id
    m.extend_from_slice(&src[12..]); // writer entity id
    m.extend_from_slice(&((sn >> 32) as i32).to_le_bytes());
    m.extend_from_slice(&(sn as u32).to_le_bytes());
    m.extend_from_slice(&first_fragment.to_le_bytes());
    m.extend_from_slice(&fragments.to_le_bytes());
    m.extend_from_slice(&fragment_size.to_le_bytes());
    m.extend_from_slice(&sample_size.to_le_bytes());
    m.extend_from_slice(payload);
    m
}

/// The serialized payload of `probe` as a RustDDS writer sends it.
fn payload(probe: &Probe) -> Vec<u8> {
    use ros2_client::dds::rustdds::{
        bytes::Bytes, no_key::SerializerAdapter, CDRSerializerAdapter, SerializedPayload,
    };
    let body = <CDRSerializerAdapter<Probe> as SerializerAdapter<Probe>>::to_bytes(probe).unwrap();
    let rep = <CDRSerializerAdapter<Probe> as SerializerAdapter<Probe>>::output_encoding();
    Bytes::from(SerializedPayload::new_from_bytes(rep, body)).to_vec()
}

// ---------------------------------------------------------------------------

fn qos() -> QosPolicies {
    QosPolicyBuilder::new()
        .reliability(policy::Reliability::BestEffort)
        .history(policy::History::KeepLast { depth: 100 })
        .build()
}

fn endpoints(
    ours: &DomainParticipant,
    peer: &DomainParticipant,
) -> (DataReader<Probe>, DataWriter<Probe>) {
    let topic = |p: &DomainParticipant| {
        p.create_topic(
            TOPIC.to_owned(),
            "Probe".to_owned(),
            &qos(),
            TopicKind::NoKey,
        )
        .unwrap()
    };
    let reader = ours
        .create_subscriber(&qos())
        .unwrap()
        .create_datareader_no_key_cdr::<Probe>(&topic(ours), None)
        .unwrap();
    let writer = peer
        .create_publisher(&qos())
        .unwrap()
        .create_datawriter_no_key_cdr::<Probe>(&topic(peer), None)
        .unwrap();
    (reader, writer)
}

/// Waits up to `timeout` for a sample with `seq`; returns whether it came.
fn take_seq(reader: &mut DataReader<Probe>, seq: u32, timeout: Duration) -> bool {
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        while let Ok(Some(s)) = reader.take_next_sample() {
            if s.value().seq == seq {
                return true;
            }
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    false
}

#[test]
fn announced_fragment_sizes_are_capped_and_the_reader_keeps_working() {
    let ours = participant_builder(DOMAIN_ID, DiscoveryRange::Subnet)
        .build()
        .unwrap();
    let peer = participant_builder(DOMAIN_ID, DiscoveryRange::Subnet)
        .build()
        .unwrap();
    let (mut reader, writer) = endpoints(&ours, &peer);

    // The reader's GUID and unicast locator, as the peer discovered them.
    let deadline = Instant::now() + Duration::from_secs(15);
    let proxy = loop {
        if let Some(r) = peer
            .discovered_readers()
            .into_iter()
            .find(|r| r.subscription_topic_data.topic_name() == TOPIC)
        {
            break r.reader_proxy;
        }
        assert!(Instant::now() < deadline, "reader not discovered");
        std::thread::sleep(Duration::from_millis(50));
    };
    let reader_guid = proxy.remote_reader_guid;
    let target: SocketAddr = proxy
        .unicast_locator_list
        .iter()
        .map(|l| SocketAddr::from(*l))
        .find(SocketAddr::is_ipv4)
        .expect("an IPv4 unicast locator");

    // The reader has matched the writer once a sample gets through.
    let matched_by = Instant::now() + Duration::from_secs(15);
    let mut matched = false;
    while !matched && Instant::now() < matched_by {
        writer
            .write(
                Probe {
                    seq: 1,
                    pad: vec![],
                },
                None,
            )
            .unwrap();
        matched = take_seq(&mut reader, 1, Duration::from_millis(200));
    }
    assert!(matched, "reader never received the writer's first sample");

    let spoofed = writer.guid();
    let mut unknown_bytes = spoofed.to_bytes();
    unknown_bytes[..12].copy_from_slice(b"not-a-writer");
    let unknown = GUID::from_bytes(unknown_bytes);
    let socket = UdpSocket::bind("0.0.0.0:0").unwrap();
    let frag = vec![0xa5u8; 1024];
    let send = |m: Vec<u8>| {
        socket.send_to(&m, target).unwrap();
    };

    let baseline = LIVE.load(Ordering::Relaxed);
    PEAK.store(baseline, Ordering::Relaxed);
    let mut sent = 0;
    for source in [&spoofed, &unknown] {
        for (i, size) in [u32::MAX, u32::MAX, 64 << 20].into_iter().enumerate() {
            send(data_frag(
                source,
                &reader_guid,
                10 + i as u64,
                1,
                1,
                1024,
                size,
                &frag,
            ));
            sent += 1;
        }
        // Allowed size, never completed: the per-writer bounds hold.
        for sn in 1_000..1_200 {
            send(data_frag(
                source,
                &reader_guid,
                sn,
                1,
                1,
                1024,
                MIB as u32,
                &frag,
            ));
            sent += 1;
            if sn % 10 == 0 {
                // Pace the burst so the receive buffer does not drop it.
                std::thread::sleep(Duration::from_millis(2));
            }
        }
    }

    // The real writer's next sample still arrives...
    writer
        .write(
            Probe {
                seq: 2,
                pad: vec![],
            },
            None,
        )
        .unwrap();
    assert!(
        take_seq(&mut reader, 2, Duration::from_secs(5)),
        "reader stopped taking samples after {sent} hostile DATA_FRAGs"
    );
    // ... and so does a valid sample crafted like the hostile ones, in two
    // fragments of the size they used (a writer's fragment size is fixed),
    // so those reached the fragment assembler too.
    let whole = payload(&Probe {
        seq: 7,
        pad: (0..1500).map(|i| i as u8).collect(),
    });
    let size = whole.len() as u32;
    send(data_frag(
        &spoofed,
        &reader_guid,
        5_000,
        1,
        1,
        1024,
        size,
        &whole[..1024],
    ));
    send(data_frag(
        &spoofed,
        &reader_guid,
        5_000,
        2,
        1,
        1024,
        size,
        &whole[1024..],
    ));
    assert!(
        take_seq(&mut reader, 7, Duration::from_secs(5)),
        "a valid crafted fragmented sample did not arrive"
    );

    let grown = PEAK.load(Ordering::Relaxed).saturating_sub(baseline);
    eprintln!(
        "{sent} hostile DATA_FRAGs: heap peak {:.1} MiB above the baseline",
        grown as f64 / MIB as f64
    );
    assert!(
        grown < 16 * MIB,
        "hostile DATA_FRAGs grew the heap by {grown} bytes at peak"
    );
}
