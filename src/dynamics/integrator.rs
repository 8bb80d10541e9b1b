//! Exponential integrator: exact propagation of `x' = A(k) x + b` over one step of constant k.
//!
//! Table 1's damping puts an eigenvalue near -1.4e9 /s into A (the motor-pinion coupling); any
//! explicit scheme needs nanosecond steps. Here the step map is the matrix exponential of the
//! augmented system `[[A h, b h], [0, 0]]` (Van Loan), which is exact for constant k and stable for
//! any step. The stiffness changes every step, so the maps are precomputed on a uniform grid of k
//! from 0 (teeth separated) to the table's maximum and interpolated linearly in k: the map is
//! analytic in k and the interpolation error is far below the integration tolerance (tested).

use nalgebra::SMatrix;

use super::model::{GearboxModel, State, N_STATE};

const AUG: usize = N_STATE + 1;
/// The top rows of the augmented exponential: x_{n+1} = Phi [x_n; 1].
pub type StepMap = SMatrix<f64, N_STATE, AUG>;

/// Precomputed step maps x_{n+1} = Phi(k) [x_n; 1] on a grid of mesh stiffness values.
#[derive(Debug, Clone)]
pub struct Propagator {
    step_s: f64,
    stiffness_step_n_per_m: f64,
    maps: Vec<StepMap>,
    slopes: Vec<StepMap>,
    /// Response over one step to a unit extra forcing (see [`Propagator::with_forcing`]).
    extra: Vec<State>,
    extra_slopes: Vec<State>,
}

/// The exact step map for one constant stiffness.
pub fn step_map(model: &GearboxModel, mesh_stiffness_n_per_m: f64, step_s: f64) -> StepMap {
    step_map_forced(model, mesh_stiffness_n_per_m, step_s, &model.forcing())
}

/// The exact step map for one constant stiffness and a given constant forcing `b`.
pub fn step_map_forced(
    model: &GearboxModel,
    mesh_stiffness_n_per_m: f64,
    step_s: f64,
    b: &State,
) -> StepMap {
    let a = model.state_matrix(mesh_stiffness_n_per_m);
    let mut m = SMatrix::<f64, AUG, AUG>::zeros();
    m.fixed_view_mut::<N_STATE, N_STATE>(0, 0)
        .copy_from(&(a * step_s));
    m.fixed_view_mut::<N_STATE, 1>(0, N_STATE)
        .copy_from(&(b * step_s));
    let e = m.exp();
    e.fixed_view::<N_STATE, AUG>(0, 0).into_owned()
}

impl Propagator {
    /// Builds maps for k in [0, max_stiffness] at `levels` + 1 grid points.
    pub fn new(
        model: &GearboxModel,
        step_s: f64,
        max_stiffness_n_per_m: f64,
        levels: usize,
    ) -> Self {
        let levels = levels.max(1);
        let dk = max_stiffness_n_per_m.max(1.0) / levels as f64;
        let maps: Vec<StepMap> = (0..=levels)
            .map(|j| step_map(model, j as f64 * dk, step_s))
            .collect();
        let slopes = maps.windows(2).map(|w| w[1] - w[0]).collect();
        Self {
            step_s,
            stiffness_step_n_per_m: dk,
            maps,
            slopes,
            extra: Vec::new(),
            extra_slopes: Vec::new(),
        }
    }

    /// Adds the step response to a second constant forcing `c` (scaled per step by
    /// [`Self::step_forced`]), on the same stiffness grid: the last column of the augmented
    /// exponential with `c` in place of `b`.
    pub fn with_forcing(mut self, model: &GearboxModel, c: &State) -> Self {
        let levels = self.maps.len() - 1;
        let dk = self.stiffness_step_n_per_m;
        self.extra = (0..=levels)
            .map(|j| {
                step_map_forced(model, j as f64 * dk, self.step_s, c)
                    .fixed_view::<N_STATE, 1>(0, N_STATE)
                    .into_owned()
            })
            .collect();
        self.extra_slopes = self.extra.windows(2).map(|w| w[1] - w[0]).collect();
        self
    }

    /// One step with stiffness k and, on top of the model's forcing, `scale` times the forcing
    /// given to [`Self::with_forcing`] (without it, the same as [`Self::step`]).
    #[inline]
    pub fn step_forced(&self, x: &State, mesh_stiffness_n_per_m: f64, scale: f64) -> State {
        let y = self.step(x, mesh_stiffness_n_per_m);
        if self.extra_slopes.is_empty() {
            return y;
        }
        let u = (mesh_stiffness_n_per_m / self.stiffness_step_n_per_m).max(0.0);
        let j = (u as usize).min(self.extra_slopes.len() - 1);
        let frac = u - j as f64;
        y + (self.extra[j] + self.extra_slopes[j] * frac) * scale
    }

    /// Step length.
    pub fn step_s(&self) -> f64 {
        self.step_s
    }

    /// Propagates one step with mesh stiffness k (k = 0: teeth out of contact, no mesh force).
    #[inline]
    pub fn step(&self, x: &State, mesh_stiffness_n_per_m: f64) -> State {
        let u = (mesh_stiffness_n_per_m / self.stiffness_step_n_per_m).max(0.0);
        let j = (u as usize).min(self.slopes.len() - 1);
        let frac = u - j as f64;
        let (m, s) = (self.maps[j].as_slice(), self.slopes[j].as_slice());
        // Column-major 12 x 13: column c holds the effect of x[c] (c < 12) or of the forcing (12).
        let mut y = [0.0; N_STATE];
        for c in 0..AUG {
            let z = if c < N_STATE { x[c] } else { 1.0 };
            let (mc, sc) = (
                &m[c * N_STATE..(c + 1) * N_STATE],
                &s[c * N_STATE..(c + 1) * N_STATE],
            );
            for i in 0..N_STATE {
                y[i] += (mc[i] + frac * sc[i]) * z;
            }
        }
        State::from(y)
    }
}
