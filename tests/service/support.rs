//! The harness of the service tests: a real server on 127.0.0.1:0, requests whose replies are
//! checked against openapi.yaml (see `openapi`), temporary model directories, a tiny training
//! configuration and multipart uploads of labelled recordings.

pub mod openapi;

use std::sync::Arc;
use std::time::{Duration, Instant};

use axum::http::Method;
use gearbox_diag::service::{self, AppState, ServeConfig};
use reqwest::header::{HeaderMap, CONTENT_TYPE};
use serde_json::{json, Value};

/// The admin token every test server is started with.
pub const TOKEN: &str = "test-admin-token-0123456789";

/// A server on a free loopback port, with a client and its state for looking behind the API.
pub struct Server {
    pub base: String,
    pub client: reqwest::Client,
    pub state: Arc<AppState>,
    pub stop: Option<tokio::sync::oneshot::Sender<()>>,
    pub task: Option<tokio::task::JoinHandle<std::io::Result<()>>>,
}

/// What a test got back.
#[derive(Debug)]
pub struct Reply {
    pub status: u16,
    pub headers: HeaderMap,
    pub body: Value,
}

impl Reply {
    /// The problem `type` URN of an error body (empty for any other body).
    pub fn problem_type(&self) -> &str {
        self.body["type"].as_str().unwrap_or("")
    }

    /// Panics unless this is a `status` problem whose detail mentions `word`.
    pub fn assert_problem(&self, status: u16, word: &str) {
        assert_eq!(self.status, status, "{word}: {}", self.body);
        let detail = self.body["detail"].as_str().unwrap_or("");
        assert!(detail.contains(word), "{word}: {}", self.body);
    }
}

/// A fresh, empty model directory under the target dir, named after the test.
pub fn model_dir(name: &str) -> std::path::PathBuf {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("service-tests")
        .join(format!("{name}-{}", uuid::Uuid::new_v4().simple()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The configuration tests start from: its own model dir, the admin token, no quality gate.
pub fn config(name: &str) -> ServeConfig {
    ServeConfig {
        model_dir: model_dir(name),
        admin_token: Some(TOKEN.to_string()),
        // Tests retrain tiny models over the bundled default: no floor, any margin, unless a
        // test of the gate sets them.
        quality_gate: 0.0,
        gate_margin: 1.0,
        ..ServeConfig::default()
    }
}

impl Server {
    /// Binds 127.0.0.1:0 and serves `config` until `shutdown`.
    pub async fn start(config: ServeConfig) -> Server {
        let state = AppState::new(&config).expect("the server starts");
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let base = format!("http://{}", listener.local_addr().unwrap());
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let task = tokio::spawn(service::run(
            listener,
            async {
                let _ = stopped.await;
            },
            state.clone(),
        ));
        Server {
            base,
            client: reqwest::Client::new(),
            state,
            stop: Some(stop),
            task: Some(task),
        }
    }

    /// Sends a request and checks the reply against openapi.yaml (`template` is the route).
    pub async fn send(
        &self,
        method: Method,
        template: &str,
        path: &str,
        build: impl FnOnce(reqwest::RequestBuilder) -> reqwest::RequestBuilder,
    ) -> Reply {
        let request = self
            .client
            .request(method.clone(), format!("{}{path}", self.base));
        let response = build(request).send().await.expect("the server answers");
        let status = response.status().as_u16();
        let headers = response.headers().clone();
        let content_type = headers
            .get(CONTENT_TYPE)
            .and_then(|v| v.to_str().ok())
            .unwrap_or("")
            .to_string();
        let text = response.text().await.unwrap();
        let body = if content_type.contains("json") {
            serde_json::from_str(&text).unwrap_or_else(|e| panic!("{path}: not JSON ({e}): {text}"))
        } else {
            Value::String(text)
        };
        assert!(
            headers.contains_key("x-request-id"),
            "{path}: no x-request-id"
        );
        if status >= 400 {
            assert!(
                content_type.starts_with("application/problem+json"),
                "{method} {path} {status}: content type {content_type}, body {body}"
            );
            assert_eq!(body["status"], status, "{body}");
            assert_eq!(
                body["request_id"].as_str(),
                headers.get("x-request-id").and_then(|v| v.to_str().ok()),
                "{body}"
            );
        }
        if template != "-" {
            openapi::check_response(&method, template, status, &content_type, &body);
        }
        Reply {
            status,
            headers,
            body,
        }
    }

    /// GET `path`; the route template is the path without its query.
    pub async fn get(&self, path: &str) -> Reply {
        let template = path.split('?').next().unwrap_or(path);
        self.send(Method::GET, template, path, |r| r).await
    }

    /// POST a JSON body.
    pub async fn post_json(&self, template: &str, path: &str, body: &Value) -> Reply {
        self.send(Method::POST, template, path, |r| r.json(body))
            .await
    }

    /// POST /admin/retrain with the admin token.
    pub async fn retrain(&self, body: &Value) -> Reply {
        self.admin(Method::POST, "/admin/retrain", "/admin/retrain", Some(body))
            .await
    }

    /// Submits a retrain (202) and waits for it to succeed; returns the finished job.
    pub async fn retrain_to_success(&self, body: &Value, timeout: Duration) -> Value {
        let submitted = self.retrain(body).await;
        assert_eq!(submitted.status, 202, "{}", submitted.body);
        let id = submitted.body["id"].as_str().unwrap().to_string();
        let done = self.wait_for_job(&id, timeout).await;
        assert_eq!(done["state"], "succeeded", "{done}");
        done
    }

    /// POST /simulate with `body` (200); returns the record in the /diagnose request shape.
    pub async fn simulate(&self, body: &Value) -> Value {
        let r = self.post_json("/simulate", "/simulate", body).await;
        assert_eq!(r.status, 200, "{:?}", r.body);
        r.body
    }

    /// A request with the admin token and an optional JSON body.
    pub async fn admin(
        &self,
        method: Method,
        template: &str,
        path: &str,
        body: Option<&Value>,
    ) -> Reply {
        self.send(method, template, path, |r| {
            let r = r.bearer_auth(TOKEN);
            match body {
                Some(b) => r.json(b),
                None => r,
            }
        })
        .await
    }

    /// One simulated 0.05 s window in the /diagnose request shape.
    pub async fn window(&self, crack_depth_mm: f64, seed: u64) -> Value {
        self.simulate(&json!({"crack_depth_mm": crack_depth_mm, "seed": seed, "snr_db": 30}))
            .await
    }

    /// The version of the model `default` serves now.
    pub async fn active_version(&self) -> String {
        self.get("/model").await.body["version"]
            .as_str()
            .unwrap()
            .to_string()
    }

    /// GET /admin/jobs/{id} with the admin token.
    pub async fn job(&self, id: &str) -> Reply {
        self.admin(
            Method::GET,
            "/admin/jobs/{id}",
            &format!("/admin/jobs/{id}"),
            None,
        )
        .await
    }

    /// DELETE /admin/jobs/{id} with the admin token.
    pub async fn cancel_job(&self, id: &str) -> Reply {
        self.admin(
            Method::DELETE,
            "/admin/jobs/{id}",
            &format!("/admin/jobs/{id}"),
            None,
        )
        .await
    }

    /// Polls a retrain job until it leaves `running`; panics after `timeout`.
    pub async fn wait_for_job(&self, id: &str, timeout: Duration) -> Value {
        let started = Instant::now();
        loop {
            let r = self.job(id).await;
            assert_eq!(r.status, 200);
            if r.body["state"] != "running" {
                return r.body;
            }
            assert!(
                started.elapsed() < timeout,
                "job {id} still running: {}",
                r.body
            );
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }

    /// Stops the server and keeps its model directory (for a restart on it).
    pub async fn stop(mut self) {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        if let Some(task) = self.task.take() {
            task.await.unwrap().unwrap();
        }
    }

    /// Stops the server, waits for it to drain and removes its model dir.
    pub async fn shutdown(self) {
        let dir = self.state.store.dir().to_path_buf();
        self.stop().await;
        let _ = std::fs::remove_dir_all(dir);
    }

    /// POST /admin/datasets as multipart/form-data with the admin token.
    pub async fn upload(&self, parts: &[(&str, Option<&str>, &str)]) -> Reply {
        let (content_type, body) = multipart(parts);
        self.send(Method::POST, "/admin/datasets", "/admin/datasets", |r| {
            r.bearer_auth(TOKEN)
                .header(CONTENT_TYPE, content_type)
                .body(body)
        })
        .await
    }

    /// POST /admin/models/{version}/activate (`path` carries the version and any `?model=`).
    pub async fn activate(&self, path: &str) -> Reply {
        self.admin(Method::POST, "/admin/models/{version}/activate", path, None)
            .await
    }

    /// The entries of the dataset directory (empty when it does not exist).
    pub fn datasets_on_disk(&self) -> Vec<String> {
        std::fs::read_dir(self.state.datasets.dir())
            .map(|entries| {
                entries
                    .flatten()
                    .map(|e| e.file_name().to_string_lossy().into_owned())
                    .collect()
            })
            .unwrap_or_default()
    }
}

/// A training configuration that trains in a few seconds: two classes, few short runs, one
/// grid point, no selection, no depth regressor.
pub fn tiny_training(seed: u64) -> Value {
    json!({
        "name": "tiny",
        "seed": seed,
        "classes": [
            {"name": "healthy", "crack_depth_mm": 0.0},
            {"name": "crack_3.1mm", "crack_depth_mm": 3.1}
        ],
        "runs_per_class": 6,
        "held_out_fraction": 0.34,
        "record_s": 0.1,
        "transient_s": 0.05,
        "variation": {"snr_db": [], "initial_perturbation": 0.02},
        "svm": {"folds": 2, "c_grid": [10.0], "gamma_scale_grid": [1.0], "windows_per_run": 2},
        "selection": {"enabled": false},
        "depth": {"enabled": false},
        "report_pairs": []
    })
}

/// A multipart/form-data body: (part name, file name, content) each. Returns the content type.
pub fn multipart(parts: &[(&str, Option<&str>, &str)]) -> (String, Vec<u8>) {
    let boundary = "gearbox-test-boundary-7d1f";
    let mut body = Vec::new();
    for (name, file_name, content) in parts {
        body.extend_from_slice(format!("--{boundary}\r\n").as_bytes());
        let disposition = match file_name {
            Some(f) => format!("form-data; name=\"{name}\"; filename=\"{f}\""),
            None => format!("form-data; name=\"{name}\""),
        };
        body.extend_from_slice(format!("Content-Disposition: {disposition}\r\n\r\n").as_bytes());
        body.extend_from_slice(content.as_bytes());
        body.extend_from_slice(b"\r\n");
    }
    body.extend_from_slice(format!("--{boundary}--\r\n").as_bytes());
    (format!("multipart/form-data; boundary={boundary}"), body)
}

/// A manifest of two labelled recordings, one in a subfolder.
pub const MANIFEST: &str = "[[recordings]]\nfile = \"h.csv\"\nlabel = \"healthy\"\ngroup = \"load_0\"\n\n\
                        [[recordings]]\nfile = \"recordings/b.csv\"\nlabel = \"broken_tooth\"\ngroup = \"load_0\"\n";
/// The recording `h.csv` of `MANIFEST` (three rows).
pub const HEALTHY_CSV: &str = "a1,a2\n0.1,0.2\n0.3,-0.1\n-0.2,0.05\n";
/// The recording `recordings/b.csv` of `MANIFEST` (two rows).
pub const BROKEN_CSV: &str = "a1,a2\n0.5,-0.4\n-0.6,0.3\n";

/// Panics unless the server still answers /health and /ready and still diagnoses `window`
/// (after a test has thrown bad input at it).
pub async fn assert_still_serving(server: &Server, window: &Value) {
    assert_eq!(server.get("/health").await.status, 200);
    assert_eq!(server.get("/ready").await.status, 200);
    assert_eq!(
        server
            .post_json("/diagnose", "/diagnose", window)
            .await
            .status,
        200
    );
}
