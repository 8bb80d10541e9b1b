//! Training on runs whose speed drifts: their windows are averaged as a request of the same
//! record would be (order-tracked), not at one speed, which smears the shaft harmonics into a
//! residual that reads as a crack and taught a drift-trained model that drift is a crack.

use std::sync::atomic::AtomicBool;

use gearbox_diag::features::SampleRate;
use gearbox_diag::learn::dataset::{window_features, RecordStep};
use gearbox_diag::learn::scenario::{
    extract_dataset, plan_runs, record_step, sensor_names, simulate_runs,
};
use gearbox_diag::learn::{ClassSpec, Dataset, TrainingConfig};

/// Healthy and 3.1 mm, four clean 1 s runs each at 30 Hz, the gear indicators on the average;
/// the speed fluctuating +-`drift` over one period per record.
fn config(drift: f64) -> TrainingConfig {
    let mut c = TrainingConfig {
        name: "drift".into(),
        classes: vec![ClassSpec::with_depth(0.0), ClassSpec::with_depth(3.1)],
        runs_per_class: 4,
        held_out_fraction: 0.0,
        record_s: 1.0,
        transient_s: 0.1,
        min_internal_rate_hz: 120_000.0,
        report_pairs: vec![["healthy".into(), "crack_3.1mm".into()]],
        ..TrainingConfig::default()
    };
    c.operating.speed_hz = [30.0, 30.0];
    c.operating.load_nm = [50.0, 50.0];
    c.variation.snr_db = vec![];
    c.variation.record_s_cycle.clear();
    c.variation.speed_drift = [drift, drift];
    c.variation.speed_drift_period_s = [1.0, 1.0];
    c.features.synchronous_average = true;
    c.features.sets.pst = false;
    c.features.sets.statistics = false;
    c.depth.enabled = false;
    c.svm.folds = 2;
    c.selection.folds = 2;
    c.depth.extra_runs = 0;
    c.check().unwrap().into_inner()
}

/// Mean over a class's windows of the named feature.
fn class_mean(data: &Dataset, class: usize, name: &str) -> f64 {
    let col = data.feature_names.iter().position(|n| n == name).unwrap();
    let rows = data.rows_where(|run, _| run.class == Some(class));
    rows.iter().map(|&r| data.x[[r, col]]).sum::<f64>() / rows.len() as f64
}

#[test]
fn a_drifting_training_run_is_order_tracked_as_a_request_would_be() {
    let cancel = AtomicBool::new(false);
    let (steady, drifting) = (config(0.0), config(0.02));
    let runs = plan_runs(&drifting);
    assert!(runs.iter().all(|r| !r.speed_profile.is_constant()));
    let records = simulate_runs(&drifting, &runs, &|_| {}, &cancel).unwrap();
    let steady_runs = plan_runs(&steady);
    let steady_records = simulate_runs(&steady, &steady_runs, &|_| {}, &cancel).unwrap();
    // The request's drift check sees every +-2 % run, and no run at constant speed.
    for (run, record) in runs.iter().zip(&records) {
        let channels: Vec<&[f64]> = record.samples.iter().map(Vec::as_slice).collect();
        assert_eq!(record_step(&drifting, run, &channels), RecordStep::Tracked);
    }
    for (run, record) in steady_runs.iter().zip(&steady_records) {
        let channels: Vec<&[f64]> = record.samples.iter().map(Vec::as_slice).collect();
        assert_eq!(record_step(&steady, run, &channels), RecordStep::Whole);
    }
    let tracked = extract_dataset(&drifting, &runs, &records, &|_| {}, &cancel).unwrap();
    let reference =
        extract_dataset(&steady, &steady_runs, &steady_records, &|_| {}, &cancel).unwrap();
    // The same drifting records averaged at one speed, as training did before.
    let extractor = drifting.features.build().unwrap();
    let mut scratch = Default::default();
    let smeared: Vec<Vec<Vec<f64>>> = runs
        .iter()
        .zip(&records)
        .map(|(run, record)| {
            let channels: Vec<&[f64]> = record.samples.iter().map(Vec::as_slice).collect();
            window_features(
                &extractor,
                &sensor_names(&drifting),
                &channels,
                drifting.window_samples(),
                SampleRate::from_hz(drifting.sample_rate_hz).unwrap(),
                Some(run.operating_point.input_speed_hz),
                drifting.features.min_samples,
                RecordStep::Whole,
                &mut scratch,
            )
            .unwrap()
        })
        .collect();
    let smeared = gearbox_diag::learn::dataset::assemble(
        extractor.descriptors(&sensor_names(&drifting), true),
        &runs,
        smeared,
    )
    .unwrap();
    // The mesh-synchronous residual: what tells a crack from a healthy pinion on these runs.
    for sensor in ["pinion_y", "gear_y"] {
        let name = format!("{sensor}.ind.tsa_residual");
        let healthy = class_mean(&tracked, 0, &name);
        let healthy_steady = class_mean(&reference, 0, &name);
        let healthy_smeared = class_mean(&smeared, 0, &name);
        let cracked = class_mean(&tracked, 1, &name);
        let cracked_steady = class_mean(&reference, 1, &name);
        let gap = cracked_steady - healthy_steady;
        let summary = format!(
            "{name}: healthy tracked {healthy:.4}, steady {healthy_steady:.4}, at one speed \
             {healthy_smeared:.4}; cracked tracked {cracked:.4}, steady {cracked_steady:.4}"
        );
        assert!(gap > 0.0, "{summary}");
        // Tracked, a drifting run reads as the same run at constant speed, healthy or cracked.
        assert!((healthy - healthy_steady).abs() < 0.25 * gap, "{summary}");
        assert!((cracked - cracked_steady).abs() < 0.25 * gap, "{summary}");
        // Averaged at one speed, the drifting healthy run read as more than a 3.1 mm crack.
        assert!(healthy_smeared > 2.0 * cracked_steady, "{summary}");
    }
}
