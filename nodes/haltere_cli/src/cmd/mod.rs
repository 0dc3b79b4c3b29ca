//! One module per subcommand.

mod calibrate;
mod compare_models;
mod datasheet;
mod decode;
mod error_map;
mod foxglove;
mod gyro_eval;
mod launch;
mod play;
mod record;
mod reindex;
mod ros_launch;
mod security;
mod supervise;
mod trajectory;
// Chapter 5 (closed-loop flight)
mod campaign;
mod compare;
mod design_study;
mod fly;
mod fly_graph;
mod params;
mod saccades;
mod stability;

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
    /// SROS2 keystore, enclaves and permissions (the files `ros2 security` makes)
    Security(security::SecurityArgs),
    /// Start a ROS 2 node graph (launch_configs/*.yaml), prefix its logs, stop it cleanly on SIGINT
    Launch(launch::LaunchArgs),
    /// Serve the graph's topics to Foxglove (WebSocket, cdr + ros2msg) until SIGINT
    Foxglove(foxglove::FoxgloveArgs),
    /// Record topics into a rosbag2 directory (metadata.yaml + MCAP) until SIGINT
    Record(record::RecordArgs),
    /// Republish a rosbag2 MCAP directory with its original timing (optionally /clock)
    Play(play::PlayArgs),
    /// Rebuild metadata.yaml and the MCAP summaries of a bag, also one cut off by a crash
    Reindex(reindex::ReindexArgs),
    /// Ch. 4 sensing chain: campaniform encoding and rate decoding, Figs. 4-4 and 4-6 to 4-8
    Decode(decode::DecodeArgs),
    /// Calibrate a rate decoder and write its constants (JSON) for --calibration
    Calibrate(calibrate::CalibrateArgs),
    /// Haltere gyro datasheet (range, scale factor, linearity, cross-axis, resolution, bandwidth, latency, noise)
    Datasheet(datasheet::DatasheetArgs),
    /// The gyro under threshold noise, on time-varying rates and in flight (NEES of /haltere/imu)
    GyroEval(gyro_eval::GyroEvalArgs),
    /// Closed-loop flight through a random obstacle arena (Ch. 5): Figs. 5-3, 5-6 to 5-8, 5-10, summary.json
    Fly(fly::FlyArgs),
    /// One scenario with haltere, true and no rate feedback, overlaid (Fig. 5-9)
    Compare(compare::CompareArgs),
    /// Many random arenas per feedback mode: success rates with confidence intervals, histograms
    Campaign(campaign::CampaignArgs),
    /// Haltere design study: ωn/ωh × ζ × sensilla × field range × beat, a campaign per point
    DesignStudy(design_study::DesignStudyArgs),
    /// Saccade statistics per amplitude class (Fig. 5-13) and the haltere-gain sweep (Bender and Dickinson)
    Saccades(saccades::SaccadesArgs),
    /// Lyapunov cross-coupling bound c/k < 0.5 (§5.3.1) against simulation, with and without drag
    Stability(stability::StabilityArgs),
    /// Derived parameters of Table 5-2, computed from Table 5-1 (SI)
    Params(params::ParamsArgs),
}

pub fn run(command: Command) -> CliResult {
    match command {
        Command::Fly(a) => fly::run(a),
        Command::Compare(a) => compare::run(a),
        Command::Campaign(a) => campaign::run(a),
        Command::DesignStudy(a) => design_study::run(a),
        Command::Stability(a) => stability::run(a),
        Command::Saccades(a) => saccades::run(a),
        Command::Params(a) => params::run(a),
        Command::Trajectory(a) => trajectory::run(a),
        Command::CompareModels(a) => compare_models::run(a),
        Command::ErrorMap(a) => error_map::run(a),
        Command::Launch(a) => launch::run(a),
        Command::Record(a) => record::run(a),
        Command::Foxglove(a) => foxglove::run(a),
        Command::Play(a) => play::run(a),
        Command::Reindex(a) => reindex::run(a),
        Command::Security(a) => security::run(a),
        Command::Decode(a) => decode::run_cmd(a),
        Command::Datasheet(a) => datasheet::run_cmd(a),
        Command::Calibrate(a) => calibrate::run(a),
        Command::GyroEval(a) => gyro_eval::run_cmd(a),
    }
}
