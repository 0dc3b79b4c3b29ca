//! Shared helpers for the plant's integration tests.
#![allow(dead_code)]

use fly_plant::{
    Inertia, Integrator, MuscleResponse, PerAxis, PlantParams, RotationalDragLaw, STANDARD_GRAVITY,
};

/// An asymmetric inertia with non-zero products (kg·m², blowfly scale), so
/// that every term of (5-2) is exercised.
pub fn asymmetric_inertia() -> Inertia {
    Inertia {
        ixx: 3.4e-10,
        iyy: 7.5e-10,
        izz: 8.8e-10,
        ixy: 0.5e-10,
        ixz: 0.8e-10,
        iyz: -0.3e-10,
    }
}

/// Plant with no gravity, no drag and no muscle lag: a free rigid body.
pub fn free_body(inertia: Inertia, integrator: Integrator) -> PlantParams {
    PlantParams {
        mass_kg: 1e-4,
        inertia,
        gravity_m_s2: 0.0,
        drag_coeff_n_per_m2_s2: 0.0,
        rot_drag_coeff_n_m_per_rad2_s2: PerAxis::splat(0.0),
        rot_drag_law: RotationalDragLaw::VectorNorm,
        muscle: MuscleResponse {
            time_constant_s: 0.0,
        },
        integrator,
    }
}

/// Plant with everything switched on (gravity, both drags, muscle lag).
pub fn full_plant(integrator: Integrator) -> PlantParams {
    PlantParams {
        mass_kg: 1e-4,
        inertia: asymmetric_inertia(),
        gravity_m_s2: STANDARD_GRAVITY,
        drag_coeff_n_per_m2_s2: 4.9e-4,
        rot_drag_coeff_n_m_per_rad2_s2: PerAxis {
            roll: 2.92e-10,
            pitch: 6.45e-10,
            yaw: 7.56e-10,
        },
        rot_drag_law: RotationalDragLaw::VectorNorm,
        muscle: MuscleResponse {
            time_constant_s: 1.0 / 150.0,
        },
        integrator,
    }
}
