//! What gets in: a cap on requests in flight, the worker pools for CPU-bound work, and a memory
//! budget for request bodies ([`BodyBudget`]).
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

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};

use axum::extract::{Request, State};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use tokio::sync::{oneshot, OwnedSemaphorePermit, Semaphore};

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

    /// A place among the admitted requests, or 429 at once if the queue is full.
    ///
    /// Taken before the request body is read (see [`Admission`]), so requests that will be
    /// refused never buffer their bodies.
    pub fn admit(&self, what: &'static str) -> Result<Admission<'_>, AppError> {
        let ticket = self
            .admitted
            .clone()
            .try_acquire_owned()
            .map_err(|_| AppError::Overloaded { what })?;
        Ok(Admission {
            pool: self,
            what,
            ticket,
        })
    }

    /// Runs `work` on a worker thread; 429 at once if the queue is full.
    pub async fn run<T, F>(&self, what: &'static str, work: F) -> Result<T, AppError>
    where
        F: FnOnce() -> T + Send + 'static,
        T: Send + 'static,
    {
        self.admit(what)?.run(work).await
    }
}

/// An admitted request: its ticket counts against the queue from before its body is read until
/// its work has ended.
#[derive(Debug)]
pub struct Admission<'a> {
    pool: &'a WorkerPool,
    what: &'static str,
    ticket: OwnedSemaphorePermit,
}

impl Admission<'_> {
    /// Runs `work` on a worker thread.
    ///
    /// The ticket moves into the job, so a request that times out or disconnects while its work
    /// runs still counts until the work ends. A job whose request is gone before it starts is
    /// skipped.
    pub async fn run<T, F>(self, work: F) -> Result<T, AppError>
    where
        F: FnOnce() -> T + Send + 'static,
        T: Send + 'static,
    {
        self.run_cancellable(move |_| work()).await
    }

    /// [`Self::run`] for work that can stop early: `work` gets a flag that is set when this
    /// future is dropped (the request timed out or its client went away) and should check it
    /// between its steps.
    pub async fn run_cancellable<T, F>(self, work: F) -> Result<T, AppError>
    where
        F: FnOnce(&AtomicBool) -> T + Send + 'static,
        T: Send + 'static,
    {
        let cancel = CancelOnDrop(Arc::new(AtomicBool::new(false)));
        let flag = cancel.0.clone();
        let work = move || work(&flag);
        let Self { pool, what, ticket } = self;
        let (reply, result) = oneshot::channel();
        let job: Job = Box::new(move || {
            let _ticket = ticket;
            if !reply.is_closed() {
                let _ = reply.send(work());
            }
        });
        pool.jobs
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .send(job)
            .map_err(|_| WorkerError::Stopped(what))?;
        result.await.map_err(|_| WorkerError::Panicked(what).into())
    }
}

/// The bytes of request bodies buffered at once, over all requests (`--body-buffer-bytes`).
///
/// A request reserves its body's size (its Content-Length, or the body limit when it has none)
/// before reading it and waits while the budget is spent, so a burst of large bodies is held in
/// the clients' sockets instead of in memory. The budget is kept in KiB.
#[derive(Debug)]
pub struct BodyBudget {
    kib: Arc<Semaphore>,
    capacity_kib: usize,
}

/// A body's share of the [`BodyBudget`], given back when dropped.
#[derive(Debug)]
pub struct BodyReservation {
    permit: Option<OwnedSemaphorePermit>,
    kib: Arc<Semaphore>,
    capacity_kib: usize,
}

impl BodyBudget {
    /// A budget of `bytes` (rounded up to KiB).
    pub fn new(bytes: usize) -> Self {
        let capacity_kib = bytes.div_ceil(1024).min(Semaphore::MAX_PERMITS);
        Self {
            kib: Arc::new(Semaphore::new(capacity_kib)),
            capacity_kib,
        }
    }

    /// Waits until `bytes` more fit (at most the whole budget is asked for; the request timeout
    /// bounds the wait).
    pub async fn reserve(&self, bytes: usize) -> BodyReservation {
        let kib = bytes.div_ceil(1024).clamp(1, self.capacity_kib);
        let permit = self
            .kib
            .clone()
            .acquire_many_owned(u32::try_from(kib).unwrap_or(u32::MAX))
            .await
            .ok();
        BodyReservation {
            permit,
            kib: self.kib.clone(),
            capacity_kib: self.capacity_kib,
        }
    }

    /// Bytes reserved now.
    pub fn reserved_bytes(&self) -> usize {
        (self.capacity_kib - self.kib.available_permits()) * 1024
    }
}

impl Drop for BodyReservation {
    fn drop(&mut self) {
        let large = self
            .permit
            .as_ref()
            .is_some_and(|p| p.num_permits() >= 1024);
        drop(self.permit.take());
        if large && self.kib.available_permits() == self.capacity_kib {
            release_free_memory();
        }
    }
}

/// Hands freed heap pages back to the OS once the last large body of a burst is gone.
///
/// glibc's malloc keeps freed memory in its per-thread arenas: after 60 concurrent 15 MB bodies
/// the resident size stayed near its peak while idle (issue 10). `malloc_trim` returns the free
/// pages of every arena; it runs on the worker thread that dropped the last reservation, once
/// per burst, and costs a few milliseconds.
fn release_free_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: malloc_trim only walks the allocator's own free lists; it has no preconditions.
    let _ = unsafe { libc::malloc_trim(0) };
}

/// Allocations from this size up get their own mapping, returned to the OS when freed.
const MMAP_THRESHOLD_BYTES: i32 = 1024 * 1024;

/// Free memory an arena keeps at its top before handing it back to the OS.
const TRIM_THRESHOLD_BYTES: i32 = 8 * 1024 * 1024;

/// Sets the allocator up for large request bodies (call once, before serving).
///
/// glibc raises its mmap threshold after every large free (up to 32 MiB), so from the second
/// large body on, 15 MB buffers come from the arenas and stay there when freed. A fixed
/// threshold keeps every body-sized buffer in its own mapping, unmapped on free; small
/// allocations are unaffected.
///
/// Fixing the mmap threshold also pins the trim threshold at its 128 KiB default, and a
/// diagnosis frees a few hundred kilobytes of buffers per record: every request then shrank
/// its worker's arena and faulted the pages back in on the next one (page faults and TLB
/// shootdowns were a fifth of the server's time under window load). With 8 MiB the arenas keep
/// their working set; the trim after a burst of large bodies (`release_free_memory`) still
/// returns everything free. The build before this setting, under `scripts/load-bench` with and
/// without `GLIBC_TUNABLES=glibc.malloc.trim_threshold=8388608`: 1,704 -> 2,887 windows/s and
/// 180 -> 234 records/s (docs/api.md).
pub fn tune_allocator() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets an allocator parameter; it is called before the server starts.
    unsafe {
        let _ = libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES);
        let _ = libc::mallopt(libc::M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES);
    }
}

/// Sets its flag when dropped: with the future that awaits a job's result.
struct CancelOnDrop(Arc<AtomicBool>);

impl Drop for CancelOnDrop {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Relaxed);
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
///
/// A request on a reserve connection (beyond `--max-connections`) that is not a probe is
/// answered 503 here. The probes (`/health`, `/ready`) are exempt from the cap: they cost nothing, and a liveness probe that
/// fails because diagnoses fill the cap would get a busy but healthy server restarted.
pub async fn limit_in_flight(
    State(state): State<Arc<AppState>>,
    request: Request,
    next: Next,
) -> Response {
    if super::connections::is_probe(&request) {
        return next.run(request).await;
    }
    if request
        .extensions()
        .get::<super::connections::ReserveConnection>()
        .is_some()
    {
        return AppError::TooManyConnections.into_response();
    }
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
    async fn dropping_the_request_sets_the_cancel_flag_of_its_running_work() {
        let pool = WorkerPool::new("test", 1, 0);
        let (started, running) = std::sync::mpsc::channel::<()>();
        let (stopped, seen) = std::sync::mpsc::channel::<bool>();
        let work = pool.admit("test").unwrap().run_cancellable(move |cancel| {
            let _ = started.send(());
            let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
            while !cancel.load(Ordering::Relaxed) && std::time::Instant::now() < deadline {
                std::thread::sleep(std::time::Duration::from_millis(1));
            }
            let _ = stopped.send(cancel.load(Ordering::Relaxed));
        });
        // The request gives up (as the timeout layer does) once the work is running.
        let gave_up = tokio::time::timeout(std::time::Duration::from_millis(200), work).await;
        assert!(gave_up.is_err());
        running.recv().unwrap();
        let cancelled = tokio::task::spawn_blocking(move || {
            seen.recv_timeout(std::time::Duration::from_secs(5))
        })
        .await
        .unwrap();
        assert_eq!(
            cancelled,
            Ok(true),
            "the work saw the flag and stopped early"
        );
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
