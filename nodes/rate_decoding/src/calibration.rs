//! Calibration: driving the model with known rates (§4.3.2; §5.3.3 "approximate
//! calibration constants found by forcing the simulated insect to move with
//! known angular rates"), and building any decoder from its constants.
//!
//! # Procedure
//! Each side is calibrated on its own haltere, driven by constant in-plane
//! rates in its own frame (Ω1 or Ω3 alone, Ω2 = 0) through the same equation
//! the pair integrates, for `window.cycles` stroke cycles; the per-cycle
//! features of the last `window.averaged_cycles` complete cycles are averaged.
//!
//! * **Campaniform** ([`calibrate_campaniform`]), on the configured model with
//!   the configured field and that side's mirror convention. The rates are
//!   fractions of the field's saturation rate for each component,
//!   r_sat = θmax / (peak tension per rad/s), the peak found by a probe run at
//!   1 rad/s, so that calibration stays inside the field's range whatever N and
//!   θmax are. For each rate c of both signs:
//!   - Ω3 = ±c gives the mean D = R_up − R_down; k3 = Σ c·D / Σ D² (least
//!     squares through the origin, eq. 4-6);
//!   - Ω1 = +c gives the mean S = R_up + R_down − |D|, k1+ = Σ c·S / Σ S²; Ω1 =
//!     −c likewise gives k1− (eq. 4-7);
//!   - the mean downstroke-burst centroid phases φ̄+ (Ω1 > 0) and φ̄− (Ω1 < 0)
//!     give the split φ* = (φ̄+ + φ̄−)/2, and the early-burst sign is +1 if
//!     φ̄+ < φ̄−, else −1.
//! * **Mid-stroke** ([`calibrate_midstroke`]): Ch. 3's procedure,
//!   [`MidstrokeCalibration::from_linear_model`] (3-13 at unit rate).
//! * **Demodulation** ([`calibrate_demod`]): z₁ at Ω3 = 1 rad/s and z₂ at
//!   Ω1 = 1 rad/s in the linear model (3-13).
//!
//! ERRATA item 8: constants differ between stroke forms; each calibration
//! records the form it was found for and [`build_decoder`] refuses a mismatch.

use crate::calibrated::{
    calibrate_calibrated, CalibratedCalibration, CalibratedSideDecoder, CalibratedSpec,
};
use crate::campaniform::{CampaniformCalibration, CampaniformGains, CampaniformSideDecoder};
use crate::decoder::{
    AfferentStep, Bilateral, CycleClock, RateDecoder, SideDecoder, SideEstimate, SideSample,
};
use crate::reference::{DemodCalibration, DemodSideDecoder, MidstrokeSideDecoder};
use haltere_frames::haltere::HaltereRates;
use haltere_frames::{check_non_negative, FieldError, Side};
use haltere_sensing::batch::{HaltereLanes, LaneRates};
use haltere_sensing::campaniform::{CampaniformField, CampaniformParams};
use haltere_sensing::dynamics::FrameRates;
use haltere_sensing::midstroke::{AveragingWindow, MidstrokeCalibration};
use haltere_sensing::{Haltere, HaltereParams, Model};
use serde::{Deserialize, Serialize};

/// Which decoder.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DecoderKind {
    /// The dissertation's spike decoder exactly as printed, (4-6)/(4-7)
    /// (`campaniform`; `printed` is accepted too). Every Ch. 4/Ch. 5 figure
    /// and number comes from it, and the science commands default to it.
    #[serde(alias = "printed")]
    Campaniform,
    /// Ideal continuous mid-stroke decoder of Ch. 3.
    Midstroke,
    /// Frequency demodulation at ωh and 2ωh (Wu and Wood).
    Demod,
    /// The same spikes through a calibrated inverse map of combined rates
    /// ([`crate::calibrated`]).
    Calibrated,
}

impl DecoderKind {
    pub const ALL: [DecoderKind; 4] = [
        DecoderKind::Campaniform,
        DecoderKind::Midstroke,
        DecoderKind::Demod,
        DecoderKind::Calibrated,
    ];
    pub fn name(self) -> &'static str {
        match self {
            DecoderKind::Campaniform => "campaniform",
            DecoderKind::Midstroke => "midstroke",
            DecoderKind::Demod => "demod",
            DecoderKind::Calibrated => "calibrated",
        }
    }
    /// Whether it decodes the deflection θ (which afferents carry only on
    /// request) rather than the spikes alone.
    pub fn needs_deflection(self) -> bool {
        matches!(self, DecoderKind::Midstroke | DecoderKind::Demod)
    }
}

impl std::str::FromStr for DecoderKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "campaniform" | "printed" => Ok(DecoderKind::Campaniform),
            "midstroke" => Ok(DecoderKind::Midstroke),
            "demod" => Ok(DecoderKind::Demod),
            "calibrated" => Ok(DecoderKind::Calibrated),
            _ => Err(format!(
                "unknown decoder '{s}' (campaniform or printed, midstroke, demod, calibrated)"
            )),
        }
    }
}

/// The constants of any decoder, as stored in a parameter file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "decoder", rename_all = "lowercase")]
pub enum Calibration {
    #[serde(alias = "printed")]
    Campaniform(CampaniformCalibration),
    Midstroke(MidstrokeCalibration),
    Demod(DemodCalibration),
    Calibrated(CalibratedCalibration),
}

impl Calibration {
    pub fn kind(&self) -> DecoderKind {
        match self {
            Calibration::Campaniform(_) => DecoderKind::Campaniform,
            Calibration::Midstroke(_) => DecoderKind::Midstroke,
            Calibration::Demod(_) => DecoderKind::Demod,
            Calibration::Calibrated(_) => DecoderKind::Calibrated,
        }
    }

    /// Read a calibration file (JSON, as `haltere calibrate --out` writes it).
    pub fn from_json_file(path: &std::path::Path) -> Result<Self, String> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))
    }
}

/// How to calibrate (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CalibrationSpec {
    /// Calibration rates as fractions of the saturation rate r_sat (campaniform).
    pub saturation_fractions: Vec<f64>,
    /// Cycles simulated and averaged per calibration run.
    pub window: AveragingWindow,
    /// The calibrated decoder's grid ([`crate::calibrated`]).
    pub calibrated: CalibratedSpec,
}

impl Default for CalibrationSpec {
    fn default() -> Self {
        Self {
            saturation_fractions: vec![0.15, 0.3, 0.45],
            window: AveragingWindow::default(),
            calibrated: CalibratedSpec::default(),
        }
    }
}

impl CalibrationSpec {
    pub fn validate(&self) -> Result<(), FieldError> {
        self.window.validate()?;
        self.calibrated.validate()?;
        if self.saturation_fractions.is_empty()
            || self
                .saturation_fractions
                .iter()
                .any(|f| !(f.is_finite() && *f > 0.0))
        {
            return Err(FieldError::new(
                "saturation_fractions",
                "needs at least one finite fraction > 0",
            ));
        }
        Ok(())
    }
}

/// Drive one haltere in its own frame at constant `omega` and feed `dec`,
/// calling `on_cycle` for each averaged complete cycle.
pub fn drive_side<D: SideDecoder>(
    params: &HaltereParams,
    field: Option<&CampaniformParams>,
    side: Side,
    omega: HaltereRates,
    window: &AveragingWindow,
    dec: &mut D,
    mut on_cycle: impl FnMut(&SideEstimate, &D),
) -> Result<(), FieldError> {
    window.validate()?;
    let mut h = Haltere::new(*params)?;
    let mut f = field.map(|p| CampaniformField::new(p, side)).transpose()?;
    let clock = CycleClock::new(params);
    let rates = [FrameRates {
        omega,
        ..Default::default()
    }; 3];
    let idx = haltere_sensing::integrator::side_index(side);
    let first_averaged = i64::from(window.cycles - window.averaged_cycles) + 1;
    let mut current = i64::MIN;
    loop {
        let t_start = h.time();
        let start = h.state();
        let end = h.step(&rates);
        let spikes = f.as_mut().map_or(0, |f| f.step(end.theta));
        let mut step = AfferentStep {
            t_start,
            dt: params.dt,
            ..Default::default()
        };
        step.sides[idx] = SideSample { spikes, start, end };
        let (m, phase) = clock.locate(step.t_mid());
        if m != current {
            dec.clear();
            current = m;
        }
        dec.accumulate(&step.sides[idx], &step, phase);
        if clock.bottoms_passed(step.t_end()) > m {
            let est = dec.finish();
            // Cycle 0 is partial (the run starts a quarter period after a bottom).
            if m >= first_averaged {
                on_cycle(&est, dec);
            }
            if m >= i64::from(window.cycles) {
                return Ok(());
            }
        }
    }
}

/// [`drive_side`] for `N` constant rates at once: one haltere per rate, all
/// on `side`, integrated together in the SIMD lanes of
/// `haltere_sensing::batch` (bit-for-bit the scalar runs), each with its own
/// field and decoder `decs[i]`; `on_cycle(i, …)` as `drive_side`'s for lane i.
pub fn drive_side_lanes<const N: usize, D: SideDecoder>(
    params: &HaltereParams,
    field: Option<&CampaniformParams>,
    side: Side,
    omegas: &[HaltereRates; N],
    window: &AveragingWindow,
    decs: &mut [D; N],
    mut on_cycle: impl FnMut(usize, &SideEstimate, &D),
) -> Result<(), FieldError> {
    window.validate()?;
    let mut h = HaltereLanes::<N>::new(*params)?;
    let mut fields = match field {
        Some(p) => Some(
            (0..N)
                .map(|_| CampaniformField::new(p, side))
                .collect::<Result<Vec<_>, _>>()?,
        ),
        None => None,
    };
    let clock = CycleClock::new(params);
    let mut rates = LaneRates::<N>::default();
    for (i, omega) in omegas.iter().enumerate() {
        rates.set(
            i,
            &FrameRates {
                omega: *omega,
                ..Default::default()
            },
        );
    }
    let idx = haltere_sensing::integrator::side_index(side);
    let first_averaged = i64::from(window.cycles - window.averaged_cycles) + 1;
    let mut current = i64::MIN;
    loop {
        let t_start = h.time();
        let start = *h.states();
        let end = *h.step_constant(&rates);
        let mut step = AfferentStep {
            t_start,
            dt: params.dt,
            ..Default::default()
        };
        let (m, phase) = clock.locate(step.t_mid());
        let new_cycle = m != current;
        current = m;
        let closes = clock.bottoms_passed(step.t_end()) > m;
        for (i, dec) in decs.iter_mut().enumerate() {
            let end_i = end.lane(i);
            let spikes = fields.as_mut().map_or(0, |f| f[i].step(end_i.theta));
            step.sides[idx] = SideSample {
                spikes,
                start: start.lane(i),
                end: end_i,
            };
            if new_cycle {
                dec.clear();
            }
            dec.accumulate(&step.sides[idx], &step, phase);
            if closes {
                let est = dec.finish();
                // Cycle 0 is partial (the run starts a quarter period after a bottom).
                if m >= first_averaged {
                    on_cycle(i, &est, dec);
                }
            }
        }
        if closes && m >= i64::from(window.cycles) {
            return Ok(());
        }
    }
}

fn neutral_gains() -> CampaniformGains {
    CampaniformGains {
        lateral_per_spike: 1.0,
        yaw_per_spike_positive: 1.0,
        yaw_per_spike_negative: 1.0,
        yaw_phase_split: 1.5 * std::f64::consts::PI,
        early_burst_sign: 1.0,
    }
}

/// Peak tensile strain per rad/s of one in-plane component (probe at 1 rad/s).
pub(crate) fn peak_tension_per_rate(
    params: &HaltereParams,
    field: &CampaniformParams,
    side: Side,
    omega: HaltereRates,
    window: &AveragingWindow,
) -> Result<f64, FieldError> {
    let mut h = Haltere::new(*params)?;
    let f = CampaniformField::new(field, side)?;
    let rates = [FrameRates {
        omega,
        ..Default::default()
    }; 3];
    let steps = (f64::from(window.cycles) * params.period() / params.dt).ceil() as u64;
    let settle = steps / 2;
    let mut peak: f64 = 0.0;
    for k in 0..steps {
        let x = h.step(&rates);
        if k >= settle {
            peak = peak.max(f.strain(x.theta));
        }
    }
    Ok(peak / omega.norm())
}

/// Calibrate the campaniform decoder (see the module docs).
pub fn calibrate_campaniform(
    params: &HaltereParams,
    field: &CampaniformParams,
    spec: &CalibrationSpec,
) -> Result<CampaniformCalibration, FieldError> {
    spec.validate()?;
    field.validate()?;
    let w = &spec.window;
    let mut sides = [neutral_gains(); 2];
    for side in [Side::Right, Side::Left] {
        let e1 = HaltereRates::new(1.0, 0.0, 0.0);
        let e3 = HaltereRates::new(0.0, 0.0, 1.0);
        // Saturation rates of each component (both yaw signs share the smaller).
        let sat3 = field.threshold_max / peak_tension_per_rate(params, field, side, e3, w)?;
        let sat1 = field.threshold_max
            / peak_tension_per_rate(params, field, side, e1, w)?
                .max(peak_tension_per_rate(params, field, side, -e1, w)?);
        let (mut lat_num, mut lat_den) = (0.0, 0.0);
        let mut yaw = [(0.0, 0.0); 2]; // (Σ c S, Σ S²) for + and −
        let mut centroid = [(0.0, 0u32); 2]; // (Σ φ̄, n) for + and −
        for &frac in &spec.saturation_fractions {
            for sign in [1.0, -1.0] {
                let c3 = sign * frac * sat3;
                let mut dec = CampaniformSideDecoder::new(neutral_gains());
                drive_side(params, Some(field), side, e3 * c3, w, &mut dec, |e, _| {
                    let d = e.raw[0] - e.raw[1];
                    lat_num += c3 * d;
                    lat_den += d * d;
                })?;
                let c1 = sign * frac * sat1;
                let j = usize::from(sign < 0.0);
                let mut dec = CampaniformSideDecoder::new(neutral_gains());
                drive_side(params, Some(field), side, e1 * c1, w, &mut dec, |e, d| {
                    let s = e.raw[0] + e.raw[1] - (e.raw[0] - e.raw[1]).abs();
                    yaw[j].0 += c1.abs() * s;
                    yaw[j].1 += s * s;
                    if let Some(phi) = d.last_centroid() {
                        centroid[j].0 += phi;
                        centroid[j].1 += 1;
                    }
                })?;
            }
        }
        let ratio = |num: f64, den: f64, what: &'static str| {
            if den > 0.0 {
                Ok(num / den)
            } else {
                Err(FieldError::new(
                    what,
                    "calibration produced no spikes: the field is too coarse for the calibration rates",
                ))
            }
        };
        let mean = |(s, n): (f64, u32), what: &'static str| {
            if n > 0 {
                Ok(s / f64::from(n))
            } else {
                Err(FieldError::new(
                    what,
                    "calibration saw no downstroke burst under pure yaw",
                ))
            }
        };
        let phi_pos = mean(centroid[0], "yaw_phase_split")?;
        let phi_neg = mean(centroid[1], "yaw_phase_split")?;
        sides[haltere_sensing::integrator::side_index(side)] = CampaniformGains {
            lateral_per_spike: ratio(lat_num, lat_den, "lateral_per_spike")?,
            yaw_per_spike_positive: ratio(yaw[0].0, yaw[0].1, "yaw_per_spike_positive")?,
            yaw_per_spike_negative: ratio(yaw[1].0, yaw[1].1, "yaw_per_spike_negative")?,
            yaw_phase_split: 0.5 * (phi_pos + phi_neg),
            early_burst_sign: if phi_pos < phi_neg { 1.0 } else { -1.0 },
        };
    }
    Ok(CampaniformCalibration {
        stroke: params.stroke,
        sensilla: field.count,
        sides,
    })
}

/// Calibrate the mid-stroke reference (Ch. 3: linear model at unit rate).
pub fn calibrate_midstroke(
    params: &HaltereParams,
    spec: &CalibrationSpec,
) -> Result<MidstrokeCalibration, FieldError> {
    MidstrokeCalibration::from_linear_model(params, &spec.window)
}

/// Calibrate the demodulation reference on the linear model (3-13).
pub fn calibrate_demod(
    params: &HaltereParams,
    spec: &CalibrationSpec,
) -> Result<DemodCalibration, FieldError> {
    let linear = HaltereParams {
        model: Model::Linear,
        ..*params
    };
    let neutral = DemodCalibration {
        stroke: params.stroke,
        omega3_at_wh: [1.0, 0.0],
        omega1_at_2wh: [1.0, 0.0],
    };
    let mean = |omega: HaltereRates, h: usize| -> Result<[f64; 2], FieldError> {
        let mut tap = ProjectionTap {
            inner: DemodSideDecoder::new(&linear, neutral),
            h,
            seen: Vec::new(),
        };
        drive_side(
            &linear,
            None,
            Side::Right,
            omega,
            &spec.window,
            &mut tap,
            |_, _| {},
        )?;
        // The tap saw every cycle; average the last `averaged_cycles` of them.
        let n = spec.window.averaged_cycles as usize;
        let last = &tap.seen[tap.seen.len().saturating_sub(n)..];
        let k = 1.0 / last.len().max(1) as f64;
        Ok(last
            .iter()
            .fold([0.0; 2], |a, z| [a[0] + k * z[0], a[1] + k * z[1]]))
    };
    let c1 = mean(HaltereRates::new(0.0, 0.0, 1.0), 1)?;
    let c2 = mean(HaltereRates::new(1.0, 0.0, 0.0), 2)?;
    Ok(DemodCalibration {
        stroke: params.stroke,
        omega3_at_wh: c1,
        omega1_at_2wh: c2,
    })
}

/// Wraps a demodulator to record its complex projection at each cycle end.
struct ProjectionTap {
    inner: DemodSideDecoder,
    h: usize,
    seen: Vec<[f64; 2]>,
}

impl SideDecoder for ProjectionTap {
    fn accumulate(&mut self, s: &SideSample, step: &AfferentStep, phase: f64) {
        self.inner.accumulate(s, step, phase);
    }
    fn finish(&mut self) -> SideEstimate {
        let (z1, z2) = self.inner.projections();
        self.seen.push(if self.h == 1 { z1 } else { z2 });
        self.inner.finish()
    }
    fn clear(&mut self) {
        self.inner.clear();
    }
}

/// Calibrate the decoder `kind` for this haltere and field.
pub fn calibrate(
    kind: DecoderKind,
    params: &HaltereParams,
    field: &CampaniformParams,
    spec: &CalibrationSpec,
) -> Result<Calibration, FieldError> {
    Ok(match kind {
        DecoderKind::Campaniform => {
            Calibration::Campaniform(calibrate_campaniform(params, field, spec)?)
        }
        DecoderKind::Midstroke => Calibration::Midstroke(calibrate_midstroke(params, spec)?),
        DecoderKind::Demod => Calibration::Demod(calibrate_demod(params, spec)?),
        DecoderKind::Calibrated => Calibration::Calibrated(calibrate_calibrated(
            params,
            field,
            &spec.calibrated,
            &|| {},
        )?),
    })
}

/// A streaming bilateral decoder from its constants. `muscle_tau`: the
/// §5.3.3 time constant, s (`None`: one stroke period).
pub fn build_decoder(
    params: &HaltereParams,
    cal: &Calibration,
    muscle_tau: Option<f64>,
) -> Result<Box<dyn RateDecoder>, FieldError> {
    params.validate()?;
    let stroke = match cal {
        Calibration::Campaniform(c) => Some(c.stroke),
        Calibration::Demod(c) => Some(c.stroke),
        Calibration::Midstroke(_) => None,
        Calibration::Calibrated(c) => {
            c.tables().check_matches(params, None)?;
            None
        }
    };
    if let Some(s) = stroke {
        if s != params.stroke {
            return Err(FieldError::new(
                "stroke",
                format!(
                    "the calibration was found for the {} stroke but the haltere uses {} (ERRATA item 8: calibrate per stroke form)",
                    s.name(),
                    params.stroke.name()
                ),
            ));
        }
    }
    if let Some(tau) = muscle_tau {
        check_non_negative("muscle_tau", tau)?;
    }
    Ok(match cal {
        Calibration::Campaniform(c) => Box::new(Bilateral::new(
            "campaniform",
            params,
            c.sides.map(CampaniformSideDecoder::new),
            muscle_tau,
        )),
        Calibration::Midstroke(c) => Box::new(Bilateral::new(
            "midstroke",
            params,
            [
                MidstrokeSideDecoder::new(params, *c),
                MidstrokeSideDecoder::new(params, *c),
            ],
            muscle_tau,
        )),
        Calibration::Demod(c) => Box::new(Bilateral::new(
            "demod",
            params,
            [
                DemodSideDecoder::new(params, *c),
                DemodSideDecoder::new(params, *c),
            ],
            muscle_tau,
        )),
        Calibration::Calibrated(c) => Box::new(Bilateral::new(
            "calibrated",
            params,
            [
                CalibratedSideDecoder::new(*c, 0),
                CalibratedSideDecoder::new(*c, 1),
            ],
            muscle_tau,
        )),
    })
}
