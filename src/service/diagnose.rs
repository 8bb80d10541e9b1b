//! `POST /diagnose`: one record or a batch in, verdicts out.
//!
//! The handler only checks the content type and takes the model (`?model=NAME`, `default`
//! without); parsing (a 40 kB body
//! per 0.05 s window of two channels) and the diagnosis itself run together on a worker thread.
//! The model is taken once, before the work starts: a swap during the request does not affect it.

use std::sync::Arc;

use axum::body::Body;
use axum::extract::{Query, State};
use axum::http::HeaderMap;
use axum::routing::{post, MethodRouter};
use axum::Json;

use super::models::ModelQuery;
use super::{body, AppError, AppState};
use crate::learn::{DiagnoseBody, DiagnoseReply, DiagnoseResponse};

/// The routes of this module.
pub fn routes() -> Vec<(&'static str, MethodRouter<Arc<AppState>>)> {
    vec![("/diagnose", post(diagnose))]
}

async fn diagnose(
    State(state): State<Arc<AppState>>,
    Query(query): Query<ModelQuery>,
    headers: HeaderMap,
    request_body: Body,
) -> Result<Json<DiagnoseReply>, AppError> {
    let active = state.requested_model(query.model.as_deref())?;
    body::require_json(&headers)?;
    let bytes = body::read(request_body, state.limits.body_limit_bytes).await?;
    let reply = state
        .compute
        .run("diagnosis workers", move || {
            let request: DiagnoseBody = body::from_slice(&bytes)?;
            Ok::<_, AppError>(active.model.diagnose_body(&request)?)
        })
        .await??;
    let mut count = |r: &DiagnoseResponse| {
        state
            .metrics
            .observe_diagnosis(r.verdict.as_str(), r.timing.windows)
    };
    match &reply {
        DiagnoseReply::Single(r) => count(r),
        DiagnoseReply::Batch { results } => results.iter().for_each(&mut count),
    }
    Ok(Json(reply))
}
