//! Metrics: confusion matrices, accuracies and depth errors, as a model file stores them.
//!
//! Plain records, computed by [`super::score`] and written into every model
//! ([`ModelMetrics`]), so `GET /model` and the quality gate read the same numbers.

use serde::{Deserialize, Serialize};

use super::config::ClassSpec;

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
    pub fn empty(classes: &[ClassSpec]) -> Self {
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
