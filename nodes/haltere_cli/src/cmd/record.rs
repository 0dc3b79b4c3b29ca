//! `haltere record -o DIR [TOPIC[:pkg/msg/Type]...]`: records topics into a
//! rosbag2 directory (metadata.yaml + MCAP) until SIGINT/SIGTERM; see the
//! `haltere_bag` crate.

use std::path::PathBuf;

use clap::Args;

use crate::output::{CliError, CliResult};

#[derive(Args)]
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
    eprintln!(
        "recording {} on domain {domain_id} into {} (SIGINT to stop)",
        names.join(", "),
        a.output.display()
    );
    let s = haltere_bag::record_until_signal(haltere_bag::record::RecordOptions {
        dir: a.output,
        topics,
        domain_id,
        node_name: "haltere_record".into(),
    })
    .map_err(|e| CliError::Failed(e.into()))?;
    eprintln!(
        "wrote {}: {} messages over {:.3} s",
        s.dir.display(),
        s.message_count,
        s.duration_ns as f64 * 1e-9
    );
    for (topic, ty, n) in &s.topics {
        eprintln!("  {topic} ({ty}): {n}");
    }
    Ok(())
}
