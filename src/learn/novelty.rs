//! Healthy-only scoring: how far a window's features lie from a gearbox's healthy windows, for a
//! plant that owns healthy recordings but no faulty ones.
//!
//! Beside the classifier ([`super::svm`]) in the learning layer; it takes the same feature rows.
//! Two scorers, measured against each other (`gearbox-diag evaluate --novelty`):
//! - [`RobustGaussian`]: features standardised by median and MAD, then a Mahalanobis distance
//!   under a covariance estimated from the most central share of the rows (the C-steps of
//!   Rousseeuw & Van Driessen's minimum covariance determinant, 1999), shrunk towards the
//!   identity so that more features than rows still give a positive definite matrix (Ledoit &
//!   Wolf's target). A glitched healthy window then neither inflates the covariance nor hides
//!   a fault.
//! - [`OneClassSvm`]: Schoelkopf's nu one-class SVM (linfa-svm) with a Gaussian kernel whose width
//!   is the median squared distance between the standardised rows.
//!
//! Both score "higher is more anomalous"; [`threshold_for_rate`] turns held-out healthy scores
//! into the alarm threshold for a target false-alarm rate, and [`roc_auc`] measures separation
//! independent of any threshold.

use linfa::dataset::Pr;
use linfa::prelude::*;
use linfa_svm::Svm;
use nalgebra::DMatrix;
use ndarray::{Array1, Array2, ArrayView2};

use super::LearnError;

/// Share of the rows the robust covariance is estimated from (the rest may be outliers).
pub const SUPPORT_FRACTION: f64 = 0.75;

/// Weight of the identity in the shrunk covariance: (1 - s) S + s I on standardised features.
pub const SHRINKAGE: f64 = 0.1;

/// Concentration steps of the robust covariance (it converges in a handful).
const C_STEPS: usize = 10;

/// Median and median absolute deviation (scaled to a normal's sigma) of every column.
#[derive(Debug, Clone, PartialEq)]
pub struct RobustScaler {
    /// Column medians.
    pub median: Vec<f64>,
    /// Column MADs times 1.4826; a constant column gets 1 (it carries no information).
    pub scale: Vec<f64>,
}

impl RobustScaler {
    /// Fits the scaler to the rows of `x`.
    pub fn fit(x: ArrayView2<'_, f64>) -> Self {
        let (median, scale) = x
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
        Self { median, scale }
    }

    /// The row standardised.
    pub fn apply(&self, row: &[f64]) -> Vec<f64> {
        row.iter()
            .zip(self.median.iter().zip(&self.scale))
            .map(|(v, (m, s))| (v - m) / s)
            .collect()
    }

    /// Every row of `x` standardised.
    pub fn transform(&self, x: ArrayView2<'_, f64>) -> Array2<f64> {
        let mut z = x.to_owned();
        for mut row in z.rows_mut() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = (*v - self.median[j]) / self.scale[j];
            }
        }
        z
    }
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

/// A robust Gaussian model of healthy rows: the Mahalanobis distance of a row from it.
#[derive(Debug, Clone, PartialEq)]
pub struct RobustGaussian {
    scaler: RobustScaler,
    mean: Vec<f64>,
    /// Inverse of the shrunk robust covariance of the standardised rows.
    precision: DMatrix<f64>,
}

impl RobustGaussian {
    /// Fits to the rows of `x` (at least 2 rows, finite values).
    pub fn fit(x: ArrayView2<'_, f64>) -> Result<Self, LearnError> {
        let (n, p) = x.dim();
        if n < 2 || p == 0 {
            return Err(LearnError::Data(format!(
                "a healthy model needs at least 2 windows and 1 feature, got {n} x {p}"
            )));
        }
        let scaler = RobustScaler::fit(x);
        let z = scaler.transform(x);
        let h = ((SUPPORT_FRACTION * n as f64).ceil() as usize).clamp(2.min(n), n);
        let mut subset: Vec<usize> = (0..n).collect();
        let mut model = Self::moments(&z, &subset, scaler.clone())?;
        for _ in 0..C_STEPS {
            let mut by_distance: Vec<(f64, usize)> = (0..n)
                .map(|i| {
                    (
                        model.distance_standardised(z.row(i).as_slice().unwrap_or(&[])),
                        i,
                    )
                })
                .collect();
            by_distance.sort_by(|a, b| a.0.total_cmp(&b.0));
            let mut next: Vec<usize> = by_distance[..h].iter().map(|&(_, i)| i).collect();
            next.sort_unstable();
            if next == subset {
                break;
            }
            subset = next;
            model = Self::moments(&z, &subset, scaler.clone())?;
        }
        Ok(model)
    }

    /// Mean and shrunk covariance of the standardised rows `subset` of `z`.
    fn moments(
        z: &Array2<f64>,
        subset: &[usize],
        scaler: RobustScaler,
    ) -> Result<Self, LearnError> {
        let p = z.ncols();
        let k = subset.len() as f64;
        let mut mean = vec![0.0; p];
        for &i in subset {
            for (m, v) in mean.iter_mut().zip(z.row(i)) {
                *m += v / k;
            }
        }
        let mut cov = DMatrix::<f64>::zeros(p, p);
        for &i in subset {
            let d: Vec<f64> = z.row(i).iter().zip(&mean).map(|(v, m)| v - m).collect();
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
        let shrunk = cov * (1.0 - SHRINKAGE) + DMatrix::<f64>::identity(p, p) * SHRINKAGE;
        let precision = shrunk.cholesky().map(|c| c.inverse()).ok_or_else(|| {
            LearnError::Data("the healthy windows' covariance is not positive definite".into())
        })?;
        Ok(Self {
            scaler,
            mean,
            precision,
        })
    }

    fn distance_standardised(&self, z: &[f64]) -> f64 {
        let d =
            nalgebra::DVector::from_iterator(z.len(), z.iter().zip(&self.mean).map(|(v, m)| v - m));
        (d.transpose() * &self.precision * &d)[(0, 0)]
            .max(0.0)
            .sqrt()
    }

    /// Mahalanobis distance of a raw feature row from the healthy rows.
    pub fn score(&self, row: &[f64]) -> f64 {
        self.distance_standardised(&self.scaler.apply(row))
    }
}

/// A nu one-class SVM on robustly standardised rows.
pub struct OneClassSvm {
    scaler: RobustScaler,
    svm: Svm<f64, bool>,
}

impl std::fmt::Debug for OneClassSvm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OneClassSvm")
            .field("support_vectors", &self.svm.nsupport())
            .finish()
    }
}

impl OneClassSvm {
    /// Fits to the rows of `x` with the share `nu` of training rows allowed outside.
    pub fn fit(x: ArrayView2<'_, f64>, nu: f64) -> Result<Self, LearnError> {
        let n = x.nrows();
        if n < 2 || !(nu > 0.0 && nu <= 1.0) {
            return Err(LearnError::Data(format!(
                "a one-class SVM needs at least 2 windows and nu in (0, 1], got {n} and {nu}"
            )));
        }
        let scaler = RobustScaler::fit(x);
        let z = scaler.transform(x);
        let width = median_squared_distance(&z);
        let targets = Array1::from_elem(n, ());
        let dataset = DatasetBase::new(z.view(), targets.view());
        let svm = Svm::<f64, Pr>::params()
            .nu_weight(nu)
            .gaussian_kernel(width)
            .fit(&dataset)
            .map_err(|e| LearnError::Data(format!("one-class SVM: {e}")))?;
        Ok(Self { scaler, svm })
    }

    /// Anomaly score of a raw feature row: rho minus the decision sum (positive outside).
    pub fn score(&self, row: &[f64]) -> f64 {
        let z = Array1::from(self.scaler.apply(row));
        self.svm.rho - self.svm.weighted_sum(&z)
    }
}

/// Median of the squared distances between rows (all pairs up to 200 rows, a stride beyond).
fn median_squared_distance(z: &Array2<f64>) -> f64 {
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
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};

    fn gaussian_rows(n: usize, p: usize, seed: u64) -> Array2<f64> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        Array2::from_shape_fn((n, p), |(_, j)| {
            let z: f64 = StandardNormal.sample(&mut rng);
            10.0 + (j + 1) as f64 * z
        })
    }

    #[test]
    fn the_robust_distance_ignores_outliers_in_training_and_flags_shifted_rows() {
        let mut x = gaussian_rows(400, 4, 1);
        // A tenth of the training rows are glitches far away.
        for i in 0..40 {
            x[(i, 0)] = 1e3;
        }
        let model = RobustGaussian::fit(x.view()).unwrap();
        let clean = gaussian_rows(200, 4, 2);
        let healthy: Vec<f64> = clean
            .rows()
            .into_iter()
            .map(|r| model.score(r.as_slice().unwrap()))
            .collect();
        let mut shifted = clean.clone();
        shifted.column_mut(0).mapv_inplace(|v| v + 4.0);
        let faulty: Vec<f64> = shifted
            .rows()
            .into_iter()
            .map(|r| model.score(r.as_slice().unwrap()))
            .collect();
        assert!(
            roc_auc(&healthy, &faulty) > 0.95,
            "{}",
            roc_auc(&healthy, &faulty)
        );
        // Healthy rows sit at about sqrt(p) = 2 from the centre, not inflated by the glitches.
        let mut sorted = healthy.clone();
        let median = median_of(&mut sorted);
        assert!((1.2..3.0).contains(&median), "{median}");
    }

    #[test]
    fn more_features_than_rows_still_fit() {
        let x = gaussian_rows(20, 50, 3);
        let model = RobustGaussian::fit(x.view()).unwrap();
        assert!(model.score(x.row(0).as_slice().unwrap()).is_finite());
    }

    #[test]
    fn the_one_class_svm_scores_far_rows_higher() {
        let x = gaussian_rows(200, 3, 4);
        let model = OneClassSvm::fit(x.view(), 0.05).unwrap();
        let near = model.score(&[10.0, 10.0, 10.0]);
        let far = model.score(&[30.0, 10.0, 10.0]);
        assert!(far > near, "{far} vs {near}");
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
