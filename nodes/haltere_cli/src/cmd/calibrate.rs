//! `haltere calibrate`: a decoder's calibration constants for one haltere and
//! field, written as the JSON file that `haltere decode --calibration` (and
//! any `rate_decoding::Calibration` reader) loads.

use super::decode::{field_usage, settings, DecoderArg, FieldArgs};
use crate::args::{ChapterArg, HaltereArgs, CHAPTER_HELP};
use crate::output::{CliError, CliResult};
use anyhow::Context;
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use rate_decoding::calibrated::{calibrate_calibrated, calibration_work};
use rate_decoding::{calibrate, Calibration, CalibrationSpec, DecoderKind};
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct CalibrateArgs {
    /// Decoder to calibrate (calibrated: the grid of combined rates, a few seconds; the others: their unit-rate runs)
    #[arg(long, value_enum, default_value_t = DecoderArg::Calibrated)]
    pub decoder: DecoderArg,
    #[arg(long, value_enum, help = CHAPTER_HELP)]
    pub chapter: Option<ChapterArg>,
    /// Calibration file to write (JSON, compact)
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub haltere: HaltereArgs,
    #[command(flatten)]
    pub field: FieldArgs,
}

pub fn run(a: CalibrateArgs) -> CliResult {
    let (params, field) = settings(&a.haltere, &a.field, a.chapter)?;
    let kind: DecoderKind = a.decoder.into();
    let spec = CalibrationSpec::default();
    let t0 = std::time::Instant::now();
    let cal = if kind == DecoderKind::Calibrated {
        let bar = ProgressBar::new(calibration_work(&spec.calibrated));
        bar.set_style(
            ProgressStyle::with_template(
                "{elapsed_precise} [{bar:40}] {pos}/{len} grid rows ({eta} left)",
            )
            .expect("static template")
            .progress_chars("=> "),
        );
        let c = calibrate_calibrated(&params, &field, &spec.calibrated, &|| bar.inc(1))
            .map_err(field_usage)?;
        bar.finish_and_clear();
        Calibration::Calibrated(c)
    } else {
        calibrate(kind, &params, &field, &spec).map_err(field_usage)?
    };
    let secs = t0.elapsed().as_secs_f64();
    let text = serde_json::to_string(&cal).map_err(|e| CliError::Failed(e.into()))?;
    if let Some(dir) = a.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    std::fs::write(&a.out, &text).with_context(|| format!("writing {}", a.out.display()))?;
    println!(
        "{} decoder calibrated in {secs:.2} s for f_h = {} Hz, f_n = {} Hz, ζ = {}, {} stroke, dt = {} s, \
         {} sensilla over ({}, {}] rad",
        kind.name(),
        params.beat_freq_hz,
        params.natural_freq_hz,
        params.damping_ratio,
        params.stroke.name(),
        params.dt,
        field.count,
        field.threshold_min,
        field.threshold_max
    );
    if let Calibration::Calibrated(c) = &cal {
        let s = c.tables().summary();
        println!(
            "  full scale ±{:.2} / ±{:.2} / ±{:.2} rad/s roll / pitch / yaw; grid {} × {} × {} nodes (Ω1, Ω2, Ω3) per side",
            s.full_scale[0],
            s.full_scale[1],
            s.full_scale[2],
            s.grid_nodes[0],
            s.grid_nodes[1],
            s.grid_nodes[2]
        );
    }
    println!("wrote {} ({} bytes)", a.out.display(), text.len());
    Ok(())
}
