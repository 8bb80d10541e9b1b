//! The feature probe: a fixed synthetic window whose selected features a model stores when it
//! is trained, and compares on every load.
//!
//! A model is only valid with the feature extractor it was trained with. Rather than version
//! every feature definition, the model file keeps the selected features of this probe as this
//! build computed them at training time ([`ModelPayload::feature_fingerprint`]); a build whose
//! extractor computes other values refuses the model instead of answering wrongly.
//!
//! [`ModelPayload::feature_fingerprint`]: super::model_file::ModelPayload::feature_fingerprint

use super::diagnosis::contract::InputContract;

/// Relative tolerance of the feature fingerprint check (well above rounding differences
/// between builds, far below any change of a feature's definition).
pub const FINGERPRINT_TOLERANCE: f64 = 1e-6;

/// Shaft speed of the probe window, Hz.
pub const PROBE_SHAFT_HZ: f64 = 30.0;

/// A fixed synthetic window per contract channel: mesh harmonics of a pinion of `pinion_teeth`
/// teeth (the feature configuration's) at 30 Hz, a once-per-revolution burst and deterministic
/// pseudo-noise, at the contract's rate.
pub fn probe_window(contract: &InputContract, pinion_teeth: u32) -> Vec<Vec<f64>> {
    let rate = contract.sample_rate_hz.unwrap_or(20_000.0);
    let mesh = f64::from(pinion_teeth) * PROBE_SHAFT_HZ;
    let mut state = 0x2545_f491_4f6c_dd1d_u64;
    (0..contract.channels.len())
        .map(|c| {
            (0..contract.window_samples)
                .map(|i| {
                    state = state
                        .wrapping_mul(6_364_136_223_846_793_005)
                        .wrapping_add(1_442_695_040_888_963_407);
                    let noise = (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
                    let t = i as f64 / rate;
                    let rev = (t * PROBE_SHAFT_HZ).fract();
                    let burst = if rev < 0.05 {
                        3.0 * (-60.0 * rev).exp()
                    } else {
                        0.0
                    };
                    (c as f64 + 1.0) * (std::f64::consts::TAU * mesh * t).sin()
                        + 0.4 * (std::f64::consts::TAU * 2.0 * mesh * t + 0.3).sin()
                        + burst * (std::f64::consts::TAU * 3100.0 * t).sin()
                        + 0.2 * noise
                })
                .collect()
        })
        .collect()
}

/// The first selected feature whose fingerprint value differs beyond
/// [`FINGERPRINT_TOLERANCE`] (or an empty name when the lengths differ), `None` when they agree.
pub fn fingerprint_mismatch(now: &[f64], then: &[f64], names: &[String]) -> Option<String> {
    let same = now.len() == then.len()
        && now
            .iter()
            .zip(then)
            .all(|(a, b)| (a - b).abs() <= FINGERPRINT_TOLERANCE * a.abs().max(b.abs()).max(1e-3));
    if same {
        return None;
    }
    let first = now
        .iter()
        .zip(then)
        .position(|(a, b)| a != b)
        .and_then(|i| names.get(i).cloned())
        .unwrap_or_default();
    Some(first)
}
