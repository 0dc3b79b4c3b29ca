//! 6DOF flight plant of the simulated blowfly (dissertation Ch. 5, §5.2, App. B).
//!
//! * [`params`]: species parameters of Table 5-1 ([`Species`]), SI units,
//!   read from `launch_configs/species/*.yaml` and validated.
//! * [`derived`]: Table 5-2 computed from Table 5-1 as §5.2.3 says
//!   ([`derive_table_5_2`]).
//! * [`plant`]: the rigid body of (5-1)–(5-4) with gravity, quadratic drag and
//!   the first-order muscle lag of §5.3.3, stepped by RK4 or by the
//!   dissertation's RK4-started Adams–Bashforth–Moulton scheme ([`FlyPlant`]).
//!
//! Conventions are those of `haltere_frames`: body frame FRD (x1 roll forward,
//! x2 pitch right, x3 yaw down), world frame NED (gravity `+g ẑ`), quaternion
//! `nalgebra::UnitQuaternion` body→world (`v_world = q * v_body`), SI units.
//!
//! ```
//! use fly_plant::{AttitudeLoopDesign, FlyPlant, PlantParams, RigidBodyState, Species, Wrench};
//! use nalgebra::Vector3;
//!
//! let species = Species::calliphora_vicina();
//! let derived = species.derive(&AttitudeLoopDesign::default()).unwrap();
//! let mut plant = FlyPlant::new(
//!     PlantParams::from_species(&species, &derived),
//!     RigidBodyState::default(),
//! )
//! .unwrap();
//! // Hover command: lift −m g along body z (FRD z points down).
//! let hover = Wrench::new(Vector3::new(0.0, 0.0, -species.mass_kg * 9.80665), Vector3::zeros());
//! plant.reset(RigidBodyState::default(), hover, 0.0).unwrap();
//! for _ in 0..1000 {
//!     plant.step(&hover, 5e-5).unwrap();
//! }
//! assert!(plant.state().position_ned_m.norm() < 1e-12);
//! ```

pub mod derived;
mod dynamics;
pub mod failsafe;
pub mod params;
pub mod plant;
pub mod runtime;
pub mod stage;

pub use derived::{derive_table_5_2, AttitudeLoopDesign, DerivedParams, PerAxis};
pub use dynamics::gyroscopic_terms_5_2;
pub use params::{Flapping, Inertia, SaccadeStats, Species, SpeciesLoadError, STANDARD_GRAVITY};
pub use plant::{
    FlyPlant, Integrator, MuscleResponse, PlantError, PlantParams, RigidBodyState,
    RotationalDragLaw, StepOutput, Wrench,
};
