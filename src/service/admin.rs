//! The admin API: retrain jobs, named models and uploaded recordings, behind the bearer token.
//!
//! | route                                   | does                                        |
//! |-----------------------------------------|---------------------------------------------|
//! | `POST /admin/retrain`                   | starts a job (202), 409 while one runs      |
//! | `GET /admin/jobs`, `GET /admin/jobs/{id}` | job states, progress, metrics, errors     |
//! | `DELETE /admin/jobs/{id}`               | asks the job to stop (202)                  |
//! | `GET /admin/models`                     | every name: versions, the active one        |
//! | `POST /admin/models/{version}/activate` | rollback or roll forward (`?model=NAME`)    |
//! | `/admin/datasets`, `/admin/datasets/{id}` | upload, list, show, delete recordings ([`super::upload`]) |

use std::path::PathBuf;
use std::sync::Arc;

use axum::body::Body;
use axum::extract::{Path, Query, State};
use axum::http::{header, HeaderMap, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post, MethodRouter};
use axum::{middleware, Json};
use serde_json::{json, Map, Value};

use super::jobs::{training_config, RetrainRequest};
use super::models::{ModelName, ModelQuery, ModelSummary};
use super::registry::RegistryError;
use super::upload::dataset_error;
use super::admission::blocking;
use super::{auth, body, upload, AppError, AppState};
use crate::learn::TrainingConfig;

/// The routes of this module, each behind the token check.
pub fn routes(state: &Arc<AppState>) -> Vec<(&'static str, MethodRouter<Arc<AppState>>)> {
    let guarded = |route: MethodRouter<Arc<AppState>>| {
        route.route_layer(middleware::from_fn_with_state(
            state.clone(),
            auth::require_admin,
        ))
    };
    let mut all = vec![
        ("/admin/retrain", post(retrain)),
        ("/admin/jobs", get(list_jobs)),
        ("/admin/jobs/{id}", get(get_job).delete(cancel_job)),
        ("/admin/models", get(list_models)),
        ("/admin/models/{version}/activate", post(activate)),
    ];
    all.extend(upload::routes(state));
    all.into_iter()
        .map(|(path, route)| (path, guarded(route)))
        .collect()
}

/// Parses a retrain body: a training configuration (every field optional) plus `model` (the
/// target name, `default` if absent) and `dataset` (an uploaded dataset id to train on).
///
/// `recordings.manifest` is refused: a client must never name a server path; only a dataset
/// id, which the store resolves, leads to files. The other `recordings` settings (window
/// length, channels, healthy label, depths, held-out groups) may come with a `dataset`.
fn retrain_request(
    state: &AppState,
    mut object: Map<String, Value>,
) -> Result<RetrainRequest, AppError> {
    let has_dataset = object.contains_key("dataset");
    if let Some(recordings) = object.get_mut("recordings") {
        let Value::Object(settings) = recordings else {
            return Err(AppError::InvalidShape(
                "`recordings` must be an object of recording settings".into(),
            ));
        };
        if settings.contains_key("manifest") {
            return Err(AppError::Unprocessable(
                "`recordings.manifest` cannot be set in a request: upload the recordings with \
                 POST /admin/datasets and name the dataset with `dataset`"
                    .into(),
            ));
        }
        if !has_dataset {
            return Err(AppError::Unprocessable(
                "`recordings` settings need a `dataset` to apply to (POST /admin/datasets)".into(),
            ));
        }
        // Filled in from the dataset below; the field is required by the configuration type.
        settings.insert("manifest".into(), Value::String(String::new()));
    }
    let string = |object: &mut Map<String, Value>, field: &str| match object.remove(field) {
        None | Some(Value::Null) => Ok(None),
        Some(Value::String(s)) => Ok(Some(s)),
        Some(other) => Err(AppError::InvalidShape(format!(
            "`{field}` must be a string, got {other}"
        ))),
    };
    let model = match string(&mut object, "model")? {
        Some(text) => {
            ModelName::parse(&text).map_err(|e| AppError::Unprocessable(e.to_string()))?
        }
        None => ModelName::default_name(),
    };
    let dataset = string(&mut object, "dataset")?;
    let named = object.contains_key("name");
    let mut config: TrainingConfig = serde_json::from_value(Value::Object(object))
        .map_err(|e| AppError::InvalidShape(e.to_string()))?;
    if !named && !model.is_default() {
        config.name = model.to_string();
    }
    let manifest: Option<PathBuf> =
        match &dataset {
            Some(id) => Some(state.datasets.manifest_path(id).map_err(|e| {
                AppError::Unprocessable(format!("`dataset`: {}", dataset_error(e)))
            })?),
            None => None,
        };
    Ok(RetrainRequest {
        model,
        dataset,
        config: training_config(config, manifest),
    })
}

async fn retrain(
    State(state): State<Arc<AppState>>,
    headers: HeaderMap,
    request_body: Body,
) -> Result<Response, AppError> {
    let bytes = body::read(request_body, state.limits.body_limit_bytes).await?;
    let object: Map<String, Value> = if bytes.iter().all(u8::is_ascii_whitespace) {
        Map::new()
    } else {
        body::parse_json(&headers, &bytes)?
    };
    let request = retrain_request(&state, object)?;
    let status = state.jobs.submit(&state, request)?;
    let location = format!("/admin/jobs/{}", status.id);
    Ok((
        StatusCode::ACCEPTED,
        [(header::LOCATION, location)],
        Json(status),
    )
        .into_response())
}

async fn list_jobs(State(state): State<Arc<AppState>>) -> Json<Value> {
    Json(json!({ "jobs": state.jobs.list() }))
}

async fn get_job(
    State(state): State<Arc<AppState>>,
    Path(id): Path<String>,
) -> Result<Json<super::jobs::JobStatus>, AppError> {
    state.jobs.get(&id).map(Json)
}

async fn cancel_job(
    State(state): State<Arc<AppState>>,
    Path(id): Path<String>,
) -> Result<Response, AppError> {
    let status = state.jobs.cancel(&id)?;
    Ok((StatusCode::ACCEPTED, Json(status)).into_response())
}

fn registry_error(e: RegistryError) -> AppError {
    match e {
        RegistryError::BadVersion(_) | RegistryError::UnknownVersion { .. } => {
            AppError::NotFound(e.to_string())
        }
        RegistryError::Corrupt { .. } => AppError::Conflict(e.to_string()),
        RegistryError::Io { .. } => AppError::Internal(e.to_string()),
    }
}

async fn list_models(State(state): State<Arc<AppState>>) -> Result<Json<Value>, AppError> {
    let worker = state.clone();
    let listed = blocking(move || {
        worker
            .store
            .names()
            .into_iter()
            .map(|name| {
                let versions = worker
                    .store
                    .registry(&name)
                    .list()
                    .map_err(registry_error)?;
                let fallback = worker.store.fallback_quiet(&name);
                Ok((name, versions, fallback))
            })
            .collect::<Result<Vec<_>, AppError>>()
    })
    .await?;
    let table = state.models.load();
    let models: Vec<Value> = listed
        .iter()
        .map(|(name, versions, fallback)| {
            let mut entry = json!({"model": name, "versions": versions});
            if let Some(active) = table.get(name) {
                entry["active"] = json!(ModelSummary::of(&active.model, active.source));
            }
            if let Some((model, source)) = fallback {
                entry["fallback"] = json!(ModelSummary::of(model, *source));
            }
            entry
        })
        .collect();
    let default = state.default_model();
    let embedded = crate::learn::default_model();
    Ok(Json(json!({
        "active": ModelSummary::of(&default.model, default.source),
        "embedded": {"name": embedded.name(), "version": embedded.version()},
        "versions": listed.first().map(|(_, versions, _)| versions),
        "models": models,
    })))
}

async fn activate(
    State(state): State<Arc<AppState>>,
    Path(version): Path<String>,
    Query(query): Query<ModelQuery>,
) -> Result<Json<Value>, AppError> {
    let name = match query.model.as_deref() {
        Some(text) => {
            ModelName::parse(text).map_err(|e| AppError::InvalidParameter(e.to_string()))?
        }
        None => ModelName::default_name(),
    };
    let worker = state.clone();
    let target = name.clone();
    blocking(move || {
        worker
            .activate_version(&target, &version)
            .map_err(registry_error)
    })
    .await?;
    let active = state.model(&name)?;
    Ok(Json(json!({
        "model": name,
        "active": ModelSummary::of(&active.model, active.source),
    })))
}
