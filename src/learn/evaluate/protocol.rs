//! The evaluation protocol behind `gearbox-diag evaluate`: a trained model against runs it has
//! never seen, and the paper's leaky protocol beside the fair one.
//!
//! 1. **Split comparison.** The model's training dataset is regenerated from the configuration
//!    stored in the model (same seed, bit for bit) and cross-validated with the model's features
//!    and hyperparameters three ways: the paper's setting (one deterministic run per class at the
//!    nominal operating point, windows dealt to folds at random), random-window folds over the
//!    varied runs, and group folds by run. The first two put near-copies of every test window in
//!    training; only the third is fair. (The features were selected by group cross-validation on
//!    these runs, so even the third is slightly optimistic; the fresh test runs below are not.)
//! 2. **Fresh test runs** from another seed, within the training ranges, clean: per-window and
//!    per-record accuracy, the all-class confusion matrix, and healthy-vs-crack matrices.
//! 3. **Noise**: the same runs with white noise at each SNR (signal variance over noise
//!    variance, per channel and record).
//! 4. **Operating points outside the training ranges**: speed and load each 0 to 10 % and 10 to
//!    20 % beyond either end of their range (the side drawn per run).
//! 5. **Crack depth**: runs at depths drawn uniformly over a range (default 0.5 to 3.5 mm),
//!    mean absolute error of the depth regressor per window and per record, and as served
//!    (0 when the verdict is healthy).
//! 6. **Feature sets**: Fisher scores of every feature on the training windows, and a model per
//!    set (PST, statistics, indicators alone: selection, grid and fit as in training), scored on
//!    the fresh clean runs and at 10 dB.
//! 7. **Diagnosis time** per window.
//! 8. **Speed not given exactly** ([`super::speed_errors`]): the fresh runs through
//!    `DiagnosisModel::diagnose` with the speed omitted or given a few per cent off, at clean,
//!    20, 10 and 5 dB.

use std::sync::atomic::AtomicBool;
use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::dynamics::OperatingPoint;
use crate::features::FeatureSet;
use crate::learn::config::{check_anti_alias_ranges, check_operating_ranges};
use crate::learn::config::{OperatingRanges, Range2, TrainingConfig};
use crate::learn::dataset::{Dataset, RunSpec};
use crate::learn::diagnosis::resample::{RateChange, MAX_RATIO, MAX_UP};
use crate::learn::diagnosis::rules::{combine_windows, decide_class, median};
use crate::learn::folds::{group_k_fold, random_window_folds, Split};
use crate::learn::grid::{grid_search, pick, StandardisedFolds};
use crate::learn::metrics::{ConfusionMatrix, SetMetrics};
use crate::learn::model::DiagnosisModel;
use crate::learn::ranking::fisher_scores;
use crate::learn::scenario::{
    add_gear_sidebands, add_noise, extract_dataset, plan_runs, simulate_runs, Record,
};
use crate::learn::score::{predict_rows, score_outcomes};
use crate::learn::svm::SvmHyper;
use crate::learn::train::{fit_model, ClassifierProblem, StageTimings};
use crate::learn::{LearnError, Progress, Stage};

use super::speed_errors::{speed_error_rows, SpeedErrorRow};

/// Settings of one evaluation; every field has a default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EvaluationConfig {
    /// Seed of the test runs (must differ from the training seed).
    pub seed: u64,
    /// Test runs per class.
    pub runs_per_class: usize,
    /// Length of each test record, s (windows of a record are combined per record).
    pub record_s: f64,
    /// SNRs of the noise sweep, dB.
    pub snr_db: Vec<f64>,
    /// Depth runs at uniform depths over `depth_range_mm`.
    pub depth_runs: usize,
    /// Range of the depth runs, mm (`None`: the range the model's depth regressor was trained
    /// on, so a larger pair is tested on its own depths).
    pub depth_range_mm: Option<[f64; 2]>,
    /// Folds of the split comparison.
    pub folds: usize,
    /// Length of the paper-protocol run per class, s.
    pub paper_record_s: f64,
    /// Fit and score one model per feature set (the slowest part).
    pub per_set_models: bool,
    /// Section 1, the paper's split against a fair one: cross-validated SVMs over every window
    /// of the model's training runs, simulated again. Its cost grows with the square of the
    /// windows, so with a recipe of long records (4 s: 80 windows a run) it outlasts the rest.
    pub split_comparison: bool,
    /// Diagnose the fresh runs with the speed omitted or off (section 8).
    pub speed_errors: bool,
    /// The test records' acquisition chain when it is not the model's recipe's: another DAQ's
    /// anti-alias filter, each run drawing one from these ranges (`None`: the recipe's).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub acquisition: Option<AcquisitionRanges>,
    /// The test runs' speeds and loads when they are not the recipe's: a plant running slower,
    /// faster or harder than the model was trained for (`None`: the recipe's ranges).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub operating: Option<OperatingOverride>,
    /// The simulator's lowest internal rate for the test runs when it is not the recipe's, Hz
    /// (`min_internal_rate_hz`; the shipped recipe's 120 kHz): the same gear integrated with
    /// another step, which a model that learnt the gear and not the integrator answers alike.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub internal_rate_hz: Option<f64>,
    /// Share of the noisy test runs whose noise passes their anti-alias filter, as a real
    /// sensor's does, when it is not the recipe's (`variation.filtered_noise_fraction`; 1: all).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub filtered_noise_fraction: Option<f64>,
    /// Sidebands at the gear shaft's orders beside the first mesh harmonics of every
    /// constant-speed test record of section 8 alone (`evaluate --speed-errors-only`; its
    /// drifting records keep none), each line this share of the channel's power
    /// ([`crate::learn::scenario::add_gear_sidebands`]), as a real pair's eccentricity and
    /// run-out put there and the simulator does not (`None`: none).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gear_sideband_share: Option<f64>,
}

/// Operating ranges of the test runs; a range left out is the recipe's.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OperatingOverride {
    /// Input (pinion) shaft speed, Hz.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub speed_hz: Option<Range2>,
    /// Load torque on the output shaft, N m.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub load_nm: Option<Range2>,
}

impl OperatingOverride {
    /// The recipe's ranges with these in their place.
    fn over(self, recipe: &OperatingRanges) -> OperatingRanges {
        OperatingRanges {
            speed_hz: self.speed_hz.unwrap_or(recipe.speed_hz),
            load_nm: self.load_nm.unwrap_or(recipe.load_nm),
        }
    }
}

/// Ranges of the test records' anti-alias filter, as the training recipe's
/// `variation.anti_alias_*` (fractions of the sample rate; an attenuation of at most 8 dB is no
/// filter at all, a plain DAQ that decimates without one).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AcquisitionRanges {
    /// Passband edge.
    pub pass_edge: Range2,
    /// Transition width (stopband edge minus passband edge).
    pub transition: Range2,
    /// Stopband attenuation, dB.
    pub attenuation_db: Range2,
    /// The DAQ's sample rate when it is not the model's, Hz (e.g. 25600 for a 20 kHz model):
    /// the records are simulated and sent at it, so the request's resampler
    /// ([`crate::learn::diagnosis::resample`]) brings them to the model's. Section 8 alone
    /// (`evaluate --speed-errors-only`) sends records as requests; the other sections extract
    /// features at the model's rate and refuse it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sample_rate_hz: Option<f64>,
}

impl Default for AcquisitionRanges {
    fn default() -> Self {
        let v = crate::learn::config::VariationConfig::default();
        Self {
            pass_edge: v.anti_alias_pass_edge,
            transition: v.anti_alias_transition,
            attenuation_db: v.anti_alias_attenuation_db,
            sample_rate_hz: None,
        }
    }
}

impl Default for EvaluationConfig {
    fn default() -> Self {
        Self {
            seed: 7_000_001,
            runs_per_class: 10,
            record_s: 1.0,
            snr_db: vec![30.0, 20.0, 18.5, 15.0, 10.0, 5.0, 0.0],
            depth_runs: 30,
            depth_range_mm: None,
            folds: 10,
            paper_record_s: 2.0,
            per_set_models: true,
            split_comparison: true,
            speed_errors: true,
            acquisition: None,
            operating: None,
            internal_rate_hz: None,
            filtered_noise_fraction: None,
            gear_sideband_share: None,
        }
    }
}

/// Truth rows are (healthy, crack), columns the verdict (healthy, cracked).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct PairMatrix {
    /// Healthy class and crack class names.
    pub pair: [String; 2],
    /// `counts[truth][verdict]`, 0 = healthy, 1 = cracked.
    pub counts: [[usize; 2]; 2],
}

impl PairMatrix {
    /// Fraction of correct verdicts.
    pub fn accuracy(&self) -> f64 {
        let total: usize = self.counts.iter().flatten().sum();
        if total == 0 {
            0.0
        } else {
            (self.counts[0][0] + self.counts[1][1]) as f64 / total as f64
        }
    }
}

/// Scores of one test set, per window and per record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TestSetReport {
    /// What the set is.
    pub name: String,
    /// The model's metrics on it.
    pub metrics: SetMetrics,
    /// Healthy-vs-crack matrices per window, one per configured pair.
    pub pairs_window: Vec<PairMatrix>,
    /// The same per record.
    pub pairs_record: Vec<PairMatrix>,
    /// Per-record confusion matrix over all classes.
    pub record_confusion: ConfusionMatrix,
    /// Fraction of windows the model flags as outside its training range (a warning in the
    /// response).
    pub flagged_fraction: f64,
}

/// One row of the split comparison.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SplitRow {
    /// Protocol name.
    pub protocol: String,
    /// Runs in the data.
    pub runs: usize,
    /// Windows in the data.
    pub windows: usize,
    /// Cross-validated accuracy over all classes.
    pub accuracy: f64,
    /// Cross-validated healthy-vs-crack accuracy per configured pair.
    pub pairs: Vec<PairMatrix>,
}

/// Fisher score of one feature.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RankedFeature {
    /// Feature name.
    pub name: String,
    /// Its set.
    pub set: FeatureSet,
    /// Fisher score over all classes.
    pub fisher: f64,
}

/// A model restricted to one feature set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SetModelReport {
    /// The set (`None`: all sets, i.e. the evaluated model's own recipe refitted).
    pub set: Option<FeatureSet>,
    /// Features it selected.
    pub selected: Vec<String>,
    /// Group cross-validated accuracy on the training runs.
    pub cv_accuracy: f64,
    /// On the fresh clean test runs.
    pub clean: TestSetReport,
    /// On the same runs at 10 dB.
    pub snr_10db: TestSetReport,
}

/// Depth-estimate errors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DepthReport {
    /// Depth range of the runs, mm.
    pub range_mm: [f64; 2],
    /// Runs.
    pub runs: usize,
    /// Regressor mean absolute error per window, mm.
    pub window_mae_mm: f64,
    /// Regressor mean absolute error per record (median of the windows), mm.
    pub record_mae_mm: f64,
    /// As served: 0 when the record's verdict is healthy, mm.
    pub served_record_mae_mm: f64,
    /// Fraction of depth runs whose record verdict is cracked.
    pub detected_fraction: f64,
    /// (true depth, record estimate) of every run.
    pub points: Vec<(f64, f64)>,
}

/// Diagnosis speed measured on the test records.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SpeedReport {
    /// Windows timed.
    pub windows: usize,
    /// Mean validation + feature time per window, microseconds.
    pub feature_us_per_window: f64,
    /// Mean prediction time per window, microseconds.
    pub predict_us_per_window: f64,
    /// Records refused (not timed): another chain's or operating point's test records may lie
    /// outside the training (422 `outside-training` when served).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub refused: usize,
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

/// Everything `evaluate` measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvaluationReport {
    /// Model name.
    pub model: String,
    /// Model version.
    pub version: String,
    /// Evaluation settings.
    pub config: EvaluationConfig,
    /// Paper vs random-window vs by-run cross-validation.
    pub splits: Vec<SplitRow>,
    /// Fresh clean test runs within the training ranges.
    pub clean: TestSetReport,
    /// The same runs at each SNR.
    pub noise: Vec<(f64, TestSetReport)>,
    /// The clean, 20 dB and 10 dB runs cut into windows diagnosed one by one (no record to
    /// average over).
    #[serde(default)]
    pub alone: Vec<TestSetReport>,
    /// Operating points outside the training ranges.
    pub outside: Vec<TestSetReport>,
    /// Crack depth errors.
    pub depth: DepthReport,
    /// Every feature's Fisher score, best first.
    pub ranking: Vec<RankedFeature>,
    /// Models per feature set.
    pub set_models: Vec<SetModelReport>,
    /// Diagnosis speed through [`DiagnosisModel::diagnose`].
    pub speed: SpeedReport,
    /// The fresh runs with the shaft speed omitted or off (section 8).
    #[serde(default)]
    pub speed_errors: Vec<SpeedErrorRow>,
    /// Wall-clock seconds of the whole evaluation.
    pub seconds: f64,
}

/// The rows of the pairs (healthy, X) in the model's classes.
fn pair_indices(model: &DiagnosisModel, config: &TrainingConfig) -> Vec<(usize, usize)> {
    let names = model.class_names();
    config
        .report_pairs
        .iter()
        .filter_map(|[a, b]| {
            let i = names.iter().position(|n| n == a)?;
            let j = names.iter().position(|n| n == b)?;
            Some((i, j))
        })
        .collect()
}

fn pair_matrix(
    names: &[String],
    (a, b): (usize, usize),
    pairs: impl Iterator<Item = (usize, bool)>,
) -> PairMatrix {
    let mut counts = [[0; 2]; 2];
    for (truth, cracked) in pairs {
        let row = if truth == a {
            0
        } else if truth == b {
            1
        } else {
            continue;
        };
        counts[row][usize::from(cracked)] += 1;
    }
    PairMatrix {
        pair: [names[a].clone(), names[b].clone()],
        counts,
    }
}

/// Scores a dataset with the model: metrics, pair matrices, record confusion.
pub fn test_set_report(
    name: &str,
    model: &DiagnosisModel,
    config: &TrainingConfig,
    dataset: &Dataset,
) -> TestSetReport {
    let rows: Vec<usize> = (0..dataset.len()).collect();
    let outcomes = predict_rows(model, dataset, &rows);
    let metrics = score_outcomes(model, dataset, &outcomes);
    let healthy = model.healthy_class();
    let names = model.class_names().to_vec();
    let k = names.len();
    let windows: Vec<(usize, bool)> = outcomes
        .iter()
        .filter_map(|o| {
            let truth = dataset.runs[o.run].class?;
            Some((truth, decide_class(&o.probabilities, healthy).1))
        })
        .collect();
    let mut by_run: std::collections::BTreeMap<usize, Vec<&[f64]>> = Default::default();
    for o in &outcomes {
        by_run.entry(o.run).or_default().push(&o.probabilities);
    }
    let mut record_confusion = ConfusionMatrix::new(names.clone());
    let mut records = Vec::new();
    for (run, ps) in &by_run {
        let Some(truth) = dataset.runs[*run].class else {
            continue;
        };
        let (predicted, cracked) = decide_class(&combine_windows(ps, k), healthy);
        record_confusion.add(truth, predicted);
        records.push((truth, cracked));
    }
    let pairs = pair_indices(model, config);
    let columns = crate::learn::score::model_columns(model, dataset).unwrap_or_default();
    let flagged = (0..dataset.len())
        .filter(|&r| {
            let mut v: Vec<f64> = columns.iter().map(|&c| dataset.x[(r, c)]).collect();
            model.payload().scaler.apply(&mut v);
            model.outside_training_range(&v)
        })
        .count();
    TestSetReport {
        flagged_fraction: flagged as f64 / dataset.len().max(1) as f64,
        name: name.to_owned(),
        metrics,
        pairs_window: pairs
            .iter()
            .map(|&p| pair_matrix(&names, p, windows.iter().copied()))
            .collect(),
        pairs_record: pairs
            .iter()
            .map(|&p| pair_matrix(&names, p, records.iter().copied()))
            .collect(),
        record_confusion,
    }
}

/// Cross-validated votes with the model's features at the best (C, gamma) of the training
/// grid under these splits (each protocol gets its own search, as a paper would tune on its
/// own protocol).
fn cv_votes(
    model: &DiagnosisModel,
    dataset: &Dataset,
    rows: &[usize],
    splits: Vec<Split>,
    cancel: &AtomicBool,
) -> Result<Vec<(usize, usize)>, LearnError> {
    use rayon::prelude::*;
    let columns = crate::learn::score::model_columns(model, dataset)
        .map_err(|f| LearnError::Data(format!("dataset lacks feature `{f}`")))?;
    let x = pick(dataset.x.view(), rows, &columns);
    let labels: Vec<usize> = rows
        .iter()
        .map(|&r| dataset.class(r).unwrap_or(0))
        .collect();
    let classes = model.class_names().len();
    let folds = StandardisedFolds::new(x.view(), &labels, classes, splits);
    let all: Vec<usize> = (0..columns.len()).collect();
    let training = &model.payload().training;
    let svm = &training.config.svm;
    let (_, best) = grid_search(
        &folds,
        &all,
        &svm.c_grid,
        &svm.gamma_scale_grid,
        svm.tolerance,
        &|_| {},
        cancel,
    )?;
    let hyper = SvmHyper {
        c: best.c,
        gamma: best.gamma_scale / all.len() as f64,
        tolerance: svm.tolerance,
    };
    let per_fold: Vec<Vec<(usize, Vec<f64>, usize)>> = (0..folds.folds.len())
        .into_par_iter()
        .map(|f| folds.fold_decisions(f, &all, &hyper, cancel))
        .collect::<Result<_, _>>()?;
    Ok(per_fold
        .into_iter()
        .flatten()
        .map(|(r, _, vote)| (labels[r], vote))
        .collect())
}

fn split_row(
    protocol: &str,
    model: &DiagnosisModel,
    config: &TrainingConfig,
    dataset: &Dataset,
    rows: &[usize],
    splits: Vec<Split>,
    cancel: &AtomicBool,
) -> Result<SplitRow, LearnError> {
    let votes = cv_votes(model, dataset, rows, splits, cancel)?;
    let healthy = model.healthy_class();
    let names = model.class_names().to_vec();
    let right = votes.iter().filter(|(t, p)| t == p).count();
    let mut runs: Vec<usize> = rows.iter().map(|&r| dataset.run[r]).collect();
    runs.sort_unstable();
    runs.dedup();
    Ok(SplitRow {
        protocol: protocol.to_owned(),
        runs: runs.len(),
        windows: votes.len(),
        accuracy: right as f64 / votes.len().max(1) as f64,
        pairs: pair_indices(model, config)
            .into_iter()
            .map(|p| pair_matrix(&names, p, votes.iter().map(|&(t, v)| (t, v != healthy))))
            .collect(),
    })
}

/// Redraws each run's speed and load beyond the training ranges by a fraction in
/// `(lo_frac, hi_frac]` of the range's end value, on a side drawn per run.
fn move_outside(runs: &mut [RunSpec], config: &TrainingConfig, lo_frac: f64, hi_frac: f64) {
    let pick = |rng: &mut ChaCha8Rng, [lo, hi]: [f64; 2]| -> f64 {
        let f = rng.gen_range(lo_frac..=hi_frac).max(1e-6);
        if rng.gen::<bool>() {
            hi * (1.0 + f)
        } else {
            lo * (1.0 - f)
        }
    };
    for run in runs.iter_mut() {
        let mut rng = ChaCha8Rng::seed_from_u64(run.seed ^ 0x0075_7473_6964_6521);
        run.operating_point = OperatingPoint {
            input_speed_hz: pick(&mut rng, config.operating.speed_hz),
            load_torque_nm: pick(&mut rng, config.operating.load_nm),
        };
    }
}

/// The test configuration: the model's, with the evaluation's seed, runs and record length,
/// clean, at constant speed, nothing held out, through the evaluation's acquisition chain and
/// operating ranges when it names them. A model trained on drifting runs is tested at
/// constant speed too: the report's rows say when they drift (section 8 drifts on purpose),
/// and inherited, its "constant-speed" rows drifted by up to the recipe's amplitude.
fn test_config(trained: &TrainingConfig, eval: &EvaluationConfig) -> TrainingConfig {
    let mut c = trained.clone();
    c.variation.speed_drift = [0.0, 0.0];
    c.seed = eval.seed;
    c.runs_per_class = eval.runs_per_class;
    c.record_s = eval.record_s;
    c.variation.record_s_cycle = Vec::new();
    c.held_out_fraction = 0.0;
    c.variation.snr_db = Vec::new();
    c.variation.windows_alone_fraction = 0.0;
    c.depth.enabled = false;
    if let Some(a) = eval.acquisition {
        c.variation.anti_alias_pass_edge = a.pass_edge;
        c.variation.anti_alias_transition = a.transition;
        c.variation.anti_alias_attenuation_db = a.attenuation_db;
        c.sample_rate_hz = a.sample_rate_hz.unwrap_or(c.sample_rate_hz);
    }
    if let Some(o) = eval.operating {
        c.operating = o.over(&trained.operating);
    }
    c.min_internal_rate_hz = eval.internal_rate_hz.unwrap_or(c.min_internal_rate_hz);
    if let Some(f) = eval.filtered_noise_fraction {
        c.variation.filtered_noise_fraction = f;
    }
    c
}

fn noisy(records: &[Record], runs: &[RunSpec], snr_db: f64) -> Vec<Record> {
    records
        .iter()
        .zip(runs)
        .map(|(r, run)| {
            let mut r = r.clone();
            add_noise(&mut r, snr_db, run);
            r
        })
        .collect()
}

/// Every whole window of every record as a record of its own (a run per window), so that a
/// record-level step (the synchronous average) sees only that window, as for a request of one
/// window.
fn windows_alone(
    records: &[Record],
    runs: &[RunSpec],
    window_samples: usize,
) -> (Vec<RunSpec>, Vec<Record>) {
    let mut alone = (Vec::new(), Vec::new());
    for (record, run) in records.iter().zip(runs) {
        let windows = record.samples[0].len() / window_samples.max(1);
        for w in 0..windows {
            let mut r = run.clone();
            r.id = alone.0.len();
            alone.0.push(r);
            alone.1.push(Record {
                samples: record
                    .samples
                    .iter()
                    .map(|s| s[w * window_samples..(w + 1) * window_samples].to_vec())
                    .collect(),
            });
        }
    }
    alone
}

/// Runs the whole protocol (see the module docs); `progress` gets one fraction overall.
pub fn evaluate_model(
    model: &DiagnosisModel,
    eval: &EvaluationConfig,
    progress: &(dyn Fn(Progress) + Sync),
    cancel: &AtomicBool,
) -> Result<EvaluationReport, LearnError> {
    let t0 = Instant::now();
    let trained = evaluated_config(model, eval)?;
    if eval.acquisition.is_some_and(|a| a.sample_rate_hz.is_some()) {
        return Err(LearnError::Config(
            "acquisition.sample_rate_hz is measured by section 8 alone (`evaluate \
             --speed-errors-only`): the other sections extract features at the model's rate"
                .into(),
        ));
    }
    let step = |fraction: f64| {
        progress(Progress {
            stage: Stage::Evaluating,
            fraction,
        })
    };
    step(0.0);
    let train_data = training_data(&trained, cancel)?;
    step(0.1);
    let splits = if eval.split_comparison {
        split_comparison(model, &trained, eval, &train_data, cancel)?
    } else {
        Vec::new()
    };
    step(0.25);
    let fresh = FreshRuns::new(model, &trained, eval, cancel)?;
    let noise = noise_sweep(model, &trained, eval, &fresh, cancel)?;
    let alone = windows_alone_reports(model, &trained, &fresh, cancel)?;
    let speed = measure_speed(model, &fresh.config, &fresh.runs, &fresh.records)?;
    let speed_errors = if eval.speed_errors {
        speed_error_rows(model, &fresh.config, &fresh.runs, &fresh.records, cancel)?
    } else {
        Vec::new()
    };
    let fresh = fresh.without_records();
    step(0.45);
    let outside = outside_reports(model, &trained, &fresh, cancel)?;
    step(0.55);
    let depth = depth_report(model, &trained, eval, cancel)?;
    step(0.65);
    let ranking = feature_ranking(&trained, &train_data);
    let set_models = if eval.per_set_models {
        set_model_reports(
            &trained,
            &train_data,
            &fresh,
            &noise.datasets,
            &step,
            cancel,
        )?
    } else {
        Vec::new()
    };
    step(1.0);
    Ok(EvaluationReport {
        model: model.name().to_owned(),
        version: model.version().to_owned(),
        config: eval.clone(),
        splits,
        clean: fresh.report,
        noise: noise.reports,
        alone,
        outside,
        depth,
        ranking,
        set_models,
        speed,
        speed_errors,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// Section 8 alone, on fresh runs simulated for it (no features extracted, no other section):
/// the cheap way to measure what the speed stage does. Returns the test configuration's runs'
/// rows.
pub fn evaluate_speed_errors(
    model: &DiagnosisModel,
    eval: &EvaluationConfig,
    cancel: &AtomicBool,
) -> Result<Vec<SpeedErrorRow>, LearnError> {
    let trained = evaluated_config(model, eval)?;
    let config = test_config(&trained, eval);
    let runs = plan_runs(&config);
    let mut records = simulate_runs(&config, &runs, &|_| {}, cancel)?;
    if let Some(share) = eval.gear_sideband_share {
        let pair = config.resolved_gearbox()?.pair;
        for (record, run) in records.iter_mut().zip(&runs) {
            add_gear_sidebands(record, run, &pair, config.sample_rate_hz, share);
        }
    }
    speed_error_rows(model, &config, &runs, &records, cancel)
}

/// Largest `gear_sideband_share` taken: 36 lines of it then hold under a fifth of the power.
const MAX_SIDEBAND_SHARE: f64 = 5e-3;

/// The model's training configuration with every feature set on, once the evaluation settings
/// are known to fit it.
fn evaluated_config(
    model: &DiagnosisModel,
    eval: &EvaluationConfig,
) -> Result<TrainingConfig, LearnError> {
    // Every feature set is extracted, whatever the model uses, so that the ranking and the
    // per-set models compare PST, statistics and indicators on the same runs.
    let mut trained = model.payload().training.config.clone();
    trained.features.sets = crate::features::FeatureSets::default();
    if eval.seed == trained.seed {
        return Err(LearnError::Config(
            "the evaluation seed must differ from the training seed".into(),
        ));
    }
    if eval.runs_per_class == 0 || eval.record_s.is_nan() || eval.record_s < trained.window_s {
        return Err(LearnError::Config(
            "evaluation needs at least one run per class and one window per record".into(),
        ));
    }
    if let Some(a) = eval.acquisition {
        check_anti_alias_ranges("acquisition.", a.pass_edge, a.transition, a.attenuation_db)?;
        check_daq_rate(a.sample_rate_hz, trained.sample_rate_hz)?;
    }
    if let Some(o) = eval.operating {
        check_operating_ranges("operating.", &o.over(&trained.operating))?;
    }
    if eval
        .filtered_noise_fraction
        .is_some_and(|f| !(0.0..=1.0).contains(&f))
    {
        return Err(LearnError::Config(
            "filtered_noise_fraction must lie in [0, 1]".into(),
        ));
    }
    if eval
        .gear_sideband_share
        .is_some_and(|f| !(0.0..=MAX_SIDEBAND_SHARE).contains(&f))
    {
        return Err(LearnError::Config(format!(
            "gear_sideband_share must lie in [0, {MAX_SIDEBAND_SHARE}] (a share of a channel's \
             power per line)"
        )));
    }
    if let Some(rate) = eval.internal_rate_hz {
        let daq_hz = eval
            .acquisition
            .and_then(|a| a.sample_rate_hz)
            .unwrap_or(trained.sample_rate_hz);
        // The bounds of the recipe's `min_internal_rate_hz`.
        if !(rate.is_finite() && (2.0 * daq_hz..=2.0e6).contains(&rate)) {
            return Err(LearnError::Config(format!(
                "internal_rate_hz: {rate} Hz is outside [{}, 2000000] Hz (twice the records' \
                 rate, at least)",
                2.0 * daq_hz
            )));
        }
    }
    Ok(trained)
}

/// Refuses a DAQ rate the requests' resampler would refuse, naming the field.
fn check_daq_rate(rate_hz: Option<f64>, model_hz: f64) -> Result<(), LearnError> {
    match rate_hz {
        Some(rate) if RateChange::between(rate, model_hz).is_none() => {
            Err(LearnError::Config(format!(
                "acquisition.sample_rate_hz: {rate} Hz cannot be brought to the model's {model_hz} Hz \
                 (a higher rate up to {MAX_RATIO}x whose ratio to it is an integer or a fraction \
                 down/up with up at most {MAX_UP})"
            )))
        }
        _ => Ok(()),
    }
}

/// Simulates the runs of `config` and extracts their dataset.
fn simulated_dataset(
    config: &TrainingConfig,
    runs: &[RunSpec],
    cancel: &AtomicBool,
) -> Result<Dataset, LearnError> {
    let records = simulate_runs(config, runs, &|_| {}, cancel)?;
    extract_dataset(config, runs, &records, &|_| {}, cancel)
}

/// Section 1: the model's training data again (same seed, bit for bit).
fn training_data(trained: &TrainingConfig, cancel: &AtomicBool) -> Result<Dataset, LearnError> {
    simulated_dataset(trained, &plan_runs(trained), cancel)
}

/// Section 1: the paper's setting, one deterministic run per class at the nominal operating
/// point.
fn paper_config(trained: &TrainingConfig, eval: &EvaluationConfig) -> TrainingConfig {
    let mut paper = test_config(trained, eval);
    paper.runs_per_class = 1;
    paper.record_s = eval.paper_record_s;
    paper.operating.speed_hz = [30.0, 30.0];
    paper.operating.load_nm = [48.8, 48.8];
    paper.variation.random_crack_phase = false;
    paper.variation.initial_perturbation = 0.0;
    paper
}

/// Section 1: the split comparison (the paper's protocol, random-window folds over the varied
/// runs, group folds by run).
fn split_comparison(
    model: &DiagnosisModel,
    trained: &TrainingConfig,
    eval: &EvaluationConfig,
    train_data: &Dataset,
    cancel: &AtomicBool,
) -> Result<Vec<SplitRow>, LearnError> {
    let class_rows = train_data.rows_where(|r, _| r.class.is_some());
    let groups: Vec<usize> = class_rows.iter().map(|&r| train_data.run[r]).collect();
    let labels: Vec<usize> = class_rows
        .iter()
        .map(|&r| train_data.class(r).unwrap_or(0))
        .collect();
    let by_run = group_k_fold(&groups, &labels, eval.folds, eval.seed);
    let random = random_window_folds(class_rows.len(), eval.folds, eval.seed);
    let paper = paper_config(trained, eval);
    let paper_data = simulated_dataset(&paper, &plan_runs(&paper), cancel)?;
    let paper_rows: Vec<usize> = (0..paper_data.len()).collect();
    let paper_folds = random_window_folds(paper_rows.len(), eval.folds, eval.seed);
    let row = |protocol: &str, data: &Dataset, rows: &[usize], splits: Vec<Split>| {
        split_row(protocol, model, trained, data, rows, splits, cancel)
    };
    Ok(vec![
        row(
            "paper: one run per class, random windows",
            &paper_data,
            &paper_rows,
            paper_folds,
        )?,
        row(
            "varied runs, random windows",
            train_data,
            &class_rows,
            random,
        )?,
        row("varied runs, split by run", train_data, &class_rows, by_run)?,
    ])
}

/// Section 2: the fresh test runs from the evaluation's seed, clean, and the model's scores on
/// them.
struct FreshRuns {
    /// The test configuration ([`test_config`]).
    config: TrainingConfig,
    /// The runs.
    runs: Vec<RunSpec>,
    /// Their records (emptied once the noisy and windows-alone sets are built).
    records: Vec<Record>,
    /// Their dataset.
    clean: Dataset,
    /// The model's scores on `clean`.
    report: TestSetReport,
}

impl FreshRuns {
    fn new(
        model: &DiagnosisModel,
        trained: &TrainingConfig,
        eval: &EvaluationConfig,
        cancel: &AtomicBool,
    ) -> Result<Self, LearnError> {
        let config = test_config(trained, eval);
        let runs = plan_runs(&config);
        let records = simulate_runs(&config, &runs, &|_| {}, cancel)?;
        let clean = extract_dataset(&config, &runs, &records, &|_| {}, cancel)?;
        let report = test_set_report("clean, within training ranges", model, trained, &clean);
        Ok(Self {
            config,
            runs,
            records,
            clean,
            report,
        })
    }

    /// The same, with the records freed.
    fn without_records(self) -> Self {
        Self {
            records: Vec::new(),
            ..self
        }
    }
}

/// Section 3: the fresh runs at each SNR.
struct NoiseSweep {
    /// The model's scores per SNR, dB.
    reports: Vec<(f64, TestSetReport)>,
    /// The datasets per SNR (the per-set models reuse the 10 dB one).
    datasets: Vec<(f64, Dataset)>,
}

/// Section 3: the fresh runs with white noise at each SNR, scored.
fn noise_sweep(
    model: &DiagnosisModel,
    trained: &TrainingConfig,
    eval: &EvaluationConfig,
    fresh: &FreshRuns,
    cancel: &AtomicBool,
) -> Result<NoiseSweep, LearnError> {
    let mut noise = Vec::new();
    let mut noise_data = Vec::new();
    for &snr in &eval.snr_db {
        let records = noisy(&fresh.records, &fresh.runs, snr);
        let data = extract_dataset(&fresh.config, &fresh.runs, &records, &|_| {}, cancel)?;
        noise.push((
            snr,
            test_set_report(&format!("{snr} dB"), model, trained, &data),
        ));
        noise_data.push((snr, data));
    }
    Ok(NoiseSweep {
        reports: noise,
        datasets: noise_data,
    })
}

/// Section 3: the clean, 20 dB and 10 dB runs cut into windows diagnosed one by one.
fn windows_alone_reports(
    model: &DiagnosisModel,
    trained: &TrainingConfig,
    fresh: &FreshRuns,
    cancel: &AtomicBool,
) -> Result<Vec<TestSetReport>, LearnError> {
    let mut alone = Vec::new();
    for snr in [None, Some(20.0), Some(10.0)] {
        let records = match snr {
            Some(snr) => noisy(&fresh.records, &fresh.runs, snr),
            None => fresh.records.clone(),
        };
        let test = &fresh.config;
        let (runs, records) = windows_alone(&records, &fresh.runs, test.window_samples());
        let data = extract_dataset(test, &runs, &records, &|_| {}, cancel)?;
        let name = snr.map_or("clean".to_owned(), |s| format!("{s} dB"));
        alone.push(test_set_report(
            &format!("{name}, windows sent alone"),
            model,
            trained,
            &data,
        ));
    }
    Ok(alone)
}

/// Section 4: the fresh runs moved 0 to 10 % and 10 to 20 % outside the training ranges.
fn outside_reports(
    model: &DiagnosisModel,
    trained: &TrainingConfig,
    fresh: &FreshRuns,
    cancel: &AtomicBool,
) -> Result<Vec<TestSetReport>, LearnError> {
    let mut outside = Vec::new();
    for (lo, hi) in [(0.0, 0.1), (0.1, 0.2)] {
        let mut runs = fresh.runs.clone();
        move_outside(&mut runs, trained, lo, hi);
        let data = simulated_dataset(&fresh.config, &runs, cancel)?;
        outside.push(test_set_report(
            &format!(
                "speed and load {:.0} to {:.0} % outside the training ranges",
                100.0 * lo,
                100.0 * hi
            ),
            model,
            trained,
            &data,
        ));
    }
    Ok(outside)
}

/// Section 6: every feature's Fisher score on the training windows, best first.
fn feature_ranking(trained: &TrainingConfig, train_data: &Dataset) -> Vec<RankedFeature> {
    let problem = ClassifierProblem::of(train_data, usize::MAX);
    let scores = fisher_scores(
        train_data.x.view(),
        &problem.rows,
        &problem.labels,
        trained.classes.len(),
    );
    let mut ranking: Vec<RankedFeature> = scores
        .iter()
        .enumerate()
        .map(|(i, &fisher)| RankedFeature {
            name: train_data.feature_names[i].clone(),
            set: train_data.feature_sets[i],
            fisher,
        })
        .collect();
    ranking.sort_by(|a, b| b.fisher.total_cmp(&a.fisher));
    ranking
}

/// Section 6: one model per feature set (and one on all), fitted as in training on the
/// training runs, scored on the fresh clean runs and at 10 dB.
fn set_model_reports(
    trained: &TrainingConfig,
    train_data: &Dataset,
    fresh: &FreshRuns,
    noise_data: &[(f64, Dataset)],
    step: &dyn Fn(f64),
    cancel: &AtomicBool,
) -> Result<Vec<SetModelReport>, LearnError> {
    let ten_db = match noise_data.iter().find(|(s, _)| *s == 10.0) {
        Some((_, d)) => d.clone(),
        None => {
            let records = simulate_runs(&fresh.config, &fresh.runs, &|_| {}, cancel)?;
            let records = noisy(&records, &fresh.runs, 10.0);
            extract_dataset(&fresh.config, &fresh.runs, &records, &|_| {}, cancel)?
        }
    };
    let sets = [
        Some(FeatureSet::Pst),
        Some(FeatureSet::Statistic),
        Some(FeatureSet::Indicator),
        None,
    ];
    let mut set_models = Vec::new();
    for (i, set) in sets.into_iter().enumerate() {
        let columns: Vec<usize> = (0..train_data.feature_names.len())
            .filter(|&c| set.is_none_or(|s| train_data.feature_sets[c] == s))
            .collect();
        if columns.is_empty() {
            continue;
        }
        let restricted = restrict(train_data, &columns);
        let outcome = fit_model(
            trained,
            &restricted,
            &|_| {},
            cancel,
            Instant::now(),
            StageTimings::default(),
        )?;
        let m = &outcome.model;
        set_models.push(SetModelReport {
            set,
            selected: outcome.report.selected.clone(),
            cv_accuracy: m.payload().metrics.cv_accuracy,
            clean: test_set_report("clean", m, trained, &fresh.clean),
            snr_10db: test_set_report("10 dB", m, trained, &ten_db),
        });
        step(0.65 + 0.35 * (i + 1) as f64 / sets.len() as f64);
    }
    Ok(set_models)
}

/// The dataset with only the given columns.
pub(crate) fn restrict(dataset: &Dataset, columns: &[usize]) -> Dataset {
    let rows: Vec<usize> = (0..dataset.len()).collect();
    Dataset {
        feature_names: columns
            .iter()
            .map(|&c| dataset.feature_names[c].clone())
            .collect(),
        feature_sets: columns.iter().map(|&c| dataset.feature_sets[c]).collect(),
        x: pick(dataset.x.view(), &rows, columns),
        run: dataset.run.clone(),
        window: dataset.window.clone(),
        runs: dataset.runs.clone(),
        recorded: dataset.recorded.clone(),
    }
}

fn depth_report(
    model: &DiagnosisModel,
    trained: &TrainingConfig,
    eval: &EvaluationConfig,
    cancel: &AtomicBool,
) -> Result<DepthReport, LearnError> {
    let mut c = test_config(trained, eval);
    c.seed = eval.seed ^ 0xde97;
    c.runs_per_class = 0;
    c.depth.enabled = true;
    c.depth.extra_runs = eval.depth_runs;
    let range_mm = eval.depth_range_mm.unwrap_or(trained.depth.depth_range_mm);
    c.depth.depth_range_mm = range_mm;
    let runs = plan_runs(&c);
    let records = simulate_runs(&c, &runs, &|_| {}, cancel)?;
    let data = extract_dataset(&c, &runs, &records, &|_| {}, cancel)?;
    let rows: Vec<usize> = (0..data.len()).collect();
    let outcomes = predict_rows(model, &data, &rows);
    let healthy = model.healthy_class();
    let k = model.class_names().len();
    let window_mae = outcomes
        .iter()
        .map(|o| (o.depth_mm - data.runs[o.run].crack_depth_mm).abs())
        .sum::<f64>()
        / outcomes.len().max(1) as f64;
    let mut by_run: std::collections::BTreeMap<usize, Vec<&crate::learn::score::WindowOutcome>> =
        Default::default();
    for o in &outcomes {
        by_run.entry(o.run).or_default().push(o);
    }
    let (mut rec_err, mut served_err, mut detected) = (0.0, 0.0, 0usize);
    let mut points = Vec::new();
    for (&run, os) in &by_run {
        let truth = data.runs[run].crack_depth_mm;
        let est = median(os.iter().map(|o| o.depth_mm).collect());
        let ps: Vec<&[f64]> = os.iter().map(|o| o.probabilities.as_slice()).collect();
        let cracked = decide_class(&combine_windows(&ps, k), healthy).1;
        rec_err += (est - truth).abs();
        served_err += (if cracked { est } else { 0.0 } - truth).abs();
        detected += usize::from(cracked);
        points.push((truth, est));
    }
    let n = by_run.len().max(1) as f64;
    Ok(DepthReport {
        range_mm,
        runs: by_run.len(),
        window_mae_mm: window_mae,
        record_mae_mm: rec_err / n,
        served_record_mae_mm: served_err / n,
        detected_fraction: detected as f64 / n,
        points,
    })
}

/// Times [`DiagnosisModel::diagnose`] on every test record (the service's code path); a
/// refused record is counted, not timed.
fn measure_speed(
    model: &DiagnosisModel,
    config: &TrainingConfig,
    runs: &[RunSpec],
    records: &[Record],
) -> Result<SpeedReport, LearnError> {
    let contract = model.input_contract();
    let (mut windows, mut feature_us, mut predict_us) = (0usize, 0u64, 0u64);
    let mut refused = 0;
    for (run, record) in runs.iter().zip(records) {
        let request = crate::learn::scenario::record_request(config, run, record, contract);
        let Ok(response) = model.diagnose(&request) else {
            refused += 1;
            continue;
        };
        windows += response.timing.windows;
        feature_us += response.timing.feature_us;
        predict_us += response.timing.predict_us;
    }
    let n = windows.max(1) as f64;
    Ok(SpeedReport {
        windows,
        feature_us_per_window: feature_us as f64 / n,
        predict_us_per_window: predict_us as f64 / n,
        refused,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_drift_trained_models_test_runs_are_at_constant_speed() {
        let mut trained = TrainingConfig::default();
        trained.variation.speed_drift = [0.0, 0.03];
        assert!(plan_runs(&trained)
            .iter()
            .any(|r| !r.speed_profile.is_constant()));
        let eval = EvaluationConfig {
            seed: trained.seed + 1,
            runs_per_class: 4,
            ..EvaluationConfig::default()
        };
        let runs = plan_runs(&test_config(&trained, &eval));
        assert_eq!(runs.len(), 4 * trained.classes.len());
        assert!(runs.iter().all(|r| r.speed_profile.is_constant()));
    }

    #[test]
    fn another_acquisition_chain_gives_the_test_runs_its_filters_and_nothing_else() {
        let trained = TrainingConfig::default();
        let eval = EvaluationConfig {
            seed: trained.seed + 1,
            runs_per_class: 4,
            ..EvaluationConfig::default()
        };
        let own = plan_runs(&test_config(&trained, &eval));
        assert!(own.iter().all(|r| r.anti_alias.is_default()));
        let plain: EvaluationConfig = toml::from_str(&format!(
            "seed = {}\nruns_per_class = 4\n[acquisition]\nattenuation_db = [0.0, 0.0]\n\
             pass_edge = [0.3, 0.45]",
            trained.seed + 1
        ))
        .unwrap();
        let other = plan_runs(&test_config(&trained, &plain));
        // A range the recipe's checks would refuse is refused here too, naming the field.
        assert_refused_naming(
            "[acquisition]\npass_edge = [0.45, 0.3]",
            "acquisition.pass_edge",
        );
        for (a, b) in own.iter().zip(&other) {
            assert_eq!(b.anti_alias.attenuation_db, 0.0);
            assert!((0.3..=0.45).contains(&b.anti_alias.pass_edge));
            // The same runs otherwise: the filter is drawn after every other draw.
            assert_eq!(a.operating_point, b.operating_point);
            assert_eq!(a.seed, b.seed);
            assert_eq!(a.crack_depth_mm, b.crack_depth_mm);
        }
    }

    #[test]
    fn other_operating_ranges_move_the_test_runs_and_nothing_else() {
        let trained = TrainingConfig::default();
        let slower: EvaluationConfig = toml::from_str(&format!(
            "seed = {}\nruns_per_class = 4\n[operating]\nspeed_hz = [20.0, 23.75]",
            trained.seed + 1
        ))
        .unwrap();
        let own = plan_runs(&test_config(
            &trained,
            &EvaluationConfig {
                operating: None,
                ..slower.clone()
            },
        ));
        let runs = plan_runs(&test_config(&trained, &slower));
        assert_eq!(runs.len(), own.len());
        for (a, b) in own.iter().zip(&runs) {
            let speed = b.operating_point.input_speed_hz;
            assert!((20.0..=23.75).contains(&speed), "{speed}");
            // The range left out is the recipe's.
            let load = b.operating_point.load_torque_nm;
            let [low, high] = trained.operating.load_nm;
            assert!((low..=high).contains(&load), "{load}");
            assert_eq!((a.seed, a.crack_depth_mm), (b.seed, b.crack_depth_mm));
        }
        assert_refused_naming("[operating]\nspeed_hz = [35.0, 25.0]", "operating.speed_hz");
    }

    #[test]
    fn another_daq_rate_simulates_the_test_runs_at_it_and_only_for_section_8() {
        let trained = TrainingConfig::default();
        let at = |rate: &str| -> EvaluationConfig {
            toml::from_str(&format!(
                "seed = {}\nruns_per_class = 1\n[acquisition]\nsample_rate_hz = {rate}",
                trained.seed + 1
            ))
            .unwrap()
        };
        let eval = at("25600.0");
        let config = test_config(&trained, &eval);
        assert_eq!(config.sample_rate_hz, 25_600.0);
        // The filter ranges left out are the recipe's own.
        assert_eq!(
            config.variation.anti_alias_pass_edge,
            trained.variation.anti_alias_pass_edge
        );
        assert_refused_naming(
            "[acquisition]\nsample_rate_hz = 19000.0",
            "acquisition.sample_rate_hz",
        );
        let err = evaluate_model(
            &crate::learn::default_model(),
            &eval,
            &|_| {},
            &AtomicBool::new(false),
        )
        .unwrap_err();
        assert!(err.to_string().contains("--speed-errors-only"), "{err}");
    }

    #[test]
    fn another_integration_step_changes_the_test_runs_step_alone() {
        let trained = TrainingConfig::default();
        let eval: EvaluationConfig = toml::from_str(&format!(
            "seed = {}\nruns_per_class = 1\ninternal_rate_hz = 210000.0",
            trained.seed + 1
        ))
        .unwrap();
        let config = test_config(&trained, &eval);
        assert_eq!(config.min_internal_rate_hz, 210_000.0);
        assert_eq!(config.sample_rate_hz, trained.sample_rate_hz);
        assert_refused_naming("internal_rate_hz = 30000.0", "internal_rate_hz");
    }

    /// Evaluation settings `settings` are refused for the default model, the error naming
    /// `field`.
    fn assert_refused_naming(settings: &str, field: &str) {
        let eval: EvaluationConfig = toml::from_str(settings).unwrap();
        let err = evaluated_config(&crate::learn::default_model(), &eval)
            .unwrap_err()
            .to_string();
        assert!(err.contains(field), "{err}");
    }
}
