//! A fast exact parse of `POST /diagnose` bodies: the samples arrays, nearly all of a body's
//! bytes, are read as raw JSON text by serde_json and their numbers parsed by the standard
//! library's correctly rounded `f64` parser, which gives the same bits as serde_json's
//! `float_roundtrip` parse at several times its speed.
//!
//! Any body this path does not take as it is (a field it does not know, a sample that is not a
//! plain number, a number beyond the `f64` range, a body in neither shape) is parsed again by
//! the derived deserialisers ([`super::request`]), so errors and their messages are exactly
//! theirs; `tests/request_parse.rs` pins both.

use serde::Deserialize;
use serde_json::value::RawValue;

use super::request::{ChannelRecord, DiagnoseBody, DiagnoseRequest};

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FastChannel<'a> {
    name: String,
    quantity: String,
    unit: String,
    #[serde(borrow)]
    samples: &'a RawValue,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FastRecord<'a> {
    #[serde(default)]
    sample_rate_hz: Option<f64>,
    #[serde(default)]
    shaft_speed_hz: Option<f64>,
    #[serde(borrow)]
    channels: Vec<FastChannel<'a>>,
}

/// Both body shapes at once, as [`super::request`]'s `RawBody`.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FastBody<'a> {
    #[serde(default, borrow)]
    records: Option<Vec<FastRecord<'a>>>,
    #[serde(default)]
    sample_rate_hz: Option<f64>,
    #[serde(default)]
    shaft_speed_hz: Option<f64>,
    #[serde(default, borrow)]
    channels: Option<Vec<FastChannel<'a>>>,
}

/// Parses a body from JSON: the fast path, else the derived deserialisers (and their error).
pub fn parse_body(bytes: &[u8]) -> Result<DiagnoseBody, serde_json::Error> {
    match fast_body(bytes) {
        Some(body) => Ok(body),
        None => serde_json::from_slice(bytes),
    }
}

fn fast_body(bytes: &[u8]) -> Option<DiagnoseBody> {
    let body: FastBody<'_> = serde_json::from_slice(bytes).ok()?;
    match body {
        FastBody {
            records: Some(records),
            sample_rate_hz: None,
            shaft_speed_hz: None,
            channels: None,
        } => Some(DiagnoseBody::Batch {
            records: records.into_iter().map(record).collect::<Option<_>>()?,
        }),
        FastBody {
            records: None,
            sample_rate_hz,
            shaft_speed_hz,
            channels: Some(channels),
        } => record(FastRecord {
            sample_rate_hz,
            shaft_speed_hz,
            channels,
        })
        .map(DiagnoseBody::Single),
        // Mixed or empty shapes: the derived path says why.
        _ => None,
    }
}

fn record(r: FastRecord<'_>) -> Option<DiagnoseRequest> {
    let channels = r
        .channels
        .into_iter()
        .map(|c| {
            Some(ChannelRecord {
                samples: samples(c.samples.get())?,
                name: c.name,
                quantity: c.quantity,
                unit: c.unit,
            })
        })
        .collect::<Option<_>>()?;
    Some(DiagnoseRequest {
        sample_rate_hz: r.sample_rate_hz,
        shaft_speed_hz: r.shaft_speed_hz,
        channels,
    })
}

const fn is_json_space(c: char) -> bool {
    matches!(c, ' ' | '\t' | '\n' | '\r')
}

/// The numbers of a JSON array of numbers, or None for anything else (a sample that is not a
/// number, or a number whose value is beyond the range of `f64`).
///
/// `raw` is a JSON value serde_json has checked, so an element that starts like a number is a
/// number in JSON's grammar (which `str::parse` accepts and rounds correctly, as serde_json's
/// `float_roundtrip` does; `-0` is -0.0 in both).
pub fn samples(raw: &str) -> Option<Vec<f64>> {
    let inner = raw
        .trim_matches(is_json_space)
        .strip_prefix('[')?
        .strip_suffix(']')?;
    if inner.trim_matches(is_json_space).is_empty() {
        return Some(Vec::new());
    }
    // ~20 bytes per sample as /simulate writes them; the reserve is a hint, not a bound.
    let mut out = Vec::with_capacity(inner.len() / 16 + 1);
    for item in inner.split(',') {
        let s = item.trim_matches(is_json_space);
        if !s.starts_with(|c: char| c == '-' || c.is_ascii_digit()) {
            return None;
        }
        let v: f64 = s.parse().ok()?;
        if !v.is_finite() {
            return None;
        }
        out.push(v);
    }
    Some(out)
}
