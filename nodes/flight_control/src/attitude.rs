//! PD attitude control with tanh torque limits, skid-to-turn and saccadic
//! bank-to-turn (dissertation §5.2.3, Fig. 5-2, §5.3.4, Figs. 5-11/5-12).
//!
//! # Errors and modes
//! The navigation direction `û` (NED unit vector, (5-14)) fixes the commanded
//! azimuth `ψ_d = atan2(û_E, û_N)`; the commanded pitch is 0 and the commanded
//! roll is 0 in skid-to-turn. Attitude is read as ZYX Euler angles (ψ yaw,
//! θ pitch, φ roll) of the body(FRD)→world(NED) rotation, and the heading error
//! is `e_ψ = wrap(ψ − ψ_d)` ∈ (−π, π].
//!
//! * **Skid-to-turn** (`|e_ψ| ≤ e_bank`): the three axes are controlled
//!   independently, `P = (−Kp_x φ, −Kp_y θ, −Kp_z e_ψ)`.
//! * **Bank-to-turn** (`|e_ψ| > e_bank`, left again below `e_bank/2`): the fly
//!   rolls to `φ_d = clamp(−k_bank e_ψ, ±φ_max)` and turns with a torque about
//!   the world vertical `T_v = −Kp_z e_ψ` plus an elevation torque
//!   `T_e = −Kp_y θ`, resolved into the body pitch and yaw axes with a roll
//!   angle `φ_r`, the desired roll `φ_d` (Fig. 5-11) or the actual roll `φ`
//!   (Fig. 5-12):
//!   ```text
//!   P_x = −Kp_x (φ − φ_d)
//!   P_y =  T_e cos φ_r + T_v sin φ_r
//!   P_z = −T_e sin φ_r + T_v cos φ_r
//!   ```
//!   (the world vertical has body components `(0, sin φ, cos φ)` at zero pitch,
//!   the Euler pitch axis `(0, cos φ, −sin φ)`).
//!
//! # Damping and limits
//! The rate damping is always per body axis, `D = −K_d ω̂` with `ω̂` from the
//! rate input of [`crate::stage::ControlStage`] (`D = 0` without feedback). Per body axis
//! the commanded torque is
//! ```text
//! T_i = T_max,i · tanh((P_i + D_i) / T_max,i)
//! ```
//! so it never exceeds the maximum wing torque of Table 5-2 and equals the PD
//! law for small signals. With `Kp = ωn² J`, `Kd = 2ζωn J` a linearised axis
//! `J ë = −Kp e − Kd ė` has natural frequency ωn and damping ratio ζ.
//!
//! # Forces
//! "Applied in the body frame as if there was zero attitude error" (§5.3.2.1):
//! `F_xd = F_fwd,max ‖û_h‖ max(cos e_ψ, 0)`, `F_yd = 0`,
//! `F_zd = −(m g + F_v,max û_up)` (FRD z is down, `û_up = −û_z`). The text does
//! not say how thrust behaves while the heading is wrong; the `cos e_ψ` factor
//! (no forward push while facing away) is this project's choice.
//!
//! # Held avoidance heading
//! While the summed avoidance activation `Σσ_obs` exceeds `hold_activation`,
//! the current direction is latched; after the response ends the latched
//! direction is kept for `hold_time_s` (§5.2.3: "maintains the flight path
//! associated with the obstruction avoidance response for a short time, or
//! until another obstruction causes a response").

use fly_plant::{DerivedParams, PerAxis, Species, Wrench, STANDARD_GRAVITY};

use crate::motor_program::{AxisModel, BodyModel, MotorProgramParams, Saccade};
use haltere_frames::{check_non_negative, check_positive, BodyFrd, FieldError};
use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// Which roll angle resolves the turn torques in bank-to-turn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RollSource {
    /// The commanded roll φ_d: a reflex that assumes the roll is achieved (Fig. 5-11).
    Desired,
    /// The measured roll φ (Fig. 5-12).
    #[default]
    Actual,
}

/// Saccade (bank-to-turn) settings, §5.2.3 and §5.3.4. Angles in degrees.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SaccadeParams {
    /// Heading error above which bank-to-turn is entered, deg ("a user
    /// defined limit"; here 20°). Left again below half of it.
    pub bank_threshold_deg: f64,
    /// `k_bank` of `φ_d = −k_bank e_ψ`, deg of roll per deg of heading error.
    pub bank_gain: f64,
    /// Maximum bank angle φ_max, deg (here 45°).
    pub max_bank_deg: f64,
    /// Roll used to resolve the turn torques.
    pub roll_source: RollSource,
    /// How long the avoidance direction is held after the response, s.
    /// Not given; 0.16 s, fitted with the behaviour gains (docs/chapter5.md,
    /// "The gain fit"; first guess 0.25 s).
    pub hold_time_s: f64,
    /// `Σσ_obs` above which the avoidance direction is latched.
    pub hold_activation: f64,
    /// The motor program's settings (used in the `motor-program` saccade
    /// mode only; `crate::motor_program`).
    pub motor_program: MotorProgramParams,
}

impl Default for SaccadeParams {
    fn default() -> Self {
        Self {
            bank_threshold_deg: 20.0,
            bank_gain: 1.0,
            max_bank_deg: 45.0,
            roll_source: RollSource::Actual,
            hold_time_s: 0.16,
            hold_activation: 0.5,
            motor_program: MotorProgramParams::default(),
        }
    }
}

/// All gains and limits of the controller, SI units, per body axis (FRD).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControlParams {
    /// Proportional gains `Kp = ωn² J`, N·m/rad (Table 5-2).
    pub kp_n_m_per_rad: PerAxis,
    /// Rate (damping) gains `Kd = 2ζωn J`, N·m/(rad/s) (Table 5-2).
    pub kd_n_m_per_rad_s: PerAxis,
    /// Torque limits `T_max = J α_max`, N·m (Table 5-2).
    pub max_torque_n_m: PerAxis,
    /// Weight `m g`, N.
    pub weight_n: f64,
    /// Largest forward force `m a_h,max`, N (Table 5-2 "Max Force").
    pub max_forward_force_n: f64,
    /// Largest vertical force beyond the weight, `m a_v,max`, N.
    pub max_vertical_force_n: f64,
    pub saccade: SaccadeParams,
}

impl ControlParams {
    /// Gains of Table 5-2 for `species`, standard gravity, default saccades.
    pub fn from_derived(species: &Species, d: &DerivedParams) -> Self {
        Self {
            kp_n_m_per_rad: d.prop_gain_n_m_per_rad,
            kd_n_m_per_rad_s: d.rate_gain_n_m_per_rad_s,
            max_torque_n_m: d.max_torque_n_m,
            weight_n: species.mass_kg * STANDARD_GRAVITY,
            max_forward_force_n: d.max_force_n,
            max_vertical_force_n: d.max_vertical_force_n,
            saccade: SaccadeParams::default(),
        }
    }

    /// Every value finite; gains `≥ 0`, limits and weight `> 0`, angles in range.
    pub fn validate(&self) -> Result<(), FieldError> {
        let err = |field: &str, reason: String| FieldError::new(field, reason);
        let axes = |name: &str, v: &PerAxis, strict: bool| -> Result<(), FieldError> {
            for (axis, x) in [("roll", v.roll), ("pitch", v.pitch), ("yaw", v.yaw)] {
                let field = format!("{name}.{axis}");
                if strict {
                    check_positive(&field, x)?;
                } else {
                    check_non_negative(&field, x)?;
                }
            }
            Ok(())
        };
        axes("kp_n_m_per_rad", &self.kp_n_m_per_rad, false)?;
        axes("kd_n_m_per_rad_s", &self.kd_n_m_per_rad_s, false)?;
        axes("max_torque_n_m", &self.max_torque_n_m, true)?;
        let s = &self.saccade;
        for (field, v) in [
            ("weight_n", self.weight_n),
            ("max_forward_force_n", self.max_forward_force_n),
            ("max_vertical_force_n", self.max_vertical_force_n),
            ("saccade.bank_threshold_deg", s.bank_threshold_deg),
            ("saccade.max_bank_deg", s.max_bank_deg),
        ] {
            check_positive(field, v)?;
        }
        for (field, v) in [
            ("saccade.bank_gain", s.bank_gain),
            ("saccade.hold_time_s", s.hold_time_s),
            ("saccade.hold_activation", s.hold_activation),
        ] {
            check_non_negative(field, v)?;
        }
        s.motor_program
            .validate()
            .map_err(|e| e.within("saccade.motor_program"))?;
        if s.max_bank_deg >= 90.0 || s.bank_threshold_deg >= 180.0 {
            return Err(err(
                "saccade.max_bank_deg",
                "bank must be < 90° and the threshold < 180°".into(),
            ));
        }
        Ok(())
    }
}

/// Current turn mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TurnMode {
    SkidToTurn,
    BankToTurn,
    /// A motor-program saccade is running (`crate::motor_program`).
    Saccade,
}

/// Everything one control step produced.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ControlOutput {
    /// Commanded wing wrench, FRD (force N, torque N·m), before allocation.
    pub wrench: Wrench,
    /// Attitude (proportional) part `P` before the tanh, FRD, N·m.
    pub torque_p_n_m: BodyFrd,
    /// Damping part `D = −Kd ω̂` before the tanh, FRD, N·m.
    pub torque_d_n_m: BodyFrd,
    pub mode: TurnMode,
    /// Commanded azimuth ψ_d, rad.
    pub heading_cmd_rad: f64,
    /// `e_ψ = wrap(ψ − ψ_d)`, rad.
    pub heading_error_rad: f64,
    /// Commanded roll φ_d, rad.
    pub roll_cmd_rad: f64,
    /// ZYX Euler angles (roll φ, pitch θ, yaw ψ) of the attitude, rad.
    pub euler_rad: [f64; 3],
    /// Whether a latched avoidance direction was used.
    pub held: bool,
    /// Direction actually steered to, NED unit vector.
    pub direction: Vector3<f64>,
}

/// Wraps an angle to (−π, π].
#[inline]
pub fn wrap_pi(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let mut x = a.rem_euclid(t);
    if x > std::f64::consts::PI {
        x -= t;
    }
    x
}

/// The internal model of the motor program for a species and its Table 5-2
/// gains (`crate::motor_program`): Table 5-1 inertia, Table 5-2 `T_max`,
/// `K_d` and rotational drag, and the muscle lag of `p`.
pub fn body_model(species: &Species, d: &DerivedParams, p: &MotorProgramParams) -> BodyModel {
    let axis = |j: f64, tm: f64, kd: f64, c: f64| AxisModel {
        inertia_kg_m2: j,
        max_torque_n_m: tm,
        rate_gain_n_m_per_rad_s: kd,
        drag_n_m_per_rad2_s2: c,
        muscle_time_constant_s: p.muscle_time_constant_s,
        feedback_delay_s: p.feedback_delay_s,
    };
    let (i, tm, kd, c) = (
        &species.inertia,
        &d.max_torque_n_m,
        &d.rate_gain_n_m_per_rad_s,
        &d.rot_drag_coeff_n_m_per_rad2_s2,
    );
    BodyModel {
        roll: axis(i.ixx, tm.roll, kd.roll, c.roll),
        pitch: axis(i.iyy, tm.pitch, kd.pitch, c.pitch),
        yaw: axis(i.izz, tm.yaw, kd.yaw, c.yaw),
    }
}

/// State of the motor-program mode.
#[derive(Debug, Clone)]
struct ProgramState {
    model: BodyModel,
    running: Option<Saccade>,
    /// Heading held between saccades while the error exceeds the trigger, rad.
    hold_heading: f64,
    refractory_until_s: f64,
    last_time_s: Option<f64>,
}

/// The attitude controller of Fig. 5-2 with its saccade state.
#[derive(Debug, Clone)]
pub struct AttitudeController {
    params: ControlParams,
    mode: TurnMode,
    heading_cmd: f64,
    latched: Option<(Vector3<f64>, f64)>,
    program: Option<ProgramState>,
}

impl AttitudeController {
    /// Validates the parameters; `initial_heading_rad` is the azimuth held
    /// until a direction with a horizontal part arrives.
    pub fn new(params: ControlParams, initial_heading_rad: f64) -> Result<Self, FieldError> {
        params.validate()?;
        Ok(Self {
            params,
            mode: TurnMode::SkidToTurn,
            heading_cmd: initial_heading_rad,
            latched: None,
            program: None,
        })
    }

    /// Turns large heading errors with the motor program
    /// (`crate::motor_program`, `SaccadeMode::MotorProgram`) instead of
    /// bank-to-turn, with `model` as its internal model ([`body_model`]).
    pub fn with_motor_program(mut self, model: BodyModel) -> Self {
        self.program = Some(ProgramState {
            model,
            running: None,
            hold_heading: self.heading_cmd,
            refractory_until_s: f64::NEG_INFINITY,
            last_time_s: None,
        });
        self
    }

    /// The running motor-program saccade, if any.
    pub fn saccade(&self) -> Option<&Saccade> {
        self.program.as_ref().and_then(|p| p.running.as_ref())
    }

    pub fn params(&self) -> &ControlParams {
        &self.params
    }

    /// The current heading command ψ_d, rad (NED azimuth).
    pub fn heading_command(&self) -> f64 {
        self.heading_cmd
    }

    /// One control step.
    ///
    /// * `time_s`: simulation time (for the hold timer), s;
    /// * `attitude`: body(FRD)→world(NED);
    /// * `rate`: rate estimate for damping, FRD rad/s, or `None` (no active damping);
    /// * `direction`: navigation direction (5-14), NED (normalised here);
    /// * `avoidance_activation`: `Σσ_obs` of the nearest obstacles.
    pub fn step(
        &mut self,
        time_s: f64,
        attitude: &UnitQuaternion<f64>,
        rate: Option<&BodyFrd>,
        direction: &Vector3<f64>,
        avoidance_activation: f64,
    ) -> ControlOutput {
        let p = self.params;
        let s = p.saccade;
        // Held avoidance heading.
        let mut dir = if direction.norm() > 1e-12 {
            direction.normalize()
        } else {
            Vector3::zeros()
        };
        let mut held = false;
        if avoidance_activation > s.hold_activation && dir != Vector3::zeros() {
            self.latched = Some((dir, time_s + s.hold_time_s));
        } else if let Some((d, until)) = self.latched {
            if time_s <= until {
                dir = d;
                held = true;
            } else {
                self.latched = None;
            }
        }
        let horiz = (dir.x * dir.x + dir.y * dir.y).sqrt();
        if horiz > 1e-6 {
            self.heading_cmd = dir.y.atan2(dir.x);
        }
        let (roll, pitch, yaw) = attitude.euler_angles();
        let e_psi = wrap_pi(yaw - self.heading_cmd);
        let kp = p.kp_n_m_per_rad;
        let mut damping_gain = 1.0;
        let (roll_cmd, tp) = if let Some(prog) = self.program.as_mut() {
            let mp = &s.motor_program;
            // The wrench is held until the next step: assume the last interval.
            let h = prog.last_time_s.map_or(1e-3, |l| (time_s - l).max(0.0));
            prog.last_time_s = Some(time_s);
            if let Some(sac) = prog.running {
                if time_s >= sac.end_s() {
                    prog.running = None;
                    prog.refractory_until_s = time_s + mp.refractory_s;
                }
            }
            let trigger = mp.trigger_deg.to_radians();
            if prog.running.is_none() && time_s >= prog.refractory_until_s && e_psi.abs() > trigger
            {
                let sac = Saccade::plan(mp, &prog.model, time_s, -e_psi);
                // After it, the heading is held at the saccade's aim.
                prog.hold_heading = wrap_pi(yaw + sac.sign * sac.amplitude_rad);
                prog.running = Some(sac);
            }
            match prog.running {
                Some(sac) => {
                    self.mode = TurnMode::Saccade;
                    damping_gain = mp.feedback_gain;
                    let (a, b) = (time_s - sac.start_s, time_s - sac.start_s + h);
                    let tm = p.max_torque_n_m;
                    let k = mp.drive;
                    let t_v = sac.sign * sac.yaw.command(a, b) * k * tm.yaw;
                    let roll_p = if a < sac.roll.end_s() {
                        sac.sign * sac.roll.command(a, b) * k * tm.roll
                    } else {
                        -mp.roll_return_gain * kp.roll * roll
                    };
                    let pitch_p = if a < sac.pitch.end_s() {
                        sac.pitch.command(a, b) * k * tm.pitch
                    } else {
                        -kp.pitch * pitch
                    };
                    // The turn torque about the body yaw axis. (Resolved
                    // about the world vertical with the roll, as bank-to-turn
                    // does, the braking half acts at a larger roll than the
                    // accelerating half and leaves a nose-down pitch rate.)
                    (0.0, BodyFrd::new(roll_p, pitch_p, t_v))
                }
                None => {
                    // Between saccades the heading is held where the last
                    // one ended (Schilstra and van Hateren: the heading is
                    // nearly constant between saccades); the command is
                    // followed by saccades only.
                    self.mode = TurnMode::SkidToTurn;
                    let e = wrap_pi(yaw - prog.hold_heading);
                    (
                        0.0,
                        BodyFrd::new(
                            -s.motor_program.roll_return_gain * kp.roll * roll,
                            -kp.pitch * pitch,
                            -kp.yaw * e,
                        ),
                    )
                }
            }
        } else {
            self.implicit_torque(e_psi, roll, pitch)
        };
        let kd = p.kd_n_m_per_rad_s.to_vector() * damping_gain;
        let td = rate.map_or(BodyFrd::zeros(), |w| {
            if self.mode == TurnMode::Saccade {
                // During a motor-program turn the pitch damping acts on the
                // pitch rate a level turn needs, q = r tan φ (Euler
                // kinematics: θ̇ = q cos φ − r sin φ), not on q itself.
                let coordinated = BodyFrd::new(w.x, w.y - w.z * roll.tan(), w.z);
                -kd.component_mul(&coordinated)
            } else {
                -kd.component_mul(w)
            }
        });
        let tmax = p.max_torque_n_m.to_vector();
        let sum = tp + td;
        let torque = BodyFrd::from_fn(|i, _| tmax[i] * (sum[i] / tmax[i]).tanh());
        let up = -dir.z;
        let force = BodyFrd::new(
            p.max_forward_force_n * horiz * e_psi.cos().max(0.0),
            0.0,
            -(p.weight_n + p.max_vertical_force_n * up),
        );
        ControlOutput {
            wrench: Wrench::new(force, torque),
            torque_p_n_m: tp,
            torque_d_n_m: td,
            mode: self.mode,
            heading_cmd_rad: self.heading_cmd,
            heading_error_rad: e_psi,
            roll_cmd_rad: roll_cmd,
            euler_rad: [roll, pitch, yaw],
            held,
            direction: dir,
        }
    }

    /// The dissertation's skid-to-turn / bank-to-turn law (module docs):
    /// the commanded roll and the proportional torque `P`.
    fn implicit_torque(&mut self, e_psi: f64, roll: f64, pitch: f64) -> (f64, BodyFrd) {
        let p = self.params;
        let s = p.saccade;
        let thr = s.bank_threshold_deg.to_radians();
        self.mode = match self.mode {
            TurnMode::SkidToTurn if e_psi.abs() > thr => TurnMode::BankToTurn,
            TurnMode::BankToTurn if e_psi.abs() < 0.5 * thr => TurnMode::SkidToTurn,
            m => m,
        };
        let kp = p.kp_n_m_per_rad;
        match self.mode {
            // (`Saccade` is the motor program's, which does not come here.)
            TurnMode::SkidToTurn | TurnMode::Saccade => (
                0.0,
                BodyFrd::new(-kp.roll * roll, -kp.pitch * pitch, -kp.yaw * e_psi),
            ),
            TurnMode::BankToTurn => {
                let max_bank = s.max_bank_deg.to_radians();
                let phi_d = (-s.bank_gain * e_psi).clamp(-max_bank, max_bank);
                let phi_r = match s.roll_source {
                    RollSource::Desired => phi_d,
                    RollSource::Actual => roll,
                };
                let (sr, cr) = phi_r.sin_cos();
                let t_v = -kp.yaw * e_psi;
                let t_e = -kp.pitch * pitch;
                (
                    phi_d,
                    BodyFrd::new(
                        -kp.roll * (roll - phi_d),
                        t_e * cr + t_v * sr,
                        -t_e * sr + t_v * cr,
                    ),
                )
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use fly_plant::AttitudeLoopDesign;

    fn params() -> ControlParams {
        let sp = Species::calliphora_vicina();
        let d = sp.derive(&AttitudeLoopDesign::default()).unwrap();
        ControlParams::from_derived(&sp, &d)
    }

    #[test]
    fn small_signal_law_is_the_pd_law_with_design_frequency_and_damping() {
        let p = params();
        let sp = Species::calliphora_vicina();
        let j = [sp.inertia.ixx, sp.inertia.iyy, sp.inertia.izz];
        let kp = p.kp_n_m_per_rad.to_vector();
        let kd = p.kd_n_m_per_rad_s.to_vector();
        for i in 0..3 {
            let wn = (kp[i] / j[i]).sqrt();
            let zeta = kd[i] / (2.0 * (kp[i] * j[i]).sqrt());
            assert_relative_eq!(wn, std::f64::consts::TAU * 5.0, max_relative = 1e-12);
            assert_relative_eq!(zeta, 0.5, max_relative = 1e-12);
        }
        // A 0.1 mrad yaw error and a small roll rate give −Kp e − Kd ω to 1e-7.
        let mut c = AttitudeController::new(p, 0.0).unwrap();
        let q = UnitQuaternion::from_euler_angles(0.0, 0.0, 1e-4);
        let w = BodyFrd::new(1e-3, 0.0, 0.0);
        let out = c.step(0.0, &q, Some(&w), &Vector3::x(), 0.0);
        let expect = BodyFrd::new(-kd[0] * 1e-3, 0.0, -kp[2] * 1e-4);
        assert_relative_eq!(out.wrench.torque_body_n_m, expect, max_relative = 1e-6);
        assert_eq!(out.mode, TurnMode::SkidToTurn);
    }

    #[test]
    fn torques_never_exceed_the_wing_limit() {
        let p = params();
        let mut c = AttitudeController::new(p, 0.0).unwrap();
        let q = UnitQuaternion::from_euler_angles(1.0, -1.2, 3.0);
        let w = BodyFrd::new(1e3, -1e3, 1e3);
        let out = c.step(0.0, &q, Some(&w), &Vector3::new(-1.0, -1.0, 0.0), 0.0);
        let t = out.wrench.torque_body_n_m;
        let m = p.max_torque_n_m.to_vector();
        for i in 0..3 {
            assert!(t[i].abs() <= m[i] && t[i].abs() > 0.99 * m[i], "{i}: {t:?}");
        }
    }

    #[test]
    fn bank_to_turn_turns_about_the_world_vertical_with_actual_roll() {
        let mut p = params();
        p.saccade.roll_source = RollSource::Actual;
        let mut c = AttitudeController::new(p, 0.0).unwrap();
        // Rolled 30° right, level pitch, heading north, commanded east (90° right turn).
        let phi = 30f64.to_radians();
        let q = UnitQuaternion::from_euler_angles(phi, 0.0, 0.0);
        let out = c.step(0.0, &q, None, &Vector3::y(), 0.0);
        assert_eq!(out.mode, TurnMode::BankToTurn);
        assert_relative_eq!(out.roll_cmd_rad, 45f64.to_radians(), epsilon = 1e-12);
        // Pitch/yaw part of P, mapped to the world: purely vertical (down = right turn).
        let py = BodyFrd::new(0.0, out.torque_p_n_m.y, out.torque_p_n_m.z);
        let world = q * py;
        assert!(world.z > 0.0);
        assert!(world.x.abs() < 1e-12 * world.norm() && world.y.abs() < 1e-9 * world.norm());
        // With the desired roll the resolution uses 45°, not the actual 30°.
        p.saccade.roll_source = RollSource::Desired;
        let mut c = AttitudeController::new(p, 0.0).unwrap();
        let out = c.step(0.0, &q, None, &Vector3::y(), 0.0);
        let world = q * BodyFrd::new(0.0, out.torque_p_n_m.y, out.torque_p_n_m.z);
        assert!(world.y.abs() > 1e-3 * world.norm());
        // Hysteresis: leaves bank-to-turn only below half the threshold.
        let q = UnitQuaternion::from_euler_angles(0.0, 0.0, 90f64.to_radians() - 0.25);
        assert_eq!(
            c.step(0.1, &q, None, &Vector3::y(), 0.0).mode,
            TurnMode::BankToTurn
        );
        let q = UnitQuaternion::from_euler_angles(0.0, 0.0, 90f64.to_radians() - 0.1);
        assert_eq!(
            c.step(0.2, &q, None, &Vector3::y(), 0.0).mode,
            TurnMode::SkidToTurn
        );
    }

    #[test]
    fn avoidance_direction_is_held_then_released() {
        let p = params();
        let mut c = AttitudeController::new(p, 0.0).unwrap();
        let q = UnitQuaternion::identity();
        let away = Vector3::new(0.0, 1.0, 0.0);
        c.step(0.0, &q, None, &away, 2.0);
        let out = c.step(0.1, &q, None, &Vector3::x(), 0.0);
        assert!(out.held);
        assert_relative_eq!(out.heading_cmd_rad, std::f64::consts::FRAC_PI_2);
        let out = c.step(0.1 + p.saccade.hold_time_s, &q, None, &Vector3::x(), 0.0);
        assert!(!out.held);
        assert_relative_eq!(out.heading_cmd_rad, 0.0);
    }

    #[test]
    fn forces_follow_the_navigation_vector() {
        let p = params();
        let mut c = AttitudeController::new(p, 0.0).unwrap();
        let q = UnitQuaternion::identity();
        let out = c.step(0.0, &q, None, &Vector3::x(), 0.0);
        assert_relative_eq!(out.wrench.force_body_n.x, p.max_forward_force_n);
        assert_relative_eq!(out.wrench.force_body_n.z, -p.weight_n);
        let out = c.step(0.0, &q, None, &Vector3::new(0.0, 0.0, -1.0), 0.0);
        assert_relative_eq!(out.wrench.force_body_n.x, 0.0);
        assert_relative_eq!(
            out.wrench.force_body_n.z,
            -p.weight_n - p.max_vertical_force_n
        );
        assert_eq!(out.wrench.force_body_n.y, 0.0);
    }

    #[test]
    fn bad_gains_are_refused_by_name() {
        let mut p = params();
        p.kd_n_m_per_rad_s.pitch = f64::INFINITY;
        let e = AttitudeController::new(p, 0.0).unwrap_err();
        assert_eq!(e.field, "kd_n_m_per_rad_s.pitch");
        let mut p = params();
        p.max_torque_n_m.yaw = -1.0;
        assert_eq!(
            AttitudeController::new(p, 0.0).unwrap_err().field,
            "max_torque_n_m.yaw"
        );
    }
}
