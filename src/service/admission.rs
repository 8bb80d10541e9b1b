//! What gets in: a cap on requests in flight, and the worker pools for CPU-bound work.
//!
//! Diagnosis and simulation are CPU work (tens of microseconds to seconds). Run on the async
//! runtime they would stall every other connection, so they go to a [`WorkerPool`]: a fixed set
//! of OS threads fed through a channel. Requests beyond the threads wait in the channel, but only
//! `queue` of them: the next one is answered 429 at once. A bounded queue keeps latency bounded
//! under overload instead of letting every client time out together (text-embeddings-inference
//! does the same).
//!
//! Why not `spawn_blocking`: tokio's blocking pool starts a new thread whenever no idle one is
//! ready at that instant, so thousands of short jobs a second leave dozens of threads alive,
//! each with its own malloc arena and its own copy of the feature scratch buffers: resident
//! memory crept up by megabytes a minute under load. A fixed pool keeps both the thread count
//! and the caches warm and constant.

use std::sync::mpsc;
use std::sync::{Arc, Mutex};

use axum::extract::{Request, State};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use tokio::sync::{oneshot, Semaphore};

use super::{AppError, AppState};

type Job = Box<dyn FnOnce() + Send>;

/// Work that was admitted but did not hand back its result (a bug or a dying process: a 500).
#[derive(Debug, thiserror::Error)]
pub enum WorkerError {
    /// The pool's threads are gone.
    #[error("the {0} have stopped")]
    Stopped(&'static str),
    /// The job panicked on its worker.
    #[error("a job of the {0} panicked")]
    Panicked(&'static str),
    /// A file task on tokio's blocking pool failed.
    #[error("file task failed: {0}")]
    FileTask(#[from] tokio::task::JoinError),
}

/// A fixed pool of threads for CPU-bound work, with a bounded queue in front.
#[derive(Debug)]
pub struct WorkerPool {
    /// Tickets: running plus waiting requests.
    admitted: Arc<Semaphore>,
    admitted_capacity: usize,
    jobs: Mutex<mpsc::Sender<Job>>,
}

impl WorkerPool {
    /// Starts `workers` threads named `<name>-<i>` with room for `queue` waiting jobs. The
    /// threads end when the pool is dropped.
    pub fn new(name: &str, workers: usize, queue: usize) -> Self {
        let (sender, receiver) = mpsc::channel::<Job>();
        let receiver = Arc::new(Mutex::new(receiver));
        for i in 0..workers {
            let receiver = receiver.clone();
            let spawned = std::thread::Builder::new()
                .name(format!("{name}-{i}"))
                .spawn(move || loop {
                    // The lock is held only while waiting for the next job, not while running it.
                    let next = receiver.lock().unwrap_or_else(|p| p.into_inner()).recv();
                    match next {
                        // A panic inside the job drops its result sender; the request gets a 500.
                        Ok(job) => {
                            let _ = std::panic::catch_unwind(std::panic::AssertUnwindSafe(job));
                        }
                        Err(_) => break,
                    }
                });
            if let Err(e) = spawned {
                tracing::error!(error = %e, "cannot start a worker thread");
            }
        }
        let admitted_capacity = workers + queue;
        Self {
            admitted: Arc::new(Semaphore::new(admitted_capacity)),
            admitted_capacity,
            jobs: Mutex::new(sender),
        }
    }

    /// Requests admitted now (computing or waiting).
    pub fn admitted(&self) -> usize {
        self.admitted_capacity - self.admitted.available_permits()
    }

    /// Runs `work` on a worker thread; 429 at once if the queue is full.
    ///
    /// The admission ticket moves into the job, so a request that times out or disconnects
    /// while its work runs still counts until the work ends. A job whose request is gone before
    /// it starts is skipped.
    pub async fn run<T, F>(&self, what: &'static str, work: F) -> Result<T, AppError>
    where
        F: FnOnce() -> T + Send + 'static,
        T: Send + 'static,
    {
        let ticket = self
            .admitted
            .clone()
            .try_acquire_owned()
            .map_err(|_| AppError::Overloaded { what })?;
        let (reply, result) = oneshot::channel();
        let job: Job = Box::new(move || {
            let _ticket = ticket;
            if !reply.is_closed() {
                let _ = reply.send(work());
            }
        });
        self.jobs
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .send(job)
            .map_err(|_| WorkerError::Stopped(what))?;
        result.await.map_err(|_| WorkerError::Panicked(what).into())
    }
}

/// Runs file-system work (registry, datasets) on tokio's blocking pool.
///
/// Admin file work is rare and waits on the disk, not the CPU, so the thread growth that keeps
/// diagnoses off `spawn_blocking` (see the module note) does not arise here.
pub async fn blocking<T: Send + 'static>(
    work: impl FnOnce() -> Result<T, AppError> + Send + 'static,
) -> Result<T, AppError> {
    tokio::task::spawn_blocking(work)
        .await
        .map_err(WorkerError::FileTask)?
}

/// Requests in flight over all routes.
#[derive(Debug)]
pub struct InFlight {
    permits: Arc<Semaphore>,
    capacity: usize,
}

impl InFlight {
    /// A cap of `capacity` requests.
    pub fn new(capacity: usize) -> Self {
        Self {
            permits: Arc::new(Semaphore::new(capacity)),
            capacity,
        }
    }

    /// Requests being served now.
    pub fn current(&self) -> usize {
        self.capacity - self.permits.available_permits()
    }
}

/// Middleware: answers 503 at once when `max_in_flight` requests are already being served.
pub async fn limit_in_flight(
    State(state): State<Arc<AppState>>,
    request: Request,
    next: Next,
) -> Response {
    let Ok(_permit) = state.in_flight.permits.clone().try_acquire_owned() else {
        return AppError::AtCapacity {
            limit: state.in_flight.capacity,
        }
        .into_response();
    };
    next.run(request).await
}

#[cfg(test)]
mod tests {
    use super::*;

    async fn until(mut done: impl FnMut() -> bool) {
        while !done() {
            tokio::time::sleep(std::time::Duration::from_millis(1)).await;
        }
    }

    #[tokio::test]
    async fn a_full_queue_is_answered_429_at_once_and_permits_come_back() {
        let gate = Arc::new(WorkerPool::new("test", 1, 1));
        let (release, hold) = std::sync::mpsc::channel::<()>();
        let g = gate.clone();
        let running = tokio::spawn(async move { g.run("test", move || hold.recv().is_ok()).await });
        until(|| gate.admitted() == 1).await;
        let g = gate.clone();
        let waiting = tokio::spawn(async move { g.run("test", || true).await });
        until(|| gate.admitted() == 2).await;
        let refused = gate.run("test", || true).await;
        assert!(matches!(
            refused,
            Err(AppError::Overloaded { what: "test" })
        ));
        release.send(()).unwrap();
        assert!(running.await.unwrap().unwrap());
        assert!(waiting.await.unwrap().unwrap());
        // The worker releases its admission just after handing back the result, so wait (bounded)
        // for the count to return to zero rather than reading it at once.
        tokio::time::timeout(
            std::time::Duration::from_secs(5),
            until(|| gate.admitted() == 0),
        )
        .await
        .expect("every admission is released");
    }
}
