//! What a training produces, whichever learner made it: the model with its report
//! ([`TrainOutcome`]), the report's parts, and the pieces both learners ([`super::train`](mod@super::train) for
//! classifiers, [`super::train_healthy`] for healthy-only models) finish a model with.

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use super::config::TrainingConfig;
use super::dataset::Dataset;
use super::diagnosis::contract::{si_unit, ContractChannel, InputContract};
use super::grid::GridPoint;
use super::metrics::ModelMetrics;
use super::model::DiagnosisModel;
use super::model_file::ModelPayload;
use crate::features::FeatureSet;

/// Wall-clock seconds per stage.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct StageTimings {
    /// Simulating the runs.
    pub simulating_s: f64,
    /// Extracting features.
    pub features_s: f64,
    /// Both grid searches.
    pub grid_search_s: f64,
    /// Forward selection.
    pub selection_s: f64,
    /// Calibration, final fits and held-out scoring.
    pub evaluating_s: f64,
    /// Everything.
    pub total_s: f64,
}

/// The depth regressor's chosen hyperparameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DepthChoice {
    /// Penalty C.
    pub c: f64,
    /// gamma times the number of features.
    pub gamma_scale: f64,
    /// Group cross-validated mean absolute error per window, mm.
    pub cv_mae_mm: f64,
}

/// What a training run did and measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainingReport {
    /// Model name and version.
    pub model: super::ModelRef,
    /// Seconds per stage.
    pub timings: StageTimings,
    /// Threads rayon used.
    pub threads: usize,
    /// Runs simulated (all classes and extra depth runs).
    pub runs: usize,
    /// Windows extracted.
    pub windows: usize,
    /// Windows in each classifier cross-validation problem.
    pub classifier_windows: usize,
    /// Features extracted per window.
    pub features_total: usize,
    /// Candidates of forward selection (best by Fisher score).
    pub candidates: Vec<String>,
    /// The first grid, on the candidates.
    pub grid_candidates: Vec<GridPoint>,
    /// The second grid, on the selected features.
    pub grid_selected: Vec<GridPoint>,
    /// The chosen point.
    pub chosen: GridPoint,
    /// Selected features, in order.
    pub selected: Vec<String>,
    /// The depth SVR's hyperparameters and cross-validated error.
    pub depth_choice: Option<DepthChoice>,
    /// Metrics, as stored in the model.
    pub metrics: ModelMetrics,
}

/// The trained model and its report.
#[derive(Debug, Clone)]
pub struct TrainOutcome {
    /// The model, ready to save or serve.
    pub model: DiagnosisModel,
    /// The report.
    pub report: TrainingReport,
}

/// The input contract of a model trained on simulated runs: the sensors its selected features
/// come from, in SI units at the configured rate.
fn simulated_contract(
    config: &TrainingConfig,
    selected_names: &[String],
    uses_indicators: bool,
) -> InputContract {
    let used_channels: Vec<ContractChannel> = config
        .sensors
        .iter()
        .filter(|s| {
            selected_names
                .iter()
                .any(|n| n.starts_with(&format!("{}.", s.name)))
        })
        .map(|s| {
            let quantity = s.quantity().expect("validate() checked the sensors");
            ContractChannel {
                name: s.name.clone(),
                quantity,
                unit: si_unit(quantity).to_owned(),
            }
        })
        .collect();
    InputContract {
        channels: used_channels,
        sample_rate_hz: Some(config.sample_rate_hz),
        window_samples: config.window_samples(),
        window_s: Some(config.window_s),
        requires_shaft_speed: uses_indicators,
        trained_speed_hz: config.operating.speed_hz,
    }
}

/// `<UTC time>-<first 8 hex of the payload's SHA-256>` (the payload includes the nanosecond
/// creation time, so two trainings never share a version).
pub fn version_of(payload: &ModelPayload, created: time::OffsetDateTime) -> String {
    let bytes = serde_json::to_vec(payload).expect("a model payload always serialises");
    let hash = hex::encode(Sha256::digest(bytes));
    let stamp = created
        .format(time::macros::format_description!(
            "[year][month][day]T[hour][minute][second]Z"
        ))
        .unwrap_or_default();
    format!("{stamp}-{}", &hash[..8])
}

/// [min, max] of every column of the standardised training rows `z` (the model's training
/// range, which diagnosis warns outside of).
pub fn column_ranges(z: &ndarray::Array2<f64>) -> Vec<[f64; 2]> {
    z.columns()
        .into_iter()
        .map(|c| {
            c.iter()
                .fold([f64::INFINITY, f64::NEG_INFINITY], |[a, b], &v| {
                    [a.min(v), b.max(v)]
                })
        })
        .collect()
}

/// Number of distinct values (runs or groups) in `groups`.
pub fn distinct(groups: &[usize]) -> usize {
    let mut g = groups.to_vec();
    g.sort_unstable();
    g.dedup();
    g.len()
}

/// The names of `columns` of `dataset` and the input contract a model using them has: the
/// recordings' channels and units, or the simulated sensors in SI units.
pub fn contract_of(
    config: &TrainingConfig,
    dataset: &Dataset,
    columns: &[usize],
) -> (Vec<String>, InputContract) {
    let names: Vec<String> = columns
        .iter()
        .map(|&c| dataset.feature_names[c].clone())
        .collect();
    let uses_indicators = columns
        .iter()
        .any(|&c| dataset.feature_sets[c] == FeatureSet::Indicator);
    let contract = match &dataset.recorded {
        Some(recorded) => recorded.contract(&names, uses_indicators),
        None => simulated_contract(config, &names, uses_indicators),
    };
    (names, contract)
}

/// A creation time as a model file writes it (RFC 3339, UTC).
pub fn rfc3339(created: time::OffsetDateTime) -> String {
    created
        .format(&time::format_description::well_known::Rfc3339)
        .unwrap_or_default()
}
