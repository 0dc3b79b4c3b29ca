//! Haltere rate-feedback sources for the closed loop (implementations of
//! `flight_control::RateFeedback`).
//!
//! * [`HaltereFeedback`]: the Ch. 4 sensing chain of `rate_decoding` — both
//!   halteres (3-12) at dt = 5e-5 s, a campaniform field dF2 on each (110
//!   sensilla by default, §4.2.2), the spike decoder (4-6)/(4-7) and the
//!   bilateral combination (4-3)–(4-5) — or, for comparison, the same pair
//!   with one of the continuous reference decoders (Ch. 3 mid-stroke,
//!   demodulation). One estimate per stroke cycle, held in between.
//!
//! Estimates are held (zero-order) between stroke cycles; the muscle response
//! of §5.3.3 is applied once, by the plant's first-order lag on the whole
//! wrench (`fly_plant::MuscleResponse`), not a second time here.

use flight_control::{RateEstimate, RateFeedback};
use haltere_frames::FieldError;
use haltere_sensing::campaniform::CampaniformParams;
use haltere_sensing::{BodyRates, HaltereParams};
use rate_decoding::sim::Chain;
use rate_decoding::{build_decoder, Calibration};

/// The haltere parameters of the Ch. 5 flights (§5.3.3): beat 150 Hz,
/// out-of-plane natural frequency 300 Hz, critical damping, setback 30°,
/// dt = 5e-5 s, sinusoidal stroke, full nonlinear (3-12).
pub fn chapter5_haltere_params() -> HaltereParams {
    HaltereParams {
        beat_freq_hz: 150.0,
        natural_freq_hz: 300.0,
        damping_ratio: 1.0,
        dt: 5e-5,
        ..HaltereParams::default()
    }
}

/// The campaniform field of the Ch. 5 flights: the 110 sensilla of §4.2.2,
/// thresholds spread evenly over (0, 12.5 mrad].
///
/// Ch. 5 does not restate the field. With the Ch. 4 range (0, 1 mrad] the
/// 150/300 Hz haltere saturates at 2.7–4.7 rad/s (pitch lowest), far below
/// the 2000 °/s = 34.9 rad/s of Table 5-1 that the flights reach; 12.5 mrad
/// puts the pitch saturation at ≈ 33.6 rad/s, so the field covers the
/// flight envelope with the same 110 sensilla, at a quantum of 0.11 mrad
/// (≈ 0.5 rad/s, i.e. the "little influence below 50 deg/s" of §5.4).
pub fn chapter5_campaniform_params() -> CampaniformParams {
    CampaniformParams {
        threshold_max: 0.0125,
        ..CampaniformParams::default()
    }
}

/// Both halteres, their campaniform fields and a rate decoder
/// (`rate_decoding::sim::Chain`), as a rate-feedback source.
///
/// The decoder's per-cycle body estimate *before* its muscle filter is used
/// (`CycleEstimate::body`): the plant already applies the §5.3.3 first-order
/// muscle response to the whole commanded wrench, and filtering twice would
/// double the lag. The per-side components `(Ω1, Ω3)` feed the ipsilateral
/// allocation modes.
pub struct HaltereFeedback {
    chain: Chain,
    name: &'static str,
    last: Option<RateEstimate>,
}

impl HaltereFeedback {
    /// A chain from calibration constants (`rate_decoding::calibrate`).
    pub fn new(
        params: &HaltereParams,
        field: &CampaniformParams,
        calibration: &Calibration,
    ) -> Result<Self, FieldError> {
        let decoder = build_decoder(params, calibration, None)?;
        Ok(Self {
            name: match calibration {
                Calibration::Campaniform(_) => "haltere-campaniform",
                Calibration::Midstroke(_) => "haltere-midstroke",
                Calibration::Demod(_) => "haltere-demod",
                Calibration::Calibrated(_) => "haltere-calibrated",
            },
            chain: Chain::new(params, field, decoder)?,
            last: None,
        })
    }
}

impl RateFeedback for HaltereFeedback {
    fn name(&self) -> &'static str {
        self.name
    }

    #[inline]
    fn step(&mut self, rates: &[BodyRates; 3]) -> Option<RateEstimate> {
        if let Some(c) = self.chain.step(rates) {
            let [r, l] = c.sides;
            self.last = Some(RateEstimate {
                body: c.body.into(),
                right: [r.omega1, r.omega3],
                left: [l.omega1, l.omega3],
                span_s: [c.t_start, c.t_end],
            });
        }
        self.last
    }
}
