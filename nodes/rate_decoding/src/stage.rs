//! The rate-decoding stage: `haltere_msgs/HaltereAfferents` in (both sides),
//! a haltere-measured `sensor_msgs/Imu` (REP-145) and its
//! `haltere_msgs/HaltereRateCycle` out, once per stroke cycle.
//!
//! The `rate_decoding` node wraps it for DDS and the embedded closed loop
//! (`flight_sim`) calls it in-process with the same messages.
//!
//! # Stroke-cycle assembly ([`CycleAssembler`])
//! The two sides of a cycle arrive as separate messages, in any order. A
//! cycle is decoded once both sides are there. An older cycle still missing
//! a side then never completes and is dropped. A cycle index that goes
//! backwards means the sensing side restarted: the decoder restarts too. A
//! gap in the cycle indices restarts the decoder (its state would straddle
//! the gap). Each step's start state is the previous step's end state,
//! across messages; at rest before cycle 0.
//!
//! # Time
//! Step k of a message is at haltere time `t = c·T + φ₀/ωh + k·dt`; the
//! haltere clock's zero in sim time is `stamp − round(t₀·10⁹)` ns.
//!
//! # Output
//! `header.stamp` = the middle of the stroke cycle; `angular_velocity` = the
//! decoded body rates, FRD → FLU once (`haltere_frames`), then rotated by the
//! mounting rotation ([`Mounting`]) into the robot's frame; orientation
//! marked unknown; `linear_acceleration` = what the afferents carry (when
//! `pass_linear_acceleration`), else marked not provided.
//!
//! # Covariance
//! `angular_velocity_covariance` = R Σ Rᵀ, R the mounting rotation, Σ
//! diagonal in the body frame: the decoder's measured error variance at the
//! decoded rate and the change of the reading from the previous cycle
//! ([`crate::covariance::ErrorModel`], measured once per process and
//! settings when the stage is built), or
//! `angular_velocity_variance` on every axis when that is ≥ 0. A cycle whose
//! raw (unfiltered) reading is beyond the decoder's full-scale range on any
//! axis is saturated: each diagonal term is raised by the square of that
//! axis's range, and the cycle is counted (`saturated_cycles` in
//! `/diagnostics`).

use std::collections::BTreeMap;

use std::sync::{Arc, Mutex, OnceLock};

use haltere_frames::{check_finite, BodyFrd, FieldError};
use haltere_msgs::stamp_guard::{StampGuard, StampRejected};
use haltere_msgs::validate::check_stamp;
use haltere_msgs::{
    DiagnosticStatus, HaltereAfferents, HaltereRateCycle, Header, Imu, KeyValue, Time, Vector3,
};
use haltere_sensing::campaniform::CampaniformParams;
use haltere_sensing::integrator::side_index;
use haltere_sensing::stage::settings_hash;
use haltere_sensing::{HaltereParams, HaltereState};
use nalgebra::{Matrix3, Rotation3};
use serde::{Deserialize, Serialize};

use crate::covariance::{ErrorModel, ErrorModelSpec};
use crate::{
    build_decoder, AfferentStep, Calibration, CycleEstimate, DecoderKind, RateDecoder, SideSample,
};

/// Parameters of the decoding stage (the `rate_decoding` node's, less ROS).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DecodingParams {
    /// The haltere pair the afferents come from; must equal the sensing side's.
    pub haltere: HaltereParams,
    /// The campaniform fields, for the calibration.
    pub campaniform: CampaniformParams,
    /// Which decoder (see [`DecoderKind`]); `calibrated` by default (the
    /// gyro product), `campaniform` for the dissertation's printed (4-6)/(4-7).
    pub decoder: DecoderKind,
    /// Output the muscle-filtered estimate (§5.3.3) instead of the raw one.
    pub muscle_filter: bool,
    /// `header.frame_id` of the output (REP-145: the sensor frame).
    pub frame_id: String,
    /// Diagonal of `angular_velocity_covariance`, (rad/s)², before the
    /// mounting rotation; < 0: the decoder's measured error at the decoded
    /// rate (module docs, "Covariance").
    pub angular_velocity_variance: f64,
    /// Pass on the input Imu's `linear_acceleration` carried by the afferents.
    pub pass_linear_acceleration: bool,
    /// Mounting rotation `[roll, pitch, yaw]`, rad: the orientation of the
    /// haltere gyro's body frame (the fly's FLU) in the robot's frame
    /// `frame_id`, as a URDF joint's `rpy` (see [`Mounting`]).
    pub mounting_rpy: [f64; 3],
}

impl Default for DecodingParams {
    fn default() -> Self {
        Self {
            haltere: HaltereParams::default(),
            campaniform: CampaniformParams::default(),
            // The gyro product's decoder; the science commands choose the
            // printed (4-6)/(4-7) themselves (`SimConfig`, the CLI).
            decoder: DecoderKind::Calibrated,
            muscle_filter: false,
            frame_id: "base_link".into(),
            angular_velocity_variance: -1.0,
            pass_linear_acceleration: true,
            mounting_rpy: [0.0; 3],
        }
    }
}

impl DecodingParams {
    pub fn validate(&self) -> Result<(), FieldError> {
        self.haltere.validate().map_err(|e| e.within("haltere"))?;
        self.campaniform
            .validate()
            .map_err(|e| e.within("campaniform"))?;
        if self.frame_id.trim().is_empty() {
            return Err(FieldError::new("frame_id", "must not be empty (REP-145)"));
        }
        check_finite("angular_velocity_variance", self.angular_velocity_variance)?;
        Mounting::from_rpy(self.mounting_rpy)?;
        Ok(())
    }
}

/// The mounting rotation: the gyro's output, in the fly's body frame (FLU,
/// REP-103), into the robot's frame `frame_id`:
///
/// ```text
/// ω_robot = R ω_body,   Σ_robot = R Σ_body Rᵀ,   R = Rz(yaw) · Ry(pitch) · Rx(roll)
/// ```
///
/// `[roll, pitch, yaw]` (rad) is the orientation of the gyro in the robot's
/// frame, as a URDF joint's `rpy` or tf2's `setRPY` (fixed axes x, y, z;
/// nalgebra's `from_euler_angles`), and R the rotation from the gyro's frame
/// to the robot's, `v_robot = q * v_gyro` in the quaternion convention of
/// `haltere_frames` (Hamilton). E.g. a gyro mounted yawed by +90° (its x
/// axis along the robot's y): body roll rate (1, 0, 0) reads (0, 1, 0) in
/// the robot's frame. `[0, 0, 0]` (the default) is the identity and leaves
/// the output bit for bit as it was.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mounting {
    /// `None`: the identity (no arithmetic at all).
    rotation: Option<Rotation3<f64>>,
}

impl Mounting {
    /// From `[roll, pitch, yaw]`, rad; each must be finite.
    pub fn from_rpy(rpy: [f64; 3]) -> Result<Self, FieldError> {
        for (i, x) in rpy.iter().enumerate() {
            if !x.is_finite() {
                return Err(FieldError::new(
                    "mounting_rpy",
                    format!(
                        "must be 3 finite angles [roll, pitch, yaw] in rad; element {i} is {x}"
                    ),
                ));
            }
        }
        Ok(Self {
            rotation: (rpy != [0.0; 3])
                .then(|| Rotation3::from_euler_angles(rpy[0], rpy[1], rpy[2])),
        })
    }

    /// The rotation matrix R.
    pub fn matrix(&self) -> Matrix3<f64> {
        self.rotation
            .map_or_else(Matrix3::identity, |r| *r.matrix())
    }

    /// R ω (FLU in, robot frame out).
    pub fn rotate(&self, w: Vector3) -> Vector3 {
        match &self.rotation {
            None => w,
            Some(r) => {
                let v = r * nalgebra::Vector3::new(w.x, w.y, w.z);
                Vector3 {
                    x: v.x,
                    y: v.y,
                    z: v.z,
                }
            }
        }
    }

    /// R Σ Rᵀ of a row-major 3 × 3 covariance (`sensor_msgs/Imu` layout).
    pub fn rotate_covariance(&self, c: [f64; 9]) -> [f64; 9] {
        match &self.rotation {
            None => c,
            Some(r) => {
                let m = r.matrix() * Matrix3::from_row_slice(&c) * r.matrix().transpose();
                std::array::from_fn(|k| m[(k / 3, k % 3)])
            }
        }
    }
}

/// Why an afferents message was rejected; the stage keeps its state.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AfferentsRejected {
    #[error("{0}")]
    Invalid(String),
    #[error(
        "decoder '{0}' decodes the deflection θ, but the afferents carry none: \
         start haltere_sensing with include_deflection:=true"
    )]
    NoDeflection(&'static str),
    /// The afferents come from settings other than the calibration's.
    #[error(
        "afferents refused: {field} is {got} in the message but {expected} in the \
         decoder's calibration; give haltere_sensing and rate_decoding the same \
         haltere.* and campaniform.* parameters"
    )]
    Mismatch {
        /// `dt`, `num_sensilla`, `beat_freq_hz` or `settings_hash`.
        field: &'static str,
        got: String,
        expected: String,
    },
    /// The time rules (`haltere_msgs::stamp_guard`) on `header.stamp` or on
    /// `stroke_cycle` (as `stroke_cycle` periods) of the message's side.
    #[error("afferents refused: {field}: {reason}")]
    Time {
        /// `header.stamp` or `stroke_cycle`.
        field: &'static str,
        reason: StampRejected,
    },
}

impl AfferentsRejected {
    /// The reason as a short key (diagnostics): `invalid`, `no_deflection`
    /// or `mismatch_<field>`.
    pub fn reason(&self) -> &'static str {
        match self {
            Self::Invalid(_) => "invalid",
            Self::NoDeflection(_) => "no_deflection",
            Self::Time { .. } => "time",
            Self::Mismatch { field, .. } => match *field {
                "dt" => "mismatch_dt",
                "num_sensilla" => "mismatch_num_sensilla",
                "beat_freq_hz" => "mismatch_beat_freq_hz",
                _ => "mismatch_settings_hash",
            },
        }
    }
}

/// Afferents messages refused, by reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Refusals {
    pub invalid: u64,
    pub no_deflection: u64,
    pub mismatch_dt: u64,
    pub mismatch_num_sensilla: u64,
    pub mismatch_beat_freq_hz: u64,
    pub mismatch_settings_hash: u64,
    /// Stamps or stroke cycles that broke the time rules.
    pub time: u64,
}

impl Refusals {
    fn count(&mut self, e: &AfferentsRejected) {
        *match e.reason() {
            "invalid" => &mut self.invalid,
            "no_deflection" => &mut self.no_deflection,
            "mismatch_dt" => &mut self.mismatch_dt,
            "mismatch_num_sensilla" => &mut self.mismatch_num_sensilla,
            "mismatch_beat_freq_hz" => &mut self.mismatch_beat_freq_hz,
            "time" => &mut self.time,
            _ => &mut self.mismatch_settings_hash,
        } += 1;
    }
    /// Every counter with its key.
    pub fn by_reason(&self) -> [(&'static str, u64); 7] {
        [
            ("invalid", self.invalid),
            ("no_deflection", self.no_deflection),
            ("mismatch_dt", self.mismatch_dt),
            ("mismatch_num_sensilla", self.mismatch_num_sensilla),
            ("mismatch_beat_freq_hz", self.mismatch_beat_freq_hz),
            ("mismatch_settings_hash", self.mismatch_settings_hash),
            ("time", self.time),
        ]
    }
    pub fn total(&self) -> u64 {
        self.by_reason().iter().map(|(_, n)| n).sum()
    }
}

/// One decoded stroke cycle as messages.
#[derive(Debug, Clone, PartialEq)]
pub struct DecodedCycle {
    pub imu: Imu,
    pub cycle: HaltereRateCycle,
    /// The reading was beyond full scale (module docs, "Covariance").
    pub saturated: bool,
}

/// What one accepted afferents message produced.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DecodingOutput {
    pub cycles: Vec<DecodedCycle>,
    /// What was dropped or restarted on the way (for a rate-limited log).
    pub notes: Vec<String>,
}

/// Afferents of one cycle waiting for the other side.
#[derive(Debug, Clone, Default)]
struct Pending {
    sides: [Option<HaltereAfferents>; 2],
}

/// Stroke cycles the assembler could not decode in order, since the start.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct AssemblyCounts {
    /// Cycles dropped with one side only, or with sides that disagree.
    pub dropped: u64,
    /// Cycles never seen between two decoded ones (a gap in the indices).
    pub missing: u64,
    /// Cycles that arrived late: their index is not above the last decoded
    /// one (the decoder restarted for them).
    pub late: u64,
}

/// Pairs the sides of each stroke cycle (see the module docs).
#[derive(Debug, Clone, Default)]
pub struct CycleAssembler {
    pending: BTreeMap<u32, Pending>,
    last_cycle: Option<u32>,
    /// A cycle went backwards: the decoder restarts before the next cycle.
    restart: bool,
    counts: AssemblyCounts,
}

/// What the assembler made of one message.
#[derive(Debug, Clone, PartialEq)]
pub enum Assembled {
    /// Waiting for the other side (or the cycle was skipped).
    Waiting,
    /// Both sides of a cycle, `[right, left]`; `restart`: the decoder must
    /// restart first (a cycle went backwards or cycles are missing).
    Complete {
        sides: Box<[HaltereAfferents; 2]>,
        restart: bool,
    },
}

impl CycleAssembler {
    /// The last cycle handed out.
    pub fn last_cycle(&self) -> Option<u32> {
        self.last_cycle
    }

    /// Cycles dropped, missing or late since construction (kept by
    /// [`Self::clear`]).
    pub fn counts(&self) -> AssemblyCounts {
        self.counts
    }

    /// Forgets every pending cycle; the counts stay.
    pub fn clear(&mut self) {
        *self = Self {
            counts: self.counts,
            ..Self::default()
        };
    }

    /// Adds one side's message (its `side` already validated).
    pub fn push(&mut self, m: HaltereAfferents, notes: &mut Vec<String>) -> Assembled {
        let Ok(side) = m.side().map(side_index) else {
            return Assembled::Waiting;
        };
        let cycle = m.stroke_cycle;
        if let Some(last) = self.last_cycle.filter(|l| cycle <= *l) {
            notes.push(format!(
                "stroke cycle went from {last} to {cycle}: decoder restarted"
            ));
            self.pending.retain(|c, _| *c >= cycle);
            self.last_cycle = None;
            self.restart = true;
            self.counts.late += 1;
        }
        let entry = self.pending.entry(cycle).or_default();
        entry.sides[side] = Some(m);
        if !entry.sides.iter().all(Option::is_some) {
            return Assembled::Waiting;
        }
        let stale: Vec<u32> = self.pending.range(..cycle).map(|(c, _)| *c).collect();
        for c in stale {
            self.pending.remove(&c);
            self.counts.dropped += 1;
            notes.push(format!(
                "afferents of stroke cycle {c} lost on one side: skipped"
            ));
        }
        let Some(Pending {
            sides: [Some(r), Some(l)],
        }) = self.pending.remove(&cycle)
        else {
            return Assembled::Waiting;
        };
        if r.len() != l.len() || (r.dt - l.dt).abs() > 1e-15 || r.header.stamp != l.header.stamp {
            notes.push(format!(
                "stroke cycle {cycle}: left and right afferents disagree; skipped"
            ));
            self.counts.dropped += 1;
            return Assembled::Waiting;
        }
        if let Some(last) = self.last_cycle.filter(|l| cycle != l + 1) {
            notes.push(format!(
                "stroke cycles {}..{} missing: decoder restarted",
                last + 1,
                cycle - 1
            ));
            self.restart = true;
            self.counts.missing += u64::from(cycle - last - 1);
        }
        self.last_cycle = Some(cycle);
        Assembled::Complete {
            sides: Box::new([r, l]),
            restart: std::mem::take(&mut self.restart),
        }
    }
}

/// Decoder, calibration and cycle assembly (see the module docs).
pub struct DecodingStage {
    params: DecodingParams,
    cal: Calibration,
    /// The measured error of the decoder (module docs, "Covariance").
    error_model: Arc<ErrorModel>,
    mounting: Mounting,
    /// Cycles whose reading was beyond full scale, since the start.
    saturated: u64,
    decoder: Box<dyn RateDecoder>,
    assembler: CycleAssembler,
    /// The time rules per side `[right, left]`: on `header.stamp`, and on
    /// `stroke_cycle` counted in stroke periods (a stray cycle far ahead
    /// must not restart the assembler; see [`Self::push`]).
    stamps: [StampGuard; 2],
    cycles: [StampGuard; 2],
    /// State at the end of the last step decoded, `[right, left]`.
    last_end: [Option<HaltereState>; 2],
    /// The last raw reading (FRD, rad/s), for the rate-change term of the
    /// covariance; `None` after a start or restart.
    last_body: Option<[f64; 3]>,
    /// Afferent pairs decoded and Imu samples emitted since the start.
    inputs: u64,
    outputs: u64,
    /// `haltere_sensing::stage::settings_hash` of the calibration's settings.
    settings_hash: u64,
    /// [`calibration_id`] of the calibration and settings.
    calibration_id: u64,
    refusals: Refusals,
}

impl DecodingStage {
    /// A stage with calibration constants from `rate_decoding::calibrate`.
    pub fn new(params: DecodingParams, cal: Calibration) -> Result<Self, FieldError> {
        params.validate()?;
        let decoder =
            build_decoder(&params.haltere, &cal, None).map_err(|e| e.within("haltere"))?;
        let calibration_id = calibration_id(&params.haltere, &params.campaniform, &cal);
        let error_model = error_model(calibration_id, &params.haltere, &params.campaniform, &cal)?;
        let mounting = Mounting::from_rpy(params.mounting_rpy)?;
        Ok(Self {
            calibration_id,
            error_model,
            mounting,
            saturated: 0,
            decoder,
            cal,
            assembler: CycleAssembler::default(),
            stamps: Default::default(),
            cycles: Default::default(),
            last_end: [None; 2],
            last_body: None,
            inputs: 0,
            outputs: 0,
            settings_hash: settings_hash(&params.haltere, &params.campaniform),
            refusals: Refusals::default(),
            params,
        })
    }

    pub fn params(&self) -> &DecodingParams {
        &self.params
    }
    pub fn calibration(&self) -> &Calibration {
        &self.cal
    }
    /// The decoder's measured error model and full-scale range.
    pub fn error_model(&self) -> &ErrorModel {
        &self.error_model
    }
    /// The diagonal of the covariance (body frame, before the mounting
    /// rotation) of a reading `w` (FRD, rad/s), (rad/s)², and whether it is
    /// saturated (module docs, "Covariance").
    pub fn variance_at(&self, w: &[f64; 3]) -> ([f64; 3], bool) {
        self.variance_with_change(w, &[0.0; 3])
    }
    /// As [`Self::variance_at`], with `dw` the change of the reading from
    /// the previous cycle (FRD, rad/s): the measured model's rate-change
    /// term ([`ErrorModel::variance_with_change`]) included.
    pub fn variance_with_change(&self, w: &[f64; 3], dw: &[f64; 3]) -> ([f64; 3], bool) {
        let m = &self.error_model;
        let saturated = m.is_saturated(w);
        let v = self.params.angular_velocity_variance;
        let base = match v >= 0.0 {
            true => [v; 3],
            false => m.variance_with_change(w, dw),
        };
        let raise = match saturated {
            true => m.full_scale.map(|x| x * x),
            false => [0.0; 3],
        };
        ([0, 1, 2].map(|i| base[i] + raise[i]), saturated)
    }
    /// Cycles beyond full scale since the start.
    pub fn saturated(&self) -> u64 {
        self.saturated
    }
    pub fn mounting(&self) -> &Mounting {
        &self.mounting
    }
    /// Afferent pairs decoded since the start (lockstep progress).
    pub fn inputs(&self) -> u64 {
        self.inputs
    }
    /// Imu samples emitted since the start (lockstep progress).
    pub fn outputs(&self) -> u64 {
        self.outputs
    }

    /// Afferents messages refused so far, by reason.
    pub fn refusals(&self) -> &Refusals {
        &self.refusals
    }
    /// Stroke cycles dropped, missing or late since the start.
    pub fn assembly(&self) -> AssemblyCounts {
        self.assembler.counts()
    }
    /// An id of the calibration in use and the settings it decodes
    /// ([`calibration_id`]), as 16 hex digits.
    pub fn calibration_id(&self) -> String {
        format!("{:016x}", self.calibration_id)
    }
    /// Every counter at once (for [`DiagnosticsWindow`]).
    pub fn counters(&self) -> Counters {
        Counters {
            inputs: self.inputs,
            outputs: self.outputs,
            assembly: self.assembler.counts(),
            refusals: self.refusals,
            saturated: self.saturated,
        }
    }

    /// The settings hash the afferents must carry (or 0).
    pub fn settings_hash(&self) -> u64 {
        self.settings_hash
    }

    /// Sets the output variance, (rad/s)²; < 0: the measured error model.
    pub fn set_variance(&mut self, v: f64) {
        self.params.angular_velocity_variance = v;
    }
    /// Sets the mounting rotation (refused as a whole when not finite).
    pub fn set_mounting_rpy(&mut self, rpy: [f64; 3]) -> Result<(), FieldError> {
        self.mounting = Mounting::from_rpy(rpy)?;
        self.params.mounting_rpy = rpy;
        Ok(())
    }
    pub fn set_muscle_filter(&mut self, on: bool) {
        self.params.muscle_filter = on;
    }
    pub fn set_frame_id(&mut self, frame_id: &str) {
        self.params.frame_id = frame_id.to_owned();
    }

    /// Starts again as constructed (a `/clock` jump backwards).
    pub fn reset(&mut self) {
        self.restart_decoder();
        self.assembler.clear();
        self.stamps
            .iter_mut()
            .chain(&mut self.cycles)
            .for_each(StampGuard::reset);
    }

    fn restart_decoder(&mut self) {
        if let Ok(d) = build_decoder(&self.params.haltere, &self.cal, None) {
            self.decoder = d;
        }
        self.last_end = [None; 2];
        self.last_body = None;
    }

    /// Adds one side's message. A rejected message leaves the stage as it
    /// was, but for its refusal counter.
    pub fn push(&mut self, m: HaltereAfferents) -> Result<DecodingOutput, AfferentsRejected> {
        self.accept(&m)
            .and_then(|()| self.check_time(&m))
            .inspect_err(|e| self.refusals.count(e))?;
        let mut out = DecodingOutput::default();
        if let Assembled::Complete { sides, restart } = self.assembler.push(m, &mut out.notes) {
            if restart {
                self.restart_decoder();
            }
            self.inputs += 1;
            let [r, l] = *sides;
            out.cycles = self.decode(&r, &l);
            self.outputs += out.cycles.len() as u64;
        }
        Ok(out)
    }

    /// The time rules of `m`'s side (`haltere_msgs::stamp_guard`, reset gap
    /// 1 s, 5 confirming messages) on its stamp and on its stroke cycle
    /// (`stroke_cycle · T` ns, T the stroke period): a repeat or a step back
    /// is refused, a jump beyond the gap only taken when confirmed; both
    /// guards move only when both accept. A confirmed jump back (a restarted
    /// `haltere_sensing`) reaches the assembler, which restarts the decoder,
    /// as a cycle going backwards did before; a `/clock` jump back
    /// ([`Self::reset`]) forgets both bases at once.
    fn check_time(&mut self, m: &HaltereAfferents) -> Result<(), AfferentsRejected> {
        let Ok(side) = m.side().map(side_index) else {
            return Ok(()); // refused by accept()
        };
        let period_ns = (self.params.haltere.period() * 1e9).round() as i64;
        let cycle_ns = i64::from(m.stroke_cycle).saturating_mul(period_ns);
        let stamp_ns = m.header.stamp.as_nanos();
        let (stamps, cycles) = (&mut self.stamps[side], &mut self.cycles[side]);
        let verdicts = [
            (stamps.peek(stamp_ns), "header.stamp"),
            (cycles.peek(cycle_ns), "stroke_cycle"),
        ];
        let guards = [(stamps, stamp_ns), (cycles, cycle_ns)];
        if verdicts.iter().all(|(v, _)| v.is_ok()) {
            for (g, t) in guards {
                let _ = g.check(t);
            }
            return Ok(());
        }
        // An unconfirmed jump counts towards its confirmation even when the
        // other rule refuses the message too.
        for ((v, _), (g, t)) in verdicts.iter().zip(guards) {
            if matches!(v, Err(StampRejected::Unconfirmed { .. })) {
                let _ = g.check(t);
            }
        }
        let (reason, field) = verdicts
            .into_iter()
            .find_map(|(v, f)| v.err().map(|e| (e, f)))
            .expect("one refused");
        Err(AfferentsRejected::Time { field, reason })
    }

    /// Whether `m` can be decoded with this calibration.
    fn accept(&self, m: &HaltereAfferents) -> Result<(), AfferentsRejected> {
        check_afferents(m).map_err(AfferentsRejected::Invalid)?;
        if m.is_empty() {
            return Err(AfferentsRejected::Invalid(
                "no steps: an afferents message carries one stroke cycle".into(),
            ));
        }
        self.check_settings(m)?;
        if self.params.decoder.needs_deflection() && !m.has_deflection() {
            return Err(AfferentsRejected::NoDeflection(self.params.decoder.name()));
        }
        Ok(())
    }

    /// The message's settings against the calibration's: `dt` (relative
    /// 1e-9), `num_sensilla`, and, when stated (non-zero), `beat_freq_hz`
    /// (relative 1e-9) and `settings_hash`.
    fn check_settings(&self, m: &HaltereAfferents) -> Result<(), AfferentsRejected> {
        let h = &self.params.haltere;
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs();
        let mismatch = |field, got: String, expected: String| {
            Err(AfferentsRejected::Mismatch {
                field,
                got,
                expected,
            })
        };
        if !close(m.dt, h.dt) {
            return mismatch("dt", format!("{} s", m.dt), format!("{} s", h.dt));
        }
        let n = self.params.campaniform.count;
        if m.num_sensilla as usize != n {
            return mismatch("num_sensilla", m.num_sensilla.to_string(), n.to_string());
        }
        if m.beat_freq_hz != 0.0 && !close(m.beat_freq_hz, h.beat_freq_hz) {
            return mismatch(
                "beat_freq_hz",
                format!("{} Hz", m.beat_freq_hz),
                format!("{} Hz", h.beat_freq_hz),
            );
        }
        if m.settings_hash != 0 && m.settings_hash != self.settings_hash {
            return mismatch(
                "settings_hash",
                format!("{:#018x}", m.settings_hash),
                format!(
                    "{:#018x} (another haltere.* or campaniform.* setting differs)",
                    self.settings_hash
                ),
            );
        }
        Ok(())
    }

    /// Haltere time of step 0 of a message: `c·T + φ₀/ωh`.
    fn t_h0(&self, m: &HaltereAfferents) -> f64 {
        let mut phase0 = m.stroke_phase.first().copied().unwrap_or(0.0);
        if phase0 > std::f64::consts::PI {
            phase0 -= std::f64::consts::TAU; // rounding just below a cycle start
        }
        let p = &self.params.haltere;
        f64::from(m.stroke_cycle) * p.period() + phase0 / p.omega_h()
    }

    /// Decodes the steps of one complete cycle.
    fn decode(&mut self, r: &HaltereAfferents, l: &HaltereAfferents) -> Vec<DecodedCycle> {
        let t_h0 = self.t_h0(r);
        let origin = r.header.stamp.as_nanos() - (t_h0 * 1e9).round() as i64;
        let msgs = [r, l];
        // Without θ (the campaniform decoder reads only spikes) the state is at rest.
        let end = |i: usize, k: usize| match msgs[i].has_deflection() {
            true => HaltereState {
                theta: msgs[i].theta[k],
                theta_dot: msgs[i].theta_dot[k],
            },
            false => HaltereState::default(),
        };
        let mut estimates = Vec::new();
        for k in 0..r.len() {
            let sides = [0, 1].map(|i| SideSample {
                spikes: u32::from(msgs[i].spike_counts[k]),
                start: match (k, self.last_end[i]) {
                    (0, Some(s)) => s,
                    // The halteres start at rest with cycle 0.
                    (0, None) if r.stroke_cycle == 0 => HaltereState::default(),
                    (0, None) => end(i, 0),
                    _ => end(i, k - 1),
                },
                end: end(i, k),
            });
            let step = AfferentStep {
                t_start: t_h0 + k as f64 * r.dt,
                dt: r.dt,
                sides,
            };
            if let Some(e) = self.decoder.push(&step) {
                estimates.push(e);
            }
        }
        if let Some(k) = r.len().checked_sub(1) {
            self.last_end = [end(0, k), end(1, k)].map(Some);
        }
        let accel = r
            .linear_acceleration()
            .filter(|_| self.params.pass_linear_acceleration);
        let mut out = Vec::with_capacity(estimates.len());
        for e in &estimates {
            // The change of the raw reading from the previous cycle (zero
            // for the first one after a start or restart).
            let prev = self.last_body.replace(e.body).unwrap_or(e.body);
            let dw = std::array::from_fn(|i| e.body[i] - prev[i]);
            out.extend(self.messages(e, &dw, origin, accel, r.input_stamp));
        }
        self.saturated += out.iter().filter(|c| c.saturated).count() as u64;
        out
    }

    /// The Imu and cycle message of one estimate; `None` when not finite.
    fn messages(
        &self,
        e: &CycleEstimate,
        dw: &[f64; 3],
        origin_ns: i64,
        accel: Option<(Vector3, [f64; 9])>,
        available: Time,
    ) -> Option<DecodedCycle> {
        let body = if self.params.muscle_filter {
            e.body_filtered
        } else {
            e.body
        };
        if body.iter().chain(&e.body).any(|x| !x.is_finite()) {
            return None;
        }
        let w = self.mounting.rotate(Vector3::from_body_frd(&BodyFrd::new(
            body[0], body[1], body[2],
        )));
        // FRD → FLU negates y and z: a diagonal covariance is unchanged.
        let (v, saturated) = self.variance_with_change(&e.body, dw);
        let at =
            |t: f64| Time::from_nanos(origin_ns + (t * 1e9).round() as i64).unwrap_or_default();
        let header = Header::new(
            at(0.5 * (e.t_start + e.t_end)),
            self.params.frame_id.as_str(),
        );
        let mut imu = Imu {
            header: header.clone(),
            angular_velocity: w,
            angular_velocity_covariance: self
                .mounting
                .rotate_covariance([v[0], 0.0, 0.0, 0.0, v[1], 0.0, 0.0, 0.0, v[2]]),
            ..Default::default()
        };
        imu.mark_orientation_unknown();
        match accel {
            Some((a, c)) => {
                imu.linear_acceleration = a;
                imu.linear_acceleration_covariance = c;
            }
            None => imu.linear_acceleration_covariance = Imu::COVARIANCE_NOT_PROVIDED,
        }
        let cycle = HaltereRateCycle {
            header,
            stroke_cycle: e.cycle.clamp(0, i64::from(u32::MAX)) as u32,
            start: at(e.t_start),
            end: at(e.t_end),
            available,
            angular_velocity: w,
        };
        Some(DecodedCycle {
            imu,
            cycle,
            saturated,
        })
    }
}

/// The error model of the decoder `cal` for these settings: measured once per
/// process and settings ([`ErrorModel::measure`] with the default spec, 0.1–0.3 s),
/// then shared, so that a campaign of many flights measures it once. The
/// cache is keyed by [`calibration_id`]; a hit is confirmed by comparing the
/// settings and the calibration themselves, so that a hash collision cannot
/// hand out another decoder's model.
fn error_model(
    id: u64,
    haltere: &HaltereParams,
    field: &CampaniformParams,
    cal: &Calibration,
) -> Result<Arc<ErrorModel>, FieldError> {
    type Entry = (
        u64,
        HaltereParams,
        CampaniformParams,
        Calibration,
        Arc<ErrorModel>,
    );
    static CACHE: OnceLock<Mutex<Vec<Entry>>> = OnceLock::new();
    let cache = CACHE.get_or_init(Mutex::default);
    let hit = |e: &&Entry| e.0 == id && e.1 == *haltere && e.2 == *field && e.3 == *cal;
    if let Some(e) = cache
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .iter()
        .find(hit)
    {
        return Ok(e.4.clone());
    }
    let m = Arc::new(ErrorModel::measure(
        haltere,
        field,
        cal,
        &ErrorModelSpec::default(),
    )?);
    cache
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .push((id, *haltere, *field, *cal, m.clone()));
    Ok(m)
}

/// FNV-1a 64 (Fowler, Noll and Vo) of everything written to it: a hash that
/// is the same on every platform and release, unlike std's `DefaultHasher`.
struct Fnv1a(u64);

impl Default for Fnv1a {
    fn default() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
}

impl std::io::Write for Fnv1a {
    fn write(&mut self, bytes: &[u8]) -> std::io::Result<usize> {
        for b in bytes {
            self.0 = (self.0 ^ u64::from(*b)).wrapping_mul(0x0100_0000_01b3);
        }
        Ok(bytes.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

/// The id of a calibration with the settings it decodes: FNV-1a 64 over the
/// JSON of `(cal, haltere, field)`, i.e. over the whole content of the
/// calibration (for the calibrated decoder its tables, grids, timing scale,
/// full scale and the haltere and field they were computed for, `dt`
/// included; for the printed decoder its gains) and the haltere and field
/// (threshold noise included) the stage decodes with. serde_json writes a
/// float as its shortest round-trip decimal, so equal contents give equal
/// bytes and any changed number changes them. Equal calibrations and
/// settings, equal ids; it keys the error-model cache.
pub fn calibration_id(
    haltere: &HaltereParams,
    field: &CampaniformParams,
    cal: &Calibration,
) -> u64 {
    let mut h = Fnv1a::default();
    // Writing into the hash cannot fail, and the structs serialise to JSON
    // without error (finite numbers, string keys); the id of a failed write
    // would still be a hash of what was written.
    let _ = serde_json::to_writer(&mut h, &(cal, haltere, field));
    h.0
}

/// The stage's counters since the start.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counters {
    /// Afferent pairs decoded.
    pub inputs: u64,
    /// Imu samples emitted.
    pub outputs: u64,
    pub assembly: AssemblyCounts,
    pub refusals: Refusals,
    /// Cycles beyond full scale.
    pub saturated: u64,
}

/// Turns the stage's counters into one `diagnostic_msgs/DiagnosticStatus`
/// per call (the node calls it about once a second): rates over the time
/// since the previous call, counts since the start and in the window.
///
/// Level: ERROR when afferents were refused for their settings or for a
/// missing θ in the window (every such message is lost), or when afferent
/// pairs arrived but no rate came out; WARN when no afferent pair arrived
/// in the window, or cycles were dropped, missing or late, or malformed
/// afferents were refused, or cycles read beyond full scale (saturated);
/// OK otherwise.
#[derive(Debug, Clone, Default)]
pub struct DiagnosticsWindow {
    last: Option<(f64, Counters)>,
}

impl DiagnosticsWindow {
    /// The status at time `now_s` (s, any monotonic clock).
    pub fn status(&mut self, stage: &DecodingStage, now_s: f64) -> DiagnosticStatus {
        let c = stage.counters();
        let (t0, p) = self.last.unwrap_or((now_s, Counters::default()));
        self.last = Some((now_s, c));
        let span = now_s - t0;
        let rate = |n: u64, m: u64| match span > 0.0 {
            true => (n - m) as f64 / span,
            false => 0.0,
        };
        let d = |a: u64, b: u64| a - b;
        // Malformed and out-of-time afferents are a WARN, not a settings ERROR.
        let malformed =
            d(c.refusals.invalid, p.refusals.invalid) + d(c.refusals.time, p.refusals.time);
        let settings_refused = d(c.refusals.total(), p.refusals.total()) - malformed;
        let dropped = d(c.assembly.dropped, p.assembly.dropped)
            + d(c.assembly.missing, p.assembly.missing)
            + d(c.assembly.late, p.assembly.late);
        let new_inputs = d(c.inputs, p.inputs);
        let new_outputs = d(c.outputs, p.outputs);
        let new_saturated = d(c.saturated, p.saturated);
        let (level, message) = if settings_refused > 0 {
            (
                DiagnosticStatus::ERROR,
                format!("{settings_refused} afferents refused: settings differ from the calibration or θ missing"),
            )
        } else if new_inputs > 0 && new_outputs == 0 {
            (
                DiagnosticStatus::ERROR,
                "afferents arrive but no rate is decoded".to_owned(),
            )
        } else if new_inputs == 0 {
            (DiagnosticStatus::WARN, "no afferents".to_owned())
        } else if dropped > 0 || malformed > 0 {
            (
                DiagnosticStatus::WARN,
                format!("{dropped} stroke cycles dropped, missing or late"),
            )
        } else if new_saturated > 0 {
            (
                DiagnosticStatus::WARN,
                format!("{new_saturated} stroke cycles beyond full scale (saturated)"),
            )
        } else {
            (DiagnosticStatus::OK, "decoding".to_owned())
        };
        let kv = |key: &str, value: String| KeyValue {
            key: key.to_owned(),
            value,
        };
        let mut values = vec![
            kv("decoder", stage.params.decoder.name().to_owned()),
            kv("calibration_id", stage.calibration_id()),
            kv("settings_hash", format!("{:#018x}", stage.settings_hash)),
            kv(
                "output_rate_hz",
                format!("{:.2}", rate(c.outputs, p.outputs)),
            ),
            kv("input_rate_hz", format!("{:.2}", rate(c.inputs, p.inputs))),
            kv("outputs", c.outputs.to_string()),
            kv("inputs", c.inputs.to_string()),
            kv("cycles_dropped", c.assembly.dropped.to_string()),
            kv("cycles_missing", c.assembly.missing.to_string()),
            kv("cycles_late", c.assembly.late.to_string()),
            kv("saturated_cycles", c.saturated.to_string()),
            kv(
                "full_scale_rad_s",
                stage
                    .error_model
                    .full_scale
                    .map(|x| format!("{x:.3}"))
                    .join(" / "),
            ),
            kv(
                "covariance",
                match stage.params.angular_velocity_variance >= 0.0 {
                    true => "angular_velocity_variance".to_owned(),
                    false => "measured".to_owned(),
                },
            ),
        ];
        values.extend(
            c.refusals
                .by_reason()
                .map(|(k, n)| kv(&format!("refused_{k}"), n.to_string())),
        );
        DiagnosticStatus {
            level,
            name: "rate_decoding: haltere gyro".to_owned(),
            message,
            hardware_id: "haltere".to_owned(),
            values,
        }
    }
}

/// The checks an afferents message must pass before it is decoded.
pub fn check_afferents(m: &HaltereAfferents) -> Result<(), String> {
    m.validate().map_err(|e| e.to_string())?;
    check_stamp(&m.header.stamp).map_err(|e| e.to_string())?;
    check_stamp(&m.input_stamp).map_err(|e| format!("input_stamp: {e}"))?;
    // `[0, 2π)` as documented, 2π itself taken (`rem_euclid` may round to
    // it); NaN fails too.
    if !m
        .stroke_phase
        .iter()
        .all(|p| (0.0..=std::f64::consts::TAU).contains(p))
    {
        return Err("stroke_phase is not finite or outside [0, 2π)".into());
    }
    if !m.theta.iter().chain(&m.theta_dot).all(|x| x.is_finite()) {
        return Err("theta or theta_dot is not finite".into());
    }
    if !(m.linear_acceleration.is_finite()
        && m.linear_acceleration_covariance
            .iter()
            .all(|c| c.is_finite()))
    {
        return Err("linear_acceleration or its covariance is not finite".into());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn side(cycle: u32, side: &str) -> HaltereAfferents {
        HaltereAfferents {
            header: Header::new(Time::from_nanos(i64::from(cycle) * 5_000_000).unwrap(), ""),
            side: side.into(),
            stroke_cycle: cycle,
            dt: 5e-5,
            num_sensilla: 110,
            spike_counts: vec![0; 100],
            stroke_phase: vec![0.0; 100],
            ..Default::default()
        }
    }

    fn complete(a: Assembled) -> Option<(u32, bool)> {
        match a {
            Assembled::Complete { sides, restart } => Some((sides[0].stroke_cycle, restart)),
            Assembled::Waiting => None,
        }
    }

    #[test]
    fn sides_pair_in_any_order_and_stale_halves_are_dropped() {
        let mut a = CycleAssembler::default();
        let mut notes = Vec::new();
        assert_eq!(complete(a.push(side(0, "left"), &mut notes)), None);
        assert_eq!(
            complete(a.push(side(0, "right"), &mut notes)),
            Some((0, false))
        );
        // Cycle 1 loses its left side; cycle 2 completes and drops it.
        assert_eq!(complete(a.push(side(1, "right"), &mut notes)), None);
        assert_eq!(complete(a.push(side(2, "right"), &mut notes)), None);
        assert_eq!(
            complete(a.push(side(2, "left"), &mut notes)),
            Some((2, true)),
            "a gap in the cycles restarts the decoder"
        );
        assert!(
            notes.iter().any(|n| n.contains("cycle 1 lost")),
            "{notes:?}"
        );
        // Cycle 1 is dropped (one side only), so missing between 0 and 2 too.
        assert_eq!(
            a.counts(),
            AssemblyCounts {
                dropped: 1,
                missing: 1,
                late: 0
            }
        );
        a.push(side(5, "right"), &mut notes);
        a.push(side(5, "left"), &mut notes);
        assert_eq!(a.counts().missing, 3);
        a.push(side(4, "left"), &mut notes);
        assert_eq!(a.counts().late, 1);
    }

    #[test]
    fn a_cycle_that_goes_backwards_restarts_once_it_completes() {
        let mut a = CycleAssembler::default();
        let mut notes = Vec::new();
        for c in 0..3 {
            a.push(side(c, "right"), &mut notes);
            a.push(side(c, "left"), &mut notes);
        }
        assert_eq!(complete(a.push(side(0, "right"), &mut notes)), None);
        assert_eq!(
            complete(a.push(side(0, "left"), &mut notes)),
            Some((0, true))
        );
        assert_eq!(complete(a.push(side(1, "left"), &mut notes)), None);
        assert_eq!(
            complete(a.push(side(1, "right"), &mut notes)),
            Some((1, false))
        );
    }

    /// Two calibrations that differ in one entry of one table, or in `dt`,
    /// or in the field, get different ids; equal ones (recomputed) equal ids.
    #[test]
    fn calibration_id_changes_with_one_table_entry_dt_and_field() {
        use crate::calibrated::{calibrate_calibrated, CalibratedCalibration, CalibratedSpec};
        let haltere = HaltereParams::default();
        let field = CampaniformParams::default();
        let spec = CalibratedSpec {
            nodes: [3, 3],
            omega2_nodes: 1,
            ..CalibratedSpec::default()
        };
        let cal = calibrate_calibrated(&haltere, &field, &spec, &|| {}).unwrap();
        let again = calibrate_calibrated(&haltere, &field, &spec, &|| {}).unwrap();
        let id = |c: CalibratedCalibration, h: &HaltereParams, f: &CampaniformParams| {
            calibration_id(h, f, &Calibration::Calibrated(c))
        };
        let base = id(cal, &haltere, &field);
        assert_eq!(base, id(again, &haltere, &field));
        // One entry of the right side's table, by 10⁻⁹ spikes.
        let mut tables = cal.tables().clone();
        let n = tables.sides[0].features.len();
        assert_eq!(n, 9);
        tables.sides[0].features[n / 2][0] += 1e-9;
        let changed = CalibratedCalibration::new(tables).unwrap();
        assert_ne!(changed, cal);
        assert_ne!(id(changed, &haltere, &field), base);
        // The same table entry of the left side instead.
        let mut tables = cal.tables().clone();
        tables.sides[1].features[0][3] += 1e-12;
        let left = CalibratedCalibration::new(tables).unwrap();
        assert_ne!(id(left, &haltere, &field), base);
        assert_ne!(id(left, &haltere, &field), id(changed, &haltere, &field));
        // A grid, dt and the field the stage decodes with.
        let mut tables = cal.tables().clone();
        tables.sides[0].omega1.stretch += 1e-6;
        let grid = CalibratedCalibration::new(tables).unwrap();
        assert_ne!(id(grid, &haltere, &field), base);
        let dt = HaltereParams {
            dt: 2.5e-5,
            ..haltere
        };
        assert_ne!(id(cal, &dt, &field), base);
        let noisy = CampaniformParams {
            stochastic: Some(haltere_sensing::campaniform::StochasticThresholds {
                noise: haltere_sensing::campaniform::ThresholdNoise::Gaussian { std_dev: 1e-6 },
                redraw: haltere_sensing::campaniform::Redraw::OnRearm,
                seed: 1,
            }),
            ..field
        };
        assert_ne!(id(cal, &haltere, &noisy), base);
    }

    /// The printed decoder's id covers its gains.
    #[test]
    fn calibration_id_of_the_printed_decoder_covers_its_gains() {
        let haltere = HaltereParams::default();
        let field = CampaniformParams::default();
        let cal = crate::calibrate(
            DecoderKind::Campaniform,
            &haltere,
            &field,
            &crate::CalibrationSpec::default(),
        )
        .unwrap();
        let Calibration::Campaniform(mut c) = cal else {
            panic!("campaniform calibration expected, got {cal:?}");
        };
        let base = calibration_id(&haltere, &field, &cal);
        c.sides[1].yaw_per_spike_negative *= 1.0 + 1e-12;
        assert_ne!(
            calibration_id(&haltere, &field, &Calibration::Campaniform(c)),
            base
        );
        // Stable: FNV-1a of fixed bytes, whatever the release.
        let mut h = Fnv1a::default();
        std::io::Write::write_all(&mut h, b"a").unwrap();
        assert_eq!(h.0, 0xaf63_dc4c_8601_ec8c);
    }

    #[test]
    fn mismatched_sides_are_skipped() {
        let mut a = CycleAssembler::default();
        let mut notes = Vec::new();
        let mut l = side(0, "left");
        l.spike_counts.pop();
        l.stroke_phase.pop();
        a.push(side(0, "right"), &mut notes);
        assert_eq!(complete(a.push(l, &mut notes)), None);
        assert!(notes[0].contains("disagree"));
    }
}
