//! Bad input to the data plane, /diagnose and /simulate: each gets a precise 4xx in the one
//! problem shape, and the server goes on serving. (The happy paths of both are in `contract`'s
//! pass over every endpoint.)

use axum::http::Method;
use reqwest::header::CONTENT_TYPE;
use serde_json::{json, Value};

use gearbox_diag::learn::diagnosis::samples::to_base64;

use crate::support::{assert_still_serving, config, Server};

/// (what, content type, body, status, problem kind, a word the detail must contain)
type Case = (
    &'static str,
    Option<&'static str>,
    String,
    u16,
    &'static str,
    &'static str,
);

/// Bad /diagnose requests, most made from a good `window` by one change, and what each must get.
fn bad_diagnose_requests(window: &Value) -> Vec<Case> {
    let with = |f: &dyn Fn(&mut Value)| {
        let mut w = window.clone();
        f(&mut w);
        w.to_string()
    };
    let n = window["channels"][0]["samples"].as_array().unwrap().len();
    let zeros = |count: usize| format!("[{}]", vec!["0"; count].join(","));
    let big_channel = |count: usize| {
        format!(
            r#"{{"sample_rate_hz": 20000, "channels": [{{"name": "pinion_y", "quantity": "acceleration", "unit": "m/s^2", "samples": {}}}]}}"#,
            zeros(count)
        )
    };
    let json_ct = "application/json";
    vec![
        (
            "empty body",
            Some(json_ct),
            String::new(),
            400,
            "empty-body",
            "empty",
        ),
        (
            "invalid JSON",
            Some(json_ct),
            r#"{"sample_rate_hz": 20000, "channels": ["#.into(),
            400,
            "invalid-json",
            "JSON",
        ),
        (
            "wrong types",
            Some(json_ct),
            r#"{"sample_rate_hz": "fast", "channels": 3}"#.into(),
            422,
            "invalid-shape",
            "invalid type",
        ),
        (
            "a JSON array (serde would read a record from it by position)",
            Some(json_ct),
            r#"[20000, 30, [{"name": "pinion_y", "quantity": "acceleration", "unit": "m/s^2", "samples": [0.0]}]]"#.into(),
            422,
            "invalid-shape",
            "JSON object",
        ),
        (
            "empty channels",
            Some(json_ct),
            r#"{"sample_rate_hz": 20000, "channels": []}"#.into(),
            422,
            "unprocessable-input",
            "needs",
        ),
        (
            "too short",
            Some(json_ct),
            with(&|w| {
                for c in w["channels"].as_array_mut().unwrap() {
                    c["samples"] = json!([0.1, 0.2, 0.3]);
                }
            }),
            422,
            "unprocessable-input",
            "at least",
        ),
        (
            "NaN",
            Some(json_ct),
            with(&|w| w["channels"][0]["samples"][0] = json!("NAN_HERE"))
                .replace("\"NAN_HERE\"", "NaN"),
            400,
            "invalid-json",
            "JSON",
        ),
        (
            "Infinity",
            Some(json_ct),
            with(&|w| w["channels"][0]["samples"][0] = json!("INF_HERE"))
                .replace("\"INF_HERE\"", "Infinity"),
            400,
            "invalid-json",
            "JSON",
        ),
        (
            "1e999",
            Some(json_ct),
            with(&|w| w["channels"][0]["samples"][0] = json!("INF_HERE"))
                .replace("\"INF_HERE\"", "1e999"),
            400,
            "invalid-json",
            "out of range",
        ),
        (
            "missing channel",
            Some(json_ct),
            with(&|w| {
                w["channels"].as_array_mut().unwrap().truncate(1);
            }),
            422,
            "unprocessable-input",
            "missing",
        ),
        (
            "different lengths",
            Some(json_ct),
            with(&|w| {
                w["channels"][1]["samples"]
                    .as_array_mut()
                    .unwrap()
                    .truncate(n - 1);
            }),
            422,
            "unprocessable-input",
            "equally long",
        ),
        (
            "sample rate 0",
            Some(json_ct),
            with(&|w| w["sample_rate_hz"] = json!(0)),
            422,
            "unprocessable-input",
            "sample rate",
        ),
        (
            "negative sample rate",
            Some(json_ct),
            with(&|w| w["sample_rate_hz"] = json!(-20000)),
            422,
            "unprocessable-input",
            "sample rate",
        ),
        (
            "sample rate 1e12",
            Some(json_ct),
            with(&|w| w["sample_rate_hz"] = json!(1e12)),
            422,
            "unprocessable-input",
            "sample rate",
        ),
        (
            "wrong quantity",
            Some(json_ct),
            with(&|w| w["channels"][0]["quantity"] = json!("velocity")),
            422,
            "unprocessable-input",
            "acceleration",
        ),
        (
            "wrong unit",
            Some(json_ct),
            with(&|w| w["channels"][0]["unit"] = json!("furlong/s^2")),
            422,
            "unprocessable-input",
            "m/s^2",
        ),
        (
            "1.3 million samples",
            Some(json_ct),
            big_channel(1_300_000),
            422,
            "unprocessable-input",
            "at most",
        ),
        (
            "ten million samples",
            Some(json_ct),
            big_channel(10_000_000),
            413,
            "body-too-large",
            "limit",
        ),
        (
            // The parser streams: the first level that has the wrong type ends it.
            "deeply nested",
            Some(json_ct),
            format!(r#"{{"channels": {}"#, "[".repeat(100_000)),
            422,
            "invalid-shape",
            "invalid type",
        ),
        (
            "unknown field",
            Some(json_ct),
            with(&|w| w["sample_rate"] = json!(20000)),
            422,
            "invalid-shape",
            "unknown field",
        ),
        (
            "unknown channel field",
            Some(json_ct),
            with(&|w| w["channels"][0]["gain"] = json!(2)),
            422,
            "invalid-shape",
            "unknown field",
        ),
        (
            "mixed shapes",
            Some(json_ct),
            format!(r#"{{"records": [{window}], "sample_rate_hz": 20000}}"#),
            422,
            "invalid-shape",
            "batch",
        ),
        (
            "samples neither an array nor base64",
            Some(json_ct),
            with(&|w| w["channels"][0]["samples"] = json!("not base64!")),
            422,
            "invalid-shape",
            "must be base64",
        ),
        (
            "base64 samples that end inside a double",
            Some(json_ct),
            with(&|w| w["channels"][0]["samples"] = json!("AAAAAAAA")),
            422,
            "invalid-shape",
            "not a multiple of 8",
        ),
        (
            // JSON cannot carry a NaN; eight bytes can.
            "base64 samples holding a NaN",
            Some(json_ct),
            with(&|w| {
                let mut samples: Vec<f64> =
                    serde_json::from_value(w["channels"][1]["samples"].clone()).unwrap();
                samples[5] = f64::NAN;
                w["channels"][1]["samples"] = json!(to_base64(&samples));
            }),
            422,
            "unprocessable-input",
            "sample 5 is not a finite number",
        ),
        (
            "wrong content type",
            Some("text/plain"),
            window.to_string(),
            415,
            "unsupported-media-type",
            "application/json",
        ),
        (
            "no content type",
            None,
            window.to_string(),
            415,
            "unsupported-media-type",
            "application/json",
        ),
    ]
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_diagnose_input_gets_a_precise_4xx_and_the_server_stays_healthy() {
    let server = Server::start(config("bad-diagnose")).await;
    let window = server.window(0.0, 3).await;
    let cases = bad_diagnose_requests(&window);
    for (what, content_type, body, status, kind, word) in cases {
        let r = server
            .send(Method::POST, "/diagnose", "/diagnose", |r| {
                let r = r.body(body);
                match content_type {
                    Some(ct) => r.header(CONTENT_TYPE, ct),
                    None => r,
                }
            })
            .await;
        assert_eq!(r.status, status, "{what}: {}", r.body);
        assert_eq!(
            r.problem_type(),
            format!("urn:gearbox-diag:problem:{kind}"),
            "{what}: {}",
            r.body
        );
        let detail = r.body["detail"].as_str().unwrap();
        assert!(
            detail.to_lowercase().contains(&word.to_lowercase()),
            "{what}: detail `{detail}` lacks `{word}`"
        );
        assert_eq!(r.body["instance"], "/diagnose");
    }

    assert_still_serving(&server, &window).await;
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn samples_sent_as_base64_get_the_answer_of_their_array() {
    let server = Server::start(config("base64-samples")).await;
    for (depth, seed) in [(0.0, 4), (3.1, 5)] {
        let window = server.window(depth, seed).await;
        let mut encoded = window.clone();
        for channel in encoded["channels"].as_array_mut().unwrap() {
            let samples: Vec<f64> = serde_json::from_value(channel["samples"].clone()).unwrap();
            channel["samples"] = json!(to_base64(&samples));
        }
        let plain = server.post_json("/diagnose", "/diagnose", &window).await;
        let binary = server.post_json("/diagnose", "/diagnose", &encoded).await;
        assert_eq!(plain.status, 200, "{}", plain.body);
        let answer = |body: &Value| {
            let mut body = body.clone();
            let fields = body.as_object_mut().unwrap();
            fields.remove("request_id");
            fields.remove("timing");
            body
        };
        assert_eq!(answer(&binary.body), answer(&plain.body), "{depth} mm");
    }
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn simulate_refuses_what_it_cannot_simulate_with_a_precise_4xx() {
    let server = Server::start(config("bad-simulate")).await;
    for (body, word) in [
        (json!({"duration_s": 1000}), "duration_s"),
        (json!({"speed_hz": 0}), "speed"),
        (json!({"crack_depth_mm": 40}), "crack"),
        (json!({"channels": ["nose"]}), "unknown channel"),
        (json!({"sample_rate_hz": 1e12}), "sample rate"),
        (json!({"sample_rate_hz": 500000, "duration_s": 10}), "steps"),
        (json!({"snr_db": 1e9}), "snr"),
        // Found by schemathesis: a huge phase used to hang the integrator past the timeout.
        (json!({"crack_phase_rad": -5.7e16}), "crack_phase_rad"),
        // serde would read a struct from an array by position; only an object is a request.
        (json!([]), "json object"),
        (json!([30.0, 48.8]), "json object"),
    ] {
        let r = server.post_json("/simulate", "/simulate", &body).await;
        assert_eq!(r.status, 422, "{body}: {}", r.body);
        let detail = r.body["detail"].as_str().unwrap().to_lowercase();
        assert!(detail.contains(word), "{body}: {detail}");
    }
    let r = server.get("/simulate?seed=-1").await;
    assert_eq!(r.status, 400, "{}", r.body);

    let window = server.window(0.0, 3).await;
    assert_still_serving(&server, &window).await;
    server.shutdown().await;
}
