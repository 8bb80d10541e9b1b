//! Diagnosis: everything `POST /diagnose` does, parse to apply, in a few files.
//!
//! - [`request`]: the body (one record or a batch) and [`DiagnoseError`], why one is refused;
//! - [`samples`]: a channel's samples, a JSON array or base64 of little-endian doubles;
//! - [`sample_arrays`]: the arrays read ahead of serde (the fast path of the body's parse);
//! - [`contract`]: the model's [`InputContract`], checked once against a request, which comes
//!   out as a [`PreparedRecord`](contract::PreparedRecord) (channels in order, units converted,
//!   resampled, at least one window);
//! - [`resample`]: a record's rate brought to the model's, decimated or resampled;
//! - [`plausibility`]: the physical bound of each quantity and the spike detector the contract
//!   checks every used channel with;
//! - [`diagnose`](mod@diagnose): `impl DiagnosisModel { diagnose_body, diagnose }`, the windows of a
//!   record through the model ([`crate::learn::model`]);
//! - [`speed`](mod@speed): the shaft speed a record is diagnosed at: given, refined, read from its
//!   mesh lines or from a tachometer channel;
//! - [`aliasing`]: the refusal of a record whose mesh harmonics a converter without an
//!   anti-alias filter folded into its band;
//! - [`noise`]: the record's noise level from its synchronous average, and the warning a noisy
//!   record's verdict carries;
//! - [`noisy`]: the refusal of a noisy record that reads as healthy or as the shallowest crack;
//! - [`tone`]: the warning a record with a strong steady tone (mains hum) earns;
//! - [`rules`]: the verdict rule and the combination of windows, which training and evaluation
//!   score with too;
//! - [`response`]: the answer, with the [`Verdict`] of the record and of each window.
//!
//! [`DiagnosisModel`]: crate::learn::DiagnosisModel

pub mod aliasing;
pub mod contract;
pub mod diagnose;
pub mod noise;
pub mod noisy;
pub mod plausibility;
pub mod request;
pub mod resample;
pub mod response;
pub mod rules;
pub mod sample_arrays;
pub mod samples;
pub mod speed;
pub mod tone;

pub use contract::{ContractChannel, InputContract, MAX_SAMPLES_PER_CHANNEL};
pub use request::{ChannelRecord, DiagnoseBody, DiagnoseError, DiagnoseRequest, MAX_BATCH_RECORDS};
pub use response::{
    Anomaly, DiagnoseReply, DiagnoseResponse, ModelRef, ShaftSpeed, SpeedDrift, SpeedSource,
    Timing, Verdict, WindowResult,
};
pub use rules::{combine_windows, decide_class, median};
