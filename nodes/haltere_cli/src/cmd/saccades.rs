//! `haltere saccades`: saccade statistics per amplitude class (10–20°,
//! 30–40°, 60–90°, as Fig. 5-13 bins them) over a campaign of random arenas,
//! the mean yaw, pitch and roll time courses laid out like Fig. 5-13, and a
//! sweep of the haltere feedback gain during the motor program (Bender and
//! Dickinson [46]: more haltere feedback, smaller saccades).

use super::decode::DecoderArg;
use super::fly::{FeedbackArg, FlightOptions, SaccadesArg};
use crate::output::{write_json, CliError, CliResult};
use crate::plot::{line_chart, stacked_line_charts, Axes, Series, PALETTE};
use behaviour::GeneratorParams;
use clap::Args;
use flight_control::SaccadeMode;
use flight_sim::saccade_stats::{
    feedback_effect, run_stats, saccade_campaign, slope_ci, statistics, FeedbackEffect, RunStats,
    SaccadeRun, SaccadeStatistics,
};
use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct SaccadesArgs {
    /// Number of random arenas (seeds S, S+1, …)
    #[arg(long, default_value_t = 100)]
    pub arenas: usize,
    /// First arena seed
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Saccade mode flown (the sweep needs motor-program)
    #[arg(long, value_enum, default_value_t = SaccadesArg::MotorProgram)]
    pub saccades: SaccadesArg,
    /// Source of the rate damping
    #[arg(long, value_enum, default_value_t = FeedbackArg::Haltere)]
    pub rate_feedback: FeedbackArg,
    /// Haltere feedback gains during the motor program (multiples of K_d) for the
    /// Bender–Dickinson sweep; the figure of the time courses uses the gain 1 (or the first)
    #[arg(long, value_delimiter = ',', default_value = "0,0.5,1,2,4")]
    pub feedback_gains: Vec<f64>,
    /// Simulation configuration YAML (as `haltere fly --config`)
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Rate decoder of the haltere pipeline
    #[arg(long, value_enum)]
    pub decoder: Option<DecoderArg>,
    /// Output directory: saccades.json, fig_5_13.png, bender_dickinson.png
    #[arg(long, default_value = "out/saccades")]
    pub out: PathBuf,
}

#[derive(Serialize)]
struct SweepPoint {
    feedback_gain: f64,
    runs: RunStats,
    statistics: SaccadeStatistics,
    /// Turned against commanded (motor program only).
    feedback_effect: FeedbackEffect,
    per_run: Vec<SaccadeRun>,
}

#[derive(Serialize)]
struct Report {
    saccades: &'static str,
    feedback: &'static str,
    decoder: &'static str,
    arenas: usize,
    first_seed: u64,
    sweep: Vec<SweepPoint>,
    /// Least-squares slope of the amplitude of the saccades commanded at
    /// the cap against the feedback gain, deg per unit gain, with its 95 %
    /// interval (NaN for fewer than two gains).
    at_cap_slope_deg_per_gain: f64,
    at_cap_slope_ci95: [f64; 2],
}

pub fn run(a: SaccadesArgs) -> CliResult {
    if a.arenas == 0 {
        return Err(CliError::Usage(
            "invalid value for --arenas: must be at least 1".into(),
        ));
    }
    if a.feedback_gains.is_empty()
        || a.feedback_gains
            .iter()
            .any(|g| !(g.is_finite() && *g >= 0.0))
    {
        return Err(CliError::Usage(
            "invalid value for --feedback-gains: finite gains >= 0".into(),
        ));
    }
    let opts = FlightOptions {
        scenario: None,
        seed: Some(a.seed),
        allocation: super::fly::AllocationArg::Ideal,
        roll_source: super::fly::RollArg::Actual,
        config: a.config.clone(),
        species: None,
        duration: None,
        plant_substeps: 5,
        decoder: a.decoder,
        saccades: Some(a.saccades),
    };
    let (_, mut config) = opts.load()?;
    config.feedback = a.rate_feedback.into();
    // The gain acts during the motor program only: one point for `implicit`.
    let gains: Vec<f64> = if config.saccades == SaccadeMode::MotorProgram {
        a.feedback_gains.clone()
    } else {
        vec![1.0]
    };
    let bar = ProgressBar::new((a.arenas * gains.len()) as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{bar:40}] {pos}/{len} flights ({eta} left)",
        )
        .expect("static template")
        .progress_chars("=> "),
    );
    let mut sweep = Vec::new();
    let mut traces_at_one = None;
    for &g in &gains {
        let mut cfg = config.clone();
        cfg.saccade.motor_program.feedback_gain = g;
        let (runs, traces) =
            saccade_campaign(a.arenas, a.seed, &GeneratorParams::default(), &cfg, &|| {
                bar.inc(1)
            })
            .map_err(|e| CliError::Usage(e.to_string()))?;
        let stats = statistics(&traces);
        let mp = &cfg.saccade.motor_program;
        let effect = feedback_effect(&traces, mp.trigger_deg, mp.max_amplitude_deg);
        if traces_at_one.is_none() || g == 1.0 {
            traces_at_one = Some(stats.clone());
        }
        sweep.push(SweepPoint {
            feedback_gain: g,
            runs: run_stats(&runs),
            statistics: stats,
            feedback_effect: effect,
            per_run: runs,
        });
    }
    bar.finish_and_clear();
    let points: Vec<(f64, f64)> = sweep
        .iter()
        .flat_map(|p| {
            p.feedback_effect
                .at_cap_amplitudes_deg
                .iter()
                .map(|&a| (p.feedback_gain, a))
        })
        .collect();
    let (slope, slope_ci95) = slope_ci(&points);
    let report = Report {
        saccades: config.saccades.name(),
        feedback: config.feedback.name(),
        decoder: config.decoder.name(),
        arenas: a.arenas,
        first_seed: a.seed,
        sweep,
        at_cap_slope_deg_per_gain: slope,
        at_cap_slope_ci95: slope_ci95,
    };
    std::fs::create_dir_all(&a.out).map_err(anyhow::Error::from)?;
    write_json(&a.out.join("saccades.json"), &report)?;
    let stats = traces_at_one.expect("at least one gain");
    fig_5_13(&a.out.join("fig_5_13.png"), &stats, config.saccades.name())?;
    if gains.len() > 1 {
        sweep_png(&a.out.join("bender_dickinson.png"), &report.sweep)?;
    }
    if gains.len() > 1 {
        eprintln!(
            "saccades commanded at the cap: amplitude slope {:+.2}° per unit of gain [{:+.2}, {:+.2}] (95 %)",
            slope, slope_ci95[0], slope_ci95[1]
        );
    }
    for p in &report.sweep {
        let s = &p.statistics;
        let t = &s.table_5_1;
        eprintln!(
            "gain {:4.2}: success {:5.1} % [{:.1}, {:.1}], dithering {:4.1} % [{:.1}, {:.1}], {} saccades, amplitude {:.1}° [{:.1}, {:.1}], median duration {:.1} ms, {:.0} % < 50°, median peak {:.0} °/s (max {:.0})",
            p.feedback_gain,
            100.0 * p.runs.success.rate,
            100.0 * p.runs.success.ci95[0],
            100.0 * p.runs.success.ci95[1],
            100.0 * p.runs.dithering.rate,
            100.0 * p.runs.dithering.ci95[0],
            100.0 * p.runs.dithering.ci95[1],
            s.count,
            s.amplitude_deg.mean,
            s.amplitude_deg.ci95[0],
            s.amplitude_deg.ci95[1],
            t.median_duration_ms,
            100.0 * t.fraction_angle_below_50_deg,
            t.median_peak_yaw_rate_deg_s,
            t.max_peak_yaw_rate_deg_s,
        );
        let e = &p.feedback_effect;
        eprintln!(
            "  turned / commanded over {} program saccades: {:.3} [{:.3}, {:.3}]; commanded at the cap: {:.1}° [{:.1}, {:.1}] ({} saccades)",
            e.count,
            e.executed_over_commanded.mean,
            e.executed_over_commanded.ci95[0],
            e.executed_over_commanded.ci95[1],
            e.at_cap_amplitude_deg.mean,
            e.at_cap_amplitude_deg.ci95[0],
            e.at_cap_amplitude_deg.ci95[1],
            e.at_cap_amplitude_deg.n,
        );
        for c in &s.classes {
            let sig = c.signature.map_or("—".to_owned(), |g| {
                format!(
                    "pitch {:+.2}°, roll peak {:+.1}° at {:.0} ms, rise {:.1} ms, decay {:.1} ms",
                    g.pitch_during_turn_deg,
                    g.roll_peak_deg,
                    g.roll_peak_ms,
                    g.roll_rise_ms,
                    g.roll_decay_ms
                )
            });
            eprintln!(
                "  {:>2}–{:<2}°: {:4} saccades, duration {:.1} ms, peak {:.0} °/s; {sig}",
                c.lo_deg, c.hi_deg, c.count, c.duration_ms.median, c.peak_yaw_rate_deg_s.mean
            );
        }
    }
    eprintln!("-> {}", a.out.display());
    Ok(())
}

/// Mean yaw, pitch and roll time courses of each class, stacked as the rows
/// of Fig. 5-13 (the classes, its columns, in colour).
fn fig_5_13(path: &std::path::Path, s: &SaccadeStatistics, mode: &str) -> anyhow::Result<()> {
    let rows: [(&str, &str); 3] = [
        ("yaw into the turn (deg)", "yaw"),
        ("pitch, nose up (deg)", "pitch"),
        ("roll towards the turn centre (deg)", "roll"),
    ];
    let titles = [
        format!("Mean saccade time courses, {mode} (cf. Fig. 5-13): yaw"),
        "pitch".to_owned(),
        "roll".to_owned(),
    ];
    let panels: Vec<(Axes, Vec<Series>)> = rows
        .iter()
        .enumerate()
        .map(|(k, (ylabel, _))| {
            let series = s
                .classes
                .iter()
                .enumerate()
                .filter(|(_, c)| c.count > 0)
                .map(|(i, c)| {
                    let v = match k {
                        0 => &c.mean_yaw_deg,
                        1 => &c.mean_pitch_deg,
                        _ => &c.mean_roll_deg,
                    };
                    Series::line(
                        format!("{}–{}° (n = {})", c.lo_deg, c.hi_deg, c.count),
                        c.t_ms.iter().copied().zip(v.iter().copied()).collect(),
                        PALETTE[i % PALETTE.len()],
                    )
                })
                .collect();
            (
                Axes {
                    title: titles[k].as_str(),
                    x: "time from saccade start (ms)",
                    y: ylabel,
                },
                series,
            )
        })
        .collect();
    stacked_line_charts(path, &panels)
}

/// The share of its command a saccade turns (with its 95 % interval)
/// against the haltere feedback gain.
fn sweep_png(path: &std::path::Path, sweep: &[SweepPoint]) -> anyhow::Result<()> {
    let pts = |f: &dyn Fn(&SweepPoint) -> f64| -> Vec<(f64, f64)> {
        sweep.iter().map(|p| (p.feedback_gain, f(p))).collect()
    };
    let ratio = |p: &SweepPoint| p.feedback_effect.executed_over_commanded;
    line_chart(
        path,
        &Axes {
            title: "Saccade turned / commanded against haltere feedback gain (cf. Bender and Dickinson)",
            x: "haltere feedback gain during the saccade (× K_d)",
            y: "mean |heading change| / command",
        },
        &[
            Series::line("mean", pts(&|p| ratio(p).mean), PALETTE[0]),
            Series::dots("mean", pts(&|p| ratio(p).mean), PALETTE[0]).width(3),
            Series::line("95 % interval", pts(&|p| ratio(p).ci95[0]), PALETTE[1]).width(1),
            Series::line("", pts(&|p| ratio(p).ci95[1]), PALETTE[1]).width(1),
        ],
    )
}
