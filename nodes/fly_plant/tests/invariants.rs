//! Physical invariants and exact solutions of the plant (5-1)–(5-4).
//!
//! Every expected value below is computed from first principles (conservation
//! laws, closed-form solutions), not copied from a run.

mod common;

use approx::assert_relative_eq;
use fly_plant::{
    gyroscopic_terms_5_2, FlyPlant, Integrator, MuscleResponse, PerAxis, PlantError,
    RigidBodyState, RotationalDragLaw, Wrench, STANDARD_GRAVITY,
};
use nalgebra::{UnitQuaternion, Vector3};

const BOTH: [Integrator; 2] = [Integrator::Rk4, Integrator::Abm4];

/// Initial rates close to the intermediate principal axis: the body tumbles
/// (Dzhanibekov), so the body-frame rates change by O(1) while L stays fixed.
fn tumbling_state() -> RigidBodyState {
    RigidBodyState {
        position_ned_m: Vector3::zeros(),
        velocity_body_m_s: Vector3::zeros(),
        attitude: UnitQuaternion::from_euler_angles(0.2, -0.3, 0.7),
        body_rates_rad_s: Vector3::new(1.0, 25.0, 2.0),
    }
}

#[test]
fn torque_free_body_conserves_world_angular_momentum_and_energy() {
    let inertia = common::asymmetric_inertia();
    for integ in BOTH {
        let s0 = tumbling_state();
        let mut plant = FlyPlant::new(common::free_body(inertia, integ), s0).unwrap();
        let l0 = s0.angular_momentum_ned(&inertia);
        let e0 = s0.rotational_energy_j(&inertia);
        let dt = 1e-4;
        let (mut max_dl, mut max_de, mut max_qn) = (0.0f64, 0.0f64, 0.0f64);
        let (mut wmin, mut wmax) = (f64::INFINITY, f64::NEG_INFINITY);
        for _ in 0..20_000 {
            let out = plant.step(&Wrench::zero(), dt).unwrap();
            let s = out.state;
            max_dl = max_dl.max((s.angular_momentum_ned(&inertia) - l0).norm() / l0.norm());
            max_de = max_de.max((s.rotational_energy_j(&inertia) - e0).abs() / e0);
            max_qn = max_qn.max((s.attitude.quaternion().norm() - 1.0).abs());
            // The component of ω along the initial spin axis swings through
            // large values when the body tumbles.
            wmin = wmin.min(s.body_rates_rad_s.y);
            wmax = wmax.max(s.body_rates_rad_s.y);
        }
        eprintln!(
            "{integ:?}: 2 s tumbling at dt = 1e-4 s: max |ΔL|/|L| = {max_dl:.2e}, \
             max |ΔE|/E = {max_de:.2e}, max | |q| − 1 | = {max_qn:.2e}, q-rate range [{wmin:.1}, {wmax:.1}] rad/s"
        );
        assert!(wmin < 0.0 && wmax > 20.0, "the body must actually tumble");
        assert!(
            max_dl < 1e-8,
            "{integ:?}: angular momentum drift {max_dl:e}"
        );
        assert!(max_de < 1e-8, "{integ:?}: energy drift {max_de:e}");
        assert!(max_qn < 1e-14, "{integ:?}: quaternion norm {max_qn:e}");
    }
}

#[test]
fn printed_5_2_terms_equal_minus_omega_cross_i_omega() {
    let inertia = common::asymmetric_inertia();
    let m = inertia.matrix();
    for w in [
        Vector3::new(1.0, -2.0, 3.0),
        Vector3::new(-30.0, 5.0, 0.5),
        Vector3::new(0.1, 40.0, -12.0),
    ] {
        let printed = gyroscopic_terms_5_2(&inertia, &w);
        let matrix = -w.cross(&(m * w));
        assert_relative_eq!(printed, matrix, max_relative = 1e-12, epsilon = 1e-24);
    }
}

#[test]
fn free_fall_matches_g_t_squared_over_two() {
    // Level body at rest: z(t) = g t²/2 exactly (a quadratic, which RK4 and
    // ABM4 integrate without truncation error).
    for integ in BOTH {
        let mut p = common::free_body(common::asymmetric_inertia(), integ);
        p.gravity_m_s2 = STANDARD_GRAVITY;
        let mut plant = FlyPlant::new(p, RigidBodyState::default()).unwrap();
        let dt = 1e-3;
        let n = 1000;
        for _ in 0..n {
            plant.step(&Wrench::zero(), dt).unwrap();
        }
        let t = plant.time_s();
        assert_relative_eq!(t, 1.0, epsilon = 1e-12);
        let s = plant.state();
        let z = STANDARD_GRAVITY * t * t / 2.0;
        assert_relative_eq!(s.position_ned_m.z, z, max_relative = 1e-12);
        assert_relative_eq!(
            s.velocity_ned_m_s().z,
            STANDARD_GRAVITY * t,
            max_relative = 1e-12
        );
        assert!(s.position_ned_m.xy().norm() < 1e-15);
    }
}

#[test]
fn free_fall_of_a_tumbling_body_is_still_g_t_squared_over_two() {
    // With the body tumbling, (5-1) carries gravity and velocity through the
    // rotating body frame (g Rᵀk̂ and −ω×V) and (5-3) rotates it back: the
    // world-frame motion must still be the parabola x0 + v0 t + g t² ẑ/2.
    for integ in BOTH {
        let mut p = common::free_body(common::asymmetric_inertia(), integ);
        p.gravity_m_s2 = STANDARD_GRAVITY;
        let mut s0 = tumbling_state();
        let v0_ned = Vector3::new(1.5, -0.5, -2.0);
        s0.velocity_body_m_s = s0.attitude.inverse() * v0_ned;
        let mut plant = FlyPlant::new(p, s0).unwrap();
        let dt = 1e-4;
        for _ in 0..10_000 {
            plant.step(&Wrench::zero(), dt).unwrap();
        }
        let t = plant.time_s();
        let s = plant.state();
        let g = Vector3::new(0.0, 0.0, STANDARD_GRAVITY);
        let x_exact = v0_ned * t + g * (t * t / 2.0);
        let v_exact = v0_ned + g * t;
        let ex = (s.position_ned_m - x_exact).norm();
        let ev = (s.velocity_ned_m_s() - v_exact).norm();
        eprintln!("{integ:?}: tumbling free fall, 1 s at dt = 1e-4 s: |Δx| = {ex:.2e} m, |Δv| = {ev:.2e} m/s");
        assert!(
            ex < 1e-8 && ev < 1e-8,
            "{integ:?}: |Δx| = {ex:e}, |Δv| = {ev:e}"
        );
    }
}

#[test]
fn drag_alone_gives_terminal_speed_sqrt_f_over_d() {
    // No gravity, constant forward force F, drag −D|V|V: m dV/dt = F − D V²,
    // so V(t) = V_t tanh(t √(F D)/m) with V_t² = F/D.
    for integ in BOTH {
        let mut p = common::free_body(common::asymmetric_inertia(), integ);
        let d = 4.9e-4;
        p.drag_coeff_n_per_m2_s2 = d;
        let m = p.mass_kg;
        let f = 1.96e-3;
        let vt = (f / d).sqrt();
        let mut plant = FlyPlant::new(p, RigidBodyState::default()).unwrap();
        let cmd = Wrench::new(Vector3::new(f, 0.0, 0.0), Vector3::zeros());
        let dt = 1e-4;
        let mut max_err = 0.0f64;
        for _ in 0..20_000 {
            let out = plant.step(&cmd, dt).unwrap();
            let exact = vt * (out.time_s * (f * d).sqrt() / m).tanh();
            max_err = max_err.max((out.state.velocity_body_m_s.x - exact).abs());
        }
        // 2 s ≈ 20 time constants m/√(FD) = 0.10 s: at terminal speed.
        let v = plant.state().velocity_body_m_s.x;
        eprintln!("{integ:?}: terminal speed {v:.12} m/s vs √(F/D) = {vt:.12} m/s; max error on tanh law {max_err:.2e} m/s");
        assert_relative_eq!(v, vt, max_relative = 1e-9);
        assert!(max_err < 1e-9, "{integ:?}: {max_err:e}");
    }
}

#[test]
fn falling_with_drag_reaches_sqrt_m_g_over_d() {
    for integ in BOTH {
        let mut p = common::full_plant(integ);
        p.rot_drag_coeff_n_m_per_rad2_s2 = PerAxis::splat(0.0);
        let vt = (p.mass_kg * p.gravity_m_s2 / p.drag_coeff_n_per_m2_s2).sqrt();
        let mut plant = FlyPlant::new(p, RigidBodyState::default()).unwrap();
        for _ in 0..20_000 {
            plant.step(&Wrench::zero(), 1e-4).unwrap();
        }
        assert_relative_eq!(plant.state().velocity_ned_m_s().z, vt, max_relative = 1e-9);
    }
}

#[test]
fn rotational_drag_terminal_rate() {
    // Constant roll torque T against −C‖ω‖ω about a principal axis: ω → √(T/C).
    for law in [RotationalDragLaw::VectorNorm, RotationalDragLaw::PerAxis] {
        let mut p = common::free_body(
            fly_plant::Inertia::diagonal(3.4e-10, 7.5e-10, 8.8e-10),
            Integrator::Abm4,
        );
        p.rot_drag_coeff_n_m_per_rad2_s2 = PerAxis::splat(2.92e-10);
        p.rot_drag_law = law;
        let t = 3.56e-7;
        let mut plant = FlyPlant::new(p, RigidBodyState::default()).unwrap();
        let cmd = Wrench::new(Vector3::zeros(), Vector3::new(t, 0.0, 0.0));
        for _ in 0..20_000 {
            plant.step(&cmd, 1e-4).unwrap();
        }
        let w = plant.state().body_rates_rad_s;
        assert_relative_eq!(w.x, (t / 2.92e-10f64).sqrt(), max_relative = 1e-9);
        assert!(w.yz().norm() < 1e-12);
    }
}

#[test]
fn muscle_lag_is_first_order() {
    // Step command F on a free body, τ Ḟa = F − Fa, Fa(0) = 0:
    // Fa = F (1 − e^{−t/τ}), V = (F/m) (t − τ (1 − e^{−t/τ})).
    for integ in BOTH {
        let mut p = common::free_body(common::asymmetric_inertia(), integ);
        let tau = 1.0 / 150.0;
        p.muscle = MuscleResponse {
            time_constant_s: tau,
        };
        let m = p.mass_kg;
        let f = 1e-3;
        let mut plant = FlyPlant::new(p, RigidBodyState::default()).unwrap();
        let cmd = Wrench::new(Vector3::new(0.0, f, 0.0), Vector3::zeros());
        let mut max_fe = 0.0f64;
        let mut max_ve = 0.0f64;
        for _ in 0..400 {
            let out = plant.step(&cmd, 5e-5).unwrap();
            let t = out.time_s;
            let decay = (-t / tau).exp();
            max_fe = max_fe.max((out.applied.force_body_n.y - f * (1.0 - decay)).abs() / f);
            let v = f / m * (t - tau * (1.0 - decay));
            max_ve = max_ve.max((out.state.velocity_body_m_s.y - v).abs());
        }
        assert!(max_fe < 1e-10, "{integ:?}: force error {max_fe:e}");
        assert!(max_ve < 1e-10, "{integ:?}: velocity error {max_ve:e}");
    }
}

#[test]
fn zero_time_constant_applies_the_command_at_once() {
    let p = common::free_body(common::asymmetric_inertia(), Integrator::Rk4);
    let mut plant = FlyPlant::new(p, RigidBodyState::default()).unwrap();
    let cmd = Wrench::new(Vector3::new(1e-4, 0.0, 0.0), Vector3::new(0.0, 0.0, 1e-8));
    let out = plant.step(&cmd, 1e-3).unwrap();
    assert_eq!(out.applied, cmd);
    assert_relative_eq!(out.specific_force_body_m_s2.x, 1.0, max_relative = 1e-12);
}

#[test]
fn hover_holds_position() {
    // Lift m g upward (−z in FRD) balances gravity: the body stays put.
    for integ in BOTH {
        let p = common::full_plant(integ);
        let lift = Wrench::new(
            Vector3::new(0.0, 0.0, -p.mass_kg * p.gravity_m_s2),
            Vector3::zeros(),
        );
        let mut plant = FlyPlant::new(p, RigidBodyState::default()).unwrap();
        plant.reset(RigidBodyState::default(), lift, 0.0).unwrap();
        for _ in 0..10_000 {
            plant.step(&lift, 1e-4).unwrap();
        }
        let s = plant.state();
        assert!(s.position_ned_m.norm() < 1e-12, "{:?}", s.position_ned_m);
        assert!(s.body_rates_rad_s.norm() < 1e-15);
    }
}

#[test]
fn non_finite_input_is_rejected_and_state_kept() {
    let p = common::full_plant(Integrator::Abm4);
    let mut plant = FlyPlant::new(p, tumbling_state()).unwrap();
    for _ in 0..10 {
        plant.step(&Wrench::zero(), 1e-4).unwrap();
    }
    let before = plant.state();
    let t_before = plant.time_s();
    let bad = Wrench::new(Vector3::new(0.0, f64::NAN, 0.0), Vector3::zeros());
    match plant.step(&bad, 1e-4) {
        Err(PlantError::NonFiniteInput { field, .. }) => assert_eq!(field, "force.y"),
        other => panic!("expected NonFiniteInput, got {other:?}"),
    }
    let bad = Wrench::new(Vector3::zeros(), Vector3::new(0.0, 0.0, f64::INFINITY));
    match plant.step(&bad, 1e-4) {
        Err(PlantError::NonFiniteInput { field, .. }) => assert_eq!(field, "torque.z"),
        other => panic!("expected NonFiniteInput, got {other:?}"),
    }
    for dt in [0.0, -1e-4, f64::NAN, f64::INFINITY] {
        assert!(matches!(
            plant.step(&Wrench::zero(), dt),
            Err(PlantError::InvalidTimeStep { .. })
        ));
    }
    assert_eq!(plant.state(), before);
    assert_eq!(plant.time_s(), t_before);
    // And it carries on afterwards.
    plant.step(&Wrench::zero(), 1e-4).unwrap();
}

#[test]
fn divergence_is_reported_not_returned_as_nan() {
    let mut p = common::full_plant(Integrator::Rk4);
    p.muscle.time_constant_s = 0.0;
    let mut plant = FlyPlant::new(p, RigidBodyState::default()).unwrap();
    let before = plant.state();
    // A finite but absurd force overflows the velocity to ±∞.
    let huge = Wrench::new(Vector3::new(1e300, 0.0, 0.0), Vector3::zeros());
    match plant.step(&huge, 1.0) {
        Err(PlantError::Diverged { time_s, field }) => {
            assert_eq!(time_s, 0.0);
            assert!(
                field.starts_with("velocity") || field.starts_with("position"),
                "{field}"
            );
        }
        other => panic!("expected Diverged, got {other:?}"),
    }
    assert_eq!(plant.state(), before);
}

#[test]
fn invalid_parameters_name_the_field() {
    let mut p = common::full_plant(Integrator::Abm4);
    p.inertia.iyy = -1e-10;
    let e = FlyPlant::new(p, RigidBodyState::default()).unwrap_err();
    assert!(e.to_string().contains("inertia.iyy"), "{e}");

    let mut p = common::full_plant(Integrator::Abm4);
    p.mass_kg = f64::NAN;
    let e = FlyPlant::new(p, RigidBodyState::default()).unwrap_err();
    assert!(e.to_string().contains("mass_kg"), "{e}");

    let mut p = common::full_plant(Integrator::Abm4);
    p.rot_drag_coeff_n_m_per_rad2_s2.yaw = -1.0;
    let e = FlyPlant::new(p, RigidBodyState::default()).unwrap_err();
    assert!(
        e.to_string().contains("rot_drag_coeff_n_m_per_rad2_s2.yaw"),
        "{e}"
    );

    let mut p = common::full_plant(Integrator::Abm4);
    p.muscle.time_constant_s = f64::INFINITY;
    let e = FlyPlant::new(p, RigidBodyState::default()).unwrap_err();
    assert!(e.to_string().contains("muscle.time_constant_s"), "{e}");

    // Positive moments that no rigid body can have (Izz > Ixx + Iyy).
    let mut p = common::full_plant(Integrator::Abm4);
    p.inertia = fly_plant::Inertia::diagonal(1e-10, 1e-10, 3e-10);
    let e = FlyPlant::new(p, RigidBodyState::default()).unwrap_err();
    assert!(e.to_string().contains("triangle"), "{e}");

    // Products so large that the matrix is indefinite.
    let mut p = common::full_plant(Integrator::Abm4);
    p.inertia.ixy = 1e-9;
    let e = FlyPlant::new(p, RigidBodyState::default()).unwrap_err();
    assert!(e.to_string().contains("positive definite"), "{e}");

    let mut s = RigidBodyState::default();
    s.body_rates_rad_s.x = f64::NAN;
    let e = FlyPlant::new(common::full_plant(Integrator::Rk4), s).unwrap_err();
    assert!(e.to_string().contains("body_rates_rad_s"), "{e}");
}

#[test]
fn abm_restarts_when_dt_changes() {
    // Same physical time span with a dt switch half way: ABM4 must restart
    // with RK4 and agree with a pure RK4 run with the same switch.
    let run = |integ| {
        let mut plant = FlyPlant::new(common::full_plant(integ), tumbling_state()).unwrap();
        let cmd = Wrench::new(
            Vector3::new(1e-4, 0.0, -5e-4),
            Vector3::new(1e-8, -2e-8, 0.0),
        );
        for _ in 0..500 {
            plant.step(&cmd, 1e-4).unwrap();
        }
        for _ in 0..2000 {
            plant.step(&cmd, 2.5e-5).unwrap();
        }
        plant.state()
    };
    let a = run(Integrator::Abm4);
    let r = run(Integrator::Rk4);
    assert_relative_eq!(a.position_ned_m, r.position_ned_m, epsilon = 1e-9);
    assert!(a.attitude.angle_to(&r.attitude) < 1e-8);
    assert_relative_eq!(a.body_rates_rad_s, r.body_rates_rad_s, epsilon = 1e-6);
}
