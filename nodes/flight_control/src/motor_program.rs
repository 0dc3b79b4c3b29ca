//! A saccade motor program: a feed-forward torque sequence beside the
//! dissertation's implicit bank-to-turn ([`crate::attitude`]). This goes
//! beyond the text; the dissertation's saccades stay the default
//! ([`SaccadeMode::Implicit`]).
//!
//! # Why
//! §5.2.2: "the saccade … was not modeled explicitly, but was instead allowed
//! to occur as an implicit part of the obstruction avoidance response". With
//! Table 5-2's 5 Hz, ζ = 0.5 attitude loop a heading step gives a rate pulse
//! whose half-height width is 69 ms whatever the angle, so the implicit turns
//! last three times the 20–30 ms of Table 5-1. §2.4.1 cites Bender and
//! Dickinson [46]: "the time course of the saccade is determined by a
//! feed-forward motor program that is influenced, but not precisely
//! structured, by mechanosensory feedback", and more haltere feedback makes
//! saccades smaller. Schilstra and van Hateren [53] (Fig. 5-13) show the
//! shape: a yaw turn with a slight pitch up and a roll towards the centre of
//! the turn that rises fast and decays much more slowly.
//!
//! # The program
//! A saccade fires when the heading error `|e_ψ|` exceeds `trigger_deg` and
//! the previous saccade ended at least `refractory_s` ago. Its amplitude is
//! `A = min(|e_ψ|, max_amplitude_deg)` towards the commanded heading. Each of
//! three axes then runs an open-loop biphasic (bang-bang) torque command,
//! `u = +1` for `t₁`, `−1` for `t₂`, then 0, in units of `drive · T_max`:
//!
//! * yaw about the world vertical, amplitude `A`, resolved into body pitch and
//!   yaw with the measured roll (as bank-to-turn, Fig. 5-12);
//! * roll towards the turn centre, amplitude `min(roll_per_yaw · A, max_roll_deg)`;
//! * pitch nose up, amplitude `pitch_per_yaw · A`.
//!
//! The haltere damping `D = −g K_d ω̂` acts throughout, with
//! `g = feedback_gain` during the program, and the sum passes the usual
//! `T_max tanh(·/T_max)` limit; the pitch damping acts on `q − r tan φ`, the
//! pitch rate a level turn needs. After an axis's program the PD loop of
//! §5.2.3 takes it back: roll and pitch return to zero at the loop's 5 Hz
//! (slowly: the roll decays more slowly than the program raised it), and the
//! heading is held at the saccade's aim (its start heading plus the signed
//! amplitude, which mends what the open-loop turn missed by): between
//! saccades the PD does not
//! follow the command, only the next saccade does (the heading of a blowfly
//! is nearly constant between saccades [53]).
//!
//! # Timing from an internal model
//! `t₁, t₂` come from a one-axis model of the fly with the nominal feedback,
//! `J ω̇ = T − C |ω| ω`, `τ Ṫ = T_cmd − T`,
//! `T_cmd = T_max tanh((u · drive · T_max − K_d ω)/T_max)` (Table 5-1 inertia,
//! Table 5-2 `T_max`, `K_d`, drag `C`, the muscle lag τ of §5.3.3): braking
//! ends when the lagged torque still in the muscles would bring the rate to
//! zero (`ω + T τ/J ≤ 0`), and `t₁` is found by bisection so that the model
//! turns by the amplitude. The program does not look at the rate while it
//! runs; feedback only acts through `D`. So a feedback gain above the
//! nominal one brakes the turn more and gives smaller saccades, a lower one
//! larger saccades — Bender and Dickinson's finding.

use haltere_frames::{check_non_negative, check_positive, FieldError};
use serde::{Deserialize, Serialize};

/// How large heading errors are turned.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SaccadeMode {
    /// The dissertation's bank-to-turn of §5.2.3 (Figs. 5-11/5-12).
    #[default]
    Implicit,
    /// The feed-forward motor program of this module.
    MotorProgram,
}

impl SaccadeMode {
    pub fn name(self) -> &'static str {
        match self {
            SaccadeMode::Implicit => "implicit",
            SaccadeMode::MotorProgram => "motor-program",
        }
    }
}

/// Settings of the motor program (module docs). Angles in degrees.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MotorProgramParams {
    /// Heading error above which a saccade fires, deg (6°: the smallest
    /// saccades then last about 20 ms).
    pub trigger_deg: f64,
    /// Largest amplitude of one saccade, deg (Table 5-1: "< 50").
    pub max_amplitude_deg: f64,
    /// Feed-forward torque in units of `T_max`, before the tanh limit.
    pub drive: f64,
    /// Shortest time from the end of one saccade to the next, s.
    pub refractory_s: f64,
    /// Roll towards the turn centre per degree of yaw.
    pub roll_per_yaw: f64,
    /// Largest programmed roll, deg.
    pub max_roll_deg: f64,
    /// Pitch up per degree of yaw.
    pub pitch_per_yaw: f64,
    /// Multiplier of the roll stiffness `K_p` after a program's roll and
    /// between saccades (1: the Table 5-2 loop). Below 1 the roll returns
    /// more slowly than the program raised it, as Fig. 5-13 shows.
    pub roll_return_gain: f64,
    /// Multiplier of the haltere damping `K_d` while a program runs (1: the
    /// nominal feedback the program's timing assumes).
    pub feedback_gain: f64,
    /// Muscle lag τ of the internal model, s (§5.3.3: one stroke period,
    /// 1/150 s; the plant's own).
    pub muscle_time_constant_s: f64,
    /// Delay δ of the rate feedback in the internal model, s. The haltere
    /// decoders publish one cycle-mean rate per stroke, so the damping acts on
    /// a rate about one stroke old (1/150 s); 0 models a rate gyro without lag.
    pub feedback_delay_s: f64,
}

impl Default for MotorProgramParams {
    fn default() -> Self {
        Self {
            trigger_deg: 6.0,
            max_amplitude_deg: 45.0,
            drive: 2.0,
            refractory_s: 0.04,
            roll_per_yaw: 0.5,
            max_roll_deg: 25.0,
            pitch_per_yaw: 0.2,
            roll_return_gain: 0.5,
            feedback_gain: 1.0,
            muscle_time_constant_s: 1.0 / 150.0,
            feedback_delay_s: 1.0 / 150.0,
        }
    }
}

impl MotorProgramParams {
    pub fn validate(&self) -> Result<(), FieldError> {
        for (field, v) in [
            ("trigger_deg", self.trigger_deg),
            ("max_amplitude_deg", self.max_amplitude_deg),
            ("drive", self.drive),
        ] {
            check_positive(field, v)?;
        }
        for (field, v) in [
            ("refractory_s", self.refractory_s),
            ("roll_per_yaw", self.roll_per_yaw),
            ("max_roll_deg", self.max_roll_deg),
            ("pitch_per_yaw", self.pitch_per_yaw),
            ("roll_return_gain", self.roll_return_gain),
            ("feedback_gain", self.feedback_gain),
            ("muscle_time_constant_s", self.muscle_time_constant_s),
            ("feedback_delay_s", self.feedback_delay_s),
        ] {
            check_non_negative(field, v)?;
        }
        if self.max_amplitude_deg >= 180.0 || self.max_roll_deg >= 90.0 {
            return Err(FieldError::new(
                "max_amplitude_deg",
                "the amplitude must be < 180° and the roll < 90°",
            ));
        }
        Ok(())
    }
}

/// The one-axis internal model (module docs), SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisModel {
    /// Moment of inertia, kg·m².
    pub inertia_kg_m2: f64,
    /// `T_max`, N·m.
    pub max_torque_n_m: f64,
    /// Nominal rate gain `K_d`, N·m/(rad/s).
    pub rate_gain_n_m_per_rad_s: f64,
    /// Rotational drag `C`, N·m/(rad/s)².
    pub drag_n_m_per_rad2_s2: f64,
    /// Muscle lag τ, s.
    pub muscle_time_constant_s: f64,
    /// Delay δ of the rate the damping acts on, s.
    pub feedback_delay_s: f64,
}

/// Step of the internal model, s.
const MODEL_DT_S: f64 = 1e-4;

/// Timing of one axis's biphasic command: accelerate for `t1`, brake for `t2`, s.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AxisPlan {
    pub t1_s: f64,
    pub t2_s: f64,
    /// Angle the internal model turns by, rad.
    pub model_angle_rad: f64,
}

impl AxisPlan {
    pub const NONE: AxisPlan = AxisPlan {
        t1_s: 0.0,
        t2_s: 0.0,
        model_angle_rad: 0.0,
    };

    pub fn end_s(&self) -> f64 {
        self.t1_s + self.t2_s
    }

    /// Mean of `u` over `[a, b]` (time since the program's start, s):
    /// +1 while accelerating, −1 while braking, 0 after.
    pub fn command(&self, a: f64, b: f64) -> f64 {
        if b <= a {
            return if a < self.t1_s {
                1.0
            } else if a < self.end_s() {
                -1.0
            } else {
                0.0
            };
        }
        let overlap = |lo: f64, hi: f64| (b.min(hi) - a.max(lo)).max(0.0);
        (overlap(0.0, self.t1_s) - overlap(self.t1_s, self.end_s())) / (b - a)
    }
}

/// The rates of the last `n` model steps: what a delayed feedback sees.
struct DelayLine {
    buf: std::collections::VecDeque<f64>,
    n: usize,
    sum: f64,
}

impl DelayLine {
    fn new(n: usize) -> Self {
        Self {
            buf: std::collections::VecDeque::with_capacity(n + 1),
            n,
            sum: 0.0,
        }
    }

    /// Stores `w` and returns the rate `n` steps ago (0 before the start).
    fn push(&mut self, w: f64) -> f64 {
        if self.n == 0 {
            return w;
        }
        self.buf.push_back(w);
        self.sum += w;
        if self.buf.len() > self.n {
            let old = self.buf.pop_front().unwrap_or(0.0);
            self.sum -= old;
            old
        } else {
            0.0
        }
    }

    /// `∫ω dt` over the rates still in the line.
    fn integral(&self, dt: f64) -> f64 {
        self.sum * dt
    }
}

impl AxisModel {
    /// The model run with acceleration for `t1`: the braking time and the
    /// angle turned (module docs). The damping acts on the rate `δ` ago,
    /// `−K_d ω(t − δ)`; braking ends when the angular momentum still to come
    /// from the lagged muscle torque and from the damping of the last `δ`
    /// brings the rate to zero: `J ω + T τ − K_d ∫ω dt|_{t−δ..t} ≤ 0`.
    pub fn run(&self, t1: f64, drive: f64) -> AxisPlan {
        let (j, tm, kd, c, tau) = (
            self.inertia_kg_m2,
            self.max_torque_n_m,
            self.rate_gain_n_m_per_rad_s,
            self.drag_n_m_per_rad2_s2,
            self.muscle_time_constant_s,
        );
        let dt = MODEL_DT_S;
        let mut past = DelayLine::new((self.feedback_delay_s / dt).round() as usize);
        let (mut w, mut a, mut torque) = (0.0f64, 0.0f64, 0.0f64);
        let mut brake_end: Option<f64> = None;
        let mut t = 0.0;
        while t < 1.0 {
            let u = if t < t1 {
                1.0
            } else if brake_end.is_none() {
                if j * w + torque * tau - kd * past.integral(dt) <= 0.0 {
                    brake_end = Some(t);
                    0.0
                } else {
                    -1.0
                }
            } else {
                0.0
            };
            let w_fb = past.push(w);
            let cmd = tm * ((u * drive * tm - kd * w_fb) / tm).tanh();
            if tau > 0.0 {
                torque += dt * (cmd - torque) / tau;
            } else {
                torque = cmd;
            }
            w += dt * (torque - c * w.abs() * w) / j;
            a += dt * w;
            t += dt;
            if let Some(e) = brake_end {
                if w <= 0.0 || t > e + 5.0 * tau + self.feedback_delay_s + 0.01 {
                    break;
                }
            }
        }
        AxisPlan {
            t1_s: t1,
            t2_s: brake_end.unwrap_or(t) - t1,
            model_angle_rad: a,
        }
    }

    /// The plan that turns the model by `angle_rad` (≥ 0): bisection on `t₁`.
    pub fn plan(&self, angle_rad: f64, drive: f64) -> AxisPlan {
        if angle_rad <= 0.0 {
            return AxisPlan::NONE;
        }
        let (mut lo, mut hi) = (0.0, 0.2);
        let top = self.run(hi, drive);
        if top.model_angle_rad <= angle_rad {
            return top;
        }
        for _ in 0..30 {
            let mid = 0.5 * (lo + hi);
            if self.run(mid, drive).model_angle_rad < angle_rad {
                lo = mid;
            } else {
                hi = mid;
            }
            if hi - lo < 1e-6 {
                break;
            }
        }
        self.run(0.5 * (lo + hi), drive)
    }
}

/// The internal models of the three body axes (roll, pitch, yaw).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyModel {
    pub roll: AxisModel,
    pub pitch: AxisModel,
    pub yaw: AxisModel,
}

/// One running saccade.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Saccade {
    /// Start time, s.
    pub start_s: f64,
    /// +1 for a right turn (ψ increasing, NED), −1 for a left turn.
    pub sign: f64,
    /// Programmed heading change, rad (≥ 0).
    pub amplitude_rad: f64,
    pub yaw: AxisPlan,
    pub roll: AxisPlan,
    pub pitch: AxisPlan,
}

impl Saccade {
    /// Plans a saccade of `|heading_change_rad|` (clamped to the largest
    /// amplitude) in its direction, starting at `start_s`.
    pub fn plan(
        p: &MotorProgramParams,
        model: &BodyModel,
        start_s: f64,
        heading_change_rad: f64,
    ) -> Self {
        let amplitude = heading_change_rad
            .abs()
            .min(p.max_amplitude_deg.to_radians());
        let roll = (p.roll_per_yaw * amplitude).min(p.max_roll_deg.to_radians());
        Self {
            start_s,
            sign: if heading_change_rad >= 0.0 { 1.0 } else { -1.0 },
            amplitude_rad: amplitude,
            yaw: model.yaw.plan(amplitude, p.drive),
            roll: model.roll.plan(roll, p.drive),
            pitch: model.pitch.plan(p.pitch_per_yaw * amplitude, p.drive),
        }
    }

    /// When the last axis's command ends, s.
    pub fn end_s(&self) -> f64 {
        self.start_s
            + self
                .yaw
                .end_s()
                .max(self.roll.end_s())
                .max(self.pitch.end_s())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn yaw_model() -> AxisModel {
        // Table 5-1 / 5-2 yaw axis of Calliphora (see fly_plant::derived).
        let j = 8.8e-10;
        let wn = std::f64::consts::TAU * 5.0;
        AxisModel {
            inertia_kg_m2: j,
            max_torque_n_m: j * 1.2e5f64.to_radians(),
            rate_gain_n_m_per_rad_s: 2.0 * 0.5 * wn * j,
            drag_n_m_per_rad2_s2: 7.56e-10,
            muscle_time_constant_s: 1.0 / 150.0,
            feedback_delay_s: 0.0,
        }
    }

    #[test]
    fn the_plan_turns_the_model_by_the_amplitude_and_stops() {
        let m = yaw_model();
        let mut last = 0.0;
        for deg in [5.0, 15.0, 30.0, 45.0] {
            let a = f64::to_radians(deg);
            let p = m.plan(a, 1.5);
            // Within the model's own step: braking ends on a 0.1 ms grid.
            assert!(
                (p.model_angle_rad - a).abs() < 0.02 * a + 1e-3,
                "{deg}: {p:?}"
            );
            assert!(p.t1_s > last && p.t2_s > 0.0, "{deg}: {p:?}");
            last = p.t1_s;
            // Bang-bang at the Table 5-1 acceleration is the lower bound of
            // the duration, 2 √(A/α).
            let bound = 2.0 * (a / 1.2e5f64.to_radians()).sqrt();
            assert!(p.end_s() > bound, "{deg}: {} < {bound}", p.end_s());
        }
    }

    #[test]
    fn the_command_is_the_mean_of_the_biphasic_sequence() {
        let p = AxisPlan {
            t1_s: 0.010,
            t2_s: 0.006,
            model_angle_rad: 0.0,
        };
        assert_eq!(p.command(0.0, 0.001), 1.0);
        assert!((p.command(0.0095, 0.0105) - 0.0).abs() < 1e-12);
        assert!((p.command(0.012, 0.013) + 1.0).abs() < 1e-12);
        assert!((p.command(0.0155, 0.0165) + 0.5).abs() < 1e-9);
        assert_eq!(p.command(0.02, 0.021), 0.0);
    }

    #[test]
    fn bad_settings_are_refused_by_name() {
        let p = MotorProgramParams {
            drive: 0.0,
            ..Default::default()
        };
        assert_eq!(p.validate().unwrap_err().field, "drive");
        let p = MotorProgramParams {
            feedback_gain: f64::NAN,
            ..Default::default()
        };
        assert_eq!(p.validate().unwrap_err().field, "feedback_gain");
    }
}
