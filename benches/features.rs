//! Feature-layer benchmarks: one 0.05 s window (1000 samples at 20 kHz) of one channel.
//!
//! Run with `cargo bench --bench features`. Target: PST features <= 50 us per channel-window.

use std::f64::consts::PI;
use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use gearbox_diag::features::extractor::ExtractScratch;
use gearbox_diag::features::indicators::{GearIndicatorEngine, IndicatorConfig, IndicatorScratch};
use gearbox_diag::features::kde::{
    kde_binned, kde_exact, silverman_bandwidth, KdeGrid, KdeScratch,
};
use gearbox_diag::features::legendre::LegendreProjection;
use gearbox_diag::features::phase_space::PhaseSpaceMethod;
use gearbox_diag::features::speed::{estimate_shaft_speed, mesh_comb_speed, SpeedPrior};
use gearbox_diag::features::statistics::Moments;
use gearbox_diag::features::{
    FeatureConfig, FeatureSet, FeatureSets, SampleRate, SynchronousMethod,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

const FS: f64 = 20_000.0;
const N: usize = 1000;
const SHAFT_HZ: f64 = 20.0;

/// A 19-tooth pinion at 20 Hz: mesh harmonics, a sideband, noise and one impulse per revolution.
fn window() -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mesh = 19.0 * SHAFT_HZ;
    (0..N)
        .map(|i| {
            let t = i as f64 / FS;
            let noise: f64 = StandardNormal.sample(&mut rng);
            let burst = if (300..340).contains(&i) {
                let s = (i - 300) as f64 / FS;
                5.0 * (-3000.0 * s).exp() * (2.0 * PI * 3000.0 * s).sin()
            } else {
                0.0
            };
            4.0 * (2.0 * PI * mesh * t).sin()
                + 1.5 * (2.0 * PI * 2.0 * mesh * t + 1.0).sin()
                + 0.3 * (2.0 * PI * (mesh + SHAFT_HZ) * t).sin()
                + 0.3 * noise
                + burst
        })
        .collect()
}

fn kde(c: &mut Criterion) {
    let x = window();
    let m = Moments::of(&x);
    let h = silverman_bandwidth(m.sample_std_dev(), m.n);
    let grid = KdeGrid::for_sample(&m, h, 0.0, 64);
    let mut out = vec![0.0; 64];
    let mut scratch = KdeScratch::default();
    let mut group = c.benchmark_group("kde_1000_samples_64_nodes");
    group.bench_function("binned", |b| {
        b.iter(|| kde_binned(black_box(&x), h, &grid, &mut out, &mut scratch))
    });
    group.bench_function("exact", |b| {
        b.iter(|| kde_exact(black_box(&x), h, &grid, &mut out))
    });
    group.finish();
}

fn legendre(c: &mut Criterion) {
    let fit = LegendreProjection::new(8, 64).unwrap();
    let values: Vec<f64> = (0..64).map(|i| (i as f64 * 0.1).sin()).collect();
    let mut coeffs = vec![0.0; 9];
    c.bench_function("legendre_fit_degree8_64_nodes", |b| {
        b.iter(|| fit.fit_into(black_box(&values), &mut coeffs))
    });
}

fn phase_space(c: &mut Criterion) {
    let x = window();
    let method = PhaseSpaceMethod::default();
    let mut coords = Vec::new();
    c.bench_function("phase_space_kinematic_1000", |b| {
        b.iter(|| method.embed_into(black_box(&x), 1.0 / FS, &mut coords))
    });
}

fn indicators(c: &mut Criterion) {
    let x = window();
    let engine = GearIndicatorEngine::new(IndicatorConfig::default());
    let rate = SampleRate::from_hz(FS).unwrap();
    let mut scratch = IndicatorScratch::default();
    c.bench_function("gear_indicators_1000", |b| {
        b.iter(|| {
            engine
                .compute_with(black_box(&x), rate, Some(SHAFT_HZ), &mut scratch)
                .unwrap()
        })
    });
}

fn extraction(c: &mut Criterion) {
    let x = window();
    let channels: [(&str, &[f64]); 1] = [("pinion_y", &x)];
    let pst_only = FeatureConfig {
        sets: FeatureSets::only(FeatureSet::Pst),
        ..FeatureConfig::default()
    }
    .build()
    .unwrap();
    let full = FeatureConfig::default().build().unwrap();
    let mut scratch = ExtractScratch::default();
    let mut out = Vec::new();
    let mut group = c.benchmark_group("channel_window_1000");
    group.bench_function("pst_features", |b| {
        b.iter(|| {
            pst_only
                .extract_with(black_box(&channels), Some(FS), None, &mut scratch, &mut out)
                .unwrap()
        })
    });
    group.bench_function("pst_features_allocating", |b| {
        b.iter(|| {
            pst_only
                .extract(black_box(&channels), Some(FS), None)
                .unwrap()
        })
    });
    group.bench_function("full_extraction", |b| {
        b.iter(|| {
            full.extract_with(
                black_box(&channels),
                Some(FS),
                Some(SHAFT_HZ),
                &mut scratch,
                &mut out,
            )
            .unwrap()
        })
    });
    group.bench_function("full_extraction_allocating", |b| {
        b.iter(|| {
            full.extract(black_box(&channels), Some(FS), Some(SHAFT_HZ))
                .unwrap()
        })
    });
    group.finish();
}

/// The record-level step of the default model: one channel of a 1 s record (20,000 samples at
/// 30 Hz) refined in speed and averaged over its 30 revolutions (K = 300 shaft harmonics).
fn synchronous_average(c: &mut Criterion) {
    let shaft = 30.0;
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let record: Vec<f64> = (0..20_000)
        .map(|i| {
            let w = 2.0 * PI * 19.0 * shaft * i as f64 / FS;
            let noise: f64 = StandardNormal.sample(&mut rng);
            w.sin() + 0.4 * (3.0 * w).sin() + 0.3 * noise
        })
        .collect();
    let ex = FeatureConfig {
        synchronous_average: true,
        ..FeatureConfig::default()
    }
    .build()
    .unwrap();
    let rate = SampleRate::from_hz(FS).unwrap();
    c.bench_function("synchronous_average_1s_record_channel", |b| {
        b.iter(|| {
            let mut channels = vec![record.clone()];
            ex.prepare_record(black_box(&mut channels), rate, Some(shaft))
                .unwrap()
        })
    });
}

/// The speed search of a 1 s record of two channels with no speed given (the default model's
/// range, 20 to 42 Hz): the mesh comb alone (what diagnosis runs before the synchronous average,
/// which refines per channel) and the comb refined.
fn speed_estimate(c: &mut Criterion) {
    let shaft = 30.0;
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut channel = || -> Vec<f64> {
        (0..20_000)
            .map(|i| {
                let w = 2.0 * PI * 19.0 * shaft * i as f64 / FS;
                let noise: f64 = StandardNormal.sample(&mut rng);
                w.sin() + 0.4 * (2.0 * w).sin() + 0.3 * (3.0 * w).sin() + 0.3 * noise
            })
            .collect()
    };
    let (a, b) = (channel(), channel());
    let prior = SpeedPrior::from_trained([25.0, 35.0]).unwrap();
    let mut group = c.benchmark_group("speed_estimate_1s_record_two_channels");
    group.bench_function("comb", |bench| {
        bench.iter(|| mesh_comb_speed(black_box(&[&a, &b]), FS, 19, prior).unwrap())
    });
    group.bench_function("comb_refined", |bench| {
        bench.iter(|| estimate_shaft_speed(black_box(&[&a, &b]), FS, 19, prior).unwrap())
    });
    group.finish();
}

/// The record-level step on a 1 s record of two channels at 20 kHz whose 30 Hz speed drifts by
/// +-2 % (period 0.5 s): the plain harmonic fit against order tracking in front of it.
fn order_tracking(c: &mut Criterion) {
    let shaft = 30.0;
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let channel = |rng: &mut ChaCha8Rng, gain: f64| -> Vec<f64> {
        (0..20_000)
            .map(|i| {
                let t = i as f64 / FS;
                let k = 2.0 * PI / 0.5;
                let phase = shaft * (t + 0.02 / k * (1.0 - (k * t).cos()));
                let w = 2.0 * PI * 19.0 * phase;
                let noise: f64 = StandardNormal.sample(rng);
                gain * (w.sin() + 0.4 * (3.0 * w).sin()) + 0.3 * noise
            })
            .collect()
    };
    let record = vec![channel(&mut rng, 1.0), channel(&mut rng, 0.6)];
    let rate = SampleRate::from_hz(FS).unwrap();
    let mut group = c.benchmark_group("record_1s_2_channels_drifting");
    for (name, method) in [
        ("harmonic_fit", SynchronousMethod::HarmonicFit),
        ("order_tracking", SynchronousMethod::OrderTracking),
    ] {
        let ex = FeatureConfig {
            synchronous_average: true,
            synchronous_method: method,
            ..FeatureConfig::default()
        }
        .build()
        .unwrap();
        group.bench_function(name, |b| {
            b.iter(|| {
                let mut channels = record.clone();
                ex.prepare_record(black_box(&mut channels), rate, Some(shaft))
                    .unwrap()
            })
        });
    }
    group.finish();
}

criterion_group!(
    benches,
    speed_estimate,
    kde,
    legendre,
    phase_space,
    indicators,
    extraction,
    synchronous_average,
    order_tracking
);
criterion_main!(benches);
