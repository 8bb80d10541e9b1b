//! Measured recordings: the shipped SpectraQuest manifest reads completely, malformed files are
//! refused with errors naming file and line (also through training), and a small model trained on
//! two loads classifies a third, with no sample rate.

use std::path::Path;
use std::sync::atomic::AtomicBool;

use gearbox_diag::learn::{
    train, train_on_manifest, ChannelRecord, DiagnoseError, DiagnoseRequest, DiagnosisModel,
    LearnError, RecordingsSource, TrainingConfig, Verdict,
};
use gearbox_diag::model_io::ModelFileIo;
use gearbox_diag::recordings::{Manifest, Recording, RecordingError};

#[test]
fn spectraquest_manifest_reads_every_recording() {
    let manifest = Manifest::load(Path::new("data/spectraquest.toml")).unwrap();
    let recordings = manifest.read_all().unwrap();
    assert_eq!(recordings.len(), 16);
    let healthy = recordings.iter().filter(|r| r.label == "healthy").count();
    assert_eq!(healthy, 8);
    for r in &recordings {
        assert_eq!(r.channel_names, ["a1", "a2", "a3", "a4"]);
        assert!(r.channels.iter().all(|c| c.len() == 65_536));
        assert!(r.entry.sample_rate_hz.is_none());
        assert!(r.entry.group.as_deref().unwrap().starts_with("load_"));
    }
}

#[test]
fn malformed_files_name_file_and_line() {
    let dir = std::env::temp_dir().join(format!("gearbox-diag-rec-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let write = |name: &str, text: &str| {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    let ragged = write("ragged.csv", "a1,a2\n1,2\n3,4,5\n");
    let err = Recording::from_file(&ragged).unwrap_err();
    assert!(matches!(err, RecordingError::Ragged { line: 3, .. }));
    assert!(err.to_string().contains("ragged.csv:3"), "{err}");
    let text = write("text.csv", "a1,a2\n1,2\n3,x\n");
    assert!(Recording::from_file(&text)
        .unwrap_err()
        .to_string()
        .contains("text.csv:3"));
    let empty = write("empty.csv", "");
    assert!(matches!(
        Recording::from_file(&empty),
        Err(RecordingError::Empty { .. })
    ));
    let manifest = write(
        "m.toml",
        "[[recordings]]\nfile = \"ragged.csv\"\nlabel = \"healthy\"\n\n[[recordings]]\nfile = \"text.csv\"\n",
    );
    let err = Manifest::load(&manifest).unwrap_err();
    assert!(
        err.to_string()
            .contains("recording 2 (text.csv) has no label"),
        "{err}"
    );
    let missing = Recording::from_file(&dir.join("nope.csv")).unwrap_err();
    assert!(matches!(missing, RecordingError::Io { .. }));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A manifest of `good.csv` as healthy and `bad` as a broken tooth, at `path`.
fn write_pair_manifest(path: &Path, bad: &str) {
    std::fs::write(
        path,
        format!(
            "[[recordings]]\nfile = \"good.csv\"\nlabel = \"healthy\"\n\n\
             [[recordings]]\nfile = \"{bad}\"\nlabel = \"broken_tooth\"\n"
        ),
    )
    .unwrap();
}

/// A small configuration for training on a few recordings: short grids, few windows per fit.
fn small_config() -> TrainingConfig {
    let toml = r#"
        name = "spectraquest-test"
        [recordings]
        manifest = "data/spectraquest.toml"
        window_samples = 2048
        channels = ["a1", "a2", "a3", "a4"]
        # Every feature set, without the synchronous average (no sample rate to average by).
        [features]
        sets = { pst = true, statistics = true, indicators = true }
        synchronous_average = false
        [svm]
        folds = 2
        c_grid = [1.0, 10.0]
        gamma_scale_grid = [1.0]
        windows_per_run = 8
        [selection]
        folds = 2
        max_features = 3
        candidates = 8
        patience = 1
    "#;
    TrainingConfig::from_toml(toml).unwrap()
}

/// The SpectraQuest manifest restricted to the given load groups.
fn manifest_of(groups: &[&str]) -> Manifest {
    let mut m = Manifest::load(Path::new("data/spectraquest.toml")).unwrap();
    m.recordings
        .retain(|e| groups.contains(&e.group.as_deref().unwrap_or("")));
    m
}

/// A diagnose request holding one whole recording, without a sample rate.
fn request_of(file: &str) -> DiagnoseRequest {
    let manifest = Manifest::load(Path::new("data/spectraquest.toml")).unwrap();
    let rec = Recording::from_file(&manifest.base_dir.join(file)).unwrap();
    DiagnoseRequest {
        sample_rate_hz: None,
        shaft_speed_hz: None,
        channels: rec
            .channel_names
            .iter()
            .zip(&rec.channels)
            .map(|(name, samples)| ChannelRecord {
                name: name.clone(),
                quantity: "acceleration".into(),
                unit: "raw".into(),
                samples: samples.clone(),
            })
            .collect(),
    }
}

#[test]
fn a_model_trained_on_two_loads_classifies_an_unseen_load_without_a_sample_rate() {
    let cancel = AtomicBool::new(false);
    let manifest = manifest_of(&["load_0", "load_90"]);
    let outcome = train_on_manifest(&small_config(), &manifest, &|_| {}, &cancel).unwrap();
    let model = outcome.model;
    assert_eq!(model.class_names(), ["healthy", "broken_tooth"]);
    assert_eq!(model.payload().classes[1].crack_depth_mm, None);
    let contract = model.input_contract();
    assert_eq!(contract.sample_rate_hz, None);
    assert_eq!(contract.window_samples, 2048);
    assert!(!contract.requires_shaft_speed);
    assert!(contract.channels.iter().all(|c| c.unit == "raw"));
    // The model file round-trips (fingerprint with an unknown rate included).
    let reloaded = DiagnosisModel::from_bytes(&model.to_bytes()).unwrap();
    for (file, verdict, class) in [
        ("h30hz50.csv", "healthy", "healthy"),
        ("b30hz50.csv", "cracked", "broken_tooth"),
    ] {
        let path = format!("../../shared/data/real/spectraquest_gearbox/{file}");
        let mut request = request_of(&path);
        request
            .channels
            .iter_mut()
            .for_each(|c| c.samples.truncate(16 * 2048));
        let r = reloaded.diagnose(&request).unwrap();
        assert_eq!(
            (r.verdict.as_str(), r.class.as_str()),
            (verdict, class),
            "{file}"
        );
        let right = r.windows.iter().filter(|w| w.class == class).count();
        assert!(
            right * 10 >= r.windows.len() * 9,
            "{file}: {right} of {}",
            r.windows.len()
        );
        assert_eq!(r.crack_depth_mm, 0.0);
        // With a sample rate the model still answers, and says the rate was ignored.
        request.sample_rate_hz = Some(12_800.0);
        let with_rate = reloaded.diagnose(&request).unwrap();
        assert_eq!(with_rate.probabilities, r.probabilities);
        assert!(with_rate.warnings.iter().any(|w| w.contains("ignored")));
    }
    // Another unit than the one trained on is refused (no factor from `raw` is known).
    let mut request = request_of("../../shared/data/real/spectraquest_gearbox/h30hz50.csv");
    request.channels[0].unit = "m/s^2".into();
    assert!(matches!(
        reloaded.diagnose(&request),
        Err(DiagnoseError::WrongUnit { .. })
    ));
}

#[test]
fn bad_recordings_fail_training_with_file_and_line() {
    let dir = std::env::temp_dir().join(format!("gearbox-diag-rec-train-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let good: String = std::iter::once("a1,a2\n".to_owned())
        .chain((0..300).map(|i| format!("{},{}\n", (i as f64 * 0.3).sin(), i % 7)))
        .collect();
    std::fs::write(dir.join("good.csv"), &good).unwrap();
    std::fs::write(dir.join("ragged.csv"), "a1,a2\n1,2\n3,4,5\n").unwrap();
    std::fs::write(dir.join("text.csv"), "a1,a2\n1,2\n3,four\n").unwrap();
    std::fs::write(dir.join("empty.csv"), "").unwrap();
    let cancel = AtomicBool::new(false);
    let mut config = small_config();
    let train_with = |config: &mut TrainingConfig, bad: &str| {
        let manifest = dir.join("m.toml");
        write_pair_manifest(&manifest, bad);
        config.recordings.as_mut().unwrap().manifest = manifest;
        config.recordings.as_mut().unwrap().channels.clear();
        config.recordings.as_mut().unwrap().window_samples = 64;
        train(&config.clone().check().unwrap(), &|_| {}, &cancel).unwrap_err()
    };
    let err = train_with(&mut config, "ragged.csv");
    assert!(matches!(
        err,
        LearnError::Recording(RecordingError::Ragged { line: 3, .. })
    ));
    assert!(
        err.to_string()
            .ends_with("ragged.csv:3: 3 fields, the header has 2"),
        "{err}"
    );
    let err = train_with(&mut config, "text.csv");
    assert!(
        err.to_string()
            .ends_with("text.csv:3: column \"a2\" holds \"four\", not a finite number"),
        "{err}"
    );
    let err = train_with(&mut config, "empty.csv");
    assert!(
        matches!(err, LearnError::Recording(RecordingError::Empty { .. })),
        "{err}"
    );
    // A manifest entry without a label: the manifest's file and the entry's line.
    let manifest = dir.join("nolabel.toml");
    std::fs::write(
        &manifest,
        "quantity = \"acceleration\"\n\n[[recordings]]\nfile = \"good.csv\"\nlabel = \"healthy\"\n\n\
         [[recordings]]\nfile = \"good.csv\"\n",
    )
    .unwrap();
    config.recordings.as_mut().unwrap().manifest = manifest;
    let err = train(&config.clone().check().unwrap(), &|_| {}, &cancel).unwrap_err();
    assert!(
        err.to_string()
            .ends_with("nolabel.toml:7: recording 2 (good.csv) has no label"),
        "{err}"
    );
    // A configuration that names a channel the recordings lack.
    let manifest = dir.join("two.toml");
    std::fs::write(
        &manifest,
        "[[recordings]]\nfile = \"good.csv\"\nlabel = \"healthy\"\n\n\
         [[recordings]]\nfile = \"good.csv\"\nlabel = \"broken_tooth\"\n",
    )
    .unwrap();
    config.recordings.as_mut().unwrap().manifest = manifest;
    config.recordings.as_mut().unwrap().channels = vec!["a9".into()];
    let err = train(&config.clone().check().unwrap(), &|_| {}, &cancel).unwrap_err();
    assert!(err.to_string().contains("no channel `a9`"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn glitched_recordings_fail_training_naming_file_and_channel() {
    // The checks a request meets guard training too: a dropout, a dead or a clipped channel in
    // a labelled recording would be learnt as that label's vibration.
    let dir = std::env::temp_dir().join(format!("gearbox-diag-rec-glitch-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let vibration = |i: usize, f: f64| (i as f64 * f).sin() + 0.3 * (i as f64 * 2.7 * f).cos();
    let csv = |a2: &dyn Fn(usize) -> f64| -> String {
        std::iter::once("a1,a2\n".to_owned())
            .chain((0..3000).map(|i| format!("{},{}\n", vibration(i, 0.31), a2(i))))
            .collect()
    };
    let files = [
        ("good.csv", csv(&|i| vibration(i, 0.17))),
        (
            "dropout.csv",
            csv(&|i| {
                if (1000..1100).contains(&i) {
                    0.0
                } else {
                    vibration(i, 0.17)
                }
            }),
        ),
        ("dead.csv", csv(&|_| 0.25)),
        ("clipped.csv", csv(&|i| vibration(i, 0.17).clamp(-0.6, 0.6))),
    ];
    for (name, text) in &files {
        std::fs::write(dir.join(name), text).unwrap();
    }
    let cancel = AtomicBool::new(false);
    let mut config = small_config();
    let source = config.recordings.as_mut().unwrap();
    source.channels.clear();
    source.window_samples = 64;
    for (bad, want) in [
        (
            "dropout.csv",
            "channel `a2`: 100 consecutive samples from index 1000 hold 0",
        ),
        (
            "dead.csv",
            "channel `a2`: every one of its 3000 samples is 0.25",
        ),
        ("clipped.csv", "channel `a2`: "),
    ] {
        let manifest = dir.join(format!("{bad}.toml"));
        write_pair_manifest(&manifest, bad);
        config.recordings.as_mut().unwrap().manifest = manifest;
        let err = train(&config.clone().check().unwrap(), &|_| {}, &cancel)
            .unwrap_err()
            .to_string();
        assert!(err.contains(bad) && err.contains(want), "{bad}: {err}");
        if bad == "clipped.csv" {
            assert!(
                err.contains("extreme values -0.6 and 0.6 (clipped"),
                "{err}"
            );
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn recordings_source_parses_with_defaults_and_rejects_unknown_fields() {
    let c = TrainingConfig::from_toml("[recordings]\nmanifest = \"m.toml\"\n").unwrap();
    let s = c.recordings.as_ref().unwrap();
    assert_eq!(s.window_samples, 2048);
    assert_eq!(s.healthy_label, "healthy");
    c.clone().check().unwrap();
    assert!(TrainingConfig::from_toml("[recordings]\nmanifest = \"m\"\nwindow = 3\n").is_err());
    let c = TrainingConfig::from_toml("[recordings]\nwindow_samples = 8\n").unwrap();
    assert!(c.check().is_err());
    let mut s = RecordingsSource {
        manifest: "m.toml".into(),
        ..RecordingsSource::default()
    };
    s.resolve_against(Path::new("models"));
    assert_eq!(s.manifest, Path::new("models/m.toml"));
    let json = serde_json::to_string(&TrainingConfig::default()).unwrap();
    assert!(
        !json.contains("recordings"),
        "no source: the field is left out"
    );
}

#[test]
fn the_shipped_spectraquest_model_loads_with_an_unknown_rate() {
    let model = DiagnosisModel::load(Path::new("models/spectraquest.model")).unwrap();
    assert_eq!(model.name(), "spectraquest");
    let contract = model.input_contract();
    assert_eq!(contract.sample_rate_hz, None);
    assert_eq!(contract.channels.len(), 4);
    assert!(model.held_out_accuracy() >= 0.99);
    let mut request = request_of("../../shared/data/real/spectraquest_gearbox/b30hz40.csv");
    request
        .channels
        .iter_mut()
        .for_each(|c| c.samples.truncate(4 * 2048));
    assert_eq!(model.diagnose(&request).unwrap().class, "broken_tooth");
}

#[test]
fn a_recipe_that_yields_no_features_is_refused_not_a_panic() {
    // Indicators need a rate and a shaft speed, which these recordings do not have.
    let mut config = small_config();
    config.features.sets =
        gearbox_diag::features::FeatureSets::only(gearbox_diag::features::FeatureSet::Indicator);
    let cancel = AtomicBool::new(false);
    let manifest = manifest_of(&["load_0", "load_90"]);
    let err = train_on_manifest(&config, &manifest, &|_| {}, &cancel).unwrap_err();
    assert!(matches!(err, LearnError::Config(_)), "{err}");
    assert!(err.to_string().contains("no features"), "{err}");
}

/// Healthy-only detection (`evaluate --novelty-train-groups`): the threshold comes from the
/// training groups alone, the test groups are the others, and on the measured recordings the
/// plain statistics separate broken-tooth windows of unseen loads from healthy ones.
#[test]
fn healthy_only_detection_is_measured_on_unseen_loads() {
    use gearbox_diag::learn::evaluate::novelty::{evaluate_novelty, NoveltyProtocol};
    let manifest = Manifest::load(Path::new("data/spectraquest.toml")).unwrap();
    let train_groups: Vec<String> = ["load_0", "load_20", "load_50", "load_80"]
        .map(String::from)
        .to_vec();
    let protocol = NoveltyProtocol {
        train_groups: train_groups.clone(),
        false_alarm_rate: 0.01,
    };
    let cancel = AtomicBool::new(false);
    let report = evaluate_novelty(&small_config(), &manifest, &protocol, &cancel).unwrap();
    assert_eq!(report.test_groups.len(), 4);
    assert!(report.test_groups.iter().all(|g| !train_groups.contains(g)));
    assert!(!report.outcomes.is_empty());
    for o in &report.outcomes {
        // The empirical quantile allows at most the target share of held-out windows above it.
        assert!(o.calibration_false_alarm_rate <= 0.01 + 1e-12, "{o:?}");
        assert_eq!((o.faulty_recordings, o.healthy_recordings), (4, 4), "{o:?}");
        assert!(o.window_auc.is_finite() && o.threshold.is_finite(), "{o:?}");
    }
    let baseline = report
        .outcomes
        .iter()
        .find(|o| o.set == "stat16" && o.scorer == "trimmed_mahalanobis")
        .expect("the baseline is always measured");
    assert_eq!(
        baseline.features, 16,
        "rms, kurtosis, crest, peak-to-peak of 4 sensors"
    );
    assert!(baseline.window_auc > 0.95, "{baseline:?}");
    // The shipped scorer meets issue 16's targets on loads never trained on: <= 1 % false
    // alarms, >= 99 % of broken-tooth recordings and >= 97 % of their windows.
    let shipped = report
        .outcomes
        .iter()
        .find(|o| {
            o.set == "stat16" && o.scorer == "mahalanobis" && o.calibration == "leave_group_out"
        })
        .expect("the shipped scorer is measured");
    assert!(shipped.test_false_alarm_rate <= 0.01, "{shipped:?}");
    assert_eq!(shipped.healthy_recordings_alarmed, 0, "{shipped:?}");
    assert_eq!(shipped.recordings_detected, 4, "{shipped:?}");
    assert!(shipped.window_detection_rate >= 0.97, "{shipped:?}");

    let unknown = NoveltyProtocol {
        train_groups: vec!["load_7".into(), "load_0".into()],
        false_alarm_rate: 0.01,
    };
    let err = evaluate_novelty(&small_config(), &manifest, &unknown, &cancel).unwrap_err();
    assert!(err.to_string().contains("load_7"), "{err}");
}

/// On measured data: healthy recordings of four loads alone in, and the broken tooth of a
/// load never seen is anomalous while its healthy recording is not.
#[test]
fn healthy_recordings_alone_give_a_model_that_flags_a_broken_tooth_of_an_unseen_load() {
    let mut manifest = manifest_of(&["load_0", "load_20", "load_50", "load_80"]);
    manifest
        .recordings
        .retain(|e| e.label.as_deref() == Some("healthy"));
    let config = TrainingConfig::from_toml(
        r#"
        name = "spectraquest-healthy"
        held_out_fraction = 0.0
        [recordings]
        manifest = "data/spectraquest.toml"
        window_samples = 2048
        channels = ["a1", "a2", "a3", "a4"]
        [features]
        synchronous_average = false
        [healthy_only]
        false_alarm_rate = 0.01
        "#,
    )
    .unwrap();
    let cancel = AtomicBool::new(false);
    let model = train_on_manifest(&config, &manifest, &|_| {}, &cancel)
        .unwrap()
        .model;
    let s = &model.healthy_only().unwrap().summary;
    assert_eq!(s.calibration_folds, 4, "one fold per load");
    assert!(s.held_out.faulty.is_empty(), "no fault was uploaded");
    for load in [10, 40, 60, 90] {
        let dir = "../../shared/data/real/spectraquest_gearbox";
        let healthy = model
            .diagnose(&request_of(&format!("{dir}/h30hz{load}.csv")))
            .unwrap();
        let broken = model
            .diagnose(&request_of(&format!("{dir}/b30hz{load}.csv")))
            .unwrap();
        assert_eq!(
            healthy.verdict,
            Verdict::Healthy,
            "load {load}: {healthy:?}"
        );
        assert_eq!(broken.verdict, Verdict::Anomalous, "load {load}");
    }
}

/// The measured channels are what the dead, held and clipped checks of `POST /diagnose` take for
/// vibration (docs/api.md): in each of the 64 channels no value repeats more than twice in a
/// row, and the largest and the smallest value are each reached once.
#[test]
fn measured_channels_hold_no_value_and_clip_nothing() {
    use gearbox_diag::learn::diagnosis::plausibility::{find_clipped, longest_held};
    let manifest = Manifest::load(Path::new("data/spectraquest.toml")).unwrap();
    let mut channels = 0;
    for r in manifest.read_all().unwrap() {
        for (name, c) in r.channel_names.iter().zip(&r.channels) {
            let held = longest_held(c).unwrap();
            assert!(held.len <= 2, "{name}: {held:?}");
            let max = c.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let min = c.iter().copied().fold(f64::INFINITY, f64::min);
            let count = |v: f64| c.iter().filter(|&&x| x == v).count();
            assert_eq!((count(max), count(min)), (1, 1), "{name}");
            assert_eq!(find_clipped(c), None, "{name}");
            channels += 1;
        }
    }
    assert_eq!(channels, 64);
}
