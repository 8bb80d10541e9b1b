//! The model file: one versioned, checksummed artifact, bytes <-> [`ModelPayload`].
//!
//! The end of the training data flow and the start of the serving one. The payload holds
//! everything diagnosis needs (feature configuration, input contract, scaler, selected
//! features, the one-vs-one SVMs with their calibration, the depth regressor, class names, the
//! training configuration and seed, metrics, creation time); [`crate::learn::model`] rebuilds
//! the runtime parts from it. This file knows the byte layout and checks that a payload's parts
//! fit together ([`ModelPayload::check`]); it reads and writes no file (the CLI and the service
//! do, with [`crate::atomic_file`]).
//!
//! File layout (UTF-8, two lines):
//!
//! ```text
//! {"format":"gearbox-diag-model","format_version":1,"payload_bytes":N,"payload_sha256":"<hex>"}
//! {<payload JSON, exactly N bytes>}
//! ```
//!
//! The header says how long the payload is and what its SHA-256 is, so a truncated file
//! ("payload has 1234 of 56789 bytes") is told apart from a tampered one ("checksum mismatch"),
//! and an unknown format version is refused before the payload is parsed. Floats are written
//! by serde_json's shortest round-trip formatting and parsed exactly (`float_roundtrip`), so a
//! reloaded model predicts bit-identically.

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use super::config::{ClassSpec, TrainingConfig};
use super::diagnosis::contract::InputContract;
use super::metrics::ModelMetrics;
use super::novelty::{NoveltyScorer, ScorerKind};
use super::physics_opinion::CrackSignatures;
use super::scaler::Standardiser;
use super::svm::{KernelExpansion, OvoClassifier, SvmHyper};
use crate::features::{FeatureConfig, FeatureSet};

/// The `format` field of every model file.
pub const FORMAT_NAME: &str = "gearbox-diag-model";

/// The format version this build writes and reads.
pub const FORMAT_VERSION: u32 = 1;

/// Largest model file accepted (the default model is well under 10 MB).
pub const MAX_MODEL_BYTES: usize = 256 * 1024 * 1024;

/// Why a model file cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelFileError {
    /// Reading or writing failed.
    #[error("{path}: {message}")]
    Io {
        /// The file.
        path: String,
        /// The OS error.
        message: String,
        /// Its kind, so the service can tell a full disk from a read-only one.
        kind: std::io::ErrorKind,
    },
    /// The first line is not a model-file header.
    #[error("not a gearbox-diag model file: {0}")]
    NotAModel(String),
    /// The file was written by another format version.
    #[error("model format version {found} is not supported (this build reads version {supported}); retrain or convert the model")]
    UnsupportedVersion {
        /// Version in the file.
        found: u32,
        /// Version this build reads.
        supported: u32,
    },
    /// The payload is shorter than the header says.
    #[error("model file is truncated: payload has {found} of {expected} bytes")]
    Truncated {
        /// Bytes the header announces.
        expected: usize,
        /// Bytes present.
        found: usize,
    },
    /// The payload is longer than the header says.
    #[error("model file has {extra} unexpected bytes after the payload")]
    TrailingBytes {
        /// Extra bytes.
        extra: usize,
    },
    /// The payload does not match its checksum.
    #[error("model file checksum mismatch (expected {expected}, found {found}): the file was modified or corrupted")]
    ChecksumMismatch {
        /// SHA-256 in the header.
        expected: String,
        /// SHA-256 of the payload.
        found: String,
    },
    /// The payload is not valid model JSON.
    #[error("model payload is malformed: {0}")]
    Malformed(String),
    /// The payload parses but its parts do not fit together.
    #[error("model payload is inconsistent: {0}")]
    Inconsistent(String),
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Header {
    format: String,
    format_version: u32,
    payload_bytes: usize,
    payload_sha256: String,
}

/// How the crack depth is estimated.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum DepthModel {
    /// epsilon-SVR on the standardised selected features, clamped to the trained depths.
    Svr {
        /// The fitted regressor.
        expansion: KernelExpansion,
        /// Smallest depth trained on, mm.
        min_mm: f64,
        /// Largest depth trained on, mm.
        max_mm: f64,
    },
    /// The cracked classes' depths weighted by their probabilities.
    ClassWeighted,
}

/// A healthy-only model's detector (issue 16): the scorer of the standardised selected
/// features, and its threshold with what it was measured to do.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HealthyOnlyModel {
    /// The fitted scorer (higher is more anomalous).
    pub scorer: NoveltyScorer,
    /// Threshold and measured rates, shown by `GET /model`.
    pub summary: HealthyOnlySummary,
    /// Simulated root cracks of the recipe's gearbox, for the second opinion on an alarm
    /// (`None`: the recipe simulated no crack, or learnt from recordings).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub physics: Option<CrackSignatures>,
}

/// A healthy-only model's threshold and the rates it reached.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HealthyOnlySummary {
    /// Which scorer.
    pub scorer: ScorerKind,
    /// A window alarms when its score is above this; a record when its median window score is.
    pub threshold: f64,
    /// The configured target share of healthy windows above the threshold.
    pub target_false_alarm_rate: f64,
    /// Out-of-fold healthy training windows the threshold is the quantile of.
    pub calibration_windows: usize,
    /// Folds (by run or recording group) those scores came from.
    pub calibration_folds: usize,
    /// Share of those windows above the threshold (at most the target, by construction).
    pub out_of_fold_false_alarm_rate: f64,
    /// Measured on data the model never fitted on.
    pub held_out: HealthyOnlyHeldOut,
    /// How often the physics second opinion was right (`None` without crack signatures).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub physics: Option<PhysicsMeasured>,
}

/// The physics second opinion measured at training: on held-out crack runs (the signatures
/// came from the training ones) and on healthy runs outside the trained operating ranges (an
/// anomaly that is not a crack) and with far more sensor noise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PhysicsMeasured {
    /// Simulated depths with a signature, mm.
    pub signature_depths_mm: Vec<f64>,
    /// Held-out crack records that alarmed.
    pub crack_records_alarmed: usize,
    /// Share of them called consistent with a root crack.
    pub crack_called_consistent: Option<f64>,
    /// Mean absolute error of the depth read off, mm, over those called consistent.
    pub crack_depth_mae_mm: Option<f64>,
    /// Anomalies that are not cracks, simulated at training.
    pub other_anomalies: Vec<OtherAnomaly>,
}

/// The second opinion on simulated healthy records that are anomalous for another reason.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OtherAnomaly {
    /// What the records were.
    pub kind: String,
    /// Records simulated.
    pub records: usize,
    /// Those that alarmed.
    pub records_alarmed: usize,
    /// Share of the alarmed ones called unlike a root crack.
    pub called_unlike: Option<f64>,
}

/// A healthy-only model's rates on data it was neither fitted nor calibrated on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HealthyOnlyHeldOut {
    /// Held-out healthy windows.
    pub healthy_windows: usize,
    /// Held-out healthy records (runs or recordings).
    pub healthy_records: usize,
    /// Share of them that alarmed (`None` without held-out healthy data).
    pub window_false_alarm_rate: Option<f64>,
    /// Share of held-out healthy records that alarmed.
    pub record_false_alarm_rate: Option<f64>,
    /// Every faulty class of the recipe (simulated cracks, or fault labels of the recordings),
    /// all its runs scored: none was fitted on.
    pub faulty: Vec<FaultDetection>,
}

/// How often a healthy-only model alarms on one faulty class.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultDetection {
    /// Class name.
    pub class: String,
    /// Its crack depth, mm (if known).
    pub crack_depth_mm: Option<f64>,
    /// Windows scored.
    pub windows: usize,
    /// Records scored.
    pub records: usize,
    /// Share of windows above the threshold.
    pub window_detection_rate: f64,
    /// Share of records whose median window score is above the threshold.
    pub record_detection_rate: f64,
    /// ROC AUC of these windows against the held-out healthy ones (`None` without those).
    pub window_auc: Option<f64>,
}

/// What produced the model, for reproduction and for `GET /model`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainingSummary {
    /// The full training configuration (its `seed` reproduces the dataset).
    pub config: TrainingConfig,
    /// The chosen classifier hyperparameters.
    pub hyper: SvmHyper,
    /// The chosen gamma as a multiple of 1 / (selected features).
    pub gamma_scale: f64,
    /// Runs the final models were fitted on.
    pub train_runs: usize,
    /// Windows the final classifier was fitted on.
    pub train_windows: usize,
    /// Distinct support vectors of the classifier.
    pub support_vectors: usize,
}

/// The serialised content of a model file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelPayload {
    /// Model name.
    pub name: String,
    /// Unique version, `<UTC time>-<8 hex of the content hash>`.
    pub version: String,
    /// Creation time, RFC 3339 UTC.
    pub created: String,
    /// The classes, in the classifier's order.
    pub classes: Vec<ClassSpec>,
    /// What a request must provide.
    pub input_contract: InputContract,
    /// The feature recipe the model was trained with.
    pub feature_config: FeatureConfig,
    /// Names of the features the SVMs use, in order.
    pub selected_features: Vec<String>,
    /// Standardisation of the selected features (fitted on training runs only).
    pub scaler: Standardiser,
    /// One-vs-one SVMs with Platt calibration (`None` for a healthy-only model).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub classifier: Option<OvoClassifier>,
    /// The detector of a healthy-only model (`None` for a classifier).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub healthy_only: Option<HealthyOnlyModel>,
    /// Crack-depth estimate.
    pub depth: DepthModel,
    /// Training configuration, seed and chosen hyperparameters.
    pub training: TrainingSummary,
    /// Metrics on the held-out runs and from cross-validation.
    pub metrics: ModelMetrics,
    /// The selected features of a fixed synthetic window, as the extractor computed them at
    /// training time ([`probe_window`](super::probe::probe_window)).
    pub feature_fingerprint: Vec<f64>,
    /// [min, max] of each standardised selected feature over the training windows; windows far
    /// outside it get a warning (another noise level or operating point than trained).
    pub training_range: Vec<[f64; 2]>,
}

/// Parses a model file's bytes into its payload, checking format, version, length and
/// checksum (not yet whether the parts fit together: [`ModelPayload::check`]).
pub fn decode(bytes: &[u8]) -> Result<ModelPayload, ModelFileError> {
    if bytes.len() > MAX_MODEL_BYTES {
        return Err(ModelFileError::NotAModel(format!(
            "{} bytes is more than the {MAX_MODEL_BYTES} accepted",
            bytes.len()
        )));
    }
    let newline = bytes
        .iter()
        .position(|&b| b == b'\n')
        .ok_or_else(|| ModelFileError::NotAModel("no header line".into()))?;
    let header: Header = serde_json::from_slice(&bytes[..newline])
        .map_err(|e| ModelFileError::NotAModel(format!("header: {e}")))?;
    header.check_format()?;
    let payload = header.payload_of(&bytes[newline + 1..])?;
    serde_json::from_slice(payload).map_err(|e| ModelFileError::Malformed(e.to_string()))
}

/// The model file's bytes of a payload (header line, payload, newline).
pub fn encode(payload: &ModelPayload) -> Vec<u8> {
    let payload = serde_json::to_vec(payload).expect("a model payload always serialises");
    let header = Header {
        format: FORMAT_NAME.to_owned(),
        format_version: FORMAT_VERSION,
        payload_bytes: payload.len(),
        payload_sha256: hex::encode(Sha256::digest(&payload)),
    };
    let mut out = serde_json::to_vec(&header).expect("a header always serialises");
    out.push(b'\n');
    out.extend_from_slice(&payload);
    out.push(b'\n');
    out
}

impl Header {
    /// Refuses another format or another version before the payload is parsed.
    fn check_format(&self) -> Result<(), ModelFileError> {
        if self.format != FORMAT_NAME {
            return Err(ModelFileError::NotAModel(format!(
                "format is `{}`, expected `{FORMAT_NAME}`",
                self.format
            )));
        }
        if self.format_version != FORMAT_VERSION {
            return Err(ModelFileError::UnsupportedVersion {
                found: self.format_version,
                supported: FORMAT_VERSION,
            });
        }
        Ok(())
    }

    /// The payload bytes after the header line, checked against the announced length and
    /// checksum.
    fn payload_of<'a>(&self, mut payload: &'a [u8]) -> Result<&'a [u8], ModelFileError> {
        // One trailing newline is part of the layout.
        if payload.len() == self.payload_bytes + 1 && payload.last() == Some(&b'\n') {
            payload = &payload[..self.payload_bytes];
        }
        if payload.len() < self.payload_bytes {
            return Err(ModelFileError::Truncated {
                expected: self.payload_bytes,
                found: payload.len(),
            });
        }
        if payload.len() > self.payload_bytes {
            return Err(ModelFileError::TrailingBytes {
                extra: payload.len() - self.payload_bytes,
            });
        }
        let found = hex::encode(Sha256::digest(payload));
        if !found.eq_ignore_ascii_case(&self.payload_sha256) {
            return Err(ModelFileError::ChecksumMismatch {
                expected: self.payload_sha256.clone(),
                found,
            });
        }
        Ok(payload)
    }
}

/// A payload whose parts fit together, with what the checks found out on the way.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PayloadShape {
    /// Index of the healthy class.
    pub healthy: usize,
    /// Number of selected features.
    pub dim: usize,
}

fn inconsistent<T>(message: String) -> Result<T, ModelFileError> {
    Err(ModelFileError::Inconsistent(message))
}

impl ModelPayload {
    /// Checks that the payload's parts fit together: classes and classifier, dimensions of
    /// scaler, classifier, ranges and depth regressor, the support vectors the pairs refer to,
    /// the input contract, and the feature names (the extractor check is the model's).
    pub fn check(&self) -> Result<PayloadShape, ModelFileError> {
        let healthy = self.healthy_class()?;
        let dim = self.check_dimensions()?;
        match (&self.classifier, &self.healthy_only) {
            (Some(c), None) => {
                self.check_classes(c)?;
                self.check_support_vectors(c, dim)?;
                self.check_depth_model(dim)?;
            }
            (None, Some(h)) => self.check_healthy_only(h, dim)?,
            _ => {
                return inconsistent(
                    "a model has either a classifier or a healthy-only detector, not both or \
                     neither"
                        .into(),
                )
            }
        }
        self.check_contract()?;
        self.check_feature_names()?;
        Ok(PayloadShape { healthy, dim })
    }

    fn check_healthy_only(&self, h: &HealthyOnlyModel, dim: usize) -> Result<(), ModelFileError> {
        if self.classes.len() != 1 {
            return inconsistent(format!(
                "a healthy-only model has one class, found {}",
                self.classes.len()
            ));
        }
        if !h.scorer.is_consistent() || h.scorer.dim() != dim || !h.summary.threshold.is_finite() {
            return inconsistent(
                "the healthy-only scorer does not match the selected features or has no finite \
                 threshold"
                    .into(),
            );
        }
        Ok(())
    }

    fn check_classes(&self, c: &OvoClassifier) -> Result<(), ModelFileError> {
        let k = self.classes.len();
        if k < 2 || c.classes != k || c.pairs.len() != k * (k - 1) / 2 {
            return inconsistent(format!(
                "{k} classes but a classifier for {} classes with {} pairs",
                c.classes,
                c.pairs.len()
            ));
        }
        Ok(())
    }

    fn healthy_class(&self) -> Result<usize, ModelFileError> {
        match self.classes.iter().position(ClassSpec::is_healthy) {
            Some(h) => Ok(h),
            None => inconsistent("no class has crack depth 0 (healthy)".into()),
        }
    }

    fn check_dimensions(&self) -> Result<usize, ModelFileError> {
        let d = self.selected_features.len();
        let classifier_dim = self.classifier.as_ref().map_or(d, |c| c.dim);
        if d == 0 || self.scaler.dim() != d || classifier_dim != d {
            return inconsistent(format!(
                "{d} selected features, scaler for {}, classifier for {classifier_dim}",
                self.scaler.dim(),
            ));
        }
        if self.training_range.len() != d {
            return inconsistent(format!(
                "{} training ranges for {d} selected features",
                self.training_range.len()
            ));
        }
        Ok(d)
    }

    fn check_support_vectors(&self, c: &OvoClassifier, d: usize) -> Result<(), ModelFileError> {
        let k = self.classes.len();
        let n_sv = c.support_vector_count();
        if c.support_vectors.len() != n_sv * d {
            return inconsistent("support vector matrix has a partial row".into());
        }
        for p in &c.pairs {
            if p.positive >= k
                || p.negative >= k
                || p.support.len() != p.coef.len()
                || p.support.iter().any(|&s| s as usize >= n_sv)
            {
                return inconsistent(format!(
                    "pair {} vs {} refers to a missing class or support vector",
                    p.positive, p.negative
                ));
            }
        }
        Ok(())
    }

    fn check_depth_model(&self, d: usize) -> Result<(), ModelFileError> {
        if let DepthModel::Svr { expansion, .. } = &self.depth {
            if expansion.dim != d || expansion.support_vectors.len() != expansion.coef.len() * d {
                return inconsistent("depth regressor does not match the selected features".into());
            }
        }
        Ok(())
    }

    fn check_contract(&self) -> Result<(), ModelFileError> {
        let contract = &self.input_contract;
        if contract.channels.is_empty() || contract.window_samples < self.feature_config.min_samples
        {
            return inconsistent(
                "input contract has no channels or windows shorter than the features need".into(),
            );
        }
        if let Some(r) = contract.sample_rate_hz {
            if !(r.is_finite() && r > 0.0) {
                return inconsistent(format!("input contract sample rate {r} Hz"));
            }
        }
        Ok(())
    }

    /// Every selected feature names a feature set, and the contract asks for a shaft speed
    /// exactly when a gear indicator (which needs one) is selected.
    fn check_feature_names(&self) -> Result<(), ModelFileError> {
        let mut uses_indicators = false;
        for name in &self.selected_features {
            match FeatureSet::of_name(name) {
                Some(FeatureSet::Indicator) => uses_indicators = true,
                Some(_) => {}
                None => return inconsistent(format!("feature name `{name}` has no feature set")),
            }
        }
        if uses_indicators != self.input_contract.requires_shaft_speed {
            return inconsistent(
                "input contract's shaft-speed requirement does not match the features".into(),
            );
        }
        Ok(())
    }
}

/// The model file compiled into the binary (`models/default.model`).
pub const DEFAULT_MODEL_BYTES: &[u8] = include_bytes!("../../models/default.model");
