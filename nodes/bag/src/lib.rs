//! rosbag2 directories for the haltere topics.
//!
//! * DDS-free: [`schema`] (the recordable types, every type of the flight
//!   graph's topic contract, and their `ros2msg` schemas), [`metadata`]
//!   (`metadata.yaml`, version 9), [`writer`] ([`BagWriter`]: MCAP files of
//!   profile `ros2`, CDR payloads, chunks written whole so a crash loses
//!   only the open one, optional zstd and splitting), [`reader`]
//!   ([`read_bag`]) and [`reindex`] (`haltere reindex`: summaries and
//!   `metadata.yaml` rebuilt from whatever MCAP is there). [`cdr`]
//!   turns a mirror into the payload bytes and back (RustDDS's CDR, the
//!   only part of this list that links ros2-client).
//! * Over ros2-client: [`record`] (subscribe topics, store what arrives,
//!   finish the bag on SIGINT/SIGTERM) and [`play`] (republish a bag with
//!   its original timing, optionally with `/clock`).
//!
//! # Payload bytes
//! ros2-client 0.12 has no serialized-bytes subscription: a `Subscription<T>`
//! always decodes. The recorder therefore subscribes with the typed
//! `haltere_msgs` mirror and re-serialises each message with the same CDR
//! encoding a ros2-client publisher uses (little-endian `CDR_LE`
//! encapsulation, options 0). `haltere_msgs`' test `cdr_matches_rclpy`
//! checks that these bytes equal rclpy's `serialize_message` for the same
//! values, so the stored payload is what the publisher sent, byte for byte
//! in every data byte (padding bytes, which Fast CDR leaves uninitialised,
//! are zero here). A big-endian publisher's payload would be stored
//! little-endian.

pub mod metadata;
pub mod play;
pub mod reader;
pub mod record;
pub mod reindex;
pub mod schema;
pub mod writer;

pub mod cdr;

pub use reader::{read_bag, Bag, BagMessage, BagTopic};
pub use reindex::{reindex, ReindexOptions, ReindexReport};
pub use schema::MsgType;
pub use writer::{BagError, BagSummary, BagWriter, ChunkCompression, TopicId, WriteSettings};

/// The domain to join: `--domain-id` if given (validated), else
/// `ROS_DOMAIN_ID` (0 when unset).
pub fn resolve_domain(arg: Option<u16>) -> Result<u16, BagError> {
    match arg {
        Some(d) if d <= haltere_ros::domain::MAX_DOMAIN_ID => Ok(d),
        Some(d) => Err(BagError::Invalid(format!(
            "--domain-id {d} is out of the range 0..=232"
        ))),
        None => haltere_ros::domain_id_from_env().map_err(|e| BagError::Invalid(e.to_string())),
    }
}

fn runtime() -> Result<tokio::runtime::Runtime, BagError> {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|source| BagError::Io {
            path: "tokio runtime".into(),
            source,
        })
}

fn until_signal() -> Result<impl std::future::Future<Output = ()>, BagError> {
    let sig = haltere_ros::shutdown::shutdown_signal().map_err(|source| BagError::Io {
        path: "signal handlers".into(),
        source,
    })?;
    Ok(async move {
        let s = sig.await;
        eprintln!("{s}: finishing");
    })
}

/// [`record::record`] until SIGINT/SIGTERM, on its own runtime (blocking).
pub fn record_until_signal(opts: record::RecordOptions) -> Result<BagSummary, BagError> {
    // Two workers: the DDS receive tasks keep draining while the writer
    // loop writes a chunk.
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|source| BagError::Io {
            path: "tokio runtime".into(),
            source,
        })?;
    let r = rt.block_on(async move {
        let stop = until_signal()?;
        record::record(opts, stop).await
    });
    // ros2-client's background tasks log harmless errors while torn down.
    rt.shutdown_timeout(std::time::Duration::from_millis(200));
    r
}

/// [`play::play`] until the bag ends or SIGINT/SIGTERM (blocking).
pub fn play_until_signal(opts: play::PlayOptions) -> Result<play::PlaySummary, BagError> {
    let rt = runtime()?;
    let r = rt.block_on(async move {
        let stop = until_signal()?;
        play::play(opts, stop).await
    });
    rt.shutdown_timeout(std::time::Duration::from_millis(200));
    r
}
