//! The training configuration: what to simulate, how to cut and describe it, how to learn.
//!
//! This is the first step of the learning data flow (configuration -> scenarios -> dataset ->
//! model). It deserialises from TOML (`models/default.toml`) and JSON (the admin retrain
//! endpoint); unknown fields are rejected, so a typo is an error and not a silently ignored
//! setting. The defaults are the shipped recipe itself: `models/default.toml` is compiled in
//! and [`TrainingConfig::default`] parses it, so the file and the code cannot differ (a field
//! a text leaves out is taken from it; inside a section, from that section's own `Default`). `TrainingConfig::validate` checks the whole
//! configuration once; everything downstream trusts it.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::dataset::RunSpec;
use super::diagnosis::contract::MAX_SAMPLES_PER_CHANNEL;
use super::novelty::ScorerKind;
use super::LearnError;
use crate::dynamics::{Channel, GearboxDescription, ParamPreset, ResolvedGearbox};
use crate::features::phase_space::{PhaseSpaceMethod, Quantity};
use crate::features::{FeatureConfig, FeatureSet};

/// One class of the classifier: a name and the crack depth its runs are simulated with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClassSpec {
    /// Stable class name, e.g. `healthy` or `crack_1.3mm`.
    pub name: String,
    /// Root crack depth on one pinion tooth, mm (0: healthy). `None` (absent in TOML, `null` in
    /// JSON): a fault of unknown extent, e.g. a measured broken tooth; only recordings can
    /// have one, and a model with such a class answers depth 0 for it (the class name says
    /// what it is). Files written before this was optional always hold a number.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub crack_depth_mm: Option<f64>,
    /// The depth as a fraction of the deepest root crack the pair takes (0 to 1, exclusive of
    /// 1), instead of `crack_depth_mm`: the same recipe then fits any gearbox. Turned into
    /// `crack_depth_mm` by [`TrainingConfig::check`], so a model file holds millimetres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub crack_depth_fraction: Option<f64>,
}

impl ClassSpec {
    /// A class named after its depth: `healthy` for 0, `crack_<depth>mm` otherwise.
    pub fn with_depth(crack_depth_mm: f64) -> Self {
        let name = if crack_depth_mm == 0.0 {
            "healthy".to_owned()
        } else {
            format!("crack_{crack_depth_mm}mm")
        };
        Self {
            name,
            crack_depth_mm: Some(crack_depth_mm),
            crack_depth_fraction: None,
        }
    }

    /// Whether this is the healthy class (depth exactly 0).
    pub fn is_healthy(&self) -> bool {
        self.crack_depth_mm == Some(0.0)
    }
}

/// One sensor of the input contract: the name a request uses and the simulator channel behind it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorSpec {
    /// Channel name in requests, e.g. `pinion_y`.
    pub name: String,
    /// Simulator output that plays this sensor, e.g. `pinion_y_acceleration`.
    pub signal: Channel,
}

impl SensorSpec {
    /// The physical quantity the simulator channel measures, if it is a y-direction sensor.
    pub fn quantity(&self) -> Option<Quantity> {
        quantity_of(self.signal)
    }
}

/// The quantity a bearing-housing sensor channel of the simulator measures.
pub fn quantity_of(channel: Channel) -> Option<Quantity> {
    match channel {
        Channel::PinionY | Channel::GearY => Some(Quantity::Displacement),
        Channel::PinionYVelocity | Channel::GearYVelocity => Some(Quantity::Velocity),
        Channel::PinionYAcceleration | Channel::GearYAcceleration => Some(Quantity::Acceleration),
        _ => None,
    }
}

/// A closed interval `[low, high]`, drawn from uniformly.
pub type Range2 = [f64; 2];

/// Where each run's operating point is drawn from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OperatingRanges {
    /// Input (pinion) shaft speed, Hz.
    pub speed_hz: Range2,
    /// Load torque on the output shaft, N m.
    pub load_nm: Range2,
}

impl Default for OperatingRanges {
    fn default() -> Self {
        Self {
            speed_hz: [25.0, 35.0],
            load_nm: [40.0, 60.0],
        }
    }
}

/// How each run is made different from the others besides its operating point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VariationConfig {
    /// Draw the angle of the cracked tooth at t = 0 uniformly over one revolution.
    pub random_crack_phase: bool,
    /// Relative random perturbation of the initial static equilibrium (0: none).
    pub initial_perturbation: f64,
    /// SNRs (dB) that noisy runs draw from uniformly; empty: every run is clean.
    pub snr_db: Vec<f64>,
    /// Fraction of runs kept clean when `snr_db` is not empty.
    pub clean_fraction: f64,
    /// Fraction of runs whose windows go through the record-level step one by one, as requests
    /// of a single window do (0: every run as one record).
    pub windows_alone_fraction: f64,
    /// Relative amplitude range of a sinusoidal speed fluctuation within each run (each run
    /// draws one uniformly, with a period from `speed_drift_period_s` and a random phase);
    /// default [0, 0]: every run at constant speed, as the shipped models were trained.
    #[serde(skip_serializing_if = "is_no_drift")]
    pub speed_drift: Range2,
    /// Range of the fluctuation's period, s (default [0.5, 2]).
    #[serde(skip_serializing_if = "is_default_drift_period")]
    pub speed_drift_period_s: Range2,
    /// Range of the DAQ's anti-alias passband edge, fraction of the sample rate (each run draws
    /// one; default [0.4, 0.4], the fixed chain the shipped models were trained on).
    #[serde(skip_serializing_if = "is_default_pass_edge")]
    pub anti_alias_pass_edge: Range2,
    /// Range of the filter's transition width (stopband edge minus passband edge), fraction of
    /// the sample rate (default [0.1, 0.1]; above 0.5 - pass edge the band edge aliases).
    #[serde(skip_serializing_if = "is_default_transition")]
    pub anti_alias_transition: Range2,
    /// Range of the filter's stopband attenuation, dB (default [80, 80]; at most 8 dB: no
    /// anti-alias filter at all, a plain DAQ).
    #[serde(skip_serializing_if = "is_default_attenuation")]
    pub anti_alias_attenuation_db: Range2,
    /// Record lengths, s, that each class's runs (and the depth runs) take in turn: the n-th
    /// run the (n mod len)-th length. Empty (the default): every run is `record_s` long. A
    /// long record's synchronous average removes more noise, so its windows' noise-aware
    /// features lie where a model trained on one length has not seen them; mixing lengths
    /// trains one model for both.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub record_s_cycle: Vec<f64>,
    /// Share of the noisy runs whose sensor noise passes the run's anti-alias filter (flat to
    /// its pass edge, rolled off above), as a real sensor's and amplifier's noise does before
    /// the converter; the others' is white to the Nyquist frequency, as the shipped models were
    /// trained (default 0). A record resampled from a faster DAQ has such noise too.
    #[serde(skip_serializing_if = "is_zero")]
    pub filtered_noise_fraction: f64,
}

/// Whether a share is the default 0 (serialisation omits it, so older files read the same).
fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

/// Default ranges of the anti-alias variation: the one fixed filter.
const DEFAULT_PASS_EDGE: Range2 = [0.4, 0.4];
const DEFAULT_TRANSITION: Range2 = [0.1, 0.1];
const DEFAULT_ATTENUATION_DB: Range2 = [80.0, 80.0];

fn is_default_pass_edge(r: &Range2) -> bool {
    *r == DEFAULT_PASS_EDGE
}

fn is_default_transition(r: &Range2) -> bool {
    *r == DEFAULT_TRANSITION
}

fn is_default_attenuation(r: &Range2) -> bool {
    *r == DEFAULT_ATTENUATION_DB
}

impl VariationConfig {
    /// Whether runs vary the anti-alias filter (otherwise every run gets the default one).
    pub fn varies_anti_alias(&self) -> bool {
        !(is_default_pass_edge(&self.anti_alias_pass_edge)
            && is_default_transition(&self.anti_alias_transition)
            && is_default_attenuation(&self.anti_alias_attenuation_db))
    }
}

/// Default range of the speed fluctuation's period, s.
const DEFAULT_DRIFT_PERIOD_S: Range2 = [0.5, 2.0];

fn is_no_drift(r: &Range2) -> bool {
    *r == [0.0, 0.0]
}

fn is_default_drift_period(r: &Range2) -> bool {
    *r == DEFAULT_DRIFT_PERIOD_S
}

impl Default for VariationConfig {
    fn default() -> Self {
        Self {
            random_crack_phase: true,
            initial_perturbation: 0.05,
            snr_db: vec![30.0, 20.0, 15.0, 10.0, 5.0],
            clean_fraction: 0.3,
            windows_alone_fraction: 0.0,
            speed_drift: [0.0, 0.0],
            speed_drift_period_s: DEFAULT_DRIFT_PERIOD_S,
            anti_alias_pass_edge: DEFAULT_PASS_EDGE,
            anti_alias_transition: DEFAULT_TRANSITION,
            anti_alias_attenuation_db: DEFAULT_ATTENUATION_DB,
            record_s_cycle: Vec::new(),
            filtered_noise_fraction: 0.0,
        }
    }
}

/// The SVMs and their hyperparameter search.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SvmConfig {
    /// Folds of the group (by-run) cross-validation.
    pub folds: usize,
    /// Grid of the penalty C.
    pub c_grid: Vec<f64>,
    /// Grid of the RBF width as a multiple of 1 / (number of features): gamma = scale / d.
    /// Standardised features put squared distances near 2 d, so a scale transfers between
    /// feature subsets of different sizes.
    pub gamma_scale_grid: Vec<f64>,
    /// Windows per run used to fit the SVMs (the kernel matrix grows with n squared).
    pub windows_per_run: usize,
    /// Stopping tolerance of the SMO solver.
    pub tolerance: f64,
}

impl Default for SvmConfig {
    fn default() -> Self {
        Self {
            folds: 10,
            c_grid: vec![1.0, 10.0, 100.0],
            gamma_scale_grid: vec![0.3, 1.0, 3.0],
            windows_per_run: 4,
            tolerance: 1e-3,
        }
    }
}

/// Greedy forward feature selection.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SelectionConfig {
    /// Run the selection (off: keep every feature).
    pub enabled: bool,
    /// Folds of the group cross-validation that scores each candidate.
    pub folds: usize,
    /// Largest number of features selected.
    pub max_features: usize,
    /// Only the best this many features by Fisher score are candidates (0: all).
    pub candidates: usize,
    /// Stop after this many steps without a gain of at least `min_gain`.
    pub patience: usize,
    /// Smallest gain in cross-validated accuracy that counts as an improvement.
    pub min_gain: f64,
    /// Features kept instead of selected, by the names the training report gives them
    /// (`gear_y.ind.tsa_excess`); empty: forward selection picks them. Read only with `enabled`
    /// (off keeps every candidate). The C x gamma grid still runs again on them. For a recipe whose features were settled on more runs than one
    /// selection sees (one step's gain of 0.2 % in cross-validation is 2 or 3 of its windows).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub features: Vec<String>,
}

impl Default for SelectionConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            folds: 5,
            max_features: 12,
            candidates: 30,
            patience: 2,
            min_gain: 0.002,
            features: Vec::new(),
        }
    }
}

/// The crack-depth estimate: an epsilon-SVR on the cracked windows.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DepthConfig {
    /// Fit the depth regressor (off: the depth is the probability-weighted class depth).
    pub enabled: bool,
    /// Extra runs at depths drawn uniformly from `depth_range_mm`, besides the cracked
    /// classes' runs, so that the regressor sees depths between the classes.
    pub extra_runs: usize,
    /// Range of the extra runs' depths, mm.
    pub depth_range_mm: Range2,
    /// Grid of the SVR penalty C (searched with the classifier's gamma-scale grid by group
    /// cross-validation of the mean absolute error).
    pub c_grid: Vec<f64>,
    /// Width of the SVR's insensitive tube, mm.
    pub epsilon_mm: f64,
}

impl Default for DepthConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            extra_runs: 40,
            depth_range_mm: [0.5, 3.5],
            c_grid: vec![1.0, 10.0, 100.0],
            epsilon_mm: 0.05,
        }
    }
}

/// Learning from healthy windows alone (issue 16): a healthy-only model scores how far a
/// window lies from the healthy ones ([`crate::learn::novelty`]) and alarms above a threshold set
/// for a target false-alarm rate, instead of classifying cracks. With it, only the healthy
/// class's training runs (or recordings) are fitted on; the other classes' runs and the held-out
/// healthy ones only measure the model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HealthyOnlyConfig {
    /// Target share of healthy windows above the threshold, in (0, 0.5]: the threshold is this
    /// quantile of out-of-fold healthy scores. A record (its median window score) alarms less
    /// often; the model reports both rates reached on held-out healthy data.
    pub false_alarm_rate: f64,
    /// The scorer.
    pub scorer: ScorerKind,
    /// Features used, by their name after the channel (`stat.rms`, `pst.c3`, ...), taken from
    /// every channel; empty: every feature the `features` sets produce. The default, RMS,
    /// kurtosis, crest factor and peak-to-peak, separated broken teeth of unseen loads best on
    /// the SpectraQuest recordings (`docs/evaluation.md`).
    pub features: Vec<String>,
    /// Share of training windows the one-class SVM may leave outside, (0, 1].
    pub nu: f64,
    /// Folds by run or recording group for the out-of-fold scores that set the threshold.
    pub folds: usize,
}

impl Default for HealthyOnlyConfig {
    fn default() -> Self {
        Self {
            false_alarm_rate: 0.01,
            scorer: ScorerKind::Mahalanobis,
            features: [
                "stat.rms",
                "stat.kurtosis",
                "stat.crest_factor",
                "stat.peak_to_peak",
            ]
            .map(String::from)
            .to_vec(),
            nu: 0.02,
            folds: 5,
        }
    }
}

impl HealthyOnlyConfig {
    /// The checks of a healthy-only section.
    fn check(&self) -> Result<(), LearnError> {
        let bad = |field: &str, why: String| {
            Err(LearnError::Config(format!("`healthy_only.{field}`: {why}")))
        };
        if !(self.false_alarm_rate > 0.0 && self.false_alarm_rate <= 0.5) {
            return bad(
                "false_alarm_rate",
                format!("{} is outside (0, 0.5]", self.false_alarm_rate),
            );
        }
        if !(self.nu > 0.0 && self.nu <= 1.0) {
            return bad("nu", format!("{} is outside (0, 1]", self.nu));
        }
        if !(2..=20).contains(&self.folds) {
            return bad("folds", format!("{} is outside [2, 20]", self.folds));
        }
        for (i, f) in self.features.iter().enumerate() {
            if f.trim().is_empty() || self.features[..i].contains(f) {
                return bad("features", format!("`{f}` is empty or repeated"));
            }
        }
        Ok(())
    }
}

/// Everything one training run needs; every field has a default: the shipped recipe,
/// `models/default.toml` (see [`TrainingConfig::default`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainingConfig {
    /// Model name (the version is made at training time).
    #[serde(default = "shipped::name")]
    pub name: String,
    /// Seed of everything random: the same seed gives the same dataset bit for bit.
    #[serde(default = "shipped::seed")]
    pub seed: u64,
    /// The classes, healthy (depth 0) first by convention; exactly one has depth 0.
    #[serde(default = "shipped::classes")]
    pub classes: Vec<ClassSpec>,
    /// Simulated runs per class.
    #[serde(default = "shipped::runs_per_class")]
    pub runs_per_class: usize,
    /// Fraction of each class's runs held out from training for the quality gate.
    #[serde(default = "shipped::held_out_fraction")]
    pub held_out_fraction: f64,
    /// Operating ranges.
    #[serde(default = "shipped::operating")]
    pub operating: OperatingRanges,
    /// Run-to-run variation.
    #[serde(default = "shipped::variation")]
    pub variation: VariationConfig,
    /// Recorded length of each run, s (cut into windows).
    #[serde(default = "shipped::record_s")]
    pub record_s: f64,
    /// Start-up transient simulated and discarded before each record, s.
    #[serde(default = "shipped::transient_s")]
    pub transient_s: f64,
    /// Window length, s (the paper: 0.05).
    #[serde(default = "shipped::window_s")]
    pub window_s: f64,
    /// Output sample rate, Hz.
    #[serde(default = "shipped::sample_rate_hz")]
    pub sample_rate_hz: f64,
    /// Lowest internal rate of the integrator, Hz (see `SimulationConfig::min_internal_rate_hz`).
    #[serde(default = "shipped::min_internal_rate_hz")]
    pub min_internal_rate_hz: f64,
    /// Physical parameter set of Table 1's gearbox; ignored when `gearbox` is given (its
    /// description holds the damping).
    #[serde(default = "shipped::params")]
    pub params: ParamPreset,
    /// The plant's gearbox (`None`, the default: the paper's 19/48 pair with `params`). Its
    /// pinion's tooth count becomes `features.pinion_teeth`, its pair bounds the class depths,
    /// and every run is simulated with its pair, material and 6-DOF parameters.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gearbox: Option<GearboxDescription>,
    /// The sensors, i.e. the request channels of the input contract.
    #[serde(default = "shipped::sensors")]
    pub sensors: Vec<SensorSpec>,
    /// Feature extraction.
    #[serde(default = "shipped::features")]
    pub features: FeatureConfig,
    /// SVMs and hyperparameter grid.
    #[serde(default = "shipped::svm")]
    pub svm: SvmConfig,
    /// Forward feature selection.
    #[serde(default = "shipped::selection")]
    pub selection: SelectionConfig,
    /// Crack-depth regressor.
    #[serde(default = "shipped::depth")]
    pub depth: DepthConfig,
    /// Class pairs whose binary confusion matrices the reports show.
    #[serde(default = "shipped::report_pairs")]
    pub report_pairs: Vec<[String; 2]>,
    /// Learn from labelled recordings instead of simulating (`None`, the default: simulate).
    /// With a source, the classes come from the manifest's labels and the simulation fields
    /// (`classes`, `runs_per_class`, `operating`, `variation`, `record_s`, `transient_s`,
    /// `window_s`, `sample_rate_hz`, `min_internal_rate_hz`, `params`, `sensors`,
    /// `report_pairs`) are ignored; see [`RecordingsSource`] and `docs/learning.md`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recordings: Option<RecordingsSource>,
    /// Learn from healthy windows alone (`None`, the default: classify the classes).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub healthy_only: Option<HealthyOnlyConfig>,
}

/// The shipped recipe, the text of `models/default.toml`: the one source of the defaults.
pub const DEFAULT_RECIPE_TOML: &str = include_str!("../../models/default.toml");

impl Default for TrainingConfig {
    /// The shipped recipe, `models/default.toml` (parsed once): what `train` without a
    /// configuration, every omitted field and a retrain of a new model name start from.
    fn default() -> Self {
        static SHIPPED: std::sync::OnceLock<TrainingConfig> = std::sync::OnceLock::new();
        SHIPPED
            .get_or_init(|| {
                TrainingConfig::from_toml(DEFAULT_RECIPE_TOML)
                    .expect("models/default.toml is a valid training configuration")
            })
            .clone()
    }
}

/// The shipped recordings recipe, the text of `models/spectraquest.toml`.
pub const RECORDINGS_RECIPE_TOML: &str = include_str!("../../models/spectraquest.toml");

impl TrainingConfig {
    /// The recipe a first model trained from recordings starts from: the learning settings of
    /// the shipped recordings model (`models/spectraquest.toml`) with default recording
    /// settings (its channels and held-out groups belong to its own data) and no manifest yet.
    pub fn recordings_default() -> Self {
        let mut config = TrainingConfig::from_toml(RECORDINGS_RECIPE_TOML)
            .expect("models/spectraquest.toml is a valid training configuration");
        let shipped = config.recordings.take().unwrap_or_default();
        config.name = TrainingConfig::default().name;
        config.recordings = Some(RecordingsSource {
            manifest: PathBuf::new(),
            window_samples: shipped.window_samples,
            healthy_label: shipped.healthy_label,
            ..RecordingsSource::default()
        });
        config
    }
}

/// Defines, for each listed field, a function giving that field of the shipped recipe: the
/// per-field serde defaults. They are called only for a field a text leaves out, so parsing
/// `models/default.toml` itself (which writes every one of them out) never recurses.
macro_rules! shipped_fields {
    ($($field:ident: $ty:ty),* $(,)?) => {
        /// The fields of the shipped recipe, one function each (serde defaults).
        mod shipped {
            use super::*;
            $(
                pub(super) fn $field() -> $ty {
                    TrainingConfig::default().$field
                }
            )*
        }
    };
}

shipped_fields!(
    name: String,
    seed: u64,
    classes: Vec<ClassSpec>,
    runs_per_class: usize,
    held_out_fraction: f64,
    operating: OperatingRanges,
    variation: VariationConfig,
    record_s: f64,
    transient_s: f64,
    window_s: f64,
    sample_rate_hz: f64,
    min_internal_rate_hz: f64,
    params: ParamPreset,
    sensors: Vec<SensorSpec>,
    features: FeatureConfig,
    svm: SvmConfig,
    selection: SelectionConfig,
    depth: DepthConfig,
    report_pairs: Vec<[String; 2]>
);

/// Whether a recipe that states `record_s` (and no `variation.record_s_cycle`) means that
/// length for every run: the shipped recipe's cycle of 1 s and 4 s records belongs with its own
/// 1 s `record_s`, so a recipe that asks for another length must not inherit it.
fn sets_own_record_length(sets_record_s: bool, sets_cycle: bool) -> bool {
    sets_record_s && !sets_cycle
}

/// Upper bound on simulated runs in one training, so a request cannot ask for days of work.
pub const MAX_TOTAL_RUNS: usize = 20_000;

/// Upper bound on the integration steps of one training's simulations (runs x simulated
/// seconds x internal rate): about 2.5 hours on one thread of this project's 2-core machine at
/// the ~4.5 us per step the default recipe measures (37 million steps in about 170 s), so that a
/// recipe that would run for days is refused up front instead of holding the one job slot.
pub const MAX_SIMULATION_STEPS: f64 = 2e9;

/// Upper bound on windows fitted by one SVM problem (the kernel matrix is n x n doubles).
pub const MAX_SVM_WINDOWS: usize = 8_000;

/// A [`TrainingConfig`] whose every value passed [`TrainingConfig::check`]: what training
/// takes, so nobody validates twice and nothing trains on an unchecked recipe.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(transparent)]
pub struct CheckedConfig(TrainingConfig);

impl std::ops::Deref for CheckedConfig {
    type Target = TrainingConfig;

    fn deref(&self) -> &TrainingConfig {
        &self.0
    }
}

impl CheckedConfig {
    /// The configuration, to change it (and check it again).
    pub fn into_inner(self) -> TrainingConfig {
        self.0
    }
}

impl TrainingConfig {
    /// Parses a TOML configuration (every field defaulted, unknown fields rejected).
    pub fn from_toml(text: &str) -> Result<Self, LearnError> {
        let table: toml::Table =
            toml::from_str(text).map_err(|e| LearnError::Config(e.to_string()))?;
        let own_length = sets_own_record_length(
            table.contains_key("record_s"),
            table
                .get("variation")
                .and_then(|v| v.get("record_s_cycle"))
                .is_some(),
        );
        // Parsed again from the text, not the table, so errors keep their line and column.
        let mut config: Self =
            toml::from_str(text).map_err(|e| LearnError::Config(e.to_string()))?;
        if own_length {
            config.variation.record_s_cycle.clear();
        }
        Ok(config)
    }

    /// [`Self::from_toml`]'s rule for a JSON recipe (the admin retrain body laid over its base
    /// recipe): `body` is the client's own object, `config` the merged result.
    pub fn keep_own_record_length(&mut self, body: &serde_json::Map<String, serde_json::Value>) {
        let own_length = sets_own_record_length(
            body.get("record_s").is_some_and(|v| !v.is_null()),
            body.get("variation")
                .and_then(|v| v.get("record_s_cycle"))
                .is_some(),
        );
        if own_length {
            self.variation.record_s_cycle.clear();
        }
    }

    /// Index of the healthy class (the one with depth 0).
    pub fn healthy_class(&self) -> usize {
        self.classes
            .iter()
            .position(ClassSpec::is_healthy)
            .unwrap_or(0)
    }

    /// Windows in one run's record (of `record_s`; see [`Self::windows_of`]).
    pub fn windows_per_record(&self) -> usize {
        self.windows_in(self.record_s)
    }

    /// Windows in `run`'s record (its own length when the configuration mixes lengths).
    pub fn windows_of(&self, run: &RunSpec) -> usize {
        self.windows_in(run.record_s.unwrap_or(self.record_s))
    }

    fn windows_in(&self, record_s: f64) -> usize {
        (record_s / self.window_s + 1e-9).floor() as usize
    }

    /// Mean simulated record length over the runs, s: whole windows of `record_s`, or the
    /// mean of the cycle's lengths in whole windows.
    fn mean_record_s(&self) -> f64 {
        let cycle = &self.variation.record_s_cycle;
        let lengths = if cycle.is_empty() {
            std::slice::from_ref(&self.record_s)
        } else {
            cycle.as_slice()
        };
        let windows: usize = lengths.iter().map(|&s| self.windows_in(s)).sum();
        windows as f64 * self.window_s / lengths.len() as f64
    }

    /// Samples in one window.
    pub fn window_samples(&self) -> usize {
        (self.window_s * self.sample_rate_hz).round() as usize
    }

    /// Number of runs held out per class.
    pub fn held_out_runs_per_class(&self) -> usize {
        ((self.runs_per_class as f64 * self.held_out_fraction).round() as usize)
            .min(self.runs_per_class.saturating_sub(2))
    }

    /// Checks every value once (the checks below, in this order, the first failure reported
    /// with a message naming the field) and returns the configuration as [`CheckedConfig`],
    /// the only form training takes.
    pub fn check(mut self) -> Result<CheckedConfig, LearnError> {
        self.normalise_healthy_only()?;
        if self.recordings.is_none() {
            self.normalise_gearbox()?;
        }
        self.validate()?;
        Ok(CheckedConfig(self))
    }

    /// The gearbox the runs are simulated with: the description, resolved, or Table 1's pair
    /// with `params`.
    pub fn resolved_gearbox(&self) -> Result<ResolvedGearbox, LearnError> {
        match &self.gearbox {
            Some(description) => description
                .resolve()
                .map_err(|e| LearnError::Config(format!("`gearbox`: {e}"))),
            None => {
                let mut table1 = GearboxDescription::default()
                    .resolve()
                    .map_err(|e| LearnError::Config(format!("`gearbox`: {e}")))?;
                table1.params = self.params.params();
                Ok(table1)
            }
        }
    }

    /// A healthy-only recipe that names its features extracts exactly the sets they come from
    /// (the default names four statistics: no phase-space densities are computed for them).
    fn normalise_healthy_only(&mut self) -> Result<(), LearnError> {
        let Some(h) = &self.healthy_only else {
            return Ok(());
        };
        if h.features.is_empty() {
            return Ok(());
        }
        let mut sets = crate::features::FeatureSets {
            pst: false,
            statistics: false,
            indicators: false,
        };
        for f in &h.features {
            match FeatureSet::of_name(&format!("channel.{f}")) {
                Some(FeatureSet::Pst) => sets.pst = true,
                Some(FeatureSet::Statistic) => sets.statistics = true,
                Some(FeatureSet::Indicator) => sets.indicators = true,
                None => {
                    return Err(LearnError::Config(format!(
                        "`healthy_only.features`: `{f}` is not `pst.<name>`, `stat.<name>` or \
                         `ind.<name>`"
                    )))
                }
            }
        }
        self.features.sets = sets;
        Ok(())
    }

    /// What follows from the gearbox: the feature recipe's tooth count, and class depths given
    /// as a fraction of the pair's deepest crack turned into millimetres.
    fn normalise_gearbox(&mut self) -> Result<(), LearnError> {
        let gearbox = self.resolved_gearbox()?;
        if self.gearbox.is_some() {
            self.features.pinion_teeth = gearbox.mesh_order;
        }
        for c in &mut self.classes {
            let Some(fraction) = c.crack_depth_fraction else {
                continue;
            };
            if c.crack_depth_mm.is_some() {
                return Err(LearnError::Config(format!(
                    "`classes`: class `{}` gives both crack_depth_mm and crack_depth_fraction; \
                     give one",
                    c.name
                )));
            }
            if !(0.0..1.0).contains(&fraction) {
                return Err(LearnError::Config(format!(
                    "`classes`: class `{}`: crack_depth_fraction {fraction} is outside [0, 1)",
                    c.name
                )));
            }
            c.crack_depth_mm = Some(fraction * gearbox.max_crack_depth_mm);
            c.crack_depth_fraction = None;
        }
        Ok(())
    }

    /// The checks of [`TrainingConfig::check`].
    pub(crate) fn validate(&self) -> Result<(), LearnError> {
        if self.name.trim().is_empty() || self.name.len() > 100 {
            return Err(LearnError::Config(
                "`name`: must be 1 to 100 characters".to_owned(),
            ));
        }
        if let Some(h) = &self.healthy_only {
            h.check()?;
        }
        if let Some(source) = &self.recordings {
            return self.validate_recorded(source);
        }
        let gearbox = self.resolved_gearbox()?;
        if gearbox.mesh_order != self.features.pinion_teeth {
            return Err(LearnError::Config(format!(
                "`features.pinion_teeth`: {} differs from the gearbox's pinion ({} teeth)",
                self.features.pinion_teeth, gearbox.mesh_order
            )));
        }
        let max_depth_mm = gearbox.max_crack_depth_mm;
        self.check_classes(max_depth_mm)?;
        self.check_runs()?;
        self.check_variation()?;
        self.check_sampling()?;
        self.check_sensors()?;
        self.check_cost()?;
        let train_runs = self.runs_per_class - self.held_out_runs_per_class();
        if self.healthy_only.is_some() {
            // No SVM grid, selection or depth fit: the scorer's own folds follow the runs.
            self.features
                .build()
                .map_err(|e| LearnError::Config(format!("`features`: {e}")))?;
        } else {
            self.check_fitting(train_runs)?;
            self.check_svm_size(train_runs)?;
        }
        self.check_depth(max_depth_mm)?;
        self.check_report_pairs()
    }

    /// Simulated classes: named once each, distinct depths below the deepest crack, one healthy.
    fn check_classes(&self, max_depth_mm: f64) -> Result<(), LearnError> {
        let bad = |field: &str, why: String| Err(LearnError::Config(format!("`{field}`: {why}")));
        let needed = if self.healthy_only.is_some() { 1 } else { 2 };
        if self.classes.len() < needed {
            return bad(
                "classes",
                "at least two classes are needed (one for a healthy-only model)".into(),
            );
        }
        for (i, c) in self.classes.iter().enumerate() {
            if c.name.trim().is_empty() || c.name.len() > 64 {
                return bad(
                    "classes",
                    format!("class {i}: name must be 1 to 64 characters"),
                );
            }
            if self.classes[..i].iter().any(|o| o.name == c.name) {
                return bad("classes", format!("class name `{}` is used twice", c.name));
            }
            if c.crack_depth_fraction.is_some() {
                return bad(
                    "classes",
                    format!(
                        "class `{}`: crack_depth_fraction is read by check()",
                        c.name
                    ),
                );
            }
            let Some(depth_mm) = c.crack_depth_mm else {
                return bad(
                    "classes",
                    format!("class `{}`: a simulated class needs crack_depth_mm", c.name),
                );
            };
            if !(depth_mm.is_finite() && depth_mm >= 0.0 && depth_mm < max_depth_mm) {
                return bad(
                    "classes",
                    format!(
                        "class `{}`: crack depth {depth_mm} mm is outside [0, {max_depth_mm:.3}) mm",
                        c.name
                    ),
                );
            }
            if self.classes[..i]
                .iter()
                .any(|o| o.crack_depth_mm == c.crack_depth_mm)
            {
                return bad(
                    "classes",
                    format!("two classes share the depth {depth_mm} mm"),
                );
            }
        }
        let healthy = self.classes.iter().filter(|c| c.is_healthy()).count();
        if healthy != 1 {
            return bad(
                "classes",
                format!("exactly one class must be healthy (depth 0), found {healthy}"),
            );
        }
        Ok(())
    }

    /// Runs per class, the held-out share, and the total number of runs.
    fn check_runs(&self) -> Result<(), LearnError> {
        let bad = |field: &str, why: String| Err(LearnError::Config(format!("`{field}`: {why}")));
        if self.runs_per_class < 4 {
            return bad(
                "runs_per_class",
                format!("{}: at least 4 runs per class", self.runs_per_class),
            );
        }
        if !(0.0..0.9).contains(&self.held_out_fraction) || self.held_out_fraction.is_nan() {
            return bad(
                "held_out_fraction",
                format!("{} is outside [0, 0.9)", self.held_out_fraction),
            );
        }
        if self.held_out_fraction > 0.0 && self.held_out_runs_per_class() == 0 {
            return bad(
                "held_out_fraction",
                format!(
                    "{} of {} runs holds out no run; raise it or runs_per_class",
                    self.held_out_fraction, self.runs_per_class
                ),
            );
        }
        let total_runs = self.runs_per_class * self.classes.len() + self.depth.extra_runs;
        if total_runs > MAX_TOTAL_RUNS {
            return bad(
                "runs_per_class",
                format!("{total_runs} runs in all, at most {MAX_TOTAL_RUNS}"),
            );
        }
        Ok(())
    }

    /// Integration steps of the simulated runs (estimated from the recipe), within
    /// [`MAX_SIMULATION_STEPS`].
    pub fn simulation_steps(&self) -> f64 {
        let runs = (self.runs_per_class * self.classes.len()
            + if self.depth.enabled {
                self.depth.extra_runs
            } else {
                0
            }) as f64;
        let simulated_s = self.mean_record_s() + self.transient_s;
        runs * simulated_s * self.min_internal_rate_hz.max(self.sample_rate_hz)
    }

    /// The whole simulation's cost, after the sampling values it depends on were checked.
    fn check_cost(&self) -> Result<(), LearnError> {
        let steps = self.simulation_steps();
        if steps > MAX_SIMULATION_STEPS {
            return Err(LearnError::Config(format!(
                "`runs_per_class`: the runs would take about {steps:.2e} integration steps \
                 (runs x (record_s + transient_s) x min_internal_rate_hz), at most \
                 {MAX_SIMULATION_STEPS:.0e} (about 2.5 h on one thread); use fewer or shorter \
                 runs or a lower min_internal_rate_hz"
            )));
        }
        Ok(())
    }

    /// Operating ranges and the per-run variation.
    fn check_variation(&self) -> Result<(), LearnError> {
        let bad = |field: &str, why: String| Err(LearnError::Config(format!("`{field}`: {why}")));
        check_operating_ranges("operating.", &self.operating)?;
        let v = &self.variation;
        check_range("variation.speed_drift", v.speed_drift, 0.0, 0.2, "")?;
        check_range(
            "variation.speed_drift_period_s",
            v.speed_drift_period_s,
            0.05,
            100.0,
            "s",
        )?;
        check_anti_alias_ranges(
            "variation.anti_alias_",
            v.anti_alias_pass_edge,
            v.anti_alias_transition,
            v.anti_alias_attenuation_db,
        )?;
        if !(0.0..=1.0).contains(&v.initial_perturbation) {
            return bad(
                "variation.initial_perturbation",
                format!("{} is outside [0, 1]", v.initial_perturbation),
            );
        }
        if let Some(s) = v.snr_db.iter().find(|s| !(-20.0..=200.0).contains(*s)) {
            return bad(
                "variation.snr_db",
                format!("{s} dB is outside [-20, 200] dB"),
            );
        }
        if !(0.0..=1.0).contains(&v.windows_alone_fraction) {
            return bad(
                "variation.windows_alone_fraction",
                format!("{} is outside [0, 1]", v.windows_alone_fraction),
            );
        }
        if !(0.0..=1.0).contains(&v.clean_fraction) {
            return bad(
                "variation.clean_fraction",
                format!("{} is outside [0, 1]", v.clean_fraction),
            );
        }
        if !(0.0..=1.0).contains(&v.filtered_noise_fraction) {
            return bad(
                "variation.filtered_noise_fraction",
                format!("{} is outside [0, 1]", v.filtered_noise_fraction),
            );
        }
        Ok(())
    }

    /// Sample rate (resolving the mesh frequency), window, record, transient, internal rate.
    fn check_sampling(&self) -> Result<(), LearnError> {
        let bad = |field: &str, why: String| Err(LearnError::Config(format!("`{field}`: {why}")));
        if !(self.sample_rate_hz.is_finite()
            && (1_000.0..=200_000.0).contains(&self.sample_rate_hz))
        {
            return bad(
                "sample_rate_hz",
                format!("{} is outside [1000, 200000] Hz", self.sample_rate_hz),
            );
        }
        let mesh_hz = f64::from(self.features.pinion_teeth)
            * self.operating.speed_hz[1]
            * (1.0 + self.variation.speed_drift[1]);
        if self.sample_rate_hz < 2.5 * mesh_hz {
            return bad(
                "sample_rate_hz",
                format!(
                    "{} Hz does not resolve the mesh frequency at the top speed ({mesh_hz} Hz)",
                    self.sample_rate_hz
                ),
            );
        }
        if !(self.window_s.is_finite() && self.window_s > 0.0 && self.window_s <= 10.0) {
            return bad(
                "window_s",
                format!("{} s is outside (0, 10] s", self.window_s),
            );
        }
        if self.window_samples() < self.features.min_samples {
            return bad(
                "window_s",
                format!(
                    "{} s holds {} samples, the features need at least {}",
                    self.window_s,
                    self.window_samples(),
                    self.features.min_samples
                ),
            );
        }
        if !(self.record_s.is_finite() && self.record_s <= 60.0) || self.record_s < self.window_s {
            return bad(
                "record_s",
                format!(
                    "{} s must be at least one window ({} s) and at most 60 s",
                    self.record_s, self.window_s
                ),
            );
        }
        if let Some(&bad_s) = self
            .variation
            .record_s_cycle
            .iter()
            .find(|&&s| !(s.is_finite() && s <= 60.0 && s >= self.window_s))
        {
            return bad(
                "variation.record_s_cycle",
                format!(
                    "{bad_s} s must be at least one window ({} s) and at most 60 s",
                    self.window_s
                ),
            );
        }
        let cycle = &self.variation.record_s_cycle;
        if !cycle.is_empty() && !cycle.iter().any(|&s| (s - self.record_s).abs() < 1e-9) {
            return bad(
                "variation.record_s_cycle",
                format!(
                    "{cycle:?} s does not include record_s = {} s: the cycle lists every run's \
                     length, the recipe's own among them (an empty cycle: every run record_s long)",
                    self.record_s
                ),
            );
        }
        if !(self.transient_s.is_finite() && (0.0..=10.0).contains(&self.transient_s)) {
            return bad(
                "transient_s",
                format!("{} s is outside [0, 10] s", self.transient_s),
            );
        }
        if !(self.min_internal_rate_hz.is_finite()
            && self.min_internal_rate_hz >= 2.0 * self.sample_rate_hz
            && self.min_internal_rate_hz <= 2e6)
        {
            return bad(
                "min_internal_rate_hz",
                format!(
                    "{} Hz must be at least twice the sample rate and at most 2 MHz",
                    self.min_internal_rate_hz
                ),
            );
        }
        Ok(())
    }

    /// Sensors: 1 to 8, distinct names, bearing-housing y signals of the phase-space quantity.
    fn check_sensors(&self) -> Result<(), LearnError> {
        let bad = |field: &str, why: String| Err(LearnError::Config(format!("`{field}`: {why}")));
        if self.sensors.is_empty() || self.sensors.len() > 8 {
            return bad("sensors", "1 to 8 sensors are needed".into());
        }
        let measured = match self.features.phase_space {
            PhaseSpaceMethod::Kinematic { measured, .. } => measured,
            PhaseSpaceMethod::Delay { measured, .. } => measured,
        };
        for (i, s) in self.sensors.iter().enumerate() {
            if s.name.trim().is_empty()
                || s.name.len() > 64
                || self.sensors[..i].iter().any(|o| o.name == s.name)
            {
                return bad(
                    "sensors",
                    format!("sensor name `{}` is empty, too long or repeated", s.name),
                );
            }
            match s.quantity() {
                None => {
                    return bad(
                        "sensors",
                        format!(
                            "`{}` is not a bearing-housing y signal (use pinion_y/gear_y \
                             displacement, velocity or acceleration)",
                            s.signal.name()
                        ),
                    )
                }
                Some(q) if q != measured => {
                    return bad(
                        "sensors",
                        format!(
                            "sensor `{}` measures {:?} but features.phase_space expects {:?}",
                            s.name, q, measured
                        ),
                    )
                }
                Some(_) => {}
            }
        }
        Ok(())
    }

    /// The largest SVM problem stays tractable (its kernel matrix grows with n squared).
    fn check_svm_size(&self, train_runs: usize) -> Result<(), LearnError> {
        let bad = |field: &str, why: String| Err(LearnError::Config(format!("`{field}`: {why}")));
        let svm = &self.svm;
        let fit_windows = svm.windows_per_run.min(self.windows_per_record())
            * (train_runs * self.classes.len() + self.depth.extra_runs);
        if fit_windows > MAX_SVM_WINDOWS {
            return bad(
                "svm.windows_per_run",
                format!(
                    "{fit_windows} windows per SVM problem, at most {MAX_SVM_WINDOWS} \
                     (the kernel matrix grows with n squared)"
                ),
            );
        }
        Ok(())
    }

    /// The depth range and enough cracked depths for the regressor.
    fn check_depth(&self, max_depth_mm: f64) -> Result<(), LearnError> {
        let bad = |field: &str, why: String| Err(LearnError::Config(format!("`{field}`: {why}")));
        let d = &self.depth;
        if d.enabled {
            check_range(
                "depth.depth_range_mm",
                d.depth_range_mm,
                1e-3,
                max_depth_mm - 1e-3,
                "mm",
            )?;
            let cracked = self
                .classes
                .iter()
                .filter(|c| c.crack_depth_mm > Some(0.0))
                .count();
            if cracked + usize::from(d.extra_runs > 0) < 2 {
                return bad(
                    "depth",
                    "the depth regressor needs two cracked classes or extra runs".into(),
                );
            }
        }
        Ok(())
    }

    /// Report pairs name two different known classes.
    fn check_report_pairs(&self) -> Result<(), LearnError> {
        let bad = |field: &str, why: String| Err(LearnError::Config(format!("`{field}`: {why}")));
        for pair in &self.report_pairs {
            for name in pair {
                if !self.classes.iter().any(|c| &c.name == name) {
                    return Err(LearnError::UnknownClass(name.clone()));
                }
            }
            if pair[0] == pair[1] {
                return bad("report_pairs", format!("pair of `{}` with itself", pair[0]));
            }
        }
        Ok(())
    }

    /// The checks of the learning settings (features, SVM grid, selection, depth grid) that do
    /// not depend on where the data comes from; `train_runs` is the number of training runs
    /// (or recording groups) per class that the folds are dealt from.
    pub(crate) fn check_fitting(&self, train_runs: usize) -> Result<(), LearnError> {
        self.features
            .build()
            .map_err(|e| LearnError::Config(format!("`features`: {e}")))?;
        self.check_svm(train_runs)?;
        self.check_selection(train_runs)?;
        self.check_depth_fit()
    }

    /// The classifier's folds, grids, windows per run and tolerance.
    fn check_svm(&self, train_runs: usize) -> Result<(), LearnError> {
        let bad = |field: &str, why: String| Err(LearnError::Config(format!("`{field}`: {why}")));
        let svm = &self.svm;
        if !(2..=50).contains(&svm.folds) {
            return bad("svm.folds", format!("{} is outside 2..=50", svm.folds));
        }
        if svm.folds > train_runs {
            return bad(
                "svm.folds",
                format!(
                    "{} folds need at least as many training runs (or recording groups) per \
                     class ({train_runs})",
                    svm.folds
                ),
            );
        }
        for (field, grid) in [
            ("svm.c_grid", &svm.c_grid),
            ("svm.gamma_scale_grid", &svm.gamma_scale_grid),
        ] {
            if grid.is_empty() || grid.len() > 20 {
                return bad(field, "1 to 20 values are needed".into());
            }
            if let Some(g) = grid
                .iter()
                .find(|g| !(g.is_finite() && **g > 0.0 && **g <= 1e6))
            {
                return bad(field, format!("{g} is not in (0, 1e6]"));
            }
        }
        if svm.windows_per_run == 0 {
            return bad("svm.windows_per_run", "must be at least 1".into());
        }
        if !(svm.tolerance.is_finite() && svm.tolerance > 0.0 && svm.tolerance <= 0.1) {
            return bad(
                "svm.tolerance",
                format!("{} is outside (0, 0.1]", svm.tolerance),
            );
        }
        Ok(())
    }

    /// Forward selection's folds, size and gain (when it is on).
    fn check_selection(&self, train_runs: usize) -> Result<(), LearnError> {
        let bad = |field: &str, why: String| Err(LearnError::Config(format!("`{field}`: {why}")));
        let sel = &self.selection;
        if sel.enabled {
            if !(2..=50).contains(&sel.folds) || sel.folds > train_runs {
                return bad(
                    "selection.folds",
                    format!(
                        "{} must be in 2..=50 and at most the training runs per class ({train_runs})",
                        sel.folds
                    ),
                );
            }
            if sel.max_features == 0 {
                return bad("selection.max_features", "must be at least 1".into());
            }
            if !(sel.min_gain.is_finite() && (0.0..1.0).contains(&sel.min_gain)) {
                return bad(
                    "selection.min_gain",
                    format!("{} is outside [0, 1)", sel.min_gain),
                );
            }
            for (i, f) in sel.features.iter().enumerate() {
                if f.trim().is_empty() || sel.features[..i].contains(f) {
                    return bad("selection.features", format!("`{f}` is empty or repeated"));
                }
            }
        }
        Ok(())
    }

    /// The depth regressor's grid and epsilon (when it is on).
    fn check_depth_fit(&self) -> Result<(), LearnError> {
        let bad = |field: &str, why: String| Err(LearnError::Config(format!("`{field}`: {why}")));
        let d = &self.depth;
        if d.enabled {
            if d.c_grid.is_empty() || d.c_grid.len() > 20 {
                return bad("depth.c_grid", "1 to 20 values are needed".into());
            }
            if let Some(c) = d
                .c_grid
                .iter()
                .find(|c| !(c.is_finite() && **c > 0.0 && **c <= 1e6))
            {
                return bad("depth.c_grid", format!("{c} is not in (0, 1e6]"));
            }
            if !(d.epsilon_mm.is_finite() && d.epsilon_mm >= 0.0 && d.epsilon_mm <= 1.0) {
                return bad(
                    "depth.epsilon_mm",
                    format!("{} is outside [0, 1] mm", d.epsilon_mm),
                );
            }
        }
        Ok(())
    }
}

/// The bounds of an anti-alias filter's ranges (passband edge, transition width, stopband
/// attenuation), for a recipe's `variation.anti_alias_*` and an evaluation's `[acquisition]`;
/// `prefix` goes before each field's name in the error.
pub fn check_anti_alias_ranges(
    prefix: &str,
    pass_edge: Range2,
    transition: Range2,
    attenuation_db: Range2,
) -> Result<(), LearnError> {
    let rate = "of the sample rate";
    check_range(&format!("{prefix}pass_edge"), pass_edge, 0.05, 0.5, rate)?;
    check_range(&format!("{prefix}transition"), transition, 0.02, 0.5, rate)?;
    check_range(
        &format!("{prefix}attenuation_db"),
        attenuation_db,
        0.0,
        120.0,
        "dB",
    )
}

/// The bounds of operating ranges, for a recipe's `[operating]` and an evaluation's; `prefix`
/// goes before each field's name in the error.
pub fn check_operating_ranges(prefix: &str, ranges: &OperatingRanges) -> Result<(), LearnError> {
    let (speed, load) = (format!("{prefix}speed_hz"), format!("{prefix}load_nm"));
    check_range(&speed, ranges.speed_hz, 1.0, 200.0, "Hz")?;
    check_range(&load, ranges.load_nm, 1e-3, 2000.0, "N m")
}

/// Checks a `[low, high]` range inside `[min, max]`.
fn check_range(field: &str, r: Range2, min: f64, max: f64, unit: &str) -> Result<(), LearnError> {
    if !(r[0].is_finite() && r[1].is_finite()) || r[0] > r[1] {
        return Err(LearnError::Config(format!(
            "`{field}`: [{}, {}] {unit} is not a range (low <= high, finite)",
            r[0], r[1]
        )));
    }
    if r[0] < min || r[1] > max {
        return Err(LearnError::Config(format!(
            "`{field}`: [{}, {}] {unit} is outside [{min}, {max}] {unit}",
            r[0], r[1]
        )));
    }
    Ok(())
}

/// Where a recordings-trained model's data comes from: a manifest and how to cut it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RecordingsSource {
    /// The manifest (TOML, or JSON) listing the CSV files, labels, groups and rates. A relative
    /// path is resolved against the folder of the training configuration file when the CLI
    /// loads it ([`RecordingsSource::resolve_against`]); the library takes it as given.
    pub manifest: PathBuf,
    /// Samples per window (default 2048). With an unknown rate this is the only window length;
    /// with a known one the window is `window_samples / rate` seconds.
    pub window_samples: usize,
    /// Channels to use, by their name after the manifest's mapping (empty, the default: every
    /// channel of the first recording, which every other recording must also have).
    pub channels: Vec<String>,
    /// Label of the healthy class (default `healthy`); every other label is a fault.
    pub healthy_label: String,
    /// Crack depth of a faulty label, mm, where known. Labels not listed have an unknown depth;
    /// the depth regressor is fitted only when every faulty label has one.
    pub crack_depth_mm: BTreeMap<String, f64>,
    /// Manifest groups held out of training and scored for the quality gate. Empty (the
    /// default): a seeded `held_out_fraction` of the groups, at least one when it is above 0.
    pub held_out_groups: Vec<String>,
}

impl Default for RecordingsSource {
    fn default() -> Self {
        Self {
            manifest: PathBuf::new(),
            window_samples: 2048,
            channels: Vec::new(),
            healthy_label: "healthy".to_owned(),
            crack_depth_mm: BTreeMap::new(),
            held_out_groups: Vec::new(),
        }
    }
}

impl RecordingsSource {
    /// Makes a relative manifest path relative to `dir` (the training configuration's folder).
    pub fn resolve_against(&mut self, dir: &Path) {
        if self.manifest.is_relative() {
            self.manifest = dir.join(&self.manifest);
        }
    }
}

impl TrainingConfig {
    /// [`TrainingConfig::validate`] for a configuration with a recordings source: the source
    /// and the learning settings (the simulation fields are not used). What depends on the
    /// recordings themselves (labels, channels, groups) is checked when they are read.
    pub(crate) fn validate_recorded(&self, source: &RecordingsSource) -> Result<(), LearnError> {
        let bad = |field: &str, why: String| {
            Err(LearnError::Config(format!("`recordings.{field}`: {why}")))
        };
        if source.manifest.as_os_str().is_empty() {
            return bad("manifest", "is required".into());
        }
        if source.window_samples < self.features.min_samples
            || source.window_samples > MAX_SAMPLES_PER_CHANNEL
        {
            return bad(
                "window_samples",
                format!(
                    "{} is outside [{}, {MAX_SAMPLES_PER_CHANNEL}] (features.min_samples)",
                    source.window_samples, self.features.min_samples
                ),
            );
        }
        if source.healthy_label.trim().is_empty() {
            return bad("healthy_label", "must not be empty".into());
        }
        for (i, c) in source.channels.iter().enumerate() {
            if c.trim().is_empty() || source.channels[..i].contains(c) {
                return bad("channels", format!("`{c}` is empty or repeated"));
            }
        }
        if let Some((label, d)) = source
            .crack_depth_mm
            .iter()
            .find(|(_, d)| !(d.is_finite() && **d > 0.0 && **d < 100.0))
        {
            return bad(
                "crack_depth_mm",
                format!("`{label}`: {d} mm is not in (0, 100) mm"),
            );
        }
        if !(0.0..0.9).contains(&self.held_out_fraction) {
            return Err(LearnError::Config(format!(
                "`held_out_fraction`: {} is outside [0, 0.9)",
                self.held_out_fraction
            )));
        }
        // Folds beyond the training groups are dropped by `group_k_fold`, so any count works.
        self.check_fitting(usize::MAX)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_validates_and_round_trips_through_toml_and_json() {
        let c = TrainingConfig::default();
        c.validate().unwrap();
        let toml_text = toml::to_string(&c).unwrap();
        assert_eq!(TrainingConfig::from_toml(&toml_text).unwrap(), c);
        let json = serde_json::to_string(&c).unwrap();
        assert_eq!(serde_json::from_str::<TrainingConfig>(&json).unwrap(), c);
        let partial = TrainingConfig::from_toml("runs_per_class = 8\n").unwrap();
        assert_eq!(partial.runs_per_class, 8);
        assert!(TrainingConfig::from_toml("runs_per_clas = 8\n").is_err());
    }

    #[test]
    fn the_default_is_the_shipped_recipe_and_writes_out_every_field() {
        let shipped = TrainingConfig::from_toml(DEFAULT_RECIPE_TOML).unwrap();
        assert_eq!(TrainingConfig::default(), shipped);
        assert_eq!(shipped.record_s, 1.0);
        assert!(shipped.features.synchronous_average);
        // A field left out of the file would make its own default recurse into the file.
        let table: toml::Table = toml::from_str(DEFAULT_RECIPE_TOML).unwrap();
        let written = serde_json::to_value(&shipped).unwrap();
        for key in written.as_object().unwrap().keys() {
            assert!(
                table.contains_key(key),
                "models/default.toml must set `{key}`"
            );
        }
    }

    #[test]
    fn a_recipe_with_its_own_record_length_does_not_inherit_the_length_cycle() {
        let shipped = TrainingConfig::default();
        assert_eq!(shipped.variation.record_s_cycle, vec![1.0, 4.0]);
        // Left out: the shipped record length and its cycle.
        let inherited = TrainingConfig::from_toml("runs_per_class = 8\n").unwrap();
        assert_eq!(inherited.variation.record_s_cycle, vec![1.0, 4.0]);
        // Another length alone: every run that long.
        let own = TrainingConfig::from_toml("record_s = 2.0\n").unwrap();
        assert!(own.variation.record_s_cycle.is_empty());
        assert!(own.validate().is_ok());
        // Both stated: the recipe's own cycle.
        let both = "record_s = 2.0\n[variation]\nrecord_s_cycle = [2.0, 6.0]\n";
        let both = TrainingConfig::from_toml(both).unwrap();
        assert_eq!(both.variation.record_s_cycle, vec![2.0, 6.0]);
        // A cycle without the recipe's own length is refused by name.
        let c = TrainingConfig {
            record_s: 0.5,
            ..TrainingConfig::default()
        };
        let err = c.validate().unwrap_err().to_string();
        assert!(err.contains("variation.record_s_cycle"), "{err}");
        // The JSON rule (a retrain body): the same.
        let mut j = TrainingConfig {
            record_s: 0.5,
            ..TrainingConfig::default()
        };
        let body = serde_json::json!({"record_s": 0.5});
        j.keep_own_record_length(body.as_object().unwrap());
        assert!(j.validate().is_ok());
        let mut k = TrainingConfig::default();
        k.keep_own_record_length(serde_json::json!({"seed": 4}).as_object().unwrap());
        assert_eq!(k.variation.record_s_cycle, vec![1.0, 4.0]);
    }

    #[test]
    fn impossible_values_are_rejected() {
        let mut c = TrainingConfig::default();
        c.operating.speed_hz = [35.0, 25.0];
        assert!(c.validate().is_err());
        let c = TrainingConfig {
            window_s: 1.5,
            ..TrainingConfig::default()
        };
        assert!(c.validate().is_err());
        let c = TrainingConfig {
            report_pairs: vec![["healthy".into(), "crack_9mm".into()]],
            ..TrainingConfig::default()
        };
        assert!(matches!(c.validate(), Err(LearnError::UnknownClass(_))));
        let mut c = TrainingConfig::default();
        c.classes[1].crack_depth_mm = Some(-1.0);
        assert!(c.validate().is_err());
        assert!(serde_json::from_str::<TrainingConfig>(r#"{"runs_per_class": -3}"#).is_err());
    }
}
