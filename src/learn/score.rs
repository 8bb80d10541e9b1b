//! Scoring a model on dataset rows, with the rules it diagnoses with.
//!
//! Training scores the held-out runs for the quality gate with it, and the evaluation protocol
//! every set of its report; the arithmetic is that of [`DiagnosisModel::diagnose`] after feature
//! extraction (the rows already hold the features), and records are combined by
//! [`super::diagnosis::rules`].

use std::collections::BTreeMap;

use super::dataset::Dataset;
use super::diagnosis::rules::{combine_windows, decide_class, median};
use super::metrics::SetMetrics;
use super::model::DiagnosisModel;

/// The model's prediction for one dataset row.
#[derive(Debug, Clone, PartialEq)]
pub struct WindowOutcome {
    /// Dataset row.
    pub row: usize,
    /// Run of the row.
    pub run: usize,
    /// Class probabilities.
    pub probabilities: Vec<f64>,
    /// Depth estimate, mm (whatever the verdict).
    pub depth_mm: f64,
}

/// Dataset columns of the model's selected features, or the first missing name.
pub fn model_columns(model: &DiagnosisModel, dataset: &Dataset) -> Result<Vec<usize>, String> {
    model
        .payload()
        .selected_features
        .iter()
        .map(|f| {
            dataset
                .feature_names
                .iter()
                .position(|n| n == f)
                .ok_or_else(|| f.clone())
        })
        .collect()
}

/// Predicts the given dataset rows with the model (in parallel), the same arithmetic as
/// [`DiagnosisModel::diagnose`] after feature extraction.
pub fn predict_rows(
    model: &DiagnosisModel,
    dataset: &Dataset,
    rows: &[usize],
) -> Vec<WindowOutcome> {
    use rayon::prelude::*;
    let columns = model_columns(model, dataset)
        .unwrap_or_else(|f| panic!("dataset lacks the model's feature `{f}`"));
    rows.par_iter()
        .map(|&row| {
            let mut v: Vec<f64> = columns.iter().map(|&c| dataset.x[(row, c)]).collect();
            model.payload().scaler.apply(&mut v);
            let p = model.predict_features(&v);
            WindowOutcome {
                row,
                run: dataset.run[row],
                probabilities: p.probabilities,
                depth_mm: p.depth_mm,
            }
        })
        .collect()
}

/// Scores predictions against the runs' truth, per window and per record.
pub fn score_outcomes(
    model: &DiagnosisModel,
    dataset: &Dataset,
    outcomes: &[WindowOutcome],
) -> SetMetrics {
    let healthy = model.healthy_class();
    let k = model.class_names().len();
    let mut metrics = SetMetrics::empty(&model.payload().classes);
    let (mut binary_right, mut windows) = (0usize, 0usize);
    let (mut depth_err, mut depth_n) = (0.0, 0usize);
    let mut by_run: BTreeMap<usize, Vec<&WindowOutcome>> = Default::default();
    for o in outcomes {
        by_run.entry(o.run).or_default().push(o);
        let run = &dataset.runs[o.run];
        if run.crack_depth_mm > 0.0 {
            depth_err += (o.depth_mm - run.crack_depth_mm).abs();
            depth_n += 1;
        }
        let Some(truth) = run.class else { continue };
        let (predicted, cracked) = decide_class(&o.probabilities, healthy);
        metrics.confusion.add(truth, predicted);
        binary_right += usize::from(cracked == (truth != healthy));
        windows += 1;
    }
    let (mut rec_right, mut rec_binary, mut records) = (0usize, 0usize, 0usize);
    let (mut rec_depth_err, mut rec_depth_n) = (0.0, 0usize);
    for (&run, os) in &by_run {
        let spec = &dataset.runs[run];
        if spec.crack_depth_mm > 0.0 {
            let est = median(os.iter().map(|o| o.depth_mm).collect());
            rec_depth_err += (est - spec.crack_depth_mm).abs();
            rec_depth_n += 1;
        }
        let Some(truth) = spec.class else { continue };
        let ps: Vec<&[f64]> = os.iter().map(|o| o.probabilities.as_slice()).collect();
        let p = combine_windows(&ps, k);
        let (predicted, cracked) = decide_class(&p, healthy);
        rec_right += usize::from(predicted == truth);
        rec_binary += usize::from(cracked == (truth != healthy));
        records += 1;
    }
    let frac = |a: usize, b: usize| if b == 0 { 0.0 } else { a as f64 / b as f64 };
    metrics.runs = by_run.len();
    metrics.windows = windows;
    metrics.window_accuracy = metrics.confusion.accuracy();
    metrics.binary_window_accuracy = frac(binary_right, windows);
    metrics.record_accuracy = frac(rec_right, records);
    metrics.binary_record_accuracy = frac(rec_binary, records);
    metrics.depth_mae_mm = (depth_n > 0).then(|| depth_err / depth_n as f64);
    metrics.record_depth_mae_mm = (rec_depth_n > 0).then(|| rec_depth_err / rec_depth_n as f64);
    metrics
}

/// [`predict_rows`] then [`score_outcomes`].
pub fn score_rows(model: &DiagnosisModel, dataset: &Dataset, rows: &[usize]) -> SetMetrics {
    score_outcomes(model, dataset, &predict_rows(model, dataset, rows))
}
