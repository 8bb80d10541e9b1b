//! A channel's samples in a request: a JSON array of numbers, or the same doubles as base64.
//!
//! The array is what a curl script or a spreadsheet export sends. Its 17-digit numbers, the
//! shortest round trip of a double, are a large stage of a 1 s record's diagnosis (the exact
//! parse of about 40,000 of them: `cargo bench --bench diagnose`, `record_1s/parse`), read
//! ahead of serde by [`super::sample_arrays`] and handed over by [`deserialize`]. A plant
//! system that holds the doubles already can send them as base64 (standard alphabet, padding
//! optional) of their little-endian IEEE-754 bytes, [`SAMPLE_BYTES`] per sample: a third more
//! bytes than the doubles, no number to parse, and the same values bit for bit. Both forms
//! then meet the same checks (finite, within the quantity's bound, enough samples).

use std::fmt;

use base64::engine::general_purpose::GeneralPurpose;
use base64::engine::{DecodePaddingMode, GeneralPurposeConfig};
use base64::Engine;
use serde::de::{self, Deserializer, SeqAccess, Visitor};

/// Bytes of one sample in the base64 form (an IEEE-754 double, little-endian).
pub const SAMPLE_BYTES: usize = 8;

/// Most samples reserved up front for an array before its length is known.
const MAX_RESERVED: usize = 1 << 16;

/// The standard alphabet, with or without its padding.
const BASE64: GeneralPurpose = GeneralPurpose::new(
    &base64::alphabet::STANDARD,
    GeneralPurposeConfig::new().with_decode_padding_mode(DecodePaddingMode::Indifferent),
);

/// `samples` from either form (serde's `deserialize_with`).
pub fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Vec<f64>, D::Error> {
    deserializer.deserialize_any(SamplesVisitor)
}

/// The doubles of a base64 string, or why it holds none.
pub fn from_base64(text: &str) -> Result<Vec<f64>, String> {
    let bytes = BASE64
        .decode(text)
        .map_err(|e| format!("samples given as a string must be base64: {e}"))?;
    if bytes.len() % SAMPLE_BYTES != 0 {
        return Err(format!(
            "samples given as base64 decode to {} bytes, not a multiple of {SAMPLE_BYTES} (one \
             little-endian IEEE-754 double per sample)",
            bytes.len()
        ));
    }
    Ok(bytes
        .chunks_exact(SAMPLE_BYTES)
        .map(|b| f64::from_le_bytes(b.try_into().expect("chunks of SAMPLE_BYTES")))
        .collect())
}

/// The base64 form of `samples` (for clients and tests).
pub fn to_base64(samples: &[f64]) -> String {
    let bytes: Vec<u8> = samples.iter().flat_map(|v| v.to_le_bytes()).collect();
    BASE64.encode(bytes)
}

struct SamplesVisitor;

impl<'de> Visitor<'de> for SamplesVisitor {
    type Value = Vec<f64>;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("an array of numbers, or a base64 string of little-endian doubles")
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Vec<f64>, A::Error> {
        let mut samples = Vec::with_capacity(seq.size_hint().unwrap_or(0).min(MAX_RESERVED));
        while let Some(v) = seq.next_element::<f64>()? {
            samples.push(v);
        }
        Ok(samples)
    }

    fn visit_str<E: de::Error>(self, text: &str) -> Result<Vec<f64>, E> {
        if let Some(lifted) = super::sample_arrays::take(text) {
            return Ok(lifted);
        }
        from_base64(text).map_err(E::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(serde::Deserialize)]
    struct Channel {
        #[serde(deserialize_with = "deserialize")]
        samples: Vec<f64>,
    }

    fn parse(json: &str) -> Result<Vec<f64>, String> {
        serde_json::from_str::<Channel>(json)
            .map(|c| c.samples)
            .map_err(|e| e.to_string())
    }

    #[test]
    fn both_forms_give_the_same_bits() {
        let values = [0.1, -2.5e-7, 1e300, -0.0, 123456.789, f64::MIN_POSITIVE];
        let array = serde_json::to_string(&values).unwrap();
        let from_array = parse(&format!(r#"{{"samples": {array}}}"#)).unwrap();
        let encoded = to_base64(&values);
        let from_text = parse(&format!(r#"{{"samples": "{encoded}"}}"#)).unwrap();
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&from_array), bits(&values));
        assert_eq!(bits(&from_text), bits(&values));
        // 0.1 as bytes, by hand: 0x3FB999999999999A little-endian, padding optional.
        assert_eq!(from_base64("mpmZmZmZuT8=").unwrap(), vec![0.1]);
        assert_eq!(from_base64("mpmZmZmZuT8").unwrap(), vec![0.1]);
        assert_eq!(from_base64("").unwrap(), Vec::<f64>::new());
    }

    #[test]
    fn bad_text_and_bad_types_are_refused_with_the_reason() {
        let err = parse(r#"{"samples": "not base64!"}"#).unwrap_err();
        assert!(err.contains("must be base64"), "{err}");
        // Six bytes: not a whole double.
        let err = parse(r#"{"samples": "AAAAAAAA"}"#).unwrap_err();
        assert!(err.contains("6 bytes, not a multiple of 8"), "{err}");
        let err = parse(r#"{"samples": {"a": 1}}"#).unwrap_err();
        assert!(err.contains("invalid type: map"), "{err}");
        assert!(err.contains("base64 string"), "{err}");
        let err = parse(r#"{"samples": [1.0, "x"]}"#).unwrap_err();
        assert!(err.contains("invalid type: string"), "{err}");
    }
}
