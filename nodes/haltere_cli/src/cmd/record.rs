//! `haltere record -o DIR [TOPIC[:pkg/msg/Type]...]`: records topics into a
//! rosbag2 directory (metadata.yaml + MCAP) until SIGINT/SIGTERM; see the
//! `haltere_bag` crate.

use std::path::PathBuf;
use std::time::Duration;

use clap::Args;

use crate::output::{CliError, CliResult};

/// What a `kill -9` loses, for --help.
const AFTER_HELP: &str = "\
Crash safety: messages are stored in MCAP chunks that are written to the file whole, \
with their message indexes, when they reach --chunk-size bytes or every --flush-interval-s. \
If the recorder dies (kill -9, OOM, panic) the file keeps every closed chunk and loses only \
the open one: at most the last --flush-interval-s of messages, and less when chunks fill \
faster (64 KiB hold about 0.1 s of the four gyro topics). `haltere reindex DIR` then \
rebuilds the MCAP summary and metadata.yaml. The file is also fsynced every \
--fsync-interval-s, which bounds what a power loss loses to that interval plus the open chunk.";

#[derive(Args)]
#[command(after_help = AFTER_HELP)]
pub struct RecordArgs {
    /// Output directory (created; must not exist)
    #[arg(short = 'o', long)]
    pub output: PathBuf,
    /// Topics, default the gyro topics (/fly/imu/truth, /haltere/imu,
    /// /haltere/{left,right}/afferents); other topics as TOPIC:pkg/msg/Type
    pub topics: Vec<String>,
    /// DDS domain (default: ROS_DOMAIN_ID, else 0)
    #[arg(long)]
    pub domain_id: Option<u16>,
    /// Uncompressed MCAP chunk size, bytes: a chunk is written out when full
    #[arg(long, default_value_t = haltere_bag::writer::CHUNK_SIZE)]
    pub chunk_size: u64,
    /// Write the open chunk out at least this often, s (bounds what a kill -9 loses)
    #[arg(long, default_value_t = haltere_bag::record::FLUSH_PERIOD.as_secs_f64())]
    pub flush_interval_s: f64,
    /// fsync the file this often, s; 0: never (bounds what a power loss loses)
    #[arg(long, default_value_t = haltere_bag::record::FSYNC_PERIOD.as_secs_f64())]
    pub fsync_interval_s: f64,
    /// Chunk compression: none or zstd
    #[arg(long, default_value = "none")]
    pub compression: String,
    /// Split into numbered files before this many bytes (0: no split), as ros2 bag record
    #[arg(long, default_value_t = 0)]
    pub max_bag_size: u64,
    /// Split into numbered files after this many seconds of messages (0: no split)
    #[arg(long, default_value_t = 0.0)]
    pub max_bag_duration: f64,
    /// Print a line each time chunks are written out (messages on disk so far)
    #[arg(long)]
    pub log_flushes: bool,
}

fn seconds(name: &str, v: f64) -> CliResult<Duration> {
    Duration::try_from_secs_f64(v)
        .map_err(|_| CliError::Usage(format!("{name} {v}: not a duration in seconds")))
}

pub fn run(a: RecordArgs) -> CliResult {
    let names: Vec<String> = if a.topics.is_empty() {
        haltere_bag::record::DEFAULT_TOPICS
            .iter()
            .map(|s| s.to_string())
            .collect()
    } else {
        a.topics.clone()
    };
    let topics = names
        .iter()
        .map(|t| haltere_bag::record::parse_topic_arg(t))
        .collect::<Result<Vec<_>, _>>()
        .map_err(CliError::Usage)?;
    let domain_id =
        haltere_bag::resolve_domain(a.domain_id).map_err(|e| CliError::Usage(e.to_string()))?;
    if a.chunk_size == 0 {
        return Err(CliError::Usage(
            "--chunk-size 0: must be at least 1 byte".into(),
        ));
    }
    let flush_interval = seconds("--flush-interval-s", a.flush_interval_s)?;
    if flush_interval.is_zero() {
        return Err(CliError::Usage(format!(
            "--flush-interval-s {}: must be > 0",
            a.flush_interval_s
        )));
    }
    let fsync_interval = seconds("--fsync-interval-s", a.fsync_interval_s)?;
    let compression: haltere_bag::ChunkCompression = a
        .compression
        .parse()
        .map_err(|e| CliError::Usage(format!("--compression {e}")))?;
    let max_bag_duration = seconds("--max-bag-duration", a.max_bag_duration)?;
    if a.output.exists() {
        return Err(CliError::Usage(format!(
            "-o {}: exists already; choose a new output directory",
            a.output.display()
        )));
    }
    let mut opts = haltere_bag::record::RecordOptions::new(a.output.clone(), topics, domain_id);
    opts.settings = haltere_bag::WriteSettings {
        chunk_size: a.chunk_size,
        compression,
        max_bag_size: (a.max_bag_size > 0).then_some(a.max_bag_size),
        max_bag_duration_ns: (!max_bag_duration.is_zero())
            .then(|| max_bag_duration.as_nanos().min(u64::MAX as u128) as u64),
    };
    opts.flush_interval = flush_interval;
    opts.fsync_interval = (!fsync_interval.is_zero()).then_some(fsync_interval);
    opts.log_flushes = a.log_flushes;
    eprintln!(
        "recording {} on domain {domain_id} into {} (SIGINT to stop)",
        names.join(", "),
        a.output.display()
    );
    let s = haltere_bag::record_until_signal(opts).map_err(|e| CliError::Failed(e.into()))?;
    eprintln!(
        "wrote {}: {} messages over {:.3} s in {}",
        s.dir.display(),
        s.message_count,
        s.duration_ns as f64 * 1e-9,
        s.files.join(", ")
    );
    for (topic, ty, n) in &s.topics {
        eprintln!("  {topic} ({ty}): {n}");
    }
    Ok(())
}
