//! Phase-space reconstruction of one window of one sensor signal.
//!
//! In the data flow windows -> features -> model this is the first step of the phase-space
//! topology (PST) features: one measured signal -> phase-space coordinates (here) -> a density
//! per coordinate -> Legendre coefficients.
//!
//! A plant measures one quantity per sensor (here the y direction of a bearing housing): usually
//! acceleration, sometimes velocity or displacement. [`PhaseSpaceMethod::Kinematic`] builds the
//! coordinates (displacement, velocity, acceleration) the paper plots, from whichever is
//! measured:
//! - integration ([`integrate`]): remove the window mean, integrate by the cumulative trapezoid
//!   rule, then remove a least-squares polynomial trend ([`DriftRemoval`]). The window mean of an
//!   oscillation that does not fill whole periods is not zero, so removing it leaves a constant
//!   error in the integrand: a linear ramp after one integration, a parabola after two, plus the
//!   unknown integration constants. The default removes exactly that form, a polynomial of the
//!   integration order (linear for the first integral, quadratic for the second), which acts as
//!   a per-window high-pass. Removing only a line after the second integral leaves a parabola
//!   there (the fitted line also takes the O(1/(omega T)) correlation of the true velocity with
//!   time, and integration amplifies it by ~omega T): in the tests the displacement of a sine is
//!   off by up to 53 % of its amplitude that way, and by at most 5 % with the default.
//!   Trapezoid gain at frequency f is (omega dt / 2) / tan(omega dt / 2) ~ 1 - (omega dt)^2 / 12:
//!   0.13 % low at 400 Hz and 20 kHz, 1.3 % at 1.2 kHz.
//! - differentiation ([`differentiate`], [`second_derivative`]): central differences inside,
//!   second-order one-sided differences at the two ends.
//!
//! [`PhaseSpaceMethod::Delay`] is Takens' delay embedding x(t), x(t - tau), ... Note that the PST
//! features use one marginal density per coordinate, and the marginal of x(t - tau) over a window
//! equals that of x(t) except for tau samples at the ends: delay coordinates mostly repeat the
//! first one's features. The option exists for comparison with the literature.
//!
//! The method is serde-serialisable so that a model file records how its features were made.

use serde::{Deserialize, Serialize};

use super::sum;
use super::window::FeatureError;

/// The physical quantity a sensor measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Quantity {
    /// Displacement (m).
    Displacement,
    /// Velocity (m/s).
    Velocity,
    /// Acceleration (m/s^2), what an accelerometer on a bearing housing gives.
    #[default]
    Acceleration,
}

impl Quantity {
    /// Short label used in feature names: `disp`, `vel`, `acc`.
    pub fn label(self) -> &'static str {
        match self {
            Quantity::Displacement => "disp",
            Quantity::Velocity => "vel",
            Quantity::Acceleration => "acc",
        }
    }
}

/// What is removed after integrating, per window.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DriftRemoval {
    /// Subtract the mean of each integral (the integration constant only).
    Mean,
    /// Subtract the least-squares line from each integral.
    LinearTrend,
    /// Subtract the least-squares polynomial of the integration order: a line from the first
    /// integral, a parabola from the second (the exact form of the drift; see the module docs).
    #[default]
    IntegrationOrder,
}

impl DriftRemoval {
    /// Degree of the polynomial removed after the `integrations`-th integration (1 or 2).
    pub fn degree(self, integrations: usize) -> usize {
        match self {
            DriftRemoval::Mean => 0,
            DriftRemoval::LinearTrend => 1,
            DriftRemoval::IntegrationOrder => integrations.clamp(1, MAX_TREND_DEGREE),
        }
    }
}

/// Highest trend degree [`remove_polynomial_trend`] accepts.
pub const MAX_TREND_DEGREE: usize = 2;

fn default_delay_samples() -> usize {
    // About a quarter of the mesh period at a 20 Hz pinion (380 Hz mesh) sampled at 20 kHz,
    // the usual first-zero-of-autocorrelation choice for the dominant oscillation.
    13
}

fn default_dimension() -> usize {
    2
}

/// Largest delay-embedding dimension accepted.
pub const MAX_DELAY_DIMENSION: usize = 10;

/// How phase-space coordinates are built from one measured signal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum PhaseSpaceMethod {
    /// Displacement, velocity and acceleration by integrating / differentiating the measured
    /// quantity (coordinates in that order).
    Kinematic {
        /// The quantity the sensor measures.
        #[serde(default)]
        measured: Quantity,
        /// Drift removal after each integration.
        #[serde(default)]
        drift: DriftRemoval,
    },
    /// Delay embedding x(t), x(t - tau), ..., x(t - (dimension - 1) tau).
    Delay {
        /// The quantity the sensor measures (only used for names).
        #[serde(default)]
        measured: Quantity,
        /// tau in samples (>= 1).
        #[serde(default = "default_delay_samples")]
        delay_samples: usize,
        /// Number of coordinates (1..=10).
        #[serde(default = "default_dimension")]
        dimension: usize,
    },
}

impl Default for PhaseSpaceMethod {
    fn default() -> Self {
        PhaseSpaceMethod::Kinematic {
            measured: Quantity::Acceleration,
            drift: DriftRemoval::IntegrationOrder,
        }
    }
}

impl PhaseSpaceMethod {
    /// Checks the parameters (delay >= 1, dimension 1..=10).
    pub fn check(&self) -> Result<(), FeatureError> {
        if let PhaseSpaceMethod::Delay {
            delay_samples,
            dimension,
            ..
        } = *self
        {
            if delay_samples == 0 {
                return Err(FeatureError::config(
                    "phase_space.delay_samples",
                    "must be at least 1",
                ));
            }
            if !(1..=MAX_DELAY_DIMENSION).contains(&dimension) {
                return Err(FeatureError::config(
                    "phase_space.dimension",
                    format!("{dimension} is outside 1..={MAX_DELAY_DIMENSION}"),
                ));
            }
        }
        Ok(())
    }

    /// Number of coordinates.
    pub fn dimension(&self) -> usize {
        match *self {
            PhaseSpaceMethod::Kinematic { .. } => 3,
            PhaseSpaceMethod::Delay { dimension, .. } => dimension,
        }
    }

    /// Fewest samples a window needs so every coordinate has at least 4 samples.
    pub fn min_samples(&self) -> usize {
        match *self {
            PhaseSpaceMethod::Kinematic { .. } => 4,
            PhaseSpaceMethod::Delay {
                delay_samples,
                dimension,
                ..
            } => dimension.saturating_sub(1) * delay_samples + 4,
        }
    }

    /// Coordinate labels used in feature names: `disp`, `vel`, `acc`, or `acc`, `acc_lag1`, ...
    pub fn labels(&self) -> Vec<String> {
        match *self {
            PhaseSpaceMethod::Kinematic { .. } => ["disp", "vel", "acc"].map(String::from).to_vec(),
            PhaseSpaceMethod::Delay {
                measured,
                dimension,
                ..
            } => (0..dimension)
                .map(|k| match k {
                    0 => measured.label().to_owned(),
                    k => format!("{}_lag{k}", measured.label()),
                })
                .collect(),
        }
    }

    /// Builds the coordinates of `x` (sampling interval `dt`) into `coords`, reusing its buffers.
    ///
    /// `x` must have at least [`Self::min_samples`] samples (a validated window has).
    pub fn embed_into(&self, x: &[f64], dt: f64, coords: &mut Vec<Vec<f64>>) {
        coords.resize_with(self.dimension(), Vec::new);
        match *self {
            PhaseSpaceMethod::Kinematic { measured, drift } => {
                let [disp, vel, acc] = &mut coords[..] else {
                    unreachable!("kinematic phase space has three coordinates")
                };
                for c in [&mut *disp, &mut *vel, &mut *acc] {
                    c.clear();
                    c.resize(x.len(), 0.0);
                }
                match measured {
                    Quantity::Acceleration => {
                        acc.copy_from_slice(x);
                        integrate(x, dt, drift.degree(1), vel);
                        integrate(vel, dt, drift.degree(2), disp);
                    }
                    Quantity::Velocity => {
                        vel.copy_from_slice(x);
                        differentiate(x, dt, acc);
                        integrate(x, dt, drift.degree(1), disp);
                    }
                    Quantity::Displacement => {
                        disp.copy_from_slice(x);
                        differentiate(x, dt, vel);
                        second_derivative(x, dt, acc);
                    }
                }
            }
            PhaseSpaceMethod::Delay {
                delay_samples,
                dimension,
                ..
            } => {
                // Coordinate k at time t (t from (m - 1) tau to n - 1) is x(t - k tau).
                let span = (dimension - 1) * delay_samples;
                let len = x.len().saturating_sub(span);
                for (k, c) in coords.iter_mut().enumerate() {
                    let start = span - k * delay_samples;
                    c.clear();
                    c.extend_from_slice(&x[start..start + len]);
                }
            }
        }
    }

    /// Allocating form of [`Self::embed_into`].
    pub fn embed(&self, x: &[f64], dt: f64) -> Vec<Vec<f64>> {
        let mut coords = Vec::new();
        self.embed_into(x, dt, &mut coords);
        coords
    }
}

/// Integral of `x` (mean removed first) with a least-squares polynomial trend of degree
/// `trend_degree` (0..=2) removed afterwards, into `out` (same length); see the module docs.
///
/// # Panics
/// If `out.len() != x.len()` or `trend_degree > 2`.
pub fn integrate(x: &[f64], dt: f64, trend_degree: usize, out: &mut [f64]) {
    assert_eq!(out.len(), x.len(), "output length");
    assert!(
        trend_degree <= MAX_TREND_DEGREE,
        "trend degree {trend_degree} > {MAX_TREND_DEGREE}"
    );
    let n = x.len();
    if n == 0 {
        return;
    }
    let mean = sum(x) / n as f64;
    let half_dt = 0.5 * dt;
    let trend = Trend::new(n);
    // The prefix sum is one serial chain of adds; the trend projections are independent chains,
    // so accumulating them in the same loop costs almost nothing.
    let (mut acc, mut p) = (0.0, [0.0; 3]);
    out[0] = 0.0;
    for i in 1..n {
        acc += half_dt * ((x[i - 1] - mean) + (x[i] - mean));
        out[i] = acc;
        let s = i as f64 - trend.centre;
        p[0] += acc;
        p[1] += s * acc;
        p[2] += (s * s - trend.c2) * acc;
    }
    trend.subtract(out, trend_degree, p);
}

/// The discrete orthogonal (Gram) polynomials of degree <= 2 on n uniform samples.
struct Trend {
    centre: f64,
    c2: f64,
    norms: [f64; 3],
}

impl Trend {
    fn new(n: usize) -> Self {
        let nf = n as f64;
        let c2 = (nf * nf - 1.0) / 12.0;
        Self {
            centre: 0.5 * (nf - 1.0),
            c2,
            norms: [nf, nf * c2, nf * (nf * nf - 1.0) * (nf * nf - 4.0) / 180.0],
        }
    }

    /// Subtracts sum_j (p_j / norm_j) P_j for j <= degree, given the projections p_j = <y, P_j>.
    fn subtract(&self, y: &mut [f64], degree: usize, p: [f64; 3]) {
        // A degree above n - 1 has a zero norm (n = 1, 2): those terms are left out.
        let coeff = |j: usize| {
            if j <= degree && self.norms[j] > 0.0 {
                p[j] / self.norms[j]
            } else {
                0.0
            }
        };
        let (a0, a1, a2) = (coeff(0), coeff(1), coeff(2));
        for (i, v) in y.iter_mut().enumerate() {
            let s = i as f64 - self.centre;
            *v -= a0 + a1 * s + a2 * (s * s - self.c2);
        }
    }
}

/// Subtracts the least-squares polynomial of degree `degree` (0..=2) in the sample index.
///
/// Uses the discrete orthogonal (Gram) polynomials p_0 = 1, p_1 = s, p_2 = s^2 - (n^2 - 1) / 12
/// with s = i - (n - 1) / 2, whose squared norms are n, n (n^2 - 1) / 12 and
/// n (n^2 - 1) (n^2 - 4) / 180, so each coefficient is one independent projection.
///
/// # Panics
/// If `degree > 2`.
pub fn remove_polynomial_trend(y: &mut [f64], degree: usize) {
    assert!(
        degree <= MAX_TREND_DEGREE,
        "trend degree {degree} > {MAX_TREND_DEGREE}"
    );
    let trend = Trend::new(y.len());
    let mut p = [0.0; 3];
    for (i, &v) in y.iter().enumerate() {
        let s = i as f64 - trend.centre;
        p[0] += v;
        p[1] += s * v;
        p[2] += (s * s - trend.c2) * v;
    }
    trend.subtract(y, degree, p);
}

/// First derivative of `x` into `out`: central differences, second-order one-sided at the ends.
///
/// # Panics
/// If `out.len() != x.len()`.
pub fn differentiate(x: &[f64], dt: f64, out: &mut [f64]) {
    assert_eq!(out.len(), x.len(), "output length");
    let n = x.len();
    match n {
        0 => {}
        1 => out[0] = 0.0,
        2 => {
            let d = (x[1] - x[0]) / dt;
            out.fill(d);
        }
        _ => {
            let inv = 0.5 / dt;
            for i in 1..n - 1 {
                out[i] = (x[i + 1] - x[i - 1]) * inv;
            }
            out[0] = (-3.0 * x[0] + 4.0 * x[1] - x[2]) * inv;
            out[n - 1] = (3.0 * x[n - 1] - 4.0 * x[n - 2] + x[n - 3]) * inv;
        }
    }
}

/// Second derivative of `x` into `out`: `(x[i+1] - 2 x[i] + x[i-1]) / dt^2` inside, second-order
/// one-sided (2, -5, 4, -1) stencils at the ends.
///
/// # Panics
/// If `out.len() != x.len()`.
pub fn second_derivative(x: &[f64], dt: f64, out: &mut [f64]) {
    assert_eq!(out.len(), x.len(), "output length");
    let n = x.len();
    if n < 4 {
        out.fill(0.0);
        return;
    }
    let inv = 1.0 / (dt * dt);
    for i in 1..n - 1 {
        out[i] = (x[i + 1] - 2.0 * x[i] + x[i - 1]) * inv;
    }
    out[0] = (2.0 * x[0] - 5.0 * x[1] + 4.0 * x[2] - x[3]) * inv;
    out[n - 1] = (2.0 * x[n - 1] - 5.0 * x[n - 2] + 4.0 * x[n - 3] - x[n - 4]) * inv;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derivatives_of_polynomials_are_exact() {
        let dt = 0.1;
        let x: Vec<f64> = (0..20).map(|i| (i as f64 * dt).powi(2)).collect();
        let mut d = vec![0.0; x.len()];
        differentiate(&x, dt, &mut d);
        for (i, v) in d.iter().enumerate() {
            assert!((v - 2.0 * i as f64 * dt).abs() < 1e-12, "{i}: {v}");
        }
        let cube: Vec<f64> = (0..20).map(|i| (i as f64 * dt).powi(3)).collect();
        second_derivative(&cube, dt, &mut d);
        for (i, v) in d.iter().enumerate() {
            assert!((v - 6.0 * i as f64 * dt).abs() < 1e-9, "{i}: {v}");
        }
    }

    #[test]
    fn polynomial_trend_removal_is_exact() {
        let mut y: Vec<f64> = (0..50)
            .map(|i| {
                let t = i as f64;
                3.0 - 0.2 * t + 0.01 * t * t
            })
            .collect();
        remove_polynomial_trend(&mut y, 2);
        assert!(y.iter().all(|v| v.abs() < 1e-12), "{y:?}");
        let mut line: Vec<f64> = (0..7).map(|i| 1.0 + 2.0 * i as f64).collect();
        remove_polynomial_trend(&mut line, 1);
        assert!(line.iter().all(|v| v.abs() < 1e-12));
    }

    #[test]
    fn delay_embedding_shifts() {
        let m = PhaseSpaceMethod::Delay {
            measured: Quantity::Velocity,
            delay_samples: 2,
            dimension: 3,
        };
        let x: Vec<f64> = (0..10).map(f64::from).collect();
        let c = m.embed(&x, 1.0);
        assert_eq!(c[0], vec![4.0, 5.0, 6.0, 7.0, 8.0, 9.0]);
        assert_eq!(c[2], vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0]);
        assert_eq!(m.labels(), vec!["vel", "vel_lag1", "vel_lag2"]);
        assert!(PhaseSpaceMethod::Delay {
            measured: Quantity::Velocity,
            delay_samples: 0,
            dimension: 2
        }
        .check()
        .is_err());
    }

    #[test]
    fn method_round_trips_through_json() {
        let m = PhaseSpaceMethod::default();
        let json = serde_json::to_string(&m).unwrap();
        assert_eq!(
            json,
            r#"{"kind":"kinematic","measured":"acceleration","drift":"integration_order"}"#
        );
        let d: PhaseSpaceMethod = serde_json::from_str(r#"{"kind":"delay"}"#).unwrap();
        assert_eq!(d.dimension(), 2);
    }
}
