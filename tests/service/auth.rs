//! The admin token at the edge: the scheme in any case, and guessing slowed to a crawl.

use axum::http::Method;

use crate::support::{config, Server, TOKEN};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn wrong_tokens_are_rate_limited_and_the_scheme_is_case_insensitive() {
    let server = Server::start(config("auth-limit")).await;
    let jobs = |header: String| {
        server.send(Method::GET, "/admin/jobs", "/admin/jobs", move |r| {
            r.header("authorization", header)
        })
    };
    assert_eq!(jobs(format!("bearer {TOKEN}")).await.status, 200);
    assert_eq!(jobs(format!("BEARER {TOKEN}")).await.status, 200);
    for i in 0..10 {
        let r = jobs(format!("Bearer wrong-{i}")).await;
        assert_eq!(r.status, 401, "try {i}: {}", r.body);
    }
    // The eleventh try within the minute is refused before the token is even compared, and so
    // is the right token: a guesser cannot tell a hit from the lock-out.
    for header in ["Bearer wrong-10".to_string(), format!("Bearer {TOKEN}")] {
        let r = jobs(header).await;
        assert_eq!(r.status, 429, "{}", r.body);
        assert_eq!(
            r.problem_type(),
            "urn:gearbox-diag:problem:too-many-auth-failures"
        );
        let wait: u64 = r.headers["retry-after"].to_str().unwrap().parse().unwrap();
        assert!((1..=60).contains(&wait), "{wait}");
    }
    // Another peer (another loopback source address) is not locked out by this one's guesses.
    let other = reqwest::Client::builder()
        .local_address(std::net::IpAddr::from([127, 0, 0, 2]))
        .build()
        .unwrap();
    let r = other
        .get(format!("{}/admin/jobs", server.base))
        .header("authorization", format!("Bearer {TOKEN}"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    // The data plane does not care.
    assert_eq!(server.get("/health").await.status, 200);
    server.shutdown().await;
}
