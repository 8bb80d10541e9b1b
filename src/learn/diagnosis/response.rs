//! The response side of `POST /diagnose`: the verdict of each record and of each window.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::learn::physics_opinion::PhysicsOpinion;

/// The diagnosis of a record or a window: serialised as `"healthy"`, `"cracked"` or (from a
/// healthy-only model, which has never seen a crack) `"anomalous"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// The healthy class is at least as probable as all cracked classes together.
    Healthy,
    /// A cracked class; the response names which.
    Cracked,
    /// A healthy-only model's alarm: unlike the healthy data it learnt, cause unknown.
    Anomalous,
}

impl Verdict {
    /// The serialised name (`healthy` or `cracked`), also the metrics label.
    pub fn as_str(self) -> &'static str {
        match self {
            Verdict::Healthy => "healthy",
            Verdict::Cracked => "cracked",
            Verdict::Anomalous => "anomalous",
        }
    }
}

impl std::fmt::Display for Verdict {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl PartialEq<&str> for Verdict {
    fn eq(&self, other: &&str) -> bool {
        self.as_str() == *other
    }
}

/// The answer to a [`DiagnoseBody`](super::DiagnoseBody): one response, or `{"results": [...]}` in record order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum DiagnoseReply {
    /// Responses of a batch, in record order.
    Batch {
        /// One response per record.
        results: Vec<DiagnoseResponse>,
    },
    /// Response to a single record.
    Single(Box<DiagnoseResponse>),
}

/// A healthy-only model's score of a window or a record, against its alarm threshold.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Anomaly {
    /// Anomaly score (higher is farther from the healthy data; a record's is the median of its
    /// windows').
    pub score: f64,
    /// The model's alarm threshold.
    pub threshold: f64,
    /// `score > threshold`.
    pub alarm: bool,
    /// For an alarmed record of a model trained on a simulated gearbox: whether the anomaly
    /// points the way a root crack of that gearbox moves the features.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub physics: Option<PhysicsOpinion>,
}

/// The diagnosis of one window of a record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WindowResult {
    /// Window index within the record (0-based).
    pub index: usize,
    /// Start of the window, s from the record's first sample (if the rate is known).
    pub start_s: Option<f64>,
    /// `healthy`, `cracked` or `anomalous`.
    pub verdict: Verdict,
    /// Most probable class (consistent with the verdict; a healthy-only model's verdict).
    pub class: String,
    /// Estimated crack depth, mm (0 for a healthy verdict and from a healthy-only model).
    pub crack_depth_mm: f64,
    /// Calibrated probability of every class (empty from a healthy-only model).
    pub probabilities: BTreeMap<String, f64>,
    /// A healthy-only model's score and alarm (absent for a classifier).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub anomaly: Option<Anomaly>,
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
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Timing {
    /// Windows diagnosed.
    pub windows: usize,
    /// Time in validation, conversion and feature extraction, microseconds.
    pub feature_us: u64,
    /// Time in scaling, SVMs and combination, microseconds.
    pub predict_us: u64,
}

/// Where the shaft speed a record was diagnosed at came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SpeedSource {
    /// The request's `shaft_speed_hz`, which the record's mesh lines confirmed.
    Given,
    /// The request's speed, corrected (by at most 0.5 %) to the record's mesh lines.
    Refined,
    /// Read from the record's mesh lines (no speed given, or the given one too far off).
    Estimated,
    /// The request's tachometer channel, refined to the mesh lines.
    Tachometer,
}

/// The shaft speed a record was diagnosed at, and where it came from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ShaftSpeed {
    /// The pinion shaft speed used, Hz (the mean over the channels when each was refined).
    pub hz: f64,
    /// Where it came from.
    pub source: SpeedSource,
    /// The request's `shaft_speed_hz`, if any.
    pub given_hz: Option<f64>,
    /// How the speed drifted within the record, when it did by more than a steady record's
    /// spread: the record was then averaged at uniform shaft angle (order tracking), and `hz`
    /// is its mean speed. Absent for a steady record.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drift: Option<SpeedDrift>,
}

/// A speed that changed within a record, measured from the mesh lines of its parts.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SpeedDrift {
    /// Parts the record was cut into.
    pub parts: usize,
    /// The slowest part's speed, Hz.
    pub lowest_hz: f64,
    /// The fastest part's speed, Hz.
    pub highest_hz: f64,
}

impl SpeedDrift {
    /// The parts' spread, relative to the slowest.
    pub fn relative(&self) -> f64 {
        self.highest_hz / self.lowest_hz - 1.0
    }
}

/// The diagnosis of one record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DiagnoseResponse {
    /// `healthy`, `cracked` or `anomalous`.
    pub verdict: Verdict,
    /// Most probable class (consistent with the verdict; a healthy-only model's verdict).
    pub class: String,
    /// Estimated crack depth, mm (0 for a healthy verdict and from a healthy-only model).
    pub crack_depth_mm: f64,
    /// Calibrated class probabilities of the whole record (empty from a healthy-only model).
    pub probabilities: BTreeMap<String, f64>,
    /// A healthy-only model's score and alarm for the record (absent for a classifier).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub anomaly: Option<Anomaly>,
    /// Per-window results.
    pub windows: Vec<WindowResult>,
    /// The shaft speed used (`null` when none was needed or known: a model that uses no speed,
    /// or one in per-sample units without a given speed).
    #[serde(default)]
    pub shaft_speed: Option<ShaftSpeed>,
    /// The model that answered.
    pub model: ModelRef,
    /// Timing.
    pub timing: Timing,
    /// Notes: ignored channels or samples, resampling, operating point outside training.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
    /// Estimated SNR per sample of the noisiest channel the model averaged, dB: its
    /// shaft-synchronous part over the rest ([`super::noise`]); absent when it averages none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub snr_db: Option<f64>,
    /// The same channel's SNR once averaged over the record's revolutions, dB: what the
    /// features see; below [`super::noise::NOISY_AVERAGED_SNR_DB`] the record is warned noisy.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub averaged_snr_db: Option<f64>,
}
