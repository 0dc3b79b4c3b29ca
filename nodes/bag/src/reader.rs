//! [`read_bag`]: the messages of a rosbag2 MCAP directory, in time order,
//! without DDS.

use std::path::{Path, PathBuf};

use crate::metadata::{MetadataFile, Qos};
use crate::schema::MsgType;
use crate::writer::BagError;

/// One topic of a bag.
#[derive(Debug, Clone, PartialEq)]
pub struct BagTopic {
    pub name: String,
    /// `pkg/msg/Name` as stored.
    pub type_name: String,
    /// The type, when it is one this crate can publish.
    pub msg_type: Option<MsgType>,
    pub message_count: u64,
    /// The QoS the recorded publishers offered (`offered_qos_profiles`, from
    /// `metadata.yaml` or else the MCAP channel); empty when not stored or
    /// not readable.
    pub offered_qos: Vec<Qos>,
}

impl BagTopic {
    /// Whether the recorded publishers were transient-local (latched).
    pub fn transient_local(&self) -> bool {
        self.offered_qos.iter().any(Qos::is_transient_local)
    }
}

/// `offered_qos_profiles` as stored: a YAML list (metadata version 9) or a
/// YAML string holding one (versions 4–8, MCAP channel metadata).
pub(crate) fn parse_qos(v: &serde_norway::Value) -> Vec<Qos> {
    match v {
        serde_norway::Value::String(text) => serde_norway::from_str(text).unwrap_or_default(),
        serde_norway::Value::Sequence(_) => serde_norway::from_value(v.clone()).unwrap_or_default(),
        _ => Vec::new(),
    }
}

/// One stored message.
#[derive(Debug, Clone, PartialEq)]
pub struct BagMessage {
    /// Index into [`Bag::topics`].
    pub topic: usize,
    /// Receive time, ns since the epoch (rosbag2's `recv_timestamp`).
    pub log_time_ns: u64,
    /// CDR payload with its 4-byte encapsulation header.
    pub data: Vec<u8>,
}

/// A whole bag in memory.
#[derive(Debug, Clone, PartialEq)]
pub struct Bag {
    pub dir: PathBuf,
    pub metadata: Option<MetadataFile>,
    pub topics: Vec<BagTopic>,
    /// Sorted by `log_time_ns` (stable: file order within equal times).
    pub messages: Vec<BagMessage>,
}

/// The MCAP files of `dir`: those listed in `metadata.yaml`, or every
/// `*.mcap` in it when there is no metadata (a bag whose recorder died).
fn mcap_files(dir: &Path, meta: Option<&MetadataFile>) -> Result<Vec<PathBuf>, BagError> {
    if let Some(m) = meta {
        let info = &m.rosbag2_bagfile_information;
        if info.storage_identifier != "mcap" {
            return Err(BagError::Invalid(format!(
                "{}: storage {:?}; only MCAP bags are supported",
                dir.display(),
                info.storage_identifier
            )));
        }
        return Ok(info
            .relative_file_paths
            .iter()
            .map(|p| dir.join(p))
            .collect());
    }
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|source| BagError::Io {
            path: dir.to_owned(),
            source,
        })?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    files.sort();
    Ok(files)
}

/// Reads the bag in `dir` (a rosbag2 directory, or a single `.mcap` file).
pub fn read_bag(dir: &Path) -> Result<Bag, BagError> {
    let (root, meta, files) = if dir.is_file() {
        (
            dir.parent().unwrap_or(Path::new(".")).to_owned(),
            None,
            vec![dir.to_owned()],
        )
    } else {
        let meta_path = dir.join("metadata.yaml");
        let meta: Option<MetadataFile> = if meta_path.exists() {
            let text = std::fs::read_to_string(&meta_path).map_err(|source| BagError::Io {
                path: meta_path.clone(),
                source,
            })?;
            Some(serde_norway::from_str(&text)?)
        } else {
            None
        };
        let files = mcap_files(dir, meta.as_ref())?;
        (dir.to_owned(), meta, files)
    };
    if files.is_empty() {
        return Err(BagError::Invalid(format!(
            "{}: no MCAP file",
            root.display()
        )));
    }

    let mut topics: Vec<BagTopic> = Vec::new();
    if let Some(m) = &meta {
        for t in &m.rosbag2_bagfile_information.topics_with_message_count {
            topics.push(BagTopic {
                name: t.topic_metadata.name.clone(),
                type_name: t.topic_metadata.type_name.clone(),
                msg_type: MsgType::from_ros_name(&t.topic_metadata.type_name),
                message_count: t.message_count,
                offered_qos: parse_qos(&t.topic_metadata.offered_qos_profiles),
            });
        }
    }
    let mut messages = Vec::new();
    for file in &files {
        let buf = std::fs::read(file).map_err(|source| BagError::Io {
            path: file.clone(),
            source,
        })?;
        let unreadable = |e: mcap::McapError| {
            BagError::Invalid(format!(
                "{}: {e}; if the recording was cut off (a crash, kill -9), \
                 run `haltere reindex {}` first",
                file.display(),
                root.display()
            ))
        };
        for m in mcap::MessageStream::new(&buf).map_err(unreadable)? {
            let m = m.map_err(unreadable)?;
            let index = match topics.iter().position(|t| t.name == m.channel.topic) {
                Some(i) => i,
                None => {
                    let type_name = m
                        .channel
                        .schema
                        .as_ref()
                        .map(|s| s.name.clone())
                        .unwrap_or_default();
                    let qos = m
                        .channel
                        .metadata
                        .get("offered_qos_profiles")
                        .map(|q| parse_qos(&serde_norway::Value::String(q.clone())))
                        .unwrap_or_default();
                    topics.push(BagTopic {
                        name: m.channel.topic.clone(),
                        msg_type: MsgType::from_ros_name(&type_name),
                        type_name,
                        message_count: 0,
                        offered_qos: qos,
                    });
                    topics.len() - 1
                }
            };
            if meta.is_none() {
                topics[index].message_count += 1;
            }
            messages.push(BagMessage {
                topic: index,
                log_time_ns: m.log_time,
                data: m.data.into_owned(),
            });
        }
    }
    messages.sort_by_key(|m| m.log_time_ns);
    Ok(Bag {
        dir: root,
        metadata: meta,
        topics,
        messages,
    })
}
