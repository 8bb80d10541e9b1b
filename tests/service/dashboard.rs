//! The dashboard's assets: served from the binary with a policy that runs no inline or foreign
//! script, and a script that keeps the admin token out of URLs and storage. (The page itself is
//! driven in a real browser by scripts/browser-test.)

use super::support::{config, Server};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_page_and_its_assets_are_served_with_a_strict_policy() {
    let server = Server::start(config("dashboard")).await;
    for (path, kind) in [
        ("/", "text/html"),
        ("/dashboard.js", "text/javascript"),
        ("/dashboard.css", "text/css"),
    ] {
        let r = server.get(path).await;
        assert_eq!(r.status, 200, "{path}");
        let header = |name: &str| {
            r.headers
                .get(name)
                .and_then(|v| v.to_str().ok())
                .unwrap_or("")
                .to_string()
        };
        assert!(header("content-type").starts_with(kind), "{path}");
        let csp = header("content-security-policy");
        assert!(csp.contains("script-src 'self'"), "{path}: {csp}");
        assert!(
            !csp.contains("unsafe-inline") && !csp.contains("unsafe-eval"),
            "{csp}"
        );
        assert_eq!(header("x-content-type-options"), "nosniff");
    }
    let page = server.get("/").await.body.as_str().unwrap().to_string();
    assert!(page.contains(r#"src="/dashboard.js""#) && page.contains(r#"href="/dashboard.css""#));
    // No inline script for the policy to block, and nothing fetched from elsewhere.
    assert!(!page.contains("<script>") && !page.contains("http://") && !page.contains("https://"));
    let script = server
        .get("/dashboard.js")
        .await
        .body
        .as_str()
        .unwrap()
        .to_string();
    for forbidden in [
        "localStorage",
        "sessionStorage",
        "document.cookie",
        "?token",
        "&token",
    ] {
        assert!(!script.contains(forbidden), "the script uses {forbidden}");
    }
    assert!(script.contains(r#"headers["Authorization"] = "Bearer " + token"#));
    server.shutdown().await;
}
