//! Open connections: the accept loop, a cap with a reserve for probes, and HTTP/1 timeouts.
//!
//! Below the router: every accepted socket becomes one HTTP/1 connection task (hyper's `http1`
//! builder with a header-read timeout, so a client that sends its headers slowly is cut off).
//! At most `--max-connections` are served normally. Beyond the cap the server still accepts,
//! so that the listen backlog never hides a liveness probe behind slow clients, but such a
//! connection is a *reserve* connection: it may ask only `/health` or `/ready` (anything else is
//! answered 503 `at-capacity`), it gets one request and a short header timeout, and when all
//! `--reserved-connections` are taken the oldest one is closed to make room. A probe sends its
//! request at once, so it is answered even while slow clients hold every slot. Reaching the cap
//! also asks the idle keep-alive connections to close (at most once a second), so slots held by
//! clients that are not sending anything come back.
//!
//! On shutdown the listener closes, every connection finishes its current request and closes,
//! and [`serve`] returns when the last one is gone (the caller bounds the wait).

use std::collections::VecDeque;
use std::convert::Infallible;
use std::future::Future;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use axum::body::Body;
use axum::extract::ConnectInfo;
use axum::http::{Method, Request, Response};
use axum::Router;
use hyper::body::Incoming;
use hyper::server::conn::http1;
use hyper_util::rt::{TokioIo, TokioTimer};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{mpsc, oneshot, watch, OwnedSemaphorePermit, Semaphore};
use tower::ServiceExt;

use super::head_errors::{ProblemOnParseError, MAX_HEADER_BYTES};

/// The paths a reserve connection may ask (liveness and readiness probes).
pub const PROBE_PATHS: [&str; 2] = ["/health", "/ready"];

/// How long a reserve connection may take to send its request (a probe sends it at once).
const RESERVE_HEADER_TIMEOUT: Duration = Duration::from_secs(2);

/// Longest life of a reserve connection (one request, then it closes).
const RESERVE_LIFETIME: Duration = Duration::from_secs(5);

/// Pause after a failed accept (for example out of file descriptors), so the loop cannot spin.
const ACCEPT_BACKOFF: Duration = Duration::from_millis(50);

/// Shortest interval between two requests to idle connections to close.
const CROWDED_INTERVAL: Duration = Duration::from_secs(1);

/// The connection limits the accept loop applies.
#[derive(Debug, Clone, Copy)]
pub struct ConnectionLimits {
    /// Connections served normally at once.
    pub max_connections: usize,
    /// Connections accepted beyond the cap for `/health` and `/ready` only.
    pub reserved_connections: usize,
    /// Time a client has to send a request's headers (also the idle time of a keep-alive
    /// connection before its next request).
    pub header_read_timeout: Duration,
}

/// True for a request a reserve connection may make: a GET or HEAD of a probe path.
pub fn is_probe<B>(request: &Request<B>) -> bool {
    matches!(*request.method(), Method::GET | Method::HEAD)
        && PROBE_PATHS.contains(&request.uri().path())
}

/// Accepts and serves connections until `stop` resolves, then lets every open connection finish
/// its current request and returns when the last one has closed.
pub async fn serve(
    listener: TcpListener,
    app: Router,
    limits: ConnectionLimits,
    stop: impl Future<Output = ()>,
) {
    let (stop_tx, stop_rx) = watch::channel(false);
    // Every connection task holds a clone of `live`; `recv` returns None once all are gone.
    let (live, mut all_closed) = mpsc::channel::<()>(1);
    let slots = Arc::new(Semaphore::new(limits.max_connections));
    let reserve = Arc::new(Reserve::new(limits.reserved_connections));
    let (crowded_tx, _) = watch::channel(());
    let mut last_crowded: Option<Instant> = None;
    tokio::pin!(stop);
    loop {
        let (tcp, peer) = tokio::select! {
            () = &mut stop => break,
            accepted = listener.accept() => match accepted {
                Ok(accepted) => accepted,
                Err(e) => {
                    tracing::warn!(error = %e, "accept failed; pausing");
                    tokio::time::sleep(ACCEPT_BACKOFF).await;
                    continue;
                }
            },
        };
        // Small requests and responses: without TCP_NODELAY, Nagle and delayed ACKs add up to
        // 40 ms to a keep-alive exchange.
        let _ = tcp.set_nodelay(true);
        let task = Task {
            app: app.clone(),
            peer,
            stop: stop_rx.clone(),
            _live: live.clone(),
        };
        match slots.clone().try_acquire_owned() {
            Ok(slot) => {
                let crowded = crowded_tx.subscribe();
                tokio::spawn(task.normal(tcp, slot, crowded, limits.header_read_timeout));
            }
            Err(_) => {
                if last_crowded.is_none_or(|t| t.elapsed() >= CROWDED_INTERVAL) {
                    last_crowded = Some(Instant::now());
                    crowded_tx.send_replace(());
                }
                if let Some(ticket) = reserve.enter() {
                    tokio::spawn(task.reserve(tcp, ticket));
                }
            }
        }
    }
    drop(listener);
    let _ = stop_tx.send(true);
    drop(live);
    let _ = all_closed.recv().await;
}

/// What every connection task holds.
struct Task {
    app: Router,
    /// The client's address, given to every request as `ConnectInfo` (the admin rate limit is
    /// per peer).
    peer: SocketAddr,
    stop: watch::Receiver<bool>,
    /// Dropped when the task ends (see `serve`).
    _live: mpsc::Sender<()>,
}

impl Task {
    /// A connection within the cap: keep-alive, every route.
    async fn normal(
        mut self,
        tcp: TcpStream,
        _slot: OwnedSemaphorePermit,
        mut crowded: watch::Receiver<()>,
        header_read_timeout: Duration,
    ) {
        let mut builder = http1::Builder::new();
        builder
            .timer(TokioTimer::new())
            .header_read_timeout(header_read_timeout)
            .max_header_size(MAX_HEADER_BYTES);
        let (app, peer) = (self.app.clone(), self.peer);
        let service = hyper::service::service_fn(move |mut request: Request<Incoming>| {
            request.extensions_mut().insert(ConnectInfo(peer));
            app.clone().oneshot(request.map(Body::new))
        });
        let connection =
            builder.serve_connection(TokioIo::new(ProblemOnParseError::new(tcp)), service);
        tokio::pin!(connection);
        let mut closing = false;
        loop {
            tokio::select! {
                result = connection.as_mut() => {
                    if let Err(e) = result {
                        tracing::debug!(error = %e, "connection ended with an error");
                    }
                    break;
                }
                // Shutdown, or the cap was reached: close when idle, else after this request.
                _ = self.stop.changed(), if !closing => {
                    connection.as_mut().graceful_shutdown();
                    closing = true;
                }
                _ = crowded.changed(), if !closing => {
                    connection.as_mut().graceful_shutdown();
                    closing = true;
                }
            }
        }
    }

    /// A connection beyond the cap: one probe request, or a 503 for anything else.
    async fn reserve(mut self, tcp: TcpStream, mut ticket: ReserveTicket) {
        let app = self.app.clone();
        // Through the whole router (request id, metrics, problem body), marked, so that the
        // in-flight middleware refuses anything but a probe.
        let peer = self.peer;
        let service = hyper::service::service_fn(move |mut request: Request<Incoming>| {
            request.extensions_mut().insert(ReserveConnection);
            request.extensions_mut().insert(ConnectInfo(peer));
            let app = app.clone();
            async move {
                let response: Result<Response<Body>, Infallible> =
                    app.oneshot(request.map(Body::new)).await;
                response
            }
        });
        let mut builder = http1::Builder::new();
        builder
            .timer(TokioTimer::new())
            .header_read_timeout(RESERVE_HEADER_TIMEOUT)
            .max_header_size(MAX_HEADER_BYTES)
            .keep_alive(false);
        let connection =
            builder.serve_connection(TokioIo::new(ProblemOnParseError::new(tcp)), service);
        tokio::pin!(connection);
        let lifetime = tokio::time::sleep(RESERVE_LIFETIME);
        tokio::pin!(lifetime);
        let mut closing = false;
        loop {
            tokio::select! {
                _ = connection.as_mut() => break,
                // Evicted for a newer reserve connection, or out of time: close at once.
                _ = &mut ticket.evicted => break,
                () = &mut lifetime => break,
                _ = self.stop.changed(), if !closing => {
                    connection.as_mut().graceful_shutdown();
                    closing = true;
                }
            }
        }
    }
}

/// A request extension: the request came on a reserve connection (beyond the cap), so only a
/// probe is served (see [`super::admission::limit_in_flight`]).
#[derive(Debug, Clone, Copy)]
pub struct ReserveConnection;

/// The reserve connections open now, oldest first, each with the means to close it.
#[derive(Debug)]
struct Reserve {
    capacity: usize,
    open: Mutex<VecDeque<(u64, oneshot::Sender<()>)>>,
    next_id: AtomicU64,
}

/// A reserve connection's place; leaving drops it from the list.
struct ReserveTicket {
    id: u64,
    evicted: oneshot::Receiver<()>,
    reserve: Arc<Reserve>,
}

impl Reserve {
    fn new(capacity: usize) -> Self {
        Self {
            capacity,
            open: Mutex::new(VecDeque::with_capacity(capacity)),
            next_id: AtomicU64::new(0),
        }
    }

    /// A place for a new reserve connection, closing the oldest if all are taken (None when the
    /// reserve is off).
    fn enter(self: &Arc<Self>) -> Option<ReserveTicket> {
        if self.capacity == 0 {
            return None;
        }
        let id = self.next_id.fetch_add(1, Ordering::Relaxed);
        let (evict, evicted) = oneshot::channel();
        let mut open = self.open.lock().unwrap_or_else(|p| p.into_inner());
        if open.len() >= self.capacity {
            if let Some((_, oldest)) = open.pop_front() {
                let _ = oldest.send(());
            }
        }
        open.push_back((id, evict));
        Some(ReserveTicket {
            id,
            evicted,
            reserve: self.clone(),
        })
    }
}

impl Drop for ReserveTicket {
    fn drop(&mut self) {
        let mut open = self.reserve.open.lock().unwrap_or_else(|p| p.into_inner());
        open.retain(|(id, _)| *id != self.id);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_full_reserve_closes_its_oldest_connection_for_a_new_one() {
        let reserve = Arc::new(Reserve::new(2));
        let mut first = reserve.enter().unwrap();
        let mut second = reserve.enter().unwrap();
        assert!(first.evicted.try_recv().is_err());
        let _third = reserve.enter().unwrap();
        assert!(first.evicted.try_recv().is_ok(), "the oldest is closed");
        assert!(second.evicted.try_recv().is_err(), "the others stay");
        drop(second);
        assert_eq!(reserve.open.lock().unwrap().len(), 1);
        assert!(Arc::new(Reserve::new(0)).enter().is_none());
    }

    #[test]
    fn only_gets_of_the_probe_paths_are_probes() {
        let request = |method: Method, path: &str| {
            Request::builder()
                .method(method)
                .uri(path)
                .body(())
                .unwrap()
        };
        assert!(is_probe(&request(Method::GET, "/health")));
        assert!(is_probe(&request(Method::HEAD, "/ready")));
        assert!(!is_probe(&request(Method::POST, "/health")));
        assert!(!is_probe(&request(Method::GET, "/diagnose")));
    }
}
