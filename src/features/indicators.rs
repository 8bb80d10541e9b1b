//! Classic gear condition indicators of one window: FM0, FM4, NA4, energy ratio, sideband level.
//!
//! In the data flow windows -> features -> model these are the third feature set beside the PST
//! and statistical features, computed on the measured signal of each channel. Definitions follow
//! Lebold et al. 2000 ("Review of vibration analysis methods for gearbox diagnostics and
//! prognostics"), Zakrajsek 1993 (FM4) and Decker 2002 (NA4). With f_s the pinion shaft speed,
//! z the pinion teeth and f_m = z f_s the mesh frequency, the window x is split in its spectrum:
//! - regular meshing signal y: the mesh harmonics h f_m and their first-order sidebands
//!   h f_m +- f_s (h = 1, 2, ... below Nyquist);
//! - difference signal d: x minus the shaft harmonics q f_s (q = 1..=Q), the mesh harmonics and
//!   their first-order sidebands (and the mean);
//! - residual signal r: x minus the shaft harmonics and the mesh harmonics (sidebands kept).
//!
//! FM0 = (max x - min x) / sum_h A(h f_m); FM4 = kurtosis(d) = N sum (d - d_mean)^4 /
//! (sum (d - d_mean)^2)^2; NA4 = N sum (r - r_mean)^4 / ((1/M) sum_j sum_i (r_ij - r_mean_j)^2)^2,
//! which for a single window (M = 1, no run-time ensemble) normalises by the window's own
//! variance and so equals kurtosis(r); energy ratio = RMS(d) / RMS(y); sideband level =
//! sum_h (A(h f_m - f_s) + A(h f_m + f_s)) / sum_h A(h f_m). A(f) = 2 |X_k| / N at the bin
//! nearest f. The sums in FM0 and the sideband level run over the first `mesh_harmonics`
//! harmonics (default 5): above a few harmonics the bins hold mostly noise, and summing all ~26
//! below Nyquist would make both ratios measure the noise floor (a clean test gear's sideband
//! level reads 0.18 instead of its true 0.05). The removals for d and r cover every harmonic
//! below Nyquist. A component is removed by zeroing its nearest bin and `band_halfwidth_bins` on
//! each side, which also catches the main lobe of a component between bins.
//!
//! The literature computes these on a time-synchronous average over many revolutions. Here one
//! window is the record, so its resolution is 1 / T (20 Hz for 0.05 s): components between bins
//! leak, and with f_s < 1 / T the sidebands share bins with the mesh harmonic. Windows holding a
//! whole number of revolutions put every shaft order on a bin and make the split exact.
//!
//! Without a known sample rate or shaft speed, or with the mesh frequency at or above Nyquist,
//! [`GearIndicatorEngine::compute`] returns [`NotApplicable`]; the extractor then omits the
//! indicator features of the window. The FFT is planned once per window length and cached.

use std::sync::{Arc, Mutex};

use rustfft::num_complex::Complex;
use rustfft::{Fft, FftPlanner};
use thiserror::Error;

use super::simd::avx_dispatch;
use super::statistics::{kurtosis, ratio};
use super::window::{FeatureError, SampleRate};

/// Why gear indicators cannot be computed for a window.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum NotApplicable {
    /// The sample rate is unknown, so no frequency can be located.
    #[error("gear indicators need a known sample rate")]
    UnknownSampleRate,
    /// The shaft speed is unknown (or not finite and positive).
    #[error("gear indicators need a known, positive shaft speed")]
    UnknownShaftSpeed,
    /// The mesh frequency is at or above the Nyquist frequency.
    #[error("mesh frequency {mesh_hz} Hz is not below Nyquist ({nyquist_hz} Hz)")]
    MeshAboveNyquist {
        /// z f_s.
        mesh_hz: f64,
        /// Half the sample rate.
        nyquist_hz: f64,
    },
    /// The window is too short to hold a spectrum.
    #[error("a window of {0} samples is too short for gear indicators")]
    TooShort(usize),
}

/// Checked settings of the gear indicators.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct IndicatorConfig {
    /// Teeth on the pinion, whose shaft speed is given (19 in the paper's gearbox).
    pub pinion_teeth: u32,
    /// Shaft harmonics q f_s, q = 1..=Q, removed from the difference and residual signals.
    pub shaft_harmonics: usize,
    /// Bins removed on each side of a component's nearest bin.
    pub band_halfwidth_bins: usize,
    /// Mesh harmonics (and their sidebands) summed in FM0 and the sideband level.
    pub mesh_harmonics: usize,
}

impl IndicatorConfig {
    /// Checks the settings (at least one tooth, half-width at most 8 bins).
    pub fn check(self) -> Result<Self, FeatureError> {
        if self.pinion_teeth == 0 {
            return Err(FeatureError::config("pinion_teeth", "must be at least 1"));
        }
        if self.mesh_harmonics == 0 {
            return Err(FeatureError::config(
                "indicator_mesh_harmonics",
                "must be at least 1",
            ));
        }
        if self.band_halfwidth_bins > 8 {
            return Err(FeatureError::config(
                "indicator_band_bins",
                format!(
                    "{} bins would remove most of the spectrum",
                    self.band_halfwidth_bins
                ),
            ));
        }
        Ok(self)
    }
}

impl Default for IndicatorConfig {
    fn default() -> Self {
        Self {
            pinion_teeth: 19,
            // 1x-3x: unbalance, misalignment and eccentricity; higher shaft orders carry the
            // energy of a local tooth fault and must stay in the difference signal.
            shaft_harmonics: 3,
            band_halfwidth_bins: 1,
            mesh_harmonics: 5,
        }
    }
}

/// One gear indicator; the order of [`Indicator::ALL`] is the order in the feature vector.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Indicator {
    /// Peak-to-peak over the sum of mesh-harmonic amplitudes.
    Fm0,
    /// Kurtosis of the difference signal.
    Fm4,
    /// Kurtosis of the residual signal, normalised by the window's own variance.
    Na4,
    /// RMS of the difference signal over RMS of the regular meshing signal.
    EnergyRatio,
    /// First-order sideband amplitudes over mesh-harmonic amplitudes.
    SidebandLevel,
    /// RMS of the residual after removing the mesh-synchronous average, over the signal's RMS.
    TsaResidual,
    /// Largest residual RMS of one mesh period over the median one.
    TsaPeak,
}

impl Indicator {
    /// Every indicator, in feature-vector order.
    pub const ALL: [Indicator; 7] = [
        Indicator::Fm0,
        Indicator::Fm4,
        Indicator::Na4,
        Indicator::EnergyRatio,
        Indicator::SidebandLevel,
        Indicator::TsaResidual,
        Indicator::TsaPeak,
    ];

    /// Stable name used in feature names (`<channel>.ind.<name>`).
    pub fn name(self) -> &'static str {
        match self {
            Indicator::Fm0 => "fm0",
            Indicator::Fm4 => "fm4",
            Indicator::Na4 => "na4",
            Indicator::EnergyRatio => "energy_ratio",
            Indicator::SidebandLevel => "sideband_level",
            Indicator::TsaResidual => "tsa_residual",
            Indicator::TsaPeak => "tsa_peak",
        }
    }
}

/// The gear indicators of one window.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GearIndicators {
    /// FM0.
    pub fm0: f64,
    /// FM4.
    pub fm4: f64,
    /// NA4 (single-window normalisation).
    pub na4: f64,
    /// Energy ratio.
    pub energy_ratio: f64,
    /// Sideband level.
    pub sideband_level: f64,
    /// Mesh-synchronous residual ratio (see [`mesh_synchronous_residual`]).
    pub tsa_residual: f64,
    /// Peak mesh-period residual over the median one.
    pub tsa_peak: f64,
}

impl GearIndicators {
    /// The value of one indicator.
    pub fn get(&self, indicator: Indicator) -> f64 {
        match indicator {
            Indicator::Fm0 => self.fm0,
            Indicator::Fm4 => self.fm4,
            Indicator::Na4 => self.na4,
            Indicator::EnergyRatio => self.energy_ratio,
            Indicator::SidebandLevel => self.sideband_level,
            Indicator::TsaResidual => self.tsa_residual,
            Indicator::TsaPeak => self.tsa_peak,
        }
    }
}

/// The indicators a caller reads; [`GearIndicatorEngine::compute_needed`] skips the work only
/// the others need and leaves those NaN (FM0 and the sideband level come with any spectral one,
/// the two TSA ratios with each other). A model reads a few of the seven (the shipped one FM0
/// and the two TSA ratios), and FM4 and NA4 alone cost two inverse transforms per window and
/// channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct IndicatorNeeds(u8);

impl IndicatorNeeds {
    /// Every indicator.
    pub const ALL: Self = Self((1 << Indicator::ALL.len()) - 1);
    /// None.
    pub const NONE: Self = Self(0);

    /// This set and `indicator`.
    pub fn with(self, indicator: Indicator) -> Self {
        Self(self.0 | 1 << indicator as u8)
    }

    /// Whether `indicator` is read.
    pub fn contains(self, indicator: Indicator) -> bool {
        self.0 & 1 << indicator as u8 != 0
    }

    fn any(self, of: &[Indicator]) -> bool {
        of.iter().any(|&i| self.contains(i))
    }
}

impl Default for IndicatorNeeds {
    fn default() -> Self {
        Self::ALL
    }
}

/// Reusable buffers for [`GearIndicatorEngine::compute_with`].
#[derive(Debug, Default)]
pub struct IndicatorScratch {
    spectrum: Vec<Complex<f64>>,
    work: Vec<Complex<f64>>,
    fft: Vec<Complex<f64>>,
    real: Vec<f64>,
    role: Vec<u8>,
    gram: Vec<GramFactor>,
}

/// Gram factors an [`IndicatorScratch`] keeps, the most recent last: one per channel of a
/// record, whose windows go channel by channel, each channel at its own refined speed.
const KEPT_GRAM_FACTORS: usize = 4;

/// The Cholesky factor of [`mesh_synchronous_residual`]'s Gram matrix for one window length and
/// mesh period. The matrix depends on nothing else, and every window of one channel of an
/// averaged record has the same length and period (the channel is averaged at one speed), so a
/// record factors it once per channel instead of once per window.
#[derive(Debug, Clone, PartialEq)]
struct GramFactor {
    samples: usize,
    period_bits: u64,
    /// The factor U = L^T in the upper triangle, m x m (see [`cholesky_factor`]); `None`: the
    /// matrix was singular.
    upper: Option<Vec<f64>>,
}

// Roles of positive-frequency bins, as bit flags (a bin can be near several components).
const SHAFT: u8 = 1;
const MESH: u8 = 2;
const SIDEBAND: u8 = 4;

/// Computes gear indicators; holds the checked settings and a per-length FFT plan cache.
pub struct GearIndicatorEngine {
    config: IndicatorConfig,
    // FftPlanner caches plans by length; the lock is held only to fetch an Arc'd plan.
    planner: Mutex<FftPlanner<f64>>,
}

impl std::fmt::Debug for GearIndicatorEngine {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GearIndicatorEngine")
            .field("config", &self.config)
            .finish_non_exhaustive()
    }
}

impl Clone for GearIndicatorEngine {
    fn clone(&self) -> Self {
        Self::new(self.config)
    }
}

impl GearIndicatorEngine {
    /// An engine for checked settings (see [`IndicatorConfig::check`]).
    pub fn new(config: IndicatorConfig) -> Self {
        Self {
            config,
            planner: Mutex::new(FftPlanner::new()),
        }
    }

    /// The settings.
    pub fn config(&self) -> IndicatorConfig {
        self.config
    }

    /// Whether indicators can be computed for this sample rate and shaft speed at all.
    pub fn applicable(
        &self,
        sample_rate: SampleRate,
        shaft_speed_hz: Option<f64>,
    ) -> Result<(), NotApplicable> {
        let fs = sample_rate.hz().ok_or(NotApplicable::UnknownSampleRate)?;
        let shaft = shaft_speed_hz
            .filter(|f| f.is_finite() && *f > 0.0)
            .ok_or(NotApplicable::UnknownShaftSpeed)?;
        let mesh_hz = f64::from(self.config.pinion_teeth) * shaft;
        if mesh_hz >= 0.5 * fs {
            return Err(NotApplicable::MeshAboveNyquist {
                mesh_hz,
                nyquist_hz: 0.5 * fs,
            });
        }
        Ok(())
    }

    fn plans(&self, n: usize) -> (Arc<dyn Fft<f64>>, Arc<dyn Fft<f64>>) {
        // A poisoned lock only means another thread panicked while planning; the cache is
        // still a valid planner.
        let mut planner = self.planner.lock().unwrap_or_else(|e| e.into_inner());
        (planner.plan_fft_forward(n), planner.plan_fft_inverse(n))
    }

    /// Indicators of window `x` (finite samples), allocating scratch buffers.
    pub fn compute(
        &self,
        x: &[f64],
        sample_rate: SampleRate,
        shaft_speed_hz: Option<f64>,
    ) -> Result<GearIndicators, NotApplicable> {
        self.compute_with(
            x,
            sample_rate,
            shaft_speed_hz,
            &mut IndicatorScratch::default(),
        )
    }

    /// Indicators of window `x` (finite samples), reusing `scratch`.
    pub fn compute_with(
        &self,
        x: &[f64],
        sample_rate: SampleRate,
        shaft_speed_hz: Option<f64>,
        scratch: &mut IndicatorScratch,
    ) -> Result<GearIndicators, NotApplicable> {
        self.compute_needed(x, sample_rate, shaft_speed_hz, scratch, IndicatorNeeds::ALL)
    }

    /// [`Self::compute_with`] for the indicators in `needs` (see [`IndicatorNeeds`] for which
    /// others come along; the rest are NaN). Each one is the same, to the bit, as
    /// [`Self::compute_with`] gives it.
    pub fn compute_needed(
        &self,
        x: &[f64],
        sample_rate: SampleRate,
        shaft_speed_hz: Option<f64>,
        scratch: &mut IndicatorScratch,
        needs: IndicatorNeeds,
    ) -> Result<GearIndicators, NotApplicable> {
        self.applicable(sample_rate, shaft_speed_hz)?;
        let n = x.len();
        if n < 8 {
            return Err(NotApplicable::TooShort(n));
        }
        let (fs, shaft_hz) = match (sample_rate.hz(), shaft_speed_hz) {
            (Some(fs), Some(shaft)) => (fs, shaft),
            _ => unreachable!("checked by applicable()"),
        };
        let mesh_hz = f64::from(self.config.pinion_teeth) * shaft_hz;
        let nyquist = 0.5 * fs;
        let bin_hz = fs / n as f64;
        let half = n / 2;
        let (forward, inverse) = self.plans(n);

        let IndicatorScratch {
            spectrum,
            work,
            fft,
            real,
            role,
            gram,
        } = scratch;
        use Indicator::{EnergyRatio, Fm0, Fm4, Na4, SidebandLevel, TsaPeak, TsaResidual};
        let (tsa_residual, tsa_peak) = if needs.any(&[TsaResidual, TsaPeak]) {
            residual_with_factor(x, fs / mesh_hz, real, gram)
        } else {
            (f64::NAN, f64::NAN)
        };
        let mut out = GearIndicators {
            fm0: f64::NAN,
            fm4: f64::NAN,
            na4: f64::NAN,
            energy_ratio: f64::NAN,
            sideband_level: f64::NAN,
            tsa_residual,
            tsa_peak,
        };
        if !needs.any(&[Fm0, Fm4, Na4, EnergyRatio, SidebandLevel]) {
            return Ok(out);
        }
        spectrum.clear();
        spectrum.extend(x.iter().map(|&v| Complex::new(v, 0.0)));
        fft.resize(
            forward
                .get_inplace_scratch_len()
                .max(inverse.get_inplace_scratch_len()),
            Complex::default(),
        );
        forward.process_with_scratch(spectrum, fft);

        // Mark the bins of every component on the positive-frequency half (0..=n/2).
        role.clear();
        role.resize(half + 1, 0);
        let nearest = |f: f64| (f / bin_hz).round() as usize;
        let width = self.config.band_halfwidth_bins;
        let mut mark = |f: f64, flag: u8| {
            let k = nearest(f);
            for r in &mut role[k.saturating_sub(width)..=(k + width).min(half)] {
                *r |= flag;
            }
        };
        for q in 1..=self.config.shaft_harmonics {
            let f = q as f64 * shaft_hz;
            if f < nyquist {
                mark(f, SHAFT);
            }
        }
        let amplitude = |k: usize| 2.0 * spectrum[k].norm() / n as f64;
        let (mut mesh_amp, mut side_amp) = (0.0, 0.0);
        let mut h = 1;
        while h as f64 * mesh_hz < nyquist {
            let f = h as f64 * mesh_hz;
            let counted = h <= self.config.mesh_harmonics;
            mark(f, MESH);
            if counted {
                mesh_amp += amplitude(nearest(f));
            }
            for side in [f - shaft_hz, f + shaft_hz] {
                if side > 0.0 && side < nyquist {
                    mark(side, SIDEBAND);
                    if counted {
                        side_amp += amplitude(nearest(side));
                    }
                }
            }
            h += 1;
        }

        let (min, max) = x
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
                (lo.min(v), hi.max(v))
            });
        out.fm0 = ratio(max - min, mesh_amp);
        out.sideband_level = ratio(side_amp, mesh_amp);
        if needs.contains(EnergyRatio) {
            // Parseval: a positive bin k in 1..n/2 stands for itself and its mirror n - k.
            let weight = |k: usize| if k == 0 || 2 * k == n { 1.0 } else { 2.0 };
            let (mut regular_energy, mut difference_energy) = (0.0, 0.0);
            for (k, &r) in role.iter().enumerate() {
                let e = weight(k) * spectrum[k].norm_sqr();
                if r & (MESH | SIDEBAND) != 0 {
                    regular_energy += e;
                }
                if k != 0 && r == 0 {
                    difference_energy += e;
                }
            }
            out.energy_ratio = ratio(difference_energy, regular_energy).sqrt();
        }

        let mut filtered_kurtosis = |remove: u8| {
            work.clear();
            work.extend_from_slice(spectrum);
            work[0] = Complex::default();
            for (k, &r) in role.iter().enumerate().skip(1) {
                if r & remove != 0 {
                    work[k] = Complex::default();
                    work[n - k] = Complex::default();
                }
            }
            inverse.process_with_scratch(work, fft);
            // rustfft does not normalise; kurtosis is scale-free, so the 1/n is not needed.
            real.clear();
            real.extend(work.iter().map(|c| c.re));
            kurtosis(real)
        };
        if needs.contains(Fm4) {
            out.fm4 = filtered_kurtosis(SHAFT | MESH | SIDEBAND);
        }
        if needs.contains(Na4) {
            out.na4 = filtered_kurtosis(SHAFT | MESH);
        }
        Ok(out)
    }
}

/// Mesh-synchronous residual of one window: what is left after a least-squares fit of the mean
/// and every mesh harmonic below Nyquist (at most 40) at its exact frequency.
///
/// A healthy pair is periodic at the mesh period (every tooth alike), whatever the speed and load;
/// a cracked tooth breaks that periodicity once per revolution. Unlike the FFT split above, the
/// fit has no leakage: the harmonics need not fall on bins (a 0.05 s window holds 28.5 mesh
/// periods at 30 Hz). On simulated clean signals at 30 Hz the residual ratio is 0.010 healthy,
/// 0.020 for a 1.3 mm crack and 0.073 for 3.1 mm. Returns the residual RMS over the signal's RMS
/// about its mean, and the largest per-mesh-period residual RMS over the median one (the cracked
/// tooth's period stands out; white noise spreads evenly), each period's residual power read
/// above a floor 50 dB below the window's (`RESIDUAL_FLOOR`; a residual wholly below it reads
/// 1). `period_samples` is fs / f_mesh. Both are 0 when the window holds fewer than three mesh
/// periods.
///
/// Cost: a Goertzel pass over the window for the projections, the Gram matrix in closed form
/// (Dirichlet sums), a Cholesky solve of at most 2 H + 1 = 81 unknowns and a Clenshaw pass for
/// the residual.
pub fn mesh_synchronous_residual(x: &[f64], period_samples: f64, buf: &mut Vec<f64>) -> (f64, f64) {
    residual_with_factor(x, period_samples, buf, &mut Vec::new())
}

/// [`mesh_synchronous_residual`] with the Gram matrix's factor kept in `kept` (up to
/// [`KEPT_GRAM_FACTORS`]) for the next window of the same length and period (the same bits: the
/// same factor, the same solve).
fn residual_with_factor(
    x: &[f64],
    period_samples: f64,
    buf: &mut Vec<f64>,
    kept: &mut Vec<GramFactor>,
) -> (f64, f64) {
    let n = x.len();
    if !(period_samples > 2.0 && period_samples.is_finite()) || (n as f64) < 3.0 * period_samples {
        return (0.0, 0.0);
    }
    let w = std::f64::consts::TAU / period_samples;
    let harmonics = residual_harmonics(n, w);
    let m = 2 * harmonics + 1;
    let fits = |f: &GramFactor| f.samples == n && f.period_bits == period_samples.to_bits();
    let index = match kept.iter().position(fits) {
        Some(i) => i,
        None => {
            let mut gram = gram_matrix(n, w, harmonics);
            if kept.len() == KEPT_GRAM_FACTORS {
                kept.remove(0);
            }
            kept.push(GramFactor {
                samples: n,
                period_bits: period_samples.to_bits(),
                upper: cholesky_factor(&mut gram, m).then_some(gram),
            });
            kept.len() - 1
        }
    };
    let Some(upper) = kept[index].upper.as_deref() else {
        return (0.0, 0.0);
    };
    let proj = harmonic_projections(x, w, harmonics);
    let coef = cholesky_substitute(upper, &proj, m);
    synthesise_residual(x, w, &coef, buf);
    let nf = n as f64;
    let mean = x.iter().sum::<f64>() / nf;
    let signal: f64 = x.iter().map(|v| (v - mean) * (v - mean)).sum();
    let residual: f64 = buf.iter().map(|r| r * r).sum();
    let periods = (nf / period_samples).floor() as usize;
    let mut per_period: Vec<f64> = (0..periods)
        .map(|p| {
            let a = (p as f64 * period_samples).round() as usize;
            let b = (((p + 1) as f64 * period_samples).round() as usize).min(n);
            buf[a..b].iter().map(|v| v * v).sum::<f64>() / (b - a).max(1) as f64
        })
        .collect();
    per_period.sort_by(f64::total_cmp);
    let median = per_period[per_period.len() / 2];
    let peak = per_period[per_period.len() - 1];
    let floor = RESIDUAL_FLOOR * signal / nf;
    (
        ratio(residual, signal).sqrt(),
        ratio(peak + floor, median + floor).sqrt(),
    )
}

/// Power per sample, relative to the window's, that every mesh period's residual is read
/// above (-50 dB): the floor of any real acquisition chain and plant, so the peak-to-median
/// ratio weighs residuals that stand out of it. Without it the ratio of a clean healthy record
/// read the shape of a residual 64 dB down (at 25.01 Hz a 14-fold peak where a 1.3 mm crack
/// reads 17: the leak of a mesh line past the plain average's cut, which
/// [`crate::features::synchronous::synchronous_part_to_mesh_in_place`] now avoids), and such
/// records were called cracked.
const RESIDUAL_FLOOR: f64 = 1e-5;

/// Harmonics of the mesh period `2 pi / w` that [`mesh_synchronous_residual`] fits in a window of
/// `n` samples: every one below Nyquist, kept two resolution bins away from it (there the cos
/// and sin regressors become collinear). Stopping at 0.45 fs instead left the mesh harmonics
/// between 0.45 and 0.5 fs in the residual, so its healthy baseline swung with the speed (0.012
/// to 0.086 over 20-40 Hz) as a harmonic crossed 0.45 fs. At most 40 (the Cholesky cost grows
/// with the cube of the count; 40 covers 19 teeth down to 13 Hz at 20 kHz).
fn residual_harmonics(n: usize, w: f64) -> usize {
    let nyquist_margin = std::f64::consts::PI * (1.0 - 4.0 / n as f64);
    ((nyquist_margin / w).floor() as usize).clamp(1, 40)
}

/// The Gram matrix of the mean and the cos and sin of each of `harmonics` mesh harmonics over
/// `n` samples, in closed form (Dirichlet sums), m x m with m = 2 `harmonics` + 1.
fn gram_matrix(n: usize, w: f64, harmonics: usize) -> Vec<f64> {
    let m = 2 * harmonics + 1;
    // Regressor j: 0 -> 1, 2h-1 -> cos(h w n), 2h -> sin(h w n).
    // Dirichlet sums C(a) = sum_n cos(a w n), S(a) = sum_n sin(a w n), a = 0..=2H.
    let nf = n as f64;
    let dirichlet = |a: usize| -> (f64, f64) {
        if a == 0 {
            return (nf, 0.0);
        }
        let t = a as f64 * w;
        let half = (0.5 * t).sin();
        if half.abs() < 1e-12 {
            return (nf, 0.0);
        }
        let amp = (0.5 * nf * t).sin() / half;
        let phase = 0.5 * (nf - 1.0) * t;
        (amp * phase.cos(), amp * phase.sin())
    };
    let sums: Vec<(f64, f64)> = (0..=2 * harmonics).map(dirichlet).collect();
    let (c, sn) = (|a: usize| sums[a].0, |a: usize| sums[a].1);
    let (cd, sd) = (
        |h: usize, k: usize| sums[h.abs_diff(k)].0,
        |h: usize, k: usize| {
            if h >= k {
                sums[h - k].1
            } else {
                -sums[k - h].1
            }
        },
    );
    let mut gram = vec![0.0; m * m];
    let idx = |j: usize| -> (usize, bool) { (j.div_ceil(2), j % 2 == 1) }; // (h, is_cos)
    for a in 0..m {
        for b in 0..=a {
            let v = match (a, b) {
                (0, 0) => nf,
                (_, 0) => {
                    let (h, is_cos) = idx(a);
                    if is_cos {
                        c(h)
                    } else {
                        sn(h)
                    }
                }
                _ => {
                    let ((h, ca), (k, cb)) = (idx(a), idx(b));
                    // cos cos = (cos(h-k) + cos(h+k))/2, sin sin = (cos(h-k) - cos(h+k))/2,
                    // sin(h) cos(k) = (sin(h+k) + sin(h-k))/2.
                    match (ca, cb) {
                        (true, true) => 0.5 * (cd(h, k) + c(h + k)),
                        (false, false) => 0.5 * (cd(h, k) - c(h + k)),
                        (false, true) => 0.5 * (sn(h + k) + sd(h, k)),
                        (true, false) => 0.5 * (sn(h + k) + sd(k, h)),
                    }
                }
            };
            gram[a * m + b] = v;
            gram[b * m + a] = v;
        }
    }
    gram
}

/// Samples per block of [`synthesise_residual`]: its lanes (the Clenshaw recurrence runs over
/// the harmonics, serially, so the block's samples are what vectorises).
const SYNTHESIS_BLOCK: usize = 8;

/// Samples between exact restarts of the per-sample phase rotation in [`synthesise_residual`].
const PHASE_RESTART: usize = 64;

avx_dispatch! {
/// `[sum x, sum x cos(h w t), sum x sin(h w t)]` for h = 1..=harmonics, in the regressors'
/// order (0, then cos and sin of each harmonic), by one Goertzel recurrence per harmonic:
/// `s_t = x_t + 2 cos(h w) s_(t-1) - s_(t-2)`, two operations per sample and harmonic where a
/// rotation of each harmonic's phasor took six. The harmonics are independent lanes, so the
/// loop vectorises; the recurrence's rounding grows with the window's length, about 1e-13 of
/// the projection over a thousand samples (the unit tests check it against a direct fit).
fn harmonic_projections(x: &[f64], w: f64, harmonics: usize) -> Vec<f64> {
    let twice_cos: Vec<f64> = (1..=harmonics)
        .map(|h| 2.0 * (h as f64 * w).cos())
        .collect();
    let (mut s1, mut s2) = (vec![0.0; harmonics], vec![0.0; harmonics]);
    let mut sum = 0.0;
    for &v in x {
        sum += v;
        for ((a, b), c) in s1.iter_mut().zip(s2.iter_mut()).zip(&twice_cos) {
            let next = v + c * *a - *b;
            *b = *a;
            *a = next;
        }
    }
    // sum_t x_t exp(-i h w t) = exp(-i h w (n - 1)) (s_(n-1) - exp(-i h w) s_(n-2)).
    let last = x.len().saturating_sub(1) as f64;
    let mut proj = vec![0.0; 2 * harmonics + 1];
    proj[0] = sum;
    for h in 0..harmonics {
        let omega = (h + 1) as f64 * w;
        let (sin_w, cos_w) = omega.sin_cos();
        let (re, im) = (s1[h] - cos_w * s2[h], sin_w * s2[h]);
        let (sin_end, cos_end) = (omega * last).sin_cos();
        // (re + i im) (cos_end - i sin_end); the sine sum is minus its imaginary part.
        proj[2 * h + 1] = re * cos_end + im * sin_end;
        proj[2 * h + 2] = -(im * cos_end - re * sin_end);
    }
    proj
}
}

avx_dispatch! {
/// `buf[t] = x[t] - fit(t)`, the fit `coef[0] + sum_h coef[2h-1] cos(h w t) + coef[2h] sin(h w
/// t)`, by Clenshaw's recurrence over the harmonics at each sample (two operations per
/// harmonic), [`SYNTHESIS_BLOCK`] samples at a time. Each sample's cos and sin of `w t` come
/// from a rotation restarted exactly every [`PHASE_RESTART`] samples.
fn synthesise_residual(x: &[f64], w: f64, coef: &[f64], buf: &mut Vec<f64>) {
    let harmonics = (coef.len() - 1) / 2;
    let (step_sin, step_cos) = w.sin_cos();
    buf.clear();
    buf.resize(x.len(), 0.0);
    let (mut cos_t, mut sin_t) = (1.0, 0.0);
    for (block, (xs, out)) in x
        .chunks(SYNTHESIS_BLOCK)
        .zip(buf.chunks_mut(SYNTHESIS_BLOCK))
        .enumerate()
    {
        let mut c = [0.0; SYNTHESIS_BLOCK];
        let mut s = [0.0; SYNTHESIS_BLOCK];
        for j in 0..xs.len() {
            let t = block * SYNTHESIS_BLOCK + j;
            if t.is_multiple_of(PHASE_RESTART) {
                (sin_t, cos_t) = (w * t as f64).sin_cos();
            }
            (c[j], s[j]) = (cos_t, sin_t);
            (cos_t, sin_t) = (
                cos_t * step_cos - sin_t * step_sin,
                sin_t * step_cos + cos_t * step_sin,
            );
        }
        let twice: [f64; SYNTHESIS_BLOCK] = std::array::from_fn(|j| 2.0 * c[j]);
        // b_k = a_k + 2 cos b_(k+1) - b_(k+2), down from k = H, for the cosine and the sine
        // coefficients at once; then sum a_k cos = b_1 cos - b_2, sum a_k sin = b_1 sin.
        let (mut ca1, mut ca2) = ([0.0; SYNTHESIS_BLOCK], [0.0; SYNTHESIS_BLOCK]);
        let (mut sa1, mut sa2) = ([0.0; SYNTHESIS_BLOCK], [0.0; SYNTHESIS_BLOCK]);
        for k in (1..=harmonics).rev() {
            let (a_cos, a_sin) = (coef[2 * k - 1], coef[2 * k]);
            for j in 0..SYNTHESIS_BLOCK {
                let cb = a_cos + twice[j] * ca1[j] - ca2[j];
                ca2[j] = ca1[j];
                ca1[j] = cb;
                let sb = a_sin + twice[j] * sa1[j] - sa2[j];
                sa2[j] = sa1[j];
                sa1[j] = sb;
            }
        }
        for (j, (o, v)) in out.iter_mut().zip(xs).enumerate() {
            let fit = coef[0] + ca1[j] * c[j] - ca2[j] + sa1[j] * s[j];
            *o = v - fit;
        }
    }
}
}

/// Solves the symmetric positive-definite system G c = b in place (Cholesky); None if singular.
///
/// The factor is kept as U = L^T in the upper triangle, so that every update runs along a
/// contiguous row and vectorises; each element still takes its products in the order of the
/// textbook column-by-column factorisation, so the bits are those of that loop.
#[cfg(test)]
fn cholesky_solve(g: &mut [f64], b: &[f64], m: usize) -> Option<Vec<f64>> {
    cholesky_factor(g, m).then(|| cholesky_substitute(g, b, m))
}

/// The factorisation of [`cholesky_solve`], in place: `false` if `g` is singular.
fn cholesky_factor(g: &mut [f64], m: usize) -> bool {
    for j in 0..m {
        // Row j of U: (G[j][i] - sum_k U[k][j] U[k][i]) / U[j][j] for i >= j, k < j.
        let (done, rest) = g.split_at_mut(j * m);
        let row = &mut rest[j..m];
        for k in 0..j {
            let above = &done[k * m + j..k * m + m];
            let scale = above[0];
            for (r, u) in row.iter_mut().zip(above) {
                *r -= u * scale;
            }
        }
        let corner = if j == 0 { row[0] } else { done[0] };
        if row[0] <= 1e-12 * corner.abs().max(1.0) {
            return false;
        }
        let d = row[0].sqrt();
        row[0] = d;
        for r in &mut row[1..] {
            *r /= d;
        }
    }
    true
}

/// The two triangular solves of [`cholesky_solve`] with the factor `g` from [`cholesky_factor`].
fn cholesky_substitute(g: &[f64], b: &[f64], m: usize) -> Vec<f64> {
    // L y = b, a column of L (a row of U) at a time; then U c = y, a row at a time.
    let mut y = b.to_vec();
    for k in 0..m {
        y[k] /= g[k * m + k];
        let (solved, rest) = y.split_at_mut(k + 1);
        let yk = solved[k];
        for (v, u) in rest.iter_mut().zip(&g[k * m + k + 1..k * m + m]) {
            *v -= u * yk;
        }
    }
    for i in (0..m).rev() {
        for k in i + 1..m {
            y[i] -= g[i * m + k] * y[k];
        }
        y[i] /= g[i * m + i];
    }
    y
}

#[cfg(test)]
mod tests {
    use super::*;

    fn engine() -> GearIndicatorEngine {
        GearIndicatorEngine::new(IndicatorConfig::default().check().unwrap())
    }

    #[test]
    fn single_mesh_sine_has_fm0_two() {
        let fs = 20_000.0;
        // 20 Hz pinion, 380 Hz mesh: on bin 19 of a 1000-sample window.
        let x: Vec<f64> = (0..1000)
            .map(|i| 3.0 * (2.0 * std::f64::consts::PI * 380.0 * i as f64 / fs).sin())
            .collect();
        let g = engine()
            .compute(&x, SampleRate::from_hz(fs).unwrap(), Some(20.0))
            .unwrap();
        assert!((g.fm0 - 2.0).abs() < 1e-9, "fm0 {}", g.fm0);
        assert!(g.sideband_level < 1e-9);
        assert!(g.energy_ratio < 1e-6);
    }

    #[test]
    fn unknown_inputs_are_not_applicable() {
        let x = vec![0.0; 1000];
        let e = engine();
        let fs = SampleRate::from_hz(20_000.0).unwrap();
        assert_eq!(
            e.compute(&x, SampleRate::unknown(), Some(20.0)),
            Err(NotApplicable::UnknownSampleRate)
        );
        assert_eq!(
            e.compute(&x, fs, None),
            Err(NotApplicable::UnknownShaftSpeed)
        );
        assert_eq!(
            e.compute(&x, fs, Some(-3.0)),
            Err(NotApplicable::UnknownShaftSpeed)
        );
        assert!(matches!(
            e.compute(&x, fs, Some(600.0)),
            Err(NotApplicable::MeshAboveNyquist { .. })
        ));
    }

    /// The residual's two ratios by an independent least squares: the regressors built sample
    /// by sample from sin and cos, the normal equations solved by nalgebra's LU.
    fn direct_residual(x: &[f64], period_samples: f64) -> (f64, f64) {
        let n = x.len();
        let w = std::f64::consts::TAU / period_samples;
        let nyquist_margin = std::f64::consts::PI * (1.0 - 4.0 / n as f64);
        let harmonics = ((nyquist_margin / w).floor() as usize).clamp(1, 40);
        let m = 2 * harmonics + 1;
        let regressor = |t: usize, j: usize| -> f64 {
            let h = j.div_ceil(2) as f64;
            match j {
                0 => 1.0,
                _ if j % 2 == 1 => (h * w * t as f64).cos(),
                _ => (h * w * t as f64).sin(),
            }
        };
        let design = nalgebra::DMatrix::from_fn(n, m, regressor);
        let y = nalgebra::DVector::from_column_slice(x);
        let coef = (design.transpose() * &design)
            .lu()
            .solve(&(design.transpose() * &y))
            .unwrap();
        let residual: Vec<f64> = (&y - &design * coef).iter().copied().collect();
        let mean = x.iter().sum::<f64>() / n as f64;
        let signal: f64 = x.iter().map(|v| (v - mean).powi(2)).sum();
        let periods = (n as f64 / period_samples).floor() as usize;
        let mut per: Vec<f64> = (0..periods)
            .map(|p| {
                let a = (p as f64 * period_samples).round() as usize;
                let b = (((p + 1) as f64 * period_samples).round() as usize).min(n);
                residual[a..b].iter().map(|v| v * v).sum::<f64>() / (b - a) as f64
            })
            .collect();
        per.sort_by(f64::total_cmp);
        let energy: f64 = residual.iter().map(|r| r * r).sum();
        // Each period's power read above a floor 50 dB below the window's.
        let floor = 1e-5 * signal / n as f64;
        (
            (energy / signal).sqrt(),
            ((per[per.len() - 1] + floor) / (per[per.len() / 2] + floor)).sqrt(),
        )
    }

    #[test]
    fn the_mesh_residual_equals_a_direct_least_squares_fit() {
        // A mesh period of 35.09 samples (30 Hz, 19 teeth, 20 kHz), a short one near Nyquist's
        // limit of harmonics, and a long one; windows of 1000 and 4000 samples.
        for (n, period) in [(1000, 35.0877), (1000, 9.3), (4000, 35.0877), (1000, 160.4)] {
            let x = test_window(n, period, 11 + n as u64);
            let (residual, peak) = mesh_synchronous_residual(&x, period, &mut Vec::new());
            let (want_residual, want_peak) = direct_residual(&x, period);
            assert!(
                (residual / want_residual - 1.0).abs() < 1e-9,
                "n {n} period {period}: residual {residual} vs {want_residual}"
            );
            assert!(
                (peak / want_peak - 1.0).abs() < 1e-9,
                "n {n} period {period}: peak {peak} vs {want_peak}"
            );
        }
    }

    #[test]
    fn a_narrowed_computation_gives_the_same_bits_and_nan_for_the_rest() {
        let fs = SampleRate::from_hz(20_000.0).unwrap();
        let x: Vec<f64> = (0..1000)
            .map(|t| {
                let p = std::f64::consts::TAU * 570.0 * t as f64 / 20_000.0;
                p.sin() + 0.3 * (2.0 * p).cos() + 0.05 * (0.37 * t as f64).sin()
            })
            .collect();
        let e = engine();
        let full = e.compute(&x, fs, Some(30.0)).unwrap();
        for only in Indicator::ALL {
            let needs = IndicatorNeeds::NONE.with(only);
            let got = e
                .compute_needed(&x, fs, Some(30.0), &mut Default::default(), needs)
                .unwrap();
            for i in Indicator::ALL {
                if i == only {
                    assert_eq!(got.get(i).to_bits(), full.get(i).to_bits(), "{only:?}");
                } else if !needs.contains(i) {
                    // Two are computed together (the TSA pair, FM0 and the sideband level).
                    let paired = matches!(
                        (only, i),
                        (Indicator::TsaResidual, Indicator::TsaPeak)
                            | (Indicator::TsaPeak, Indicator::TsaResidual)
                    ) || (matches!(i, Indicator::Fm0 | Indicator::SidebandLevel)
                        && only != Indicator::TsaResidual
                        && only != Indicator::TsaPeak);
                    assert!(
                        got.get(i).is_nan() || (paired && got.get(i) == full.get(i)),
                        "{only:?} asked, {i:?} = {}",
                        got.get(i)
                    );
                }
            }
        }
        assert!(full.fm4.is_finite() && full.tsa_peak.is_finite());
    }

    /// A window of the kind the residual sees: mesh harmonics, a once-per-revolution bump and
    /// noise.
    fn test_window(n: usize, period: f64, seed: u64) -> Vec<f64> {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        (0..n)
            .map(|t| {
                let phase = std::f64::consts::TAU * t as f64 / period;
                phase.sin()
                    + 0.4 * (3.0 * phase + 0.7).cos()
                    + 0.2 * rng.sample::<f64, _>(rand_distr::StandardNormal)
                    + if t % 613 < 5 { 1.5 } else { 0.0 }
            })
            .collect()
    }

    #[test]
    fn kept_gram_factors_give_the_bits_of_fresh_ones_and_follow_length_and_period() {
        let mut factors = Vec::new();
        // Two channels' periods in turn (as a record's windows go), another length, a window
        // too short to fit, more periods than are kept, then the first again.
        let cases = [
            (1000, 35.0877, 1),
            (1000, 35.0891, 2),
            (1000, 35.0877, 3),
            (1000, 35.0891, 4),
            (1003, 29.24, 5),
            (60, 29.24, 6),
            (1000, 31.0, 7),
            (1000, 33.0, 8),
            (1000, 35.0877, 9),
        ];
        for (n, period, seed) in cases {
            let x = test_window(n, period, seed);
            let (mut kept_buf, mut fresh_buf) = (Vec::new(), Vec::new());
            let got = residual_with_factor(&x, period, &mut kept_buf, &mut factors);
            let want = mesh_synchronous_residual(&x, period, &mut fresh_buf);
            assert_eq!(got.0.to_bits(), want.0.to_bits(), "n {n}, period {period}");
            assert_eq!(got.1.to_bits(), want.1.to_bits(), "n {n}, period {period}");
            assert_eq!(kept_buf, fresh_buf);
            assert!(factors.len() <= KEPT_GRAM_FACTORS);
            if n >= 3 * period as usize {
                assert!(got.0 > 0.0);
                assert!(factors
                    .iter()
                    .any(|f| (f.samples, f.period_bits) == (n, period.to_bits())));
            }
        }
        // The two channels' periods were factored once each before the others came.
        let mut counted = Vec::new();
        for (n, period, seed) in &cases[..4] {
            let x = test_window(*n, *period, *seed);
            residual_with_factor(&x, *period, &mut Vec::new(), &mut counted);
        }
        assert_eq!(counted.len(), 2);
        // A singular system is kept as such and answered as the fresh path answers it.
        let mut singular = vec![GramFactor {
            samples: 1000,
            period_bits: 35.0877_f64.to_bits(),
            upper: None,
        }];
        let x = test_window(1000, 35.0877, 10);
        assert_eq!(
            residual_with_factor(&x, 35.0877, &mut Vec::new(), &mut singular),
            (0.0, 0.0)
        );
    }

    #[test]
    fn the_avx_copies_give_the_bits_of_the_baseline() {
        // Lengths that leave partial synthesis blocks and a short last phase restart.
        for (n, period) in [(1000, 35.0877), (1003, 9.3), (4001, 35.0877), (77, 20.0)] {
            let x = test_window(n, period, n as u64);
            let (mut fast, mut base) = (Vec::new(), Vec::new());
            let got = mesh_synchronous_residual(&x, period, &mut fast);
            let want = super::super::simd::portable_only(|| {
                mesh_synchronous_residual(&x, period, &mut base)
            });
            assert_eq!(got.0.to_bits(), want.0.to_bits(), "n {n}: residual");
            assert_eq!(got.1.to_bits(), want.1.to_bits(), "n {n}: peak");
            let bits = |v: &[f64]| v.iter().map(|r| r.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&fast), bits(&base), "n {n}: residual samples");
            assert!(got.0 > 0.0 && got.1 > 0.0);
        }
    }

    /// The column-by-column Cholesky factorisation and the two triangular solves as a textbook
    /// writes them, on the lower triangle.
    fn textbook_cholesky_solve(g: &mut [f64], b: &[f64], m: usize) -> Vec<f64> {
        for j in 0..m {
            let mut d = g[j * m + j];
            for k in 0..j {
                d -= g[j * m + k] * g[j * m + k];
            }
            let d = d.sqrt();
            g[j * m + j] = d;
            for i in j + 1..m {
                let mut v = g[i * m + j];
                for k in 0..j {
                    v -= g[i * m + k] * g[j * m + k];
                }
                g[i * m + j] = v / d;
            }
        }
        let mut y = b.to_vec();
        for i in 0..m {
            for k in 0..i {
                y[i] -= g[i * m + k] * y[k];
            }
            y[i] /= g[i * m + i];
        }
        for i in (0..m).rev() {
            for k in i + 1..m {
                y[i] -= g[k * m + i] * y[k];
            }
            y[i] /= g[i * m + i];
        }
        y
    }

    #[test]
    fn the_row_wise_cholesky_gives_the_textbook_bits() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(5);
        for m in [1, 2, 7, 35, 81] {
            // A B^T B + m I: symmetric positive definite.
            let a: Vec<f64> = (0..m * m).map(|_| rng.gen_range(-1.0..1.0)).collect();
            let mut g = vec![0.0; m * m];
            for i in 0..m {
                for j in 0..m {
                    g[i * m + j] = (0..m).map(|k| a[k * m + i] * a[k * m + j]).sum::<f64>()
                        + if i == j { m as f64 } else { 0.0 };
                }
            }
            let b: Vec<f64> = (0..m).map(|_| rng.gen_range(-1.0..1.0)).collect();
            let got = cholesky_solve(&mut g.clone(), &b, m).unwrap();
            let want = textbook_cholesky_solve(&mut g, &b, m);
            let bits = |v: &[f64]| v.iter().map(|r| r.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&got), bits(&want), "m {m}");
        }
        // Singular: refused.
        assert!(cholesky_solve(&mut [1.0, 1.0, 1.0, 1.0], &[1.0, 1.0], 2).is_none());
    }

    #[test]
    fn engine_is_shareable_across_threads() {
        fn assert_sync<T: Send + Sync>() {}
        assert_sync::<GearIndicatorEngine>();
    }
}
