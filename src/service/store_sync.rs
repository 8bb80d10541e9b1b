//! Replicas on one model store: each polls the store's `active` pointers and serves what they
//! name, so an activation made through any replica (or by a retrain job on any replica) is
//! served by all of them within one poll period.
//!
//! A pointer names a version file that was complete before the pointer moved (both are written
//! by rename, version first), so a replica never loads a half-written model. A pointer whose
//! file does not load leaves the model served as it was, with a warning once per pointer, and
//! the next poll tries again.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::Duration;

use super::models::ModelName;
use super::registry::RegistryError;
use super::AppState;

/// What one pass over the store did, by name (only names whose served model changed or failed).
pub type SyncOutcome = Vec<(ModelName, Result<String, RegistryError>)>;

/// One pass: every name's pointer read, and any version not served yet loaded and swapped in.
pub fn sync_once(state: &AppState) -> SyncOutcome {
    state
        .store
        .names()
        .into_iter()
        .filter_map(|name| match state.adopt_stored(&name) {
            Ok(Some(version)) => Some((name, Ok(version))),
            Ok(None) => None,
            Err(e) => Some((name, Err(e))),
        })
        .collect()
}

/// Polls the store every `period` until the task is aborted.
pub async fn poll(state: Arc<AppState>, period: Duration) {
    let mut tick = tokio::time::interval(period);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    // The last failure logged per name, so a bad pointer is one warning, not one a second.
    let mut warned: BTreeMap<ModelName, String> = BTreeMap::new();
    loop {
        tick.tick().await;
        let pass = state.clone();
        let Ok(outcome) = tokio::task::spawn_blocking(move || sync_once(&pass)).await else {
            continue;
        };
        for (name, result) in outcome {
            match result {
                Ok(version) => {
                    warned.remove(&name);
                    tracing::info!(model = %name, version, "serving the version the store's pointer names (activated through another replica)");
                }
                Err(e) => {
                    let text = e.to_string();
                    if warned.get(&name) != Some(&text) {
                        tracing::warn!(model = %name, error = %text, "the store's pointer names a version that does not load; serving the model as it was");
                        warned.insert(name, text);
                    }
                }
            }
        }
    }
}
