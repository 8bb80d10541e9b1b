//! Leave one group out on recordings: for each manifest group (e.g. a load), train on the others
//! and test on it, per feature set.
//!
//! This is how a model trained on measured data is judged on operating conditions it has not
//! seen. The recordings are read and their features extracted once (every set the configuration
//! enables); each feature set is then a column subset of that dataset, and each fold marks one
//! group as held out and calls the same [`fit_model`] as training, whose held-out scoring is the
//! fold's test. Per recording two rules are reported: the majority of the window verdicts, and
//! the service's rule (the normalised geometric mean of the window probabilities,
//! [`combine_windows`]).

use std::sync::atomic::AtomicBool;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::protocol::restrict;
use crate::features::FeatureSet;
use crate::learn::dataset::{Dataset, RecordedInput};
use crate::learn::diagnosis::rules::{combine_windows, decide_class};
use crate::learn::metrics::ConfusionMatrix;
use crate::learn::model::DiagnosisModel;
use crate::learn::recorded::{read_recordings, recorded_dataset};
use crate::learn::score::predict_rows;
use crate::learn::train::{fit_model, StageTimings};
use crate::learn::{LearnError, Progress, Stage, TrainingConfig};
use crate::recordings::Manifest;

/// One recording of a test group and what the fold's model said about it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecordingVerdict {
    /// The CSV file.
    pub file: String,
    /// Its label.
    pub label: String,
    /// Windows scored.
    pub windows: usize,
    /// Windows classified correctly.
    pub windows_right: usize,
    /// Class by majority of the window verdicts.
    pub majority: String,
    /// Class by the combined probabilities (the service's rule).
    pub combined: String,
}

/// One fold: the group tested and the scores on it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroupFold {
    /// The held-out group.
    pub group: String,
    /// Windows scored.
    pub windows: usize,
    /// Window accuracy.
    pub window_accuracy: f64,
    /// Recording accuracy, majority of windows.
    pub record_majority_accuracy: f64,
    /// Recording accuracy, combined probabilities.
    pub record_combined_accuracy: f64,
    /// Group cross-validated accuracy on the training groups (as training reports it).
    pub cv_accuracy: f64,
    /// Features the fold's model selected.
    pub selected: Vec<String>,
    /// Per recording.
    pub recordings: Vec<RecordingVerdict>,
}

/// All folds of one feature set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SetOutcome {
    /// `pst`, `statistics`, `indicators` or `all` (every enabled set).
    pub set: String,
    /// Features of the set per window.
    pub features: usize,
    /// One per group.
    pub folds: Vec<GroupFold>,
    /// Window accuracy over every fold's test windows.
    pub window_accuracy: f64,
    /// Lowest window accuracy of a fold.
    pub worst_window_accuracy: f64,
    /// Recording accuracy over all folds, majority of windows.
    pub record_majority_accuracy: f64,
    /// Recording accuracy over all folds, combined probabilities.
    pub record_combined_accuracy: f64,
    /// Per-window confusion matrix over all folds.
    pub window_confusion: ConfusionMatrix,
    /// Per-recording confusion matrix (combined probabilities) over all folds.
    pub record_confusion: ConfusionMatrix,
}

/// The whole leave-one-group-out evaluation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroupOutReport {
    /// Samples per window.
    pub window_samples: usize,
    /// Sample rate of the recordings (None: unknown, per-sample units).
    pub sample_rate_hz: Option<f64>,
    /// Recordings and windows in the dataset.
    pub recordings: usize,
    /// Windows in the dataset.
    pub windows: usize,
    /// The groups, in manifest order.
    pub groups: Vec<String>,
    /// Class names.
    pub classes: Vec<String>,
    /// One per feature set.
    pub sets: Vec<SetOutcome>,
    /// Wall-clock seconds.
    pub seconds: f64,
}

/// Leave one group out for every feature set the configuration enables (each alone, then all
/// together), with `config.recordings`' settings on `manifest`.
pub fn leave_one_group_out(
    config: &TrainingConfig,
    manifest: &Manifest,
    progress: &(dyn Fn(Progress) + Sync),
    cancel: &AtomicBool,
) -> Result<GroupOutReport, LearnError> {
    let t0 = Instant::now();
    let (effective, dataset) = group_dataset(config, manifest, cancel)?;
    let recorded = dataset
        .recorded
        .clone()
        .expect("recorded_dataset sets the recorded input");
    let classes: Vec<String> = effective.classes.iter().map(|c| c.name.clone()).collect();
    let folds = GroupFolds {
        config: &effective,
        recorded: &recorded,
        classes: &classes,
        cancel,
    };
    let sets = feature_set_columns(&dataset);
    let groups = recorded.group_names.len();
    let total = (sets.len() * groups) as f64;
    let mut outcomes = Vec::new();
    for (s, (set_name, columns)) in sets.iter().enumerate() {
        let fold_started = |g: usize| {
            progress(Progress {
                stage: Stage::Evaluating,
                fraction: (s * groups + g) as f64 / total,
            })
        };
        let base = restrict(&dataset, columns);
        outcomes.push(folds.set_outcome(set_name, &base, &fold_started)?);
    }
    progress(Progress {
        stage: Stage::Evaluating,
        fraction: 1.0,
    });
    Ok(GroupOutReport {
        window_samples: recorded.window_samples,
        sample_rate_hz: recorded.sample_rate_hz,
        recordings: dataset.runs.len(),
        windows: dataset.len(),
        groups: recorded.group_names.clone(),
        classes,
        sets: outcomes,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// The recordings read and their features extracted once (every set the configuration
/// enables), and the configuration [`fit_model`] is to use with them.
pub(crate) fn group_dataset(
    config: &TrainingConfig,
    manifest: &Manifest,
    cancel: &AtomicBool,
) -> Result<(TrainingConfig, Dataset), LearnError> {
    let mut config = config.clone();
    let source = config.recordings.clone().unwrap_or_default();
    config.recordings = Some(source.clone());
    config.validate()?;
    let recordings = read_recordings(manifest, &|_: Progress| {}, cancel)?;
    recorded_dataset(&config, &source, manifest, &recordings, &|_| {}, cancel)
}

/// The column subsets to evaluate: each enabled set alone, then all together when there is
/// more than one.
pub(crate) fn feature_set_columns(dataset: &Dataset) -> Vec<(String, Vec<usize>)> {
    let mut sets: Vec<(String, Vec<usize>)> = Vec::new();
    for (name, set) in [
        ("pst", FeatureSet::Pst),
        ("statistics", FeatureSet::Statistic),
        ("indicators", FeatureSet::Indicator),
    ] {
        let columns: Vec<usize> = (0..dataset.feature_sets.len())
            .filter(|&c| dataset.feature_sets[c] == set)
            .collect();
        if !columns.is_empty() {
            sets.push((name.to_owned(), columns));
        }
    }
    if sets.len() > 1 {
        sets.push(("all".to_owned(), (0..dataset.feature_names.len()).collect()));
    }
    sets
}

/// What every fold shares: the fitting configuration, the groups and files of the runs, the
/// class names.
struct GroupFolds<'a> {
    config: &'a TrainingConfig,
    recorded: &'a RecordedInput,
    classes: &'a [String],
    cancel: &'a AtomicBool,
}

/// Counts over all folds of one feature set.
struct SetTally {
    window_confusion: ConfusionMatrix,
    record_confusion: ConfusionMatrix,
    majority_right: usize,
    records: usize,
}

impl GroupFolds<'_> {
    /// Every group held out in turn on the dataset `base` of one feature set;
    /// `fold_started(g)` before group `g`.
    fn set_outcome(
        &self,
        set: &str,
        base: &Dataset,
        fold_started: &dyn Fn(usize),
    ) -> Result<SetOutcome, LearnError> {
        let mut tally = SetTally {
            window_confusion: ConfusionMatrix::new(self.classes.to_vec()),
            record_confusion: ConfusionMatrix::new(self.classes.to_vec()),
            majority_right: 0,
            records: 0,
        };
        let mut folds = Vec::new();
        for g in 0..self.recorded.group_names.len() {
            fold_started(g);
            folds.push(self.fold(base, g, &mut tally)?);
        }
        Ok(SetOutcome {
            set: set.to_owned(),
            features: base.feature_names.len(),
            window_accuracy: tally.window_confusion.accuracy(),
            worst_window_accuracy: folds.iter().map(|f| f.window_accuracy).fold(1.0, f64::min),
            record_majority_accuracy: tally.majority_right as f64 / tally.records.max(1) as f64,
            record_combined_accuracy: tally.record_confusion.accuracy(),
            window_confusion: tally.window_confusion,
            record_confusion: tally.record_confusion,
            folds,
        })
    }

    /// One fold: group `g` held out, a model fitted on the others as in training, and its
    /// verdicts on the held-out recordings.
    fn fold(
        &self,
        base: &Dataset,
        g: usize,
        tally: &mut SetTally,
    ) -> Result<GroupFold, LearnError> {
        let mut data = base.clone();
        for (run, spec) in data.runs.iter_mut().enumerate() {
            spec.held_out = self.recorded.group_of_run[run] == g;
        }
        let outcome = fit_model(
            self.config,
            &data,
            &|_| {},
            self.cancel,
            Instant::now(),
            StageTimings::default(),
        )?;
        let model = &outcome.model;
        let verdicts = self.verdicts(model, &data, tally);
        let held = &model.payload().metrics.held_out;
        let fold_records = verdicts.len().max(1) as f64;
        let right = |rule: fn(&RecordingVerdict) -> &str| {
            verdicts.iter().filter(|v| rule(v) == v.label).count() as f64 / fold_records
        };
        Ok(GroupFold {
            group: self.recorded.group_names[g].clone(),
            windows: held.windows,
            window_accuracy: held.window_accuracy,
            record_majority_accuracy: right(|v| v.majority.as_str()),
            record_combined_accuracy: right(|v| v.combined.as_str()),
            cv_accuracy: model.payload().metrics.cv_accuracy,
            selected: outcome.report.selected.clone(),
            recordings: verdicts,
        })
    }

    /// The fold model's verdicts on every held-out recording, by both rules, counted into
    /// `tally`.
    fn verdicts(
        &self,
        model: &DiagnosisModel,
        data: &Dataset,
        tally: &mut SetTally,
    ) -> Vec<RecordingVerdict> {
        let classes = self.classes;
        let healthy = model.healthy_class();
        let rows = data.rows_where(|r, _| r.held_out);
        let predictions = predict_rows(model, data, &rows);
        let mut verdicts = Vec::new();
        for run in (0..data.runs.len()).filter(|&r| data.runs[r].held_out) {
            let Some(truth) = data.runs[run].class else {
                continue;
            };
            let mine: Vec<&[f64]> = predictions
                .iter()
                .filter(|p| p.run == run)
                .map(|p| p.probabilities.as_slice())
                .collect();
            let mut votes = vec![0usize; classes.len()];
            for p in &mine {
                let (c, _) = decide_class(p, healthy);
                votes[c] += 1;
                tally.window_confusion.add(truth, c);
            }
            // Ties go to the lower class index (healthy first).
            let majority = (0..classes.len())
                .max_by_key(|&c| (votes[c], std::cmp::Reverse(c)))
                .unwrap_or(healthy);
            let (combined, _) = decide_class(&combine_windows(&mine, classes.len()), healthy);
            tally.record_confusion.add(truth, combined);
            tally.majority_right += usize::from(majority == truth);
            tally.records += 1;
            verdicts.push(RecordingVerdict {
                file: self.recorded.files[run].clone(),
                label: classes[truth].clone(),
                windows: mine.len(),
                windows_right: votes[truth],
                majority: classes[majority].clone(),
                combined: classes[combined].clone(),
            });
        }
        verdicts
    }
}
