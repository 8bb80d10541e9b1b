//! The model file: one versioned, checksummed artifact holding everything diagnosis needs.
//!
//! The end of the training data flow and the start of the serving one. A [`DiagnosisModel`] is
//! the payload ([`ModelPayload`]: feature configuration, input contract, scaler, selected
//! features, the one-vs-one SVMs with their calibration, the depth regressor, class names, the
//! training configuration and seed, metrics, creation time) plus what is rebuilt from it on load
//! (one feature extractor per channel, restricted to the sets its selected features come from,
//! and where each selected feature sits in its output), so a loaded model is ready to
//! diagnose and can be shared across threads (`Send + Sync`).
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

use std::io::Write;
use std::path::Path;
use std::sync::OnceLock;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use super::config::{ClassSpec, TrainingConfig};
use super::contract::{InputContract, PreparedRecord};
use super::diagnose::WindowPrediction;
use super::evaluate::ModelMetrics;
use super::scaler::Standardiser;
use super::svm::{KernelExpansion, OvoClassifier, SvmHyper};
use crate::features::synchronous::MIN_REVOLUTIONS;
use crate::features::{
    ChannelNoise, ExtractScratch, FeatureConfig, FeatureExtractor, FeatureSet, FeatureSets, Window,
};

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
    /// One-vs-one SVMs with Platt calibration.
    pub classifier: OvoClassifier,
    /// Crack-depth estimate.
    pub depth: DepthModel,
    /// Training configuration, seed and chosen hyperparameters.
    pub training: TrainingSummary,
    /// Metrics on the held-out runs and from cross-validation.
    pub metrics: ModelMetrics,
    /// The selected features of a fixed synthetic window, as the extractor computed them at
    /// training time ([`probe_window`]).
    pub feature_fingerprint: Vec<f64>,
    /// [min, max] of each standardised selected feature over the training windows; windows far
    /// outside it get a warning (another noise level or operating point than trained).
    pub training_range: Vec<[f64; 2]>,
}

/// Relative tolerance of the feature fingerprint check (well above rounding differences
/// between builds, far below any change of a feature's definition).
pub const FINGERPRINT_TOLERANCE: f64 = 1e-6;

/// Shaft speed of the probe window, Hz.
const PROBE_SHAFT_HZ: f64 = 30.0;

/// A fixed synthetic window per contract channel: mesh harmonics of a 19-tooth pinion at 30 Hz,
/// a once-per-revolution burst and deterministic pseudo-noise, at the contract's rate.
pub fn probe_window(contract: &InputContract) -> Vec<Vec<f64>> {
    let rate = contract.sample_rate_hz.unwrap_or(20_000.0);
    let mesh = 19.0 * PROBE_SHAFT_HZ;
    let mut state = 0x2545_f491_4f6c_dd1d_u64;
    (0..contract.channels.len())
        .map(|c| {
            (0..contract.window_samples)
                .map(|i| {
                    state = state
                        .wrapping_mul(6_364_136_223_846_793_005)
                        .wrapping_add(1_442_695_040_888_963_407);
                    let noise = (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
                    let t = i as f64 / rate;
                    let rev = (t * PROBE_SHAFT_HZ).fract();
                    let burst = if rev < 0.05 {
                        3.0 * (-60.0 * rev).exp()
                    } else {
                        0.0
                    };
                    (c as f64 + 1.0) * (std::f64::consts::TAU * mesh * t).sin()
                        + 0.4 * (std::f64::consts::TAU * 2.0 * mesh * t + 0.3).sin()
                        + burst * (std::f64::consts::TAU * 3100.0 * t).sin()
                        + 0.2 * noise
                })
                .collect()
        })
        .collect()
}

/// What `GET /model` shows: everything but the fitted numbers.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModelMetadata {
    /// Model name.
    pub name: String,
    /// Model version.
    pub version: String,
    /// Creation time, RFC 3339 UTC.
    pub created: String,
    /// Model file format version.
    pub format_version: u32,
    /// Class names and depths.
    pub classes: Vec<ClassSpec>,
    /// What a request must provide.
    pub input_contract: InputContract,
    /// Feature recipe.
    pub feature_config: FeatureConfig,
    /// Selected features, in order.
    pub selected_features: Vec<String>,
    /// Training configuration and chosen hyperparameters.
    pub training: TrainingSummary,
    /// Evaluation metrics.
    pub metrics: ModelMetrics,
}

/// The feature extraction one contract channel needs: only the sets its selected features
/// come from (a channel whose features are all gear indicators skips the KDEs entirely).
#[derive(Debug, Clone)]
struct ChannelExtractor {
    extractor: FeatureExtractor,
    /// (position in this channel's extractor output, position in the selected vector).
    picks: Vec<(usize, usize)>,
}

/// A loaded, ready-to-use diagnosis model (see the module docs).
#[derive(Debug, Clone)]
pub struct DiagnosisModel {
    payload: ModelPayload,
    /// One per contract channel, in contract order.
    extractors: Vec<ChannelExtractor>,
    channel_names: Vec<String>,
    class_names: Vec<String>,
    healthy: usize,
}

impl DiagnosisModel {
    /// Builds the runtime parts from a payload, checking that they fit together and that this
    /// build's feature extractor still computes what the model was trained on.
    pub fn from_payload(payload: ModelPayload) -> Result<Self, ModelFileError> {
        let model = Self::from_payload_unchecked(payload)?;
        let now = model.fingerprint();
        let then = &model.payload.feature_fingerprint;
        let same = now.len() == then.len()
            && now.iter().zip(then).all(|(a, b)| {
                (a - b).abs() <= FINGERPRINT_TOLERANCE * a.abs().max(b.abs()).max(1e-3)
            });
        if !same {
            let first = now
                .iter()
                .zip(then)
                .position(|(a, b)| a != b)
                .and_then(|i| model.payload.selected_features.get(i).cloned())
                .unwrap_or_default();
            return Err(ModelFileError::Inconsistent(format!(
                "this build's feature extractor computes different values than the one the model \
                 was trained with (first difference: `{first}`); retrain the model"
            )));
        }
        Ok(model)
    }

    /// The selected features of [`probe_window`] with this build's extractor.
    pub fn fingerprint(&self) -> Vec<f64> {
        let contract = &self.payload.input_contract;
        let channels = probe_window(contract);
        let slices: Vec<(&str, &[f64])> = self
            .channel_names
            .iter()
            .zip(&channels)
            .map(|(n, c)| (n.as_str(), c.as_slice()))
            .collect();
        let rate = crate::features::SampleRate::from_option(contract.sample_rate_hz)
            .expect("checked in from_payload_unchecked");
        let window = Window::new(&slices, rate, 1).expect("the probe window is valid");
        self.raw_features(
            &window,
            Some(PROBE_SHAFT_HZ),
            &[],
            &mut ExtractScratch::default(),
            &mut Vec::new(),
        )
    }

    /// The selected features of one validated window (channels in contract order), unscaled.
    fn raw_features(
        &self,
        window: &Window<'_>,
        shaft_speed_hz: Option<f64>,
        noise: &[ChannelNoise],
        scratch: &mut ExtractScratch,
        all: &mut Vec<f64>,
    ) -> Vec<f64> {
        let mut v = vec![0.0; self.payload.selected_features.len()];
        for (c, (ce, &channel)) in self.extractors.iter().zip(window.channels()).enumerate() {
            let single = Window::new(&[channel], window.sample_rate(), 1)
                .expect("a channel of a valid window is a valid window");
            let channel_noise = noise.get(c).map(std::slice::from_ref).unwrap_or_default();
            ce.extractor
                .extract_window_in_record(&single, shaft_speed_hz, channel_noise, scratch, all)
                .expect("the contract guarantees at least min_samples per window");
            for &(from, to) in &ce.picks {
                v[to] = all[from];
            }
        }
        v
    }

    /// [`Self::from_payload`] without the fingerprint check (training computes it).
    pub(crate) fn from_payload_unchecked(payload: ModelPayload) -> Result<Self, ModelFileError> {
        let bad = |m: String| Err(ModelFileError::Inconsistent(m));
        let k = payload.classes.len();
        if k < 2
            || payload.classifier.classes != k
            || payload.classifier.pairs.len() != k * (k - 1) / 2
        {
            return bad(format!(
                "{k} classes but a classifier for {} classes with {} pairs",
                payload.classifier.classes,
                payload.classifier.pairs.len()
            ));
        }
        let healthy = match payload.classes.iter().position(ClassSpec::is_healthy) {
            Some(h) => h,
            None => return bad("no class has crack depth 0 (healthy)".into()),
        };
        let d = payload.selected_features.len();
        if d == 0 || payload.scaler.dim() != d || payload.classifier.dim != d {
            return bad(format!(
                "{d} selected features, scaler for {}, classifier for {}",
                payload.scaler.dim(),
                payload.classifier.dim
            ));
        }
        if payload.training_range.len() != d {
            return bad(format!(
                "{} training ranges for {d} selected features",
                payload.training_range.len()
            ));
        }
        let n_sv = payload.classifier.support_vector_count();
        if payload.classifier.support_vectors.len() != n_sv * d {
            return bad("support vector matrix has a partial row".into());
        }
        for p in &payload.classifier.pairs {
            if p.positive >= k
                || p.negative >= k
                || p.support.len() != p.coef.len()
                || p.support.iter().any(|&s| s as usize >= n_sv)
            {
                return bad(format!(
                    "pair {} vs {} refers to a missing class or support vector",
                    p.positive, p.negative
                ));
            }
        }
        if let DepthModel::Svr { expansion, .. } = &payload.depth {
            if expansion.dim != d || expansion.support_vectors.len() != expansion.coef.len() * d {
                return bad("depth regressor does not match the selected features".into());
            }
        }
        let contract = &payload.input_contract;
        if contract.channels.is_empty()
            || contract.window_samples < payload.feature_config.min_samples
        {
            return bad(
                "input contract has no channels or windows shorter than the features need".into(),
            );
        }
        if let Some(r) = contract.sample_rate_hz {
            if !(r.is_finite() && r > 0.0) {
                return bad(format!("input contract sample rate {r} Hz"));
            }
        }
        let mut uses_indicators = false;
        for name in &payload.selected_features {
            match FeatureSet::of_name(name) {
                Some(FeatureSet::Indicator) => uses_indicators = true,
                Some(_) => {}
                None => return bad(format!("feature name `{name}` has no feature set")),
            }
        }
        if uses_indicators != contract.requires_shaft_speed {
            return bad(
                "input contract's shaft-speed requirement does not match the features".into(),
            );
        }
        let channel_names: Vec<String> = contract.channels.iter().map(|c| c.name.clone()).collect();
        let mut extractors = Vec::with_capacity(channel_names.len());
        let mut found = vec![false; d];
        for channel in &channel_names {
            // Extract only the feature sets this channel's selected features come from.
            let mut sets = FeatureSets {
                pst: false,
                statistics: false,
                indicators: false,
            };
            let prefix = format!("{channel}.");
            for name in payload
                .selected_features
                .iter()
                .filter(|n| n.starts_with(&prefix))
            {
                match FeatureSet::of_name(name) {
                    Some(FeatureSet::Pst) => sets.pst = true,
                    Some(FeatureSet::Statistic) => sets.statistics = true,
                    Some(FeatureSet::Indicator) => sets.indicators = true,
                    None => {}
                }
            }
            if !(sets.pst || sets.statistics || sets.indicators) {
                return bad(format!(
                    "contract channel `{channel}` has no selected feature"
                ));
            }
            let extractor = FeatureConfig {
                sets,
                ..payload.feature_config.clone()
            }
            .build()
            .map_err(|e| ModelFileError::Inconsistent(format!("feature configuration: {e}")))?;
            let names = extractor.feature_names_for(&[channel.as_str()], sets.indicators);
            let mut picks = Vec::new();
            for (to, f) in payload.selected_features.iter().enumerate() {
                if let Some(from) = names.iter().position(|n| n == f) {
                    picks.push((from, to));
                    found[to] = true;
                }
            }
            extractors.push(ChannelExtractor { extractor, picks });
        }
        if let Some(i) = found.iter().position(|&f| !f) {
            return bad(format!(
                "selected feature `{}` is not produced by the extractor",
                payload.selected_features[i]
            ));
        }
        let class_names = payload.classes.iter().map(|c| c.name.clone()).collect();
        Ok(Self {
            payload,
            extractors,
            channel_names,
            class_names,
            healthy,
        })
    }

    /// Parses a model file's bytes, checking format, version, length and checksum.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, ModelFileError> {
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
        if header.format != FORMAT_NAME {
            return Err(ModelFileError::NotAModel(format!(
                "format is `{}`, expected `{FORMAT_NAME}`",
                header.format
            )));
        }
        if header.format_version != FORMAT_VERSION {
            return Err(ModelFileError::UnsupportedVersion {
                found: header.format_version,
                supported: FORMAT_VERSION,
            });
        }
        let mut payload = &bytes[newline + 1..];
        // One trailing newline is part of the layout.
        if payload.len() == header.payload_bytes + 1 && payload.last() == Some(&b'\n') {
            payload = &payload[..header.payload_bytes];
        }
        if payload.len() < header.payload_bytes {
            return Err(ModelFileError::Truncated {
                expected: header.payload_bytes,
                found: payload.len(),
            });
        }
        if payload.len() > header.payload_bytes {
            return Err(ModelFileError::TrailingBytes {
                extra: payload.len() - header.payload_bytes,
            });
        }
        let found = hex::encode(Sha256::digest(payload));
        if !found.eq_ignore_ascii_case(&header.payload_sha256) {
            return Err(ModelFileError::ChecksumMismatch {
                expected: header.payload_sha256,
                found,
            });
        }
        let payload: ModelPayload = serde_json::from_slice(payload)
            .map_err(|e| ModelFileError::Malformed(e.to_string()))?;
        Self::from_payload(payload)
    }

    /// The model file's bytes (header line, payload, newline).
    pub fn to_bytes(&self) -> Vec<u8> {
        let payload = serde_json::to_vec(&self.payload).expect("a model payload always serialises");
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

    /// Reads and checks a model file.
    pub fn load(path: &Path) -> Result<Self, ModelFileError> {
        let io = |e: std::io::Error| ModelFileError::Io {
            path: path.display().to_string(),
            message: e.to_string(),
        };
        let meta = std::fs::metadata(path).map_err(io)?;
        if meta.len() > MAX_MODEL_BYTES as u64 {
            return Err(ModelFileError::NotAModel(format!(
                "{}: {} bytes is more than the {MAX_MODEL_BYTES} accepted",
                path.display(),
                meta.len()
            )));
        }
        let bytes = std::fs::read(path).map_err(io)?;
        Self::from_bytes(&bytes)
    }

    /// Writes the model so that `path` is either the old file or the complete new one: a
    /// temporary file in the same directory, fsync, rename over `path`, fsync of the directory.
    pub fn save_atomic(&self, path: &Path) -> Result<(), ModelFileError> {
        let io = |p: &Path, e: std::io::Error| ModelFileError::Io {
            path: p.display().to_string(),
            message: e.to_string(),
        };
        let dir = match path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
            _ => std::path::PathBuf::from("."),
        };
        let file_name = path
            .file_name()
            .ok_or_else(|| io(path, std::io::Error::other("not a file path")))?;
        let tmp = dir.join(format!(
            ".{}.tmp-{}-{}",
            file_name.to_string_lossy(),
            std::process::id(),
            unique_suffix()
        ));
        let result = (|| {
            let mut f = std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&tmp)
                .map_err(|e| io(&tmp, e))?;
            f.write_all(&self.to_bytes()).map_err(|e| io(&tmp, e))?;
            f.sync_all().map_err(|e| io(&tmp, e))?;
            drop(f);
            std::fs::rename(&tmp, path).map_err(|e| io(path, e))?;
            // The rename is durable only once the directory entry is.
            std::fs::File::open(&dir)
                .and_then(|d| d.sync_all())
                .map_err(|e| io(&dir, e))
        })();
        if result.is_err() {
            let _ = std::fs::remove_file(&tmp);
        }
        result
    }

    /// Model name.
    pub fn name(&self) -> &str {
        &self.payload.name
    }

    /// Model version (unique per trained model).
    pub fn version(&self) -> &str {
        &self.payload.version
    }

    /// Everything but the fitted numbers, for `GET /model`.
    pub fn metadata(&self) -> ModelMetadata {
        let p = &self.payload;
        ModelMetadata {
            name: p.name.clone(),
            version: p.version.clone(),
            created: p.created.clone(),
            format_version: FORMAT_VERSION,
            classes: p.classes.clone(),
            input_contract: p.input_contract.clone(),
            feature_config: p.feature_config.clone(),
            selected_features: p.selected_features.clone(),
            training: p.training.clone(),
            metrics: p.metrics.clone(),
        }
    }

    /// What a request must provide.
    pub fn input_contract(&self) -> &InputContract {
        &self.payload.input_contract
    }

    /// Window accuracy over all classes on the runs held out from training (the quality gate).
    pub fn held_out_accuracy(&self) -> f64 {
        self.payload.metrics.held_out.window_accuracy
    }

    /// The serialised content.
    pub fn payload(&self) -> &ModelPayload {
        &self.payload
    }

    /// Class names, in the classifier's order.
    pub fn class_names(&self) -> &[String] {
        &self.class_names
    }

    /// Index of the healthy class.
    pub fn healthy_class(&self) -> usize {
        self.healthy
    }

    /// Channel names of the input contract, in order.
    pub(crate) fn channel_names(&self) -> &[String] {
        &self.channel_names
    }

    /// The record-level step of the feature recipe (synchronous averaging, when the model was
    /// trained with it), applied to a prepared request before it is cut into windows; returns
    /// what the windows' features need of it (empty when nothing was averaged). Adds a warning
    /// when the model averages records but this one is too short to be averaged.
    pub fn prepare_record(
        &self,
        record: &mut PreparedRecord,
        rate: crate::features::SampleRate,
    ) -> Vec<ChannelNoise> {
        if !self.payload.feature_config.synchronous_average {
            return Vec::new();
        }
        let mut noise = Vec::with_capacity(self.extractors.len());
        for (ce, channel) in self.extractors.iter().zip(record.channels.iter_mut()) {
            match ce.extractor.prepare_record(
                std::slice::from_mut(channel),
                rate,
                record.shaft_speed_hz,
            ) {
                Some(n) => noise.extend(n),
                None => break,
            }
        }
        if noise.len() == self.extractors.len() {
            if let (Some(given), Some(first)) = (record.shaft_speed_hz, noise.first()) {
                if (first.shaft_speed_hz / given - 1.0).abs() > 5e-4 {
                    record.warnings.push(format!(
                        "shaft_speed_hz {given} Hz was refined to {:.4} Hz from the mesh lines of \
                         the record (the synchronous average needs the speed to about 1e-5)",
                        first.shaft_speed_hz
                    ));
                }
            }
            return noise;
        }
        let needed = record
            .shaft_speed_hz
            .zip(rate.hz())
            .map_or(String::new(), |(f, fs)| {
                format!(
                    ", i.e. at least {:.0} samples at this speed",
                    MIN_REVOLUTIONS * fs / f
                )
            });
        record.warnings.push(format!(
            "the record is too short to be averaged over the pinion's revolutions (the model \
             needs shaft_speed_hz and {MIN_REVOLUTIONS} revolutions{needed}); sensor noise is \
             not suppressed and the verdict is less reliable under noise"
        ));
        Vec::new()
    }

    /// Standardised selected features of one validated window (channels in contract order).
    pub fn selected_features(
        &self,
        window: &Window<'_>,
        shaft_speed_hz: Option<f64>,
        scratch: &mut ExtractScratch,
        all: &mut Vec<f64>,
    ) -> Vec<f64> {
        self.selected_features_in_record(window, shaft_speed_hz, &[], scratch, all)
    }

    /// [`Self::selected_features`] of a window of a record that [`Self::prepare_record`]
    /// averaged (`noise` is what it returned).
    pub fn selected_features_in_record(
        &self,
        window: &Window<'_>,
        shaft_speed_hz: Option<f64>,
        noise: &[ChannelNoise],
        scratch: &mut ExtractScratch,
        all: &mut Vec<f64>,
    ) -> Vec<f64> {
        let mut v = self.raw_features(window, shaft_speed_hz, noise, scratch, all);
        self.payload.scaler.apply(&mut v);
        v
    }

    /// Whether a standardised feature vector lies outside the training range widened by a
    /// tenth of its span on each side (the model then extrapolates).
    pub fn outside_training_range(&self, x: &[f64]) -> bool {
        x.iter()
            .zip(&self.payload.training_range)
            .any(|(v, [lo, hi])| {
                let margin = 0.1 * (hi - lo);
                *v < lo - margin || *v > hi + margin
            })
    }

    /// Class probabilities and depth of one standardised selected-feature vector.
    pub fn predict_features(&self, x: &[f64]) -> WindowPrediction {
        let c = &self.payload.classifier;
        let (mut kernel, mut decision) = (Vec::new(), Vec::new());
        c.decision_values(x, &mut kernel, &mut decision);
        let mut probabilities = vec![0.0; c.classes];
        c.probabilities(&decision, &mut probabilities);
        let depth_mm = self.depth_of(x, &probabilities);
        WindowPrediction {
            probabilities,
            depth_mm,
        }
    }

    /// Crack depth estimate of one window (whatever its class).
    fn depth_of(&self, x: &[f64], probabilities: &[f64]) -> f64 {
        match &self.payload.depth {
            DepthModel::Svr {
                expansion,
                min_mm,
                max_mm,
            } => expansion.decision(x).clamp(*min_mm, *max_mm),
            DepthModel::ClassWeighted => {
                let (mut num, mut den) = (0.0, 0.0);
                for (c, p) in self.payload.classes.iter().zip(probabilities) {
                    if let Some(depth_mm) = c.crack_depth_mm.filter(|&d| d > 0.0) {
                        num += p * depth_mm;
                        den += p;
                    }
                }
                if den > 0.0 {
                    num / den
                } else {
                    0.0
                }
            }
        }
    }
}

fn unique_suffix() -> String {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    format!("{nanos:08x}{:x}", COUNTER.fetch_add(1, Ordering::Relaxed))
}

/// The model file compiled into the binary (`models/default.model`).
pub const DEFAULT_MODEL_BYTES: &[u8] = include_bytes!("../../models/default.model");

/// The default model, compiled into the binary, so the binary alone can serve.
pub fn default_model() -> DiagnosisModel {
    static DEFAULT: OnceLock<DiagnosisModel> = OnceLock::new();
    DEFAULT
        .get_or_init(|| {
            DiagnosisModel::from_bytes(DEFAULT_MODEL_BYTES)
                .expect("models/default.model is checked by the test suite")
        })
        .clone()
}

#[cfg(test)]
mod tests {
    #[test]
    fn model_is_send_and_sync() {
        fn assert_send_sync<T: Send + Sync>() {}
        assert_send_sync::<super::DiagnosisModel>();
    }
}
