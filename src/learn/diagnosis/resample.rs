//! Bringing a request's sample rate to the model's: an integer multiple is decimated, a rational
//! one (25.6 or 51.2 kHz, 44.1 or 48 kHz for a 20 kHz model) is resampled by a polyphase filter.
//!
//! Both are the same low-pass: a Kaiser FIR with its pass band to 0.4 of the model's rate and its
//! stop band from 0.5 at 80 dB, the edges of the simulator's DAQ chain, designed at the rate the
//! record is brought to before it is thinned (`up` times the record's), centred so a record
//! keeps its timing. Only the output samples whose filter lies wholly inside the record are
//! kept: a DAQ's filter streams and has no ends, and a reflected or padded end would put a
//! transient into the record that no training run held (clean healthy records from a 25.6 or
//! 40 kHz DAQ read less healthy with one; docs/evaluation.md, section 8). The record loses
//! about a filter's half-length at each end (25 samples at the model's rate for 25.6 kHz).

use std::ops::Range;
use std::sync::{Arc, Mutex};

use crate::dynamics::daq::kaiser_lowpass;
use crate::features::dot;

/// Largest ratio between a record's rate and the model's that is brought down.
pub const MAX_RATIO: usize = 16;

/// Largest `up` of a rational rate change: 44.1 kHz to 20 kHz is 200/441. With a part per
/// million of tolerance most rates in range are some such fraction.
pub const MAX_UP: usize = 1000;

/// Largest `down`: the filter has about 50 `down` taps (a Bessel function each to design), so
/// this bounds a design at about 200,000 taps, a few ms, whatever rate a request names. 65.536 kHz
/// is 2048/625 of 20 kHz.
pub const MAX_DOWN: usize = 4096;

/// How a record's rate becomes the model's: `up` samples in for every `down` out, in lowest terms.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RateChange {
    /// Upsampling factor (1 for a plain decimation).
    pub up: usize,
    /// Downsampling factor.
    pub down: usize,
}

impl RateChange {
    /// Nothing to change: the record is at the model's rate.
    pub const NONE: Self = Self { up: 1, down: 1 };

    /// The change from `from_hz` to `to_hz`, the smallest `up` for which `down` is an integer
    /// within one part per million; `None` for a lower rate, a ratio above [`MAX_RATIO`] or one
    /// that is no fraction with `up` up to [`MAX_UP`] and `down` up to [`MAX_DOWN`].
    pub fn between(from_hz: f64, to_hz: f64) -> Option<Self> {
        if !(from_hz.is_finite() && to_hz.is_finite() && from_hz > 0.0 && to_hz > 0.0) {
            return None;
        }
        let ratio = from_hz / to_hz;
        if ratio < 1.0 - 1e-6 || ratio > MAX_RATIO as f64 * (1.0 + 1e-6) {
            return None;
        }
        (1..=MAX_UP).find_map(|up| {
            let down = (ratio * up as f64).round();
            let close = (ratio * up as f64 - down).abs() <= 1e-6 * down;
            (close && down >= up as f64 && down <= MAX_DOWN as f64).then_some(Self {
                up,
                down: down as usize,
            })
        })
    }

    /// Whether the record is already at the model's rate.
    pub fn is_none(self) -> bool {
        self == Self::NONE
    }

    /// Whether it is a plain decimation by an integer.
    pub fn is_integer(self) -> bool {
        self.up == 1
    }

    /// Output samples from `n` input samples (those whose filter lies inside them).
    pub fn output_len(self, n: usize) -> usize {
        if self.is_none() {
            return n;
        }
        self.valid(&phases(self.up, self.down), n).len()
    }

    /// Index, in samples at the model's rate, of the first output of `n` input samples: the
    /// record brought down starts that much later than the record sent.
    pub fn first_output(self, n: usize) -> usize {
        if self.is_none() {
            return 0;
        }
        self.valid(&phases(self.up, self.down), n).start
    }

    /// Fewest input samples that give `n` output samples.
    pub fn input_len(self, n: usize) -> usize {
        if self.is_none() {
            return n;
        }
        let filter = phases(self.up, self.down);
        // An upper bound (the outputs' span and the filter's), then down to the fewest.
        let mut len = (n * self.down).div_ceil(self.up) + filter.span + 1;
        while len > 0 && self.valid(&filter, len - 1).len() >= n {
            len -= 1;
        }
        len
    }

    /// The record at the model's rate.
    pub fn apply(self, x: &[f64]) -> Vec<f64> {
        if self.is_none() {
            return x.to_vec();
        }
        let filter = phases(self.up, self.down);
        let (up, down) = (self.up as isize, self.down);
        self.valid(&filter, x.len())
            .map(|o| {
                let c = (o * down) as isize;
                let phase = &filter.phases[c.rem_euclid(up) as usize];
                let start = ((c + phase.first) / up) as usize;
                dot(&phase.taps, &x[start..start + filter.span])
            })
            .collect()
    }

    /// The outputs of `n` input samples whose filter lies wholly inside them.
    fn valid(self, filter: &Polyphase, n: usize) -> Range<usize> {
        let (up, down) = (self.up as isize, self.down as isize);
        let start = |o: isize| {
            let c = o * down;
            (c + filter.phases[c.rem_euclid(up) as usize].first).div_euclid(up)
        };
        let all = (n * self.up / self.down) as isize + 1;
        let first = (0..all).find(|&o| start(o) >= 0).unwrap_or(all);
        let end = (first..all)
            .take_while(|&o| start(o) + filter.span as isize <= n as isize)
            .last()
            .map_or(first, |o| o + 1);
        first as usize..end as usize
    }
}

/// One phase of a polyphase filter: the taps that meet input samples when the output falls at
/// this offset from them in the upsampled grid.
struct Phase {
    /// [`Polyphase::span`] taps in the order of the inputs they meet, scaled to sum to one:
    /// zero-stuffing leaves one sample in `up`, and each phase's own sum (about `1/up`, off by
    /// the stop band's ripple) would otherwise modulate a constant at the phases' period.
    taps: Vec<f64>,
    /// Upsampled index of the first tap relative to the output's, a multiple-of-`up` offset.
    first: isize,
}

/// The low-pass of a rate change, cut into its `up` phases, each as long.
struct Polyphase {
    /// The phases.
    phases: Vec<Phase>,
    /// Input samples each output reads.
    span: usize,
}

/// The phases of the filter for `up`/`down`, designed once per change and kept for the next
/// records at that rate (a plant sends one rate; the design is a Bessel function per tap).
fn phases(up: usize, down: usize) -> Arc<Polyphase> {
    /// Rate changes kept; a hostile run of rates evicts the oldest.
    const KEPT: usize = 4;
    type Kept = Vec<((usize, usize), Arc<Polyphase>)>;
    static DESIGNED: Mutex<Kept> = Mutex::new(Vec::new());
    let key = (up, down);
    let find = |kept: &Kept| {
        kept.iter()
            .find(|(k, _)| *k == key)
            .map(|(_, p)| Arc::clone(p))
    };
    if let Some(p) = find(&lock(&DESIGNED)) {
        return p;
    }
    let designed = Arc::new(design(up, down));
    let mut kept = lock(&DESIGNED);
    // Another request may have designed it meanwhile: keep one copy.
    if let Some(p) = find(&kept) {
        return p;
    }
    if kept.len() >= KEPT {
        kept.remove(0);
    }
    kept.push((key, Arc::clone(&designed)));
    designed
}

/// The cache, also after a panic elsewhere (its entries are whole or absent).
fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// The low-pass at `up` times the record's rate, zero-padded to a multiple of `up` taps and cut
/// into its `up` phases.
fn design(up: usize, down: usize) -> Polyphase {
    let mut taps = kaiser_lowpass(0.4 / down as f64, 0.5 / down as f64, 80.0);
    let half = (taps.len() / 2) as isize;
    // Padding after the last tap keeps the centre where it is.
    taps.resize(taps.len().div_ceil(up) * up, 0.0);
    let (up_i, span) = (up as isize, taps.len() / up);
    // An output at upsampled index c meets the input at c + t - half for the taps t with
    // c + t - half a multiple of `up`: which taps those are depends on c mod up only.
    let phases = (0..up_i)
        .map(|p| {
            let t0 = (half - p).rem_euclid(up_i);
            let mut phase: Vec<f64> = taps.iter().skip(t0 as usize).step_by(up).copied().collect();
            phase.resize(span, 0.0);
            let sum: f64 = phase.iter().sum();
            phase.iter_mut().for_each(|w| *w /= sum);
            Phase {
                taps: phase,
                first: t0 - half,
            }
        })
        .collect();
    Polyphase { phases, span }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn tone(f_hz: f64, rate_hz: f64, n: usize, phase: f64) -> Vec<f64> {
        (0..n)
            .map(|i| (2.0 * PI * f_hz * i as f64 / rate_hz + phase).sin())
            .collect()
    }

    /// The largest difference from `want`.
    fn max_error(got: &[f64], want: &[f64]) -> f64 {
        got.iter()
            .zip(want)
            .map(|(g, w)| (g - w).abs())
            .fold(0.0, f64::max)
    }

    #[test]
    fn rates_in_use_are_found_in_lowest_terms() {
        let change = |from| RateChange::between(from, 20_000.0).map(|c| (c.up, c.down));
        assert_eq!(change(20_000.0), Some((1, 1)));
        assert_eq!(change(40_000.0), Some((1, 2)));
        assert_eq!(change(25_600.0), Some((25, 32)));
        assert_eq!(change(51_200.0), Some((25, 64)));
        assert_eq!(change(48_000.0), Some((5, 12)));
        assert_eq!(change(44_100.0), Some((200, 441)));
        // A rate stated to within a part per million is the rate.
        assert_eq!(change(25_600.01), Some((25, 32)));
        // Lower, or too high.
        assert_eq!(change(19_000.0), None);
        assert_eq!(change(400_000.0), None);
        // An arbitrary rate is some fraction within a part per million, or none.
        assert_eq!(change(23_456.789), Some((81, 95)));
        assert_eq!(change(20_000.0 * (1.0 + 1.0 / 3_001.0)), None);
        assert_eq!(change(f64::NAN), None);
        // Over rates across the range: every change found is within a part per million and
        // its filter short enough to design per request (about 50 `down` taps).
        let mut found = 0;
        for k in 0..3000 {
            let from = 20_000.0 * (1.0 + 15.0 * k as f64 / 3000.0) * (1.0 + 1.23e-5);
            if let Some(c) = RateChange::between(from, 20_000.0) {
                let ratio = from / 20_000.0;
                assert!(c.up <= MAX_UP && c.down <= MAX_DOWN, "{from}: {c:?}");
                assert!((ratio * c.up as f64 - c.down as f64).abs() <= 1e-6 * c.down as f64);
                found += 1;
            }
        }
        assert!(found > 100, "{found}");
    }

    #[test]
    fn lengths_round_trip() {
        let c = RateChange { up: 25, down: 32 };
        // A filter's half-length (about 25 output samples) is lost at each end.
        let out = c.output_len(25_600);
        assert!((19_900..20_000).contains(&out), "{out}");
        assert_eq!(c.apply(&vec![0.0; 25_600]).len(), out);
        let first = c.first_output(25_600);
        assert!(
            first > 10 && first < 50 && out + 2 * first >= 19_990,
            "{first}"
        );
        for n in [1000, 19_000] {
            let need = c.input_len(n);
            assert!(need >= n * 32 / 25, "{need}");
            assert!(c.output_len(need) >= n && c.output_len(need - 1) < n);
        }
        assert_eq!(RateChange::NONE.input_len(1000), 1000);
    }

    #[test]
    fn a_tone_in_the_pass_band_keeps_its_amplitude_and_phase() {
        // Sampled at 25.6 kHz and brought to 20 kHz, a tone is the same tone sampled at 20 kHz:
        // the same instants, so the same values, to the filter's ripple.
        for (from, f_hz) in [(25_600.0, 1000.0), (51_200.0, 7_500.0), (44_100.0, 313.0)] {
            let change = RateChange::between(from, 20_000.0).unwrap();
            let n_in = (from * 0.2) as usize;
            let got = change.apply(&tone(f_hz, from, n_in, 0.3));
            assert_eq!(got.len(), change.output_len(n_in));
            let first = change.first_output(n_in);
            let want = tone(f_hz, 20_000.0, first + got.len(), 0.3);
            let err = max_error(&got, &want[first..]);
            assert!(err < 1e-3, "{from} Hz, {f_hz} Hz tone: error {err}");
        }
    }

    #[test]
    fn a_tone_above_the_model_band_is_removed() {
        // 12 kHz lies above the 10 kHz Nyquist of the model's rate: unfiltered it would fold to
        // 8 kHz, inside the band the features read.
        let change = RateChange::between(25_600.0, 20_000.0).unwrap();
        let got = change.apply(&tone(12_000.0, 25_600.0, 5120, 0.0));
        let peak = got.iter().fold(0.0, |m: f64, v| m.max(v.abs()));
        assert!(peak < 3e-4, "peak {peak}");
    }

    #[test]
    fn a_constant_stays_constant_to_the_ends_and_a_short_record_gives_nothing() {
        let change = RateChange::between(25_600.0, 20_000.0).unwrap();
        let got = change.apply(&[2.5; 3000]);
        assert!(got.iter().all(|v| (v - 2.5).abs() < 1e-9));
        // Shorter than the filter: no output sample has its filter inside the record.
        assert!(change.apply(&[1.0; 10]).is_empty());
        assert!(change.apply(&[]).is_empty());
    }

    #[test]
    fn decimation_keeps_the_pass_band_and_removes_the_stop_band() {
        let rms = |x: &[f64]| (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt();
        let change = RateChange::between(40_000.0, 20_000.0).unwrap();
        let pass = change.apply(&tone(1000.0, 40_000.0, 4000, 0.0));
        assert!(pass.len() > 1900 && pass.len() < 2000, "{}", pass.len());
        assert!((rms(&pass) - 0.5f64.sqrt()).abs() < 1e-3);
        let stop = change.apply(&tone(15_000.0, 40_000.0, 4000, 0.0));
        assert!(rms(&stop) < 1e-3);
    }
}
