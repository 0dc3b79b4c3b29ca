//! Derived control and drag parameters, computed as §5.2.3 says (Table 5-2).
//!
//! Each rotational axis is treated as an independent second-order system with
//! inertia `J` = the diagonal moment of that axis (`Ixx`, `Iyy`, `Izz`):
//!
//! | quantity | formula | unit |
//! |---|---|---|
//! | max torque | `T_max = J · α_max` | N·m |
//! | proportional gain | `K_p = ω_n² J` | N·m/rad |
//! | rate gain | `K_d = 2 ζ ω_n J` | N·m/(rad/s) |
//! | rotational drag | `C_ω = s · T_max / ω_max²`, `s` = 0.5 | N·m/(rad/s)² |
//! | max force | `F_max = m · a_max,horizontal` | N |
//! | translational drag | `D = F_max / V_max²` | N/(m/s)² |
//!
//! with `ω_n = 2π · 5 Hz` and `ζ = 0.5` by default (Table 5-2).

use haltere_frames::{check_positive, check_range, hz_to_rad_s, BodyFrd, FieldError};
use serde::{Deserialize, Serialize};

use crate::params::Species;

/// One value per body axis: roll (x1), pitch (x2), yaw (x3), body frame FRD.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PerAxis {
    /// About x1 (forward).
    pub roll: f64,
    /// About x2 (right).
    pub pitch: f64,
    /// About x3 (down).
    pub yaw: f64,
}

impl PerAxis {
    /// The same value on all three axes.
    pub fn splat(v: f64) -> Self {
        Self {
            roll: v,
            pitch: v,
            yaw: v,
        }
    }

    /// As an FRD vector `(roll, pitch, yaw)`.
    pub fn to_vector(self) -> BodyFrd {
        BodyFrd::new(self.roll, self.pitch, self.yaw)
    }

    /// From an FRD vector `(roll, pitch, yaw)`.
    pub fn from_vector(v: &BodyFrd) -> Self {
        Self {
            roll: v.x,
            pitch: v.y,
            yaw: v.z,
        }
    }

    /// Applies `f` to each axis.
    pub fn map(self, f: impl Fn(f64) -> f64) -> Self {
        Self {
            roll: f(self.roll),
            pitch: f(self.pitch),
            yaw: f(self.yaw),
        }
    }

    /// Validates each component as `> 0`; fields are named `prefix.roll` etc.
    pub fn validate_positive(&self, prefix: &str) -> Result<(), FieldError> {
        check_positive(&format!("{prefix}.roll"), self.roll)?;
        check_positive(&format!("{prefix}.pitch"), self.pitch)?;
        check_positive(&format!("{prefix}.yaw"), self.yaw)
    }
}

/// Design choices of the attitude loop (§5.2.3, Table 5-2).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AttitudeLoopDesign {
    /// Attitude-loop natural frequency `f_n`, Hz; `ω_n = 2π f_n` (Table 5-2: 5 Hz).
    pub natural_frequency_hz: f64,
    /// Attitude-loop damping ratio `ζ`, dimensionless (Table 5-2: 0.5).
    pub damping_ratio: f64,
    /// Share `s` of the maximum torque taken by aerodynamic rotational drag at
    /// the maximum angular velocity: `C_ω ω_max² = s T_max` (§5.2.3, §5.3.3: 0.5).
    pub aero_damping_share: f64,
}

impl Default for AttitudeLoopDesign {
    fn default() -> Self {
        Self {
            natural_frequency_hz: 5.0,
            damping_ratio: 0.5,
            aero_damping_share: 0.5,
        }
    }
}

impl AttitudeLoopDesign {
    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), FieldError> {
        check_positive("natural_frequency_hz", self.natural_frequency_hz)?;
        check_positive("damping_ratio", self.damping_ratio)?;
        check_positive("aero_damping_share", self.aero_damping_share)?;
        check_range("aero_damping_share", self.aero_damping_share, 0.0..=1.0)
    }
}

/// Table 5-2 as computed, SI units. Serialises to JSON with the unit in every
/// field name.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DerivedParams {
    /// Species the values were derived from.
    pub species: String,
    /// `F_max = m · a_max,horizontal`, N (Table 5-2 "Max Force").
    pub max_force_n: f64,
    /// `m · a_max,vertical`, N (not printed in Table 5-2; for reference).
    pub max_vertical_force_n: f64,
    /// `D = F_max / V_max²` with `V_max` the horizontal maximum speed,
    /// N/(m/s)² (Table 5-2 "Drag Coeff").
    pub drag_coeff_n_per_m2_s2: f64,
    /// `T_max = J α_max`, N·m (Table 5-2 "Max Torque").
    pub max_torque_n_m: PerAxis,
    /// `f_n`, Hz (Table 5-2 "Natural Freq.").
    pub natural_frequency_hz: PerAxis,
    /// `ω_n = 2π f_n`, rad/s.
    pub natural_frequency_rad_s: PerAxis,
    /// `ζ`, dimensionless (Table 5-2 "Damping Coef").
    pub damping_ratio: PerAxis,
    /// `K_p = ω_n² J`, N·m/rad (Table 5-2 "Prop Gain").
    pub prop_gain_n_m_per_rad: PerAxis,
    /// `K_d = 2 ζ ω_n J`, N·m/(rad/s) (Table 5-2 "Rate Gain").
    pub rate_gain_n_m_per_rad_s: PerAxis,
    /// `C_ω = s T_max / ω_max²`, N·m/(rad/s)² (Table 5-2 "Drag Coeff" roll/pitch/yaw).
    pub rot_drag_coeff_n_m_per_rad2_s2: PerAxis,
}

/// Computes Table 5-2 from Table 5-1 values exactly as §5.2.3 says (see the
/// module docs for the formulas). Validates both inputs first.
pub fn derive_table_5_2(
    species: &Species,
    design: &AttitudeLoopDesign,
) -> Result<DerivedParams, FieldError> {
    species.validate()?;
    design.validate()?;
    let j = PerAxis {
        roll: species.inertia.ixx,
        pitch: species.inertia.iyy,
        yaw: species.inertia.izz,
    };
    let wn = hz_to_rad_s(design.natural_frequency_hz);
    let zeta = design.damping_ratio;
    let alpha_max = species.max_angular_acceleration_rad_s2;
    let w_max = species.max_angular_velocity_rad_s;
    let max_torque = j.map(|j| j * alpha_max);
    let max_force = species.mass_kg * species.max_horizontal_acceleration_m_s2;
    let v_max = species.max_horizontal_speed_m_s;
    Ok(DerivedParams {
        species: species.name.clone(),
        max_force_n: max_force,
        max_vertical_force_n: species.mass_kg * species.max_vertical_acceleration_m_s2,
        drag_coeff_n_per_m2_s2: max_force / (v_max * v_max),
        max_torque_n_m: max_torque,
        natural_frequency_hz: PerAxis::splat(design.natural_frequency_hz),
        natural_frequency_rad_s: PerAxis::splat(wn),
        damping_ratio: PerAxis::splat(zeta),
        prop_gain_n_m_per_rad: j.map(|j| wn * wn * j),
        rate_gain_n_m_per_rad_s: j.map(|j| 2.0 * zeta * wn * j),
        rot_drag_coeff_n_m_per_rad2_s2: max_torque
            .map(|t| design.aero_damping_share * t / (w_max * w_max)),
    })
}

impl Species {
    /// Shorthand for [`derive_table_5_2`].
    pub fn derive(&self, design: &AttitudeLoopDesign) -> Result<DerivedParams, FieldError> {
        derive_table_5_2(self, design)
    }
}
