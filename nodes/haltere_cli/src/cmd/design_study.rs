//! `haltere design-study`: which haltere would a flapping-wing robot copy?
//!
//! A full factorial grid over five haltere design variables, each point a
//! Ch. 5 campaign in the haltere feedback mode (same arenas for every point,
//! seeds `seed … seed + arenas − 1`), with the decoder calibrated for that
//! point's haltere and field:
//!
//! | variable | flag | in the model |
//! |---|---|---|
//! | ωn/ωh | `--ratios` | `HaltereParams::natural_freq_hz = ratio · beat` |
//! | ζ | `--dampings` | `HaltereParams::damping_ratio` |
//! | sensilla N | `--sensilla` | `CampaniformParams::count` |
//! | field range θmax | `--field-range-mrad` | `CampaniformParams::threshold_max` (θmin = 0) |
//! | beat f_h | `--beats` | `HaltereParams::beat_freq_hz` (also the muscle lag 1/f_h, §5.3.3) |
//!
//! Points are numbered in a fixed nested order (beat, ratio, ζ, N, θmax, the
//! last fastest), so `--point K` or `--points A..B` runs the same flights on
//! any machine. `--shard I/N` (or `auto`, from a Slurm job array or a
//! Kubernetes Indexed Job, as `haltere campaign --shard`) runs the slice
//! `⌊I·P/N⌋ .. ⌊(I+1)·P/N⌋` of the P points. Each finished point is written
//! to `OUT/points/point_KKKK.json` (a temporary file, then a rename), and a
//! point already there is not run again. Once every point of the grid is
//! present, the unsharded run writes the summary: `design_study.json`,
//! `design_study.csv` and the figures. `--summarize` only writes the summary
//! (the merge step after an array job). The summary holds no wall-clock
//! times, so a sharded study merges to the bytes of the unsharded one; the
//! wall times go to `timing.json`.
//!
//! The campaign itself is `flight_sim::campaign::run_campaign`.

use super::decode::DecoderArg;
use crate::output::{csv_writer, write_json, CliError, CliResult};
use crate::plot::{stacked_line_charts, Axes, Series, PALETTE};
use anyhow::Context;
use behaviour::GeneratorParams;
use clap::Args;
use flight_sim::campaign::{run_campaign, CampaignSpec, MeanCi, ModeStats, Proportion, RunRecord};
use flight_sim::shard::{self, ShardRequest, ShardSpec};
use flight_sim::{FeedbackMode, SimConfig};
use fly_plant::Species;
use indicatif::{ProgressBar, ProgressStyle};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

#[derive(Args, Debug)]
pub struct DesignStudyArgs {
    /// Output directory: points/point_KKKK.json, design_study.json, design_study.csv, figures
    #[arg(long, default_value = "out/design_study")]
    pub out: PathBuf,
    /// Random arenas per design point (seeds S, S+1, …; the same for every point)
    #[arg(long, default_value_t = 100)]
    pub arenas: usize,
    /// First arena seed
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Out-of-plane natural frequency as multiples of the beat frequency, ωn/ωh
    #[arg(long, value_delimiter = ',', default_values_t = vec![1.5, 2.0, 3.0])]
    pub ratios: Vec<f64>,
    /// Out-of-plane damping ratios ζ
    #[arg(long, value_delimiter = ',', default_values_t = vec![0.5, 1.0])]
    pub dampings: Vec<f64>,
    /// Campaniform sensilla per haltere
    #[arg(long, value_delimiter = ',', default_values_t = vec![55, 110, 220])]
    pub sensilla: Vec<usize>,
    /// Field range: top threshold θmax, mrad (thresholds evenly over (0, θmax])
    #[arg(long, value_delimiter = ',', default_values_t = vec![6.25, 12.5, 25.0])]
    pub field_range_mrad: Vec<f64>,
    /// Haltere beat frequencies f_h, Hz
    #[arg(long, value_delimiter = ',', default_values_t = vec![150.0, 200.0])]
    pub beats: Vec<f64>,
    /// Rate decoder, calibrated for each design point (default: calibrated)
    #[arg(long, value_enum, default_value_t = DecoderArg::Calibrated)]
    pub decoder: DecoderArg,
    /// Species preset YAML for the body (default: Calliphora vicina); the haltere beat is the study's
    #[arg(long)]
    pub species: Option<PathBuf>,
    /// Simulation configuration YAML (as `haltere fly --config`), the base of every point, e.g.
    /// launch_configs/presets/behaviour_first_guess.yaml for the behaviour gains before the fit
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Run only design point K (0-based, in the order of --list)
    #[arg(long, conflicts_with = "points")]
    pub point: Option<usize>,
    /// Run only design points A..B (half-open, 0-based), e.g. 0..27
    #[arg(long)]
    pub points: Option<String>,
    /// Run only slice I/N (0-based) of the design points, ⌊I·P/N⌋..⌊(I+1)·P/N⌋, for a job
    /// array (no summary; merge with --summarize); `auto`: from SLURM_ARRAY_TASK_ID or
    /// JOB_COMPLETION_INDEX, as `haltere campaign --shard`
    #[arg(long, value_name = "I/N|auto", conflicts_with_all = ["point", "points", "summarize"])]
    pub shard: Option<ShardRequest>,
    /// N of --shard auto: needed with JOB_COMPLETION_INDEX, and for a re-submitted subset of a
    /// Slurm array --array=0-(N-1)
    #[arg(long, requires = "shard")]
    pub shard_count: Option<usize>,
    /// Print the enumerated design points as JSON and exit
    #[arg(long)]
    pub list: bool,
    /// Run nothing; write the summary from the point files in --out (after an array job)
    #[arg(long)]
    pub summarize: bool,
    /// With --summarize: summarize the points present even if the grid is incomplete
    /// (the summary lists the missing ones; its means are over the present points)
    #[arg(long, requires = "summarize")]
    pub partial: bool,
    /// Longest flight, s (default: the arenas' own duration); for quick checks
    #[arg(long, hide = true)]
    pub duration: Option<f64>,
}

/// One design of the grid.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Design {
    /// Haltere beat frequency f_h, Hz.
    pub beat_hz: f64,
    /// ωn/ωh.
    pub ratio: f64,
    /// ζ.
    pub damping: f64,
    /// Sensilla per haltere.
    pub sensilla: usize,
    /// θmax, mrad.
    pub field_range_mrad: f64,
}

impl Design {
    /// The Ch. 5 haltere (§5.3.3) and field (`flight_sim::sensing`).
    pub const CHAPTER5: Design = Design {
        beat_hz: 150.0,
        ratio: 2.0,
        damping: 1.0,
        sensilla: 110,
        field_range_mrad: 12.5,
    };

    /// `base` with this design's haltere and field.
    pub fn config(&self, base: &SimConfig) -> SimConfig {
        let mut c = base.clone();
        c.haltere.beat_freq_hz = self.beat_hz;
        c.haltere.natural_freq_hz = self.ratio * self.beat_hz;
        c.haltere.damping_ratio = self.damping;
        c.campaniform.count = self.sensilla;
        c.campaniform.threshold_min = 0.0;
        c.campaniform.threshold_max = self.field_range_mrad / 1000.0;
        c
    }

    fn label(&self) -> String {
        format!(
            "f_h {} Hz, ωn/ωh {}, ζ {}, N {}, θmax {} mrad",
            self.beat_hz, self.ratio, self.damping, self.sensilla, self.field_range_mrad
        )
    }
}

/// The grid's levels.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Grid {
    pub beats_hz: Vec<f64>,
    pub ratios: Vec<f64>,
    pub dampings: Vec<f64>,
    pub sensilla: Vec<usize>,
    pub field_ranges_mrad: Vec<f64>,
}

impl Grid {
    fn from_args(a: &DesignStudyArgs) -> Result<Self, CliError> {
        let g = Grid {
            beats_hz: a.beats.clone(),
            ratios: a.ratios.clone(),
            dampings: a.dampings.clone(),
            sensilla: a.sensilla.clone(),
            field_ranges_mrad: a.field_range_mrad.clone(),
        };
        g.validate()?;
        Ok(g)
    }

    fn validate(&self) -> Result<(), CliError> {
        let positive = |flag: &str, v: &[f64], zero_ok: bool| -> Result<(), CliError> {
            if v.is_empty() {
                return Err(CliError::Usage(format!("invalid value for {flag}: empty")));
            }
            for &x in v {
                if !(x.is_finite() && (x > 0.0 || (zero_ok && x == 0.0))) {
                    return Err(CliError::Usage(format!(
                        "invalid value for {flag}: {x} (must be finite and > 0)"
                    )));
                }
            }
            Ok(())
        };
        positive("--beats", &self.beats_hz, false)?;
        positive("--ratios", &self.ratios, false)?;
        positive("--dampings", &self.dampings, true)?;
        positive("--field-range-mrad", &self.field_ranges_mrad, false)?;
        if self.sensilla.is_empty() || self.sensilla.contains(&0) {
            return Err(CliError::Usage(
                "invalid value for --sensilla: every count must be at least 1".into(),
            ));
        }
        Ok(())
    }

    /// Every design, in the fixed order of the point numbers (beat outermost,
    /// field range innermost).
    pub fn points(&self) -> Vec<Design> {
        let mut out = Vec::new();
        for &beat_hz in &self.beats_hz {
            for &ratio in &self.ratios {
                for &damping in &self.dampings {
                    for &sensilla in &self.sensilla {
                        for &field_range_mrad in &self.field_ranges_mrad {
                            out.push(Design {
                                beat_hz,
                                ratio,
                                damping,
                                sensilla,
                                field_range_mrad,
                            });
                        }
                    }
                }
            }
        }
        out
    }
}

/// What every point of one study shares; a point file with another key
/// belongs to another study and is refused.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StudyKey {
    pub arenas: usize,
    pub first_seed: u64,
    pub species: String,
    pub decoder: String,
    pub duration_s: Option<f64>,
    /// `haltere campaign`'s code version: the package version and a hash of the sources,
    /// the toolchain and the target.
    pub code_version: String,
    /// The behaviour gains every point flies with (from `--config`, else the defaults).
    pub behaviour: behaviour::BehaviourParams,
    /// `flight_sim::shard::campaign_id` of the study's base campaign (haltere mode, the base
    /// configuration before a design is applied): covers every field of the configuration,
    /// the arena generator and the code version.
    pub base_campaign_id: String,
}

/// One finished design point. The campaign's statistics and runs are kept
/// as JSON for the record (NaN, e.g. the time to target of a design that
/// never arrives, is written as null); [`Row`] is the typed summary.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PointResult {
    pub key: StudyKey,
    pub index: usize,
    pub design: Design,
    /// The summary row (NaN where nothing was flown).
    pub row: Row,
    /// Why the design could not be flown, if it could not.
    pub error: Option<String>,
    /// Wall time of the point (calibration and flights), s. Not part of the summary.
    #[serde(deserialize_with = "nan_if_null")]
    pub wall_s: f64,
    /// `flight_sim::campaign::ModeStats` of the haltere mode (null if not flown).
    pub stats: serde_json::Value,
    /// Every flight (`flight_sim::campaign::RunRecord`).
    pub runs: serde_json::Value,
}

/// JSON writes NaN as null; read it back as NaN.
fn nan_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Option::<f64>::deserialize(d).map(|v| v.unwrap_or(f64::NAN))
}

/// Parses `A..B` (half-open) against `n` points.
pub fn parse_points(s: &str, n: usize) -> Result<std::ops::Range<usize>, String> {
    let (a, b) = s
        .split_once("..")
        .ok_or_else(|| format!("invalid value for --points: {s:?} (expected A..B)"))?;
    let a: usize = a
        .trim()
        .parse()
        .map_err(|_| format!("invalid value for --points: {s:?} (A is not a number)"))?;
    let b: usize = b
        .trim()
        .parse()
        .map_err(|_| format!("invalid value for --points: {s:?} (B is not a number)"))?;
    if a >= b || b > n {
        return Err(format!(
            "invalid value for --points: {s:?} (need A < B ≤ {n}, the number of design points)"
        ));
    }
    Ok(a..b)
}

fn point_path(out: &Path, k: usize) -> PathBuf {
    out.join("points").join(format!("point_{k:04}.json"))
}

/// Reads point `k` if it is there; refuses a file of another study or design.
fn read_point(
    out: &Path,
    k: usize,
    key: &StudyKey,
    design: &Design,
) -> Result<Option<PointResult>, CliError> {
    let p = point_path(out, k);
    let text = match std::fs::read_to_string(&p) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(CliError::Usage(format!("cannot read {}: {e}", p.display()))),
    };
    let r: PointResult = serde_json::from_str(&text)
        .map_err(|e| CliError::Usage(format!("invalid point file {}: {e}", p.display())))?;
    if r.index != k || r.design != *design {
        return Err(CliError::Usage(format!(
            "{} holds point {} ({}), but point {k} of this grid is {}",
            p.display(),
            r.index,
            r.design.label(),
            design.label()
        )));
    }
    if r.key != *key {
        return Err(CliError::Usage(format!(
            "{} belongs to another study ({:?}; this one is {:?}); use another --out",
            p.display(),
            r.key,
            key
        )));
    }
    Ok(Some(r))
}

/// Writes `value` as pretty JSON to `path` through a temporary file of this
/// process and a rename (`flight_sim::shard::write_atomic`), so a
/// half-written point is never taken for a finished one.
fn write_atomic(path: &Path, value: &impl Serialize) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(value)? + "\n";
    shard::write_atomic(path, text.as_bytes()).map_err(anyhow::Error::from)
}

/// Flies one design point over the study's arenas (haltere feedback only).
pub fn run_point(
    key: &StudyKey,
    index: usize,
    design: &Design,
    base: &SimConfig,
    generator: &GeneratorParams,
    progress: &(dyn Fn() + Sync),
) -> PointResult {
    let t0 = std::time::Instant::now();
    let spec = CampaignSpec {
        arenas: key.arenas,
        seed: key.first_seed,
        modes: vec![FeedbackMode::Haltere],
        generator: *generator,
        config: design.config(base),
    };
    let (stats, error, runs): (Option<ModeStats>, _, Vec<RunRecord>) =
        match spec.config.haltere.validate() {
            Err(e) => (None, Some(e.within("haltere").to_string()), Vec::new()),
            Ok(()) => match run_campaign(&spec, progress) {
                Ok(report) => (report.modes.into_iter().next(), None, report.runs),
                Err(e) => (None, Some(e.to_string()), Vec::new()),
            },
        };
    let wall_s = t0.elapsed().as_secs_f64();
    PointResult {
        key: key.clone(),
        index,
        design: *design,
        row: Row::of(index, design, stats.as_ref(), runs.len(), &error),
        error,
        wall_s,
        stats: serde_json::to_value(&stats).unwrap_or(serde_json::Value::Null),
        runs: serde_json::to_value(&runs).unwrap_or(serde_json::Value::Null),
    }
}

/// One row of the summary table (rates are shares, times in s).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Row {
    index: usize,
    #[serde(deserialize_with = "nan_if_null")]
    beat_hz: f64,
    #[serde(deserialize_with = "nan_if_null")]
    ratio: f64,
    #[serde(deserialize_with = "nan_if_null")]
    damping: f64,
    sensilla: usize,
    #[serde(deserialize_with = "nan_if_null")]
    field_range_mrad: f64,
    runs: usize,
    #[serde(deserialize_with = "nan_if_null")]
    success: f64,
    #[serde(deserialize_with = "nan_if_null")]
    success_ci_lo: f64,
    #[serde(deserialize_with = "nan_if_null")]
    success_ci_hi: f64,
    #[serde(deserialize_with = "nan_if_null")]
    rate_error: f64,
    #[serde(deserialize_with = "nan_if_null")]
    rate_error_ci_lo: f64,
    #[serde(deserialize_with = "nan_if_null")]
    rate_error_ci_hi: f64,
    #[serde(deserialize_with = "nan_if_null")]
    time_to_target_s: f64,
    #[serde(deserialize_with = "nan_if_null")]
    time_ci_lo: f64,
    #[serde(deserialize_with = "nan_if_null")]
    time_ci_hi: f64,
    #[serde(deserialize_with = "nan_if_null")]
    diverged: f64,
    error: String,
}

impl Row {
    fn of(
        index: usize,
        d: &Design,
        stats: Option<&ModeStats>,
        runs: usize,
        error: &Option<String>,
    ) -> Self {
        let nan = f64::NAN;
        let (s, e, t, div) = match stats {
            Some(m) => (
                m.success,
                m.haltere_relative_error_dynamic,
                m.time_to_target_s,
                m.diverged.rate,
            ),
            None => (Proportion::new(0, 0), MeanCi::of(&[]), MeanCi::of(&[]), nan),
        };
        Row {
            index,
            beat_hz: d.beat_hz,
            ratio: d.ratio,
            damping: d.damping,
            sensilla: d.sensilla,
            field_range_mrad: d.field_range_mrad,
            runs,
            success: s.rate,
            success_ci_lo: s.ci95[0],
            success_ci_hi: s.ci95[1],
            rate_error: e.mean,
            rate_error_ci_lo: e.ci95[0],
            rate_error_ci_hi: e.ci95[1],
            time_to_target_s: t.mean,
            time_ci_lo: t.ci95[0],
            time_ci_hi: t.ci95[1],
            diverged: div,
            error: error.clone().unwrap_or_default(),
        }
    }
}

/// The summary of a complete grid.
#[derive(Debug, Serialize)]
struct Summary {
    key: StudyKey,
    grid: Grid,
    /// Points summarized.
    points: usize,
    /// Points of the grid not (yet) flown (`--partial`); empty for a complete grid.
    missing: Vec<usize>,
    flights: usize,
    /// Best design: most successes; ties by the lower mean rate error.
    best: Row,
    /// Lowest mean rate error among the designs whose success interval
    /// overlaps the best one's.
    best_rate_error: Row,
    /// The Ch. 5 design, if it is in the grid.
    chapter5: Option<Row>,
    /// Designs whose success interval overlaps the best one's.
    indistinguishable_in_success: usize,
    /// Main effects: per variable and level, the mean over the other
    /// variables of success and rate error.
    main_effects: Vec<MainEffect>,
    rows: Vec<Row>,
}

/// The points' wall times (`timing.json`; apart from the summary, which
/// depends on the study alone).
#[derive(Debug, Serialize)]
struct Timing {
    /// Sum over the points, s (as if one process ran them one after another).
    wall_s_sum: f64,
    /// The slowest point, s.
    wall_s_max: f64,
    points: Vec<PointTiming>,
}

#[derive(Debug, Serialize)]
struct PointTiming {
    index: usize,
    wall_s: f64,
}

#[derive(Debug, Clone, Serialize)]
struct MainEffect {
    variable: &'static str,
    level: f64,
    points: usize,
    success: f64,
    rate_error: f64,
    time_to_target_s: f64,
}

fn level_of(variable: &str, d: &Design) -> f64 {
    match variable {
        "beat_hz" => d.beat_hz,
        "ratio" => d.ratio,
        "damping" => d.damping,
        "sensilla" => d.sensilla as f64,
        _ => d.field_range_mrad,
    }
}

const VARIABLES: [(&str, &str); 5] = [
    ("ratio", "ωn/ωh"),
    ("damping", "damping ratio ζ"),
    ("sensilla", "sensilla per haltere"),
    ("field_range_mrad", "field range θmax (mrad)"),
    ("beat_hz", "beat frequency f_h (Hz)"),
];

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let v: Vec<f64> = v.filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        f64::NAN
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

fn main_effects(grid: &Grid, results: &[PointResult], rows: &[Row]) -> Vec<MainEffect> {
    let mut out = Vec::new();
    for (var, _) in VARIABLES {
        let levels: Vec<f64> = match var {
            "beat_hz" => grid.beats_hz.clone(),
            "ratio" => grid.ratios.clone(),
            "damping" => grid.dampings.clone(),
            "sensilla" => grid.sensilla.iter().map(|&n| n as f64).collect(),
            _ => grid.field_ranges_mrad.clone(),
        };
        for level in levels {
            let sel: Vec<&Row> = results
                .iter()
                .zip(rows)
                .filter(|(p, _)| level_of(var, &p.design) == level)
                .map(|(_, r)| r)
                .collect();
            out.push(MainEffect {
                variable: var,
                level,
                points: sel.len(),
                success: mean(sel.iter().map(|r| r.success)),
                rate_error: mean(sel.iter().map(|r| r.rate_error)),
                time_to_target_s: mean(sel.iter().map(|r| r.time_to_target_s)),
            });
        }
    }
    out
}

fn summarize(
    out: &Path,
    key: &StudyKey,
    grid: &Grid,
    results: &[PointResult],
    missing: Vec<usize>,
) -> Result<Summary, CliError> {
    let rows: Vec<Row> = results.iter().map(|p| p.row.clone()).collect();
    let flown: Vec<&Row> = rows.iter().filter(|r| r.runs > 0).collect();
    if flown.is_empty() {
        return Err(CliError::Usage("no design point could be flown".into()));
    }
    let better = |a: &&Row, b: &&Row| {
        b.success
            .total_cmp(&a.success)
            .then(a.rate_error.total_cmp(&b.rate_error))
            .then(a.index.cmp(&b.index))
    };
    let mut ranked = flown.clone();
    ranked.sort_by(better);
    let best = ranked[0].clone();
    let close: Vec<&Row> = flown
        .iter()
        .copied()
        .filter(|r| r.success_ci_hi >= best.success_ci_lo)
        .collect();
    let best_rate_error = close
        .iter()
        .min_by(|a, b| {
            a.rate_error
                .total_cmp(&b.rate_error)
                .then(a.index.cmp(&b.index))
        })
        .map(|r| (*r).clone())
        .unwrap_or_else(|| best.clone());
    let chapter5 = results
        .iter()
        .zip(&rows)
        .find(|(p, _)| p.design == Design::CHAPTER5)
        .map(|(_, r)| r.clone());
    let summary = Summary {
        key: key.clone(),
        grid: grid.clone(),
        points: results.len(),
        missing,
        flights: rows.iter().map(|r| r.runs).sum(),
        best,
        best_rate_error,
        chapter5,
        indistinguishable_in_success: close.len(),
        main_effects: main_effects(grid, results, &rows),
        rows,
    };
    let mut w = csv_writer(&out.join("design_study.csv"))?;
    for r in &summary.rows {
        w.serialize(r).map_err(anyhow::Error::from)?;
    }
    w.flush().map_err(anyhow::Error::from)?;
    figures(out, results, &summary)?;
    let timing = Timing {
        wall_s_sum: results.iter().map(|p| p.wall_s).sum(),
        wall_s_max: results.iter().map(|p| p.wall_s).fold(0.0, f64::max),
        points: results
            .iter()
            .map(|p| PointTiming {
                index: p.index,
                wall_s: p.wall_s,
            })
            .collect(),
    };
    write_json(&out.join("timing.json"), &timing)?;
    // Last, and whole or not at all: a design_study.json is always a finished summary.
    write_atomic(&out.join("design_study.json"), &summary)?;
    Ok(summary)
}

/// Two figures, one panel per variable: every point as a dot at its level,
/// and the main effect (mean over the other variables) as a line.
fn figures(out: &Path, results: &[PointResult], s: &Summary) -> anyhow::Result<()> {
    let panels = |value: &dyn Fn(&Row) -> f64, what: &'static str, titles: &'static [&str; 5]| {
        VARIABLES
            .iter()
            .zip(titles)
            .map(|(&(var, xlabel), title)| {
                let dots: Vec<(f64, f64)> = results
                    .iter()
                    .zip(&s.rows)
                    .map(|(p, r)| (level_of(var, &p.design), value(r)))
                    .filter(|(_, y)| y.is_finite())
                    .collect();
                // The other four variables at the Ch. 5 design.
                let mut slice: Vec<(f64, f64)> = results
                    .iter()
                    .zip(&s.rows)
                    .filter(|(p, _)| {
                        VARIABLES.iter().all(|&(v, _)| {
                            v == var || level_of(v, &p.design) == level_of(v, &Design::CHAPTER5)
                        })
                    })
                    .map(|(p, r)| (level_of(var, &p.design), value(r)))
                    .filter(|(_, y)| y.is_finite())
                    .collect();
                slice.sort_by(|a, b| a.0.total_cmp(&b.0));
                let main: Vec<(f64, f64)> = s
                    .main_effects
                    .iter()
                    .filter(|m| m.variable == var)
                    .map(|m| {
                        (
                            m.level,
                            if what == "success" {
                                m.success
                            } else {
                                m.rate_error
                            },
                        )
                    })
                    .filter(|(_, y)| y.is_finite())
                    .collect();
                (
                    Axes {
                        title,
                        x: xlabel,
                        y: what,
                    },
                    vec![
                        Series::dots("design points", dots, PALETTE[5]),
                        Series::line(
                            "mean over the other variables (points present)",
                            main,
                            PALETTE[0],
                        )
                        .width(2),
                        Series::line("others at the Ch. 5 design", slice, PALETTE[1]).width(3),
                    ],
                )
            })
            .collect::<Vec<_>>()
    };
    stacked_line_charts(
        &out.join("design_study_rate_error.png"),
        &panels(
            &|r| r.rate_error,
            "rate error",
            &[
                "Haltere rate error (|ω| > 50 °/s) against ωn/ωh",
                "… against damping",
                "… against sensilla count",
                "… against field range",
                "… against beat frequency",
            ],
        ),
    )?;
    stacked_line_charts(
        &out.join("design_study_success.png"),
        &panels(
            &|r| r.success,
            "success",
            &[
                "Closed-loop success against ωn/ωh",
                "… against damping",
                "… against sensilla count",
                "… against field range",
                "… against beat frequency",
            ],
        ),
    )
}

pub fn run(a: DesignStudyArgs) -> CliResult {
    if a.arenas == 0 {
        return Err(CliError::Usage(
            "invalid value for --arenas: must be at least 1".into(),
        ));
    }
    let grid = Grid::from_args(&a)?;
    let designs = grid.points();
    if a.list {
        let listed: Vec<serde_json::Value> = designs
            .iter()
            .enumerate()
            .map(|(k, d)| serde_json::json!({"index": k, "design": d}))
            .collect();
        println!(
            "{}",
            serde_json::to_string_pretty(&listed).map_err(anyhow::Error::from)?
        );
        return Ok(());
    }
    let species = match &a.species {
        Some(p) => Species::from_yaml_file(p)
            .map_err(|e| CliError::Usage(format!("invalid species file {}: {e}", p.display())))?,
        None => Species::calliphora_vicina(),
    };
    let mut generator = GeneratorParams::default();
    if let Some(d) = a.duration {
        if !(d.is_finite() && d > 0.0) {
            return Err(CliError::Usage(format!(
                "invalid value for --duration: must be finite and > 0, got {d}"
            )));
        }
        generator.duration_s = d;
    }
    let base = SimConfig {
        species: species.clone(),
        decoder: a.decoder.into(),
        ..match &a.config {
            Some(p) => super::fly::load_config(p)?,
            None => SimConfig::default(),
        }
    };
    let code_version = super::campaign::CODE_VERSION;
    let key = StudyKey {
        arenas: a.arenas,
        first_seed: a.seed,
        species: species.name.clone(),
        decoder: base.decoder.name().to_owned(),
        duration_s: a.duration,
        code_version: code_version.to_owned(),
        behaviour: base.behaviour,
        base_campaign_id: shard::campaign_id(
            &CampaignSpec {
                arenas: a.arenas,
                seed: a.seed,
                modes: vec![FeedbackMode::Haltere],
                generator,
                config: base.clone(),
            },
            code_version,
        ),
    };
    let shard: Option<ShardSpec> = match a.shard {
        Some(req) => Some(
            req.resolve(a.shard_count, &|k| std::env::var(k).ok())
                .map_err(|e| CliError::Usage(format!("--shard: {e}")))?,
        ),
        None => None,
    };
    let selected: std::ops::Range<usize> = match (&a.point, &a.points) {
        _ if a.summarize => 0..0,
        _ if shard.is_some() => shard.map_or(0..0, |s| s.slice(designs.len())),
        (Some(k), _) if *k < designs.len() => *k..*k + 1,
        (Some(k), _) => {
            return Err(CliError::Usage(format!(
                "invalid value for --point: {k} (the grid has {} points, 0..{})",
                designs.len(),
                designs.len()
            )))
        }
        (None, Some(s)) => parse_points(s, designs.len()).map_err(CliError::Usage)?,
        (None, None) => 0..designs.len(),
    };
    std::fs::create_dir_all(a.out.join("points"))
        .with_context(|| format!("creating {}", a.out.display()))?;
    let todo: Vec<usize> = selected
        .clone()
        .map(|k| read_point(&a.out, k, &key, &designs[k]).map(|r| (k, r.is_none())))
        .collect::<Result<Vec<_>, _>>()?
        .into_iter()
        .filter(|(_, missing)| *missing)
        .map(|(k, _)| k)
        .collect();
    if selected.len() > todo.len() {
        eprintln!(
            "{} of the {} selected points are already in {}; running {}",
            selected.len() - todo.len(),
            selected.len(),
            a.out.join("points").display(),
            todo.len()
        );
    }
    let bar = ProgressBar::new((todo.len() * a.arenas) as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{bar:40}] {pos}/{len} flights ({eta} left) {msg}",
        )
        .expect("static template")
        .progress_chars("=> "),
    );
    let t0 = std::time::Instant::now();
    for &k in &todo {
        bar.set_message(format!("point {k}"));
        let r = run_point(&key, k, &designs[k], &base, &generator, &|| bar.inc(1));
        if let Some(e) = &r.error {
            bar.println(format!("point {k} ({}) not flown: {e}", designs[k].label()));
        }
        write_atomic(&point_path(&a.out, k), &r)?;
    }
    bar.finish_and_clear();
    if let Some(sh) = shard {
        // A shard only flies its points; the merge step (--summarize) writes the summary.
        eprintln!(
            "shard {sh}: points {selected:?}, {} flown ({} flights) in {:.1} s, {} reused -> {}",
            todo.len(),
            todo.len() * a.arenas,
            t0.elapsed().as_secs_f64(),
            selected.len() - todo.len(),
            a.out.join("points").display()
        );
        return Ok(());
    }
    let mut results = Vec::new();
    let mut missing = Vec::new();
    for (k, d) in designs.iter().enumerate() {
        match read_point(&a.out, k, &key, d)? {
            Some(r) => results.push(r),
            None => missing.push(k),
        }
    }
    if !missing.is_empty() {
        let msg = format!(
            "{} of {} points are in {}; missing: {:?}{}. The summary is written once every point is there",
            results.len(),
            designs.len(),
            a.out.join("points").display(),
            &missing[..missing.len().min(20)],
            if missing.len() > 20 { " …" } else { "" }
        );
        if a.summarize && !a.partial {
            return Err(CliError::Usage(msg));
        }
        if !a.partial {
            eprintln!("{msg}");
            return Ok(());
        }
        eprintln!("partial summary: {msg}");
    }
    let s = summarize(&a.out, &key, &grid, &results, missing)?;
    let show = |what: &str, r: &Row| {
        eprintln!(
            "{what}: #{} f_h {} Hz, ωn/ωh {}, ζ {}, N {}, θmax {} mrad: success {:.1} % [{:.1}, {:.1}], rate error {:.3} [{:.3}, {:.3}], T {:.2} s [{:.2}, {:.2}]",
            r.index,
            r.beat_hz,
            r.ratio,
            r.damping,
            r.sensilla,
            r.field_range_mrad,
            100.0 * r.success,
            100.0 * r.success_ci_lo,
            100.0 * r.success_ci_hi,
            r.rate_error,
            r.rate_error_ci_lo,
            r.rate_error_ci_hi,
            r.time_to_target_s,
            r.time_ci_lo,
            r.time_ci_hi
        );
    };
    show("best (success, then rate error)", &s.best);
    show("lowest rate error at best-like success", &s.best_rate_error);
    if let Some(c) = &s.chapter5 {
        show("Ch. 5 design", c);
    }
    let walls: Vec<f64> = results.iter().map(|p| p.wall_s).collect();
    eprintln!(
        "{} points, {} flights, {:.0} s of point wall time (slowest point {:.0} s) -> {}",
        s.points,
        s.flights,
        walls.iter().sum::<f64>(),
        walls.iter().copied().fold(0.0, f64::max),
        a.out.join("design_study.json").display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn default_grid() -> Grid {
        Grid {
            beats_hz: vec![150.0, 200.0],
            ratios: vec![1.5, 2.0, 3.0],
            dampings: vec![0.5, 1.0],
            sensilla: vec![55, 110, 220],
            field_ranges_mrad: vec![6.25, 12.5, 25.0],
        }
    }

    #[test]
    fn point_enumeration_is_a_fixed_complete_order() {
        let g = default_grid();
        let p = g.points();
        assert_eq!(p.len(), 2 * 3 * 2 * 3 * 3);
        assert_eq!(p, g.points(), "the order does not change between calls");
        // Innermost is the field range, outermost the beat.
        assert_eq!(p[0].field_range_mrad, 6.25);
        assert_eq!(p[1].field_range_mrad, 12.5);
        assert_eq!(p[1].sensilla, 55);
        assert_eq!(p[3].sensilla, 110);
        assert_eq!(p[53].beat_hz, 150.0);
        assert_eq!(p[54].beat_hz, 200.0);
        // Every combination exactly once.
        for (i, a) in p.iter().enumerate() {
            for b in &p[i + 1..] {
                assert_ne!(a, b);
            }
        }
        // The Ch. 5 design is in the default grid, at a fixed number.
        let k = p.iter().position(|d| *d == Design::CHAPTER5);
        // beat 0 · 54 + ratio 1 · 18 + ζ 1 · 9 + N 1 · 3 + θmax 1
        assert_eq!(k, Some(18 + 9 + 3 + 1));
    }

    #[test]
    fn design_sets_the_haltere_and_field() {
        let d = Design {
            beat_hz: 200.0,
            ratio: 3.0,
            damping: 0.5,
            sensilla: 55,
            field_range_mrad: 25.0,
        };
        let c = d.config(&SimConfig::default());
        assert_eq!(c.haltere.beat_freq_hz, 200.0);
        assert_eq!(c.haltere.natural_freq_hz, 600.0);
        assert_eq!(c.haltere.damping_ratio, 0.5);
        assert_eq!(c.campaniform.count, 55);
        assert!((c.campaniform.threshold_max - 0.025).abs() < 1e-15);
        // The Ch. 5 design reproduces the default flight configuration.
        assert_eq!(
            Design::CHAPTER5.config(&SimConfig::default()),
            SimConfig::default()
        );
    }

    #[test]
    fn point_ranges_are_checked() {
        assert_eq!(parse_points("3..7", 10), Ok(3..7));
        assert_eq!(parse_points(" 0 .. 10", 10), Ok(0..10));
        for bad in ["7..3", "3..3", "0..11", "a..3", "3", "-1..2"] {
            assert!(parse_points(bad, 10).is_err(), "{bad} accepted");
        }
    }
}
