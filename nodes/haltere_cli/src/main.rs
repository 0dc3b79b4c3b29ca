//! `haltere`: experiments, figures and tools of the haltere project.
//!
//! Exit codes: 0 success, 1 runtime failure (e.g. a file cannot be written),
//! 2 bad input (an invalid option value or file), with a message naming it.

mod args;
mod cmd;
mod output;
mod plot;

use clap::Parser;

#[derive(Parser)]
#[command(
    name = "haltere",
    version,
    about = "Haltere-mediated flight stabilisation: experiments, figures and tools"
)]
#[command(
    long_about = "Reproduces and extends the dissertation \"Haltere mediated flight stabilization in Diptera\".\n\
                  Axes in these experiments are the dissertation's: body FRD (x1 roll forward, x2 pitch right, x3 yaw down),\n\
                  haltere frames b (right) and c (left). SI units throughout (s, rad, rad/s)."
)]
struct Cli {
    #[command(subcommand)]
    command: cmd::Command,
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    haltere_ros::log::dds_log_from_env();
    match cmd::run(cli.command) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::from(e.exit_code())
        }
    }
}
