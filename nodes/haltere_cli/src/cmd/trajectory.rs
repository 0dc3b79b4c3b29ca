//! `haltere trajectory`: Figs. 3-4 to 3-7.

use crate::args::{parse_vec3, HaltereArgs, ModelArg, WindowArgs};
use crate::output::{csv_writer, CliResult};
use crate::plot::{line_chart, Axes, Series, PALETTE};
use anyhow::Context;
use clap::Args;
use haltere_frames::haltere::{HaltereFrame, HaltereRates};
use haltere_frames::Side;
use haltere_sensing::dynamics::FrameRates;
use haltere_sensing::midstroke::hermite;
use haltere_sensing::stroke::Stroke;
use haltere_sensing::{Haltere, HaltereState};
use nalgebra::Vector3;
use std::path::PathBuf;

#[derive(Args, Debug)]
#[command(group(clap::ArgGroup::new("input").required(true).args(["omega", "body"])))]
pub struct TrajectoryArgs {
    /// Constant rates in the haltere frame Ω1,Ω2,Ω3, rad/s (e.g. 10,0,0 for Fig. 3-4)
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    pub omega: Option<Vector3<f64>>,
    /// Constant body rates W1,W2,W3 (roll, pitch, yaw; FRD), rad/s; needs --side
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true, requires = "side")]
    pub body: Option<Vector3<f64>>,
    /// Which haltere sees --body: right (frame b) or left (frame c)
    #[arg(long, value_parser = ["right", "left"])]
    pub side: Option<String>,
    /// Equation of motion
    #[arg(long, value_enum, default_value_t = ModelArg::Nonlinear)]
    pub model: ModelArg,
    #[command(flatten)]
    pub haltere: HaltereArgs,
    #[command(flatten)]
    pub window: WindowArgs,
    /// CSV output: t,gamma,theta,theta_dot (s, rad, rad, rad/s), one row per step from t = 0
    #[arg(long, default_value = "out/trajectory.csv")]
    pub csv: PathBuf,
    /// PNG figure: θ against γ over the averaged cycles, with the up/down average
    #[arg(long, default_value = "out/trajectory.png")]
    pub plot: PathBuf,
}

/// One integration step's row.
#[derive(Clone, Copy)]
struct Row {
    t: f64,
    gamma: f64,
    theta: f64,
    theta_dot: f64,
}

pub fn run(a: TrajectoryArgs) -> CliResult {
    let params = a.haltere.params(a.model.into())?;
    let window = a.window.window()?;
    let (omega, what): (HaltereRates, String) = match (a.omega, a.body, a.side.as_deref()) {
        (Some(o), _, _) => (o, format!("Ω = ({}, {}, {}) rad/s", o.x, o.y, o.z)),
        (None, Some(w), Some(side)) => {
            let side: Side = side.parse().expect("clap restricts --side");
            let o = HaltereFrame::new(side, params.setback_alpha).from_body(&w);
            (
                o,
                format!("W = ({}, {}, {}) rad/s, {side:?} haltere", w.x, w.y, w.z),
            )
        }
        _ => unreachable!("clap requires --omega or --body with --side"),
    };
    let mut h = Haltere::new(params).map_err(crate::args::usage)?;
    let rates = [FrameRates {
        omega,
        ..Default::default()
    }; 3];
    let steps = (f64::from(window.cycles) * params.period() / params.dt).round() as u64;
    let mut rows = Vec::with_capacity(steps as usize + 1);
    let mut push = |h: &Haltere| {
        let s = h.state();
        rows.push(Row {
            t: h.time(),
            gamma: h.stroke_now().gamma,
            theta: s.theta,
            theta_dot: s.theta_dot,
        });
    };
    push(&h);
    for _ in 0..steps {
        h.step(&rates);
        push(&h);
    }

    let mut w = csv_writer(&a.csv)?;
    w.write_record(["t", "gamma", "theta", "theta_dot"])
        .context("writing CSV")?;
    for r in &rows {
        w.write_record([r.t, r.gamma, r.theta, r.theta_dot].map(|x| format!("{x:.9e}")))
            .context("writing CSV")?;
    }
    w.flush().context("writing CSV")?;

    let t_start = f64::from(window.cycles - window.averaged_cycles) * params.period();
    let tail: Vec<Row> = rows
        .iter()
        .copied()
        .filter(|r| r.t >= t_start - 1e-12)
        .collect();
    let average = up_down_average(&tail, h.stroke(), params.dt, 181);
    let peak = tail.iter().fold(0.0f64, |m, r| m.max(r.theta.abs()));
    let title = format!(
        "Haltere trajectory, eq. ({}) — {what}; fn = {} Hz, ζ = {}, fh = {} Hz",
        params.model.equation(),
        params.natural_freq_hz,
        params.damping_ratio,
        params.beat_freq_hz
    );
    line_chart(
        &a.plot,
        &Axes {
            title: &title,
            x: "stroke angle γ (rad)",
            y: "out-of-plane deflection θ (rad)",
        },
        &[
            Series::line(
                format!("θ(γ), last {} cycles", window.averaged_cycles),
                tail.iter().map(|r| (r.gamma, r.theta)).collect(),
                PALETTE[0],
            )
            .width(1),
            Series::line("up/down average", average, PALETTE[1]).width(2),
        ],
    )?;
    println!(
        "{} steps; peak |θ| over the last {} cycles = {:.4e} rad ({:.3}°)\nwrote {} and {}",
        steps,
        window.averaged_cycles,
        peak,
        peak.to_degrees(),
        a.csv.display(),
        a.plot.display()
    );
    Ok(())
}

/// θ averaged over every half-stroke (up and down alike) at `n` stroke angles
/// spanning [−A, A] (the bisecting curve of Fig. 3-6). Within each step the
/// time at which γ reaches a grid angle is found by bisection on the analytic
/// stroke, and θ there by the step's cubic Hermite interpolant.
fn up_down_average(rows: &[Row], stroke: &Stroke, dt: f64, n: usize) -> Vec<(f64, f64)> {
    let amplitude = stroke.amplitude();
    let grid: Vec<f64> = (0..n)
        .map(|i| -amplitude + 2.0 * amplitude * i as f64 / (n - 1) as f64)
        .collect();
    let mut sum = vec![0.0; n];
    let mut count = vec![0u32; n];
    for pair in rows.windows(2) {
        let (a, b) = (pair[0], pair[1]);
        let (lo, hi) = (a.gamma.min(b.gamma), a.gamma.max(b.gamma));
        for (i, g) in grid.iter().enumerate() {
            // Half-open so that a grid angle hit exactly is counted once.
            if *g < lo || *g >= hi {
                continue;
            }
            let rising = b.gamma > a.gamma;
            let (mut s0, mut s1) = (0.0, 1.0);
            for _ in 0..40 {
                let mid = 0.5 * (s0 + s1);
                let below = stroke.gamma(a.t + mid * dt).0 < *g;
                if below == rising {
                    s0 = mid;
                } else {
                    s1 = mid;
                }
            }
            let x0 = HaltereState {
                theta: a.theta,
                theta_dot: a.theta_dot,
            };
            let x1 = HaltereState {
                theta: b.theta,
                theta_dot: b.theta_dot,
            };
            sum[i] += hermite(0.5 * (s0 + s1), dt, &x0, &x1).0;
            count[i] += 1;
        }
    }
    grid.iter()
        .zip(sum.iter().zip(&count))
        .filter(|(_, (_, c))| **c > 0)
        .map(|(g, (s, c))| (*g, s / f64::from(*c)))
        .collect()
}
