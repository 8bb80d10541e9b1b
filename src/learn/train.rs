//! The training pipeline: configuration in, a ready [`DiagnosisModel`] and a report out.
//!
//! Stages, in order (each reported through the progress callback, cancellable at every task):
//! 1. `simulating`: plan the runs ([`plan_runs`]) and simulate them in parallel (with
//!    `config.recordings`, `reading` the manifest's recordings instead: [`super::recorded`]);
//! 2. `features`: cut every record into windows and extract all features;
//! 3. `grid_search`: rank features by Fisher score on the training runs, keep the best
//!    `selection.candidates`, and search C x gamma by `svm.folds`-fold group cross-validation;
//! 4. `selection`: forward selection with that C, each subset at its best gamma scale
//!    (`selection.folds` folds),
//!    then the C x gamma grid again on the selected features (reported as `grid_search`);
//! 5. `evaluating`: out-of-fold decision values at the chosen point -> Platt sigmoids; the
//!    final scaler and SVMs on all training windows; the depth SVR; scores on the held-out runs.
//!
//! Held-out runs (`held_out_fraction` of every class) take no part in any of 3 to 5 except the
//! final scoring, so [`DiagnosisModel::held_out_accuracy`] is an honest figure for the quality
//! gate. Within cross-validation every fold's scaler sees only that fold's training runs.

use std::sync::atomic::AtomicBool;
use std::time::Instant;

use ndarray::{Array2, ArrayView2};

use super::config::{CheckedConfig, RecordingsSource, TrainingConfig};
use super::dataset::{Dataset, RunSpec};
use super::folds::group_k_fold;
use super::grid::{grid_search, pick, GridPoint, StandardisedFolds};
use super::metrics::ModelMetrics;
use super::model::DiagnosisModel;
use super::model_file::{DepthModel, ModelPayload, TrainingSummary};
use super::ranking::{fisher_scores, ranked};
use super::recorded::{read_recordings, recorded_dataset};
use super::scaler::Standardiser;
use super::scenario::{extract_dataset, plan_runs, simulate_runs, Record};
use super::score::score_rows;
use super::selection::forward_select;
use super::svm::{fit_regression, OvoClassifier, Platt, SvmHyper};
use super::trained::{column_ranges, contract_of, distinct, rfc3339, version_of};
pub use super::trained::{DepthChoice, StageTimings, TrainOutcome, TrainingReport};
use super::{check_cancel, LearnError, Progress, Stage};
use crate::recordings::Manifest;

/// The classifier's cross-validation problem: training-run windows of every class.
pub struct ClassifierProblem {
    /// Dataset rows in the problem.
    pub rows: Vec<usize>,
    /// Class of each problem row.
    pub labels: Vec<usize>,
    /// Run of each problem row.
    pub groups: Vec<usize>,
}

impl ClassifierProblem {
    /// Training (not held-out) class runs, at most `windows_per_run` windows each.
    pub fn of(dataset: &Dataset, windows_per_run: usize) -> Self {
        let rows =
            dataset.rows_where(|r, w| r.class.is_some() && !r.held_out && w < windows_per_run);
        let labels = rows
            .iter()
            .map(|&r| dataset.class(r).unwrap_or(0))
            .collect();
        let groups = rows.iter().map(|&r| dataset.group(r)).collect();
        Self {
            rows,
            labels,
            groups,
        }
    }
}

/// Trains a model from a configuration (see the module docs for the stages).
pub fn train(
    config: &CheckedConfig,
    progress: &(dyn Fn(Progress) + Sync),
    cancel: &AtomicBool,
) -> Result<TrainOutcome, LearnError> {
    if let Some(source) = &config.recordings {
        progress(Progress {
            stage: Stage::Reading,
            fraction: 0.0,
        });
        let manifest = Manifest::load(&source.manifest)?;
        return fit_manifest(config, source, &manifest, progress, cancel);
    }
    let t_start = Instant::now();
    let mut timings = StageTimings::default();
    let report = |stage: Stage| move |fraction: f64| progress(Progress { stage, fraction });

    progress(Progress {
        stage: Stage::Simulating,
        fraction: 0.0,
    });
    let runs = plan_runs(config);
    let records = simulate_runs(config, &runs, &report(Stage::Simulating), cancel)?;
    timings.simulating_s = t_start.elapsed().as_secs_f64();
    train_on_records(config, &runs, records, progress, cancel, t_start, timings)
}

/// Stages 2 to 5 on simulated records of `runs` (simulated here, or merged from shards made
/// elsewhere, see [`super::shards`]).
pub fn train_on_records(
    config: &CheckedConfig,
    runs: &[RunSpec],
    records: Vec<Record>,
    progress: &(dyn Fn(Progress) + Sync),
    cancel: &AtomicBool,
    t_start: Instant,
    mut timings: StageTimings,
) -> Result<TrainOutcome, LearnError> {
    let t = Instant::now();
    let report = |stage: Stage| move |fraction: f64| progress(Progress { stage, fraction });
    let dataset = extract_dataset(config, runs, &records, &report(Stage::Features), cancel)?;
    drop(records);
    timings.features_s = t.elapsed().as_secs_f64();
    check_cancel(cancel)?;
    fit_model(config, &dataset, progress, cancel, t_start, timings)
}

/// Stages 3 to 5 on an extracted dataset (also used by `evaluate` to refit on other data).
pub fn fit_model(
    config: &TrainingConfig,
    dataset: &Dataset,
    progress: &(dyn Fn(Progress) + Sync),
    cancel: &AtomicBool,
    t_start: Instant,
    mut timings: StageTimings,
) -> Result<TrainOutcome, LearnError> {
    if let Some(h) = &config.healthy_only {
        return super::train_healthy::fit_healthy_only(
            config, h, dataset, progress, cancel, t_start, timings,
        );
    }
    let problem = classifier_problem(config, dataset)?;
    let x = pick(
        dataset.x.view(),
        &problem.rows,
        &(0..dataset.x.ncols()).collect::<Vec<_>>(),
    );
    let t = Instant::now();
    let search = first_grid(config, &problem, x, progress, cancel)?;
    timings.grid_search_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let selection = select_features(config, dataset, &problem, &search, progress, cancel)?;
    timings.selection_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let (grid_selected, chosen) = second_grid(config, &search, &selection, progress, cancel)?;
    timings.grid_search_s += t.elapsed().as_secs_f64();
    let t = Instant::now();
    let fitted = fit_final(
        config, &problem, &search, &selection, chosen, progress, cancel,
    )?;
    let (depth, depth_choice) =
        fit_depth(config, dataset, &fitted.scaler, &fitted.selected, cancel)?;
    progress(Progress {
        stage: Stage::Evaluating,
        fraction: 0.8,
    });
    let model = assemble_model(config, dataset, &problem, fitted, depth)?;
    timings.evaluating_s = t.elapsed().as_secs_f64();
    timings.total_s = t_start.elapsed().as_secs_f64();
    progress(Progress {
        stage: Stage::Done,
        fraction: 1.0,
    });
    let report = TrainingReport {
        model: model.model_ref(),
        timings,
        threads: rayon::current_num_threads(),
        runs: dataset.runs.len(),
        windows: dataset.len(),
        classifier_windows: problem.rows.len(),
        features_total: dataset.feature_names.len(),
        candidates: names_of(dataset, &search.candidates),
        grid_candidates: search.grid,
        grid_selected,
        chosen,
        selected: model.payload().selected_features.clone(),
        depth_choice,
        metrics: model.payload().metrics.clone(),
    };
    Ok(TrainOutcome { model, report })
}

fn names_of(dataset: &Dataset, columns: &[usize]) -> Vec<String> {
    columns
        .iter()
        .map(|&c| dataset.feature_names[c].clone())
        .collect()
}

/// The classifier's problem, refused when it cannot be learnt: no feature, or a class
/// without a training window.
fn classifier_problem(
    config: &TrainingConfig,
    dataset: &Dataset,
) -> Result<ClassifierProblem, LearnError> {
    if dataset.x.ncols() == 0 {
        return Err(LearnError::Config(
            "the recipe yields no features: every feature set is off, or only the gear \
             indicators are on and the data has no sample rate or shaft speed to compute them"
                .into(),
        ));
    }
    let problem = ClassifierProblem::of(dataset, config.svm.windows_per_run);
    if let Some(class) = (0..config.classes.len()).find(|c| !problem.labels.contains(c)) {
        return Err(LearnError::Data(format!(
            "class `{}` has no training window",
            config.classes[class].name
        )));
    }
    Ok(problem)
}

/// Stage 3's result: the problem's feature matrix, the candidates, the group folds and the
/// first grid.
struct FirstGrid {
    x: Array2<f64>,
    candidates: Vec<usize>,
    cv: StandardisedFolds,
    grid: Vec<GridPoint>,
    best: GridPoint,
}

/// Stage 3: candidates by Fisher score, then the C x gamma grid on them by group k-fold.
fn first_grid(
    config: &TrainingConfig,
    problem: &ClassifierProblem,
    x: Array2<f64>,
    progress: &(dyn Fn(Progress) + Sync),
    cancel: &AtomicBool,
) -> Result<FirstGrid, LearnError> {
    let classes = config.classes.len();
    stage_start(progress, Stage::GridSearch);
    let all_rows: Vec<usize> = (0..x.nrows()).collect();
    let scores = fisher_scores(x.view(), &all_rows, &problem.labels, classes);
    let mut candidates = ranked(&scores);
    if config.selection.enabled && config.selection.candidates > 0 {
        candidates.truncate(config.selection.candidates);
    }
    let cv_splits = group_k_fold(
        &problem.groups,
        &problem.labels,
        config.svm.folds,
        config.seed,
    );
    let cv = StandardisedFolds::new(x.view(), &problem.labels, classes, cv_splits);
    let (grid, best) = grid_search(
        &cv,
        &candidates,
        &config.svm.c_grid,
        &config.svm.gamma_scale_grid,
        config.svm.tolerance,
        &reporter(progress, Stage::GridSearch),
        cancel,
    )?;
    Ok(FirstGrid {
        x,
        candidates,
        cv,
        grid,
        best,
    })
}

/// Stage 4's result: the selected columns and the path of accuracies that chose them.
struct Selection {
    selected: Vec<usize>,
    path: Vec<(String, f64)>,
}

/// Stage 4: greedy forward selection on its own folds (all candidates when it is off).
fn select_features(
    config: &TrainingConfig,
    dataset: &Dataset,
    problem: &ClassifierProblem,
    search: &FirstGrid,
    progress: &(dyn Fn(Progress) + Sync),
    cancel: &AtomicBool,
) -> Result<Selection, LearnError> {
    stage_start(progress, Stage::Selection);
    if !config.selection.enabled {
        return Ok(Selection {
            selected: search.candidates.clone(),
            path: Vec::new(),
        });
    }
    if !config.selection.features.is_empty() {
        return pinned_features(&config.selection.features, dataset);
    }
    let splits = group_k_fold(
        &problem.groups,
        &problem.labels,
        config.selection.folds,
        config.seed ^ 0x5e1e_c710,
    );
    let folds = StandardisedFolds::new(
        search.x.view(),
        &problem.labels,
        config.classes.len(),
        splits,
    );
    let outcome = forward_select(
        &folds,
        &search.candidates,
        search.best.c,
        &config.svm.gamma_scale_grid,
        config.svm.tolerance,
        config.selection.max_features,
        config.selection.patience,
        config.selection.min_gain,
        &reporter(progress, Stage::Selection),
        cancel,
    )?;
    let path = outcome
        .path
        .iter()
        .map(|&(c, a)| (dataset.feature_names[c].clone(), a))
        .collect();
    Ok(Selection {
        selected: outcome.selected,
        path,
    })
}

/// The recipe's own features (`selection.features`), found among the dataset's.
fn pinned_features(names: &[String], dataset: &Dataset) -> Result<Selection, LearnError> {
    let selected = names
        .iter()
        .map(|name| {
            dataset
                .feature_names
                .iter()
                .position(|f| f == name)
                .ok_or_else(|| {
                    LearnError::Config(format!(
                        "`selection.features`: `{name}` is not among this recipe's {} features \
                         (e.g. `{}`)",
                        dataset.feature_names.len(),
                        dataset.feature_names.first().map_or("", String::as_str)
                    ))
                })
        })
        .collect::<Result<_, _>>()?;
    Ok(Selection {
        selected,
        path: Vec::new(),
    })
}

/// The grid again on the selected features (the first grid's best when selection is off).
fn second_grid(
    config: &TrainingConfig,
    search: &FirstGrid,
    selection: &Selection,
    progress: &(dyn Fn(Progress) + Sync),
    cancel: &AtomicBool,
) -> Result<(Vec<GridPoint>, GridPoint), LearnError> {
    if !config.selection.enabled {
        return Ok((Vec::new(), search.best));
    }
    stage_start(progress, Stage::GridSearch);
    grid_search(
        &search.cv,
        &selection.selected,
        &config.svm.c_grid,
        &config.svm.gamma_scale_grid,
        config.svm.tolerance,
        &reporter(progress, Stage::GridSearch),
        cancel,
    )
}

/// Stage 5's fitted parts, before they become a payload.
struct Fitted {
    hyper: SvmHyper,
    chosen: GridPoint,
    cv_accuracy: f64,
    selected: Vec<usize>,
    path: Vec<(String, f64)>,
    scaler: Standardiser,
    classifier: OvoClassifier,
    /// The standardised selected columns of the problem rows (for the training range).
    z: Array2<f64>,
}

/// Stage 5: Platt sigmoids from out-of-fold decision values, the final classifier on every
/// training window (the depth regressor follows, in [`fit_depth`]).
fn fit_final(
    config: &TrainingConfig,
    problem: &ClassifierProblem,
    search: &FirstGrid,
    selection: &Selection,
    chosen: GridPoint,
    progress: &(dyn Fn(Progress) + Sync),
    cancel: &AtomicBool,
) -> Result<Fitted, LearnError> {
    let step = |fraction: f64| {
        progress(Progress {
            stage: Stage::Evaluating,
            fraction,
        })
    };
    step(0.0);
    let classes = config.classes.len();
    let selected = selection.selected.clone();
    let hyper = SvmHyper {
        c: chosen.c,
        gamma: chosen.gamma_scale / selected.len() as f64,
        tolerance: config.svm.tolerance,
    };
    let (platts, cv_accuracy) = calibrate(&search.cv, &selected, &hyper, classes, cancel)?;
    step(0.4);
    let x = search.x.view();
    let all_rows: Vec<usize> = (0..x.nrows()).collect();
    let scaler_all = Standardiser::fit(x);
    let scaler = scaler_all.select(&selected);
    let z = scaler_all.transform_rows(x, &all_rows, &selected);
    let mut classifier = OvoClassifier::fit(z.view(), &problem.labels, classes, &hyper, cancel)?;
    for (pair, platt) in classifier.pairs.iter_mut().zip(platts) {
        pair.platt = platt;
    }
    check_cancel(cancel)?;
    step(0.6);
    Ok(Fitted {
        hyper,
        chosen,
        cv_accuracy,
        selected,
        path: selection.path.clone(),
        scaler,
        classifier,
        z,
    })
}

/// The payload around the fitted parts, scored on the held-out runs as it will be served,
/// versioned and checked.
fn assemble_model(
    config: &TrainingConfig,
    dataset: &Dataset,
    problem: &ClassifierProblem,
    fitted: Fitted,
    depth: DepthModel,
) -> Result<DiagnosisModel, LearnError> {
    let (selected_names, input_contract) = contract_of(config, dataset, &fitted.selected);
    let created = time::OffsetDateTime::now_utc();
    let training_range = column_ranges(&fitted.z);
    let mut payload = ModelPayload {
        name: config.name.clone(),
        version: String::new(),
        created: rfc3339(created),
        classes: config.classes.clone(),
        input_contract,
        feature_config: config.features.clone(),
        selected_features: selected_names,
        scaler: fitted.scaler,
        classifier: Some(fitted.classifier),
        healthy_only: None,
        depth,
        training: TrainingSummary {
            config: config.clone(),
            hyper: fitted.hyper,
            gamma_scale: fitted.chosen.gamma_scale,
            train_runs: distinct(&problem.groups),
            train_windows: problem.rows.len(),
            support_vectors: 0,
        },
        metrics: ModelMetrics {
            held_out: super::metrics::SetMetrics::empty(&config.classes),
            cv_accuracy: fitted.cv_accuracy,
            selection_path: fitted.path,
        },
        feature_fingerprint: Vec::new(),
        training_range,
    };
    payload.training.support_vectors = payload
        .classifier
        .as_ref()
        .map_or(0, OvoClassifier::support_vector_count);
    // Score the held-out runs with the model as it will be served.
    let model = DiagnosisModel::from_payload_unchecked(payload.clone())
        .map_err(|e| LearnError::Data(format!("the fitted model is inconsistent: {e}")))?;
    payload.feature_fingerprint = model.fingerprint();
    let held_rows = dataset.rows_where(|r, _| r.held_out);
    payload.metrics.held_out = score_rows(&model, dataset, &held_rows);
    payload.version = version_of(&payload, created);
    DiagnosisModel::from_payload(payload)
        .map_err(|e| LearnError::Data(format!("the fitted model is inconsistent: {e}")))
}

fn stage_start(progress: &(dyn Fn(Progress) + Sync), stage: Stage) {
    progress(Progress {
        stage,
        fraction: 0.0,
    });
}

fn reporter(progress: &(dyn Fn(Progress) + Sync), stage: Stage) -> impl Fn(f64) + Sync + '_ {
    move |fraction: f64| progress(Progress { stage, fraction })
}

/// Trains on an already parsed manifest (its `base_dir` locates the CSV files), with the
/// settings of `config.recordings` (the defaults if it has none; its `manifest` path is then
/// not used). This is [`super::train()`] for a manifest that is not a file, e.g. an upload.
pub fn train_on_manifest(
    config: &TrainingConfig,
    manifest: &Manifest,
    progress: &(dyn Fn(Progress) + Sync),
    cancel: &AtomicBool,
) -> Result<TrainOutcome, LearnError> {
    let mut config = config.clone();
    let mut source = config.recordings.clone().unwrap_or_default();
    if source.manifest.as_os_str().is_empty() {
        source.manifest = manifest.base_dir.join("manifest");
    }
    config.recordings = Some(source.clone());
    fit_manifest(&config.check()?, &source, manifest, progress, cancel)
}

/// Reads the manifest's recordings, cuts them into a dataset and fits the model.
fn fit_manifest(
    config: &CheckedConfig,
    source: &RecordingsSource,
    manifest: &Manifest,
    progress: &(dyn Fn(Progress) + Sync),
    cancel: &AtomicBool,
) -> Result<TrainOutcome, LearnError> {
    let t_start = Instant::now();
    let recordings = read_recordings(manifest, progress, cancel)?;
    let mut timings = StageTimings {
        simulating_s: t_start.elapsed().as_secs_f64(),
        ..StageTimings::default()
    };
    let t = Instant::now();
    let (effective, dataset) = recorded_dataset(
        config,
        source,
        manifest,
        &recordings,
        &|f| {
            progress(Progress {
                stage: Stage::Features,
                fraction: f,
            })
        },
        cancel,
    )?;
    drop(recordings);
    timings.features_s = t.elapsed().as_secs_f64();
    fit_model(&effective, &dataset, progress, cancel, t_start, timings)
}

/// Platt sigmoids per pair from out-of-fold decision values, and the folds' vote accuracy.
fn calibrate(
    cv: &StandardisedFolds,
    columns: &[usize],
    hyper: &SvmHyper,
    classes: usize,
    cancel: &AtomicBool,
) -> Result<(Vec<Platt>, f64), LearnError> {
    use rayon::prelude::*;
    let per_fold: Vec<Vec<(usize, Vec<f64>, usize)>> = (0..cv.folds.len())
        .into_par_iter()
        .map(|f| {
            check_cancel(cancel)?;
            cv.fold_decisions(f, columns, hyper, cancel)
        })
        .collect::<Result<_, _>>()?;
    let all: Vec<&(usize, Vec<f64>, usize)> = per_fold.iter().flatten().collect();
    let right = all.iter().filter(|(r, _, v)| cv.labels[*r] == *v).count();
    let accuracy = right as f64 / all.len().max(1) as f64;
    let mut platts = Vec::new();
    let mut p = 0;
    for i in 0..classes {
        for j in i + 1..classes {
            let (f, y): (Vec<f64>, Vec<bool>) = all
                .iter()
                .filter(|(r, _, _)| cv.labels[*r] == i || cv.labels[*r] == j)
                .map(|(r, d, _)| (d[p], cv.labels[*r] == i))
                .unzip();
            platts.push(Platt::fit(&f, &y));
            p += 1;
        }
    }
    Ok((platts, accuracy))
}

/// The depth SVR on cracked training windows (class runs and extra runs), C and gamma scale
/// chosen by group cross-validation of the mean absolute error; or the class-weighted estimate
/// when disabled.
fn fit_depth(
    config: &TrainingConfig,
    dataset: &Dataset,
    scaler: &Standardiser,
    selected: &[usize],
    cancel: &AtomicBool,
) -> Result<(DepthModel, Option<DepthChoice>), LearnError> {
    if !config.depth.enabled {
        return Ok((DepthModel::ClassWeighted, None));
    }
    let rows = dataset
        .rows_where(|r, w| r.crack_depth_mm > 0.0 && !r.held_out && w < config.svm.windows_per_run);
    let x = pick(dataset.x.view(), &rows, selected);
    let y: Vec<f64> = rows.iter().map(|&r| dataset.depth_mm(r)).collect();
    let groups: Vec<usize> = rows.iter().map(|&r| dataset.group(r)).collect();
    let choice = choose_depth_point(config, x.view(), &y, &groups, cancel)?;
    let mut z = x;
    for mut row in z.rows_mut() {
        scaler.apply(row.as_slice_mut().expect("rows of a standard-layout array"));
    }
    let (min_mm, max_mm) = y
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    let h = SvmHyper {
        c: choice.c,
        gamma: choice.gamma_scale / selected.len() as f64,
        tolerance: config.svm.tolerance,
    };
    let expansion = fit_regression(z.view(), &y, config.depth.epsilon_mm, &h)?;
    Ok((
        DepthModel::Svr {
            expansion,
            min_mm,
            max_mm,
        },
        Some(choice),
    ))
}

/// The (C, gamma scale) of the depth grid with the least group cross-validated mean absolute
/// error per window; the folds are stratified by depth band so each spans the depth range.
fn choose_depth_point(
    config: &TrainingConfig,
    x: ArrayView2<'_, f64>,
    y: &[f64],
    groups: &[usize],
    cancel: &AtomicBool,
) -> Result<DepthChoice, LearnError> {
    use rayon::prelude::*;
    let bands: Vec<usize> = y.iter().map(|d| (d * 2.0) as usize).collect();
    let splits = group_k_fold(groups, &bands, config.svm.folds, config.seed ^ 0xde97);
    let folds = StandardisedFolds::new(x, &bands, 1, splits);
    let d = x.ncols() as f64;
    let points: Vec<(f64, f64)> = config
        .depth
        .c_grid
        .iter()
        .flat_map(|&c| config.svm.gamma_scale_grid.iter().map(move |&g| (c, g)))
        .collect();
    let tasks: Vec<(usize, usize)> = (0..points.len())
        .flat_map(|p| (0..folds.folds.len()).map(move |f| (p, f)))
        .collect();
    let all: Vec<usize> = (0..x.ncols()).collect();
    let errors: Vec<(f64, usize)> = tasks
        .par_iter()
        .map(|&(p, f)| {
            check_cancel(cancel)?;
            let (c, g) = points[p];
            let h = SvmHyper {
                c,
                gamma: g / d,
                tolerance: config.svm.tolerance,
            };
            let fold = &folds.folds[f];
            let train_x = pick(fold.z.view(), &fold.split.train, &all);
            let train_y: Vec<f64> = fold.split.train.iter().map(|&r| y[r]).collect();
            let e = fit_regression(train_x.view(), &train_y, config.depth.epsilon_mm, &h)?;
            let err: f64 = fold
                .split
                .test
                .iter()
                .map(|&r| (e.decision(fold.z.row(r).as_slice().unwrap_or(&[])) - y[r]).abs())
                .sum();
            Ok((err, fold.split.test.len()))
        })
        .collect::<Result<_, LearnError>>()?;
    let k = folds.folds.len();
    let (best, mae) = (0..points.len())
        .map(|p| {
            let (e, n) = errors[p * k..(p + 1) * k]
                .iter()
                .fold((0.0, 0), |(a, b), &(e, n)| (a + e, b + n));
            (p, e / n.max(1) as f64)
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .ok_or_else(|| LearnError::Config("empty depth grid".into()))?;
    let (c, g) = points[best];
    Ok(DepthChoice {
        c,
        gamma_scale: g,
        cv_mae_mm: mae,
    })
}

/// `model` as if trained at `created`: its creation time and its version (which hashes it) set
/// again. Two trainings from the same data at the same stamped time are then the same file,
/// byte for byte (`SOURCE_DATE_EPOCH` in the CLI, as reproducible builds use it).
pub fn restamped(
    model: DiagnosisModel,
    created: time::OffsetDateTime,
) -> Result<DiagnosisModel, LearnError> {
    let mut payload = model.payload().clone();
    payload.created = rfc3339(created);
    payload.version = String::new();
    payload.version = version_of(&payload, created);
    DiagnosisModel::from_payload(payload)
        .map_err(|e| LearnError::Data(format!("the restamped model is inconsistent: {e}")))
}
