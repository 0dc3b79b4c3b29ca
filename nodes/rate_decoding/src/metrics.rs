//! Tracking metrics of a decoded run against the true body rates.
//!
//! Each cycle's estimate is available at its closing stroke bottom `t_end`;
//! it is compared with the truth at that instant. For a lag τ the truth is
//! taken at `t_end − τ`; the reported lag is the τ in [0, `max_lag`] (steps of
//! `lag_step`) that maximises the correlation.

use crate::decoder::CycleEstimate;
use crate::sim::RateSource;
use serde::{Deserialize, Serialize};

/// Metrics of one body axis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AxisMetrics {
    /// RMS of (estimate − truth(t_end)), rad/s.
    pub rms_error: f64,
    /// Pearson correlation of estimate and truth(t_end).
    pub correlation: f64,
    /// Lag maximising the correlation, s.
    pub lag_s: f64,
    /// Correlation at that lag.
    pub correlation_at_lag: f64,
    /// RMS of (estimate − truth(t_end − lag)), rad/s.
    pub rms_error_at_lag: f64,
}

/// Pearson correlation (0 when either series is constant).
pub fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    if n < 2 {
        return 0.0;
    }
    let ma = a[..n].iter().sum::<f64>() / n as f64;
    let mb = b[..n].iter().sum::<f64>() / n as f64;
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for i in 0..n {
        let (x, y) = (a[i] - ma, b[i] - mb);
        sab += x * y;
        saa += x * x;
        sbb += y * y;
    }
    if saa == 0.0 || sbb == 0.0 {
        0.0
    } else {
        sab / (saa * sbb).sqrt()
    }
}

pub fn rms(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x * x, n + 1));
    if n == 0 {
        0.0
    } else {
        (s / n as f64).sqrt()
    }
}

/// Which output of a cycle estimate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Output {
    /// (4-3)–(4-5) before the muscle filter.
    Raw,
    /// After the §5.3.3 muscle response.
    Filtered,
}

pub fn value(c: &CycleEstimate, output: Output, axis: usize) -> f64 {
    match output {
        Output::Raw => c.body[axis],
        Output::Filtered => c.body_filtered[axis],
    }
}

/// Metrics of `axis` (0 roll, 1 pitch, 2 yaw).
pub fn axis_metrics(
    cycles: &[CycleEstimate],
    truth: &dyn RateSource,
    axis: usize,
    output: Output,
    max_lag: f64,
    lag_step: f64,
) -> AxisMetrics {
    let est: Vec<f64> = cycles.iter().map(|c| value(c, output, axis)).collect();
    let truth_at = |tau: f64| -> Vec<f64> {
        cycles
            .iter()
            .map(|c| truth.at(c.t_end - tau).w[axis])
            .collect()
    };
    let tr = truth_at(0.0);
    let mut best = (0.0, correlation(&est, &tr));
    let n = (max_lag / lag_step).round() as usize;
    for k in 1..=n {
        let tau = k as f64 * lag_step;
        let r = correlation(&est, &truth_at(tau));
        if r > best.1 {
            best = (tau, r);
        }
    }
    let tl = truth_at(best.0);
    AxisMetrics {
        rms_error: rms(est.iter().zip(&tr).map(|(e, t)| e - t)),
        correlation: correlation(&est, &tr),
        lag_s: best.0,
        correlation_at_lag: best.1,
        rms_error_at_lag: rms(est.iter().zip(&tl).map(|(e, t)| e - t)),
    }
}

/// Metrics of all three axes.
pub fn body_metrics(
    cycles: &[CycleEstimate],
    truth: &dyn RateSource,
    output: Output,
) -> [AxisMetrics; 3] {
    [0, 1, 2].map(|a| axis_metrics(cycles, truth, a, output, 0.02, 1e-4))
}
