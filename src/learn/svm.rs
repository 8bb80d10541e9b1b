//! RBF support vector machines: fitted with linfa-svm, stored and evaluated here.
//!
//! In the data flow features -> scaler -> SVMs -> verdict this is the model itself. linfa-svm
//! solves the SMO problems; its fitted `Svm` cannot be serialised, and its prediction walks the
//! support vectors through generic iterators, so the solution (signed alphas and rho) is copied
//! out into a [`KernelExpansion`] f(x) = sum_i coef_i exp(-gamma |x - sv_i|^2) - rho, which is
//! plain data (serde) and is evaluated with one tight loop per support vector.
//!
//! linfa traps, measured on this machine and avoided here: `shrinking(true)` returns wrong
//! models, so it is always off; its Gaussian kernel takes eps = 1 / gamma; its kernel matrix is
//! dense, n x n, so callers keep the number of windows per problem moderate (see
//! [`super::config::MAX_SVM_WINDOWS`]).
//!
//! Multi-class is one-vs-one ([`OvoClassifier`]): k (k - 1) / 2 binary problems, each on two
//! classes' windows only, which is cheaper than one-vs-rest for an SMO whose cost grows faster
//! than n. The pairs share support vectors, so the kernel row of a window is computed once over
//! the union of their support vectors. Class probabilities: each pair's decision value goes
//! through its Platt sigmoid (Platt 1999, fitted with the Newton method of Lin, Lin & Weng 2007
//! on cross-validated decision values), and the pairwise probabilities are coupled into one
//! distribution by the second method of Wu, Lin & Weng 2004 (as libsvm does).

use linfa::prelude::*;
use linfa_svm::Svm;
use ndarray::{Array1, ArrayView2};
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicBool, Ordering};

use super::LearnError;

/// Solver settings shared by every binary problem.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SvmHyper {
    /// Penalty C.
    pub c: f64,
    /// RBF width gamma in exp(-gamma |x - y|^2).
    pub gamma: f64,
    /// SMO stopping tolerance.
    pub tolerance: f64,
}

/// f(x) = sum_i coef_i exp(-gamma |x - sv_i|^2) - rho over stored support vectors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KernelExpansion {
    /// RBF width.
    pub gamma: f64,
    /// Feature dimension.
    pub dim: usize,
    /// Support vectors, row-major (`coef.len()` rows of `dim`).
    pub support_vectors: Vec<f64>,
    /// Signed coefficient of each support vector.
    pub coef: Vec<f64>,
    /// Offset.
    pub rho: f64,
}

/// exp(-gamma |a - b|^2).
#[inline]
pub fn rbf(a: &[f64], b: &[f64], gamma: f64) -> f64 {
    let mut lanes = [0.0; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let mut tail = 0.0;
    for (x, y) in ca.remainder().iter().zip(cb.remainder()) {
        tail += (x - y) * (x - y);
    }
    for (x, y) in ca.zip(cb) {
        for k in 0..4 {
            let d = x[k] - y[k];
            lanes[k] += d * d;
        }
    }
    (-gamma * ((lanes[0] + lanes[1]) + (lanes[2] + lanes[3]) + tail)).exp()
}

/// Coefficients below this are not support vectors (linfa's own threshold for f64).
const ALPHA_EPS: f64 = 100.0 * f64::EPSILON;

impl KernelExpansion {
    /// Decision value of one (standardised) feature vector.
    pub fn decision(&self, x: &[f64]) -> f64 {
        let mut f = -self.rho;
        for (sv, c) in self.support_vectors.chunks_exact(self.dim).zip(&self.coef) {
            f += c * rbf(sv, x, self.gamma);
        }
        f
    }

    /// Number of support vectors.
    pub fn len(&self) -> usize {
        self.coef.len()
    }

    /// Whether there is no support vector.
    pub fn is_empty(&self) -> bool {
        self.coef.is_empty()
    }

    /// The expansion of the rows of `x` whose coefficient is not zero.
    pub(crate) fn from_alpha(x: ArrayView2<'_, f64>, alpha: &[f64], rho: f64, gamma: f64) -> Self {
        let mut support_vectors = Vec::new();
        let mut coef = Vec::new();
        for (row, &a) in x.outer_iter().zip(alpha) {
            if a.abs() > ALPHA_EPS {
                support_vectors.extend(row.iter());
                coef.push(a);
            }
        }
        Self {
            gamma,
            dim: x.ncols(),
            support_vectors,
            coef,
            rho,
        }
    }
}

fn check_problem(x: ArrayView2<'_, f64>, n_targets: usize, h: &SvmHyper) -> Result<(), LearnError> {
    if x.nrows() != n_targets || x.nrows() < 2 {
        return Err(LearnError::Data(format!(
            "an SVM problem needs at least 2 rows and one target per row ({} rows, {} targets)",
            x.nrows(),
            n_targets
        )));
    }
    if !(h.c > 0.0 && h.gamma > 0.0 && h.tolerance > 0.0) {
        return Err(LearnError::Svm(format!("invalid hyperparameters {h:?}")));
    }
    if x.iter().any(|v| !v.is_finite()) {
        return Err(LearnError::Data("a feature value is not finite".into()));
    }
    Ok(())
}

/// Fits a binary C-SVC on standardised rows; `positive[i]` is row i's label. Returns the
/// expansion whose positive decision values mean "positive" and the signed alpha per row.
pub fn fit_binary(
    x: ArrayView2<'_, f64>,
    positive: &[bool],
    h: &SvmHyper,
) -> Result<(KernelExpansion, Vec<f64>), LearnError> {
    check_problem(x, positive.len(), h)?;
    if positive.iter().all(|&p| p) || positive.iter().all(|&p| !p) {
        return Err(LearnError::Data(
            "a binary SVM problem needs windows of both classes".into(),
        ));
    }
    let dataset = Dataset::new(x.to_owned(), Array1::from(positive.to_vec()));
    let model: Svm<f64, bool> = Svm::<f64, bool>::params()
        .pos_neg_weights(h.c, h.c)
        .gaussian_kernel(1.0 / h.gamma)
        .eps(h.tolerance)
        .shrinking(false)
        .fit(&dataset)
        .map_err(|e| LearnError::Svm(e.to_string()))?;
    let expansion = KernelExpansion::from_alpha(x, &model.alpha, model.rho, h.gamma);
    Ok((expansion, model.alpha))
}

/// Fits an epsilon-SVR on standardised rows.
pub fn fit_regression(
    x: ArrayView2<'_, f64>,
    target: &[f64],
    epsilon: f64,
    h: &SvmHyper,
) -> Result<KernelExpansion, LearnError> {
    check_problem(x, target.len(), h)?;
    let dataset = Dataset::new(x.to_owned(), Array1::from(target.to_vec()));
    let model: Svm<f64, f64> = Svm::<f64, f64>::params()
        .c_svr(h.c, Some(epsilon))
        .gaussian_kernel(1.0 / h.gamma)
        .eps(h.tolerance)
        .shrinking(false)
        .fit(&dataset)
        .map_err(|e| LearnError::Svm(e.to_string()))?;
    Ok(KernelExpansion::from_alpha(
        x,
        &model.alpha,
        model.rho,
        h.gamma,
    ))
}

/// Platt sigmoid P(positive | f) = 1 / (1 + exp(a f + b)).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Platt {
    /// Slope (negative when positive decision values mean "positive").
    pub a: f64,
    /// Offset.
    pub b: f64,
}

impl Platt {
    /// Uncalibrated default: a steep sigmoid through 0.
    pub const UNCALIBRATED: Platt = Platt { a: -2.0, b: 0.0 };

    /// P(positive | decision value).
    #[inline]
    pub fn probability(&self, f: f64) -> f64 {
        let z = self.a * f + self.b;
        if z >= 0.0 {
            (-z).exp() / (1.0 + (-z).exp())
        } else {
            1.0 / (1.0 + z.exp())
        }
    }

    /// Fits a and b to decision values and labels by Newton's method with backtracking
    /// (Lin, Lin & Weng 2007, "A note on Platt's probabilistic outputs", Algorithm 1), with
    /// Platt's smoothed targets (N+ + 1) / (N+ + 2) and 1 / (N- + 2).
    pub fn fit(decision: &[f64], positive: &[bool]) -> Platt {
        let prior1 = positive.iter().filter(|&&p| p).count() as f64;
        let prior0 = positive.len() as f64 - prior1;
        if prior1 == 0.0 || prior0 == 0.0 {
            return Platt::UNCALIBRATED;
        }
        let hi = (prior1 + 1.0) / (prior1 + 2.0);
        let lo = 1.0 / (prior0 + 2.0);
        let t: Vec<f64> = positive.iter().map(|&p| if p { hi } else { lo }).collect();
        let (min_step, sigma, max_iter) = (1e-10, 1e-12, 100);
        let mut a = 0.0;
        let mut b = ((prior0 + 1.0) / (prior1 + 1.0)).ln();
        let objective = |a: f64, b: f64| -> f64 {
            decision
                .iter()
                .zip(&t)
                .map(|(&f, &ti)| {
                    let z = f * a + b;
                    if z >= 0.0 {
                        ti * z + (1.0 + (-z).exp()).ln()
                    } else {
                        (ti - 1.0) * z + (1.0 + z.exp()).ln()
                    }
                })
                .sum()
        };
        let mut fval = objective(a, b);
        for _ in 0..max_iter {
            let (mut h11, mut h22, mut h21, mut g1, mut g2) = (sigma, sigma, 0.0, 0.0, 0.0);
            for (&f, &ti) in decision.iter().zip(&t) {
                let z = f * a + b;
                let (p, q) = if z >= 0.0 {
                    let e = (-z).exp();
                    (e / (1.0 + e), 1.0 / (1.0 + e))
                } else {
                    let e = z.exp();
                    (1.0 / (1.0 + e), e / (1.0 + e))
                };
                let d2 = p * q;
                h11 += f * f * d2;
                h22 += d2;
                h21 += f * d2;
                let d1 = ti - p;
                g1 += f * d1;
                g2 += d1;
            }
            if g1.abs() < 1e-5 && g2.abs() < 1e-5 {
                break;
            }
            let det = h11 * h22 - h21 * h21;
            let da = -(h22 * g1 - h21 * g2) / det;
            let db = -(-h21 * g1 + h11 * g2) / det;
            let gd = g1 * da + g2 * db;
            let mut step = 1.0;
            let mut improved = false;
            while step >= min_step {
                let (na, nb) = (a + step * da, b + step * db);
                let nf = objective(na, nb);
                if nf < fval + 1e-4 * step * gd {
                    (a, b, fval) = (na, nb, nf);
                    improved = true;
                    break;
                }
                step /= 2.0;
            }
            if !improved {
                break;
            }
        }
        if a > 0.0 {
            // Out of fold, the classifier ranked worse than chance (tiny or unlearnable data):
            // a rising sigmoid would turn the final model's confident answers into confident
            // wrong ones. The decision value then carries no usable information: the prior.
            return Platt {
                a: 0.0,
                b: ((prior0 + 1.0) / (prior1 + 1.0)).ln(),
            };
        }
        Platt { a, b }
    }
}

/// One binary problem of the one-vs-one scheme: `positive` against `negative`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PairModel {
    /// Class whose decision values are positive.
    pub positive: usize,
    /// The other class.
    pub negative: usize,
    /// Indices into [`OvoClassifier::support_vectors`].
    pub support: Vec<u32>,
    /// Signed coefficient of each of those support vectors.
    pub coef: Vec<f64>,
    /// Offset.
    pub rho: f64,
    /// Calibration of this pair's decision value.
    pub platt: Platt,
}

/// One-vs-one multi-class RBF SVM over standardised features.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OvoClassifier {
    /// Number of classes.
    pub classes: usize,
    /// RBF width.
    pub gamma: f64,
    /// Feature dimension.
    pub dim: usize,
    /// The union of every pair's support vectors, row-major.
    pub support_vectors: Vec<f64>,
    /// The k (k - 1) / 2 pairs, (0, 1), (0, 2), ..., (k - 2, k - 1).
    pub pairs: Vec<PairModel>,
}

impl OvoClassifier {
    /// Fits every pair on the rows of its two classes; `labels[i]` in `0..classes`. The
    /// `cancel` flag is read before each pair: one pair's fit is the longest a cancelled
    /// training runs on.
    pub fn fit(
        x: ArrayView2<'_, f64>,
        labels: &[usize],
        classes: usize,
        h: &SvmHyper,
        cancel: &AtomicBool,
    ) -> Result<Self, LearnError> {
        let mut pairs = Vec::new();
        let mut sv_of_row: Vec<Option<u32>> = vec![None; x.nrows()];
        let mut support_vectors = Vec::new();
        let mut n_sv = 0u32;
        for i in 0..classes {
            for j in i + 1..classes {
                if cancel.load(Ordering::Relaxed) {
                    return Err(LearnError::Cancelled);
                }
                let rows: Vec<usize> = (0..x.nrows())
                    .filter(|&r| labels[r] == i || labels[r] == j)
                    .collect();
                let sub = x.select(ndarray::Axis(0), &rows);
                let positive: Vec<bool> = rows.iter().map(|&r| labels[r] == i).collect();
                let (expansion, alpha) = fit_binary(sub.view(), &positive, h)
                    .map_err(|e| LearnError::Data(format!("classes {i} and {j}: {e}")))?;
                let mut support = Vec::new();
                let mut coef = Vec::new();
                for (&r, &a) in rows.iter().zip(&alpha) {
                    if a.abs() > ALPHA_EPS {
                        let id = *sv_of_row[r].get_or_insert_with(|| {
                            support_vectors.extend(x.row(r).iter());
                            n_sv += 1;
                            n_sv - 1
                        });
                        support.push(id);
                        coef.push(a);
                    }
                }
                pairs.push(PairModel {
                    positive: i,
                    negative: j,
                    support,
                    coef,
                    rho: expansion.rho,
                    platt: Platt::UNCALIBRATED,
                });
            }
        }
        Ok(Self {
            classes,
            gamma: h.gamma,
            dim: x.ncols(),
            support_vectors,
            pairs,
        })
    }

    /// Number of distinct support vectors.
    pub fn support_vector_count(&self) -> usize {
        self.support_vectors.len() / self.dim.max(1)
    }

    /// Decision value of every pair for one standardised vector; `kernel` is scratch.
    pub fn decision_values(&self, x: &[f64], kernel: &mut Vec<f64>, out: &mut Vec<f64>) {
        kernel.clear();
        kernel.extend(
            self.support_vectors
                .chunks_exact(self.dim)
                .map(|sv| rbf(sv, x, self.gamma)),
        );
        out.clear();
        out.extend(self.pairs.iter().map(|p| {
            let mut f = -p.rho;
            for (&s, &c) in p.support.iter().zip(&p.coef) {
                f += c * kernel[s as usize];
            }
            f
        }));
    }

    /// Majority vote over the pairs (ties to the lower class index).
    pub fn vote(&self, decision: &[f64]) -> usize {
        let mut votes = vec![0usize; self.classes];
        for (p, &f) in self.pairs.iter().zip(decision) {
            votes[if f >= 0.0 { p.positive } else { p.negative }] += 1;
        }
        let best = votes.iter().copied().max().unwrap_or(0);
        votes.iter().position(|&v| v == best).unwrap_or(0)
    }

    /// Calibrated class probabilities from the pairs' decision values.
    pub fn probabilities(&self, decision: &[f64], out: &mut [f64]) {
        let k = self.classes;
        let mut r = vec![0.0; k * k];
        for (p, &f) in self.pairs.iter().zip(decision) {
            let q = p.platt.probability(f).clamp(1e-7, 1.0 - 1e-7);
            r[p.positive * k + p.negative] = q;
            r[p.negative * k + p.positive] = 1.0 - q;
        }
        couple_pairwise(&r, k, out);
    }
}

/// Wu, Lin & Weng (2004), method 2: the class distribution p minimising
/// sum_i sum_{j != i} (r_ji p_i - r_ij p_j)^2 with sum p = 1, where r[i k + j] = P(i | i or j).
pub fn couple_pairwise(r: &[f64], k: usize, p: &mut [f64]) {
    if k == 1 {
        p[0] = 1.0;
        return;
    }
    let mut q = vec![0.0; k * k];
    for t in 0..k {
        for j in 0..k {
            if j != t {
                q[t * k + t] += r[j * k + t] * r[j * k + t];
                q[t * k + j] = -r[j * k + t] * r[t * k + j];
            }
        }
    }
    p.iter_mut().for_each(|v| *v = 1.0 / k as f64);
    let mut qp = vec![0.0; k];
    let eps = 0.005 / k as f64;
    for _ in 0..100.max(k) {
        let mut pqp = 0.0;
        for t in 0..k {
            qp[t] = (0..k).map(|j| q[t * k + j] * p[j]).sum();
            pqp += p[t] * qp[t];
        }
        let max_error = qp.iter().map(|v| (v - pqp).abs()).fold(0.0f64, f64::max);
        if max_error < eps {
            break;
        }
        for t in 0..k {
            let diff = (-qp[t] + pqp) / q[t * k + t];
            p[t] += diff;
            pqp = (pqp + diff * (diff * q[t * k + t] + 2.0 * qp[t])) / (1.0 + diff) / (1.0 + diff);
            for j in 0..k {
                qp[j] = (qp[j] + diff * q[t * k + j]) / (1.0 + diff);
                p[j] /= 1.0 + diff;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::Array2;

    fn two_blobs() -> (Array2<f64>, Vec<bool>) {
        let mut x = Array2::zeros((40, 2));
        let mut y = Vec::new();
        for i in 0..40 {
            let s = if i % 2 == 0 { 1.0 } else { -1.0 };
            let t = i as f64 * 0.37;
            x[(i, 0)] = s + 0.3 * t.sin();
            x[(i, 1)] = s + 0.3 * (1.7 * t).cos();
            y.push(s > 0.0);
        }
        (x, y)
    }

    #[test]
    fn binary_fit_separates_blobs_and_expansion_matches_linfa_sign() {
        let (x, y) = two_blobs();
        let h = SvmHyper {
            c: 10.0,
            gamma: 0.5,
            tolerance: 1e-3,
        };
        let (e, _) = fit_binary(x.view(), &y, &h).unwrap();
        for (row, &label) in x.outer_iter().zip(&y) {
            let f = e.decision(row.as_slice().unwrap());
            assert_eq!(f >= 0.0, label, "f = {f}");
        }
    }

    #[test]
    fn regression_follows_a_smooth_target() {
        let n = 60;
        let x = Array2::from_shape_fn((n, 1), |(i, _)| i as f64 / n as f64 * 4.0 - 2.0);
        let y: Vec<f64> = x.column(0).iter().map(|v| 1.0 + 0.5 * v).collect();
        let h = SvmHyper {
            c: 100.0,
            gamma: 0.5,
            tolerance: 1e-4,
        };
        let e = fit_regression(x.view(), &y, 0.01, &h).unwrap();
        for (row, t) in x.outer_iter().zip(&y) {
            let f = e.decision(row.as_slice().unwrap());
            assert!((f - t).abs() < 0.05, "{f} vs {t}");
        }
    }

    #[test]
    fn platt_fit_is_monotone_and_coupling_sums_to_one() {
        let f: Vec<f64> = (0..100).map(|i| (i as f64 - 50.0) / 10.0).collect();
        let y: Vec<bool> = f.iter().map(|&v| v + 0.8 * (v * 7.0).sin() > 0.0).collect();
        let p = Platt::fit(&f, &y);
        assert!(p.a < 0.0);
        assert!(p.probability(3.0) > 0.9 && p.probability(-3.0) < 0.1);
        // Decisions ranked the wrong way round out of fold never invert the final model: the
        // sigmoid is flat at the (smoothed) prior.
        let inverted: Vec<bool> = y.iter().map(|&p| !p).collect();
        let flat = Platt::fit(&f, &inverted);
        assert_eq!(flat.a, 0.0);
        let prior = (inverted.iter().filter(|&&p| p).count() as f64 + 1.0) / 102.0;
        assert!((flat.probability(5.0) - prior).abs() < 1e-12, "{flat:?}");
        assert_eq!(flat.probability(5.0), flat.probability(-5.0));
        // Pairwise probabilities made from a distribution give that distribution back.
        let truth = [0.6, 0.3, 0.1];
        let k = truth.len();
        let mut r = vec![0.0; k * k];
        for i in 0..k {
            for j in 0..k {
                if i != j {
                    r[i * k + j] = truth[i] / (truth[i] + truth[j]);
                }
            }
        }
        let mut out = [0.0; 3];
        couple_pairwise(&r, k, &mut out);
        assert!((out.iter().sum::<f64>() - 1.0).abs() < 1e-9);
        for (o, t) in out.iter().zip(truth) {
            assert!((o - t).abs() < 5e-3, "{out:?}");
        }
    }
}
