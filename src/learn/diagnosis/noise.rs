//! How noisy a record is, read from its synchronous average, and the warning a noisy record's
//! verdict carries.
//!
//! The synchronous fit ([`crate::features::synchronous`]) splits each channel into the part
//! periodic in the pinion's revolution and the rest: sensor noise, and other shafts' vibration.
//! The rest's power per degree of freedom left by the fit is the noise's, so the channel's SNR
//! is (power - noise power) / noise power. On a periodic signal in white noise the estimate is
//! within about half a decibel of the truth from 5 to 20 dB on a 1 s record (unit test below);
//! vibration of other shafts counts as noise, so it errs towards warning.
//!
//! Why warn: on fresh simulated 1 s records at 5 dB the default model called about two healthy
//! records in five cracked, at 10 dB fewer than one in ten (`docs/evaluation.md`, section 8,
//! which gives the command). The verdict is still given, with the warning that says how to get
//! a firmer one: a longer record averages more revolutions and lowers the noise.

use crate::features::synchronous::MAX_HARMONIC_FRACTION;
use crate::features::ChannelNoise;

/// Estimated SNR (dB) below which a record's verdict carries [`noisy_record_warning`]: halfway
/// between 5 and 10 dB, which the estimate tells apart, and where the default model's false
/// alarms on healthy 1 s records rise several-fold.
pub const NOISY_RECORD_SNR_DB: f64 = 7.5;

/// A channel's estimated SNR, dB, from its synchronous fit (`None` if it was not averaged).
///
/// The fit keeps 2 K + 1 of the record's n = R P degrees of freedom, K = 0.45 P to within one
/// (P the revolution in samples, R the revolutions), so 0.9 / R of them.
pub fn channel_snr_db(noise: &ChannelNoise) -> Option<f64> {
    let a = noise.asynchronous_fraction;
    let free = 1.0 - 2.0 * MAX_HARMONIC_FRACTION / noise.revolutions;
    if !(a.is_finite() && a >= 0.0 && free > 0.0) {
        return None;
    }
    if a == 0.0 {
        return Some(f64::INFINITY);
    }
    // power / noise power - 1, both per sample: (residual / (a n)) / (residual / (free n)).
    let snr = free / a - 1.0;
    Some(10.0 * snr.max(1e-6).log10())
}

/// The SNR of the record's noisiest averaged channel, dB.
pub fn record_snr_db(noise: &[ChannelNoise]) -> Option<f64> {
    noise
        .iter()
        .filter_map(channel_snr_db)
        .min_by(f64::total_cmp)
}

/// The warning for a record noisier than [`NOISY_RECORD_SNR_DB`], if it is.
pub fn noisy_record_warning(noise: &[ChannelNoise]) -> Option<String> {
    let snr = record_snr_db(noise).filter(|s| *s < NOISY_RECORD_SNR_DB)?;
    Some(format!(
        "the record is noisy: the shaft-synchronous part of its noisiest channel stands about \
         {snr:.1} dB above the rest (noise, or other shafts' vibration); at such noise healthy \
         records are often called cracked and small cracks missed, so confirm the verdict with \
         a longer record (averaging more revolutions lowers the noise) or a sensor nearer the \
         mesh"
    ))
}

#[cfg(test)]
mod tests {
    use std::f64::consts::TAU;

    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, StandardNormal};

    use super::*;
    use crate::features::synchronous::synchronous_part_in_place;

    /// A shaft-periodic signal of unit power in white noise at `snr_db`, averaged like a
    /// channel of a request.
    fn averaged(samples: usize, period: f64, snr_db: f64, seed: u64) -> ChannelNoise {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let sd = 10f64.powf(-snr_db / 20.0);
        // Power 1: three harmonics of amplitude sqrt(2/3).
        let a = (2.0f64 / 3.0).sqrt();
        let mut x: Vec<f64> = (0..samples)
            .map(|t| {
                let phase = TAU * t as f64 / period;
                let s: f64 = [1.0, 19.0, 38.0]
                    .iter()
                    .map(|h| a * (h * phase + h).sin())
                    .sum();
                let e: f64 = StandardNormal.sample(&mut rng);
                s + sd * e
            })
            .collect();
        let fit = synchronous_part_in_place(&mut x, period).unwrap();
        ChannelNoise {
            revolutions: fit.revolutions,
            asynchronous_fraction: fit.asynchronous_fraction,
            ..ChannelNoise::default()
        }
    }

    #[test]
    fn the_estimate_reads_the_noise_it_was_given() {
        // A 1 s record at 20 kHz of a 30 Hz and a 26 Hz shaft, and a 0.05 s window.
        for (samples, period) in [(20_000, 666.7), (20_000, 769.3), (1000, 666.7)] {
            let tolerance = if samples < 5000 { 1.5 } else { 0.5 };
            for (i, snr) in [5.0, 10.0, 20.0].into_iter().enumerate() {
                let noise = averaged(samples, period, snr, i as u64);
                let got = channel_snr_db(&noise).unwrap();
                assert!(
                    (got - snr).abs() < tolerance,
                    "{samples} samples, period {period}: {snr} dB read as {got}"
                );
            }
        }
    }

    #[test]
    fn only_a_record_noisier_than_the_threshold_is_warned() {
        let quiet = averaged(20_000, 666.7, 20.0, 1);
        let noisy = averaged(20_000, 666.7, 5.0, 2);
        assert!(noisy_record_warning(&[quiet]).is_none());
        let warning = noisy_record_warning(&[quiet, noisy]).unwrap();
        assert!(warning.contains("the record is noisy"), "{warning}");
        // Not averaged (no revolutions): nothing is claimed.
        assert_eq!(record_snr_db(&[ChannelNoise::default()]), None);
        assert!(noisy_record_warning(&[]).is_none());
        let periodic = ChannelNoise {
            revolutions: 30.0,
            ..ChannelNoise::default()
        };
        assert_eq!(channel_snr_db(&periodic), Some(f64::INFINITY));
    }
}
