//! Healthy-only scoring: how far a window's features lie from a gearbox's healthy windows, for a
//! plant that owns healthy recordings but no faulty ones.
//!
//! Beside the classifier ([`super::svm`]) in the learning layer; it takes the same feature rows,
//! standardised by median and MAD ([`robust_standardiser`]), so one glitched window moves neither
//! centre nor scale. Three scorers ([`ScorerKind`]), measured against each other
//! (`gearbox-diag evaluate --novelty-train-groups ...`, `docs/evaluation.md`):
//! - `mahalanobis`: the Mahalanobis distance under the covariance of the healthy rows left after
//!   a screen of gross outliers (any feature beyond [`SCREEN_Z`] robust sigmas), with only a
//!   ridge of [`RIDGE`] of the mean variance. Measured on the SpectraQuest recordings, a fault
//!   shows in the covariance's smallest directions: shrinking it towards the identity (even by
//!   Ledoit and Wolf's optimal 7 %) or trimming a quarter of the rows (MCD) hides it.
//! - `trimmed_mahalanobis`: the covariance of the most central 75 % of the rows (the C-steps of
//!   Rousseeuw & Van Driessen's minimum covariance determinant, 1999) shrunk 10 % towards the
//!   identity: the robust baseline the issue names, kept for comparison.
//! - `one_class_svm`: Schoelkopf's nu one-class SVM (linfa-svm) with a Gaussian kernel whose width
//!   is the median squared distance between the rows.
//!
//! Every scorer scores "higher is more anomalous" and is plain data ([`NoveltyScorer`]), so a
//! model file stores it; [`threshold_for_rate`] turns held-out healthy scores into the alarm
//! threshold for a target false-alarm rate, and [`roc_auc`] measures separation independent of
//! any threshold.

use linfa::dataset::Pr;
use linfa::prelude::*;
use linfa_svm::Svm;
use nalgebra::DMatrix;
use ndarray::{Array1, Array2, ArrayView2};
use serde::{Deserialize, Serialize};

use super::scaler::Standardiser;
use super::svm::KernelExpansion;
use super::LearnError;

/// Share of the rows the trimmed covariance is estimated from (the rest may be outliers).
pub const SUPPORT_FRACTION: f64 = 0.75;

/// Weight of the identity in the trimmed scorer's covariance: (1 - s) S + s I.
pub const SHRINKAGE: f64 = 0.1;

/// A training row with a standardised feature beyond this many robust sigmas is a glitch, not
/// healthy variation, and is left out of the `mahalanobis` covariance.
pub const SCREEN_Z: f64 = 12.0;

/// Ridge of the `mahalanobis` covariance, as a share of the mean variance: keeps it positive
/// definite (constant features, more features than rows) without blurring its small directions.
pub const RIDGE: f64 = 1e-6;

/// Concentration steps of the trimmed covariance (it converges in a handful).
const C_STEPS: usize = 10;

/// Which healthy-only scorer (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ScorerKind {
    /// Mahalanobis distance, gross outliers screened, ridge only.
    Mahalanobis,
    /// Mahalanobis distance under the trimmed, shrunk covariance (the baseline).
    TrimmedMahalanobis,
    /// nu one-class SVM.
    OneClassSvm,
}

impl ScorerKind {
    /// Every scorer, in the order reports list them.
    pub const ALL: [ScorerKind; 3] = [
        ScorerKind::Mahalanobis,
        ScorerKind::TrimmedMahalanobis,
        ScorerKind::OneClassSvm,
    ];

    /// The serialised name.
    pub fn name(self) -> &'static str {
        match self {
            ScorerKind::Mahalanobis => "mahalanobis",
            ScorerKind::TrimmedMahalanobis => "trimmed_mahalanobis",
            ScorerKind::OneClassSvm => "one_class_svm",
        }
    }

    /// Fits this scorer to standardised healthy rows `z`; `nu` is the one-class SVM's share of
    /// rows allowed outside (unused by the others).
    pub fn fit(self, z: ArrayView2<'_, f64>, nu: f64) -> Result<NoveltyScorer, LearnError> {
        match self {
            ScorerKind::Mahalanobis => Gaussian::fit_screened(z).map(NoveltyScorer::Gaussian),
            ScorerKind::TrimmedMahalanobis => Gaussian::fit_trimmed(z).map(NoveltyScorer::Gaussian),
            ScorerKind::OneClassSvm => fit_one_class_svm(z, nu).map(NoveltyScorer::OneClassSvm),
        }
    }
}

/// A fitted scorer of standardised rows: what a healthy-only model file stores.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum NoveltyScorer {
    /// A Mahalanobis distance.
    Gaussian(Gaussian),
    /// A one-class SVM's negated decision function (positive outside its boundary).
    OneClassSvm(KernelExpansion),
}

impl NoveltyScorer {
    /// Anomaly score of one standardised row (higher is more anomalous).
    pub fn score(&self, z: &[f64]) -> f64 {
        match self {
            NoveltyScorer::Gaussian(g) => g.distance(z),
            NoveltyScorer::OneClassSvm(e) => -e.decision(z),
        }
    }

    /// Feature dimension.
    pub fn dim(&self) -> usize {
        match self {
            NoveltyScorer::Gaussian(g) => g.mean.len(),
            NoveltyScorer::OneClassSvm(e) => e.dim,
        }
    }

    /// Whether the stored numbers fit together (for a model file's check).
    pub fn is_consistent(&self) -> bool {
        match self {
            NoveltyScorer::Gaussian(g) => {
                let p = g.mean.len();
                p > 0
                    && g.precision.len() == p * p
                    && g.mean.iter().chain(&g.precision).all(|v| v.is_finite())
            }
            NoveltyScorer::OneClassSvm(e) => {
                e.dim > 0 && !e.coef.is_empty() && e.support_vectors.len() == e.coef.len() * e.dim
            }
        }
    }
}

/// Median and MAD (scaled to a normal's sigma) of every column, as a [`Standardiser`]; a
/// constant column gets scale 1 (it carries no information).
pub fn robust_standardiser(x: ArrayView2<'_, f64>) -> Standardiser {
    let (mean, scale) = x
        .columns()
        .into_iter()
        .map(|c| {
            let mut v: Vec<f64> = c.to_vec();
            let m = median_of(&mut v);
            let mut dev: Vec<f64> = v.iter().map(|a| (a - m).abs()).collect();
            let mad = 1.4826 * median_of(&mut dev);
            (
                m,
                if mad > 0.0 && mad.is_finite() {
                    mad
                } else {
                    1.0
                },
            )
        })
        .unzip();
    Standardiser { mean, scale }
}

/// Fits `kind` to raw feature rows `x`: their median/MAD standardiser, then the scorer on the
/// rows standardised; returns both, and those standardised rows.
pub fn fit_standardised(
    kind: ScorerKind,
    x: ArrayView2<'_, f64>,
    nu: f64,
) -> Result<(Standardiser, NoveltyScorer, Array2<f64>), LearnError> {
    let standardiser = robust_standardiser(x);
    let rows: Vec<usize> = (0..x.nrows()).collect();
    let columns: Vec<usize> = (0..x.ncols()).collect();
    let z = standardiser.transform_rows(x, &rows, &columns);
    let scorer = kind.fit(z.view(), nu)?;
    Ok((standardiser, scorer, z))
}

/// Share of `scores` above `threshold` (0 for none): a false-alarm or a detection rate.
pub fn share_above(scores: &[f64], threshold: f64) -> f64 {
    scores.iter().filter(|&&s| s > threshold).count() as f64 / scores.len().max(1) as f64
}

/// Median of `v` (reordered); 0 for an empty slice.
fn median_of(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let mid = v.len() / 2;
    let upper = *v.select_nth_unstable_by(mid, f64::total_cmp).1;
    if v.len() % 2 == 1 {
        upper
    } else {
        let lower = v[..mid].iter().copied().fold(f64::NEG_INFINITY, f64::max);
        0.5 * (lower + upper)
    }
}

/// A Gaussian model of standardised healthy rows: the Mahalanobis distance of a row from it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Gaussian {
    /// Mean of the rows it was fitted on.
    pub mean: Vec<f64>,
    /// Inverse covariance, row-major p x p.
    pub precision: Vec<f64>,
}

impl Gaussian {
    /// The `mahalanobis` scorer: rows with a feature beyond [`SCREEN_Z`] dropped (unless that
    /// would leave fewer than half), the covariance of the rest with a ridge of [`RIDGE`].
    pub fn fit_screened(z: ArrayView2<'_, f64>) -> Result<Self, LearnError> {
        check_rows(z)?;
        let n = z.nrows();
        let kept: Vec<usize> = (0..n)
            .filter(|&i| z.row(i).iter().all(|v| v.abs() <= SCREEN_Z))
            .collect();
        let rows = if 2 * kept.len() >= n && kept.len() >= 2 {
            kept
        } else {
            (0..n).collect()
        };
        let (mean, cov) = moments(z, &rows);
        let mean_variance = cov.trace() / cov.nrows() as f64;
        let ridge = RIDGE
            * if mean_variance > 0.0 {
                mean_variance
            } else {
                1.0
            };
        Self::from_moments(mean, cov, ridge)
    }

    /// The `trimmed_mahalanobis` scorer: C-steps on [`SUPPORT_FRACTION`] of the rows, each
    /// covariance shrunk by [`SHRINKAGE`] towards the identity.
    pub fn fit_trimmed(z: ArrayView2<'_, f64>) -> Result<Self, LearnError> {
        check_rows(z)?;
        let n = z.nrows();
        let p = z.ncols();
        let shrunk = |rows: &[usize]| {
            let (mean, cov) = moments(z, rows);
            let cov = cov * (1.0 - SHRINKAGE) + DMatrix::<f64>::identity(p, p) * SHRINKAGE;
            Self::from_moments(mean, cov, 0.0)
        };
        let h = ((SUPPORT_FRACTION * n as f64).ceil() as usize).clamp(2.min(n), n);
        let mut subset: Vec<usize> = (0..n).collect();
        let mut model = shrunk(&subset)?;
        for _ in 0..C_STEPS {
            let mut by_distance: Vec<(f64, usize)> = (0..n)
                .map(|i| (model.distance(&z.row(i).to_vec()), i))
                .collect();
            by_distance.sort_by(|a, b| a.0.total_cmp(&b.0));
            let mut next: Vec<usize> = by_distance[..h].iter().map(|&(_, i)| i).collect();
            next.sort_unstable();
            if next == subset {
                break;
            }
            subset = next;
            model = shrunk(&subset)?;
        }
        Ok(model)
    }

    /// The precision of `cov + ridge I`.
    fn from_moments(mean: Vec<f64>, cov: DMatrix<f64>, ridge: f64) -> Result<Self, LearnError> {
        let p = mean.len();
        let cov = cov + DMatrix::<f64>::identity(p, p) * ridge;
        let precision = cov.cholesky().map(|c| c.inverse()).ok_or_else(|| {
            LearnError::Data("the healthy windows' covariance is not positive definite".into())
        })?;
        Ok(Self {
            mean,
            precision: precision.transpose().as_slice().to_vec(),
        })
    }

    /// Mahalanobis distance of a standardised row.
    pub fn distance(&self, z: &[f64]) -> f64 {
        let p = self.mean.len();
        let d: Vec<f64> = z.iter().zip(&self.mean).map(|(v, m)| v - m).collect();
        let mut q = 0.0;
        for (a, row) in self.precision.chunks_exact(p).enumerate() {
            let r: f64 = row.iter().zip(&d).map(|(w, x)| w * x).sum();
            q += d[a] * r;
        }
        q.max(0.0).sqrt()
    }
}

fn check_rows(z: ArrayView2<'_, f64>) -> Result<(), LearnError> {
    let (n, p) = z.dim();
    if n < 2 || p == 0 {
        return Err(LearnError::Data(format!(
            "a healthy model needs at least 2 windows and 1 feature, got {n} x {p}"
        )));
    }
    if z.iter().any(|v| !v.is_finite()) {
        return Err(LearnError::Data(
            "a healthy window's feature is not finite".into(),
        ));
    }
    Ok(())
}

/// Mean and covariance (divisor n - 1) of the rows `rows` of `z`.
fn moments(z: ArrayView2<'_, f64>, rows: &[usize]) -> (Vec<f64>, DMatrix<f64>) {
    let p = z.ncols();
    let k = rows.len() as f64;
    let mut mean = vec![0.0; p];
    for &i in rows {
        for (m, v) in mean.iter_mut().zip(z.row(i)) {
            *m += v / k;
        }
    }
    let mut cov = DMatrix::<f64>::zeros(p, p);
    let mut d = vec![0.0; p];
    for &i in rows {
        for ((t, v), m) in d.iter_mut().zip(z.row(i)).zip(&mean) {
            *t = v - m;
        }
        for a in 0..p {
            for b in 0..=a {
                cov[(a, b)] += d[a] * d[b] / (k - 1.0).max(1.0);
            }
        }
    }
    for a in 0..p {
        for b in 0..a {
            cov[(b, a)] = cov[(a, b)];
        }
    }
    (mean, cov)
}

/// A nu one-class SVM on standardised rows `z`, as a kernel expansion whose negated decision
/// value is the score.
fn fit_one_class_svm(z: ArrayView2<'_, f64>, nu: f64) -> Result<KernelExpansion, LearnError> {
    check_rows(z)?;
    let n = z.nrows();
    if !(nu > 0.0 && nu <= 1.0) {
        return Err(LearnError::Data(format!(
            "a one-class SVM needs nu in (0, 1], got {nu}"
        )));
    }
    let width = median_squared_distance(z);
    let targets = Array1::from_elem(n, ());
    let dataset = DatasetBase::new(z, targets.view());
    let svm: Svm<f64, bool> = Svm::<f64, Pr>::params()
        .nu_weight(nu)
        .gaussian_kernel(width)
        .fit(&dataset)
        .map_err(|e| LearnError::Data(format!("one-class SVM: {e}")))?;
    // linfa's Gaussian kernel is exp(-|a - b|^2 / width).
    let expansion = KernelExpansion::from_alpha(z, &svm.alpha, svm.rho, 1.0 / width);
    debug_assert!({
        let row = z.row(0).to_vec();
        let direct = svm.weighted_sum(&Array1::from(row.clone())) - svm.rho;
        (expansion.decision(&row) - direct).abs() <= 1e-9 * (1.0 + direct.abs())
    });
    Ok(expansion)
}

/// Median of the squared distances between rows (all pairs up to 200 rows, a stride beyond).
fn median_squared_distance(z: ArrayView2<'_, f64>) -> f64 {
    let n = z.nrows();
    let stride = n.div_ceil(200).max(1);
    let rows: Vec<usize> = (0..n).step_by(stride).collect();
    let mut d = Vec::with_capacity(rows.len() * rows.len() / 2);
    for (a, &i) in rows.iter().enumerate() {
        for &j in &rows[a + 1..] {
            d.push(
                z.row(i)
                    .iter()
                    .zip(z.row(j))
                    .map(|(x, y)| (x - y) * (x - y))
                    .sum::<f64>(),
            );
        }
    }
    let m = median_of(&mut d);
    if m > 0.0 {
        m
    } else {
        1.0
    }
}

/// The alarm threshold that `rate` of the held-out healthy `scores` exceed: their
/// (1 - rate) quantile (the largest score for a rate below 1 / n). NaN for no scores.
pub fn threshold_for_rate(scores: &[f64], rate: f64) -> f64 {
    let mut s: Vec<f64> = scores.iter().copied().filter(|v| v.is_finite()).collect();
    if s.is_empty() {
        return f64::NAN;
    }
    s.sort_by(f64::total_cmp);
    let allowed = (rate.clamp(0.0, 1.0) * s.len() as f64).floor() as usize;
    s[s.len() - 1 - allowed.min(s.len() - 1)]
}

/// Area under the ROC curve of scores that should be low (`healthy`) against scores that should
/// be high (`faulty`): the probability that a faulty score exceeds a healthy one, ties half
/// (Mann-Whitney). NaN when either side is empty.
pub fn roc_auc(healthy: &[f64], faulty: &[f64]) -> f64 {
    if healthy.is_empty() || faulty.is_empty() {
        return f64::NAN;
    }
    let mut h = healthy.to_vec();
    h.sort_by(f64::total_cmp);
    let mut wins = 0.0;
    for &f in faulty {
        let below = h.partition_point(|&v| v < f);
        let equal = h[below..].partition_point(|&v| v <= f);
        wins += below as f64 + 0.5 * equal as f64;
    }
    wins / (healthy.len() as f64 * faulty.len() as f64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::Array2;
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};

    fn gaussian_rows(n: usize, p: usize, seed: u64) -> Array2<f64> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        Array2::from_shape_fn((n, p), |(_, j)| {
            let z: f64 = StandardNormal.sample(&mut rng);
            10.0 + (j + 1) as f64 * z
        })
    }

    /// Scores of every row of `x` standardised by `s`.
    fn scores_of(m: &NoveltyScorer, s: &Standardiser, x: &Array2<f64>) -> Vec<f64> {
        x.rows()
            .into_iter()
            .map(|r| {
                let mut v = r.to_vec();
                s.apply(&mut v);
                m.score(&v)
            })
            .collect()
    }

    #[test]
    fn every_distance_scorer_ignores_glitches_in_training_and_flags_shifted_rows() {
        let mut x = gaussian_rows(400, 4, 1);
        // A tenth of the training rows are glitches far away.
        for i in 0..40 {
            x[(i, 0)] = 1e3;
        }
        let s = robust_standardiser(x.view());
        let z = s.transform_rows(x.view(), &(0..400).collect::<Vec<_>>(), &[0, 1, 2, 3]);
        for kind in [ScorerKind::Mahalanobis, ScorerKind::TrimmedMahalanobis] {
            let model = kind.fit(z.view(), 0.05).unwrap();
            assert!(model.is_consistent());
            let clean = gaussian_rows(200, 4, 2);
            let healthy = scores_of(&model, &s, &clean);
            let mut shifted = clean.clone();
            shifted.column_mut(0).mapv_inplace(|v| v + 4.0);
            let faulty = scores_of(&model, &s, &shifted);
            let auc = roc_auc(&healthy, &faulty);
            assert!(auc > 0.95, "{kind:?}: {auc}");
            // Healthy rows sit at about sqrt(p) = 2 from the centre, not inflated by glitches.
            let mut sorted = healthy.clone();
            let median = median_of(&mut sorted);
            assert!((1.2..3.0).contains(&median), "{kind:?}: {median}");
        }
    }

    #[test]
    fn the_screened_distance_is_the_exact_mahalanobis_distance_on_clean_rows() {
        // Two correlated features: the distance along the thin direction is large.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let z = Array2::from_shape_fn((2000, 2), |_| StandardNormal.sample(&mut rng));
        let mut x = z.clone();
        for mut r in x.rows_mut() {
            r[1] = r[0] + 0.1 * r[1];
        }
        let g = Gaussian::fit_screened(x.view()).unwrap();
        // x = (a, a + 0.1 b) with a, b standard normal: (1, 1) is a = 1, b = 0, at distance 1;
        // (1, -1) is a = 1, b = -20, at sqrt(401) = 20.02.
        let along = g.distance(&[1.0, 1.0]);
        let across = g.distance(&[1.0, -1.0]);
        assert!((along - 1.0).abs() < 0.1, "{along}");
        assert!((across - 20.0).abs() < 1.5, "{across}");
        // Shrinking towards the identity (the trimmed baseline) blurs exactly that direction.
        let t = Gaussian::fit_trimmed(x.view()).unwrap();
        assert!(t.distance(&[1.0, -1.0]) < 0.5 * across);
    }

    #[test]
    fn more_features_than_rows_still_fit() {
        let x = gaussian_rows(20, 50, 3);
        for kind in ScorerKind::ALL {
            let model = kind.fit(x.view(), 0.1).unwrap();
            assert!(model.score(&x.row(0).to_vec()).is_finite(), "{kind:?}");
        }
    }

    #[test]
    fn the_one_class_svm_scores_far_rows_higher_and_matches_linfa() {
        let x = gaussian_rows(200, 3, 4);
        let s = robust_standardiser(x.view());
        let z = s.transform_rows(x.view(), &(0..200).collect::<Vec<_>>(), &[0, 1, 2]);
        let model = ScorerKind::OneClassSvm.fit(z.view(), 0.05).unwrap();
        assert!(model.is_consistent());
        let near = model.score(&[0.0, 0.0, 0.0]);
        let far = model.score(&[8.0, 0.0, 0.0]);
        assert!(far > near, "{far} vs {near}");
        // About nu of the training rows lie outside (positive score).
        let outside = z
            .rows()
            .into_iter()
            .filter(|r| model.score(&r.to_vec()) > 1e-9)
            .count();
        assert!(outside <= 30, "{outside} of 200 outside at nu = 0.05");
    }

    #[test]
    fn threshold_and_auc_follow_their_definitions() {
        let scores: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(threshold_for_rate(&scores, 0.01), 99.0);
        assert_eq!(threshold_for_rate(&scores, 0.0), 100.0);
        assert_eq!(threshold_for_rate(&scores, 0.1), 90.0);
        assert!(threshold_for_rate(&[], 0.01).is_nan());
        assert_eq!(roc_auc(&[1.0, 2.0], &[3.0, 4.0]), 1.0);
        assert_eq!(roc_auc(&[3.0, 4.0], &[1.0, 2.0]), 0.0);
        assert_eq!(roc_auc(&[1.0], &[1.0]), 0.5);
    }
}
