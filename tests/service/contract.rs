//! The router against openapi.yaml: every route is documented and every documented operation
//! served, in process (`tower::ServiceExt::oneshot`); one pass over every endpoint on a real
//! server; the response checker itself, shown to refuse bodies that break the spec.

use axum::body::Body;
use axum::http::{Method, Request, StatusCode};
use gearbox_diag::service::{self, AppState};
use serde_json::{json, Value};
use tower::ServiceExt;

use crate::support::{config, openapi, Server, TOKEN};

#[tokio::test]
async fn every_route_is_in_openapi_and_every_operation_is_served() {
    let state = AppState::new(&config("routes")).unwrap();
    let spec_paths = openapi::spec()["paths"].as_object().unwrap();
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
async fn unknown_routes_and_methods_get_problems() {
    let server = Server::start(config("bad-route")).await;
    let r = server.send(Method::GET, "-", "/nowhere", |r| r).await;
    assert_eq!((r.status, r.problem_type()), (404, "about:blank"));
    let r = server.send(Method::DELETE, "-", "/diagnose", |r| r).await;
    assert_eq!(r.status, 405);
    assert_eq!(r.headers["allow"], "POST");
    assert!(r.body["detail"].as_str().unwrap().contains("Allow"));

    assert_eq!(server.get("/health").await.status, 200);
    server.shutdown().await;
}

/// A real response of the in-process router, with what the checker needs to find its schema.
struct Sample {
    method: Method,
    template: &'static str,
    status: u16,
    content_type: String,
    body: Value,
}

impl Sample {
    /// Sends `body` (none for `null`) to `template` and keeps the JSON reply.
    async fn fetch(
        app: &axum::Router,
        method: Method,
        template: &'static str,
        body: Value,
    ) -> Self {
        let request = Request::builder()
            .method(method.clone())
            .uri(template)
            .header("content-type", "application/json")
            .body(match &body {
                Value::Null => Body::empty(),
                b => Body::from(b.to_string()),
            })
            .unwrap();
        let response = app.clone().oneshot(request).await.unwrap();
        let status = response.status().as_u16();
        let content_type = response.headers()["content-type"]
            .to_str()
            .unwrap()
            .to_string();
        let bytes = http_body_util::BodyExt::collect(response.into_body())
            .await
            .unwrap()
            .to_bytes();
        let body = serde_json::from_slice(&bytes).unwrap();
        Sample {
            method,
            template,
            status,
            content_type,
            body,
        }
    }

    /// What the checker finds wrong with `body` as this response.
    fn errors(&self, body: &Value) -> Vec<String> {
        openapi::response_errors(
            &self.method,
            self.template,
            self.status,
            &self.content_type,
            body,
        )
    }
}

/// (what was broken, the response it was broken in, how).
type BrokenBody<'a> = (&'a str, &'a Sample, fn(&mut Value));
#[tokio::test]
async fn the_response_checker_refuses_bodies_that_break_the_spec() {
    let app = service::app(AppState::new(&config("checker")).unwrap());
    let simulated =
        Sample::fetch(&app, Method::POST, "/simulate", json!({"duration_s": 0.01})).await;
    let problem = Sample::fetch(&app, Method::POST, "/simulate", json!({"duration_s": 1000})).await;
    let model = Sample::fetch(&app, Method::GET, "/model", Value::Null).await;
    assert_eq!(
        (simulated.status, problem.status, model.status),
        (200, 422, 200)
    );
    // The real bodies fit, and so does a nullable field set to null.
    for sample in [&simulated, &problem, &model] {
        let errors = sample.errors(&sample.body);
        assert!(errors.is_empty(), "{}: {errors:?}", sample.template);
    }
    let mut nullable = simulated.body.clone();
    nullable["sample_rate_hz"] = Value::Null;
    assert_eq!(simulated.errors(&nullable), Vec::<String>::new());

    // Each changed in one way, each must be refused.
    let cases: Vec<BrokenBody> = vec![
        ("a required field missing", &simulated, |b| {
            b.as_object_mut().unwrap().remove("channels");
        }),
        ("a nested required field missing", &model, |b| {
            b["input_contract"]
                .as_object_mut()
                .unwrap()
                .remove("window_samples");
        }),
        ("a string for a number", &model, |b| {
            b["held_out_accuracy"] = json!("high")
        }),
        ("an object for an array", &simulated, |b| {
            b["channels"] = json!({})
        }),
        (
            "an extra property where additionalProperties is false",
            &simulated,
            |b| b["channels"][0]["gain"] = json!(2),
        ),
        ("a null in an array of numbers", &simulated, |b| {
            b["channels"][0]["samples"][0] = Value::Null
        }),
        ("a null for a number that is not nullable", &model, |b| {
            b["held_out_accuracy"] = Value::Null
        }),
        ("a value outside the enum", &model, |b| {
            b["source"] = json!("downloaded")
        }),
        ("an integer written with a fraction", &problem, |b| {
            b["status"] = json!(422.0)
        }),
        ("an integer above the maximum", &problem, |b| {
            b["status"] = json!(600)
        }),
        ("too few items", &model, |b| {
            b["input_contract"]["trained_speed_hz"] = json!([30.0])
        }),
        ("a string for `type: [number, 'null']`", &model, |b| {
            b["metadata"]["classes"][0]["crack_depth_mm"] = json!("deep")
        }),
    ];
    for (what, sample, change) in cases {
        let mut body = sample.body.clone();
        change(&mut body);
        assert!(
            !sample.errors(&body).is_empty(),
            "{what}: let through: {body}"
        );
    }
}
