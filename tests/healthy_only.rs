//! Healthy-only models (issue 16): trained on healthy runs alone, they answer `healthy` or
//! `anomalous` with a score against a threshold set for a target false-alarm rate (on measured
//! recordings: `tests/recordings.rs`).

use std::sync::atomic::AtomicBool;

use gearbox_diag::learn::scenario::{plan_runs, record_request, simulate_runs};
use gearbox_diag::learn::{train, ClassSpec, DiagnosisModel, TrainingConfig, Verdict};

/// Healthy and a deep crack, short clean runs; healthy-only with the default features.
fn simulated_config() -> TrainingConfig {
    let toml = r#"
        name = "healthy-only-test"
        classes = [
            { name = "healthy", crack_depth_mm = 0.0 },
            { name = "crack_3.1mm", crack_depth_mm = 3.1 },
        ]
        runs_per_class = 10
        held_out_fraction = 0.3
        record_s = 0.2
        transient_s = 0.1
        report_pairs = []
        [variation]
        snr_db = []
        [depth]
        enabled = false
        extra_runs = 0
        [healthy_only]
        false_alarm_rate = 0.05
    "#;
    TrainingConfig::from_toml(toml).unwrap()
}

fn simulated_model() -> (TrainingConfig, DiagnosisModel) {
    let config = simulated_config().check().unwrap();
    let model = train(&config, &|_| {}, &AtomicBool::new(false))
        .expect("healthy-only training runs")
        .model;
    (config.into_inner(), model)
}

#[test]
fn a_healthy_only_model_fits_healthy_runs_only_and_reports_its_rates() {
    let (config, model) = simulated_model();
    let h = model.healthy_only().expect("a healthy-only model");
    assert_eq!(model.class_names(), ["healthy"]);
    // The default features: four statistics of every sensor, nothing else extracted.
    let n_sensors = config.sensors.len();
    assert_eq!(model.payload().selected_features.len(), 4 * n_sensors);
    assert!(model
        .payload()
        .selected_features
        .iter()
        .all(|f| f.contains(".stat.")));
    let s = &h.summary;
    assert!(s.threshold.is_finite() && s.threshold > 0.0);
    // The threshold is the out-of-fold quantile: at most the target share lies above it.
    assert!(s.out_of_fold_false_alarm_rate <= s.target_false_alarm_rate + 1e-12);
    // 7 healthy training runs of 4 windows, each scored once by a fit without it.
    assert_eq!(s.calibration_windows, 7 * 4);
    assert_eq!(s.held_out.healthy_records, 3);
    // Every crack run is measured (none was fitted on), and a 3.1 mm crack is far from healthy.
    let crack = &s.held_out.faulty[0];
    assert_eq!((crack.class.as_str(), crack.records), ("crack_3.1mm", 10));
    assert!(crack.window_auc.unwrap() > 0.9, "{crack:?}");
    assert!(crack.record_detection_rate >= 0.8, "{crack:?}");
    // The physics second opinion: a signature of the simulated crack, measured on the held-out
    // crack runs and on healthy runs beyond the operating ranges.
    let physics = s
        .physics
        .as_ref()
        .expect("a simulated recipe with a crack class");
    assert_eq!(physics.signature_depths_mm, [3.1]);
    assert_eq!(physics.other_anomalies.len(), 2);
    assert!(physics.other_anomalies[0]
        .kind
        .contains("above the trained ranges"));
    assert!(physics.other_anomalies.iter().all(|o| o.records == 8));
    if let Some(called) = physics.crack_called_consistent {
        assert!(called >= 0.5, "{physics:?}");
    }
    // GET /model shows the same summary.
    let meta = serde_json::to_value(model.metadata()).unwrap();
    assert_eq!(meta["healthy_only"]["threshold"], s.threshold);
    assert_eq!(meta["healthy_only"]["scorer"], "mahalanobis");
}

#[test]
fn diagnosis_answers_healthy_or_anomalous_with_the_score_and_survives_a_reload() {
    let (config, model) = simulated_model();
    let reloaded = DiagnosisModel::from_bytes(&model.to_bytes()).unwrap();
    let threshold = model.healthy_only().unwrap().summary.threshold;
    let runs = plan_runs(&config);
    let held_healthy: Vec<_> = runs
        .iter()
        .filter(|r| r.held_out && r.crack_depth_mm == 0.0)
        .cloned()
        .collect();
    let cracked: Vec<_> = runs
        .iter()
        .filter(|r| r.crack_depth_mm > 0.0)
        .take(3)
        .cloned()
        .collect();
    let cancel = AtomicBool::new(false);
    let mut verdicts = Vec::new();
    let (mut physics_right, mut physics_asked) = (0, 0);
    for (runs, expected) in [
        (&held_healthy, Verdict::Healthy),
        (&cracked, Verdict::Anomalous),
    ] {
        let records = simulate_runs(&config, runs, &|_| {}, &cancel).unwrap();
        for (run, record) in runs.iter().zip(&records) {
            let request = record_request(&config, run, record, model.input_contract());
            let r = model.diagnose(&request).unwrap();
            let again = reloaded.diagnose(&request).unwrap();
            assert_eq!(r.anomaly, again.anomaly, "a reloaded model scores the same");
            let anomaly = r
                .anomaly
                .clone()
                .expect("a healthy-only answer has a score");
            assert_eq!(anomaly.threshold, threshold);
            assert_eq!(anomaly.alarm, anomaly.score > threshold);
            assert_eq!(r.verdict == Verdict::Anomalous, anomaly.alarm);
            assert_eq!(r.class, r.verdict.as_str());
            assert!(r.probabilities.is_empty() && r.crack_depth_mm == 0.0);
            assert!(r.windows.iter().all(|w| w.anomaly.is_some()));
            // An alarmed record of a simulated gearbox's model gets the physics opinion, a
            // healthy one does not.
            assert_eq!(anomaly.physics.is_some(), anomaly.alarm);
            if let Some(p) = &anomaly.physics {
                assert_eq!(p.consistent_with_root_crack, p.crack_depth_mm.is_some());
                if expected == Verdict::Anomalous {
                    physics_right += usize::from(p.consistent_with_root_crack);
                    physics_asked += 1;
                }
            }
            let json = serde_json::to_value(&r).unwrap();
            assert!(json["anomaly"]["score"].is_number());
            verdicts.push((expected, r.verdict));
        }
    }
    assert!(
        2 * physics_right >= physics_asked,
        "{physics_right} of {physics_asked} alarmed cracks consistent with a crack"
    );
    let right = verdicts.iter().filter(|(e, v)| e == v).count();
    assert!(
        right + 1 >= verdicts.len(),
        "at most one of {} records wrong: {verdicts:?}",
        verdicts.len()
    );
}

#[test]
fn a_healthy_only_recipe_is_checked() {
    let bad = |edit: &dyn Fn(&mut TrainingConfig)| {
        let mut c = simulated_config();
        edit(&mut c);
        c.check().unwrap_err().to_string()
    };
    let e = bad(&|c| c.healthy_only.as_mut().unwrap().false_alarm_rate = 0.0);
    assert!(e.contains("healthy_only.false_alarm_rate"), "{e}");
    let e = bad(&|c| c.healthy_only.as_mut().unwrap().features = vec!["rms".into()]);
    assert!(e.contains("`rms`"), "{e}");
    let e = bad(&|c| c.healthy_only.as_mut().unwrap().folds = 1);
    assert!(e.contains("healthy_only.folds"), "{e}");
    // One (healthy) class is enough for a healthy-only recipe, not for a classifier.
    let mut one = simulated_config();
    one.classes = vec![ClassSpec::with_depth(0.0)];
    assert!(one.clone().check().is_ok());
    one.healthy_only = None;
    assert!(one.check().is_err());
    // A feature name that no channel produces is refused at training, naming it.
    let mut c = simulated_config();
    c.healthy_only.as_mut().unwrap().features = vec!["stat.nope".into()];
    let e = train(&c.check().unwrap(), &|_| {}, &AtomicBool::new(false)).unwrap_err();
    assert!(e.to_string().contains("stat.nope"), "{e}");
}
