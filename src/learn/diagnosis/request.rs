//! The request side of `POST /diagnose`: one record or a batch, and why one is refused.
//!
//! Parsed from JSON by serde (the body's two shapes in one pass), then checked against the
//! model's [`InputContract`](super::contract::InputContract) in [`super::contract`].

use serde::{Deserialize, Serialize};

use crate::features::speed::SpeedError;

/// Most records in one batch request.
pub const MAX_BATCH_RECORDS: usize = 1000;

/// Margin, in spans of a feature's training range, beyond which a window counts as outside
/// the training: the warning's measure, and the refusal's at a speed read from the record or
/// given outside the trained speeds.
pub const RANGE_MARGIN_SPANS: f64 = 0.1;

/// Margin, in spans of a feature's training range, beyond which a window counts as far
/// outside the training ([`DiagnoseError::UnlikeTraining`]). At it, every record of a DAQ
/// without an anti-alias filter is refused, 2 of 800 through other filters (at 5 dB) and none
/// of the recipe's own test records (docs/evaluation.md, section 8, "Another acquisition
/// chain").
pub const FAR_MARGIN_SPANS: f64 = 0.25;

/// Fewest training runs whose range [`DiagnoseError::UnlikeTraining`] trusts. A fresh run drawn
/// as the training's were lies beyond the range of n runs in a given feature with a chance of up
/// to 2 / (n + 1), whatever the distribution, and in one of d features up to d times that: a
/// small model's range (a plant's first, a test's tiny recipe) leaves out records of its own
/// kind, which then only warn.
pub const MIN_RANGE_RUNS: usize = 100;

/// One sensor channel of a request.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChannelRecord {
    /// Channel name, e.g. `pinion_y`.
    pub name: String,
    /// Measured quantity, e.g. `acceleration`; `tachometer` for a once-per-revolution pulse
    /// channel (any unit), which gives the shaft speed.
    pub quantity: String,
    /// Unit of the samples, e.g. `m/s^2`.
    pub unit: String,
    /// The samples, equally spaced at the request's sample rate: a JSON array, or base64 of
    /// little-endian doubles ([`super::samples`]); written as an array.
    #[serde(deserialize_with = "super::samples::deserialize")]
    pub samples: Vec<f64>,
}

/// One record to diagnose: simultaneous channels at one sample rate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DiagnoseRequest {
    /// Sample rate of every channel, Hz.
    #[serde(default)]
    pub sample_rate_hz: Option<f64>,
    /// Pinion (input) shaft speed, Hz, if known (read from the record otherwise; a given speed
    /// far from the record's is corrected).
    #[serde(default)]
    pub shaft_speed_hz: Option<f64>,
    /// The channels.
    pub channels: Vec<ChannelRecord>,
}

/// The body of `POST /diagnose`: one record, or `{"records": [...]}`.
///
/// Parsed in one pass through `RawBody`, which knows every field of both shapes, so unknown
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
    /// The sample rate is not the model's, nor a higher one it can be brought down from.
    #[error("sample rate {got_hz} Hz cannot be used; the model needs {expected_hz} Hz or a higher rate up to {max_ratio}x whose ratio to it is an integer or a fraction down/up with up at most {max_up} and down at most {max_down}, such as 1.28x (25600 Hz for a 20000 Hz model) or 2.205x")]
    UnsupportedSampleRate {
        /// The request's rate.
        got_hz: f64,
        /// The model's rate.
        expected_hz: f64,
        /// Largest ratio that is brought down.
        max_ratio: usize,
        /// Largest `up` of a fractional ratio.
        max_up: usize,
        /// Largest `down`.
        max_down: usize,
    },
    /// The model needs the shaft speed and cannot read it from the record (it works in
    /// per-sample units, or knows no trained speed range to search).
    #[error("shaft_speed_hz is missing; the model needs {needed}")]
    MissingShaftSpeed {
        /// The input contract, described.
        needed: String,
    },
    /// The shaft speed is not plausible.
    #[error("shaft speed {shaft_speed_hz} Hz is not usable: it must be finite, from 0.1 to 1000 Hz, and put the mesh frequency ({pinion_teeth} x speed) below Nyquist")]
    BadShaftSpeed {
        /// The request's speed.
        shaft_speed_hz: f64,
        /// Teeth of the pinion the model was trained on (its mesh frequency is this many times
        /// the shaft speed).
        pinion_teeth: u32,
    },
    /// The shaft speed cannot be read from the record: no comb of mesh lines stands credibly
    /// above the noise where the speed was searched (a wrong sensor, a wrong given speed's
    /// neighbourhood, or no gear in the record), or the lines found are those of a shaft
    /// faster than the searched range ([`SpeedError::SubMultiple`]); a verdict at a guessed
    /// speed would be a guess.
    #[error(
        "{reason}; the record's shaft speed cannot be read from its mesh lines, so no \
             verdict is given (send shaft_speed_hz or a tachometer channel if the gear is \
             really there, or check the sensor)"
    )]
    NoMeshLine {
        /// What the search found.
        reason: SpeedError,
    },
    /// The shaft speed changes within the record: the mesh lines of its parts (up to four, of at
    /// least [`super::speed::MIN_DRIFT_PART_S`]) give speeds further apart than
    /// [`super::speed::MAX_TRACKED_DRIFT`] (or than [`super::speed::MAX_SPEED_DRIFT`] for a
    /// model without the synchronous average, which cannot order-track). The plain average
    /// assumes one speed; on a drifting record it smears the mesh lines, and a healthy gearbox
    /// reads cracked.
    #[error(
        "the shaft speed changes within the record: the mesh lines of its {parts} parts give \
         {lowest_hz:.4} to {highest_hz:.4} Hz ({drift_percent:.2} % apart, more than the \
         {limit_percent} % this model can average over); no verdict is given, since one from a \
         smeared average could be confidently wrong: send a stretch at a steadier speed, or a \
         shorter record"
    )]
    SpeedDrift {
        /// Parts the record was cut into.
        parts: usize,
        /// The slowest part's speed, Hz.
        lowest_hz: f64,
        /// The fastest part's speed, Hz.
        highest_hz: f64,
        /// Their difference, % of the slowest.
        drift_percent: f64,
        /// The limit, %.
        limit_percent: f64,
    },
    /// The speed drifts within the record and order tracking could not follow it: no channel
    /// could be tracked, or the tracked mean speed disagrees with the record's mesh lines (the
    /// search then took a wrong comb of lines, and any verdict would rest on a wrong speed).
    #[error(
        "the shaft speed changes within the record (the mesh lines of its {parts} parts give \
         {lowest_hz:.4} to {highest_hz:.4} Hz) and it could not be followed at uniform shaft \
         angle: {reason}; no verdict is given, since one at a wrong speed could be confidently \
         wrong: send shaft_speed_hz, a tachometer channel, or a stretch at a steadier speed"
    )]
    SpeedNotTracked {
        /// Parts the record was cut into.
        parts: usize,
        /// The slowest part's speed, Hz.
        lowest_hz: f64,
        /// The fastest part's speed, Hz.
        highest_hz: f64,
        /// Why tracking failed.
        reason: String,
    },
    /// The speed was read from the record (none given, or the given one too far off), and at
    /// that speed most windows' features lie outside everything the model was trained on: the
    /// search most likely took a comb of lines at a multiple or fraction of the true speed (a
    /// healthy 16 Hz record outside the searched range read at 32 Hz came back cracked).
    #[error(
        "the shaft speed read from the record, {shaft_speed_hz:.4} Hz, is not credible: at it \
         {outside} of {windows} windows have features outside the range the model was \
         trained on, as when the mesh lines were taken at a multiple or fraction of the true \
         speed (or the record is noisier, or its fault other, than anything trained); no \
         verdict is given at a speed that may be wrong: send the shaft speed within 0.5 % \
         (shaft_speed_hz) or a tachometer channel"
    )]
    SpeedNotCredible {
        /// The estimated speed, Hz.
        shaft_speed_hz: f64,
        /// Windows outside the training range.
        outside: usize,
        /// Windows in the record.
        windows: usize,
    },
    /// The speed the record is read at lies more than [`MAX_SPEED_EXTRAPOLATION`] outside the
    /// speeds the model was trained on, whatever its windows look like: healthy records of a
    /// plant 3-5 % slower than the default model's 25-35 Hz came back cracked with most of
    /// their windows inside the training range (docs/evaluation.md section 8, "Outside the
    /// training").
    ///
    /// [`MAX_SPEED_EXTRAPOLATION`]: crate::learn::diagnosis::diagnose::MAX_SPEED_EXTRAPOLATION
    #[error(
        "the record's shaft speed, {shaft_speed_hz:.4} Hz ({speed_from}), lies \
         {beyond_percent:.1} % {side} the speeds the model was trained on ({}-{} Hz), more \
         than the {margin_percent} % it is trusted beyond them (a model extrapolating in its \
         speed took healthy records for cracked ones), so no verdict is given: train a model \
         on this plant's operating range (POST /admin/retrain, operating.speed_hz){}",
        trained_speed_hz[0],
        trained_speed_hz[1],
        notes(warnings)
    )]
    BeyondTrainedSpeeds {
        /// The speed the record was read at, Hz.
        shaft_speed_hz: f64,
        /// Where it came from ("given", "read from the record", "the tachometer's").
        speed_from: String,
        /// "below" or "above".
        side: String,
        /// How far beyond the nearer end, per cent of that end.
        beyond_percent: f64,
        /// Input speeds the model was trained on, Hz.
        trained_speed_hz: [f64; 2],
        /// How far beyond them a record is still read, per cent.
        margin_percent: f64,
        /// The record's warnings so far.
        warnings: Vec<String>,
    },
    /// Most windows' features lie outside everything the model was trained on at a speed the
    /// plant gave outside the trained speeds: the model would extrapolate in its operating point
    /// (healthy records of a plant running 5-20 % slower than the default model's 25-35 Hz, sent
    /// with their speed, came back cracked; docs/evaluation.md section 8).
    #[error(
        "{outside} of {windows} windows have features outside the range the model was trained \
         on{}: the record is unlike anything it learnt (another operating point, or a wrong \
         speed), and a verdict from it would be a guess; no verdict is given: train a model on \
         this plant's operating range (POST /admin/retrain){}",
        at_speed(*shaft_speed_hz, *tachometer, *trained_speed_hz),
        notes(warnings)
    )]
    OutsideTraining {
        /// The speed the record was read at, Hz.
        shaft_speed_hz: f64,
        /// Whether that speed is a tachometer channel's.
        tachometer: bool,
        /// Input speeds the model was trained on, Hz.
        trained_speed_hz: [f64; 2],
        /// Windows outside the training range.
        outside: usize,
        /// Windows in the record.
        windows: usize,
        /// The record's warnings so far, which may name the cause (a tachometer that
        /// disagrees with the mesh lines, the likely speed).
        warnings: Vec<String>,
    },
    /// Most windows' features lie far outside a training range drawn from enough runs to trust
    /// ([`FAR_MARGIN_SPANS`], [`MIN_RANGE_RUNS`]), at a given or tachometer speed, or with none
    /// needed: the record is unlike the training. Records of a DAQ without an anti-alias filter,
    /// sent at the trained speeds with their true speed, came back wrong with the warning alone
    /// (docs/evaluation.md section 8, "Another acquisition chain").
    #[error(
        "{far} of {windows} windows have features far outside the range the model was trained \
         on (more than {FAR_MARGIN_SPANS} of a feature's span beyond it; furthest: `{feature}`, \
         {}){}: the record is unlike anything the model learnt \
         (another acquisition chain, such as a DAQ without an anti-alias filter, another sensor \
         or mounting, or far more noise than trained), and a verdict from it would be a guess; \
         no verdict is given: train a model on records of this plant's chain \
         (POST /admin/retrain){}",
        how_far(*excess_spans, *above),
        shaft_speed_hz.map(|hz| format!(", at the shaft speed of {hz:.4} Hz")).unwrap_or_default(),
        notes(warnings)
    )]
    UnlikeTraining {
        /// The speed the record was read at, Hz (`None` for a model that uses no speed).
        shaft_speed_hz: Option<f64>,
        /// Windows more than [`FAR_MARGIN_SPANS`] outside the training range.
        far: usize,
        /// Windows in the record.
        windows: usize,
        /// The selected feature furthest outside its range, over the record's windows.
        feature: String,
        /// How far, in spans of its training range (infinite off a feature constant in
        /// training).
        excess_spans: f64,
        /// Whether it lies above the range (else below).
        above: bool,
        /// The record's warnings so far.
        warnings: Vec<String>,
    },
    /// The record holds mesh harmonics folded from above the Nyquist frequency, as a converter
    /// without an anti-alias filter samples them, where the model was trained on filtered
    /// records only ([`crate::learn::diagnosis::aliasing`]). Clean healthy records of such a DAQ
    /// were called cracked, the folded lines read as a crack's excess (docs/evaluation.md,
    /// section 8, "Another acquisition chain").
    #[error(
        "the record holds {lines} mesh harmonics folded into its band from above the Nyquist \
         frequency ({sample_rate_hz} / 2 Hz), as a converter without an anti-alias filter \
         samples them: the strongest, mesh harmonic {harmonic} at {from_hz:.0} Hz, reads at \
         {at_hz:.1} Hz with {share_percent:.2} % of the channels' power, at the shaft speed of \
         {shaft_speed_hz:.4} Hz; the model was trained on records through an anti-alias filter \
         ({min_attenuation_db} dB or more), and folded lines read as a crack's, so no verdict \
         is given: sample through an anti-alias filter with its passband edge below half the \
         rate, or train a model on this chain (POST /admin/retrain, \
         variation.anti_alias_attenuation_db)"
    )]
    Aliased {
        /// Folded mesh harmonics standing out.
        lines: usize,
        /// The most prominent one: its mesh harmonic number.
        harmonic: u32,
        /// Its frequency before folding, Hz.
        from_hz: f64,
        /// Where it reads in the record, Hz.
        at_hz: f64,
        /// Its share of the channels' power (mean over the channels), per cent.
        share_percent: f64,
        /// The speed the folds were looked for at, Hz.
        shaft_speed_hz: f64,
        /// The record's rate (the model's), Hz.
        sample_rate_hz: f64,
        /// The weakest anti-alias filter the model was trained through, dB.
        min_attenuation_db: f64,
    },
    /// A noisy record ([`crate::learn::diagnosis::noise::is_noisy`]) that reads as healthy or
    /// as the model's shallowest crack, by a model simulated with deeper ones
    /// ([`crate::learn::diagnosis::noisy`]): at such noise the default model took a third of
    /// healthy 1 s records for cracked and missed nearly half the 1.3 mm cracks, while it still
    /// told the deeper cracks from both (docs/evaluation.md, section 8, "Too noisy to tell").
    #[error(
        "the record is too noisy to tell a healthy pinion from a {shallowest_mm} mm crack: the \
         shaft-synchronous part of its noisiest channel is {averaged_snr_db:.1} dB above the \
         rest once averaged over its {revolutions:.1} revolutions, below the {threshold_db} dB \
         from which this model tells them apart, so no verdict is given; the model gives a \
         crack of {deeper_mm} mm or deeper {deeper_percent:.0} % (it reads such cracks apart \
         from these at this noise); send a record of {needed_revolutions:.0} revolutions or \
         more{} (averaging gains 3 dB as the revolutions double), or mount the sensor nearer \
         the mesh{}",
        needed_record_s.map(|s| format!(", {s:.1} s at this speed")).unwrap_or_default(),
        notes(warnings)
    )]
    TooNoisy {
        /// The noisiest channel's SNR once averaged, dB.
        averaged_snr_db: f64,
        /// Averaged SNR below which a record is noisy, dB.
        threshold_db: f64,
        /// Revolutions the record holds.
        revolutions: f64,
        /// The model's shallowest crack class.
        shallowest_class: String,
        /// Its depth, mm.
        shallowest_mm: f64,
        /// The next deeper class's depth, mm.
        deeper_mm: f64,
        /// The record's probability of the deeper classes together, per cent.
        deeper_percent: f64,
        /// Revolutions that would average the record to 3 dB above the threshold.
        needed_revolutions: f64,
        /// The record length that holds them at the record's speed, s.
        needed_record_s: Option<f64>,
        /// The record's other warnings.
        warnings: Vec<String>,
    },
    /// A tachometer channel that gives no speed.
    #[error("channel `{channel}` (tachometer): {reason}")]
    BadTachometer {
        /// The channel.
        channel: String,
        /// Why it gives no speed.
        reason: SpeedError,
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
        /// The time they span, s: a window, and a resampling filter's ends.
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
    /// A sample lies beyond the physical bound of its quantity (a glitch or a wrong unit).
    #[error("channel `{channel}`: sample {index} is {value:e} {unit}, beyond the physical bound of \
             \u{b1}{bound:.4e} {unit} for {quantity} (a sensor glitch or a wrong unit; see docs/api.md)")]
    ImplausibleValue {
        /// The channel.
        channel: String,
        /// Index of the first sample beyond the bound.
        index: usize,
        /// Its value, in the request's unit.
        value: f64,
        /// The request's unit.
        unit: String,
        /// The bound in that unit.
        bound: f64,
        /// The channel's quantity.
        quantity: String,
    },
    /// Isolated spikes carry so much of a channel's energy that the features would be theirs.
    #[error(
        "channel `{channel}`: {count} sample(s), the first at index {first_index}, lie \
             beyond {sigmas} robust standard deviations of the record (up to {peak_sigmas:.0}) and \
             carry {energy_percent:.0}% of its energy: a glitched sensor, not gear vibration; \
             remove the spikes or check the sensor"
    )]
    ImplausibleRecord {
        /// The channel.
        channel: String,
        /// How many samples are spikes.
        count: usize,
        /// Index of the first spike.
        first_index: usize,
        /// The spike threshold, robust sigmas.
        sigmas: f64,
        /// The largest spike, robust sigmas.
        peak_sigmas: f64,
        /// Share of the channel's energy in the spikes, percent.
        energy_percent: f64,
    },
    /// A channel holds one value throughout: a dead or disconnected sensor.
    #[error(
        "channel `{channel}`: every one of its {samples} samples is {value}: a dead or \
             disconnected sensor, not gear vibration; check the sensor and its cable"
    )]
    DeadChannel {
        /// The channel.
        channel: String,
        /// Its samples.
        samples: usize,
        /// The value it holds.
        value: f64,
    },
    /// A stretch of a channel holds one value: a dropout, a stuck converter or padding.
    #[error(
        "channel `{channel}`: {len} consecutive samples from index {index}{duration} all hold \
             the value {value}: a dropout, a stuck converter or a buffer padded out, not gear \
             vibration (which changes from one sample to the next); send the part before or \
             after it (a record spliced around it would break the shaft's phase)"
    )]
    HeldValue {
        /// The channel.
        channel: String,
        /// Index of the stretch's first sample.
        index: usize,
        /// Its length, samples.
        len: usize,
        /// The value held.
        value: f64,
        /// " (N ms)" at a known sample rate, else empty.
        duration: String,
    },
    /// So many samples sit at a channel's extreme values that its peaks are cut off.
    #[error(
        "channel `{channel}`: {count} samples ({percent:.2}% of them) sit exactly at its \
             extreme values ({min} and {max}): clipped by a sensor, amplifier or converter \
             driven beyond its range, which cuts off the peaks the features read; lower the gain \
             or widen the range (at most {limit_percent}% clipped samples are diagnosed)"
    )]
    Clipped {
        /// The channel.
        channel: String,
        /// Samples on a clipped rail.
        count: usize,
        /// Their share, percent.
        percent: f64,
        /// The smallest value.
        min: f64,
        /// The largest value.
        max: f64,
        /// The largest share diagnosed, percent.
        limit_percent: f64,
    },
    /// The features of a window are not finite numbers (a record the bounds let through but the
    /// feature extractor cannot represent).
    #[error(
        "window {window}: the features of this record are not finite numbers; its values \
             are implausible for the model"
    )]
    NonFiniteFeatures {
        /// Index of the window.
        window: usize,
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
    /// The caller set the cancel flag (its request timed out or was dropped) before the batch
    /// was done; the records after `done` were not diagnosed.
    #[error("cancelled after {done} records")]
    Cancelled {
        /// Records diagnosed before the flag was seen.
        done: usize,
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

/// " at the shaft speed of 21.0000 Hz[ from the tachometer], outside the trained 25-35 Hz".
fn at_speed(shaft_speed_hz: f64, tachometer: bool, [lo, hi]: [f64; 2]) -> String {
    let from = if tachometer {
        " from the tachometer"
    } else {
        ""
    };
    format!(" at the shaft speed of {shaft_speed_hz:.4} Hz{from}, outside the trained {lo}-{hi} Hz")
}

/// "0.42 of its span above it", or off the one value a feature held over the training.
fn how_far(spans: f64, above: bool) -> String {
    let side = if above { "above" } else { "below" };
    if spans.is_finite() {
        format!("{spans:.2} of its span {side} it")
    } else {
        format!("{side} the one value it took over the training")
    }
}

/// "; the record's warnings: a; b", or nothing.
fn notes(warnings: &[String]) -> String {
    if warnings.is_empty() {
        String::new()
    } else {
        format!("; the record's warnings: {}", warnings.join("; "))
    }
}

impl DiagnoseError {
    /// The variant's name (`NoMeshLine`, `SpeedDrift`, ...; a batch record's, its own error's):
    /// what an evaluation counts refusals by.
    pub fn kind(&self) -> &'static str {
        use DiagnoseError as E;
        match self {
            E::NoChannels { .. } => "NoChannels",
            E::MissingChannel { .. } => "MissingChannel",
            E::DuplicateChannel(_) => "DuplicateChannel",
            E::WrongQuantity { .. } => "WrongQuantity",
            E::WrongUnit { .. } => "WrongUnit",
            E::MissingSampleRate { .. } => "MissingSampleRate",
            E::UnsupportedSampleRate { .. } => "UnsupportedSampleRate",
            E::MissingShaftSpeed { .. } => "MissingShaftSpeed",
            E::BadShaftSpeed { .. } => "BadShaftSpeed",
            E::NoMeshLine { .. } => "NoMeshLine",
            E::SpeedDrift { .. } => "SpeedDrift",
            E::SpeedNotTracked { .. } => "SpeedNotTracked",
            E::SpeedNotCredible { .. } => "SpeedNotCredible",
            E::OutsideTraining { .. } => "OutsideTraining",
            E::BeyondTrainedSpeeds { .. } => "BeyondTrainedSpeeds",
            E::UnlikeTraining { .. } => "UnlikeTraining",
            E::Aliased { .. } => "Aliased",
            E::TooNoisy { .. } => "TooNoisy",
            E::BadTachometer { .. } => "BadTachometer",
            E::TooShort { .. } => "TooShort",
            E::LengthMismatch { .. } => "LengthMismatch",
            E::NonFinite { .. } => "NonFinite",
            E::ImplausibleValue { .. } => "ImplausibleValue",
            E::ImplausibleRecord { .. } => "ImplausibleRecord",
            E::DeadChannel { .. } => "DeadChannel",
            E::HeldValue { .. } => "HeldValue",
            E::Clipped { .. } => "Clipped",
            E::NonFiniteFeatures { .. } => "NonFiniteFeatures",
            E::TooManySamples { .. } => "TooManySamples",
            E::BatchSize { .. } => "BatchSize",
            E::Cancelled { .. } => "Cancelled",
            E::InRecord { source, .. } => source.kind(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unlike_training_says_how_far_even_off_a_constant_feature() {
        let unlike = |excess_spans: f64, above: bool| DiagnoseError::UnlikeTraining {
            shaft_speed_hz: None,
            far: 20,
            windows: 20,
            feature: "gear_y.ind.fm0".into(),
            excess_spans,
            above,
            warnings: Vec::new(),
        };
        let text = unlike(5.344, true).to_string();
        assert!(text.contains("furthest: `gear_y.ind.fm0`, 5.34 of its span above it)"));
        assert!(text.ends_with("(POST /admin/retrain)"), "{text}");
        let text = unlike(f64::INFINITY, false).to_string();
        assert!(
            text.contains("`gear_y.ind.fm0`, below the one value it took over the training)"),
            "{text}"
        );
    }

    #[test]
    fn an_errors_kind_is_its_variant_and_a_batch_records_its_own() {
        let e = DiagnoseError::DuplicateChannel("pinion_y".into());
        assert_eq!(e.kind(), "DuplicateChannel");
        assert!(format!("{e:?}").starts_with(e.kind()));
        let batch = DiagnoseError::InRecord {
            index: 3,
            source: Box::new(e),
        };
        assert_eq!(batch.kind(), "DuplicateChannel");
    }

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
