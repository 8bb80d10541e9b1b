//! Healthy-only detection measured on labelled recordings (`gearbox-diag evaluate --novelty`):
//! train on the healthy recordings of some groups (loads), test on every other group's healthy
//! and faulty recordings, for each feature set and scorer of [`crate::learn::novelty`].
//!
//! The threshold never sees a faulty window or a test group: it is set by leaving each training
//! group out in turn (fit on the others' healthy windows, score the one left out) and taking
//! the quantile of those held-out scores that the target false-alarm rate allows; the final
//! scorer is then fitted on every training group. A recording alarms when the median of its
//! window scores exceeds the threshold. Beside the feature sets, `stat16` is the baseline the
//! issue names: RMS, kurtosis, crest factor and peak-to-peak per channel (16 for 4 sensors).

use std::sync::atomic::{AtomicBool, Ordering};

use ndarray::{Array2, Axis};
use serde::Serialize;

use super::groups::{feature_set_columns, group_dataset};
use crate::learn::config::TrainingConfig;
use crate::learn::dataset::Dataset;
use crate::learn::novelty::{
    fit_standardised, roc_auc, share_above, threshold_for_rate, ScorerKind,
};
use crate::learn::LearnError;
use crate::recordings::Manifest;

/// The statistics of the baseline, per channel.
const BASELINE_STATISTICS: [&str; 4] = ["rms", "kurtosis", "crest_factor", "peak_to_peak"];

/// Share of training windows the one-class SVM may leave outside.
const OCSVM_NU: f64 = 0.02;

/// What to measure.
#[derive(Debug, Clone)]
pub struct NoveltyProtocol {
    /// Groups whose healthy recordings are the training data.
    pub train_groups: Vec<String>,
    /// Target false-alarm rate per window (e.g. 0.01).
    pub false_alarm_rate: f64,
}

/// The scores of one scorer on one feature set.
#[derive(Debug, Clone, Serialize)]
pub struct NoveltyOutcome {
    /// Feature set (`stat16`, `pst`, `statistics`, `all`).
    pub set: String,
    /// Scorer ([`ScorerKind::name`]).
    pub scorer: String,
    /// How the threshold was set: `leave_group_out` (each training group scored by a fit on the
    /// others) or `interleaved` (every other window of each training recording scored by a fit
    /// on the rest).
    pub calibration: String,
    /// Features used.
    pub features: usize,
    /// The alarm threshold.
    pub threshold: f64,
    /// Held-out (leave-one-training-group-out) healthy windows above the threshold.
    pub calibration_false_alarm_rate: f64,
    /// Healthy windows of the test groups above the threshold.
    pub test_false_alarm_rate: f64,
    /// Faulty windows of the test groups above the threshold.
    pub window_detection_rate: f64,
    /// ROC AUC, test healthy against test faulty windows.
    pub window_auc: f64,
    /// Faulty test recordings whose median window score is above the threshold.
    pub recordings_detected: usize,
    /// Faulty test recordings.
    pub faulty_recordings: usize,
    /// Healthy test recordings that alarmed.
    pub healthy_recordings_alarmed: usize,
    /// Healthy test recordings.
    pub healthy_recordings: usize,
}

/// The whole measurement.
#[derive(Debug, Clone, Serialize)]
pub struct NoveltyReport {
    /// Training groups.
    pub train_groups: Vec<String>,
    /// Test groups.
    pub test_groups: Vec<String>,
    /// Samples per window.
    pub window_samples: usize,
    /// Target false-alarm rate per window.
    pub false_alarm_rate: f64,
    /// One per feature set and scorer.
    pub outcomes: Vec<NoveltyOutcome>,
}

/// Which rows play which part.
struct Split {
    /// Healthy rows of each training group.
    train_by_group: Vec<Vec<usize>>,
    /// Test rows, healthy and faulty.
    test_healthy: Vec<usize>,
    test_faulty: Vec<usize>,
    /// Test runs with their rows and whether they are faulty.
    test_runs: Vec<(Vec<usize>, bool)>,
    test_groups: Vec<String>,
}

/// Measures healthy-only detection on the recordings of `manifest` (features as `config` says).
pub fn evaluate_novelty(
    config: &TrainingConfig,
    manifest: &Manifest,
    protocol: &NoveltyProtocol,
    cancel: &AtomicBool,
) -> Result<NoveltyReport, LearnError> {
    let (_, dataset) = group_dataset(config, manifest, cancel)?;
    let split = split_rows(&dataset, protocol)?;
    let mut sets = vec![("stat16".to_owned(), baseline_columns(&dataset))];
    sets.extend(feature_set_columns(&dataset));
    let mut outcomes = Vec::new();
    for (set, columns) in &sets {
        for scorer in ScorerKind::ALL {
            if cancel.load(Ordering::Relaxed) {
                return Err(LearnError::Cancelled);
            }
            let x = dataset.x.select(Axis(1), columns);
            for calibration in [Calibration::LeaveGroupOut, Calibration::Interleaved] {
                let held_out = calibration.held_out_scores(scorer, &x, &split)?;
                outcomes.push(measure(
                    set,
                    scorer,
                    calibration,
                    &held_out,
                    &x,
                    &split,
                    protocol,
                )?);
            }
        }
    }
    Ok(NoveltyReport {
        train_groups: protocol.train_groups.clone(),
        test_groups: split.test_groups,
        window_samples: dataset.recorded.as_ref().map_or(0, |r| r.window_samples),
        false_alarm_rate: protocol.false_alarm_rate,
        outcomes,
    })
}

/// The baseline's columns: [`BASELINE_STATISTICS`] of every channel.
fn baseline_columns(dataset: &Dataset) -> Vec<usize> {
    (0..dataset.feature_names.len())
        .filter(|&c| {
            let name = &dataset.feature_names[c];
            BASELINE_STATISTICS
                .iter()
                .any(|s| name.ends_with(&format!(".stat.{s}")))
        })
        .collect()
}

fn split_rows(dataset: &Dataset, protocol: &NoveltyProtocol) -> Result<Split, LearnError> {
    let recorded = dataset
        .recorded
        .as_ref()
        .ok_or_else(|| LearnError::Config("healthy-only evaluation needs recordings".into()))?;
    for g in &protocol.train_groups {
        if !recorded.group_names.contains(g) {
            return Err(LearnError::Config(format!(
                "training group `{g}` is not in the manifest (groups: {})",
                recorded.group_names.join(", ")
            )));
        }
    }
    // Classes are the labels, the healthy one first (see recorded.rs).
    let healthy_class = 0;
    let is_train = |g: usize| protocol.train_groups.contains(&recorded.group_names[g]);
    let mut split = Split {
        train_by_group: vec![Vec::new(); protocol.train_groups.len()],
        test_healthy: Vec::new(),
        test_faulty: Vec::new(),
        test_runs: Vec::new(),
        test_groups: Vec::new(),
    };
    for (run, spec) in dataset.runs.iter().enumerate() {
        let rows: Vec<usize> = (0..dataset.len())
            .filter(|&r| dataset.run[r] == run)
            .collect();
        let group = recorded.group_of_run[run];
        let healthy = spec.class == Some(healthy_class);
        if is_train(group) {
            if healthy {
                let name = &recorded.group_names[group];
                let k = protocol
                    .train_groups
                    .iter()
                    .position(|g| g == name)
                    .unwrap_or(0);
                split.train_by_group[k].extend(&rows);
            }
            continue;
        }
        let name = recorded.group_names[group].clone();
        if !split.test_groups.contains(&name) {
            split.test_groups.push(name);
        }
        if healthy {
            split.test_healthy.extend(&rows);
        } else {
            split.test_faulty.extend(&rows);
        }
        split.test_runs.push((rows, !healthy));
    }
    if split
        .train_by_group
        .iter()
        .filter(|g| !g.is_empty())
        .count()
        < 2
    {
        return Err(LearnError::Config(
            "healthy-only evaluation needs healthy recordings in at least 2 training groups \
             (the threshold is set by leaving each out)"
                .into(),
        ));
    }
    Ok(split)
}

/// A fitted scorer: a raw feature row to its anomaly score.
type ScoreFn = Box<dyn Fn(&[f64]) -> f64>;

/// Fits `scorer` on `rows` of `x` (standardised by their median and MAD) and returns the
/// scoring function of a raw row.
fn fit_scorer(scorer: ScorerKind, x: &Array2<f64>, rows: &[usize]) -> Result<ScoreFn, LearnError> {
    let train = x.select(Axis(0), rows);
    let (standardiser, model, _) = fit_standardised(scorer, train.view(), OCSVM_NU)?;
    Ok(Box::new(move |r| {
        let mut v = r.to_vec();
        standardiser.apply(&mut v);
        model.score(&v)
    }))
}

fn scores(x: &Array2<f64>, rows: &[usize], score: &dyn Fn(&[f64]) -> f64) -> Vec<f64> {
    rows.iter().map(|&r| score(&x.row(r).to_vec())).collect()
}

/// Where the held-out healthy scores that set the threshold come from.
#[derive(Debug, Clone, Copy)]
enum Calibration {
    /// Each training group scored by a fit on the other groups: includes the shift between
    /// operating points, as an unseen load brings it.
    LeaveGroupOut,
    /// Every other window of every training recording scored by a fit on the remaining windows:
    /// only the variation within the operating points trained on.
    Interleaved,
}

impl Calibration {
    fn name(self) -> &'static str {
        match self {
            Calibration::LeaveGroupOut => "leave_group_out",
            Calibration::Interleaved => "interleaved",
        }
    }

    fn held_out_scores(
        self,
        scorer: ScorerKind,
        x: &Array2<f64>,
        split: &Split,
    ) -> Result<Vec<f64>, LearnError> {
        let mut held_out = Vec::new();
        match self {
            Calibration::LeaveGroupOut => {
                for (k, rows) in split.train_by_group.iter().enumerate() {
                    if rows.is_empty() {
                        continue;
                    }
                    let others: Vec<usize> = split
                        .train_by_group
                        .iter()
                        .enumerate()
                        .filter(|&(j, _)| j != k)
                        .flat_map(|(_, r)| r.iter().copied())
                        .collect();
                    let score = fit_scorer(scorer, x, &others)?;
                    held_out.extend(scores(x, rows, &*score));
                }
            }
            Calibration::Interleaved => {
                let all: Vec<usize> = split.train_by_group.concat();
                for parity in 0..2 {
                    let side = |keep: bool| -> Vec<usize> {
                        all.iter()
                            .enumerate()
                            .filter(|(i, _)| (i % 2 == parity) == keep)
                            .map(|(_, &r)| r)
                            .collect()
                    };
                    let (fit, test) = (side(false), side(true));
                    let score = fit_scorer(scorer, x, &fit)?;
                    held_out.extend(scores(x, &test, &*score));
                }
            }
        }
        Ok(held_out)
    }
}

/// Sets the threshold from `held_out` healthy scores, then fits on every training group and
/// scores the test groups.
fn measure(
    set: &str,
    scorer: ScorerKind,
    calibration: Calibration,
    held_out: &[f64],
    x: &Array2<f64>,
    split: &Split,
    protocol: &NoveltyProtocol,
) -> Result<NoveltyOutcome, LearnError> {
    let threshold = threshold_for_rate(held_out, protocol.false_alarm_rate);
    let all_train: Vec<usize> = split.train_by_group.concat();
    let score = fit_scorer(scorer, x, &all_train)?;
    let healthy = scores(x, &split.test_healthy, &*score);
    let faulty = scores(x, &split.test_faulty, &*score);
    let (mut detected, mut faulty_runs, mut alarmed, mut healthy_runs) = (0, 0, 0, 0);
    for (rows, is_faulty) in &split.test_runs {
        let mut s = scores(x, rows, &*score);
        s.sort_by(f64::total_cmp);
        let alarm = s.get(s.len() / 2).is_some_and(|&m| m > threshold);
        if *is_faulty {
            faulty_runs += 1;
            detected += usize::from(alarm);
        } else {
            healthy_runs += 1;
            alarmed += usize::from(alarm);
        }
    }
    Ok(NoveltyOutcome {
        set: set.to_owned(),
        scorer: scorer.name().to_owned(),
        calibration: calibration.name().to_owned(),
        features: x.ncols(),
        threshold,
        calibration_false_alarm_rate: share_above(held_out, threshold),
        test_false_alarm_rate: share_above(&healthy, threshold),
        window_detection_rate: share_above(&faulty, threshold),
        window_auc: roc_auc(&healthy, &faulty),
        recordings_detected: detected,
        faulty_recordings: faulty_runs,
        healthy_recordings_alarmed: alarmed,
        healthy_recordings: healthy_runs,
    })
}
