//! A request's sample arrays read ahead of serde: the fast path of its JSON parse.
//!
//! serde_json spends about 2 ms on a 1 s record's 40,000 17-digit numbers, most of it in its
//! tokenizer (the arrays' scan alone, as raw values, took most of that). [`from_slice`] first
//! finds every `"samples": [...]` of the document and reads each array with fast-float2's
//! number parser, correctly rounded as serde_json's `float_roundtrip` parse is, then hands
//! serde the document with each array replaced by a marker string that only
//! [`super::samples::deserialize`] takes for the array (from [`take`]). So serde reads the
//! rest, a few hundred bytes.
//!
//! Nothing but the time changes:
//! - an array is lifted only if every element is a JSON number (JSON's grammar, not the
//!   parser's wider one) that reads to a finite double; anything else is left in place, and
//!   serde reads or refuses it in its own words;
//! - if serde refuses the lifted document, or leaves a marker unread (a `samples` key read by
//!   some other deserializer), the original document is parsed as before, so every error is
//!   serde's own, positions included;
//! - a marker carries a random nonce of its parse, so a client cannot send one.

use std::cell::RefCell;
use std::hash::{BuildHasher, RandomState};

use serde::de::DeserializeOwned;

/// The key whose arrays are lifted.
const KEY: &[u8] = b"samples";

/// The start of every marker (then the nonce and the array's index).
const MARKER_PREFIX: &str = "gearbox-diag lifted samples ";

/// The arrays of the parse running on this thread, and its nonce.
struct Lifted {
    nonce: u64,
    arrays: Vec<Option<Vec<f64>>>,
}

thread_local! {
    static LIFTED: RefCell<Option<Lifted>> = const { RefCell::new(None) };
}

/// `serde_json::from_slice`, with the sample arrays read ahead (module docs): the same value
/// or the same error.
pub fn from_slice<T: DeserializeOwned>(bytes: &[u8]) -> serde_json::Result<T> {
    let nonce = RandomState::new().hash_one(bytes.len());
    let (document, arrays) = lift(bytes, nonce);
    if arrays.is_empty() {
        return serde_json::from_slice(bytes);
    }
    let _guard = Active::set(Lifted {
        nonce,
        arrays: arrays.into_iter().map(Some).collect(),
    });
    match serde_json::from_slice(&document) {
        Ok(value) if all_taken() => Ok(value),
        _ => {
            drop(_guard);
            serde_json::from_slice(bytes)
        }
    }
}

/// The lifted array a marker stands for, taken out of this thread's parse; `None` for any
/// other text (which is then base64).
pub fn take(text: &str) -> Option<Vec<f64>> {
    let rest = text.strip_prefix(MARKER_PREFIX)?;
    let (nonce, index) = rest.split_once(' ')?;
    let nonce = u64::from_str_radix(nonce, 16).ok()?;
    let index: usize = index.parse().ok()?;
    LIFTED.with(|cell| {
        let mut lifted = cell.borrow_mut();
        let lifted = lifted.as_mut().filter(|l| l.nonce == nonce)?;
        lifted.arrays.get_mut(index)?.take()
    })
}

/// Whether every array of this thread's parse was taken by its marker.
fn all_taken() -> bool {
    LIFTED.with(|cell| {
        cell.borrow()
            .as_ref()
            .is_some_and(|l| l.arrays.iter().all(Option::is_none))
    })
}

/// This thread's parse, set while it runs and cleared when dropped (also on unwinding).
struct Active;

impl Active {
    fn set(lifted: Lifted) -> Self {
        LIFTED.with(|cell| *cell.borrow_mut() = Some(lifted));
        Active
    }
}

impl Drop for Active {
    fn drop(&mut self) {
        LIFTED.with(|cell| *cell.borrow_mut() = None);
    }
}

/// The document with every liftable `"samples"` array replaced by its marker, and the arrays
/// in document order (none lifted: the document is not needed).
fn lift(bytes: &[u8], nonce: u64) -> (Vec<u8>, Vec<Vec<f64>>) {
    let mut document = Vec::new();
    let mut arrays = Vec::new();
    // Bytes before `copied` are in `document` already.
    let (mut at, mut copied) = (0, 0);
    while let Some(open) = memchr::memchr(b'"', &bytes[at..]).map(|i| at + i) {
        let Some(close) = string_end(bytes, open + 1) else {
            break;
        };
        at = close + 1;
        if &bytes[open + 1..close] != KEY {
            continue;
        }
        let Some(start) = value_after_colon(bytes, at).filter(|&i| bytes[i] == b'[') else {
            continue;
        };
        let Some((values, end)) = number_array(bytes, start) else {
            continue;
        };
        document.extend_from_slice(&bytes[copied..start]);
        let marker = format!("\"{MARKER_PREFIX}{nonce:016x} {}\"", arrays.len());
        document.extend_from_slice(marker.as_bytes());
        arrays.push(values);
        (at, copied) = (end, end);
    }
    if !arrays.is_empty() {
        document.extend_from_slice(&bytes[copied..]);
    }
    (document, arrays)
}

/// The index of the quote closing the string whose text starts at `from`, skipping escapes.
fn string_end(bytes: &[u8], from: usize) -> Option<usize> {
    let mut at = from;
    loop {
        let i = at + memchr::memchr2(b'"', b'\\', &bytes[at..])?;
        if bytes[i] == b'"' {
            return Some(i);
        }
        at = i + 2;
        if at > bytes.len() {
            return None;
        }
    }
}

fn is_space(b: u8) -> bool {
    matches!(b, b' ' | b'\t' | b'\n' | b'\r')
}

/// The index of the first byte after `at`, whitespace, a colon and whitespace; `None` if no
/// colon follows (the string was a value, not a key).
fn value_after_colon(bytes: &[u8], at: usize) -> Option<usize> {
    let colon = skip_space(bytes, at);
    (bytes.get(colon) == Some(&b':'))
        .then(|| skip_space(bytes, colon + 1))
        .filter(|&i| i < bytes.len())
}

fn skip_space(bytes: &[u8], mut at: usize) -> usize {
    while bytes.get(at).copied().is_some_and(is_space) {
        at += 1;
    }
    at
}

/// The doubles of the JSON array opening at `start` and the index after its `]`, if it holds
/// at least one element and only JSON numbers that read to finite doubles.
fn number_array(bytes: &[u8], start: usize) -> Option<(Vec<f64>, usize)> {
    let mut values = Vec::new();
    let mut at = skip_space(bytes, start + 1);
    loop {
        let (value, used) = json_number(&bytes[at..])?;
        values.push(value);
        at = skip_space(bytes, at + used);
        match bytes.get(at)? {
            b',' => at = skip_space(bytes, at + 1),
            b']' => return Some((values, at + 1)),
            _ => return None,
        }
    }
}

/// The finite double a JSON number at the start of `text` reads to, and its length; `None` if
/// `text` does not start with one (JSON: `-? (0 | [1-9][0-9]*) (. [0-9]+)? ([eE] [+-]? [0-9]+)?`,
/// stricter than the parser, which also reads `+1`, `01`, `1.`, `inf`).
fn json_number(text: &[u8]) -> Option<(f64, usize)> {
    let sign = usize::from(text.first() == Some(&b'-'));
    let digits = text[sign..]
        .iter()
        .take_while(|b| b.is_ascii_digit())
        .count();
    let int_end = sign + digits;
    let leading_zero = digits > 1 && text[sign] == b'0';
    if digits == 0 || leading_zero {
        return None;
    }
    if text.get(int_end) == Some(&b'.') && !text.get(int_end + 1)?.is_ascii_digit() {
        return None;
    }
    let (value, used) = fast_float2::parse_partial::<f64, _>(text).ok()?;
    // The parser reads no further than JSON does: a dangling `e` or `.` stays unread and is
    // refused by the caller as no separator.
    (value.is_finite() && used >= int_end).then_some((value, used))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Channel {
        name: String,
        #[serde(deserialize_with = "super::super::samples::deserialize")]
        samples: Vec<f64>,
    }

    type Read = Result<(String, Vec<u64>), String>;

    /// Both parses of `json`, as the name and the samples' bits, or as the error's text.
    fn both(json: &str) -> (Read, Read) {
        let read = |r: serde_json::Result<Channel>| {
            r.map(|c| (c.name, c.samples.iter().map(|v| v.to_bits()).collect()))
                .map_err(|e| e.to_string())
        };
        (
            read(from_slice(json.as_bytes())),
            read(serde_json::from_slice(json.as_bytes())),
        )
    }

    fn lifted_count(json: &str) -> usize {
        lift(json.as_bytes(), 7).1.len()
    }

    #[test]
    fn every_number_reads_to_serdes_bits() {
        let mut texts: Vec<String> = [
            "0",
            "-0",
            "0.0",
            "-0.0",
            "1",
            "-1",
            "5e3",
            "1E5",
            "1e+5",
            "1e-5",
            "-2.5E-07",
            "123456789012345678901234567890",
            "18446744073709551615",
            "18446744073709551616",
            "-9223372036854775809",
            "4.9e-324",
            "2.4703282292062328e-324",
            "2.4703282292062327e-324",
            "1e-400",
            "-1e-400",
            "1.7976931348623157e308",
            "2.2250738585072011e-308",
            "0.1000000000000000055511151231257827",
            "9007199254740993",
            "0e99999",
            "0.000001e-5",
            "1.00000000000000011102230246251565404236316680908203125",
        ]
        .map(String::from)
        .to_vec();
        // Shortest round trips of doubles across the exponent range, and 7-digit forms.
        let mut bits = 0x9E37_79B9_7F4A_7C15_u64;
        for _ in 0..3000 {
            bits ^= bits << 13;
            bits ^= bits >> 7;
            bits ^= bits << 17;
            let v = f64::from_bits(bits);
            if v.is_finite() {
                texts.push(serde_json::to_string(&v).unwrap());
                texts.push(format!("{v:.6e}"));
            }
        }
        for text in &texts {
            let json = format!(r#"{{"name": "a", "samples": [{text}, {text}]}}"#);
            let (fast, plain) = both(&json);
            assert_eq!(fast, plain, "{text}");
            assert!(plain.is_ok(), "{text}");
            assert_eq!(lifted_count(&json), 1, "{text} was not lifted");
        }
    }

    #[test]
    fn anything_but_finite_json_numbers_is_left_to_serde_and_refused_in_its_words() {
        for element in [
            "01",
            "-01",
            "1.",
            "-.5",
            ".5",
            "+1",
            "1e",
            "1e+",
            "-",
            "NaN",
            "Infinity",
            "-Infinity",
            "1.5x",
            "0x10",
            "1_0",
            "\"1\"",
            "null",
            "true",
            "[1]",
            "{}",
            "1e400",
            "-1e400",
            "1.8e308",
            "1 2",
            "",
        ] {
            let json = format!(r#"{{"name": "a", "samples": [0.5, {element}]}}"#);
            let (fast, plain) = both(&json);
            assert!(plain.is_err(), "{element}");
            assert_eq!(fast, plain, "{element}");
            assert_eq!(lifted_count(&json), 0, "{element} was lifted");
        }
        for json in [
            r#"{"name": "a", "samples": [1, 2,]}"#,
            r#"{"name": "a", "samples": [1, 2}"#,
            r#"{"name": "a", "samples": [1, 2"#,
            r#"{"name": "a", "samples": [1, 2], "extra": 1}"#,
            r#"{"name": "a", "samples": [1, 2], "samples": [3]}"#,
            r#"{"name": 5, "samples": [1, 2]}"#,
            r#"{"name": "a", "samples": [1, 2]} trailing"#,
            r#"{"name": "a", "samples": [1, 2]"#,
        ] {
            let (fast, plain) = both(json);
            assert!(plain.is_err(), "{json}");
            assert_eq!(fast, plain, "{json}");
        }
    }

    #[test]
    fn layout_escapes_and_other_keys_read_as_serde_reads_them() {
        for json in [
            "{\"name\":\"a\",\"samples\":[1,2.5,-3e-3]}",
            "{ \"name\" : \"a\" ,\n \"samples\" \t:\r\n [ 1 ,\n2.5 , -3e-3 ] }",
            r#"{"name": "samples", "samples": [1, 2]}"#,
            r#"{"name": "say \"samples\": [9]", "samples": [1, 2]}"#,
            r#"{"name": "a\\", "samples": [1, 2]}"#,
            r#"{"name": "a", "samples": []}"#,
            r#"{"name": "a", "samples": "mpmZmZmZuT8="}"#,
            r#"{"name": "a", "sam\u0070les": [1, 2]}"#,
        ] {
            let (fast, plain) = both(json);
            assert!(plain.is_ok(), "{json}: {plain:?}");
            assert_eq!(fast, plain, "{json}");
        }
        assert_eq!(
            lifted_count(r#"{"name": "say \"samples\": [9]", "samples": [1]}"#),
            1
        );
    }

    #[test]
    fn a_batch_body_reads_as_serde_reads_it_with_every_channel_lifted() {
        use super::super::request::{ChannelRecord, DiagnoseBody, DiagnoseRequest};
        let mut bits = 0x2545_F491_4F6C_DD1D_u64;
        let mut next = move || {
            bits ^= bits << 13;
            bits ^= bits >> 7;
            bits ^= bits << 17;
            (bits >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let record = |speed_hz: f64, next: &mut dyn FnMut() -> f64| DiagnoseRequest {
            sample_rate_hz: Some(20_000.0),
            shaft_speed_hz: Some(speed_hz),
            channels: ["pinion_y", "gear_y"]
                .map(|name| ChannelRecord {
                    name: name.into(),
                    quantity: "acceleration".into(),
                    unit: "m/s^2".into(),
                    samples: (0..500).map(|t| 30.0 * next() * f64::from(t % 7)).collect(),
                })
                .to_vec(),
        };
        let body = DiagnoseBody::Batch {
            records: vec![record(30.0, &mut next), record(27.5, &mut next)],
        };
        let json = serde_json::to_vec_pretty(&body).unwrap();
        let fast: DiagnoseBody = from_slice(&json).unwrap();
        let plain: DiagnoseBody = serde_json::from_slice(&json).unwrap();
        assert_eq!(fast, plain);
        assert_eq!(fast, body);
        assert_eq!(lift(&json, 7).1.len(), 4);
    }

    #[test]
    fn a_marker_from_the_client_is_not_taken() {
        // Even with the nonce and index right, a marker in the body is text (it is not an
        // array of the parse), so it is read as base64 and refused.
        let json = format!(
            r#"{{"name": "{MARKER_PREFIX}0000000000000007 0", "samples": "{MARKER_PREFIX}0000000000000007 0"}}"#
        );
        let (fast, plain) = both(&json);
        assert!(plain.unwrap_err().contains("base64"));
        assert!(fast.unwrap_err().contains("base64"));
        assert!(take(&format!("{MARKER_PREFIX}0000000000000007 0")).is_none());
    }

    #[test]
    fn a_samples_key_read_by_another_deserializer_falls_back_to_the_plain_parse() {
        #[derive(Debug, serde::Deserialize, PartialEq)]
        struct Other {
            samples: serde_json::Value,
        }
        let json = r#"{"samples": [1, 2.5]}"#;
        let fast: Other = from_slice(json.as_bytes()).unwrap();
        let plain: Other = serde_json::from_slice(json.as_bytes()).unwrap();
        assert_eq!(fast, plain);
        assert!(fast.samples.is_array());
        assert!(LIFTED.with(|cell| cell.borrow().is_none()));
    }
}
