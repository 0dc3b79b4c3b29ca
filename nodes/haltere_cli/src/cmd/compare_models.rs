//! `haltere compare-models`: eqs. (3-12), (3-13), (3-14) on one plot, Fig. 3-8.

use crate::args::{parse_vec3, usage, HaltereArgs, WindowArgs};
use crate::output::{write_json, CliResult};
use crate::plot::{stacked_line_charts, Axes, Series, PALETTE};
use clap::Args;
use haltere_frames::Side;
use haltere_sensing::integrator::side_index;
use haltere_sensing::{HalterePair, HaltereParams, Model};
use nalgebra::Vector3;
use serde::Serialize;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct CompareArgs {
    /// Constant body rates W1,W2,W3 (roll, pitch, yaw; FRD), rad/s. Fig. 3-8: 10,10,10 and 10,10,0
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true, default_value = "10,10,10")]
    pub body: Vector3<f64>,
    #[command(flatten)]
    pub haltere: HaltereArgs,
    #[command(flatten)]
    pub window: WindowArgs,
    /// JSON output: relative differences of (3-13) and (3-14) from (3-12)
    #[arg(long, default_value = "out/compare_models.json")]
    pub json: PathBuf,
    /// PNG figure: θ(γ) of the three models over the last cycle, both halteres
    #[arg(long, default_value = "out/compare_models.png")]
    pub plot: PathBuf,
}

#[derive(Serialize)]
struct Difference {
    /// max |θ_model − θ_3-12| / max |θ_3-12| over the averaged cycles
    relative_max: f64,
    /// rms(θ_model − θ_3-12) / rms(θ_3-12)
    relative_rms: f64,
    /// max |θ_model − θ_3-12|, rad
    max_abs_rad: f64,
}

#[derive(Serialize)]
struct SideReport {
    peak_theta_rad: f64,
    linear_3_13: Difference,
    linear_simple_3_14: Difference,
}

#[derive(Serialize)]
struct Report {
    body_rates_rad_s: [f64; 3],
    params: HaltereParams,
    cycles: u32,
    averaged_cycles: u32,
    right: SideReport,
    left: SideReport,
}

pub fn run(a: CompareArgs) -> CliResult {
    let base = a.haltere.params(Model::Nonlinear)?;
    let window = a.window.window()?;
    let steps = (f64::from(window.cycles) * base.period() / base.dt).round() as usize;
    let keep_from = ((f64::from(window.cycles - window.averaged_cycles) * base.period()) / base.dt)
        .round() as usize;
    // runs[model][side] = (γ, θ) per step over the averaged cycles.
    let runs: Vec<[Vec<(f64, f64)>; 2]> = Model::ALL
        .iter()
        .map(|&model| {
            let mut pair = HalterePair::new(HaltereParams { model, ..base }).map_err(usage)?;
            let mut out = [Vec::new(), Vec::new()];
            for i in 0..steps {
                let s = pair.step_constant(&a.body);
                if i + 1 >= keep_from {
                    let g = pair.stroke_now().gamma;
                    out[0].push((g, s[0].theta));
                    out[1].push((g, s[1].theta));
                }
            }
            Ok(out)
        })
        .collect::<CliResult<_>>()?;

    let diff = |m: usize, side: usize| {
        let (full, other) = (&runs[0][side], &runs[m][side]);
        let max_full = full.iter().fold(0.0f64, |x, p| x.max(p.1.abs()));
        let rms = |v: &mut dyn Iterator<Item = f64>| {
            let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x * x, n + 1));
            (s / n.max(1) as f64).sqrt()
        };
        let max_abs = full
            .iter()
            .zip(other)
            .fold(0.0f64, |x, (p, q)| x.max((p.1 - q.1).abs()));
        Difference {
            relative_max: max_abs / max_full,
            relative_rms: rms(&mut full.iter().zip(other).map(|(p, q)| p.1 - q.1))
                / rms(&mut full.iter().map(|p| p.1)),
            max_abs_rad: max_abs,
        }
    };
    let side_report = |side: Side| {
        let i = side_index(side);
        SideReport {
            peak_theta_rad: runs[0][i].iter().fold(0.0f64, |x, p| x.max(p.1.abs())),
            linear_3_13: diff(1, i),
            linear_simple_3_14: diff(2, i),
        }
    };
    let report = Report {
        body_rates_rad_s: [a.body.x, a.body.y, a.body.z],
        params: base,
        cycles: window.cycles,
        averaged_cycles: window.averaged_cycles,
        right: side_report(Side::Right),
        left: side_report(Side::Left),
    };
    write_json(&a.json, &report)?;

    let per_cycle = (base.period() / base.dt).round() as usize;
    let last_cycle = |v: &Vec<(f64, f64)>| v[v.len().saturating_sub(per_cycle + 1)..].to_vec();
    let panels: Vec<(Axes, Vec<Series>)> = [Side::Right, Side::Left]
        .iter()
        .map(|&side| {
            let i = side_index(side);
            let series = Model::ALL
                .iter()
                .enumerate()
                .map(|(m, model)| {
                    Series::line(
                        format!("eq. ({})", model.equation()),
                        last_cycle(&runs[m][i]),
                        PALETTE[m],
                    )
                })
                .collect();
            let title: &'static str = match side {
                Side::Right => "Right haltere (frame b)",
                Side::Left => "Left haltere (frame c)",
            };
            (
                Axes {
                    title,
                    x: "stroke angle γ (rad)",
                    y: "deflection θ (rad)",
                },
                series,
            )
        })
        .collect();
    stacked_line_charts(&a.plot, &panels)?;
    println!(
        "W = ({}, {}, {}) rad/s: (3-13) differs from (3-12) by {:.2} % / {:.2} % (right/left, of peak); (3-14) by {:.2} % / {:.2} %\nwrote {} and {}",
        a.body.x,
        a.body.y,
        a.body.z,
        100.0 * report.right.linear_3_13.relative_max,
        100.0 * report.left.linear_3_13.relative_max,
        100.0 * report.right.linear_simple_3_14.relative_max,
        100.0 * report.left.linear_simple_3_14.relative_max,
        a.json.display(),
        a.plot.display()
    );
    Ok(())
}
