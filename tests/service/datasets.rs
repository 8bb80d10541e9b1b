//! Datasets of labelled recordings: uploads (multipart and JSON) and their limits, and a model
//! trained on uploaded real recordings, served by name.

use std::time::Duration;

use axum::body::Body;
use axum::http::{Method, Request, StatusCode};
use gearbox_diag::service::{self, ServeConfig};
use reqwest::header::CONTENT_TYPE;
use serde_json::{json, Value};
use tower::ServiceExt;

use crate::support::{config, multipart, Server, BROKEN_CSV, HEALTHY_CSV, MANIFEST, TOKEN};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn uploads_round_trip_and_bad_or_large_ones_leave_nothing() {
    let server = Server::start(ServeConfig {
        upload_limit_bytes: 4096,
        upload_json_limit_bytes: 1024,
        ..config("uploads")
    })
    .await;

    // Multipart: upload, list, show, delete.
    let created = server
        .upload(&[
            ("manifest", None, MANIFEST),
            ("file", Some("h.csv"), HEALTHY_CSV),
            ("file", Some("b.csv"), BROKEN_CSV),
        ])
        .await;
    assert_eq!(created.status, 201, "{}", created.body);
    let id = created.body["id"].as_str().unwrap().to_string();
    assert_eq!(created.headers["location"], format!("/admin/datasets/{id}"));
    assert_eq!(
        (
            created.body["files"].as_u64(),
            created.body["rows"].as_u64()
        ),
        (Some(2), Some(5))
    );
    assert_eq!(
        created.body["labels"],
        json!({"broken_tooth": 1, "healthy": 1})
    );
    let list = server
        .admin(Method::GET, "/admin/datasets", "/admin/datasets", None)
        .await;
    assert_eq!(list.body["datasets"][0]["id"], id.as_str());
    let path = format!("/admin/datasets/{id}");
    let shown = server
        .admin(Method::GET, "/admin/datasets/{id}", &path, None)
        .await;
    assert_eq!(shown.body, created.body);
    let stored =
        std::fs::read_to_string(server.state.datasets.dir().join(&id).join("manifest.toml"))
            .unwrap();
    assert!(stored.contains("file = \"b.csv\""), "{stored}");
    let deleted = server
        .admin(Method::DELETE, "/admin/datasets/{id}", &path, None)
        .await;
    assert_eq!(deleted.status, 200, "{}", deleted.body);
    let gone = server
        .admin(Method::GET, "/admin/datasets/{id}", &path, None)
        .await;
    assert_eq!(gone.status, 404);
    let again = server
        .admin(Method::DELETE, "/admin/datasets/{id}", &path, None)
        .await;
    assert_eq!(again.status, 404);
    assert!(
        server.datasets_on_disk().is_empty(),
        "{:?}",
        server.datasets_on_disk()
    );

    // A malformed CSV: 422 naming the file and line; nothing stored.
    let bad = server
        .upload(&[
            ("manifest", None, MANIFEST),
            ("file", Some("h.csv"), HEALTHY_CSV),
            ("file", Some("b.csv"), "a1,a2\n0.5,-0.4\n-0.6,oops\n"),
        ])
        .await;
    assert_eq!(bad.status, 422, "{}", bad.body);
    assert_eq!(
        bad.problem_type(),
        "urn:gearbox-diag:problem:invalid-recording"
    );
    assert!(
        bad.body["detail"]
            .as_str()
            .unwrap()
            .starts_with("b.csv:3: column \"a2\" holds \"oops\""),
        "{}",
        bad.body
    );
    for (parts, word) in [
        (
            vec![
                ("manifest", None, MANIFEST),
                ("file", Some("h.csv"), HEALTHY_CSV),
            ],
            "recordings/b.csv",
        ),
        (
            vec![
                ("manifest", None, "[[recordings]]\nfile = \"h.csv\"\n"),
                ("file", Some("h.csv"), HEALTHY_CSV),
            ],
            "has no label",
        ),
        (vec![("file", Some("h.csv"), HEALTHY_CSV)], "no manifest"),
        (
            vec![
                ("manifest", None, MANIFEST),
                ("file", Some("../h.csv"), HEALTHY_CSV),
            ],
            "not accepted",
        ),
        (
            vec![
                (
                    "manifest",
                    None,
                    "[[recordings]]\nfile = \"h.csv\"\nlabel = \"healthy\"\n",
                ),
                ("file", Some("h.csv"), ""),
            ],
            "h.csv: empty file",
        ),
    ] {
        server.upload(&parts).await.assert_problem(422, word);
    }
    assert!(
        server.datasets_on_disk().is_empty(),
        "{:?}",
        server.datasets_on_disk()
    );

    // Over the limit: 413, at once from the Content-Length.
    let big = "a1,a2\n".to_string() + &"0.123456,0.654321\n".repeat(400);
    let r = server
        .upload(&[("manifest", None, MANIFEST), ("file", Some("h.csv"), &big)])
        .await;
    assert_eq!(r.status, 413, "{}", r.body);
    assert!(
        r.body["detail"].as_str().unwrap().contains("4096"),
        "{}",
        r.body
    );
    // ... and when the limit is crossed while streaming (no Content-Length).
    let (content_type, body) =
        multipart(&[("manifest", None, MANIFEST), ("file", Some("h.csv"), &big)]);
    // A body of unknown length: a stream of the body's data.
    let streamed = Body::from_stream(Body::from(body).into_data_stream());
    let response = service::app(server.state.clone())
        .oneshot(
            Request::builder()
                .method(Method::POST)
                .uri("/admin/datasets")
                .header("authorization", format!("Bearer {TOKEN}"))
                .header("content-type", content_type)
                .body(streamed)
                .unwrap(),
        )
        .await
        .unwrap();
    assert_eq!(response.status(), StatusCode::PAYLOAD_TOO_LARGE);
    assert!(
        server.datasets_on_disk().is_empty(),
        "{:?}",
        server.datasets_on_disk()
    );

    // JSON: a small upload round trip, the smaller limit, the content type.
    let upload = json!({
        "manifest": {"recordings": [{"file": "h.csv", "label": "healthy"}]},
        "files": {"h.csv": HEALTHY_CSV},
    });
    let r = server
        .admin(
            Method::POST,
            "/admin/datasets",
            "/admin/datasets",
            Some(&upload),
        )
        .await;
    assert_eq!(r.status, 201, "{}", r.body);
    let toml_manifest = json!({
        "manifest": "[[recordings]]\nfile = \"h.csv\"\nlabel = \"healthy\"\n",
        "files": {"h.csv": "a1\nx\n"},
    });
    let r = server
        .admin(
            Method::POST,
            "/admin/datasets",
            "/admin/datasets",
            Some(&toml_manifest),
        )
        .await;
    assert_eq!(r.status, 422, "{}", r.body);
    assert!(
        r.body["detail"].as_str().unwrap().starts_with("h.csv:2:"),
        "{}",
        r.body
    );
    let large = json!({"manifest": "x", "files": {"h.csv": big}});
    let r = server
        .admin(
            Method::POST,
            "/admin/datasets",
            "/admin/datasets",
            Some(&large),
        )
        .await;
    assert_eq!(r.status, 413, "{}", r.body);
    let r = server
        .send(Method::POST, "/admin/datasets", "/admin/datasets", |r| {
            r.bearer_auth(TOKEN)
                .header(CONTENT_TYPE, "text/csv")
                .body(HEALTHY_CSV)
        })
        .await;
    assert_eq!(r.status, 415, "{}", r.body);
    assert!(r.body["detail"]
        .as_str()
        .unwrap()
        .contains("multipart/form-data"));
    server.shutdown().await;
}

/// The first `rows` data rows of a SpectraQuest recording, as CSV text.
fn spectraquest_csv(file: &str, rows: usize) -> String {
    let path = format!("../shared/data/real/spectraquest_gearbox/{file}");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    text.lines()
        .take(rows + 1)
        .map(|l| format!("{l}\n"))
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_model_trained_on_uploaded_recordings_is_served_by_name() {
    let server = Server::start(config("recordings-e2e")).await;
    // Three loads of each condition (90 % held out for the quality gate), 16 windows of 1024
    // samples per file; the unseen load 50 is the test.
    let files = [
        "h30hz0.csv",
        "b30hz0.csv",
        "h30hz40.csv",
        "b30hz40.csv",
        "h30hz90.csv",
        "b30hz90.csv",
    ];
    let entries: Vec<Value> = files
        .iter()
        .map(|f| {
            let label = if f.starts_with('h') {
                "healthy"
            } else {
                "broken_tooth"
            };
            let group = format!("load_{}", &f[5..f.len() - 4]);
            json!({"file": f, "label": label, "group": group})
        })
        .collect();
    let texts: serde_json::Map<String, Value> = files
        .iter()
        .map(|f| (f.to_string(), json!(spectraquest_csv(f, 16 * 1024))))
        .collect();
    let uploaded = server
        .admin(
            Method::POST,
            "/admin/datasets",
            "/admin/datasets",
            Some(&json!({"manifest": {"quantity": "acceleration", "unit": "raw", "recordings": entries},
                         "files": texts})),
        )
        .await;
    assert_eq!(uploaded.status, 201, "{}", uploaded.body);
    let dataset = uploaded.body["id"].as_str().unwrap().to_string();
    let submitted = server
        .retrain(&json!({
            "model": "plant-sq",
            "dataset": dataset,
            "recordings": {"window_samples": 1024, "held_out_groups": ["load_90"]},
            "features": {"sets": {"pst": false, "statistics": true, "indicators": false}},
            "svm": {"folds": 2, "c_grid": [10.0], "gamma_scale_grid": [1.0], "windows_per_run": 8},
            "selection": {"enabled": false}
        }))
        .await;
    assert_eq!(submitted.status, 202, "{}", submitted.body);
    let id = submitted.body["id"].as_str().unwrap().to_string();
    let done = server.wait_for_job(&id, Duration::from_secs(120)).await;
    assert_eq!(done["state"], "succeeded", "{done}");
    let model = server.get("/model?model=plant-sq").await;
    assert_eq!(model.status, 200, "{}", model.body);
    assert_eq!(model.body["input_contract"]["sample_rate_hz"], Value::Null);
    // Where the dataset lies on the server is not shown on the unauthenticated endpoint.
    let manifest = model.body["metadata"]["training"]["config"]["recordings"]["manifest"]
        .as_str()
        .unwrap();
    assert_eq!(manifest, format!("{dataset}/manifest.toml"));
    for (file, class) in [("h30hz50.csv", "healthy"), ("b30hz50.csv", "broken_tooth")] {
        let text = spectraquest_csv(file, 8 * 1024);
        let mut lines = text.lines();
        let names: Vec<&str> = lines.next().unwrap().split(',').collect();
        let mut columns = vec![Vec::new(); names.len()];
        for line in lines {
            for (c, v) in line.split(',').enumerate() {
                columns[c].push(v.parse::<f64>().unwrap());
            }
        }
        let channels: Vec<Value> = names
            .iter()
            .zip(columns)
            .map(|(n, s)| json!({"name": n, "quantity": "acceleration", "unit": "raw", "samples": s}))
            .collect();
        let r = server
            .post_json(
                "/diagnose",
                "/diagnose?model=plant-sq",
                &json!({"channels": channels}),
            )
            .await;
        assert_eq!(r.status, 200, "{}", r.body);
        assert_eq!(r.body["class"], class, "{file}: {}", r.body);
        assert_eq!(r.body["model"]["version"], done["model_version"]);
    }
    // The default model is untouched.
    assert_eq!(server.get("/model").await.body["source"], "embedded");
    server.shutdown().await;
}
