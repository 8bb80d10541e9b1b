//! Retrain jobs: one at a time, each on its own thread, never touching the active model unless
//! it finishes and passes the quality gate.
//!
//! Training is seconds to minutes of CPU work. It runs on a dedicated OS thread inside its own
//! rayon pool of `train_threads` threads, so its parallel loops cannot take the cores the
//! diagnosis workers need; the async runtime never waits on it. Progress and the final state are
//! written into the job's record under a std `Mutex` (held for a field update, never across an
//! await or the training itself).
//!
//! A job trains for one model name (its target, `default` unless the request names another) on
//! either simulated runs or an uploaded dataset. The end of a job, in order: the model is written
//! as a new version file (atomically) in the target's registry; the gate ([`crate::learn::gate`])
//! scores it and the target's active model on the same fresh runs (champion against
//! challenger); only if it passes does the target's `active` pointer move and its in-memory
//! model swap. A failed or cancelled job stops before the first step; other names are never
//! touched.

use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::job_history::JobHistory;
use super::job_lease::{JobLease, LeaseError};
use super::models::ModelName;
use super::AppState;
use crate::learn::gate::{GatePolicy, GateReport, GateRuns};
use crate::learn::{
    CheckedConfig, DiagnosisModel, LearnError, Progress, Stage, TrainOutcome, TrainingConfig,
};

/// A checked retrain request.
#[derive(Debug, Clone)]
pub struct RetrainRequest {
    /// The model name the new version is for.
    pub model: ModelName,
    /// The uploaded dataset it trains on, if any (else simulated runs).
    pub dataset: Option<String>,
    /// The training configuration, with `recordings` set from the dataset.
    pub config: TrainingConfig,
}

/// The one place a dataset becomes training input: `recordings` points at the stored manifest
/// (keeping any other recording settings the request gave).
pub fn training_config(mut config: TrainingConfig, manifest: Option<PathBuf>) -> TrainingConfig {
    if let Some(manifest) = manifest {
        let mut source = config.recordings.take().unwrap_or_default();
        source.manifest = manifest;
        config.recordings = Some(source);
    }
    config
}

/// Why a job cannot be started, found or cancelled.
#[derive(Debug, thiserror::Error)]
pub enum JobError {
    /// The training configuration has an impossible value.
    #[error(transparent)]
    InvalidConfig(#[from] LearnError),
    /// Shutdown has begun.
    #[error("the server is shutting down")]
    ShuttingDown,
    /// Another job is running.
    #[error(
        "job {id} is running and only one runs at a time; wait for it or cancel it \
         with DELETE /admin/jobs/{id}"
    )]
    Busy {
        /// The running job.
        id: String,
    },
    /// No job with this id is kept.
    #[error("no retrain job with id `{0}`")]
    Unknown(String),
    /// The job has finished already.
    #[error("job {id} has already finished ({})", state.name())]
    Finished {
        /// The job.
        id: String,
        /// The state it ended in.
        state: JobState,
    },
    /// The OS would not start the job's thread.
    #[error("cannot start the retrain thread: {0}")]
    Thread(std::io::Error),
    /// The store's retrain lease could not be read or written.
    #[error(transparent)]
    Lease(LeaseError),
}

/// States a job ends in, as /metrics labels them.
pub const FINAL_STATES: [&str; 4] = ["succeeded", "rejected", "failed", "cancelled"];

/// Finished jobs kept for `GET /admin/jobs/{id}`.
const KEPT_JOBS: usize = super::job_history::KEPT;

/// Where a job is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JobState {
    /// Training.
    Running,
    /// Trained, saved, passed the gate and activated.
    Succeeded,
    /// Trained and saved, but below the quality gate: not activated.
    Rejected,
    /// Training failed; nothing was saved.
    Failed,
    /// Cancelled; nothing was saved.
    Cancelled,
}

impl JobState {
    /// The serialised name.
    pub fn name(self) -> &'static str {
        match self {
            JobState::Running => "running",
            JobState::Succeeded => "succeeded",
            JobState::Rejected => "rejected",
            JobState::Failed => "failed",
            JobState::Cancelled => "cancelled",
        }
    }
}

/// A job as `GET /admin/jobs/{id}` shows it.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct JobStatus {
    /// Job id (a UUID).
    pub id: String,
    /// The model name the job trains for.
    pub model: ModelName,
    /// The dataset it trains on (absent: simulated runs).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dataset: Option<String>,
    /// Where the job is.
    pub state: JobState,
    /// Training stage (while running, and the last one reached after).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stage: Option<Stage>,
    /// Fraction of the current stage done, 0 to 1.
    pub stage_progress: f64,
    /// True once DELETE asked the job to stop.
    pub cancel_requested: bool,
    /// Submission time, RFC 3339.
    pub submitted_at: String,
    /// End time, RFC 3339.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub finished_at: Option<String>,
    /// Seconds since submission (to the end, once finished).
    pub elapsed_s: f64,
    /// The floor of the gate: the record accuracy the model needs to be activated.
    pub quality_gate: f64,
    /// How much worse than the active model the new one may be and still be activated.
    pub gate_margin: f64,
    /// The effective training configuration: the request laid over the recipe it replaces.
    pub config: TrainingConfig,
    /// The new model's version, once saved.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub model_version: Option<String>,
    /// Its held-out accuracy, once trained.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub held_out_accuracy: Option<f64>,
    /// The gate: both models' scores on the same fresh runs and what failed, once gated.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gate: Option<GateReport>,
    /// True if the job activated its model.
    pub activated: bool,
    /// The training report, once trained.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub report: Option<serde_json::Value>,
    /// Why the job failed or was rejected.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

#[derive(Debug)]
struct Job {
    status: JobStatus,
    started: Instant,
    cancel: Arc<AtomicBool>,
    /// Set by the heartbeat when the store's lease was lost (the job is cancelled, and fails).
    lease_lost: Arc<AtomicBool>,
}

impl Job {
    fn snapshot(&self) -> JobStatus {
        let mut status = self.status.clone();
        if status.state == JobState::Running {
            status.elapsed_s = self.started.elapsed().as_secs_f64();
            status.cancel_requested = self.cancel.load(Ordering::Relaxed);
        }
        status
    }
}

/// The job table.
#[derive(Debug)]
pub struct JobRunner {
    jobs: Mutex<VecDeque<Job>>,
    train_threads: usize,
    gate: GatePolicy,
    /// Where job records survive a restart (none without a writable model directory).
    history: Option<JobHistory>,
    /// The store's retrain lease (with the history: replicas on one store run one job).
    lease: Option<JobLease>,
    persisting: Mutex<()>,
}

fn now_rfc3339() -> String {
    time::OffsetDateTime::now_utc()
        .format(&time::format_description::well_known::Rfc3339)
        .unwrap_or_default()
}

impl JobRunner {
    /// A table holding the jobs of `history` (if any); jobs train on `train_threads` threads
    /// and must pass `gate`, and hold `lease` while they run. A record left `running` is
    /// another replica's job while its lease is live (it is then read from the store, not kept
    /// here), else one a crash cut: it reads failed.
    pub fn new(
        train_threads: usize,
        gate: GatePolicy,
        history: Option<JobHistory>,
        lease: Option<JobLease>,
    ) -> Self {
        let past: Vec<JobStatus> = history
            .as_ref()
            .map(|h| h.load(|s: &JobStatus| &s.submitted_at))
            .unwrap_or_default();
        let elsewhere = lease
            .as_ref()
            .and_then(JobLease::live_job)
            .filter(|held| Some(held.replica.as_str()) != lease.as_ref().map(JobLease::replica))
            .map(|held| held.job);
        let jobs = past
            .into_iter()
            .filter(|status| Some(&status.id) != elsewhere.as_ref())
            .map(|status| {
                let was_running = status.state == JobState::Running;
                let status = interrupted(status);
                if let (true, Some(history)) = (was_running, &history) {
                    history.save(&status.id, &status);
                }
                Job {
                    status,
                    started: Instant::now(),
                    cancel: Arc::new(AtomicBool::new(false)),
                    lease_lost: Arc::new(AtomicBool::new(false)),
                }
            })
            .collect();
        Self {
            jobs: Mutex::new(jobs),
            train_threads,
            gate,
            history,
            lease,
            persisting: Mutex::new(()),
        }
    }

    /// Writes the job's current status to the history.
    fn persist(&self, id: &str) {
        let Some(history) = &self.history else {
            return;
        };
        // Snapshot and write as one step: the heartbeat's and the ending's writes cannot cross,
        // so the last record written is the newest state.
        let _one_writer = self.persisting.lock().unwrap_or_else(|p| p.into_inner());
        let status = self
            .lock()
            .iter()
            .find(|j| j.status.id == id)
            .map(Job::snapshot);
        if let Some(status) = status {
            history.save(id, &status);
        }
    }

    fn lock(&self) -> MutexGuard<'_, VecDeque<Job>> {
        self.jobs.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// True while a job trains.
    pub fn is_running(&self) -> bool {
        self.lock()
            .iter()
            .any(|j| j.status.state == JobState::Running)
    }

    /// The running job that trains on `dataset`, if any.
    pub fn running_on_dataset(&self, dataset: &str) -> Option<String> {
        self.lock()
            .iter()
            .find(|j| {
                j.status.state == JobState::Running && j.status.dataset.as_deref() == Some(dataset)
            })
            .map(|j| j.status.id.clone())
    }

    /// Starts a job: 422 for an impossible configuration, 409 while another job runs.
    pub fn submit(
        &self,
        state: &Arc<AppState>,
        request: RetrainRequest,
    ) -> Result<JobStatus, JobError> {
        let RetrainRequest {
            model,
            dataset,
            config,
        } = request;
        let config = config.check()?;
        if state.is_draining() {
            return Err(JobError::ShuttingDown);
        }
        let mut jobs = self.lock();
        if let Some(running) = jobs.iter().find(|j| j.status.state == JobState::Running) {
            return Err(JobError::Busy {
                id: running.status.id.clone(),
            });
        }
        let id = uuid::Uuid::new_v4().to_string();
        if let Some(lease) = &self.lease {
            // This replica's lease of a job that has ended here (its end is published before the
            // lease is released) or of a job of an earlier process under the same replica name
            // is over: no job of this replica runs.
            let stale = |held: &super::job_lease::LeaseRecord| held.replica == lease.replica();
            lease.acquire(&id, stale).map_err(|e| match e {
                LeaseError::Held { job, .. } => JobError::Busy { id: job },
                e => JobError::Lease(e),
            })?;
        }
        let cancel = Arc::new(AtomicBool::new(false));
        let cancel_flag = cancel.clone();
        let lease_lost = Arc::new(AtomicBool::new(false));
        let job = Job {
            status: JobStatus {
                id: id.clone(),
                model: model.clone(),
                dataset,
                state: JobState::Running,
                stage: None,
                stage_progress: 0.0,
                cancel_requested: false,
                submitted_at: now_rfc3339(),
                finished_at: None,
                elapsed_s: 0.0,
                quality_gate: self.gate.floor,
                gate_margin: self.gate.margin,
                config: TrainingConfig::clone(&config),
                model_version: None,
                held_out_accuracy: None,
                gate: None,
                activated: false,
                report: None,
                error: None,
            },
            started: Instant::now(),
            cancel: cancel.clone(),
            lease_lost: lease_lost.clone(),
        };
        let status = job.snapshot();
        let thread_state = state.clone();
        let thread_id = id.clone();
        let threads = self.train_threads;
        let heartbeat = self
            .lease
            .clone()
            .map(|lease| (lease, state.clone(), id.clone(), cancel.clone(), lease_lost));
        let spawned = std::thread::Builder::new()
            .name("retrain".into())
            .spawn(move || run_job(&thread_state, &thread_id, &model, &config, &cancel, threads));
        if let Err(e) = spawned {
            if let Some(lease) = &self.lease {
                lease.release(&id);
            }
            return Err(JobError::Thread(e));
        }
        if let Some((lease, state, beat_id, cancel, lost)) = heartbeat {
            // Without its heartbeat the lease lapses and other replicas read the job as failed:
            // a job that cannot renew must not run on.
            let spawned = std::thread::Builder::new()
                .name("retrain-lease".into())
                .spawn(move || heartbeat_loop(&state, &lease, &beat_id, &cancel, &lost));
            if let Err(e) = spawned {
                tracing::error!(job = %id, error = %e, "cannot start the lease heartbeat; cancelling");
                cancel_flag.store(true, Ordering::Relaxed);
            }
        }
        jobs.push_back(job);
        if let Some(history) = &self.history {
            history.save(&status.id, &status);
        }
        while jobs.len() > KEPT_JOBS {
            match jobs
                .iter()
                .position(|j| j.status.state != JobState::Running)
            {
                Some(i) => {
                    jobs.remove(i);
                }
                None => break,
            }
        }
        tracing::info!(job = %id, model = %status.model, "retrain job started");
        Ok(status)
    }

    /// The job's status (this replica's, or another's from the store); 404 for an unknown id.
    pub fn get(&self, id: &str) -> Result<JobStatus, JobError> {
        let local = self
            .lock()
            .iter()
            .find(|j| j.status.id == id)
            .map(Job::snapshot);
        local
            .or_else(|| self.remote(id))
            .ok_or_else(|| JobError::Unknown(id.to_string()))
    }

    /// Every kept job of the store, this replica's and the others', newest first.
    pub fn list(&self) -> Vec<JobStatus> {
        let mut all: Vec<JobStatus> = self.lock().iter().map(Job::snapshot).collect();
        if let Some(history) = &self.history {
            let stored: Vec<JobStatus> = history.read_all();
            for status in stored {
                if !all.iter().any(|j| j.id == status.id) {
                    all.push(self.resolve_remote(status));
                }
            }
        }
        all.sort_by(|a, b| b.submitted_at.cmp(&a.submitted_at));
        all.truncate(KEPT_JOBS);
        all
    }

    /// A job another replica ran or runs, from its record in the store.
    fn remote(&self, id: &str) -> Option<JobStatus> {
        let status = self.history.as_ref()?.read::<JobStatus>(id)?;
        Some(self.resolve_remote(status))
    }

    /// A stored record as it stands: one left `running` whose lease is gone was cut (its replica
    /// died or stalled past the lease); that verdict is written back, so every replica agrees.
    fn resolve_remote(&self, status: JobStatus) -> JobStatus {
        let (Some(history), Some(lease)) = (&self.history, &self.lease) else {
            return status;
        };
        if status.state != JobState::Running || lease.live_job().is_some_and(|l| l.job == status.id)
        {
            return status;
        }
        // An owner that ended wrote its final record before releasing the lease: read again.
        let Some(again) = history.read::<JobStatus>(&status.id) else {
            return status;
        };
        if again.state != JobState::Running {
            return again;
        }
        let lapsed = lapsed(again, lease.ttl().as_secs_f64());
        history.save(&lapsed.id, &lapsed);
        lapsed
    }

    /// Asks a running job to stop (on this replica, or on the one running it through the store);
    /// 404 for an unknown id, 409 if it has finished.
    pub fn cancel(&self, id: &str) -> Result<JobStatus, JobError> {
        {
            let jobs = self.lock();
            if let Some(job) = jobs.iter().find(|j| j.status.id == id) {
                if job.status.state != JobState::Running {
                    return Err(JobError::Finished {
                        id: id.to_string(),
                        state: job.status.state,
                    });
                }
                job.cancel.store(true, Ordering::Relaxed);
                tracing::info!(job = %id, "retrain job cancellation requested");
                return Ok(job.snapshot());
            }
        }
        let mut status = self
            .remote(id)
            .ok_or_else(|| JobError::Unknown(id.to_string()))?;
        if status.state != JobState::Running {
            return Err(JobError::Finished {
                id: id.to_string(),
                state: status.state,
            });
        }
        if let Some(lease) = &self.lease {
            lease.request_cancel(id).map_err(JobError::Lease)?;
        }
        tracing::info!(job = %id, "retrain job cancellation requested for another replica");
        status.cancel_requested = true;
        Ok(status)
    }

    /// Cancels the running job, if any (at shutdown).
    pub fn cancel_running(&self) {
        for job in self
            .lock()
            .iter()
            .filter(|j| j.status.state == JobState::Running)
        {
            job.cancel.store(true, Ordering::Relaxed);
        }
    }

    /// True while this replica's job `id` trains (cheap: no snapshot, no store).
    fn runs(&self, id: &str) -> bool {
        self.lock()
            .iter()
            .any(|j| j.status.id == id && j.status.state == JobState::Running)
    }

    fn lease_lost(&self, id: &str) -> bool {
        self.lock()
            .iter()
            .find(|j| j.status.id == id)
            .is_some_and(|j| j.lease_lost.load(Ordering::Relaxed))
    }

    fn update(&self, id: &str, f: impl FnOnce(&mut Job)) {
        if let Some(job) = self.lock().iter_mut().find(|j| j.status.id == id) {
            f(job);
        }
    }
}

/// A record a crash or a kill left `running`: nothing of it was activated (activation is a
/// job's last step), so it reads `failed`, with that reason.
fn interrupted(mut status: JobStatus) -> JobStatus {
    if status.state == JobState::Running {
        status.state = JobState::Failed;
        status.error = Some(
            "the server stopped while the job ran (crash or kill); nothing was activated".into(),
        );
    }
    status
}

/// A record whose replica stopped renewing its lease: failed, and nothing of it was activated.
fn lapsed(mut status: JobStatus, ttl_s: f64) -> JobStatus {
    status.state = JobState::Failed;
    status.finished_at = Some(now_rfc3339());
    status.error = Some(format!(
        "the replica running the job stopped renewing its retrain lease (killed, or stalled \
         for more than {ttl_s} s); nothing was activated"
    ));
    status
}

/// Renews the job's lease every third of its ttl while the job runs, publishes its progress to
/// the store (for the other replicas) and picks up a cancel asked through another replica. A
/// lost lease cancels the job, which then fails.
fn heartbeat_loop(
    state: &Arc<AppState>,
    lease: &JobLease,
    id: &str,
    cancel: &AtomicBool,
    lost: &AtomicBool,
) {
    let period = lease.ttl() / 3;
    let step = std::time::Duration::from_millis(20).min(period);
    let running = || state.jobs.runs(id);
    loop {
        let due = Instant::now() + period;
        while Instant::now() < due {
            if !running() {
                return;
            }
            std::thread::sleep(step);
        }
        match lease.renew(id) {
            Ok(()) => {}
            Err(LeaseError::Lost { .. }) => {
                tracing::error!(job = %id, "the retrain lease was lost; cancelling the job");
                lost.store(true, Ordering::Relaxed);
                cancel.store(true, Ordering::Relaxed);
                return;
            }
            Err(e) => tracing::warn!(job = %id, error = %e, "cannot renew the retrain lease"),
        }
        if lease.cancel_requested(id) {
            cancel.store(true, Ordering::Relaxed);
        }
        state.jobs.persist(id);
    }
}

/// The job thread: trains, then saves, gates and maybe activates.
fn run_job(
    state: &Arc<AppState>,
    id: &str,
    model: &ModelName,
    config: &CheckedConfig,
    cancel: &AtomicBool,
    threads: usize,
) {
    let jobs = &state.jobs;
    let progress = |p: Progress| {
        jobs.update(id, |job| {
            job.status.stage = Some(p.stage);
            job.status.stage_progress = p.fraction.clamp(0.0, 1.0);
        })
    };
    let trained = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        match rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .thread_name(|i| format!("retrain-{i}"))
            .build()
        {
            Ok(pool) => pool.install(|| {
                let outcome = crate::learn::train(config, &progress, cancel)?;
                let gate = gate(state, model, config, &outcome.model, &progress, cancel)?;
                Ok((outcome, gate))
            }),
            Err(e) => Err(LearnError::Data(format!(
                "cannot start the training pool: {e}"
            ))),
        }
    }));
    let ending = match trained {
        _ if jobs.lease_lost(id) => {
            let ttl_s = jobs.lease.as_ref().map_or(0.0, |l| l.ttl().as_secs_f64());
            let error = LeaseError::Lost { ttl_s }.to_string() + "; nothing was activated";
            Ending::new(JobState::Failed, Some(error))
        }
        // A cancel wins over whatever training returned after it.
        _ if cancel.load(Ordering::Relaxed) => Ending::new(JobState::Cancelled, None),
        Ok(Ok((outcome, gate))) => finish_trained(state, id, model, outcome, gate),
        Ok(Err(LearnError::Cancelled)) => Ending::new(JobState::Cancelled, None),
        Ok(Err(e)) => Ending::new(JobState::Failed, Some(e.to_string())),
        Err(_) => {
            tracing::error!(job = %id, "training panicked");
            let error = "training panicked; see the server log".to_string();
            Ending::new(JobState::Failed, Some(error))
        }
    };
    // Counted before the final state is published: a client that sees the state and then reads
    // /metrics finds the job counted.
    state.metrics.observe_job(ending.state.name());
    jobs.update(id, |job| {
        job.status.state = ending.state;
        job.status.error = ending.error.clone();
        job.status.activated = ending.activated;
        job.status.finished_at = Some(now_rfc3339());
        job.status.elapsed_s = job.started.elapsed().as_secs_f64();
        job.status.cancel_requested = job.cancel.load(Ordering::Relaxed);
    });
    // The final record first, then the lease: a replica that finds the lease gone reads it.
    jobs.persist(id);
    if let Some(lease) = &jobs.lease {
        lease.release(id);
    }
    tracing::info!(job = %id, state = ending.state.name(), "retrain job finished");
}

/// Scores the trained model (and the target's active one, if any) on fresh runs of its recipe.
fn gate(
    state: &Arc<AppState>,
    target: &ModelName,
    config: &TrainingConfig,
    challenger: &DiagnosisModel,
    progress: &(dyn Fn(Progress) + Sync),
    cancel: &AtomicBool,
) -> Result<GateReport, LearnError> {
    let policy = state.jobs.gate;
    // Recordings cannot be simulated afresh, and a healthy-only model has no crack classes to
    // score on the gate's runs: both are gated by their held-out figure.
    if config.recordings.is_some() || config.healthy_only.is_some() {
        return Ok(policy.judge_held_out(challenger.version(), challenger.held_out_accuracy()));
    }
    let step = |fraction: f64| {
        progress(Progress {
            stage: Stage::Gating,
            fraction,
        })
    };
    step(0.0);
    // As many runs per class as the recipe holds out, and at least four.
    let runs_per_class = config.held_out_runs_per_class().max(4);
    let runs = GateRuns::simulate(config, runs_per_class, &|f| step(0.8 * f), cancel)?;
    let new = runs.score(challenger, cancel)?;
    step(0.9);
    let old = match state.model(target) {
        Ok(active) => Some(runs.score(&active.model, cancel)?),
        Err(_) => None,
    };
    step(1.0);
    Ok(policy.judge(runs.len(), new, old))
}

/// How a job ended, published in one update when everything else is done.
struct Ending {
    state: JobState,
    error: Option<String>,
    activated: bool,
}

impl Ending {
    fn new(state: JobState, error: Option<String>) -> Self {
        Self {
            state,
            error,
            activated: false,
        }
    }
}

/// Saves the trained model as a new version of `target` and activates it if it passes the gate.
fn finish_trained(
    state: &Arc<AppState>,
    id: &str,
    target: &ModelName,
    outcome: TrainOutcome,
    gate: GateReport,
) -> Ending {
    let jobs = &state.jobs;
    let TrainOutcome { model, report } = outcome;
    let accuracy = model.held_out_accuracy();
    let version = model.version().to_string();
    let report = serde_json::to_value(&report).ok();
    let passed = gate.passed;
    let failed = gate.failed.join("; ");
    jobs.update(id, |job| {
        job.status.held_out_accuracy = Some(accuracy);
        job.status.report = report;
        job.status.gate = Some(gate);
        job.status.stage = Some(Stage::Done);
        job.status.stage_progress = 1.0;
    });
    if let Err(e) = state.store.registry(target).save(&model) {
        tracing::error!(job = %id, error = %e, "cannot save the trained model");
        let error = format!("the trained model could not be saved: {e}");
        return Ending::new(JobState::Failed, Some(error));
    }
    jobs.update(id, |job| job.status.model_version = Some(version.clone()));
    if !passed {
        let error = format!(
            "the gate refused it ({failed}); the model is saved as version {version} of \
             `{target}` but not activated (POST /admin/models/{version}/activate?model={target} \
             to use it anyway)"
        );
        return Ending::new(JobState::Rejected, Some(error));
    }
    // Shutdown cancels the job; a model finished after that is saved but not switched to.
    if state.is_draining() {
        let error = "the server shut down before activation".to_string();
        return Ending::new(JobState::Cancelled, Some(error));
    }
    match state.activate_trained(target, model) {
        Ok(()) => Ending {
            state: JobState::Succeeded,
            error: None,
            activated: true,
        },
        Err(e) => {
            tracing::error!(job = %id, error = %e, "cannot activate the trained model");
            let error = format!("the trained model could not be activated: {e}");
            Ending::new(JobState::Failed, Some(error))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_dataset_becomes_the_recordings_of_the_training_config() {
        let manifest = PathBuf::from("/models/datasets/x/manifest.toml");
        let config = training_config(TrainingConfig::default(), Some(manifest.clone()));
        assert_eq!(config.recordings.map(|r| r.manifest), Some(manifest));
        let synthetic = training_config(TrainingConfig::default(), None);
        assert_eq!(synthetic, TrainingConfig::default());
    }
}
