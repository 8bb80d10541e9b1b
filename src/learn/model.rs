//! The runtime model: a checked [`ModelPayload`] plus what is rebuilt from it on load, and
//! inference on one window.
//!
//! A [`DiagnosisModel`] is the payload ([`super::model_file`]) plus one feature extractor per
//! contract channel, restricted to the sets its selected features come from, and where each
//! selected feature sits in its output; so a loaded model is ready to diagnose and can be shared
//! across threads (`Send + Sync`). On load, this build's extractor must still compute what the
//! model was trained on ([`super::probe`]). What a request goes through before and after the
//! model is in [`super::diagnosis`].

use std::sync::OnceLock;

use serde::Serialize;

use super::config::ClassSpec;
use super::diagnosis::contract::{InputContract, PreparedRecord};
use super::diagnosis::request::RANGE_MARGIN_SPANS;
use super::diagnosis::response::ModelRef;
use super::metrics::ModelMetrics;
use super::model_file::{
    self, DepthModel, HealthyOnlyModel, HealthyOnlySummary, ModelFileError, ModelPayload,
    TrainingSummary, DEFAULT_MODEL_BYTES, FORMAT_VERSION,
};
use super::probe::{fingerprint_mismatch, probe_window, PROBE_SHAFT_HZ};
use crate::dynamics::ResolvedGearbox;
use crate::features::synchronous::MIN_REVOLUTIONS;
use crate::features::{
    ChannelNoise, ExtractScratch, FeatureConfig, FeatureExtractor, FeatureSet, FeatureSets, Window,
};

/// The model's output for one window, before class names are attached.
#[derive(Debug, Clone, PartialEq)]
pub struct WindowPrediction {
    /// Calibrated probability per class, in the model's class order.
    pub probabilities: Vec<f64>,
    /// Depth estimate, mm (whatever the class).
    pub depth_mm: f64,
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
    /// The simulated gearbox, resolved (pair, material, 6-DOF parameters with the source of
    /// each, contact ratio, deepest crack, mesh order); `None` for a model learnt from
    /// recordings, whose gearbox the recipe does not describe.
    pub gearbox: Option<ResolvedGearbox>,
    /// Evaluation metrics.
    pub metrics: ModelMetrics,
    /// A healthy-only model's threshold, target and reached false-alarm rates, and detection
    /// rates of the recipe's faulty classes (`None` for a classifier).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub healthy_only: Option<HealthyOnlySummary>,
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

/// Where a feature vector lies against the training range ([`DiagnosisModel::range_excess`];
/// the default: inside every range).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RangeExcess {
    /// Whether some feature lies beyond the range widened by [`RANGE_MARGIN_SPANS`] of its
    /// span on each side (the model then extrapolates).
    pub outside: bool,
    /// Distance of the feature furthest beyond its range, in spans of that range (0: inside
    /// every range).
    pub spans: f64,
    /// Index of that feature among the selected ones.
    pub feature: usize,
    /// Whether it lies above the range (else below).
    pub above: bool,
}

impl DiagnosisModel {
    /// Builds the runtime parts from a payload, checking that they fit together and that this
    /// build's feature extractor still computes what the model was trained on.
    pub fn from_payload(payload: ModelPayload) -> Result<Self, ModelFileError> {
        let model = Self::from_payload_unchecked(payload)?;
        if let Some(first) = fingerprint_mismatch(
            &model.fingerprint(),
            &model.payload.feature_fingerprint,
            &model.payload.selected_features,
        ) {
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
        let channels = probe_window(contract, self.payload.feature_config.pinion_teeth);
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
        let shape = payload.check()?;
        let channel_names: Vec<String> = payload
            .input_contract
            .channels
            .iter()
            .map(|c| c.name.clone())
            .collect();
        let mut found = vec![false; shape.dim];
        let extractors = channel_names
            .iter()
            .map(|channel| channel_extractor(&payload, channel, &mut found))
            .collect::<Result<Vec<_>, _>>()?;
        if let Some(i) = found.iter().position(|&f| !f) {
            return Err(ModelFileError::Inconsistent(format!(
                "selected feature `{}` is not produced by the extractor",
                payload.selected_features[i]
            )));
        }
        let class_names = payload.classes.iter().map(|c| c.name.clone()).collect();
        Ok(Self {
            payload,
            extractors,
            channel_names,
            class_names,
            healthy: shape.healthy,
        })
    }

    /// Parses a model file's bytes, checking format, version, length, checksum, that the parts
    /// fit together and the feature fingerprint.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, ModelFileError> {
        Self::from_payload(model_file::decode(bytes)?)
    }

    /// The model file's bytes (header line, payload, newline).
    pub fn to_bytes(&self) -> Vec<u8> {
        model_file::encode(&self.payload)
    }

    /// Model name.
    pub fn name(&self) -> &str {
        &self.payload.name
    }

    /// Model version (unique per trained model).
    pub fn version(&self) -> &str {
        &self.payload.version
    }

    /// Name and version, as a response or a report names the model.
    pub fn model_ref(&self) -> ModelRef {
        ModelRef {
            name: self.name().to_owned(),
            version: self.version().to_owned(),
        }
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
            gearbox: match p.training.config.recordings {
                Some(_) => None,
                None => p.training.config.resolved_gearbox().ok(),
            },
            metrics: p.metrics.clone(),
            healthy_only: p.healthy_only.as_ref().map(|h| h.summary.clone()),
        }
    }

    /// What a request must provide.
    pub fn input_contract(&self) -> &InputContract {
        &self.payload.input_contract
    }

    /// Window accuracy over all classes on the runs held out from training (the quality gate);
    /// for a healthy-only model, the share of held-out healthy windows that did not alarm (or
    /// of the out-of-fold ones, without held-out healthy data).
    pub fn held_out_accuracy(&self) -> f64 {
        match self.healthy_only() {
            Some(h) => {
                let s = &h.summary;
                1.0 - s
                    .held_out
                    .window_false_alarm_rate
                    .unwrap_or(s.out_of_fold_false_alarm_rate)
            }
            None => self.payload.metrics.held_out.window_accuracy,
        }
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
    /// when the model averages records but this one is too short to be averaged. A record
    /// whose speed drifts ([`PreparedRecord::drift`]) is order-tracked; empty if it could not be.
    pub fn prepare_record(
        &self,
        record: &mut PreparedRecord,
        rate: crate::features::SampleRate,
    ) -> Vec<ChannelNoise> {
        if !self.payload.feature_config.synchronous_average {
            return Vec::new();
        }
        let mut noise = Vec::with_capacity(self.extractors.len());
        // The channels are averaged in place below: their spectra no longer describe them.
        let spectra = std::mem::take(&mut record.spectra);
        for (c, (ce, channel)) in self
            .extractors
            .iter()
            .zip(record.channels.iter_mut())
            .enumerate()
        {
            let spectrum = spectra.get(c).map(std::slice::from_ref).unwrap_or_default();
            let prepare = if record.drift.is_some() {
                FeatureExtractor::prepare_record_tracked
            } else {
                FeatureExtractor::prepare_record_with_spectra
            };
            match prepare(
                &ce.extractor,
                std::slice::from_mut(channel),
                rate,
                record.shaft_speed_hz,
                spectrum,
            ) {
                Some(n) => noise.extend(n),
                None => break,
            }
        }
        if noise.len() == self.extractors.len() {
            // A drifting record's mean speed differs from its comb's by design (its warning
            // says so).
            let steady = record.drift.is_none();
            if let (Some(given), Some(first), true) = (record.shaft_speed_hz, noise.first(), steady)
            {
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

    /// The detector of a healthy-only model (`None` for a classifier).
    pub fn healthy_only(&self) -> Option<&HealthyOnlyModel> {
        self.payload.healthy_only.as_ref()
    }

    /// Anomaly score of one standardised selected-feature vector (healthy-only models; `None`
    /// for a classifier).
    pub fn anomaly_score(&self, x: &[f64]) -> Option<f64> {
        self.healthy_only().map(|h| h.scorer.score(x))
    }

    /// Whether a standardised feature vector lies outside the training range widened by
    /// [`RANGE_MARGIN_SPANS`] of its span on each side (the model then extrapolates).
    pub fn outside_training_range(&self, x: &[f64]) -> bool {
        self.range_excess(x).outside
    }

    /// How a standardised feature vector lies against the training range, in one pass: whether
    /// it is outside ([`Self::outside_training_range`]), and the feature furthest beyond its
    /// range, in spans of that range (0 inside it; infinite off a feature that was constant
    /// over the training).
    pub fn range_excess(&self, x: &[f64]) -> RangeExcess {
        let mut furthest = RangeExcess::default();
        for (feature, (v, [lo, hi])) in x.iter().zip(&self.payload.training_range).enumerate() {
            let margin = RANGE_MARGIN_SPANS * (hi - lo);
            furthest.outside |= *v < lo - margin || *v > hi + margin;
            let (below, above) = (lo - v, v - hi);
            let spans = match below.max(above) {
                d if d <= 0.0 => 0.0,
                d if hi > lo => d / (hi - lo),
                _ => f64::INFINITY,
            };
            if spans > furthest.spans {
                furthest.spans = spans;
                furthest.feature = feature;
                furthest.above = above > below;
            }
        }
        furthest
    }

    /// Class probabilities and depth of one standardised selected-feature vector. A
    /// healthy-only model has no classifier: diagnosis asks [`Self::anomaly_score`] instead,
    /// and evaluation and the gate route around it; here it gives its one class.
    pub fn predict_features(&self, x: &[f64]) -> WindowPrediction {
        let Some(c) = &self.payload.classifier else {
            return WindowPrediction {
                probabilities: vec![1.0],
                depth_mm: 0.0,
            };
        };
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

/// The extractor of one contract channel: only the feature sets its selected features come
/// from, and where each of them lands in the selected vector (marked in `found`).
fn channel_extractor(
    payload: &ModelPayload,
    channel: &str,
    found: &mut [bool],
) -> Result<ChannelExtractor, ModelFileError> {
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
        return Err(ModelFileError::Inconsistent(format!(
            "contract channel `{channel}` has no selected feature"
        )));
    }
    let extractor = FeatureConfig {
        sets,
        ..payload.feature_config.clone()
    }
    .build()
    .map_err(|e| ModelFileError::Inconsistent(format!("feature configuration: {e}")))?;
    let names = extractor.feature_names_for(&[channel], sets.indicators);
    let mut picks = Vec::new();
    for (to, f) in payload.selected_features.iter().enumerate() {
        if let Some(from) = names.iter().position(|n| n == f) {
            picks.push((from, to));
            found[to] = true;
        }
    }
    let wanted: Vec<&str> = picks
        .iter()
        .map(|&(from, _)| names[from].as_str())
        .collect();
    let extractor = extractor.computing_only(channel, &wanted);
    Ok(ChannelExtractor { extractor, picks })
}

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
    use super::*;

    #[test]
    fn model_is_send_and_sync() {
        fn assert_send_sync<T: Send + Sync>() {}
        assert_send_sync::<super::DiagnosisModel>();
    }

    /// The default model with its first two features' ranges set to [0, 2] and [1, 1].
    fn with_ranges() -> DiagnosisModel {
        let mut payload = crate::learn::default_model().payload().clone();
        payload.training_range[0] = [0.0, 2.0];
        payload.training_range[1] = [1.0, 1.0];
        DiagnosisModel::from_payload_unchecked(payload).unwrap()
    }

    #[test]
    fn range_excess_is_the_furthest_feature_in_spans_of_its_range() {
        let model = with_ranges();
        let inside = {
            let mut x: Vec<f64> = model
                .payload()
                .training_range
                .iter()
                .map(|r| r[0])
                .collect();
            x[0] = 1.0;
            x
        };
        assert_eq!(model.range_excess(&inside), RangeExcess::default());
        assert!(!model.outside_training_range(&inside));
        // 0.3 below feature 0's range of span 2: 0.15 of its span, outside by the warning's
        // measure (0.1) but not far (0.25).
        let mut x = inside.clone();
        x[0] = -0.3;
        let e = model.range_excess(&x);
        assert_eq!((e.feature, e.above), (0, false));
        assert!((e.spans - 0.15).abs() < 1e-12, "{e:?}");
        assert!(model.outside_training_range(&x));
        // 0.6 above it: 0.3 spans, further than the first.
        x[0] = 2.6;
        let e = model.range_excess(&x);
        assert_eq!((e.feature, e.above), (0, true));
        assert!((e.spans - 0.3).abs() < 1e-12, "{e:?}");
        // Off a feature constant over the training: infinitely far, and the furthest.
        x[1] = 1.0 + 1e-9;
        let e = model.range_excess(&x);
        assert_eq!((e.feature, e.above, e.spans), (1, true, f64::INFINITY));
    }
}
