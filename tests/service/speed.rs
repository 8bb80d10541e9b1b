//! The shaft speed of /diagnose: omitted, given a few per cent off, or from a tachometer, the
//! records of the simulator are diagnosed at their true speed and the response says where it
//! came from; a record without mesh lines, or read at a speed its features belie, is refused;
//! a record whose speed drifts is order-tracked, or refused when it cannot be.

use serde_json::{json, Value};

use crate::support::{config, Reply, Server};

/// The simulator's default speed, Hz.
const TRUE_HZ: f64 = 30.0;
const FS: f64 = 20_000.0;

/// A 1 s simulated record (speed as the simulator sends it).
async fn record(server: &Server, crack_depth_mm: f64, snr_db: Option<f64>, seed: u64) -> Value {
    server
        .simulate(
            &json!({"crack_depth_mm": crack_depth_mm, "seed": seed, "snr_db": snr_db,
                          "duration_s": 1.0, "speed_hz": TRUE_HZ}),
        )
        .await
}

/// `record` with its speed omitted (`None`) or given `off` (relative) from the true one.
fn with_speed(record: &Value, off: Option<f64>) -> Value {
    let mut r = record.clone();
    let map = r.as_object_mut().unwrap();
    match off {
        Some(off) => map.insert("shaft_speed_hz".into(), json!(TRUE_HZ * (1.0 + off))),
        None => map.remove("shaft_speed_hz"),
    };
    r
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn records_given_a_wrong_speed_or_none_are_diagnosed_at_their_own() {
    let server = Server::start(config("speed")).await;
    let offsets = [
        None,
        Some(0.01),
        Some(0.03),
        Some(0.05),
        Some(-0.05),
        Some(0.10),
    ];
    for (depth, expected) in [(0.0, "healthy"), (3.1, "cracked")] {
        for (i, snr) in [None, Some(20.0), Some(10.0)].into_iter().enumerate() {
            let base = record(&server, depth, snr, 3 + i as u64).await;
            let records: Vec<Value> = offsets.iter().map(|&o| with_speed(&base, o)).collect();
            let r = server
                .post_json("/diagnose", "/diagnose", &json!({ "records": records }))
                .await;
            assert_eq!(r.status, 200, "{depth} mm, {snr:?} dB: {}", r.body);
            for (result, off) in r.body["results"].as_array().unwrap().iter().zip(offsets) {
                let what = format!("{depth} mm, {snr:?} dB, off {off:?}");
                assert_eq!(result["verdict"], expected, "{what}: {result}");
                let speed = &result["shaft_speed"];
                let hz = speed["hz"].as_f64().unwrap();
                assert!((hz / TRUE_HZ - 1.0).abs() < 1e-3, "{what}: {speed}");
                assert_eq!(speed["source"], "estimated", "{what}: {speed}");
                match off {
                    None => assert!(speed["given_hz"].is_null(), "{speed}"),
                    Some(_) => {
                        assert!(speed["given_hz"].as_f64().is_some(), "{speed}");
                        let warned = result["warnings"].as_array().is_some_and(|w| {
                            w.iter().any(|w| w.as_str().unwrap().contains("off the"))
                        });
                        assert!(warned, "{what}: {result}");
                    }
                }
            }
        }
    }
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_close_speed_is_refined_and_a_tachometer_gives_the_speed() {
    let server = Server::start(config("speed-tach")).await;
    let base = record(&server, 0.0, Some(20.0), 8).await;
    let close = server
        .post_json("/diagnose", "/diagnose", &with_speed(&base, Some(0.002)))
        .await;
    assert_eq!(close.status, 200, "{}", close.body);
    let speed = &close.body["shaft_speed"];
    assert_eq!(speed["source"], "refined", "{speed}");
    assert!((speed["hz"].as_f64().unwrap() / TRUE_HZ - 1.0).abs() < 1e-4);

    // Once-per-revolution pulses from the known speed, as a plant's keyphasor sends them.
    let n = base["channels"][0]["samples"].as_array().unwrap().len();
    let pulses: Vec<f64> = (0..n)
        .map(|i| {
            let revolution = (i as f64 / FS * TRUE_HZ + 0.25).fract();
            if revolution < 0.1 {
                5.0
            } else {
                0.0
            }
        })
        .collect();
    let mut tach = with_speed(&base, None);
    tach["channels"].as_array_mut().unwrap().push(
        json!({"name": "keyphasor", "quantity": "tachometer", "unit": "V", "samples": pulses}),
    );
    let r = server.post_json("/diagnose", "/diagnose", &tach).await;
    assert_eq!(r.status, 200, "{}", r.body);
    assert_eq!(r.body["verdict"], "healthy", "{}", r.body);
    let speed = &r.body["shaft_speed"];
    assert_eq!(speed["source"], "tachometer", "{speed}");
    assert!((speed["hz"].as_f64().unwrap() / TRUE_HZ - 1.0).abs() < 1e-4);
    let warnings = r.body["warnings"].to_string();
    assert!(
        !warnings.contains("keyphasor"),
        "a tachometer is used: {warnings}"
    );

    // A tachometer 5 % off the mesh lines (a wrong gear ratio to the keyphasor's shaft, say),
    // inside the trained speeds: the tachometer's speed is used, and the record averaged at it
    // lies far outside the training (it was answered, with the warning alone): refused, the
    // tachometer's disagreement in the detail.
    let fast: Vec<f64> = (0..n)
        .map(|i| f64::from(u8::from((i as f64 / FS * TRUE_HZ * 1.05).fract() < 0.1)))
        .collect();
    let last = tach["channels"].as_array().unwrap().len() - 1;
    tach["channels"][last]["samples"] = json!(fast);
    let r = server.post_json("/diagnose", "/diagnose", &tach).await;
    r.assert_problem(422, "far outside the range the model was trained on");
    r.assert_problem(422, "the tachometer gives 31.4998 Hz but the mesh lines");
    assert_eq!(
        r.problem_type(),
        "urn:gearbox-diag:problem:outside-training"
    );

    // Two pulses per revolution: twice the speed, which a comb confirms on the even mesh
    // harmonics; the odd ones halfway between give it away, in a warning. At that speed,
    // outside the trained ones, the record lies outside the training (it was answered):
    // refused, the warning in the detail.
    let twice: Vec<f64> = (0..n)
        .map(|i| f64::from(u8::from((i as f64 / FS * TRUE_HZ * 2.0).fract() < 0.1)))
        .collect();
    tach["channels"][last]["samples"] = json!(twice);
    let r = server.post_json("/diagnose", "/diagnose", &tach).await;
    r.assert_problem(422, "Hz from the tachometer, outside the trained 25-35 Hz");
    r.assert_problem(422, "halfway between");
    r.assert_problem(422, "pulses per revolution");
    assert_eq!(
        r.problem_type(),
        "urn:gearbox-diag:problem:outside-training"
    );
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn white_noise_has_no_mesh_line_and_is_refused() {
    let server = Server::start(config("speed-noise")).await;
    let base = record(&server, 0.0, None, 1).await;
    let mut noise = base.clone();
    let mut state = 0x2545_f491_4f6c_dd1d_u64;
    for channel in noise["channels"].as_array_mut().unwrap() {
        let n = channel["samples"].as_array().unwrap().len();
        let samples: Vec<f64> = (0..n)
            .map(|_| {
                // xorshift: uniform noise is white enough for a spectrum.
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
            })
            .collect();
        channel["samples"] = json!(samples);
    }
    for off in [None, Some(0.0)] {
        let r = server
            .post_json("/diagnose", "/diagnose", &with_speed(&noise, off))
            .await;
        r.assert_problem(422, "mesh line");
        assert_eq!(r.problem_type(), "urn:gearbox-diag:problem:no-mesh-line");
    }
    server.shutdown().await;
}

/// A healthy record of `duration_s` at `speed_hz` (20 dB) as simulated, and the reply to it sent
/// without its speed.
async fn healthy_without_speed(
    server: &Server,
    speed_hz: f64,
    duration_s: f64,
    seed: u64,
) -> (Value, Reply) {
    let record = server
        .simulate(&json!({"crack_depth_mm": 0.0, "seed": seed, "snr_db": 20.0,
                          "duration_s": duration_s, "speed_hz": speed_hz}))
        .await;
    let reply = server
        .post_json("/diagnose", "/diagnose", &with_speed(&record, None))
        .await;
    (record, reply)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_record_outside_the_searched_speeds_is_refused_not_read_at_a_multiple() {
    let server = Server::start(config("speed-outside")).await;
    // The default model searches 20-42 Hz; a healthy 16 Hz record's lines read as a 32 Hz comb
    // (it came back cracked), its odd mesh harmonics halfway between that comb's.
    let (slow, r) = healthy_without_speed(&server, 16.0, 1.0, 21).await;
    r.assert_problem(422, "halfway between");
    assert_eq!(r.problem_type(), "urn:gearbox-diag:problem:no-mesh-line");
    let likely = |detail: &str| -> f64 {
        let tail = detail.split("turning at ").nth(1).unwrap();
        tail[..tail.find(' ').unwrap()].parse().unwrap()
    };
    let detail = r.body["detail"].as_str().unwrap();
    assert!((likely(detail) / 16.0 - 1.0).abs() < 1e-3, "{detail}");
    // A 12 Hz record reads as a 36 Hz comb (every third mesh harmonic), with nothing halfway:
    // caught by the model's check instead, every window outside the training range.
    let (_, r) = healthy_without_speed(&server, 12.0, 1.0, 23).await;
    r.assert_problem(422, "not credible");
    assert_eq!(r.problem_type(), "urn:gearbox-diag:problem:no-mesh-line");
    // A 50 Hz record's lines are the even harmonics of a 25 Hz comb (it was answered at 25 Hz,
    // averaged over two revolutions, with no warning).
    let (fast, r) = healthy_without_speed(&server, 50.0, 1.0, 22).await;
    r.assert_problem(422, "multiples of 2");
    assert_eq!(r.problem_type(), "urn:gearbox-diag:problem:no-mesh-line");
    let detail = r.body["detail"].as_str().unwrap();
    assert!((likely(detail) / 50.0 - 1.0).abs() < 1e-3, "{detail}");
    // Given at half its speed, which the lines confirm: the plant's speed keeps its answer,
    // with the doubt as a warning.
    let mut half = fast.clone();
    half["shaft_speed_hz"] = json!(25.0);
    let r = server.post_json("/diagnose", "/diagnose", &half).await;
    assert_eq!(r.status, 200, "{}", r.body);
    assert_eq!(r.body["shaft_speed"]["source"], "given", "{}", r.body);
    let warnings = r.body["warnings"].to_string();
    assert!(
        warnings.contains("multiples of 2") && warnings.contains("turning at 50.0"),
        "{}",
        r.body
    );
    // One 0.05 s window of it, too short to check for drift and too short for a drift to
    // smear it into the pattern: refused as well (it was answered at 25 Hz, cracked). A window
    // inside the range is answered.
    let (_, r) = healthy_without_speed(&server, 50.0, 0.05, 22).await;
    r.assert_problem(422, "multiples of 2");
    let detail = r.body["detail"].as_str().unwrap();
    assert!((likely(detail) / 50.0 - 1.0).abs() < 1e-2, "{detail}");
    // (A window cannot pin the speed to the 1e-5 the average needs, so the training-range
    // check may refuse it; the pattern check must not.)
    let (_, r) = healthy_without_speed(&server, 30.0, 0.05, 22).await;
    let detail = r.body["detail"].as_str().unwrap_or_default();
    assert!(
        r.status == 200 || (r.status == 422 && detail.contains("not credible")),
        "{}",
        r.body
    );
    assert!(!detail.contains("turning at"), "{}", r.body);
    // Given, the speed is right but the record is unlike the training (it came back cracked,
    // with a warning only): refused as such, naming the speed and the trained range.
    let r = server.post_json("/diagnose", "/diagnose", &slow).await;
    r.assert_problem(
        422,
        "at the shaft speed of 16.0000 Hz, outside the trained 25-35 Hz",
    );
    assert_eq!(
        r.problem_type(),
        "urn:gearbox-diag:problem:outside-training"
    );
    server.shutdown().await;
}

/// A 1 s record whose speed follows `profile` about the true speed.
async fn drifting(server: &Server, profile: Value, crack_depth_mm: f64, seed: u64) -> Value {
    server
        .simulate(
            &json!({"crack_depth_mm": crack_depth_mm, "seed": seed, "snr_db": 20,
                          "duration_s": 1.0, "speed_hz": TRUE_HZ, "speed_profile": profile}),
        )
        .await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_record_whose_speed_drifts_is_order_tracked_or_refused_never_called_cracked() {
    let server = Server::start(config("speed-drift")).await;
    // +-2 % over the record (before order tracking it read every healthy record as cracked)
    // and a 1 % ramp: averaged at uniform shaft angle and diagnosed at their mean speed.
    let profiles = [
        json!({"kind": "sinusoidal", "relative_amplitude": 0.02, "period_s": 1.2}),
        json!({"kind": "ramp", "relative_change": 0.01}),
    ];
    for (i, profile) in profiles.into_iter().enumerate() {
        for (depth, expected) in [(0.0, "healthy"), (3.1, "cracked")] {
            let body = drifting(&server, profile.clone(), depth, 40 + i as u64).await;
            for off in [Some(0.0), None] {
                let what = format!("{profile}, {depth} mm, off {off:?}");
                let r = server
                    .post_json("/diagnose", "/diagnose", &with_speed(&body, off))
                    .await;
                assert_eq!(r.status, 200, "{what}: {}", r.body);
                assert_eq!(r.body["verdict"], expected, "{what}: {}", r.body);
                let speed = &r.body["shaft_speed"];
                let drift = &speed["drift"];
                let (lo, hi) = (drift["lowest_hz"].as_f64(), drift["highest_hz"].as_f64());
                let (lo, hi) = (lo.unwrap(), hi.unwrap());
                assert!(hi / lo - 1.0 > 0.003 && lo < hi, "{what}: {speed}");
                // The mean speed, among the parts' and near the nominal one.
                let hz = speed["hz"].as_f64().unwrap();
                assert!(hz > lo * 0.995 && hz < hi * 1.005, "{what}: {speed}");
                assert!((hz / TRUE_HZ - 1.0).abs() < 0.01, "{what}: {speed}");
                let warnings = r.body["warnings"].to_string();
                assert!(warnings.contains("order tracking"), "{what}: {warnings}");
            }
        }
    }
    // At the low end of the range, with the speed omitted, the whole record's smeared lines
    // read best as a comb at 3/2 of the speed (every record was refused); its quarters, each
    // read alone, agree on the speed, and the record is read around theirs.
    for (depth, expected) in [(0.0, "healthy"), (2.2, "cracked")] {
        let profile = json!({"kind": "sinusoidal", "relative_amplitude": 0.02, "period_s": 1.0});
        let body = server
            .simulate(&json!({"crack_depth_mm": depth, "seed": 1, "snr_db": 20,
                              "duration_s": 1.0, "speed_hz": 26.5, "speed_profile": profile}))
            .await;
        let r = server
            .post_json("/diagnose", "/diagnose", &with_speed(&body, None))
            .await;
        assert_eq!(r.status, 200, "26.5 Hz, {depth} mm: {}", r.body);
        assert_eq!(
            r.body["verdict"], expected,
            "26.5 Hz, {depth} mm: {}",
            r.body
        );
        let hz = r.body["shaft_speed"]["hz"].as_f64().unwrap();
        assert!((hz / 26.5 - 1.0).abs() < 1e-3, "{}", r.body["shaft_speed"]);
        let warnings = r.body["warnings"].to_string();
        assert!(warnings.contains("most of its parts"), "{warnings}");
    }
    // A fluctuation of +-8 % is more than tracking is trusted with: refused, not diagnosed.
    let wild = json!({"kind": "sinusoidal", "relative_amplitude": 0.08, "period_s": 1.0});
    let body = drifting(&server, wild, 0.0, 50).await;
    let r = server
        .post_json("/diagnose", "/diagnose", &with_speed(&body, Some(0.0)))
        .await;
    r.assert_problem(422, "parts give");
    assert_eq!(r.problem_type(), "urn:gearbox-diag:problem:speed-drift");
    // Steady records, down to 5 dB, healthy or cracked, are not refused for their speed (a
    // healthy 1 s record at 5 dB is too noisy to tell from a 1.3 mm crack: that refusal is
    // the noise's, not the speed's).
    for (depth, snr, seed) in [
        (0.0, None, 1),
        (0.0, Some(5.0), 2),
        (3.1, Some(5.0), 3),
        (1.3, Some(10.0), 4),
    ] {
        let body = record(&server, depth, snr, seed).await;
        let r = server
            .post_json("/diagnose", "/diagnose", &with_speed(&body, None))
            .await;
        let noise = r.status == 422 && r.problem_type() == "urn:gearbox-diag:problem:too-noisy";
        assert!(
            r.status == 200 || (noise && depth == 0.0),
            "{depth} mm at {snr:?} dB: {}",
            r.body
        );
    }
    server.shutdown().await;
}
