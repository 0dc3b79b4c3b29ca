//! Decoding body rates from haltere afferents, dissertation Ch. 4.
//!
//! * [`decoder`]: the streaming interface ([`RateDecoder`]: one integration
//!   step in, one estimate per stroke cycle out), the stroke-cycle clock,
//!   bilateral combination (4-3)–(4-5) and the muscle filter of §5.3.3.
//! * [`campaniform`]: the spike decoder (4-6)/(4-7) as printed, with the
//!   spike-phase yaw sign (`DecoderKind::Campaniform`, the science default).
//! * [`calibrated`]: the calibrated spike decoder, the same spikes through an
//!   inverse map of combined rates (`DecoderKind::Calibrated`).
//! * [`reference`]: the continuous mid-stroke decoder of Ch. 3 and the
//!   frequency demodulator at ωh and 2ωh.
//! * [`calibration`]: driving the model with known rates; the constants as a
//!   serde [`Calibration`]; [`build_decoder`].
//! * [`sim`]: the embedded runner (haltere pair → campaniform fields → decoder).
//! * [`rates_csv`]: the `t,roll,pitch,yaw` body-rate file, validated.
//! * [`metrics`]: RMS error, correlation and lag against truth.
//! * [`datasheet`]: the gyro datasheet numbers.
//! * [`covariance`]: the measured per-axis error of a decoder as the output
//!   covariance, its full scale and the saturation flag.
//! * [`stage`]: the decoding stage the `rate_decoding` node wraps.
//!
//! Frames: body rates are FRD (x1 roll forward, x2 pitch right, x3 yaw down),
//! rad/s, the dissertation's axes; the in-plane components (Ω1, Ω3) are in
//! each haltere's own frame (`haltere_frames::haltere`). The campaniform field
//! itself, with the left/right mirror convention, is
//! `haltere_sensing::campaniform`. Nothing here knows of DDS.

pub mod accuracy;
pub mod calibrated;
pub mod calibration;
pub mod campaniform;
pub mod covariance;
pub mod datasheet;
pub mod decoder;
pub mod metrics;
pub mod rates_csv;
pub mod reference;
pub mod sim;
pub mod stage;

pub use calibration::{build_decoder, calibrate, Calibration, CalibrationSpec, DecoderKind};
pub use decoder::{
    AfferentStep, CycleEstimate, DecoderStats, RateDecoder, SideEstimate, SideSample, YawSign,
};
