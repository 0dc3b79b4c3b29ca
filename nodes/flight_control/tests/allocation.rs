//! App. C identities: the summed wing torques equal −K·ω to the stated
//! approximation, and the ipsilateral modes' net z-force error (5-60)/(5-72).

use flight_control::allocation::{
    contralateral, ipsilateral_abduction, ipsilateral_moment, wing_wrench, WingGeometry,
};
use flight_control::RateEstimate;
use fly_plant::{AttitudeLoopDesign, PerAxis, Species, STANDARD_GRAVITY};
use haltere_frames::haltere::HalterePairFrames;
use haltere_frames::BodyFrd;

fn setup() -> (WingGeometry, PerAxis, f64, HalterePairFrames) {
    let sp = Species::calliphora_vicina();
    let d = sp.derive(&AttitudeLoopDesign::default()).unwrap();
    let g = WingGeometry::default();
    let f_zd = -sp.mass_kg * STANDARD_GRAVITY; // hover lift, FRD z down
    (
        g,
        d.rate_gain_n_m_per_rad_s,
        f_zd,
        HalterePairFrames::new(g.haltere_setback_rad),
    )
}

fn rates() -> [BodyFrd; 7] {
    [
        BodyFrd::new(1.0, 0.0, 0.0),
        BodyFrd::new(-1.0, 0.0, 0.0),
        BodyFrd::new(0.0, 1.0, 0.0),
        BodyFrd::new(0.0, -1.0, 0.0),
        BodyFrd::new(0.0, 0.0, 1.0),
        BodyFrd::new(0.0, 0.0, -1.0),
        BodyFrd::new(0.6, -0.5, 0.7),
    ]
}

/// max_i |T_i + K_i ω_i| / max_i |K_i ω_i|
fn torque_error(t: &BodyFrd, k: &PerAxis, w: &BodyFrd) -> f64 {
    let want = -k.to_vector().component_mul(w);
    (t - want).amax() / want.amax()
}

#[test]
fn contralateral_torques_are_minus_k_omega_and_force_is_exact() {
    let (g, k, f_zd, _) = setup();
    for f_xd in [0.0, 1e-3] {
        for w in rates() {
            // Scale: the error is second order in δ_α, so it shrinks linearly in relative terms.
            let mut last = f64::INFINITY;
            for scale in [4.0, 2.0, 1.0] {
                let w = w * scale;
                let c = contralateral(&g, &k, &w, f_zd);
                assert_eq!(c.d_abduction_left_rad, c.d_abduction_right_rad);
                let wr = wing_wrench(&g, f_xd, f_zd, &c);
                let e = torque_error(&wr.torque_body_n_m, &k, &w);
                assert!(e < 0.02, "w = {w:?}: relative torque error {e}");
                assert!(
                    e <= last * 0.51 + 1e-12,
                    "error must fall with δ: {e} vs {last}"
                );
                last = e;
                // (5-42)–(5-44): net force exactly the desired force.
                assert!((wr.force_body_n.x - f_xd).abs() < 1e-18);
                assert!(wr.force_body_n.y.abs() < 1e-18);
                assert!((wr.force_body_n.z - f_zd).abs() < 1e-18);
            }
        }
    }
}

#[test]
fn ipsilateral_moment_torques_are_exact_and_z_force_error_is_the_pitch_term() {
    let (g, k, f_zd, frames) = setup();
    for w in rates() {
        let e = RateEstimate::exact(&w, &frames);
        let c = ipsilateral_moment(&g, &k, e.right, e.left);
        let wr = wing_wrench(&g, 0.0, f_zd, &c);
        let err = torque_error(&wr.torque_body_n_m, &k, &w);
        assert!(err < 1e-12, "w = {w:?}: {err}");
        // (5-72): F_z − F_zd = ΔF_Rz + ΔF_Lz = K_x (Ωb3 − Ωc3) / (2 sin η lever)
        //                    = K_x cos η q / (sin η lever): a pitch-rate term only.
        let dz = wr.force_body_n.z - f_zd;
        let expect = k.roll * g.haltere_setback_rad.cos() * w.y
            / (g.haltere_setback_rad.sin() * g.lever(0.0));
        assert!((dz - expect).abs() < 1e-15, "{dz} vs {expect}");
    }
}

/// Ipsilateral abduction, (5-45)–(5-55). App. C reaches (C-7) by assuming
/// `cos(α0 + δ_αR) ≈ cos(α0 + δ_αL)`; but a roll rate makes the two
/// abductions opposite (each side reads it as pitch), and the lift `F_zd/2`
/// on the changed levers adds a roll torque of first order in δ:
/// `−(F_zd/2) L sin α0 (δ_αR − δ_αL) = −K_y tan α0 tan η · p`, independent of
/// the lift. So to first order `T_x = −K_x p (1 + (K_y/K_x) tan α0 tan η)`;
/// pitch and yaw are `−K q`, `−K r`. For Table 5-2 gains and the default wing
/// that is a 46 % larger roll damping.
#[test]
fn ipsilateral_abduction_torques_match_to_the_small_angle_order() {
    let (g, k, f_zd, frames) = setup();
    let extra = k.pitch / k.roll * g.abduction_rad.tan() * g.haltere_setback_rad.tan();
    assert!((extra - 0.463).abs() < 0.01, "{extra}");
    for w in rates() {
        let mut errs = Vec::new();
        for scale in [2.0, 1.0, 0.5] {
            let w = w * scale;
            let e = RateEstimate::exact(&w, &frames);
            let c = ipsilateral_abduction(&g, &k, e.right, e.left, f_zd);
            let wr = wing_wrench(&g, 0.0, f_zd, &c);
            let mut want = -k.to_vector().component_mul(&w);
            want.x *= 1.0 + extra;
            errs.push(
                (wr.torque_body_n_m - want).amax() / (k.to_vector().component_mul(&w)).amax(),
            );
            // Net z-force error of (5-60): first order only through the pitch rate.
            let dz = wr.force_body_n.z - f_zd;
            if w.y == 0.0 {
                assert!(dz.abs() < 1e-4 * f_zd.abs(), "{w:?}: {dz}");
            } else {
                let first = k.roll * g.haltere_setback_rad.cos() * w.y
                    / (g.haltere_setback_rad.sin() * g.lever(0.0));
                assert!(
                    (dz - first).abs() < 0.05 * first.abs(),
                    "{w:?}: {dz} vs {first}"
                );
            }
        }
        // Hover, |ω| ≤ 2 rad/s: within 2 % of the first-order prediction,
        // and the residual falls with the rates.
        assert!(errs.iter().all(|e| *e < 0.02), "{w:?}: {errs:?}");
        assert!(errs[2] <= 0.6 * errs[0] + 1e-9, "{w:?}: {errs:?}");
    }
}
