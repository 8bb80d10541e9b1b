//! The broadband level of a record's asynchronous part, blind to its tones.
//!
//! The synchronous average leaves `(2 K + 1) / n` of white noise in the averaged record but
//! almost none of a steady tone that is not a shaft harmonic (mains hum, another machine's
//! line): a tone averages out over the revolutions. The plain noise estimate (the residual's
//! power per degree of freedom, [`super::synchronous::SynchronousFit::noise_power`]) counts a
//! tone as noise all the same, so the noise-aware indicators take the crack's excess for noise:
//! a tone at -10 dB of a channel's power hid 1.3 mm cracks with no warning
//! (`scripts/sensor-glitches`). The floor here is the median of the residual's Welch spectrum
//! over the fitted band instead of its mean: tones fill a few bins, white noise all of them.
//!
//! The plain estimate also spreads the residual's power evenly up to the Nyquist frequency,
//! but a real sensor's noise passes the DAQ's anti-alias filter: flat to its pass edge, rolled
//! off above, so more of it lies in the fitted band (to 0.45 of the rate) than the even spread
//! says, and the average keeps more than the estimate allows for (18 of 40 healthy records at
//! 10 dB read cracked, docs/evaluation.md). The in-band level is the mean of the same Welch
//! spectrum over the fitted band: white noise reads as the residual's power does, tones and
//! the gear shaft's lines count as they do there, and noise rolled off above the band is not
//! spread into it.
//!
//! The in-band level with its lines capped is that mean with each bin counted at most
//! [`LINE_CAP`] times the median of its neighbourhood: no bin of white noise stands that high,
//! so white noise (filtered or not) reads exactly the in-band level, while a tone, which the
//! average removes, counts as a few bins of the floor beneath it rather than as noise the
//! average kept (a tone at -10 dB of a channel's power holds as much as the noise of a 10 dB
//! record, so the in-band level counted it as twice the noise).

use std::f64::consts::TAU;

use rustfft::num_complex::Complex;

use super::spectrum::with_planner;
use super::synchronous::{ResidualLine, SynchronousFit, MAX_HARMONIC_FRACTION};

/// Longest Welch segment, samples (20 Hz bins at 20 kHz: a tone fills about four of 460).
const MAX_SEGMENT_SAMPLES: usize = 1024;

/// Shortest Welch segment, samples.
const MIN_SEGMENT_SAMPLES: usize = 32;

/// Most a bin of the Welch spectrum counts in [`in_band_capped_variance`], in medians of its
/// neighbourhood. A bin of white noise averaged over a 1 s record's 38 segments, or over the 14
/// of a 0.05 s window, stays below 3 medians of the whole band (unit test, 40 records each).
pub const LINE_CAP: f64 = 4.0;

/// Bins on either side of a bin in its neighbourhood (about 300 Hz at 20 kHz with 1,024-point
/// segments): wide against a tone's four bins, narrow against a resonance or an anti-alias
/// filter's roll-off, which raise or lower the whole neighbourhood and so are not capped.
const NEIGHBOURHOOD_BINS: usize = 16;

/// The white-noise variance per sample that would give `residual`'s Welch spectrum its median
/// level over the bins up to `max_frequency_fraction` of the sample rate (Hann segments of a
/// quarter of the record, at most `MAX_SEGMENT_SAMPLES`, overlapping by half). `None` for a
/// record whose quarter is shorter than `MIN_SEGMENT_SAMPLES` (under 128 samples).
///
/// Normalised so that white noise of variance s^2 reads s^2 (up to the median's bias, under
/// 3 % for two dozen segments and under 1 % for a 1 s record's 38).
pub fn broadband_variance(residual: &[f64], max_frequency_fraction: f64) -> Option<f64> {
    let (mut levels, _) = welch_levels(residual, max_frequency_fraction)?;
    let mid = levels.len() / 2;
    Some(*levels.select_nth_unstable_by(mid, f64::total_cmp).1)
}

/// The white-noise variance per sample that would give `residual`'s Welch spectrum its mean
/// level over the bins up to `max_frequency_fraction` of the sample rate (the segments of
/// [`broadband_variance`]; `None` likewise).
pub fn in_band_variance(residual: &[f64], max_frequency_fraction: f64) -> Option<f64> {
    let (levels, _) = welch_levels(residual, max_frequency_fraction)?;
    Some(levels.iter().sum::<f64>() / levels.len() as f64)
}

/// [`in_band_variance`] with each bin counted at most [`LINE_CAP`] times the median of the bins
/// within `NEIGHBOURHOOD_BINS` of it: the same bits when no bin stands that high.
pub fn in_band_capped_variance(residual: &[f64], max_frequency_fraction: f64) -> Option<f64> {
    in_band_capped(residual, max_frequency_fraction).map(|(variance, _)| variance)
}

/// [`in_band_capped_variance`] and the strongest line it capped: its frequency as a fraction of
/// the sample rate, and its power per sample above its neighbourhood's median (the bins within
/// [`LINE_BINS`] of its peak; a Hann window's main lobe spans two on either side).
fn in_band_capped(
    residual: &[f64],
    max_frequency_fraction: f64,
) -> Option<(f64, Option<(f64, f64)>)> {
    let (levels, len) = welch_levels(residual, max_frequency_fraction)?;
    let (capped, peak) = cap_lines(&levels);
    let variance = capped.iter().sum::<f64>() / capped.len() as f64;
    let line = peak.map(|(k, median)| {
        let first = k.saturating_sub(LINE_BINS);
        let around = &levels[first..(k + LINE_BINS + 1).min(levels.len())];
        let (mut excess, mut moment) = (0.0, 0.0);
        for (i, l) in around.iter().enumerate() {
            let e = (l - median).max(0.0);
            excess += e;
            // Level j is bin j + 1 (bin 0 is left out).
            moment += e * (first + i + 1) as f64;
        }
        // The excess's centroid places a tone between bins (50 Hz between the 39 and 59 Hz
        // bins of a 1 s record); a level is a variance per sample per bin, and a one-sided
        // bin holds 2 / len of the power.
        (moment / excess / len as f64, excess * 2.0 / len as f64)
    });
    Some((variance, line))
}

/// Bins on either side of a line's peak counted in its power.
const LINE_BINS: usize = 3;

/// `levels` with each one cut to [`LINE_CAP`] times its neighbourhood's median, and the
/// highest level cut with its median. The median is only taken where a level exceeds the cap
/// times the neighbourhood's least level (the median is at least that), so white noise costs a
/// pass of comparisons.
fn cap_lines(levels: &[f64]) -> (Vec<f64>, Option<(usize, f64)>) {
    let mut scratch = Vec::with_capacity(2 * NEIGHBOURHOOD_BINS + 1);
    let mut peak: Option<(usize, f64)> = None;
    let capped = (0..levels.len())
        .map(|k| {
            let around = &levels[k.saturating_sub(NEIGHBOURHOOD_BINS)
                ..(k + NEIGHBOURHOOD_BINS + 1).min(levels.len())];
            let least = around.iter().copied().fold(f64::INFINITY, f64::min);
            if levels[k] <= LINE_CAP * least {
                return levels[k];
            }
            scratch.clear();
            scratch.extend_from_slice(around);
            let mid = scratch.len() / 2;
            let median = *scratch.select_nth_unstable_by(mid, f64::total_cmp).1;
            let cap = LINE_CAP * median;
            if levels[k] > cap && peak.is_none_or(|(p, _)| levels[k] > levels[p]) {
                peak = Some((k, median));
            }
            levels[k].min(cap)
        })
        .collect();
    (capped, peak)
}

/// The residual's Welch spectrum, normalised to a variance per sample, over the bins from the
/// first to `max_frequency_fraction` of the sample rate, and the segments' length.
fn welch_levels(residual: &[f64], max_frequency_fraction: f64) -> Option<(Vec<f64>, usize)> {
    let n = residual.len();
    let len = prev_power_of_two(n / 4).min(MAX_SEGMENT_SAMPLES);
    if len < MIN_SEGMENT_SAMPLES {
        return None;
    }
    let hop = len / 2;
    let segments = (n - len) / hop + 1;
    let window: Vec<f64> = (0..len)
        .map(|t| 0.5 - 0.5 * (TAU * t as f64 / len as f64).cos())
        .collect();
    let window_power: f64 = window.iter().map(|w| w * w).sum();
    let bins = ((max_frequency_fraction * len as f64).floor() as usize).clamp(2, len / 2);
    let fft = with_planner(|p| p.plan_fft_forward(len));
    let mut psd = vec![0.0; bins];
    let mut buf = vec![Complex::new(0.0, 0.0); len];
    // Two real segments per complex transform (one as the real part, one as the imaginary),
    // separated by the conjugate symmetry of real spectra.
    for first in (0..segments).step_by(2) {
        let second = (first + 1 < segments).then_some(first + 1);
        for (t, b) in buf.iter_mut().enumerate() {
            let re = residual[first * hop + t] * window[t];
            let im = second.map_or(0.0, |s| residual[s * hop + t] * window[t]);
            *b = Complex::new(re, im);
        }
        fft.process(&mut buf);
        for (k, p) in psd.iter_mut().enumerate() {
            // Bin -k, with no division per bin.
            let mirror = if k == 0 { 0 } else { len - k };
            let (z, mirror) = (buf[k], buf[mirror].conj());
            let (a, b) = ((z + mirror) * 0.5, (z - mirror) * Complex::new(0.0, -0.5));
            *p += a.norm_sqr() + if second.is_some() { b.norm_sqr() } else { 0.0 };
        }
    }
    // Bin 0 holds the mean the fit removed; it is no noise.
    let levels = psd[1..]
        .iter()
        .map(|p| p / (segments as f64 * window_power))
        .collect();
    Some((levels, len))
}

/// Replaces the fit's residual-based noise figures by the residual's broadband floor
/// ([`broadband_variance`]; `original` the channel before the fit, `averaged` its synchronous
/// part): the white-noise variance that floor implies, in place of the residual's power per
/// degree of freedom, and the share of the record's energy that noise would carry. A record
/// too short for the floor keeps the fit's figures. Only for the plain fit, whose synchronous
/// part lines up with the record sample for sample (an order-tracked one is read at the mean
/// speed and keeps the fit's figures).
pub fn broadband_noise(fit: &mut SynchronousFit, original: &[f64], averaged: &[f64]) {
    let Some(variance) = residual_level(original, averaged, broadband_variance) else {
        return;
    };
    let n = original.len() as f64;
    let kept = (2 * fit.harmonics + 1) as f64;
    // The residual holds n - kept of the noise's n degrees of freedom, spread over the band.
    let per_dof = variance * n / (n - kept).max(1.0);
    fit.noise_power = per_dof * kept / n;
    let mean = original.iter().sum::<f64>() / n;
    let energy: f64 = original.iter().map(|v| (v - mean) * (v - mean)).sum();
    fit.asynchronous_fraction = if energy > 0.0 {
        (per_dof * (n - kept) / energy).min(1.0)
    } else {
        0.0
    };
}

/// Replaces the fit's noise power by the residual's in-band level ([`in_band_variance`]): the
/// variance per degree of freedom the residual holds in the fitted band, the fit's 2 K harmonic
/// degrees of freedom taken out of the band's, times what the average keeps. The asynchronous
/// share stays the fit's (a measured share, not a noise model). A record too short for the
/// Welch spectrum keeps the fit's figures. `original` and `averaged` are sample for sample: the
/// plain fit's record, or an order-tracked one's angle-domain resampling.
pub fn in_band_noise(fit: &mut SynchronousFit, original: &[f64], averaged: &[f64]) {
    in_band_noise_by(fit, original, averaged, in_band_variance);
}

/// [`in_band_noise`] with the residual's lines capped ([`in_band_capped_variance`]): a tone,
/// which the average removes, is not read as noise the average kept. The strongest line capped
/// is kept in the fit ([`SynchronousFit::strongest_line`]), for the warning a strong one earns.
pub fn in_band_capped_noise(fit: &mut SynchronousFit, original: &[f64], averaged: &[f64]) {
    let mut line = None;
    in_band_noise_by(fit, original, averaged, |residual, fraction| {
        let (variance, found) = in_band_capped(residual, fraction)?;
        line = found;
        Some(variance)
    });
    // The channel's power is read only for a line found (most records hold none).
    fit.strongest_line = line.and_then(|(frequency_fraction, line_power)| {
        let n = original.len() as f64;
        let mean = original.iter().sum::<f64>() / n;
        let power = original
            .iter()
            .map(|v| (v - mean) * (v - mean))
            .sum::<f64>()
            / n;
        (power > 0.0).then_some(ResidualLine {
            frequency_fraction,
            share: line_power / power,
            removed: false,
        })
    });
}

/// The in-band noise power from the residual's level as `read` gives it.
fn in_band_noise_by(
    fit: &mut SynchronousFit,
    original: &[f64],
    averaged: &[f64],
    read: impl FnOnce(&[f64], f64) -> Option<f64>,
) {
    let Some(level) = residual_level(original, averaged, read) else {
        return;
    };
    let n = original.len() as f64;
    let kept = (2 * fit.harmonics + 1) as f64;
    // A real record's band to the fraction holds 2 fraction n degrees of freedom; the fit took
    // 2 K of them (its mean is bin 0, outside the levels).
    let band = 2.0 * MAX_HARMONIC_FRACTION * n;
    let per_dof = level * band / (band - 2.0 * fit.harmonics as f64).max(1.0);
    fit.noise_power = per_dof * kept / n;
}

/// A reader of a record's noise into its fit ([`broadband_noise`], [`in_band_noise`],
/// [`in_band_capped_noise`]): the fit,
/// the channel before it, its synchronous part, sample for sample.
pub type NoiseReader = fn(&mut SynchronousFit, &[f64], &[f64]);

/// `read` (a level of [`welch_levels`]) of what the fit left of `original` over the fitted band.
fn residual_level(
    original: &[f64],
    averaged: &[f64],
    read: impl FnOnce(&[f64], f64) -> Option<f64>,
) -> Option<f64> {
    let residual: Vec<f64> = original.iter().zip(averaged).map(|(x, s)| x - s).collect();
    read(&residual, MAX_HARMONIC_FRACTION)
}

/// The width of one bin of the Welch spectrum read from `n` samples, as a fraction of the rate.
pub fn welch_bin_fraction(n: usize) -> f64 {
    1.0 / prev_power_of_two(n / 4).clamp(MIN_SEGMENT_SAMPLES, MAX_SEGMENT_SAMPLES) as f64
}

fn prev_power_of_two(n: usize) -> usize {
    n.checked_ilog2().map_or(0, |log| 1 << log)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    fn white(n: usize, sigma: f64, seed: u64) -> Vec<f64> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let normal = Normal::new(0.0, sigma).unwrap();
        (0..n).map(|_| normal.sample(&mut rng)).collect()
    }

    #[test]
    fn white_noise_reads_its_variance() {
        for (n, seed) in [(20_000, 1), (80_000, 2), (1_000, 3)] {
            let x = white(n, 0.7, seed);
            let got = broadband_variance(&x, 0.45).unwrap();
            let tolerance = if n >= 20_000 { 0.05 } else { 0.15 };
            assert!(
                (got / 0.49 - 1.0).abs() < tolerance,
                "n {n}: {got} against 0.49"
            );
        }
    }

    #[test]
    fn tones_do_not_raise_the_floor_but_count_in_the_mean() {
        let mut x = white(20_000, 0.1, 4);
        let plain = broadband_variance(&x, 0.45).unwrap();
        // Two tones each with 30 times the noise's power (50 Hz hum and a line at 1234.5 Hz,
        // at 20 kHz).
        for (t, v) in x.iter_mut().enumerate() {
            let t = t as f64 / 20_000.0;
            *v += 0.1 * 60f64.sqrt() * ((TAU * 50.0 * t).sin() + (TAU * 1234.5 * t).cos());
        }
        let with_tones = broadband_variance(&x, 0.45).unwrap();
        let mean = x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64;
        assert!(mean > 30.0 * plain, "{mean} {plain}");
        assert!(
            (with_tones / plain - 1.0).abs() < 0.05,
            "{with_tones} vs {plain}"
        );
    }

    #[test]
    fn the_in_band_level_reads_white_noise_as_its_variance_and_filtered_noise_in_band() {
        let x = white(20_000, 0.7, 5);
        let got = in_band_variance(&x, 0.45).unwrap();
        assert!((got / 0.49 - 1.0).abs() < 0.03, "{got}");
        // The same power rolled off above 0.4 of the rate: denser below it.
        let mut y = vec![0.0; 20_000];
        let filter = crate::dynamics::daq::AntiAliasFilter::default();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(6);
        let signal: Vec<f64> = (0..20_000).map(|t| (t as f64 * 0.01).sin()).collect();
        y.copy_from_slice(&signal);
        crate::dynamics::daq::add_filtered_noise(&mut y, 0.0, &filter, &mut rng);
        let noise: Vec<f64> = y.iter().zip(&signal).map(|(a, b)| a - b).collect();
        let variance = noise.iter().map(|v| v * v).sum::<f64>() / noise.len() as f64;
        let in_band = in_band_variance(&noise, 0.45).unwrap();
        assert!(in_band > 1.05 * variance, "{in_band} vs {variance}");
    }

    #[test]
    fn capping_lines_leaves_white_and_filtered_noise_bit_for_bit() {
        // A 4 s and a 1 s record, a 0.05 s window sent alone, and noise rolled off by a DAQ.
        for (n, seed) in [(80_000, 7), (20_000, 8), (1_000, 9), (20_000, 10)] {
            let mut x = white(n, 0.3, seed);
            if seed == 10 {
                let filter = crate::dynamics::daq::AntiAliasFilter::default();
                let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
                x = vec![0.0; n];
                crate::dynamics::daq::add_filtered_noise(&mut x, 0.0, &filter, &mut rng);
            }
            let plain = in_band_variance(&x, 0.45).unwrap();
            let capped = in_band_capped_variance(&x, 0.45).unwrap();
            assert_eq!(capped.to_bits(), plain.to_bits(), "n {n}, seed {seed}");
        }
    }

    #[test]
    fn no_bin_of_white_noise_comes_near_the_cap() {
        for n in [20_000, 1_000] {
            for seed in 100..140 {
                let (levels, _) = welch_levels(&white(n, 1.0, seed), 0.45).unwrap();
                let mut sorted = levels.clone();
                sorted.sort_by(f64::total_cmp);
                let median = sorted[sorted.len() / 2];
                let top = sorted[sorted.len() - 1];
                assert!(
                    top < 0.75 * LINE_CAP * median,
                    "n {n}, seed {seed}: {top} / {median}"
                );
            }
        }
    }

    #[test]
    fn capped_lines_leave_a_tone_out_and_a_resonance_in() {
        let noise = white(20_000, 0.1, 11);
        let plain = in_band_variance(&noise, 0.45).unwrap();
        // The two tones of the test above, each with 30 times the noise's power.
        let mut toned = noise.clone();
        for (t, v) in toned.iter_mut().enumerate() {
            let t = t as f64 / 20_000.0;
            *v += 0.1 * 60f64.sqrt() * ((TAU * 50.0 * t).sin() + (TAU * 1234.5 * t).cos());
        }
        let counted = in_band_variance(&toned, 0.45).unwrap();
        let capped = in_band_capped_variance(&toned, 0.45).unwrap();
        assert!(counted > 30.0 * plain, "{counted} vs {plain}");
        // Each tone's Hann leakage puts a few bins beside it above the cap too: a few medians
        // each, against the thousands the tone's bins held.
        assert!(
            capped > plain && capped < 1.1 * plain,
            "{capped} vs {plain}"
        );
        // A resonance: noise 20 times denser from 2 to 3.5 kHz (77 bins), as a structure's mode
        // colours a real sensor's noise. It is noise the average keeps, and counts in full.
        let mut spectrum: Vec<Complex<f64>> = white(20_000, 0.1, 12)
            .into_iter()
            .map(|v| Complex::new(v, 0.0))
            .collect();
        with_planner(|p| p.plan_fft_forward(20_000)).process(&mut spectrum);
        for (k, z) in spectrum.iter_mut().enumerate() {
            let f = k.min(20_000 - k) as f64;
            if !(2_000.0..3_500.0).contains(&f) {
                *z = Complex::new(0.0, 0.0);
            }
        }
        with_planner(|p| p.plan_fft_inverse(20_000)).process(&mut spectrum);
        let coloured: Vec<f64> = noise
            .iter()
            .zip(&spectrum)
            .map(|(v, z)| v + 20f64.sqrt() * z.re / 20_000.0)
            .collect();
        let counted = in_band_variance(&coloured, 0.45).unwrap();
        let capped = in_band_capped_variance(&coloured, 0.45).unwrap();
        assert!(counted > 2.0 * plain, "{counted} vs {plain}");
        assert_eq!(capped.to_bits(), counted.to_bits());
    }

    #[test]
    fn the_band_limits_what_is_read_and_short_records_read_nothing() {
        // Noise only above the band read: the floor below it is empty.
        let x: Vec<f64> = (0..20_000)
            .map(|t| if t % 2 == 0 { 1.0 } else { -1.0 })
            .collect();
        assert!(broadband_variance(&x, 0.45).unwrap() < 1e-20);
        assert_eq!(broadband_variance(&[1.0; 100], 0.45), None);
        assert_eq!(prev_power_of_two(1000), 512);
        assert_eq!(prev_power_of_two(1024), 1024);
    }
}
