//! Learning benchmarks: features and prediction of one 0.05 s window through the default model,
//! a whole `diagnose` call, and a small training run split by stage.
//!
//! Run with `cargo bench --bench learn`. Targets (issue 3): prediction <= 100 us per window;
//! features <= 50 us per window and channel. The full default training run is timed by
//! `gearbox-diag train --config models/default.toml` itself (stage timings in its report).

use std::hint::black_box;
use std::sync::atomic::AtomicBool;

use criterion::{criterion_group, criterion_main, Criterion};
use gearbox_diag::features::{ExtractScratch, SampleRate, Window};
use gearbox_diag::learn::{
    default_model, train, ChannelRecord, ClassSpec, DiagnoseRequest, DiagnosisModel, TrainingConfig,
};

/// One window per contract channel: mesh harmonics at 30 Hz, a burst, a little noise.
fn window(model: &DiagnosisModel) -> Vec<Vec<f64>> {
    let contract = model.input_contract();
    let rate = contract.sample_rate_hz.unwrap_or(20_000.0);
    (0..contract.channels.len())
        .map(|c| {
            (0..contract.window_samples)
                .map(|i| {
                    let t = i as f64 / rate;
                    let burst = if (300..330).contains(&i) { 2.0 } else { 0.0 };
                    (c as f64 + 1.0) * (std::f64::consts::TAU * 570.0 * t).sin()
                        + burst * (std::f64::consts::TAU * 3000.0 * t).sin()
                        + 0.1 * ((i * 7919 % 1000) as f64 / 1000.0 - 0.5)
                })
                .collect()
        })
        .collect()
}

fn per_window(c: &mut Criterion) {
    let model = default_model();
    let contract = model.input_contract().clone();
    let signals = window(&model);
    let names: Vec<String> = contract.channels.iter().map(|c| c.name.clone()).collect();
    let slices: Vec<(&str, &[f64])> = names
        .iter()
        .zip(&signals)
        .map(|(n, s)| (n.as_str(), s.as_slice()))
        .collect();
    let rate = SampleRate::from_option(contract.sample_rate_hz).unwrap();
    let win = Window::new(&slices, rate, 1).unwrap();
    let mut scratch = ExtractScratch::default();
    let mut all = Vec::new();
    let mut group = c.benchmark_group(format!(
        "default_model_one_window_{}_channels",
        contract.channels.len()
    ));
    group.bench_function("features", |b| {
        b.iter(|| model.selected_features(black_box(&win), Some(30.0), &mut scratch, &mut all))
    });
    let x = model.selected_features(&win, Some(30.0), &mut scratch, &mut all);
    group.bench_function("predict", |b| {
        b.iter(|| model.predict_features(black_box(&x)))
    });
    let request = DiagnoseRequest {
        sample_rate_hz: contract.sample_rate_hz,
        shaft_speed_hz: Some(30.0),
        channels: contract
            .channels
            .iter()
            .zip(&signals)
            .map(|(c, s)| ChannelRecord {
                name: c.name.clone(),
                quantity: "acceleration".into(),
                unit: c.unit.clone(),
                samples: s.clone(),
            })
            .collect(),
    };
    group.bench_function("diagnose_request", |b| {
        b.iter(|| model.diagnose(black_box(&request)).unwrap())
    });
    group.finish();
}

fn small_training(c: &mut Criterion) {
    let mut config = TrainingConfig {
        classes: [0.0, 1.3, 3.1].map(ClassSpec::with_depth).to_vec(),
        runs_per_class: 12,
        record_s: 0.2,
        ..TrainingConfig::default()
    };
    config.svm.folds = 5;
    config.selection.folds = 3;
    config.selection.candidates = 10;
    config.selection.max_features = 4;
    config.depth.extra_runs = 6;
    let cancel = AtomicBool::new(false);
    let config = config.check().unwrap();
    let outcome = train(&config, &|_| {}, &cancel).unwrap();
    let t = outcome.report.timings;
    eprintln!(
        "small training run: simulating {:.2} s, features {:.2} s, grid search {:.2} s, \
         selection {:.2} s, evaluating {:.2} s, total {:.2} s",
        t.simulating_s, t.features_s, t.grid_search_s, t.selection_s, t.evaluating_s, t.total_s
    );
    let mut group = c.benchmark_group("training");
    group.sample_size(10);
    group.bench_function("3_classes_12_runs_each", |b| {
        b.iter(|| train(black_box(&config), &|_| {}, &cancel).unwrap())
    });
    group.finish();
}

criterion_group!(benches, per_window, small_training);
criterion_main!(benches);
