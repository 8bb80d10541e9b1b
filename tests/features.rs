//! Integration tests of the feature layer: KDE, Legendre fit, phase space, statistics, gear
//! indicators and the extractor, each against a closed form or a stated bound.

use std::collections::HashSet;
use std::f64::consts::PI;

use gearbox_diag::features::indicators::{GearIndicatorEngine, IndicatorConfig};
use gearbox_diag::features::kde::{
    kde_binned, kde_exact, silverman_bandwidth, BandwidthRule, KdeEstimator, KdeEvaluator, KdeGrid,
    KdeScratch,
};
use gearbox_diag::features::legendre::{
    legendre, legendre_series, unit_grid_node, LegendreProjection,
};
use gearbox_diag::features::phase_space::{integrate, DriftRemoval, PhaseSpaceMethod, Quantity};
use gearbox_diag::features::statistics::{Moments, Statistics};
use gearbox_diag::features::{FeatureConfig, FeatureError, FeatureSet, FeatureSets, SampleRate};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

const FS: f64 = 20_000.0;
const N: usize = 1000;

fn noise(n: usize, seed: u64) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n).map(|_| StandardNormal.sample(&mut rng)).collect()
}

fn sine(n: usize, amplitude: f64, freq_hz: f64, fs: f64, phase: f64) -> Vec<f64> {
    (0..n)
        .map(|i| amplitude * (2.0 * PI * freq_hz * i as f64 / fs + phase).sin())
        .collect()
}

/// Test signals for the KDE: smooth, bimodal, impulsive, tiny and clustered samples.
fn kde_samples() -> Vec<(&'static str, Vec<f64>)> {
    let gauss = noise(N, 1);
    let mut impulsive = noise(N, 2);
    for i in (0..N).step_by(250) {
        impulsive[i] += 40.0;
    }
    let bimodal: Vec<f64> = noise(N, 3)
        .iter()
        .enumerate()
        .map(|(i, v)| if i % 2 == 0 { v - 4.0 } else { 0.3 * v + 4.0 })
        .collect();
    vec![
        ("gaussian", gauss),
        ("sine", sine(N, 2.0, 380.0, FS, 0.3)),
        ("impulsive", impulsive),
        ("bimodal", bimodal),
        ("ten samples", noise(10, 4)),
        ("two clusters", vec![0.0, 0.0, 0.001, 1.0, 1.0, 1.001]),
    ]
}

fn trapezoid(values: &[f64], step: f64) -> f64 {
    let inner: f64 = values[1..values.len() - 1].iter().sum();
    step * (inner + 0.5 * (values[0] + values[values.len() - 1]))
}

#[test]
fn kde_integrates_to_one_on_a_padded_grid() {
    let mut scratch = KdeScratch::default();
    for (name, x) in kde_samples() {
        let m = Moments::of(&x);
        let h = silverman_bandwidth(m.sample_std_dev(), m.n);
        // 6 h of padding leaves phi(6) ~ 1e-8 of mass outside; 2001 nodes resolve h finely.
        let grid = KdeGrid::for_sample(&m, h, 6.0, 2001);
        let mut exact = vec![0.0; grid.points()];
        let mut binned = vec![0.0; grid.points()];
        kde_exact(&x, h, &grid, &mut exact);
        kde_binned(&x, h, &grid, &mut binned, &mut scratch);
        for (kind, d) in [("exact", &exact), ("binned", &binned)] {
            let mass = trapezoid(d, grid.step());
            assert!((mass - 1.0).abs() < 1e-6, "{name} {kind}: mass {mass}");
        }
    }
    // The extractor's unit-coordinate density integrates to 1 over [-1, 1] when padded.
    let est = KdeEstimator::new(BandwidthRule::Silverman, KdeEvaluator::Binned, 401, 6.0).unwrap();
    let (_, d) = est.unit_density(&noise(N, 9));
    let mass = trapezoid(&d, 2.0 / 400.0);
    assert!((mass - 1.0).abs() < 1e-4, "unit mass {mass}");
}

/// The stated bound of the binned evaluator: max |binned - exact| < 1e-3 of the peak density.
#[test]
fn binned_kde_matches_direct_sum_within_bound() {
    let mut scratch = KdeScratch::default();
    let mut worst: f64 = 0.0;
    for (name, x) in kde_samples() {
        let m = Moments::of(&x);
        let h = silverman_bandwidth(m.sample_std_dev(), m.n);
        for (points, pad) in [(64, 0.0), (64, 3.0), (33, 0.0), (257, 1.0)] {
            let grid = KdeGrid::for_sample(&m, h, pad, points);
            let mut exact = vec![0.0; points];
            let mut binned = vec![0.0; points];
            kde_exact(&x, h, &grid, &mut exact);
            kde_binned(&x, h, &grid, &mut binned, &mut scratch);
            let peak = exact.iter().copied().fold(0.0, f64::max);
            let err = exact
                .iter()
                .zip(&binned)
                .map(|(e, b)| (e - b).abs())
                .fold(0.0, f64::max);
            worst = worst.max(err / peak);
            assert!(
                err < 1e-3 * peak,
                "{name} G={points} pad={pad}: {err} vs peak {peak}"
            );
        }
    }
    eprintln!("worst binned error / peak: {worst:.2e}");
    // A grid narrower than the data: outside samples still contribute through the tails.
    let x = noise(N, 5);
    let grid = KdeGrid::new(-0.5, 0.5, 50).unwrap();
    let (mut exact, mut binned) = (vec![0.0; 50], vec![0.0; 50]);
    kde_exact(&x, 0.3, &grid, &mut exact);
    kde_binned(&x, 0.3, &grid, &mut binned, &mut scratch);
    let peak = exact.iter().copied().fold(0.0, f64::max);
    assert!(exact
        .iter()
        .zip(&binned)
        .all(|(e, b)| (e - b).abs() < 1e-3 * peak));
}

#[test]
fn silverman_bandwidth_matches_closed_form() {
    // sigma = sqrt(2.5) (divisor n - 1): h = (4 sigma^5 / 15)^(1/5), evaluated independently.
    let x = [1.0, 2.0, 3.0, 4.0, 5.0];
    let m = Moments::of(&x);
    let h = BandwidthRule::Silverman.bandwidth(&x, &m, &mut Vec::new());
    assert!((h - 1.213_846_445_150_356_8).abs() < 1e-12, "{h}");
    let y = [0.5, 1.0, 1.5, 4.0, 7.5, 8.0, 9.5];
    let h = BandwidthRule::Silverman.bandwidth(&y, &Moments::of(&y), &mut Vec::new());
    assert!((h - 2.680_972_147_429_498_5).abs() < 1e-12, "{h}");
    // (4/3)^(1/5) = 1.0592..., the "1.06" of the usual statement.
    let sigma = 2.0_f64;
    let ratio = silverman_bandwidth(sigma, 1000) / (1.06 * sigma * 1000f64.powf(-0.2));
    assert!((ratio - 1.0).abs() < 1e-3, "{ratio}");
    assert_eq!(silverman_bandwidth(0.0, 1000), 0.0);
}

#[test]
fn legendre_fit_recovers_known_coefficients() {
    let coeffs = [0.3, -1.2, 0.5, 2.0, 0.0, -0.7, 0.1, 0.05, -0.02];
    for points in [9, 64, 200] {
        let fit = LegendreProjection::new(8, points).unwrap();
        let values: Vec<f64> = (0..points)
            .map(|i| legendre_series(&coeffs, unit_grid_node(i, points)))
            .collect();
        let got = fit.fit(&values);
        for (k, (g, c)) in got.iter().zip(&coeffs).enumerate() {
            assert!((g - c).abs() < 1e-10, "G={points} c{k}: {g} vs {c}");
        }
    }
    // A degree-3 polynomial fitted with degree 8 has zero higher coefficients.
    let fit = LegendreProjection::new(8, 64).unwrap();
    let values: Vec<f64> = (0..64)
        .map(|i| {
            let u = unit_grid_node(i, 64);
            u * u * u - 0.5 * u
        })
        .collect();
    let got = fit.fit(&values);
    // u^3 = (3 P_1 + 2 P_3) / 5, so u^3 - u / 2 = 0.1 P_1 + 0.4 P_3.
    let want = [0.0, 0.1, 0.0, 0.4, 0.0, 0.0, 0.0, 0.0, 0.0];
    for (g, w) in got.iter().zip(&want) {
        assert!((g - w).abs() < 1e-10, "{got:?}");
    }
}

#[test]
fn legendre_polynomials_are_orthogonal() {
    // Composite Simpson on 20 001 nodes; exact up to ~1e-13 for these degrees.
    let nodes = 20_001;
    let step = 2.0 / (nodes - 1) as f64;
    for m in 0..=10 {
        for n in 0..=10 {
            let integral: f64 = (0..nodes)
                .map(|i| {
                    let u = -1.0 + i as f64 * step;
                    let w = if i == 0 || i == nodes - 1 {
                        1.0
                    } else if i % 2 == 1 {
                        4.0
                    } else {
                        2.0
                    };
                    w * legendre(m, u) * legendre(n, u)
                })
                .sum::<f64>()
                * step
                / 3.0;
            let expected = if m == n {
                2.0 / (2 * n + 1) as f64
            } else {
                0.0
            };
            assert!(
                (integral - expected).abs() < 1e-10,
                "<P{m}, P{n}> = {integral}"
            );
        }
    }
}

#[test]
fn statistics_of_a_sine() {
    // 10 whole periods of 100 samples: the sampled peak is exact and the moments are exact sums.
    let a = 2.5;
    let x = sine(1000, a, 200.0, FS, 0.0);
    let s = Statistics::of(&x);
    assert!((s.rms - a / 2f64.sqrt()).abs() < 1e-12, "rms {}", s.rms);
    assert!(
        (s.crest_factor - 2f64.sqrt()).abs() < 1e-12,
        "crest {}",
        s.crest_factor
    );
    assert!((s.kurtosis - 1.5).abs() < 1e-12, "kurtosis {}", s.kurtosis);
    assert!(s.skewness.abs() < 1e-12);
    assert!((s.peak_to_peak - 2.0 * a).abs() < 1e-12);
    // Continuous-time shape factor pi / (2 sqrt 2) and impulse factor pi / 2; the sampled mean
    // |x| differs from 2A/pi by O(1/100^2).
    assert!(
        (s.shape_factor - PI / (2.0 * 2f64.sqrt())).abs() < 1e-3,
        "{}",
        s.shape_factor
    );
    assert!(
        (s.impulse_factor - PI / 2.0).abs() < 1e-3,
        "{}",
        s.impulse_factor
    );
}

#[test]
fn statistics_of_gaussian_noise() {
    let x = noise(200_000, 42);
    let s = Statistics::of(&x);
    // Standard errors at n = 2e5: kurtosis sqrt(24/n) = 0.011, skewness sqrt(6/n) = 0.0055.
    assert!((s.kurtosis - 3.0).abs() < 0.05, "kurtosis {}", s.kurtosis);
    assert!(s.skewness.abs() < 0.025, "skewness {}", s.skewness);
    assert!((s.std_dev - 1.0).abs() < 0.01);
    // E|x| = sqrt(2/pi) for a standard normal: shape factor sqrt(pi/2).
    assert!(
        (s.shape_factor - (PI / 2.0).sqrt()).abs() < 0.01,
        "{}",
        s.shape_factor
    );
}

/// A pinion at 20 Hz (380 Hz mesh) with shaft and mesh harmonics, plus Gaussian noise.
fn gear_signal(seed: u64, impulse: f64) -> Vec<f64> {
    gear_signal_with_noise(seed, impulse, 0.3)
}

fn gear_signal_with_noise(seed: u64, impulse: f64, noise_std: f64) -> Vec<f64> {
    let shaft = 20.0;
    let mesh = 19.0 * shaft;
    let e = noise(N, seed);
    let mut x: Vec<f64> = (0..N)
        .map(|i| {
            let t = i as f64 / FS;
            0.5 * (2.0 * PI * shaft * t).sin()
                + 4.0 * (2.0 * PI * mesh * t + 0.2).sin()
                + 1.5 * (2.0 * PI * 2.0 * mesh * t + 1.0).sin()
                + 0.7 * (2.0 * PI * 3.0 * mesh * t + 2.0).sin()
                + 0.3 * (2.0 * PI * (mesh + shaft) * t).sin()
                + noise_std * e[i]
        })
        .collect();
    // One decaying burst per revolution (the cracked tooth entering mesh): 1000 samples = 1 rev.
    for k in 0..40 {
        let t = k as f64 / FS;
        x[300 + k] += impulse * (-t * 3000.0).exp() * (2.0 * PI * 3000.0 * t).sin();
    }
    x
}

#[test]
fn fm4_and_na4_are_three_for_noise_and_rise_with_an_impulse() {
    let engine = GearIndicatorEngine::new(IndicatorConfig::default().check().unwrap());
    let rate = SampleRate::from_hz(FS).unwrap();
    let mut healthy = Vec::new();
    for seed in 10..30 {
        let g = engine
            .compute(&gear_signal(seed, 0.0), rate, Some(20.0))
            .unwrap();
        // The remainder is the 0.3-sigma noise with ~1 % of its bins removed: Gaussian, so FM4
        // and NA4 are sample kurtoses of 1000 normal values (standard error sqrt(24/1000) = 0.15).
        eprintln!("seed {seed}: fm4 {:.3} na4 {:.3}", g.fm4, g.na4);
        assert!((g.fm4 - 3.0).abs() < 0.75, "seed {seed}: fm4 {}", g.fm4);
        assert!((g.na4 - 3.0).abs() < 0.75, "seed {seed}: na4 {}", g.na4);
        healthy.push(g);
    }
    let mean_fm4 = healthy.iter().map(|g| g.fm4).sum::<f64>() / healthy.len() as f64;
    assert!((mean_fm4 - 3.0).abs() < 0.15, "mean fm4 {mean_fm4}");
    let base = engine
        .compute(&gear_signal(10, 0.0), rate, Some(20.0))
        .unwrap();
    let cracked = engine
        .compute(&gear_signal(10, 6.0), rate, Some(20.0))
        .unwrap();
    assert!(
        cracked.fm4 > 2.0 * base.fm4,
        "fm4 {} -> {}",
        base.fm4,
        cracked.fm4
    );
    assert!(
        cracked.na4 > 2.0 * base.na4,
        "na4 {} -> {}",
        base.na4,
        cracked.na4
    );
    assert!(cracked.energy_ratio > base.energy_ratio);
    // Noise-free, bin-centred: FM0 = peak-to-peak / (4 + 1.5 + 0.7), sideband level 0.3 / 6.2.
    let clean = gear_signal_with_noise(0, 0.0, 0.0);
    let g = engine.compute(&clean, rate, Some(20.0)).unwrap();
    let pp = Statistics::of(&clean).peak_to_peak;
    assert!(
        (g.fm0 - pp / 6.2).abs() < 1e-9,
        "fm0 {} vs {}",
        g.fm0,
        pp / 6.2
    );
    assert!(
        (g.sideband_level - 0.3 / 6.2).abs() < 1e-9,
        "{}",
        g.sideband_level
    );
    // With noise, each of the 10 sideband bins counted also holds ~0.017 of noise amplitude.
    assert!(
        base.sideband_level > 0.04 && base.sideband_level < 0.09,
        "{}",
        base.sideband_level
    );
}

/// Largest |estimate - truth| relative to the truth's amplitude, after removing both means.
fn max_rel_error(estimate: &[f64], truth: &[f64], amplitude: f64) -> f64 {
    let me = estimate.iter().sum::<f64>() / estimate.len() as f64;
    let mt = truth.iter().sum::<f64>() / truth.len() as f64;
    estimate
        .iter()
        .zip(truth)
        .map(|(e, t)| ((e - me) - (t - mt)).abs())
        .fold(0.0, f64::max)
        / amplitude
}

#[test]
fn integrating_a_sine_acceleration_gives_the_velocity_amplitude() {
    // 410 Hz: 20.5 periods per window, plus a sensor offset, so drift removal has work to do.
    for (freq, offset, phase) in [(400.0, 0.0, 0.4), (410.0, 5.0, 1.3), (1234.5, -3.0, 2.0)] {
        let amplitude = 100.0;
        let w = 2.0 * PI * freq;
        let acc: Vec<f64> = sine(N, amplitude, freq, FS, phase)
            .iter()
            .map(|a| a + offset)
            .collect();
        // Trapezoid gain (w dt / 2) / tan(w dt / 2) ~ 1 - (w dt)^2 / 12: 1.3 % low at 1.2 kHz.
        let wdt = w / FS;
        let gain = (0.5 * wdt) / (0.5 * wdt).tan();
        let vel_true: Vec<f64> = sine(N, gain * amplitude / w, freq, FS, phase - 0.5 * PI);
        let disp_true: Vec<f64> = sine(N, gain * gain * amplitude / (w * w), freq, FS, phase - PI);

        let mut vel = vec![0.0; N];
        integrate(&acc, 1.0 / FS, 1, &mut vel);
        let vel_amp = Statistics::of(&vel).rms * 2f64.sqrt();
        let want = amplitude / w;
        assert!(
            (vel_amp / want - gain).abs() < 0.003,
            "{freq} Hz: {vel_amp} vs {want}"
        );
        let err = max_rel_error(&vel, &vel_true, want);
        assert!(err < 0.05, "{freq} Hz velocity shape error {err}");

        let method = |drift| PhaseSpaceMethod::Kinematic {
            measured: Quantity::Acceleration,
            drift,
        };
        let coords = method(DriftRemoval::IntegrationOrder).embed(&acc, 1.0 / FS);
        let want = amplitude / (w * w);
        let err = max_rel_error(&coords[0], &disp_true, want);
        let line_err = max_rel_error(
            &method(DriftRemoval::LinearTrend).embed(&acc, 1.0 / FS)[0],
            &disp_true,
            want,
        );
        eprintln!("{freq} Hz: disp error {err:.4}, with linear detrend only {line_err:.4}");
        assert!(err < 0.08, "{freq} Hz displacement shape error {err}");
        let disp_amp = Statistics::of(&coords[0]).rms * 2f64.sqrt();
        assert!(
            (disp_amp / want - gain * gain).abs() < 0.01,
            "{freq} Hz disp: {disp_amp} vs {want}"
        );
    }
}

#[test]
fn differentiating_a_sine_displacement_gives_acceleration() {
    let amplitude = 1e-5;
    let freq = 380.0;
    let w = 2.0 * PI * freq;
    let disp = sine(N, amplitude, freq, FS, 0.0);
    let coords = PhaseSpaceMethod::Kinematic {
        measured: Quantity::Displacement,
        drift: DriftRemoval::default(),
    }
    .embed(&disp, 1.0 / FS);
    let vel_amp = Statistics::of(&coords[1]).rms * 2f64.sqrt();
    let acc_amp = Statistics::of(&coords[2]).rms * 2f64.sqrt();
    assert!((vel_amp / (amplitude * w) - 1.0).abs() < 0.01, "{vel_amp}");
    assert!(
        (acc_amp / (amplitude * w * w) - 1.0).abs() < 0.01,
        "{acc_amp}"
    );
}

#[test]
fn non_finite_input_is_a_typed_error() {
    let ex = FeatureConfig::default().build().unwrap();
    let mut x = noise(N, 3);
    x[17] = f64::NAN;
    let err = ex
        .extract(&[("pinion_y", &x)], Some(FS), Some(20.0))
        .unwrap_err();
    assert!(
        matches!(err, FeatureError::NonFinite { ref channel, index: 17, .. } if channel == "pinion_y"),
        "{err}"
    );
    x[17] = f64::INFINITY;
    assert!(matches!(
        ex.extract(&[("pinion_y", &x)], Some(FS), None),
        Err(FeatureError::NonFinite { .. })
    ));
    let ok = noise(N, 3);
    assert!(matches!(
        ex.extract(&[("pinion_y", &ok)], Some(f64::NAN), None),
        Err(FeatureError::BadSampleRate(_))
    ));
    assert!(matches!(
        ex.extract(&[("pinion_y", &ok)], Some(FS), Some(f64::INFINITY)),
        Err(FeatureError::BadShaftSpeed(_))
    ));
    assert!(matches!(
        ex.extract(&[("pinion_y", &ok[..10])], Some(FS), None),
        Err(FeatureError::TooShort { len: 10, .. })
    ));
    assert!(matches!(
        ex.extract(&[("pinion_y", &ok), ("gear_y", &ok[..999])], Some(FS), None),
        Err(FeatureError::LengthMismatch { .. })
    ));
}

#[test]
fn names_match_values_and_are_stable_and_unique() {
    let a = gear_signal(1, 3.0);
    let b = noise(N, 2);
    let channels: [(&str, &[f64]); 2] = [("pinion_y", &a), ("gear_y", &b)];
    let names_of = ["pinion_y", "gear_y"];
    let delay = PhaseSpaceMethod::Delay {
        measured: Quantity::Acceleration,
        delay_samples: 13,
        dimension: 3,
    };
    let configs = [
        FeatureConfig::default(),
        FeatureConfig {
            phase_space: delay,
            legendre_degree: 4,
            ..FeatureConfig::default()
        },
        FeatureConfig {
            sets: FeatureSets::only(FeatureSet::Pst),
            ..FeatureConfig::default()
        },
    ];
    for config in configs {
        let ex = config.build().unwrap();
        for (rate, shaft) in [(Some(FS), Some(20.0)), (Some(FS), None), (None, Some(20.0))] {
            let values = ex.extract(&channels, rate, shaft).unwrap();
            let applicable = ex.indicators_applicable(rate, shaft);
            let names = ex.feature_names_for(&names_of, applicable);
            assert_eq!(names.len(), values.len(), "{config:?} {rate:?} {shaft:?}");
            assert!(values.iter().all(|v| v.is_finite()));
            let unique: HashSet<_> = names.iter().collect();
            assert_eq!(unique.len(), names.len(), "duplicate names");
            for d in ex.descriptors(&names_of, applicable) {
                assert_eq!(FeatureSet::of_name(&d.name), Some(d.set), "{}", d.name);
            }
        }
    }
    // The default layout, pinned: 3 coordinates x 9 coefficients + 9 statistics + 7 indicators.
    let ex = FeatureConfig::default().build().unwrap();
    let names = ex.feature_names(&["pinion_y"]);
    assert_eq!(names.len(), 43);
    assert_eq!(names[0], "pinion_y.disp.pst.c0");
    assert_eq!(names[9 + 3], "pinion_y.vel.pst.c3");
    assert_eq!(names[18 + 3], "pinion_y.acc.pst.c3");
    assert_eq!(names[27], "pinion_y.stat.rms");
    assert_eq!(names[30], "pinion_y.stat.kurtosis");
    assert_eq!(
        names[36..],
        [
            "pinion_y.ind.fm0",
            "pinion_y.ind.fm4",
            "pinion_y.ind.na4",
            "pinion_y.ind.energy_ratio",
            "pinion_y.ind.sideband_level",
            "pinion_y.ind.tsa_residual",
            "pinion_y.ind.tsa_peak"
        ]
    );
    assert!(ex.indicators_applicable(Some(FS), Some(20.0)));
    assert!(!ex.indicators_applicable(None, Some(20.0)));
    assert_eq!(ex.feature_names_for(&["pinion_y"], false).len(), 36);
}

#[test]
fn pst_features_are_invariant_to_offset_and_scale() {
    let config = FeatureConfig {
        sets: FeatureSets::only(FeatureSet::Pst),
        ..FeatureConfig::default()
    };
    let ex = config.build().unwrap();
    let x = gear_signal(7, 4.0);
    let y: Vec<f64> = x.iter().map(|v| 3.7 * v - 12.0).collect();
    let fx = ex.extract(&[("c", &x)], Some(FS), None).unwrap();
    let fy = ex.extract(&[("c", &y)], Some(FS), None).unwrap();
    for (a, b) in fx.iter().zip(&fy) {
        assert!((a - b).abs() < 1e-9, "{a} vs {b}");
    }
    // c_0 is half the probability mass on the unpadded grid: a little under 1/2.
    for coord in 0..3 {
        let c0 = fx[coord * 9];
        assert!(c0 > 0.4 && c0 < 0.5, "c0 {c0}");
    }
}

#[test]
fn binned_and_exact_extractors_agree() {
    let base = FeatureConfig {
        sets: FeatureSets::only(FeatureSet::Pst),
        ..FeatureConfig::default()
    };
    let binned = base.build().unwrap();
    let exact = FeatureConfig {
        kde_evaluator: KdeEvaluator::Exact,
        ..base
    }
    .build()
    .unwrap();
    let x = gear_signal(3, 2.0);
    let fb = binned.extract(&[("c", &x)], Some(FS), None).unwrap();
    let fe = exact.extract(&[("c", &x)], Some(FS), None).unwrap();
    // Coefficients are bounded by the density scale (c_0 ~ 0.5); binning error < 1e-3 of peak.
    for (b, e) in fb.iter().zip(&fe) {
        assert!((b - e).abs() < 1e-3, "{b} vs {e}");
    }
}

#[test]
fn constant_and_silent_channels_give_finite_features() {
    let ex = FeatureConfig::default().build().unwrap();
    for value in [0.0, 1.5] {
        let x = vec![value; N];
        let f = ex.extract(&[("dead", &x)], Some(FS), Some(20.0)).unwrap();
        assert!(f.iter().all(|v| v.is_finite()), "{f:?}");
    }
}

#[test]
fn mesh_synchronous_residual_separates_a_periodic_mesh_from_a_once_per_revolution_defect() {
    use gearbox_diag::features::indicators::mesh_synchronous_residual;
    let (fs, shaft, teeth) = (20_000.0, 30.0, 19.0);
    let period = fs / (teeth * shaft);
    let mesh: Vec<f64> = (0..1000)
        .map(|i| {
            let t = i as f64 / fs;
            let w = 2.0 * std::f64::consts::PI * teeth * shaft * t;
            w.sin() + 0.4 * (2.0 * w + 0.3).sin() + 0.1 * (3.0 * w).cos()
        })
        .collect();
    let mut buf = Vec::new();
    let (residual, _) = mesh_synchronous_residual(&mesh, period, &mut buf);
    assert!(
        residual < 0.02,
        "a mesh-periodic signal leaves residual {residual}"
    );
    // One tooth per revolution rings for a fraction of its mesh period.
    let mut defect = mesh.clone();
    for rev in 0..2 {
        let start = (rev as f64 * fs / shaft) as usize + 100;
        for (k, v) in defect[start..start + 15].iter_mut().enumerate() {
            *v += 0.5 * (k as f64 * 0.8).sin();
        }
    }
    let (r2, peak2) = mesh_synchronous_residual(&defect, period, &mut buf);
    let (_, peak_healthy) = mesh_synchronous_residual(&mesh, period, &mut buf);
    assert!(r2 > 3.0 * residual, "defect residual {r2} vs {residual}");
    assert!(
        peak2 > 3.0 * peak_healthy.max(1.0),
        "defect peak {peak2} vs {peak_healthy}"
    );
    // Too short for two mesh periods: zeros, no panic.
    assert_eq!(
        mesh_synchronous_residual(&mesh[..40], period, &mut buf),
        (0.0, 0.0)
    );
}

#[test]
fn a_residual_far_below_the_signal_reads_no_peak() {
    use gearbox_diag::features::indicators::mesh_synchronous_residual;
    let (fs, shaft, teeth) = (20_000.0, 30.0, 19.0);
    let period = fs / (teeth * shaft);
    let mesh: Vec<f64> = (0..1000)
        .map(|i| {
            let w = 2.0 * std::f64::consts::PI * teeth * shaft * i as f64 / fs;
            w.sin() + 0.4 * (2.0 * w + 0.3).sin()
        })
        .collect();
    // A once-per-revolution ring of `amplitude` (0.5: about 23 dB below the mesh; 5e-4: 83 dB).
    let ringing = |amplitude: f64| {
        let mut x = mesh.clone();
        for rev in 0..2 {
            let start = (rev as f64 * fs / shaft) as usize + 100;
            for (k, v) in x[start..start + 15].iter_mut().enumerate() {
                *v += amplitude * (k as f64 * 0.8).sin();
            }
        }
        x
    };
    let mut buf = Vec::new();
    // The ring's shape is the same at both amplitudes; only the clear one stands out of what any
    // real chain adds. Read as a bare ratio, the faint one peaked as high as the clear one.
    let (_, faint) = mesh_synchronous_residual(&ringing(5e-4), period, &mut buf);
    let (_, clear) = mesh_synchronous_residual(&ringing(0.5), period, &mut buf);
    assert!(faint < 1.2, "a ring 83 dB down reads a peak of {faint}");
    assert!(
        clear > 3.0,
        "a ring 23 dB down reads a peak of only {clear}"
    );
    // A residual of rounding alone reads 1, not a ratio of rounding errors.
    let (_, none) = mesh_synchronous_residual(&mesh, period, &mut buf);
    assert!(
        (none - 1.0).abs() < 1e-3,
        "a pure mesh reads a peak of {none}"
    );
}

#[test]
fn a_mesh_line_just_above_the_average_s_cut_leaves_a_window_sent_alone_mesh_periodic() {
    use gearbox_diag::features::indicators::mesh_synchronous_residual;
    use gearbox_diag::features::synchronous::{
        fitted_harmonics, synchronous_part_to_mesh_in_place,
    };
    // 31.9 Hz at 20 kHz: the fit's cut, 0.45 fs, is shaft order 282; the 15th mesh harmonic
    // (order 285) lies just above it. A perfectly mesh-periodic window of 1.6 revolutions,
    // harmonics 1 to 15 falling as 1 / m.
    let (fs, shaft, teeth) = (20_000.0, 31.9, 19u32);
    let period = fs / shaft;
    let mesh_period = period / f64::from(teeth);
    let window: Vec<f64> = (0..1000)
        .map(|i| {
            let w = 2.0 * PI * i as f64 / mesh_period;
            (1..=15)
                .map(|m| (m as f64 * w + 0.7 * m as f64).sin() / m as f64)
                .sum()
        })
        .collect();
    assert_eq!(fitted_harmonics(period, 1), 282);
    assert_eq!(fitted_harmonics(period, teeth), 266);
    let residual_after = |teeth: u32| {
        let mut x = window.clone();
        synchronous_part_to_mesh_in_place(&mut x, period, teeth).unwrap();
        mesh_synchronous_residual(&x, mesh_period, &mut Vec::new()).0
    };
    // Ending at a shaft order, the line 3 orders above the cut leaks into the orders below it,
    // which are no mesh orders (0.0056 of the window here); ending at the 14th mesh order, the
    // line left out is 19 orders away and leaks less than half as much (0.0024). On 1.6
    // revolutions the fit keeps half the window's degrees of freedom, so some leaks anyway.
    let (plain, to_mesh) = (residual_after(1), residual_after(teeth));
    assert!(
        plain > 0.004,
        "the plain fit leaves a residual of only {plain}"
    );
    assert!(
        to_mesh < plain / 2.0,
        "ending at a mesh order leaves {to_mesh}, the plain fit {plain}"
    );
    // A mesh line below every cut: a window of harmonics 1 to 14 alone is kept exactly.
    let low: Vec<f64> = (0..1000)
        .map(|i| {
            let w = 2.0 * PI * i as f64 / mesh_period;
            (1..=14).map(|m| (m as f64 * w).cos() / m as f64).sum()
        })
        .collect();
    let mut x = low.clone();
    synchronous_part_to_mesh_in_place(&mut x, period, teeth).unwrap();
    let err = x
        .iter()
        .zip(&low)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(err < 1e-6, "a band-limited mesh moved by {err}");
    // Fewer shaft orders below the cut than teeth: the plain fit.
    assert_eq!(fitted_harmonics(30.0, teeth), 13);
}

/// One second of a 19-tooth mesh at 30 Hz, with a once-per-revolution tooth defect of
/// `defect` amplitude and white noise of `noise_std`.
fn averaged_record(defect: f64, noise_std: f64, seed: u64) -> Vec<f64> {
    let (fs, shaft, teeth) = (20_000.0, 30.0, 19.0);
    let n = fs as usize;
    let mut x: Vec<f64> = (0..n)
        .map(|i| {
            let t = i as f64 / fs;
            let w = 2.0 * PI * teeth * shaft * t;
            let rev = (t * shaft).fract();
            // The tooth's ringing starts at the same angle every revolution.
            let burst = if (0.2..0.25).contains(&rev) {
                defect * (2.0 * PI * 2_500.0 * (rev - 0.2) / shaft).sin()
            } else {
                0.0
            };
            w.sin() + 0.4 * (2.0 * w + 0.3).sin() + burst
        })
        .collect();
    for (v, e) in x.iter_mut().zip(noise(n, seed)) {
        *v += noise_std * e;
    }
    x
}

#[test]
fn synchronous_averaging_keeps_the_defect_and_takes_the_noise_out_of_the_residual() {
    let config = FeatureConfig {
        synchronous_average: true,
        ..FeatureConfig::default()
    };
    let ex = config.build().unwrap();
    let names = ex.feature_names(&["y"]);
    let at = |name: &str| names.iter().position(|n| n == name).unwrap();
    let (residual, excess, fraction) = (
        at("y.ind.tsa_residual"),
        at("y.ind.tsa_excess"),
        at("y.ind.asynchronous_fraction"),
    );
    let rate = SampleRate::from_hz(FS).unwrap();
    let features = |defect: f64, noise_std: f64| {
        let mut record = vec![averaged_record(defect, noise_std, 11)];
        let noise = ex.prepare_record(&mut record, rate, Some(30.0)).unwrap();
        let window =
            gearbox_diag::features::Window::new(&[("y", &record[0][..N])], rate, 64).unwrap();
        let mut out = Vec::new();
        ex.extract_window_in_record(
            &window,
            Some(30.0),
            &noise,
            &mut Default::default(),
            &mut out,
        )
        .unwrap();
        out
    };
    // Signal power 0.58; noise std 0.24 is 10 dB SNR.
    let (clean, noisy) = (features(0.0, 0.0), features(0.0, 0.24));
    let (cracked_clean, cracked_noisy) = (features(0.3, 0.0), features(0.3, 0.24));
    assert!(
        clean[fraction] < 1e-6 && noisy[fraction] > 0.05,
        "{} {}",
        clean[fraction],
        noisy[fraction]
    );
    // The residual of the averaged record rises with the noise; the excess does not.
    assert!(
        noisy[residual] > clean[residual] + 0.02,
        "{} {}",
        noisy[residual],
        clean[residual]
    );
    assert!(
        noisy[excess] < 0.5 * noisy[residual],
        "{} {}",
        noisy[excess],
        noisy[residual]
    );
    // The defect stands out in the excess at 10 dB as it does without noise.
    assert!(
        cracked_clean[excess] > 0.05,
        "{} {} {}",
        cracked_clean[excess],
        cracked_clean[residual],
        cracked_clean[fraction]
    );
    assert!(
        (cracked_noisy[excess] - cracked_clean[excess]).abs() < 0.25 * cracked_clean[excess],
        "{} {}",
        cracked_noisy[excess],
        cracked_clean[excess]
    );
    assert!(cracked_noisy[excess] > 3.0 * noisy[excess].max(0.01));
    // Too short to average (750 samples, 1.1 revolutions): nothing is done, the record is left alone.
    let mut short = vec![averaged_record(0.3, 0.24, 11)[..750].to_vec()];
    let before = short.clone();
    assert!(ex.prepare_record(&mut short, rate, Some(30.0)).is_none());
    assert_eq!(short, before);
}
