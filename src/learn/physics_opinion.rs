//! Physics as a second opinion on a healthy-only model's alarm (issue 16, item 3): does the
//! anomaly point the way a root crack of this gearbox moves the features?
//!
//! At training, the recipe's crack classes are simulated through the same feature front end;
//! each depth's mean standardised feature vector minus the healthy centre is its *signature*.
//! An alarmed record's mean standardised vector minus the centre is compared with every
//! signature under the healthy covariance's metric (whitened cosine): at or above
//! [`MIN_COSINE`] the record is "consistent with a root crack", its depth read off the best
//! signature's direction by the length along it (piecewise linear between the simulated depths,
//! from zero at the centre); below, "anomalous, unlike a root crack". Pure numbers, no I/O.

use serde::{Deserialize, Serialize};

use super::novelty::Gaussian;

/// Smallest whitened cosine between an anomaly and a crack signature called consistent.
pub const MIN_COSINE: f64 = 0.8;

/// One simulated crack depth's feature shift.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CrackSignature {
    /// The simulated depth, mm.
    pub crack_depth_mm: f64,
    /// Mean standardised feature vector of its windows minus the healthy centre.
    pub shift: Vec<f64>,
    /// Simulated runs it was averaged over.
    pub runs: usize,
}

/// The signatures of a gearbox's root cracks and the metric they are compared in.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CrackSignatures {
    /// Mean and inverse covariance of the healthy training windows (standardised).
    pub healthy: Gaussian,
    /// One per simulated crack depth, shallowest first.
    pub signatures: Vec<CrackSignature>,
}

/// The second opinion on one alarmed record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PhysicsOpinion {
    /// Whether the anomaly points the way a simulated root crack moves the features.
    pub consistent_with_root_crack: bool,
    /// The depth read off the best signature, mm (when consistent).
    pub crack_depth_mm: Option<f64>,
    /// Whitened cosine between the anomaly and the best signature, -1 to 1.
    pub cosine: f64,
    /// "consistent with a root crack of about X mm" or "anomalous, unlike a root crack".
    pub summary: String,
}

impl CrackSignatures {
    /// Signatures from the standardised rows of each depth (`by_depth`: depth, rows, runs) and
    /// the healthy centre and metric; `None` without a depth or with a mismatched dimension.
    pub fn new(healthy: Gaussian, by_depth: &[(f64, Vec<Vec<f64>>, usize)]) -> Option<Self> {
        let p = healthy.mean.len();
        let mut signatures: Vec<CrackSignature> = by_depth
            .iter()
            .filter(|(_, rows, _)| !rows.is_empty() && rows.iter().all(|r| r.len() == p))
            .map(|(depth, rows, runs)| CrackSignature {
                crack_depth_mm: *depth,
                shift: mean_of(rows)
                    .iter()
                    .zip(&healthy.mean)
                    .map(|(a, m)| a - m)
                    .collect(),
                runs: *runs,
            })
            .collect();
        signatures.sort_by(|a, b| a.crack_depth_mm.total_cmp(&b.crack_depth_mm));
        (!signatures.is_empty()).then_some(Self {
            healthy,
            signatures,
        })
    }

    /// Whether the stored numbers fit a model with `dim` features.
    pub fn is_consistent(&self, dim: usize) -> bool {
        self.healthy.mean.len() == dim
            && self.healthy.precision.len() == dim * dim
            && !self.signatures.is_empty()
            && self.signatures.iter().all(|s| {
                s.shift.len() == dim
                    && s.crack_depth_mm.is_finite()
                    && s.shift.iter().all(|v| v.is_finite())
            })
    }

    /// The opinion on a record from its windows' standardised feature vectors.
    pub fn judge(&self, windows: &[Vec<f64>]) -> PhysicsOpinion {
        let shift: Vec<f64> = mean_of(windows)
            .iter()
            .zip(&self.healthy.mean)
            .map(|(a, m)| a - m)
            .collect();
        let (best, cosine) = self
            .signatures
            .iter()
            .enumerate()
            .map(|(k, s)| (k, self.cosine(&shift, &s.shift)))
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap_or((0, f64::NAN));
        if cosine.is_nan() || cosine < MIN_COSINE {
            return PhysicsOpinion {
                consistent_with_root_crack: false,
                crack_depth_mm: None,
                cosine: if cosine.is_finite() { cosine } else { 0.0 },
                summary: "anomalous, unlike a root crack of this gearbox".to_owned(),
            };
        }
        let depth = self.depth_along(&shift, best);
        PhysicsOpinion {
            consistent_with_root_crack: true,
            crack_depth_mm: Some(depth),
            cosine,
            summary: format!("consistent with a root crack of about {depth:.1} mm"),
        }
    }

    /// a' P b.
    fn inner(&self, a: &[f64], b: &[f64]) -> f64 {
        let p = a.len();
        self.healthy
            .precision
            .chunks_exact(p)
            .zip(a)
            .map(|(row, x)| x * row.iter().zip(b).map(|(w, y)| w * y).sum::<f64>())
            .sum()
    }

    fn cosine(&self, a: &[f64], b: &[f64]) -> f64 {
        let (aa, bb) = (self.inner(a, a), self.inner(b, b));
        if aa <= 0.0 || bb <= 0.0 {
            return 0.0;
        }
        self.inner(a, b) / (aa * bb).sqrt()
    }

    /// The depth at which the signatures' length along the best one's direction equals the
    /// record's: piecewise linear through (0, 0) and each depth, extrapolated past the last.
    fn depth_along(&self, shift: &[f64], best: usize) -> f64 {
        let dir = &self.signatures[best].shift;
        let norm = self.inner(dir, dir).sqrt();
        let along = |v: &[f64]| self.inner(v, dir) / norm;
        let target = along(shift);
        let mut points = vec![(0.0, 0.0)];
        points.extend(
            self.signatures
                .iter()
                .map(|s| (along(&s.shift), s.crack_depth_mm)),
        );
        for w in points.windows(2) {
            let ((m0, d0), (m1, d1)) = (w[0], w[1]);
            if m1 > m0 && target <= m1 {
                return (d0 + (target - m0) / (m1 - m0) * (d1 - d0)).max(0.0);
            }
        }
        let &(m_last, d_last) = points.last().expect("at least the origin");
        if m_last > 0.0 {
            (d_last * target / m_last).max(0.0)
        } else {
            d_last
        }
    }
}

fn mean_of(rows: &[Vec<f64>]) -> Vec<f64> {
    let p = rows.first().map_or(0, Vec::len);
    let mut m = vec![0.0; p];
    for r in rows {
        for (a, v) in m.iter_mut().zip(r) {
            *a += v / rows.len() as f64;
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two features, identity metric; cracks move feature 0 by 1 mm -> 1, 3 mm -> 3.
    fn signatures() -> CrackSignatures {
        let healthy = Gaussian {
            mean: vec![0.0, 0.0],
            precision: vec![1.0, 0.0, 0.0, 1.0],
        };
        CrackSignatures::new(
            healthy,
            &[
                (3.0, vec![vec![3.0, 0.1], vec![3.0, -0.1]], 2),
                (1.0, vec![vec![1.0, 0.0]], 1),
            ],
        )
        .unwrap()
    }

    #[test]
    fn an_anomaly_along_the_crack_direction_reads_its_depth() {
        let s = signatures();
        assert_eq!(s.signatures[0].crack_depth_mm, 1.0, "sorted by depth");
        let o = s.judge(&[vec![2.0, 0.0], vec![2.0, 0.2]]);
        assert!(o.consistent_with_root_crack, "{o:?}");
        assert!((o.crack_depth_mm.unwrap() - 2.0).abs() < 0.05, "{o:?}");
        assert!(o.summary.contains("about 2.0 mm"), "{o:?}");
        // Beyond the deepest signature: extrapolated along it.
        let far = s.judge(&[vec![4.5, 0.0]]);
        assert!((far.crack_depth_mm.unwrap() - 4.5).abs() < 0.05, "{far:?}");
    }

    #[test]
    fn an_anomaly_across_or_against_the_crack_direction_is_unlike_a_crack() {
        let s = signatures();
        for windows in [vec![vec![0.0, 3.0]], vec![vec![-2.0, 0.0]]] {
            let o = s.judge(&windows);
            assert!(!o.consistent_with_root_crack, "{o:?}");
            assert_eq!(o.crack_depth_mm, None);
            assert!(o.summary.contains("unlike a root crack"));
        }
    }

    #[test]
    fn the_metric_is_the_healthy_covariance() {
        // Feature 1 varies 100x less among healthy windows: a small shift there is large.
        let healthy = Gaussian {
            mean: vec![0.0, 0.0],
            precision: vec![1.0, 0.0, 0.0, 1e4],
        };
        let s = CrackSignatures::new(healthy, &[(1.0, vec![vec![1.0, 0.0]], 1)]).unwrap();
        // 0.05 along feature 1 is 5 healthy sigmas: the anomaly is mostly across the crack.
        let o = s.judge(&[vec![1.0, 0.05]]);
        assert!(!o.consistent_with_root_crack, "{o:?}");
        assert!(s.is_consistent(2) && !s.is_consistent(3));
    }
}
