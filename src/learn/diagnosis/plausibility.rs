//! Physical plausibility of a record's sample values: a bound per quantity, and a detector of
//! isolated spikes that would dominate the features.
//!
//! Part of the input contract ([`super::contract`]): a record passes here once, at the edge,
//! before anything squares, integrates or fits its samples, so the features never see a value
//! that overflows them (a 1e160 sample squared is infinite) and a glitched sensor never reaches
//! the model as if it were vibration.
//!
//! Two checks, and why they are sound:
//! - **Bound.** No accelerometer reports more than about 1e5 g: shock sensors for pyrotechnic
//!   tests are rated to 100,000 g (about 1e6 m/s^2), gear-mesh vibration is well under 1,000 g.
//!   The bounds are 1e6 m/s^2, 100 m/s (laser vibrometers top out near 30 m/s) and 1 m (a
//!   proximity probe reads millimetres). A model trained in a non-SI unit (`raw` ADC counts) is
//!   bounded at 2^31, the range of a 32-bit converter. A sample beyond the bound is a 422 that
//!   names the channel and the index: it is a glitch or a wrong unit, never a measurement.
//! - **Spikes.** Within the bound, a sample further than [`OUTLIER_SIGMAS`] robust standard
//!   deviations (1.4826 x the median absolute deviation) from the median is a spike. Measured
//!   gear vibration stays well inside: a 1 s record of the simulator's deepest crack (3.8 mm) gets no spike warning (tested
//!   in tests/service/plausible.rs). A record with spikes gets a warning; if
//!   the spikes carry more than [`MAX_SPIKE_ENERGY_FRACTION`] of a channel's energy about its
//!   median, every energy, kurtosis and peak feature is theirs and not the gear's, so the
//!   record is refused (`implausible-record`) rather than given a confident verdict.

use crate::features::phase_space::Quantity;

/// Largest plausible |acceleration|, m/s^2 (about 100,000 g).
pub const MAX_ACCELERATION_M_PER_S2: f64 = 1e6;

/// Largest plausible |velocity|, m/s.
pub const MAX_VELOCITY_M_PER_S: f64 = 100.0;

/// Largest plausible |displacement|, m.
pub const MAX_DISPLACEMENT_M: f64 = 1.0;

/// Largest plausible |sample| in a non-SI unit (a 32-bit converter's range).
pub const MAX_RAW_COUNTS: f64 = 2_147_483_648.0;

/// Distance from the median, in robust standard deviations, beyond which a sample is a spike.
pub const OUTLIER_SIGMAS: f64 = 50.0;

/// Share of a channel's energy (about its median) that spikes may carry before the record is
/// refused.
pub const MAX_SPIKE_ENERGY_FRACTION: f64 = 0.1;

/// Floor of the robust sigma relative to the RMS about the median, so a record whose samples
/// mostly equal the median (a quantised, nearly silent channel) does not make every other
/// sample a spike.
const SIGMA_FLOOR_OF_RMS: f64 = 1e-3;

/// Largest plausible |sample| of `quantity` in SI units.
pub fn max_abs_si(quantity: Quantity) -> f64 {
    match quantity {
        Quantity::Acceleration => MAX_ACCELERATION_M_PER_S2,
        Quantity::Velocity => MAX_VELOCITY_M_PER_S,
        Quantity::Displacement => MAX_DISPLACEMENT_M,
    }
}

/// The first sample (index, value) with |value| > `bound`.
pub fn first_beyond(samples: &[f64], bound: f64) -> Option<(usize, f64)> {
    samples
        .iter()
        .position(|s| s.abs() > bound)
        .map(|i| (i, samples[i]))
}

/// The spikes of one channel (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct Spikes {
    /// How many samples are spikes.
    pub count: usize,
    /// Index of the first.
    pub first_index: usize,
    /// The largest distance from the median, in robust sigmas.
    pub peak_sigmas: f64,
    /// Share of the channel's energy about its median that the spikes carry, 0..1.
    pub energy_fraction: f64,
}

impl Spikes {
    /// True if the spikes carry so much energy that the features would be theirs.
    pub fn dominate(&self) -> bool {
        self.energy_fraction > MAX_SPIKE_ENERGY_FRACTION
    }
}

/// The spikes of `samples` (finite, within their bound), or `None` if there are none.
pub fn find_spikes(samples: &[f64]) -> Option<Spikes> {
    if samples.len() < 3 {
        return None;
    }
    // Scaled by the largest magnitude before subtracting or squaring: no overflow whatever
    // the unit (1e308 - (-1e308) is infinite, 1 - (-1) is not).
    let scale = samples.iter().fold(0.0_f64, |m, s| m.max(s.abs()));
    if scale == 0.0 {
        return None;
    }
    let median = median_of(samples.iter().map(|s| s / scale).collect());
    let scaled: Vec<f64> = samples.iter().map(|s| s / scale - median).collect();
    let energy: f64 = scaled.iter().map(|d| d * d).sum();
    let rms = (energy / scaled.len() as f64).sqrt();
    let mad = median_of(scaled.iter().map(|d| d.abs()).collect());
    let sigma = (1.4826 * mad).max(SIGMA_FLOOR_OF_RMS * rms);
    let limit = OUTLIER_SIGMAS * sigma;
    let mut spikes = scaled.iter().enumerate().filter(|(_, d)| d.abs() > limit);
    let (first_index, _) = spikes.next()?;
    let (mut count, mut spike_energy) = (1, scaled[first_index].powi(2));
    for (_, d) in spikes {
        count += 1;
        spike_energy += d * d;
    }
    Some(Spikes {
        count,
        first_index,
        peak_sigmas: scaled.iter().fold(0.0_f64, |m, d| m.max(d.abs())) / sigma,
        energy_fraction: spike_energy / energy,
    })
}

fn median_of(mut values: Vec<f64>) -> f64 {
    let mid = values.len() / 2;
    let (_, m, _) = values.select_nth_unstable_by(mid, f64::total_cmp);
    *m
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn noise(n: usize, seed: u64) -> Vec<f64> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|i| (i as f64 * 0.3).sin() * 5.0 + rng.gen_range(-1.0..1.0))
            .collect()
    }

    #[test]
    fn gaussian_like_vibration_has_no_spikes() {
        assert_eq!(find_spikes(&noise(20_000, 1)), None);
        assert_eq!(find_spikes(&vec![0.0; 100]), None);
    }

    #[test]
    fn one_large_spike_dominates_and_a_small_one_only_warns() {
        // 10 s at 20 kHz: long enough for a spike beyond 50 sigmas to carry little energy.
        let mut x = noise(200_000, 2);
        x[777] = 1e5;
        let big = find_spikes(&x).unwrap();
        assert_eq!((big.count, big.first_index), (1, 777));
        assert!(big.dominate(), "{big:?}");
        x[777] = 300.0;
        let small = find_spikes(&x).unwrap();
        assert_eq!(small.first_index, 777);
        assert!(!small.dominate(), "{small:?}");
    }

    #[test]
    fn a_spike_in_a_silent_channel_is_found_without_dividing_by_zero() {
        let mut x = vec![0.0; 1000];
        x[10] = 1.0;
        let s = find_spikes(&x).unwrap();
        assert!(s.dominate() && s.peak_sigmas.is_finite(), "{s:?}");
    }

    #[test]
    fn huge_values_within_no_bound_do_not_overflow() {
        let x: Vec<f64> = (0..4000)
            .map(|i| if i % 2 == 0 { 1e308 } else { -1e308 })
            .collect();
        assert_eq!(find_spikes(&x), None);
        assert_eq!(first_beyond(&x, MAX_RAW_COUNTS), Some((0, 1e308)));
    }
}
