//! `haltere compare`: the same scenario with haltere, true and no rate
//! feedback, overlaid (Fig. 5-9; Euler angles as Fig. 5-10).

use super::fly::{altitude_png, euler_png, top_view_png, write_flight, FlightOptions};
use crate::output::{write_json, CliError, CliResult};
use clap::Args;
use flight_sim::{fly_with_calibration, FeedbackMode, HaltereCalibration, Summary};
use serde::Serialize;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct CompareArgs {
    #[command(flatten)]
    pub flight: FlightOptions,
    /// Output directory: compare.json, top_view.png, altitude.png, euler.png and one sub-directory per mode
    #[arg(long, default_value = "out/compare")]
    pub out: PathBuf,
}

#[derive(Serialize)]
struct Entry {
    feedback: &'static str,
    outcome: &'static str,
    end_time_s: f64,
    summary: Summary,
}

pub fn run(a: CompareArgs) -> CliResult {
    let (scenario, base) = a.flight.load()?;
    let cal = HaltereCalibration::compute(&base).map_err(|e| CliError::Usage(e.to_string()))?;
    let mut flights = Vec::new();
    for mode in FeedbackMode::ALL {
        let cfg = flight_sim::SimConfig {
            feedback: mode,
            ..base.clone()
        };
        let t0 = std::time::Instant::now();
        let f = fly_with_calibration(&scenario, &cfg, &cal)
            .map_err(|e| CliError::Usage(e.to_string()))?;
        write_flight(
            &a.out.join(mode.name()),
            &scenario,
            &cfg,
            &f,
            t0.elapsed().as_secs_f64(),
        )?;
        eprintln!(
            "{:8} {} after {:.2} s",
            mode.name(),
            f.outcome.label(),
            f.end_time_s
        );
        flights.push((mode, f));
    }
    let refs: Vec<(&str, &flight_sim::Flight)> =
        flights.iter().map(|(m, f)| (m.name(), f)).collect();
    top_view_png(&a.out.join("top_view.png"), &scenario, &refs)?;
    altitude_png(&a.out.join("altitude.png"), &refs)?;
    euler_png(&a.out.join("euler.png"), &refs)?;
    let entries: Vec<Entry> = flights
        .iter()
        .map(|(m, f)| Entry {
            feedback: m.name(),
            outcome: f.outcome.label(),
            end_time_s: f.end_time_s,
            summary: f.summary(),
        })
        .collect();
    write_json(&a.out.join("compare.json"), &entries)?;
    eprintln!("wrote {}", a.out.display());
    Ok(())
}
