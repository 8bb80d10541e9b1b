//! A healthy-only model through the admin API and `POST /diagnose` (issue 16).

use std::time::Duration;

use serde_json::json;

use crate::support::{config, tiny_training, Server};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_healthy_only_model_is_retrained_shown_and_answers_with_a_score() {
    let server = Server::start(config("healthy-only")).await;
    let mut request = tiny_training(61);
    request["model"] = json!("plant-h");
    request["runs_per_class"] = json!(8);
    request["record_s"] = json!(0.2);
    request["healthy_only"] = json!({"false_alarm_rate": 0.05});
    let done = server
        .retrain_to_success(&request, Duration::from_secs(120))
        .await;
    assert_eq!(done["activated"], true, "{done}");

    // GET /model shows the threshold, the target and the rates reached.
    let model = server.get("/model?model=plant-h").await;
    assert_eq!(model.status, 200);
    let h = &model.body["healthy_only"];
    assert!(h["threshold"].as_f64().unwrap() > 0.0, "{h}");
    assert_eq!(h["target_false_alarm_rate"], 0.05);
    assert!(h["out_of_fold_false_alarm_rate"].as_f64().unwrap() <= 0.05);
    assert!(h["held_out"]["window_false_alarm_rate"].is_number(), "{h}");
    assert_eq!(h["held_out"]["faulty"][0]["class"], "crack_3.1mm");
    assert_eq!(model.body["kind"], "healthy_only");
    assert_eq!(
        model.body["metadata"]["classes"].as_array().unwrap().len(),
        1
    );
    // The default model is a classifier: no such section.
    let default = server.get("/model").await;
    assert_eq!(default.body["kind"], "classifier");
    assert!(default.body["healthy_only"].is_null());

    // Diagnosis: healthy or anomalous, with the score against the threshold, never "cracked".
    for depth in [0.0, 3.1] {
        let window = server.window(depth, 7).await;
        let r = server
            .post_json("/diagnose", "/diagnose?model=plant-h", &window)
            .await;
        assert_eq!(r.status, 200, "{}", r.body);
        let verdict = r.body["verdict"].as_str().unwrap();
        assert!(["healthy", "anomalous"].contains(&verdict), "{}", r.body);
        let a = &r.body["anomaly"];
        let (score, threshold) = (
            a["score"].as_f64().unwrap(),
            a["threshold"].as_f64().unwrap(),
        );
        assert_eq!(a["alarm"], score > threshold);
        assert_eq!(verdict == "anomalous", score > threshold);
        assert_eq!(r.body["class"], verdict);
        assert_eq!(r.body["windows"][0]["anomaly"]["threshold"], a["threshold"]);
        // The classifier's answer to the same record has no anomaly section.
        let c = server.post_json("/diagnose", "/diagnose", &window).await;
        assert!(c.body.get("anomaly").is_none(), "{}", c.body);
    }
    let metrics = server.get("/metrics").await;
    let text = metrics.body.as_str().unwrap();
    assert!(
        text.contains("gearbox_diagnoses_total{verdict=\"anomalous\"}"),
        "the anomalous verdict is a metrics label"
    );
    server.shutdown().await;
}

/// A two-channel CSV recording of `rows` rows: two tones and pseudo-random noise, `gain` times.
fn recording_csv(rows: usize, seed: u64, gain: f64) -> String {
    let mut state = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
    let mut noise = move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let mut csv = String::from("a1,a2\n");
    for t in 0..rows {
        let phase = t as f64 * 0.05;
        let a1 = gain * (phase.sin() + 0.3 * noise());
        let a2 = gain * (0.5 * (3.0 * phase).cos() + 0.3 * noise());
        csv.push_str(&format!("{a1:.6},{a2:.6}\n"));
    }
    csv
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_dataset_of_healthy_recordings_alone_trains_a_healthy_only_model() {
    let server = Server::start(config("healthy-only-dataset")).await;
    let manifest = "[[recordings]]\nfile = \"h0.csv\"\nlabel = \"healthy\"\ngroup = \"load_0\"\n\n\
                    [[recordings]]\nfile = \"h1.csv\"\nlabel = \"healthy\"\ngroup = \"load_1\"\n\n\
                    [[recordings]]\nfile = \"h2.csv\"\nlabel = \"healthy\"\ngroup = \"load_2\"\n";
    let (h0, h1, h2) = (
        recording_csv(4096, 1, 1.0),
        recording_csv(4096, 2, 1.0),
        recording_csv(4096, 3, 1.0),
    );
    let uploaded = server
        .upload(&[
            ("manifest", None, manifest),
            ("file", Some("h0.csv"), &h0),
            ("file", Some("h1.csv"), &h1),
            ("file", Some("h2.csv"), &h2),
        ])
        .await;
    assert_eq!(uploaded.status, 201, "{}", uploaded.body);
    let dataset = uploaded.body["id"].as_str().unwrap().to_string();
    let body = json!({
        "model": "plant-u",
        "dataset": dataset,
        "held_out_fraction": 0.0,
        "recordings": {"window_samples": 256},
        "features": {"synchronous_average": false},
        "healthy_only": {"false_alarm_rate": 0.01}
    });
    server
        .retrain_to_success(&body, Duration::from_secs(120))
        .await;
    let model = server.get("/model?model=plant-u").await;
    assert_eq!(model.body["kind"], "healthy_only", "{}", model.body);
    assert_eq!(model.body["healthy_only"]["calibration_folds"], 3);

    // A record like the healthy ones, and one whose sensor reads three times as much.
    let record = |gain: f64, seed: u64| {
        let csv = recording_csv(1024, seed, gain);
        let mut a1 = Vec::new();
        let mut a2 = Vec::new();
        for line in csv.lines().skip(1) {
            let (x, y) = line.split_once(',').unwrap();
            a1.push(x.parse::<f64>().unwrap());
            a2.push(y.parse::<f64>().unwrap());
        }
        json!({"channels": [
            {"name": "a1", "quantity": "acceleration", "unit": "raw", "samples": a1},
            {"name": "a2", "quantity": "acceleration", "unit": "raw", "samples": a2}
        ]})
    };
    let healthy = server
        .post_json("/diagnose", "/diagnose?model=plant-u", &record(1.0, 9))
        .await;
    assert_eq!(healthy.status, 200, "{}", healthy.body);
    assert_eq!(healthy.body["verdict"], "healthy", "{}", healthy.body);
    assert_eq!(healthy.body["windows"].as_array().unwrap().len(), 4);
    let loud = server
        .post_json("/diagnose", "/diagnose?model=plant-u", &record(3.0, 10))
        .await;
    assert_eq!(loud.body["verdict"], "anomalous", "{}", loud.body);
    assert_eq!(loud.body["anomaly"]["alarm"], true);
    // Recordings describe no gearbox: no physics opinion.
    assert!(
        loud.body["anomaly"].get("physics").is_none(),
        "{}",
        loud.body
    );
    server.shutdown().await;
}
