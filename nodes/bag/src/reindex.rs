//! [`reindex`]: rebuilds `metadata.yaml` and the MCAP summaries of a
//! rosbag2 MCAP directory from whatever MCAP data is there, as
//! `ros2 bag reindex` does, including files cut off by a crash.
//!
//! Each `*.mcap` file of the directory (numbered files in the order of
//! their number) is read from the start, record by record:
//!
//! * every complete chunk whose CRC matches is kept whole, with the
//!   schemas, channels and messages in it and around it;
//! * a chunk that the file ends inside of (the chunk being written when the
//!   recorder died, or a file cut at any byte) gives every message record
//!   that is complete in it: its bytes are decompressed as far as they go
//!   (uncompressed chunks, and zstd chunks up to the last complete zstd
//!   block) and parsed record by record; only whole records are kept;
//! * a complete chunk that fails its CRC or does not decode is skipped and
//!   counted (`damaged_chunks`); reading goes on after it;
//! * the first record that is cut off, or whose framing does not parse,
//!   ends the file; the bytes from there on are counted as the unreadable
//!   tail.
//!
//! A file that ends with a footer and its magic and reads without damage is
//! left as it is. Any other file is rewritten, through a temporary file and
//! a rename, as a complete MCAP (same schema and channel ids, same
//! messages with their log and publish times and sequence numbers, chunks
//! of the original compression with message indexes, and a summary with
//! statistics, chunk indexes, schemas and channels, plus the `rosbag2`
//! metadata record), optionally keeping the original as `NAME.mcap.orig`.
//! Then `metadata.yaml` is written from what was read: every file, every
//! topic with its type, count and offered QoS (from the channel metadata),
//! start time and duration.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use mcap::records::{op, MessageHeader, Record};

use crate::metadata::{self, FileInfo, MetadataFile, TopicMetadata, TopicWithCount};
use crate::writer::{
    bag_metadata, io, mcap_options, sync_dir, write_metadata_yaml, BagError, ChunkCompression,
    WriteSettings, CHUNK_SIZE, MESSAGE_RECORD_OVERHEAD,
};

/// What to do.
#[derive(Debug, Clone, PartialEq)]
pub struct ReindexOptions {
    /// Only read and report; write nothing.
    pub dry_run: bool,
    /// Keep each rewritten file's original as `NAME.mcap.orig`.
    pub keep_original: bool,
    /// Uncompressed chunk size of rewritten files, bytes.
    pub chunk_size: u64,
}

impl Default for ReindexOptions {
    fn default() -> Self {
        ReindexOptions {
            dry_run: false,
            keep_original: false,
            chunk_size: CHUNK_SIZE,
        }
    }
}

/// What was found in one MCAP file.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FileReport {
    /// File name, relative to the bag directory.
    pub name: String,
    /// Its size before reindexing, bytes.
    pub bytes: u64,
    /// It had a summary and footer and read without damage: left as it was.
    pub complete: bool,
    /// It was rewritten with a summary (false in a dry run).
    pub rewritten: bool,
    /// Messages read (and kept).
    pub messages: u64,
    /// Complete chunks read.
    pub chunks: u64,
    /// Messages recovered from a chunk the file ends inside of.
    pub salvaged_messages: u64,
    /// Complete chunks skipped (bad CRC, undecodable or unsupported
    /// compression).
    pub damaged_chunks: u64,
    /// Bytes from the first unreadable record to the end of the file.
    pub unreadable_tail: u64,
    /// Messages whose channel was never defined (dropped).
    pub orphan_messages: u64,
    /// What ended the reading early, or damage found.
    pub problems: Vec<String>,
    /// Log-time range of the messages kept.
    pub first_ns: Option<u64>,
    pub last_ns: u64,
    /// Chunk compression found (of the first chunk).
    pub compression: Option<ChunkCompression>,
}

/// What [`reindex`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct ReindexReport {
    pub dir: PathBuf,
    /// Every MCAP file, in bag order (files with no MCAP record at all are
    /// reported but left out of the metadata).
    pub files: Vec<FileReport>,
    /// The `metadata.yaml` written (or that would be written in a dry run).
    pub metadata: MetadataFile,
}

#[derive(Debug, Clone)]
struct SchemaDef {
    name: String,
    encoding: String,
    data: Vec<u8>,
}

#[derive(Debug, Clone)]
struct ChannelDef {
    schema_id: u16,
    topic: String,
    message_encoding: String,
    metadata: BTreeMap<String, String>,
}

/// Schemas and channels met so far in one file, and per-channel counts.
#[derive(Default)]
struct Defs {
    schemas: BTreeMap<u16, SchemaDef>,
    channels: BTreeMap<u16, ChannelDef>,
    /// Channel ids in order of definition.
    channel_order: Vec<u16>,
    counts: BTreeMap<u16, u64>,
    rosbag2_record: Option<BTreeMap<String, String>>,
}

/// Where a scan sends what it reads.
trait Sink {
    fn message(&mut self, defs: &Defs, header: &MessageHeader, data: &[u8])
        -> Result<(), BagError>;
    fn metadata(&mut self, record: &mcap::records::Metadata) -> Result<(), BagError>;
    /// The compression of the first chunk, before its messages.
    fn compression(&mut self, _: ChunkCompression) {}
}

struct CountOnly;

impl Sink for CountOnly {
    fn message(&mut self, _: &Defs, _: &MessageHeader, _: &[u8]) -> Result<(), BagError> {
        Ok(())
    }
    fn metadata(&mut self, _: &mcap::records::Metadata) -> Result<(), BagError> {
        Ok(())
    }
}

/// Writes what is read into a new MCAP file.
struct Rewriter {
    path: PathBuf,
    settings: WriteSettings,
    mcap: Option<mcap::Writer<BufWriter<File>>>,
    handle: Option<File>,
    schemas_added: Vec<u16>,
    channels_added: Vec<u16>,
    open_bytes: u64,
    metadata: Vec<mcap::records::Metadata>,
}

impl Rewriter {
    fn new(path: PathBuf, chunk_size: u64) -> Rewriter {
        Rewriter {
            path,
            settings: WriteSettings {
                chunk_size,
                ..WriteSettings::default()
            },
            mcap: None,
            handle: None,
            schemas_added: Vec::new(),
            channels_added: Vec::new(),
            open_bytes: 0,
            metadata: Vec::new(),
        }
    }

    fn writer(&mut self) -> Result<&mut mcap::Writer<BufWriter<File>>, BagError> {
        if self.mcap.is_none() {
            let file = File::create(&self.path).map_err(io(&self.path))?;
            self.handle = Some(file.try_clone().map_err(io(&self.path))?);
            self.mcap = Some(mcap_options(&self.settings).create(BufWriter::new(file))?);
        }
        Ok(self.mcap.as_mut().expect("created above"))
    }

    fn ensure_channel(&mut self, defs: &Defs, id: u16) -> Result<(), BagError> {
        if self.channels_added.contains(&id) {
            return Ok(());
        }
        let c = &defs.channels[&id];
        if c.schema_id != 0 && !self.schemas_added.contains(&c.schema_id) {
            if let Some(s) = defs.schemas.get(&c.schema_id) {
                self.writer()?
                    .add_schema_with_id(c.schema_id, &s.name, &s.encoding, &s.data)?;
                self.schemas_added.push(c.schema_id);
            }
        }
        let schema_id = if self.schemas_added.contains(&c.schema_id) {
            c.schema_id
        } else {
            0
        };
        self.writer()?.add_channel_with_id(
            id,
            schema_id,
            &c.topic,
            &c.message_encoding,
            &c.metadata,
        )?;
        self.channels_added.push(id);
        Ok(())
    }

    /// Adds the channels that had no message, writes the summary and
    /// fsyncs the file.
    fn finish(
        mut self,
        defs: &Defs,
        compression: ChunkCompression,
        meta: &MetadataFile,
    ) -> Result<(), BagError> {
        if self.mcap.is_none() {
            self.settings.compression = compression;
        }
        for id in &defs.channel_order {
            self.ensure_channel(defs, *id)?;
        }
        let metadata = std::mem::take(&mut self.metadata);
        let w = self.writer()?;
        for m in &metadata {
            w.write_metadata(m)?;
        }
        let inner = serde_norway::to_string(&meta.rosbag2_bagfile_information)?;
        let mut record = BTreeMap::new();
        record.insert("serialized_metadata".to_owned(), inner);
        w.write_metadata(&mcap::records::Metadata {
            name: "rosbag2".into(),
            metadata: record,
        })?;
        w.finish()?;
        let mut inner = self.mcap.take().expect("created").into_inner();
        inner.flush().map_err(io(&self.path))?;
        if let Some(h) = &self.handle {
            h.sync_all().map_err(io(&self.path))?;
        }
        Ok(())
    }
}

impl Sink for Rewriter {
    fn message(
        &mut self,
        defs: &Defs,
        header: &MessageHeader,
        data: &[u8],
    ) -> Result<(), BagError> {
        self.ensure_channel(defs, header.channel_id)?;
        let record = MESSAGE_RECORD_OVERHEAD + data.len() as u64;
        let chunk_size = self.settings.chunk_size;
        if self.open_bytes > 0 && self.open_bytes + record > chunk_size {
            self.writer()?.flush()?;
            self.open_bytes = 0;
        }
        self.writer()?.write_to_known_channel(header, data)?;
        self.open_bytes += record;
        Ok(())
    }

    fn metadata(&mut self, record: &mcap::records::Metadata) -> Result<(), BagError> {
        self.metadata.push(record.clone());
        Ok(())
    }

    fn compression(&mut self, c: ChunkCompression) {
        if self.mcap.is_none() {
            self.settings.compression = c;
        }
    }
}

/// Reads a file record by record (see the module docs).
struct Scan<'a, S: Sink> {
    r: BufReader<File>,
    path: &'a Path,
    remaining: u64,
    defs: Defs,
    report: FileReport,
    sink: &'a mut S,
    footer: bool,
}

fn le_u64(b: &[u8]) -> u64 {
    u64::from_le_bytes(b[..8].try_into().expect("8 bytes"))
}

fn le_u32(b: &[u8]) -> u32 {
    u32::from_le_bytes(b[..4].try_into().expect("4 bytes"))
}

fn opcode_name(op: u8) -> String {
    let name = match op {
        op::HEADER => "header",
        op::FOOTER => "footer",
        op::SCHEMA => "schema",
        op::CHANNEL => "channel",
        op::MESSAGE => "message",
        op::CHUNK => "chunk",
        op::MESSAGE_INDEX => "message index",
        op::CHUNK_INDEX => "chunk index",
        op::ATTACHMENT => "attachment",
        op::ATTACHMENT_INDEX => "attachment index",
        op::STATISTICS => "statistics",
        op::METADATA => "metadata",
        op::METADATA_INDEX => "metadata index",
        op::SUMMARY_OFFSET => "summary offset",
        op::DATA_END => "data end",
        _ => return format!("record of opcode {op:#04x}"),
    };
    name.to_owned()
}

impl<S: Sink> Scan<'_, S> {
    fn read(&mut self, n: u64) -> Result<Vec<u8>, BagError> {
        let mut buf = vec![0; n as usize];
        self.r.read_exact(&mut buf).map_err(io(self.path))?;
        self.remaining -= n;
        Ok(buf)
    }

    /// Handles one record outside or inside a chunk.
    fn record(&mut self, record: Record<'_>) -> Result<(), BagError> {
        match record {
            Record::Schema { header, data } => {
                self.defs
                    .schemas
                    .entry(header.id)
                    .or_insert_with(|| SchemaDef {
                        name: header.name,
                        encoding: header.encoding,
                        data: data.into_owned(),
                    });
            }
            Record::Channel(c) if !self.defs.channels.contains_key(&c.id) => {
                self.defs.channel_order.push(c.id);
                self.defs.channels.insert(
                    c.id,
                    ChannelDef {
                        schema_id: c.schema_id,
                        topic: c.topic,
                        message_encoding: c.message_encoding,
                        metadata: c.metadata,
                    },
                );
            }
            Record::Message { header, data } => self.message(&header, &data)?,
            Record::Metadata(m) => {
                if m.name == "rosbag2" {
                    self.defs.rosbag2_record = Some(m.metadata);
                } else {
                    self.sink.metadata(&m)?;
                }
            }
            Record::Footer(_) => self.footer = true,
            _ => {}
        }
        Ok(())
    }

    fn message(&mut self, header: &MessageHeader, data: &[u8]) -> Result<(), BagError> {
        if !self.defs.channels.contains_key(&header.channel_id) {
            self.report.orphan_messages += 1;
            return Ok(());
        }
        self.sink.message(&self.defs, header, data)?;
        *self.defs.counts.entry(header.channel_id).or_insert(0) += 1;
        let r = &mut self.report;
        r.messages += 1;
        r.first_ns = Some(
            r.first_ns
                .map_or(header.log_time, |t| t.min(header.log_time)),
        );
        r.last_ns = r.last_ns.max(header.log_time);
        Ok(())
    }

    fn note_compression(&mut self, name: &str) {
        if self.report.compression.is_none() {
            self.report.compression = ChunkCompression::from_mcap_name(name);
            if let Some(c) = self.report.compression {
                self.sink.compression(c);
            }
        }
    }

    /// A complete chunk: kept whole if it decodes and its CRC matches.
    fn chunk(&mut self, offset: u64, body: &[u8]) -> Result<(), BagError> {
        let (header, data) = match mcap::read::parse_record(op::CHUNK, body) {
            Ok(Record::Chunk { header, data }) => (header, data),
            Ok(_) => unreachable!("parse_record(CHUNK) gives a chunk"),
            Err(e) => {
                self.report.damaged_chunks += 1;
                self.report
                    .problems
                    .push(format!("chunk at byte {offset}: {e}; skipped"));
                return Ok(());
            }
        };
        self.note_compression(&header.compression);
        let records: Result<Vec<Record<'static>>, mcap::McapError> =
            match mcap::read::ChunkReader::new(header.clone(), &data) {
                Ok(reader) => reader.map(|r| r.map(Record::into_owned)).collect(),
                Err(e) => Err(e),
            };
        match records {
            Ok(records) => {
                self.report.chunks += 1;
                for r in records {
                    self.record(r)?;
                }
            }
            Err(e) => {
                self.report.damaged_chunks += 1;
                self.report.problems.push(format!(
                    "chunk at byte {offset} ({} compression): {e}; skipped",
                    if header.compression.is_empty() {
                        "no"
                    } else {
                        &header.compression
                    }
                ));
            }
        }
        Ok(())
    }

    /// The chunk the file ends inside of: every complete record in the
    /// part that is there.
    fn cut_chunk(&mut self, offset: u64, declared: u64, body: &[u8]) -> Result<(), BagError> {
        const FIXED: usize = 8 + 8 + 8 + 4 + 4;
        let mut problem = format!(
            "the file ends inside the chunk at byte {offset} ({} of its {} bytes are there)",
            body.len(),
            if declared == u64::MAX {
                "unwritten".to_owned()
            } else {
                declared.to_string()
            }
        );
        if body.len() < FIXED {
            self.report.problems.push(problem + "; its header is cut");
            return Ok(());
        }
        let clen = le_u32(&body[28..32]) as usize;
        let header_len = FIXED + clen + 8;
        if body.len() < header_len {
            self.report.problems.push(problem + "; its header is cut");
            return Ok(());
        }
        let compression = String::from_utf8_lossy(&body[FIXED..FIXED + clen]).into_owned();
        self.note_compression(&compression);
        let compressed_size = le_u64(&body[FIXED + clen..]);
        let mut data = &body[header_len..];
        if compressed_size < data.len() as u64 {
            data = &data[..compressed_size as usize];
        }
        let uncompressed: Vec<u8> = match compression.as_str() {
            "" => data.to_vec(),
            "zstd" => zstd_prefix(data),
            other => {
                problem += &format!("; its {other:?} compression cannot be read here");
                self.report.problems.push(problem);
                return Ok(());
            }
        };
        let mut rest = &uncompressed[..];
        let mut salvaged = 0;
        while rest.len() >= 9 {
            let op = rest[0];
            let len = le_u64(&rest[1..9]);
            if len > (rest.len() - 9) as u64 {
                break;
            }
            let body = &rest[9..9 + len as usize];
            rest = &rest[9 + len as usize..];
            match mcap::read::parse_record(op, body) {
                Ok(Record::Message { header, data }) => {
                    let before = self.report.messages;
                    self.message(&header, &data)?;
                    salvaged += self.report.messages - before;
                }
                Ok(r) => self.record(r.into_owned())?,
                Err(_) => break,
            }
        }
        self.report.salvaged_messages += salvaged;
        self.report.problems.push(format!(
            "{problem}; {salvaged} complete messages recovered from it"
        ));
        Ok(())
    }

    fn run(&mut self) -> Result<(), BagError> {
        let magic = self.read(mcap::MAGIC.len() as u64)?;
        if magic != mcap::MAGIC {
            return Err(BagError::Invalid(format!(
                "{}: not an MCAP file (it does not start with the MCAP magic)",
                self.path.display()
            )));
        }
        let mut offset = magic.len() as u64;
        loop {
            if self.footer {
                if self.remaining >= 8 && self.read(8)? == mcap::MAGIC {
                    self.report.complete = self.report.problems.is_empty();
                } else {
                    self.report
                        .problems
                        .push("the footer is not followed by the MCAP magic".into());
                }
                return Ok(());
            }
            if self.remaining == 0 {
                self.report.problems.push(format!(
                    "the file ends at byte {offset} without a summary and footer"
                ));
                return Ok(());
            }
            if self.remaining < 9 {
                self.report.unreadable_tail = self.remaining;
                self.report.problems.push(format!(
                    "the file ends inside the record header at byte {offset}"
                ));
                return Ok(());
            }
            let head = self.read(9)?;
            let (opcode, len) = (head[0], le_u64(&head[1..]));
            if len > self.remaining {
                let there = self.remaining;
                if opcode == op::CHUNK {
                    let body = self.read(there)?;
                    self.cut_chunk(offset, len, &body)?;
                } else {
                    self.report.unreadable_tail = there + 9;
                    self.report.problems.push(format!(
                        "the file ends inside the {} at byte {offset}",
                        opcode_name(opcode)
                    ));
                }
                return Ok(());
            }
            let body = self.read(len)?;
            if opcode == op::CHUNK {
                self.chunk(offset, &body)?;
            } else {
                match mcap::read::parse_record(opcode, &body) {
                    Ok(r) => self.record(r)?,
                    Err(e) => {
                        self.report.unreadable_tail = self.remaining + 9 + len;
                        self.report.problems.push(format!(
                            "the {} at byte {offset} does not parse ({e}); reading stopped there",
                            opcode_name(opcode)
                        ));
                        return Ok(());
                    }
                }
            }
            offset += 9 + len;
        }
    }
}

/// Decompresses as much of a (possibly cut) zstd stream as there is.
fn zstd_prefix(data: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    let Ok(mut dec) = zstd::stream::read::Decoder::new(data) else {
        return out;
    };
    let mut buf = vec![0; 64 * 1024];
    loop {
        match dec.read(&mut buf) {
            Ok(0) | Err(_) => break,
            Ok(n) => out.extend_from_slice(&buf[..n]),
        }
    }
    out
}

fn scan_file<S: Sink>(
    path: &Path,
    name: &str,
    sink: &mut S,
) -> Result<(FileReport, Defs), BagError> {
    let file = File::open(path).map_err(io(path))?;
    let bytes = file.metadata().map_err(io(path))?.len();
    let mut scan = Scan {
        r: BufReader::with_capacity(1 << 20, file),
        path,
        remaining: bytes,
        defs: Defs::default(),
        report: FileReport {
            name: name.to_owned(),
            bytes,
            ..FileReport::default()
        },
        sink,
        footer: false,
    };
    scan.run()?;
    Ok((scan.report, scan.defs))
}

/// Whether the file ends with a footer record and the MCAP magic.
fn looks_complete(path: &Path) -> Result<bool, BagError> {
    use std::io::{Seek, SeekFrom};
    const TAIL: u64 = 9 + 20 + 8;
    let mut f = File::open(path).map_err(io(path))?;
    let len = f.metadata().map_err(io(path))?.len();
    if len < 8 + TAIL {
        return Ok(false);
    }
    let mut tail = [0u8; TAIL as usize];
    f.seek(SeekFrom::End(-(TAIL as i64)))
        .and_then(|_| f.read_exact(&mut tail))
        .map_err(io(path))?;
    Ok(tail[0] == op::FOOTER && le_u64(&tail[1..9]) == 20 && &tail[29..] == mcap::MAGIC)
}

/// The MCAP files of a bag directory: `*.mcap`, numbered ones (`X_N.mcap`)
/// in the order of their number, others by name.
pub fn bag_files(dir: &Path) -> Result<Vec<String>, BagError> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .map_err(io(dir))?
        .filter_map(|e| e.ok())
        .filter(|e| e.file_type().map(|t| t.is_file()).unwrap_or(false))
        .filter_map(|e| e.file_name().into_string().ok())
        .filter(|n| n.ends_with(".mcap"))
        .collect();
    fn number(name: &str) -> Option<u64> {
        name.strip_suffix(".mcap")?.rsplit('_').next()?.parse().ok()
    }
    names.sort_by(|a, b| {
        let stem = |n: &str| n.rsplit_once('_').map(|(s, _)| s.to_owned());
        (stem(a), number(a), a).cmp(&(stem(b), number(b), b))
    });
    Ok(names)
}

/// One topic of the rebuilt metadata.
struct TopicAcc {
    meta: TopicMetadata,
    count: u64,
}

fn topic_metadata(c: &ChannelDef, defs: &Defs) -> TopicMetadata {
    let type_name = defs
        .schemas
        .get(&c.schema_id)
        .map(|s| s.name.clone())
        .unwrap_or_default();
    let qos = c
        .metadata
        .get("offered_qos_profiles")
        .map(|q| crate::reader::parse_qos(&serde_norway::Value::String(q.clone())))
        .unwrap_or_default();
    TopicMetadata {
        name: c.topic.clone(),
        type_name,
        serialization_format: c.message_encoding.clone(),
        offered_qos_profiles: serde_norway::to_value(&qos)
            .unwrap_or(serde_norway::Value::Sequence(Vec::new())),
        type_description_hash: c
            .metadata
            .get("topic_type_hash")
            .cloned()
            .unwrap_or_default(),
    }
}

/// The metadata of the files read so far.
fn build_metadata(files: &[(FileReport, Defs)], distro: Option<String>) -> MetadataFile {
    let mut topics: Vec<TopicAcc> = Vec::new();
    let mut infos = Vec::new();
    for (report, defs) in files {
        for id in &defs.channel_order {
            let c = &defs.channels[id];
            let n = defs.counts.get(id).copied().unwrap_or(0);
            match topics.iter_mut().find(|t| t.meta.name == c.topic) {
                Some(t) => t.count += n,
                None => topics.push(TopicAcc {
                    meta: topic_metadata(c, defs),
                    count: n,
                }),
            }
        }
        let start = report.first_ns.unwrap_or(0);
        infos.push(FileInfo {
            path: report.name.clone(),
            starting_time: metadata::SinceEpoch {
                nanoseconds_since_epoch: start,
            },
            duration: metadata::Nanoseconds {
                nanoseconds: report.last_ns.saturating_sub(start),
            },
            message_count: report.messages,
        });
    }
    let start = files
        .iter()
        .filter_map(|(r, _)| r.first_ns)
        .min()
        .unwrap_or(0);
    let end = files
        .iter()
        .filter(|(r, _)| r.first_ns.is_some())
        .map(|(r, _)| r.last_ns)
        .max()
        .unwrap_or(start);
    let count = files.iter().map(|(r, _)| r.messages).sum();
    let mut meta = bag_metadata(
        start,
        end - start,
        count,
        topics
            .into_iter()
            .map(|t| TopicWithCount {
                topic_metadata: t.meta,
                message_count: t.count,
            })
            .collect(),
        infos,
    );
    if distro.is_some() {
        meta.rosbag2_bagfile_information.ros_distro = distro;
    }
    meta
}

/// `ros_distro` from a file's `rosbag2` metadata record.
fn distro_of(defs: &Defs) -> Option<String> {
    let text = defs.rosbag2_record.as_ref()?.get("serialized_metadata")?;
    let v: serde_norway::Value = serde_norway::from_str(text).ok()?;
    v.get("ros_distro")?.as_str().map(str::to_owned)
}

/// Rebuilds the MCAP summaries and `metadata.yaml` of the bag in `dir`
/// (see the module docs). Errors: [`BagError::Invalid`] when `dir` is not
/// a directory, holds no `*.mcap` file or one that is not MCAP;
/// [`BagError::Io`] when a file cannot be read or written.
pub fn reindex(dir: &Path, opts: &ReindexOptions) -> Result<ReindexReport, BagError> {
    if !dir.exists() {
        return Err(BagError::Invalid(format!(
            "{}: no such directory",
            dir.display()
        )));
    }
    if !dir.is_dir() {
        return Err(BagError::Invalid(format!(
            "{}: not a directory (give the bag directory, which holds the .mcap files)",
            dir.display()
        )));
    }
    if opts.chunk_size == 0 {
        return Err(BagError::Invalid(
            "chunk size 0: must be at least 1 byte".into(),
        ));
    }
    let names = bag_files(dir)?;
    if names.is_empty() {
        return Err(BagError::Invalid(format!(
            "{}: no .mcap file in it (only MCAP bags can be reindexed)",
            dir.display()
        )));
    }
    let mut done: Vec<(FileReport, Defs)> = Vec::new();
    let mut skipped = Vec::new();
    let mut distro = None;
    for name in &names {
        let path = dir.join(name);
        let len = std::fs::metadata(&path).map_err(io(&path))?.len();
        if len <= mcap::MAGIC.len() as u64 {
            let mut head = Vec::new();
            File::open(&path)
                .and_then(|f| f.take(8).read_to_end(&mut head))
                .map_err(io(&path))?;
            if !mcap::MAGIC.starts_with(&head) {
                return Err(BagError::Invalid(format!(
                    "{}: not an MCAP file (it does not start with the MCAP magic)",
                    path.display()
                )));
            }
            skipped.push(FileReport {
                name: name.clone(),
                bytes: len,
                problems: vec!["no MCAP record in it (cut before its header); left out".into()],
                ..FileReport::default()
            });
            continue;
        }
        let complete = if looks_complete(&path)? {
            let (report, defs) = scan_file(&path, name, &mut CountOnly)?;
            if report.complete {
                Some((report, defs))
            } else {
                None
            }
        } else {
            None
        };
        let (mut report, defs) = match complete {
            Some(r) => r,
            None if opts.dry_run => scan_file(&path, name, &mut CountOnly)?,
            None => {
                let tmp = dir.join(format!(".{name}.reindex.tmp"));
                let mut rw = Rewriter::new(tmp.clone(), opts.chunk_size);
                let (report, defs) = scan_file(&path, name, &mut rw)?;
                let compression = report.compression.unwrap_or_default();
                done.push((report, defs));
                let meta = build_metadata(&done, distro.clone());
                let (mut report, defs) = done.pop().expect("pushed above");
                rw.finish(&defs, compression, &meta)?;
                if opts.keep_original {
                    let orig = dir.join(format!("{name}.orig"));
                    std::fs::rename(&path, &orig).map_err(io(&orig))?;
                }
                std::fs::rename(&tmp, &path).map_err(io(&path))?;
                sync_dir(dir)?;
                report.rewritten = true;
                (report, defs)
            }
        };
        if distro.is_none() {
            distro = distro_of(&defs);
        }
        report.bytes = len;
        done.push((report, defs));
    }
    let metadata = build_metadata(&done, distro);
    if !opts.dry_run {
        write_metadata_yaml(dir, &metadata)?;
    }
    let mut files: Vec<FileReport> = done.into_iter().map(|(r, _)| r).collect();
    files.extend(skipped);
    Ok(ReindexReport {
        dir: dir.to_owned(),
        files,
        metadata,
    })
}
