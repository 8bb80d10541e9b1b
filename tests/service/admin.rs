//! The admin API: the token, retraining jobs, the model registry and activation, named models,
//! and the hot swap under load.

use std::sync::Arc;
use std::time::Duration;

use axum::http::Method;
use gearbox_diag::learn::TrainingConfig;
use gearbox_diag::service::ServeConfig;
use reqwest::header::CONTENT_TYPE;
use serde_json::json;

use crate::support::{
    assert_still_serving, config, tiny_training, Reply, Server, BROKEN_CSV, HEALTHY_CSV, MANIFEST,
    TOKEN,
};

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
async fn bad_admin_requests_get_a_precise_4xx_and_start_no_job() {
    let server = Server::start(config("bad-admin")).await;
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
        // A recipe that would simulate for days is refused before it starts.
        (
            json!({"runs_per_class": 3000, "record_s": 60, "min_internal_rate_hz": 1e6}),
            "integration steps",
        ),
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
    let window = server.window(0.0, 3).await;
    assert_still_serving(&server, &window).await;
    server.shutdown().await;
}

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
    let cancel_late = server.cancel_job(&id).await;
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
    let cancel = server.cancel_job(&id).await;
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
    let error = done["error"].as_str().unwrap();
    assert!(
        error.contains("gate refused") && error.contains("floor"),
        "{error}"
    );
    assert_eq!(done["gate"]["passed"], false);
    assert!(
        done["gate"]["challenger"]["overall"]["accuracy"]
            .as_f64()
            .unwrap()
            < 1.0
    );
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

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn named_models_are_served_by_name_and_listed() {
    let config = config("named");
    let bytes = gearbox_diag::learn::model_file::DEFAULT_MODEL_BYTES;
    // A plant's registry in the named layout, and a bundled model file.
    let plant = config.model_dir.join("named").join("plant-7");
    std::fs::create_dir_all(plant.join("versions")).unwrap();
    // Saved under its own version: a file named for another version is refused (disk.rs).
    let p1 = gearbox_diag::learn::DiagnosisModel::from_bytes(bytes)
        .unwrap()
        .version()
        .to_string();
    std::fs::write(plant.join("versions").join(format!("{p1}.model")), bytes).unwrap();
    std::fs::write(plant.join("active"), format!("{p1}\n")).unwrap();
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
    assert_eq!(plant_entry["versions"][0]["version"], p1.as_str());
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

    // A corrupt bundled model stops startup (tests/service/disk.rs); without the file the
    // copy compiled into the binary serves the name.
    let server = Server::start(self::config("named-embedded")).await;
    let embedded = server.get("/model?model=spectraquest").await;
    assert_eq!(embedded.body["source"], "embedded", "{}", embedded.body);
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
    // Five rows make a job that fails within milliseconds, so each step below checks the
    // rule for the state the job was in: a running job's dataset cannot be deleted (409), a
    // running job can be cancelled (202), and whichever way it ended, nothing is served.
    let busy = server
        .admin(Method::DELETE, "/admin/datasets/{id}", &path, None)
        .await;
    if busy.status == 409 {
        let cancel = server.cancel_job(&id).await;
        assert!(matches!(cancel.status, 202 | 409), "{}", cancel.body);
        let done = server.wait_for_job(&id, Duration::from_secs(60)).await;
        let expected = if cancel.status == 202 {
            "cancelled"
        } else {
            "failed"
        };
        assert_eq!(done["state"], expected, "{done}");
        let deleted = server
            .admin(Method::DELETE, "/admin/datasets/{id}", &path, None)
            .await;
        assert_eq!(deleted.status, 200, "{}", deleted.body);
    } else {
        // The job had ended: the dataset was free to go.
        assert_eq!(busy.status, 200, "{}", busy.body);
        let done = server.wait_for_job(&id, Duration::from_secs(60)).await;
        assert_eq!(done["state"], "failed", "{done}");
    }
    assert_eq!(server.get("/model?model=plant-8").await.status, 404);
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_empty_body_and_the_readme_example_retrain_the_active_recipe_and_serve() {
    // The first champion is the bundled full-size default, which a tiny recipe need not match:
    // the margin is tested in `a_challenger_worse_than_the_champion_is_refused_with_both_scores`.
    let server = Server::start(ServeConfig {
        quality_gate: 0.9,
        ..config("recipe")
    })
    .await;
    let finish = |reply: Reply| {
        assert_eq!(reply.status, 202, "{}", reply.body);
        reply.body["id"].as_str().unwrap().to_string()
    };
    // A first tiny model for `default`: the patch over the shipped recipe keeps what it leaves
    // out (the synchronous average, the gear indicators) and the job shows the result.
    let id = finish(server.retrain(&tiny_training(41)).await);
    let first = server.wait_for_job(&id, Duration::from_secs(120)).await;
    assert_eq!(first["state"], "succeeded", "{first}");
    let shipped = serde_json::to_value(TrainingConfig::default()).unwrap();
    assert_eq!(first["config"]["record_s"], 0.1);
    assert_eq!(first["config"]["features"], shipped["features"]);
    assert_eq!(first["config"]["operating"], shipped["operating"]);
    assert_eq!(
        server.get("/model").await.body["metadata"]["training"]["config"],
        first["config"]
    );

    // An empty body retrains exactly the active recipe.
    let empty = server
        .admin(Method::POST, "/admin/retrain", "/admin/retrain", None)
        .await;
    let again = server
        .wait_for_job(&finish(empty), Duration::from_secs(120))
        .await;
    assert_eq!(again["state"], "succeeded", "{again}");
    assert_eq!(again["config"], first["config"]);

    // The README's example changes the seed and the runs, nothing else.
    let readme = server
        .retrain(&json!({"seed": 7, "runs_per_class": 20}))
        .await;
    let done = server
        .wait_for_job(&finish(readme), Duration::from_secs(120))
        .await;
    assert_eq!(done["state"], "succeeded", "{done}");
    let mut expected = first["config"].clone();
    expected["seed"] = json!(7);
    expected["runs_per_class"] = json!(20);
    assert_eq!(done["config"], expected);
    assert_eq!(server.active_version().await, done["model_version"]);
    let window = server.window(3.1, 5).await;
    assert_still_serving(&server, &window).await;
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_challenger_worse_than_the_champion_is_refused_with_both_scores() {
    let server = Server::start(ServeConfig {
        quality_gate: 0.4,
        gate_margin: 0.02,
        ..config("champion")
    })
    .await;
    let finish = |reply: Reply| {
        assert_eq!(reply.status, 202, "{}", reply.body);
        reply.body["id"].as_str().unwrap().to_string()
    };
    // A first model of a new name meets only the floor.
    let mut good = tiny_training(51);
    good["model"] = json!("plant-g");
    // Eight gate runs per class (as many as it holds out), each scored clean, at 30 and at 20 dB:
    // 48 records, so that a real loss is beyond chance.
    good["runs_per_class"] = json!(12);
    good["held_out_fraction"] = json!(0.67);
    good["variation"]["snr_db"] = json!([30.0, 20.0]);
    let first = server
        .wait_for_job(
            &finish(server.retrain(&good).await),
            Duration::from_secs(120),
        )
        .await;
    assert_eq!(first["state"], "succeeded", "{first}");
    assert!(first["gate"].get("champion").is_none(), "{first}");
    let champion_accuracy = first["gate"]["challenger"]["overall"]["accuracy"]
        .as_f64()
        .unwrap();
    // Well above the 0.5 of a model that answers one class for all (below).
    assert!(champion_accuracy > 0.6, "{first}");

    // The same recipe again scores the same on the same fresh runs and passes.
    let again = server
        .wait_for_job(
            &finish(server.retrain(&good).await),
            Duration::from_secs(120),
        )
        .await;
    assert_eq!(again["state"], "succeeded", "{again}");
    let gate = &again["gate"];
    assert_eq!(
        gate["champion"]["overall"], gate["challenger"]["overall"],
        "{gate}"
    );

    // A challenger that cannot separate the classes (an RBF kernel so narrow that every new
    // window is far from all support vectors: one answer for all) is refused against the
    // champion, though it clears the floor.
    let mut bad = good.clone();
    bad["svm"]["gamma_scale_grid"] = json!([1e4]);
    let done = server
        .wait_for_job(
            &finish(server.retrain(&bad).await),
            Duration::from_secs(120),
        )
        .await;
    assert_eq!(done["state"], "rejected", "{done}");
    let gate = &done["gate"];
    assert_eq!(
        gate["champion"]["version"], again["model_version"],
        "{gate}"
    );
    let failed: Vec<&str> = gate["failed"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f.as_str().unwrap())
        .collect();
    assert!(
        failed.iter().any(|f| f.starts_with("champion: all")),
        "{gate}"
    );
    assert_eq!(
        server.get("/model?model=plant-g").await.body["version"],
        again["model_version"]
    );
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn job_records_survive_a_restart_and_a_cut_job_reads_failed() {
    let config = config("job-history");
    let server = Server::start(config.clone()).await;
    let submitted = server.retrain(&tiny_training(61)).await;
    assert_eq!(submitted.status, 202, "{}", submitted.body);
    let id = submitted.body["id"].as_str().unwrap().to_string();
    let done = server.wait_for_job(&id, Duration::from_secs(120)).await;
    assert_eq!(done["state"], "succeeded", "{done}");
    server.stop().await;
    // A record a killed server left `running`, as a crash would.
    let cut = "00000000-0000-4000-8000-000000000001";
    let mut running = done.clone();
    running["id"] = json!(cut);
    running["state"] = json!("running");
    running["submitted_at"] = json!("2026-01-01T00:00:00Z");
    std::fs::write(
        config.model_dir.join("jobs").join(format!("{cut}.json")),
        serde_json::to_vec(&running).unwrap(),
    )
    .unwrap();

    let again = Server::start(config).await;
    let path = |id: &str| format!("/admin/jobs/{id}");
    let r = again
        .admin(Method::GET, "/admin/jobs/{id}", &path(&id), None)
        .await;
    assert_eq!(r.status, 200, "{}", r.body);
    assert_eq!(r.body["state"], "succeeded");
    assert_eq!(r.body["model_version"], done["model_version"]);
    let r = again
        .admin(Method::GET, "/admin/jobs/{id}", &path(cut), None)
        .await;
    assert_eq!(r.status, 200, "{}", r.body);
    assert_eq!(r.body["state"], "failed");
    assert!(
        r.body["error"].as_str().unwrap().contains("stopped"),
        "{}",
        r.body
    );
    // A new job may start: the cut one does not hold the slot.
    let next = again.retrain(&tiny_training(62)).await;
    assert_eq!(next.status, 202, "{}", next.body);
    again
        .wait_for_job(next.body["id"].as_str().unwrap(), Duration::from_secs(120))
        .await;
    again.shutdown().await;
}
