//! A converter without an anti-alias filter folds the mesh harmonics above the Nyquist
//! frequency into the band, where the default model read them as a crack's: such records are
//! refused (`DiagnoseError::Aliased`), the same runs through a filter are answered, and a model
//! that met unfiltered runs in training is not asked to refuse them.

use std::sync::atomic::AtomicBool;

use gearbox_diag::learn::diagnosis::aliasing::MIN_FOLDED_LINES;
use gearbox_diag::learn::scenario::{add_noise, plan_runs, record_request, simulate_runs};
use gearbox_diag::learn::{
    DiagnoseError, DiagnoseRequest, DiagnosisModel, TrainingConfig, Verdict,
};

/// Healthy 1 s records of the default model's recipe at `speeds_hz` (clean, and at 10 dB),
/// through an anti-alias filter of `attenuation_db` (0: none).
fn healthy_records(
    model: &DiagnosisModel,
    attenuation_db: Option<f64>,
    speeds_hz: &[f64],
) -> Vec<(String, DiagnoseRequest)> {
    let mut config: TrainingConfig = model.payload().training.config.clone();
    config.seed = 7_400_001;
    config.record_s = 1.0;
    config.variation.record_s_cycle.clear();
    config.variation.snr_db.clear();
    config.variation.speed_drift = [0.0, 0.0];
    config.variation.windows_alone_fraction = 0.0;
    if let Some(db) = attenuation_db {
        config.variation.anti_alias_attenuation_db = [db, db];
    }
    let healthy = plan_runs(&config)
        .into_iter()
        .find(|r| r.crack_depth_mm == 0.0)
        .unwrap();
    let mut out = Vec::new();
    for &speed_hz in speeds_hz {
        let mut run = healthy.clone();
        run.operating_point.input_speed_hz = speed_hz;
        let records = simulate_runs(
            &config,
            std::slice::from_ref(&run),
            &|_| {},
            &AtomicBool::new(false),
        )
        .unwrap();
        for snr_db in [None, Some(10.0)] {
            let mut record = records[0].clone();
            if let Some(db) = snr_db {
                add_noise(&mut record, db, &run);
            }
            let request = record_request(&config, &run, &record, model.input_contract());
            out.push((format!("{speed_hz} Hz, snr {snr_db:?}"), request));
        }
    }
    out
}

/// Speeds whose folds lie clear of the shaft orders at 20 kHz (26.26: 767.4 orders to the
/// rate, 30.29: 660.3, 33.41: 598.6).
const SPEEDS_HZ: [f64; 3] = [26.26, 30.29, 33.41];

#[test]
fn healthy_records_of_a_converter_without_a_filter_are_refused_not_called_cracked() {
    let model = gearbox_diag::learn::default_model();
    for (what, request) in healthy_records(&model, Some(0.0), &SPEEDS_HZ) {
        match model.diagnose(&request) {
            Err(e @ DiagnoseError::Aliased { lines, .. }) => {
                assert!(lines >= MIN_FOLDED_LINES, "{what}: {e}");
                let text = e.to_string();
                for part in ["folded into its band", "without an anti-alias filter", "Hz"] {
                    assert!(text.contains(part), "{what}: {text}");
                }
            }
            other => panic!("{what}: expected the fold refusal, got {other:?}"),
        }
    }
}

#[test]
fn the_same_runs_through_the_recipes_filter_are_answered_healthy() {
    let model = gearbox_diag::learn::default_model();
    for (what, request) in healthy_records(&model, None, &SPEEDS_HZ) {
        let response = model
            .diagnose(&request)
            .unwrap_or_else(|e| panic!("{what}: refused: {e}"));
        assert_eq!(response.verdict, Verdict::Healthy, "{what}");
    }
}

#[test]
fn a_model_trained_on_unfiltered_runs_too_does_not_refuse_folds() {
    let default = gearbox_diag::learn::default_model();
    let mut payload = default.payload().clone();
    payload.training.config.variation.anti_alias_attenuation_db = [0.0, 100.0];
    let model = DiagnosisModel::from_payload(payload).unwrap();
    for (what, request) in healthy_records(&default, Some(0.0), &SPEEDS_HZ[..1]) {
        assert!(
            !matches!(model.diagnose(&request), Err(DiagnoseError::Aliased { .. })),
            "{what}"
        );
        assert!(
            matches!(
                default.diagnose(&request),
                Err(DiagnoseError::Aliased { .. })
            ),
            "{what}"
        );
    }
}
