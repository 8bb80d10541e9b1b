//! Metrics and the decision rule shared by training, evaluation and diagnosis.
//!
//! The evaluation protocol behind `gearbox-diag evaluate` lives in [`protocol`]; this file
//! holds what every consumer of predictions needs: [`decide_class`] (the verdict rule), the
//! [`ConfusionMatrix`], and the metric records a model file stores ([`ModelMetrics`]).

pub mod groups;
pub mod protocol;

use serde::{Deserialize, Serialize};

use super::model_file::DiagnosisModel;
use super::scenario::Dataset;

/// The verdict rule: healthy when P(healthy) >= 1/2, else the most probable cracked class.
///
/// Returns the class index and whether the verdict is "cracked". Deciding healthy vs cracked on
/// P(healthy) (not on the arg-max over all classes) keeps the binary error rate that of the
/// calibrated probabilities; choosing the class among cracked ones afterwards keeps the class
/// consistent with the verdict.
pub fn decide_class(probabilities: &[f64], healthy: usize) -> (usize, bool) {
    if probabilities.get(healthy).copied().unwrap_or(0.0) >= 0.5 {
        return (healthy, false);
    }
    let best = probabilities
        .iter()
        .enumerate()
        .filter(|&(i, _)| i != healthy)
        .max_by(|a, b| a.1.total_cmp(b.1))
        .map_or(healthy, |(i, _)| i);
    (best, best != healthy)
}

/// Counts of (true class, predicted class).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ConfusionMatrix {
    /// Class names, for rows (truth) and columns (prediction).
    pub labels: Vec<String>,
    /// `counts[truth][predicted]`.
    pub counts: Vec<Vec<usize>>,
}

impl ConfusionMatrix {
    /// An empty matrix over the given labels.
    pub fn new(labels: Vec<String>) -> Self {
        let k = labels.len();
        Self {
            labels,
            counts: vec![vec![0; k]; k],
        }
    }

    /// Counts one prediction.
    pub fn add(&mut self, truth: usize, predicted: usize) {
        self.counts[truth][predicted] += 1;
    }

    /// Number of predictions counted.
    pub fn total(&self) -> usize {
        self.counts.iter().flatten().sum()
    }

    /// Fraction on the diagonal (0 when empty).
    pub fn accuracy(&self) -> f64 {
        let total = self.total();
        if total == 0 {
            return 0.0;
        }
        let right: usize = (0..self.labels.len()).map(|i| self.counts[i][i]).sum();
        right as f64 / total as f64
    }

    /// Recall of one class (0 when it has no sample).
    pub fn recall(&self, class: usize) -> f64 {
        let n: usize = self.counts[class].iter().sum();
        if n == 0 {
            0.0
        } else {
            self.counts[class][class] as f64 / n as f64
        }
    }
}

/// Scores of one model on one set of runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SetMetrics {
    /// Runs scored.
    pub runs: usize,
    /// Windows scored.
    pub windows: usize,
    /// Accuracy over all classes, per window.
    pub window_accuracy: f64,
    /// Accuracy over all classes, per record (windows of a run combined).
    pub record_accuracy: f64,
    /// Healthy vs cracked accuracy, per window.
    pub binary_window_accuracy: f64,
    /// Healthy vs cracked accuracy, per record.
    pub binary_record_accuracy: f64,
    /// Per-window confusion matrix over all classes.
    pub confusion: ConfusionMatrix,
    /// Mean absolute error of the depth estimate on cracked windows, mm (if any).
    pub depth_mae_mm: Option<f64>,
    /// Mean absolute error of the record depth estimate on cracked runs, mm (if any).
    pub record_depth_mae_mm: Option<f64>,
}

/// Metrics stored in a model file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelMetrics {
    /// On the runs held out from all of training (the quality gate).
    pub held_out: SetMetrics,
    /// Group cross-validated window accuracy of the chosen hyperparameters on the training runs.
    pub cv_accuracy: f64,
    /// Cross-validated window accuracy during feature selection, after each added feature.
    pub selection_path: Vec<(String, f64)>,
}

impl SetMetrics {
    /// Metrics of an empty set (placeholder before scoring).
    pub fn empty(classes: &[super::ClassSpec]) -> Self {
        Self {
            runs: 0,
            windows: 0,
            window_accuracy: 0.0,
            record_accuracy: 0.0,
            binary_window_accuracy: 0.0,
            binary_record_accuracy: 0.0,
            confusion: ConfusionMatrix::new(classes.iter().map(|c| c.name.clone()).collect()),
            depth_mae_mm: None,
            record_depth_mae_mm: None,
        }
    }
}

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
    let mut by_run: std::collections::BTreeMap<usize, Vec<&WindowOutcome>> = Default::default();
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
            let est = super::diagnose::median(os.iter().map(|o| o.depth_mm).collect());
            rec_depth_err += (est - spec.crack_depth_mm).abs();
            rec_depth_n += 1;
        }
        let Some(truth) = spec.class else { continue };
        let ps: Vec<&[f64]> = os.iter().map(|o| o.probabilities.as_slice()).collect();
        let p = super::diagnose::combine_windows(&ps, k);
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
