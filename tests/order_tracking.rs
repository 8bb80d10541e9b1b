//! Computed order tracking: the shaft phase of a drifting record, the synchronous part kept after
//! resampling at uniform angle, and the features it gives on constant and drifting records.

use std::f64::consts::TAU;

use gearbox_diag::dynamics::{
    Channel, GearboxSpec, OperatingPoint, SimulationConfig, SpeedProfile,
};
use gearbox_diag::features::order_tracking::{
    track_shaft_phase, tracked_synchronous_part_in_place,
};
use gearbox_diag::features::synchronous::synchronous_part_in_place;
use gearbox_diag::features::{
    split_windows, ExtractScratch, FeatureConfig, FeatureExtractor, SampleRate, SynchronousMethod,
    Window,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

const FS: f64 = 20_000.0;
const SHAFT_HZ: f64 = 30.0;
const TEETH: u32 = 19;

/// True shaft phase (revolutions) of a +-`amplitude` sinusoidal drift of period `period_s`.
fn drifting_phase(t: f64, amplitude: f64, period_s: f64) -> f64 {
    let k = TAU / period_s;
    SHAFT_HZ * (t + amplitude / k * (1.0 - (k * t).cos()))
}

/// A mesh comb (five mesh harmonics and their first shaft sidebands) on a drifting shaft, with
/// white noise of the given standard deviation.
fn drifting_comb(amplitude: f64, period_s: f64, noise: f64) -> (Vec<f64>, Vec<f64>) {
    comb_with_sidebands(amplitude, period_s, noise, 0.1)
}

fn comb_with_sidebands(
    amplitude: f64,
    period_s: f64,
    noise: f64,
    sideband: f64,
) -> (Vec<f64>, Vec<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let phase: Vec<f64> = (0..20_000)
        .map(|i| drifting_phase(i as f64 / FS, amplitude, period_s))
        .collect();
    let comb = phase
        .iter()
        .map(|&p| {
            let mut v = 0.0;
            for h in 1..=5 {
                let order = (h * TEETH as usize) as f64;
                v += (1.0 / h as f64) * (TAU * order * p + 0.4 * h as f64).sin();
                v += sideband * (TAU * (order + 1.0) * p).sin();
            }
            let z: f64 = StandardNormal.sample(&mut rng);
            v + noise * z
        })
        .collect();
    (comb, phase)
}

fn energy(x: &[f64]) -> f64 {
    let mean = x.iter().sum::<f64>() / x.len() as f64;
    x.iter().map(|v| (v - mean) * (v - mean)).sum()
}

#[test]
fn the_tracked_phase_of_a_drifting_comb_is_within_a_hundredth_of_a_revolution() {
    let (comb, truth) = drifting_comb(0.02, 0.5, 0.1);
    let (phase, passes) = track_shaft_phase(&comb, FS, SHAFT_HZ, TEETH).unwrap();
    let offset = phase.iter().zip(&truth).map(|(a, b)| a - b).sum::<f64>() / truth.len() as f64;
    let rms = (phase
        .iter()
        .zip(&truth)
        .map(|(a, b)| (a - b - offset).powi(2))
        .sum::<f64>()
        / truth.len() as f64)
        .sqrt();
    assert!(
        rms < 0.01,
        "phase error {rms} rev rms after {passes} passes"
    );
    // The plain straight-line phase is off by the drift itself (0.048 rev amplitude).
    let straight_rms = (truth
        .iter()
        .enumerate()
        .map(|(i, p)| p - i as f64 * SHAFT_HZ / FS)
        .map(|e| e * e)
        .sum::<f64>()
        / truth.len() as f64)
        .sqrt();
    assert!(straight_rms > 0.02, "{straight_rms}");
}

#[test]
fn after_tracking_the_synchronous_part_keeps_the_comb_where_the_plain_fit_loses_it() {
    let (clean, _) = drifting_comb(0.02, 0.5, 0.0);
    let comb_energy = energy(&clean);
    let mut plain = clean.clone();
    synchronous_part_in_place(&mut plain, FS / SHAFT_HZ).unwrap();
    let mut tracked = clean.clone();
    let fit = tracked_synchronous_part_in_place(&mut tracked, FS, SHAFT_HZ, TEETH).unwrap();
    let (kept_plain, kept_tracked) = (energy(&plain) / comb_energy, energy(&tracked) / comb_energy);
    assert!(
        kept_tracked > 0.95,
        "tracked keeps {kept_tracked} (async fraction {})",
        fit.fit.asynchronous_fraction
    );
    assert!(kept_plain < 0.5, "plain fit keeps {kept_plain}");
    assert!((fit.mean_shaft_speed_hz - SHAFT_HZ).abs() < 0.01 * SHAFT_HZ);
}

#[test]
fn a_record_without_a_mesh_line_in_range_is_refused() {
    let (comb, _) = drifting_comb(0.0, 1.0, 0.0);
    // The mesh line above 0.45 of the rate: nothing to track.
    assert!(track_shaft_phase(&comb, FS, 600.0, TEETH).is_none());
    assert!(track_shaft_phase(&comb[..100], FS, SHAFT_HZ, TEETH).is_none());
    let mut unchanged = comb.clone();
    assert!(tracked_synchronous_part_in_place(&mut unchanged, FS, 0.0, TEETH).is_none());
    assert_eq!(unchanged, comb);
}

/// One pinion-y acceleration record of the simulator at 30 Hz and 20 dB.
fn simulated(depth_mm: f64, profile: SpeedProfile, seed: u64) -> Vec<f64> {
    simulated_at(depth_mm, profile, SHAFT_HZ, Some(20.0), seed)
}

/// [`simulated`] at another mean speed and SNR (`None`: clean).
fn simulated_at(
    depth_mm: f64,
    profile: SpeedProfile,
    speed_hz: f64,
    snr_db: Option<f64>,
    seed: u64,
) -> Vec<f64> {
    let spec = GearboxSpec::with_crack_mm(depth_mm);
    let table = spec.stiffness_table(1 << 14).unwrap();
    let config = SimulationConfig {
        operating_point: OperatingPoint {
            input_speed_hz: speed_hz,
            load_torque_nm: 45.0,
        },
        speed_profile: profile,
        duration_s: 1.0,
        transient_s: 0.1,
        min_internal_rate_hz: 100_000.0,
        stiffness_levels: 128,
        snr_db,
        seed,
        cracked_tooth_angle_rad: 0.37 * seed as f64,
        channels: vec![Channel::PinionYAcceleration],
        ..SimulationConfig::default()
    };
    let out = spec.simulate(&table, &config, &mut |_| {}).unwrap();
    out.samples.into_iter().next().unwrap()
}

fn extractor(method: SynchronousMethod) -> FeatureExtractor {
    FeatureConfig {
        synchronous_average: true,
        synchronous_method: method,
        ..FeatureConfig::default()
    }
    .build()
    .unwrap()
}

/// Feature vectors of the 0.05 s windows of one record at 30 Hz, averaged by the extractor first.
fn window_features(ex: &FeatureExtractor, record: &[f64]) -> Vec<Vec<f64>> {
    window_features_at(ex, record, SHAFT_HZ)
}

/// [`window_features`] of a record at another mean speed.
fn window_features_at(ex: &FeatureExtractor, record: &[f64], speed_hz: f64) -> Vec<Vec<f64>> {
    let rate = SampleRate::from_hz(FS).unwrap();
    let mut channels = vec![record.to_vec()];
    let noise = ex
        .prepare_record(&mut channels, rate, Some(speed_hz))
        .unwrap();
    let mut scratch = ExtractScratch::default();
    split_windows(record.len(), 1000)
        .unwrap()
        .into_iter()
        .map(|r| {
            let w = Window::new(&[("pinion_y", &channels[0][r])], rate, 64).unwrap();
            let mut out = Vec::new();
            ex.extract_window_in_record(&w, Some(speed_hz), &noise, &mut scratch, &mut out)
                .unwrap();
            out
        })
        .collect()
}

/// The simulator's speed fluctuating +-2 % sinusoidally, one period of `period_s`.
fn two_percent_drift(period_s: f64, phase_rad: f64) -> SpeedProfile {
    SpeedProfile::Sinusoidal {
        relative_amplitude: 0.02,
        period_s,
        phase_rad,
    }
}

/// Column of the pinion channel's feature whose name ends with `suffix`.
fn feature_index(ex: &FeatureExtractor, suffix: &str) -> usize {
    ex.feature_names(&["pinion_y"])
        .iter()
        .position(|n| n.ends_with(suffix))
        .unwrap()
}

/// Mean over the windows of column `index`.
fn window_mean(rows: &[Vec<f64>], index: usize) -> f64 {
    rows.iter().map(|w| w[index]).sum::<f64>() / rows.len() as f64
}

/// Each window-mean feature of `tracked` against `plain`'s, relative to its spread over the
/// windows plus 1.5 % of its value plus 1e-3 plus `leeway[f]`: the largest, with its name, and
/// the features above half the allowance.
fn worst_difference(
    names: &[String],
    plain: &[Vec<f64>],
    tracked: &[Vec<f64>],
    leeway: &[f64],
) -> (f64, String, Vec<String>) {
    let mean = |x: &[f64]| x.iter().sum::<f64>() / x.len() as f64;
    let mut worst = (0.0, String::new());
    let mut over: Vec<String> = Vec::new();
    for (f, name) in names.iter().enumerate() {
        let col = |v: &[Vec<f64>]| v.iter().map(|w| w[f]).collect::<Vec<_>>();
        let (a, b) = (col(plain), col(tracked));
        let spread = (a.iter().map(|v| (v - mean(&a)).powi(2)).sum::<f64>() / a.len() as f64)
            .sqrt()
            .max(1e-12);
        let allowed = spread + 0.015 * mean(&a).abs() + 1e-3 + leeway[f];
        let d = (mean(&a) - mean(&b)).abs() / allowed;
        if d > 0.5 {
            over.push(format!("{name} {d:.2}"));
        }
        if d > worst.0 {
            worst = (d, format!("{name}: {} vs {}", mean(&a), mean(&b)));
        }
    }
    (worst.0, worst.1, over)
}

#[test]
fn on_a_constant_speed_record_order_tracking_gives_the_plain_fits_features() {
    let plain_ex = extractor(SynchronousMethod::HarmonicFit);
    let tracked_ex = extractor(SynchronousMethod::OrderTracking);
    let names = plain_ex.feature_names(&["pinion_y"]);
    // PST coefficients are densities' Legendre coefficients of order 0.1-1, and a near-zero one
    // such as `acc.pst.c1` moves by 3e-4: the tracked phase's noise and the resampling move the
    // features a little. Clean, nothing else may differ.
    let clean = simulated_at(0.0, SpeedProfile::Constant, SHAFT_HZ, None, 1);
    let (plain, tracked) = (
        window_features(&plain_ex, &clean),
        window_features(&tracked_ex, &clean),
    );
    let (worst, which, over) = worst_difference(&names, &plain, &tracked, &vec![0.0; names.len()]);
    assert!(worst < 1.0, "clean: worst {worst:.3}: {which} {over:?}");
    // At 20 dB the tracked average leaves out the record's first and last two revolutions, so
    // it holds another share of the noise: each feature may also move by as much as the plain
    // fit's does from the first noise draw to any of five others (the displacement's phase-space features hinge
    // on the average's lowest shaft orders, where the noise is all there is).
    let noisy: Vec<Vec<Vec<f64>>> = (1..=6)
        .map(|seed| window_features(&plain_ex, &simulated(0.0, SpeedProfile::Constant, seed)))
        .collect();
    let leeway: Vec<f64> = (0..names.len())
        .map(|f| {
            noisy[1..]
                .iter()
                .map(|other| (window_mean(other, f) - window_mean(&noisy[0], f)).abs())
                .fold(0.0, f64::max)
        })
        .collect();
    let tracked = window_features(&tracked_ex, &simulated(0.0, SpeedProfile::Constant, 1));
    let (worst, which, over) = worst_difference(&names, &noisy[0], &tracked, &leeway);
    assert!(worst < 1.0, "20 dB: worst {worst:.3}: {which} {over:?}");
}

/// A drifting comb with, optionally, a short burst once per revolution at a fixed shaft angle
/// (what a root crack adds), at about 20 dB.
fn drifting_comb_with_burst(burst: bool) -> Vec<f64> {
    let (mut x, phase) = comb_with_sidebands(0.02, 0.7, 0.1, 0.0);
    if burst {
        for (v, p) in x.iter_mut().zip(&phase) {
            let a = (p - 0.3).rem_euclid(1.0);
            if a < 0.1 {
                *v += 3.0 * (-a / 0.02).exp() * (TAU * 150.0 * a).sin();
            }
        }
    }
    x
}

#[test]
fn with_two_percent_drift_a_once_per_revolution_burst_is_still_told_apart() {
    let index = feature_index(&extractor(SynchronousMethod::HarmonicFit), "ind.tsa_excess");
    let level = |method: SynchronousMethod, burst: bool| {
        let rows = window_features(&extractor(method), &drifting_comb_with_burst(burst));
        window_mean(&rows, index)
    };
    let (healthy, cracked) = (
        level(SynchronousMethod::OrderTracking, false),
        level(SynchronousMethod::OrderTracking, true),
    );
    assert!(
        cracked > 2.0 * healthy && cracked > 0.05,
        "order tracking: tsa_excess without the burst {healthy}, with it {cracked}"
    );
}

#[test]
fn with_two_percent_drift_simulated_healthy_and_cracked_records_are_still_told_apart() {
    let drift = two_percent_drift(0.7, 0.0);
    let ex = extractor(SynchronousMethod::OrderTracking);
    let index = feature_index(&ex, "ind.tsa_excess");
    let level = |depth: f64, seed: u64| {
        window_mean(&window_features(&ex, &simulated(depth, drift, seed)), index)
    };
    let healthy: Vec<f64> = (1..=2).map(|s| level(0.0, s)).collect();
    let cracked: Vec<f64> = (1..=2).map(|s| level(3.1, s)).collect();
    let worst_healthy = healthy.iter().cloned().fold(f64::MIN, f64::max);
    let least_cracked = cracked.iter().cloned().fold(f64::MAX, f64::min);
    assert!(
        least_cracked > 0.03 && least_cracked > 2.0 * worst_healthy,
        "tsa_excess healthy {healthy:?} vs cracked {cracked:?}"
    );
}

/// The ends of a tracked record are left out of its average and filled from it: there the
/// tracked phase is least sure and the resampling repeats the end samples, and a mesh harmonic
/// so misplaced spread into every shaft order of the average. Averaged whole, this clean healthy
/// record drifting +-2 % at 26.3 Hz read a mesh-synchronous residual 0.40 of a 1.3 mm crack's at
/// constant speed (0.0080 against 0.0200); without its ends under a quarter.
#[test]
fn a_clean_healthy_record_drifting_at_low_speed_reads_far_below_a_small_crack() {
    let speed_hz = 26.3;
    let drift = two_percent_drift(1.0, 0.7);
    let ex = extractor(SynchronousMethod::OrderTracking);
    let index = feature_index(&ex, "ind.tsa_residual");
    let level = |depth: f64, profile: SpeedProfile| {
        let record = simulated_at(depth, profile, speed_hz, None, 3);
        window_mean(&window_features_at(&ex, &record, speed_hz), index)
    };
    let healthy = level(0.0, drift);
    let cracked = level(1.3, SpeedProfile::Constant);
    let cracked_drifting = level(1.3, drift);
    assert!(
        healthy < 0.25 * cracked,
        "tsa_residual: healthy drifting {healthy}, 1.3 mm at constant speed {cracked}"
    );
    // The crack reads as at constant speed.
    assert!(
        (cracked_drifting / cracked - 1.0).abs() < 0.2,
        "1.3 mm drifting {cracked_drifting} vs constant {cracked}"
    );
}
