//! [`BagWriter`]: a rosbag2 directory with one MCAP file, written without DDS.
//!
//! Layout (what `ros2 bag record -s mcap` writes, and `rosbags` reads):
//!
//! ```text
//! DIR/
//!   metadata.yaml      rosbag2 version 9, storage_identifier mcap
//!   DIR_0.mcap         profile "ros2"; one ros2msg schema per type, one
//!                      channel per topic (message encoding "cdr", channel
//!                      metadata "offered_qos_profiles"), CDR payloads with
//!                      their 4-byte encapsulation header
//! ```
//!
//! Messages go into MCAP chunks of [`CHUNK_SIZE`] bytes; [`BagWriter::flush`]
//! closes the open chunk so everything written so far is on disk.
//! [`BagWriter::finish`] writes the MCAP summary and `metadata.yaml`.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use crate::metadata::{self, BagInfo, FileInfo, MetadataFile, Qos, TopicMetadata, TopicWithCount};
use crate::schema::MsgType;

/// MCAP chunk size, bytes: about 0.1 s of the four gyro topics at 1 kHz.
pub const CHUNK_SIZE: u64 = 64 * 1024;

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

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> BagError + '_ {
    move |source| BagError::Io {
        path: path.to_owned(),
        source,
    }
}

/// Handle of a topic added with [`BagWriter::add_topic`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TopicId(usize);

struct TopicState {
    name: String,
    msg_type: MsgType,
    qos: Vec<Qos>,
    channel: u16,
    count: u64,
}

/// Writes one rosbag2 directory.
pub struct BagWriter {
    dir: PathBuf,
    file_name: String,
    mcap: mcap::Writer<BufWriter<File>>,
    schemas: BTreeMap<MsgType, u16>,
    topics: Vec<TopicState>,
    first_ns: Option<u64>,
    last_ns: u64,
    sequence: u32,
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
}

impl BagWriter {
    /// Creates `dir` (which must not exist, as with `ros2 bag record -o`) and
    /// its MCAP file.
    pub fn create(dir: &Path) -> Result<BagWriter, BagError> {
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
        let file_name = format!("{stem}_0.mcap");
        let path = dir.join(&file_name);
        let file = File::create(&path).map_err(io(&path))?;
        let mcap = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("haltere_bag ", env!("CARGO_PKG_VERSION")))
            .compression(None)
            .chunk_size(Some(CHUNK_SIZE))
            .create(BufWriter::new(file))?;
        Ok(BagWriter {
            dir: dir.to_owned(),
            file_name,
            mcap,
            schemas: BTreeMap::new(),
            topics: Vec::new(),
            first_ns: None,
            last_ns: 0,
            sequence: 0,
        })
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
        meta.insert("offered_qos_profiles".to_owned(), qos_yaml(&qos)?);
        let channel = self.mcap.add_channel(schema, name, "cdr", &meta)?;
        self.topics.push(TopicState {
            name: name.to_owned(),
            msg_type,
            qos,
            channel,
            count: 0,
        });
        Ok(TopicId(self.topics.len() - 1))
    }

    /// Writes one serialized message (CDR with its encapsulation header)
    /// received at `log_time_ns` (ns since the epoch) and published at
    /// `publish_time_ns`.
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
        let t = self
            .topics
            .get_mut(topic.0)
            .ok_or_else(|| BagError::Invalid("unknown topic id".into()))?;
        self.mcap.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: t.channel,
                sequence: self.sequence,
                log_time: log_time_ns,
                publish_time: publish_time_ns,
            },
            cdr,
        )?;
        self.sequence = self.sequence.wrapping_add(1);
        t.count += 1;
        self.first_ns = Some(self.first_ns.map_or(log_time_ns, |f| f.min(log_time_ns)));
        self.last_ns = self.last_ns.max(log_time_ns);
        Ok(())
    }

    /// Messages written so far.
    pub fn message_count(&self) -> u64 {
        self.topics.iter().map(|t| t.count).sum()
    }

    /// Closes the open chunk and flushes it to the file.
    pub fn flush(&mut self) -> Result<(), BagError> {
        self.mcap.flush()?;
        Ok(())
    }

    /// The metadata of what was written so far.
    pub fn metadata(&self) -> MetadataFile {
        let start = self.first_ns.unwrap_or(0);
        let duration = self.last_ns.saturating_sub(start);
        let count = self.message_count();
        MetadataFile {
            rosbag2_bagfile_information: BagInfo {
                version: metadata::VERSION,
                storage_identifier: "mcap".into(),
                duration: metadata::Nanoseconds {
                    nanoseconds: duration,
                },
                starting_time: metadata::SinceEpoch {
                    nanoseconds_since_epoch: start,
                },
                message_count: count,
                topics_with_message_count: self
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
                    .collect(),
                compression_format: String::new(),
                compression_mode: String::new(),
                relative_file_paths: vec![self.file_name.clone()],
                files: vec![FileInfo {
                    path: self.file_name.clone(),
                    starting_time: metadata::SinceEpoch {
                        nanoseconds_since_epoch: start,
                    },
                    duration: metadata::Nanoseconds {
                        nanoseconds: duration,
                    },
                    message_count: count,
                }],
                custom_data: None,
                ros_distro: Some("kilted".into()),
            },
        }
    }

    /// Writes the MCAP summary (and a `rosbag2` metadata record, as
    /// rosbag2_storage_mcap does), closes the file and writes
    /// `metadata.yaml`.
    pub fn finish(mut self) -> Result<BagSummary, BagError> {
        let meta = self.metadata();
        let yaml = serde_norway::to_string(&meta)?;
        let inner = serde_norway::to_string(&meta.rosbag2_bagfile_information)?;
        let mut record = BTreeMap::new();
        record.insert("serialized_metadata".to_owned(), inner);
        self.mcap.write_metadata(&mcap::records::Metadata {
            name: "rosbag2".into(),
            metadata: record,
        })?;
        self.mcap.finish()?;
        let path = self.dir.join("metadata.yaml");
        std::fs::write(&path, yaml).map_err(io(&path))?;
        let info = &meta.rosbag2_bagfile_information;
        Ok(BagSummary {
            dir: self.dir.clone(),
            message_count: info.message_count,
            topics: self
                .topics
                .iter()
                .map(|t| (t.name.clone(), t.msg_type, t.count))
                .collect(),
            starting_time_ns: info.starting_time.nanoseconds_since_epoch,
            duration_ns: info.duration.nanoseconds,
        })
    }
}

fn qos_yaml(qos: &[Qos]) -> Result<String, BagError> {
    if qos.is_empty() {
        return Ok(String::new());
    }
    Ok(serde_norway::to_string(qos)?.trim_end().to_owned())
}
