//! Bags that survive a crash (issue 12 §4), DDS-free:
//!
//! * a bag cut at many byte offsets (inside the header, at and inside
//!   chunks, inside message indexes, in the summary) is reindexed, and every
//!   message whose record is complete before the cut is there, exact, in
//!   order: with [`read_bag`], `rosbags` and `mcap` + `mcap-ros2-support`;
//!   for zstd chunks every message of every complete chunk (and those of
//!   the cut chunk's complete zstd blocks); `metadata.yaml` counts what is
//!   there, and so do `rosbags` and the MCAP statistics;
//! * a writer that dies without finishing (its memory dropped, as in a
//!   `kill -9`) loses exactly its open chunk;
//! * split bags (size, duration) list every file and read back whole;
//! * a complete bag is left byte for byte as it was.
//!
//! Needs the venv: `scripts/setup_python.sh`.

use std::path::{Path, PathBuf};
use std::process::Command;

use haltere_bag::cdr::to_cdr;
use haltere_bag::metadata::{MetadataFile, Qos};
use haltere_bag::reindex::ReindexOptions;
use haltere_bag::{
    read_bag, reindex, BagWriter, ChunkCompression, MsgType, TopicId, WriteSettings,
};
use haltere_msgs::{Header, Imu, Quaternion, Time, Vector3, Wrench, WrenchStamped};
use serde_json::Value;

const IMU: &str = "/fly/imu/truth";
const AFF: &str = "/fly/wrench";
/// Log time of message 0, ns.
const T0: u64 = 1_700_000_000_000_000_000;

/// One written message: topic, log time, payload, and its JSON value.
#[derive(Clone, Debug)]
struct Sent {
    topic: &'static str,
    log_ns: u64,
    cdr: Vec<u8>,
    value: Value,
}

fn stamp(ns: u64) -> Time {
    Time {
        sec: (ns / 1_000_000_000) as i32,
        nanosec: (ns % 1_000_000_000) as u32,
    }
}

/// A dyadic value of `k`: exact in binary and in a short decimal, so the
/// JSON round trip through Python (repr) and serde_json is exact too.
fn d(k: u64, m: u64, scale: f64) -> f64 {
    (k % m) as f64 * scale - (m as f64 * scale) / 2.0
}

fn imu(k: u64) -> Imu {
    Imu {
        header: Header::new(stamp(100_000_000_000 + k * 1_000_000), "base_link"),
        orientation: Quaternion {
            x: 0.0,
            y: 0.0,
            z: d(k, 997, 1.0 / 1024.0),
            w: d(k, 61, 1.0 / 64.0),
        },
        orientation_covariance: std::array::from_fn(|i| k as f64 + i as f64 * 0.125),
        angular_velocity: Vector3 {
            x: k as f64,
            y: d(k, 1009, 1.0 / 256.0),
            z: d(k * 7, 4093, 1.0 / 4096.0),
        },
        angular_velocity_covariance: [0.0; 9],
        linear_acceleration: Vector3 {
            x: 0.0,
            y: 0.0,
            z: 9.8125 + d(k, 33, 1.0 / 2048.0),
        },
        linear_acceleration_covariance: [-1.0; 9],
    }
}

fn wrench(k: u64) -> WrenchStamped {
    WrenchStamped {
        header: Header::new(stamp(100_000_000_000 + k * 6_666_667), "base_link"),
        wrench: Wrench {
            force: Vector3 {
                x: d(k, 101, 1.0 / 4096.0),
                y: -(k as f64) / 8.0,
                z: 1.25e-4,
            },
            torque: Vector3 {
                x: d(k, 13, 1.0 / 65_536.0),
                y: 0.0,
                z: -(k as f64),
            },
        },
    }
}

/// `ms` milliseconds of a 1 kHz Imu and a 150 Hz wrench stream, in log
/// time order.
fn stream(ms: u64) -> Vec<Sent> {
    let mut out = Vec::new();
    let mut aff = 0;
    for k in 0..ms {
        let t = T0 + k * 1_000_000;
        let m = imu(k);
        out.push(Sent {
            topic: IMU,
            log_ns: t,
            cdr: to_cdr(&m).unwrap(),
            value: serde_json::to_value(&m).unwrap(),
        });
        if k * 150 / 1000 >= aff {
            let a = wrench(aff);
            out.push(Sent {
                topic: AFF,
                log_ns: t + 500_000,
                cdr: to_cdr(&a).unwrap(),
                value: serde_json::to_value(&a).unwrap(),
            });
            aff += 1;
        }
    }
    out
}

/// Writes `msgs` into a new bag `dir` (not finished).
fn write(dir: &Path, settings: WriteSettings, msgs: &[Sent]) -> BagWriter {
    write_ids(dir, settings, msgs).0
}

/// [`write`], also giving the IMU topic's id.
fn write_ids(dir: &Path, settings: WriteSettings, msgs: &[Sent]) -> (BagWriter, TopicId) {
    let mut w = BagWriter::create_with(dir, settings).unwrap();
    let imu = w
        .add_topic(IMU, MsgType::Imu, vec![Qos::reliable_volatile(10)])
        .unwrap();
    let aff = w
        .add_topic(
            AFF,
            MsgType::WrenchStamped,
            vec![Qos::reliable_volatile(10)],
        )
        .unwrap();
    for m in msgs {
        let id = if m.topic == IMU { imu } else { aff };
        w.write(id, m.log_ns, m.log_ns, &m.cdr).unwrap();
    }
    (w, imu)
}

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .ancestors()
        .nth(2)
        .unwrap()
        .to_path_buf()
}

/// `read_bag.py DIR...` with the venv's Python (fails, never skips,
/// without it): one JSON value per directory.
fn python_read(dirs: &[PathBuf]) -> Vec<Value> {
    let python = repo_root().join(".venv/bin/python");
    assert!(
        python.exists(),
        "the Python venv is missing ({} not found); create it with scripts/setup_python.sh",
        python.display()
    );
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/py/read_bag.py");
    let out = Command::new("timeout")
        .args(["-k", "5", "300"])
        .arg(python)
        .arg(script)
        .args(dirs)
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .output()
        .expect("run Python");
    assert!(
        out.status.success(),
        "read_bag.py failed ({}):\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    let all = if dirs.len() == 1 {
        vec![v]
    } else {
        v.as_array().unwrap().clone()
    };
    assert!(!dirs.is_empty());
    assert_eq!(all.len(), dirs.len(), "one reading per bag");
    all
}

fn metadata(dir: &Path) -> MetadataFile {
    serde_norway::from_str(&std::fs::read_to_string(dir.join("metadata.yaml")).unwrap()).unwrap()
}

/// The bag in `dir` holds exactly `expected` (in log-time order): ours,
/// metadata.yaml; the Python side is checked by [`check_python`].
fn check_ours(dir: &Path, expected: &[Sent]) {
    let bag = read_bag(dir).unwrap();
    assert_eq!(bag.messages.len(), expected.len(), "{}", dir.display());
    for (i, (got, want)) in bag.messages.iter().zip(expected).enumerate() {
        assert_eq!(bag.topics[got.topic].name, want.topic, "message {i}");
        assert_eq!(got.log_time_ns, want.log_ns, "message {i}");
        assert_eq!(got.data, want.cdr, "message {i}: payload");
    }
    let meta = metadata(dir);
    let info = &meta.rosbag2_bagfile_information;
    assert_eq!(info.message_count, expected.len() as u64);
    for t in &info.topics_with_message_count {
        let n = expected
            .iter()
            .filter(|m| m.topic == t.topic_metadata.name)
            .count() as u64;
        assert_eq!(t.message_count, n, "{}", t.topic_metadata.name);
    }
    assert_eq!(
        info.files.iter().map(|f| f.message_count).sum::<u64>(),
        expected.len() as u64
    );
    if let (Some(first), Some(last)) = (expected.first(), expected.last()) {
        assert_eq!(info.starting_time.nanoseconds_since_epoch, first.log_ns);
        assert_eq!(info.duration.nanoseconds, last.log_ns - first.log_ns);
    }
}

/// `rosbags` and `mcap` decode exactly `expected`, per topic in order, and
/// count what metadata.yaml counts; every chunk has message indexes.
fn check_python(py: &Value, dir: &Path, expected: &[Sent]) {
    let meta = metadata(dir);
    let info = &meta.rosbag2_bagfile_information;
    for reader in ["rosbags", "mcap"] {
        for topic in [IMU, AFF] {
            let want: Vec<&Value> = expected
                .iter()
                .filter(|m| m.topic == topic)
                .map(|m| &m.value)
                .collect();
            let got: Vec<&Value> = py[reader][topic]["messages"]
                .as_array()
                .map(|a| a.iter().collect())
                .unwrap_or_default();
            assert_eq!(
                got.len(),
                want.len(),
                "{reader} {topic} in {}",
                dir.display()
            );
            for (i, (g, w)) in got.iter().zip(&want).enumerate() {
                assert_eq!(g, w, "{reader} {topic} message {i} in {}", dir.display());
            }
        }
    }
    let ri = &py["rosbags_info"];
    assert_eq!(ri["message_count"], info.message_count, "rosbags count");
    for t in &info.topics_with_message_count {
        assert_eq!(
            ri["topics"][&t.topic_metadata.name], t.message_count,
            "rosbags {}",
            t.topic_metadata.name
        );
    }
    if let Some(first) = expected.first() {
        assert_eq!(ri["start_time"], first.log_ns, "rosbags start");
    }
    let files = py["mcap_info"].as_array().unwrap();
    assert_eq!(files.len(), info.files.len());
    for (f, fi) in files.iter().zip(&info.files) {
        assert_eq!(f["name"], fi.path.as_str());
        assert_eq!(f["message_count"], fi.message_count, "{}", fi.path);
        assert_eq!(f["chunk_indexes"], f["chunk_count"], "{}", fi.path);
        assert_eq!(
            f["with_message_indexes"], f["chunk_count"],
            "{}: every chunk has message indexes",
            fi.path
        );
    }
}

/// Byte ranges of a complete single-file bag: (chunk start, chunk end, the
/// end offset of each message record in it, in order, for uncompressed
/// chunks).
struct Layout {
    data_end: u64,
    chunks: Vec<(u64, u64, Vec<u64>)>,
}

fn layout(file: &Path) -> Layout {
    let buf = std::fs::read(file).unwrap();
    let summary = mcap::Summary::read(&buf).unwrap().unwrap();
    let mut chunks = Vec::new();
    for ci in &summary.chunk_indexes {
        let mut ends = Vec::new();
        let idx = summary.read_message_indexes(&buf, ci).unwrap();
        assert!(!idx.is_empty(), "a chunk without message indexes");
        let records_start = ci.compressed_data_offset().unwrap();
        let data = &buf[records_start as usize..(records_start + ci.compressed_size) as usize];
        for entries in idx.values() {
            for e in entries {
                let len = u64::from_le_bytes(
                    data[e.offset as usize + 1..e.offset as usize + 9]
                        .try_into()
                        .unwrap(),
                );
                ends.push(records_start + e.offset + 9 + len);
            }
        }
        ends.sort();
        chunks.push((
            ci.chunk_start_offset,
            ci.chunk_start_offset + ci.chunk_length,
            ends,
        ));
    }
    let data_end = chunks.last().map(|c| c.1).unwrap();
    Layout { data_end, chunks }
}

/// A copy of the bag `src` (one MCAP file, no metadata.yaml) cut at `cut`.
fn cut_copy(src: &Path, file: &str, cut: u64, dst: &Path) {
    std::fs::create_dir_all(dst).unwrap();
    let bytes = std::fs::read(src.join(file)).unwrap();
    std::fs::write(dst.join(file), &bytes[..cut as usize]).unwrap();
}

#[test]
fn uncompressed_bag_cut_anywhere_keeps_every_complete_message() {
    let tmp = tempfile::tempdir().unwrap();
    let src = tmp.path().join("cutme");
    let msgs = stream(600);
    let w = write(
        &src,
        WriteSettings {
            chunk_size: 4096,
            ..WriteSettings::default()
        },
        &msgs,
    );
    w.finish().unwrap();
    let file = "cutme_0.mcap";
    let lay = layout(&src.join(file));
    assert!(lay.chunks.len() > 20, "{} chunks", lay.chunks.len());
    let total = std::fs::metadata(src.join(file)).unwrap().len();
    let first = lay.chunks[0].0;
    let (c5s, c5e, ref c5) = lay.chunks[5];
    let c6s = lay.chunks[6].0;
    let mut cuts = vec![
        first,                 // schemas and channels only
        first + 30,            // inside the first chunk's header
        c5s + (c5e - c5s) / 3, // inside chunk 5's records
        c5[c5.len() / 2],      // at a message record's end
        c5[c5.len() / 2] + 1,  // one byte into the next record
        c5e,                   // chunk 5 complete, its message indexes not
        (c5e + c6s) / 2,       // inside its message indexes
        c6s,                   // before chunk 6
        lay.data_end + 5,      // inside the summary
        total - 1,             // the last magic byte missing
    ];
    cuts.sort();
    cuts.dedup();
    // Message i of the stream ends at byte `ends[i]`.
    let ends: Vec<u64> = lay.chunks.iter().flat_map(|c| c.2.clone()).collect();
    assert_eq!(ends.len(), msgs.len());
    let mut dirs = Vec::new();
    let mut expect = Vec::new();
    for cut in cuts {
        let dir = tmp.path().join(format!("cut_{cut}"));
        cut_copy(&src, file, cut, &dir);
        let r = reindex(&dir, &ReindexOptions::default()).unwrap();
        assert_eq!(r.files.len(), 1);
        assert!(r.files[0].rewritten && !r.files[0].complete, "cut {cut}");
        let k = ends.iter().filter(|e| **e <= cut).count();
        let in_chunks: usize = lay
            .chunks
            .iter()
            .filter(|c| c.1 <= cut)
            .map(|c| c.2.len())
            .sum();
        assert_eq!(
            r.files[0].salvaged_messages as usize,
            k - in_chunks,
            "cut {cut}: {:?}",
            r.files[0].problems
        );
        eprintln!(
            "cut at {cut} of {total}: {k} messages kept ({} from the cut chunk)",
            k - in_chunks
        );
        check_ours(&dir, &msgs[..k]);
        // Reindexing again finds a complete bag and changes nothing.
        let again = reindex(&dir, &ReindexOptions::default()).unwrap();
        assert!(again.files[0].complete, "cut {cut}: {:?}", again.files[0]);
        assert_eq!(again.metadata, r.metadata);
        dirs.push(dir);
        expect.push(k);
    }
    for ((py, dir), k) in python_read(&dirs).iter().zip(&dirs).zip(expect) {
        check_python(py, dir, &msgs[..k]);
    }
}

#[test]
fn zstd_bag_cut_inside_chunks_keeps_every_complete_chunk() {
    let tmp = tempfile::tempdir().unwrap();
    let src = tmp.path().join("zcut");
    let msgs = stream(800);
    let w = write(
        &src,
        WriteSettings {
            chunk_size: 16 * 1024,
            compression: ChunkCompression::Zstd,
            ..WriteSettings::default()
        },
        &msgs,
    );
    w.finish().unwrap();
    let file = "zcut_0.mcap";
    let buf = std::fs::read(src.join(file)).unwrap();
    let summary = mcap::Summary::read(&buf).unwrap().unwrap();
    let chunks: Vec<(u64, u64, usize)> = summary
        .chunk_indexes
        .iter()
        .map(|ci| {
            assert_eq!(ci.compression, "zstd");
            let n = summary
                .read_message_indexes(&buf, ci)
                .unwrap()
                .values()
                .map(Vec::len)
                .sum();
            (
                ci.chunk_start_offset,
                ci.chunk_start_offset + ci.chunk_length,
                n,
            )
        })
        .collect();
    assert!(chunks.len() >= 4, "{} chunks", chunks.len());
    let mut dirs = Vec::new();
    let mut kept = Vec::new();
    for (j, frac) in [(1usize, 0.1), (2, 0.5), (3, 0.95)] {
        let (s, e, _) = chunks[j];
        let cut = s + ((e - s) as f64 * frac) as u64;
        let dir = tmp.path().join(format!("zcut_{cut}"));
        cut_copy(&src, file, cut, &dir);
        let r = reindex(&dir, &ReindexOptions::default()).unwrap();
        let f = &r.files[0];
        let complete: usize = chunks[..j].iter().map(|c| c.2).sum();
        assert_eq!(f.chunks as usize, j);
        assert!(f.messages as usize >= complete, "cut {cut}: {f:?}");
        assert!(
            (f.messages as usize) < complete + chunks[j].2,
            "cut {cut}: {f:?}"
        );
        eprintln!(
            "zstd cut at {cut} ({:.0} % into chunk {j}): {} messages kept, {} of them from the cut chunk",
            frac * 100.0,
            f.messages,
            f.salvaged_messages
        );
        let k = f.messages as usize;
        check_ours(&dir, &msgs[..k]);
        dirs.push(dir);
        kept.push(k);
    }
    // A chunk of 16 KiB is one zstd block, so nothing of a cut one can be
    // decoded. A chunk larger than a zstd block (128 KiB uncompressed)
    // gives its complete blocks' messages.
    let big = tmp.path().join("zbig");
    let msgs_big = stream(1600);
    write(
        &big,
        settings(512 * 1024, ChunkCompression::Zstd),
        &msgs_big,
    )
    .finish()
    .unwrap();
    let buf = std::fs::read(big.join("zbig_0.mcap")).unwrap();
    let ci = &mcap::Summary::read(&buf).unwrap().unwrap().chunk_indexes[0];
    let cut = ci.chunk_start_offset + ci.chunk_length * 9 / 10;
    let dir = tmp.path().join("zbig_cut");
    cut_copy(&big, "zbig_0.mcap", cut, &dir);
    let r = reindex(&dir, &ReindexOptions::default()).unwrap();
    let f = &r.files[0];
    eprintln!(
        "zstd 512 KiB chunk cut at 90 %: {} messages recovered from it",
        f.salvaged_messages
    );
    assert_eq!(f.chunks, 0);
    assert!(f.salvaged_messages >= 300, "{f:?}");
    let k = f.messages as usize;
    check_ours(&dir, &msgs_big[..k]);
    dirs.push(dir);
    let py = python_read(&dirs);
    for (i, (py, dir)) in py.iter().zip(&dirs).enumerate() {
        let expected = if i < kept.len() {
            &msgs[..kept[i]]
        } else {
            &msgs_big[..k]
        };
        check_python(py, dir, expected);
        assert_eq!(py["mcap_info"][0]["compression"][0], "zstd");
    }
}

#[test]
fn a_writer_that_dies_loses_only_its_open_chunk() {
    let tmp = tempfile::tempdir().unwrap();
    for compression in [ChunkCompression::None, ChunkCompression::Zstd] {
        let dir = tmp.path().join(format!("died_{compression}"));
        let msgs = stream(1000);
        let (mut w, imu) = write_ids(
            &dir,
            WriteSettings {
                chunk_size: 8192,
                compression,
                ..WriteSettings::default()
            },
            &msgs[..700],
        );
        // A timed flush, as the recorder's, then more messages: one chunk
        // fills and closes, the next stays open.
        w.flush().unwrap();
        let flushed = w.closed_message_count();
        assert_eq!(flushed, 700);
        let more: Vec<Sent> = msgs[700..]
            .iter()
            .filter(|m| m.topic == IMU)
            .cloned()
            .collect();
        let mut written = 0;
        for m in &more {
            w.write(imu, m.log_ns, m.log_ns, &m.cdr).unwrap();
            written += 1;
            if w.closed_message_count() > flushed && written >= 40 {
                break;
            }
        }
        let closed = w.closed_message_count();
        assert!(closed > flushed, "a full chunk closed by size");
        let open = 700 + written - closed;
        assert!(open > 0);
        // The process dies: nothing in its memory reaches the file.
        std::mem::forget(w);
        let r = reindex(&dir, &ReindexOptions::default()).unwrap();
        assert_eq!(
            r.files[0].messages, closed,
            "{compression}: every closed chunk and nothing else"
        );
        let expected: Vec<Sent> = msgs[..700]
            .iter()
            .chain(&more)
            .take(closed as usize)
            .cloned()
            .collect();
        check_ours(&dir, &expected);
        eprintln!(
            "{compression}: {} written, {closed} in closed chunks kept, {open} lost with the open chunk",
            700 + written
        );
    }
}

fn settings(chunk: u64, compression: ChunkCompression) -> WriteSettings {
    WriteSettings {
        chunk_size: chunk,
        compression,
        ..WriteSettings::default()
    }
}

#[test]
fn split_bags_list_every_file_and_read_back_whole() {
    let tmp = tempfile::tempdir().unwrap();
    let msgs = stream(2000);
    let by_size = tmp.path().join("by_size");
    let max = 128 * 1024;
    let w = write(
        &by_size,
        WriteSettings {
            max_bag_size: Some(max),
            ..settings(8192, ChunkCompression::None)
        },
        &msgs,
    );
    let s = w.finish().unwrap();
    assert!(s.files.len() >= 4, "{:?}", s.files);
    for (i, f) in s.files.iter().enumerate() {
        assert_eq!(f, &format!("by_size_{i}.mcap"));
        let len = std::fs::metadata(by_size.join(f)).unwrap().len();
        // The limit counts chunks; the summary and the last message
        // indexes come on top.
        assert!(len <= max + 16 * 1024, "{f}: {len} bytes");
    }
    check_ours(&by_size, &msgs);

    let by_time = tmp.path().join("by_time");
    let w = write(
        &by_time,
        WriteSettings {
            max_bag_duration_ns: Some(500_000_000),
            ..settings(16 * 1024, ChunkCompression::Zstd)
        },
        &msgs,
    );
    let s = w.finish().unwrap();
    assert_eq!(s.files.len(), 4, "2 s in 0.5 s files: {:?}", s.files);
    let meta = metadata(&by_time);
    for f in &meta.rosbag2_bagfile_information.files {
        assert!(f.duration.nanoseconds < 500_000_000, "{f:?}");
    }
    check_ours(&by_time, &msgs);

    // A split bag whose recorder died in its third file.
    let died = tmp.path().join("died_split");
    let w = write(
        &died,
        WriteSettings {
            max_bag_duration_ns: Some(500_000_000),
            ..settings(8192, ChunkCompression::None)
        },
        &msgs[..msgs.len() * 5 / 8],
    );
    let closed = w.closed_message_count() as usize;
    assert_eq!(w.file_names().len(), 3);
    std::mem::forget(w);
    let r = reindex(&died, &ReindexOptions::default()).unwrap();
    assert!(r.files[0].complete && r.files[1].complete, "{:?}", r.files);
    assert!(r.files[2].rewritten);
    check_ours(&died, &msgs[..closed]);

    let dirs = [by_size.clone(), by_time.clone(), died.clone()];
    let py = python_read(&dirs);
    check_python(&py[0], &by_size, &msgs);
    check_python(&py[1], &by_time, &msgs);
    check_python(&py[2], &died, &msgs[..closed]);
}

#[test]
fn a_complete_bag_is_left_as_it_was() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("whole");
    let msgs = stream(300);
    write(&dir, settings(4096, ChunkCompression::Zstd), &msgs)
        .finish()
        .unwrap();
    let before = std::fs::read(dir.join("whole_0.mcap")).unwrap();
    let written = metadata(&dir);
    std::fs::remove_file(dir.join("metadata.yaml")).unwrap();
    let r = reindex(&dir, &ReindexOptions::default()).unwrap();
    assert!(r.files[0].complete && !r.files[0].rewritten);
    assert_eq!(std::fs::read(dir.join("whole_0.mcap")).unwrap(), before);
    assert_eq!(
        metadata(&dir),
        written,
        "reindex rebuilds what the writer wrote"
    );
}

#[test]
fn reindex_refuses_what_is_not_a_bag() {
    let tmp = tempfile::tempdir().unwrap();
    let e = reindex(&tmp.path().join("nope"), &ReindexOptions::default()).unwrap_err();
    assert!(e.to_string().contains("no such directory"), "{e}");
    let e = reindex(tmp.path(), &ReindexOptions::default()).unwrap_err();
    assert!(e.to_string().contains("no .mcap file"), "{e}");
    std::fs::write(tmp.path().join("x.mcap"), b"not an mcap file at all").unwrap();
    let e = reindex(tmp.path(), &ReindexOptions::default()).unwrap_err();
    assert!(e.to_string().contains("not an MCAP file"), "{e}");
    let e = reindex(&tmp.path().join("x.mcap"), &ReindexOptions::default()).unwrap_err();
    assert!(e.to_string().contains("not a directory"), "{e}");
}

#[test]
fn a_damaged_chunk_is_skipped_and_the_rest_kept() {
    let tmp = tempfile::tempdir().unwrap();
    let src = tmp.path().join("torn");
    let msgs = stream(300);
    write(&src, settings(4096, ChunkCompression::None), &msgs)
        .finish()
        .unwrap();
    let file = src.join("torn_0.mcap");
    let lay = layout(&file);
    let (s, e, ref ends) = lay.chunks[3];
    let mut bytes = std::fs::read(&file).unwrap();
    bytes[((s + e) / 2) as usize] ^= 0x5a; // a torn page inside chunk 3's records
    std::fs::write(&file, &bytes).unwrap();
    std::fs::remove_file(src.join("metadata.yaml")).unwrap();
    let r = reindex(&src, &ReindexOptions::default()).unwrap();
    let f = &r.files[0];
    assert_eq!(f.damaged_chunks, 1, "{f:?}");
    assert!(f.rewritten && !f.complete);
    let before: usize = lay.chunks[..3].iter().map(|c| c.2.len()).sum();
    let expected: Vec<Sent> = msgs[..before]
        .iter()
        .chain(&msgs[before + ends.len()..])
        .cloned()
        .collect();
    check_ours(&src, &expected);
}

#[test]
fn reading_a_cut_bag_says_to_reindex() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("unread");
    let msgs = stream(100);
    let mut w = write(&dir, settings(4096, ChunkCompression::None), &msgs);
    w.flush().unwrap();
    std::mem::forget(w);
    let e = read_bag(&dir).unwrap_err().to_string();
    assert!(e.contains("haltere reindex"), "{e}");
    reindex(&dir, &ReindexOptions::default()).unwrap();
    assert_eq!(read_bag(&dir).unwrap().messages.len(), msgs.len());
}
