//! Shared state: one [`AppState`] behind an `Arc`, handed to every handler.
//!
//! The models in service sit in an [`ArcSwap`] of a table by name ([`ModelTable`]): a request
//! takes an `Arc` to its model once, at its start, and keeps it to the end, so a swap in between
//! changes nothing for it; the next request sees the new model. Activating one name stores a new
//! table in which only that name's entry differs. Nothing is ever half old and half new, and no
//! lock is held while a model computes.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use arc_swap::ArcSwap;

use super::admission::{BodyBudget, InFlight, WorkerPool};
use super::auth::{AdminToken, AuthFailures};
use super::config::{Limits, ServeConfig};
use super::datasets::DatasetStore;
use super::job_history::JobHistory;
use super::job_lease::JobLease;
use super::jobs::JobRunner;
use super::metrics::{Gauges, Metrics};
use super::models::{ActiveModel, ModelName, ModelSource, ModelStore, ModelTable, UnknownModel};
use super::registry::RegistryError;
use super::simulate::StiffnessCache;
use super::startup::{self, UnwritableModelDir};
use super::AppError;
use crate::learn::DiagnosisModel;

/// Everything the handlers share.
#[derive(Debug)]
pub struct AppState {
    /// Checked limits.
    pub limits: Limits,
    /// The models answering /diagnose now, by name (`default` is always there).
    pub models: ArcSwap<ModelTable>,
    /// The registries by name in the model directory.
    pub store: ModelStore,
    /// Uploaded labelled recordings.
    pub datasets: DatasetStore,
    /// Retrain jobs.
    pub jobs: JobRunner,
    /// Counters for /metrics.
    pub metrics: Metrics,
    /// Admission to the diagnosis workers.
    pub compute: WorkerPool,
    /// Admission to the simulation workers (apart, so /simulate cannot starve /diagnose).
    pub simulation: WorkerPool,
    /// Requests in flight.
    pub in_flight: InFlight,
    /// Bytes of request bodies buffered now, bounded.
    pub body_budget: BodyBudget,
    /// Mesh stiffness tables of recent /simulate crack depths.
    pub stiffness: StiffnessCache,
    /// The admin token, if the admin API is on.
    pub admin_token: Option<AdminToken>,
    /// Recent wrong admin tokens, by peer.
    pub auth_failures: AuthFailures,
    draining: AtomicBool,
    /// Serialises pointer writes and swaps, so the pointer on disk and the model in memory
    /// always name the same version (and two activations cannot lose each other's table).
    activation: Mutex<()>,
}

/// Why the server cannot start.
#[derive(Debug, thiserror::Error)]
pub enum StartupError {
    /// A flag is out of range.
    #[error("{0}")]
    Config(String),
    /// The model directory names an active model that cannot be loaded.
    #[error(transparent)]
    Registry(#[from] RegistryError),
    /// The admin API is on but the model directory cannot be written.
    #[error(transparent)]
    ModelDir(#[from] UnwritableModelDir),
}

impl AppState {
    /// Checks the configuration, that the model directory can be written if the admin API is on,
    /// and loads the active model.
    ///
    /// A model directory with an `active` pointer must yield that model: if the file is missing,
    /// truncated or corrupt, startup fails with the path and the reason. Falling back to the
    /// embedded default would leave a plant acting on answers from a model nobody chose, and the
    /// operator would only learn of it from a log line. Without a pointer (a fresh directory,
    /// or none at all) the embedded default serves, with a warning.
    pub fn new(config: &ServeConfig) -> Result<Arc<Self>, StartupError> {
        let limits = config.check().map_err(StartupError::Config)?;
        let admin = config.admin_token().is_some();
        if admin {
            startup::check_model_dir_writable(&config.model_dir)?;
        }
        let store = ModelStore::new(&config.model_dir);
        // Before loading: a temporary file is never a version, but it wastes the disk.
        store.sweep_stale_temps();
        let models = store.load_all()?;
        let datasets = DatasetStore::new(&config.model_dir);
        datasets.remove_stale_uploads();
        Ok(Arc::new(Self {
            compute: WorkerPool::new("diagnose", limits.workers, limits.queue),
            simulation: WorkerPool::new("simulate", (limits.workers / 2).max(1), 16),
            in_flight: InFlight::new(limits.max_in_flight),
            body_budget: BodyBudget::new(limits.body_buffer_bytes),
            jobs: JobRunner::new(
                limits.train_threads,
                limits.gate,
                admin.then(|| JobHistory::new(&config.model_dir)),
                admin.then(|| {
                    let jobs_dir = JobHistory::new(&config.model_dir).dir().to_path_buf();
                    JobLease::new(&jobs_dir, &limits.replica_id, limits.job_lease)
                }),
            ),
            limits,
            models: ArcSwap::from_pointee(models),
            store,
            datasets,
            metrics: Metrics::default(),
            stiffness: StiffnessCache::default(),
            admin_token: config.admin_token().map(AdminToken::new),
            auth_failures: AuthFailures::default(),
            draining: AtomicBool::new(false),
            activation: Mutex::new(()),
        }))
    }

    /// The model serving `name`; the error names the served models if there is none.
    pub fn model(&self, name: &ModelName) -> Result<Arc<ActiveModel>, UnknownModel> {
        let table = self.models.load();
        table.get(name).cloned().ok_or_else(|| UnknownModel {
            name: name.clone(),
            served: table.keys().cloned().collect(),
        })
    }

    /// The model a request asks for by its optional `model` parameter (`default` without one).
    pub fn requested_model(&self, name: Option<&str>) -> Result<Arc<ActiveModel>, AppError> {
        match name {
            None => Ok(self.default_model()),
            Some(text) => {
                let name = ModelName::parse(text)?;
                Ok(self.model(&name)?)
            }
        }
    }

    /// The `default` model (always served: the embedded model stands in without a pointer).
    pub fn default_model(&self) -> Arc<ActiveModel> {
        self.models
            .load()
            .get(&ModelName::default_name())
            .cloned()
            .expect("the model table always holds `default`")
    }

    /// Puts `model` in service as `name`; requests already running finish on the model they
    /// started with. The caller holds the activation lock.
    fn swap_in(&self, name: &ModelName, model: DiagnosisModel, source: ModelSource) {
        tracing::info!(
            model = %name,
            name = model.name(),
            version = model.version(),
            "activated model"
        );
        let mut table = ModelTable::clone(&self.models.load());
        table.insert(name.clone(), Arc::new(ActiveModel { model, source }));
        self.models.store(Arc::new(table));
    }

    fn lock_activation(&self) -> std::sync::MutexGuard<'_, ()> {
        self.activation.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Activates a model a job has just saved in `name`'s registry: pointer first, then the swap.
    pub fn activate_trained(
        &self,
        name: &ModelName,
        model: DiagnosisModel,
    ) -> Result<(), RegistryError> {
        let _one_at_a_time = self.lock_activation();
        self.store.registry(name).set_active(model.version())?;
        self.swap_in(name, model, ModelSource::Registry);
        Ok(())
    }

    /// Activates a saved version of `name` (rollback or roll forward). The version of the name's
    /// fallback (the embedded default, a bundled model) is accepted too: it is written to the
    /// registry first, so the pointer survives a restart.
    pub fn activate_version(&self, name: &ModelName, version: &str) -> Result<(), RegistryError> {
        let _one_at_a_time = self.lock_activation();
        let registry = self.store.registry(name);
        let model = if registry.contains(version) {
            registry.load(version)?
        } else {
            match self.store.fallback(name) {
                Some((fallback, _)) if fallback.version() == version => {
                    registry.save(&fallback)?;
                    fallback
                }
                _ => {
                    return Err(RegistryError::UnknownVersion {
                        version: version.to_string(),
                    })
                }
            }
        };
        registry.set_active(version)?;
        self.swap_in(name, model, ModelSource::Registry);
        Ok(())
    }

    /// Serves the version `name`'s pointer in the store names, unless it is served already (an
    /// activation made through another replica); the version if it swapped.
    pub fn adopt_stored(&self, name: &ModelName) -> Result<Option<String>, RegistryError> {
        let registry = self.store.registry(name);
        let served = |version: &str| {
            self.models
                .load()
                .get(name)
                .is_some_and(|m| m.source == ModelSource::Registry && m.model.version() == version)
        };
        // A cheap look first: most polls find nothing to do and take no lock.
        match registry.active_version()? {
            Some(version) if !served(&version) => {}
            _ => return Ok(None),
        }
        let _one_at_a_time = self.lock_activation();
        let Some(version) = registry.active_version()? else {
            return Ok(None);
        };
        if served(&version) {
            return Ok(None);
        }
        let model = registry.load(&version)?;
        self.swap_in(name, model, ModelSource::Registry);
        Ok(Some(version))
    }

    /// True once shutdown has begun.
    pub fn is_draining(&self) -> bool {
        self.draining.load(Ordering::Acquire)
    }

    /// Marks the server as draining: /ready answers 503 from now on, and a running retrain job
    /// is cancelled (it would be lost anyway, and a cancelled job never touches the model).
    pub fn begin_drain(&self) {
        self.draining.store(true, Ordering::Release);
        self.jobs.cancel_running();
    }

    /// Scrape-time values for /metrics.
    pub fn gauges(&self) -> Gauges {
        let active = self.default_model();
        Gauges {
            model: (
                active.model.name().to_string(),
                active.model.version().to_string(),
            ),
            model_source: active.source.name(),
            job_running: self.jobs.is_running(),
            in_flight: self.in_flight.current(),
            compute_queued: self.compute.admitted(),
            ready: !self.is_draining(),
        }
    }
}
