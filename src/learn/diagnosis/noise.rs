//! How noisy a record is, read from its synchronous average, and the warning a noisy record's
//! verdict carries.
//!
//! The synchronous fit ([`crate::features::synchronous`]) splits each channel into the part
//! periodic in the pinion's revolution and the rest: sensor noise, other shafts' vibration, and
//! whatever a speed that is off leaves unaveraged. The rest's power per degree of freedom the fit
//! leaves is the noise's, so the channel's SNR per sample is (power - noise power) / noise power.
//! On a periodic signal in white noise it is within half a decibel of the truth from 5 to 20 dB
//! on a 1 s record (unit test below). Other shafts' vibration reads as noise (too low a figure:
//! simulated 20 dB records read 13-21 dB, a 30 dB window 10-31 dB, the service test's bounds);
//! noise that is not white, such as an anti-alias filter's, reads somewhat too high.
//!
//! The verdict reads the averaged record, whose noise the fit has cut to the 2 K + 1 of n degrees
//! of freedom it keeps (0.9 / R of them, R revolutions): what decides is the SNR after averaging,
//! the per-sample SNR times R / 0.9. Why warn below [`NOISY_AVERAGED_SNR_DB`]: on fresh simulated
//! 1 s records (about 30 revolutions, so 15 dB of averaging) at 5 dB the default model called two
//! healthy records in five cracked, at 10 dB fewer than one in ten (`docs/evaluation.md`, section
//! 8, which gives the command), while 4 s records at 5 dB (21 dB of averaging) scored 97-98 %,
//! and single windows (2 dB of averaging) are unreliable already at 20 dB (section 4). A record
//! of fewer than [`MIN_JUDGED_REVOLUTIONS`] is not judged: its figure is mostly the other shafts'
//! (a simulated window at 30 dB reads below the threshold, service test). The verdict is still given,
//! with the warning that says how to get a firmer one.

use crate::features::synchronous::MAX_HARMONIC_FRACTION;
use crate::features::ChannelNoise;

/// SNR after averaging (dB) below which a record's verdict carries [`noisy_record_warning`]:
/// between a 1 s record at 5 dB (about 20 dB averaged) and one at 10 dB (about 25 dB), below a
/// 4 s record at 5 dB (about 26 dB). A single window at 20 dB reads about 22 dB, at the
/// threshold: windows sent alone are unreliable from 20 dB on anyway (send records).
pub const NOISY_AVERAGED_SNR_DB: f64 = 22.5;

/// Fewest revolutions averaged for a record to be judged noisy: a window sent alone (1.2 to 2
/// revolutions) cannot be told clean from noisy by its figure, and is warned anyway when its
/// features leave the training range.
pub const MIN_JUDGED_REVOLUTIONS: f64 = 4.0;

/// How [`noisy_record_warning`] starts (what `/metrics` counts).
pub const NOISY_WARNING_START: &str = "the record is noisy:";

/// Highest SNR reported, dB: a record without noise (a perfectly periodic one) reads as this,
/// so the figure stays a JSON number.
pub const MAX_SNR_DB: f64 = 120.0;

/// How noisy one averaged channel is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChannelSnr {
    /// SNR per sample, dB (at most [`MAX_SNR_DB`]): the sensor chain's.
    pub snr_db: f64,
    /// SNR of the averaged record, dB (at most [`MAX_SNR_DB`]): what the features see.
    pub averaged_snr_db: f64,
    /// Revolutions averaged.
    pub revolutions: f64,
}

/// A channel's SNR from its synchronous fit (`None` if it was not averaged).
///
/// The fit keeps 2 K + 1 of the record's n = R P degrees of freedom, K = 0.45 P to within the
/// tooth count (P the revolution in samples; the fit ends at a mesh order), so about 0.9 / R of
/// them: at most 7 % too many at 25-35 Hz, a few tenths of a dB on a window sent alone.
pub fn channel_snr(noise: &ChannelNoise) -> Option<ChannelSnr> {
    let a = noise.asynchronous_fraction;
    let kept = 2.0 * MAX_HARMONIC_FRACTION / noise.revolutions;
    let free = 1.0 - kept;
    if !(a.is_finite() && a >= 0.0 && free > 0.0) {
        return None;
    }
    // power / noise power - 1, both per sample: (residual / (a n)) / (residual / (free n)).
    let snr = if a == 0.0 {
        f64::INFINITY
    } else {
        free / a - 1.0
    };
    let db = |ratio: f64| (10.0 * ratio.max(1e-6).log10()).min(MAX_SNR_DB);
    Some(ChannelSnr {
        snr_db: db(snr),
        averaged_snr_db: db(snr / kept),
        revolutions: noise.revolutions,
    })
}

/// The record's noisiest averaged channel (lowest SNR after averaging).
pub fn record_snr(noise: &[ChannelNoise]) -> Option<ChannelSnr> {
    noise
        .iter()
        .filter_map(channel_snr)
        .min_by(|a, b| a.averaged_snr_db.total_cmp(&b.averaged_snr_db))
}

/// Whether a record whose noisiest channel reads `snr` gets [`noisy_record_warning`]: below
/// [`NOISY_AVERAGED_SNR_DB`] once averaged over at least [`MIN_JUDGED_REVOLUTIONS`].
pub fn is_noisy(snr: &ChannelSnr) -> bool {
    snr.revolutions >= MIN_JUDGED_REVOLUTIONS && snr.averaged_snr_db < NOISY_AVERAGED_SNR_DB
}

/// The warning for a record whose noisiest channel reads `snr`, if it is noisy ([`is_noisy`]).
pub fn noisy_record_warning(snr: &ChannelSnr) -> Option<String> {
    if !is_noisy(snr) {
        return None;
    }
    Some(format!(
        "{NOISY_WARNING_START} the shaft-synchronous part of its noisiest channel is {:.1} dB \
         above the rest per sample and {:.1} dB once averaged over its {:.1} revolutions (the \
         rest: sensor noise, other shafts' vibration, or a speed that is off); verdicts at such \
         noise are unreliable, healthy records often taken for damaged ones and small cracks \
         missed: a longer record (more revolutions) or a sensor nearer the mesh gives a firmer \
         one",
        snr.snr_db, snr.averaged_snr_db, snr.revolutions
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
                let got = channel_snr(&noise).unwrap().snr_db;
                assert!(
                    (got - snr).abs() < tolerance,
                    "{samples} samples, period {period}: {snr} dB read as {got}"
                );
            }
        }
    }

    #[test]
    fn only_a_record_noisy_once_averaged_is_warned() {
        // A 1 s record at 20 dB and at 5 dB (30 revolutions: 15 dB of averaging), a single
        // window at 15 dB (1.5 revolutions: 2 dB).
        let quiet = averaged(20_000, 666.7, 20.0, 1);
        let noisy = averaged(20_000, 666.7, 5.0, 2);
        let window = averaged(1000, 666.7, 15.0, 3);
        let snr = channel_snr(&noisy).unwrap();
        let gain = snr.averaged_snr_db - snr.snr_db;
        assert!(
            (gain - 10.0 * (30.0f64 / 0.9).log10()).abs() < 0.05,
            "{snr:?}"
        );
        let warn =
            |channels: &[ChannelNoise]| record_snr(channels).and_then(|s| noisy_record_warning(&s));
        assert!(warn(&[quiet]).is_none());
        let warning = warn(&[quiet, noisy]).unwrap();
        assert!(warning.contains("the record is noisy"), "{warning}");
        assert_eq!(record_snr(&[quiet, noisy]), Some(snr));
        // The noisiest channel is the one with the lowest figure once averaged: a 1 s record at
        // 10 dB is noisier per sample than a 0.25 s one at 12 dB, not once averaged.
        let longer = averaged(20_000, 666.7, 10.0, 4);
        let shorter = averaged(5_000, 666.7, 12.0, 5);
        let got = record_snr(&[longer, shorter]).unwrap();
        assert_eq!(got, channel_snr(&shorter).unwrap());
        assert!(got.snr_db > channel_snr(&longer).unwrap().snr_db);
        // A window (1.5 revolutions) is not judged, however noisy its figure.
        let window_snr = channel_snr(&window).unwrap();
        assert!(
            window_snr.averaged_snr_db < NOISY_AVERAGED_SNR_DB,
            "{window_snr:?}"
        );
        assert!(warn(&[window]).is_none());
        // Not averaged (no revolutions): nothing is claimed.
        assert_eq!(record_snr(&[ChannelNoise::default()]), None);
        assert_eq!(record_snr(&[]), None);
        let periodic = ChannelNoise {
            revolutions: 30.0,
            ..ChannelNoise::default()
        };
        let perfect = channel_snr(&periodic).unwrap();
        assert_eq!(
            (perfect.snr_db, perfect.averaged_snr_db),
            (MAX_SNR_DB, MAX_SNR_DB)
        );
    }
}
