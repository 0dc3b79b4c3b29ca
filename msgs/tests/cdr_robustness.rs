//! CDR decoding of every type a haltere node subscribes to, fed hostile bytes
//! (issue 12 §1): random bytes, truncations, oversize, bit flips of valid
//! encodings, and valid encodings with a string or sequence length set to
//! huge values. Decoding must never panic and never allocate without bound.
//!
//! # The path under test
//! A ros2-client 0.12.1 `Subscription<T>` is a RustDDS
//! `no_key::SimpleDataReaderCdr<T>`. For each sample, RustDDS splits the
//! 4-byte encapsulation header off the serialized payload
//! (`SerializedPayload::from_bytes`), refuses a representation id outside
//! `CDRDeserializerAdapter::supported_encodings()` (CDR_BE, CDR_LE,
//! PL_CDR_LE), and decodes the rest with
//! `<CDRDeserializerAdapter<T> as no_key::DeserializerAdapter<T>>::from_bytes_with`
//! and its default decoder, i.e. `cdr_encoding::CdrDeserializer` driving the
//! serde `Deserialize` of our mirror. [`decode`] does exactly that, through
//! the same public functions, so what passes here is what a node does.
//!
//! # Allocation
//! A counting global allocator measures, per thread, the peak of the bytes
//! allocated while one input is decoded. `cdr-encoding` reads a sequence
//! length and hands serde a `SeqAccess` with no size hint, so serde's `Vec`
//! visitor preallocates nothing (and would cap a hint at 1 MiB anyway); a
//! string is borrowed from the input and must fit in it. Every element
//! consumes input bytes, so a decoded value can only grow with the input
//! actually present: the bound checked for every case is
//! `64 KiB + 4 × input length`, and a 16-byte input announcing 2³²−1
//! elements stays far below 1 MiB.
//!
//! # Case counts
//! `PROPTEST_CASES` per type (default 10 000, what CI runs, about 3 s in
//! all). The long run, outside CI:
//! `PROPTEST_CASES=1000000 nice -n 19 cargo test -p haltere_msgs --test
//! cdr_robustness -- survive --test-threads 1` (15 min here).
//! Last long runs: 10⁶ cases per type, all passed, 909 s nice'd on the
//! shared 2-core machine, largest decode peak 7.2 kB (HaltereAfferents again
//! after it gained `beat_freq_hz` and `settings_hash`: 156 s, passed);
//! fuzzing 900 s, 15.3 M inputs (each decoded as all 10 types) under
//! `-malloc_limit_mb=1`, no finding.
//!
//! The fuzz corpus of `fuzz/` (cargo-fuzz, nightly) is replayed here on
//! stable: [`fuzz_corpus_decodes_within_bounds`].

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use haltere_msgs::{
    Clock, ControlDebug, HaltereAfferents, HaltereRateCycle, Header, Imu, LockstepProgress,
    NavCommand, Odometry, Point, Pose, PoseWithCovariance, Quaternion, Time, Twist,
    TwistWithCovariance, Vector3, Wrench, WrenchStamped,
};
use proptest::prelude::*;
use proptest::sample::Index;
use proptest::test_runner::{Config, TestCaseError, TestRunner};
use ros2_client::dds::rustdds::{
    bytes::Bytes,
    no_key::{DeserializerAdapter, SerializerAdapter},
    serialization::to_writer_with_rep_id,
    CDRDeserializerAdapter, CDRSerializerAdapter, RepresentationIdentifier, SerializedPayload,
};
use serde::{de::DeserializeOwned, Serialize};

// ---------------------------------------------------------------------------
// Counting allocator: per-thread live bytes and their peak.

struct Counting;

thread_local! {
    static LIVE: Cell<isize> = const { Cell::new(0) };
    static PEAK: Cell<isize> = const { Cell::new(0) };
}

fn grow(bytes: usize) {
    let _ = LIVE.try_with(|live| {
        let now = live.get() + bytes as isize;
        live.set(now);
        let _ = PEAK.try_with(|peak| peak.set(peak.get().max(now)));
    });
}

fn shrink(bytes: usize) {
    let _ = LIVE.try_with(|live| live.set(live.get() - bytes as isize));
}

// SAFETY: every call goes to `System`; the counters are plain thread-local
// cells without destructors, so they never allocate.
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
        shrink(layout.size());
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        if !p.is_null() {
            // Counted as if old and new block coexist, as they do when the
            // block moves: an upper bound of the true peak.
            grow(new_size);
            shrink(layout.size());
        }
        p
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// Runs `f` and returns its result and the peak of the bytes this thread had
/// allocated on top of what it held before.
fn measure<R>(f: impl FnOnce() -> R) -> (R, usize) {
    let start = LIVE.with(Cell::get);
    PEAK.with(|p| p.set(start));
    let r = f();
    let peak = PEAK.with(Cell::get);
    (r, (peak - start).max(0) as usize)
}

/// The bound every decode must stay within, for an input of `len` bytes.
fn bound(len: usize) -> usize {
    64 * 1024 + 4 * len
}

const MIB: usize = 1 << 20;

/// Largest peak seen by any decode in this process, for the report line.
static MAX_PEAK: AtomicUsize = AtomicUsize::new(0);

// ---------------------------------------------------------------------------
// Encode and decode as ros2-client does.

/// The serialized payload a ros2-client publisher sends (little endian), or
/// a big-endian one as another vendor may send.
fn encode<T: Serialize>(value: &T, big_endian: bool) -> Vec<u8> {
    let (rep_id, body) = if big_endian {
        let mut body = Vec::new();
        to_writer_with_rep_id(&mut body, value, RepresentationIdentifier::CDR_BE).unwrap();
        (RepresentationIdentifier::CDR_BE, Bytes::from(body))
    } else {
        let body = <CDRSerializerAdapter<T> as SerializerAdapter<T>>::to_bytes(value).unwrap();
        let rep = <CDRSerializerAdapter<T> as SerializerAdapter<T>>::output_encoding();
        (rep, body)
    };
    Bytes::from(SerializedPayload::new_from_bytes(rep_id, body)).to_vec()
}

/// Decodes a received serialized payload the way a ros2-client
/// `Subscription<T>` does (see the module docs).
fn decode<T: DeserializeOwned>(payload: &Bytes) -> Result<T, String> {
    let payload = SerializedPayload::from_bytes(payload).map_err(|e| e.to_string())?;
    let rep_id = payload.representation_identifier;
    if !<CDRDeserializerAdapter<T> as DeserializerAdapter<T>>::supported_encodings()
        .contains(&rep_id)
    {
        return Err(format!("unknown representation id {rep_id:?}"));
    }
    <CDRDeserializerAdapter<T> as DeserializerAdapter<T>>::from_bytes(&payload.value, rep_id)
        .map_err(|e| e.to_string())
}

/// Decodes `wire` and checks the allocation bound; returns the result.
fn decode_bounded<T: DeserializeOwned>(wire: &[u8]) -> Result<Result<T, String>, String> {
    // The receive path hands RustDDS the datagram as `Bytes`; that copy is
    // not the decoder's and stays outside the measurement.
    let bytes = Bytes::copy_from_slice(wire);
    let (result, peak) = measure(|| decode::<T>(&bytes));
    MAX_PEAK.fetch_max(peak, Ordering::Relaxed);
    if peak > bound(wire.len()) {
        return Err(format!(
            "decoding {} bytes allocated {peak} bytes at peak (bound {})",
            wire.len(),
            bound(wire.len())
        ));
    }
    Ok(result)
}

// ---------------------------------------------------------------------------
// Valid values of every subscribed type.

fn real() -> impl Strategy<Value = f64> + Clone {
    prop_oneof![
        4 => -1e3..1e3f64,
        1 => prop::num::f64::ANY,
    ]
}

fn time() -> impl Strategy<Value = Time> + Clone {
    (any::<i32>(), any::<u32>()).prop_map(|(sec, nanosec)| Time { sec, nanosec })
}

fn text() -> impl Strategy<Value = String> + Clone {
    prop_oneof![
        3 => prop::collection::vec(0x20u8..0x7f, 0..24)
            .prop_map(|b| String::from_utf8(b).unwrap()),
        1 => prop::collection::vec(any::<char>(), 0..8).prop_map(|c| c.into_iter().collect()),
    ]
}

fn header() -> impl Strategy<Value = Header> + Clone {
    (time(), text()).prop_map(|(stamp, frame_id)| Header { stamp, frame_id })
}

fn vector3() -> impl Strategy<Value = Vector3> + Clone {
    (real(), real(), real()).prop_map(|(x, y, z)| Vector3 { x, y, z })
}

fn quaternion() -> impl Strategy<Value = Quaternion> + Clone {
    (real(), real(), real(), real()).prop_map(|(x, y, z, w)| Quaternion { x, y, z, w })
}

fn cov9() -> impl Strategy<Value = [f64; 9]> + Clone {
    prop::array::uniform9(real())
}

fn cov36() -> impl Strategy<Value = [f64; 36]> + Clone {
    prop::collection::vec(real(), 36).prop_map(|v| <[f64; 36]>::try_from(v).unwrap())
}

fn imu() -> impl Strategy<Value = Imu> + Clone {
    (
        header(),
        quaternion(),
        cov9(),
        vector3(),
        cov9(),
        vector3(),
        cov9(),
    )
        .prop_map(|(header, q, qc, w, wc, a, ac)| Imu {
            header,
            orientation: q,
            orientation_covariance: qc,
            angular_velocity: w,
            angular_velocity_covariance: wc,
            linear_acceleration: a,
            linear_acceleration_covariance: ac,
        })
}

fn afferents() -> impl Strategy<Value = HaltereAfferents> + Clone {
    let steps = (
        prop::collection::vec(any::<u16>(), 0..120),
        prop::collection::vec(real(), 0..120),
        prop::collection::vec(real(), 0..120),
        prop::collection::vec(real(), 0..120),
    );
    (
        (header(), text(), any::<u32>(), real(), any::<u32>()),
        (real(), any::<u64>()),
        steps,
        (vector3(), cov9(), time()),
    )
        .prop_map(
            |(
                (header, side, stroke_cycle, dt, num_sensilla),
                (beat_freq_hz, settings_hash),
                (spike_counts, stroke_phase, theta, theta_dot),
                (linear_acceleration, linear_acceleration_covariance, input_stamp),
            )| HaltereAfferents {
                header,
                side,
                stroke_cycle,
                dt,
                num_sensilla,
                beat_freq_hz,
                settings_hash,
                spike_counts,
                stroke_phase,
                theta,
                theta_dot,
                linear_acceleration,
                linear_acceleration_covariance,
                input_stamp,
            },
        )
}

fn odometry() -> impl Strategy<Value = Odometry> + Clone {
    (
        header(),
        text(),
        (vector3(), quaternion(), cov36()),
        (vector3(), vector3(), cov36()),
    )
        .prop_map(
            |(header, child_frame_id, (p, q, pc), (v, w, tc))| Odometry {
                header,
                child_frame_id,
                pose: PoseWithCovariance {
                    pose: Pose {
                        position: Point {
                            x: p.x,
                            y: p.y,
                            z: p.z,
                        },
                        orientation: q,
                    },
                    covariance: pc,
                },
                twist: TwistWithCovariance {
                    twist: Twist {
                        linear: v,
                        angular: w,
                    },
                    covariance: tc,
                },
            },
        )
}

fn twist() -> impl Strategy<Value = Twist> + Clone {
    (vector3(), vector3()).prop_map(|(linear, angular)| Twist { linear, angular })
}

fn wrench_stamped() -> impl Strategy<Value = WrenchStamped> + Clone {
    (header(), vector3(), vector3()).prop_map(|(header, force, torque)| WrenchStamped {
        header,
        wrench: Wrench { force, torque },
    })
}

fn clock() -> impl Strategy<Value = Clock> + Clone {
    time().prop_map(|clock| Clock { clock })
}

fn nav_command() -> impl Strategy<Value = NavCommand> + Clone {
    (header(), vector3(), real(), real(), any::<bool>()).prop_map(
        |(header, direction, sigma_obs, target_range, active)| NavCommand {
            header,
            direction,
            sigma_obs,
            target_range,
            active,
        },
    )
}

fn control_debug() -> impl Strategy<Value = ControlDebug> + Clone {
    (
        header(),
        any::<bool>(),
        (vector3(), vector3(), vector3()),
        real(),
        any::<bool>(),
        real(),
        real(),
    )
        .prop_map(
            |(header, active, (tc, td, rf), force_up_error, bank_to_turn, hc, rc)| ControlDebug {
                header,
                active,
                torque_command: tc,
                torque_damping: td,
                rate_feedback: rf,
                force_up_error,
                bank_to_turn,
                heading_command: hc,
                roll_command: rc,
            },
        )
}

fn lockstep_progress() -> impl Strategy<Value = LockstepProgress> + Clone {
    (header(), any::<u64>(), any::<u64>()).prop_map(|(header, inputs, outputs)| LockstepProgress {
        header,
        inputs,
        outputs,
    })
}

fn rate_cycle() -> impl Strategy<Value = HaltereRateCycle> + Clone {
    (header(), any::<u32>(), time(), time(), time(), vector3()).prop_map(
        |(header, stroke_cycle, start, end, available, angular_velocity)| HaltereRateCycle {
            header,
            stroke_cycle,
            start,
            end,
            available,
            angular_velocity,
        },
    )
}

// ---------------------------------------------------------------------------
// Hostile inputs derived from a valid encoding.

/// Values a hostile length field takes: 2³²−1 and other huge counts.
const HUGE: [u32; 7] = [
    u32::MAX,
    u32::MAX - 3,
    1 << 31,
    (1 << 31) - 1,
    1 << 30,
    1 << 24,
    0x0001_0000,
];

#[derive(Debug, Clone)]
enum Mutation {
    /// Random bytes; with `header` the first four bytes are a valid CDR_LE
    /// encapsulation header, so the bytes reach the CDR decoder.
    Random { bytes: Vec<u8>, header: bool },
    /// The valid encoding cut at some byte.
    Truncate(Index),
    /// The valid encoding followed by junk: must still decode, unchanged.
    Oversize(Vec<u8>),
    /// 1 to 8 bits of the valid encoding flipped.
    BitFlips(Vec<(Index, u8)>),
    /// One 4-byte-aligned word of the CDR body (where every string and
    /// sequence length sits) set to a huge count, optionally with the rest
    /// of the encoding cut after it.
    Length {
        at: Index,
        value: u32,
        cut_after: bool,
    },
    /// A huge count written as the n-th 4-aligned word with its own length,
    /// `len + k`, the off-by-some a careless writer produces.
    LengthPlus { at: Index, plus: u8 },
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        1 => (prop::collection::vec(any::<u8>(), 0..512), any::<bool>())
            .prop_map(|(bytes, header)| Mutation::Random { bytes, header }),
        2 => any::<Index>().prop_map(Mutation::Truncate),
        1 => prop::collection::vec(any::<u8>(), 1..4096).prop_map(Mutation::Oversize),
        2 => prop::collection::vec((any::<Index>(), 0u8..8), 1..=8).prop_map(Mutation::BitFlips),
        3 => (any::<Index>(), prop::sample::select(HUGE.to_vec()), any::<bool>())
            .prop_map(|(at, value, cut_after)| Mutation::Length { at, value, cut_after }),
        1 => (any::<Index>(), 1u8..=16).prop_map(|(at, plus)| Mutation::LengthPlus { at, plus }),
    ]
}

/// Writes `value` in the byte order of the encoding's header.
fn put_u32(wire: &mut [u8], at: usize, value: u32) {
    let bytes = if wire[1] == 0x01 {
        value.to_le_bytes()
    } else {
        value.to_be_bytes()
    };
    wire[at..at + 4].copy_from_slice(&bytes);
}

fn get_u32(wire: &[u8], at: usize) -> u32 {
    let b: [u8; 4] = wire[at..at + 4].try_into().unwrap();
    if wire[1] == 0x01 {
        u32::from_le_bytes(b)
    } else {
        u32::from_be_bytes(b)
    }
}

/// Offsets (in the whole payload) of the 4-aligned words of the CDR body.
fn words(wire: &[u8]) -> Vec<usize> {
    (4..wire.len().saturating_sub(3)).step_by(4).collect()
}

impl Mutation {
    fn apply(&self, valid: &[u8]) -> Vec<u8> {
        match self {
            Mutation::Random { bytes, header } => {
                let mut w = bytes.clone();
                if *header && w.len() >= 4 {
                    w[..4].copy_from_slice(&[0x00, 0x01, 0x00, 0x00]);
                }
                w
            }
            Mutation::Truncate(at) => valid[..at.index(valid.len())].to_vec(),
            Mutation::Oversize(junk) => [valid, junk].concat(),
            Mutation::BitFlips(flips) => {
                let mut w = valid.to_vec();
                let len = w.len();
                for (at, bit) in flips {
                    w[at.index(len)] ^= 1 << bit;
                }
                w
            }
            Mutation::Length {
                at,
                value,
                cut_after,
            } => {
                let mut w = valid.to_vec();
                let words = words(&w);
                if words.is_empty() {
                    return w;
                }
                let at = words[at.index(words.len())];
                put_u32(&mut w, at, *value);
                if *cut_after {
                    w.truncate(at + 4);
                }
                w
            }
            Mutation::LengthPlus { at, plus } => {
                let mut w = valid.to_vec();
                let words = words(&w);
                if words.is_empty() {
                    return w;
                }
                let at = words[at.index(words.len())];
                let v = get_u32(&w, at).wrapping_add(u32::from(*plus));
                put_u32(&mut w, at, v);
                w
            }
        }
    }
}

// ---------------------------------------------------------------------------
// The property, per type.

fn cases() -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|s| s.trim().parse().ok())
        .unwrap_or(10_000)
}

fn check<T>(name: &str, values: impl Strategy<Value = T>)
where
    T: Serialize + DeserializeOwned + std::fmt::Debug,
{
    let config = Config {
        cases: cases(),
        // Failures are reported with their minimal input; nothing is
        // written next to the sources.
        failure_persistence: None,
        ..Config::default()
    };
    let mut runner = TestRunner::new(config);
    let started = Instant::now();
    let (ok, refused) = (Cell::new(0u64), Cell::new(0u64));
    let result = runner.run(
        &(values, any::<bool>(), mutation()),
        |(value, big_endian, mutation)| {
            let valid = encode(&value, big_endian);
            // The unmutated encoding decodes and re-encodes to the same bytes
            // (bytes, not values: NaN != NaN).
            let back = decode_bounded::<T>(&valid)
                .map_err(TestCaseError::fail)?
                .map_err(|e| TestCaseError::fail(format!("valid encoding refused: {e}")))?;
            prop_assert_eq!(encode(&back, big_endian), valid.clone());

            let wire = mutation.apply(&valid);
            let decoded = decode_bounded::<T>(&wire).map_err(TestCaseError::fail)?;
            if let Mutation::Oversize(_) = mutation {
                // Trailing bytes are ignored, as by every CDR reader.
                let v = decoded.map_err(|e| TestCaseError::fail(format!("oversize: {e}")))?;
                prop_assert_eq!(encode(&v, big_endian), valid);
                ok.set(ok.get() + 1);
            } else if decoded.is_ok() {
                ok.set(ok.get() + 1);
            } else {
                refused.set(refused.get() + 1);
            }
            Ok(())
        },
    );
    if let Err(e) = result {
        panic!("{name}: {e}");
    }
    eprintln!(
        "{name}: {} cases ({} mutated inputs decoded, {} refused) in {:.2?}; \
         largest decode peak so far {} bytes",
        cases(),
        ok.get(),
        refused.get(),
        started.elapsed(),
        MAX_PEAK.load(Ordering::Relaxed)
    );
}

macro_rules! per_type {
    ($($test:ident: $ty:ty = $values:expr;)*) => {
        $(
            #[test]
            fn $test() {
                check::<$ty>(stringify!($ty), $values);
            }
        )*
    };
}

per_type! {
    imu_survives_hostile_cdr: Imu = imu();
    haltere_afferents_survive_hostile_cdr: HaltereAfferents = afferents();
    odometry_survives_hostile_cdr: Odometry = odometry();
    twist_survives_hostile_cdr: Twist = twist();
    wrench_stamped_survives_hostile_cdr: WrenchStamped = wrench_stamped();
    clock_survives_hostile_cdr: Clock = clock();
    nav_command_survives_hostile_cdr: NavCommand = nav_command();
    control_debug_survives_hostile_cdr: ControlDebug = control_debug();
    lockstep_progress_survives_hostile_cdr: LockstepProgress = lockstep_progress();
    haltere_rate_cycle_survives_hostile_cdr: HaltereRateCycle = rate_cycle();
}

// ---------------------------------------------------------------------------
// Deterministic cases.

/// A HaltereAfferents as the sensing node publishes it with
/// `include_deflection` at the default 100 steps per stroke cycle.
fn full_afferents() -> HaltereAfferents {
    let n = 100;
    HaltereAfferents {
        header: Header::new(
            Time {
                sec: 12,
                nanosec: 345_000_000,
            },
            "haltere_left",
        ),
        side: "left".into(),
        stroke_cycle: 1234,
        dt: 5e-5,
        num_sensilla: 20,
        beat_freq_hz: 200.0,
        settings_hash: 0x1234_5678_9abc_def0,
        spike_counts: (0..n).map(|k| (k % 7) as u16).collect(),
        stroke_phase: (0..n).map(|k| k as f64 * 0.0628).collect(),
        theta: (0..n).map(|k| (k as f64 * 0.1).sin() * 1e-3).collect(),
        theta_dot: (0..n).map(|k| (k as f64 * 0.1).cos()).collect(),
        linear_acceleration: Vector3 {
            x: 0.1,
            y: -0.2,
            z: 9.80665,
        },
        linear_acceleration_covariance: [0.01; 9],
        input_stamp: Time {
            sec: 12,
            nanosec: 340_000_000,
        },
    }
}

#[test]
fn sixteen_bytes_announcing_2_pow_32_elements_allocate_almost_nothing() {
    // Encapsulation header (CDR_LE or CDR_BE), a sequence count of 2³²−1,
    // and 8 bytes of elements: the decoder must run out of input, not
    // reserve 2³² elements.
    for big_endian in [false, true] {
        let mut wire = vec![0x00, if big_endian { 0x00 } else { 0x01 }, 0x00, 0x00];
        wire.extend_from_slice(&[0xff; 4]);
        wire.extend_from_slice(&[0x11; 8]);
        assert_eq!(wire.len(), 16);
        macro_rules! refused_within_1_mib {
            ($($ty:ty),*) => {$(
                let bytes = Bytes::copy_from_slice(&wire);
                let (r, peak) = measure(|| decode::<$ty>(&bytes));
                assert!(r.is_err(), "{}: 16 bytes decoded", stringify!($ty));
                assert!(peak < MIB, "{}: {peak} bytes allocated", stringify!($ty));
                eprintln!("16-byte 2^32-1 announcement as {}: {peak} bytes at peak", stringify!($ty));
            )*};
        }
        refused_within_1_mib!(
            Vec<f64>,
            Vec<u16>,
            Vec<u8>,
            String,
            Vec<Vector3>,
            Vec<String>
        );
    }
}

/// Every 4-aligned word of a full encoding of each type set to each huge
/// count: every string and sequence length field of every type is hit.
#[test]
fn every_length_field_set_to_huge_counts_stays_bounded() {
    fn all_words<T: Serialize + DeserializeOwned>(name: &str, value: &T) {
        for big_endian in [false, true] {
            let valid = encode(value, big_endian);
            let mut refused = 0;
            for at in words(&valid) {
                for value in HUGE {
                    for cut in [false, true] {
                        let mut w = valid.clone();
                        put_u32(&mut w, at, value);
                        if cut {
                            w.truncate(at + 4);
                        }
                        let (r, peak) = {
                            let bytes = Bytes::copy_from_slice(&w);
                            measure(|| decode::<T>(&bytes))
                        };
                        assert!(
                            peak <= bound(w.len()) && peak < MIB,
                            "{name}: word at {at} = {value:#x}: {peak} bytes allocated"
                        );
                        refused += usize::from(r.is_err());
                    }
                }
            }
            eprintln!(
                "{name} ({} bytes): {} words x {} counts x 2, {refused} refused",
                valid.len(),
                words(&valid).len(),
                HUGE.len()
            );
        }
    }
    let header = Header::new(Time { sec: 1, nanosec: 2 }, "base_link");
    all_words("HaltereAfferents", &full_afferents());
    let imu = Imu {
        header: header.clone(),
        ..Imu::default()
    };
    all_words("Imu", &imu);
    let odom = Odometry {
        header: header.clone(),
        child_frame_id: "base_link".into(),
        ..Odometry::default()
    };
    all_words("Odometry", &odom);
    all_words("Twist", &Twist::default());
    let wrench = WrenchStamped {
        header: header.clone(),
        ..WrenchStamped::default()
    };
    all_words("WrenchStamped", &wrench);
    all_words("Clock", &Clock::default());
    let nav = NavCommand {
        header: header.clone(),
        ..NavCommand::default()
    };
    all_words("NavCommand", &nav);
    let debug = ControlDebug {
        header: header.clone(),
        ..ControlDebug::default()
    };
    all_words("ControlDebug", &debug);
    let progress = LockstepProgress {
        header: header.clone(),
        ..LockstepProgress::default()
    };
    all_words("LockstepProgress", &progress);
    let cycle = HaltereRateCycle {
        header,
        ..HaltereRateCycle::default()
    };
    all_words("HaltereRateCycle", &cycle);
}

/// Every truncation and every single-bit flip of the largest message a
/// node receives in the flight graph.
#[test]
fn every_truncation_and_bit_flip_of_full_afferents() {
    let valid = encode(&full_afferents(), false);
    eprintln!(
        "HaltereAfferents with include_deflection, 100 steps: {} bytes",
        valid.len()
    );
    assert!((2_000..3_500).contains(&valid.len()));
    let back: HaltereAfferents = decode(&Bytes::copy_from_slice(&valid)).unwrap();
    assert_eq!(back, full_afferents());
    let mut refused = 0;
    for cut in 0..valid.len() {
        let r = decode_bounded::<HaltereAfferents>(&valid[..cut]).unwrap();
        assert!(r.is_err(), "truncated at {cut} of {} decoded", valid.len());
    }
    for bit in 0..valid.len() * 8 {
        let mut w = valid.clone();
        w[bit / 8] ^= 1 << (bit % 8);
        refused += usize::from(decode_bounded::<HaltereAfferents>(&w).unwrap().is_err());
    }
    eprintln!(
        "{} truncations refused; {} single-bit flips, {refused} refused",
        valid.len(),
        valid.len() * 8
    );
}

/// The counter sees allocations, so the bounds above are not vacuous: an
/// honest long sequence does allocate what it holds.
#[test]
fn the_counting_allocator_sees_what_a_decode_allocates() {
    let (v, peak) = measure(|| vec![0u8; 2 * MIB]);
    assert!(peak >= 2 * MIB, "{peak}");
    drop(v);
    let long: Vec<f64> = (0..100_000).map(f64::from).collect();
    let wire = Bytes::from(encode(&long, false));
    let (back, peak) = measure(|| decode::<Vec<f64>>(&wire));
    assert_eq!(back.unwrap(), long);
    assert!(
        (800_000..=bound(wire.len())).contains(&peak),
        "100 000 f64 decoded with {peak} bytes at peak"
    );
}

// ---------------------------------------------------------------------------
// The fuzz corpus (`fuzz/`, cargo-fuzz on nightly), replayed on stable.

/// Where `cargo fuzz run cdr_subscribed` keeps its corpus.
const FUZZ_CORPUS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../fuzz/corpus/cdr_subscribed");

/// Decodes `wire` as every subscribed type, each within the bound.
fn decode_as_every_type(wire: &[u8]) -> Result<usize, String> {
    let mut decoded = 0;
    macro_rules! each {
        ($($ty:ty),*) => {$(
            decoded += usize::from(
                decode_bounded::<$ty>(wire).map_err(|e| format!("{}: {e}", stringify!($ty)))?.is_ok(),
            );
        )*};
    }
    each!(
        Imu,
        HaltereAfferents,
        Odometry,
        Twist,
        WrenchStamped,
        Clock,
        NavCommand,
        ControlDebug,
        LockstepProgress,
        HaltereRateCycle
    );
    Ok(decoded)
}

#[test]
fn fuzz_corpus_decodes_within_bounds() {
    let mut files: Vec<_> = std::fs::read_dir(FUZZ_CORPUS)
        .unwrap_or_else(|e| panic!("{FUZZ_CORPUS}: {e}"))
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    assert!(files.len() > 100, "{} corpus files", files.len());
    let mut decoded = 0;
    for path in &files {
        let wire = std::fs::read(path).unwrap();
        decoded += decode_as_every_type(&wire).unwrap_or_else(|e| panic!("{path:?}: {e}"));
    }
    eprintln!(
        "fuzz corpus: {} inputs x 10 types, {decoded} decodes succeeded",
        files.len()
    );
}

/// Seeds for the fuzzer: valid encodings of each type, both byte orders.
/// `FUZZ_SEED_DIR=DIR cargo test -p haltere_msgs --test cdr_robustness --
/// --ignored write_fuzz_seeds`.
#[test]
#[ignore = "writes the fuzzer's seed inputs to $FUZZ_SEED_DIR"]
fn write_fuzz_seeds() {
    let dir = std::path::PathBuf::from(std::env::var("FUZZ_SEED_DIR").expect("FUZZ_SEED_DIR"));
    std::fs::create_dir_all(&dir).unwrap();
    let header = Header::new(Time { sec: 1, nanosec: 2 }, "base_link");
    let mut seeds: Vec<(&str, Vec<u8>, Vec<u8>)> = Vec::new();
    macro_rules! seed {
        ($name:expr, $value:expr) => {{
            let v = $value;
            seeds.push(($name, encode(&v, false), encode(&v, true)));
        }};
    }
    seed!(
        "imu",
        Imu {
            header: header.clone(),
            ..Imu::default()
        }
    );
    seed!("afferents", full_afferents());
    seed!(
        "odometry",
        Odometry {
            header: header.clone(),
            child_frame_id: "base_link".into(),
            ..Odometry::default()
        }
    );
    seed!("twist", Twist::default());
    seed!(
        "wrench_stamped",
        WrenchStamped {
            header: header.clone(),
            ..WrenchStamped::default()
        }
    );
    seed!("clock", Clock::default());
    seed!(
        "nav_command",
        NavCommand {
            header: header.clone(),
            active: true,
            ..NavCommand::default()
        }
    );
    seed!(
        "control_debug",
        ControlDebug {
            header: header.clone(),
            ..ControlDebug::default()
        }
    );
    seed!(
        "lockstep_progress",
        LockstepProgress {
            header: header.clone(),
            ..LockstepProgress::default()
        }
    );
    seed!(
        "rate_cycle",
        HaltereRateCycle {
            header,
            ..HaltereRateCycle::default()
        }
    );
    for (name, le, be) in seeds {
        std::fs::write(dir.join(format!("seed-{name}-le")), le).unwrap();
        std::fs::write(dir.join(format!("seed-{name}-be")), be).unwrap();
    }
}
