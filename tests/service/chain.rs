//! Another acquisition chain than the model's: the simulator's records taken at four times the
//! model's rate and brought down to it here, as an outsider's DAQ would. Decimated through a
//! low-pass filter of our own (a windowed sinc, not the simulator's DAQ) they are diagnosed as
//! usual; decimated without one (a plain DAQ that keeps every fourth sample, folding the band
//! above the model's Nyquist frequency into it) they hold folded mesh harmonics and are
//! refused, 422 `outside-training`, not answered with a verdict the model would guess.
//!
//! A DAQ at 25.6 or 51.2 kHz, rates vibration systems use, is no integer multiple of the model's
//! 20 kHz: the service resamples such records itself (25/32, 25/64), and the same gear at the same
//! seed must look as it does at 20 kHz.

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
        r.assert_problem(422, "folded into its band from above the Nyquist frequency");
        assert_eq!(
            r.problem_type(),
            "urn:gearbox-diag:problem:outside-training",
            "{depth} mm, unfiltered: {}",
            r.body
        );
        let detail = r.body["detail"].as_str().unwrap();
        for part in [
            "without an anti-alias filter",
            "mesh harmonic",
            "anti_alias_attenuation_db",
        ] {
            assert!(detail.contains(part), "{depth} mm: {detail}");
        }
    }
    server.shutdown().await;
}

/// The samples of `record`'s channel `name`.
fn channel(record: &Value, name: &str) -> Vec<f64> {
    let c = record["channels"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["name"] == name)
        .unwrap();
    serde_json::from_value(c["samples"].clone()).unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_daq_at_25_6_or_51_2_khz_is_resampled_and_diagnosed_alike() {
    let server = Server::start(config("rational-rate")).await;
    let at = |rate: f64, depth: f64, seed: u64| {
        json!({"crack_depth_mm": depth, "seed": seed, "snr_db": 30, "duration_s": 1.0,
               "sample_rate_hz": rate})
    };
    for (depth, expected, seed) in [(0.0, "healthy", 21), (3.1, "cracked", 22)] {
        let base = server.simulate(&at(FS, depth, seed)).await;
        let want = server.post_json("/diagnose", "/diagnose", &base).await;
        assert_eq!(want.status, 200, "{}", want.body);
        for rate in [25_600.0, 51_200.0] {
            let record = server.simulate(&at(rate, depth, seed)).await;
            let r = server.post_json("/diagnose", "/diagnose", &record).await;
            assert_eq!(r.status, 200, "{rate} Hz, {depth} mm: {}", r.body);
            assert_eq!(r.body["verdict"], expected, "{rate} Hz: {}", r.body);
            assert_eq!(r.body["verdict"], want.body["verdict"]);
            let warnings = r.body["warnings"].to_string();
            assert!(
                warnings.contains(&format!("resampled from {rate} Hz")),
                "{warnings}"
            );
            assert!(!warnings.contains("outside the range"), "{warnings}");
            // The speed read from the resampled record is the one read at 20 kHz: a wrong
            // time base would scale it by the rate error.
            let (got, base_speed) = (
                r.body["shaft_speed"]["hz"].as_f64().unwrap(),
                want.body["shaft_speed"]["hz"].as_f64().unwrap(),
            );
            assert!(
                (got / base_speed - 1.0).abs() < 1e-4,
                "{got} vs {base_speed}"
            );
        }
    }
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_clean_record_resampled_from_25_6_khz_is_the_record_taken_at_20_khz() {
    // An independent truth for the resampler: the simulator integrates the same gear at either
    // rate, so below the DAQ's pass-band edge (8 kHz) the two must be one waveform; what differs
    // is integration error and the two filters' transition bands.
    let server = Server::start(config("rational-waveform")).await;
    let at = |rate: f64| json!({"crack_depth_mm": 1.3, "seed": 5, "duration_s": 0.2, "sample_rate_hz": rate});
    let direct = channel(&server.simulate(&at(FS)).await, "pinion_y");
    let record = server.simulate(&at(25_600.0)).await;
    let change =
        gearbox_diag::learn::diagnosis::resample::RateChange::between(25_600.0, FS).unwrap();
    let taken = channel(&record, "pinion_y");
    let resampled = change.apply(&taken);
    // The resampled record starts a filter's half-length into the one sent.
    let direct = &direct[change.first_output(taken.len())..];
    let n = direct.len().min(resampled.len());
    let mid = 0..n;
    let power = |x: &[f64]| x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64;
    let diff: Vec<f64> = mid.clone().map(|i| resampled[i] - direct[i]).collect();
    let relative = (power(&diff) / power(&direct[mid])).sqrt();
    // 0.1 % in a run at the time of writing; one sample of misalignment makes it about 140 %.
    assert!(relative < 0.01, "resampled differs by {relative} rms");
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_odd_rate_is_refused_by_name_and_a_short_record_told_what_it_needs() {
    let server = Server::start(config("odd-rate")).await;
    let mut record = server.window(0.0, 3).await;
    // 3002/3001 of 20 kHz: no fraction with a denominator up to 1000 comes within a part per
    // million, and a rate below the model's lacks its band.
    for rate in [FS * 3002.0 / 3001.0, 19_000.0] {
        record["sample_rate_hz"] = json!(rate);
        let r = server.post_json("/diagnose", "/diagnose", &record).await;
        r.assert_problem(422, "1.28x");
        assert!(r.body["detail"]
            .as_str()
            .unwrap()
            .contains(&format!("{rate} Hz")));
    }
    // At 25.6 kHz a window takes 1280 samples, and the resampler's ends 64 more: a record of
    // 1300 is refused with the count and the time it spans there.
    let record = server
        .simulate(&json!({"crack_depth_mm": 0.0, "seed": 4, "snr_db": 30,
                          "duration_s": 1300.0 / 25_600.0, "sample_rate_hz": 25_600.0}))
        .await;
    assert_eq!(channel(&record, "pinion_y").len(), 1300);
    let r = server.post_json("/diagnose", "/diagnose", &record).await;
    r.assert_problem(422, "needs at least 1344 (one window of 0.0525 s)");
    server.shutdown().await;
}
