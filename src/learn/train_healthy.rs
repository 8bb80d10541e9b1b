//! Training a healthy-only model (issue 16): the healthy training windows in, a scorer, its
//! alarm threshold and the rates it reached out.
//!
//! Stages, after the dataset is extracted as for a classifier ([`super::train`](mod@super::train)):
//! 1. `selection`: the columns [`HealthyOnlyConfig::features`] names, on every channel;
//! 2. `grid_search` (here: calibration): out-of-fold scores of the healthy training windows,
//!    folds by run or recording group, each fold's scorer and median/MAD standardiser fitted
//!    without it; the threshold is their quantile for the target false-alarm rate;
//! 3. `evaluating`: the final standardiser and scorer on every healthy training window, then the
//!    held-out healthy runs and every faulty run (none fitted on) scored as diagnosis scores them
//!    (a record alarms when its median window score is above the threshold).

use std::sync::atomic::AtomicBool;
use std::time::Instant;

use ndarray::Array2;

use super::config::{HealthyOnlyConfig, TrainingConfig};
use super::dataset::{Dataset, RunSpec};
use super::diagnosis::rules::median;
use super::folds::group_k_fold;
use super::grid::GridPoint;
use super::metrics::{ConfusionMatrix, ModelMetrics, SetMetrics};
use super::model::DiagnosisModel;
use super::model_file::{
    DepthModel, FaultDetection, HealthyOnlyHeldOut, HealthyOnlyModel, HealthyOnlySummary,
    ModelPayload, OtherAnomaly, PhysicsMeasured, TrainingSummary,
};
use super::novelty::{
    fit_standardised, roc_auc, share_above, threshold_for_rate, Gaussian, NoveltyScorer,
};
use super::physics_opinion::CrackSignatures;
use super::scaler::Standardiser;
use super::scenario::{extract_dataset, plan_runs, simulate_runs};
use super::svm::SvmHyper;
use super::trained::{
    column_ranges, contract_of, distinct, rfc3339, version_of, StageTimings, TrainOutcome,
    TrainingReport,
};
use super::{check_cancel, LearnError, Progress, Stage};

/// The verdict labels of a healthy-only model's confusion matrix.
pub const HEALTHY_ONLY_LABELS: [&str; 2] = ["healthy", "anomalous"];

/// Fits a healthy-only model on `dataset` (see the module docs); `config.healthy_only` is set.
pub fn fit_healthy_only(
    config: &TrainingConfig,
    h: &HealthyOnlyConfig,
    dataset: &Dataset,
    progress: &(dyn Fn(Progress) + Sync),
    cancel: &AtomicBool,
    t_start: Instant,
    mut timings: StageTimings,
) -> Result<TrainOutcome, LearnError> {
    let step = |stage: Stage, fraction: f64| progress(Progress { stage, fraction });
    step(Stage::Selection, 0.0);
    let columns = healthy_columns(h, dataset)?;
    let healthy = config.healthy_class();
    let train_rows = dataset.rows_where(|r, _| r.class == Some(healthy) && !r.held_out);
    let train_groups = distinct_groups(dataset, &train_rows);
    if train_groups < 2 {
        return Err(LearnError::Data(
            "a healthy-only model needs healthy training data from at least 2 runs or recording \
             groups (the threshold is set on the ones left out)"
                .into(),
        ));
    }
    let t = Instant::now();
    step(Stage::GridSearch, 0.0);
    let calibration = out_of_fold_scores(config, h, dataset, &columns, &train_rows, cancel)?;
    let threshold = threshold_for_rate(&calibration.scores, h.false_alarm_rate);
    timings.grid_search_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    step(Stage::Evaluating, 0.0);
    let (detector, z) = Detector::fit(h, dataset, &columns, &train_rows)?;
    check_cancel(cancel)?;
    let held_out = measure(config, dataset, &detector, threshold);
    step(Stage::Evaluating, 0.5);
    let physics = crack_signatures(config, dataset, &detector, &z)?;
    let physics_measured = physics
        .as_ref()
        .map(|p| measure_physics(config, h, dataset, &detector, p, threshold, cancel))
        .transpose()?;
    let out_of_fold_rate = share_above(&calibration.scores, threshold);
    let summary = HealthyOnlySummary {
        scorer: h.scorer,
        threshold,
        target_false_alarm_rate: h.false_alarm_rate,
        calibration_windows: calibration.scores.len(),
        calibration_folds: calibration.folds,
        out_of_fold_false_alarm_rate: out_of_fold_rate,
        held_out: held_out.summary,
        physics: physics_measured,
    };
    let (payload, created) = payload_of(
        config,
        dataset,
        &columns,
        detector.standardiser,
        HealthyOnlyModel {
            scorer: detector.scorer,
            summary,
            physics,
        },
        column_ranges(&z),
        held_out.metrics,
        train_rows.len(),
        train_groups,
    );
    let model = finish(payload, created)?;
    timings.evaluating_s = t.elapsed().as_secs_f64();
    timings.total_s = t_start.elapsed().as_secs_f64();
    step(Stage::Done, 1.0);
    let report = TrainingReport {
        model: model.model_ref(),
        timings,
        threads: rayon::current_num_threads(),
        runs: dataset.runs.len(),
        windows: dataset.len(),
        classifier_windows: train_rows.len(),
        features_total: dataset.feature_names.len(),
        candidates: Vec::new(),
        grid_candidates: Vec::new(),
        grid_selected: Vec::new(),
        chosen: GridPoint {
            c: 0.0,
            gamma_scale: 0.0,
            accuracy: 1.0 - out_of_fold_rate,
        },
        selected: model.payload().selected_features.clone(),
        depth_choice: None,
        metrics: model.payload().metrics.clone(),
    };
    Ok(TrainOutcome { model, report })
}

/// The dataset columns named by `h.features` (every column when it is empty); a name no
/// channel produces is an error naming what is there.
fn healthy_columns(h: &HealthyOnlyConfig, dataset: &Dataset) -> Result<Vec<usize>, LearnError> {
    let names = &dataset.feature_names;
    if h.features.is_empty() {
        return Ok((0..names.len()).collect());
    }
    let mut columns = Vec::new();
    for wanted in &h.features {
        let suffix = format!(".{wanted}");
        let found: Vec<usize> = (0..names.len())
            .filter(|&c| names[c].ends_with(&suffix))
            .collect();
        if found.is_empty() {
            let mut known: Vec<&str> = names
                .iter()
                .filter_map(|n| n.split_once('.').map(|(_, rest)| rest))
                .collect();
            known.sort_unstable();
            known.dedup();
            return Err(LearnError::Config(format!(
                "`healthy_only.features`: no channel has a feature `{wanted}` with these \
                 feature sets (for example: {})",
                known.iter().take(8).copied().collect::<Vec<_>>().join(", ")
            )));
        }
        columns.extend(found);
    }
    columns.sort_unstable();
    columns.dedup();
    Ok(columns)
}

fn distinct_groups(dataset: &Dataset, rows: &[usize]) -> usize {
    distinct(&rows.iter().map(|&r| dataset.group(r)).collect::<Vec<_>>())
}

/// The out-of-fold healthy scores the threshold is set from.
struct Calibration {
    scores: Vec<f64>,
    folds: usize,
}

fn out_of_fold_scores(
    config: &TrainingConfig,
    h: &HealthyOnlyConfig,
    dataset: &Dataset,
    columns: &[usize],
    rows: &[usize],
    cancel: &AtomicBool,
) -> Result<Calibration, LearnError> {
    let groups: Vec<usize> = rows.iter().map(|&r| dataset.group(r)).collect();
    let k = h.folds.min(distinct_groups(dataset, rows));
    let splits = group_k_fold(&groups, &vec![0; rows.len()], k, config.seed);
    let mut scores = Vec::with_capacity(rows.len());
    for split in &splits {
        check_cancel(cancel)?;
        let fit_rows: Vec<usize> = split.train.iter().map(|&i| rows[i]).collect();
        let (detector, _) = Detector::fit(h, dataset, columns, &fit_rows)?;
        scores.extend(split.test.iter().map(|&i| detector.score(dataset, rows[i])));
    }
    Ok(Calibration {
        scores,
        folds: splits.len(),
    })
}

/// The median/MAD standardiser and the scorer, fitted on some rows of a dataset's `columns`;
/// it scores the rows of any dataset with the same columns.
struct Detector<'d> {
    columns: &'d [usize],
    standardiser: Standardiser,
    scorer: NoveltyScorer,
}

impl<'d> Detector<'d> {
    /// Fitted on `rows`; also returns those rows standardised.
    fn fit(
        h: &HealthyOnlyConfig,
        dataset: &'d Dataset,
        columns: &'d [usize],
        rows: &[usize],
    ) -> Result<(Self, Array2<f64>), LearnError> {
        let raw = Array2::from_shape_fn((rows.len(), columns.len()), |(i, j)| {
            dataset.x[(rows[i], columns[j])]
        });
        let (standardiser, scorer, z) = fit_standardised(h.scorer, raw.view(), h.nu)?;
        let detector = Self {
            columns,
            standardiser,
            scorer,
        };
        Ok((detector, z))
    }

    /// A dataset row's selected features, standardised.
    fn standardised(&self, dataset: &Dataset, row: usize) -> Vec<f64> {
        let mut v: Vec<f64> = self.columns.iter().map(|&c| dataset.x[(row, c)]).collect();
        self.standardiser.apply(&mut v);
        v
    }

    /// A dataset row's anomaly score.
    fn score(&self, dataset: &Dataset, row: usize) -> f64 {
        self.scorer.score(&self.standardised(dataset, row))
    }

    /// A run's standardised windows, and whether it alarms (its median window score is above
    /// `threshold`).
    fn judge_run(
        &self,
        dataset: &Dataset,
        rows: &[usize],
        threshold: f64,
    ) -> (Vec<Vec<f64>>, bool) {
        let windows: Vec<Vec<f64>> = rows
            .iter()
            .map(|&r| self.standardised(dataset, r))
            .collect();
        let alarm = median(windows.iter().map(|w| self.scorer.score(w)).collect()) > threshold;
        (windows, alarm)
    }
}

/// The rows of each run of `dataset` that `keep` accepts (runs without a row left out), in
/// one pass over the rows.
fn runs_of(dataset: &Dataset, keep: impl Fn(&RunSpec) -> bool) -> Vec<Vec<usize>> {
    let mut by_run = vec![Vec::new(); dataset.runs.len()];
    for (row, &run) in dataset.run.iter().enumerate() {
        by_run[run].push(row);
    }
    dataset
        .runs
        .iter()
        .zip(by_run)
        .filter(|(r, rows)| keep(r) && !rows.is_empty())
        .map(|(_, rows)| rows)
        .collect()
}

/// What the held-out healthy runs and the faulty runs measured.
struct Measured {
    summary: HealthyOnlyHeldOut,
    metrics: SetMetrics,
}

/// Window scores and record verdicts of the held-out healthy runs and of every faulty run.
fn measure(
    config: &TrainingConfig,
    dataset: &Dataset,
    detector: &Detector<'_>,
    threshold: f64,
) -> Measured {
    let healthy = config.healthy_class();
    let per_class = |class: usize, held_out_only: bool| -> Vec<Vec<f64>> {
        runs_of(dataset, |r| {
            r.class == Some(class) && (r.held_out || !held_out_only)
        })
        .iter()
        .map(|rows| {
            rows.iter()
                .map(|&row| detector.score(dataset, row))
                .collect()
        })
        .collect()
    };
    let healthy_runs = per_class(healthy, true);
    let healthy_windows: Vec<f64> = healthy_runs.concat();
    let mut confusion = ConfusionMatrix::new(HEALTHY_ONLY_LABELS.map(String::from).to_vec());
    let mut records = [[0usize; 2]; 2];
    // Counts the windows and records of `runs` as of class `truth`; returns the records alarmed.
    let mut tally = |truth: usize, runs: &[Vec<f64>]| {
        let mut alarmed = 0;
        for s in runs {
            for &v in s {
                confusion.add(truth, usize::from(v > threshold));
            }
            let alarm = median(s.clone()) > threshold;
            records[truth][usize::from(alarm)] += 1;
            alarmed += usize::from(alarm);
        }
        alarmed
    };
    let healthy_alarmed = tally(0, &healthy_runs);
    let mut faulty = Vec::new();
    for (class, spec) in config.classes.iter().enumerate() {
        if class == healthy {
            continue;
        }
        let runs = per_class(class, false);
        if runs.is_empty() {
            continue;
        }
        let detected = tally(1, &runs);
        let windows: Vec<f64> = runs.concat();
        faulty.push(FaultDetection {
            class: spec.name.clone(),
            crack_depth_mm: spec.crack_depth_mm,
            windows: windows.len(),
            records: runs.len(),
            window_detection_rate: share_above(&windows, threshold),
            record_detection_rate: detected as f64 / runs.len() as f64,
            window_auc: (!healthy_windows.is_empty()).then(|| roc_auc(&healthy_windows, &windows)),
        });
    }
    let record_total: usize = records.iter().flatten().sum();
    let record_accuracy = (records[0][0] + records[1][1]) as f64 / record_total.max(1) as f64;
    let window_accuracy = confusion.accuracy();
    let metrics = SetMetrics {
        runs: record_total,
        windows: confusion.total(),
        window_accuracy,
        record_accuracy,
        binary_window_accuracy: window_accuracy,
        binary_record_accuracy: record_accuracy,
        confusion,
        depth_mae_mm: None,
        record_depth_mae_mm: None,
    };
    let summary = HealthyOnlyHeldOut {
        healthy_windows: healthy_windows.len(),
        healthy_records: healthy_runs.len(),
        window_false_alarm_rate: (!healthy_windows.is_empty())
            .then(|| share_above(&healthy_windows, threshold)),
        record_false_alarm_rate: (!healthy_runs.is_empty())
            .then(|| healthy_alarmed as f64 / healthy_runs.len() as f64),
        faulty,
    };
    Measured { summary, metrics }
}

/// The signature of every simulated crack class: its training runs' standardised windows
/// against the healthy training windows `z` (`None` for recordings or a recipe without cracks).
fn crack_signatures(
    config: &TrainingConfig,
    dataset: &Dataset,
    detector: &Detector<'_>,
    z: &Array2<f64>,
) -> Result<Option<CrackSignatures>, LearnError> {
    if dataset.recorded.is_some() {
        return Ok(None);
    }
    let healthy = Gaussian::fit_screened(z.view())?;
    let by_depth: Vec<(f64, Vec<Vec<f64>>, usize)> = config
        .classes
        .iter()
        .enumerate()
        .filter_map(|(class, spec)| {
            let depth = spec.crack_depth_mm.filter(|&d| d > 0.0)?;
            let runs = runs_of(dataset, |r| r.class == Some(class) && !r.held_out);
            let rows = runs
                .concat()
                .into_iter()
                .map(|r| detector.standardised(dataset, r));
            Some((depth, rows.collect(), runs.len()))
        })
        .collect();
    Ok(CrackSignatures::new(healthy, &by_depth))
}

/// How far outside the trained operating ranges the non-crack anomalies run: speed and load
/// 20 to 40 % above each range's top.
const OFF_RANGE: [f64; 2] = [1.2, 1.4];

/// Runs of the non-crack anomaly the second opinion is measured on.
const OFF_RANGE_RUNS: usize = 8;

/// The second opinion on the held-out crack runs, and on healthy runs outside the operating
/// ranges simulated here (an anomaly that is not a crack).
fn measure_physics(
    config: &TrainingConfig,
    h: &HealthyOnlyConfig,
    dataset: &Dataset,
    detector: &Detector<'_>,
    signatures: &CrackSignatures,
    threshold: f64,
    cancel: &AtomicBool,
) -> Result<PhysicsMeasured, LearnError> {
    let healthy = config.healthy_class();
    let mut errors = Vec::new();
    let (mut alarmed, mut consistent) = (0, 0);
    for (class, spec) in config.classes.iter().enumerate() {
        let Some(depth) = spec.crack_depth_mm.filter(|&d| d > 0.0) else {
            continue;
        };
        for rows in runs_of(dataset, |r| r.class == Some(class) && r.held_out) {
            let (windows, alarm) = detector.judge_run(dataset, &rows, threshold);
            if !alarm {
                continue;
            }
            alarmed += 1;
            let o = signatures.judge(&windows);
            if let Some(d) = o.crack_depth_mm.filter(|_| o.consistent_with_root_crack) {
                consistent += 1;
                errors.push((d - depth).abs());
            }
        }
    }
    let mut other_anomalies = Vec::new();
    for kind in [OtherKind::OffRange, OtherKind::Noisy] {
        let off = other_dataset(config, h, kind, cancel)?;
        let runs = runs_of(&off, |r| r.class == Some(healthy));
        let (mut other_alarmed, mut unlike) = (0, 0);
        for rows in &runs {
            let (windows, alarm) = detector.judge_run(&off, rows, threshold);
            if alarm {
                other_alarmed += 1;
                unlike += usize::from(!signatures.judge(&windows).consistent_with_root_crack);
            }
        }
        other_anomalies.push(OtherAnomaly {
            kind: kind.describe(),
            records: runs.len(),
            records_alarmed: other_alarmed,
            called_unlike: (other_alarmed > 0).then(|| unlike as f64 / other_alarmed as f64),
        });
    }
    let share = |k: usize, n: usize| (n > 0).then(|| k as f64 / n as f64);
    Ok(PhysicsMeasured {
        signature_depths_mm: signatures
            .signatures
            .iter()
            .map(|s| s.crack_depth_mm)
            .collect(),
        crack_records_alarmed: alarmed,
        crack_called_consistent: share(consistent, alarmed),
        crack_depth_mae_mm: (!errors.is_empty())
            .then(|| errors.iter().sum::<f64>() / errors.len() as f64),
        other_anomalies,
    })
}

/// The anomalies that are not cracks.
#[derive(Debug, Clone, Copy)]
enum OtherKind {
    /// Healthy, at speed and load beyond the trained ranges.
    OffRange,
    /// Healthy, in range, with sensor noise [`NOISY_SNR_DB`].
    Noisy,
}

/// The noisy anomaly's SNR: a sensor or cable gone bad.
const NOISY_SNR_DB: f64 = -5.0;

impl OtherKind {
    fn describe(self) -> String {
        match self {
            OtherKind::OffRange => format!(
                "healthy runs at speed and load {:.0}-{:.0} % above the trained ranges",
                100.0 * (OFF_RANGE[0] - 1.0),
                100.0 * (OFF_RANGE[1] - 1.0)
            ),
            OtherKind::Noisy => {
                format!("healthy runs in range with sensor noise at {NOISY_SNR_DB} dB SNR")
            }
        }
    }
}

/// [`OFF_RANGE_RUNS`] healthy runs of the recipe, anomalous as `kind` says.
fn other_dataset(
    config: &TrainingConfig,
    h: &HealthyOnlyConfig,
    kind: OtherKind,
    cancel: &AtomicBool,
) -> Result<Dataset, LearnError> {
    let mut off = config.clone();
    off.classes = vec![config.classes[config.healthy_class()].clone()];
    off.runs_per_class = OFF_RANGE_RUNS;
    off.held_out_fraction = 0.0;
    off.depth.enabled = false;
    off.depth.extra_runs = 0;
    off.seed = config.seed ^ 0x6f66_665f_7261_6e67;
    match kind {
        OtherKind::OffRange => {
            let beyond = |r: [f64; 2]| [r[1] * OFF_RANGE[0], r[1] * OFF_RANGE[1]];
            off.operating.speed_hz = beyond(config.operating.speed_hz);
            off.operating.load_nm = beyond(config.operating.load_nm);
        }
        OtherKind::Noisy => {
            off.variation.snr_db = vec![NOISY_SNR_DB];
            off.variation.clean_fraction = 0.0;
        }
    }
    off.healthy_only = Some(h.clone());
    let runs = plan_runs(&off);
    let records = simulate_runs(&off, &runs, &|_| {}, cancel)?;
    extract_dataset(&off, &runs, &records, &|_| {}, cancel)
}

/// The model file's content around the fitted detector.
#[allow(clippy::too_many_arguments)]
fn payload_of(
    config: &TrainingConfig,
    dataset: &Dataset,
    columns: &[usize],
    scaler: Standardiser,
    detector: HealthyOnlyModel,
    training_range: Vec<[f64; 2]>,
    held_out: SetMetrics,
    train_windows: usize,
    train_runs: usize,
) -> (ModelPayload, time::OffsetDateTime) {
    let (selected, input_contract) = contract_of(config, dataset, columns);
    let created = time::OffsetDateTime::now_utc();
    let cv_accuracy = 1.0 - detector.summary.out_of_fold_false_alarm_rate;
    let payload = ModelPayload {
        name: config.name.clone(),
        version: String::new(),
        created: rfc3339(created),
        classes: vec![config.classes[config.healthy_class()].clone()],
        input_contract,
        feature_config: config.features.clone(),
        selected_features: selected,
        scaler,
        classifier: None,
        healthy_only: Some(detector),
        depth: DepthModel::ClassWeighted,
        training: TrainingSummary {
            config: config.clone(),
            hyper: SvmHyper {
                c: 0.0,
                gamma: 0.0,
                tolerance: config.svm.tolerance,
            },
            gamma_scale: 0.0,
            train_runs,
            train_windows,
            support_vectors: 0,
        },
        metrics: ModelMetrics {
            held_out,
            cv_accuracy,
            selection_path: Vec::new(),
        },
        feature_fingerprint: Vec::new(),
        training_range,
    };
    (payload, created)
}

/// Fingerprint, version and the checks of a loaded model.
fn finish(
    mut payload: ModelPayload,
    created: time::OffsetDateTime,
) -> Result<DiagnosisModel, LearnError> {
    let model = DiagnosisModel::from_payload_unchecked(payload.clone())
        .map_err(|e| LearnError::Data(format!("the fitted model is inconsistent: {e}")))?;
    payload.feature_fingerprint = model.fingerprint();
    payload.version = version_of(&payload, created);
    DiagnosisModel::from_payload(payload)
        .map_err(|e| LearnError::Data(format!("the fitted model is inconsistent: {e}")))
}
