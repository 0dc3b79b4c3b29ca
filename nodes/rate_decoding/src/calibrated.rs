//! The calibrated spike decoder: the same afferents as (4-6)/(4-7), a
//! calibrated inverse map instead of the printed combination.
//!
//! # Why
//! The printed (4-7), Ω1 = sgn ψ · k1 (R_up + R_down − |R_up − R_down|),
//! is exact only when one of the two in-plane components is zero. Under a
//! combined rate the ωh lobe of Ω3 and the 2ωh lobes of Ω1 add in one
//! half-stroke and cancel in the other, the smaller half-stroke count no
//! longer measures Ω1, and subtracting |D| removes the lateral part a second
//! time: yaw reads low by a large fraction of |Ω3|. Single-axis inputs, on
//! which (4-6)/(4-7) are calibrated, do not show it.
//!
//! # Input: what the afferents carry
//! Per side and per stroke cycle (bottom to bottom, [`crate::decoder`]), only
//! the per-step spike counts of the dF2 field and the cycle phase φ of each
//! step (no θ). With u = φ/π (upstroke) or φ/π − 1 (downstroke) ∈ [0, 1), the
//! normalised phase within the half-stroke, and n the spikes of a step, each
//! half-stroke h gives three moments
//!
//! ```text
//! R_h = Σ n,   A_h = Σ n·u,   B_h = Σ n·u²
//! ```
//!
//! and the cycle six features (k = `timing_scale`, see below):
//!
//! ```text
//! f = ( R_up, R_down,  k·A_up, k·A_down,  k·√(R_up·B_up − A_up²), k·√(R_down·B_down − A_down²) )
//! ```
//!
//! that is the burst sizes, the burst phases (R·centroid) and the burst
//! spreads (R·σ of the spike phases). All six vanish without spikes and grow
//! continuously with them. The counts are the responses of (4-6)/(4-7); the
//! phase is what §4.4.5 reads the yaw sign from; the spread is what is left
//! of the amplitude once a half-stroke saturates the field (all N sensilla
//! fire, but the faster the rise the closer together they fire). k =
//! `timing_weight` × steps per half-stroke, so a centroid shift of one
//! integration step in a burst of R spikes weighs as much as
//! `timing_weight`·R spikes of count.
//!
//! # Model: a per-haltere inverse map
//! Each side has a table F(Ω1, Ω2, Ω3) of the features on a regular grid of
//! its own-frame components ([`SideTable`]), found the way §5.3.3 calibrates:
//! the simulated haltere (3-12) with its field, driven alone in its own frame
//! at each grid node's constant rate ([`calibrate_calibrated`]). The grid
//! covers combined rates over the whole full-scale range, not one axis at a
//! time. Decoding a cycle inverts the map:
//!
//! ```text
//! (Ω̂1, Ω̂3) = argmin ‖F(Ω1, Ω2, Ω3) − f‖²,   F bilinear between the nodes of the (Ω1, Ω3) plane,
//!                                           linear in Ω2 between its planes
//! ```
//!
//! by a search for the nearest nodes and Gauss–Newton on the bilinear cells
//! around them, clamped to the grid (outside it the decoder saturates). Ω2,
//! the out-of-plane component, enters (3-12) only through second-order terms
//! (γ' + Ω2); it is not observable from one side, but the bilateral
//! combination knows it: the first pass decodes with Ω2 = 0, combines both
//! sides with (4-3)–(4-5), and each side is decoded again at its Ω2 of that
//! body estimate ([`SideDecoder::refine`]). Then the estimate is combined
//! once more by (4-3)–(4-5), unchanged from the printed decoder.
//!
//! # Range
//! The grid spans ±`range` × the largest per-side component of a body rate
//! inside the single-axis full scale ([`full_scale`]): |Ω1| ≤ FS_yaw,
//! |Ω3| ≤ sin α·FS_roll + cos α·FS_pitch, |Ω2| ≤ cos α·FS_roll + sin α·FS_pitch.
//! The full scale of an axis is the rate at which a single-axis input first
//! brings the peak tension to the top threshold θmax (first principles:
//! θmax / peak tension per rad/s, probed at 1 rad/s, the larger of both
//! signs).
//!
//! # Tables in memory
//! `Calibration` is `Copy`, so a table is held as `&'static`: each distinct
//! table is kept once per process ([`CalibratedCalibration::new`] interns it;
//! equal recomputations share one copy).

use crate::calibration::{drive_side, drive_side_lanes, peak_tension_per_rate};
use crate::decoder::{AfferentStep, SideDecoder, SideEstimate, SideSample, YawSign};
use haltere_frames::haltere::HaltereRates;
use haltere_frames::Side;
use haltere_frames::{check_non_negative, check_positive, FieldError};
use haltere_sensing::campaniform::{CampaniformParams, TensionPolarity};
use haltere_sensing::midstroke::AveragingWindow;
use haltere_sensing::{HaltereParams, StrokeForm};
use rayon::prelude::*;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::f64::consts::PI;
use std::sync::Mutex;

/// Number of features per cycle and side.
pub const FEATURES: usize = 6;
/// The features of one side in one cycle (see the module docs).
pub type Features = [f64; FEATURES];

/// Spike moments of one half-stroke: Σn, Σn·u, Σn·u².
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct HalfMoments {
    pub count: f64,
    pub first: f64,
    pub second: f64,
}

/// Spike moments of one cycle, `[upstroke, downstroke]`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct CycleMoments {
    pub halves: [HalfMoments; 2],
}

impl CycleMoments {
    /// Add `spikes` at cycle phase `phase` ∈ [0, 2π).
    #[inline]
    pub fn add(&mut self, spikes: u32, phase: f64) {
        if spikes == 0 {
            return;
        }
        let n = f64::from(spikes);
        let (h, u) = if phase < PI {
            (0, phase / PI)
        } else {
            (1, phase / PI - 1.0)
        };
        let m = &mut self.halves[h];
        m.count += n;
        m.first += n * u;
        m.second += n * u * u;
    }

    /// No spike in the cycle.
    pub fn is_empty(&self) -> bool {
        self.halves[0].count == 0.0 && self.halves[1].count == 0.0
    }

    /// The six features (module docs) with timing scale k.
    pub fn features(&self, timing_scale: f64) -> Features {
        let [a, b] = self.halves;
        let spread = |m: &HalfMoments| (m.count * m.second - m.first * m.first).max(0.0).sqrt();
        [
            a.count,
            b.count,
            timing_scale * a.first,
            timing_scale * b.first,
            timing_scale * spread(&a),
            timing_scale * spread(&b),
        ]
    }
}

/// A symmetric grid axis, rad/s: `nodes` values over ±`half_width`, denser
/// near zero by the stretch a (a = 0: evenly spaced):
///
/// ```text
/// x(s) = L · sinh(a s) / sinh(a),   s = −1 + 2i/(nodes − 1)
/// ```
///
/// Near zero the spikes change fastest with the rate (the first thresholds,
/// the burst phase), at full scale slowest.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridAxis {
    pub half_width: f64,
    pub nodes: usize,
    pub stretch: f64,
}

impl GridAxis {
    pub fn new(half_width: f64, nodes: usize, stretch: f64) -> Self {
        Self {
            half_width,
            nodes,
            stretch,
        }
    }
    /// Grid coordinate s ∈ [−1, 1] → rate.
    #[inline]
    fn map(&self, s: f64) -> f64 {
        if self.stretch > 0.0 {
            self.half_width * (self.stretch * s).sinh() / self.stretch.sinh()
        } else {
            self.half_width * s
        }
    }
    /// Rate → grid coordinate s (clamped to [−1, 1]).
    #[inline]
    fn unmap(&self, x: f64) -> f64 {
        if self.half_width <= 0.0 {
            return 0.0;
        }
        let s = if self.stretch > 0.0 {
            (x / self.half_width * self.stretch.sinh()).asinh() / self.stretch
        } else {
            x / self.half_width
        };
        s.clamp(-1.0, 1.0)
    }
    #[inline]
    fn ds(&self) -> f64 {
        2.0 / (self.nodes.max(2) - 1) as f64
    }
    /// Value of node i (0 for a single node).
    pub fn value(&self, i: usize) -> f64 {
        self.value_at(i as f64)
    }
    /// Value at the fractional node index i.
    pub fn value_at(&self, i: f64) -> f64 {
        if self.nodes < 2 {
            0.0
        } else {
            self.map(-1.0 + i * self.ds())
        }
    }
    /// The cell `[i, i+1]` holding x (clamped to the axis) and the fraction in it.
    pub fn locate(&self, x: f64) -> (usize, f64) {
        if self.nodes < 2 {
            return (0, 0.0);
        }
        let s = ((self.unmap(x) + 1.0) / self.ds()).clamp(0.0, (self.nodes - 1) as f64);
        let i = (s.floor() as usize).min(self.nodes - 2);
        (i, s - i as f64)
    }
    fn validate(&self, what: &'static str) -> Result<(), FieldError> {
        if !(self.half_width.is_finite() && self.half_width >= 0.0) {
            return Err(FieldError::new(what, "half_width must be finite and ≥ 0"));
        }
        if !(self.stretch.is_finite() && self.stretch >= 0.0) {
            return Err(FieldError::new(what, "stretch must be finite and ≥ 0"));
        }
        if self.nodes == 0 || (self.nodes == 1 && self.half_width != 0.0) {
            return Err(FieldError::new(
                what,
                "needs at least 2 nodes (1 only for a zero-width axis)",
            ));
        }
        Ok(())
    }
}

/// The calibrated map of one side: features at the nodes of its (Ω1, Ω2, Ω3)
/// grid, own haltere frame, rad/s.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SideTable {
    /// Vertical (yaw) in-plane component.
    pub omega1: GridAxis,
    /// Lateral in-plane component.
    pub omega3: GridAxis,
    /// Out-of-plane component.
    pub omega2: GridAxis,
    /// `features[(k·n1 + i)·n3 + j]` at (Ω1ᵢ, Ω2ₖ, Ω3ⱼ).
    pub features: Vec<Features>,
}

/// Result of inverting a side's map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inversion {
    pub omega1: f64,
    pub omega3: f64,
    /// ‖F − f‖² at the solution.
    pub residual: f64,
    /// Grid node nearest to the solution (i along Ω1, j along Ω3).
    pub node: (usize, usize),
}

/// Candidate nodes kept from the search.
const CANDIDATES: usize = 3;
/// Half-width, in nodes, of the search window of a refinement.
const REFINE_WINDOW: usize = 3;
const GAUSS_NEWTON_ITERATIONS: usize = 8;

#[inline]
fn dist2(a: &Features, b: &Features) -> f64 {
    let mut d = 0.0;
    for k in 0..FEATURES {
        let x = a[k] - b[k];
        d += x * x;
    }
    d
}

/// ‖a − b‖², or any value ≥ `limit` as soon as the partial sum reaches it.
#[inline]
fn dist2_below(a: &Features, b: &Features, limit: f64) -> f64 {
    let mut d = 0.0;
    for k in 0..FEATURES {
        let x = a[k] - b[k];
        d += x * x;
        if d >= limit {
            return d;
        }
    }
    d
}

impl SideTable {
    fn validate(&self) -> Result<(), FieldError> {
        self.omega1.validate("omega1")?;
        self.omega3.validate("omega3")?;
        self.omega2.validate("omega2")?;
        if self.omega1.nodes < 2 || self.omega3.nodes < 2 {
            return Err(FieldError::new(
                "omega1",
                "the (Ω1, Ω3) plane needs at least 2 × 2 nodes",
            ));
        }
        let n = self.omega1.nodes * self.omega3.nodes * self.omega2.nodes;
        if self.features.len() != n {
            return Err(FieldError::new(
                "features",
                format!("expected {n} nodes, got {}", self.features.len()),
            ));
        }
        if self.features.iter().flatten().any(|x| !x.is_finite()) {
            return Err(FieldError::new("features", "must be finite"));
        }
        Ok(())
    }

    #[inline]
    fn node(&self, k: usize, i: usize, j: usize) -> &Features {
        &self.features[(k * self.omega1.nodes + i) * self.omega3.nodes + j]
    }

    /// Features at node (i, j) of the plane Ω2 = value between planes k, k+1 at t.
    #[inline]
    fn at(&self, (k, t): (usize, f64), i: usize, j: usize) -> Features {
        let a = self.node(k, i, j);
        if t == 0.0 || self.omega2.nodes < 2 {
            return *a;
        }
        let b = self.node(k + 1, i, j);
        let mut f = [0.0; FEATURES];
        for m in 0..FEATURES {
            f[m] = a[m] + t * (b[m] - a[m]);
        }
        f
    }

    /// Invert the map for the features `f` at out-of-plane rate `omega2`;
    /// `near`: search only around this node (a refinement), else everywhere.
    pub fn invert(&self, f: &Features, omega2: f64, near: Option<(usize, usize)>) -> Inversion {
        let (n1, n3) = (self.omega1.nodes, self.omega3.nodes);
        let plane = self.omega2.locate(omega2);
        let (i_range, j_range) = match near {
            Some((i, j)) => (
                i.saturating_sub(REFINE_WINDOW)..(i + REFINE_WINDOW + 1).min(n1),
                j.saturating_sub(REFINE_WINDOW)..(j + REFINE_WINDOW + 1).min(n3),
            ),
            None => (0..n1, 0..n3),
        };
        // The nearest nodes.
        let mut best = [(f64::INFINITY, 0usize, 0usize); CANDIDATES];
        for i in i_range {
            for j in j_range.clone() {
                let d = if plane.1 == 0.0 || self.omega2.nodes < 2 {
                    // On a plane of the grid: no interpolation, and the
                    // partial sum of the first features already rules out
                    // most nodes.
                    dist2_below(self.node(plane.0, i, j), f, best[CANDIDATES - 1].0)
                } else {
                    dist2(&self.at(plane, i, j), f)
                };
                if d < best[CANDIDATES - 1].0 {
                    let mut p = CANDIDATES - 1;
                    while p > 0 && best[p - 1].0 > d {
                        best[p] = best[p - 1];
                        p -= 1;
                    }
                    best[p] = (d, i, j);
                }
            }
        }
        // Gauss–Newton on the bilinear cells around the candidates, each
        // cell once.
        let mut out = Inversion {
            omega1: self.omega1.value(best[0].1),
            omega3: self.omega3.value(best[0].2),
            residual: best[0].0,
            node: (best[0].1, best[0].2),
        };
        let mut cells: [(usize, usize); 4 * CANDIDATES] = [(usize::MAX, 0); 4 * CANDIDATES];
        let mut n_cells = 0;
        for &(d, ni, nj) in &best {
            if !d.is_finite() {
                continue;
            }
            for ci in ni.saturating_sub(1)..=ni.min(n1 - 2) {
                for cj in nj.saturating_sub(1)..=nj.min(n3 - 2) {
                    if !cells[..n_cells].contains(&(ci, cj)) {
                        cells[n_cells] = (ci, cj);
                        n_cells += 1;
                    }
                }
            }
        }
        for &(ci, cj) in &cells[..n_cells] {
            let c = [
                self.at(plane, ci, cj),
                self.at(plane, ci + 1, cj),
                self.at(plane, ci, cj + 1),
                self.at(plane, ci + 1, cj + 1),
            ];
            let (u, v, res) = bilinear_fit(&c, f);
            if res < out.residual {
                out = Inversion {
                    omega1: self.omega1.value_at(ci as f64 + u),
                    omega3: self.omega3.value_at(cj as f64 + v),
                    residual: res,
                    node: (ci + usize::from(u > 0.5), cj + usize::from(v > 0.5)),
                };
            }
        }
        out
    }
}

/// Least squares of the bilinear interpolant of the corners `c` (00, 10, 01,
/// 11) against `f` over (u, v) ∈ [0, 1]²: (u, v, residual).
fn bilinear_fit(c: &[Features; 4], f: &Features) -> (f64, f64, f64) {
    let (mut u, mut v) = (0.5, 0.5);
    let eval = |u: f64, v: f64| {
        let mut r = [0.0; FEATURES];
        let mut du = [0.0; FEATURES];
        let mut dv = [0.0; FEATURES];
        for k in 0..FEATURES {
            let val = c[0][k] * (1.0 - u) * (1.0 - v)
                + c[1][k] * u * (1.0 - v)
                + c[2][k] * (1.0 - u) * v
                + c[3][k] * u * v;
            r[k] = val - f[k];
            du[k] = (c[1][k] - c[0][k]) * (1.0 - v) + (c[3][k] - c[2][k]) * v;
            dv[k] = (c[2][k] - c[0][k]) * (1.0 - u) + (c[3][k] - c[1][k]) * u;
        }
        (r, du, dv)
    };
    for _ in 0..GAUSS_NEWTON_ITERATIONS {
        let (r, du, dv) = eval(u, v);
        let (mut a, mut b, mut d, mut gu, mut gv) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for k in 0..FEATURES {
            a += du[k] * du[k];
            b += du[k] * dv[k];
            d += dv[k] * dv[k];
            gu += du[k] * r[k];
            gv += dv[k] * r[k];
        }
        // Levenberg damping keeps flat directions (saturated features) finite.
        let lm = 1e-9 * (a + d) + 1e-12;
        let det = (a + lm) * (d + lm) - b * b;
        if det <= 0.0 {
            break;
        }
        let su = ((d + lm) * gu - b * gv) / det;
        let sv = ((a + lm) * gv - b * gu) / det;
        let (nu, nv) = ((u - su).clamp(0.0, 1.0), (v - sv).clamp(0.0, 1.0));
        let moved = (nu - u).abs() + (nv - v).abs();
        u = nu;
        v = nv;
        if moved < 1e-10 {
            break;
        }
    }
    let (r, _, _) = eval(u, v);
    (u, v, r.iter().map(|x| x * x).sum())
}

/// Everything the calibrated decoder needs, as computed and as stored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibratedTables {
    /// The haltere parameters the tables were computed for.
    pub haltere: HaltereParams,
    /// The field they were computed for (its deterministic part).
    pub sensilla: usize,
    pub threshold_min: f64,
    pub threshold_max: f64,
    pub polarity: TensionPolarity,
    /// Single-axis full scale `[roll, pitch, yaw]`, rad/s ([`full_scale`]).
    pub full_scale: [f64; 3],
    /// k of the timing features (module docs).
    pub timing_scale: f64,
    /// `[right, left]`.
    pub sides: [SideTable; 2],
}

impl CalibratedTables {
    pub fn validate(&self) -> Result<(), FieldError> {
        self.haltere.validate()?;
        check_non_negative("timing_scale", self.timing_scale)?;
        for s in &self.sides {
            s.validate()?;
        }
        Ok(())
    }

    /// Refuse a haltere or field other than the one the tables belong to
    /// (ERRATA item 8 and beyond: every one of these changes the spikes).
    pub fn check_matches(
        &self,
        params: &HaltereParams,
        field: Option<&CampaniformParams>,
    ) -> Result<(), FieldError> {
        let h = &self.haltere;
        let differs: Option<(&'static str, String, String)> = if h.stroke != params.stroke {
            Some((
                "stroke",
                h.stroke.name().into(),
                params.stroke.name().into(),
            ))
        } else {
            [
                ("beat_freq_hz", h.beat_freq_hz, params.beat_freq_hz),
                ("natural_freq_hz", h.natural_freq_hz, params.natural_freq_hz),
                ("damping_ratio", h.damping_ratio, params.damping_ratio),
                (
                    "stroke_amplitude",
                    h.stroke_amplitude,
                    params.stroke_amplitude,
                ),
                ("setback_alpha", h.setback_alpha, params.setback_alpha),
                ("dt", h.dt, params.dt),
            ]
            .into_iter()
            .find(|(_, a, b)| a != b)
            .map(|(n, a, b)| (n, a.to_string(), b.to_string()))
            .or_else(|| {
                (h.model != params.model)
                    .then(|| ("model", h.model.name().into(), params.model.name().into()))
            })
        };
        let differs = differs.or_else(|| {
            let f = field?;
            if f.count != self.sensilla {
                Some(("count", self.sensilla.to_string(), f.count.to_string()))
            } else if f.threshold_min != self.threshold_min {
                Some((
                    "threshold_min",
                    self.threshold_min.to_string(),
                    f.threshold_min.to_string(),
                ))
            } else if f.threshold_max != self.threshold_max {
                Some((
                    "threshold_max",
                    self.threshold_max.to_string(),
                    f.threshold_max.to_string(),
                ))
            } else if f.polarity != self.polarity {
                Some((
                    "polarity",
                    format!("{:?}", self.polarity),
                    format!("{:?}", f.polarity),
                ))
            } else {
                None
            }
        });
        match differs {
            None => Ok(()),
            Some((field, cal, now)) => Err(FieldError::new(
                field,
                format!(
                    "the calibrated decoder's tables were computed for {field} = {cal}, but it is {now}: recalibrate (haltere calibrate)"
                ),
            )),
        }
    }

    /// The stroke form the tables belong to.
    pub fn stroke(&self) -> StrokeForm {
        self.haltere.stroke
    }

    /// What the tables are, without their numbers (for reports).
    pub fn summary(&self) -> CalibratedSummary {
        let s = &self.sides[0];
        CalibratedSummary {
            decoder: "calibrated",
            haltere: self.haltere,
            sensilla: self.sensilla,
            threshold_min: self.threshold_min,
            threshold_max: self.threshold_max,
            full_scale: self.full_scale,
            grid_nodes: [s.omega1.nodes, s.omega2.nodes, s.omega3.nodes],
            grid_half_width: [
                s.omega1.half_width,
                s.omega2.half_width,
                s.omega3.half_width,
            ],
            timing_scale: self.timing_scale,
        }
    }
}

/// [`CalibratedTables::summary`]: the settings and the grid, not the table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CalibratedSummary {
    pub decoder: &'static str,
    pub haltere: HaltereParams,
    pub sensilla: usize,
    pub threshold_min: f64,
    pub threshold_max: f64,
    /// `[roll, pitch, yaw]`, rad/s.
    pub full_scale: [f64; 3],
    /// Nodes along (Ω1, Ω2, Ω3).
    pub grid_nodes: [usize; 3],
    /// Half-widths along (Ω1, Ω2, Ω3), rad/s.
    pub grid_half_width: [f64; 3],
    pub timing_scale: f64,
}

static INTERNED: Mutex<Vec<&'static CalibratedTables>> = Mutex::new(Vec::new());

/// The constants of the calibrated decoder: a handle on its tables (module
/// docs, "Tables in memory"). Serialises as the tables themselves.
#[derive(Clone, Copy)]
pub struct CalibratedCalibration(&'static CalibratedTables);

impl CalibratedCalibration {
    /// Validate and intern `tables`.
    pub fn new(tables: CalibratedTables) -> Result<Self, FieldError> {
        tables.validate()?;
        let mut v = INTERNED.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(t) = v.iter().find(|t| ***t == tables) {
            return Ok(Self(t));
        }
        let t: &'static CalibratedTables = Box::leak(Box::new(tables));
        v.push(t);
        Ok(Self(t))
    }
    pub fn tables(&self) -> &'static CalibratedTables {
        self.0
    }
}

impl PartialEq for CalibratedCalibration {
    fn eq(&self, other: &Self) -> bool {
        std::ptr::eq(self.0, other.0) || self.0 == other.0
    }
}

impl std::fmt::Debug for CalibratedCalibration {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let t = self.0;
        let s = &t.sides[0];
        f.debug_struct("CalibratedCalibration")
            .field("stroke", &t.haltere.stroke)
            .field("beat_freq_hz", &t.haltere.beat_freq_hz)
            .field("sensilla", &t.sensilla)
            .field("threshold_max", &t.threshold_max)
            .field("full_scale", &t.full_scale)
            .field("grid", &[s.omega1.nodes, s.omega2.nodes, s.omega3.nodes])
            .finish_non_exhaustive()
    }
}

impl Serialize for CalibratedCalibration {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.0.serialize(s)
    }
}

impl<'de> Deserialize<'de> for CalibratedCalibration {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let t = CalibratedTables::deserialize(d)?;
        Self::new(t).map_err(serde::de::Error::custom)
    }
}

/// How to calibrate the calibrated decoder.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CalibratedSpec {
    /// Grid nodes along Ω1 and Ω3 (the in-plane components).
    pub nodes: [usize; 2],
    /// Grid planes along Ω2 (the out-of-plane component).
    pub omega2_nodes: usize,
    /// Grid half-width as a multiple of the full-scale per-side maximum.
    pub range: f64,
    /// Stretch a of the in-plane axes ([`GridAxis`]; 0: even spacing).
    pub stretch: f64,
    /// Cycles run per node, and how many of the last ones are averaged.
    pub window: AveragingWindow,
    /// Weight of one step of burst phase against one spike of count (module docs).
    pub timing_weight: f64,
}

impl Default for CalibratedSpec {
    fn default() -> Self {
        Self {
            nodes: [41, 41],
            omega2_nodes: 5,
            range: 1.0,
            stretch: 2.0,
            window: AveragingWindow {
                cycles: 3,
                averaged_cycles: 3,
            },
            timing_weight: 0.02,
        }
    }
}

impl CalibratedSpec {
    pub fn validate(&self) -> Result<(), FieldError> {
        self.window.validate()?;
        if self.nodes.iter().any(|&n| n < 3) {
            return Err(FieldError::new("nodes", "needs at least 3 nodes per axis"));
        }
        if self.omega2_nodes == 0 {
            return Err(FieldError::new("omega2_nodes", "must be at least 1"));
        }
        check_positive("range", self.range)?;
        check_non_negative("stretch", self.stretch)?;
        check_non_negative("timing_weight", self.timing_weight)?;
        Ok(())
    }
}

/// Single-axis full scale `[roll, pitch, yaw]`, rad/s, of this haltere and
/// field: the rate at which the peak tension first reaches θmax. With a3, a1
/// the peak tension per rad/s of Ω3 and Ω1 (larger of both signs):
/// roll = θmax/(a3 sin α), pitch = θmax/(a3 cos α), yaw = θmax/a1.
pub fn full_scale(
    params: &HaltereParams,
    field: &CampaniformParams,
) -> Result<[f64; 3], FieldError> {
    let w = AveragingWindow::default();
    let e1 = HaltereRates::new(1.0, 0.0, 0.0);
    let e3 = HaltereRates::new(0.0, 0.0, 1.0);
    let peak =
        |o: HaltereRates| -> Result<f64, FieldError> {
            Ok(peak_tension_per_rate(params, field, Side::Right, o, &w)?
                .max(peak_tension_per_rate(params, field, Side::Right, -o, &w)?))
        };
    let (a1, a3) = (peak(e1)?, peak(e3)?);
    if !(a1 > 0.0 && a3 > 0.0) {
        return Err(FieldError::new(
            "threshold_max",
            "the probe saw no tension: cannot find the full scale",
        ));
    }
    let (s, c) = params.setback_alpha.sin_cos();
    let top = field.threshold_max;
    Ok([top / (a3 * s), top / (a3 * c), top / a1])
}

/// A side decoder that only records the features of each finished cycle.
struct FeatureTap {
    moments: CycleMoments,
    timing_scale: f64,
    last: Features,
}

impl SideDecoder for FeatureTap {
    fn accumulate(&mut self, s: &SideSample, _step: &AfferentStep, phase: f64) {
        self.moments.add(s.spikes, phase);
    }
    fn finish(&mut self) -> SideEstimate {
        self.last = self.moments.features(self.timing_scale);
        self.clear();
        SideEstimate {
            omega1: 0.0,
            omega3: 0.0,
            yaw_sign: YawSign::Unknown,
            raw: [0.0; 2],
        }
    }
    fn clear(&mut self) {
        self.moments = CycleMoments::default();
    }
}

/// Timing scale k = timing_weight × steps per half-stroke.
pub fn timing_scale(params: &HaltereParams, timing_weight: f64) -> f64 {
    timing_weight * 0.5 * params.period() / params.dt
}

/// Mean features of one side driven alone in its own frame at constant `omega`.
pub fn side_features(
    params: &HaltereParams,
    field: &CampaniformParams,
    side: Side,
    omega: HaltereRates,
    window: &AveragingWindow,
    timing_scale: f64,
) -> Result<Features, FieldError> {
    let mut tap = FeatureTap {
        moments: CycleMoments::default(),
        timing_scale,
        last: [0.0; FEATURES],
    };
    let mut sum = [0.0; FEATURES];
    let mut n = 0u32;
    drive_side(
        params,
        Some(field),
        side,
        omega,
        window,
        &mut tap,
        |_, d| {
            for (s, x) in sum.iter_mut().zip(d.last) {
                *s += x;
            }
            n += 1;
        },
    )?;
    let k = 1.0 / f64::from(n.max(1));
    Ok(sum.map(|s| s * k))
}

/// [`side_features`] of `N` rates at once, in SIMD lanes
/// ([`drive_side_lanes`]); bit-for-bit [`side_features`] of each.
pub fn side_features_lanes<const N: usize>(
    params: &HaltereParams,
    field: &CampaniformParams,
    side: Side,
    omegas: &[HaltereRates; N],
    window: &AveragingWindow,
    timing_scale: f64,
) -> Result<[Features; N], FieldError> {
    let mut taps = [(); N].map(|_| FeatureTap {
        moments: CycleMoments::default(),
        timing_scale,
        last: [0.0; FEATURES],
    });
    let mut sum = [[0.0; FEATURES]; N];
    let mut n = [0u32; N];
    drive_side_lanes(
        params,
        Some(field),
        side,
        omegas,
        window,
        &mut taps,
        |i, _, d| {
            for (s, x) in sum[i].iter_mut().zip(d.last) {
                *s += x;
            }
            n[i] += 1;
        },
    )?;
    Ok(std::array::from_fn(|i| {
        let k = 1.0 / f64::from(n[i].max(1));
        sum[i].map(|s| s * k)
    }))
}

/// [`side_features`] of every rate of `omegas`: 8 lanes at a time, a rest
/// of 2 to 4 in 4 lanes, a single one scalar (all scalar under
/// `haltere_sensing::batch::set_scalar_reference`).
fn side_features_batch(
    params: &HaltereParams,
    field: &CampaniformParams,
    side: Side,
    omegas: &[HaltereRates],
    window: &AveragingWindow,
    timing_scale: f64,
) -> Result<Vec<Features>, FieldError> {
    fn padded<const N: usize>(chunk: &[HaltereRates]) -> [HaltereRates; N] {
        std::array::from_fn(|i| chunk.get(i).copied().unwrap_or_else(HaltereRates::zeros))
    }
    let mut out = Vec::with_capacity(omegas.len());
    let lanes = if haltere_sensing::batch::scalar_reference() {
        1
    } else {
        8
    };
    for chunk in omegas.chunks(lanes) {
        let k = chunk.len();
        if k == 1 {
            out.push(side_features(
                params,
                field,
                side,
                chunk[0],
                window,
                timing_scale,
            )?);
        } else if k <= 4 {
            let f = side_features_lanes::<4>(
                params,
                field,
                side,
                &padded(chunk),
                window,
                timing_scale,
            )?;
            out.extend_from_slice(&f[..k]);
        } else {
            let f = side_features_lanes::<8>(
                params,
                field,
                side,
                &padded(chunk),
                window,
                timing_scale,
            )?;
            out.extend_from_slice(&f[..k]);
        }
    }
    Ok(out)
}

/// Calibrate the calibrated decoder (module docs): each side alone, in its
/// own frame, at every node of its grid. Deterministic; runs the nodes in
/// parallel (rayon) and reports each finished (Ω1, Ω3) plane to `progress`.
pub fn calibrate_calibrated(
    params: &HaltereParams,
    field: &CampaniformParams,
    spec: &CalibratedSpec,
    progress: &(dyn Fn() + Sync),
) -> Result<CalibratedCalibration, FieldError> {
    spec.validate()?;
    params.validate()?;
    field.validate()?;
    // Calibrated on the nominal, even threshold grid: threshold noise is what
    // the decoder meets in use, not what it is built from.
    let field = &CampaniformParams {
        stochastic: None,
        ..*field
    };
    let fs = full_scale(params, field)?;
    let (s, c) = params.setback_alpha.sin_cos();
    let r = spec.range;
    let axes = [
        GridAxis::new(r * fs[2], spec.nodes[0], spec.stretch),
        GridAxis::new(r * (s * fs[0] + c * fs[1]), spec.nodes[1], spec.stretch),
        if spec.omega2_nodes > 1 {
            GridAxis::new(r * (c * fs[0] + s * fs[1]), spec.omega2_nodes, 0.0)
        } else {
            GridAxis::new(0.0, 1, 0.0)
        },
    ];
    let k = timing_scale(params, spec.timing_weight);
    let mut sides = Vec::with_capacity(2);
    for side in [Side::Right, Side::Left] {
        let [a1, a3, a2] = axes;
        let planes: Vec<Vec<Features>> = (0..a2.nodes * a1.nodes)
            .into_par_iter()
            .map(|row| {
                let (kk, i) = (row / a1.nodes, row % a1.nodes);
                // The row's nodes in SIMD lanes: the values of `side_features`.
                let omegas: Vec<HaltereRates> = (0..a3.nodes)
                    .map(|j| HaltereRates::new(a1.value(i), a2.value(kk), a3.value(j)))
                    .collect();
                let out = side_features_batch(params, field, side, &omegas, &spec.window, k);
                progress();
                out
            })
            .collect::<Result<_, _>>()?;
        sides.push(SideTable {
            omega1: a1,
            omega3: a3,
            omega2: a2,
            features: planes.into_iter().flatten().collect(),
        });
    }
    let [right, left]: [SideTable; 2] = sides.try_into().expect("two sides");
    CalibratedCalibration::new(CalibratedTables {
        haltere: *params,
        sensilla: field.count,
        threshold_min: field.threshold_min,
        threshold_max: field.threshold_max,
        polarity: field.polarity,
        full_scale: fs,
        timing_scale: k,
        sides: [right, left],
    })
}

/// Number of `progress` calls of [`calibrate_calibrated`].
pub fn calibration_work(spec: &CalibratedSpec) -> u64 {
    2 * (spec.nodes[0] * spec.omega2_nodes) as u64
}

/// One side of the calibrated decoder.
#[derive(Debug, Clone)]
pub struct CalibratedSideDecoder {
    tables: &'static CalibratedTables,
    side: usize,
    moments: CycleMoments,
    /// Features and solution node of the last finished cycle.
    last: Option<(Features, (usize, usize))>,
}

impl CalibratedSideDecoder {
    /// `side`: 0 right, 1 left.
    pub fn new(cal: CalibratedCalibration, side: usize) -> Self {
        Self {
            tables: cal.0,
            side,
            moments: CycleMoments::default(),
            last: None,
        }
    }

    fn estimate(&self, f: &Features, inv: &Inversion) -> SideEstimate {
        SideEstimate {
            omega1: inv.omega1,
            omega3: inv.omega3,
            yaw_sign: YawSign::of(inv.omega1),
            raw: [f[0], f[1]],
        }
    }
}

impl SideDecoder for CalibratedSideDecoder {
    #[inline]
    fn accumulate(&mut self, s: &SideSample, _step: &AfferentStep, phase: f64) {
        self.moments.add(s.spikes, phase);
    }

    fn finish(&mut self) -> SideEstimate {
        let empty = self.moments.is_empty();
        let f = self.moments.features(self.tables.timing_scale);
        self.clear();
        if empty {
            // Below the first threshold on both half-strokes: the dead zone.
            self.last = None;
            return SideEstimate {
                omega1: 0.0,
                omega3: 0.0,
                yaw_sign: YawSign::Unknown,
                raw: [0.0; 2],
            };
        }
        let inv = self.tables.sides[self.side].invert(&f, 0.0, None);
        self.last = Some((f, inv.node));
        self.estimate(&f, &inv)
    }

    fn refine(&mut self, omega2: f64) -> Option<SideEstimate> {
        let (f, node) = self.last?;
        let inv = self.tables.sides[self.side].invert(&f, omega2, Some(node));
        self.last = Some((f, inv.node));
        Some(self.estimate(&f, &inv))
    }

    fn clear(&mut self) {
        self.moments = CycleMoments::default();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_axis_maps_nodes_and_back() {
        for stretch in [0.0, 2.0] {
            let a = GridAxis::new(5.0, 41, stretch);
            assert_eq!(a.value(0), -5.0);
            assert!((a.value(40) - 5.0).abs() < 1e-12);
            assert!(a.value(20).abs() < 1e-12);
            for i in 0..40 {
                assert!(a.value(i + 1) > a.value(i));
                let x = a.value_at(i as f64 + 0.3);
                let (c, t) = a.locate(x);
                assert_eq!(c, i);
                assert!((t - 0.3).abs() < 1e-9, "{stretch} {i} {t}");
            }
            // Clamped outside.
            assert_eq!(a.locate(9.0), (39, 1.0));
            assert_eq!(a.locate(-9.0), (0, 0.0));
        }
        // The stretch puts nodes closer near zero than at the ends.
        let a = GridAxis::new(5.0, 41, 2.0);
        assert!(a.value(21) - a.value(20) < 0.5 * (a.value(40) - a.value(39)));
    }

    #[test]
    fn moments_give_count_phase_and_spread() {
        let mut m = CycleMoments::default();
        // 3 spikes at u = 0.25 and 1 at u = 0.75 of the upstroke; none down.
        m.add(3, 0.25 * PI);
        m.add(1, 0.75 * PI);
        m.add(0, 1.5 * PI);
        let f = m.features(2.0);
        assert_eq!(f[0], 4.0);
        assert_eq!(f[1], 0.0);
        assert!((f[2] - 2.0 * 1.5).abs() < 1e-12); // k Σ n u
                                                   // k √(R Σ n u² − (Σ n u)²) = 2 √(4·0.75 − 2.25) = 2 √0.75
        assert!((f[4] - 2.0 * 0.75f64.sqrt()).abs() < 1e-12);
        assert_eq!([f[3], f[5]], [0.0, 0.0]);
    }

    /// A table whose features are affine in (Ω1, Ω2, Ω3): the bilinear
    /// interpolant is exact, so the inversion must return the input.
    #[test]
    fn inversion_of_an_affine_map_is_exact() {
        let axis = |n| GridAxis::new(4.0, n, 0.0);
        let (a1, a3, a2) = (axis(9), axis(11), GridAxis::new(2.0, 3, 0.0));
        let f = |o1: f64, o2: f64, o3: f64| -> Features {
            [
                3.0 * o1 + o3 + 20.0,
                -o1 + 2.0 * o3 + 20.0,
                o1 - o3 + 0.5 * o2,
                0.5 * o1,
                o3,
                0.0,
            ]
        };
        let mut features = Vec::new();
        for k in 0..a2.nodes {
            for i in 0..a1.nodes {
                for j in 0..a3.nodes {
                    features.push(f(a1.value(i), a2.value(k), a3.value(j)));
                }
            }
        }
        let t = SideTable {
            omega1: a1,
            omega3: a3,
            omega2: a2,
            features,
        };
        t.validate().unwrap();
        for (o1, o2, o3) in [(0.3, 0.0, -1.7), (-3.9, 1.3, 2.2), (1.05, -0.4, 0.0)] {
            let inv = t.invert(&f(o1, o2, o3), o2, None);
            assert!((inv.omega1 - o1).abs() < 1e-9, "{inv:?}");
            assert!((inv.omega3 - o3).abs() < 1e-9, "{inv:?}");
            assert!(inv.residual < 1e-15);
            // A refinement around the solution node agrees.
            let again = t.invert(&f(o1, o2, o3), o2, Some(inv.node));
            assert!((again.omega1 - o1).abs() < 1e-9 && (again.omega3 - o3).abs() < 1e-9);
        }
        // Beyond the grid the decoder saturates at its edge.
        let inv = t.invert(&f(9.0, 0.0, 0.0), 0.0, None);
        assert!((inv.omega1 - 4.0).abs() < 1e-9, "{inv:?}");
    }
}
