//! The dorsal basal campaniform field dF2 of one haltere, dissertation §4.2.2.
//!
//! # Model
//! N binary sensilla (default 110, Gnatzy's count for dF2). Sensillum `i` has a
//! deflection threshold τᵢ; by default the thresholds are spread evenly over
//! the range `(threshold_min, threshold_max]` = (0, 0.001] rad:
//!
//! ```text
//! τᵢ = θmin + (i + 1)·Δ,   Δ = (θmax − θmin)/N,   i = 0 … N − 1
//! ```
//!
//! so the lowest sensillum sits one spacing Δ above zero strain (none responds
//! to an unstrained haltere) and the highest at θmax. Δ is the quantum of the
//! field: 0.001/110 = 9.09 µrad by default.
//!
//! A sensillum responds only to tension, and only while tension increases
//! ([34] in §4.2.2): it fires one unit impulse each time the tensile strain `s`
//! crosses τᵢ upward, and re-arms once `s` falls back below τᵢ. Relaxing
//! through the threshold does not fire, and compression (s < 0) does nothing.
//! Over one integration step with strain `s₀ → s₁` the field therefore emits
//!
//! ```text
//! spikes = #{ i : s₀ < τᵢ ≤ s₁ }      (zero when s₁ ≤ s₀)
//! ```
//!
//! which for a fixed threshold set is exactly the arm/fire/re-arm state machine
//! (a sensillum is armed iff s < τᵢ). The output is a spike count per
//! integration step (§4.2.3).
//!
//! # Strain and the left/right mirror convention
//! Eq. (3-12) is integrated unchanged on both halteres, each in its own frame,
//! so +θ is an anterior bend on the right haltere and a posterior bend on the
//! left (ERRATA, "Frames"; `haltere_frames::haltere`). The sensilla need
//! mirror-symmetric strain, so the encoder first applies
//! [`mirrored_deflection`] (left θ negated) and then the polarity:
//!
//! ```text
//! s = p · mirrored_deflection(side, θ),   p = +1 (TensionPolarity::Positive) or −1
//! ```
//!
//! The default p = +1 follows §4.2.2 literally ("compressive loading associated
//! with negative haltere displacement had no impact"): positive θ of the right
//! haltere, in the sign of (3-12), is tension. With the frames of ERRATA that is
//! an anterior bend; Pringle's morphology (§4.2.2, §4.4.2) would put tension in
//! posterior bending, which is p = −1. §4.4.2 notes the result is qualitatively
//! the same either way; the decoders are calibrated for whichever is chosen.
//!
//! # Stochastic thresholds
//! Optionally the thresholds carry noise from a seeded ChaCha8 generator (one
//! stream per side): Gaussian or uniform jitter about the even grid, either
//! drawn once (fixed-pattern heterogeneity between sensilla) or re-drawn each
//! time a sensillum re-arms (trial-to-trial variability, a temporal noise).
//! Thresholds are clamped at 0 so that no sensillum responds to compression.

use haltere_frames::haltere::mirrored_deflection;
use haltere_frames::{check_finite, check_non_negative, FieldError, Side};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal, Uniform};
use serde::{Deserialize, Serialize};

/// Which sign of the mirrored deflection is tension (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum TensionPolarity {
    /// s = +mirrored θ (§4.2.2: negative displacement is compression).
    #[default]
    Positive,
    /// s = −mirrored θ (Pringle: tension in the opposite bend).
    Negative,
}

impl TensionPolarity {
    pub fn sign(self) -> f64 {
        match self {
            TensionPolarity::Positive => 1.0,
            TensionPolarity::Negative => -1.0,
        }
    }
}

/// Distribution of the threshold noise added to the even grid, rad.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub enum ThresholdNoise {
    /// τᵢ = grid + N(0, σ²), σ = `std_dev` rad.
    Gaussian { std_dev: f64 },
    /// τᵢ = grid + U(−w, w), w = `half_width` rad.
    Uniform { half_width: f64 },
}

/// When stochastic thresholds are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Redraw {
    /// Once, when the field is built: fixed-pattern variation, no temporal noise.
    #[default]
    Never,
    /// Each time a sensillum re-arms: trial-to-trial (temporal) noise.
    OnRearm,
}

/// Stochastic threshold variant: a distribution, its parameters and a seed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StochasticThresholds {
    pub noise: ThresholdNoise,
    #[serde(default)]
    pub redraw: Redraw,
    /// Seed of the ChaCha8 generator; the right side uses stream 0, the left stream 1.
    pub seed: u64,
}

/// Parameters of one campaniform field (both halteres share them).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CampaniformParams {
    /// Number of sensilla N. §4.2.2: 110.
    pub count: usize,
    /// Lower end θmin of the threshold range, rad (no sensillum sits at it). §4.2.2: 0.
    pub threshold_min: f64,
    /// Upper end θmax of the threshold range, rad (the top sensillum). §4.2.2: 0.001.
    pub threshold_max: f64,
    /// Which sign of the mirrored deflection is tension.
    pub polarity: TensionPolarity,
    /// `None`: the deterministic even grid of §4.2.2.
    pub stochastic: Option<StochasticThresholds>,
}

impl Default for CampaniformParams {
    fn default() -> Self {
        Self {
            count: 110,
            threshold_min: 0.0,
            threshold_max: 0.001,
            polarity: TensionPolarity::Positive,
            stochastic: None,
        }
    }
}

impl CampaniformParams {
    /// Threshold spacing Δ = (θmax − θmin)/N, rad: the deflection quantum.
    pub fn spacing(&self) -> f64 {
        (self.threshold_max - self.threshold_min) / self.count as f64
    }

    /// The even grid τᵢ = θmin + (i + 1)Δ, rad.
    pub fn grid(&self) -> Vec<f64> {
        let d = self.spacing();
        (0..self.count)
            .map(|i| self.threshold_min + (i + 1) as f64 * d)
            .collect()
    }

    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), FieldError> {
        if self.count == 0 {
            return Err(FieldError::new(
                "count",
                "the campaniform field needs at least one sensillum, got 0",
            ));
        }
        if !self.threshold_min.is_finite() || self.threshold_min < 0.0 {
            return Err(FieldError::new(
                "threshold_min",
                format!(
                    "must be finite and ≥ 0 rad (sensilla respond to tension only), got {}",
                    self.threshold_min
                ),
            ));
        }
        check_finite("threshold_max", self.threshold_max)?;
        if self.threshold_max <= self.threshold_min {
            return Err(FieldError::new(
                "threshold_max",
                format!(
                    "the threshold range is inverted or empty: threshold_max ({}) must exceed threshold_min ({})",
                    self.threshold_max, self.threshold_min
                ),
            ));
        }
        if let Some(s) = &self.stochastic {
            let (field, v) = match s.noise {
                ThresholdNoise::Gaussian { std_dev } => ("stochastic.noise.std_dev", std_dev),
                ThresholdNoise::Uniform { half_width } => {
                    ("stochastic.noise.half_width", half_width)
                }
            };
            check_non_negative(field, v)?;
        }
        Ok(())
    }

    /// Returns `self` if valid.
    pub fn validated(self) -> Result<Self, FieldError> {
        self.validate().map(|()| self)
    }
}

/// A seeded threshold-noise source.
#[derive(Debug, Clone)]
struct NoiseSource {
    rng: ChaCha8Rng,
    noise: ThresholdNoise,
}

impl NoiseSource {
    fn new(s: &StochasticThresholds, side: Side) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(s.seed);
        rng.set_stream(match side {
            Side::Right => 0,
            Side::Left => 1,
        });
        Self {
            rng,
            noise: s.noise,
        }
    }

    /// A threshold drawn about `nominal`, clamped at 0 (tension only).
    fn draw(&mut self, nominal: f64) -> f64 {
        let e = match self.noise {
            ThresholdNoise::Gaussian { std_dev } if std_dev > 0.0 => Normal::new(0.0, std_dev)
                .map(|d| d.sample(&mut self.rng))
                .unwrap_or(0.0),
            ThresholdNoise::Uniform { half_width } if half_width > 0.0 => {
                Uniform::new_inclusive(-half_width, half_width)
                    .map(|d| d.sample(&mut self.rng))
                    .unwrap_or(0.0)
            }
            _ => 0.0,
        };
        (nominal + e).max(0.0)
    }
}

#[derive(Debug, Clone)]
enum Encoder {
    /// Even grid: the count of thresholds ≤ s is ⌊(s − θmin)/Δ⌋ clamped to
    /// [0, N], O(1) per step.
    Even { min: f64, inv_spacing: f64 },
    /// Fixed, sorted thresholds: binary search, O(log N) per step.
    Sorted,
    /// Re-drawn on re-arming: per-sensillum state, O(N) per step.
    Redraw {
        nominal: Vec<f64>,
        /// The threshold a sensillum fired at, while it waits to re-arm.
        fired_at: Vec<Option<f64>>,
        source: Box<NoiseSource>,
    },
}

/// The campaniform field of one haltere (§4.2.2). See the module docs.
#[derive(Debug, Clone)]
pub struct CampaniformField {
    params: CampaniformParams,
    side: Side,
    /// Current thresholds, rad (sorted unless [`Redraw::OnRearm`]).
    thresholds: Vec<f64>,
    encoder: Encoder,
    /// p · (±1 of the mirror): s = sign · θ.
    sign: f64,
    /// Strain at the end of the previous step, rad.
    prev: f64,
    /// Number of thresholds ≤ `prev` (fixed threshold sets).
    prev_level: u32,
}

impl CampaniformField {
    /// A field for `side`, at rest (zero strain).
    pub fn new(params: &CampaniformParams, side: Side) -> Result<Self, FieldError> {
        params.validate()?;
        let grid = params.grid();
        let (thresholds, encoder) = match &params.stochastic {
            None => (
                grid,
                Encoder::Even {
                    min: params.threshold_min,
                    inv_spacing: 1.0 / params.spacing(),
                },
            ),
            Some(s) => {
                let mut source = NoiseSource::new(s, side);
                let mut th: Vec<f64> = grid.iter().map(|&g| source.draw(g)).collect();
                match s.redraw {
                    Redraw::Never => {
                        th.sort_by(f64::total_cmp);
                        (th, Encoder::Sorted)
                    }
                    Redraw::OnRearm => (
                        th,
                        Encoder::Redraw {
                            nominal: grid,
                            fired_at: vec![None; params.count],
                            source: Box::new(source),
                        },
                    ),
                }
            }
        };
        Ok(Self {
            params: *params,
            side,
            thresholds,
            encoder,
            sign: params.polarity.sign() * mirrored_deflection(side, 1.0),
            prev: 0.0,
            prev_level: 0,
        })
    }

    pub fn params(&self) -> &CampaniformParams {
        &self.params
    }
    pub fn side(&self) -> Side {
        self.side
    }
    /// Current thresholds, rad.
    pub fn thresholds(&self) -> &[f64] {
        &self.thresholds
    }

    /// Tensile strain s = p · mirrored_deflection(side, θ) for this field's
    /// haltere, θ in its own frame (rad).
    #[inline]
    pub fn strain(&self, theta: f64) -> f64 {
        self.sign * theta
    }

    /// Number of thresholds ≤ s (fixed threshold sets only).
    #[inline]
    fn level(&self, s: f64) -> usize {
        match &self.encoder {
            Encoder::Even { min, inv_spacing } => {
                ((s - min) * inv_spacing).clamp(0.0, self.params.count as f64) as usize
            }
            _ => self.thresholds.partition_point(|&t| t <= s),
        }
    }

    /// Advance one integration step to the haltere deflection `theta` (rad, the
    /// haltere's own frame, as [`crate::HaltereState::theta`]); returns the
    /// number of sensilla that fired during the step.
    #[inline]
    pub fn step(&mut self, theta: f64) -> u32 {
        let s1 = self.strain(theta);
        let s0 = self.prev;
        self.prev = s1;
        if let Encoder::Even { min, inv_spacing } = self.encoder {
            // Levels are ≥ 0 after the clamp, so truncation is the floor
            // (and needs no libm call). The level is monotone in s, so a
            // falling or flat strain gives lvl1 ≤ lvl0 and no spike.
            let lvl1 = ((s1 - min) * inv_spacing).clamp(0.0, self.params.count as f64) as u32;
            let lvl0 = self.prev_level;
            self.prev_level = lvl1;
            return lvl1.saturating_sub(lvl0);
        }
        if let Encoder::Redraw {
            nominal,
            fired_at,
            source,
        } = &mut self.encoder
        {
            let mut n = 0;
            for i in 0..nominal.len() {
                match fired_at[i] {
                    Some(t) => {
                        if s1 < t {
                            // Re-armed: a fresh threshold for the next response.
                            fired_at[i] = None;
                            self.thresholds[i] = source.draw(nominal[i]);
                        }
                    }
                    None => {
                        let t = self.thresholds[i];
                        if s0 < t && t <= s1 {
                            n += 1;
                            fired_at[i] = Some(t);
                        }
                    }
                }
            }
            return n;
        }
        let lvl1 = self.level(s1) as u32;
        let lvl0 = self.prev_level;
        self.prev_level = lvl1;
        lvl1.saturating_sub(lvl0)
    }

    /// Forget the history: the next step starts from deflection `theta`.
    pub fn reset(&mut self, theta: f64) {
        self.prev = self.strain(theta);
        self.prev_level = match self.encoder {
            Encoder::Redraw { .. } => 0,
            _ => self.level(self.prev) as u32,
        };
    }
}

/// The two fields, `[right, left]`, as [`crate::HalterePair::step`] returns states.
#[derive(Debug, Clone)]
pub struct CampaniformPair {
    pub fields: [CampaniformField; 2],
}

impl CampaniformPair {
    pub fn new(params: &CampaniformParams) -> Result<Self, FieldError> {
        Ok(Self {
            fields: [
                CampaniformField::new(params, Side::Right)?,
                CampaniformField::new(params, Side::Left)?,
            ],
        })
    }

    /// Spike counts `[right, left]` for the step ending at the deflections
    /// `theta = [θ_right, θ_left]` (rad, each in its own frame).
    #[inline]
    pub fn step(&mut self, theta: [f64; 2]) -> [u32; 2] {
        [self.fields[0].step(theta[0]), self.fields[1].step(theta[1])]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_spans_the_range() {
        let p = CampaniformParams::default();
        let g = p.grid();
        assert_eq!(g.len(), 110);
        assert!((g[0] - 0.001 / 110.0).abs() < 1e-18);
        assert!((g[109] - 0.001).abs() < 1e-15);
    }

    #[test]
    fn even_encoder_matches_the_brute_force_count() {
        let p = CampaniformParams::default();
        let mut f = CampaniformField::new(&p, Side::Right).unwrap();
        let g = p.grid();
        let mut prev = 0.0;
        for k in 0..2000 {
            let x = 1.3e-3 * ((k as f64) * 0.0137).sin() - 2e-4;
            let got = f.step(x);
            let want = if x > prev {
                g.iter().filter(|&&t| prev < t && t <= x).count() as u32
            } else {
                0
            };
            // Rounding at an exact threshold may move one spike by a step.
            assert!(got.abs_diff(want) <= 1, "step {k}: {got} vs {want}");
            prev = x;
        }
    }

    #[test]
    fn bad_parameters_are_named() {
        let base = CampaniformParams::default();
        let e = CampaniformParams { count: 0, ..base }
            .validate()
            .unwrap_err();
        assert_eq!(e.field, "count");
        let e = CampaniformParams {
            threshold_min: 0.002,
            ..base
        }
        .validate()
        .unwrap_err();
        assert_eq!(e.field, "threshold_max");
        assert!(e.reason.contains("inverted"), "{e}");
        let e = CampaniformParams {
            threshold_min: -1e-4,
            ..base
        }
        .validate()
        .unwrap_err();
        assert_eq!(e.field, "threshold_min");
        let e = CampaniformParams {
            stochastic: Some(StochasticThresholds {
                noise: ThresholdNoise::Gaussian { std_dev: f64::NAN },
                redraw: Redraw::Never,
                seed: 1,
            }),
            ..base
        }
        .validate()
        .unwrap_err();
        assert_eq!(e.field, "stochastic.noise.std_dev");
    }
}
