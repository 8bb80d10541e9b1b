//! A converter without an anti-alias filter folds the mesh harmonics above the Nyquist
//! frequency into the band, where the default model read them as a crack's: such records are
//! refused (`DiagnoseError::Aliased`), the same runs through a filter are answered, and a model
//! that met unfiltered runs in training is not asked to refuse them.

use gearbox_diag::features::aliasing::folded_mesh_lines;
use gearbox_diag::features::spectrum::PaddedSpectrum;
use gearbox_diag::features::speed::{spectra_of, MIN_LINE_PROMINENCE};
use gearbox_diag::learn::diagnosis::aliasing::{MIN_FOLDED_LINES, MIN_FOLDED_SHARE};
use gearbox_diag::learn::scenario::{add_noise, plan_runs, record_request, simulate_one};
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
        let clean = simulate_one(&config, &run).unwrap();
        for snr_db in [None, Some(10.0)] {
            let mut record = clean.clone();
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

/// The folds `folded_mesh_lines` finds standing in `request`, at its true speed.
fn standing_folds(model: &DiagnosisModel, request: &DiagnoseRequest) -> usize {
    let channels: Vec<&[f64]> = request.channels.iter().map(|c| &c.samples[..]).collect();
    let spectra = spectra_of(&channels).unwrap();
    let shaft = request.shaft_speed_hz.unwrap() / request.sample_rate_hz.unwrap();
    let teeth = f64::from(model.payload().feature_config.pinion_teeth);
    folded_mesh_lines(&spectra, teeth * shaft, shaft, MIN_FOLDED_SHARE)
        .standing(MIN_LINE_PROMINENCE)
        .count()
}

#[test]
fn folds_stand_three_times_the_rule_without_a_filter_and_none_through_20_db() {
    let model = gearbox_diag::learn::default_model();
    for (what, request) in healthy_records(&model, Some(0.0), &SPEEDS_HZ) {
        let folds = standing_folds(&model, &request);
        assert!(folds >= 3 * MIN_FOLDED_LINES, "{what}: {folds}");
    }
    for (what, request) in healthy_records(&model, Some(20.0), &SPEEDS_HZ) {
        assert_eq!(standing_folds(&model, &request), 0, "{what}, 20 dB filter");
    }
}

#[test]
fn at_some_speeds_every_fold_lies_on_a_shaft_order_and_none_is_looked_at() {
    // A 1 s record at 20 kHz: the positions depend on the speed and the length alone.
    let spectra = [PaddedSpectrum::of(&vec![0.0; 20_000])];
    let looked = |speed_hz: f64| {
        let shaft = speed_hz / 20_000.0;
        folded_mesh_lines(&spectra, 19.0 * shaft, shaft, 0.0).looked
    };
    // 791 shaft orders to the rate: every fold is a whole shaft order.
    assert_eq!(looked(20_000.0 / 791.0), 0);
    assert!(looked(30.29) > 20);
    let blind = (2500..=3500)
        .filter(|c| looked(f64::from(*c) / 100.0) == 0)
        .count();
    assert!((30..=100).contains(&blind), "{blind} of 1001 speeds");
}

#[test]
fn gear_sidebands_stand_where_and_as_strong_as_asked() {
    // The evaluation's stand-in for a real pair's sidebands (`gear_sideband_share`): each line
    // at j f_m +- k f_g holds the share of the channel's power asked for, and nothing is added
    // between them.
    let model = gearbox_diag::learn::default_model();
    let config = model.payload().training.config.clone();
    let (_, request) = healthy_records(&model, None, &[30.29]).remove(0);
    let fs = request.sample_rate_hz.unwrap();
    let mut record = gearbox_diag::learn::scenario::Record {
        samples: request.channels.iter().map(|c| c.samples.clone()).collect(),
    };
    let before = record.clone();
    let mut run = plan_runs(&config)
        .into_iter()
        .find(|r| r.crack_depth_mm == 0.0)
        .unwrap();
    run.operating_point.input_speed_hz = 30.29;
    let pair = config.resolved_gearbox().unwrap().pair;
    let share = 2e-3;
    gearbox_diag::learn::scenario::add_gear_sidebands(&mut record, &run, &pair, fs, share);
    // The amplitude of the record's line at `hz` (a whole number of cycles need not fit: the
    // DFT's leakage from the other lines is far below the sideband's).
    let line = |x: &[f64], hz: f64| {
        let w = std::f64::consts::TAU * hz / fs;
        let (re, im) = x.iter().enumerate().fold((0.0, 0.0), |(re, im), (t, v)| {
            (re + v * (w * t as f64).cos(), im - v * (w * t as f64).sin())
        });
        2.0 * (re * re + im * im).sqrt() / x.len() as f64
    };
    let mesh_hz = 19.0 * 30.29;
    let gear_hz = mesh_hz / 48.0;
    for (x, x0) in record.samples.iter().zip(&before.samples) {
        let n = x0.len() as f64;
        let mean = x0.iter().sum::<f64>() / n;
        let power = x0.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n;
        let want = (2.0 * share * power).sqrt();
        let added: Vec<f64> = x.iter().zip(x0).map(|(a, b)| a - b).collect();
        for (j, k) in [(1.0, 1.0), (2.0, -3.0), (6.0, 2.0)] {
            let got = line(&added, j * mesh_hz + k * gear_hz);
            assert!((got / want - 1.0).abs() < 0.05, "{j} {k}: {got} vs {want}");
        }
        let between = line(&added, 1.5 * mesh_hz);
        assert!(
            between < 0.05 * want,
            "between the lines: {between} vs {want}"
        );
    }
}
