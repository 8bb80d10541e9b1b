//! Training a healthy-only model (issue 16): the healthy training windows in, a scorer, its
//! alarm threshold and the rates it reached out.
//!
//! Stages, after the dataset is extracted as for a classifier ([`super::train`]):
//! 1. `selection`: the columns [`HealthyOnlyConfig::features`] names, on every channel;
//! 2. `grid_search` (here: calibration): out-of-fold scores of the healthy training windows,
//!    folds by run or recording group, each fold's scorer and median/MAD standardiser fitted
//!    without it; the threshold is their quantile for the target false-alarm rate;
//! 3. `evaluating`: the final standardiser and scorer on every healthy training window, then the
//!    held-out healthy runs and every faulty run (none fitted on) scored as diagnosis scores them
//!    (a record alarms when its median window score is above the threshold).

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use ndarray::Array2;

use super::config::{HealthyOnlyConfig, TrainingConfig};
use super::dataset::Dataset;
use super::dataset::RunSpec;
use super::diagnosis::rules::median;
use super::folds::group_k_fold;
use super::grid::GridPoint;
use super::metrics::{ConfusionMatrix, ModelMetrics, SetMetrics};
use super::model::DiagnosisModel;
use super::model_file::{
    DepthModel, FaultDetection, HealthyOnlyHeldOut, HealthyOnlyModel, HealthyOnlySummary,
    ModelPayload, OtherAnomaly, PhysicsMeasured, TrainingSummary,
};
use super::novelty::{robust_standardiser, roc_auc, threshold_for_rate, Gaussian, NoveltyScorer};
use super::physics_opinion::CrackSignatures;
use super::scaler::Standardiser;
use super::scenario::{extract_dataset, plan_runs, simulate_runs};
use super::svm::SvmHyper;
use super::trained::{simulated_contract, version_of, StageTimings, TrainOutcome, TrainingReport};
use super::{LearnError, ModelRef, Progress, Stage};
use crate::features::FeatureSet;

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
    if distinct_groups(dataset, &train_rows) < 2 {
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
    let (standardiser, scorer, z) = fit_scorer(h, dataset, &columns, &train_rows)?;
    let training_range = column_ranges(&z);
    check_cancel(cancel)?;
    let score_row = |row: usize| {
        let mut v: Vec<f64> = columns.iter().map(|&c| dataset.x[(row, c)]).collect();
        standardiser.apply(&mut v);
        scorer.score(&v)
    };
    let held_out = measure(config, dataset, threshold, &score_row);
    step(Stage::Evaluating, 0.5);
    let standardised = |row: usize| {
        let mut v: Vec<f64> = columns.iter().map(|&c| dataset.x[(row, c)]).collect();
        standardiser.apply(&mut v);
        v
    };
    let physics = crack_signatures(config, dataset, &z, &standardised)?;
    let physics_measured = match &physics {
        Some(signatures) => Some(measure_physics(
            config,
            h,
            dataset,
            signatures,
            threshold,
            &PhysicsInputs {
                columns: &columns,
                standardiser: &standardiser,
                scorer: &scorer,
            },
            cancel,
        )?),
        None => None,
    };
    let summary = HealthyOnlySummary {
        scorer: h.scorer,
        threshold,
        target_false_alarm_rate: h.false_alarm_rate,
        calibration_windows: calibration.scores.len(),
        calibration_folds: calibration.folds,
        out_of_fold_false_alarm_rate: share_above(&calibration.scores, threshold),
        held_out: held_out.summary,
        physics: physics_measured,
    };
    let (payload, created) = payload_of(
        config,
        dataset,
        &columns,
        standardiser,
        HealthyOnlyModel {
            scorer,
            summary,
            physics,
        },
        training_range,
        held_out.metrics,
        train_rows.len(),
        distinct_groups(dataset, &train_rows),
    );
    let model = finish(payload, created)?;
    timings.evaluating_s = t.elapsed().as_secs_f64();
    timings.total_s = t_start.elapsed().as_secs_f64();
    step(Stage::Done, 1.0);
    let report = TrainingReport {
        model: ModelRef {
            name: model.name().to_owned(),
            version: model.version().to_owned(),
        },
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
            accuracy: 1.0 - share_above(&calibration.scores, threshold),
        },
        selected: model.payload().selected_features.clone(),
        depth_choice: None,
        metrics: model.payload().metrics.clone(),
    };
    Ok(TrainOutcome { model, report })
}

fn check_cancel(cancel: &AtomicBool) -> Result<(), LearnError> {
    if cancel.load(Ordering::Relaxed) {
        Err(LearnError::Cancelled)
    } else {
        Ok(())
    }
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
    let mut g: Vec<usize> = rows.iter().map(|&r| dataset.group(r)).collect();
    g.sort_unstable();
    g.dedup();
    g.len()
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
        let (standardiser, scorer, _) = fit_scorer(h, dataset, columns, &fit_rows)?;
        for &i in &split.test {
            let mut v: Vec<f64> = columns.iter().map(|&c| dataset.x[(rows[i], c)]).collect();
            standardiser.apply(&mut v);
            scores.push(scorer.score(&v));
        }
    }
    Ok(Calibration {
        scores,
        folds: splits.len(),
    })
}

/// The median/MAD standardiser and the scorer fitted on `rows`, and the standardised rows.
fn fit_scorer(
    h: &HealthyOnlyConfig,
    dataset: &Dataset,
    columns: &[usize],
    rows: &[usize],
) -> Result<(Standardiser, NoveltyScorer, Array2<f64>), LearnError> {
    let raw = Array2::from_shape_fn((rows.len(), columns.len()), |(i, j)| {
        dataset.x[(rows[i], columns[j])]
    });
    let standardiser = robust_standardiser(raw.view());
    let all: Vec<usize> = (0..rows.len()).collect();
    let every: Vec<usize> = (0..columns.len()).collect();
    let z = standardiser.transform_rows(raw.view(), &all, &every);
    let scorer = h.scorer.fit(z.view(), h.nu)?;
    Ok((standardiser, scorer, z))
}

fn column_ranges(z: &Array2<f64>) -> Vec<[f64; 2]> {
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

fn share_above(scores: &[f64], threshold: f64) -> f64 {
    scores.iter().filter(|&&s| s > threshold).count() as f64 / scores.len().max(1) as f64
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
    threshold: f64,
    score_row: &dyn Fn(usize) -> f64,
) -> Measured {
    let healthy = config.healthy_class();
    let per_class = |class: usize, held_out_only: bool| -> Vec<Vec<f64>> {
        dataset
            .runs
            .iter()
            .enumerate()
            .filter(|(_, r)| r.class == Some(class) && (r.held_out || !held_out_only))
            .map(|(run, _)| {
                (0..dataset.len())
                    .filter(|&row| dataset.run[row] == run)
                    .map(score_row)
                    .collect::<Vec<f64>>()
            })
            .filter(|s| !s.is_empty())
            .collect()
    };
    let healthy_runs = per_class(healthy, true);
    let healthy_windows: Vec<f64> = healthy_runs.concat();
    let record_alarms = |runs: &[Vec<f64>]| {
        runs.iter()
            .filter(|s| median(s.to_vec()) > threshold)
            .count()
    };
    let mut confusion = ConfusionMatrix::new(HEALTHY_ONLY_LABELS.map(String::from).to_vec());
    let mut records = [[0usize; 2]; 2];
    let mut tally = |truth: usize, runs: &[Vec<f64>]| {
        for s in runs {
            for &v in s {
                confusion.add(truth, usize::from(v > threshold));
            }
            records[truth][usize::from(median(s.clone()) > threshold)] += 1;
        }
    };
    tally(0, &healthy_runs);
    let mut faulty = Vec::new();
    for (class, spec) in config.classes.iter().enumerate() {
        if class == healthy {
            continue;
        }
        let runs = per_class(class, false);
        if runs.is_empty() {
            continue;
        }
        tally(1, &runs);
        let windows: Vec<f64> = runs.concat();
        faulty.push(FaultDetection {
            class: spec.name.clone(),
            crack_depth_mm: spec.crack_depth_mm,
            windows: windows.len(),
            records: runs.len(),
            window_detection_rate: share_above(&windows, threshold),
            record_detection_rate: record_alarms(&runs) as f64 / runs.len() as f64,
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
            .then(|| record_alarms(&healthy_runs) as f64 / healthy_runs.len() as f64),
        faulty,
    };
    Measured { summary, metrics }
}

/// The signature of every simulated crack class: its training runs' standardised windows
/// against the healthy training windows `z` (`None` for recordings or a recipe without cracks).
fn crack_signatures(
    config: &TrainingConfig,
    dataset: &Dataset,
    z: &Array2<f64>,
    standardised: &dyn Fn(usize) -> Vec<f64>,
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
            let rows = dataset.rows_where(|r, _| r.class == Some(class) && !r.held_out);
            let runs = {
                let mut runs: Vec<usize> = rows.iter().map(|&r| dataset.run[r]).collect();
                runs.dedup();
                runs.len()
            };
            Some((depth, rows.into_iter().map(standardised).collect(), runs))
        })
        .collect();
    Ok(CrackSignatures::new(healthy, &by_depth))
}

/// What the physics measurement scores records with.
struct PhysicsInputs<'a> {
    columns: &'a [usize],
    standardiser: &'a Standardiser,
    scorer: &'a NoveltyScorer,
}

impl PhysicsInputs<'_> {
    /// The standardised windows of each run of `dataset` that `keep` accepts.
    fn runs(&self, dataset: &Dataset, keep: impl Fn(&RunSpec) -> bool) -> Vec<Vec<Vec<f64>>> {
        dataset
            .runs
            .iter()
            .enumerate()
            .filter(|(_, r)| keep(r))
            .map(|(run, _)| {
                (0..dataset.len())
                    .filter(|&row| dataset.run[row] == run)
                    .map(|row| {
                        let mut v: Vec<f64> =
                            self.columns.iter().map(|&c| dataset.x[(row, c)]).collect();
                        self.standardiser.apply(&mut v);
                        v
                    })
                    .collect::<Vec<_>>()
            })
            .filter(|w| !w.is_empty())
            .collect()
    }

    fn alarms(&self, windows: &[Vec<f64>], threshold: f64) -> bool {
        median(windows.iter().map(|w| self.scorer.score(w)).collect()) > threshold
    }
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
    signatures: &CrackSignatures,
    threshold: f64,
    inputs: &PhysicsInputs<'_>,
    cancel: &AtomicBool,
) -> Result<PhysicsMeasured, LearnError> {
    let healthy = config.healthy_class();
    let mut errors = Vec::new();
    let (mut alarmed, mut consistent) = (0, 0);
    for (class, spec) in config.classes.iter().enumerate() {
        let Some(depth) = spec.crack_depth_mm.filter(|&d| d > 0.0) else {
            continue;
        };
        for windows in inputs.runs(dataset, |r| r.class == Some(class) && r.held_out) {
            if !inputs.alarms(&windows, threshold) {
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
        let runs = inputs.runs(&off, |r| r.class == Some(healthy));
        let (mut other_alarmed, mut unlike) = (0, 0);
        for windows in &runs {
            if inputs.alarms(windows, threshold) {
                other_alarmed += 1;
                unlike += usize::from(!signatures.judge(windows).consistent_with_root_crack);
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
    let selected: Vec<String> = columns
        .iter()
        .map(|&c| dataset.feature_names[c].clone())
        .collect();
    let uses_indicators = columns
        .iter()
        .any(|&c| dataset.feature_sets[c] == FeatureSet::Indicator);
    let input_contract = match &dataset.recorded {
        Some(recorded) => recorded.contract(&selected, uses_indicators),
        None => simulated_contract(config, &selected, uses_indicators),
    };
    let created = time::OffsetDateTime::now_utc();
    let cv_accuracy = 1.0 - detector.summary.out_of_fold_false_alarm_rate;
    let payload = ModelPayload {
        name: config.name.clone(),
        version: String::new(),
        created: created
            .format(&time::format_description::well_known::Rfc3339)
            .unwrap_or_default(),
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
