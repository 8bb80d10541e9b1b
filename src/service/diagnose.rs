//! `POST /diagnose`: one record or a batch in, verdicts out.
//!
//! The handler checks the content type, takes the model (`?model=NAME`, `default` without), and
//! then, in this order: a place in the diagnosis queue (429 at once when it is full), room for
//! the body in the memory budget, the body itself. Parsing (a 40 kB body per 0.05 s window of two
//! channels) and the diagnosis run together on a worker thread, which stops between the records
//! of a batch once the request has timed out or its client has gone. The model is taken once,
//! before the work starts: a swap during the request does not affect it.

use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use axum::body::Body;
use axum::extract::{Query, State};
use axum::http::HeaderMap;
use axum::routing::{post, MethodRouter};
use axum::Json;

use super::error::Kind;
use super::models::ModelQuery;
use super::{body, AppError, AppState};
use crate::learn::diagnosis::noise::NOISY_WARNING_START;
use crate::learn::{DiagnoseBody, DiagnoseReply, DiagnoseResponse, DiagnosisModel};

/// The routes of this module.
pub fn routes() -> Vec<(&'static str, MethodRouter<Arc<AppState>>)> {
    vec![("/diagnose", post(diagnose))]
}

/// The work of one request on its worker thread, body bytes to reply: parse, then diagnose
/// (`benches/diagnose.rs` times this, plus the reply's serialisation, as the server time).
pub fn diagnose_bytes(
    model: &DiagnosisModel,
    bytes: &[u8],
    cancel: &AtomicBool,
) -> Result<DiagnoseReply, AppError> {
    // serde reads a struct from a JSON array too (fields by position): only an object is a
    // record or a batch.
    if bytes.iter().find(|b| !b.is_ascii_whitespace()) == Some(&b'[') {
        return Err(AppError::InvalidShape(serde::de::Error::custom(
            "the body must be a JSON object: one record, or {\"records\": [...]}",
        )));
    }
    let request: DiagnoseBody = body::from_slice(bytes)?;
    Ok(model.diagnose_body_until(&request, cancel)?)
}

async fn diagnose(
    State(state): State<Arc<AppState>>,
    Query(query): Query<ModelQuery>,
    headers: HeaderMap,
    request_body: Body,
) -> Result<Json<DiagnoseReply>, AppError> {
    let active = state.requested_model(query.model.as_deref())?;
    body::require_json(&headers)?;
    // Admitted before the body is read: a request the queue refuses never buffers its body.
    let admission = match state.compute.admit("diagnosis workers") {
        Ok(admission) => admission,
        Err(refused) => {
            // Read and drop the body (bounded) so the client sees the 429, not a broken pipe.
            body::discard(request_body).await;
            return Err(refused);
        }
    };
    // Then it waits until its body fits in the memory budget (the body and its parse are held
    // until the work ends), for at most half the request timeout: then it is refused with a 429
    // the client can read (its body is read and dropped), rather than cut mid-upload.
    let limit = state.limits.body_limit_bytes;
    let expected = body::expected_len(&request_body, limit);
    let wait = state.limits.request_timeout / 2;
    let Ok(reservation) = tokio::time::timeout(wait, state.body_budget.reserve(expected)).await
    else {
        body::discard(request_body).await;
        return Err(AppError::Overloaded {
            what: "request body buffer",
        });
    };
    let bytes = body::read(request_body, limit).await?;
    let reply = admission
        .run_cancellable(move |cancel| {
            let _reservation = reservation;
            diagnose_bytes(&active.model, &bytes, cancel)
        })
        .await?
        .inspect_err(|e| {
            // A record refused as too noisy is a noisy record too (the counter's point is the
            // sensors, not the verdicts).
            if e.kind() == Kind::TooNoisy {
                state.metrics.observe_noisy_refusal();
            }
        })?;
    let mut count = |r: &DiagnoseResponse| {
        let noisy = r
            .warnings
            .iter()
            .any(|w| w.starts_with(NOISY_WARNING_START));
        state
            .metrics
            .observe_diagnosis(r.verdict.as_str(), r.timing.windows, noisy)
    };
    match &reply {
        DiagnoseReply::Single(r) => count(r),
        DiagnoseReply::Batch { results } => results.iter().for_each(&mut count),
    }
    Ok(Json(reply))
}
