//! The datasheet numbers respond to the model and match first-principles
//! expectations for the filter and the quantisation.

use haltere_sensing::campaniform::CampaniformParams;
use haltere_sensing::HaltereParams;
use rate_decoding::datasheet::{compute, DatasheetSpec};
use rate_decoding::DecoderKind;
use std::f64::consts::PI;

fn spec() -> DatasheetSpec {
    DatasheetSpec {
        sweep_levels: vec![0.5, 1.0, 2.0, 3.0, 5.0, 10.0, 35.0],
        sine_freqs_hz: vec![2.0, 10.0, 20.0, 30.0, 35.0, 40.0, 50.0],
        noise_cycles: 20,
        ..Default::default()
    }
}

#[test]
fn fewer_sensilla_give_a_coarser_resolution() {
    // The dead zone is one threshold spacing Δ = θmax/N of peak tension, so it
    // scales as 1/N: 110 → 22 sensilla should coarsen it ~5×; demand > 3×
    // (the grid has 20 levels per decade, i.e. 12 % steps).
    let p = HaltereParams::default();
    let s = spec();
    let fine = compute(DecoderKind::Campaniform, "110", &p, &Default::default(), &s).unwrap();
    let coarse_field = CampaniformParams {
        count: 22,
        ..Default::default()
    };
    let coarse = compute(DecoderKind::Campaniform, "22", &p, &coarse_field, &s).unwrap();
    for a in 0..3 {
        let (f, c) = (fine.axes[a].resolution, coarse.axes[a].resolution);
        assert!(c > 3.0 * f, "axis {a}: {c} vs {f}");
        assert!(c < 8.0 * f, "axis {a}: {c} vs {f}");
    }
    // A smaller threshold range saturates sooner: θmax/2 halves the range.
    let narrow_field = CampaniformParams {
        threshold_max: 0.0005,
        ..Default::default()
    };
    let narrow = compute(DecoderKind::Campaniform, "narrow", &p, &narrow_field, &s).unwrap();
    for a in 0..3 {
        assert!(
            narrow.axes[a].full_scale_range < fine.axes[a].full_scale_range,
            "axis {a}"
        );
    }
}

#[test]
fn continuous_decoder_bandwidth_and_latency_follow_the_cycle_average_and_muscle_filter() {
    // Output = one-cycle average (|sinc(fT)|, delay T/2) then the discrete
    // first-order filter y += α(x − y), α = 1 − e^{−1} (gain
    // α/|1 − (1−α)e^{−iωT}|, low-frequency delay (1−α)/α·T). The haltere's own
    // dynamics (ωn = 2π·400 Hz, ζ = 1) add < 1 ms and little attenuation below 50 Hz.
    let p = HaltereParams::default();
    let t = p.period();
    let alpha = 1.0 - (-1.0f64).exp();
    let gain = |f: f64| {
        let w = 2.0 * PI * f * t;
        let filt = alpha
            / ((1.0 - (1.0 - alpha) * w.cos()).powi(2) + ((1.0 - alpha) * w.sin()).powi(2)).sqrt();
        let x = PI * f * t;
        filt * x.sin() / x
    };
    let mut f3 = 1.0;
    while gain(f3) > 0.5f64.sqrt() {
        f3 += 0.01;
    }
    let delay = 0.5 * t + (1.0 - alpha) / alpha * t;
    let d = compute(
        DecoderKind::Midstroke,
        "m",
        &p,
        &Default::default(),
        &spec(),
    )
    .unwrap();
    for a in &d.axes {
        let bw = a.bandwidth_hz.unwrap();
        assert!((bw - f3).abs() < 0.06 * f3, "bandwidth {bw} vs {f3}");
        assert!(
            a.latency_s > delay - 2e-4 && a.latency_s < delay + 1e-3,
            "latency {} vs {delay}",
            a.latency_s
        );
        assert!(a.resolution_below_grid);
        assert_eq!(a.full_scale_range, 35.0);
    }
}
