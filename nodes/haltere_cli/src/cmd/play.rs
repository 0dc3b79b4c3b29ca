//! `haltere play DIR [--rate X] [--clock] [--domain-id N]`: republishes a
//! rosbag2 MCAP directory with its original timing; see the `haltere_bag`
//! crate.

use std::path::PathBuf;
use std::time::Duration;

use clap::Args;

use crate::output::{CliError, CliResult};

#[derive(Args)]
pub struct PlayArgs {
    /// rosbag2 directory (metadata.yaml + .mcap) or a single .mcap file
    pub bag: PathBuf,
    /// Playback speed factor (2 = twice as fast)
    #[arg(long, default_value_t = 1.0)]
    pub rate: f64,
    /// Also publish /clock (rosgraph_msgs/msg/Clock) with the bag time
    #[arg(long)]
    pub clock: bool,
    /// Bag-time period of /clock messages, s
    #[arg(long, default_value_t = 0.001)]
    pub clock_period_s: f64,
    /// Seconds to wait before the first message, so subscribers can match
    #[arg(long, default_value_t = 1.0)]
    pub delay_s: f64,
    /// DDS domain (default: ROS_DOMAIN_ID, else 0)
    #[arg(long)]
    pub domain_id: Option<u16>,
}

fn seconds(name: &str, v: f64) -> CliResult<Duration> {
    Duration::try_from_secs_f64(v)
        .map_err(|_| CliError::Usage(format!("{name} {v}: not a duration")))
}

pub fn run(a: PlayArgs) -> CliResult {
    let domain_id =
        haltere_bag::resolve_domain(a.domain_id).map_err(|e| CliError::Usage(e.to_string()))?;
    if !(a.rate.is_finite() && a.rate > 0.0) {
        return Err(CliError::Usage(format!("--rate {}: must be > 0", a.rate)));
    }
    let s = haltere_bag::play_until_signal(haltere_bag::play::PlayOptions {
        dir: a.bag.clone(),
        rate: a.rate,
        clock: a.clock,
        clock_period: seconds("--clock-period-s", a.clock_period_s)?,
        domain_id,
        delay: seconds("--delay-s", a.delay_s)?,
        node_name: "haltere_play".into(),
    })
    .map_err(|e| CliError::Failed(e.into()))?;
    eprintln!(
        "played {}: {} messages ({} skipped, {} /clock) in {:.3} s wall for {:.3} s of bag time{}",
        a.bag.display(),
        s.published,
        s.skipped,
        s.clock_messages,
        s.wall.as_secs_f64(),
        s.bag.as_secs_f64(),
        if s.interrupted { ", interrupted" } else { "" }
    );
    Ok(())
}
