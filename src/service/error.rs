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

use axum::extract::multipart::{MultipartError, MultipartRejection};
use tower_http::request_id::RequestId;

use super::admin::RetrainError;
use super::admission::WorkerError;
use super::datasets::DatasetError;
use super::job_lease::LeaseError;
use super::jobs::JobError;
use super::models::{BadModelName, UnknownModel};
use super::problem::{Problem, TYPE_PREFIX};
use super::registry::RegistryError;
use super::simulate::SimulateError;
use super::upload::UploadError;
use crate::learn::{DiagnoseError, ModelFileError};

/// Media type of every error body.
pub const PROBLEM_JSON: &str = "application/problem+json";

/// Everything a handler can fail with: the edge's own failures (content type, body, admission,
/// token) with typed fields, and each domain error as it came, so its text is written once, by
/// its own `Display`, and its status is chosen once, in [`AppError::kind`].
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
    InvalidJson(serde_json::Error),
    /// The body could not be read off the connection.
    #[error("the body is not valid JSON: the body could not be read: {0}")]
    UnreadableBody(axum::Error),
    /// A multipart/form-data body whose framing does not parse.
    #[error("the multipart body cannot be read: {}", .0.body_text())]
    MultipartRejected(MultipartRejection),
    /// A part of a multipart/form-data body that does not parse.
    #[error("the multipart body cannot be read: {}", .0.body_text())]
    InvalidMultipart(MultipartError),
    /// Well-formed JSON of the wrong shape: a missing or unknown field, a wrong type.
    #[error("the body does not have the expected shape: {0}")]
    InvalidShape(serde_json::Error),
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
    /// Every connection slot is taken; this connection was accepted for health probes only.
    #[error("the server holds its maximum of open connections; this one may ask only /health or /ready (retry after a moment)")]
    TooManyConnections,
    /// A request body stopped arriving (`--body-idle-timeout-s`) or took too long in all
    /// (`--body-read-timeout-s`).
    #[error("the request body {0}")]
    BodyTimeout(String),
    /// The server is shutting down.
    #[error("{0}")]
    NotReady(&'static str),
    /// An admin call without a bearer token, or with a wrong one.
    #[error("{0}")]
    Unauthorized(&'static str),
    /// Too many wrong admin tokens from this peer lately.
    #[error("too many wrong admin tokens from this address; retry after {retry_after_s} s")]
    TooManyAuthFailures {
        /// Seconds until the next try is counted.
        retry_after_s: u64,
    },
    /// The admin API is off because no token is configured.
    #[error("the admin API is off: start the server with GEARBOX_ADMIN_TOKEN set to enable it")]
    AdminDisabled,
    /// A `?model=` parameter that cannot be a model name.
    #[error(transparent)]
    BadModelName(#[from] BadModelName),
    /// A model name that no model is served under.
    #[error(transparent)]
    UnknownModel(#[from] UnknownModel),
    /// A record the model cannot take.
    #[error(transparent)]
    Diagnose(#[from] DiagnoseError),
    /// A simulation request the simulator cannot take.
    #[error(transparent)]
    Simulate(#[from] SimulateError),
    /// A retrain body that cannot become a job.
    #[error(transparent)]
    Retrain(#[from] RetrainError),
    /// A job that cannot be started, found or cancelled.
    #[error(transparent)]
    Job(#[from] JobError),
    /// A registry operation (list, activate) that failed.
    #[error(transparent)]
    Registry(#[from] RegistryError),
    /// An upload or dataset operation that failed.
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    /// An upload body that is not what the route takes.
    #[error(transparent)]
    Upload(#[from] UploadError),
    /// A worker pool or file task that did not hand back its result.
    #[error(transparent)]
    Worker(#[from] WorkerError),
}

/// The kinds of problem this service names: each has one status and one `type` URI slug
/// (documented in docs/api.md and openapi.yaml).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// 415 `unsupported-media-type`.
    UnsupportedMediaType,
    /// 408 `body-timeout`.
    BodyTimeout,
    /// 400 `empty-body`.
    EmptyBody,
    /// 400 `invalid-json`.
    InvalidJson,
    /// 400 `invalid-multipart`.
    InvalidMultipart,
    /// 422 `invalid-shape`.
    InvalidShape,
    /// 422 `unprocessable-input`.
    Unprocessable,
    /// 413 `body-too-large`.
    BodyTooLarge,
    /// 429 `overloaded`.
    Overloaded,
    /// 503 `at-capacity`.
    AtCapacity,
    /// 503 `not-ready`.
    NotReady,
    /// 401 `unauthorized`.
    Unauthorized,
    /// 429 `too-many-auth-failures`.
    TooManyAuthFailures,
    /// 404 `admin-disabled`.
    AdminDisabled,
    /// 404 `not-found`.
    NotFound,
    /// 404 `unknown-model`.
    UnknownModel,
    /// 400 `invalid-parameter`.
    InvalidParameter,
    /// 422 `invalid-recording`.
    InvalidRecording,
    /// 422 `implausible-record`: values no sensor reports, spikes that dominate a record, a
    /// dead channel, a held stretch or clipping.
    ImplausibleRecord,
    /// 422 `no-mesh-line`: the shaft speed cannot be read from the record's mesh lines.
    NoMeshLine,
    /// 422 `speed-drift`: the shaft speed changes within the record.
    SpeedDrift,
    /// 422 `outside-training`: most of the record's windows lie outside the training range at
    /// a given speed outside the trained speeds, or far outside it at any given speed or with
    /// none needed.
    OutsideTraining,
    /// 422 `too-noisy`: a noisy record that reads as healthy or as the shallowest crack, which
    /// the model cannot tell apart at its noise.
    TooNoisy,
    /// 409 `conflict`.
    Conflict,
    /// 507 `insufficient-storage`: the disk or the quota is full.
    InsufficientStorage,
    /// 503 `storage-unavailable`: the disk refused otherwise (read-only, permission, I/O).
    StorageUnavailable,
    /// 500 `internal`: logged in full, sent as a generic message.
    Internal,
}

impl Kind {
    fn status(self) -> StatusCode {
        match self {
            Kind::UnsupportedMediaType => StatusCode::UNSUPPORTED_MEDIA_TYPE,
            Kind::EmptyBody
            | Kind::InvalidJson
            | Kind::InvalidMultipart
            | Kind::InvalidParameter => StatusCode::BAD_REQUEST,
            Kind::InvalidShape
            | Kind::Unprocessable
            | Kind::InvalidRecording
            | Kind::ImplausibleRecord
            | Kind::NoMeshLine
            | Kind::SpeedDrift
            | Kind::OutsideTraining
            | Kind::TooNoisy => StatusCode::UNPROCESSABLE_ENTITY,
            Kind::BodyTooLarge => StatusCode::PAYLOAD_TOO_LARGE,
            Kind::BodyTimeout => StatusCode::REQUEST_TIMEOUT,
            Kind::Overloaded | Kind::TooManyAuthFailures => StatusCode::TOO_MANY_REQUESTS,
            Kind::NotReady | Kind::AtCapacity => StatusCode::SERVICE_UNAVAILABLE,
            Kind::Unauthorized => StatusCode::UNAUTHORIZED,
            Kind::AdminDisabled | Kind::NotFound | Kind::UnknownModel => StatusCode::NOT_FOUND,
            Kind::Conflict => StatusCode::CONFLICT,
            Kind::InsufficientStorage => StatusCode::INSUFFICIENT_STORAGE,
            Kind::StorageUnavailable => StatusCode::SERVICE_UNAVAILABLE,
            Kind::Internal => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }

    fn slug(self) -> &'static str {
        match self {
            Kind::UnsupportedMediaType => "unsupported-media-type",
            Kind::EmptyBody => "empty-body",
            Kind::InvalidJson => "invalid-json",
            Kind::InvalidMultipart => "invalid-multipart",
            Kind::InvalidShape => "invalid-shape",
            Kind::Unprocessable => "unprocessable-input",
            Kind::BodyTooLarge => "body-too-large",
            Kind::BodyTimeout => "body-timeout",
            Kind::Overloaded => "overloaded",
            Kind::AtCapacity => "at-capacity",
            Kind::NotReady => "not-ready",
            Kind::Unauthorized => "unauthorized",
            Kind::TooManyAuthFailures => "too-many-auth-failures",
            Kind::AdminDisabled => "admin-disabled",
            Kind::NotFound => "not-found",
            Kind::UnknownModel => "unknown-model",
            Kind::InvalidParameter => "invalid-parameter",
            Kind::InvalidRecording => "invalid-recording",
            Kind::ImplausibleRecord => "implausible-record",
            Kind::NoMeshLine => "no-mesh-line",
            Kind::SpeedDrift => "speed-drift",
            Kind::OutsideTraining => "outside-training",
            Kind::TooNoisy => "too-noisy",
            Kind::Conflict => "conflict",
            Kind::InsufficientStorage => "insufficient-storage",
            Kind::StorageUnavailable => "storage-unavailable",
            Kind::Internal => "internal",
        }
    }
}

impl AppError {
    /// Sorts a serde_json error: malformed JSON is a 400, a well-formed document of the wrong
    /// shape a 422 (the split axum's own `Json` extractor makes).
    pub fn from_json(error: serde_json::Error) -> Self {
        use serde_json::error::Category;
        match error.classify() {
            Category::Data => AppError::InvalidShape(error),
            Category::Syntax | Category::Eof | Category::Io => AppError::InvalidJson(error),
        }
    }

    /// The kind of problem: the one place a domain error is given a status.
    pub fn kind(&self) -> Kind {
        match self {
            AppError::UnsupportedMediaType { .. } => Kind::UnsupportedMediaType,
            AppError::EmptyBody => Kind::EmptyBody,
            AppError::InvalidJson(_) | AppError::UnreadableBody(_) => Kind::InvalidJson,
            AppError::MultipartRejected(_) | AppError::InvalidMultipart(_) => {
                Kind::InvalidMultipart
            }
            AppError::InvalidShape(_) => Kind::InvalidShape,
            AppError::BodyTooLarge { .. } => Kind::BodyTooLarge,
            AppError::Overloaded { .. } => Kind::Overloaded,
            AppError::AtCapacity { .. } | AppError::TooManyConnections => Kind::AtCapacity,
            AppError::BodyTimeout(_) => Kind::BodyTimeout,
            AppError::NotReady(_) => Kind::NotReady,
            AppError::Unauthorized(_) => Kind::Unauthorized,
            AppError::TooManyAuthFailures { .. } => Kind::TooManyAuthFailures,
            AppError::AdminDisabled => Kind::AdminDisabled,
            AppError::BadModelName(_) => Kind::InvalidParameter,
            AppError::UnknownModel(_) => Kind::UnknownModel,
            AppError::Diagnose(e) => diagnose_kind(e),
            AppError::Simulate(_) => Kind::Unprocessable,
            AppError::Retrain(e) => retrain_kind(e),
            AppError::Job(e) => job_kind(e),
            AppError::Registry(e) => registry_kind(e),
            AppError::Dataset(e) => dataset_kind(e),
            AppError::Upload(e) => upload_kind(e),
            AppError::Worker(_) => Kind::Internal,
        }
    }
}

/// Values no sensor reports are `implausible-record`, a record without a readable (or a
/// credible read) speed `no-mesh-line`, one unlike the training at a given speed outside the
/// trained speeds, or far from it at any given speed, or from a chain the model never met (mesh
/// harmonics folded by a converter without an anti-alias filter), `outside-training`, a noisy
/// one whose verdict the noise decides `too-noisy`; every other refusal of a record is
/// `unprocessable-input`.
fn diagnose_kind(e: &DiagnoseError) -> Kind {
    match e {
        DiagnoseError::ImplausibleValue { .. }
        | DiagnoseError::ImplausibleRecord { .. }
        | DiagnoseError::DeadChannel { .. }
        | DiagnoseError::HeldValue { .. }
        | DiagnoseError::Clipped { .. }
        | DiagnoseError::NonFiniteFeatures { .. } => Kind::ImplausibleRecord,
        DiagnoseError::NoMeshLine { .. } | DiagnoseError::SpeedNotCredible { .. } => {
            Kind::NoMeshLine
        }
        DiagnoseError::SpeedDrift { .. } | DiagnoseError::SpeedNotTracked { .. } => {
            Kind::SpeedDrift
        }
        DiagnoseError::OutsideTraining { .. }
        | DiagnoseError::BeyondTrainedSpeeds { .. }
        | DiagnoseError::UnlikeTraining { .. }
        | DiagnoseError::Aliased { .. } => Kind::OutsideTraining,
        DiagnoseError::TooNoisy { .. } => Kind::TooNoisy,
        DiagnoseError::InRecord { source, .. } => diagnose_kind(source),
        _ => Kind::Unprocessable,
    }
}

fn retrain_kind(e: &RetrainError) -> Kind {
    match e {
        RetrainError::RecordingsNotObject
        | RetrainError::NotAString { .. }
        | RetrainError::Config(_) => Kind::InvalidShape,
        RetrainError::ManifestInRequest
        | RetrainError::RecordingsWithoutDataset
        | RetrainError::BadModelName(_) => Kind::Unprocessable,
        // Only an id the store does not know is the client's; a disk failure is ours.
        RetrainError::Dataset(inner) => match dataset_kind(inner) {
            k @ (Kind::InsufficientStorage | Kind::StorageUnavailable) => k,
            _ => Kind::Unprocessable,
        },
    }
}

fn job_kind(e: &JobError) -> Kind {
    match e {
        JobError::InvalidConfig(_) => Kind::Unprocessable,
        JobError::ShuttingDown => Kind::NotReady,
        JobError::Busy { .. } | JobError::Finished { .. } => Kind::Conflict,
        JobError::Unknown(_) => Kind::NotFound,
        JobError::Thread(_) => Kind::Internal,
        JobError::Lease(LeaseError::Io { source, .. }) => storage_kind(source.kind()),
        JobError::Lease(_) => Kind::Conflict,
    }
}

fn registry_kind(e: &RegistryError) -> Kind {
    match e {
        RegistryError::BadVersion(_) | RegistryError::UnknownVersion { .. } => Kind::NotFound,
        // A file that could not be read is the disk's fault, not the file's.
        RegistryError::Corrupt {
            source: ModelFileError::Io { kind, .. },
            ..
        }
        | RegistryError::Write {
            source: ModelFileError::Io { kind, .. },
            ..
        } => storage_kind(*kind),
        RegistryError::Corrupt { .. }
        | RegistryError::VersionMismatch { .. }
        | RegistryError::CorruptBundled { .. } => Kind::Conflict,
        RegistryError::Write { .. } => Kind::Internal,
        RegistryError::Io { source, .. } => storage_kind(source.kind()),
    }
}

/// The client's input is a 422, an unknown id a 404, the disk a 507 or 503.
fn dataset_kind(e: &DatasetError) -> Kind {
    match e {
        DatasetError::Recording(_) => Kind::InvalidRecording,
        DatasetError::BadFileName(_)
        | DatasetError::DuplicateFile(_)
        | DatasetError::NoManifest
        | DatasetError::NotUploaded { .. }
        | DatasetError::NotListed(_) => Kind::Unprocessable,
        DatasetError::Unknown(_) => Kind::NotFound,
        DatasetError::Io { source, .. } => storage_kind(source.kind()),
    }
}

/// A file system error as a status: a full disk or quota is 507 (the operator must free
/// space), anything else the disk refuses (read-only, permission denied, an I/O error) is 503.
/// Neither is a bug, so the detail is the OS error, not the generic internal message.
pub fn storage_kind(kind: std::io::ErrorKind) -> Kind {
    use std::io::ErrorKind;
    match kind {
        ErrorKind::StorageFull | ErrorKind::QuotaExceeded | ErrorKind::FileTooLarge => {
            Kind::InsufficientStorage
        }
        _ => Kind::StorageUnavailable,
    }
}

fn upload_kind(e: &UploadError) -> Kind {
    match e {
        UploadError::TwoManifests | UploadError::ManifestTooLarge | UploadError::NoFileName(_) => {
            Kind::Unprocessable
        }
        UploadError::ManifestNotUtf8 => Kind::InvalidRecording,
        UploadError::ManifestShape => Kind::InvalidShape,
        UploadError::DatasetInUse { .. } => Kind::Conflict,
    }
}

/// What a client is told about an internal error: where to look, not what happened.
const INTERNAL_DETAIL: &str =
    "the server failed to handle this request; the log has the details (search for the request id)";

impl IntoResponse for AppError {
    fn into_response(self) -> Response {
        let kind = self.kind();
        let status = kind.status();
        let detail = if kind == Kind::Internal {
            tracing::error!(error = %self, "internal error");
            INTERNAL_DETAIL.to_string()
        } else {
            self.to_string()
        };
        let problem = Problem {
            type_uri: format!("{TYPE_PREFIX}{}", kind.slug()),
            title: status.canonical_reason().unwrap_or("Error").to_string(),
            status: status.as_u16(),
            detail,
            instance: None,
            request_id: None,
        };
        let mut response = status.into_response();
        if let AppError::TooManyAuthFailures { retry_after_s } = &self {
            response
                .headers_mut()
                .insert(header::RETRY_AFTER, HeaderValue::from(*retry_after_s));
        }
        match kind {
            Kind::Overloaded | Kind::AtCapacity | Kind::NotReady => {
                response
                    .headers_mut()
                    .insert(header::RETRY_AFTER, HeaderValue::from_static("1"));
            }
            Kind::Unauthorized => {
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

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::{Error, ErrorKind};

    fn status_of(e: AppError) -> (StatusCode, String) {
        let kind = e.kind();
        (kind.status(), format!("{}: {e}", kind.slug()))
    }

    #[test]
    fn a_full_disk_is_507_and_other_disk_refusals_are_503_with_the_os_error() {
        for (kind, status) in [
            (ErrorKind::StorageFull, StatusCode::INSUFFICIENT_STORAGE),
            (ErrorKind::QuotaExceeded, StatusCode::INSUFFICIENT_STORAGE),
            (
                ErrorKind::ReadOnlyFilesystem,
                StatusCode::SERVICE_UNAVAILABLE,
            ),
            (ErrorKind::PermissionDenied, StatusCode::SERVICE_UNAVAILABLE),
            (ErrorKind::Other, StatusCode::SERVICE_UNAVAILABLE),
        ] {
            let registry = AppError::Registry(RegistryError::Io {
                action: "cannot write",
                path: "models/active".into(),
                source: Error::new(kind, "the disk says no"),
            });
            let (got, detail) = status_of(registry);
            assert_eq!(got, status, "{kind:?}: {detail}");
            assert!(detail.contains("the disk says no"), "{detail}");
            let dataset = AppError::Dataset(DatasetError::Io {
                action: "cannot create",
                path: "models/datasets/x".into(),
                source: Error::new(kind, "the disk says no"),
            });
            assert_eq!(status_of(dataset).0, status, "{kind:?}");
        }
        // A model file that could not be written says so, and is the disk's status.
        let write = AppError::Registry(RegistryError::Write {
            path: "models/versions/v2.model".into(),
            source: ModelFileError::Io {
                path: "models/versions/v2.model".into(),
                message: "No space left on device (os error 28)".into(),
                kind: ErrorKind::StorageFull,
            },
        });
        let (got, detail) = status_of(write);
        assert_eq!(got, StatusCode::INSUFFICIENT_STORAGE);
        assert!(
            detail.starts_with("insufficient-storage: cannot write model file"),
            "{detail}"
        );
        assert!(!detail.contains("cannot be loaded"), "{detail}");
    }
}
