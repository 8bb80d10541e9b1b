//! The model directory as it is found at startup: a corrupt bundled model, a version file
//! copied over another, temporary files a killed writer left behind.

use gearbox_diag::learn::model_file::DEFAULT_MODEL_BYTES;
use gearbox_diag::service::AppState;

use crate::support::{config, Server};

#[test]
fn a_corrupt_bundled_model_stops_startup_with_its_path_and_reason() {
    let config = config("bundled-corrupt");
    let mut bytes = DEFAULT_MODEL_BYTES.to_vec();
    // One payload byte changed: the header's checksum no longer matches.
    let last = bytes.len() - 3;
    bytes[last] = if bytes[last] == b'1' { b'2' } else { b'1' };
    std::fs::write(config.model_dir.join("spectraquest.model"), &bytes).unwrap();
    let error = AppState::new(&config)
        .expect_err("startup must fail")
        .to_string();
    assert!(error.contains("spectraquest.model"), "{error}");
    assert!(error.contains("checksum mismatch"), "{error}");
    assert!(error.contains("remove it"), "{error}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_version_file_copied_over_another_is_refused_with_both_versions() {
    let config = config("version-copied");
    let versions = config.model_dir.join("versions");
    std::fs::create_dir_all(&versions).unwrap();
    std::fs::write(versions.join("impostor.model"), DEFAULT_MODEL_BYTES).unwrap();
    // At startup, through the pointer.
    std::fs::write(config.model_dir.join("active"), "impostor\n").unwrap();
    let error = AppState::new(&config)
        .expect_err("startup must fail")
        .to_string();
    assert!(error.contains("impostor.model holds version"), "{error}");
    assert!(error.contains("not `impostor`"), "{error}");

    // Through the API: activation is a 409 naming both, the listing says why.
    std::fs::remove_file(config.model_dir.join("active")).unwrap();
    let server = Server::start(config).await;
    let r = server.activate("/admin/models/impostor/activate").await;
    r.assert_problem(409, "not `impostor`");
    let list = server
        .admin(
            axum::http::Method::GET,
            "/admin/models",
            "/admin/models",
            None,
        )
        .await;
    assert!(
        list.body.to_string().contains("not `impostor`"),
        "{}",
        list.body
    );
    server.shutdown().await;
}

#[test]
fn startup_sweeps_temporary_files_and_keeps_everything_else() {
    let config = config("sweep");
    let dir = &config.model_dir;
    let plant = dir.join("named").join("plant-7").join("versions");
    std::fs::create_dir_all(dir.join("versions")).unwrap();
    std::fs::create_dir_all(&plant).unwrap();
    let temps = [
        dir.join(".active.tmp-123-0"),
        dir.join("versions").join(".v1.model.tmp-123-1"),
        plant.join(".v2.model.tmp-9-0"),
    ];
    // Left by a writer killed an hour ago (a young one may be another replica's write).
    let an_hour_ago = std::time::SystemTime::now() - std::time::Duration::from_secs(3600);
    for t in &temps {
        std::fs::write(t, b"half a file").unwrap();
        std::fs::File::options()
            .write(true)
            .open(t)
            .unwrap()
            .set_modified(an_hour_ago)
            .unwrap();
    }
    let young = dir.join("versions").join(".v3.model.tmp-77-0");
    std::fs::write(&young, b"being written by another replica").unwrap();
    let kept = [dir.join(".hidden"), dir.join("versions").join("notes.txt")];
    for k in &kept {
        std::fs::write(k, b"keep").unwrap();
    }
    let state = AppState::new(&config).expect("the server starts");
    for t in &temps {
        assert!(!t.exists(), "{} left", t.display());
    }
    for k in kept.iter().chain([&young]) {
        assert!(k.exists(), "{} removed", k.display());
    }
    drop(state);
    let _ = std::fs::remove_dir_all(dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_directory_the_disk_refuses_is_a_503_with_the_os_error_not_a_500() {
    let server = Server::start(config("disk-refuses")).await;
    // A file where the named registries and the datasets folder belong: every write under
    // them fails with ENOTDIR, as a read-only or broken volume would (root ignores modes).
    let dir = server.state.store.dir().to_path_buf();
    std::fs::write(dir.join("named"), b"not a folder").unwrap();
    std::fs::write(dir.join("datasets"), b"not a folder").unwrap();

    let version = server.get("/model?model=spectraquest").await.body["version"]
        .as_str()
        .unwrap()
        .to_string();
    let r = server
        .activate(&format!(
            "/admin/models/{version}/activate?model=spectraquest"
        ))
        .await;
    r.assert_problem(503, "cannot create");
    assert_eq!(
        r.problem_type(),
        "urn:gearbox-diag:problem:storage-unavailable"
    );
    assert!(
        !r.body["detail"].as_str().unwrap().contains("bug"),
        "{}",
        r.body
    );

    let r = server
        .upload(&[
            ("manifest", None, crate::support::MANIFEST),
            ("file", Some("h.csv"), crate::support::HEALTHY_CSV),
            ("file", Some("recordings/b.csv"), crate::support::BROKEN_CSV),
        ])
        .await;
    assert_eq!(r.status, 503, "{}", r.body);
    assert_eq!(
        r.problem_type(),
        "urn:gearbox-diag:problem:storage-unavailable"
    );
    server.shutdown().await;
}
