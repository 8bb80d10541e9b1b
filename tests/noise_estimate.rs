//! The record step's noise estimate for the noise-aware indicators (`features.noise_estimate`):
//! a steady tone that is no shaft harmonic averages out, so the broadband floor must not count
//! it as noise, while the default residual estimate does; on white noise the two agree. Noise
//! rolled off above 0.4 of the rate (as a DAQ's anti-alias filter leaves a sensor's) is denser
//! in the fitted band than its power spread to the Nyquist frequency: the in-band estimate
//! reads it there, and reads white noise as the residual does. The in-band level with its
//! lines capped reads every record without lines as the in-band level does, bit for bit, and a
//! tone as the floor beneath it.

use std::f64::consts::TAU;

use gearbox_diag::features::{
    ChannelNoise, FeatureConfig, NoiseEstimate, SampleRate, SynchronousMethod,
};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

const FS: f64 = 20_000.0;
const SHAFT_HZ: f64 = 31.3;

/// One second of a shaft-periodic signal (the first 40 shaft harmonics, falling as 1/k) in
/// white noise of standard deviation `sigma`, plus a tone of amplitude `tone` at 1234.5 Hz.
fn record(sigma: f64, tone: f64, seed: u64) -> Vec<f64> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let noise = Normal::new(0.0, sigma).unwrap();
    (0..20_000)
        .map(|i| {
            let t = i as f64 / FS;
            let periodic: f64 = (1..=40)
                .map(|k| (TAU * k as f64 * SHAFT_HZ * t + 0.3 * k as f64).sin() / k as f64)
                .sum();
            periodic + tone * (TAU * 1234.5 * t).sin() + noise.sample(&mut rng)
        })
        .collect()
}

fn noise_of(estimate: NoiseEstimate, x: &[f64]) -> ChannelNoise {
    average_of(estimate, x).1
}

#[test]
fn on_white_noise_the_floor_reads_as_the_residual() {
    let x = record(0.2, 0.0, 1);
    let (plain, floor) = (
        noise_of(NoiseEstimate::Residual, &x),
        noise_of(NoiseEstimate::BroadbandFloor, &x),
    );
    let ratio = floor.residual_noise_power / plain.residual_noise_power;
    assert!(
        (ratio - 1.0).abs() < 0.05,
        "{ratio}: {floor:?} vs {plain:?}"
    );
    let ratio = floor.asynchronous_fraction / plain.asynchronous_fraction;
    assert!((ratio - 1.0).abs() < 0.05, "{ratio}");
}

#[test]
fn a_tone_raises_the_residual_estimate_but_not_the_floor() {
    let quiet = record(0.05, 0.0, 2);
    // A tone with 50 times the noise's power.
    let loud = record(0.05, 0.05 * 100f64.sqrt(), 2);
    let plain = |x: &[f64]| noise_of(NoiseEstimate::Residual, x);
    let floor = |x: &[f64]| noise_of(NoiseEstimate::BroadbandFloor, x);
    let rise = plain(&loud).residual_noise_power / plain(&quiet).residual_noise_power;
    assert!(rise > 20.0, "the residual estimate counts the tone: {rise}");
    let rise = floor(&loud).residual_noise_power / floor(&quiet).residual_noise_power;
    assert!((rise - 1.0).abs() < 0.1, "the floor does not: {rise}");
    let rise = floor(&loud).asynchronous_fraction / floor(&quiet).asynchronous_fraction;
    // The record's energy grows by the tone, so the floor's share falls a little.
    assert!(rise > 0.5 && rise < 1.1, "{rise}");
}

/// [`record`] without noise, with noise of standard deviation `sigma` through the default
/// anti-alias filter added.
fn filtered_record(sigma: f64, seed: u64) -> Vec<f64> {
    let mut x = record(0.0, 0.0, seed);
    let power = x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64;
    let snr_db = 10.0 * (power / (sigma * sigma)).log10();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    gearbox_diag::dynamics::daq::add_filtered_noise(
        &mut x,
        snr_db,
        &gearbox_diag::dynamics::daq::AntiAliasFilter::default(),
        &mut rng,
    );
    x
}

#[test]
fn the_in_band_level_reads_white_noise_as_the_residual_and_filtered_noise_where_it_lies() {
    let plain = |x: &[f64]| noise_of(NoiseEstimate::Residual, x).residual_noise_power;
    let in_band = |x: &[f64]| noise_of(NoiseEstimate::InBand, x).residual_noise_power;
    let white = record(0.2, 0.0, 7);
    let ratio = in_band(&white) / plain(&white);
    assert!((ratio - 1.0).abs() < 0.03, "white: {ratio}");
    // Filtered noise of the same power: the residual's power is spread to 0.5 of the rate,
    // the noise the average keeps lies below 0.45 of it (the fitted band), about a tenth
    // denser. Both estimates see the same power; only the in-band one places it.
    let filtered = filtered_record(0.2, 8);
    let ratio = in_band(&filtered) / plain(&filtered);
    assert!(ratio > 1.06 && ratio < 1.2, "filtered: {ratio}");
    // The same residual power either way: the plain estimate cannot tell them apart.
    let ratio = plain(&filtered) / plain(&white);
    assert!((ratio - 1.0).abs() < 0.05, "{ratio}");
}

#[test]
fn capping_the_lines_changes_nothing_without_them_and_leaves_a_tone_out() {
    let in_band = |x: &[f64]| noise_of(NoiseEstimate::InBand, x).residual_noise_power;
    let capped = |x: &[f64]| noise_of(NoiseEstimate::InBandLinesCapped, x).residual_noise_power;
    for x in [record(0.2, 0.0, 9), filtered_record(0.2, 10)] {
        assert_eq!(capped(&x).to_bits(), in_band(&x).to_bits());
    }
    // The tone of `a_tone_raises_the_residual_estimate_but_not_the_floor`, 50 times the noise's
    // power.
    let quiet = record(0.05, 0.0, 2);
    let loud = record(0.05, 0.05 * 100f64.sqrt(), 2);
    let rise = in_band(&loud) / in_band(&quiet);
    assert!(rise > 20.0, "the in-band level counts the tone: {rise}");
    // Capped, and then taken out before the average (it holds 13 % of the channel's power, over
    // the removal share): the noise reads as without it.
    let rise = capped(&loud) / capped(&quiet);
    assert!((rise - 1.0).abs() < 0.05, "capped and taken out: {rise}");
    // The asynchronous share is the fit's, a measured share: the tone is in it until it is
    // taken out.
    let share = |estimate, x: &[f64]| noise_of(estimate, x).asynchronous_fraction;
    let with_tone = share(NoiseEstimate::InBand, &loud);
    assert!(
        with_tone > 10.0 * share(NoiseEstimate::InBand, &quiet),
        "{with_tone}"
    );
    let ratio = share(NoiseEstimate::InBandLinesCapped, &loud)
        / share(NoiseEstimate::InBandLinesCapped, &quiet);
    assert!((ratio - 1.0).abs() < 0.05, "{ratio}");
}

/// The average of `x` (one channel at [`SHAFT_HZ`]) and what was found, with `estimate`.
fn average_of(estimate: NoiseEstimate, x: &[f64]) -> (Vec<f64>, ChannelNoise) {
    let config = FeatureConfig {
        synchronous_average: true,
        noise_estimate: estimate,
        ..FeatureConfig::default()
    };
    let mut channels = vec![x.to_vec()];
    let rate = SampleRate::from_option(Some(FS)).unwrap();
    let noise = config
        .build()
        .unwrap()
        .prepare_record(&mut channels, rate, Some(SHAFT_HZ))
        .unwrap()[0];
    (channels.remove(0), noise)
}

#[test]
fn a_strong_tone_is_taken_out_before_the_average_and_a_weak_one_left() {
    // Hum at 50 Hz, 0.4 order from the second shaft harmonic at 31.3 Hz, with 30 times the
    // noise's power: over 31 revolutions it leaks into the orders beside it.
    let quiet = record(0.02, 0.0, 4);
    let hum = |amplitude: f64| -> Vec<f64> {
        quiet
            .iter()
            .enumerate()
            .map(|(t, v)| v + amplitude * (TAU * 50.0 * t as f64 / FS + 0.4).sin())
            .collect()
    };
    let loud = hum(0.02 * 60f64.sqrt());
    let distance = |a: &[f64], b: &[f64]| {
        a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>() / a.len() as f64
    };
    let (reference, _) = average_of(NoiseEstimate::InBandLinesCapped, &quiet);
    let (kept, _) = average_of(NoiseEstimate::InBand, &loud);
    let (taken_out, noise) = average_of(NoiseEstimate::InBandLinesCapped, &loud);
    let (leak, left) = (
        distance(&kept, &reference),
        distance(&taken_out, &reference),
    );
    assert!(leak > 1e-6, "the tone leaks into the plain average: {leak}");
    assert!(
        left < leak / 100.0,
        "taken out, a hundredth of the leak is left: {left} vs {leak}"
    );
    let line = noise.strongest_line.expect("the tone is named");
    assert!(line.removed);
    assert!(
        (line.frequency_fraction * FS - 50.0).abs() < 2.0,
        "{line:?}"
    );
    // The tone's share of the channel's power: its 0.012 against the signal's 0.8 (40 harmonics
    // falling as 1 / k, amplitude 1).
    assert!(line.share > 0.01 && line.share < 0.02, "{line:?}");
    // The same tone a hundred times weaker (under the removal share): left in, and the average
    // hardly moved by it.
    let (faint, noise) = average_of(NoiseEstimate::InBandLinesCapped, &hum(0.002 * 6f64.sqrt()));
    assert!(noise.strongest_line.is_none_or(|l| !l.removed), "{noise:?}");
    assert!(distance(&faint, &reference) < leak / 100.0);
}

#[test]
fn the_averaged_record_is_the_same_whichever_estimate_is_read() {
    let x = record(0.05, 0.3, 3);
    let averaged = |estimate| average_of(estimate, &x).0;
    let (plain, floor) = (
        averaged(NoiseEstimate::Residual),
        averaged(NoiseEstimate::BroadbandFloor),
    );
    assert_ne!(plain, x, "the record was averaged");
    assert_eq!(plain, floor);
    assert_eq!(plain, averaged(NoiseEstimate::InBand));
    // With the lines capped, a tone this strong (5 % of the power) is taken out before the
    // average (`a_strong_tone_is_taken_out_before_the_average_and_a_weak_one_left`).
    assert_ne!(plain, averaged(NoiseEstimate::InBandLinesCapped));
}

#[test]
fn the_floor_without_the_plain_fit_and_the_in_band_level_without_an_average_are_refused() {
    for (synchronous_average, method) in [
        (false, SynchronousMethod::HarmonicFit),
        (true, SynchronousMethod::OrderTracking),
    ] {
        let config = FeatureConfig {
            synchronous_average,
            synchronous_method: method,
            noise_estimate: NoiseEstimate::BroadbandFloor,
            ..FeatureConfig::default()
        };
        let err = match config.build() {
            Ok(_) => panic!("built with {synchronous_average} and {method:?}"),
            Err(e) => e.to_string(),
        };
        assert!(err.contains("noise_estimate"), "{err}");
        // The in-band level reads an order-tracked residual too; it needs an average.
        for noise_estimate in [NoiseEstimate::InBand, NoiseEstimate::InBandLinesCapped] {
            let in_band = FeatureConfig {
                noise_estimate,
                ..config.clone()
            };
            assert_eq!(in_band.build().is_ok(), synchronous_average);
        }
    }
}
