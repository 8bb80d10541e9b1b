//! Slow and surplus clients: the header-read timeout, the connection cap with its reserve for the
//! probes, the body timeouts and admission before the body is read.

use std::time::{Duration, Instant};

use gearbox_diag::service::ServeConfig;
use serde_json::json;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

use crate::support::{config, Server};

/// A raw connection that has sent `head` (without finishing it, if so given).
async fn open(server: &Server, head: &str) -> TcpStream {
    let addr = server.base.trim_start_matches("http://");
    let mut tcp = TcpStream::connect(addr).await.unwrap();
    tcp.write_all(head.as_bytes()).await.unwrap();
    tcp
}

/// What the server sends before it closes `tcp`, waiting at most `limit`.
async fn read_until_closed(tcp: &mut TcpStream, limit: Duration) -> String {
    let mut received = Vec::new();
    let _ = tokio::time::timeout(limit, tcp.read_to_end(&mut received))
        .await
        .expect("the server closes the connection in time");
    String::from_utf8_lossy(&received).into_owned()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn beyond_the_connection_cap_probes_answer_and_slow_headers_are_cut_off() {
    let server = Server::start(ServeConfig {
        max_connections: 2,
        reserved_connections: 2,
        header_read_timeout_s: 1.0,
        ..config("connection-cap")
    })
    .await;
    let started = Instant::now();
    let mut slow = Vec::new();
    for _ in 0..2 {
        slow.push(open(&server, "GET /health HTTP/1.1\r\nHost: slow\r\n").await);
    }
    tokio::time::sleep(Duration::from_millis(100)).await;
    // Both slots are held: a probe is still answered, anything else is refused at once.
    for probe in ["/health", "/ready"] {
        let reply = server.get(probe).await;
        assert_eq!(reply.status, 200, "{probe}: {}", reply.body);
    }
    server
        .post_json("/diagnose", "/diagnose", &json!({}))
        .await
        .assert_problem(503, "connections");
    // The slow clients are cut off by the header-read timeout, and their slots come back.
    for tcp in &mut slow {
        read_until_closed(tcp, Duration::from_secs(5)).await;
    }
    let held = started.elapsed();
    assert!(held >= Duration::from_millis(900), "{held:?}");
    tokio::time::sleep(Duration::from_millis(100)).await;
    let reply = server.post_json("/diagnose", "/diagnose", &json!({})).await;
    assert_eq!(reply.status, 422, "{}", reply.body);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stalled_body_holds_its_admission_until_the_idle_timeout_answers_408() {
    let server = Server::start(ServeConfig {
        workers: 1,
        queue: 0,
        body_idle_timeout_s: 0.5,
        ..config("body-idle")
    })
    .await;
    let started = Instant::now();
    let mut stalled = open(
        &server,
        "POST /diagnose HTTP/1.1\r\nHost: stall\r\nContent-Type: application/json\r\n\
         Content-Length: 100000\r\n\r\n{\"channels\"",
    )
    .await;
    tokio::time::sleep(Duration::from_millis(100)).await;
    // The only worker place was taken before the stalled body was read: a second request is
    // refused without its body being buffered.
    server
        .post_json("/diagnose", "/diagnose", &json!({}))
        .await
        .assert_problem(429, "diagnosis workers");
    let answer = read_until_closed(&mut stalled, Duration::from_secs(5)).await;
    assert!(answer.starts_with("HTTP/1.1 408"), "{answer}");
    assert!(answer.contains("body-timeout"), "{answer}");
    assert!(started.elapsed() < Duration::from_secs(3));
    // The place came back.
    let reply = server.post_json("/diagnose", "/diagnose", &json!({})).await;
    assert_eq!(reply.status, 422, "{}", reply.body);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_trickled_body_is_cut_off_by_the_read_timeout() {
    let server = Server::start(ServeConfig {
        body_idle_timeout_s: 5.0,
        body_read_timeout_s: 1.0,
        ..config("body-total")
    })
    .await;
    let mut trickle = open(
        &server,
        "POST /diagnose HTTP/1.1\r\nHost: trickle\r\nContent-Type: application/json\r\n\
         Content-Length: 100000\r\n\r\n",
    )
    .await;
    let started = Instant::now();
    let mut answer = Vec::new();
    // One byte every 0.2 s: never idle for long, but never done.
    for _ in 0..25 {
        if trickle.write_all(b" ").await.is_err() {
            break;
        }
        let mut buffer = [0u8; 4096];
        if let Ok(Ok(n)) =
            tokio::time::timeout(Duration::from_millis(200), trickle.read(&mut buffer)).await
        {
            answer.extend_from_slice(&buffer[..n]);
            if n == 0 || answer.len() > 12 {
                break;
            }
        }
    }
    let answer = String::from_utf8_lossy(&answer);
    assert!(answer.starts_with("HTTP/1.1 408"), "{answer}");
    let took = started.elapsed();
    assert!(took < Duration::from_secs(3), "{took:?}");
}

/// The status and the problem body of a raw response.
fn problem_of(response: &str) -> (u16, serde_json::Value) {
    let (head, body) = response
        .split_once("\r\n\r\n")
        .unwrap_or_else(|| panic!("no head in {response:?}"));
    let status = head
        .split(' ')
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("no status in {head:?}"));
    assert!(
        head.to_ascii_lowercase()
            .contains("content-type: application/problem+json"),
        "{head}"
    );
    let problem = serde_json::from_str(body).unwrap_or_else(|e| panic!("{e}: {body:?}"));
    (status, problem)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn requests_the_http_layer_refuses_get_a_problem_body_too() {
    let server = Server::start(config("head-errors")).await;
    let huge = format!(
        "GET /health HTTP/1.1\r\nHost: x\r\nX-Padding: {}\r\n\r\n",
        "a".repeat(70 * 1024)
    );
    let cases = [
        ("GARBAGE\r\n\r\n".to_string(), 400, "malformed-request"),
        (
            "GET /health HTTP/1.1\r\nHost: x\r\nBad Header\r\n\r\n".to_string(),
            400,
            "malformed-request",
        ),
        (huge, 431, "headers-too-large"),
    ];
    for (head, status, slug) in cases {
        let mut tcp = open(&server, &head).await;
        let response = read_until_closed(&mut tcp, Duration::from_secs(5)).await;
        let (got, problem) = problem_of(&response);
        assert_eq!(got, status, "{response}");
        assert_eq!(problem["status"], status);
        assert!(
            problem["type"].as_str().unwrap().ends_with(slug),
            "{problem}"
        );
    }
    // A normal request on the same server is untouched.
    let reply = server.get("/health").await;
    assert_eq!(reply.status, 200);
    server.shutdown().await;
}
