//! `haltere stability`: the Lyapunov cross-coupling bound of §5.3.1
//! (c/k < 0.5, eqs. 5-27 and 5-33) against simulation of (5-15) with (5-29).

use crate::output::{write_json, CliError, CliResult};
use crate::plot::{line_chart, Axes, Series, PALETTE};
use clap::Args;
use flight_control::stability::{
    linear_stability_limit, lyapunov_margin, simulate, CouplingCase, SUFFICIENT_BOUND,
};
use fly_plant::{AttitudeLoopDesign, Species};
use serde::Serialize;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct StabilityArgs {
    /// Largest c/k_min of the sweep
    #[arg(long, default_value_t = 1.5)]
    pub max_ratio: f64,
    /// Number of sweep points
    #[arg(long, default_value_t = 61)]
    pub points: usize,
    /// Initial body rate along (1, 1, 1)/√3, deg/s
    #[arg(long, default_value_t = 500.0)]
    pub initial_rate_deg_s: f64,
    /// Simulated time per point, s
    #[arg(long, default_value_t = 2.0)]
    pub duration: f64,
    /// Gains: "rate" = Table 5-2 rate gains K_d (= 2ζωn J), "equal" = k_i = k_min on every axis
    #[arg(long, default_value = "rate", value_parser = ["rate", "equal"])]
    pub gains: String,
    /// JSON output
    #[arg(long, default_value = "out/stability/stability.json")]
    pub json: PathBuf,
    /// PNG figure
    #[arg(long, default_value = "out/stability/stability.png")]
    pub plot: PathBuf,
}

#[derive(Serialize)]
struct Point {
    c_over_k: f64,
    lyapunov_margin: f64,
    no_drag: flight_control::stability::CouplingOutcome,
    with_drag: flight_control::stability::CouplingOutcome,
}

#[derive(Serialize)]
struct Report {
    inertia_kg_m2: [f64; 3],
    gains_n_m_per_rad_s: [f64; 3],
    drag_n_m_per_rad2_s2: [f64; 3],
    sufficient_bound: f64,
    linear_stability_limit: f64,
    first_divergent_ratio_no_drag: Option<f64>,
    first_divergent_ratio_with_drag: Option<f64>,
    points: Vec<Point>,
}

pub fn run(a: StabilityArgs) -> CliResult {
    for (name, v) in [
        ("--max-ratio", a.max_ratio),
        ("--initial-rate-deg-s", a.initial_rate_deg_s),
        ("--duration", a.duration),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(CliError::Usage(format!(
                "invalid value for {name}: must be finite and > 0, got {v}"
            )));
        }
    }
    if a.points < 2 {
        return Err(CliError::Usage(
            "invalid value for --points: must be at least 2".into(),
        ));
    }
    let sp = Species::calliphora_vicina();
    let d = sp
        .derive(&AttitudeLoopDesign::default())
        .map_err(|e| CliError::Usage(e.to_string()))?;
    let j = [sp.inertia.ixx, sp.inertia.iyy, sp.inertia.izz];
    let kd = d.rate_gain_n_m_per_rad_s;
    let mut k = [kd.roll, kd.pitch, kd.yaw];
    let kmin = k.iter().cloned().fold(f64::INFINITY, f64::min);
    if a.gains == "equal" {
        k = [kmin; 3];
    }
    let c = d.rot_drag_coeff_n_m_per_rad2_s2;
    let drag = [c.roll, c.pitch, c.yaw];
    let w0 = a.initial_rate_deg_s.to_radians() / 3f64.sqrt();
    let mut points = Vec::new();
    for i in 0..a.points {
        let x = a.max_ratio * i as f64 / (a.points - 1) as f64;
        let case = |dr: [f64; 3]| CouplingCase {
            inertia: j,
            gains: k,
            coupling: x * kmin,
            drag: dr,
            initial_rate: [w0; 3],
            duration_s: a.duration,
            dt_s: 1e-4,
        };
        points.push(Point {
            c_over_k: x,
            lyapunov_margin: lyapunov_margin(x),
            no_drag: simulate(&case([0.0; 3])),
            with_drag: simulate(&case(drag)),
        });
    }
    let limit = linear_stability_limit(&j, &k);
    let first = |f: &dyn Fn(&Point) -> bool| points.iter().find(|p| f(p)).map(|p| p.c_over_k);
    let report = Report {
        inertia_kg_m2: j,
        gains_n_m_per_rad_s: k,
        drag_n_m_per_rad2_s2: drag,
        sufficient_bound: SUFFICIENT_BOUND,
        linear_stability_limit: limit,
        first_divergent_ratio_no_drag: first(&|p| {
            p.no_drag.diverged || p.no_drag.final_rate_rad_s > w0 * 3f64.sqrt()
        }),
        first_divergent_ratio_with_drag: first(&|p| {
            p.with_drag.diverged || p.with_drag.final_rate_rad_s > w0 * 3f64.sqrt()
        }),
        points,
    };
    write_json(&a.json, &report)?;
    let w0n = a.initial_rate_deg_s;
    let ylog = |v: f64| v.to_degrees().max(1e-3).log10();
    let ymax = report
        .points
        .iter()
        .map(|p| ylog(p.no_drag.final_rate_rad_s).max(ylog(p.with_drag.final_rate_rad_s)))
        .fold(0.0, f64::max);
    line_chart(
        &a.plot,
        &Axes {
            title: "Cross-coupling c/k: final |ω| after the run (Lyapunov bound c/k < 0.5, §5.3.1)",
            x: "c / k_min",
            y: "log10 final |ω| (deg/s)",
        },
        &[
            Series::line(
                "no drag",
                report
                    .points
                    .iter()
                    .map(|p| (p.c_over_k, ylog(p.no_drag.final_rate_rad_s)))
                    .collect(),
                PALETTE[0],
            ),
            Series::line(
                "with rotational drag (Table 5-2)",
                report
                    .points
                    .iter()
                    .map(|p| (p.c_over_k, ylog(p.with_drag.final_rate_rad_s)))
                    .collect(),
                PALETTE[1],
            ),
            Series::line(
                format!("initial |ω| = {w0n} deg/s"),
                vec![(0.0, w0n.log10()), (a.max_ratio, w0n.log10())],
                PALETTE[6],
            )
            .width(1),
            Series::line(
                "sufficient bound 0.5 (5-27)",
                vec![(0.5, -3.0), (0.5, ymax)],
                PALETTE[2],
            ),
            Series::line(
                format!("linear stability limit {limit:.3}"),
                vec![(limit, -3.0), (limit, ymax)],
                PALETTE[3],
            ),
        ],
    )?;
    eprintln!(
        "sufficient bound 0.5; exact linear limit {limit:.3}; first growth without drag at c/k = {:?}, with drag {:?} -> {}",
        report.first_divergent_ratio_no_drag,
        report.first_divergent_ratio_with_drag,
        a.json.display()
    );
    Ok(())
}
