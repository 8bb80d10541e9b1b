//! The fast parse of `POST /diagnose` bodies (src/learn/diagnosis/body_json.rs) against the
//! derived serde_json parse it stands in for: the same samples to the bit, the same errors.

use gearbox_diag::learn::diagnosis::body_json::parse_body;
use gearbox_diag::learn::DiagnoseBody;
use rand::{Rng, SeedableRng};

fn bits(body: &DiagnoseBody) -> Vec<Vec<u64>> {
    let records = match body {
        DiagnoseBody::Single(r) => std::slice::from_ref(r),
        DiagnoseBody::Batch { records } => records.as_slice(),
    };
    records
        .iter()
        .flat_map(|r| &r.channels)
        .map(|c| c.samples.iter().map(|v| v.to_bits()).collect())
        .collect()
}

/// Both parses of `text`: equal results (samples compared bit by bit), or equal errors.
fn assert_same(text: &str) {
    let fast = parse_body(text.as_bytes());
    let derived = serde_json::from_slice::<DiagnoseBody>(text.as_bytes());
    match (fast, derived) {
        (Ok(a), Ok(b)) => {
            assert_eq!(bits(&a), bits(&b), "{text:.200}");
            assert_eq!(format!("{a:?}"), format!("{b:?}"), "{text:.200}");
        }
        (Err(a), Err(b)) => {
            assert_eq!(a.to_string(), b.to_string(), "{text:.200}");
            assert_eq!(a.classify(), b.classify(), "{text:.200}");
        }
        (a, b) => panic!("{text:.200}: fast {a:?}, derived {b:?}"),
    }
}

fn record(samples: &str) -> String {
    format!(
        r#"{{"sample_rate_hz": 20000, "shaft_speed_hz": 30.0, "channels": [
            {{"name": "pinion_y", "quantity": "acceleration", "unit": "m/s^2", "samples": {samples}}}]}}"#
    )
}

#[test]
fn random_samples_parse_to_the_same_bits() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(14);
    let mut written = Vec::new();
    for i in 0..20_000 {
        let v: f64 = match i % 4 {
            0 => rng.gen_range(-50.0..50.0),
            1 => f64::from_bits(rng.gen::<u64>()),
            2 => rng.gen::<f64>() * 10f64.powi(rng.gen_range(-320..300)),
            _ => rng.gen_range(-1e6..1e6f64).round(),
        };
        if !v.is_finite() {
            continue;
        }
        // Shortest round trip (as serde_json writes), scientific, and too many digits.
        written.push(match i % 3 {
            0 => format!("{v:?}"),
            1 => format!("{v:e}"),
            _ => format!("{v:.25e}"),
        });
    }
    assert_same(&record(&format!("[{}]", written.join(","))));
    assert_same(&record(&format!("[ {} ]", written.join(" ,\n\t"))));
}

#[test]
fn edge_numbers_parse_to_the_same_bits() {
    for s in [
        "[]",
        "[ ]",
        "[0]",
        "[-0]",
        "[-0.0]",
        "[0e0, 0E+1, 1E-1, -1e+0]",
        "[18446744073709551615, 18446744073709551616, -9223372036854775808, -9223372036854775809]",
        "[123456789012345678901234567890123456789012345678901234567890]",
        "[1e-400, -1e-400, 4.9e-324, 2.4703282292062327e-324, 2.4703282292062328e-324]",
        "[1.7976931348623157e308, 1.7976931348623158e308, 2.2250738585072011e-308]",
        "[0.1, 0.2, 0.30000000000000004, 9007199254740993, 1.00000000000000011102230246251565404236316680908203125]",
        "[1e308, 1e999]",
        "[-1e999]",
        "[NaN]",
        "[Infinity]",
        "[null]",
        "[\"1.0\"]",
        "[1.0, [2.0]]",
        "[1.0,]",
        "[01]",
        "[1.]",
        "[.5]",
        "[+1]",
        "{}",
        "1.0",
    ] {
        assert_same(&record(s));
    }
}

#[test]
fn bodies_the_fast_path_does_not_take_get_the_derived_errors() {
    let one = record("[0.5, -1.25]");
    for text in [
        one.clone(),
        format!(r#"{{"records": [{one}, {one}]}}"#),
        format!(r#"{{"records": [{one}], "sample_rate_hz": 1}}"#),
        r#"{"channels": [], "sampel_rate_hz": 1}"#.to_owned(),
        r#"{"sample_rate_hz": 1}"#.to_owned(),
        r#"{"channels": [{"name": "a", "quantity": "acceleration", "unit": "m/s^2", "samples": [1], "samples": [2]}]}"#.to_owned(),
        r#"{"channels": [{"name": "a", "quantity": "acceleration", "unit": "m/s^2", "samples": [1], "extra": 1}]}"#.to_owned(),
        r#"{"channels": [{"name": "a", "quantity": "acceleration", "unit": "m/s^2"}]}"#.to_owned(),
        r#"{"channels": [["a", "acceleration", "m/s^2", [1.5]]]}"#.to_owned(),
        r#"{"channels": [{"name": 1, "quantity": "acceleration", "unit": "m/s^2", "samples": [1]}]}"#.to_owned(),
        r#"{"channels": [{"name": "a\u00e9\n", "quantity": "acceleration", "unit": "m/s^2", "samples": [1]}]}"#.to_owned(),
        r#"{"shaft_speed_hz": "30", "channels": []}"#.to_owned(),
        r#"{"channels": [] "#.to_owned(),
        format!("{one} trailing"),
    ] {
        assert_same(&text);
    }
}
