//! Torque cross-coupling and stability, dissertation §5.3.1.
//!
//! Rigid body about principal axes, Euler's equations (5-15), with rate
//! feedback, uniform cross-coupling and quadratic rotational drag (5-29):
//! ```text
//! J_i ω̇_i = (J_j − J_k) ω_j ω_k + u_i,   u = −K ω + C ω − D |ω| ω
//! K = diag(k_i),  C = c (𝟙𝟙ᵀ − I),  D = diag(d_i)
//! ```
//! With `V = ½ ωᵀ J ω` (5-16), `V̇ = −ωᵀ (K − C + D|ω|) ω` (5-23), (5-31).
//! For the bounding case `k_i = k`, `d_i = d`, the leading principal minors of
//! `K + D|ω| − C` are positive iff (5-26)/(5-32)
//! ```text
//! 1 − 2 x³ − 3 x² > 0,   x = c / (k + d |ω|)             (5-27), (5-33)
//! ```
//! whose positive root is exactly `x = 1/2` (the polynomial is
//! `(1 − 2x)(1 + x)²`): the sufficient bound `c/k < 0.5` of §5.3.1.2.
//! (5-26) prints the third minor as `k³ − 2c³ + 3kc²`; the determinant is
//! `k³ − 2c³ − 3kc²`, which is what (5-27) uses.
//!
//! The bound is sufficient, not necessary: with unequal `k_i` (and `J_i`) the
//! linearised system `J ω̇ = (C − K) ω` may stay stable beyond it.
//! [`linear_stability_limit`] gives the exact threshold and [`simulate`]
//! integrates the nonlinear equations.

use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use serde::{Deserialize, Serialize};

/// Left side of (5-27)/(5-33): `1 − 2x³ − 3x²` with `x = c/k` (or `c/(k + d|ω|)`).
#[inline]
pub fn lyapunov_margin(x: f64) -> f64 {
    1.0 - 2.0 * x * x * x - 3.0 * x * x
}

/// The sufficient bound on `c/k_min` (root of (5-27)): 0.5.
pub const SUFFICIENT_BOUND: f64 = 0.5;

/// Whether `K − C + D|ω|` (uniform `k`, `c`, `d`) is positive definite, by
/// the leading principal minors of (5-32).
pub fn minors_positive(k: f64, c: f64, d: f64, rate: f64) -> bool {
    let ke = k + d * rate;
    ke > 0.0 && ke * ke - c * c > 0.0 && ke * ke * ke - 2.0 * c * c * c - 3.0 * ke * c * c > 0.0
}

/// Cross-coupling matrix `C = c (𝟙𝟙ᵀ − I)`.
pub fn coupling_matrix(c: f64) -> Matrix3<f64> {
    Matrix3::from_element(c) - Matrix3::identity() * c
}

/// The exact stability threshold of the linearised system `J ω̇ = (C − K) ω`
/// as a ratio `c / min(k_i)`: the smallest `c > 0` at which an eigenvalue of
/// `J⁻¹(C − K)` reaches zero. `J⁻¹(C − K)` is similar to the symmetric
/// `J^{-1/2}(C − K)J^{-1/2}`, so its eigenvalues are real; found by bisection.
pub fn linear_stability_limit(j: &[f64; 3], k: &[f64; 3]) -> f64 {
    let kmin = k.iter().cloned().fold(f64::INFINITY, f64::min);
    let max_eig = |c: f64| {
        let jh = Matrix3::from_diagonal(&Vector3::new(
            j[0].powf(-0.5),
            j[1].powf(-0.5),
            j[2].powf(-0.5),
        ));
        let a = jh
            * (coupling_matrix(c) - Matrix3::from_diagonal(&Vector3::new(k[0], k[1], k[2])))
            * jh;
        SymmetricEigen::new(a).eigenvalues.max()
    };
    let (mut lo, mut hi) = (0.0, 10.0 * kmin);
    if max_eig(hi) < 0.0 {
        return f64::INFINITY;
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if max_eig(mid) < 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi) / kmin
}

/// Inputs of one cross-coupling simulation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CouplingCase {
    /// Principal moments `J_i`, kg·m².
    pub inertia: [f64; 3],
    /// Rate gains `k_i`, N·m/(rad/s).
    pub gains: [f64; 3],
    /// Uniform cross-coupling `c`, N·m/(rad/s).
    pub coupling: f64,
    /// Drag coefficients `d_i` of `−D |ω| ω`, N·m/(rad/s)² (zero: no drag).
    pub drag: [f64; 3],
    /// Initial rate, rad/s.
    pub initial_rate: [f64; 3],
    /// Simulated time, s.
    pub duration_s: f64,
    /// RK4 step, s.
    pub dt_s: f64,
}

/// What happened in one simulation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CouplingOutcome {
    /// `|ω|` at the end (or when stopped), rad/s.
    pub final_rate_rad_s: f64,
    /// Largest `|ω|`, rad/s.
    pub max_rate_rad_s: f64,
    /// `|ω(T)| < 1e-3 |ω(0)|`.
    pub converged: bool,
    /// `|ω|` exceeded `1e3 |ω(0)|` (or became non-finite).
    pub diverged: bool,
    /// When it diverged, s.
    pub diverged_at_s: Option<f64>,
    /// `c/(k_min + d_min |ω(T)|)` at the end: (5-33) evaluated at the final rate.
    pub final_effective_ratio: f64,
}

fn derivative(case: &CouplingCase, w: &Vector3<f64>) -> Vector3<f64> {
    let j = case.inertia;
    let gyro = Vector3::new(
        (j[1] - j[2]) * w.y * w.z,
        (j[2] - j[0]) * w.z * w.x,
        (j[0] - j[1]) * w.x * w.y,
    );
    let k = Vector3::new(case.gains[0], case.gains[1], case.gains[2]);
    let d = Vector3::new(case.drag[0], case.drag[1], case.drag[2]);
    let u =
        -k.component_mul(w) + coupling_matrix(case.coupling) * w - w.norm() * d.component_mul(w);
    (gyro + u).component_div(&Vector3::new(j[0], j[1], j[2]))
}

/// Integrates (5-15) with (5-29) by RK4; stops early on divergence.
pub fn simulate(case: &CouplingCase) -> CouplingOutcome {
    let mut w = Vector3::from(case.initial_rate);
    let w0 = w.norm();
    let h = case.dt_s;
    let n = (case.duration_s / h).ceil() as u64;
    let mut max_rate = w0;
    let mut diverged_at = None;
    for i in 0..n {
        let k1 = derivative(case, &w);
        let k2 = derivative(case, &(w + k1 * (0.5 * h)));
        let k3 = derivative(case, &(w + k2 * (0.5 * h)));
        let k4 = derivative(case, &(w + k3 * h));
        w += (k1 + (k2 + k3) * 2.0 + k4) * (h / 6.0);
        let r = w.norm();
        max_rate = max_rate.max(r);
        if !r.is_finite() || r > 1e3 * w0 {
            diverged_at = Some((i + 1) as f64 * h);
            break;
        }
    }
    let r = w.norm();
    let kmin = case.gains.iter().cloned().fold(f64::INFINITY, f64::min);
    let dmin = case.drag.iter().cloned().fold(f64::INFINITY, f64::min);
    CouplingOutcome {
        final_rate_rad_s: r,
        max_rate_rad_s: max_rate,
        converged: diverged_at.is_none() && r < 1e-3 * w0,
        diverged: diverged_at.is_some(),
        diverged_at_s: diverged_at,
        final_effective_ratio: case.coupling / (kmin + dmin * r),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn margin_root_is_one_half_and_matches_the_minors() {
        assert_relative_eq!(lyapunov_margin(0.5), 0.0, epsilon = 1e-15);
        assert!(lyapunov_margin(0.49) > 0.0 && lyapunov_margin(0.51) < 0.0);
        for x in [0.0, 0.2, 0.45, 0.55, 0.9] {
            assert_eq!(
                minors_positive(1.0, x, 0.0, 0.0),
                lyapunov_margin(x) > 0.0,
                "{x}"
            );
            // With drag the same test holds for c / (k + d|ω|).
            assert_eq!(
                minors_positive(1.0, x * 3.0, 2.0, 1.0),
                lyapunov_margin(x) > 0.0,
                "{x}"
            );
        }
    }

    #[test]
    fn equal_axes_lose_stability_exactly_at_the_bound() {
        // J = k = 1 on every axis: eigenvalues of C − K are c − k (twice) and 2c − k.
        let limit = linear_stability_limit(&[1.0; 3], &[1.0; 3]);
        assert_relative_eq!(limit, 0.5, epsilon = 1e-9);
        let case = |c: f64, d: f64| CouplingCase {
            inertia: [1.0; 3],
            gains: [1.0; 3],
            coupling: c,
            drag: [d; 3],
            initial_rate: [0.1, 0.1, 0.1],
            duration_s: 120.0,
            dt_s: 0.01,
        };
        assert!(simulate(&case(0.45, 0.0)).converged);
        assert!(simulate(&case(0.55, 0.0)).diverged);
        // With drag the c/k = 0.75 body does not diverge: it settles where
        // k + d|ω| = 2c, i.e. where (5-33) is marginal, c/(k + d|ω|) = 1/2.
        let out = simulate(&case(0.75, 1.0));
        assert!(!out.diverged && !out.converged);
        assert_relative_eq!(out.final_effective_ratio, 0.5, epsilon = 1e-6);
    }

    #[test]
    fn unequal_axes_are_stable_beyond_the_sufficient_bound() {
        // Table 5-1 inertia with k_i = 2 ζ ωn J_i: the bound is conservative.
        let j = [3.4e-10, 7.5e-10, 8.8e-10];
        let k = j.map(|j| 2.0 * 0.5 * std::f64::consts::TAU * 5.0 * j);
        let limit = linear_stability_limit(&j, &k);
        assert!(limit > 0.5, "{limit}");
    }
}
