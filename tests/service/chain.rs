//! Another acquisition chain than the model's: the simulator's records taken at four times the
//! model's rate and brought down to it here, as an outsider's DAQ would. Decimated through a
//! low-pass filter of our own (a windowed sinc, not the simulator's DAQ) they are diagnosed as
//! usual; decimated without one (a plain DAQ that keeps every fourth sample, folding the band
//! above the model's Nyquist frequency into it) they lie far outside the training and are
//! refused, 422 `outside-training`, not answered with a verdict the model would guess.

use std::f64::consts::PI;

use serde_json::{json, Value};

use crate::support::{config, Server};

/// The model's sample rate and the rate the sensor is sampled at before the DAQ's decimation.
const FS: f64 = 20_000.0;
const FACTOR: usize = 4;

/// A 1 s record at `FACTOR` times the model's rate, with its true speed.
async fn oversampled(server: &Server, crack_depth_mm: f64, seed: u64) -> Value {
    server
        .simulate(
            &json!({"crack_depth_mm": crack_depth_mm, "seed": seed, "snr_db": 30,
                          "duration_s": 1.0, "sample_rate_hz": FS * FACTOR as f64}),
        )
        .await
}

/// Low-pass taps (Blackman-windowed sinc, cut-off at `cutoff` of the input rate, unit DC gain).
fn low_pass(taps: usize, cutoff: f64) -> Vec<f64> {
    let mid = (taps - 1) as f64 / 2.0;
    let h: Vec<f64> = (0..taps)
        .map(|i| {
            let t = i as f64 - mid;
            let sinc = if t == 0.0 {
                2.0 * cutoff
            } else {
                (2.0 * PI * cutoff * t).sin() / (PI * t)
            };
            let x = 2.0 * PI * i as f64 / (taps - 1) as f64;
            sinc * (0.42 - 0.5 * x.cos() + 0.08 * (2.0 * x).cos())
        })
        .collect();
    let sum: f64 = h.iter().sum();
    h.into_iter().map(|v| v / sum).collect()
}

/// `record` brought down to the model's rate: every `FACTOR`-th sample, through `taps` first
/// when given (valid part of the convolution only).
fn decimated(record: &Value, taps: Option<&[f64]>) -> Value {
    let mut r = record.clone();
    r["sample_rate_hz"] = json!(FS);
    for c in r["channels"].as_array_mut().unwrap() {
        let x: Vec<f64> = serde_json::from_value(c["samples"].take()).unwrap();
        let y: Vec<f64> = match taps {
            None => x.iter().step_by(FACTOR).copied().collect(),
            Some(h) => (0..=x.len() - h.len())
                .step_by(FACTOR)
                .map(|i| h.iter().zip(&x[i..]).map(|(a, b)| a * b).sum())
                .collect(),
        };
        c["samples"] = json!(y);
    }
    r
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_filtered_chain_is_diagnosed_and_an_unfiltered_one_is_refused() {
    let server = Server::start(config("chain")).await;
    // Pass band to 0.4 of the model's rate, stop band from its Nyquist frequency.
    let filter = low_pass(255, 0.45 / FACTOR as f64);
    for (depth, expected, seed) in [(0.0, "healthy", 11), (3.1, "cracked", 12)] {
        let record = oversampled(&server, depth, seed).await;
        let filtered = decimated(&record, Some(&filter));
        let r = server.post_json("/diagnose", "/diagnose", &filtered).await;
        assert_eq!(r.status, 200, "{depth} mm, filtered: {}", r.body);
        assert_eq!(
            r.body["verdict"], expected,
            "{depth} mm, filtered: {}",
            r.body
        );
        // Inside the training, not a verdict given with the warning that it extrapolates.
        let warnings = r.body["warnings"].to_string();
        assert!(
            !warnings.contains("outside the range"),
            "{depth} mm: {warnings}"
        );

        let plain = decimated(&record, None);
        let r = server.post_json("/diagnose", "/diagnose", &plain).await;
        r.assert_problem(422, "far outside the range the model was trained on");
        assert_eq!(
            r.problem_type(),
            "urn:gearbox-diag:problem:outside-training",
            "{depth} mm, unfiltered: {}",
            r.body
        );
        let detail = r.body["detail"].as_str().unwrap();
        for part in ["without an anti-alias filter", "furthest: `", "of its span"] {
            assert!(detail.contains(part), "{depth} mm: {detail}");
        }
    }
    server.shutdown().await;
}
