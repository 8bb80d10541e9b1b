//! One channel's zero-padded power spectrum, computed once and read by every speed stage.
//!
//! The speed search ([`super::speed`]) reads a Hann-windowed spectrum zero-padded 2x, the speed
//! refinement ([`super::synchronous::refine_shaft_speed`]) the same spectrum padded 4x. Both pad
//! to a power of two, so the 4x length is exactly twice the 2x one, and the even bins of the 4x
//! spectrum *are* the 2x spectrum (the record is shorter than either length, so nothing folds).
//! One transform per channel therefore serves both, and it is done as a half-length complex FFT
//! of the real record (the even and odd samples as one complex sequence), which halves it again.
//! A 1 s record of two channels at 20 kHz used to cost four transforms of 65,536 to 131,072
//! points before its features; it now costs two of 65,536.

use std::cell::RefCell;
use std::f64::consts::TAU;
use std::sync::Arc;

use rustfft::num_complex::Complex;
use rustfft::{Fft, FftPlanner};

/// A channel's Hann-windowed, mean-removed power spectrum, zero-padded to the power of two at
/// or above four times its length: `power[k]` for bins `k < size / 2`, bin width `fs / size`.
#[derive(Debug, Clone, PartialEq)]
pub struct PaddedSpectrum {
    /// Samples of the channel it was computed from.
    pub samples: usize,
    /// Transform length (a power of two, >= 4 x `samples`).
    pub size: usize,
    /// |X_k|^2 for k in 0..size/2.
    pub power: Vec<f64>,
}

impl PaddedSpectrum {
    /// The spectrum of `x` (any length >= 2; shorter inputs give an all-zero spectrum).
    pub fn of(x: &[f64]) -> Self {
        let n = x.len();
        let size = (4 * n).next_power_of_two().max(4);
        let power = if n >= 2 {
            SCRATCH.with(|cell| cell.borrow_mut().power(x, size))
        } else {
            vec![0.0; size / 2]
        };
        Self {
            samples: n,
            size,
            power,
        }
    }

    /// Bin width at sample rate `sample_rate_hz`, Hz.
    pub fn bin_hz(&self, sample_rate_hz: f64) -> f64 {
        sample_rate_hz / self.size as f64
    }

    /// The spectrum padded to half the length (2x): every other bin, `size / 4` of them.
    pub fn half_padded(&self) -> impl Iterator<Item = f64> + '_ {
        self.power.iter().step_by(2).copied()
    }
}

/// Buffers and plans reused by every spectrum on a thread (a 1 s record's transform buffer is a
/// megabyte; fresh allocations paid for it in page faults on every request).
#[derive(Default)]
struct Scratch {
    /// (n, Hann window of n samples), the few lengths last used (a record and its parts).
    hann: Vec<(usize, Vec<f64>)>,
    /// (size, exp(-2 pi i k / size) for k < size / 2).
    twiddles: Vec<(usize, Vec<Complex<f64>>)>,
    buf: Vec<Complex<f64>>,
    fft_scratch: Vec<Complex<f64>>,
}

/// Lengths of windows and twiddles kept per thread.
const CACHED_LENGTHS: usize = 4;

thread_local! {
    static SCRATCH: RefCell<Scratch> = RefCell::new(Scratch::default());
    /// FFT plans by length, shared by every transform of this layer on this thread (planning
    /// costs more than a transform of a few thousand points).
    static PLANNER: RefCell<FftPlanner<f64>> = RefCell::new(FftPlanner::new());
}

/// Runs `f` with this thread's FFT planner.
pub(super) fn with_planner<R>(f: impl FnOnce(&mut FftPlanner<f64>) -> R) -> R {
    PLANNER.with(|p| f(&mut p.borrow_mut()))
}

impl Scratch {
    /// `|X_k|^2` for `k < size / 2`, X the `size`-point DFT of the windowed, mean-removed,
    /// zero-padded x (each buffer written once: zeroing them first was a tenth of the speed
    /// stage's memory traffic).
    fn power(&mut self, x: &[f64], size: usize) -> Vec<f64> {
        let n = x.len();
        let half = size / 2;
        let fft: Arc<dyn Fft<f64>> = with_planner(|p| p.plan_fft_forward(half));
        let hann = cached(&mut self.hann, n, || {
            (0..n)
                .map(|t| 0.5 - 0.5 * (TAU * t as f64 / (n - 1) as f64).cos())
                .collect()
        });
        let mean = x.iter().sum::<f64>() / n as f64;
        // z_j = y_2j + i y_2j+1 of the windowed record y (zero beyond n).
        self.buf.clear();
        self.buf
            .extend(x.chunks(2).zip(hann.chunks(2)).map(|(pair, w)| {
                let re = (pair[0] - mean) * w[0];
                let im = pair.get(1).map_or(0.0, |v| (v - mean) * w[1]);
                Complex::new(re, im)
            }));
        self.buf.resize(half, Complex::new(0.0, 0.0));
        let len = fft.get_inplace_scratch_len();
        if self.fft_scratch.len() < len {
            self.fft_scratch.resize(len, Complex::new(0.0, 0.0));
        }
        fft.process_with_scratch(&mut self.buf, &mut self.fft_scratch[..len]);
        let twiddles = cached(&mut self.twiddles, size, || {
            (0..half)
                .map(|k| {
                    let (s, c) = (-TAU * k as f64 / size as f64).sin_cos();
                    Complex::new(c, s)
                })
                .collect()
        });
        // X_k = E_k + W^k O_k with E, O the spectra of the even and odd samples:
        // E_k = (Z_k + conj Z_{M-k}) / 2, O_k = (Z_k - conj Z_{M-k}) / 2i.
        let combine = |z: Complex<f64>, mirror: Complex<f64>, twiddle: Complex<f64>| {
            let even = (z + mirror) * 0.5;
            let odd = (z - mirror) * Complex::new(0.0, -0.5);
            (even + twiddle * odd).norm_sqr()
        };
        let mut power = Vec::with_capacity(half);
        power.push(combine(self.buf[0], self.buf[0].conj(), twiddles[0]));
        // Z_{M-k} for k = 1..M runs backwards over buf[1..M].
        let mirrors = self.buf[1..].iter().rev();
        power.extend(
            self.buf[1..]
                .iter()
                .zip(mirrors)
                .zip(&twiddles[1..])
                .map(|((z, m), t)| combine(*z, m.conj(), *t)),
        );
        power
    }
}

/// The entry for `key` in a small most-recent-first cache, made by `make` when missing.
fn cached<T>(cache: &mut Vec<(usize, Vec<T>)>, key: usize, make: impl FnOnce() -> Vec<T>) -> &[T] {
    match cache.iter().position(|(k, _)| *k == key) {
        Some(i) => {
            let entry = cache.remove(i);
            cache.insert(0, entry);
        }
        None => {
            cache.insert(0, (key, make()));
            cache.truncate(CACHED_LENGTHS);
        }
    }
    &cache[0].1
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The same spectrum by a plain complex FFT of the windowed record zero-padded to `size`.
    fn direct(x: &[f64], size: usize) -> Vec<f64> {
        let n = x.len();
        let mean = x.iter().sum::<f64>() / n as f64;
        let mut buf: Vec<Complex<f64>> = x
            .iter()
            .enumerate()
            .map(|(t, v)| {
                let w = 0.5 - 0.5 * (TAU * t as f64 / (n - 1) as f64).cos();
                Complex::new((v - mean) * w, 0.0)
            })
            .collect();
        buf.resize(size, Complex::new(0.0, 0.0));
        FftPlanner::new().plan_fft_forward(size).process(&mut buf);
        buf[..size / 2].iter().map(|c| c.norm_sqr()).collect()
    }

    fn record(n: usize) -> Vec<f64> {
        (0..n)
            .map(|t| {
                let t = t as f64;
                (0.37 * t).sin() + 0.3 * (1.91 * t + 0.4).cos() + 1e-3 * (t * t % 7.0)
            })
            .collect()
    }

    #[test]
    fn equals_the_complex_transform_of_the_padded_record() {
        for n in [2, 3, 255, 1000, 1001, 5000] {
            let x = record(n);
            let got = PaddedSpectrum::of(&x);
            let want = direct(&x, (4 * n).next_power_of_two());
            assert_eq!(got.power.len(), want.len());
            let scale = want.iter().copied().fold(0.0, f64::max);
            for (k, (g, w)) in got.power.iter().zip(&want).enumerate() {
                assert!((g - w).abs() <= 1e-12 * scale, "n {n} bin {k}: {g} vs {w}");
            }
        }
    }

    #[test]
    fn even_bins_are_the_half_padded_spectrum() {
        let x = record(1000);
        let s = PaddedSpectrum::of(&x);
        let size = (2 * x.len()).next_power_of_two();
        let want = direct(&x, size);
        let half: Vec<f64> = s.half_padded().collect();
        assert_eq!(half.len(), size / 2);
        let scale = half.iter().copied().fold(0.0, f64::max);
        for (k, (h, w)) in half.iter().zip(&want).enumerate() {
            assert!((h - w).abs() <= 1e-12 * scale, "bin {k}");
        }
    }

    #[test]
    fn alternating_lengths_reuse_nothing_stale() {
        let (a, b) = (record(600), record(900));
        let first = PaddedSpectrum::of(&a);
        for _ in 0..CACHED_LENGTHS + 2 {
            let _ = PaddedSpectrum::of(&b);
            let _ = PaddedSpectrum::of(&record(100 + 37 * CACHED_LENGTHS));
        }
        assert_eq!(PaddedSpectrum::of(&a), first);
    }
}
