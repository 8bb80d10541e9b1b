//! The HTTP service: axum on tokio, on top of the library, which knows nothing of it.
//!
//! Connections come in through [`connections`] (a cap with a reserve for probes, the header-read
//! timeout). Requests flow: request id -> trace span -> metrics -> problem+json finaliser -> panic
//! guard -> timeout -> in-flight cap (probes exempt) -> body timeouts -> route. The routes, one module each with its own `routes()` (the
//! router and the contract test against openapi.yaml are both built from [`routes`]):
//!
//! - [`dashboard`]: `GET /`, the browser dashboard (HTML, CSS, JavaScript compiled in).
//! - [`diagnose`]: `POST /diagnose`, parsing and diagnosis on a worker thread.
//! - [`simulate`]: `GET|POST /simulate`, a synthetic record in the `/diagnose` request shape.
//! - [`ops`]: `/health`, `/ready`, `/model`, `/metrics`.
//! - [`admin`]: retrain jobs ([`jobs`], kept across restarts by [`job_history`]), named models ([`models`]) each with its registry of
//!   versions ([`registry`]), and uploaded recordings ([`upload`] over [`datasets`]), behind
//!   [`auth`].
//!
//! Around them: [`config`] (flags and env), [`state`] (the shared [`AppState`], the models in
//! service in an `ArcSwap`), [`admission`] (worker pools and the in-flight cap), [`body`] (JSON bodies),
//! [`error`] (the one mapping to status codes), [`problem`] (the JSON shape of refusals), [`metrics`] (Prometheus text), [`startup`] (the
//! model directory is writable before the server is ready) and [`shutdown`].
//!
//! [`app`] builds the router (tests drive it with `tower::ServiceExt::oneshot`); [`run`] serves it
//! on a bound listener until a shutdown future resolves, then drains.

pub mod admin;
pub mod admission;
pub mod auth;
pub mod body;
pub mod config;
pub mod connections;
pub mod dashboard;
pub mod datasets;
pub mod diagnose;
pub mod error;
pub mod head_errors;
pub mod job_history;
pub mod job_lease;
pub mod jobs;
pub mod metrics;
pub mod models;
pub mod ops;
pub mod problem;
pub mod registry;
pub mod shutdown;
pub mod simulate;
pub mod startup;
pub mod state;
pub mod store_sync;
pub mod upload;

use std::future::Future;
use std::sync::Arc;

use axum::extract::{DefaultBodyLimit, Request};
use axum::http::StatusCode;
use axum::routing::MethodRouter;
use axum::{middleware, Router};
use tokio::net::TcpListener;
use tower::ServiceBuilder;
use tower_http::catch_panic::CatchPanicLayer;
use tower_http::request_id::{MakeRequestUuid, PropagateRequestIdLayer, SetRequestIdLayer};
use tower_http::timeout::TimeoutLayer;
use tower_http::trace::{DefaultOnResponse, TraceLayer};

pub use config::{LogFormat, ServeConfig};
pub use error::AppError;
pub use problem::Problem;
pub use state::{AppState, StartupError};

/// Every route as (path template, handlers): the router is built from this list and the tests
/// check it against openapi.yaml, so neither can gain a route the other lacks.
pub fn routes(state: &Arc<AppState>) -> Vec<(&'static str, MethodRouter<Arc<AppState>>)> {
    let mut all = dashboard::routes();
    all.extend(diagnose::routes());
    all.extend(simulate::routes());
    all.extend(ops::routes());
    all.extend(admin::routes(state));
    all
}

/// The path templates the router serves (for the contract test against openapi.yaml).
pub fn route_paths(state: &Arc<AppState>) -> Vec<&'static str> {
    routes(state).into_iter().map(|(path, _)| path).collect()
}

/// The whole router with its middleware, ready to serve or to drive in tests.
pub fn app(state: Arc<AppState>) -> Router {
    let limits = &state.limits;
    let middleware = ServiceBuilder::new()
        .layer(SetRequestIdLayer::x_request_id(MakeRequestUuid))
        .layer(PropagateRequestIdLayer::x_request_id())
        .layer(
            TraceLayer::new_for_http()
                .make_span_with(|request: &Request| {
                    let id = request
                        .headers()
                        .get("x-request-id")
                        .and_then(|v| v.to_str().ok())
                        .unwrap_or("");
                    tracing::info_span!(
                        "request",
                        method = %request.method(),
                        path = request.uri().path(),
                        request_id = id,
                    )
                })
                // Every request at debug (5,000 lines a second at info would cost more than
                // the diagnosis); failures are logged at error by the default `on_failure`.
                .on_response(DefaultOnResponse::new().level(tracing::Level::DEBUG)),
        )
        .layer(middleware::from_fn_with_state(
            state.clone(),
            metrics::track,
        ))
        .layer(middleware::from_fn(error::finalize_problems))
        .layer(CatchPanicLayer::new())
        .layer(TimeoutLayer::with_status_code(
            StatusCode::SERVICE_UNAVAILABLE,
            limits.request_timeout,
        ))
        .layer(middleware::from_fn_with_state(
            state.clone(),
            admission::limit_in_flight,
        ))
        .layer(middleware::from_fn_with_state(
            state.clone(),
            body::time_limits,
        ));
    routes(&state)
        .into_iter()
        .fold(Router::new(), |router, (path, route)| {
            router.route(path, route)
        })
        .fallback(|| async { StatusCode::NOT_FOUND })
        .layer(DefaultBodyLimit::max(limits.body_limit_bytes))
        .layer(middleware)
        .with_state(state)
}

/// Serves until `shutdown` resolves, then drains: /ready answers 503 for the drain delay, the
/// listener closes, in-flight requests finish, and it returns; an error if the shutdown timeout
/// cut requests that were still running.
pub async fn run(
    listener: TcpListener,
    shutdown: impl Future<Output = ()> + Send + 'static,
    state: Arc<AppState>,
) -> std::io::Result<()> {
    let drain_delay = state.limits.drain_delay;
    let shutdown_timeout = state.limits.shutdown_timeout;
    let (drain_started, mut drain_rx) = tokio::sync::watch::channel(false);
    let drain_state = state.clone();
    let signal = async move {
        shutdown.await;
        drain_state.begin_drain();
        let _ = drain_started.send(true);
        tracing::info!(
            drain_delay_s = drain_delay.as_secs_f64(),
            "shutting down: /ready answers 503"
        );
        tokio::time::sleep(drain_delay).await;
        tracing::info!("closed the listener; finishing in-flight requests");
    };
    let poll = state
        .limits
        .store_poll
        .map(|period| tokio::spawn(store_sync::poll(state.clone(), period)));
    let server = connections::serve(
        listener,
        app(state.clone()),
        state.limits.connections,
        signal,
    );
    let deadline = async move {
        if drain_rx.wait_for(|started| *started).await.is_err() {
            std::future::pending::<()>().await;
        }
        tokio::time::sleep(drain_delay + shutdown_timeout).await;
    };
    let outcome = tokio::select! {
        () = server => {
            tracing::info!("all requests finished; stopped");
            Ok(())
        }
        () = deadline => {
            let in_flight = state.in_flight.current();
            tracing::warn!(in_flight, "shutdown timeout reached; abandoning in-flight requests");
            // An error, so the process exits non-zero: requests were cut, the operator should know.
            Err(std::io::Error::new(
                std::io::ErrorKind::TimedOut,
                format!(
                    "the shutdown timeout ({} s) cut {in_flight} requests in flight",
                    shutdown_timeout.as_secs_f64()
                ),
            ))
        }
    };
    if let Some(poll) = poll {
        poll.abort();
    }
    outcome
}
