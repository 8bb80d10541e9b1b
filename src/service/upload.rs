//! `POST|GET /admin/datasets`, `GET|DELETE /admin/datasets/{id}`: labelled recordings uploaded
//! for retraining, stored by [`super::datasets`].
//!
//! Two body shapes, by content type:
//! - `multipart/form-data`: one part named `manifest` (TOML or JSON, the shape of
//!   [`crate::recordings::Manifest`]) and one part per CSV file, matched to the manifest's
//!   entries by the part's file name. Parts are streamed to the staging folder chunk by chunk, so
//!   an upload is never held in memory; the limit is `--upload-limit-bytes`.
//! - `application/json`: `{"manifest": <manifest object or TOML text>, "files": {"name.csv":
//!   "<csv text>"}}`, for small uploads from scripts; held in memory (the body, then its
//!   strings), hence its own, smaller limit `--upload-json-limit-bytes`.
//!
//! Over a limit is a 413 (at once when the `Content-Length` says so, else when the limit is
//! crossed); a CSV that does not parse is a 422 naming the file and line; either way nothing is
//! left on disk.

use std::collections::BTreeMap;
use std::sync::Arc;

use axum::extract::{DefaultBodyLimit, FromRequest, Multipart, Path, Request, State};
use axum::http::{header, HeaderMap, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, MethodRouter};
use axum::Json;
use serde::Deserialize;
use serde_json::{json, Value};
use tokio::io::AsyncWriteExt;

use super::admission::blocking;
use super::datasets::{DatasetError, DatasetSummary, Staging};
use super::{body, AppError, AppState};

/// Largest manifest part (a manifest lists files; a megabyte is thousands of entries).
const MAX_MANIFEST_BYTES: usize = 1024 * 1024;

/// The routes of this module (the caller puts them behind the admin token).
pub fn routes(state: &Arc<AppState>) -> Vec<(&'static str, MethodRouter<Arc<AppState>>)> {
    // Multipart reads its limit from this layer; the other routes keep the general body limit.
    let limit = DefaultBodyLimit::max(state.limits.upload_limit_bytes);
    vec![
        (
            "/admin/datasets",
            get(list_datasets).post(upload).layer(limit),
        ),
        (
            "/admin/datasets/{id}",
            get(get_dataset).delete(delete_dataset),
        ),
    ]
}

/// An upload body that is not what the route takes (the storage's own checks are
/// [`DatasetError`]s).
#[derive(Debug, thiserror::Error)]
pub enum UploadError {
    /// Two `manifest` parts.
    #[error("two parts are named `manifest`; send one")]
    TwoManifests,
    /// A manifest part over `MAX_MANIFEST_BYTES`.
    #[error("the manifest part exceeds {MAX_MANIFEST_BYTES} bytes")]
    ManifestTooLarge,
    /// A manifest part that is not text.
    #[error("manifest: not UTF-8 text")]
    ManifestNotUtf8,
    /// A part other than `manifest` without a file name.
    #[error(
        "part `{0}` has no file name; every part but `manifest` is a CSV file \
         (Content-Disposition: form-data; name=\"file\"; filename=\"h30hz0.csv\")"
    )]
    NoFileName(String),
    /// A JSON upload whose `manifest` is neither an object nor text.
    #[error("the body does not have the expected shape: `manifest` is a manifest object or its TOML text")]
    ManifestShape,
    /// A dataset a running job trains on cannot be deleted.
    #[error(
        "retrain job {job} is training on dataset {id}; wait for it or cancel it with \
         DELETE /admin/jobs/{job}"
    )]
    DatasetInUse {
        /// The job.
        job: String,
        /// The dataset.
        id: String,
    },
}

fn media_type(headers: &HeaderMap) -> String {
    headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.split(';').next())
        .unwrap_or("")
        .trim()
        .to_ascii_lowercase()
}

fn declared_length(headers: &HeaderMap) -> Option<usize> {
    headers
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.parse().ok())
}

async fn upload(
    State(state): State<Arc<AppState>>,
    request: Request,
) -> Result<Response, AppError> {
    let summary = match media_type(request.headers()).as_str() {
        "multipart/form-data" => upload_multipart(&state, request).await?,
        _ if body::require_json(request.headers()).is_ok() => upload_json(&state, request).await?,
        _ => {
            let found = request
                .headers()
                .get(header::CONTENT_TYPE)
                .and_then(|v| v.to_str().ok())
                .map_or("no content type".to_string(), |v| format!("`{v}`"));
            return Err(AppError::UnsupportedMediaType {
                expected: "multipart/form-data (a `manifest` part and one part per CSV file) or \
                           application/json",
                found,
            });
        }
    };
    let location = format!("/admin/datasets/{}", summary.id);
    Ok((
        StatusCode::CREATED,
        [(header::LOCATION, location)],
        Json(summary),
    )
        .into_response())
}

fn multipart_error(
    limit_bytes: usize,
) -> impl Fn(axum::extract::multipart::MultipartError) -> AppError {
    move |e| {
        if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
            AppError::BodyTooLarge { limit_bytes }
        } else {
            AppError::InvalidMultipart(e)
        }
    }
}

async fn upload_multipart(
    state: &Arc<AppState>,
    request: Request,
) -> Result<DatasetSummary, AppError> {
    let limit = state.limits.upload_limit_bytes;
    if declared_length(request.headers()).is_some_and(|n| n > limit) {
        // Read (and drop) the body before answering, as `body::read` explains.
        let _ = body::read(request.into_body(), limit).await;
        return Err(AppError::BodyTooLarge { limit_bytes: limit });
    }
    let too_large = multipart_error(limit);
    let mut multipart = Multipart::from_request(request, state)
        .await
        .map_err(AppError::MultipartRejected)?;
    let store = state.datasets.clone();
    let mut staging: Staging = blocking(move || Ok(store.stage()?)).await?;
    let mut manifest: Option<String> = None;
    while let Some(mut field) = multipart.next_field().await.map_err(&too_large)? {
        let part = field.name().unwrap_or("").to_string();
        if part == "manifest" {
            if manifest.is_some() {
                return Err(UploadError::TwoManifests.into());
            }
            let mut text = Vec::new();
            while let Some(chunk) = field.chunk().await.map_err(&too_large)? {
                if text.len() + chunk.len() > MAX_MANIFEST_BYTES {
                    return Err(UploadError::ManifestTooLarge.into());
                }
                text.extend_from_slice(&chunk);
            }
            manifest = Some(String::from_utf8(text).map_err(|_| UploadError::ManifestNotUtf8)?);
            continue;
        }
        let Some(file_name) = field.file_name().map(str::to_string) else {
            return Err(UploadError::NoFileName(part).into());
        };
        let path = staging.add_file(&file_name)?;
        let write_failed = |source| DatasetError::Io {
            action: "cannot write",
            path: path.display().to_string(),
            source,
        };
        let mut file = tokio::fs::File::create(&path).await.map_err(write_failed)?;
        while let Some(chunk) = field.chunk().await.map_err(&too_large)? {
            file.write_all(&chunk).await.map_err(write_failed)?;
            staging.add_bytes(chunk.len());
        }
        file.sync_all().await.map_err(write_failed)?;
    }
    let manifest = manifest.ok_or(DatasetError::NoManifest)?;
    let store = state.datasets.clone();
    blocking(move || Ok(store.commit(staging, &manifest)?)).await
}

/// The JSON upload body.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct JsonUpload {
    /// The manifest: an object of the manifest's shape, or its TOML (or JSON) text.
    manifest: Value,
    /// CSV text by file name.
    files: BTreeMap<String, String>,
}

async fn upload_json(state: &Arc<AppState>, request: Request) -> Result<DatasetSummary, AppError> {
    let bytes = body::read(request.into_body(), state.limits.upload_json_limit_bytes).await?;
    let store = state.datasets.clone();
    blocking(move || {
        let upload: JsonUpload = body::from_slice(&bytes)?;
        drop(bytes);
        let manifest = match upload.manifest {
            Value::String(text) => text,
            object @ Value::Object(_) => object.to_string(),
            _ => return Err(UploadError::ManifestShape.into()),
        };
        let mut staging = store.stage()?;
        for (name, text) in upload.files {
            let path = staging.add_file(&name)?;
            std::fs::write(&path, text.as_bytes()).map_err(|source| DatasetError::Io {
                action: "cannot write",
                path: path.display().to_string(),
                source,
            })?;
            staging.add_bytes(text.len());
        }
        Ok(store.commit(staging, &manifest)?)
    })
    .await
}

async fn list_datasets(State(state): State<Arc<AppState>>) -> Result<Json<Value>, AppError> {
    let store = state.datasets.clone();
    let datasets = blocking(move || Ok(store.list()?)).await?;
    Ok(Json(json!({ "datasets": datasets })))
}

async fn get_dataset(
    State(state): State<Arc<AppState>>,
    Path(id): Path<String>,
) -> Result<Json<DatasetSummary>, AppError> {
    let store = state.datasets.clone();
    Ok(Json(blocking(move || Ok(store.get(&id)?)).await?))
}

async fn delete_dataset(
    State(state): State<Arc<AppState>>,
    Path(id): Path<String>,
) -> Result<Json<DatasetSummary>, AppError> {
    if let Some(job) = state.jobs.running_on_dataset(&id) {
        return Err(UploadError::DatasetInUse { job, id }.into());
    }
    let store = state.datasets.clone();
    Ok(Json(blocking(move || Ok(store.delete(&id)?)).await?))
}
