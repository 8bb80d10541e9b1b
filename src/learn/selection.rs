//! Greedy forward feature selection (as in the paper), scored by group cross-validation.
//!
//! Start from no feature; at each step add the candidate whose addition gives the highest
//! cross-validated accuracy; stop after `max_features` or after `patience` steps without a gain
//! of at least `min_gain`, and keep the shortest prefix with the best accuracy.
//!
//! Cost: with m candidates, s steps, g gamma scales and k folds, about s m g k one-vs-one fits
//! (each of K (K - 1) / 2 binary SMO problems on 2 / K of the fold's windows). With the defaults
//! (m = 30 candidates pre-ranked by Fisher score out of 86, s <= 12, g = 3, k = 5, K = 6) that is
//! at most 5,400 multi-class fits of about 500 windows, run in parallel one task per
//! (candidate, gamma, fold); most runs stop well before 12 steps. Pre-ranking is what keeps it
//! tractable: all 86 features would cost almost 3 times as much for little gain (the low-ranked
//! features are mostly redundant Legendre coefficients).

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::grid::{ratio, StandardisedFolds};
use super::svm::SvmHyper;
use super::LearnError;

/// The selected columns and the accuracy after each step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SelectionOutcome {
    /// Selected columns, in the order they were added.
    pub selected: Vec<usize>,
    /// (column added, cross-validated accuracy with it) for every step taken.
    pub path: Vec<(usize, f64)>,
}

/// Runs forward selection over `candidates` with a fixed C; each candidate subset is scored at
/// its best gamma scale of `gamma_scales` (gamma = scale / d): one gamma chosen on all
/// candidates is far too wide for the first one or two features.
#[allow(clippy::too_many_arguments)]
pub fn forward_select(
    folds: &StandardisedFolds,
    candidates: &[usize],
    c: f64,
    gamma_scales: &[f64],
    tolerance: f64,
    max_features: usize,
    patience: usize,
    min_gain: f64,
    progress: &(dyn Fn(f64) + Sync),
    cancel: &AtomicBool,
) -> Result<SelectionOutcome, LearnError> {
    let max_steps = max_features.min(candidates.len());
    let mut selected: Vec<usize> = Vec::new();
    let mut path = Vec::new();
    let mut best_acc = f64::NEG_INFINITY;
    let mut since_gain = 0;
    let k = folds.folds.len();
    for step in 0..max_steps {
        let remaining: Vec<usize> = candidates
            .iter()
            .copied()
            .filter(|c| !selected.contains(c))
            .collect();
        let d = (selected.len() + 1) as f64;
        let g = gamma_scales.len().max(1);
        let tasks: Vec<(usize, usize, usize)> = (0..remaining.len())
            .flat_map(|i| (0..g).flat_map(move |s| (0..k).map(move |f| (i, s, f))))
            .collect();
        let done = AtomicUsize::new(0);
        let scores: Vec<(usize, usize)> = tasks
            .par_iter()
            .map(|&(i, s, f)| {
                if cancel.load(Ordering::Relaxed) {
                    return Err(LearnError::Cancelled);
                }
                let mut columns = selected.clone();
                columns.push(remaining[i]);
                let h = SvmHyper {
                    c,
                    gamma: gamma_scales[s] / d,
                    tolerance,
                };
                let s = folds.fold_score(f, &columns, &h, cancel)?;
                let n = done.fetch_add(1, Ordering::Relaxed) + 1;
                progress((step as f64 + n as f64 / tasks.len() as f64) / max_steps as f64);
                Ok(s)
            })
            .collect::<Result<_, _>>()?;
        // Best candidate; ties go to the earlier (higher-ranked) candidate.
        let (best_i, acc) = (0..remaining.len())
            .map(|i| {
                let best = (0..g)
                    .map(|s| ratio(&scores[(i * g + s) * k..(i * g + s + 1) * k]))
                    .fold(f64::NEG_INFINITY, f64::max);
                (i, best)
            })
            .fold((0, f64::NEG_INFINITY), |best, cur| {
                if cur.1 > best.1 {
                    cur
                } else {
                    best
                }
            });
        selected.push(remaining[best_i]);
        path.push((remaining[best_i], acc));
        if acc >= best_acc + min_gain {
            since_gain = 0;
        } else {
            since_gain += 1;
        }
        best_acc = best_acc.max(acc);
        if since_gain >= patience.max(1) || acc >= 1.0 {
            break;
        }
    }
    // The shortest prefix that reaches the best accuracy seen.
    let best_len = path
        .iter()
        .position(|&(_, a)| a >= best_acc)
        .map_or(0, |i| i + 1);
    progress(1.0);
    selected.truncate(best_len);
    Ok(SelectionOutcome { selected, path })
}
