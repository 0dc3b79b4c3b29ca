//! One module per subcommand.

mod compare_models;
mod datasheet;
mod decode;
mod error_map;
mod launch;
mod trajectory;

use crate::output::CliResult;
use clap::Subcommand;

#[derive(Subcommand)]
pub enum Command {
    /// One haltere's out-of-plane trajectory θ(γ), Figs. 3-4 to 3-7
    Trajectory(trajectory::TrajectoryArgs),
    /// Eqs. (3-12), (3-13) and (3-14) side by side, Fig. 3-8
    CompareModels(compare_models::CompareArgs),
    /// Decoupling error over a pitch × yaw grid, Figs. 3-10 and 3-11
    ErrorMap(error_map::ErrorMapArgs),
    /// Ch. 4 sensing chain: campaniform encoding and rate decoding, Figs. 4-4 and 4-6 to 4-8
    Decode(decode::DecodeArgs),
    /// Haltere gyro datasheet (range, scale factor, linearity, cross-axis, resolution, bandwidth, latency, noise)
    Datasheet(datasheet::DatasheetArgs),
    /// Start a ROS 2 node graph (launch_configs/*.yaml), prefix its logs, stop it cleanly on SIGINT
    Launch(launch::LaunchArgs),
}

pub fn run(command: Command) -> CliResult {
    match command {
        Command::Trajectory(a) => trajectory::run(a),
        Command::CompareModels(a) => compare_models::run(a),
        Command::ErrorMap(a) => error_map::run(a),
        Command::Decode(a) => decode::run_cmd(a),
        Command::Datasheet(a) => datasheet::run_cmd(a),
        Command::Launch(a) => launch::run(a),
    }
}
