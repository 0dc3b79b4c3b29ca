//! The fly's "brain" and its world (dissertation Ch. 5).
//!
//! * [`navigation`]: the activation functions and unit vectors of §5.2.1,
//!   eqs. (5-5)–(5-14), combined by [`Brain::step`] into one navigation
//!   direction, plus the take-off decision.
//! * [`arena`]: the 10 m × 20 m × 5 m flight environment of §5.2.4 with
//!   vertical cylinders, start on the ground, target, bounds and collision
//!   checks; [`Scenario`] files (YAML, `launch_configs/scenarios/`) are
//!   validated on load and can be generated at random from a seed.
//!
//! # Frames and units
//! World frame NED as everywhere in the project (`haltere_frames`): x north,
//! y east, z down, origin at a corner of the arena on the ground. The arena
//! spans `x ∈ [0, length]`, `y ∈ [0, width]`, altitude `h = −z ∈ [0, height]`.
//! "Up" (the `û_z` of (5-6)) is `−ẑ_NED`. SI units (m, m/s, s).
//! This crate knows nothing of DDS.

pub mod arena;
pub mod navigation;
pub mod stage;

pub use arena::{
    Arena, ArenaEvent, Cylinder, GeneratorParams, Point2, Scenario, ScenarioError, Target,
};
pub use navigation::{BehaviourParams, Brain, NavigationOutput};

/// Logistic sigmoid `1 / (1 + e^{−x})`, evaluated without overflow.
#[inline]
pub fn sigmoid(x: f64) -> f64 {
    if x >= 0.0 {
        1.0 / (1.0 + (-x).exp())
    } else {
        let e = x.exp();
        e / (1.0 + e)
    }
}
