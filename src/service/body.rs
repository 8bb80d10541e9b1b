//! JSON request bodies: the content-type check and parsing, with precise errors.
//!
//! Handlers take the raw body, read it here with the size limit ([`read`]) and parse it here
//! instead of using axum's `Json` extractor, so the parse of a large body can run on a worker thread and
//! every failure gets our own problem type: 415 for a wrong content type, 400 for an empty body
//! or malformed JSON (NaN and Infinity are not JSON; nesting deeper than serde_json's limit of
//! 128 is refused), 422 for a document of the wrong shape (unknown fields are rejected).

use std::pin::Pin;
use std::time::Duration;

use axum::body::{Body, Bytes, HttpBody};
use axum::http::{header, HeaderMap};
use serde::de::DeserializeOwned;

use super::AppError;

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
    serde_json::from_slice(bytes).map_err(AppError::from_json)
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
        let frame = frame.map_err(AppError::UnreadableBody)?;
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

/// Most bytes of an oversized body read and dropped before the 413 (see [`read`]).
pub const DRAIN_BYTES: usize = 256 * 1024 * 1024;

/// Longest time spent draining an oversized body.
pub const DRAIN_TIME: Duration = Duration::from_secs(5);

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
