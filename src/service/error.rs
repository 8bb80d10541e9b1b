//! Errors of the HTTP layer and their one mapping to status codes: RFC 9457 problem details.
//!
//! Handlers return [`AppError`]; its `IntoResponse` is the only place an error becomes a status
//! code. Responses that axum or tower make on their own (404 fallback, 405, 413, the timeout's
//! 503, a caught panic) carry no [`Problem`], so [`finalize_problems`] writes one for them: every
//! 4xx and 5xx leaves the server as `application/problem+json` with the request id in it.

use axum::body::Body;
use axum::extract::Request;
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use serde::Serialize;

use tower_http::request_id::RequestId;

/// Media type of every error body.
pub const PROBLEM_JSON: &str = "application/problem+json";

/// Prefix of the `type` URI of the problems this service defines (documented in docs/api.md).
const TYPE_PREFIX: &str = "urn:gearbox-diag:problem:";

/// Everything a handler can fail with.
#[derive(Debug, thiserror::Error)]
pub enum AppError {
    /// The body's content type is not one the route takes.
    #[error("expected {expected}, got {found}")]
    UnsupportedMediaType {
        /// What the route takes.
        expected: &'static str,
        /// The content type sent, or "no content type".
        found: String,
    },
    /// The body is empty where a JSON document is needed.
    #[error("the request body is empty; expected a JSON document")]
    EmptyBody,
    /// The body is not well-formed JSON (this includes NaN and Infinity, which JSON cannot spell).
    #[error("the body is not valid JSON: {0}")]
    InvalidJson(String),
    /// A multipart/form-data body that does not parse.
    #[error("the multipart body cannot be read: {0}")]
    InvalidMultipart(String),
    /// Well-formed JSON of the wrong shape: a missing or unknown field, a wrong type.
    #[error("the body does not have the expected shape: {0}")]
    InvalidShape(String),
    /// Well-formed input the model or simulator cannot take (the message says what it needs).
    #[error("{0}")]
    Unprocessable(String),
    /// The body is larger than the configured limit.
    #[error("the request body exceeds the limit of {limit_bytes} bytes")]
    BodyTooLarge {
        /// The configured limit.
        limit_bytes: usize,
    },
    /// Too much work is queued already; the client should retry later.
    #[error("the server is at capacity ({what}); retry after a moment")]
    Overloaded {
        /// Which queue is full.
        what: &'static str,
    },
    /// The cap on requests in flight over all routes is reached.
    #[error("the server is serving its maximum of {limit} requests at once; retry after a moment")]
    AtCapacity {
        /// The cap (--max-in-flight).
        limit: usize,
    },
    /// No model is loaded yet, or the server is shutting down.
    #[error("{0}")]
    NotReady(&'static str),
    /// An admin call without a bearer token, or with a wrong one.
    #[error("{0}")]
    Unauthorized(&'static str),
    /// The admin API is off because no token is configured.
    #[error("the admin API is off: start the server with GEARBOX_ADMIN_TOKEN set to enable it")]
    AdminDisabled,
    /// A job id, model version or dataset that does not exist.
    #[error("{0}")]
    NotFound(String),
    /// A model name that no model is served under (the message lists those that are).
    #[error("{0}")]
    UnknownModel(String),
    /// A query parameter with a value it cannot take (e.g. a malformed model name).
    #[error("{0}")]
    InvalidParameter(String),
    /// An uploaded recording or manifest that does not parse (the message names file and line).
    #[error("{0}")]
    InvalidRecording(String),
    /// The request conflicts with the current state (a job running, a job already finished).
    #[error("{0}")]
    Conflict(String),
    /// A bug or an I/O failure on our side; logged in full, sent as a generic message.
    #[error("internal error: {0}")]
    Internal(String),
}

impl AppError {
    /// Sorts a serde_json error: malformed JSON is a 400, a well-formed document of the wrong
    /// shape a 422 (the split axum's own `Json` extractor makes).
    pub fn from_json(error: &serde_json::Error) -> Self {
        use serde_json::error::Category;
        match error.classify() {
            Category::Data => AppError::InvalidShape(error.to_string()),
            Category::Syntax | Category::Eof | Category::Io => {
                AppError::InvalidJson(error.to_string())
            }
        }
    }

    fn status(&self) -> StatusCode {
        match self {
            AppError::UnsupportedMediaType { .. } => StatusCode::UNSUPPORTED_MEDIA_TYPE,
            AppError::EmptyBody
            | AppError::InvalidJson(_)
            | AppError::InvalidMultipart(_)
            | AppError::InvalidParameter(_) => StatusCode::BAD_REQUEST,
            AppError::InvalidShape(_)
            | AppError::Unprocessable(_)
            | AppError::InvalidRecording(_) => StatusCode::UNPROCESSABLE_ENTITY,
            AppError::BodyTooLarge { .. } => StatusCode::PAYLOAD_TOO_LARGE,
            AppError::Overloaded { .. } => StatusCode::TOO_MANY_REQUESTS,
            AppError::NotReady(_) | AppError::AtCapacity { .. } => StatusCode::SERVICE_UNAVAILABLE,
            AppError::Unauthorized(_) => StatusCode::UNAUTHORIZED,
            AppError::AdminDisabled | AppError::NotFound(_) | AppError::UnknownModel(_) => {
                StatusCode::NOT_FOUND
            }
            AppError::Conflict(_) => StatusCode::CONFLICT,
            AppError::Internal(_) => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }

    fn slug(&self) -> &'static str {
        match self {
            AppError::UnsupportedMediaType { .. } => "unsupported-media-type",
            AppError::EmptyBody => "empty-body",
            AppError::InvalidJson(_) => "invalid-json",
            AppError::InvalidMultipart(_) => "invalid-multipart",
            AppError::InvalidShape(_) => "invalid-shape",
            AppError::Unprocessable(_) => "unprocessable-input",
            AppError::BodyTooLarge { .. } => "body-too-large",
            AppError::Overloaded { .. } => "overloaded",
            AppError::AtCapacity { .. } => "at-capacity",
            AppError::NotReady(_) => "not-ready",
            AppError::Unauthorized(_) => "unauthorized",
            AppError::AdminDisabled => "admin-disabled",
            AppError::NotFound(_) => "not-found",
            AppError::UnknownModel(_) => "unknown-model",
            AppError::InvalidParameter(_) => "invalid-parameter",
            AppError::InvalidRecording(_) => "invalid-recording",
            AppError::Conflict(_) => "conflict",
            AppError::Internal(_) => "internal",
        }
    }
}

impl IntoResponse for AppError {
    fn into_response(self) -> Response {
        let status = self.status();
        let detail = match &self {
            AppError::Internal(message) => {
                tracing::error!(error = %message, "internal error");
                "the server failed to handle this request; the log has the details (search for the request id)".to_string()
            }
            other => other.to_string(),
        };
        let problem = Problem {
            type_uri: format!("{TYPE_PREFIX}{}", self.slug()),
            title: status.canonical_reason().unwrap_or("Error").to_string(),
            status: status.as_u16(),
            detail,
            instance: None,
            request_id: None,
        };
        let mut response = status.into_response();
        match self {
            AppError::Overloaded { .. } | AppError::AtCapacity { .. } | AppError::NotReady(_) => {
                response
                    .headers_mut()
                    .insert(header::RETRY_AFTER, HeaderValue::from_static("1"));
            }
            AppError::Unauthorized(_) => {
                response.headers_mut().insert(
                    header::WWW_AUTHENTICATE,
                    HeaderValue::from_static("Bearer realm=\"gearbox-diag admin\""),
                );
            }
            _ => {}
        }
        // The body is written by `finalize_problems`, which knows the request id and path.
        response.extensions_mut().insert(problem);
        response
    }
}

/// An RFC 9457 problem details object.
#[derive(Debug, Clone, Serialize)]
pub struct Problem {
    /// URI naming the kind of problem (`about:blank` for plain HTTP errors).
    #[serde(rename = "type")]
    pub type_uri: String,
    /// The HTTP reason phrase of the status.
    pub title: String,
    /// The HTTP status code.
    pub status: u16,
    /// What went wrong with this request, and what would be accepted.
    pub detail: String,
    /// The request path this occurrence belongs to.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub instance: Option<String>,
    /// The request id (also in the `x-request-id` response header), to find the log lines.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub request_id: Option<String>,
}

/// Middleware: gives every 4xx/5xx response a problem+json body with the path and request id.
///
/// Responses from [`AppError`] carry their [`Problem`] as an extension; anything else (axum's
/// 404, 405 and body-limit 413, the timeout, a caught panic) gets a generic one built from the
/// status. A short plain-text 4xx body from axum is kept as the detail, because it is precise
/// ("Failed to deserialize query string: ..."); 5xx bodies are never forwarded.
pub async fn finalize_problems(request: Request, next: Next) -> Response {
    let path = request.uri().path().to_string();
    let method = request.method().clone();
    let request_id = request
        .extensions()
        .get::<RequestId>()
        .and_then(|id| id.header_value().to_str().ok())
        .map(str::to_string);
    let response = next.run(request).await;
    let status = response.status();
    if !(status.is_client_error() || status.is_server_error()) {
        return response;
    }
    let (mut parts, body) = response.into_parts();
    let mut problem = match parts.extensions.remove::<Problem>() {
        Some(problem) => problem,
        None => {
            let text = if status.is_client_error() && is_plain_text(&parts.headers) {
                axum::body::to_bytes(body, 4096)
                    .await
                    .ok()
                    .and_then(|b| String::from_utf8(b.to_vec()).ok())
                    .filter(|t| !t.trim().is_empty())
            } else {
                None
            };
            generic_problem(status, &method, &path, &parts.headers, text)
        }
    };
    problem.instance = Some(path);
    problem.request_id = request_id;
    let body = serde_json::to_vec(&problem).unwrap_or_default();
    parts
        .headers
        .insert(header::CONTENT_TYPE, HeaderValue::from_static(PROBLEM_JSON));
    parts.headers.remove(header::CONTENT_LENGTH);
    Response::from_parts(parts, Body::from(body))
}

fn is_plain_text(headers: &HeaderMap) -> bool {
    headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.starts_with("text/plain"))
}

fn generic_problem(
    status: StatusCode,
    method: &axum::http::Method,
    path: &str,
    headers: &HeaderMap,
    text: Option<String>,
) -> Problem {
    let detail = match status {
        StatusCode::NOT_FOUND => format!("no route for {method} {path}; see openapi.yaml"),
        StatusCode::METHOD_NOT_ALLOWED => {
            // axum adds `Allow` outside the route's middleware, so it is usually not here yet.
            match headers.get(header::ALLOW).and_then(|v| v.to_str().ok()) {
                Some(allowed) => format!("{method} is not allowed on {path}; allowed: {allowed}"),
                None => format!(
                    "{method} is not allowed on {path}; the Allow header lists the methods it serves"
                ),
            }
        }
        StatusCode::PAYLOAD_TOO_LARGE => {
            "the request body exceeds the configured limit (--body-limit-bytes)".to_string()
        }
        StatusCode::SERVICE_UNAVAILABLE => {
            "the request did not finish within the request timeout (--request-timeout-s)"
                .to_string()
        }
        s if s.is_server_error() => {
            tracing::error!(
                status = s.as_u16(),
                "internal error without details (panic?)"
            );
            "the server failed to handle this request; the log has the details".to_string()
        }
        s => text.unwrap_or_else(|| s.canonical_reason().unwrap_or("error").to_string()),
    };
    Problem {
        type_uri: "about:blank".to_string(),
        title: status.canonical_reason().unwrap_or("Error").to_string(),
        status: status.as_u16(),
        detail,
        instance: None,
        request_id: None,
    }
}
