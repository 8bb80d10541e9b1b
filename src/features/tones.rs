//! Steady tones that are no shaft harmonic, taken out of a record before its synchronous average.
//!
//! A tone (mains hum, another machine's line) averages out over the revolutions, but over a
//! record of finite length a strong one leaks into the shaft orders beside it: they are not
//! mesh orders, so the mesh-synchronous residual reads the leak as a modulation once per
//! revolution, as it reads a crack (clean healthy records with 50 Hz hum at -10 dB of each
//! channel's power were called cracked, `scripts/sensor-glitches`). A model whose noise reader
//! caps the residual's lines finds such a tone as the strongest capped line
//! ([`super::synchronous::ResidualLine`]); here its frequency is refined on the residual (its
//! padded spectrum, then the peak of its spectrum between that one's bins), the tone
//! fitted by least squares and subtracted from the record, and the record averaged again. A
//! simulated record holds no line that strong (its own lines hold under 1e-4 of a channel's
//! power, white noise none above the cap), so training records, and a model trained on them,
//! are unchanged.

use std::f64::consts::TAU;

use rustfft::num_complex::Complex;

use super::noise_floor::{welch_bin_fraction, NoiseReader};
use super::spectrum::PaddedSpectrum;
use super::synchronous::{synchronous_part_to_mesh_in_place, SynchronousFit};

/// Share of a channel's power from which its residual's strongest line is taken out: -23 dB.
pub const TONE_REMOVAL_SHARE: f64 = 0.005;

/// Most tones taken out of one channel.
pub const MAX_TONES: usize = 4;

/// Fewest revolutions of a record whose tones are taken out: a window sent alone spans too few
/// spectral bins to tell a tone from the signal's own lines.
pub const MIN_TONE_REVOLUTIONS: f64 = 4.0;

/// Takes the strong tones out of a channel averaged by `fit`: `averaged` its synchronous part,
/// `original` the channel before the fit (both replaced by the channel without the tones and its
/// average), `period_samples` and `teeth` as the fit had them, `read` the noise reader that
/// found the lines. Returns the fit of the cleaned channel, its strongest line the first tone
/// taken out (marked removed, its share of the channel's power as it came), or `fit` as it was.
pub fn remove_tones(
    averaged: &mut [f64],
    original: &mut [f64],
    fit: SynchronousFit,
    period_samples: f64,
    teeth: u32,
    read: NoiseReader,
) -> SynchronousFit {
    if fit.revolutions < MIN_TONE_REVOLUTIONS {
        return fit;
    }
    let halfwidth = 1.5 * welch_bin_fraction(original.len());
    let mut current = fit;
    let mut removed = 0;
    while let Some(line) = current
        .strongest_line
        .filter(|l| l.share >= TONE_REMOVAL_SHARE && removed < MAX_TONES)
    {
        let residual: Vec<f64> = original
            .iter()
            .zip(&*averaged)
            .map(|(x, s)| x - s)
            .collect();
        let fraction = refine_tone(&residual, line.frequency_fraction, halfwidth);
        subtract_tone(original, &residual, fraction);
        averaged.copy_from_slice(original);
        let Some(mut refit) = synchronous_part_to_mesh_in_place(averaged, period_samples, teeth)
        else {
            break;
        };
        read(&mut refit, original, averaged);
        current = refit;
        removed += 1;
    }
    if removed > 0 {
        current.strongest_line = fit.strongest_line.map(|mut l| {
            l.removed = true;
            l
        });
    }
    current
}

/// The frequency, as a fraction of the rate, of the strongest line of `residual` within
/// `halfwidth` of `guess`: the largest bin of its padded spectrum ([`PaddedSpectrum`], the speed
/// stages' own: Hann-windowed, zero-padded at least 4 times), then the peak of its plain
/// spectrum between that bin's neighbours (golden-section search; the main lobe of a record of
/// n samples is 2 / n wide, at least eight padded bins, so the search stays on it).
pub fn refine_tone(residual: &[f64], guess: f64, halfwidth: f64) -> f64 {
    let spectrum = PaddedSpectrum::of(residual);
    let size = spectrum.size;
    let to_bin = |f: f64| (f * size as f64).round().clamp(1.0, (size / 2 - 1) as f64) as usize;
    let (low, high) = (to_bin(guess - halfwidth), to_bin(guess + halfwidth));
    let peak = (low..=high.max(low))
        .max_by(|&a, &b| spectrum.power[a].total_cmp(&spectrum.power[b]))
        .unwrap_or(low);
    let power = |f: f64| dtft(residual, f).norm_sqr();
    let (mut a, mut b) = (
        (peak as f64 - 1.0) / size as f64,
        (peak as f64 + 1.0) / size as f64,
    );
    let ratio = (5f64.sqrt() - 1.0) / 2.0;
    let (mut c, mut d) = (b - ratio * (b - a), a + ratio * (b - a));
    let (mut pc, mut pd) = (power(c), power(d));
    // Each step keeps 0.618 of the interval: 20 steps bring two padded bins to 1e-4 of one
    // (2e-5 Hz on a 1 s record at 20 kHz).
    for _ in 0..20 {
        if pc > pd {
            b = d;
            (d, pd) = (c, pc);
            c = b - ratio * (b - a);
            pc = power(c);
        } else {
            a = c;
            (c, pc) = (d, pd);
            d = a + ratio * (b - a);
            pd = power(d);
        }
    }
    (a + b) / 2.0
}

/// `sum_t x_t exp(-2 pi i f t)`, `f` a fraction of the rate.
fn dtft(x: &[f64], fraction: f64) -> Complex<f64> {
    let step = Complex::from_polar(1.0, -TAU * fraction);
    let mut phasor = Complex::new(1.0, 0.0);
    let mut sum = Complex::new(0.0, 0.0);
    for (t, &v) in x.iter().enumerate() {
        // Restarted exactly every 1,024 samples, so rounding does not build up over a record.
        if t % 1024 == 0 {
            phasor = Complex::from_polar(1.0, -TAU * fraction * t as f64);
        }
        sum += phasor * v;
        phasor *= step;
    }
    sum
}

/// Subtracts from `x` the sinusoid at `fraction` of the rate fitted to `residual` by least
/// squares (cosine and sine together, so a tone of few cycles is fitted as well as a long one).
pub fn subtract_tone(x: &mut [f64], residual: &[f64], fraction: f64) {
    let w = TAU * fraction;
    // Each sample's sine and cosine, made once for the fit and the subtraction.
    let basis: Vec<(f64, f64)> = (0..residual.len())
        .map(|t| (w * t as f64).sin_cos())
        .collect();
    let (mut cc, mut cs, mut ss, mut rc, mut rs) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for (&r, &(s, c)) in residual.iter().zip(&basis) {
        cc += c * c;
        cs += c * s;
        ss += s * s;
        rc += r * c;
        rs += r * s;
    }
    let det = cc * ss - cs * cs;
    if det.abs() <= f64::EPSILON * cc * ss {
        return;
    }
    let a = (rc * ss - rs * cs) / det;
    let b = (rs * cc - rc * cs) / det;
    for (v, &(s, c)) in x.iter_mut().zip(&basis) {
        *v -= a * c + b * s;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tone_s_frequency_is_found_between_bins_and_the_tone_taken_out() {
        let fs = 20_000.0;
        let tone = |t: usize| 3.0 * (TAU * 50.0 * t as f64 / fs + 0.7).sin();
        let x: Vec<f64> = (0..20_000)
            .map(|t| tone(t) + 0.01 * ((t * 7919 % 1000) as f64 / 500.0 - 1.0))
            .collect();
        // The guess a 1 s record's Welch bins give: 50 Hz is 0.56 of the way from 39 to 59 Hz.
        let got = refine_tone(&x, 58.6 / fs, 1.5 * 19.53 / fs);
        assert!((got * fs - 50.0).abs() < 1e-3, "{} Hz", got * fs);
        let mut cleaned = x.clone();
        subtract_tone(&mut cleaned, &x, got);
        let power = |v: &[f64]| v.iter().map(|s| s * s).sum::<f64>() / v.len() as f64;
        // What is left is the small noise, not the tone (power 4.5).
        assert!(power(&cleaned) < 1e-4, "{}", power(&cleaned));
    }
}
