//! The feature extractor: one validated window of named channels -> one feature vector.
//!
//! This is the interface of the feature layer to the learning code (windows -> features ->
//! model). [`FeatureConfig`] is the serialisable recipe (a model file stores it);
//! [`FeatureConfig::build`] checks it once, linfa-style, into a [`FeatureExtractor`] that holds
//! the precomputed Legendre pseudo-inverse, the KDE settings and the FFT plan cache, so the
//! per-window work is only the arithmetic. (The sampled Gaussian of the binned KDE depends on
//! h / bin width, which changes with every window; it is rebuilt from two exp() calls by a
//! recurrence into reused scratch, cheaper and exact compared with interpolating a table.)
//! [`FeatureExtractor`] is `Send + Sync`: share one across threads, one [`ExtractScratch`] each.
//!
//! Per channel, in this order, the vector holds:
//! 1. PST features (if enabled): for each phase-space coordinate (`disp`, `vel`, `acc` by
//!    default) the Legendre coefficients c_0..c_d of its KDE on [-1, 1], named
//!    `<channel>.<coordinate>.pst.c<k>`;
//! 2. statistics of the measured signal (if enabled), `<channel>.stat.<name>`;
//! 3. gear indicators of the measured signal (if enabled and applicable), `<channel>.ind.<name>`.
//!
//! Gear indicators need the sample rate and the shaft speed. When either is unknown (or the
//! mesh frequency is not below Nyquist), [`FeatureExtractor::extract`] omits the indicator block
//! of every channel instead of failing; [`FeatureExtractor::indicators_applicable`] says whether
//! it will, and [`FeatureExtractor::feature_names_for`] gives the matching names. A data set
//! should be extracted with one applicability throughout so all vectors have one layout.

use serde::{Deserialize, Serialize};

use super::indicators::{
    GearIndicatorEngine, Indicator, IndicatorConfig, IndicatorNeeds, IndicatorScratch,
};
use super::kde::{BandwidthRule, KdeEstimator, KdeEvaluator, KdeScratch};
use super::legendre::LegendreProjection;
use super::noise_floor::{broadband_noise, in_band_capped_noise, in_band_noise, NoiseReader};
use super::order_tracking::tracked_synchronous_part_with;
use super::phase_space::PhaseSpaceMethod;
use super::spectrum::PaddedSpectrum;
use super::statistics::{Statistic, Statistics};
use super::synchronous::{
    refine_shaft_speed, refine_shaft_speed_in, synchronous_part_to_mesh_in_place, ResidualLine,
    SynchronousFit,
};
use super::tones::remove_tones;
use super::window::{FeatureError, SampleRate, Window};

/// Which feature sets the extractor produces.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FeatureSets {
    /// Phase-space topology features (Legendre coefficients of per-coordinate densities).
    pub pst: bool,
    /// Statistical features of the measured signal.
    pub statistics: bool,
    /// Classic gear condition indicators (omitted when not applicable).
    pub indicators: bool,
}

impl FeatureSets {
    /// Only the given set, e.g. `FeatureSets::only(FeatureSet::Pst)` to compare sets.
    pub fn only(set: FeatureSet) -> Self {
        Self {
            pst: set == FeatureSet::Pst,
            statistics: set == FeatureSet::Statistic,
            indicators: set == FeatureSet::Indicator,
        }
    }

    /// Whether the given set is enabled.
    pub fn contains(self, set: FeatureSet) -> bool {
        match set {
            FeatureSet::Pst => self.pst,
            FeatureSet::Statistic => self.statistics,
            FeatureSet::Indicator => self.indicators,
        }
    }
}

impl Default for FeatureSets {
    fn default() -> Self {
        Self {
            pst: true,
            statistics: true,
            indicators: true,
        }
    }
}

/// The feature set a feature belongs to, so learning code can compare sets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FeatureSet {
    /// Phase-space topology (`*.pst.c<k>`).
    Pst,
    /// Statistical (`*.stat.*`).
    Statistic,
    /// Gear condition indicator (`*.ind.*`).
    Indicator,
}

impl FeatureSet {
    /// The set of a feature name produced by [`FeatureExtractor::feature_names`], if any.
    pub fn of_name(name: &str) -> Option<Self> {
        // Channel names may contain dots, so read the set tag from the right.
        let mut parts = name.rsplit('.');
        parts.next()?;
        match parts.next()? {
            "pst" => Some(FeatureSet::Pst),
            "stat" => Some(FeatureSet::Statistic),
            "ind" => Some(FeatureSet::Indicator),
            _ => None,
        }
    }
}

/// Name, channel and set of one entry of the feature vector.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct FeatureDescriptor {
    /// Stable name, e.g. `pinion_y.acc.pst.c3`.
    pub name: String,
    /// The channel it was computed from.
    pub channel: String,
    /// The feature set it belongs to.
    pub set: FeatureSet,
}

/// The serialisable recipe for feature extraction; every field has a default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FeatureConfig {
    /// Degree d of the Legendre fit of each density (d + 1 coefficients per coordinate).
    /// Default 8: a unimodal, skewed or bimodal density is captured by d <= 8, while higher
    /// degrees start fitting the KDE's sampling noise (and add 3 features per degree and
    /// channel for an SVM trained on a few hundred windows).
    pub legendre_degree: usize,
    /// Grid nodes G at which each density is evaluated. Default 64: well above 2 (d + 1), and
    /// fine enough that the Silverman bandwidth spans >= 2 nodes for Gaussian-like windows.
    pub kde_grid_points: usize,
    /// Grid padding beyond the window's [min, max], in bandwidths (default 0, see [`super::kde`]).
    pub kde_padding_bandwidths: f64,
    /// Bandwidth rule (default Silverman, as in the paper).
    pub bandwidth: BandwidthRule,
    /// KDE evaluator (default binned; exact for reference).
    pub kde_evaluator: KdeEvaluator,
    /// How phase-space coordinates are built (default: kinematic from acceleration).
    pub phase_space: PhaseSpaceMethod,
    /// Which feature sets to produce (default all).
    pub sets: FeatureSets,
    /// Teeth on the pinion whose shaft speed is given (19 in the paper's gearbox).
    pub pinion_teeth: u32,
    /// Shaft harmonics removed for the difference and residual signals (default 3).
    pub shaft_harmonics: usize,
    /// Bins removed on each side of a spectral component (default 1).
    pub indicator_band_bins: usize,
    /// Mesh harmonics summed in FM0 and the sideband level (default 5).
    pub indicator_mesh_harmonics: usize,
    /// Fewest samples per window (default 64).
    pub min_samples: usize,
    /// Replace each record by its pinion-synchronous average before it is cut into windows
    /// (see [`super::synchronous`]; needs the sample rate and the shaft speed, and records of at
    /// least four revolutions; shorter records are used as they are). Default off.
    pub synchronous_average: bool,
    /// How the synchronous average is formed (default `harmonic_fit`, what the shipped models
    /// were trained with; `order_tracking` also follows a speed that drifts within the record).
    #[serde(skip_serializing_if = "SynchronousMethod::is_harmonic_fit")]
    pub synchronous_method: SynchronousMethod,
    /// How the noise-aware indicators estimate the noise the average leaves (default
    /// `residual`, what the shipped models were trained with; `broadband_floor` is blind to
    /// tones, `in_band` reads noise rolled off by an anti-alias filter where the average meets
    /// it, `in_band_lines_capped` likewise but blind to tones, see [`super::noise_floor`]).
    #[serde(skip_serializing_if = "NoiseEstimate::is_residual")]
    pub noise_estimate: NoiseEstimate,
}

/// How [`FeatureExtractor::prepare_record`] estimates a channel's noise for the noise-aware
/// indicators (`tsa_excess`, `asynchronous_fraction`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NoiseEstimate {
    /// The power of everything the fit left out, per degree of freedom: a tone that is no
    /// shaft harmonic counts as noise.
    #[default]
    Residual,
    /// The median level of the residual's spectrum ([`super::noise_floor`]): white noise counts,
    /// a few tones do not.
    BroadbandFloor,
    /// The mean level of the residual's spectrum over the fitted band
    /// ([`super::noise_floor::in_band_noise`]): as the residual's power for white noise, but
    /// noise rolled off by a DAQ's anti-alias filter is read where the average meets it. An
    /// order-tracked record reads it over its angle-domain residual.
    InBand,
    /// The in-band level with the residual's lines capped
    /// ([`super::noise_floor::in_band_capped_noise`]): white noise reads as `in_band`, a tone
    /// that is no shaft harmonic (which the average removes) as a few bins of the floor beneath
    /// it; a strong tone is also taken out of the record before the plain fit's average
    /// ([`super::tones`]).
    InBandLinesCapped,
}

impl NoiseEstimate {
    /// Whether this is the default (model files then omit the field and read as before).
    pub fn is_residual(&self) -> bool {
        *self == NoiseEstimate::Residual
    }

    /// Whether a strong tone found among the residual's lines is taken out before the plain
    /// fit's average ([`super::tones`]): only a reader that caps lines finds them.
    pub fn takes_out_tones(self) -> bool {
        self == NoiseEstimate::InBandLinesCapped
    }

    /// What reads the noise into a fit in place of its residual estimate (`None`: the fit's
    /// own); `tracked` for an order-tracked record, which the broadband floor does not read.
    pub fn reader(self, tracked: bool) -> Option<NoiseReader> {
        match self {
            NoiseEstimate::Residual => None,
            NoiseEstimate::BroadbandFloor => (!tracked).then_some(broadband_noise as NoiseReader),
            NoiseEstimate::InBand => Some(in_band_noise),
            NoiseEstimate::InBandLinesCapped => Some(in_band_capped_noise),
        }
    }
}

/// How [`FeatureExtractor::prepare_record`] forms the synchronous average.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SynchronousMethod {
    /// Least-squares fit of the shaft harmonics at one constant (refined) speed
    /// ([`super::synchronous`]).
    #[default]
    HarmonicFit,
    /// The record resampled at uniform shaft angle from the mesh lines' phase, then the same fit
    /// ([`super::order_tracking`]); falls back to the plain fit when no mesh line can be tracked.
    OrderTracking,
}

impl SynchronousMethod {
    /// Whether this is the default (model files then omit the field and read as before).
    pub fn is_harmonic_fit(&self) -> bool {
        *self == SynchronousMethod::HarmonicFit
    }
}

impl Default for FeatureConfig {
    fn default() -> Self {
        let ind = IndicatorConfig::default();
        Self {
            legendre_degree: 8,
            kde_grid_points: 64,
            kde_padding_bandwidths: 0.0,
            bandwidth: BandwidthRule::default(),
            kde_evaluator: KdeEvaluator::default(),
            phase_space: PhaseSpaceMethod::default(),
            sets: FeatureSets::default(),
            pinion_teeth: ind.pinion_teeth,
            shaft_harmonics: ind.shaft_harmonics,
            indicator_band_bins: ind.band_halfwidth_bins,
            indicator_mesh_harmonics: ind.mesh_harmonics,
            min_samples: 64,
            synchronous_average: false,
            synchronous_method: SynchronousMethod::HarmonicFit,
            noise_estimate: NoiseEstimate::Residual,
        }
    }
}

impl FeatureConfig {
    /// Checks every setting and precomputes what extraction reuses.
    pub fn build(&self) -> Result<FeatureExtractor, FeatureError> {
        let FeatureSets {
            pst,
            statistics,
            indicators,
        } = self.sets;
        if !(pst || statistics || indicators) {
            return Err(FeatureError::config(
                "sets",
                "enable at least one feature set",
            ));
        }
        let plain_fit =
            self.synchronous_average && self.synchronous_method == SynchronousMethod::HarmonicFit;
        if self.noise_estimate == NoiseEstimate::BroadbandFloor && !plain_fit {
            // The floor reads the plain fit's residual sample for sample; without it the
            // setting would do nothing, unsaid.
            return Err(FeatureError::config(
                "noise_estimate",
                "broadband_floor needs synchronous_average = true with the harmonic_fit method",
            ));
        }
        let in_band = matches!(
            self.noise_estimate,
            NoiseEstimate::InBand | NoiseEstimate::InBandLinesCapped
        );
        if in_band && !self.synchronous_average {
            return Err(FeatureError::config(
                "noise_estimate",
                "in_band and in_band_lines_capped need synchronous_average = true",
            ));
        }
        self.phase_space.check()?;
        let needed = self.phase_space.min_samples().max(8);
        if self.min_samples < needed {
            return Err(FeatureError::config(
                "min_samples",
                format!(
                    "{} is below the {needed} this phase-space method needs",
                    self.min_samples
                ),
            ));
        }
        let kde = KdeEstimator::new(
            self.bandwidth,
            self.kde_evaluator,
            self.kde_grid_points,
            self.kde_padding_bandwidths,
        )?;
        let projection = LegendreProjection::new(self.legendre_degree, self.kde_grid_points)?;
        let indicator_config = IndicatorConfig {
            pinion_teeth: self.pinion_teeth,
            shaft_harmonics: self.shaft_harmonics,
            band_halfwidth_bins: self.indicator_band_bins,
            mesh_harmonics: self.indicator_mesh_harmonics,
        }
        .check()?;
        Ok(FeatureExtractor {
            config: self.clone(),
            labels: self.phase_space.labels(),
            kde,
            projection,
            indicators: GearIndicatorEngine::new(indicator_config),
            indicator_needs: IndicatorNeeds::ALL,
        })
    }
}

/// What [`FeatureExtractor::prepare_record`] found in one channel of a record.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ChannelNoise {
    /// The pinion speed the channel was averaged with: the given one refined from the
    /// channel's own mesh lines (see [`refine_shaft_speed`]); its windows use it too.
    pub shaft_speed_hz: f64,
    /// Revolutions averaged.
    pub revolutions: f64,
    /// Energy outside the synchronous part over the record's energy about its mean (the noise
    /// level).
    pub asynchronous_fraction: f64,
    /// Power per sample of the noise left in the averaged record outside the mesh harmonics,
    /// i.e. the noise's expected share of a window's mesh-synchronous residual.
    pub residual_noise_power: f64,
    /// The strongest narrow line the noise reader capped, if it caps lines
    /// ([`NoiseEstimate::InBandLinesCapped`]): a steady tone that is no shaft harmonic.
    pub strongest_line: Option<ResidualLine>,
}

/// Names of [`noise_aware`]'s features, in order.
const NOISE_AWARE_NAMES: [&str; 2] = ["tsa_excess", "asynchronous_fraction"];

/// The noise-aware indicators of one averaged window: the mesh-synchronous residual with the
/// averaged noise's expected share taken out (what is left is the crack's own energy, so its
/// healthy baseline does not rise with the noise), and the record's noise level itself.
fn noise_aware(x: &[f64], tsa_residual: f64, noise: ChannelNoise) -> [f64; 2] {
    // A residual left out (NaN, see `IndicatorNeeds`) must not read as no excess.
    if tsa_residual.is_nan() {
        return [f64::NAN, noise.asynchronous_fraction];
    }
    let n = x.len() as f64;
    let mean = x.iter().sum::<f64>() / n;
    let var = x.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n;
    let excess = if var > 0.0 {
        (tsa_residual * tsa_residual - noise.residual_noise_power / var).max(0.0)
    } else {
        0.0
    };
    [excess.sqrt(), noise.asynchronous_fraction]
}

/// Buffers reused across windows by [`FeatureExtractor::extract_with`].
#[derive(Debug, Default)]
pub struct ExtractScratch {
    coords: Vec<Vec<f64>>,
    density: Vec<f64>,
    kde: KdeScratch,
    indicators: IndicatorScratch,
}

/// A checked feature recipe with its precomputed parts; turns windows into feature vectors.
#[derive(Debug, Clone)]
pub struct FeatureExtractor {
    config: FeatureConfig,
    labels: Vec<String>,
    kde: KdeEstimator,
    projection: LegendreProjection,
    indicators: GearIndicatorEngine,
    /// The gear indicators computed (the rest read NaN): all, unless [`Self::computing_only`]
    /// narrowed them to a model's picks.
    indicator_needs: IndicatorNeeds,
}

impl FeatureExtractor {
    /// The configuration this extractor was built from (to store with a model).
    pub fn config(&self) -> &FeatureConfig {
        &self.config
    }

    /// The record-level step of the recipe, before windowing: with `synchronous_average` on and
    /// a known rate and shaft speed, replaces every channel by its pinion-synchronous part.
    ///
    /// Returns what was found per channel (pass it to [`Self::extract_window_in_record`]), or
    /// `None` when nothing was done (off, rate or speed unknown, or the record shorter than
    /// [`super::synchronous::MIN_REVOLUTIONS`] revolutions).
    pub fn prepare_record(
        &self,
        channels: &mut [Vec<f64>],
        rate: SampleRate,
        shaft_speed_hz: Option<f64>,
    ) -> Option<Vec<ChannelNoise>> {
        self.prepare_record_with_spectra(channels, rate, shaft_speed_hz, &[])
    }

    /// [`Self::prepare_record`] given the channels' spectra from the speed search (one per
    /// channel, of the channels as they are now; any that does not match its channel's length,
    /// or none, is computed here), so the speed refinement does not transform them again.
    pub fn prepare_record_with_spectra(
        &self,
        channels: &mut [Vec<f64>],
        rate: SampleRate,
        shaft_speed_hz: Option<f64>,
        spectra: &[PaddedSpectrum],
    ) -> Option<Vec<ChannelNoise>> {
        self.prepare_record_by(channels, rate, shaft_speed_hz, spectra, |x, fs, f| {
            self.synchronous_part(x, fs, f)
        })
    }

    /// [`Self::prepare_record_with_spectra`] by order tracking whatever the recipe's method,
    /// and `None` unless every channel could be tracked: for a record whose speed drifts, where
    /// the plain fit's one revolution period would smear the shaft harmonics into a residual
    /// that reads as a crack. Tracked, the average is read at the mean speed, so the windows
    /// and indicators are those of a steady record (`tests/order_tracking.rs`).
    pub fn prepare_record_tracked(
        &self,
        channels: &mut [Vec<f64>],
        rate: SampleRate,
        shaft_speed_hz: Option<f64>,
        spectra: &[PaddedSpectrum],
    ) -> Option<Vec<ChannelNoise>> {
        let teeth = self.config.pinion_teeth;
        let noise = self.config.noise_estimate.reader(true);
        self.prepare_record_by(channels, rate, shaft_speed_hz, spectra, |x, fs, f| {
            tracked_synchronous_part_with(x, fs, f, teeth, noise)
                .map(|t| (t.fit, t.mean_shaft_speed_hz))
        })
    }

    /// The record-level step with `part` as each channel's synchronous part (and its speed).
    fn prepare_record_by(
        &self,
        channels: &mut [Vec<f64>],
        rate: SampleRate,
        shaft_speed_hz: Option<f64>,
        spectra: &[PaddedSpectrum],
        part: impl Fn(&mut [f64], f64, f64) -> Option<(SynchronousFit, f64)>,
    ) -> Option<Vec<ChannelNoise>> {
        if !self.config.synchronous_average {
            return None;
        }
        let shaft = shaft_speed_hz.filter(|f| f.is_finite() && *f > 0.0)?;
        let fs = rate.hz()?;
        // Share of the synchronous noise outside the mesh harmonics (what the mesh-synchronous
        // residual of a window sees): all shaft harmonics but every `teeth`-th.
        let teeth = f64::from(self.config.pinion_teeth);
        channels
            .iter_mut()
            .enumerate()
            .map(|(c, x)| {
                let pinion_teeth = self.config.pinion_teeth;
                let refined = match spectra.get(c).filter(|s| s.samples == x.len()) {
                    Some(s) => refine_shaft_speed_in(s, fs, shaft, pinion_teeth),
                    None => refine_shaft_speed(x, fs, shaft, pinion_teeth),
                };
                let (fit, shaft_speed_hz) = part(x, fs, refined)?;
                let k = fit.harmonics as f64;
                let outside_mesh = 1.0 - (2.0 * (k / teeth).floor() + 1.0) / (2.0 * k + 1.0);
                Some(ChannelNoise {
                    shaft_speed_hz,
                    revolutions: fit.revolutions,
                    asynchronous_fraction: fit.asynchronous_fraction,
                    residual_noise_power: fit.noise_power * outside_mesh,
                    strongest_line: fit.strongest_line,
                })
            })
            .collect()
    }

    /// One channel's synchronous part by the configured method, with the speed it runs at.
    fn synchronous_part(
        &self,
        x: &mut [f64],
        sample_rate_hz: f64,
        shaft_speed_hz: f64,
    ) -> Option<(SynchronousFit, f64)> {
        let teeth = self.config.pinion_teeth;
        if self.config.synchronous_method == SynchronousMethod::OrderTracking {
            let noise = self.config.noise_estimate.reader(true);
            if let Some(t) =
                tracked_synchronous_part_with(x, sample_rate_hz, shaft_speed_hz, teeth, noise)
            {
                return Some((t.fit, t.mean_shaft_speed_hz));
            }
        }
        let noise = self.config.noise_estimate.reader(false);
        let original = noise.map(|read| (read, x.to_vec()));
        let period = sample_rate_hz / shaft_speed_hz;
        let mut fit = synchronous_part_to_mesh_in_place(x, period, teeth)?;
        if let Some((read, mut original)) = original {
            read(&mut fit, &original, x);
            if self.config.noise_estimate.takes_out_tones() {
                fit = remove_tones(x, &mut original, fit, period, teeth, read);
            }
        }
        Some((fit, shaft_speed_hz))
    }

    /// Whether [`Self::extract`] includes gear indicators for this rate and shaft speed.
    pub fn indicators_applicable(
        &self,
        sample_rate_hz: Option<f64>,
        shaft_speed_hz: Option<f64>,
    ) -> bool {
        self.config.sets.indicators
            && SampleRate::from_option(sample_rate_hz)
                .is_ok_and(|rate| self.indicators.applicable(rate, shaft_speed_hz).is_ok())
    }

    /// Feature vector of one window of named channels (validated here; see the module docs).
    ///
    /// `sample_rate_hz: None` means per-sample units; `shaft_speed_hz` is the pinion shaft
    /// speed, needed only by the gear indicators.
    pub fn extract(
        &self,
        channels: &[(&str, &[f64])],
        sample_rate_hz: Option<f64>,
        shaft_speed_hz: Option<f64>,
    ) -> Result<Vec<f64>, FeatureError> {
        let mut out = Vec::new();
        self.extract_with(
            channels,
            sample_rate_hz,
            shaft_speed_hz,
            &mut ExtractScratch::default(),
            &mut out,
        )?;
        Ok(out)
    }

    /// [`Self::extract`] into `out` (cleared first), reusing `scratch` across windows.
    pub fn extract_with(
        &self,
        channels: &[(&str, &[f64])],
        sample_rate_hz: Option<f64>,
        shaft_speed_hz: Option<f64>,
        scratch: &mut ExtractScratch,
        out: &mut Vec<f64>,
    ) -> Result<(), FeatureError> {
        let rate = SampleRate::from_option(sample_rate_hz)?;
        if let Some(f) = shaft_speed_hz {
            if !(f.is_finite() && f > 0.0) {
                return Err(FeatureError::BadShaftSpeed(f));
            }
        }
        let window = Window::new(channels, rate, self.config.min_samples)?;
        self.extract_window(&window, shaft_speed_hz, scratch, out)
    }

    /// Features of an already validated window into `out` (cleared first).
    ///
    /// Fails only if the window is shorter than the configured `min_samples`. A shaft speed that
    /// is not finite and positive counts as unknown here; [`Self::extract`] rejects it instead.
    pub fn extract_window(
        &self,
        window: &Window<'_>,
        shaft_speed_hz: Option<f64>,
        scratch: &mut ExtractScratch,
        out: &mut Vec<f64>,
    ) -> Result<(), FeatureError> {
        self.extract_window_in_record(window, shaft_speed_hz, &[], scratch, out)
    }

    /// [`Self::extract_window`] for a window of a record that [`Self::prepare_record`] averaged:
    /// `noise` (one per channel, or empty when the record was not averaged) feeds the
    /// noise-aware features.
    pub fn extract_window_in_record(
        &self,
        window: &Window<'_>,
        shaft_speed_hz: Option<f64>,
        noise: &[ChannelNoise],
        scratch: &mut ExtractScratch,
        out: &mut Vec<f64>,
    ) -> Result<(), FeatureError> {
        out.clear();
        if window.len() < self.config.min_samples {
            return Err(FeatureError::TooShort {
                channel: window.channels()[0].0.to_owned(),
                len: window.len(),
                min: self.config.min_samples,
            });
        }
        out.reserve(window.channels().len() * self.features_per_channel(true));
        let rate = window.sample_rate();
        let with_indicators =
            self.config.sets.indicators && self.indicators.applicable(rate, shaft_speed_hz).is_ok();
        for (c, &(_, x)) in window.channels().iter().enumerate() {
            if self.config.sets.pst {
                self.pst_into(x, rate, scratch, out);
            }
            if self.config.sets.statistics {
                let s = Statistics::of(x);
                out.extend(Statistic::ALL.iter().map(|&k| s.get(k)));
            }
            if with_indicators {
                let shaft = noise.get(c).map(|n| n.shaft_speed_hz).or(shaft_speed_hz);
                match self.indicators.compute_needed(
                    x,
                    rate,
                    shaft,
                    &mut scratch.indicators,
                    self.indicator_needs,
                ) {
                    Ok(g) => {
                        out.extend(Indicator::ALL.iter().map(|&k| g.get(k)));
                        if self.config.synchronous_average {
                            let noise = noise.get(c).copied().unwrap_or_default();
                            out.extend(noise_aware(x, g.tsa_residual, noise));
                        }
                    }
                    // applicable() passed above and len >= min_samples >= 8 (build() checks).
                    Err(e) => unreachable!("gear indicators became inapplicable: {e}"),
                }
            }
        }
        Ok(())
    }

    /// PST features of one channel: Legendre coefficients of each coordinate's density.
    fn pst_into(
        &self,
        x: &[f64],
        rate: SampleRate,
        scratch: &mut ExtractScratch,
        out: &mut Vec<f64>,
    ) {
        let ExtractScratch {
            coords,
            density,
            kde,
            ..
        } = scratch;
        self.config.phase_space.embed_into(x, rate.dt(), coords);
        density.resize(self.kde.points(), 0.0);
        let terms = self.projection.terms();
        for c in coords.iter() {
            self.kde.unit_density_into(c, density, kde);
            let start = out.len();
            out.resize(start + terms, 0.0);
            self.projection.fit_into(density, &mut out[start..]);
        }
    }

    /// This extractor computing only the gear indicators that the feature names `wanted` of
    /// `channel` read (the others come out NaN): a model's extractor, which picks a few.
    pub fn computing_only(mut self, channel: &str, wanted: &[&str]) -> Self {
        let read = |name: &str| wanted.contains(&format!("{channel}.ind.{name}").as_str());
        let mut needs = Indicator::ALL
            .iter()
            .filter(|i| read(i.name()))
            .fold(IndicatorNeeds::NONE, |n, &i| n.with(i));
        // The excess is the residual less the averaged noise's share (`noise_aware`).
        if read(NOISE_AWARE_NAMES[0]) {
            needs = needs.with(Indicator::TsaResidual);
        }
        self.indicator_needs = needs;
        self
    }

    /// Names of the noise-aware indicators that follow the others when records are averaged.
    fn noise_aware_names(&self) -> &'static [&'static str] {
        if self.config.synchronous_average {
            &NOISE_AWARE_NAMES
        } else {
            &[]
        }
    }

    /// Features per channel, with or without the indicator block.
    pub fn features_per_channel(&self, indicators_applicable: bool) -> usize {
        let sets = self.config.sets;
        let mut n = 0;
        if sets.pst {
            n += self.labels.len() * self.projection.terms();
        }
        if sets.statistics {
            n += Statistic::ALL.len();
        }
        if sets.indicators && indicators_applicable {
            n += Indicator::ALL.len() + self.noise_aware_names().len();
        }
        n
    }

    /// Names of the features [`Self::extract`] returns when indicators are applicable.
    pub fn feature_names(&self, channel_names: &[&str]) -> Vec<String> {
        self.feature_names_for(channel_names, true)
    }

    /// Names of the features, with or without the indicator block (see the module docs).
    pub fn feature_names_for(
        &self,
        channel_names: &[&str],
        indicators_applicable: bool,
    ) -> Vec<String> {
        self.descriptors(channel_names, indicators_applicable)
            .into_iter()
            .map(|d| d.name)
            .collect()
    }

    /// Name, channel and set of every feature, in vector order.
    pub fn descriptors(
        &self,
        channel_names: &[&str],
        indicators_applicable: bool,
    ) -> Vec<FeatureDescriptor> {
        let sets = self.config.sets;
        let mut out = Vec::with_capacity(
            channel_names.len() * self.features_per_channel(indicators_applicable),
        );
        for &channel in channel_names {
            let mut push = |name: String, set: FeatureSet| {
                out.push(FeatureDescriptor {
                    name,
                    channel: channel.to_owned(),
                    set,
                })
            };
            if sets.pst {
                for label in &self.labels {
                    for k in 0..self.projection.terms() {
                        push(format!("{channel}.{label}.pst.c{k}"), FeatureSet::Pst);
                    }
                }
            }
            if sets.statistics {
                for s in Statistic::ALL {
                    push(
                        format!("{channel}.stat.{}", s.name()),
                        FeatureSet::Statistic,
                    );
                }
            }
            if sets.indicators && indicators_applicable {
                for name in Indicator::ALL
                    .iter()
                    .map(|i| i.name())
                    .chain(self.noise_aware_names().iter().copied())
                {
                    push(format!("{channel}.ind.{name}"), FeatureSet::Indicator);
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_config_builds_and_round_trips() {
        let config = FeatureConfig::default();
        config.build().unwrap();
        let json = serde_json::to_string(&config).unwrap();
        let back: FeatureConfig = serde_json::from_str(&json).unwrap();
        assert_eq!(back, config);
        let partial: FeatureConfig = serde_json::from_str(r#"{"legendre_degree": 5}"#).unwrap();
        assert_eq!(partial.legendre_degree, 5);
        assert_eq!(partial.pinion_teeth, 19);
        assert!(serde_json::from_str::<FeatureConfig>(r#"{"legendre_degre": 5}"#).is_err());
    }

    #[test]
    fn invalid_configs_are_rejected() {
        let bad = [
            FeatureConfig {
                legendre_degree: 64,
                ..FeatureConfig::default()
            },
            FeatureConfig {
                kde_grid_points: 5,
                ..FeatureConfig::default()
            },
            FeatureConfig {
                pinion_teeth: 0,
                ..FeatureConfig::default()
            },
            FeatureConfig {
                min_samples: 2,
                ..FeatureConfig::default()
            },
            FeatureConfig {
                sets: FeatureSets {
                    pst: false,
                    statistics: false,
                    indicators: false,
                },
                ..FeatureConfig::default()
            },
        ];
        for config in bad {
            assert!(
                matches!(config.build(), Err(FeatureError::BadConfig { .. })),
                "{config:?}"
            );
        }
    }

    #[test]
    fn extractor_is_shareable_across_threads() {
        fn assert_sync<T: Send + Sync>() {}
        assert_sync::<FeatureExtractor>();
    }

    #[test]
    fn only_enables_one_set() {
        for set in [
            FeatureSet::Pst,
            FeatureSet::Statistic,
            FeatureSet::Indicator,
        ] {
            let only = FeatureSets::only(set);
            assert!(only.contains(set));
            let others = [
                FeatureSet::Pst,
                FeatureSet::Statistic,
                FeatureSet::Indicator,
            ];
            assert_eq!(others.iter().filter(|&&s| only.contains(s)).count(), 1);
        }
    }

    #[test]
    fn set_of_name_reads_from_the_right() {
        assert_eq!(FeatureSet::of_name("a.b.acc.pst.c3"), Some(FeatureSet::Pst));
        assert_eq!(
            FeatureSet::of_name("pinion_y.stat.kurtosis"),
            Some(FeatureSet::Statistic)
        );
        assert_eq!(
            FeatureSet::of_name("pinion_y.ind.fm4"),
            Some(FeatureSet::Indicator)
        );
        assert_eq!(FeatureSet::of_name("fm4"), None);
    }
}
