//! Cross-validation of the one-vs-one SVM and the grid search over C and gamma.
//!
//! In the learning data flow: feature matrix + folds -> per-fold standardised copies -> scores.
//! Every fold gets its own [`Standardiser`] fitted on that fold's training rows only, and a
//! standardised copy of the data made with it ([`StandardisedFolds`]); feature subsets then pick
//! columns from those copies, so forward selection does not refit scalers per candidate. Grid
//! points and folds are scored in parallel (rayon, one task per grid point and fold).
//!
//! gamma is searched as a scale s with gamma = s / d for d features: standardised features put
//! the mean squared distance between windows near 2 d, so s = 1 is libsvm's default 1 / d and
//! the optimum moves little when the feature subset changes size.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use ndarray::{Array2, ArrayView2};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::folds::Split;
use super::scaler::Standardiser;
use super::svm::{OvoClassifier, SvmHyper};
use super::LearnError;

/// One fold: its split and every row standardised with the fold's training-rows scaler.
#[derive(Debug, Clone)]
pub struct StandardisedFold {
    /// The split (indices into the problem's rows).
    pub split: Split,
    /// The scaler, fitted on `split.train` only.
    pub scaler: Standardiser,
    /// All rows, standardised with `scaler`.
    pub z: Array2<f64>,
}

/// The folds of one classification problem, ready for scoring feature subsets.
#[derive(Debug, Clone)]
pub struct StandardisedFolds {
    /// The folds.
    pub folds: Vec<StandardisedFold>,
    /// Class of each row.
    pub labels: Vec<usize>,
    /// Number of classes.
    pub classes: usize,
}

impl StandardisedFolds {
    /// Fits one scaler per fold on its training rows and standardises every row with it.
    pub fn new(
        x: ArrayView2<'_, f64>,
        labels: &[usize],
        classes: usize,
        splits: Vec<Split>,
    ) -> Self {
        let all: Vec<usize> = (0..x.ncols()).collect();
        let rows: Vec<usize> = (0..x.nrows()).collect();
        let folds = splits
            .into_par_iter()
            .map(|split| {
                let scaler = Standardiser::fit_rows(x, &split.train);
                let z = scaler.transform_rows(x, &rows, &all);
                StandardisedFold { split, scaler, z }
            })
            .collect();
        Self {
            folds,
            labels: labels.to_vec(),
            classes,
        }
    }

    /// Fits the classifier on fold `f`'s training rows over `columns`.
    pub fn fit_fold(
        &self,
        f: usize,
        columns: &[usize],
        h: &SvmHyper,
        cancel: &AtomicBool,
    ) -> Result<OvoClassifier, LearnError> {
        let fold = &self.folds[f];
        let x = pick(fold.z.view(), &fold.split.train, columns);
        let labels: Vec<usize> = fold.split.train.iter().map(|&r| self.labels[r]).collect();
        OvoClassifier::fit(x.view(), &labels, self.classes, h, cancel)
    }

    /// Fold `f`'s test rows with their pair decision values and vote.
    pub fn fold_decisions(
        &self,
        f: usize,
        columns: &[usize],
        h: &SvmHyper,
        cancel: &AtomicBool,
    ) -> Result<Vec<(usize, Vec<f64>, usize)>, LearnError> {
        let model = self.fit_fold(f, columns, h, cancel)?;
        let fold = &self.folds[f];
        let (mut kernel, mut v) = (Vec::new(), Vec::with_capacity(columns.len()));
        Ok(fold
            .split
            .test
            .iter()
            .map(|&r| {
                v.clear();
                v.extend(columns.iter().map(|&c| fold.z[(r, c)]));
                let mut d = Vec::new();
                model.decision_values(&v, &mut kernel, &mut d);
                let vote = model.vote(&d);
                (r, d, vote)
            })
            .collect())
    }

    /// Correct and total test predictions (by vote) of fold `f`.
    pub fn fold_score(
        &self,
        f: usize,
        columns: &[usize],
        h: &SvmHyper,
        cancel: &AtomicBool,
    ) -> Result<(usize, usize), LearnError> {
        let d = self.fold_decisions(f, columns, h, cancel)?;
        let right = d.iter().filter(|(r, _, v)| self.labels[*r] == *v).count();
        Ok((right, d.len()))
    }

    /// Cross-validated accuracy of `columns` with `h`, folds in parallel.
    pub fn accuracy(
        &self,
        columns: &[usize],
        h: &SvmHyper,
        cancel: &AtomicBool,
    ) -> Result<f64, LearnError> {
        let scores: Vec<(usize, usize)> = (0..self.folds.len())
            .into_par_iter()
            .map(|f| self.fold_score(f, columns, h, cancel))
            .collect::<Result<_, _>>()?;
        Ok(ratio(&scores))
    }
}

/// Pooled accuracy of per-fold (right, total) counts.
pub fn ratio(scores: &[(usize, usize)]) -> f64 {
    let (right, total) = scores.iter().fold((0, 0), |(a, b), &(r, t)| (a + r, b + t));
    if total == 0 {
        0.0
    } else {
        right as f64 / total as f64
    }
}

/// The given rows and columns of `z` as a new matrix.
pub fn pick(z: ArrayView2<'_, f64>, rows: &[usize], columns: &[usize]) -> Array2<f64> {
    let mut out = Array2::zeros((rows.len(), columns.len()));
    for (i, &r) in rows.iter().enumerate() {
        for (j, &c) in columns.iter().enumerate() {
            out[(i, j)] = z[(r, c)];
        }
    }
    out
}

/// One scored grid point.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GridPoint {
    /// Penalty C.
    pub c: f64,
    /// gamma times the number of features.
    pub gamma_scale: f64,
    /// Cross-validated window accuracy.
    pub accuracy: f64,
}

/// Scores every (C, gamma scale) pair on `columns`; returns all points and the best one
/// (highest accuracy; ties to the smaller C, then the smaller gamma: the smoother model).
#[allow(clippy::too_many_arguments)]
pub fn grid_search(
    folds: &StandardisedFolds,
    columns: &[usize],
    c_grid: &[f64],
    gamma_scale_grid: &[f64],
    tolerance: f64,
    progress: &(dyn Fn(f64) + Sync),
    cancel: &AtomicBool,
) -> Result<(Vec<GridPoint>, GridPoint), LearnError> {
    let d = columns.len().max(1) as f64;
    let points: Vec<(f64, f64)> = c_grid
        .iter()
        .flat_map(|&c| gamma_scale_grid.iter().map(move |&g| (c, g)))
        .collect();
    let tasks: Vec<(usize, usize)> = (0..points.len())
        .flat_map(|p| (0..folds.folds.len()).map(move |f| (p, f)))
        .collect();
    let done = AtomicUsize::new(0);
    let scores: Vec<(usize, usize)> = tasks
        .par_iter()
        .map(|&(p, f)| {
            if cancel.load(Ordering::Relaxed) {
                return Err(LearnError::Cancelled);
            }
            let (c, g) = points[p];
            let h = SvmHyper {
                c,
                gamma: g / d,
                tolerance,
            };
            let s = folds.fold_score(f, columns, &h, cancel)?;
            progress((done.fetch_add(1, Ordering::Relaxed) + 1) as f64 / tasks.len() as f64);
            Ok(s)
        })
        .collect::<Result<_, _>>()?;
    let k = folds.folds.len();
    let scored: Vec<GridPoint> = points
        .iter()
        .enumerate()
        .map(|(p, &(c, g))| GridPoint {
            c,
            gamma_scale: g,
            accuracy: ratio(&scores[p * k..(p + 1) * k]),
        })
        .collect();
    let best = *scored
        .iter()
        .max_by(|a, b| {
            a.accuracy
                .total_cmp(&b.accuracy)
                .then(b.c.total_cmp(&a.c))
                .then(b.gamma_scale.total_cmp(&a.gamma_scale))
        })
        .ok_or_else(|| LearnError::Config("empty hyperparameter grid".into()))?;
    Ok((scored, best))
}
