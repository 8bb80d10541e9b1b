//! A plant's gearbox through the API: `/simulate` plays a described gearbox (or the model's),
//! refuses an impossible one with its reason, and a model retrained with the gearbox in the
//! body shows it in `GET /model` and serves records of that gearbox.

use std::time::Duration;

use serde_json::{json, Value};

use super::support::{config, tiny_training, Server};

fn industrial() -> Value {
    json!({
        "name": "industrial-23-87",
        "pair": {"pinion_teeth": 23, "gear_teeth": 87, "module_mm": 4.0,
                 "pressure_angle_deg": 20.0, "face_width_mm": 40.0},
        "bodies": {"damping_ratio": 0.05}
    })
}

fn samples(record: &Value) -> Vec<f64> {
    record["channels"][0]["samples"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect()
}

/// Amplitude of the line at `f` Hz in `x` sampled at `fs`.
fn line(x: &[f64], fs: f64, f: f64) -> f64 {
    let (mut re, mut im) = (0.0, 0.0);
    for (t, v) in x.iter().enumerate() {
        let phase = std::f64::consts::TAU * f * t as f64 / fs;
        re += v * phase.cos();
        im -= v * phase.sin();
    }
    (re * re + im * im).sqrt() / x.len() as f64
}

#[tokio::test]
async fn simulate_plays_a_described_gearbox_and_refuses_an_impossible_one() {
    let server = Server::start(config("gearbox-simulate")).await;
    let base = json!({"speed_hz": 25.0, "load_nm": 300.0, "duration_s": 0.2});
    let mut body = base.clone();
    body["gearbox"] = industrial();
    let plant = server.post_json("/simulate", "/simulate", &body).await;
    assert_eq!(plant.status, 200, "{}", plant.body);
    let x = samples(&plant.body);
    let own = line(&x, 20_000.0, 23.0 * 25.0);
    let paper = line(&x, 20_000.0, 19.0 * 25.0);
    assert!(own > 30.0 * paper, "23 x 25 Hz: {own}, 19 x 25 Hz: {paper}");
    let table1 = server.post_json("/simulate", "/simulate", &base).await;
    assert_eq!(table1.status, 200);
    let y = samples(&table1.body);
    assert!(line(&y, 20_000.0, 19.0 * 25.0) > 30.0 * line(&y, 20_000.0, 23.0 * 25.0));

    for (change, word) in [
        (json!({"pinion_teeth": 12}), "undercut"),
        (json!({"pinion_teeth": 5000}), "pair.pinion_teeth"),
        (json!({"module_mm": 0.0}), "pair.module_mm"),
        (
            json!({"pressure_angle_deg": 14.5, "pinion_teeth": 18}),
            "undercut",
        ),
    ] {
        let mut gearbox = industrial();
        for (k, v) in change.as_object().unwrap() {
            gearbox["pair"][k] = v.clone();
        }
        let mut body = base.clone();
        body["gearbox"] = gearbox;
        let r = server.post_json("/simulate", "/simulate", &body).await;
        r.assert_problem(422, word);
    }
    // Bodies no real gearbox has: a refusal, never a record of NaN or a 500.
    let mut gearbox = industrial();
    gearbox["bodies"]["pinion_mass_kg"] = json!(1e-300);
    gearbox["bodies"]["pinion_bearing_stiffness_n_per_m"] = json!(1e300);
    let mut body = base.clone();
    body["gearbox"] = gearbox;
    let r = server.post_json("/simulate", "/simulate", &body).await;
    assert_eq!(r.status / 100, 4, "{}", r.body);
    let mut body = base.clone();
    body["gearbox"] = json!({"pair": {"teeth": 23}});
    server
        .post_json("/simulate", "/simulate", &body)
        .await
        .assert_problem(422, "teeth");
    server.stop().await;
}

#[tokio::test]
async fn a_model_retrained_for_a_gearbox_shows_it_and_serves_its_records() {
    let server = Server::start(config("gearbox-retrain")).await;
    let mut body = tiny_training(31);
    body["model"] = json!("plant-23-87");
    body["gearbox"] = industrial();
    body["operating"] = json!({"speed_hz": [23.5, 26.0], "load_nm": [250.0, 350.0]});
    body["classes"] = json!([
        {"name": "healthy", "crack_depth_mm": 0.0},
        {"name": "crack_half", "crack_depth_fraction": 0.5}
    ]);
    server
        .retrain_to_success(&body, Duration::from_secs(180))
        .await;

    let model = server.get("/model?model=plant-23-87").await;
    assert_eq!(model.status, 200, "{}", model.body);
    let meta = &model.body["metadata"];
    assert_eq!(meta["gearbox"]["mesh_order"], 23, "{meta}");
    assert_eq!(meta["gearbox"]["name"], "industrial-23-87");
    assert_eq!(meta["feature_config"]["pinion_teeth"], 23);
    let max_mm = meta["gearbox"]["max_crack_depth_mm"].as_f64().unwrap();
    let depth = meta["classes"][1]["crack_depth_mm"].as_f64().unwrap();
    assert!((depth - 0.5 * max_mm).abs() < 1e-9, "{depth} of {max_mm}");
    // The default model is the paper's gearbox, and says so.
    let default = server.get("/model").await;
    assert_eq!(default.body["metadata"]["gearbox"]["mesh_order"], 19);

    // /simulate?model= plays that model's gearbox and contract; its records are served.
    let record = server
        .post_json(
            "/simulate",
            "/simulate?model=plant-23-87",
            &json!({"speed_hz": 25.0, "load_nm": 300.0, "duration_s": 0.1}),
        )
        .await;
    assert_eq!(record.status, 200, "{}", record.body);
    let x = samples(&record.body);
    assert!(line(&x, 20_000.0, 23.0 * 25.0) > 30.0 * line(&x, 20_000.0, 19.0 * 25.0));
    let mut request = record.body.clone();
    request.as_object_mut().unwrap().remove("shaft_speed_hz");
    let reply = server
        .post_json("/diagnose", "/diagnose?model=plant-23-87", &request)
        .await;
    assert_eq!(reply.status, 200, "{}", reply.body);
    let hz = reply.body["shaft_speed"]["hz"].as_f64().unwrap();
    assert!((hz - 25.0).abs() < 0.1, "speed from 23 mesh orders: {hz}");
    server
        .get("/simulate?model=no-such-model")
        .await
        .assert_problem(404, "no-such-model");
    server.stop().await;
}
