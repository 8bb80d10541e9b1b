//! JSON request bodies: the content-type check and parsing, with precise errors.
//!
//! Handlers take the raw body, read it here with the size limit ([`read`]) and parse it here
//! instead of using axum's `Json` extractor, so the parse of a large body can run on a worker thread and
//! every failure gets our own problem type: 415 for a wrong content type, 400 for an empty body
//! or malformed JSON (NaN and Infinity are not JSON; nesting deeper than serde_json's limit of
//! 128 is refused), 422 for a document of the wrong shape (unknown fields are rejected).

use std::future::Future;
use std::pin::Pin;
use std::task::{Context, Poll};
use std::time::Duration;

use axum::body::{Body, Bytes, HttpBody};
use axum::extract::{Request, State};
use axum::http::{header, HeaderMap};
use axum::middleware::Next;
use axum::response::Response;
use serde::de::DeserializeOwned;
use tokio::time::{Instant, Sleep};

use super::config::Limits;
use super::{AppError, AppState};
use crate::learn::diagnosis::sample_arrays;

/// What a JSON route expects, in its 415.
const JSON_EXPECTED: &str = "a JSON body (content-type: application/json)";

/// 415 unless the content type is `application/json` or `application/<something>+json`.
pub fn require_json(headers: &HeaderMap) -> Result<(), AppError> {
    let Some(value) = headers.get(header::CONTENT_TYPE) else {
        return Err(AppError::UnsupportedMediaType {
            expected: JSON_EXPECTED,
            found: "no content type".into(),
        });
    };
    let text = value.to_str().unwrap_or("");
    let essence = text
        .split(';')
        .next()
        .unwrap_or("")
        .trim()
        .to_ascii_lowercase();
    let json = essence == "application/json"
        || (essence.starts_with("application/") && essence.ends_with("+json"));
    if json {
        Ok(())
    } else {
        Err(AppError::UnsupportedMediaType {
            expected: JSON_EXPECTED,
            found: format!("`{text}`"),
        })
    }
}

/// Checks the content type and parses the body.
pub fn parse_json<T: DeserializeOwned>(headers: &HeaderMap, bytes: &[u8]) -> Result<T, AppError> {
    require_json(headers)?;
    from_slice(bytes)
}

/// Parses a body whose content type was checked already.
pub fn from_slice<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, AppError> {
    if bytes.iter().all(u8::is_ascii_whitespace) {
        return Err(AppError::EmptyBody);
    }
    sample_arrays::from_slice(bytes).map_err(AppError::from_json)
}

/// The bytes a body will take: its announced length, `limit_bytes` when it announces none
/// (chunked), 0 when it announces more (it is refused at once by [`read`]).
pub fn expected_len(body: &Body, limit_bytes: usize) -> usize {
    let hint = body.size_hint();
    match hint.exact().map(usize::try_from) {
        Some(Ok(n)) if n <= limit_bytes => n,
        Some(_) => 0,
        None => limit_bytes,
    }
}

/// Reads a request body of at most `limit_bytes`; 413 beyond.
///
/// An oversized body is drained (read and dropped, up to [`DRAIN_BYTES`] or [`DRAIN_TIME`])
/// before the 413 goes out: a client still writing its body when the server closes the
/// connection sees a broken pipe instead of the answer, so the answer would be lost.
pub async fn read(mut body: Body, limit_bytes: usize) -> Result<Bytes, AppError> {
    let hint = usize::try_from(body.size_hint().lower()).unwrap_or(usize::MAX);
    if hint > limit_bytes {
        drain(body).await;
        return Err(AppError::BodyTooLarge { limit_bytes });
    }
    let mut buffer = Vec::with_capacity(hint);
    while let Some(frame) = std::future::poll_fn(|cx| Pin::new(&mut body).poll_frame(cx)).await {
        let frame = frame.map_err(unreadable)?;
        if let Ok(data) = frame.into_data() {
            if buffer.len() + data.len() > limit_bytes {
                drain(body).await;
                return Err(AppError::BodyTooLarge { limit_bytes });
            }
            buffer.extend_from_slice(&data);
        }
    }
    Ok(Bytes::from(buffer))
}

/// Largest body of a route that takes only parameters (`POST /simulate`): such a body is a few
/// hundred bytes, and allowing it `--body-limit-bytes` would let many slow clients fill memory
/// outside the `--body-buffer-bytes` budget of `/diagnose`.
pub const PARAMETERS_LIMIT_BYTES: usize = 64 * 1024;

/// Most bytes of an oversized body read and dropped before the 413 (see [`read`]).
pub const DRAIN_BYTES: usize = 256 * 1024 * 1024;

/// Longest time spent draining an oversized body.
pub const DRAIN_TIME: Duration = Duration::from_secs(5);

/// Reads and drops a body the server refuses before reading it, at most [`DRAIN_BYTES`] for
/// [`DRAIN_TIME`] (see [`read`]); nothing is kept.
pub async fn discard(body: Body) {
    drain(body).await;
}

async fn drain(mut body: Body) {
    let deadline = tokio::time::Instant::now() + DRAIN_TIME;
    let mut drained = 0usize;
    while drained < DRAIN_BYTES {
        let frame = std::future::poll_fn(|cx| Pin::new(&mut body).poll_frame(cx));
        match tokio::time::timeout_at(deadline, frame).await {
            Ok(Some(Ok(frame))) => drained += frame.data_ref().map_or(0, |d| d.len()),
            _ => break,
        }
    }
}

/// The error of a body read: a timeout of [`TimedBody`] is a 408, anything else a broken body.
fn unreadable(error: axum::Error) -> AppError {
    // axum wraps the error of a boxed body once more: look through the chain.
    let mut cause: Option<&(dyn std::error::Error + 'static)> = Some(&error);
    while let Some(e) = cause {
        if let Some(timed_out) = e.downcast_ref::<BodyTimedOut>() {
            return AppError::BodyTimeout(timed_out.to_string());
        }
        cause = e.source();
    }
    AppError::UnreadableBody(error)
}

/// Why a [`TimedBody`] gave up.
#[derive(Debug, thiserror::Error)]
pub enum BodyTimedOut {
    /// No bytes arrived for the idle timeout.
    #[error("sent nothing for {0:?} (--body-idle-timeout-s)")]
    Idle(Duration),
    /// The whole body took longer than the read timeout.
    #[error("was not complete after {0:?} (--body-read-timeout-s)")]
    Total(Duration),
}

/// A request body that fails when its bytes stop coming (idle timeout) or take too long in all
/// (read timeout), so a client trickling a body cannot hold a connection, a request slot and a
/// buffer for the whole request timeout. Both clocks start at the first read, not on arrival,
/// so time spent waiting for admission does not count.
pub struct TimedBody {
    inner: Body,
    idle: Duration,
    total: Duration,
    clocks: Option<(Clock, Clock)>,
}

/// One deadline of a [`TimedBody`] (idle or total).
type Clock = Pin<Box<Sleep>>;

impl TimedBody {
    /// `inner` with the idle and read timeouts of `limits`.
    pub fn new(inner: Body, limits: &Limits) -> Self {
        Self {
            inner,
            idle: limits.body_idle_timeout,
            total: limits.body_read_timeout,
            clocks: None,
        }
    }
}

impl HttpBody for TimedBody {
    type Data = Bytes;
    type Error = axum::Error;

    fn poll_frame(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<hyper::body::Frame<Bytes>, axum::Error>>> {
        let this = &mut *self;
        let (idle, total) = (this.idle, this.total);
        let (idle_clock, total_clock) = this.clocks.get_or_insert_with(|| {
            let now = Instant::now();
            (
                Box::pin(tokio::time::sleep_until(now + idle)),
                Box::pin(tokio::time::sleep_until(now + total)),
            )
        });
        if total_clock.as_mut().poll(cx).is_ready() {
            return Poll::Ready(Some(Err(axum::Error::new(BodyTimedOut::Total(total)))));
        }
        match Pin::new(&mut this.inner).poll_frame(cx) {
            Poll::Ready(frame) => {
                idle_clock.as_mut().reset(Instant::now() + idle);
                Poll::Ready(frame)
            }
            Poll::Pending if idle_clock.as_mut().poll(cx).is_ready() => {
                Poll::Ready(Some(Err(axum::Error::new(BodyTimedOut::Idle(idle)))))
            }
            Poll::Pending => Poll::Pending,
        }
    }

    fn is_end_stream(&self) -> bool {
        self.inner.is_end_stream()
    }

    fn size_hint(&self) -> hyper::body::SizeHint {
        self.inner.size_hint()
    }
}

/// Middleware: every request body becomes a [`TimedBody`].
pub async fn time_limits(
    State(state): State<std::sync::Arc<AppState>>,
    request: Request,
    next: Next,
) -> Response {
    let limits = &state.limits;
    next.run(request.map(|body| Body::new(TimedBody::new(body, limits))))
        .await
}
