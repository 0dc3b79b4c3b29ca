//! Decoupling error maps, §3.3.5 (Figs. 3-9 to 3-11).
//!
//! For each body rate W = (roll, pitch, yaw) on a pitch × yaw grid at fixed
//! roll (FRD, rad/s): transform into both haltere frames (3-8), integrate the
//! chosen model, take the averaged mid-stroke magnitude and slope of each
//! haltere, decode (Ω1, Ω3) with the linear-model calibration, combine them
//! bilaterally with (3-9)–(3-11), and record the error Ŵ − W.

use crate::midstroke::{
    pair_features, pair_features_batch, AveragingWindow, MidstrokeCalibration, MidstrokeFeatures,
};
use crate::params::HaltereParams;
use haltere_frames::{check_finite, check_positive, BodyFrd, FieldError};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// What to map.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ErrorMapSpec {
    pub params: HaltereParams,
    pub window: AveragingWindow,
    /// Fixed roll rate W1, rad/s.
    pub roll: f64,
    /// Pitch (W2) and yaw (W3) both span [−max_rate, max_rate], rad/s.
    pub max_rate: f64,
    /// Grid points per axis (41 in the dissertation).
    pub points: usize,
}

impl Default for ErrorMapSpec {
    fn default() -> Self {
        Self {
            params: HaltereParams::default(),
            window: AveragingWindow::default(),
            roll: 0.0,
            max_rate: 20.0,
            points: 41,
        }
    }
}

impl ErrorMapSpec {
    pub fn validate(&self) -> Result<(), FieldError> {
        self.params.validate()?;
        self.window.validate()?;
        check_finite("roll", self.roll)?;
        check_positive("max_rate", self.max_rate)?;
        if self.points < 2 {
            return Err(FieldError::new(
                "points",
                format!("must be at least 2, got {}", self.points),
            ));
        }
        Ok(())
    }

    /// Grid coordinate i of `points`, rad/s.
    pub fn axis(&self) -> Vec<f64> {
        let n = self.points;
        (0..n)
            .map(|i| -self.max_rate + 2.0 * self.max_rate * i as f64 / (n - 1) as f64)
            .collect()
    }
}

/// Per-axis statistic in rad/s.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct AxisErrors {
    pub roll: f64,
    pub pitch: f64,
    pub yaw: f64,
}

/// The result: `error[axis][iy * points + ip]`, axis 0 roll, 1 pitch, 2 yaw;
/// pitch varies along `ip`, yaw along `iy`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ErrorMap {
    pub spec: ErrorMapSpec,
    pub calibration: MidstrokeCalibration,
    pub pitch: Vec<f64>,
    pub yaw: Vec<f64>,
    pub error: [Vec<f64>; 3],
    pub max_abs_error: AxisErrors,
    pub rms_abs_error: AxisErrors,
}

/// Compute the map in parallel; `progress` is called once per finished case.
/// The cases run in batches in SIMD lanes ([`pair_features_batch`]), with
/// the results of [`compute_scalar`], bit for bit.
pub fn compute(spec: &ErrorMapSpec, progress: impl Fn() + Sync) -> Result<ErrorMap, FieldError> {
    compute_with(spec, |params, cases, window| {
        // Batches of 16 cases for the threads, each in SIMD lanes.
        Ok(cases
            .par_chunks(16)
            .map(|chunk| pair_features_batch(params, chunk, window, &progress))
            .collect::<Result<Vec<_>, FieldError>>()?
            .into_iter()
            .flatten()
            .collect())
    })
}

/// [`compute`] with the scalar reference integrator, one case at a time
/// ([`pair_features`]).
pub fn compute_scalar(
    spec: &ErrorMapSpec,
    progress: impl Fn() + Sync,
) -> Result<ErrorMap, FieldError> {
    compute_with(spec, |params, cases, window| {
        cases
            .par_iter()
            .map(|w| {
                let f = pair_features(params, w, window);
                progress();
                f
            })
            .collect()
    })
}

/// The `[right, left]` features of every case.
type FeaturesResult = Result<Vec<[MidstrokeFeatures; 2]>, FieldError>;

fn compute_with(
    spec: &ErrorMapSpec,
    features_of: impl Fn(&HaltereParams, &[BodyFrd], &AveragingWindow) -> FeaturesResult,
) -> Result<ErrorMap, FieldError> {
    spec.validate()?;
    let calibration = MidstrokeCalibration::from_linear_model(&spec.params, &spec.window)?;
    let axis = spec.axis();
    let n = spec.points;
    let frames = haltere_frames::haltere::HalterePairFrames::new(spec.params.setback_alpha);
    // Cases in row-major order: idx = iy · n + ip.
    let cases: Vec<BodyFrd> = (0..n * n)
        .map(|idx| BodyFrd::new(spec.roll, axis[idx % n], axis[idx / n]))
        .collect();
    let features = features_of(&spec.params, &cases, &spec.window)?;
    assert_eq!(features.len(), cases.len());
    let errors: Vec<[f64; 3]> = cases
        .iter()
        .zip(&features)
        .map(|(w, [right, left])| {
            let estimate =
                frames.body_from_in_plane(calibration.decode(right), calibration.decode(left));
            let e = estimate - w;
            [e.x, e.y, e.z]
        })
        .collect();
    let error = [0, 1, 2].map(|a| errors.iter().map(|e| e[a]).collect::<Vec<_>>());
    let stat = |f: fn(&[f64]) -> f64| AxisErrors {
        roll: f(&error[0]),
        pitch: f(&error[1]),
        yaw: f(&error[2]),
    };
    Ok(ErrorMap {
        spec: *spec,
        calibration,
        pitch: axis.clone(),
        yaw: axis,
        max_abs_error: stat(|v| v.iter().fold(0.0, |m, x| m.max(x.abs()))),
        rms_abs_error: stat(|v| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()),
        error,
    })
}
