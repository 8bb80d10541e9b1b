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
//! - **Held values.** A stretch of at least [`MIN_HELD_SAMPLES`] equal consecutive samples (and
//!   [`MIN_HELD_S`] at a known rate) is a dropout, a stuck converter or a buffer padded out:
//!   vibration sampled by any converter changes from one sample to the next (the measured
//!   recordings in `../shared/data/real/` repeat a value twice at most, `tests/recordings.rs`).
//!   A channel that holds one value throughout is a dead sensor. Both are refused: 2 ms of
//!   zeros in a 1 s record turned healthy records cracked, 50 ms hid 1.3 mm cracks
//!   (`scripts/sensor-glitches`).
//! - **Clipping.** A sensor, amplifier or converter driven beyond its range holds its extreme
//!   value, so clipped samples sit exactly at the channel's largest or smallest value (a rail
//!   counts once two samples or more sit on it; an unclipped record reaches each extreme once).
//!   Beyond [`MAX_CLIPPED_FRACTION`] of the samples the record is refused: clipped at 80 % of
//!   its peak (about 3 % of the samples) healthy records came back cracked with no warning;
//!   from [`WARN_CLIPPED_FRACTION`] it gets a warning.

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

/// Fewest equal consecutive samples that are a held value, not vibration.
pub const MIN_HELD_SAMPLES: usize = 16;

/// Shortest held stretch, seconds, that is refused at a known sample rate (at high rates a
/// coarse converter may repeat a code over more than [`MIN_HELD_SAMPLES`] samples).
pub const MIN_HELD_S: f64 = 1e-3;

/// Share of a channel's samples at its extreme values beyond which the record is refused.
pub const MAX_CLIPPED_FRACTION: f64 = 0.01;

/// Share of a channel's samples at its extreme values from which the record gets a warning.
pub const WARN_CLIPPED_FRACTION: f64 = 0.001;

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

/// The longest stretch of equal consecutive samples in a channel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Held {
    /// Index of its first sample.
    pub index: usize,
    /// Its length, samples.
    pub len: usize,
    /// The value held.
    pub value: f64,
}

impl Held {
    /// True if the whole channel holds this one value.
    pub fn whole(&self, samples: usize) -> bool {
        self.len == samples
    }

    /// True if the stretch is too long to be vibration at `sample_rate_hz` (if known).
    pub fn too_long(&self, sample_rate_hz: Option<f64>) -> bool {
        let at_rate = sample_rate_hz.map_or(0.0, |fs| MIN_HELD_S * fs);
        self.len >= MIN_HELD_SAMPLES && self.len as f64 >= at_rate
    }
}

/// The longest stretch of equal consecutive samples (the first of the longest), or `None` for
/// an empty channel.
pub fn longest_held(samples: &[f64]) -> Option<Held> {
    let first = *samples.first()?;
    let mut best = Held {
        index: 0,
        len: 1,
        value: first,
    };
    let (mut start, mut len) = (0, 1);
    for (i, pair) in samples.windows(2).enumerate() {
        if pair[1] == pair[0] {
            len += 1;
        } else {
            (start, len) = (i + 1, 1);
        }
        if len > best.len {
            best = Held {
                index: start,
                len,
                value: samples[start],
            };
        }
    }
    Some(best)
}

/// The samples of a channel at its extreme values (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Clipped {
    /// Samples at the largest value, if two or more sit there (else 0).
    pub at_max: usize,
    /// Samples at the smallest value, likewise.
    pub at_min: usize,
    /// The largest value.
    pub max: f64,
    /// The smallest value.
    pub min: f64,
    /// Share of the channel's samples on a clipped rail, 0..1.
    pub fraction: f64,
}

impl Clipped {
    /// True if so many samples are clipped that the record is refused.
    pub fn refused(&self) -> bool {
        self.fraction > MAX_CLIPPED_FRACTION
    }
}

/// The clipped samples of `samples` (finite, not all equal), or `None` if no rail holds two
/// samples or more or they are fewer than [`WARN_CLIPPED_FRACTION`] of the channel.
pub fn find_clipped(samples: &[f64]) -> Option<Clipped> {
    let (min, max) = samples
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    if min >= max {
        return None;
    }
    let (mut at_max, mut at_min) = (0, 0);
    for &v in samples {
        at_max += usize::from(v == max);
        at_min += usize::from(v == min);
    }
    let rail = |count: usize| if count >= 2 { count } else { 0 };
    let (at_max, at_min) = (rail(at_max), rail(at_min));
    let fraction = (at_max + at_min) as f64 / samples.len() as f64;
    (fraction >= WARN_CLIPPED_FRACTION).then_some(Clipped {
        at_max,
        at_min,
        max,
        min,
        fraction,
    })
}

/// What a channel's repeated values say of its acquisition, for the request and training checks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Glitch {
    /// One value throughout: a dead channel.
    Dead {
        /// The value.
        value: f64,
    },
    /// A stretch held too long to be vibration (a dropout, a stuck converter).
    Held(Held),
    /// Too many samples on a rail to be read.
    Clipped(Clipped),
    /// Some samples on a rail: readable, with a warning.
    LightlyClipped(Clipped),
}

/// The worst glitch of a channel (finite samples) at `sample_rate_hz` (`None`: per-sample
/// units), or `None` for vibration. A held stretch is named before clipping unless it is one
/// plateau of many on a clipped rail (then the clipping is the cause).
pub fn held_or_clipped(samples: &[f64], sample_rate_hz: Option<f64>) -> Option<Glitch> {
    let held = longest_held(samples)?;
    if held.whole(samples.len()) && held.too_long(sample_rate_hz) {
        return Some(Glitch::Dead { value: held.value });
    }
    let clipped = find_clipped(samples);
    let refused = clipped.filter(Clipped::refused);
    let one_plateau_of_many = refused.is_some_and(|c| {
        (held.value == c.max || held.value == c.min) && 2 * held.len < c.at_max + c.at_min
    });
    if held.too_long(sample_rate_hz) && !one_plateau_of_many {
        return Some(Glitch::Held(held));
    }
    match (refused, clipped) {
        (Some(c), _) => Some(Glitch::Clipped(c)),
        (None, Some(c)) => Some(Glitch::LightlyClipped(c)),
        (None, None) => None,
    }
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
    let median = median_of(samples.iter().map(|s| s / scale));
    let scaled: Vec<f64> = samples.iter().map(|s| s / scale - median).collect();
    let energy: f64 = scaled.iter().map(|d| d * d).sum();
    let rms = (energy / scaled.len() as f64).sqrt();
    let mad = median_of(scaled.iter().map(|d| d.abs()));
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

/// The upper median of `values` in `f64::total_cmp`'s order, selected on integer keys of that
/// order (made once per value, where the comparator made two per comparison: the two medians of
/// each channel were about a third of the contract's checks in a profile of `cargo bench
/// --bench diagnose -- record_1s/prepare`).
fn median_of(values: impl Iterator<Item = f64>) -> f64 {
    let mut keys: Vec<i64> = values.map(total_order_key).collect();
    let mid = keys.len() / 2;
    let (_, m, _) = keys.select_nth_unstable(mid);
    from_total_order_key(*m)
}

/// An integer that orders as `f64::total_cmp` orders `v`: the bits, with all but the sign
/// flipped for negative values.
fn total_order_key(v: f64) -> i64 {
    flip_negative(v.to_bits() as i64)
}

/// The value of a [`total_order_key`] (the flip is its own inverse).
fn from_total_order_key(key: i64) -> f64 {
    f64::from_bits(flip_negative(key) as u64)
}

/// `bits` with all but the sign bit flipped when the sign bit is set.
fn flip_negative(bits: i64) -> i64 {
    bits ^ ((((bits >> 63) as u64) >> 1) as i64)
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
    fn medians_by_keys_are_total_cmps() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        for n in [1, 2, 3, 10, 101, 1000] {
            let mut values: Vec<f64> = (0..n).map(|_| rng.gen_range(-1e3..1e3)).collect();
            values[0] = -0.0;
            if n > 2 {
                values[1] = 0.0;
                values[2] = f64::MIN_POSITIVE / 4.0;
            }
            let mut sorted = values.clone();
            sorted.sort_by(f64::total_cmp);
            let got = median_of(values.iter().copied());
            assert_eq!(got.to_bits(), sorted[n / 2].to_bits(), "n {n}");
            for v in &values {
                assert_eq!(
                    from_total_order_key(total_order_key(*v)).to_bits(),
                    v.to_bits()
                );
            }
        }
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

    /// `x` clipped at `share` of its largest magnitude.
    fn clip(x: &[f64], share: f64) -> Vec<f64> {
        let peak = share * x.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        x.iter().map(|v| v.clamp(-peak, peak)).collect()
    }

    #[test]
    fn vibration_holds_no_value_and_reaches_each_extreme_once() {
        let x = noise(20_000, 3);
        let held = longest_held(&x).unwrap();
        assert!(held.len <= 2 && !held.too_long(Some(20_000.0)), "{held:?}");
        assert_eq!(find_clipped(&x), None);
        // An 8-bit converter: codes repeat, but neither a stretch nor a rail is long.
        let step = 8.0 / 128.0;
        let coarse: Vec<f64> = x.iter().map(|v| (v / step).round() * step).collect();
        assert!(!longest_held(&coarse).unwrap().too_long(Some(20_000.0)));
        assert!(find_clipped(&coarse).is_none_or(|c| !c.refused()));
        assert_eq!(longest_held(&[]), None);
    }

    #[test]
    fn a_dropout_is_found_where_it_is_and_a_dead_channel_whole() {
        let mut x = noise(20_000, 4);
        x[7_000..7_040].fill(0.0);
        let held = longest_held(&x).unwrap();
        assert_eq!((held.index, held.len, held.value), (7_000, 40, 0.0));
        assert!(held.too_long(Some(20_000.0)) && !held.whole(x.len()));
        // 40 samples are 2 ms at 20 kHz but only 0.4 ms at 100 kHz, where a coarse converter
        // may repeat a code that long; 15 samples are too few at any rate.
        assert!(!held.too_long(Some(100_000.0)));
        x[7_000..7_040].copy_from_slice(&noise(40, 5));
        let before = x[99];
        x[100..114].fill(before);
        assert!(!longest_held(&x).unwrap().too_long(None));
        let dead = longest_held(&[0.25; 500]).unwrap();
        assert!(dead.whole(500) && dead.too_long(Some(20_000.0)));
        assert_eq!(find_clipped(&[0.25; 500]), None);
    }

    #[test]
    fn the_held_limit_is_16_samples_and_1_ms_at_a_known_rate() {
        let held = |len| Held {
            index: 0,
            len,
            value: 0.0,
        };
        assert!(!held(15).too_long(None) && held(16).too_long(None));
        // At 20 kHz 1 ms is 20 samples, the limit that applies there.
        assert!(!held(19).too_long(Some(20_000.0)) && held(20).too_long(Some(20_000.0)));
        assert!(held(16).too_long(Some(5_000.0)));
    }

    #[test]
    fn clipping_is_counted_on_each_rail_and_refused_beyond_the_limit() {
        let x = noise(20_000, 6);
        let light = find_clipped(&clip(&x, 0.99)).unwrap();
        assert!(light.at_max >= 2 && light.at_min >= 2, "{light:?}");
        assert!(!light.refused(), "{light:?}");
        let heavy = find_clipped(&clip(&x, 0.6)).unwrap();
        assert!(heavy.refused(), "{heavy:?}");
        assert!(heavy.at_max > 100 && heavy.at_min > 100, "{heavy:?}");
        // One rail only (an offset signal saturating upwards).
        let top = 0.5 * x.iter().fold(0.0_f64, |m, v| m.max(*v));
        let upper: Vec<f64> = x.iter().map(|v| v.min(top)).collect();
        let one = find_clipped(&upper).unwrap();
        assert!(
            one.at_max > 0 && one.at_min == 0 && one.refused(),
            "{one:?}"
        );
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
