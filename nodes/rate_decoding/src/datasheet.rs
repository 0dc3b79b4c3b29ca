//! Gyro datasheet numbers for the haltere pair with one decoder, laid out like
//! a MEMS gyro datasheet. Every number is measured by driving the full chain
//! (3-12) → dF2 fields → decoder → muscle filter with known body rates; the
//! output is the filtered body rate (FRD, rad/s), one sample per stroke cycle,
//! each sample taken at its cycle's closing bottom.
//!
//! Definitions, per body axis (0 roll, 1 pitch, 2 yaw):
//! * **Steady output** at a constant rate: mean of the last `average_cycles`
//!   of `settle_cycles + average_cycles` cycles.
//! * **Scale factor** k: least-squares slope (with offset) of steady output
//!   against input over the levels ±`sweep_levels` ≤ the range considered.
//!   **Nonlinearity** = max |residual| / (|k|·L) in % of full scale L.
//!   Reported over ±`full_scale` (35 rad/s = 2000 °/s, Table 5-1) and over the
//!   full-scale range.
//! * **Full-scale range**: the largest sweep level L at which the steady
//!   output still reaches (1 − `saturation_limit_pct`/100)·L for both signs
//!   (the decoders are calibrated to unit scale factor, so a shortfall is
//!   saturation of the field). Past it the output flattens.
//! * **Cross-axis sensitivity** of axis b: max over inputs on the other axes a,
//!   at the reference rate r_ref = ½·range, of |out_b| / |out_a| in %.
//! * **Resolution (dead zone)**: the smallest level r of `resolution_levels`
//!   such that for it and every larger level up to r_ref, with both signs,
//!   every averaged cycle has the sign of the input and the mean is within
//!   ±50 % of k·r. Compare Hengstenberg's ~50 °/s (§2.4.2).
//! * **Bandwidth**: sine sweep of amplitude r_ref; the fundamental of the
//!   output (least squares a sin ωt + b cos ωt + c over the cycles after
//!   settling) relative to the lowest frequency's gain; −3 dB by log
//!   interpolation between the bracketing frequencies.
//! * **Latency**: group delay −φ/ω at the lowest sweep frequency.
//! * **Noise**: standard deviation of the per-cycle output at constant r_ref
//!   over `noise_cycles` cycles (zero for deterministic thresholds), and that
//!   σ spread over the cycle-rate Nyquist band, σ/√(f_h/2).

use crate::calibration::{build_decoder, calibrate, Calibration, CalibrationSpec, DecoderKind};
use crate::decoder::CycleEstimate;
use crate::sim::{run, ConstantRates, RateSource, SineRates};
use haltere_frames::FieldError;
use haltere_sensing::campaniform::CampaniformParams;
use haltere_sensing::HaltereParams;
use nalgebra::Vector3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// What to measure.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DatasheetSpec {
    /// Full scale for the ±FS linearity, rad/s (35 = 2000 °/s).
    pub full_scale: f64,
    /// Positive sweep levels, rad/s (both signs are driven).
    pub sweep_levels: Vec<f64>,
    /// Output shortfall that marks saturation, % of the input.
    pub saturation_limit_pct: f64,
    /// Levels for the dead zone, rad/s, ascending.
    pub resolution_levels: Vec<f64>,
    /// Sine-sweep frequencies, Hz, ascending.
    pub sine_freqs_hz: Vec<f64>,
    pub settle_cycles: u32,
    pub average_cycles: u32,
    pub noise_cycles: u32,
    pub calibration: CalibrationSpec,
}

impl Default for DatasheetSpec {
    fn default() -> Self {
        let mut sweep = vec![
            0.05, 0.1, 0.2, 0.35, 0.5, 0.75, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 7.0, 10.0, 15.0,
            20.0, 25.0, 30.0, 35.0,
        ];
        sweep.dedup();
        let resolution = (0..=70)
            .map(|k| 1e-3 * 10f64.powf(k as f64 / 20.0))
            .collect();
        Self {
            full_scale: 35.0,
            sweep_levels: sweep,
            saturation_limit_pct: 5.0,
            resolution_levels: resolution,
            sine_freqs_hz: vec![
                2.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 35.0, 40.0, 50.0, 60.0, 70.0, 80.0, 90.0,
            ],
            settle_cycles: 20,
            average_cycles: 10,
            noise_cycles: 200,
            calibration: CalibrationSpec::default(),
        }
    }
}

/// One point of the transfer function.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TransferPoint {
    pub freq_hz: f64,
    /// Gain relative to the lowest frequency.
    pub gain: f64,
    /// Phase of the output fundamental, rad (negative: lag).
    pub phase: f64,
}

/// The datasheet of one axis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AxisSheet {
    /// Full-scale range, rad/s.
    pub full_scale_range: f64,
    /// Scale factor over ±full_scale (output per input).
    pub scale_factor_fs: f64,
    /// Nonlinearity over ±full_scale, % FS.
    pub nonlinearity_fs_pct: f64,
    /// Scale factor over ±full_scale_range.
    pub scale_factor: f64,
    /// Nonlinearity over ±full_scale_range, % FS.
    pub nonlinearity_pct: f64,
    /// Cross-axis sensitivity, %.
    pub cross_axis_pct: f64,
    /// Smallest rate detected reliably, rad/s.
    pub resolution: f64,
    /// True when even the smallest tested level was detected.
    pub resolution_below_grid: bool,
    /// −3 dB bandwidth, Hz (None: above the highest tested frequency).
    pub bandwidth_hz: Option<f64>,
    /// Low-frequency group delay, s.
    pub latency_s: f64,
    /// Output noise σ at the reference rate, rad/s.
    pub noise_rms: f64,
    /// σ/√(f_h/2), (rad/s)/√Hz.
    pub noise_density: f64,
    /// Reference rate r_ref used for cross-axis, bandwidth and noise, rad/s.
    pub reference_rate: f64,
    /// (input, steady output) over the sweep, rad/s.
    pub sweep: Vec<[f64; 2]>,
    pub transfer: Vec<TransferPoint>,
}

/// The datasheet of one decoder configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Datasheet {
    pub decoder: DecoderKind,
    /// Label of the configuration (e.g. "campaniform, stochastic thresholds").
    pub label: String,
    pub haltere: HaltereParams,
    pub field: CampaniformParams,
    pub calibration: Calibration,
    /// `[roll, pitch, yaw]`.
    pub axes: [AxisSheet; 3],
    /// Fraction of side-cycles without a yaw sign over the sine sweeps.
    pub fraction_no_yaw_sign: f64,
}

struct Ctx<'a> {
    params: &'a HaltereParams,
    field: &'a CampaniformParams,
    cal: Calibration,
    spec: &'a DatasheetSpec,
}

impl Ctx<'_> {
    fn run(&self, src: &dyn RateSource, cycles: u32) -> Result<crate::sim::Run, FieldError> {
        // + 1 for the partial first cycle.
        let duration = f64::from(cycles + 1) * self.params.period();
        run(
            self.params,
            self.field,
            build_decoder(self.params, &self.cal, None)?,
            src,
            duration,
            false,
        )
    }

    fn steady(&self, w: Vector3<f64>) -> Result<Vec<CycleEstimate>, FieldError> {
        let s = self.spec;
        let r = self.run(&ConstantRates(w), s.settle_cycles + s.average_cycles)?;
        let n = r.cycles.len();
        Ok(r.cycles[n.saturating_sub(s.average_cycles as usize)..].to_vec())
    }

    fn steady_mean(&self, w: Vector3<f64>) -> Result<[f64; 3], FieldError> {
        let c = self.steady(w)?;
        let k = 1.0 / c.len().max(1) as f64;
        Ok(c.iter().fold([0.0; 3], |a, e| {
            [0, 1, 2].map(|i| a[i] + k * e.body_filtered[i])
        }))
    }
}

fn unit(axis: usize, r: f64) -> Vector3<f64> {
    let mut w = Vector3::zeros();
    w[axis] = r;
    w
}

/// Least squares y = k x + c; returns (k, max |residual|).
pub fn line_fit(pts: &[[f64; 2]]) -> (f64, f64) {
    let n = pts.len() as f64;
    let mx = pts.iter().map(|p| p[0]).sum::<f64>() / n;
    let my = pts.iter().map(|p| p[1]).sum::<f64>() / n;
    let sxy: f64 = pts.iter().map(|p| (p[0] - mx) * (p[1] - my)).sum();
    let sxx: f64 = pts.iter().map(|p| (p[0] - mx).powi(2)).sum();
    let k = if sxx > 0.0 { sxy / sxx } else { 0.0 };
    let c = my - k * mx;
    let res = pts
        .iter()
        .map(|p| (p[1] - k * p[0] - c).abs())
        .fold(0.0, f64::max);
    (k, res)
}

/// Nonlinearity over ±L: (k, % FS).
fn linearity(sweep: &[[f64; 2]], l: f64) -> (f64, f64) {
    let pts: Vec<[f64; 2]> = sweep
        .iter()
        .copied()
        .filter(|p| p[0].abs() <= l * (1.0 + 1e-9))
        .collect();
    let (k, res) = line_fit(&pts);
    let pct = if k.abs() > 0.0 {
        100.0 * res / (k.abs() * l)
    } else {
        f64::INFINITY
    };
    (k, pct)
}

/// Fundamental of samples (t, y) at angular frequency ω: (amplitude, phase).
pub fn fundamental(t: &[f64], y: &[f64], omega: f64) -> (f64, f64) {
    // Normal equations of y = a sin ωt + b cos ωt + c.
    let mut m = nalgebra::Matrix3::<f64>::zeros();
    let mut v = Vector3::<f64>::zeros();
    for (&ti, &yi) in t.iter().zip(y) {
        let row = Vector3::new((omega * ti).sin(), (omega * ti).cos(), 1.0);
        m += row * row.transpose();
        v += row * yi;
    }
    let x = m.lu().solve(&v).unwrap_or_else(Vector3::zeros);
    (x[0].hypot(x[1]), x[1].atan2(x[0]))
}

fn axis_sheet(ctx: &Ctx, axis: usize) -> Result<(AxisSheet, f64), FieldError> {
    let spec = ctx.spec;
    let p = ctx.params;
    // Sweep, both signs.
    let inputs: Vec<f64> = spec
        .sweep_levels
        .iter()
        .flat_map(|&l| [-l, l])
        .chain([0.0])
        .collect();
    let mut sweep: Vec<[f64; 2]> = inputs
        .par_iter()
        .map(|&r| ctx.steady_mean(unit(axis, r)).map(|m| [r, m[axis]]))
        .collect::<Result<_, _>>()?;
    sweep.sort_by(|a, b| a[0].total_cmp(&b[0]));
    let (scale_factor_fs, nonlinearity_fs_pct) = linearity(&sweep, spec.full_scale);
    let out_at = |x: f64| {
        sweep
            .iter()
            .find(|p| (p[0] - x).abs() <= 1e-12 * x.abs().max(1.0))
            .map_or(0.0, |p| p[1])
    };
    let keep = 1.0 - spec.saturation_limit_pct / 100.0;
    let full_scale_range = spec
        .sweep_levels
        .iter()
        .copied()
        .filter(|&l| out_at(l) >= keep * l && -out_at(-l) >= keep * l)
        .fold(0.0, f64::max);
    let fsr = if full_scale_range > 0.0 {
        full_scale_range
    } else {
        spec.sweep_levels.first().copied().unwrap_or(1.0)
    };
    let (scale_factor, nonlinearity_pct) = linearity(&sweep, fsr);
    let r_ref = 0.5 * fsr;
    let k = if scale_factor.abs() > 0.0 {
        scale_factor
    } else {
        1.0
    };

    // Cross-axis sensitivity of this axis to inputs on the others.
    let mut cross: f64 = 0.0;
    for other in (0..3).filter(|&a| a != axis) {
        let m = ctx.steady_mean(unit(other, r_ref))?;
        if m[other].abs() > 0.0 {
            cross = cross.max(100.0 * m[axis].abs() / m[other].abs());
        }
    }

    // Dead zone.
    let levels: Vec<f64> = spec
        .resolution_levels
        .iter()
        .copied()
        .filter(|&l| l <= r_ref)
        .collect();
    let detected: Vec<bool> = levels
        .par_iter()
        .map(|&r| -> Result<bool, FieldError> {
            for s in [1.0, -1.0] {
                let c = ctx.steady(unit(axis, s * r))?;
                let mean = c.iter().map(|e| e.body_filtered[axis]).sum::<f64>() / c.len() as f64;
                let signs_ok = c.iter().all(|e| e.body_filtered[axis] * s > 0.0);
                let rel = mean / (k * s * r);
                if !(signs_ok && (0.5..=1.5).contains(&rel)) {
                    return Ok(false);
                }
            }
            Ok(true)
        })
        .collect::<Result<_, _>>()?;
    let first_reliable = (0..levels.len()).rev().take_while(|&i| detected[i]).last();
    let (resolution, resolution_below_grid) = match first_reliable {
        Some(0) => (levels[0], true),
        Some(i) => (levels[i], false),
        None => (r_ref, false),
    };

    // Sine sweep.
    let sine: Vec<(f64, f64, f64)> = spec
        .sine_freqs_hz
        .par_iter()
        .map(|&f| -> Result<(f64, f64, f64), FieldError> {
            let src = SineRates {
                axis,
                amplitude: r_ref,
                freq_hz: f,
            };
            // At least two input periods after settling.
            let cycles_needed = (2.0 / (f * p.period())).ceil() as u32;
            let total = spec.settle_cycles + cycles_needed.max(spec.average_cycles * 4);
            let r = ctx.run(&src, total)?;
            let c = &r.cycles[spec.settle_cycles as usize..];
            let t: Vec<f64> = c.iter().map(|e| e.t_end).collect();
            let y: Vec<f64> = c.iter().map(|e| e.body_filtered[axis]).collect();
            let (amp, phase) = fundamental(&t, &y, 2.0 * PI * f);
            Ok((amp, phase, r.stats.fraction_no_yaw_sign()))
        })
        .collect::<Result<_, _>>()?;
    let g0 = sine.first().map_or(1.0, |s| s.0);
    let transfer: Vec<TransferPoint> = spec
        .sine_freqs_hz
        .iter()
        .zip(&sine)
        .map(|(&f, s)| TransferPoint {
            freq_hz: f,
            gain: if g0 > 0.0 { s.0 / g0 } else { 0.0 },
            phase: s.1,
        })
        .collect();
    let bandwidth_hz = bandwidth(&transfer);
    let latency_s = transfer
        .first()
        .map_or(0.0, |t| -t.phase / (2.0 * PI * t.freq_hz));
    let no_yaw = sine.iter().map(|s| s.2).sum::<f64>() / sine.len().max(1) as f64;

    // Noise at the reference rate.
    let r = ctx.run(
        &ConstantRates(unit(axis, r_ref)),
        spec.settle_cycles + spec.noise_cycles,
    )?;
    let y: Vec<f64> = r.cycles[spec.settle_cycles as usize..]
        .iter()
        .map(|e| e.body_filtered[axis])
        .collect();
    let mean = y.iter().sum::<f64>() / y.len().max(1) as f64;
    let noise_rms =
        (y.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / y.len().max(1) as f64).sqrt();
    let noise_density = noise_rms / (0.5 * p.beat_freq_hz).sqrt();

    Ok((
        AxisSheet {
            full_scale_range,
            scale_factor_fs,
            nonlinearity_fs_pct,
            scale_factor,
            nonlinearity_pct,
            cross_axis_pct: cross,
            resolution,
            resolution_below_grid,
            bandwidth_hz,
            latency_s,
            noise_rms,
            noise_density,
            reference_rate: r_ref,
            sweep,
            transfer,
        },
        no_yaw,
    ))
}

/// −3 dB frequency by log interpolation (None: never below −3 dB).
pub fn bandwidth(transfer: &[TransferPoint]) -> Option<f64> {
    let lim = 0.5f64.sqrt();
    for w in transfer.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        if a.gain >= lim && b.gain < lim {
            let x = (a.gain.ln() - lim.ln()) / (a.gain.ln() - b.gain.ln());
            return Some((a.freq_hz.ln() + x * (b.freq_hz.ln() - a.freq_hz.ln())).exp());
        }
    }
    None
}

/// Calibrate `kind` and measure its datasheet.
pub fn compute(
    kind: DecoderKind,
    label: &str,
    params: &HaltereParams,
    field: &CampaniformParams,
    spec: &DatasheetSpec,
) -> Result<Datasheet, FieldError> {
    params.validate()?;
    field.validate()?;
    if spec.average_cycles == 0 {
        return Err(FieldError::new("average_cycles", "must be at least 1"));
    }
    let cal = calibrate(kind, params, field, &spec.calibration)?;
    let ctx = Ctx {
        params,
        field,
        cal,
        spec,
    };
    let mut axes = Vec::with_capacity(3);
    let mut no_yaw = 0.0;
    for axis in 0..3 {
        let (a, f) = axis_sheet(&ctx, axis)?;
        no_yaw += f / 3.0;
        axes.push(a);
    }
    let axes: [AxisSheet; 3] = axes.try_into().expect("three axes");
    Ok(Datasheet {
        decoder: kind,
        label: label.to_string(),
        haltere: *params,
        field: *field,
        calibration: cal,
        axes,
        fraction_no_yaw_sign: no_yaw,
    })
}
