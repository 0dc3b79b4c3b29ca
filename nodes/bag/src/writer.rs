//! [`BagWriter`]: a rosbag2 directory of one or more MCAP files, written
//! without DDS.
//!
//! Layout (what `ros2 bag record -s mcap` writes, and `rosbags` reads):
//!
//! ```text
//! DIR/
//!   metadata.yaml      rosbag2 version 9, storage_identifier mcap
//!   DIR_0.mcap         profile "ros2"; one ros2msg schema per type, one
//!   DIR_1.mcap ...     channel per topic (message encoding "cdr", channel
//!                      metadata "offered_qos_profiles"), CDR payloads with
//!                      their 4-byte encapsulation header
//! ```
//!
//! # Crash safety
//! Messages go into MCAP chunks (uncompressed, or zstd with
//! [`ChunkCompression::Zstd`]). A chunk is built in memory and, once its
//! records reach [`WriteSettings::chunk_size`] bytes or [`BagWriter::flush`]
//! is called, written to the file whole, followed by its message indexes,
//! and handed to the operating system at once. The file on disk is therefore
//! always a sequence of complete MCAP records (header, schemas, channels,
//! chunks with their message indexes), save for a chunk whose `write` the
//! process was killed in. If the process dies (`kill -9`, a panic, an OOM
//! kill) what is lost is the open chunk only: the messages written since
//! the last chunk was closed. Closed chunks are in the kernel's page cache
//! and reach the disk even though the process is gone; against a power loss
//! or a kernel crash [`BagWriter::sync`] (fsync) bounds the loss to what was
//! closed since the last sync. A file cut off this way has no summary and
//! no footer; `haltere reindex` ([`crate::reindex`]) rebuilds them and
//! `metadata.yaml`.
//!
//! # Splitting
//! With [`WriteSettings::max_bag_size`] or
//! [`WriteSettings::max_bag_duration_ns`] the bag is split into numbered
//! files as `ros2 bag record --max-bag-size / --max-bag-duration` does:
//! `DIR_0.mcap`, `DIR_1.mcap`, …, each a complete MCAP with every schema and
//! channel; `metadata.yaml` lists them all. A file is closed before the
//! message that would take it past the size (estimated from the bytes
//! written plus the open chunk's uncompressed size, so compressed files come
//! out smaller) or whose log time is `max_bag_duration` or more after the
//! file's first message. Every file holds at least one message.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::metadata::{self, BagInfo, FileInfo, MetadataFile, Qos, TopicMetadata, TopicWithCount};
use crate::schema::MsgType;

/// Default MCAP chunk size, bytes: about 0.1 s of the four gyro topics at
/// 1 kHz input, so a crash loses at most about 0.1 s of them.
pub const CHUNK_SIZE: u64 = 64 * 1024;

/// Bytes of an MCAP message record around its payload: opcode, record
/// length, channel id, sequence, log time, publish time.
pub const MESSAGE_RECORD_OVERHEAD: u64 = 1 + 8 + 2 + 4 + 8 + 8;

/// Why a bag could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("MCAP: {0}")]
    Mcap(#[from] mcap::McapError),
    #[error("metadata.yaml: {0}")]
    Yaml(#[from] serde_norway::Error),
    #[error("{0}")]
    Invalid(String),
    #[error("ROS 2: {0}")]
    Ros(String),
}

pub(crate) fn io(path: &Path) -> impl FnOnce(std::io::Error) -> BagError + '_ {
    move |source| BagError::Io {
        path: path.to_owned(),
        source,
    }
}

/// Compression of the MCAP chunks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ChunkCompression {
    #[default]
    None,
    /// zstd at its default level (3), single-threaded.
    Zstd,
}

impl ChunkCompression {
    /// The chunk record's `compression` string.
    pub fn mcap_name(self) -> &'static str {
        match self {
            ChunkCompression::None => "",
            ChunkCompression::Zstd => "zstd",
        }
    }

    /// From a chunk record's `compression` string.
    pub fn from_mcap_name(name: &str) -> Option<ChunkCompression> {
        match name {
            "" => Some(ChunkCompression::None),
            "zstd" => Some(ChunkCompression::Zstd),
            _ => None,
        }
    }

    fn to_mcap(self) -> Option<mcap::Compression> {
        match self {
            ChunkCompression::None => None,
            ChunkCompression::Zstd => Some(mcap::Compression::Zstd),
        }
    }
}

impl std::str::FromStr for ChunkCompression {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "none" => Ok(ChunkCompression::None),
            "zstd" => Ok(ChunkCompression::Zstd),
            _ => Err(format!("{s:?}: expected none or zstd")),
        }
    }
}

impl std::fmt::Display for ChunkCompression {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            ChunkCompression::None => "none",
            ChunkCompression::Zstd => "zstd",
        })
    }
}

/// How a bag is chunked, compressed and split.
#[derive(Debug, Clone, PartialEq)]
pub struct WriteSettings {
    /// A chunk is closed and written out before the message that would take
    /// its uncompressed records past this many bytes (a single larger
    /// message gets a chunk of its own).
    pub chunk_size: u64,
    pub compression: ChunkCompression,
    /// Split into a new file before this many bytes (None: never).
    pub max_bag_size: Option<u64>,
    /// Split into a new file when a message's log time is this long after
    /// the file's first (None: never).
    pub max_bag_duration_ns: Option<u64>,
}

impl Default for WriteSettings {
    fn default() -> Self {
        WriteSettings {
            chunk_size: CHUNK_SIZE,
            compression: ChunkCompression::None,
            max_bag_size: None,
            max_bag_duration_ns: None,
        }
    }
}

impl WriteSettings {
    /// Checks the values; the error names the setting.
    pub fn validate(&self) -> Result<(), BagError> {
        if self.chunk_size == 0 {
            return Err(BagError::Invalid(
                "chunk size 0: must be at least 1 byte".into(),
            ));
        }
        if self.max_bag_size == Some(0) {
            return Err(BagError::Invalid(
                "max bag size 0: leave it unset not to split".into(),
            ));
        }
        if self.max_bag_duration_ns == Some(0) {
            return Err(BagError::Invalid(
                "max bag duration 0: leave it unset not to split".into(),
            ));
        }
        Ok(())
    }
}

/// The MCAP writer options every file of a bag is written with.
pub(crate) fn mcap_options(settings: &WriteSettings) -> mcap::WriteOptions {
    mcap::WriteOptions::new()
        .profile("ros2")
        .library(concat!("haltere_bag ", env!("CARGO_PKG_VERSION")))
        .compression(settings.compression.to_mcap())
        .compression_threads(0)
        // Chunks are closed by BagWriter itself (so it knows when one is
        // on disk), and built in memory, so the file never holds a half
        // chunk with placeholder lengths.
        .chunk_size(None)
        .disable_seeking(true)
}

/// Handle of a topic added with [`BagWriter::add_topic`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TopicId(usize);

struct TopicState {
    name: String,
    msg_type: MsgType,
    qos: Vec<Qos>,
    count: u64,
}

/// What one file of the bag holds so far.
#[derive(Debug, Clone, PartialEq)]
struct FileStats {
    name: String,
    first_ns: Option<u64>,
    last_ns: u64,
    count: u64,
}

/// One open MCAP file.
struct McapFile {
    path: PathBuf,
    mcap: mcap::Writer<BufWriter<File>>,
    /// A second handle on the file, for fsync and its length.
    handle: File,
    schemas: BTreeMap<MsgType, u16>,
    /// Channel id per topic (index of [`BagWriter::topics`]).
    channels: Vec<u16>,
    /// Uncompressed record bytes and messages of the open chunk.
    open_bytes: u64,
    open_messages: u64,
    /// File length after the last closed chunk.
    closed_len: u64,
}

impl McapFile {
    fn create(path: PathBuf, settings: &WriteSettings) -> Result<McapFile, BagError> {
        let file = File::create(&path).map_err(io(&path))?;
        let handle = file.try_clone().map_err(io(&path))?;
        let mcap = mcap_options(settings).create(BufWriter::new(file))?;
        Ok(McapFile {
            path,
            mcap,
            handle,
            schemas: BTreeMap::new(),
            channels: Vec::new(),
            open_bytes: 0,
            open_messages: 0,
            closed_len: 0,
        })
    }

    fn add_topic(&mut self, name: &str, msg_type: MsgType, qos: &[Qos]) -> Result<(), BagError> {
        let schema = match self.schemas.get(&msg_type) {
            Some(id) => *id,
            None => {
                let id = self.mcap.add_schema(
                    msg_type.ros_name(),
                    "ros2msg",
                    msg_type.ros2msg_schema().as_bytes(),
                )?;
                self.schemas.insert(msg_type, id);
                id
            }
        };
        let mut meta = BTreeMap::new();
        meta.insert("offered_qos_profiles".to_owned(), qos_yaml(qos)?);
        let channel = self.mcap.add_channel(schema, name, "cdr", &meta)?;
        self.channels.push(channel);
        Ok(())
    }

    /// Closes the open chunk: writes it and its message indexes to the
    /// file and hands them to the OS. Returns the messages it held.
    fn close_chunk(&mut self) -> Result<u64, BagError> {
        if self.open_messages == 0 {
            return Ok(0);
        }
        self.mcap.flush()?;
        let n = self.open_messages;
        self.open_messages = 0;
        self.open_bytes = 0;
        self.closed_len = self.handle.metadata().map_err(io(&self.path))?.len();
        Ok(n)
    }

    /// Writes the `rosbag2` metadata record, the summary and the footer,
    /// and fsyncs the file.
    fn finish(mut self, meta: &MetadataFile) -> Result<(), BagError> {
        self.close_chunk()?;
        let inner = serde_norway::to_string(&meta.rosbag2_bagfile_information)?;
        let mut record = BTreeMap::new();
        record.insert("serialized_metadata".to_owned(), inner);
        self.mcap.write_metadata(&mcap::records::Metadata {
            name: "rosbag2".into(),
            metadata: record,
        })?;
        self.mcap.finish()?;
        let mut w = self.mcap.into_inner();
        w.flush().map_err(io(&self.path))?;
        self.handle.sync_all().map_err(io(&self.path))?;
        Ok(())
    }
}

/// fsyncs a directory, so that the files created or renamed in it survive
/// a power loss.
pub(crate) fn sync_dir(dir: &Path) -> Result<(), BagError> {
    File::open(dir).and_then(|d| d.sync_all()).map_err(io(dir))
}

/// Writes `metadata.yaml` into `dir` through a temporary file and a rename,
/// so a crash leaves the old one or the new one, never half of one.
pub(crate) fn write_metadata_yaml(dir: &Path, meta: &MetadataFile) -> Result<(), BagError> {
    let yaml = serde_norway::to_string(meta)?;
    let tmp = dir.join(".metadata.yaml.tmp");
    let path = dir.join("metadata.yaml");
    {
        let mut f = File::create(&tmp).map_err(io(&tmp))?;
        f.write_all(yaml.as_bytes()).map_err(io(&tmp))?;
        f.sync_all().map_err(io(&tmp))?;
    }
    std::fs::rename(&tmp, &path).map_err(io(&path))?;
    sync_dir(dir)
}

/// Writes one rosbag2 directory.
pub struct BagWriter {
    dir: PathBuf,
    stem: String,
    settings: WriteSettings,
    file: McapFile,
    /// Every file so far, the open one last.
    files: Vec<FileStats>,
    topics: Vec<TopicState>,
    sequence: u32,
    /// Messages in closed chunks (handed to the OS), over all files, and the
    /// largest log time among them.
    closed_messages: u64,
    closed_last_ns: Option<u64>,
    open_last_ns: Option<u64>,
}

/// What [`BagWriter::finish`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct BagSummary {
    pub dir: PathBuf,
    pub message_count: u64,
    /// (topic, type, count), in the order added.
    pub topics: Vec<(String, MsgType, u64)>,
    pub starting_time_ns: u64,
    pub duration_ns: u64,
    /// The MCAP files, relative to `dir`.
    pub files: Vec<String>,
}

impl BagWriter {
    /// Creates `dir` (which must not exist, as with `ros2 bag record -o`) and
    /// its first MCAP file, with the default [`WriteSettings`].
    pub fn create(dir: &Path) -> Result<BagWriter, BagError> {
        BagWriter::create_with(dir, WriteSettings::default())
    }

    /// Creates `dir` (which must not exist) and its first MCAP file.
    pub fn create_with(dir: &Path, settings: WriteSettings) -> Result<BagWriter, BagError> {
        settings.validate()?;
        if dir.exists() {
            return Err(BagError::Invalid(format!(
                "{} exists already; choose a new output directory",
                dir.display()
            )));
        }
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        let stem = dir
            .file_name()
            .and_then(|s| s.to_str())
            .unwrap_or("bag")
            .to_owned();
        let name = format!("{stem}_0.mcap");
        let file = McapFile::create(dir.join(&name), &settings)?;
        if let Some(parent) = dir.parent().filter(|p| !p.as_os_str().is_empty()) {
            sync_dir(parent)?;
        }
        sync_dir(dir)?;
        Ok(BagWriter {
            dir: dir.to_owned(),
            stem,
            settings,
            file,
            files: vec![FileStats {
                name,
                first_ns: None,
                last_ns: 0,
                count: 0,
            }],
            topics: Vec::new(),
            sequence: 0,
            closed_messages: 0,
            closed_last_ns: None,
            open_last_ns: None,
        })
    }

    /// The settings this bag is written with.
    pub fn settings(&self) -> &WriteSettings {
        &self.settings
    }

    /// Adds a topic of type `msg_type`, recorded from publishers offering
    /// `qos`.
    pub fn add_topic(
        &mut self,
        name: &str,
        msg_type: MsgType,
        qos: Vec<Qos>,
    ) -> Result<TopicId, BagError> {
        if self.topics.iter().any(|t| t.name == name) {
            return Err(BagError::Invalid(format!("topic {name} added twice")));
        }
        // The schema and channel records go into the open (or next) chunk,
        // ahead of the messages that use them (the mcap crate keeps them in
        // chunks); a file cut off before its first chunk names no topic.
        self.file.add_topic(name, msg_type, &qos)?;
        self.topics.push(TopicState {
            name: name.to_owned(),
            msg_type,
            qos,
            count: 0,
        });
        Ok(TopicId(self.topics.len() - 1))
    }

    /// Writes one serialized message (CDR with its encapsulation header)
    /// received at `log_time_ns` (ns since the epoch) and published at
    /// `publish_time_ns`. Closes the open chunk first when the message would
    /// take it past the chunk size, and starts a new file first when the
    /// message would take this one past a split limit.
    pub fn write(
        &mut self,
        topic: TopicId,
        log_time_ns: u64,
        publish_time_ns: u64,
        cdr: &[u8],
    ) -> Result<(), BagError> {
        if cdr.len() < 4 {
            return Err(BagError::Invalid(
                "a CDR payload has at least its 4-byte encapsulation header".into(),
            ));
        }
        if topic.0 >= self.topics.len() {
            return Err(BagError::Invalid("unknown topic id".into()));
        }
        let record = MESSAGE_RECORD_OVERHEAD + cdr.len() as u64;
        if self.needs_split(log_time_ns, record) {
            self.split()?;
        }
        if self.file.open_bytes > 0 && self.file.open_bytes + record > self.settings.chunk_size {
            self.close_chunk()?;
        }
        self.file.mcap.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: self.file.channels[topic.0],
                sequence: self.sequence,
                log_time: log_time_ns,
                publish_time: publish_time_ns,
            },
            cdr,
        )?;
        self.file.open_bytes += record;
        self.file.open_messages += 1;
        self.sequence = self.sequence.wrapping_add(1);
        self.topics[topic.0].count += 1;
        let f = self.files.last_mut().expect("the open file");
        f.first_ns = Some(f.first_ns.map_or(log_time_ns, |t| t.min(log_time_ns)));
        f.last_ns = f.last_ns.max(log_time_ns);
        f.count += 1;
        self.open_last_ns = Some(
            self.open_last_ns
                .map_or(log_time_ns, |t| t.max(log_time_ns)),
        );
        Ok(())
    }

    fn needs_split(&self, log_time_ns: u64, record: u64) -> bool {
        let f = self.files.last().expect("the open file");
        let Some(first) = f.first_ns else {
            return false; // every file holds at least one message
        };
        if let Some(max) = self.settings.max_bag_size {
            if self.file.closed_len + self.file.open_bytes + record > max {
                return true;
            }
        }
        if let Some(max) = self.settings.max_bag_duration_ns {
            if log_time_ns.saturating_sub(first) >= max {
                return true;
            }
        }
        false
    }

    fn close_chunk(&mut self) -> Result<(), BagError> {
        let n = self.file.close_chunk()?;
        if n > 0 {
            self.closed_messages += n;
            self.closed_last_ns = self.closed_last_ns.max(self.open_last_ns);
            self.open_last_ns = None;
        }
        Ok(())
    }

    /// Finishes the open file and starts the next one, with every topic.
    fn split(&mut self) -> Result<(), BagError> {
        self.close_chunk()?;
        let name = format!("{}_{}.mcap", self.stem, self.files.len());
        let mut next = McapFile::create(self.dir.join(&name), &self.settings)?;
        for t in &self.topics {
            next.add_topic(&t.name, t.msg_type, &t.qos)?;
        }
        let meta = self.metadata();
        let done = std::mem::replace(&mut self.file, next);
        done.finish(&meta)?;
        self.files.push(FileStats {
            name,
            first_ns: None,
            last_ns: 0,
            count: 0,
        });
        sync_dir(&self.dir)
    }

    /// Messages written so far.
    pub fn message_count(&self) -> u64 {
        self.topics.iter().map(|t| t.count).sum()
    }

    /// Messages in closed chunks: written to the file and handed to the
    /// operating system, so they survive the death of this process.
    pub fn closed_message_count(&self) -> u64 {
        self.closed_messages
    }

    /// The latest log time among [`Self::closed_message_count`]'s messages.
    pub fn closed_last_log_time_ns(&self) -> Option<u64> {
        self.closed_last_ns
    }

    /// The MCAP files so far (relative to the bag directory), the open one
    /// last.
    pub fn file_names(&self) -> Vec<String> {
        self.files.iter().map(|f| f.name.clone()).collect()
    }

    /// Closes the open chunk, so everything written so far is in the file
    /// and handed to the operating system (it survives `kill -9`; see
    /// [`Self::sync`] for a power loss).
    pub fn flush(&mut self) -> Result<(), BagError> {
        self.close_chunk()
    }

    /// fsyncs the open file: what [`Self::flush`] (or a full chunk) handed
    /// to the operating system is then on the disk.
    pub fn sync(&mut self) -> Result<(), BagError> {
        self.file.handle.sync_data().map_err(io(&self.file.path))
    }

    /// The metadata of what was written so far.
    pub fn metadata(&self) -> MetadataFile {
        let start = self
            .files
            .iter()
            .filter_map(|f| f.first_ns)
            .min()
            .unwrap_or(0);
        let end = self
            .files
            .iter()
            .filter(|f| f.first_ns.is_some())
            .map(|f| f.last_ns)
            .max()
            .unwrap_or(start);
        let count = self.message_count();
        let topics = self
            .topics
            .iter()
            .map(|t| TopicWithCount {
                topic_metadata: TopicMetadata {
                    name: t.name.clone(),
                    type_name: t.msg_type.ros_name().into(),
                    serialization_format: "cdr".into(),
                    offered_qos_profiles: serde_norway::to_value(&t.qos)
                        .unwrap_or(serde_norway::Value::Null),
                    type_description_hash: String::new(),
                },
                message_count: t.count,
            })
            .collect();
        let files = self
            .files
            .iter()
            .map(|f| {
                let s = f.first_ns.unwrap_or(start);
                FileInfo {
                    path: f.name.clone(),
                    starting_time: metadata::SinceEpoch {
                        nanoseconds_since_epoch: s,
                    },
                    duration: metadata::Nanoseconds {
                        nanoseconds: f.last_ns.saturating_sub(s),
                    },
                    message_count: f.count,
                }
            })
            .collect();
        bag_metadata(start, end.saturating_sub(start), count, topics, files)
    }

    /// Writes the summary of the open file (and a `rosbag2` metadata record
    /// in it, as rosbag2_storage_mcap does), fsyncs it and writes
    /// `metadata.yaml`.
    pub fn finish(mut self) -> Result<BagSummary, BagError> {
        self.close_chunk()?;
        let meta = self.metadata();
        let BagWriter {
            dir, file, topics, ..
        } = self;
        file.finish(&meta)?;
        write_metadata_yaml(&dir, &meta)?;
        let info = &meta.rosbag2_bagfile_information;
        Ok(BagSummary {
            dir,
            message_count: info.message_count,
            topics: topics
                .iter()
                .map(|t| (t.name.clone(), t.msg_type, t.count))
                .collect(),
            starting_time_ns: info.starting_time.nanoseconds_since_epoch,
            duration_ns: info.duration.nanoseconds,
            files: info.relative_file_paths.clone(),
        })
    }
}

/// A version-9 `metadata.yaml` with these totals, topics and files.
pub(crate) fn bag_metadata(
    start_ns: u64,
    duration_ns: u64,
    count: u64,
    topics: Vec<TopicWithCount>,
    files: Vec<FileInfo>,
) -> MetadataFile {
    MetadataFile {
        rosbag2_bagfile_information: BagInfo {
            version: metadata::VERSION,
            storage_identifier: "mcap".into(),
            duration: metadata::Nanoseconds {
                nanoseconds: duration_ns,
            },
            starting_time: metadata::SinceEpoch {
                nanoseconds_since_epoch: start_ns,
            },
            message_count: count,
            topics_with_message_count: topics,
            // rosbag2's own (file or message) compression; MCAP chunk
            // compression is inside the storage and invisible here, as in
            // rosbag2_storage_mcap.
            compression_format: String::new(),
            compression_mode: String::new(),
            relative_file_paths: files.iter().map(|f| f.path.clone()).collect(),
            files,
            custom_data: None,
            ros_distro: Some("kilted".into()),
        },
    }
}

pub(crate) fn qos_yaml(qos: &[Qos]) -> Result<String, BagError> {
    if qos.is_empty() {
        return Ok(String::new());
    }
    Ok(serde_norway::to_string(qos)?.trim_end().to_owned())
}
