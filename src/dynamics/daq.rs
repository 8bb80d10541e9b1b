//! Sampling like a data-acquisition system: a finely resolved solution, low-pass filtered, then
//! decimated to the requested rate, and optional white Gaussian sensor noise at a stated SNR.
//!
//! Sits after the integrator. With Table 1's damping the bearing velocities jump whenever the
//! number of tooth pairs in contact changes, so the response has content far above 10 kHz; reading
//! the solution every 50 us would alias it. The fine samples are triangular-window means (exact
//! for velocities and accelerations, see `simulate`), then two linear-phase Kaiser FIR stages:
//! fine rate -> 2 x output rate (wide transition, short filter), then -> output rate with the
//! passband to 0.4 fs and the stopband from 0.5 fs at 80 dB, so nothing folds into the band.

use rand::Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use super::DynamicsError;

/// Stopband attenuation of both stages.
const ATTENUATION_DB: f64 = 80.0;

/// Zeroth-order modified Bessel function of the first kind, by its power series.
fn bessel_i0(x: f64) -> f64 {
    let mut term = 1.0;
    let mut sum = 1.0;
    let y = x * x / 4.0;
    for k in 1..200 {
        term *= y / (k as f64 * k as f64);
        sum += term;
        if term < 1e-17 * sum {
            break;
        }
    }
    sum
}

/// Kaiser-window low-pass FIR (Oppenheim & Schafer, 7.6): passband edge and stopband edge as
/// fractions of the sampling rate, unit gain at DC, odd length so the delay is a whole sample.
pub fn kaiser_lowpass(pass_edge: f64, stop_edge: f64, attenuation_db: f64) -> Vec<f64> {
    let transition = (stop_edge - pass_edge) * 2.0 * std::f64::consts::PI;
    let beta = if attenuation_db > 50.0 {
        0.1102 * (attenuation_db - 8.7)
    } else if attenuation_db >= 21.0 {
        0.5842 * (attenuation_db - 21.0).powf(0.4) + 0.07886 * (attenuation_db - 21.0)
    } else {
        0.0
    };
    let mut n = ((attenuation_db - 8.0) / (2.285 * transition)).ceil() as usize + 1;
    if n.is_multiple_of(2) {
        n += 1;
    }
    let cutoff = 0.5 * (pass_edge + stop_edge);
    let mid = (n - 1) as f64 / 2.0;
    let i0_beta = bessel_i0(beta);
    let mut taps: Vec<f64> = (0..n)
        .map(|i| {
            let t = i as f64 - mid;
            let sinc = if t == 0.0 {
                2.0 * cutoff
            } else {
                (2.0 * std::f64::consts::PI * cutoff * t).sin() / (std::f64::consts::PI * t)
            };
            let r = t / mid.max(1.0);
            let window = bessel_i0(beta * (1.0 - r * r).max(0.0).sqrt()) / i0_beta;
            sinc * window
        })
        .collect();
    let sum: f64 = taps.iter().sum();
    taps.iter_mut().for_each(|t| *t /= sum);
    taps
}

/// Dot product with four independent accumulators, so the compiler can keep them in vector
/// registers (a plain iterator sum is sequential by IEEE rules).
#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for i in 0..4 {
            acc[i] += x[i] * y[i];
        }
    }
    let tail: f64 = ra.iter().zip(rb).map(|(x, y)| x * y).sum();
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// Streaming FIR decimator over several channels at once.
#[derive(Debug, Clone)]
pub struct Decimator {
    taps: Vec<f64>,
    factor: usize,
    channels: usize,
    /// One ring per channel, each holding every sample twice (at `pos` and `pos + len`), so the
    /// filter window is one contiguous slice and the dot product vectorises.
    ring: Vec<f64>,
    pos: usize,
    phase: usize,
    out: Vec<f64>,
}

impl Decimator {
    /// A decimator by `factor` with the given taps.
    pub fn new(taps: Vec<f64>, factor: usize, channels: usize) -> Self {
        let len = taps.len();
        Self {
            taps,
            factor: factor.max(1),
            channels,
            ring: vec![0.0; 2 * len * channels],
            pos: 0,
            phase: 0,
            out: vec![0.0; channels],
        }
    }

    /// Delay of the filter in input samples.
    pub fn delay_samples(&self) -> usize {
        (self.taps.len() - 1) / 2
    }

    /// Pushes one multi-channel input sample; every `factor`-th push returns an output sample.
    #[inline]
    pub fn push(&mut self, sample: &[f64]) -> Option<&[f64]> {
        let len = self.taps.len();
        for (c, &v) in sample.iter().enumerate().take(self.channels) {
            let base = c * 2 * len;
            self.ring[base + self.pos] = v;
            self.ring[base + self.pos + len] = v;
        }
        self.pos = if self.pos + 1 == len { 0 } else { self.pos + 1 };
        self.phase += 1;
        if self.phase < self.factor {
            return None;
        }
        self.phase = 0;
        // Oldest sample is at `pos`; taps are symmetric, so orientation does not matter.
        for (c, o) in self.out.iter_mut().enumerate() {
            let base = c * 2 * len + self.pos;
            let window = &self.ring[base..base + len];
            *o = dot(&self.taps, window);
        }
        Some(&self.out)
    }
}

/// Convolves taps with [-1/12, 1 + 1/6, -1/12], which undoes the passband droop of the triangular
/// window (half-width one input sample) the fine samples are seen through: sinc^2(f h) =
/// 1 - (2 pi f h)^2 / 12 + O(h^4), and the 3-tap filter's response is 1 + (2 pi f h)^2 / 12 +
/// O(h^4). Without it the output would depend on the internal step at the 1e-3 level.
fn with_window_droop_compensation(taps: &[f64]) -> Vec<f64> {
    let c = [-1.0 / 12.0, 1.0 + 1.0 / 6.0, -1.0 / 12.0];
    let mut out = vec![0.0; taps.len() + 2];
    for (i, t) in taps.iter().enumerate() {
        for (j, cj) in c.iter().enumerate() {
            out[i + j] += t * cj;
        }
    }
    out
}

/// The last anti-alias stage, as a DAQ's filter would be specified: band edges as fractions of
/// the output rate and the stopband attenuation (which sets the filter's length, its order).
///
/// The default (0.4, 0.5, 80 dB) is the chain every shipped model was trained on. A cheaper
/// DAQ's filter has a lower cut-off, a transition past Nyquist (aliasing the band edge) or a
/// lower attenuation; an attenuation of at most 8 dB leaves a single tap, i.e. no anti-alias
/// filter at all (plain decimation of the fine samples). Training can vary it so a model does not
/// learn one filter.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AntiAliasFilter {
    /// Passband edge, fraction of the output rate.
    pub pass_edge: f64,
    /// Stopband edge, fraction of the output rate (above 0.5: the band edge aliases).
    pub stop_edge: f64,
    /// Stopband attenuation, dB.
    pub attenuation_db: f64,
}

impl Default for AntiAliasFilter {
    fn default() -> Self {
        Self {
            pass_edge: 0.4,
            stop_edge: 0.5,
            attenuation_db: ATTENUATION_DB,
        }
    }
}

impl AntiAliasFilter {
    /// Whether this is the default filter (serialisation omits it, so old files read the same).
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }

    /// Checks the edges (0.05 <= pass < stop <= 1, a transition of at least 0.02) and the
    /// attenuation (0 to 120 dB).
    pub fn validate(&self) -> Result<(), DynamicsError> {
        let bad = |name, value, expected| {
            Err(DynamicsError::InvalidParameter {
                name,
                value,
                expected,
            })
        };
        if !(self.pass_edge.is_finite() && (0.05..=0.5).contains(&self.pass_edge)) {
            return bad(
                "anti_alias.pass_edge",
                self.pass_edge,
                "a passband edge from 0.05 to 0.5 of the output rate",
            );
        }
        if !(self.stop_edge.is_finite()
            && self.stop_edge >= self.pass_edge + 0.02
            && self.stop_edge <= 1.0)
        {
            return bad(
                "anti_alias.stop_edge",
                self.stop_edge,
                "a stopband edge at least 0.02 above the passband edge and at most 1",
            );
        }
        if !(self.attenuation_db.is_finite() && (0.0..=120.0).contains(&self.attenuation_db)) {
            return bad(
                "anti_alias.attenuation_db",
                self.attenuation_db,
                "an attenuation from 0 to 120 dB",
            );
        }
        Ok(())
    }
}

/// The two-stage anti-alias chain from the fine rate down to the output rate.
#[derive(Debug, Clone)]
pub struct DaqChain {
    first: Option<Decimator>,
    second: Decimator,
}

impl DaqChain {
    /// A chain for `decimation` fine samples per output sample (an even number >= 2), with the
    /// default last stage.
    pub fn new(decimation: usize, channels: usize) -> Self {
        Self::with_filter(decimation, channels, AntiAliasFilter::default())
    }

    /// A chain whose last stage is `filter` (checked by [`AntiAliasFilter::validate`]).
    pub fn with_filter(decimation: usize, channels: usize, filter: AntiAliasFilter) -> Self {
        let first_factor = (decimation / 2).max(1);
        let first = (first_factor > 1).then(|| {
            // At the fine rate fs = 2 R first_factor: keep 0.4 R, reject what would fold below
            // 0.5 R after the first decimation to 2 R (everything above 1.5 R).
            let fs = 2.0 * first_factor as f64;
            Decimator::new(
                with_window_droop_compensation(&kaiser_lowpass(0.5 / fs, 1.5 / fs, ATTENUATION_DB)),
                first_factor,
                channels,
            )
        });
        // The stage that runs at the fine rate carries the droop compensation.
        // It runs at twice the output rate, so its edges are half the filter's.
        let mut second_taps = kaiser_lowpass(
            filter.pass_edge / 2.0,
            filter.stop_edge / 2.0,
            filter.attenuation_db,
        );
        if first.is_none() {
            second_taps = with_window_droop_compensation(&second_taps);
        }
        let second = Decimator::new(second_taps, 2, channels);
        Self { first, second }
    }

    /// Total group delay in fine samples.
    pub fn delay_fine_samples(&self) -> usize {
        let first_factor = self.first.as_ref().map_or(1, |d| d.factor);
        self.first.as_ref().map_or(0, |d| d.delay_samples())
            + self.second.delay_samples() * first_factor
    }

    /// Pushes one fine sample; returns an output sample when one is due.
    #[inline]
    pub fn push(&mut self, sample: &[f64]) -> Option<&[f64]> {
        match &mut self.first {
            Some(first) => match first.push(sample) {
                Some(mid) => self.second.push(mid),
                None => None,
            },
            None => self.second.push(sample),
        }
    }
}

/// A signal's power about its mean (0 for no samples): what an SNR, or a line's share of a
/// channel's power, is measured against.
pub fn variance(x: &[f64]) -> f64 {
    if x.is_empty() {
        return 0.0;
    }
    let n = x.len() as f64;
    let mean = x.iter().sum::<f64>() / n;
    x.iter().map(|s| (s - mean) * (s - mean)).sum::<f64>() / n
}

/// Adds white Gaussian noise with variance var(signal) / 10^(snr_db / 10) to one channel.
pub fn add_white_noise<R: Rng>(samples: &mut [f64], snr_db: f64, rng: &mut R) {
    if samples.is_empty() {
        return;
    }
    let sigma = (variance(samples) / 10f64.powf(snr_db / 10.0)).sqrt();
    for s in samples.iter_mut() {
        let z: f64 = rng.sample(StandardNormal);
        *s += sigma * z;
    }
}

/// Adds Gaussian noise of the same variance as [`add_white_noise`], but through `filter` first,
/// as a sensor's and amplifier's noise passes the DAQ's anti-alias filter before the converter:
/// flat to the pass edge, rolled off above it, where white noise would be flat to the Nyquist
/// frequency. A filter of at most 8 dB (none, a plain DAQ: one tap) leaves it white.
pub fn add_filtered_noise<R: Rng>(
    samples: &mut [f64],
    snr_db: f64,
    filter: &AntiAliasFilter,
    rng: &mut R,
) {
    if samples.is_empty() {
        return;
    }
    // Designed at the record's rate; a stop edge beyond its Nyquist frequency is cut there.
    let taps = kaiser_lowpass(
        filter.pass_edge.min(0.45),
        filter.stop_edge.min(0.5),
        filter.attenuation_db,
    );
    let n = samples.len();
    // The valid part of the convolution of a longer white sequence: no edge effects.
    let white: Vec<f64> = (0..n + taps.len() - 1)
        .map(|_| rng.sample::<f64, _>(StandardNormal))
        .collect();
    let noise: Vec<f64> = (0..n)
        .map(|i| dot(&taps, &white[i..i + taps.len()]))
        .collect();
    let target = variance(samples) / 10f64.powf(snr_db / 10.0);
    let scale = (target / variance(&noise).max(f64::MIN_POSITIVE)).sqrt();
    for (s, z) in samples.iter_mut().zip(&noise) {
        *s += scale * z;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gain(taps: &[f64], f: f64) -> f64 {
        let (mut re, mut im) = (0.0, 0.0);
        for (i, t) in taps.iter().enumerate() {
            let w = 2.0 * std::f64::consts::PI * f * i as f64;
            re += t * w.cos();
            im -= t * w.sin();
        }
        (re * re + im * im).sqrt()
    }

    #[test]
    fn filtered_noise_has_the_white_noises_power_and_none_above_the_stop_edge() {
        use rand::SeedableRng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let signal: Vec<f64> = (0..8192).map(|i| (i as f64 * 0.05).sin()).collect();
        let mut noisy = signal.clone();
        add_filtered_noise(&mut noisy, 10.0, &AntiAliasFilter::default(), &mut rng);
        let noise: Vec<f64> = noisy.iter().zip(&signal).map(|(a, b)| a - b).collect();
        let power = |x: &[f64]| x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64;
        let want = power(&signal) / 10.0;
        assert!(
            (power(&noise) / want - 1.0).abs() < 0.02,
            "{}",
            power(&noise) / want
        );
        // Per unit of bandwidth, white noise holds as much near the Nyquist frequency (in the
        // filter's transition band, 0.4-0.5 of the rate) as in its pass band.
        let band = |lo: f64, hi: f64| -> f64 {
            let n = noise.len();
            (((lo * n as f64) as usize)..((hi * n as f64) as usize))
                .map(|k| {
                    let w = 2.0 * std::f64::consts::PI * k as f64 / n as f64;
                    let (re, im) = noise
                        .iter()
                        .enumerate()
                        .fold((0.0, 0.0), |(re, im), (i, v)| {
                            (re + v * (w * i as f64).cos(), im - v * (w * i as f64).sin())
                        });
                    re * re + im * im
                })
                .sum::<f64>()
                / (hi - lo)
        };
        let pass = band(0.1, 0.15);
        assert!((band(0.3, 0.35) / pass - 1.0).abs() < 0.2);
        assert!(band(0.48, 0.5) < 1e-2 * pass, "{}", band(0.48, 0.5) / pass);
    }

    #[test]
    fn kaiser_filter_meets_its_bands() {
        let taps = kaiser_lowpass(0.2, 0.25, 80.0);
        for i in 0..=40 {
            let f = 0.2 * i as f64 / 40.0;
            assert!(
                (gain(&taps, f) - 1.0).abs() < 1e-3,
                "passband ripple at {f}"
            );
        }
        for i in 0..=50 {
            let f = 0.25 + 0.25 * i as f64 / 50.0;
            assert!(
                gain(&taps, f) < 2e-4,
                "stopband leak at {f}: {}",
                gain(&taps, f)
            );
        }
    }

    #[test]
    fn decimator_passes_dc_and_rejects_an_aliasing_tone() {
        // Output rate 1; fine rate 10. A tone at 0.9 (would alias to 0.1) must vanish, a tone at
        // 0.1 must pass.
        let run = |f_out: f64| {
            let mut chain = DaqChain::new(10, 1);
            let mut out = Vec::new();
            for n in 0..20_000 {
                let t = n as f64 / 10.0;
                if let Some(y) = chain.push(&[(2.0 * std::f64::consts::PI * f_out * t).sin()]) {
                    out.push(y[0]);
                }
            }
            let tail = &out[500..];
            (tail.iter().map(|v| v * v).sum::<f64>() / tail.len() as f64).sqrt()
        };
        assert!((run(0.1) - std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-3);
        assert!(run(0.9) < 1e-3);
    }
}
