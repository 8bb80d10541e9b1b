//! Diagnosis: the request and response shapes of `POST /diagnose` and the code path behind them.
//!
//! The last step of the data flow: a request is checked against the model's input contract
//! ([`super::contract`]), cut into windows, each window goes through the feature extractor, the
//! scaler, the one-vs-one SVMs with calibrated probabilities and the depth regressor; the windows
//! of a record are then combined. The service and `gearbox-diag diagnose` both call
//! [`DiagnosisModel::diagnose_body`], so they share one format and one code path.
//!
//! Combining windows: the record's class probabilities are the normalised geometric mean of the
//! windows' (the mean of log-probabilities, as if windows were independent evidence, but without
//! the overconfidence of the plain product). The verdict is `cracked` when the probability of the
//! healthy class is below one half; the class is then the most probable cracked class, so verdict
//! and class never disagree. The crack depth is the median of the windows' depth estimates (0 for
//! a healthy verdict).

use std::cell::RefCell;
use std::collections::BTreeMap;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::model_file::DiagnosisModel;
use crate::features::{ExtractScratch, SampleRate, Window};

/// Most records in one batch request.
pub const MAX_BATCH_RECORDS: usize = 1000;

/// One sensor channel of a request.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChannelRecord {
    /// Channel name, e.g. `pinion_y`.
    pub name: String,
    /// Measured quantity, e.g. `acceleration`.
    pub quantity: String,
    /// Unit of the samples, e.g. `m/s^2`.
    pub unit: String,
    /// The samples, equally spaced at the request's sample rate.
    pub samples: Vec<f64>,
}

/// One record to diagnose: simultaneous channels at one sample rate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DiagnoseRequest {
    /// Sample rate of every channel, Hz.
    #[serde(default)]
    pub sample_rate_hz: Option<f64>,
    /// Pinion (input) shaft speed, Hz, if known.
    #[serde(default)]
    pub shaft_speed_hz: Option<f64>,
    /// The channels.
    pub channels: Vec<ChannelRecord>,
}

/// The body of `POST /diagnose`: one record, or `{"records": [...]}`.
///
/// Parsed in one pass through [`RawBody`], which knows every field of both shapes, so unknown
/// fields are rejected and a body that mixes the shapes gets a message saying so.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged, try_from = "RawBody")]
pub enum DiagnoseBody {
    /// Several records, diagnosed independently.
    Batch {
        /// The records.
        records: Vec<DiagnoseRequest>,
    },
    /// One record.
    Single(DiagnoseRequest),
}

/// Both body shapes at once, for [`DiagnoseBody`]'s deserialisation.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawBody {
    #[serde(default)]
    records: Option<Vec<DiagnoseRequest>>,
    #[serde(default)]
    sample_rate_hz: Option<f64>,
    #[serde(default)]
    shaft_speed_hz: Option<f64>,
    #[serde(default)]
    channels: Option<Vec<ChannelRecord>>,
}

impl TryFrom<RawBody> for DiagnoseBody {
    type Error = String;

    fn try_from(raw: RawBody) -> Result<Self, String> {
        match raw {
            RawBody {
                records: Some(records),
                sample_rate_hz: None,
                shaft_speed_hz: None,
                channels: None,
            } => Ok(DiagnoseBody::Batch { records }),
            RawBody {
                records: None,
                sample_rate_hz,
                shaft_speed_hz,
                channels: Some(channels),
            } => Ok(DiagnoseBody::Single(DiagnoseRequest {
                sample_rate_hz,
                shaft_speed_hz,
                channels,
            })),
            RawBody {
                records: Some(_), ..
            } => Err(
                "a batch body has only `records`; put sample_rate_hz, shaft_speed_hz and \
                      channels inside each record"
                    .to_owned(),
            ),
            _ => Err("missing field `channels` (or `records` for a batch)".to_owned()),
        }
    }
}

/// The answer to a [`DiagnoseBody`]: one response, or `{"results": [...]}` in record order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum DiagnoseReply {
    /// Responses of a batch, in record order.
    Batch {
        /// One response per record.
        results: Vec<DiagnoseResponse>,
    },
    /// Response to a single record.
    Single(DiagnoseResponse),
}

/// The diagnosis of one window of a record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WindowResult {
    /// Window index within the record (0-based).
    pub index: usize,
    /// Start of the window, s from the record's first sample (if the rate is known).
    pub start_s: Option<f64>,
    /// `healthy` or `cracked`.
    pub verdict: String,
    /// Most probable class (consistent with the verdict).
    pub class: String,
    /// Estimated crack depth, mm (0 for a healthy verdict).
    pub crack_depth_mm: f64,
    /// Calibrated probability of every class.
    pub probabilities: BTreeMap<String, f64>,
}

/// Name and version of the model that answered.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ModelRef {
    /// Model name.
    pub name: String,
    /// Model version (unique per trained model).
    pub version: String,
}

/// Where the time went.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Timing {
    /// Windows diagnosed.
    pub windows: usize,
    /// Time in validation, conversion and feature extraction, microseconds.
    pub feature_us: u64,
    /// Time in scaling, SVMs and combination, microseconds.
    pub predict_us: u64,
}

/// The diagnosis of one record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DiagnoseResponse {
    /// `healthy` or `cracked`.
    pub verdict: String,
    /// Most probable class (consistent with the verdict).
    pub class: String,
    /// Estimated crack depth, mm (0 for a healthy verdict).
    pub crack_depth_mm: f64,
    /// Calibrated class probabilities of the whole record.
    pub probabilities: BTreeMap<String, f64>,
    /// Per-window results.
    pub windows: Vec<WindowResult>,
    /// The model that answered.
    pub model: ModelRef,
    /// Timing.
    pub timing: Timing,
    /// Notes: ignored channels or samples, resampling, operating point outside training.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
}

/// Why a request cannot be diagnosed: always the client's input, with what the model needs.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DiagnoseError {
    /// The request has no channels.
    #[error("the request has no channels; the model needs {needed}")]
    NoChannels {
        /// The input contract, described.
        needed: String,
    },
    /// A channel the model needs is absent.
    #[error("channel `{channel}` is missing; the model needs {needed}")]
    MissingChannel {
        /// The missing channel.
        channel: String,
        /// The input contract, described.
        needed: String,
    },
    /// Two channels share a name.
    #[error("channel `{0}` appears twice")]
    DuplicateChannel(String),
    /// A channel measures another quantity than the model was trained on.
    #[error("channel `{channel}` has quantity `{got}`; the model needs `{expected}`")]
    WrongQuantity {
        /// The channel.
        channel: String,
        /// What the request says.
        got: String,
        /// What the model needs.
        expected: String,
    },
    /// A channel's unit is not one the model can convert from.
    #[error("channel `{channel}` has unit `{got}`; the model needs `{expected}` (accepted: {})", accepted.join(", "))]
    WrongUnit {
        /// The channel.
        channel: String,
        /// What the request says.
        got: String,
        /// The model's unit.
        expected: String,
        /// Units converted automatically.
        accepted: Vec<String>,
    },
    /// The request has no sample rate but the model needs one.
    #[error("sample_rate_hz is missing; the model needs {expected_hz} Hz")]
    MissingSampleRate {
        /// The model's rate.
        expected_hz: f64,
    },
    /// The sample rate is neither the model's nor an integer multiple of it.
    #[error("sample rate {got_hz} Hz cannot be used; the model needs {expected_hz} Hz or an integer multiple of it up to {max_multiple}x")]
    UnsupportedSampleRate {
        /// The request's rate.
        got_hz: f64,
        /// The model's rate.
        expected_hz: f64,
        /// Largest multiple that is decimated.
        max_multiple: usize,
    },
    /// The model uses gear indicators, which need the shaft speed.
    #[error("shaft_speed_hz is missing; the model needs {needed}")]
    MissingShaftSpeed {
        /// The input contract, described.
        needed: String,
    },
    /// The shaft speed is not plausible.
    #[error("shaft speed {shaft_speed_hz} Hz is not usable: it must be finite, from 0.1 to 1000 Hz, and put the mesh frequency (19 x speed) below Nyquist")]
    BadShaftSpeed {
        /// The request's speed.
        shaft_speed_hz: f64,
    },
    /// The record is shorter than one window.
    #[error("channel `{channel}` has {samples} samples; the model needs at least {needed} (one window{})", needed_s.map(|s| format!(" of {s} s")).unwrap_or_default())]
    TooShort {
        /// The channel.
        channel: String,
        /// Samples given.
        samples: usize,
        /// Samples needed at the request's rate.
        needed: usize,
        /// Window length, s.
        needed_s: Option<f64>,
    },
    /// Channels of one record differ in length.
    #[error("channel `{channel}` has {len} samples but channel `{first}` has {expected}; all channels of a record must be equally long")]
    LengthMismatch {
        /// The first channel.
        first: String,
        /// Its length.
        expected: usize,
        /// The offending channel.
        channel: String,
        /// Its length.
        len: usize,
    },
    /// A sample is NaN or infinite.
    #[error("channel `{channel}`: sample {index} is not a finite number")]
    NonFinite {
        /// The channel.
        channel: String,
        /// Index of the first bad sample.
        index: usize,
    },
    /// A channel is longer than accepted.
    #[error("channel `{channel}` has {samples} samples; at most {max} are accepted per channel")]
    TooManySamples {
        /// The channel.
        channel: String,
        /// Samples given.
        samples: usize,
        /// Limit.
        max: usize,
    },
    /// A batch has no records, or too many.
    #[error("a batch needs 1 to {max} records, got {got}")]
    BatchSize {
        /// Records given.
        got: usize,
        /// Limit.
        max: usize,
    },
    /// One record of a batch failed.
    #[error("record {index}: {source}")]
    InRecord {
        /// Index of the record in the batch.
        index: usize,
        /// What is wrong with it.
        source: Box<DiagnoseError>,
    },
}

thread_local! {
    /// Feature scratch reused by every diagnosis on this thread (no allocation per window).
    static SCRATCH: RefCell<(ExtractScratch, Vec<f64>)> = RefCell::new(Default::default());
}

/// The model's output for one window, before class names are attached.
#[derive(Debug, Clone, PartialEq)]
pub struct WindowPrediction {
    /// Calibrated probability per class, in the model's class order.
    pub probabilities: Vec<f64>,
    /// Depth estimate, mm (whatever the class).
    pub depth_mm: f64,
}

impl DiagnosisModel {
    /// Diagnoses a single record or a batch (the whole of `POST /diagnose`).
    pub fn diagnose_body(&self, body: &DiagnoseBody) -> Result<DiagnoseReply, DiagnoseError> {
        match body {
            DiagnoseBody::Single(r) => Ok(DiagnoseReply::Single(self.diagnose(r)?)),
            DiagnoseBody::Batch { records } => {
                if records.is_empty() || records.len() > MAX_BATCH_RECORDS {
                    return Err(DiagnoseError::BatchSize {
                        got: records.len(),
                        max: MAX_BATCH_RECORDS,
                    });
                }
                let results = records
                    .iter()
                    .enumerate()
                    .map(|(index, r)| {
                        self.diagnose(r).map_err(|e| DiagnoseError::InRecord {
                            index,
                            source: Box::new(e),
                        })
                    })
                    .collect::<Result<_, _>>()?;
                Ok(DiagnoseReply::Batch { results })
            }
        }
    }

    /// Diagnoses one record: every whole window, then the windows combined.
    pub fn diagnose(&self, request: &DiagnoseRequest) -> Result<DiagnoseResponse, DiagnoseError> {
        let t0 = Instant::now();
        let contract = self.input_contract();
        let mut record = contract.prepare(request)?;
        let rate = SampleRate::from_option(contract.sample_rate_hz)
            .expect("the contract's rate was checked when the model was loaded");
        let noise = self.prepare_record(&mut record, rate);
        let n = contract.window_samples;
        let names = self.channel_names();
        let mut features: Vec<Vec<f64>> = Vec::with_capacity(record.windows);
        SCRATCH.with(|cell| {
            let (scratch, out) = &mut *cell.borrow_mut();
            for w in 0..record.windows {
                let slices: Vec<(&str, &[f64])> = names
                    .iter()
                    .zip(&record.channels)
                    .map(|(name, s)| (name.as_str(), &s[w * n..(w + 1) * n]))
                    .collect();
                let window = Window::new(&slices, rate, 1)
                    .expect("prepare() checked lengths, names and finiteness");
                features.push(self.selected_features_in_record(
                    &window,
                    record.shaft_speed_hz,
                    &noise,
                    scratch,
                    out,
                ));
            }
        });
        let t1 = Instant::now();
        let predictions: Vec<WindowPrediction> =
            features.iter().map(|f| self.predict_features(f)).collect();
        let mut warnings = record.warnings;
        let outside = features
            .iter()
            .filter(|f| self.outside_training_range(f))
            .count();
        if outside > 0 {
            warnings.push(format!(
                "{outside} of {} windows have features outside the range the model was trained \
                 on (more noise than trained, or another operating point); the verdict is \
                 unreliable",
                features.len()
            ));
        }
        let response = self.combine(&predictions, &warnings, contract.window_s);
        let t2 = Instant::now();
        Ok(DiagnoseResponse {
            timing: Timing {
                windows: predictions.len(),
                feature_us: (t1 - t0).as_micros() as u64,
                predict_us: (t2 - t1).as_micros() as u64,
            },
            ..response
        })
    }

    /// Turns per-window predictions into the record's response (timing left at zero).
    fn combine(
        &self,
        predictions: &[WindowPrediction],
        warnings: &[String],
        window_s: Option<f64>,
    ) -> DiagnoseResponse {
        let classes = self.class_names();
        let per_window: Vec<&[f64]> = predictions
            .iter()
            .map(|p| p.probabilities.as_slice())
            .collect();
        let record_p = combine_windows(&per_window, classes.len());
        let median = median(predictions.iter().map(|p| p.depth_mm).collect());
        let (verdict, class, depth) = self.decide(&record_p, median);
        let windows = predictions
            .iter()
            .enumerate()
            .map(|(index, p)| {
                let (verdict, class, depth) = self.decide(&p.probabilities, p.depth_mm);
                WindowResult {
                    index,
                    start_s: window_s.map(|s| s * index as f64),
                    verdict,
                    class,
                    crack_depth_mm: depth,
                    probabilities: named(classes, &p.probabilities),
                }
            })
            .collect();
        DiagnoseResponse {
            verdict,
            class,
            crack_depth_mm: depth,
            probabilities: named(classes, &record_p),
            windows,
            model: ModelRef {
                name: self.name().to_owned(),
                version: self.version().to_owned(),
            },
            timing: Timing {
                windows: 0,
                feature_us: 0,
                predict_us: 0,
            },
            warnings: warnings.to_vec(),
        }
    }

    /// Verdict, class and depth from class probabilities (see the module docs).
    fn decide(&self, probabilities: &[f64], depth_mm: f64) -> (String, String, f64) {
        let healthy = self.healthy_class();
        let classes = self.class_names();
        let (class, _) = super::evaluate::decide_class(probabilities, healthy);
        if class == healthy {
            ("healthy".to_owned(), classes[healthy].clone(), 0.0)
        } else {
            ("cracked".to_owned(), classes[class].clone(), depth_mm)
        }
    }
}

/// The record's class probabilities: the normalised geometric mean of the windows'.
pub fn combine_windows(windows: &[&[f64]], classes: usize) -> Vec<f64> {
    if windows.is_empty() {
        return vec![1.0 / classes as f64; classes];
    }
    let mut log_mean = vec![0.0; classes];
    for p in windows {
        for (m, &q) in log_mean.iter_mut().zip(p.iter()) {
            *m += q.max(1e-12).ln() / windows.len() as f64;
        }
    }
    let max = log_mean.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let mut out: Vec<f64> = log_mean.iter().map(|m| (m - max).exp()).collect();
    let total: f64 = out.iter().sum();
    out.iter_mut().for_each(|p| *p /= total);
    out
}

/// Median of a list (0 for an empty one).
pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => 0.0,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

fn named(classes: &[String], p: &[f64]) -> BTreeMap<String, f64> {
    classes.iter().cloned().zip(p.iter().copied()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn body_parses_single_and_batch_and_rejects_unknown_fields() {
        let one = r#"{"sample_rate_hz": 20000, "channels": [{"name": "pinion_y",
            "quantity": "acceleration", "unit": "m/s^2", "samples": [0.1, 0.2]}]}"#;
        assert!(matches!(
            serde_json::from_str::<DiagnoseBody>(one).unwrap(),
            DiagnoseBody::Single(_)
        ));
        let batch = format!(r#"{{"records": [{one}, {one}]}}"#);
        match serde_json::from_str::<DiagnoseBody>(&batch).unwrap() {
            DiagnoseBody::Batch { records } => assert_eq!(records.len(), 2),
            other => panic!("{other:?}"),
        }
        let unknown = r#"{"channels": [], "sampel_rate_hz": 1}"#;
        assert!(serde_json::from_str::<DiagnoseBody>(unknown).is_err());
    }
}
