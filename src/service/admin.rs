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

use super::admission::blocking;
use super::datasets::DatasetError;
use super::jobs::{training_config, RetrainRequest};
use super::models::{BadModelName, ModelName, ModelQuery, ModelSummary};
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

/// Why a retrain body cannot become a job (before the configuration itself is checked).
#[derive(Debug, thiserror::Error)]
pub enum RetrainError {
    /// `recordings` is not an object.
    #[error("the body does not have the expected shape: `recordings` must be an object of recording settings")]
    RecordingsNotObject,
    /// `recordings.manifest` names a server path, which a client must never do.
    #[error(
        "`recordings.manifest` cannot be set in a request: upload the recordings with \
         POST /admin/datasets and name the dataset with `dataset`"
    )]
    ManifestInRequest,
    /// `recordings` settings without a dataset to apply them to.
    #[error("`recordings` settings need a `dataset` to apply to (POST /admin/datasets)")]
    RecordingsWithoutDataset,
    /// `model` or `dataset` is not a string.
    #[error("the body does not have the expected shape: `{field}` must be a string, got {got}")]
    NotAString {
        /// The field.
        field: &'static str,
        /// What was sent instead.
        got: Value,
    },
    /// `model` is not a model name.
    #[error(transparent)]
    BadModelName(BadModelName),
    /// The rest is not a training configuration.
    #[error("the body does not have the expected shape: {0}")]
    Config(serde_json::Error),
    /// `dataset` names no stored dataset.
    #[error("`dataset`: {0}")]
    Dataset(DatasetError),
}

/// Parses a retrain body: `model` (the target name, `default` if absent), `dataset` (an
/// uploaded dataset id to train on) and a patch over the recipe of the model the job would
/// replace ([`base_recipe`]): objects merge field by field, any other value replaces, `null`
/// resets a field to the shipped default. An empty body retrains that recipe as it is.
fn retrain_request(
    state: &AppState,
    mut object: Map<String, Value>,
) -> Result<RetrainRequest, RetrainError> {
    check_recordings(&mut object)?;
    let model = match take_string(&mut object, "model")? {
        Some(text) => ModelName::parse(&text).map_err(RetrainError::BadModelName)?,
        None => ModelName::default_name(),
    };
    let dataset = take_string(&mut object, "dataset")?;
    let named = object.contains_key("name");
    let base = base_recipe(state, &model, dataset.is_some());
    let mut recipe = serde_json::to_value(base).map_err(RetrainError::Config)?;
    let body = object.clone();
    merge_patch(&mut recipe, Value::Object(object));
    let mut config: TrainingConfig =
        serde_json::from_value(recipe).map_err(RetrainError::Config)?;
    config.keep_own_record_length(&body);
    if !named && !model.is_default() {
        config.name = model.to_string();
    }
    let manifest: Option<PathBuf> = match &dataset {
        Some(id) => Some(
            state
                .datasets
                .manifest_path(id)
                .map_err(RetrainError::Dataset)?,
        ),
        None => None,
    };
    Ok(RetrainRequest {
        model,
        dataset,
        config: training_config(config, manifest),
    })
}

/// The recipe a retrain of `model` starts from: the one the active version of that name was
/// trained with (its model file carries it), else the shipped recipe: the default one, or for
/// a dataset the shipped recordings model's ([`TrainingConfig::recordings_default`]). An active
/// model of the other kind (simulated against a dataset, or the reverse) gives only its name.
fn base_recipe(state: &AppState, model: &ModelName, from_dataset: bool) -> TrainingConfig {
    let shipped = if from_dataset {
        TrainingConfig::recordings_default()
    } else {
        TrainingConfig::default()
    };
    match state.model(model) {
        Ok(active) => {
            let recipe = &active.model.payload().training.config;
            if recipe.recordings.is_some() == from_dataset {
                recipe.clone()
            } else {
                TrainingConfig {
                    name: recipe.name.clone(),
                    ..shipped
                }
            }
        }
        Err(_) => shipped,
    }
}

/// Lays `patch` over `target` (JSON merge patch, RFC 7396): objects merge key by key, `null`
/// removes a key (the field then takes its default), anything else replaces.
fn merge_patch(target: &mut Value, patch: Value) {
    let Value::Object(patch) = patch else {
        *target = patch;
        return;
    };
    if !target.is_object() {
        *target = Value::Object(Map::new());
    }
    if let Value::Object(into) = target {
        for (key, value) in patch {
            if value.is_null() {
                into.remove(&key);
            } else {
                merge_patch(into.entry(key).or_insert(Value::Null), value);
            }
        }
    }
}

/// `recordings.manifest` is refused: a client must never name a server path; only a dataset
/// id, which the store resolves, leads to files. The other `recordings` settings (window
/// length, channels, healthy label, depths, held-out groups) may come with a `dataset`.
fn check_recordings(object: &mut Map<String, Value>) -> Result<(), RetrainError> {
    let has_dataset = object.contains_key("dataset");
    let Some(recordings) = object.get_mut("recordings") else {
        return Ok(());
    };
    let Value::Object(settings) = recordings else {
        return Err(RetrainError::RecordingsNotObject);
    };
    if settings.contains_key("manifest") {
        return Err(RetrainError::ManifestInRequest);
    }
    if !has_dataset {
        return Err(RetrainError::RecordingsWithoutDataset);
    }
    // Filled in from the dataset later; the field is required by the configuration type.
    settings.insert("manifest".into(), Value::String(String::new()));
    Ok(())
}

/// Removes an optional string field from the body.
fn take_string(
    object: &mut Map<String, Value>,
    field: &'static str,
) -> Result<Option<String>, RetrainError> {
    match object.remove(field) {
        None | Some(Value::Null) => Ok(None),
        Some(Value::String(s)) => Ok(Some(s)),
        Some(got) => Err(RetrainError::NotAString { field, got }),
    }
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
    Ok(Json(state.jobs.get(&id)?))
}

async fn cancel_job(
    State(state): State<Arc<AppState>>,
    Path(id): Path<String>,
) -> Result<Response, AppError> {
    let status = state.jobs.cancel(&id)?;
    Ok((StatusCode::ACCEPTED, Json(status)).into_response())
}

async fn list_models(State(state): State<Arc<AppState>>) -> Result<Json<Value>, AppError> {
    let worker = state.clone();
    let listed = blocking(move || {
        worker
            .store
            .names()
            .into_iter()
            .map(|name| {
                let versions = worker.store.registry(&name).list()?;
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
        Some(text) => ModelName::parse(text)?,
        None => ModelName::default_name(),
    };
    let worker = state.clone();
    let target = name.clone();
    blocking(move || Ok(worker.activate_version(&target, &version)?)).await?;
    let active = state.model(&name)?;
    Ok(Json(json!({
        "model": name,
        "active": ModelSummary::of(&active.model, active.source),
    })))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_patch_merges_objects_replaces_the_rest_and_null_removes() {
        let mut recipe =
            json!({"seed": 1, "svm": {"folds": 10, "c_grid": [1.0, 10.0]}, "record_s": 1.0});
        merge_patch(
            &mut recipe,
            json!({"svm": {"c_grid": [5.0]}, "record_s": null, "depth": {"enabled": false}}),
        );
        assert_eq!(
            recipe,
            json!({"seed": 1, "svm": {"folds": 10, "c_grid": [5.0]}, "depth": {"enabled": false}})
        );
        // A removed field takes the shipped recipe's value.
        let config: TrainingConfig = serde_json::from_value(json!({"seed": 3})).unwrap();
        assert_eq!(config.record_s, TrainingConfig::default().record_s);
    }
}
