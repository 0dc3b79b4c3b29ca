//! `haltere decode`: the Ch. 4 sensing chain on a body-rate history,
//! Figs. 4-4, 4-6, 4-7 and 4-8, with tracking metrics as JSON.

use crate::args::{usage, ChapterArg, HaltereArgs, CHAPTER_HELP};
use crate::output::{write_json, CliError, CliResult};
use crate::plot::{stacked_line_charts, Axes, Series, PALETTE};
use clap::{Args, ValueEnum};
use haltere_frames::haltere::HalterePairFrames;
use haltere_frames::FieldError;
use haltere_sensing::campaniform::{
    CampaniformParams, Redraw, StochasticThresholds, TensionPolarity, ThresholdNoise,
};
use haltere_sensing::{HaltereParams, Model, StrokeForm};
use indicatif::{ProgressBar, ProgressStyle};
use rate_decoding::accuracy::{evaluate, ConstantRateReport, ConstantRateSpec};
use rate_decoding::calibrated::full_scale;
use rate_decoding::metrics::{body_metrics, AxisMetrics, Output};
use rate_decoding::rates_csv::RateTable;
use rate_decoding::sim::{run, Ch4Case, RateSource, Run};
use rate_decoding::{build_decoder, calibrate, Calibration, CalibrationSpec, DecoderKind};
use serde::Serialize;
use std::path::{Path, PathBuf};

#[derive(ValueEnum, Debug, Clone, Copy, PartialEq)]
pub enum DecoderArg {
    /// The dissertation's spike decoder as printed, eqs. (4-6)/(4-7), yaw sign from spike phase (alias: printed)
    #[value(alias = "printed")]
    Campaniform,
    /// Ideal continuous mid-stroke decoder of Ch. 3
    Midstroke,
    /// Frequency demodulation at ωh and 2ωh (Wu and Wood)
    Demod,
    /// The same spikes through an inverse map calibrated on combined rates (docs/chapter4.md)
    Calibrated,
}

impl From<DecoderArg> for DecoderKind {
    fn from(d: DecoderArg) -> Self {
        match d {
            DecoderArg::Campaniform => DecoderKind::Campaniform,
            DecoderArg::Midstroke => DecoderKind::Midstroke,
            DecoderArg::Demod => DecoderKind::Demod,
            DecoderArg::Calibrated => DecoderKind::Calibrated,
        }
    }
}

/// The calibration of `kind`: read from `file` (refused when it was made
/// for other haltere or field settings), or computed.
pub fn load_or_calibrate(
    kind: DecoderKind,
    file: Option<&Path>,
    params: &HaltereParams,
    field: &CampaniformParams,
) -> Result<Calibration, CliError> {
    let Some(path) = file else {
        return calibrate(kind, params, field, &CalibrationSpec::default()).map_err(field_usage);
    };
    let cal = Calibration::from_json_file(path)
        .map_err(|e| CliError::Usage(format!("invalid value for --calibration: {e}")))?;
    let check = match &cal {
        Calibration::Calibrated(c) => c.tables().check_matches(params, Some(field)),
        _ => build_decoder(params, &cal, None).map(|_| ()),
    };
    check.map_err(|e| {
        CliError::Usage(format!(
            "invalid value for --calibration: {} ({}: {})",
            path.display(),
            e.field,
            e.reason
        ))
    })?;
    Ok(cal)
}

/// A calibration for a report: the constants, or for the calibrated decoder
/// its settings and grid (its table is the calibration file's business).
pub fn calibration_report(cal: &Calibration) -> serde_json::Value {
    match cal {
        Calibration::Calibrated(c) => serde_json::to_value(c.tables().summary()),
        other => serde_json::to_value(other),
    }
    .unwrap_or(serde_json::Value::Null)
}

#[derive(ValueEnum, Debug, Clone, Copy, PartialEq)]
pub enum CaseArg {
    /// §4.3.1: roll = sin 5πt, pitch = sin 10πt, yaw = sin 15πt rad/s, 0.2 s
    Ch4,
}

#[derive(ValueEnum, Debug, Clone, Copy, PartialEq)]
pub enum PolarityArg {
    /// Positive (mirrored) deflection is tension (§4.2.2)
    Positive,
    /// Negative (mirrored) deflection is tension (Pringle's posterior bending)
    Negative,
}

#[derive(ValueEnum, Debug, Clone, Copy, PartialEq)]
pub enum RedrawArg {
    /// Thresholds drawn once (fixed-pattern variation)
    Never,
    /// Re-drawn each time a sensillum re-arms (temporal noise)
    OnRearm,
}

/// The campaniform field dF2 (§4.2.2).
#[derive(Args, Debug, Clone)]
pub struct FieldArgs {
    /// Number of sensilla per haltere
    #[arg(long, default_value_t = 110)]
    pub sensilla: usize,
    /// Lower end of the threshold range, rad (no sensillum sits at it)
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub threshold_min: f64,
    /// Upper end of the threshold range, rad
    #[arg(long, default_value_t = 0.001, allow_negative_numbers = true)]
    pub threshold_max: f64,
    /// Which sign of the mirrored deflection is tension
    #[arg(long, value_enum, default_value_t = PolarityArg::Positive)]
    pub polarity: PolarityArg,
    /// Gaussian threshold jitter σ, rad (0: the even grid of §4.2.2)
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub threshold_jitter: f64,
    /// When jittered thresholds are drawn
    #[arg(long, value_enum, default_value_t = RedrawArg::OnRearm)]
    pub redraw: RedrawArg,
    /// Seed of the threshold noise
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

impl FieldArgs {
    pub fn params(&self) -> Result<CampaniformParams, CliError> {
        CampaniformParams {
            count: self.sensilla,
            threshold_min: self.threshold_min,
            threshold_max: self.threshold_max,
            polarity: match self.polarity {
                PolarityArg::Positive => TensionPolarity::Positive,
                PolarityArg::Negative => TensionPolarity::Negative,
            },
            stochastic: (self.threshold_jitter != 0.0).then_some(StochasticThresholds {
                noise: ThresholdNoise::Gaussian {
                    std_dev: self.threshold_jitter,
                },
                redraw: match self.redraw {
                    RedrawArg::Never => Redraw::Never,
                    RedrawArg::OnRearm => Redraw::OnRearm,
                },
                seed: self.seed,
            }),
        }
        .validated()
        .map_err(field_usage)
    }
}

/// A field or decoder parameter error as a usage error naming the option.
pub fn field_usage(e: FieldError) -> CliError {
    let flag = match e.field.as_str() {
        "count" => "--sensilla",
        "threshold_min" => "--threshold-min",
        "threshold_max" => "--threshold-max",
        "stochastic.noise.std_dev" => "--threshold-jitter",
        "muscle_tau" => "--muscle-tau",
        _ => return usage(e),
    };
    CliError::Usage(format!("invalid value for {flag}: {}", e.reason))
}

#[derive(Args, Debug)]
#[command(group(clap::ArgGroup::new("input").args(["case", "body_rates", "constant_rates"])))]
pub struct DecodeArgs {
    /// Built-in body-rate case (default when --body-rates is not given)
    #[arg(long, value_enum)]
    pub case: Option<CaseArg>,
    /// Body rates from CSV with columns t,roll,pitch,yaw (s, rad/s, FRD body axes)
    #[arg(long)]
    pub body_rates: Option<PathBuf>,
    /// Held-out constant combined body rates instead of a history: per-axis error statistics of
    /// the decoder beside the printed (4-6)/(4-7) and the mid-stroke decoder (JSON; no figures)
    #[arg(long)]
    pub constant_rates: bool,
    /// With --constant-rates: number of random rates (random directions)
    #[arg(long, default_value_t = 400)]
    pub samples: usize,
    /// With --constant-rates: seed of the random rates
    #[arg(long, default_value_t = 1)]
    pub rate_seed: u64,
    /// With --constant-rates: the largest axis of a rate, as a fraction of its own full scale, is
    /// drawn uniformly from --min-fraction to --max-fraction
    #[arg(long, default_value_t = 0.8, allow_negative_numbers = true)]
    pub max_fraction: f64,
    #[arg(long, default_value_t = 0.1, allow_negative_numbers = true)]
    pub min_fraction: f64,
    /// Decoder
    #[arg(long, value_enum, default_value_t = DecoderArg::Campaniform)]
    pub decoder: DecoderArg,
    /// Calibration file (JSON from `haltere calibrate`) instead of calibrating; its decoder is used
    #[arg(long, conflicts_with = "decoder")]
    pub calibration: Option<PathBuf>,
    #[arg(long, value_enum, help = CHAPTER_HELP)]
    pub chapter: Option<ChapterArg>,
    /// Muscle time constant of §5.3.3, s (default: one stroke period)
    #[arg(long, allow_negative_numbers = true)]
    pub muscle_tau: Option<f64>,
    /// Simulated time, s (default: 0.2 s for ch4, the file's span for --body-rates)
    #[arg(long, allow_negative_numbers = true)]
    pub duration: Option<f64>,
    #[command(flatten)]
    pub haltere: HaltereArgs,
    #[command(flatten)]
    pub field: FieldArgs,
    /// JSON metrics: per body axis RMS error, correlation and lag; fraction of cycles without a yaw sign
    #[arg(long, default_value = "out/decode.json")]
    pub json: PathBuf,
    /// Directory for the PNG figures (fig4-4, fig4-6, fig4-7 or fig4-8)
    #[arg(long, default_value = "out/decode")]
    pub plot_dir: PathBuf,
}

#[derive(Serialize)]
struct AxesJson {
    roll: AxisMetrics,
    pitch: AxisMetrics,
    yaw: AxisMetrics,
}

impl From<[AxisMetrics; 3]> for AxesJson {
    fn from(m: [AxisMetrics; 3]) -> Self {
        Self {
            roll: m[0],
            pitch: m[1],
            yaw: m[2],
        }
    }
}

#[derive(Serialize)]
struct DecodeJson<'a> {
    input: String,
    decoder: &'static str,
    stroke: &'static str,
    duration_s: f64,
    cycles: u64,
    /// Side-cycles without a yaw sign (§4.4.5), both sides pooled.
    fraction_no_yaw_sign: f64,
    /// Per side [right, left].
    no_yaw_sign_cycles: [u64; 2],
    /// After the §5.3.3 muscle filter (the chain's output).
    metrics: AxesJson,
    /// Before the muscle filter.
    metrics_unfiltered: AxesJson,
    field: &'a CampaniformParams,
    calibration: serde_json::Value,
}

/// The haltere and field of the command line, with `--chapter` applied.
pub fn settings(
    haltere: &HaltereArgs,
    field: &FieldArgs,
    chapter: Option<ChapterArg>,
) -> Result<(HaltereParams, CampaniformParams), CliError> {
    let (p, f) = (haltere.params(Model::Nonlinear)?, field.params()?);
    Ok(match chapter {
        Some(c) => c.apply(p, f),
        None => (p, f),
    })
}

pub fn run_cmd(a: DecodeArgs) -> CliResult {
    let (params, field) = settings(&a.haltere, &a.field, a.chapter)?;
    if a.constant_rates {
        return constant_rates(&a, &params, &field);
    }
    let (source, input, default_duration): (Box<dyn RateSource>, String, f64) = match &a.body_rates
    {
        Some(path) => {
            let t = RateTable::from_path(path).map_err(|e| CliError::Usage(e.to_string()))?;
            let d = t.duration();
            (Box::new(t), format!("file {}", path.display()), d)
        }
        None => (Box::new(Ch4Case), "ch4".to_string(), Ch4Case::DURATION),
    };
    let duration = a.duration.unwrap_or(default_duration);
    if !(duration.is_finite() && duration > 0.0) {
        return Err(CliError::Usage(format!(
            "invalid value for --duration: must be finite and > 0 s, got {duration}"
        )));
    }
    let cal = load_or_calibrate(a.decoder.into(), a.calibration.as_deref(), &params, &field)?;
    let kind = cal.kind();
    let dec = build_decoder(&params, &cal, a.muscle_tau).map_err(field_usage)?;
    let r = run(&params, &field, dec, source.as_ref(), duration, true).map_err(field_usage)?;
    if r.cycles.is_empty() {
        return Err(CliError::Usage(format!(
            "invalid value for --duration: {duration} s holds no complete stroke cycle (T = {} s)",
            params.period()
        )));
    }
    let m = body_metrics(&r.cycles, source.as_ref(), Output::Filtered);
    let mu = body_metrics(&r.cycles, source.as_ref(), Output::Raw);
    write_json(
        &a.json,
        &DecodeJson {
            input: input.clone(),
            decoder: kind.name(),
            stroke: params.stroke.name(),
            duration_s: duration,
            cycles: r.stats.cycles,
            fraction_no_yaw_sign: r.stats.fraction_no_yaw_sign(),
            no_yaw_sign_cycles: r.stats.no_yaw_sign,
            metrics: m.into(),
            metrics_unfiltered: mu.into(),
            field: &field,
            calibration: calibration_report(&cal),
        },
    )?;
    let figs = figures(&a.plot_dir, &params, &r, source.as_ref(), kind, &input)?;
    println!(
        "{} decoder, {} stroke, {input}: {} cycles, {:.1} % of side-cycles without a yaw sign",
        kind.name(),
        params.stroke.name(),
        r.stats.cycles,
        100.0 * r.stats.fraction_no_yaw_sign()
    );
    for (name, x) in ["roll", "pitch", "yaw"].iter().zip(&m) {
        println!(
            "  {name:5}: RMS error {:.3} rad/s, correlation {:.3}, lag {:.1} ms",
            x.rms_error,
            x.correlation,
            1e3 * x.lag_s
        );
    }
    println!("wrote {} and {}", a.json.display(), figs.join(", "));
    Ok(())
}

#[derive(Serialize)]
struct ConstantRatesJson<'a> {
    haltere: &'a HaltereParams,
    field: &'a CampaniformParams,
    /// Single-axis full scale [roll, pitch, yaw], rad/s.
    full_scale: [f64; 3],
    targets: &'static str,
    reports: Vec<ConstantRateReport>,
}

/// `--constant-rates`: the decoder, the printed (4-6)/(4-7) and the ideal
/// mid-stroke decoder on the same held-out combined rates.
fn constant_rates(a: &DecodeArgs, params: &HaltereParams, field: &CampaniformParams) -> CliResult {
    let spec = ConstantRateSpec {
        samples: a.samples,
        seed: a.rate_seed,
        min_fraction: a.min_fraction,
        max_fraction: a.max_fraction,
        ..ConstantRateSpec::default()
    };
    spec.validate().map_err(|e| {
        CliError::Usage(format!(
            "invalid value for --{}: {}",
            e.field.replace('_', "-"),
            e.reason
        ))
    })?;
    let fs = full_scale(params, field).map_err(field_usage)?;
    let first = load_or_calibrate(a.decoder.into(), a.calibration.as_deref(), params, field)?;
    let mut cals = vec![first];
    for k in [DecoderKind::Campaniform, DecoderKind::Midstroke] {
        if cals.iter().all(|c| c.kind() != k) {
            cals.push(load_or_calibrate(k, None, params, field)?);
        }
    }
    let bar = ProgressBar::new((spec.samples * cals.len()) as u64);
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {pos}/{len} rates ({eta} left)")
            .expect("static template")
            .progress_chars("=> "),
    );
    let reports = cals
        .iter()
        .map(|c| evaluate(params, field, c, fs, &spec, &|| bar.inc(1)))
        .collect::<Result<Vec<_>, _>>()
        .map_err(field_usage)?;
    bar.finish_and_clear();
    println!(
        "{} held-out constant rates, largest axis at {:.0}–{:.0} % of its full scale (±{:.2} / ±{:.2} / ±{:.2} rad/s roll / pitch / yaw), \
         |W| {:.2}–{:.2} rad/s; per-axis error |Ŵ − W|/|W| over {} cycles, median / 95th percentile (%):",
        spec.samples,
        100.0 * spec.min_fraction,
        100.0 * spec.max_fraction,
        fs[0],
        fs[1],
        fs[2],
        reports[0].rate_norm_range[0],
        reports[0].rate_norm_range[1],
        reports[0].cycles
    );
    for r in &reports {
        let ax = |k: usize| {
            format!(
                "{:5.2} / {:5.2}",
                100.0 * r.axes[k].median,
                100.0 * r.axes[k].p95
            )
        };
        println!(
            "  {:12} roll {}   pitch {}   yaw {}   vector {:5.2} / {:5.2}",
            r.decoder,
            ax(0),
            ax(1),
            ax(2),
            100.0 * r.vector.median,
            100.0 * r.vector.p95
        );
    }
    println!("  (targets of issue 11: median < 3 %, 95th percentile < 10 % on every axis)");
    write_json(
        &a.json,
        &ConstantRatesJson {
            haltere: params,
            field,
            full_scale: fs,
            targets: "median < 3 %, 95th percentile < 10 % of |W| on every axis",
            reports,
        },
    )?;
    println!("wrote {}", a.json.display());
    Ok(())
}

/// Per-cycle values drawn as a staircase held from each cycle's start to its end.
fn staircase(r: &Run, f: impl Fn(&rate_decoding::CycleEstimate) -> f64) -> Vec<(f64, f64)> {
    r.cycles
        .iter()
        .flat_map(|c| [(c.t_start, f(c)), (c.t_end, f(c))])
        .collect()
}

fn figures(
    dir: &Path,
    params: &HaltereParams,
    r: &Run,
    truth: &dyn RateSource,
    kind: DecoderKind,
    input: &str,
) -> anyhow::Result<Vec<String>> {
    let mut written = Vec::new();
    let t_end = r.steps.last().map_or(0.0, |s| s.t);
    let bottoms: Vec<f64> = r
        .cycles
        .iter()
        .map(|c| c.t_start)
        .chain(r.cycles.last().map(|c| c.t_end))
        .collect();
    let truth_series = |f: &dyn Fn(f64) -> f64| -> Vec<(f64, f64)> {
        let n = 800;
        (0..=n)
            .map(|i| {
                let t = t_end * i as f64 / n as f64;
                (t, f(t))
            })
            .collect()
    };

    // Fig. 4-4: composite spike counts per step, stroke bottoms marked, over
    // the first 20 stroke cycles (the whole run would blur the bursts).
    let zoom = 20.0 * params.period();
    let p44 = dir.join("fig4-4.png");
    let panels: Vec<(Axes, Vec<Series>)> = ["right", "left"]
        .iter()
        .enumerate()
        .map(|(i, side)| {
            let spikes: Vec<(f64, f64)> =
                r.steps
                    .iter()
                    .filter(|s| s.t <= zoom)
                    .map(|s| (s.t, f64::from(s.spikes[i])))
                    .collect();
            (
                Axes {
                    title: if i == 0 {
                        "Fig. 4-4: composite campaniform response per step, right haltere (first 20 cycles)"
                    } else {
                        "left haltere"
                    },
                    x: "t (s)",
                    y: "spikes per step",
                },
                vec![
                    Series::line(format!("{side} dF2 spikes"), spikes, PALETTE[i]).width(1),
                    Series::dots(
                        "stroke bottom",
                        bottoms
                            .iter()
                            .filter(|&&t| t <= zoom)
                            .map(|&t| (t, -0.5))
                            .collect(),
                        PALETTE[6],
                    ),
                ],
            )
        })
        .collect();
    stacked_line_charts(&p44, &panels)?;
    written.push(p44.display().to_string());

    // Fig. 4-6: right-haltere components, decoded and true.
    let frames = HalterePairFrames::new(params.setback_alpha);
    let right = frames.right;
    let p46 = dir.join("fig4-6.png");
    let title_a = format!(
        "Fig. 4-6a: decoded right-haltere components ({})",
        kind.name()
    );
    let true_b = |k: usize| move |t: f64| right.from_body(&truth.at(t).w)[k];
    stacked_line_charts(
        &p46,
        &[
            (
                Axes {
                    title: &title_a,
                    x: "t (s)",
                    y: "rad/s",
                },
                vec![
                    Series::line(
                        "Ωb1 (yaw, vertical)",
                        staircase(r, |c| c.sides[0].omega1),
                        PALETTE[0],
                    ),
                    Series::line(
                        "Ωb3 (lateral)",
                        staircase(r, |c| c.sides[0].omega3),
                        PALETTE[1],
                    ),
                ],
            ),
            (
                Axes {
                    title: "Fig. 4-6b: true right-haltere components",
                    x: "t (s)",
                    y: "rad/s",
                },
                vec![
                    Series::line("Ωb1", truth_series(&true_b(0)), PALETTE[0]),
                    Series::line("Ωb3", truth_series(&true_b(2)), PALETTE[1]),
                ],
            ),
        ],
    )?;
    written.push(p46.display().to_string());

    // Fig. 4-7 (sine) / 4-8 (triangle): stroke and body-rate reconstruction.
    let (fig, label) = match params.stroke {
        StrokeForm::Sine => ("fig4-7", "Fig. 4-7"),
        StrokeForm::Triangle => ("fig4-8", "Fig. 4-8"),
    };
    let p47 = dir.join(format!("{fig}.png"));
    // The stroke over the first four cycles.
    let gamma: Vec<(f64, f64)> = r
        .steps
        .iter()
        .filter(|s| s.t <= 4.0 * params.period())
        .map(|s| (s.t, s.gamma))
        .collect();
    let title_a = format!(
        "{label}a: stroke angle γ(t), {} (4-{}), first four cycles",
        params.stroke.name(),
        if params.stroke == StrokeForm::Sine {
            1
        } else {
            2
        }
    );
    let names = ["roll W1", "pitch W2", "yaw W3"];
    let titles: Vec<String> = names
        .iter()
        .map(|n| {
            format!(
                "{label}b: {n}, {} decoder after the muscle filter, {input}",
                kind.name()
            )
        })
        .collect();
    let mut panels = vec![(
        Axes {
            title: &title_a,
            x: "t (s)",
            y: "γ (rad)",
        },
        vec![Series::line("γ", gamma, PALETTE[6]).width(1)],
    )];
    for (k, t) in titles.iter().enumerate() {
        panels.push((
            Axes {
                title: t,
                x: "t (s)",
                y: "rad/s",
            },
            vec![
                Series::line("true", truth_series(&|t| truth.at(t).w[k]), PALETTE[6]).width(1),
                Series::line("decoded", staircase(r, |c| c.body_filtered[k]), PALETTE[k]),
            ],
        ));
    }
    stacked_line_charts(&p47, &panels)?;
    written.push(p47.display().to_string());
    Ok(written)
}
