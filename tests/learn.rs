//! Learning: folds, leakage, determinism, a tiny end-to-end training, and diagnosis errors.

use std::sync::atomic::AtomicBool;

use gearbox_diag::features::FeatureSet;
use gearbox_diag::learn::grid::StandardisedFolds;
use gearbox_diag::learn::scenario::{
    extract_dataset, plan_runs, record_request, simulate_one, simulate_runs,
};
use gearbox_diag::learn::score::predict_rows;
use gearbox_diag::learn::train::{fit_model, StageTimings};
use gearbox_diag::learn::{
    group_k_fold, train, ClassSpec, DiagnoseBody, DiagnoseError, DiagnoseReply, DiagnoseRequest,
    DiagnosisModel, LearnError, Stage, TrainingConfig, Verdict,
};
use gearbox_diag::learn::{Dataset, RunSpec};
use ndarray::Array2;

/// Healthy vs a deep crack, a handful of short runs: trains in about a second.
fn tiny_config() -> TrainingConfig {
    let mut c = TrainingConfig {
        name: "tiny".into(),
        classes: vec![ClassSpec::with_depth(0.0), ClassSpec::with_depth(3.1)],
        runs_per_class: 6,
        held_out_fraction: 0.34,
        record_s: 0.1,
        transient_s: 0.1,
        report_pairs: vec![["healthy".into(), "crack_3.1mm".into()]],
        ..TrainingConfig::default()
    };
    c.variation.snr_db = vec![];
    c.variation.record_s_cycle.clear();
    c.svm.folds = 4;
    c.svm.c_grid = vec![1.0, 10.0];
    c.svm.gamma_scale_grid = vec![1.0];
    c.selection.folds = 2;
    c.selection.candidates = 6;
    c.selection.max_features = 2;
    c.depth.extra_runs = 0;
    c.depth.enabled = false;
    c
}

fn tiny_model() -> DiagnosisModel {
    train(
        &tiny_config().check().unwrap(),
        &|_| {},
        &AtomicBool::new(false),
    )
    .expect("tiny training runs")
    .model
}

fn request(model: &DiagnosisModel, config: &TrainingConfig, run: &RunSpec) -> DiagnoseRequest {
    let record = simulate_one(config, run).unwrap();
    record_request(config, run, &record, model.input_contract())
}

#[test]
fn group_folds_never_split_a_run_and_cover_every_row_once() {
    // 7 classes x 9 runs x 5 windows, runs numbered arbitrarily.
    let mut groups = Vec::new();
    let mut classes = Vec::new();
    for run in 0..63usize {
        for _ in 0..5 {
            groups.push(run * 7919 % 1000);
            classes.push(run % 7);
        }
    }
    let folds = group_k_fold(&groups, &classes, 4, 11);
    assert_eq!(folds.len(), 4);
    let mut seen = vec![0; groups.len()];
    for f in &folds {
        for &r in &f.test {
            seen[r] += 1;
            assert!(
                !f.train.iter().any(|&t| groups[t] == groups[r]),
                "run {} is in train and test",
                groups[r]
            );
        }
        assert_eq!(f.train.len() + f.test.len(), groups.len());
        for c in 0..7 {
            assert!(
                f.test.iter().any(|&r| classes[r] == c),
                "fold lacks class {c}"
            );
        }
    }
    assert!(seen.iter().all(|&n| n == 1));
}

/// A synthetic dataset: feature 0 separates two classes, the rest is noise.
fn synthetic(runs: usize, windows: usize) -> Dataset {
    let mut x = Array2::zeros((runs * windows, 4));
    let mut specs = Vec::new();
    let (mut run, mut window) = (Vec::new(), Vec::new());
    for r in 0..runs {
        let class = r % 2;
        specs.push(RunSpec {
            id: r,
            class: Some(class),
            crack_depth_mm: if class == 0 { 0.0 } else { 3.1 },
            operating_point: Default::default(),
            crack_phase_rad: 0.0,
            snr_db: None,
            seed: r as u64,
            held_out: r % 5 == 4,
            windows_alone: false,
            speed_profile: Default::default(),
            anti_alias: Default::default(),
            filtered_noise: false,
            record_s: None,
        });
        for w in 0..windows {
            let i = r * windows + w;
            let wobble = ((i * 37 % 101) as f64 / 101.0 - 0.5) * 0.4;
            x[(i, 0)] = class as f64 * 2.0 + wobble;
            x[(i, 1)] = ((i * 13 % 17) as f64).sin();
            x[(i, 2)] = ((i * 29 % 23) as f64).cos();
            x[(i, 3)] = wobble * 3.0;
            run.push(r);
            window.push(w);
        }
    }
    Dataset {
        feature_names: [
            "pinion_y.stat.rms",
            "pinion_y.stat.kurtosis",
            "pinion_y.stat.skewness",
            "pinion_y.stat.crest_factor",
        ]
        .map(String::from)
        .to_vec(),
        feature_sets: vec![FeatureSet::Statistic; 4],
        x,
        run,
        window,
        runs: specs,
        recorded: None,
    }
}

#[test]
fn every_fold_scaler_sees_only_its_training_rows() {
    let d = synthetic(20, 3);
    let labels: Vec<usize> = (0..d.len()).map(|r| d.class(r).unwrap()).collect();
    let folds = group_k_fold(&d.run, &labels, 5, 3);
    let mut poisoned = d.x.clone();
    let reference = StandardisedFolds::new(d.x.view(), &labels, 2, folds.clone());
    for (f, fold) in reference.folds.iter().enumerate() {
        let n = fold.split.train.len() as f64;
        for c in 0..4 {
            let mean: f64 = fold.split.train.iter().map(|&r| d.x[(r, c)]).sum::<f64>() / n;
            assert!(
                (fold.scaler.mean[c] - mean).abs() < 1e-12,
                "fold {f} feature {c}"
            );
        }
        // Blowing up this fold's test rows must not move its scaler or its training rows.
        for &r in &fold.split.test {
            for c in 0..4 {
                poisoned[(r, c)] *= 1e6;
            }
        }
        let again = StandardisedFolds::new(poisoned.view(), &labels, 2, vec![fold.split.clone()]);
        assert_eq!(again.folds[0].scaler, fold.scaler);
        for &r in &fold.split.train {
            assert_eq!(again.folds[0].z.row(r), fold.z.row(r));
        }
        poisoned.assign(&d.x);
    }
}

#[test]
fn held_out_runs_do_not_leak_into_the_fitted_model() {
    let config = TrainingConfig {
        classes: vec![ClassSpec::with_depth(0.0), ClassSpec::with_depth(3.1)],
        report_pairs: vec![],
        ..tiny_config()
    };
    let clean = synthetic(20, 3);
    let mut poisoned = clean.clone();
    for r in 0..poisoned.len() {
        if poisoned.runs[poisoned.run[r]].held_out {
            poisoned.x.row_mut(r).mapv_inplace(|v| v * 1e3 + 7.0);
        }
    }
    let fit = |d: &Dataset| {
        fit_model(
            &config,
            d,
            &|_| {},
            &AtomicBool::new(false),
            std::time::Instant::now(),
            StageTimings::default(),
        )
        .unwrap()
        .model
    };
    let (a, b) = (fit(&clean), fit(&poisoned));
    assert_eq!(a.payload().scaler, b.payload().scaler);
    assert_eq!(a.payload().classifier, b.payload().classifier);
    assert_eq!(a.payload().selected_features, b.payload().selected_features);
}

#[test]
fn a_recipe_s_own_features_are_kept_as_named_and_an_unknown_one_is_refused() {
    let fit = |features: &[&str]| {
        let mut config = TrainingConfig {
            classes: vec![ClassSpec::with_depth(0.0), ClassSpec::with_depth(3.1)],
            report_pairs: vec![],
            ..tiny_config()
        };
        config.selection.features = features.iter().map(|f| f.to_string()).collect();
        fit_model(
            &config,
            &synthetic(20, 3),
            &|_| {},
            &AtomicBool::new(false),
            std::time::Instant::now(),
            StageTimings::default(),
        )
    };
    // The noise columns, which forward selection would never pick before the class's own.
    let pinned = ["pinion_y.stat.crest_factor", "pinion_y.stat.kurtosis"];
    let model = fit(&pinned).unwrap().model;
    assert_eq!(model.payload().selected_features, pinned);
    let selected = fit(&[]).unwrap().model.payload().selected_features.clone();
    assert_eq!(selected[0], "pinion_y.stat.rms");
    match fit(&["pinion_y.stat.rms", "gear_y.ind.fm0"]) {
        Err(LearnError::Config(m)) => {
            assert!(
                m.contains("selection.features") && m.contains("gear_y.ind.fm0"),
                "{m}"
            )
        }
        other => panic!(
            "an unknown feature was not refused: {:?}",
            other.map(|_| ())
        ),
    }
    let mut twice = tiny_config();
    twice.selection.features = vec!["pinion_y.stat.rms".into(), "pinion_y.stat.rms".into()];
    assert!(
        matches!(twice.check(), Err(LearnError::Config(ref m)) if m.contains("selection.features")),
        "a feature named twice was not refused"
    );
}

#[test]
fn the_same_seed_gives_the_same_dataset_bit_for_bit_on_any_thread_count() {
    let config = tiny_config();
    let runs = plan_runs(&config);
    let cancel = AtomicBool::new(false);
    let build = || {
        let records = simulate_runs(&config, &runs, &|_| {}, &cancel).unwrap();
        extract_dataset(&config, &runs, &records, &|_| {}, &cancel).unwrap()
    };
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(build);
    let many = build();
    let bits = |d: &Dataset| d.x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&one), bits(&many));
    assert_eq!(plan_runs(&config), runs);
    let mut other = config.clone();
    other.seed += 1;
    assert_ne!(plan_runs(&other), runs);
}

#[test]
fn a_record_length_cycle_gives_each_class_both_lengths_and_the_dataset_their_windows() {
    let mut config = tiny_config();
    config.variation.record_s_cycle = vec![0.1, 0.2];
    let config = config.check().unwrap();
    let runs = plan_runs(&config);
    for class in 0..2 {
        let lengths: Vec<Option<f64>> = runs
            .iter()
            .filter(|r| r.class == Some(class))
            .map(|r| r.record_s)
            .collect();
        assert_eq!(lengths, [0.1, 0.2, 0.1, 0.2, 0.1, 0.2].map(Some));
    }
    let cancel = AtomicBool::new(false);
    let records = simulate_runs(&config, &runs, &|_| {}, &cancel).unwrap();
    let samples = config.window_samples();
    for (run, record) in runs.iter().zip(&records) {
        let windows = config.windows_of(run);
        assert_eq!(windows, if run.record_s == Some(0.1) { 2 } else { 4 });
        assert_eq!(record.samples[0].len(), windows * samples, "run {}", run.id);
    }
    let data = extract_dataset(&config, &runs, &records, &|_| {}, &cancel).unwrap();
    for run in &runs {
        let rows = data.run.iter().filter(|&&r| r == run.id).count();
        assert_eq!(rows, config.windows_of(run), "run {}", run.id);
    }
    // Without the cycle every run is `record_s` long and says nothing of its own.
    assert!(plan_runs(&tiny_config())
        .iter()
        .all(|r| r.record_s.is_none()));
    let mut bad = tiny_config();
    bad.variation.record_s_cycle = vec![0.1, 0.01];
    let err = bad.check().unwrap_err().to_string();
    assert!(err.contains("record_s_cycle"), "{err}");
}

#[test]
fn a_tiny_training_run_separates_healthy_from_a_deep_crack() {
    let config = tiny_config().check().unwrap();
    let stages = std::sync::Mutex::new(Vec::new());
    let outcome = train(
        &config,
        &|p| {
            let mut s = stages.lock().unwrap();
            if s.last() != Some(&p.stage) {
                s.push(p.stage);
            }
        },
        &AtomicBool::new(false),
    )
    .unwrap();
    let stages = stages.into_inner().unwrap();
    assert_eq!(stages.first(), Some(&Stage::Simulating));
    assert_eq!(stages.last(), Some(&Stage::Done));
    let model = outcome.model;
    assert_eq!(
        model.held_out_accuracy(),
        1.0,
        "{:?}",
        model.payload().metrics
    );
    // Fresh runs from another seed, diagnosed through the service's code path.
    let mut fresh = config.clone().into_inner();
    fresh.seed = 99;
    fresh.record_s = 0.15;
    for run in plan_runs(&fresh).iter().step_by(2) {
        let response = model.diagnose(&request(&model, &fresh, run)).unwrap();
        let expected = if run.crack_depth_mm > 0.0 {
            "cracked"
        } else {
            "healthy"
        };
        assert_eq!(response.verdict, expected, "{run:?}");
        assert_eq!(response.windows.len(), 3);
        let total: f64 = response.probabilities.values().sum();
        assert!((total - 1.0).abs() < 1e-9);
    }
}

#[test]
fn diagnose_matches_the_dataset_path_and_batches_keep_order() {
    let model = tiny_model();
    let config = tiny_config();
    let runs = plan_runs(&config);
    let records = simulate_runs(&config, &runs[..2], &|_| {}, &AtomicBool::new(false)).unwrap();
    let data = extract_dataset(
        &config,
        &runs[..2],
        &records,
        &|_| {},
        &AtomicBool::new(false),
    )
    .unwrap();
    let rows: Vec<usize> = (0..data.len()).filter(|&r| data.run[r] == 0).collect();
    let offline = predict_rows(&model, &data, &rows);
    let req = request(&model, &config, &runs[0]);
    let online = model.diagnose(&req).unwrap();
    for (o, w) in offline.iter().zip(&online.windows) {
        for (name, p) in model.class_names().iter().zip(&o.probabilities) {
            assert!((w.probabilities[name] - p).abs() < 1e-12);
        }
    }
    let batch = DiagnoseBody::Batch {
        records: vec![req.clone(), request(&model, &config, &runs[1])],
    };
    match model.diagnose_body(&batch).unwrap() {
        DiagnoseReply::Batch { results } => {
            assert_eq!(results.len(), 2);
            assert_eq!(results[0].probabilities, online.probabilities);
        }
        other => panic!("{other:?}"),
    }
    // A set cancel flag stops a batch before its next record.
    let cancelled = model
        .diagnose_body_until(&batch, &AtomicBool::new(true))
        .unwrap_err();
    assert!(
        matches!(cancelled, DiagnoseError::Cancelled { done: 0 }),
        "{cancelled:?}"
    );
}

#[test]
fn diagnose_refuses_bad_records_with_what_the_model_needs() {
    let model = tiny_model();
    let config = tiny_config();
    let good = request(&model, &config, &plan_runs(&config)[0]);
    let check = |edit: &dyn Fn(&mut DiagnoseRequest), want: &str| {
        let mut r = good.clone();
        edit(&mut r);
        let e = model.diagnose(&r).unwrap_err();
        assert!(
            e.to_string().contains(want),
            "{e} does not mention `{want}`"
        );
    };
    check(&|r| r.channels[0].name = "other".into(), "is missing");
    check(&|r| r.channels[0].unit = "furlong".into(), "m/s^2");
    check(
        &|r| r.channels[0].quantity = "velocity".into(),
        "acceleration",
    );
    check(&|r| r.sample_rate_hz = Some(12_345.0), "20000 Hz");
    check(&|r| r.sample_rate_hz = Some(0.0), "cannot be used");
    check(&|r| r.sample_rate_hz = Some(1e12), "cannot be used");
    check(&|r| r.sample_rate_hz = None, "sample_rate_hz is missing");
    check(&|r| r.channels[0].samples.truncate(999), "at least 1000");
    check(&|r| r.channels[0].samples[5] = f64::NAN, "not a finite");
    check(
        &|r| {
            let mut extra = r.channels[0].clone();
            extra.name = "other".into();
            extra.samples.pop();
            r.channels.push(extra)
        },
        "equally long",
    );
    check(
        &|r| r.channels[0].samples = vec![0.0; 10_000_000],
        "at most",
    );
    check(&|r| r.channels.clear(), "no channels");
    // g is converted, a 2x rate is decimated, both with the same verdict.
    let mut in_g = good.clone();
    in_g.channels.iter_mut().for_each(|c| {
        c.unit = "g".into();
        c.samples.iter_mut().for_each(|v| *v /= 9.806_65);
    });
    assert_eq!(
        model.diagnose(&in_g).unwrap().verdict,
        model.diagnose(&good).unwrap().verdict
    );
    let e = model
        .diagnose_body(&DiagnoseBody::Batch { records: vec![] })
        .unwrap_err();
    assert!(matches!(e, DiagnoseError::BatchSize { .. }));
}

#[test]
fn cancelling_stops_training() {
    let cancel = AtomicBool::new(true);
    let e = train(&tiny_config().check().unwrap(), &|_| {}, &cancel).unwrap_err();
    assert_eq!(e, LearnError::Cancelled);
}

#[test]
fn the_diagnose_command_prints_what_the_library_answers() {
    use std::io::Write;
    let model = gearbox_diag::learn::default_model();
    let config = &model.payload().training.config;
    let mut fresh = config.clone();
    fresh.seed = 4242;
    fresh.record_s = 0.1;
    let run = &plan_runs(&fresh)[0];
    let body = DiagnoseBody::Single(request(&model, &fresh, run));
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_gearbox-diag"))
        .args(["diagnose", "--input", "-"])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(&serde_json::to_vec(&body).unwrap())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success());
    let printed: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let mut expected = serde_json::to_value(model.diagnose_body(&body).unwrap()).unwrap();
    // Timings differ between runs.
    expected["timing"] = printed["timing"].clone();
    assert_eq!(printed, expected);
    // A bad request is a one-line error and a non-zero exit.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_gearbox-diag"))
        .args(["diagnose", "--input", "/nonexistent.json"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert_eq!(String::from_utf8_lossy(&out.stderr).lines().count(), 1);
}

/// Clean healthy 1 s requests of the default model's recipe at each of `speeds`: the first
/// healthy run that `seed` plans, at constant speed.
fn clean_healthy_requests(
    model: &DiagnosisModel,
    seed: u64,
    speeds: &[f64],
) -> Vec<(f64, DiagnoseRequest)> {
    requests_at(model, seed, 0.0, None, speeds)
}

/// [`clean_healthy_requests`] for the recipe's class of `crack_depth_mm`, with white noise at
/// `snr_db` if given.
fn requests_at(
    model: &DiagnosisModel,
    seed: u64,
    crack_depth_mm: f64,
    snr_db: Option<f64>,
    speeds: &[f64],
) -> Vec<(f64, DiagnoseRequest)> {
    let mut config = model.payload().training.config.clone();
    config.seed = seed;
    config.record_s = 1.0;
    config.variation.record_s_cycle.clear();
    config.variation.snr_db.clear();
    config.variation.speed_drift = [0.0, 0.0];
    let healthy = plan_runs(&config)
        .into_iter()
        .find(|r| r.crack_depth_mm == crack_depth_mm)
        .unwrap();
    speeds
        .iter()
        .map(|&speed_hz| {
            let mut run = healthy.clone();
            run.operating_point.input_speed_hz = speed_hz;
            run.snr_db = snr_db;
            run.windows_alone = false;
            (speed_hz, request(model, &config, &run))
        })
        .collect()
}

/// `request` with a tone of `share_db` of each channel's power (about its mean) at `tone_hz`
/// added, as mains hum or another machine's line adds one.
fn with_tone(mut request: DiagnoseRequest, tone_hz: f64, share_db: f64) -> DiagnoseRequest {
    let fs = request.sample_rate_hz.unwrap();
    for channel in &mut request.channels {
        let x = &mut channel.samples;
        let mean = x.iter().sum::<f64>() / x.len() as f64;
        let power = x.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / x.len() as f64;
        let amplitude = (2.0 * power * 10f64.powf(share_db / 10.0)).sqrt();
        for (t, v) in x.iter_mut().enumerate() {
            *v += amplitude * (std::f64::consts::TAU * tone_hz * t as f64 / fs).sin();
        }
    }
    request
}

#[test]
fn mains_hum_neither_hides_a_crack_nor_makes_one_and_strong_hum_is_warned() {
    // The default model reads the noise with the residual's lines capped: a tone the average
    // removes is not taken for noise the average kept, which with the in-band level hid 1.3 mm
    // cracks at -20 dB (docs/evaluation.md, "A tone in the record"); and a strong tone is taken
    // out before the average, whose leak into it at -10 dB turned clean healthy records cracked.
    // From -15 dB the verdict carries a warning that names the tone.
    let model = gearbox_diag::learn::default_model();
    let tone_warning = |r: &DiagnoseRequest| {
        let response = model.diagnose(r).unwrap();
        let warned = response
            .warnings
            .iter()
            .find(|w| w.contains("steady tone"))
            .cloned();
        (response.verdict, warned)
    };
    // At 10 dB, where a tone at -20 dB holds a tenth of the noise's power and the in-band level
    // counted it as noise: the morning's model of December 25 missed the crack at 27 Hz.
    for (speed_hz, record) in requests_at(&model, 7_000_003, 1.3, Some(10.0), &[27.0, 31.3]) {
        let (verdict, _) = tone_warning(&record);
        assert_eq!(
            verdict,
            Verdict::Cracked,
            "1.3 mm at 10 dB, {speed_hz} Hz, no tone"
        );
        for hz in [50.0, 1234.5] {
            let (verdict, warned) = tone_warning(&with_tone(record.clone(), hz, -20.0));
            assert_eq!(
                verdict,
                Verdict::Cracked,
                "{speed_hz} Hz, a {hz} Hz tone at -20 dB"
            );
            assert_eq!(warned, None, "{hz} Hz at -20 dB");
        }
    }
    // Clean, where the leak of hum at -10 dB is all the residual holds: the model before tones
    // were taken out called these cracked (healthy 0.46 at 31.3 Hz).
    for (speed_hz, record) in clean_healthy_requests(&model, 7_000_003, &[27.0, 31.3]) {
        let (verdict, warned) = tone_warning(&record);
        assert_eq!(
            (verdict, warned),
            (Verdict::Healthy, None),
            "{speed_hz} Hz, no tone"
        );
        let (verdict, warned) = tone_warning(&with_tone(record, 50.0, -10.0));
        assert_eq!(
            verdict,
            Verdict::Healthy,
            "{speed_hz} Hz with hum at -10 dB"
        );
        let warned = warned.unwrap_or_else(|| panic!("{speed_hz} Hz: hum at -10 dB not warned"));
        assert!(warned.contains("near 50 Hz"), "{warned}");
        assert!(warned.contains("% of its power"), "{warned}");
        assert!(warned.contains("taken out"), "{warned}");
    }
}

#[test]
fn clean_healthy_windows_sent_alone_near_32_hz_read_healthy() {
    // At 31.9 Hz the 15th mesh line lies just above the plain average's cut (0.45 fs) and leaks
    // into the shaft orders below it; a single window (1.6 revolutions) keeps that leak. A
    // model trained with `tsa_peak` read above a 50 dB floor on the plain average (4d0c3cf, not
    // shipped) called every one of these windows cracked (docs/evaluation.md, section 8, **Why,
    // and the fix**).
    let model = gearbox_diag::learn::default_model();
    let n = model.input_contract().window_samples;
    for (speed_hz, record) in clean_healthy_requests(&model, 7_000_001, &[31.9, 32.0, 32.03, 32.06])
    {
        let windows = record.channels[0].samples.len() / n;
        let cracked = (0..windows)
            .filter(|w| {
                let mut one = record.clone();
                for channel in &mut one.channels {
                    channel.samples = channel.samples[w * n..(w + 1) * n].to_vec();
                }
                model.diagnose(&one).unwrap().class != "healthy"
            })
            .count();
        assert_eq!(
            cracked, 0,
            "{cracked} of {windows} clean healthy windows at {speed_hz} Hz"
        );
    }
}

#[test]
fn clean_healthy_records_just_above_the_lowest_trained_speed_read_healthy() {
    // At 25.01-25.05 Hz the 19th mesh line lies just above the plain average's cut, and its
    // leak below the cut left a clean healthy record a residual 64 dB down, peaked once per
    // revolution; read as a bare peak-to-median ratio it looked like a 1.3 mm crack: the model
    // before 2026-12-25 called the record at 25.01 Hz cracked, every window.
    let model = gearbox_diag::learn::default_model();
    let speeds = [25.01, 25.02, 25.03, 25.05, 25.22];
    for (speed_hz, record) in clean_healthy_requests(&model, 7_200_001, &speeds) {
        let response = model.diagnose(&record).unwrap();
        let wrong = response
            .windows
            .iter()
            .filter(|w| w.class != "healthy")
            .count();
        assert_eq!(
            (response.class.as_str(), wrong),
            ("healthy", 0),
            "clean healthy at {speed_hz} Hz"
        );
    }
}

#[test]
fn a_steady_tone_does_not_mislead_the_speed_read_from_the_record() {
    // Sent without its speed, a record's speed is read from its comb of mesh lines; a tone is
    // one line however strong: below the lowest mesh line (50 Hz), between them (1234.5 Hz,
    // up to half the channel's power) or halfway between two (the 3/2 comb's place).
    let model = gearbox_diag::learn::default_model();
    for (depth_mm, snr_db, want) in [
        (0.0, None, Verdict::Healthy),
        (0.0, Some(10.0), Verdict::Healthy),
        (3.1, Some(10.0), Verdict::Cracked),
    ] {
        for (speed_hz, record) in requests_at(&model, 7_000_005, depth_mm, snr_db, &[27.0, 31.3]) {
            let mesh_hz = 19.0 * speed_hz;
            for (tone_hz, share_db) in [
                (50.0, -10.0),
                (1234.5, -10.0),
                (1234.5, 0.0),
                (1.5 * mesh_hz, -10.0),
            ] {
                let mut toned = with_tone(record.clone(), tone_hz, share_db);
                toned.shaft_speed_hz = None;
                let case = format!(
                    "{depth_mm} mm, {snr_db:?} dB, {speed_hz} Hz, {tone_hz} Hz at {share_db} dB"
                );
                let response = model
                    .diagnose(&toned)
                    .unwrap_or_else(|e| panic!("{case}: refused: {e}"));
                let used = response.shaft_speed.unwrap();
                assert!(
                    (used.hz / speed_hz - 1.0).abs() < 1e-4,
                    "{case}: read at {} Hz",
                    used.hz
                );
                assert_eq!(response.verdict, want, "{case}");
            }
        }
    }
}

#[test]
fn another_machines_mesh_lines_do_not_overrule_a_given_speed_the_record_confirms() {
    // A neighbouring gearbox 8 % slower puts a comb of lines (three, each a third of the
    // channel's power) into a 10 dB record at 27 Hz. Around the given speed (+-10 %) that comb
    // outscored the record's own, so the given speed "lost" to it and the record was refused
    // as unlike the training at 24.84 Hz. The record's own lines confirm the given speed: it
    // is kept, with a warning naming the other comb. Sent without a speed, the record is
    // never given a wrong verdict.
    let model = gearbox_diag::learn::default_model();
    for (depth_mm, want) in [(0.0, Verdict::Healthy), (3.1, Verdict::Cracked)] {
        for (speed_hz, record) in requests_at(&model, 7_000_005, depth_mm, Some(10.0), &[27.0]) {
            let other_hz = 0.92 * 19.0 * speed_hz;
            let mut toned = record;
            for h in 1..=3 {
                toned = with_tone(toned, f64::from(h) * other_hz, -3.0);
            }
            let response = model.diagnose(&toned).unwrap_or_else(|e| {
                panic!("{depth_mm} mm, speed given: refused: {e}");
            });
            let used = response.shaft_speed.unwrap();
            assert_eq!(used.hz, speed_hz, "{depth_mm} mm");
            assert_eq!(response.verdict, want, "{depth_mm} mm");
            assert!(
                response
                    .warnings
                    .iter()
                    .any(|w| w.contains("strongest comb") && w.contains("24.84")),
                "{:?}",
                response.warnings
            );
            toned.shaft_speed_hz = None;
            if let Ok(unsent) = model.diagnose(&toned) {
                assert_eq!(unsent.verdict, want, "{depth_mm} mm, speed omitted");
                let read_hz = unsent.shaft_speed.unwrap().hz;
                assert!((read_hz / speed_hz - 1.0).abs() < 1e-4, "read at {read_hz}");
            }
        }
    }
}

#[test]
fn a_record_read_beyond_the_trained_speeds_by_more_than_the_margin_gets_no_verdict() {
    // Healthy records 0-5 % below the default model's 25-35 Hz were called cracked with most
    // of their windows inside the training range (docs/evaluation.md, "Outside the training").
    // 3.2 % below, given or read from the record, the record is refused; 1.2 % below it is
    // answered.
    let model = gearbox_diag::learn::default_model();
    let records = requests_at(&model, 7_000_009, 0.0, None, &[24.2, 24.7]);
    let (_, mut beyond) = records[0].clone();
    for given in [true, false] {
        if !given {
            beyond.shaft_speed_hz = None;
        }
        match model.diagnose(&beyond) {
            Err(e @ DiagnoseError::BeyondTrainedSpeeds { .. }) => {
                let text = e.to_string();
                assert!(text.contains("below the speeds"), "{text}");
                assert!(text.contains("25-35 Hz"), "{text}");
            }
            other => panic!("given {given}: {other:?}"),
        }
    }
    let (_, near) = &records[1];
    let response = model.diagnose(near).unwrap();
    assert_eq!(response.verdict, Verdict::Healthy);
}

#[test]
fn a_noisy_record_gets_a_verdict_only_when_it_reads_as_a_deeper_crack() {
    // At 5 dB the default model took healthy 1 s records for 1.3 mm cracks and 1.3 mm cracks
    // for healthy ones, each with a probability near 1, but told the deeper cracks from both
    // (docs/evaluation.md, "Too noisy to tell"). A healthy record at 5 dB is refused with the
    // record length that would average it to a firm verdict; the same run at 10 dB is not
    // noisy, and a 3.1 mm crack at 5 dB is still called cracked, with the noisy warning.
    let model = gearbox_diag::learn::default_model();
    let (_, healthy) = &requests_at(&model, 7_000_011, 0.0, Some(5.0), &[30.0])[0];
    match model.diagnose(healthy) {
        Err(
            e @ DiagnoseError::TooNoisy {
                needed_record_s: Some(needed_s),
                deeper_percent,
                revolutions,
                ..
            },
        ) => {
            let text = e.to_string();
            assert!(text.contains("from a 1.3 mm crack"), "{text}");
            assert!(!text.contains("the record is noisy:"), "{text}");
            // About 20 dB averaged over 30 revolutions: 3 dB above 22.5 dB takes 3-4 times as
            // many, which is what 4 s records at 5 dB reach.
            assert!((2.0..6.0).contains(&needed_s), "{needed_s} s: {text}");
            assert!((revolutions - 30.0).abs() < 1.0, "{revolutions}");
            assert!(deeper_percent < 50.0, "{deeper_percent}");
        }
        other => panic!("{other:?}"),
    }
    let (_, quieter) = &requests_at(&model, 7_000_011, 0.0, Some(10.0), &[30.0])[0];
    let response = model.diagnose(quieter).unwrap();
    assert_eq!(response.verdict, Verdict::Healthy);
    let (_, cracked) = &requests_at(&model, 7_000_011, 3.1, Some(5.0), &[30.0])[0];
    let response = model.diagnose(cracked).unwrap();
    assert_eq!(
        response.verdict,
        Verdict::Cracked,
        "{:?}",
        response.warnings
    );
    assert!(
        response
            .warnings
            .iter()
            .any(|w| w.starts_with("the record is noisy:")),
        "{:?}",
        response.warnings
    );
}
