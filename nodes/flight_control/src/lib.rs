//! Flight control of the simulated fly (dissertation Ch. 5).
//!
//! * [`feedback`]: the rate estimate behind the damping ([`RateEstimate`]).
//! * [`stage`]: the control stage of the loop (odometry, command and rate
//!   Imu in; wrench out), as the `flight_control` node and `flight_sim` run it.
//! * [`attitude`]: the PD attitude controller of §5.2.3 / Fig. 5-2 with tanh
//!   torque limits, skid-to-turn and the saccadic bank-to-turn with desired or
//!   actual roll (Figs. 5-11, 5-12) and the held avoidance heading
//!   ([`AttitudeController`]).
//! * [`motor_program`]: beyond the dissertation, a feed-forward saccade motor
//!   program (after Schilstra and van Hateren [53], Bender and Dickinson
//!   [46]) in place of the implicit bank-to-turn ([`SaccadeMode`]).
//! * [`allocation`]: wing forces, abduction angles and wing moments from rates
//!   and gains, §5.3.2 and App. C: contralateral (5-34)–(5-38), ipsilateral with
//!   abduction (5-45)–(5-57), ipsilateral with wing moment (5-64)–(5-69), and
//!   the exact wrench of a wing command, (C-1)–(C-3).
//! * [`stability`]: the Lyapunov bound of §5.3.1, (5-26)/(5-27), (5-32)/(5-33),
//!   and the rigid-body simulation it bounds, (5-15) with (5-29).
//!
//! Frames: body FRD (x1 roll forward, x2 pitch right, x3 yaw down), world NED,
//! attitude `nalgebra::UnitQuaternion` body→world, haltere frames b (right) and
//! c (left) — all from `haltere_frames`. SI units. No DDS.

pub mod allocation;
pub mod attitude;
pub mod feedback;
pub mod motor_program;
pub mod runtime;
pub mod stability;
pub mod stage;

pub use allocation::{AllocationMode, WingCommand, WingGeometry};
pub use attitude::{
    AttitudeController, ControlOutput, ControlParams, RollSource, SaccadeParams, TurnMode,
};
pub use feedback::RateEstimate;
pub use motor_program::{MotorProgramParams, SaccadeMode};
