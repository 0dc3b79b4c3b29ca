//! `haltere reindex DIR`: rebuilds `metadata.yaml` and the MCAP summaries of
//! a rosbag2 MCAP directory, as `ros2 bag reindex` does, also for files cut
//! off by a crash; see `haltere_bag::reindex`.

use std::path::PathBuf;

use clap::Args;

use crate::output::{CliError, CliResult};

const AFTER_HELP: &str = "\
Every *.mcap file of DIR is read from the start. Complete chunks are kept whole; from a chunk \
the file ends inside of (the one being written when the recorder died) every complete message \
is kept (uncompressed chunks, and zstd chunks up to their last complete zstd block); a complete \
chunk that fails its CRC is skipped and reported. A file that already ends with a summary and \
footer and reads without damage is left as it is; any other is rewritten (through a temporary \
file and a rename) with message indexes, chunk indexes, statistics, schemas and channels. \
Then metadata.yaml is written from what was read. \
Exit status: 0 done, 2 when DIR is not a bag directory (missing, not a directory, no .mcap file, \
a file that is not MCAP), 1 when a file cannot be read or written.";

#[derive(Args)]
#[command(after_help = AFTER_HELP)]
pub struct ReindexArgs {
    /// rosbag2 directory holding the .mcap files (metadata.yaml is rebuilt)
    pub dir: PathBuf,
    /// Only read and report; write nothing
    #[arg(long)]
    pub dry_run: bool,
    /// Keep each rewritten file's original as NAME.mcap.orig
    #[arg(long)]
    pub keep_original: bool,
    /// Uncompressed chunk size of rewritten files, bytes
    #[arg(long, default_value_t = haltere_bag::writer::CHUNK_SIZE)]
    pub chunk_size: u64,
}

pub fn run(a: ReindexArgs) -> CliResult {
    if a.chunk_size == 0 {
        return Err(CliError::Usage(
            "--chunk-size 0: must be at least 1 byte".into(),
        ));
    }
    let opts = haltere_bag::ReindexOptions {
        dry_run: a.dry_run,
        keep_original: a.keep_original,
        chunk_size: a.chunk_size,
    };
    let r = haltere_bag::reindex(&a.dir, &opts).map_err(|e| match e {
        haltere_bag::BagError::Invalid(m) => CliError::Usage(m),
        e => CliError::Failed(e.into()),
    })?;
    for f in &r.files {
        let what = if f.complete {
            "complete, left as it was".to_owned()
        } else if f.rewritten {
            "rewritten with a summary".to_owned()
        } else if a.dry_run {
            "would be rewritten".to_owned()
        } else {
            "left out".to_owned()
        };
        println!(
            "{}: {} bytes, {what}: {} messages in {} complete chunks{}{}",
            f.name,
            f.bytes,
            f.messages,
            f.chunks,
            if f.salvaged_messages > 0 {
                format!(" (of them {} from a cut-off chunk)", f.salvaged_messages)
            } else {
                String::new()
            },
            if f.damaged_chunks > 0 {
                format!(", {} damaged chunks skipped", f.damaged_chunks)
            } else {
                String::new()
            },
        );
        for p in &f.problems {
            println!("  {p}");
        }
        if f.unreadable_tail > 0 {
            println!("  {} bytes at the end could not be read", f.unreadable_tail);
        }
        if f.orphan_messages > 0 {
            println!(
                "  {} messages on channels never defined were dropped",
                f.orphan_messages
            );
        }
    }
    let info = &r.metadata.rosbag2_bagfile_information;
    println!(
        "{}metadata.yaml: {} messages over {:.3} s in {} files",
        if a.dry_run { "(dry run) " } else { "" },
        info.message_count,
        info.duration.nanoseconds as f64 * 1e-9,
        info.files.len()
    );
    for t in &info.topics_with_message_count {
        println!(
            "  {} ({}): {}",
            t.topic_metadata.name, t.topic_metadata.type_name, t.message_count
        );
    }
    Ok(())
}
