//! Startup, readiness, shutdown and admission: a bad active model stops startup with the
//! reason, shutdown drains in-flight requests while /ready says 503, and past the in-flight cap
//! or the request timeout the server answers 503 at once (the probes excepted).

use std::sync::Arc;
use std::time::Duration;

use gearbox_diag::service::{AppState, ServeConfig};
use serde_json::{json, Value};

use crate::support::{config, Server};

#[test]
fn a_corrupt_or_truncated_active_model_stops_startup_with_the_reason() {
    let bytes = gearbox_diag::learn::model_file::DEFAULT_MODEL_BYTES;
    for (what, content, reason) in [
        ("truncated", &bytes[..bytes.len() / 2], "truncated"),
        (
            "garbage",
            &b"not a model at all\n"[..],
            "not a gearbox-diag model file",
        ),
    ] {
        let config = config(what);
        let versions = config.model_dir.join("versions");
        std::fs::create_dir_all(&versions).unwrap();
        std::fs::write(versions.join("v1.model"), content).unwrap();
        std::fs::write(config.model_dir.join("active"), "v1\n").unwrap();
        let error = AppState::new(&config)
            .expect_err("startup must fail")
            .to_string();
        assert!(error.contains("v1.model"), "{what}: {error}");
        assert!(error.contains(reason), "{what}: {error}");
    }
    // A pointer to a version that is not there fails too.
    let config = config("dangling");
    std::fs::write(config.model_dir.join("active"), "v9\n").unwrap();
    let error = AppState::new(&config)
        .expect_err("startup must fail")
        .to_string();
    assert!(error.contains("v9"), "{error}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_drains_in_flight_requests_and_ready_says_503() {
    let server = Server::start(ServeConfig {
        drain_delay_s: 0.5,
        ..config("drain")
    })
    .await;
    let slow = {
        let client = server.client.clone();
        let url = format!("{}/simulate", server.base);
        tokio::spawn(async move {
            client
                .post(url)
                .json(&json!({"duration_s": 8, "crack_depth_mm": 2.3}))
                .send()
                .await
                .unwrap()
        })
    };
    tokio::time::sleep(Duration::from_millis(50)).await;
    assert!(
        !slow.is_finished(),
        "the request is in flight when shutdown begins"
    );
    let Server {
        base,
        state,
        mut stop,
        task,
        ..
    } = server;
    stop.take().unwrap().send(()).unwrap();
    tokio::time::sleep(Duration::from_millis(100)).await;
    // A fresh connection during the drain delay: not ready.
    let fresh = reqwest::Client::new();
    let ready = fresh.get(format!("{base}/ready")).send().await.unwrap();
    assert_eq!(ready.status(), 503);
    assert!(state.is_draining());
    let response = slow.await.unwrap();
    assert_eq!(response.status(), 200, "the in-flight request finished");
    let body: Value = response.json().await.unwrap();
    assert_eq!(
        body["channels"][0]["samples"].as_array().unwrap().len(),
        160_000
    );
    task.unwrap().await.unwrap().unwrap();
    assert!(
        fresh.get(format!("{base}/health")).send().await.is_err(),
        "the listener is closed"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_slow_request_is_cut_off_by_the_timeout() {
    let server = Server::start(ServeConfig {
        request_timeout_s: 0.02,
        ..config("timeout")
    })
    .await;
    let r = server
        .post_json(
            "/simulate",
            "/simulate",
            &json!({"duration_s": 5, "crack_depth_mm": 1.7}),
        )
        .await;
    assert_eq!(r.status, 503, "{}", r.body);
    assert!(r.body["detail"].as_str().unwrap().contains("timeout"));
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn past_the_in_flight_cap_requests_are_answered_503_at_once() {
    let server = Arc::new(
        Server::start(ServeConfig {
            max_in_flight: 1,
            ..config("in-flight")
        })
        .await,
    );
    let slow = {
        let server = server.clone();
        tokio::spawn(async move {
            server
                .post_json(
                    "/simulate",
                    "/simulate",
                    &json!({"duration_s": 8, "crack_depth_mm": 1.9}),
                )
                .await
        })
    };
    tokio::time::sleep(Duration::from_millis(50)).await;
    assert!(!slow.is_finished());
    let refused = server.get("/model").await;
    assert_eq!(refused.status, 503, "{}", refused.body);
    assert_eq!(
        refused.problem_type(),
        "urn:gearbox-diag:problem:at-capacity"
    );
    assert_eq!(refused.headers["retry-after"], "1");
    // The probes are exempt from the cap: liveness answers while the cap is reached.
    for probe in ["/health", "/ready"] {
        assert_eq!(server.get(probe).await.status, 200, "{probe}");
    }
    assert_eq!(slow.await.unwrap().status, 200);
    assert_eq!(server.get("/health").await.status, 200);
    Arc::try_unwrap(server).ok().unwrap().shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_shutdown_timeout_that_cuts_requests_is_an_error() {
    let mut server = Server::start(ServeConfig {
        shutdown_timeout_s: 0.2,
        ..config("shutdown-cut")
    })
    .await;
    let client = server.client.clone();
    let url = format!("{}/simulate", server.base);
    let slow = tokio::spawn(async move {
        client
            .post(url)
            .json(&json!({"duration_s": 8, "crack_depth_mm": 2.3}))
            .send()
            .await
    });
    tokio::time::sleep(Duration::from_millis(50)).await;
    server.stop.take().unwrap().send(()).unwrap();
    let error = server.task.take().unwrap().await.unwrap().unwrap_err();
    assert_eq!(error.kind(), std::io::ErrorKind::TimedOut);
    assert!(error.to_string().contains("cut 1 requests"), "{error}");
    slow.abort();
}
