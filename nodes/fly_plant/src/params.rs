//! Species parameters (dissertation Table 5-1) and their validation.
//!
//! All fields are SI: kg, kg·m², m/s, m/s², rad, rad/s, rad/s², s. The preset
//! files in `launch_configs/species/` hold the same SI numbers, with the
//! dissertation's own units (mg, deg/s, g) quoted in comments.

use std::path::Path;

use haltere_frames::{check_finite, check_positive, check_range, FieldError};
use nalgebra::{Matrix3, SymmetricEigen};
use serde::{Deserialize, Serialize};

/// Standard gravity, m/s² (used as the default `g` of (5-1) and to turn the
/// accelerations of Table 5-1, given in g, into m/s²).
pub const STANDARD_GRAVITY: f64 = 9.80665;

/// A species preset that could not be read, parsed or validated.
#[derive(Debug, thiserror::Error)]
pub enum SpeciesLoadError {
    /// A value failed validation; the error names the field, e.g. `inertia.ixx`.
    #[error(transparent)]
    Invalid(#[from] FieldError),
    /// The YAML text could not be parsed into the typed struct.
    #[error("cannot parse species YAML: {0}")]
    Yaml(#[from] serde_norway::Error),
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
}

/// Rigid-body inertia about the centre of mass, body frame FRD, kg·m².
///
/// The products of inertia follow the sign convention of App. B, (B-6):
/// ```text
///        [  Ixx  −Ixy  −Ixz ]
///  I_b = [ −Ixy   Iyy  −Iyz ]
///        [ −Ixz  −Iyz   Izz ]
/// ```
/// Table 5-1 gives only the principal moments (roll `Ixx`, pitch `Iyy`, yaw
/// `Izz`); the products default to zero.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Inertia {
    /// Roll moment of inertia about x1 (forward), kg·m².
    pub ixx: f64,
    /// Pitch moment of inertia about x2 (right), kg·m².
    pub iyy: f64,
    /// Yaw moment of inertia about x3 (down), kg·m².
    pub izz: f64,
    /// Product of inertia `Ixy = ∫ x y dm`, kg·m² (enters (B-6) as −Ixy).
    #[serde(default)]
    pub ixy: f64,
    /// Product of inertia `Ixz = ∫ x z dm`, kg·m² (enters (B-6) as −Ixz).
    #[serde(default)]
    pub ixz: f64,
    /// Product of inertia `Iyz = ∫ y z dm`, kg·m² (enters (B-6) as −Iyz).
    #[serde(default)]
    pub iyz: f64,
}

impl Inertia {
    /// Principal-axis inertia (no products), kg·m².
    pub fn diagonal(ixx: f64, iyy: f64, izz: f64) -> Self {
        Self {
            ixx,
            iyy,
            izz,
            ixy: 0.0,
            ixz: 0.0,
            iyz: 0.0,
        }
    }

    /// The matrix `I_b` of (B-6), body frame FRD, kg·m².
    pub fn matrix(&self) -> Matrix3<f64> {
        Matrix3::new(
            self.ixx, -self.ixy, -self.ixz, //
            -self.ixy, self.iyy, -self.iyz, //
            -self.ixz, -self.iyz, self.izz,
        )
    }

    /// Validates the tensor; `prefix` is the field path used in errors
    /// (e.g. `"inertia"`).
    ///
    /// Requires: every entry finite, `Ixx, Iyy, Izz > 0`, the matrix positive
    /// definite, and its principal moments satisfying the triangle inequality
    /// `λ_i ≤ λ_j + λ_k` that every real mass distribution obeys.
    pub fn validate(&self, prefix: &str) -> Result<(), FieldError> {
        check_positive(&format!("{prefix}.ixx"), self.ixx)?;
        check_positive(&format!("{prefix}.iyy"), self.iyy)?;
        check_positive(&format!("{prefix}.izz"), self.izz)?;
        check_finite(&format!("{prefix}.ixy"), self.ixy)?;
        check_finite(&format!("{prefix}.ixz"), self.ixz)?;
        check_finite(&format!("{prefix}.iyz"), self.iyz)?;
        let eig = SymmetricEigen::new(self.matrix()).eigenvalues;
        let mut l = [eig[0], eig[1], eig[2]];
        l.sort_by(f64::total_cmp);
        if l[0] <= 0.0 {
            return Err(FieldError::new(
                prefix,
                format!(
                    "matrix (B-6) is not positive definite (principal moments {:.4e}, {:.4e}, {:.4e} kg·m²)",
                    l[0], l[1], l[2]
                ),
            ));
        }
        // Largest principal moment may not exceed the sum of the other two
        // (relative slack for rounding of the given numbers).
        if l[2] > (l[0] + l[1]) * (1.0 + 1e-9) {
            return Err(FieldError::new(
                prefix,
                format!(
                    "principal moments {:.4e}, {:.4e}, {:.4e} kg·m² violate the triangle inequality \
                     (largest > sum of the other two): no rigid body has this inertia",
                    l[0], l[1], l[2]
                ),
            ));
        }
        Ok(())
    }
}

/// Saccade statistics quoted in Table 5-1 (Schilstra and van Hateren [53]).
/// Carried for later comparison with simulated saccades; the plant does not use
/// them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SaccadeStats {
    /// Upper bound of the saccade heading change, rad (Table 5-1: < 50°).
    pub max_angle_rad: f64,
    /// Shortest saccade duration, s (Table 5-1: 20 ms).
    pub min_duration_s: f64,
    /// Longest saccade duration, s (Table 5-1: 30 ms).
    pub max_duration_s: f64,
}

/// Wing and haltere kinematics of a species (not part of Table 5-1).
///
/// The haltere model (3-12) is non-dimensional (§3.3: an equivalent mass at
/// the radius of gyration), so the haltere length does not enter it; it is
/// carried for the record. The beat frequency and the stroke amplitude do
/// enter: they set `HaltereParams::beat_freq_hz` and `stroke_amplitude` of a
/// flight (see `flight_sim::sensing::apply_species`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Flapping {
    /// Wing beat frequency, Hz.
    pub wing_beat_frequency_hz: f64,
    /// Haltere beat frequency f_h, Hz (halteres beat at the wing frequency,
    /// in antiphase; Pringle 1948).
    pub haltere_beat_frequency_hz: f64,
    /// Haltere stroke amplitude A of γ = A sin ωh t, rad (§3.2: π/2).
    pub haltere_stroke_amplitude_rad: f64,
    /// Haltere length, base to knob tip, m (informational; not in (3-12)).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub haltere_length_m: Option<f64>,
}

impl Flapping {
    /// Checks every field; `prefix` is the field path used in errors.
    pub fn validate(&self, prefix: &str) -> Result<(), FieldError> {
        check_positive(
            &format!("{prefix}.wing_beat_frequency_hz"),
            self.wing_beat_frequency_hz,
        )?;
        check_positive(
            &format!("{prefix}.haltere_beat_frequency_hz"),
            self.haltere_beat_frequency_hz,
        )?;
        let a = self.haltere_stroke_amplitude_rad;
        check_positive(&format!("{prefix}.haltere_stroke_amplitude_rad"), a)?;
        check_range(
            &format!("{prefix}.haltere_stroke_amplitude_rad"),
            a,
            0.0..=std::f64::consts::PI,
        )?;
        if let Some(l) = self.haltere_length_m {
            check_positive(&format!("{prefix}.haltere_length_m"), l)?;
        }
        Ok(())
    }
}

/// Kinematic and inertial characteristics of one species, Table 5-1, SI units.
///
/// Deserialised from a species preset (`launch_configs/species/*.yaml`) and
/// checked by [`Species::validate`]; [`Species::from_yaml_str`] does both.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Species {
    /// Species name, e.g. "Calliphora vicina".
    pub name: String,
    /// Body mass `m = W/g`, kg (Table 5-1: 100 mg).
    pub mass_kg: f64,
    /// Inertia about the centre of mass, body frame FRD, kg·m² (Table 5-1).
    pub inertia: Inertia,
    /// Maximum body angular velocity `ω_max`, rad/s (Table 5-1: 2000 deg/s).
    pub max_angular_velocity_rad_s: f64,
    /// Maximum body angular acceleration `α_max`, rad/s² (Table 5-1: 1.2e5 deg/s²).
    pub max_angular_acceleration_rad_s2: f64,
    /// Maximum horizontal speed `V_max` used by the simulation, m/s
    /// (§5.2.2: the wind-tunnel value, 2 m/s, not the cage value 1.2 m/s).
    pub max_horizontal_speed_m_s: f64,
    /// Maximum vertical speed, m/s (Table 5-1, cage: 0.8 m/s).
    pub max_vertical_speed_m_s: f64,
    /// Maximum horizontal acceleration, m/s² (Table 5-1: 2 g).
    pub max_horizontal_acceleration_m_s2: f64,
    /// Maximum vertical acceleration, m/s² (Table 5-1: 1 g).
    pub max_vertical_acceleration_m_s2: f64,
    /// Saccade statistics (Table 5-1), optional.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub saccade: Option<SaccadeStats>,
    /// Wing and haltere kinematics, optional (absent: the flight keeps its
    /// configured haltere, e.g. the §5.3.3 150 Hz pair).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flapping: Option<Flapping>,
    /// Where the numbers come from (free text).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub source: Option<String>,
}

impl Species {
    /// Table 5-1 of the dissertation (Calliphora vicina), converted to SI with
    /// standard gravity for the accelerations given in g. The preset file
    /// `launch_configs/species/calliphora_vicina.yaml` holds the same values.
    pub fn calliphora_vicina() -> Self {
        Self {
            name: "Calliphora vicina".to_owned(),
            mass_kg: 100e-6,
            inertia: Inertia::diagonal(3.4e-10, 7.5e-10, 8.8e-10),
            max_angular_velocity_rad_s: 2000f64.to_radians(),
            max_angular_acceleration_rad_s2: 1.2e5f64.to_radians(),
            max_horizontal_speed_m_s: 2.0,
            max_vertical_speed_m_s: 0.8,
            max_horizontal_acceleration_m_s2: 2.0 * STANDARD_GRAVITY,
            max_vertical_acceleration_m_s2: STANDARD_GRAVITY,
            saccade: Some(SaccadeStats {
                max_angle_rad: 50f64.to_radians(),
                min_duration_s: 0.020,
                max_duration_s: 0.030,
            }),
            flapping: None,
            source: Some("dissertation Table 5-1, after Schilstra and van Hateren [53]".to_owned()),
        }
    }

    /// Parses a species preset from YAML and validates it.
    pub fn from_yaml_str(text: &str) -> Result<Self, SpeciesLoadError> {
        let s: Species = serde_norway::from_str(text)?;
        s.validate()?;
        Ok(s)
    }

    /// Reads, parses and validates a species preset file.
    pub fn from_yaml_file(path: impl AsRef<Path>) -> Result<Self, SpeciesLoadError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| SpeciesLoadError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_yaml_str(&text)
    }

    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), FieldError> {
        check_positive("mass_kg", self.mass_kg)?;
        self.inertia.validate("inertia")?;
        check_positive(
            "max_angular_velocity_rad_s",
            self.max_angular_velocity_rad_s,
        )?;
        check_positive(
            "max_angular_acceleration_rad_s2",
            self.max_angular_acceleration_rad_s2,
        )?;
        check_positive("max_horizontal_speed_m_s", self.max_horizontal_speed_m_s)?;
        check_positive("max_vertical_speed_m_s", self.max_vertical_speed_m_s)?;
        check_positive(
            "max_horizontal_acceleration_m_s2",
            self.max_horizontal_acceleration_m_s2,
        )?;
        check_positive(
            "max_vertical_acceleration_m_s2",
            self.max_vertical_acceleration_m_s2,
        )?;
        if let Some(f) = &self.flapping {
            f.validate("flapping")?;
        }
        if let Some(s) = &self.saccade {
            check_positive("saccade.max_angle_rad", s.max_angle_rad)?;
            check_positive("saccade.min_duration_s", s.min_duration_s)?;
            check_positive("saccade.max_duration_s", s.max_duration_s)?;
            if s.max_duration_s < s.min_duration_s {
                return Err(FieldError::new(
                    "saccade.max_duration_s",
                    format!(
                        "must be ≥ saccade.min_duration_s ({}), got {}",
                        s.min_duration_s, s.max_duration_s
                    ),
                ));
            }
        }
        Ok(())
    }
}
