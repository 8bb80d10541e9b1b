//! The HTTP service against a real server on 127.0.0.1:0, and the router against openapi.yaml.
//!
//! Every response a test receives is checked against the schema openapi.yaml gives for its
//! route, method, status and content type (see `contract`), so the spec cannot drift from what
//! the server sends.

use std::sync::{Arc, OnceLock};
use std::time::{Duration, Instant};

use axum::body::Body;
use axum::http::{Method, Request, StatusCode};
use gearbox_diag::service::{self, AppState, ServeConfig};
use reqwest::header::{HeaderMap, CONTENT_TYPE};
use serde_json::{json, Value};
use tower::ServiceExt;

const TOKEN: &str = "test-admin-token-0123456789";

// ---------------------------------------------------------------------------------------------
// The contract: openapi.yaml, and a structural JSON Schema check of the subset it uses.
// ---------------------------------------------------------------------------------------------
mod contract {
    use super::*;

    pub fn spec() -> &'static Value {
        static SPEC: OnceLock<Value> = OnceLock::new();
        SPEC.get_or_init(|| {
            let text =
                std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/openapi.yaml"))
                    .expect("openapi.yaml is readable");
            serde_yaml::from_str(&text).expect("openapi.yaml parses")
        })
    }

    fn resolve(node: &Value) -> &Value {
        match node.get("$ref").and_then(Value::as_str) {
            Some(r) => {
                let pointer = r.strip_prefix('#').expect("local $ref");
                resolve(
                    spec()
                        .pointer(pointer)
                        .unwrap_or_else(|| panic!("dangling $ref {r}")),
                )
            }
            None => node,
        }
    }

    /// Errors of `value` against `schema` (the keywords openapi.yaml uses).
    pub fn validate(schema: &Value, value: &Value, at: &str, errors: &mut Vec<String>) {
        let schema = resolve(schema);
        if value.is_null() && schema.get("nullable") == Some(&Value::Bool(true)) {
            return;
        }
        if let Some(all) = schema.get("allOf").and_then(Value::as_array) {
            for s in all {
                validate(s, value, at, errors);
            }
        }
        if let Some(one) = schema.get("oneOf").and_then(Value::as_array) {
            let matching = one
                .iter()
                .filter(|s| {
                    let mut e = Vec::new();
                    validate(s, value, at, &mut e);
                    e.is_empty()
                })
                .count();
            if matching != 1 {
                errors.push(format!("{at}: matches {matching} of the oneOf schemas"));
            }
        }
        if let Some(t) = schema.get("type").and_then(Value::as_str) {
            let ok = match t {
                "object" => value.is_object(),
                "array" => value.is_array(),
                "string" => value.is_string(),
                "number" => value.is_number(),
                "integer" => value.is_i64() || value.is_u64(),
                "boolean" => value.is_boolean(),
                other => panic!("unknown type {other}"),
            };
            if !ok {
                errors.push(format!("{at}: expected {t}, got {value}"));
                return;
            }
        }
        if let Some(options) = schema.get("enum").and_then(Value::as_array) {
            if !options.contains(value) {
                errors.push(format!("{at}: {value} is not one of {options:?}"));
            }
        }
        if let (Some(min), Some(x)) = (
            schema.get("minimum").and_then(Value::as_f64),
            value.as_f64(),
        ) {
            if x < min {
                errors.push(format!("{at}: {x} < minimum {min}"));
            }
        }
        if let (Some(max), Some(x)) = (
            schema.get("maximum").and_then(Value::as_f64),
            value.as_f64(),
        ) {
            if x > max {
                errors.push(format!("{at}: {x} > maximum {max}"));
            }
        }
        if let Some(object) = value.as_object() {
            let properties = schema.get("properties").and_then(Value::as_object);
            for key in schema
                .get("required")
                .and_then(Value::as_array)
                .into_iter()
                .flatten()
                .filter_map(Value::as_str)
            {
                if !object.contains_key(key) {
                    errors.push(format!("{at}: required field `{key}` is missing"));
                }
            }
            for (key, v) in object {
                match properties.and_then(|p| p.get(key)) {
                    Some(s) => validate(s, v, &format!("{at}.{key}"), errors),
                    None => match schema.get("additionalProperties") {
                        Some(Value::Bool(false)) => {
                            errors.push(format!("{at}: field `{key}` is not in the schema"))
                        }
                        Some(s @ Value::Object(_)) => {
                            validate(s, v, &format!("{at}.{key}"), errors)
                        }
                        _ => {}
                    },
                }
            }
        }
        if let Some(items) = value.as_array() {
            if let Some(n) = schema.get("minItems").and_then(Value::as_u64) {
                if (items.len() as u64) < n {
                    errors.push(format!("{at}: fewer than {n} items"));
                }
            }
            if let Some(n) = schema.get("maxItems").and_then(Value::as_u64) {
                if (items.len() as u64) > n {
                    errors.push(format!("{at}: more than {n} items"));
                }
            }
            if let Some(s) = schema.get("items") {
                for (i, v) in items.iter().enumerate() {
                    validate(s, v, &format!("{at}[{i}]"), errors);
                }
            }
        }
    }

    /// Panics unless openapi.yaml documents this response and its body fits the schema.
    pub fn check_response(
        method: &Method,
        template: &str,
        status: u16,
        content_type: &str,
        body: &Value,
    ) {
        let op = spec()
            .pointer(&format!(
                "/paths/{}/{}",
                template.replace('~', "~0").replace('/', "~1"),
                method.as_str().to_ascii_lowercase()
            ))
            .unwrap_or_else(|| panic!("{method} {template} is not in openapi.yaml"));
        let response = op
            .pointer(&format!("/responses/{status}"))
            .map(resolve)
            .unwrap_or_else(|| {
                panic!("{method} {template}: status {status} is not documented ({body})")
            });
        let essence = content_type.split(';').next().unwrap_or("").trim();
        let media = response
            .pointer(&format!("/content/{}", essence.replace('/', "~1")))
            .unwrap_or_else(|| {
                panic!("{method} {template} {status}: content type {essence} is not documented")
            });
        if let Some(schema) = media.get("schema") {
            let mut errors = Vec::new();
            validate(schema, body, "$", &mut errors);
            assert!(
                errors.is_empty(),
                "{method} {template} {status}: the body does not fit openapi.yaml:\n  {}\nbody: {body}",
                errors.join("\n  ")
            );
        }
    }
}

// ---------------------------------------------------------------------------------------------
// A real server on 127.0.0.1:0.
// ---------------------------------------------------------------------------------------------
struct Server {
    base: String,
    client: reqwest::Client,
    state: Arc<AppState>,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    task: Option<tokio::task::JoinHandle<std::io::Result<()>>>,
}

/// What a test got back.
#[derive(Debug)]
struct Reply {
    status: u16,
    headers: HeaderMap,
    body: Value,
}

impl Reply {
    fn problem_type(&self) -> &str {
        self.body["type"].as_str().unwrap_or("")
    }

    /// Panics unless this is a `status` problem whose detail mentions `word`.
    fn assert_problem(&self, status: u16, word: &str) {
        assert_eq!(self.status, status, "{word}: {}", self.body);
        let detail = self.body["detail"].as_str().unwrap_or("");
        assert!(detail.contains(word), "{word}: {}", self.body);
    }
}

fn model_dir(name: &str) -> std::path::PathBuf {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("service-tests")
        .join(format!("{name}-{}", uuid::Uuid::new_v4().simple()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn config(name: &str) -> ServeConfig {
    ServeConfig {
        model_dir: model_dir(name),
        admin_token: Some(TOKEN.to_string()),
        quality_gate: 0.0,
        ..ServeConfig::default()
    }
}

impl Server {
    async fn start(config: ServeConfig) -> Server {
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
    async fn send(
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
            contract::check_response(&method, template, status, &content_type, &body);
        }
        Reply {
            status,
            headers,
            body,
        }
    }

    async fn get(&self, path: &str) -> Reply {
        let template = path.split('?').next().unwrap_or(path);
        self.send(Method::GET, template, path, |r| r).await
    }

    async fn post_json(&self, template: &str, path: &str, body: &Value) -> Reply {
        self.send(Method::POST, template, path, |r| r.json(body))
            .await
    }

    async fn retrain(&self, body: &Value) -> Reply {
        self.admin(Method::POST, "/admin/retrain", "/admin/retrain", Some(body))
            .await
    }

    async fn admin(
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
    async fn window(&self, crack_depth_mm: f64, seed: u64) -> Value {
        let r = self
            .post_json(
                "/simulate",
                "/simulate",
                &json!({"crack_depth_mm": crack_depth_mm, "seed": seed, "snr_db": 30}),
            )
            .await;
        assert_eq!(r.status, 200, "{:?}", r.body);
        r.body
    }

    async fn active_version(&self) -> String {
        self.get("/model").await.body["version"]
            .as_str()
            .unwrap()
            .to_string()
    }

    async fn wait_for_job(&self, id: &str, timeout: Duration) -> Value {
        let started = Instant::now();
        loop {
            let r = self
                .admin(
                    Method::GET,
                    "/admin/jobs/{id}",
                    &format!("/admin/jobs/{id}"),
                    None,
                )
                .await;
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

    async fn shutdown(mut self) {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        if let Some(task) = self.task.take() {
            task.await.unwrap().unwrap();
        }
        let _ = std::fs::remove_dir_all(self.state.store.dir());
    }
}

/// A training configuration that trains in a few seconds: two classes, few short runs, one
/// grid point, no selection, no depth regressor.
fn tiny_training(seed: u64) -> Value {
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

// ---------------------------------------------------------------------------------------------
// The router against the spec, in process (tower::ServiceExt::oneshot).
// ---------------------------------------------------------------------------------------------

#[tokio::test]
async fn every_route_is_in_openapi_and_every_operation_is_served() {
    let state = AppState::new(&config("routes")).unwrap();
    let spec_paths = contract::spec()["paths"].as_object().unwrap();
    let served = service::route_paths(&state);
    for path in &served {
        assert!(
            spec_paths.contains_key(*path),
            "{path} is served but not in openapi.yaml"
        );
    }
    for (path, operations) in spec_paths {
        assert!(
            served.contains(&path.as_str()),
            "{path} is in openapi.yaml but not served"
        );
        // An unsupported method makes the router list the methods it serves in `Allow`.
        let concrete = path.replace("{id}", "x").replace("{version}", "x");
        let response = service::app(state.clone())
            .oneshot(
                Request::builder()
                    .method(Method::PATCH)
                    .uri(&concrete)
                    .header("authorization", format!("Bearer {TOKEN}"))
                    .body(Body::empty())
                    .unwrap(),
            )
            .await
            .unwrap();
        assert_eq!(response.status(), StatusCode::METHOD_NOT_ALLOWED, "{path}");
        let allow = response.headers()["allow"]
            .to_str()
            .unwrap()
            .to_ascii_lowercase();
        let mut served_methods: Vec<&str> = allow
            .split(',')
            .map(str::trim)
            .filter(|m| *m != "head")
            .collect();
        served_methods.sort_unstable();
        let mut documented: Vec<&str> = operations
            .as_object()
            .unwrap()
            .keys()
            .map(String::as_str)
            .filter(|k| *k != "parameters")
            .collect();
        documented.sort_unstable();
        assert_eq!(served_methods, documented, "methods of {path}");
    }
}

#[tokio::test]
async fn oneshot_health_needs_no_socket() {
    let app = service::app(AppState::new(&config("oneshot")).unwrap());
    let response = app
        .oneshot(
            Request::builder()
                .uri("/health")
                .body(Body::empty())
                .unwrap(),
        )
        .await
        .unwrap();
    assert_eq!(response.status(), StatusCode::OK);
}

// ---------------------------------------------------------------------------------------------
// Endpoints.
// ---------------------------------------------------------------------------------------------

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_endpoint_answers_and_matches_the_spec() {
    let server = Server::start(config("endpoints")).await;
    assert_eq!(server.get("/health").await.status, 200);
    let ready = server.get("/ready").await;
    assert_eq!(ready.status, 200);
    let model = server.get("/model").await;
    assert_eq!(model.status, 200);
    assert_eq!(model.body["source"], "embedded");
    assert_eq!(ready.body["model"]["version"], model.body["version"]);

    // /simulate straight into /diagnose, both shapes.
    let get = server
        .get("/simulate?crack_depth_mm=3.1&seed=4&snr_db=30")
        .await;
    assert_eq!(get.status, 200, "{:?}", get.body);
    let names: Vec<&str> = get.body["channels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["name"].as_str().unwrap())
        .collect();
    let contract_names: Vec<&str> = model.body["input_contract"]["channels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["name"].as_str().unwrap())
        .collect();
    assert_eq!(
        names, contract_names,
        "the simulator plays the model's sensors"
    );
    let one = server.post_json("/diagnose", "/diagnose", &get.body).await;
    assert_eq!(one.status, 200, "{:?}", one.body);
    assert_eq!(one.body["model"]["version"], model.body["version"]);
    assert_eq!(one.body["timing"]["windows"], 1);

    let healthy = server.window(0.0, 1).await;
    let batch = server
        .post_json(
            "/diagnose",
            "/diagnose",
            &json!({"records": [healthy, get.body]}),
        )
        .await;
    assert_eq!(batch.status, 200, "{:?}", batch.body);
    let verdicts: Vec<&str> = batch.body["results"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["verdict"].as_str().unwrap())
        .collect();
    assert_eq!(
        verdicts,
        ["healthy", "cracked"],
        "the simulated plant, diagnosed"
    );

    let longer = server
        .post_json("/simulate", "/simulate", &json!({"duration_s": 0.2, "channels": ["pinion_y", "gear_y"], "quantity": "acceleration"}))
        .await;
    assert_eq!(longer.status, 200);
    assert_eq!(
        longer.body["channels"][0]["samples"]
            .as_array()
            .unwrap()
            .len(),
        4000
    );
    let split = server
        .post_json("/diagnose", "/diagnose", &longer.body)
        .await;
    assert_eq!(split.body["windows"].as_array().unwrap().len(), 4);

    let velocity = server
        .get("/simulate?channels=gear_y&quantity=velocity&duration_s=0.01&speed_hz=25")
        .await;
    assert_eq!(velocity.status, 200, "{}", velocity.body);
    let channel = &velocity.body["channels"][0];
    assert_eq!(velocity.body["channels"].as_array().unwrap().len(), 1);
    assert_eq!(
        (
            channel["name"].as_str(),
            channel["quantity"].as_str(),
            channel["unit"].as_str()
        ),
        (Some("gear_y"), Some("velocity"), Some("m/s"))
    );
    assert_eq!(channel["samples"].as_array().unwrap().len(), 200);
    assert_eq!(velocity.body["shaft_speed_hz"], 25.0);

    // An empty POST body simulates the defaults.
    let empty = server
        .send(Method::POST, "/simulate", "/simulate", |r| r)
        .await;
    assert_eq!(empty.status, 200);

    let metrics = server.get("/metrics").await;
    let text = metrics.body.as_str().unwrap();
    for series in [
        "gearbox_http_requests_total{route=\"/diagnose\",method=\"POST\",status=\"200\"} 3",
        "gearbox_http_request_duration_seconds_bucket{route=\"/diagnose\",method=\"POST\",status=\"200\",le=\"+Inf\"} 3",
        "gearbox_diagnoses_total{verdict=\"healthy\"}",
        "gearbox_diagnoses_total{verdict=\"cracked\"}",
        "gearbox_retrain_jobs_total{state=\"succeeded\"} 0",
        "gearbox_retrain_job_running 0",
        "gearbox_ready 1",
    ] {
        assert!(text.contains(series), "missing `{series}` in\n{text}");
    }
    let version = model.body["version"].as_str().unwrap();
    assert!(text.contains(&format!("version=\"{version}\",source=\"embedded\"}} 1")));

    // Admin read-only routes.
    let models = server
        .admin(Method::GET, "/admin/models", "/admin/models", None)
        .await;
    assert_eq!(models.status, 200);
    assert_eq!(models.body["embedded"]["version"], model.body["version"]);
    let jobs = server
        .admin(Method::GET, "/admin/jobs", "/admin/jobs", None)
        .await;
    assert_eq!(jobs.body["jobs"], json!([]));

    // Request ids: a client's id is echoed, otherwise one is made.
    let mine = server
        .send(Method::GET, "/health", "/health", |r| {
            r.header("x-request-id", "abc-123")
        })
        .await;
    assert_eq!(mine.headers["x-request-id"], "abc-123");
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_input_gets_a_precise_4xx_and_the_server_stays_healthy() {
    let server = Server::start(config("bad-input")).await;
    let window = server.window(0.0, 3).await;
    let with = |f: &dyn Fn(&mut Value)| {
        let mut w = window.clone();
        f(&mut w);
        w.to_string()
    };
    let n = window["channels"][0]["samples"].as_array().unwrap().len();
    let zeros = |count: usize| format!("[{}]", vec!["0"; count].join(","));
    let big_channel = |count: usize| {
        format!(
            r#"{{"sample_rate_hz": 20000, "channels": [{{"name": "pinion_y", "quantity": "acceleration", "unit": "m/s^2", "samples": {}}}]}}"#,
            zeros(count)
        )
    };
    let json_ct = "application/json";
    // (what, content type, body, status, problem kind, a word the detail must contain)
    type Case<'a> = (&'a str, Option<&'a str>, String, u16, &'a str, &'a str);
    let cases: Vec<Case> = vec![
        (
            "empty body",
            Some(json_ct),
            String::new(),
            400,
            "empty-body",
            "empty",
        ),
        (
            "invalid JSON",
            Some(json_ct),
            r#"{"sample_rate_hz": 20000, "channels": ["#.into(),
            400,
            "invalid-json",
            "JSON",
        ),
        (
            "wrong types",
            Some(json_ct),
            r#"{"sample_rate_hz": "fast", "channels": 3}"#.into(),
            422,
            "invalid-shape",
            "invalid type",
        ),
        (
            "empty channels",
            Some(json_ct),
            r#"{"sample_rate_hz": 20000, "channels": []}"#.into(),
            422,
            "unprocessable-input",
            "needs",
        ),
        (
            "too short",
            Some(json_ct),
            with(&|w| {
                for c in w["channels"].as_array_mut().unwrap() {
                    c["samples"] = json!([0.1, 0.2, 0.3]);
                }
            }),
            422,
            "unprocessable-input",
            "at least",
        ),
        (
            "NaN",
            Some(json_ct),
            with(&|w| w["channels"][0]["samples"][0] = json!("NAN_HERE"))
                .replace("\"NAN_HERE\"", "NaN"),
            400,
            "invalid-json",
            "JSON",
        ),
        (
            "Infinity",
            Some(json_ct),
            with(&|w| w["channels"][0]["samples"][0] = json!("INF_HERE"))
                .replace("\"INF_HERE\"", "Infinity"),
            400,
            "invalid-json",
            "JSON",
        ),
        (
            "1e999",
            Some(json_ct),
            with(&|w| w["channels"][0]["samples"][0] = json!("INF_HERE"))
                .replace("\"INF_HERE\"", "1e999"),
            400,
            "invalid-json",
            "out of range",
        ),
        (
            "missing channel",
            Some(json_ct),
            with(&|w| {
                w["channels"].as_array_mut().unwrap().truncate(1);
            }),
            422,
            "unprocessable-input",
            "missing",
        ),
        (
            "different lengths",
            Some(json_ct),
            with(&|w| {
                w["channels"][1]["samples"]
                    .as_array_mut()
                    .unwrap()
                    .truncate(n - 1);
            }),
            422,
            "unprocessable-input",
            "equally long",
        ),
        (
            "sample rate 0",
            Some(json_ct),
            with(&|w| w["sample_rate_hz"] = json!(0)),
            422,
            "unprocessable-input",
            "sample rate",
        ),
        (
            "negative sample rate",
            Some(json_ct),
            with(&|w| w["sample_rate_hz"] = json!(-20000)),
            422,
            "unprocessable-input",
            "sample rate",
        ),
        (
            "sample rate 1e12",
            Some(json_ct),
            with(&|w| w["sample_rate_hz"] = json!(1e12)),
            422,
            "unprocessable-input",
            "sample rate",
        ),
        (
            "wrong quantity",
            Some(json_ct),
            with(&|w| w["channels"][0]["quantity"] = json!("velocity")),
            422,
            "unprocessable-input",
            "acceleration",
        ),
        (
            "wrong unit",
            Some(json_ct),
            with(&|w| w["channels"][0]["unit"] = json!("furlong/s^2")),
            422,
            "unprocessable-input",
            "m/s^2",
        ),
        (
            "1.3 million samples",
            Some(json_ct),
            big_channel(1_300_000),
            422,
            "unprocessable-input",
            "at most",
        ),
        (
            "ten million samples",
            Some(json_ct),
            big_channel(10_000_000),
            413,
            "body-too-large",
            "limit",
        ),
        (
            // The parser streams: the first level that has the wrong type ends it.
            "deeply nested",
            Some(json_ct),
            format!(r#"{{"channels": {}"#, "[".repeat(100_000)),
            422,
            "invalid-shape",
            "invalid type",
        ),
        (
            "unknown field",
            Some(json_ct),
            with(&|w| w["sample_rate"] = json!(20000)),
            422,
            "invalid-shape",
            "unknown field",
        ),
        (
            "unknown channel field",
            Some(json_ct),
            with(&|w| w["channels"][0]["gain"] = json!(2)),
            422,
            "invalid-shape",
            "unknown field",
        ),
        (
            "mixed shapes",
            Some(json_ct),
            format!(r#"{{"records": [{window}], "sample_rate_hz": 20000}}"#),
            422,
            "invalid-shape",
            "batch",
        ),
        (
            "wrong content type",
            Some("text/plain"),
            window.to_string(),
            415,
            "unsupported-media-type",
            "application/json",
        ),
        (
            "no content type",
            None,
            window.to_string(),
            415,
            "unsupported-media-type",
            "application/json",
        ),
    ];
    for (what, content_type, body, status, kind, word) in cases {
        let r = server
            .send(Method::POST, "/diagnose", "/diagnose", |r| {
                let r = r.body(body);
                match content_type {
                    Some(ct) => r.header(CONTENT_TYPE, ct),
                    None => r,
                }
            })
            .await;
        assert_eq!(r.status, status, "{what}: {}", r.body);
        assert_eq!(
            r.problem_type(),
            format!("urn:gearbox-diag:problem:{kind}"),
            "{what}: {}",
            r.body
        );
        let detail = r.body["detail"].as_str().unwrap();
        assert!(
            detail.to_lowercase().contains(&word.to_lowercase()),
            "{what}: detail `{detail}` lacks `{word}`"
        );
        assert_eq!(r.body["instance"], "/diagnose");
    }

    // /simulate limits.
    for (body, word) in [
        (json!({"duration_s": 1000}), "duration_s"),
        (json!({"speed_hz": 0}), "speed"),
        (json!({"crack_depth_mm": 40}), "crack"),
        (json!({"channels": ["nose"]}), "unknown channel"),
        (json!({"sample_rate_hz": 1e12}), "sample rate"),
        (json!({"sample_rate_hz": 500000, "duration_s": 10}), "steps"),
        (json!({"snr_db": 1e9}), "snr"),
        // Found by schemathesis: a huge phase used to hang the integrator past the timeout.
        (json!({"crack_phase_rad": -5.7e16}), "crack_phase_rad"),
    ] {
        let r = server.post_json("/simulate", "/simulate", &body).await;
        assert_eq!(r.status, 422, "{body}: {}", r.body);
        let detail = r.body["detail"].as_str().unwrap().to_lowercase();
        assert!(detail.contains(word), "{body}: {detail}");
    }
    let r = server.get("/simulate?seed=-1").await;
    assert_eq!(r.status, 400, "{}", r.body);

    // Routing errors.
    let r = server.send(Method::GET, "-", "/nowhere", |r| r).await;
    assert_eq!((r.status, r.problem_type()), (404, "about:blank"));
    let r = server.send(Method::DELETE, "-", "/diagnose", |r| r).await;
    assert_eq!(r.status, 405);
    assert_eq!(r.headers["allow"], "POST");
    assert!(r.body["detail"].as_str().unwrap().contains("Allow"));

    // Admin: no token, a wrong token, an unknown job, an impossible configuration.
    let r = server
        .post_json("/admin/retrain", "/admin/retrain", &tiny_training(1))
        .await;
    assert_eq!(r.status, 401);
    assert!(r.headers.contains_key("www-authenticate"));
    let r = server
        .send(Method::GET, "/admin/models", "/admin/models", |r| {
            r.bearer_auth("not-the-token")
        })
        .await;
    assert_eq!(r.status, 401);
    let r = server
        .send(Method::GET, "/admin/models", "/admin/models", |r| {
            r.header("authorization", "Basic abc")
        })
        .await;
    assert_eq!(r.status, 401);
    let r = server
        .admin(
            Method::GET,
            "/admin/jobs/{id}",
            "/admin/jobs/00000000-0000-0000-0000-000000000000",
            None,
        )
        .await;
    assert_eq!(r.status, 404);
    let r = server
        .admin(Method::DELETE, "/admin/jobs/{id}", "/admin/jobs/nope", None)
        .await;
    assert_eq!(r.status, 404);
    let r = server
        .admin(
            Method::POST,
            "/admin/models/{version}/activate",
            "/admin/models/no-such-version/activate",
            None,
        )
        .await;
    assert_eq!(r.status, 404);
    for (config, word) in [
        (json!({"runs_per_class": 1}), "runs_per_class"),
        (json!({"window_s": -1}), "window_s"),
        (
            json!({"classes": [{"name": "healthy", "crack_depth_mm": 0}]}),
            "two classes",
        ),
        (json!({"runs_per_class": -3}), "invalid"),
        (json!({"runs_per_clas": 8}), "unknown field"),
    ] {
        server.retrain(&config).await.assert_problem(422, word);
    }
    // Where serde buffers (an internally tagged enum), serde_json's depth limit of 128 holds.
    let nested = format!(
        r#"{{"features": {{"phase_space": {{"deep": {}}}}}}}"#,
        "[".repeat(100_000)
    );
    let r = server
        .send(Method::POST, "/admin/retrain", "/admin/retrain", |r| {
            r.bearer_auth(TOKEN)
                .header(CONTENT_TYPE, "application/json")
                .body(nested)
        })
        .await;
    assert_eq!(r.status, 400, "{}", r.body);
    assert!(r.body["detail"].as_str().unwrap().contains("recursion"));
    assert!(!server.state.jobs.is_running());

    // Still healthy, and still diagnosing.
    assert_eq!(server.get("/health").await.status, 200);
    assert_eq!(server.get("/ready").await.status, 200);
    assert_eq!(
        server
            .post_json("/diagnose", "/diagnose", &window)
            .await
            .status,
        200
    );
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn admin_routes_are_off_without_a_token() {
    let server = Server::start(ServeConfig {
        admin_token: None,
        ..config("no-admin")
    })
    .await;
    let r = server
        .send(Method::GET, "/admin/models", "/admin/models", |r| {
            r.bearer_auth(TOKEN)
        })
        .await;
    assert_eq!(r.status, 404);
    assert_eq!(r.problem_type(), "urn:gearbox-diag:problem:admin-disabled");
    server.shutdown().await;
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
    let refused = server.get("/health").await;
    assert_eq!(refused.status, 503, "{}", refused.body);
    assert_eq!(
        refused.problem_type(),
        "urn:gearbox-diag:problem:at-capacity"
    );
    assert_eq!(refused.headers["retry-after"], "1");
    assert_eq!(slow.await.unwrap().status, 200);
    assert_eq!(server.get("/health").await.status, 200);
    Arc::try_unwrap(server).ok().unwrap().shutdown().await;
}

// ---------------------------------------------------------------------------------------------
// Retraining, the registry and the hot swap.
// ---------------------------------------------------------------------------------------------

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn retrain_activates_rolls_back_and_a_failing_job_leaves_the_model_alone() {
    let server = Server::start(config("retrain")).await;
    let embedded = server.active_version().await;

    let submitted = server.retrain(&tiny_training(11)).await;
    assert_eq!(submitted.status, 202, "{}", submitted.body);
    let id = submitted.body["id"].as_str().unwrap().to_string();
    assert_eq!(submitted.headers["location"], format!("/admin/jobs/{id}"));
    // One job at a time.
    let second = server.retrain(&tiny_training(12)).await;
    assert_eq!(second.status, 409, "{}", second.body);
    assert!(second.body["detail"].as_str().unwrap().contains(&id));

    let done = server.wait_for_job(&id, Duration::from_secs(120)).await;
    assert_eq!(done["state"], "succeeded", "{done}");
    assert_eq!(done["activated"], true);
    let trained = done["model_version"].as_str().unwrap().to_string();
    assert_ne!(trained, embedded);
    assert_eq!(server.active_version().await, trained);
    let model = server.get("/model").await;
    assert_eq!(model.body["source"], "registry");
    let cancel_late = server
        .admin(
            Method::DELETE,
            "/admin/jobs/{id}",
            &format!("/admin/jobs/{id}"),
            None,
        )
        .await;
    assert_eq!(cancel_late.status, 409);

    // On disk: the version file and the pointer.
    let dir = server.state.store.dir().to_path_buf();
    assert_eq!(
        std::fs::read_to_string(dir.join("active")).unwrap().trim(),
        trained
    );
    assert!(dir
        .join("versions")
        .join(format!("{trained}.model"))
        .exists());
    let models = server
        .admin(Method::GET, "/admin/models", "/admin/models", None)
        .await;
    let listed = &models.body["versions"][0];
    assert_eq!(
        (
            listed["version"].as_str().unwrap(),
            listed["active"].as_bool()
        ),
        (trained.as_str(), Some(true))
    );

    // Rollback to the embedded default, and forward again.
    let back = server
        .admin(
            Method::POST,
            "/admin/models/{version}/activate",
            &format!("/admin/models/{embedded}/activate"),
            None,
        )
        .await;
    assert_eq!(back.status, 200, "{}", back.body);
    assert_eq!(server.active_version().await, embedded);
    let forward = server
        .admin(
            Method::POST,
            "/admin/models/{version}/activate",
            &format!("/admin/models/{trained}/activate"),
            None,
        )
        .await;
    assert_eq!(forward.status, 200);
    assert_eq!(server.active_version().await, trained);

    // A cancelled job never touches the active model.
    let submitted = server.retrain(&tiny_training(13)).await;
    let id = submitted.body["id"].as_str().unwrap().to_string();
    let cancel = server
        .admin(
            Method::DELETE,
            "/admin/jobs/{id}",
            &format!("/admin/jobs/{id}"),
            None,
        )
        .await;
    assert_eq!(cancel.status, 202);
    assert_eq!(cancel.body["cancel_requested"], true);
    let done = server.wait_for_job(&id, Duration::from_secs(60)).await;
    assert_eq!(done["state"], "cancelled", "{done}");
    assert!(done.get("model_version").is_none());
    assert_eq!(server.active_version().await, trained);

    // A model that fails the gate is saved, not activated.
    server.shutdown().await;
    let strict = Server::start(ServeConfig {
        quality_gate: 1.0,
        ..config("retrain-gate")
    })
    .await;
    let before = strict.active_version().await;
    let mut hard = tiny_training(14);
    hard["classes"][1] = json!({"name": "crack_0.2mm", "crack_depth_mm": 0.2});
    hard["variation"]["snr_db"] = json!([-10.0]);
    hard["variation"]["clean_fraction"] = json!(0.0);
    let submitted = strict.retrain(&hard).await;
    assert_eq!(submitted.status, 202, "{}", submitted.body);
    let id = submitted.body["id"].as_str().unwrap().to_string();
    let done = strict.wait_for_job(&id, Duration::from_secs(120)).await;
    assert_eq!(done["state"], "rejected", "{done}");
    assert_eq!(done["activated"], false);
    assert!(done["error"].as_str().unwrap().contains("quality gate"));
    assert!(done["held_out_accuracy"].as_f64().unwrap() < 1.0);
    assert_eq!(strict.active_version().await, before);
    let metrics = strict.get("/metrics").await;
    assert!(metrics
        .body
        .as_str()
        .unwrap()
        .contains("gearbox_retrain_jobs_total{state=\"rejected\"} 1"));
    strict.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn diagnoses_running_through_model_swaps_all_succeed() {
    let server = Arc::new(Server::start(config("swap")).await);
    let embedded = server.active_version().await;
    // A second version: the embedded model saved under another name is enough for a swap.
    let other = {
        let submitted = server.retrain(&tiny_training(21)).await;
        let id = submitted.body["id"].as_str().unwrap().to_string();
        let done = server.wait_for_job(&id, Duration::from_secs(120)).await;
        assert_eq!(done["state"], "succeeded", "{done}");
        done["model_version"].as_str().unwrap().to_string()
    };
    let window = server.window(3.1, 5).await;
    let clients: Vec<_> = (0..4)
        .map(|_| {
            let server = server.clone();
            let window = window.clone();
            tokio::spawn(async move {
                let mut versions = Vec::new();
                for _ in 0..40 {
                    let r = server.post_json("/diagnose", "/diagnose", &window).await;
                    assert_eq!(r.status, 200, "{}", r.body);
                    versions.push(r.body["model"]["version"].as_str().unwrap().to_string());
                }
                versions
            })
        })
        .collect();
    for i in 0..20 {
        let version = if i % 2 == 0 { &embedded } else { &other };
        let r = server
            .admin(
                Method::POST,
                "/admin/models/{version}/activate",
                &format!("/admin/models/{version}/activate"),
                None,
            )
            .await;
        assert_eq!(r.status, 200);
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    let mut seen = std::collections::BTreeSet::new();
    for c in clients {
        seen.extend(c.await.unwrap());
    }
    assert!(
        seen.iter().all(|v| *v == embedded || *v == other),
        "{seen:?}"
    );
    Arc::try_unwrap(server).ok().unwrap().shutdown().await;
}

// ---------------------------------------------------------------------------------------------
// Startup and shutdown.
// ---------------------------------------------------------------------------------------------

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

// ---------------------------------------------------------------------------------------------
// Named models, uploads of labelled recordings, retraining by name.
// ---------------------------------------------------------------------------------------------

/// A multipart/form-data body: (part name, file name, content) each. Returns the content type.
fn multipart(parts: &[(&str, Option<&str>, &str)]) -> (String, Vec<u8>) {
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

const MANIFEST: &str = "[[recordings]]\nfile = \"h.csv\"\nlabel = \"healthy\"\ngroup = \"load_0\"\n\n\
                        [[recordings]]\nfile = \"recordings/b.csv\"\nlabel = \"broken_tooth\"\ngroup = \"load_0\"\n";
const HEALTHY_CSV: &str = "a1,a2\n0.1,0.2\n0.3,-0.1\n-0.2,0.05\n";
const BROKEN_CSV: &str = "a1,a2\n0.5,-0.4\n-0.6,0.3\n";

impl Server {
    async fn upload(&self, parts: &[(&str, Option<&str>, &str)]) -> Reply {
        let (content_type, body) = multipart(parts);
        self.send(Method::POST, "/admin/datasets", "/admin/datasets", |r| {
            r.bearer_auth(TOKEN)
                .header(CONTENT_TYPE, content_type)
                .body(body)
        })
        .await
    }

    async fn activate(&self, path: &str) -> Reply {
        self.admin(Method::POST, "/admin/models/{version}/activate", path, None)
            .await
    }

    fn datasets_on_disk(&self) -> Vec<String> {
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

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn named_models_are_served_by_name_and_listed() {
    let config = config("named");
    let bytes = gearbox_diag::learn::model_file::DEFAULT_MODEL_BYTES;
    // A plant's registry in the named layout, and a bundled model file.
    let plant = config.model_dir.join("named").join("plant-7");
    std::fs::create_dir_all(plant.join("versions")).unwrap();
    std::fs::write(plant.join("versions").join("p1.model"), bytes).unwrap();
    std::fs::write(plant.join("active"), "p1\n").unwrap();
    std::fs::write(config.model_dir.join("spectraquest.model"), bytes).unwrap();
    let server = Server::start(config).await;
    let embedded = server.active_version().await;

    let default = server.get("/model").await;
    assert_eq!(
        (
            default.body["model"].as_str(),
            default.body["source"].as_str()
        ),
        (Some("default"), Some("embedded"))
    );
    let named = server.get("/model?model=plant-7").await;
    assert_eq!(named.status, 200, "{}", named.body);
    assert_eq!(
        (named.body["model"].as_str(), named.body["source"].as_str()),
        (Some("plant-7"), Some("registry"))
    );
    let bundled = server.get("/model?model=spectraquest").await;
    assert_eq!(bundled.body["source"], "bundled", "{}", bundled.body);

    let window = server.window(3.1, 4).await;
    for path in [
        "/diagnose",
        "/diagnose?model=default",
        "/diagnose?model=plant-7",
    ] {
        let r = server.post_json("/diagnose", path, &window).await;
        assert_eq!(r.status, 200, "{path}: {}", r.body);
    }
    let unknown = server
        .post_json("/diagnose", "/diagnose?model=plant-9", &window)
        .await;
    assert_eq!(unknown.status, 404, "{}", unknown.body);
    assert_eq!(
        unknown.problem_type(),
        "urn:gearbox-diag:problem:unknown-model"
    );
    let detail = unknown.body["detail"].as_str().unwrap();
    assert!(
        detail.contains("plant-9") && detail.contains("plant-7"),
        "{detail}"
    );
    let unknown = server.get("/model?model=plant-9").await;
    assert_eq!(unknown.status, 404);
    let malformed = server.get("/model?model=..%2Fetc").await;
    assert_eq!(malformed.status, 400, "{}", malformed.body);
    assert_eq!(
        malformed.problem_type(),
        "urn:gearbox-diag:problem:invalid-parameter"
    );
    let typo = server.get("/model?modle=plant-7").await;
    assert_eq!(typo.status, 400, "{}", typo.body);

    let list = server
        .admin(Method::GET, "/admin/models", "/admin/models", None)
        .await;
    assert_eq!(list.status, 200, "{}", list.body);
    let names: Vec<&str> = list.body["models"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["model"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["default", "plant-7", "spectraquest"]);
    let plant_entry = &list.body["models"][1];
    assert_eq!(plant_entry["active"]["version"], embedded);
    assert_eq!(plant_entry["versions"][0]["version"], "p1");
    assert_eq!(plant_entry["versions"][0]["active"], true);
    assert_eq!(list.body["models"][2]["fallback"]["source"], "bundled");

    // Activation takes the name: the bundled version is written into its registry.
    let r = server
        .activate(&format!(
            "/admin/models/{embedded}/activate?model=spectraquest"
        ))
        .await;
    assert_eq!(r.status, 200, "{}", r.body);
    assert_eq!(r.body["model"], "spectraquest");
    let spectraquest_dir = server.state.store.dir().join("named").join("spectraquest");
    assert_eq!(
        std::fs::read_to_string(spectraquest_dir.join("active"))
            .unwrap()
            .trim(),
        embedded
    );
    assert_eq!(
        server.get("/model?model=spectraquest").await.body["source"],
        "registry"
    );
    let r = server
        .activate("/admin/models/p1/activate?model=plant-9")
        .await;
    assert_eq!(r.status, 404, "{}", r.body);
    let r = server
        .activate("/admin/models/p1/activate?model=a%20b")
        .await;
    assert_eq!(r.status, 400, "{}", r.body);
    server.shutdown().await;

    // A corrupt bundled model is a warning: the server starts without that name.
    let config = self::config("named-corrupt");
    std::fs::write(config.model_dir.join("spectraquest.model"), b"garbage").unwrap();
    let server = Server::start(config).await;
    assert_eq!(server.get("/model?model=spectraquest").await.status, 404);
    assert_eq!(server.get("/model").await.status, 200);
    server.shutdown().await;
}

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

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn retrain_by_name_and_from_a_dataset_touches_only_its_name() {
    let server = Server::start(config("retrain-named")).await;
    let embedded = server.active_version().await;

    // A new name: trained, gated and activated in its own registry; `default` stays as it was.
    let mut request = tiny_training(31);
    request["model"] = json!("plant-7");
    let submitted = server.retrain(&request).await;
    assert_eq!(submitted.status, 202, "{}", submitted.body);
    assert_eq!(submitted.body["model"], "plant-7");
    let id = submitted.body["id"].as_str().unwrap().to_string();
    let done = server.wait_for_job(&id, Duration::from_secs(120)).await;
    assert_eq!(done["state"], "succeeded", "{done}");
    let trained = done["model_version"].as_str().unwrap();
    let plant = server.get("/model?model=plant-7").await;
    assert_eq!(plant.body["version"], trained);
    assert_eq!(server.active_version().await, embedded);
    let registry = server.state.store.dir().join("named").join("plant-7");
    assert_eq!(
        std::fs::read_to_string(registry.join("active"))
            .unwrap()
            .trim(),
        trained
    );
    assert!(!server.state.store.dir().join("active").exists());

    // Bad requests: a server path, an unknown dataset, a malformed name.
    for (body, word) in [
        (
            json!({"recordings": {"manifest": "/etc/passwd"}, "dataset": "x"}),
            "`recordings.manifest`",
        ),
        (
            json!({"recordings": {"window_samples": 512}}),
            "need a `dataset`",
        ),
        (json!({"dataset": "no-such-dataset"}), "no-such-dataset"),
        (json!({"model": "../default"}), "not a model name"),
        (json!({"model": 7}), "`model` must be a string"),
    ] {
        server.retrain(&body).await.assert_problem(422, word);
    }

    // From a dataset: accepted as a job for its name; the dataset cannot be deleted under it;
    // cancelled, it leaves no model behind.
    let uploaded = server
        .upload(&[
            ("manifest", None, MANIFEST),
            ("file", Some("h.csv"), HEALTHY_CSV),
            ("file", Some("b.csv"), BROKEN_CSV),
        ])
        .await;
    assert_eq!(uploaded.status, 201, "{}", uploaded.body);
    let dataset = uploaded.body["id"].as_str().unwrap().to_string();
    let mut request = tiny_training(32);
    request["model"] = json!("plant-8");
    request["dataset"] = json!(dataset);
    let submitted = server.retrain(&request).await;
    assert_eq!(submitted.status, 202, "{}", submitted.body);
    assert_eq!(submitted.body["dataset"], dataset.as_str());
    let id = submitted.body["id"].as_str().unwrap().to_string();
    let path = format!("/admin/datasets/{dataset}");
    let busy = server
        .admin(Method::DELETE, "/admin/datasets/{id}", &path, None)
        .await;
    assert_eq!(busy.status, 409, "{}", busy.body);
    let job_path = format!("/admin/jobs/{id}");
    let cancel = server
        .admin(Method::DELETE, "/admin/jobs/{id}", &job_path, None)
        .await;
    assert_eq!(cancel.status, 202);
    let done = server.wait_for_job(&id, Duration::from_secs(60)).await;
    assert_eq!(done["state"], "cancelled", "{done}");
    assert_eq!(server.get("/model?model=plant-8").await.status, 404);
    let deleted = server
        .admin(Method::DELETE, "/admin/datasets/{id}", &path, None)
        .await;
    assert_eq!(deleted.status, 200, "{}", deleted.body);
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
