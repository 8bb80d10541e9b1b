//! What operators and orchestrators ask: `/health`, `/ready`, `/model`, `/metrics`.

use std::sync::Arc;

use axum::extract::{Query, State};
use axum::http::header;
use axum::response::IntoResponse;
use axum::routing::{get, MethodRouter};
use axum::Json;
use serde_json::{json, Value};

use super::models::{ModelName, ModelQuery};
use super::{AppError, AppState};

/// The routes of this module.
pub fn routes() -> Vec<(&'static str, MethodRouter<Arc<AppState>>)> {
    vec![
        ("/health", get(health)),
        ("/ready", get(ready)),
        ("/model", get(model)),
        ("/metrics", get(metrics)),
    ]
}

/// Alive: the process answers. Says nothing about the model (that is /ready).
async fn health() -> Json<Value> {
    Json(json!({"status": "ok"}))
}

/// Ready for traffic: a model is loaded and the server is not draining.
async fn ready(State(state): State<Arc<AppState>>) -> Result<Json<Value>, AppError> {
    if state.is_draining() {
        return Err(AppError::NotReady(
            "the server is shutting down and finishing in-flight requests",
        ));
    }
    let active = state.default_model();
    Ok(Json(json!({
        "status": "ready",
        "model": {"name": active.model.name(), "version": active.model.version()},
    })))
}

/// A served model (`?model=NAME`, `default` without): metadata, input contract, training metrics.
async fn model(
    State(state): State<Arc<AppState>>,
    Query(query): Query<ModelQuery>,
) -> Result<Json<Value>, AppError> {
    let active = state.requested_model(query.model.as_deref())?;
    let model_name = query
        .model
        .unwrap_or_else(|| ModelName::default_name().to_string());
    let m = &active.model;
    let mut metadata = serde_json::to_value(m.metadata()).unwrap_or(Value::Null);
    hide_server_paths(&mut metadata);
    Ok(Json(json!({
        "model": model_name,
        "name": m.name(),
        "version": m.version(),
        "source": active.source,
        "held_out_accuracy": m.held_out_accuracy(),
        "kind": if m.healthy_only().is_some() { "healthy_only" } else { "classifier" },
        "healthy_only": m.healthy_only().map(|h| &h.summary),
        "input_contract": m.input_contract(),
        "metadata": metadata,
    })))
}

/// A model trained from an uploaded dataset records where its manifest lay on this server;
/// `GET /model` is not behind the admin token, so only the dataset's folder name is shown.
fn hide_server_paths(metadata: &mut Value) {
    if let Some(Value::String(path)) = metadata.pointer_mut("/training/config/recordings/manifest")
    {
        let p = std::path::Path::new(path.as_str());
        let shown = match (p.parent().and_then(|d| d.file_name()), p.file_name()) {
            (Some(dir), Some(file)) => {
                format!("{}/{}", dir.to_string_lossy(), file.to_string_lossy())
            }
            _ => path.clone(),
        };
        *path = shown;
    }
}

/// Prometheus text exposition.
async fn metrics(State(state): State<Arc<AppState>>) -> impl IntoResponse {
    let text = state.metrics.render(&state.gauges());
    (
        [(
            header::CONTENT_TYPE,
            "text/plain; version=0.0.4; charset=utf-8",
        )],
        text,
    )
}
