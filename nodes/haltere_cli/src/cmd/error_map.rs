//! `haltere error-map`: decoupling errors over pitch × yaw, Figs. 3-10 and 3-11.

use crate::args::{usage, HaltereArgs, ModelArg, WindowArgs};
use crate::output::{write_json, CliError, CliResult};
use crate::plot::{heat_maps, HeatPanel};
use clap::Args;
use haltere_sensing::error_map::{compute, ErrorMapSpec};
use indicatif::{ProgressBar, ProgressStyle};
use serde_json::json;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Args, Debug)]
pub struct ErrorMapArgs {
    /// Fixed body roll rate W1, rad/s (Fig. 3-10: 0, Fig. 3-11: 5)
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub roll: f64,
    /// Pitch and yaw span [−max, max], rad/s
    #[arg(long, default_value_t = 20.0, allow_negative_numbers = true)]
    pub max_rate: f64,
    /// Grid points per axis
    #[arg(long, default_value_t = 41)]
    pub points: usize,
    /// Equation of motion simulated (the decoder is always calibrated on (3-13))
    #[arg(long, value_enum, default_value_t = ModelArg::Nonlinear)]
    pub model: ModelArg,
    #[command(flatten)]
    pub haltere: HaltereArgs,
    #[command(flatten)]
    pub window: WindowArgs,
    /// JSON output: max_abs_error, rms_abs_error (rad/s, per axis), settings, the grid
    #[arg(long, default_value = "out/error_map.json")]
    pub json: PathBuf,
    /// PNG figure: three heat maps, roll, pitch and yaw error
    #[arg(long, default_value = "out/error_map.png")]
    pub plot: PathBuf,
}

pub fn run(a: ErrorMapArgs) -> CliResult {
    let spec = ErrorMapSpec {
        params: a.haltere.params(a.model.into())?,
        window: a.window.window()?,
        roll: a.roll,
        max_rate: a.max_rate,
        points: a.points,
    };
    spec.validate().map_err(usage)?;
    if a.points > 1001 {
        return Err(CliError::Usage(format!(
            "invalid value for --points: at most 1001, got {}",
            a.points
        )));
    }
    let n = (a.points * a.points) as u64;
    let bar = ProgressBar::new(n).with_style(
        ProgressStyle::with_template(
            "{spinner} error map [{bar:40}] {pos}/{len} cases, {elapsed} (eta {eta})",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    let started = Instant::now();
    let map = compute(&spec, || bar.inc(1)).map_err(usage)?;
    bar.finish_and_clear();
    let seconds = started.elapsed().as_secs_f64();

    write_json(
        &a.json,
        &json!({
            "max_abs_error": map.max_abs_error,
            "rms_abs_error": map.rms_abs_error,
            "units": "rad/s",
            "settings": {
                "roll_rad_s": spec.roll,
                "max_rate_rad_s": spec.max_rate,
                "points": spec.points,
                "cycles": spec.window.cycles,
                "averaged_cycles": spec.window.averaged_cycles,
                "params": spec.params,
                "decoder": "mid-stroke averaged magnitude (Ω1) and slope dθ/dγ (Ω3), §3.3.4",
                "calibration_model": "linear (3-13) at unit rate",
                "body_frame": "FRD (x1 roll forward, x2 pitch right, x3 yaw down)",
            },
            "calibration": map.calibration,
            "grid": {
                "pitch_rad_s": map.pitch,
                "yaw_rad_s": map.yaw,
                "layout": "error[axis][iy * points + ip], pitch along ip, yaw along iy",
                "error_roll": map.error[0],
                "error_pitch": map.error[1],
                "error_yaw": map.error[2],
            },
            "wall_time_s": seconds,
        }),
    )?;
    let names = ["roll", "pitch", "yaw"];
    let panels: Vec<HeatPanel> = names
        .iter()
        .zip(&map.error)
        .map(|(name, values)| HeatPanel {
            title: format!("{name} rate error"),
            values,
        })
        .collect();
    heat_maps(
        &a.plot,
        &format!(
            "Decoupling error, eq. ({}), roll = {} rad/s, fn = {} Hz, ζ = {}",
            spec.params.model.equation(),
            spec.roll,
            spec.params.natural_freq_hz,
            spec.params.damping_ratio
        ),
        ("pitch rate W2 (rad/s)", &map.pitch),
        ("yaw rate W3 (rad/s)", &map.yaw),
        "error (rad/s)",
        &panels,
    )?;
    let (m, r) = (map.max_abs_error, map.rms_abs_error);
    println!(
        "{} cases in {seconds:.2} s\nmax |error| (rad/s): roll {:.4}, pitch {:.4}, yaw {:.4}\nrms error   (rad/s): roll {:.4}, pitch {:.4}, yaw {:.4}\nwrote {} and {}",
        n,
        m.roll,
        m.pitch,
        m.yaw,
        r.roll,
        r.pitch,
        r.yaw,
        a.json.display(),
        a.plot.display()
    );
    Ok(())
}
