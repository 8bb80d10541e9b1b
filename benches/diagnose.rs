//! Server time of `POST /diagnose`, bytes in to JSON out, and its stages, for the default model.
//!
//! Run with `cargo bench --bench diagnose`. Two requests: a 1 s record and a single 0.05 s
//! window, both of two channels at 20 kHz, simulated at 30 Hz with a 3.1 mm crack at 20 dB
//! and written as `POST /simulate` writes them. `diagnose_request/*` is the handler's worker-
//! thread work ([`diagnose_bytes`]) plus the reply's serialisation; the stage benches split it:
//! `parse` (JSON to a request), `prepare` (the contract's checks and conversion), `speed` (the
//! speed search and the drift check over the record's parts), `average` (speed refinement and
//! the synchronous fit of every channel, from the search's spectra), `window_features` (every
//! window's features), `predict` (every window through the SVMs) and `serialise` (the reply to
//! JSON). Targets (issue 14): <= 3 ms for the 1 s record, <= 0.3 ms for the window.
//! `record_1s_7_digits` is the 1 s record with its samples written to 7 significant digits, as a
//! DAQ's 24-bit or float32 samples are (the JSON parse of 17-digit numbers is the slow case);
//! `record_1s_base64` the same doubles as base64 of their little-endian bytes;
//! `record_1s_drift_2pct` a 1 s record whose speed fluctuates +-2 % (order-tracked);
//! `record_1s_25.6kHz` the 1 s record from a DAQ at 25.6 kHz, resampled in `prepare`;
//! `record_1s_8_speeds` and `window_0.05s_8_speeds` eight such requests at 28.1-31.39 Hz in
//! turn, so that nothing made for one record's speed serves the next (as in service: the others
//! repeat one request), none a whole number of revolutions long (30 Hz over 1 s is: its
//! synchronous fit is then solved at once).

use std::hint::black_box;
use std::sync::atomic::AtomicBool;

use criterion::{criterion_group, criterion_main, Criterion};
use gearbox_diag::dynamics::SpeedProfile;
use gearbox_diag::features::{ExtractScratch, SampleRate, Window};
use gearbox_diag::learn::diagnosis::samples;
use gearbox_diag::learn::scenario::{plan_runs, record_request, simulate_one};
use gearbox_diag::learn::{default_model, DiagnoseBody, DiagnosisModel, TrainingConfig};
use gearbox_diag::service::body;
use gearbox_diag::service::diagnose::diagnose_bytes;

/// A `POST /diagnose` body of `duration_s` from the default recipe's simulator settings, its
/// speed fluctuating by `drift` (relative amplitude, one period over the record) about 30 Hz.
fn body_of(model: &DiagnosisModel, duration_s: f64, drift: f64) -> Vec<u8> {
    body_at(model, duration_s, drift, 30.0)
}

/// [`body_of`] about `speed_hz`.
fn body_at(model: &DiagnosisModel, duration_s: f64, drift: f64, speed_hz: f64) -> Vec<u8> {
    body_sampled_at(model, duration_s, drift, speed_hz, None)
}

/// [`body_at`] taken by a DAQ at `sample_rate_hz` (`None`: the model's rate).
fn body_sampled_at(
    model: &DiagnosisModel,
    duration_s: f64,
    drift: f64,
    speed_hz: f64,
    sample_rate_hz: Option<f64>,
) -> Vec<u8> {
    let mut config = TrainingConfig::from_toml(include_str!("../models/default.toml")).unwrap();
    config.record_s = duration_s;
    config.sample_rate_hz = sample_rate_hz.unwrap_or(config.sample_rate_hz);
    // One length of record, this one (the recipe's cycle is of training runs).
    config.variation.record_s_cycle.clear();
    config.runs_per_class = 4;
    config.svm.folds = 2;
    config.selection.folds = 2;
    let config = config.check().unwrap();
    let mut run = plan_runs(&config)
        .into_iter()
        .find(|r| r.crack_depth_mm == 3.1)
        .unwrap();
    run.operating_point.input_speed_hz = speed_hz;
    run.snr_db = Some(20.0);
    if drift > 0.0 {
        run.speed_profile = SpeedProfile::Sinusoidal {
            relative_amplitude: drift,
            period_s: duration_s,
            phase_rad: 0.0,
        };
    }
    let record = simulate_one(&config, &run).unwrap();
    let request = record_request(&config, &run, &record, model.input_contract());
    serde_json::to_vec(&request).unwrap()
}

fn request_stages(c: &mut Criterion, model: &DiagnosisModel, name: &str, bytes: &[u8]) {
    let cancel = AtomicBool::new(false);
    let mut group = c.benchmark_group(format!("diagnose_request/{name}"));
    group.bench_function("bytes_to_json", |b| {
        b.iter(|| {
            let reply = diagnose_bytes(model, black_box(bytes), &cancel).unwrap();
            serde_json::to_vec(&reply).unwrap()
        })
    });
    group.bench_function("parse", |b| {
        b.iter(|| body::from_slice::<DiagnoseBody>(black_box(bytes)).unwrap())
    });
    let DiagnoseBody::Single(request) = body::from_slice::<DiagnoseBody>(bytes).unwrap() else {
        unreachable!("one record")
    };
    let contract = model.input_contract();
    let teeth = model.payload().feature_config.pinion_teeth;
    group.bench_function("prepare", |b| {
        b.iter(|| contract.prepare(black_box(&request), teeth).unwrap())
    });
    let prepared = contract.prepare(&request, teeth).unwrap();
    group.bench_function("speed", |b| {
        b.iter(|| {
            let mut record = prepared.clone();
            model.choose_shaft_speed(black_box(&mut record)).unwrap()
        })
    });
    let mut chosen = prepared.clone();
    model.choose_shaft_speed(&mut chosen).unwrap();
    let rate = SampleRate::from_option(contract.sample_rate_hz).unwrap();
    group.bench_function("average", |b| {
        b.iter(|| {
            let mut record = chosen.clone();
            model.prepare_record(black_box(&mut record), rate)
        })
    });
    let mut record = chosen.clone();
    let noise = model.prepare_record(&mut record, rate);
    let names: Vec<String> = contract.channels.iter().map(|c| c.name.clone()).collect();
    let n = contract.window_samples;
    let (mut scratch, mut all) = (ExtractScratch::default(), Vec::new());
    let mut features = |record: &gearbox_diag::learn::diagnosis::contract::PreparedRecord| {
        (0..record.windows)
            .map(|w| {
                let slices: Vec<(&str, &[f64])> = names
                    .iter()
                    .zip(&record.channels)
                    .map(|(name, s)| (name.as_str(), &s[w * n..(w + 1) * n]))
                    .collect();
                let window = Window::new(&slices, rate, 1).unwrap();
                model.selected_features_in_record(
                    &window,
                    record.shaft_speed_hz,
                    &noise,
                    &mut scratch,
                    &mut all,
                )
            })
            .collect::<Vec<_>>()
    };
    let selected = features(&record);
    group.bench_function("window_features", |b| {
        b.iter(|| features(black_box(&record)))
    });
    group.bench_function("predict", |b| {
        b.iter(|| {
            selected
                .iter()
                .map(|f| model.predict_features(black_box(f)))
                .collect::<Vec<_>>()
        })
    });
    let reply = diagnose_bytes(model, bytes, &cancel).unwrap();
    group.bench_function("serialise", |b| {
        b.iter(|| serde_json::to_vec(black_box(&reply)).unwrap())
    });
    group.finish();
}

fn diagnose_request(c: &mut Criterion) {
    // The server's allocator settings: without them every request faults its buffers in.
    gearbox_diag::service::admission::tune_allocator();
    let model = default_model();
    let record = body_of(&model, 1.0, 0.0);
    let window = body_of(&model, 0.05, 0.0);
    request_stages(c, &model, "record_1s", &record);
    request_stages(c, &model, "window_0.05s", &window);
    // The same record as a DAQ of 24-bit or float32 samples writes it: 7 significant digits,
    // not the 17 of a shortest round trip, which take serde_json's slow exact path.
    whole_and_parse(c, &model, "record_1s_7_digits", &seven_digits(&record));
    // The same doubles as base64 of their little-endian bytes: no number to parse.
    whole_and_parse(c, &model, "record_1s_base64", &base64_samples(&record));
    // The 1 s record with its speed drifting +-2 %: the drift check finds it and every channel
    // is order-tracked (resampled at uniform shaft angle) before the average.
    let drifting = body_of(&model, 1.0, 0.02);
    let reply = diagnose_bytes(&model, &drifting, &AtomicBool::new(false)).unwrap();
    let reply = serde_json::to_value(&reply).unwrap();
    assert!(
        reply["shaft_speed"]["drift"].is_object(),
        "the drifting record was not order-tracked: {}",
        reply["shaft_speed"]
    );
    whole_and_parse(c, &model, "record_1s_drift_2pct", &drifting);
    // The 1 s record from a DAQ at 25.6 kHz: `prepare` resamples it by 25/32.
    let daq = body_sampled_at(&model, 1.0, 0.0, 30.0, Some(25_600.0));
    request_stages(c, &model, "record_1s_25.6kHz", &daq);
    // A plant's records each at a speed of their own: the fit's plan (made per refined speed
    // and record length, and kept for the record's next channel) is made afresh each time, as
    // in service, where `record_1s` above reuses the last one. Speeds that hold no whole
    // number of revolutions in a second: at 30 Hz the fit's normal equations are diagonal.
    let speed = |k: u32| 28.1 + 0.47 * f64::from(k);
    for (name, duration_s) in [("record_1s_8_speeds", 1.0), ("window_0.05s_8_speeds", 0.05)] {
        let bodies: Vec<Vec<u8>> = (0..8)
            .map(|k| body_at(&model, duration_s, 0.0, speed(k)))
            .collect();
        in_turn(c, &model, name, &bodies);
    }
}

/// The whole request for `bodies` in turn, one a call.
fn in_turn(c: &mut Criterion, model: &DiagnosisModel, name: &str, bodies: &[Vec<u8>]) {
    let cancel = AtomicBool::new(false);
    let mut group = c.benchmark_group(format!("diagnose_request/{name}"));
    let mut next = 0;
    group.bench_function("bytes_to_json", |b| {
        b.iter(|| {
            next = (next + 1) % bodies.len();
            let reply = diagnose_bytes(model, black_box(&bodies[next]), &cancel).unwrap();
            serde_json::to_vec(&reply).unwrap()
        })
    });
    group.finish();
}

/// The whole request and its parse alone, for a body that differs from `record_1s` only in how
/// its samples are written.
fn whole_and_parse(c: &mut Criterion, model: &DiagnosisModel, name: &str, bytes: &[u8]) {
    let cancel = AtomicBool::new(false);
    let mut group = c.benchmark_group(format!("diagnose_request/{name}"));
    group.bench_function("bytes_to_json", |b| {
        b.iter(|| {
            let reply = diagnose_bytes(model, black_box(bytes), &cancel).unwrap();
            serde_json::to_vec(&reply).unwrap()
        })
    });
    group.bench_function("parse", |b| {
        b.iter(|| body::from_slice::<DiagnoseBody>(black_box(bytes)).unwrap())
    });
    group.finish();
}

/// `body` with every channel's samples as base64 of little-endian doubles.
fn base64_samples(body: &[u8]) -> Vec<u8> {
    let mut value: serde_json::Value = serde_json::from_slice(body).unwrap();
    for channel in value["channels"].as_array_mut().unwrap() {
        let samples: Vec<f64> = serde_json::from_value(channel["samples"].take()).unwrap();
        channel["samples"] = serde_json::Value::String(samples::to_base64(&samples));
    }
    serde_json::to_vec(&value).unwrap()
}

/// `body` with every sample rounded to 7 significant digits.
fn seven_digits(body: &[u8]) -> Vec<u8> {
    let DiagnoseBody::Single(mut request) = body::from_slice::<DiagnoseBody>(body).unwrap() else {
        unreachable!("one record")
    };
    for channel in &mut request.channels {
        for v in &mut channel.samples {
            *v = format!("{v:.6e}").parse().unwrap();
        }
    }
    serde_json::to_vec(&request).unwrap()
}

criterion_group!(benches, diagnose_request);
criterion_main!(benches);
