//! The plant's failsafe: a hover wrench computed from the plant's own
//! state, which keeps a flying fly in the air while no controller answers.
//! This goes beyond the dissertation (which has no failsafe); the gains
//! are ours, chosen below the muscle bandwidth of §5.3.3.
//!
//! Frames as in `haltere_frames`: body FRD, world NED, `q` body→world.
//! With `d = q⁻¹ ẑ_NED` the world's down axis in the body frame, the tilt
//! θ of the body from level has `cos θ = d_z`, and the altitude is
//! `h = −z_NED` with vertical speed `ḣ = −(q v_body)_z`.
//!
//! * **Thrust** (along body −z, FRD):
//!   `T = m (g + a_h) / max(cos θ, cos θ_max)`, with the commanded vertical
//!   acceleration `a_h = ω_h² (h_ref − h) − 2 ζ ω_h ḣ`, clamped to
//!   `± a_v,max` (Table 5-1's vertical acceleration). Level and at rest at
//!   `h_ref` this is the weight m·g; tilted by θ its vertical part is still
//!   `m (g + a_h)`.
//! * **Levelling torque** (roll, pitch): `τ = I (ω_t² e − 2 ζ ω_t ω)` with
//!   `e = ẑ_body × d` (`|e| = sin θ`, about the axis that turns the body's
//!   z onto the world's down) and ω the body rates; **yaw**: rate damping
//!   only, `τ_z = −2 ζ ω_t I_zz ω_z`. Each component is clamped to
//!   `I_ii α_max` (Table 5-1), inside the plant's envelope.
//!
//! Each axis is then a critically damped second-order loop (`ζ = 1`) at
//! ω_t = 30 rad/s (attitude; the muscle lag τ_m = 1/150 s adds about 11° of
//! phase there) and ω_h = 4 rad/s (altitude), so the attitude levels well
//! before the altitude settles; the plant's drag only adds damping.

use haltere_frames::BodyFrd;
use nalgebra::Vector3;

use crate::{RigidBodyState, Species, Wrench, STANDARD_GRAVITY};

/// Attitude-loop natural frequency ω_t, rad/s.
pub const TILT_NATURAL_FREQUENCY_RAD_S: f64 = 30.0;
/// Altitude-loop natural frequency ω_h, rad/s.
pub const ALTITUDE_NATURAL_FREQUENCY_RAD_S: f64 = 4.0;
/// Damping ratio ζ of both loops.
pub const DAMPING_RATIO: f64 = 1.0;
/// Largest tilt θ_max compensated in the thrust (beyond it the thrust stays
/// at `m (g + a_h) / cos θ_max`), rad.
pub const MAX_COMPENSATED_TILT_RAD: f64 = std::f64::consts::FRAC_PI_3;
/// Lowest altitude the failsafe holds, m: a fly caught just after take-off
/// is lifted to it.
pub const MIN_HOLD_ALTITUDE_M: f64 = 0.2;

/// The hover wrench (body FRD) for `state`, holding altitude `h_ref_m` (see
/// the module docs).
pub fn hover_wrench(species: &Species, state: &RigidBodyState, h_ref_m: f64) -> Wrench {
    let q = state.attitude;
    let down = q.inverse_transform_vector(&Vector3::z());
    let cos_tilt = down.z;
    let h = -state.position_ned_m.z;
    let h_dot = -(q * state.velocity_body_m_s).z;
    let (wh, wt, z) = (
        ALTITUDE_NATURAL_FREQUENCY_RAD_S,
        TILT_NATURAL_FREQUENCY_RAD_S,
        DAMPING_RATIO,
    );
    let a_max = species.max_vertical_acceleration_m_s2;
    let a_h = (wh * wh * (h_ref_m - h) - 2.0 * z * wh * h_dot).clamp(-a_max, a_max);
    let thrust =
        species.mass_kg * (STANDARD_GRAVITY + a_h) / cos_tilt.max(MAX_COMPENSATED_TILT_RAD.cos());
    let e = Vector3::z().cross(&down);
    let w = state.body_rates_rad_s;
    let i = &species.inertia;
    let alpha = species.max_angular_acceleration_rad_s2;
    let axis = |i_ii: f64, e: f64, w: f64, kp: f64| {
        let m = i_ii * alpha;
        (i_ii * (kp * e - 2.0 * z * wt * w)).clamp(-m, m)
    };
    let torque = BodyFrd::new(
        axis(i.ixx, e.x, w.x, wt * wt),
        axis(i.iyy, e.y, w.y, wt * wt),
        axis(i.izz, 0.0, w.z, 0.0),
    );
    Wrench::new(BodyFrd::new(0.0, 0.0, -thrust), torque)
}

/// The altitude the failsafe holds when it starts at altitude `h_m`.
pub fn hold_altitude(h_m: f64) -> f64 {
    h_m.max(MIN_HOLD_ALTITUDE_M)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{AttitudeLoopDesign, FlyPlant, PlantParams};
    use nalgebra::UnitQuaternion;

    fn at(h: f64, roll: f64, pitch: f64, yaw: f64) -> RigidBodyState {
        RigidBodyState {
            attitude: UnitQuaternion::from_euler_angles(roll, pitch, yaw),
            ..RigidBodyState::at_rest(Vector3::new(1.0, 2.0, -h))
        }
    }

    #[test]
    fn level_and_at_rest_at_the_hold_altitude_it_is_the_weight_without_torque() {
        let sp = Species::calliphora_vicina();
        let w = hover_wrench(&sp, &at(0.5, 0.0, 0.0, 0.0), 0.5);
        assert_eq!(
            w.force_body_n,
            BodyFrd::new(0.0, 0.0, -sp.mass_kg * STANDARD_GRAVITY)
        );
        assert_eq!(w.torque_body_n_m, BodyFrd::zeros());
    }

    #[test]
    fn tilted_it_carries_the_weight_vertically_and_levels_the_right_way() {
        let sp = Species::calliphora_vicina();
        let mg = sp.mass_kg * STANDARD_GRAVITY;
        for (roll, pitch) in [(0.3, 0.0), (-0.3, 0.0), (0.0, 0.3), (0.0, -0.3), (0.2, 0.2)] {
            let s = at(0.5, roll, pitch, 1.0);
            let w = hover_wrench(&sp, &s, 0.5);
            // Vertical (NED z) part of the thrust: −m g, i.e. the weight up.
            let world = s.attitude * w.force_body_n;
            assert!(
                (world.z + mg).abs() < 1e-12 * mg,
                "{roll} {pitch}: {world:?}"
            );
            // The torque opposes the tilt: roll right (φ > 0) → roll left.
            assert!(w.torque_body_n_m.x * roll <= 0.0 && w.torque_body_n_m.y * pitch <= 0.0);
            assert!(w.torque_body_n_m.x.abs() + w.torque_body_n_m.y.abs() > 0.0);
        }
    }

    #[test]
    fn its_torque_stays_inside_the_species_envelope() {
        let sp = Species::calliphora_vicina();
        let mut s = at(0.5, 2.5, -1.0, 0.0);
        s.body_rates_rad_s = BodyFrd::new(200.0, -300.0, 500.0);
        let w = hover_wrench(&sp, &s, 0.5);
        let i = &sp.inertia;
        let a = sp.max_angular_acceleration_rad_s2;
        let t = w.torque_body_n_m;
        assert!(t.x.abs() <= i.ixx * a && t.y.abs() <= i.iyy * a && t.z.abs() <= i.izz * a);
        assert!(
            (t.z.abs() - i.izz * a).abs() < 1e-18,
            "yaw saturated at 500 rad/s"
        );
    }

    /// The closed loop on the 6DOF plant (5-1)–(5-4), muscle lag included:
    /// a fly caught tilted 30°, sinking at 1 m/s and turning at 5 rad/s,
    /// 0.3 m above the floor, is levelled and brought back to its hold
    /// altitude without touching the floor.
    #[test]
    fn on_the_plant_it_levels_a_sinking_tilted_fly_and_holds_its_altitude() {
        let sp = Species::calliphora_vicina();
        let derived = sp.derive(&AttitudeLoopDesign::default()).unwrap();
        let mut s = at(0.3, std::f64::consts::FRAC_PI_6, 0.2, 0.0);
        s.velocity_body_m_s = s
            .attitude
            .inverse_transform_vector(&Vector3::new(0.5, 0.0, 1.0));
        s.body_rates_rad_s = BodyFrd::new(5.0, -3.0, 5.0);
        let mut plant = FlyPlant::new(PlantParams::from_species(&sp, &derived), s).unwrap();
        let h_ref = hold_altitude(0.3);
        let dt = 2.5e-4;
        let mut lowest = f64::INFINITY;
        let n = (3.0 / dt) as usize;
        for _ in 0..n {
            let w = hover_wrench(&sp, &plant.state(), h_ref);
            plant.step(&w, dt).unwrap();
            lowest = lowest.min(-plant.state().position_ned_m.z);
        }
        let end = plant.state();
        let tilt = end
            .attitude
            .inverse_transform_vector(&Vector3::z())
            .z
            .acos();
        assert!(lowest > 0.05, "lowest altitude {lowest:.3} m");
        assert!(tilt < 1e-2, "tilt {tilt:.4} rad after 3 s");
        assert!(
            (-end.position_ned_m.z - h_ref).abs() < 0.01,
            "altitude {:.4} m",
            -end.position_ned_m.z
        );
        assert!(end.body_rates_rad_s.norm() < 0.05);
        let v_up = -(end.attitude * end.velocity_body_m_s).z;
        assert!(v_up.abs() < 0.02, "vertical speed {v_up:.4} m/s");
    }
}
