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
    let submitted = server.retrain(&request).await;
    assert_eq!(submitted.status, 202, "{}", submitted.body);
    let id = submitted.body["id"].as_str().unwrap().to_string();
    let done = server.wait_for_job(&id, Duration::from_secs(120)).await;
    assert_eq!(done["state"], "succeeded", "{done}");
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
