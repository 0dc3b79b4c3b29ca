//! Both integrators converge at 4th order as dt halves.
//!
//! The test problem switches everything on: gravity, quadratic drag of both
//! kinds (rotational drag at 1/10 of Table 5-2), the muscle lag, a constant commanded wrench and an asymmetric inertia
//! with products, starting from a tumbling state. The global error at
//! T = 0.4 s is measured against an RK4 reference with dt = 1/16 of the
//! finest step; the observed order is `log2(e(h) / e(h/2))`.

mod common;

use fly_plant::{FlyPlant, Integrator, RigidBodyState, Wrench};
use nalgebra::{UnitQuaternion, Vector3};

const T_END: f64 = 0.4;

fn initial() -> RigidBodyState {
    RigidBodyState {
        position_ned_m: Vector3::new(0.0, 0.0, -1.0),
        velocity_body_m_s: Vector3::new(1.2, -0.3, 0.4),
        attitude: UnitQuaternion::from_euler_angles(0.3, 0.1, -0.5),
        body_rates_rad_s: Vector3::new(8.0, 20.0, -5.0),
    }
}

fn command() -> Wrench {
    Wrench::new(
        Vector3::new(1.0e-3, 2.0e-4, -1.2e-3),
        Vector3::new(2.0e-7, -3.0e-7, 4.0e-7),
    )
}

fn run(integ: Integrator, dt: f64) -> RigidBodyState {
    let mut p = common::full_plant(integ);
    // A tenth of the Table 5-2 rotational drag: at full drag the rates relax
    // to their terminal values so fast that their error falls to round-off.
    p.rot_drag_coeff_n_m_per_rad2_s2 = p.rot_drag_coeff_n_m_per_rad2_s2.map(|c| 0.1 * c);
    let mut plant = FlyPlant::new(p, initial()).unwrap();
    let n = (T_END / dt).round() as usize;
    let cmd = command();
    for _ in 0..n {
        plant.step(&cmd, dt).unwrap();
    }
    assert!((plant.time_s() - T_END).abs() < 1e-12);
    plant.state()
}

/// Errors (position m, velocity m/s, attitude rad, rates rad/s).
fn errors(s: &RigidBodyState, r: &RigidBodyState) -> [f64; 4] {
    [
        (s.position_ned_m - r.position_ned_m).norm(),
        (s.velocity_body_m_s - r.velocity_body_m_s).norm(),
        s.attitude.angle_to(&r.attitude),
        (s.body_rates_rad_s - r.body_rates_rad_s).norm(),
    ]
}

fn check_order(integ: Integrator) {
    let steps = [8e-4, 4e-4, 2e-4, 1e-4];
    let reference = run(Integrator::Rk4, steps[3] / 16.0);
    let errs: Vec<[f64; 4]> = steps
        .iter()
        .map(|&dt| errors(&run(integ, dt), &reference))
        .collect();
    let names = ["position", "velocity", "attitude", "rates"];
    for k in 0..4 {
        let orders: Vec<f64> = errs
            .windows(2)
            .map(|w| (w[0][k] / w[1][k]).log2())
            .collect();
        eprintln!(
            "{integ:?} {:>8}: errors {:.3e} {:.3e} {:.3e} {:.3e}, orders {:.3} {:.3} {:.3}",
            names[k],
            errs[0][k],
            errs[1][k],
            errs[2][k],
            errs[3][k],
            orders[0],
            orders[1],
            orders[2]
        );
        for p in &orders {
            assert!(
                (3.75..4.3).contains(p),
                "{integ:?} {}: observed order {p:.3} (errors {:?})",
                names[k],
                errs.iter().map(|e| e[k]).collect::<Vec<_>>()
            );
        }
        // And the finest step is genuinely accurate, far above round-off.
        assert!(errs[3][k] > 1e-13 && errs[3][k] < 1e-6);
    }
}

#[test]
fn rk4_is_fourth_order() {
    check_order(Integrator::Rk4);
}

#[test]
fn abm4_is_fourth_order() {
    check_order(Integrator::Abm4);
}
