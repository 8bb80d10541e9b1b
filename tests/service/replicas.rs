//! Replicas on one model store: activations made through one are served by the others, and
//! retrain jobs run once between them, seen and cancelled through any, and read as failed once
//! the lease of a replica that died lapses.

use std::time::{Duration, Instant};

use axum::http::Method;
use serde_json::{json, Value};

use super::support::{config, tiny_training, Server};

/// Two servers on one model directory, leases of `lease_s`.
async fn two_replicas(name: &str, lease_s: f64) -> (Server, Server) {
    let mut a = config(name);
    a.job_lease_s = lease_s;
    a.replica_id = Some("replica-a".into());
    let mut b = a.clone();
    b.replica_id = Some("replica-b".into());
    (Server::start(a).await, Server::start(b).await)
}

/// Polls `server`'s GET /model until it serves `version`; the time it took.
async fn until_served(server: &Server, version: &str, within: Duration) -> Duration {
    let started = Instant::now();
    loop {
        if server.active_version().await == version {
            return started.elapsed();
        }
        assert!(
            started.elapsed() < within,
            "{} still serves {} after {within:?}, not {version}",
            server.base,
            server.active_version().await
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// A job that runs for minutes unless cancelled.
fn long_training() -> Value {
    let mut body = tiny_training(71);
    body["runs_per_class"] = json!(400);
    body["record_s"] = json!(1.0);
    body
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_activation_through_one_replica_is_served_by_the_other_within_two_seconds() {
    let (a, b) = two_replicas("replicas-activate", 10.0).await;
    let embedded = b.active_version().await;
    let submitted = a.retrain(&tiny_training(81)).await;
    assert_eq!(submitted.status, 202, "{}", submitted.body);
    let done = a
        .wait_for_job(
            submitted.body["id"].as_str().unwrap(),
            Duration::from_secs(120),
        )
        .await;
    assert_eq!(done["state"], "succeeded", "{done}");
    let trained = done["model_version"].as_str().unwrap();
    let took = until_served(&b, trained, Duration::from_secs(2)).await;
    assert!(took <= Duration::from_secs(2), "{took:?}");
    assert_eq!(b.get("/model").await.body["source"], "registry");
    // And back: a rollback through the other replica.
    let back = b
        .activate(&format!("/admin/models/{embedded}/activate"))
        .await;
    assert_eq!(back.status, 200, "{}", back.body);
    until_served(&a, &embedded, Duration::from_secs(2)).await;
    // Both agree in GET /model, field by field.
    assert_eq!(a.get("/model").await.body, b.get("/model").await.body);
    a.stop().await;
    b.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_pointer_to_a_version_that_does_not_load_leaves_the_served_model_alone() {
    let (a, b) = two_replicas("replicas-corrupt", 10.0).await;
    let embedded = a.active_version().await;
    let dir = a.state.store.dir().to_path_buf();
    std::fs::create_dir_all(dir.join("versions")).unwrap();
    std::fs::write(dir.join("versions").join("broken.model"), b"not a model").unwrap();
    std::fs::write(dir.join("active"), "broken\n").unwrap();
    tokio::time::sleep(Duration::from_millis(2500)).await;
    for server in [&a, &b] {
        assert_eq!(server.active_version().await, embedded);
        let r = server
            .post_json("/diagnose", "/diagnose", &server.window(0.0, 3).await)
            .await;
        assert_eq!(r.status, 200, "{}", r.body);
    }
    a.stop().await;
    b.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn one_job_runs_between_replicas_and_any_replica_shows_and_cancels_it() {
    let (a, b) = two_replicas("replicas-jobs", 0.9).await;
    let submitted = a.retrain(&long_training()).await;
    assert_eq!(submitted.status, 202, "{}", submitted.body);
    let id = submitted.body["id"].as_str().unwrap().to_string();
    let busy = b.retrain(&tiny_training(82)).await;
    busy.assert_problem(409, &id);
    // B shows A's job, with its progress as A's heartbeat publishes it.
    let seen = b.job(&id).await;
    assert_eq!(seen.status, 200, "{}", seen.body);
    assert_eq!(seen.body["state"], "running", "{}", seen.body);
    let listed = b
        .admin(Method::GET, "/admin/jobs", "/admin/jobs", None)
        .await;
    assert!(
        listed.body["jobs"]
            .as_array()
            .unwrap()
            .iter()
            .any(|j| j["id"] == id.as_str()),
        "{}",
        listed.body
    );
    // Outlives several lease periods: the heartbeat keeps it.
    tokio::time::sleep(Duration::from_millis(2000)).await;
    assert_eq!(b.job(&id).await.body["state"], "running");
    let cancel = b.cancel_job(&id).await;
    assert_eq!(cancel.status, 202, "{}", cancel.body);
    assert_eq!(cancel.body["cancel_requested"], true);
    let done = a.wait_for_job(&id, Duration::from_secs(60)).await;
    assert_eq!(done["state"], "cancelled", "{done}");
    assert_eq!(b.job(&id).await.body["state"], "cancelled");
    // The lease is free again, for either replica.
    let next = b.retrain(&tiny_training(83)).await;
    assert_eq!(next.status, 202, "{}", next.body);
    b.wait_for_job(next.body["id"].as_str().unwrap(), Duration::from_secs(120))
        .await;
    a.stop().await;
    b.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_job_of_a_replica_that_died_reads_failed_once_its_lease_lapses() {
    let mut c = config("replicas-died");
    c.job_lease_s = 10.0;
    let jobs = c.model_dir.join("jobs");
    std::fs::create_dir_all(&jobs).unwrap();
    let id = "00000000-0000-4000-8000-0000000000d1";
    let server = Server::start(c).await;
    let submitted = server.retrain(&tiny_training(84)).await;
    assert_eq!(submitted.status, 202, "{}", submitted.body);
    let record = {
        let mut r = server
            .wait_for_job(
                submitted.body["id"].as_str().unwrap(),
                Duration::from_secs(120),
            )
            .await;
        r["id"] = json!(id);
        r["state"] = json!("running");
        r
    };
    // What a replica killed mid-job leaves: its record `running` and its lease, renewed last
    // just now, lapsing in 1 s.
    std::fs::write(jobs.join(format!("{id}.json")), record.to_string()).unwrap();
    let now_ms = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_millis() as u64;
    std::fs::write(
        jobs.join("lease"),
        json!({"job": id, "replica": "dead-replica", "heartbeat_unix_ms": now_ms, "ttl_ms": 1000})
            .to_string(),
    )
    .unwrap();
    let live = server.job(id).await;
    assert_eq!(live.body["state"], "running", "{}", live.body);
    server
        .retrain(&tiny_training(85))
        .await
        .assert_problem(409, id);
    tokio::time::sleep(Duration::from_millis(1200)).await;
    let lapsed = server.job(id).await;
    assert_eq!(lapsed.body["state"], "failed", "{}", lapsed.body);
    assert!(
        lapsed.body["error"].as_str().unwrap().contains("lease"),
        "{}",
        lapsed.body
    );
    // Written back: the record on disk says so too, for every replica.
    let stored: Value =
        serde_json::from_slice(&std::fs::read(jobs.join(format!("{id}.json"))).unwrap()).unwrap();
    assert_eq!(stored["state"], "failed");
    let next = server.retrain(&tiny_training(86)).await;
    assert_eq!(next.status, 202, "{}", next.body);
    server
        .wait_for_job(next.body["id"].as_str().unwrap(), Duration::from_secs(120))
        .await;
    server.shutdown().await;
}
