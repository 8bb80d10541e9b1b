//! Legendre polynomials and the least-squares fit whose coefficients are the PST features.
//!
//! In the data flow windows -> features -> model this is the last step of the phase-space
//! topology (PST) features: the KDE of one phase-space coordinate, sampled on a uniform grid over
//! [-1, 1], is approximated by sum_k c_k P_k(u), k = 0..=d, and the c_k are the features
//! (the "density-based orthogonal technique" of the paper).
//!
//! P_k follow Bonnet's recurrence (k + 1) P_{k+1}(u) = (2k + 1) u P_k(u) - k P_{k-1}(u), with
//! P_0 = 1, P_1 = u (Abramowitz & Stegun 22.7.10); it is stable on [-1, 1]. Because the grid and
//! the degree are fixed per extractor, [`LegendreProjection`] computes the pseudo-inverse of the
//! G x (d + 1) design matrix once (by SVD); a fit per window is then one (d + 1) x G mat-vec.

use nalgebra::DMatrix;

use super::dot;
use super::window::FeatureError;

/// Highest degree accepted: beyond it a uniform-grid fit is ill-conditioned and the features
/// would be fitting KDE noise.
pub const MAX_DEGREE: usize = 40;

/// Writes P_0(u) .. P_{out.len() - 1}(u) into `out` by Bonnet's recurrence.
pub fn legendre_values(u: f64, out: &mut [f64]) {
    if let Some(p0) = out.first_mut() {
        *p0 = 1.0;
    }
    if let Some(p1) = out.get_mut(1) {
        *p1 = u;
    }
    for k in 1..out.len().saturating_sub(1) {
        let kf = k as f64;
        out[k + 1] = ((2.0 * kf + 1.0) * u * out[k] - kf * out[k - 1]) / (kf + 1.0);
    }
}

/// P_n(u), the Legendre polynomial of degree `n`.
pub fn legendre(n: usize, u: f64) -> f64 {
    let (mut prev, mut cur) = (1.0, u);
    if n == 0 {
        return prev;
    }
    for k in 1..n {
        let kf = k as f64;
        let next = ((2.0 * kf + 1.0) * u * cur - kf * prev) / (kf + 1.0);
        prev = cur;
        cur = next;
    }
    cur
}

/// Evaluates the Legendre series `sum_k coeffs[k] P_k(u)`.
pub fn legendre_series(coeffs: &[f64], u: f64) -> f64 {
    let (mut prev, mut cur) = (0.0, 1.0);
    let mut sum = 0.0;
    for (k, &c) in coeffs.iter().enumerate() {
        sum += c * cur;
        let kf = k as f64;
        // Advance P_k -> P_{k+1}; for k = 0 the recurrence gives P_1 = u since prev = 0.
        let next = ((2.0 * kf + 1.0) * u * cur - kf * prev) / (kf + 1.0);
        prev = cur;
        cur = next;
    }
    sum
}

/// The i-th of `points` uniformly spaced nodes on [-1, 1], endpoints included.
pub fn unit_grid_node(i: usize, points: usize) -> f64 {
    if points < 2 {
        return 0.0;
    }
    -1.0 + 2.0 * i as f64 / (points - 1) as f64
}

/// Least-squares projection of values on a uniform [-1, 1] grid onto P_0..P_d, precomputed.
#[derive(Debug, Clone)]
pub struct LegendreProjection {
    degree: usize,
    points: usize,
    /// Row-major (degree + 1) x points pseudo-inverse of the design matrix V_ik = P_k(u_i).
    pinv: Vec<f64>,
}

impl LegendreProjection {
    /// Precomputes the fit of degree `degree` to `points` grid values (needs points > degree).
    pub fn new(degree: usize, points: usize) -> Result<Self, FeatureError> {
        if degree > MAX_DEGREE {
            return Err(FeatureError::config(
                "legendre_degree",
                format!("{degree} exceeds {MAX_DEGREE}"),
            ));
        }
        if points <= degree {
            return Err(FeatureError::config(
                "kde_grid_points",
                format!("{points} grid points cannot determine a degree-{degree} fit"),
            ));
        }
        let terms = degree + 1;
        let mut row = vec![0.0; terms];
        let mut design = DMatrix::<f64>::zeros(points, terms);
        for i in 0..points {
            legendre_values(unit_grid_node(i, points), &mut row);
            for (k, &p) in row.iter().enumerate() {
                design[(i, k)] = p;
            }
        }
        // The Legendre design matrix on a uniform grid is well conditioned for degree <= 40
        // (its columns are nearly orthogonal), so SVD with a tiny cut-off is exact in practice.
        let pinv = design
            .svd(true, true)
            .pseudo_inverse(1e-12)
            .map_err(|e| FeatureError::config("legendre_degree", e.to_string()))?;
        let mut flat = Vec::with_capacity(terms * points);
        for k in 0..terms {
            flat.extend((0..points).map(|i| pinv[(k, i)]));
        }
        Ok(Self {
            degree,
            points,
            pinv: flat,
        })
    }

    /// Polynomial degree d of the fit.
    pub fn degree(&self) -> usize {
        self.degree
    }

    /// Grid points G the fit expects.
    pub fn points(&self) -> usize {
        self.points
    }

    /// Number of coefficients d + 1.
    pub fn terms(&self) -> usize {
        self.degree + 1
    }

    /// Fits `values` (sampled at [`unit_grid_node`]s) and writes c_0..c_d into `coeffs`.
    ///
    /// # Panics
    /// If `values.len()` is not [`Self::points`] or `coeffs.len()` is not [`Self::terms`].
    pub fn fit_into(&self, values: &[f64], coeffs: &mut [f64]) {
        assert_eq!(
            values.len(),
            self.points,
            "grid size differs from projection"
        );
        assert_eq!(coeffs.len(), self.terms(), "coefficient buffer size");
        for (c, row) in coeffs.iter_mut().zip(self.pinv.chunks_exact(self.points)) {
            *c = dot(row, values);
        }
    }

    /// Fits `values` and returns the coefficients c_0..c_d.
    pub fn fit(&self, values: &[f64]) -> Vec<f64> {
        let mut coeffs = vec![0.0; self.terms()];
        self.fit_into(values, &mut coeffs);
        coeffs
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn low_degrees_match_closed_forms() {
        for &u in &[-1.0, -0.3, 0.0, 0.7, 1.0] {
            assert!((legendre(2, u) - (3.0 * u * u - 1.0) / 2.0).abs() < 1e-15);
            assert!((legendre(3, u) - (5.0 * u * u * u - 3.0 * u) / 2.0).abs() < 1e-15);
            assert!((legendre(7, 1.0) - 1.0).abs() < 1e-14);
            let mut v = [0.0; 5];
            legendre_values(u, &mut v);
            for (k, &p) in v.iter().enumerate() {
                assert!((p - legendre(k, u)).abs() < 1e-15);
            }
        }
    }

    #[test]
    fn rejects_underdetermined_fit() {
        assert!(LegendreProjection::new(8, 8).is_err());
        assert!(LegendreProjection::new(8, 9).is_ok());
        assert!(LegendreProjection::new(MAX_DEGREE + 1, 200).is_err());
    }
}
