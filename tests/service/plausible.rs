//! Hostile values in a record: samples no sensor reports, a glitch spike inside the bounds, a
//! seeded sweep of odd but finite records, and a record too noisy to trust. Each gets a 422
//! naming the channel and index, a warning, or a verdict whose numbers are numbers; never a 500
//! or a null.

use serde_json::{json, Value};

use crate::support::{assert_still_serving, config, Reply, Server};

/// One simulated record of `duration_s` in the /diagnose shape.
async fn record(server: &Server, crack_depth_mm: f64, duration_s: f64, seed: u64) -> Value {
    server
        .simulate(
            &json!({"crack_depth_mm": crack_depth_mm, "seed": seed, "snr_db": 30,
                          "duration_s": duration_s}),
        )
        .await
}

fn set_samples(record: &mut Value, f: impl Fn(usize, f64) -> f64) {
    for c in record["channels"].as_array_mut().unwrap() {
        let samples: Vec<f64> = c["samples"]
            .as_array()
            .unwrap()
            .iter()
            .enumerate()
            .map(|(i, v)| f(i, v.as_f64().unwrap()))
            .collect();
        c["samples"] = json!(samples);
    }
}

/// The warnings of a 200 answer (the field is left out when there are none).
fn warnings(body: &Value) -> Vec<String> {
    body["warnings"]
        .as_array()
        .map(|w| w.iter().map(|s| s.as_str().unwrap().to_string()).collect())
        .unwrap_or_default()
}

/// Panics unless a 200 answer has finite numbers where the schema promises numbers.
fn assert_numbers(body: &Value) {
    let depth = &body["crack_depth_mm"];
    assert!(depth.as_f64().is_some_and(f64::is_finite), "{body}");
    for (class, p) in body["probabilities"].as_object().unwrap() {
        let p = p.as_f64().unwrap_or(f64::NAN);
        assert!((0.0..=1.0).contains(&p), "{class}: {body}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn samples_beyond_the_physical_bound_are_a_422_naming_channel_and_index() {
    let server = Server::start(config("plausible-bound")).await;
    let window = server.window(0.0, 3).await;
    let mut huge = window.clone();
    set_samples(&mut huge, |_, _| 1e308);
    let r = server.post_json("/diagnose", "/diagnose", &huge).await;
    r.assert_problem(422, "sample 0 is 1e308 m/s^2");
    assert_eq!(
        r.problem_type(),
        "urn:gearbox-diag:problem:implausible-record"
    );

    let mut one = record(&server, 0.0, 1.0, 4).await;
    let name = one["channels"][0]["name"].as_str().unwrap().to_string();
    one["channels"][0]["samples"][9000] = json!(1e160);
    let r = server.post_json("/diagnose", "/diagnose", &one).await;
    r.assert_problem(422, &format!("channel `{name}`: sample 9000 is 1e160"));

    // In g the bound is the same acceleration, so 1e5 g (about 1e6 m/s^2) is refused too.
    let mut in_g = window.clone();
    for c in in_g["channels"].as_array_mut().unwrap() {
        c["unit"] = json!("g");
    }
    in_g["channels"][0]["samples"][5] = json!(2e5);
    let r = server.post_json("/diagnose", "/diagnose", &in_g).await;
    r.assert_problem(422, "sample 5 is 2e5 g");

    let batch = json!({"records": [window.clone(), huge]});
    let r = server.post_json("/diagnose", "/diagnose", &batch).await;
    r.assert_problem(422, "record 1");
    assert_eq!(
        r.problem_type(),
        "urn:gearbox-diag:problem:implausible-record"
    );
    assert_still_serving(&server, &window).await;
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_spike_inside_the_bound_warns_or_is_refused_but_never_reads_as_a_crack() {
    let server = Server::start(config("plausible-spike")).await;
    let healthy = record(&server, 0.0, 1.0, 5).await;
    let r = server.post_json("/diagnose", "/diagnose", &healthy).await;
    assert_eq!(r.status, 200, "{}", r.body);
    let spike_free = warnings(&r.body)
        .iter()
        .all(|w| !w.contains("robust standard deviations"));
    assert!(spike_free, "a clean record warns of spikes: {}", r.body);

    // A glitch of 1e5 m/s^2 (well inside the bound) in a record of a few m/s^2.
    let mut glitch = healthy.clone();
    glitch["channels"][0]["samples"][12_345] = json!(1e5);
    let r = server.post_json("/diagnose", "/diagnose", &glitch).await;
    r.assert_problem(422, "index 12345");
    assert_eq!(
        r.problem_type(),
        "urn:gearbox-diag:problem:implausible-record"
    );

    // A smaller spike that carries little energy: served, with a warning naming it.
    let mut small = healthy.clone();
    let rms = {
        let s = small["channels"][0]["samples"].as_array().unwrap();
        (s.iter().map(|v| v.as_f64().unwrap().powi(2)).sum::<f64>() / s.len() as f64).sqrt()
    };
    small["channels"][0]["samples"][100] = json!(30.0 * rms);
    let r = server.post_json("/diagnose", "/diagnose", &small).await;
    assert_eq!(r.status, 200, "{}", r.body);
    assert_numbers(&r.body);
    let warned = warnings(&r.body)
        .iter()
        .any(|w| w.contains("the first at index 100") && w.contains("robust standard deviations"));
    assert!(warned, "{}", r.body);

    // The deepest simulated crack is vibration, not a glitch: no spike warning.
    let cracked = record(&server, 3.8, 1.0, 6).await;
    let r = server.post_json("/diagnose", "/diagnose", &cracked).await;
    assert_eq!(r.status, 200, "{}", r.body);
    assert_numbers(&r.body);
    let spike_free = warnings(&r.body)
        .iter()
        .all(|w| !w.contains("robust standard deviations"));
    assert!(spike_free, "a cracked record warns of spikes: {}", r.body);
    server.shutdown().await;
}

/// `POST /diagnose` of `body` with channel `k`'s samples replaced by `x`.
async fn post_channel(server: &Server, body: &Value, k: usize, x: Vec<f64>) -> Reply {
    let mut body = body.clone();
    body["channels"][k]["samples"] = json!(x);
    server.post_json("/diagnose", "/diagnose", &body).await
}

/// A plant's glitches that are not spikes: a dead channel, a dropout, a converter stuck on one
/// value, a buffer padded with zeros and a clipped sensor are refused with the channel named;
/// light clipping and an 8-bit converter are answered, the clipping with a warning.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn dead_held_and_clipped_channels_are_refused_with_the_channel_named() {
    let server = Server::start(config("plausible-glitch")).await;
    let healthy = record(&server, 0.0, 1.0, 8).await;
    let name = |k: usize| healthy["channels"][k]["name"].as_str().unwrap().to_string();
    let samples = |k: usize| -> Vec<f64> {
        healthy["channels"][k]["samples"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect()
    };
    let refused = |r: &Reply, needle: &str| {
        r.assert_problem(422, needle);
        assert_eq!(
            r.problem_type(),
            "urn:gearbox-diag:problem:implausible-record"
        );
    };

    let r = post_channel(&server, &healthy, 1, vec![0.0; samples(1).len()]).await;
    refused(
        &r,
        &format!("channel `{}`: every one of its 20000 samples is 0", name(1)),
    );

    // 2 ms of zeros (40 samples at 20 kHz), a held value and a zero-padded tail.
    let mut dropout = samples(0);
    dropout[9_000..9_040].fill(0.0);
    let r = post_channel(&server, &healthy, 0, dropout).await;
    refused(
        &r,
        &format!(
            "channel `{}`: 40 consecutive samples from index 9000 (2.0 ms)",
            name(0)
        ),
    );
    let mut stuck = samples(1);
    let held = stuck[4_999];
    stuck[5_000..5_999].fill(held);
    let r = post_channel(&server, &healthy, 1, stuck).await;
    refused(&r, "1000 consecutive samples from index 4999 (50.0 ms)");
    let mut padded = samples(0);
    padded[18_000..].fill(0.0);
    let r = post_channel(&server, &healthy, 0, padded).await;
    refused(&r, "2000 consecutive samples from index 18000");
    // A channel stuck at zero but for one glitch sample: all but one sample on a rail, but a
    // held stretch, not clipping.
    let mut glitch = vec![0.0; samples(0).len()];
    glitch[12_000] = 1.0;
    let r = post_channel(&server, &healthy, 0, glitch).await;
    refused(&r, "12000 consecutive samples from index 0 (600.0 ms)");
    // 15 equal samples are still vibration to these checks.
    let mut short = samples(0);
    short[9_000..9_015].fill(0.0);
    let r = post_channel(&server, &healthy, 0, short).await;
    assert_eq!(r.status, 200, "{}", r.body);

    // Clipped at 60 % of the peak: several per cent of the samples on the rails.
    let x = samples(0);
    let peak = x.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    let clipped: Vec<f64> = x.iter().map(|v| v.clamp(-0.6 * peak, 0.6 * peak)).collect();
    let r = post_channel(&server, &healthy, 0, clipped).await;
    refused(&r, &format!("channel `{}`: ", name(0)));
    r.assert_problem(422, "clipped by a sensor, amplifier or converter");

    // Only the 40 largest samples cut to the 40th's value: 0.2 %, answered with a warning.
    let mut sorted = x.clone();
    sorted.sort_by(f64::total_cmp);
    let top = sorted[x.len() - 40];
    let light: Vec<f64> = x.iter().map(|v| v.min(top)).collect();
    let r = post_channel(&server, &healthy, 0, light).await;
    assert_eq!(r.status, 200, "{}", r.body);
    assert_numbers(&r.body);
    let warned = warnings(&r.body)
        .iter()
        .any(|w| w.contains("40 samples (0.20% of them)") && w.contains("lightly clipped"));
    assert!(warned, "{}", r.body);

    // An 8-bit converter repeats codes but holds no stretch and clips nothing.
    let step = peak / 128.0;
    let coarse: Vec<f64> = x.iter().map(|v| (v / step).round() * step).collect();
    let r = post_channel(&server, &healthy, 0, coarse).await;
    assert_eq!(r.status, 200, "{}", r.body);
    assert_numbers(&r.body);
    // So is a single 0.05 s window through it (1000 samples: 11 on its rails would refuse it).
    let mut window = server.window(0.0, 9).await;
    set_samples(&mut window, |_, v| (v / step).round() * step);
    let r = server.post_json("/diagnose", "/diagnose", &window).await;
    assert_eq!(r.status, 200, "{}", r.body);
    assert_still_serving(&server, &healthy).await;
    server.shutdown().await;
}

/// The per-sample dB figure of a noisy-record warning, if the answer has one.
fn noisy_snr_db(body: &Value) -> Option<f64> {
    warnings(body).iter().find_map(|w| {
        let tail = w.split("the record is noisy:").nth(1)?;
        let tail = tail.split(" channel is ").nth(1)?;
        tail[..tail.find(' ')?].parse().ok()
    })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_noisy_record_is_warned_and_refused_unless_it_reads_as_a_deeper_crack() {
    let server = Server::start(config("plausible-noise")).await;
    // (duration, SNR, warned, range the per-sample figure must read in): what decides is the
    // SNR after averaging, so a 4 s record at 5 dB (four times the revolutions of a 1 s one) is
    // not warned, nor a window (1.5 revolutions, not judged). Simulated records carry the other
    // shaft's vibration, which reads as noise: at 20 dB 14-20 dB, a 30 dB window about 16.
    let cases = [
        (1.0f64, 5.0, true, (4.0, 6.0)),
        (1.0, 20.0, false, (13.0, 21.0)),
        (4.0, 5.0, false, (4.0, 6.0)),
        (0.05, 30.0, false, (10.0, 31.0)),
    ];
    for depth in [0.0, 3.1] {
        for (i, (duration_s, snr, warned, (lo, hi))) in cases.into_iter().enumerate() {
            let noisy = server
                .simulate(
                    &json!({"crack_depth_mm": depth, "seed": 31 + i, "snr_db": snr,
                                  "duration_s": duration_s}),
                )
                .await;
            let r = server.post_json("/diagnose", "/diagnose", &noisy).await;
            let what = format!("{duration_s} s at {snr} dB, {depth} mm");
            if warned && depth == 0.0 {
                // Healthy at this noise reads as healthy or as a 1.3 mm crack alike: refused,
                // with the record length that would average it to a firm verdict.
                r.assert_problem(
                    422,
                    "too noisy to tell a healthy pinion from a 1.3 mm crack",
                );
                assert_eq!(r.problem_type(), "urn:gearbox-diag:problem:too-noisy");
                assert!(
                    r.body["detail"]
                        .as_str()
                        .unwrap()
                        .contains(" s at this speed"),
                    "{what}: {}",
                    r.body
                );
                continue;
            }
            assert_eq!(r.status, 200, "{what}: {}", r.body);
            assert_numbers(&r.body);
            let read = r.body["snr_db"].as_f64().unwrap();
            let averaged = r.body["averaged_snr_db"].as_f64().unwrap();
            assert!(read > lo && read < hi, "{what}: {read}");
            // Averaging over R revolutions (30 a second) adds 10 log10(R / 0.9) dB.
            let want = 10.0 * (30.0 * duration_s / 0.9).log10();
            assert!(
                (averaged - read - want).abs() < 0.1,
                "{what}: {read} -> {averaged}"
            );
            if duration_s < 0.2 {
                // Why a window is not judged: even at 30 dB it reads below the threshold.
                assert!(averaged < 22.5, "{what}: {averaged}");
            }
            match noisy_snr_db(&r.body) {
                Some(figure) => {
                    assert!(warned, "{what}: {}", r.body);
                    assert!((figure - read).abs() < 0.05, "{figure} vs {read}");
                }
                None => assert!(!warned, "{what}, no warning: {}", r.body),
            }
        }
    }
    // Both 1 s records at 5 dB were counted as noisy, the refused one too, no other.
    let metrics = server.get("/metrics").await;
    let text = metrics.body.as_str().unwrap();
    assert!(text.contains("gearbox_noisy_records_total 2\n"), "{text}");
    server.shutdown().await;
}

/// A seeded sweep of finite records: random magnitudes from 1e-300 to 1e308, constants,
/// single spikes, alternating extremes. None may get a 5xx or a null number.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn no_finite_record_reaches_a_500_or_a_null_number() {
    let server = Server::start(config("plausible-sweep")).await;
    let window = server.window(2.0, 7).await;
    let mut state: u64 = 0x9e37_79b9_7f4a_7c15;
    let mut next = move || {
        // xorshift64*: a fixed sequence, so a failure reproduces.
        state ^= state >> 12;
        state ^= state << 25;
        state ^= state >> 27;
        (state.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
    };
    let (mut served, mut refused) = (0, 0);
    for case in 0..60 {
        let exponent = -300.0 + next() * 608.0;
        let scale = 10f64.powf(exponent);
        let shape = case % 4;
        let spike_at = (next() * 900.0) as usize;
        let mut body = window.clone();
        set_samples(&mut body, |i, v| match shape {
            0 => v * scale,
            1 => scale,
            2 if i == spike_at => scale,
            2 => v,
            _ => {
                if i % 2 == 0 {
                    scale
                } else {
                    -scale
                }
            }
        });
        let r = server.post_json("/diagnose", "/diagnose", &body).await;
        match r.status {
            200 => {
                assert_numbers(&r.body);
                served += 1;
            }
            422 => refused += 1,
            s => panic!(
                "case {case} (shape {shape}, scale {scale:e}): {s} {}",
                r.body
            ),
        }
    }
    assert!(
        served > 0 && refused > 0,
        "{served} served, {refused} refused"
    );
    assert_still_serving(&server, &window).await;
    server.shutdown().await;
}
