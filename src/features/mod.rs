//! Features: sampled signals -> windows -> feature vectors for the model.
//!
//! Pure numerics (no I/O, no clocks). The modules, in data-flow order:
//!
//! - [`window`]: validated windows ([`Window`], [`SampleRate`]), [`split_windows`] and the
//!   layer's error type [`FeatureError`].
//! - [`phase_space`]: phase-space coordinates from one measured signal (kinematic: integration
//!   with drift removal / differentiation; or delay embedding).
//! - [`kde`]: Gaussian KDE per coordinate with Silverman's bandwidth, exact and binned.
//! - [`legendre`]: Legendre polynomials and the precomputed least-squares fit whose coefficients
//!   are the phase-space topology (PST) features of the paper.
//! - [`statistics`]: RMS, kurtosis, crest factor and the other time-domain statistics.
//! - [`spectrum`]: one zero-padded power spectrum per channel, shared by every speed stage.
//! - [`speed`]: the shaft speed from the record's mesh-harmonic comb or a tachometer channel,
//!   for the synchronous average when the speed is not given exactly.
//! - [`synchronous`]: optional time-synchronous averaging of a whole record over the pinion's
//!   revolutions before windowing (noise that does not repeat with the shaft is removed).
//! - [`order_tracking`]: the same average for a record whose speed drifts: the shaft phase
//!   from the mesh lines, the record resampled at uniform shaft angle.
//! - [`noise_floor`]: the broadband level of the average's residual, blind to its tones (an
//!   optional noise estimate for the noise-aware indicators).
//! - [`aliasing`]: the mesh harmonics a converter without an anti-alias filter folds into the
//!   band, looked for where the speed puts them.
//! - [`tones`]: strong steady tones that are no shaft harmonic, found among the residual's
//!   lines, taken out of a record before its average.
//! - [`indicators`]: FM0, FM4, NA4, energy ratio and sideband level.
//! - [`simd`]: the hot kernels' AVX copies, picked at run time (the same bits as the baseline).
//! - [`extractor`]: [`FeatureConfig`] -> [`FeatureExtractor`], one window in, one named
//!   feature vector out.

pub mod aliasing;
pub mod extractor;
pub mod indicators;
pub mod kde;
pub mod legendre;
pub mod noise_floor;
pub mod order_tracking;
pub mod phase_space;
pub mod simd;
pub mod spectrum;
pub mod speed;
pub mod statistics;
pub mod synchronous;
pub mod tones;
pub mod window;

pub use extractor::{
    ChannelNoise, ExtractScratch, FeatureConfig, FeatureDescriptor, FeatureExtractor, FeatureSet,
    FeatureSets, NoiseEstimate, SynchronousMethod,
};
pub use window::{split_windows, FeatureError, SampleRate, Window};

/// Dot product with eight independent accumulators.
///
/// The compiler may not reassociate floating-point sums, so a plain `zip().map().sum()` is one
/// serial chain of adds (4 cycles each); separate lanes let it vectorise. This is the inner loop
/// of the binned KDE convolution and the Legendre projection.
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut lanes = [0.0; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f64 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    for (x, y) in ca.zip(cb) {
        for k in 0..8 {
            lanes[k] += x[k] * y[k];
        }
    }
    lanes.iter().sum::<f64>() + tail
}

/// Sum with eight independent accumulators (see [`dot`] for why).
pub(crate) fn sum(a: &[f64]) -> f64 {
    let mut lanes = [0.0; 8];
    let chunks = a.chunks_exact(8);
    let tail: f64 = chunks.remainder().iter().sum();
    for x in chunks {
        for k in 0..8 {
            lanes[k] += x[k];
        }
    }
    lanes.iter().sum::<f64>() + tail
}

#[cfg(test)]
mod tests {
    #[test]
    fn dot_matches_naive_sum() {
        let a: Vec<f64> = (0..37).map(|i| i as f64 * 0.5).collect();
        let b: Vec<f64> = (0..37).map(|i| 1.0 - i as f64).collect();
        let naive: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
        assert!((super::dot(&a, &b) - naive).abs() < 1e-9);
    }
}
