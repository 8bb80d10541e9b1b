//! The retrain lease: which replica's job trains now, in the model store, so that replicas
//! sharing one store run one job at a time between them.
//!
//! ```text
//! <model dir>/jobs/
//!   lease              {job, replica, heartbeat_unix_ms, ttl_ms}: the running job's claim
//!   lease.lock         held for the few microseconds of a read-check-write of `lease`
//!   <id>.cancel        a cancel asked for through another replica (the owner's heartbeat reads it)
//! ```
//! A lease is live until `heartbeat + ttl`; the owner renews it every third of the ttl. A replica
//! that dies leaves a lease that expires, and the next replica to look reads its job as failed
//! (nothing of it was activated: activation is a job's last step, after its final record).
//! Every change of `lease` is a read-check-write under `lease.lock` (created with `O_EXCL`, which
//! local file systems and NFS v3+ honour), so two replicas can never both take a free or an expired
//! lease, and an owner that was stalled past its expiry learns at its next renewal that it lost
//! the lease (its job is then cancelled). Expiry compares wall clocks of different machines: the
//! replicas' clocks must agree to well within the ttl (NTP does that to milliseconds).

use std::fs;
use std::io::ErrorKind;
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};

use crate::atomic_file::{older_than, write_atomic};

/// A `lease.lock` older than this was left by a process killed inside the lock: removed.
const STALE_LOCK: Duration = Duration::from_secs(5);

/// How long to wait for `lease.lock` before giving up.
const LOCK_WAIT: Duration = Duration::from_secs(3);

/// The running job's claim, as stored.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct LeaseRecord {
    /// The job holding the lease.
    pub job: String,
    /// The replica running it.
    pub replica: String,
    /// Its last renewal, milliseconds since the Unix epoch.
    pub heartbeat_unix_ms: u64,
    /// How long after the last renewal the lease lapses.
    pub ttl_ms: u64,
}

impl LeaseRecord {
    /// True until the lease lapses at `heartbeat + ttl`.
    pub fn is_live(&self, now_unix_ms: u64) -> bool {
        now_unix_ms < self.heartbeat_unix_ms.saturating_add(self.ttl_ms)
    }
}

/// Why a lease operation did not succeed.
#[derive(Debug, thiserror::Error)]
pub enum LeaseError {
    /// Another job holds a live lease.
    #[error("job {job} holds the retrain lease (on replica {replica})")]
    Held {
        /// That job.
        job: String,
        /// Its replica.
        replica: String,
    },
    /// The lease is no longer this job's (it lapsed and was taken, or removed).
    #[error("the job lost its retrain lease (it lapsed: the replica stalled for longer than the lease's {ttl_s} s)")]
    Lost {
        /// The ttl, for the message.
        ttl_s: f64,
    },
    /// The store could not be read or written.
    #[error("the retrain lease in the model store cannot be {action}: {source}")]
    Io {
        /// What was being done.
        action: &'static str,
        /// The OS error.
        source: std::io::Error,
    },
}

/// The lease of one model store, seen from one replica.
#[derive(Debug, Clone)]
pub struct JobLease {
    dir: PathBuf,
    replica: String,
    ttl: Duration,
}

/// Milliseconds since the Unix epoch now.
pub fn now_unix_ms() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_millis()).unwrap_or(u64::MAX))
}

impl JobLease {
    /// The lease in `jobs_dir`, held by `replica` for `ttl` after each renewal.
    pub fn new(jobs_dir: &Path, replica: &str, ttl: Duration) -> Self {
        Self {
            dir: jobs_dir.to_path_buf(),
            replica: replica.to_string(),
            ttl,
        }
    }

    /// This replica's name.
    pub fn replica(&self) -> &str {
        &self.replica
    }

    /// How long a lease lasts after a renewal.
    pub fn ttl(&self) -> Duration {
        self.ttl
    }

    fn lease_path(&self) -> PathBuf {
        self.dir.join("lease")
    }

    fn cancel_path(&self, job: &str) -> PathBuf {
        self.dir.join(format!("{job}.cancel"))
    }

    /// The lease as stored, live or not (`None` without one or if it does not parse).
    pub fn current(&self) -> Option<LeaseRecord> {
        fs::read(self.lease_path())
            .ok()
            .and_then(|bytes| serde_json::from_slice(&bytes).ok())
    }

    /// The job holding a live lease, if any.
    pub fn live_job(&self) -> Option<LeaseRecord> {
        self.current().filter(|l| l.is_live(now_unix_ms()))
    }

    /// Takes the lease for `job`: refused while another job's lease is live, unless `stale`
    /// says that lease is over (this replica's job that has ended and not yet released it).
    pub fn acquire(
        &self,
        job: &str,
        stale: impl Fn(&LeaseRecord) -> bool,
    ) -> Result<(), LeaseError> {
        self.locked(|| match self.live_job() {
            Some(held) if held.job != job && !stale(&held) => Err(LeaseError::Held {
                job: held.job,
                replica: held.replica,
            }),
            _ => self.write(job),
        })
    }

    /// Renews `job`'s lease; [`LeaseError::Lost`] if it is no longer `job`'s.
    pub fn renew(&self, job: &str) -> Result<(), LeaseError> {
        self.locked(|| match self.current() {
            Some(held) if held.job == job && held.replica == self.replica => self.write(job),
            _ => Err(LeaseError::Lost {
                ttl_s: self.ttl.as_secs_f64(),
            }),
        })
    }

    /// Gives `job`'s lease up (nothing if it holds none) and forgets any cancel asked for it.
    pub fn release(&self, job: &str) {
        let released = self.locked(|| match self.current() {
            Some(held) if held.job == job => {
                fs::remove_file(self.lease_path()).map_err(|source| LeaseError::Io {
                    action: "removed",
                    source,
                })
            }
            _ => Ok(()),
        });
        if let Err(e) = released {
            tracing::warn!(job, error = %e, "cannot release the retrain lease; it lapses on its own");
        }
        let _ = fs::remove_file(self.cancel_path(job));
    }

    /// Asks the replica running `job` to cancel it (it reads this at its next renewal).
    pub fn request_cancel(&self, job: &str) -> Result<(), LeaseError> {
        write_atomic(&self.cancel_path(job), b"cancel\n").map_err(|source| LeaseError::Io {
            action: "written",
            source,
        })
    }

    /// True if a cancel was asked for `job` through any replica.
    pub fn cancel_requested(&self, job: &str) -> bool {
        self.cancel_path(job).exists()
    }

    fn write(&self, job: &str) -> Result<(), LeaseError> {
        let record = LeaseRecord {
            job: job.to_string(),
            replica: self.replica.clone(),
            heartbeat_unix_ms: now_unix_ms(),
            ttl_ms: u64::try_from(self.ttl.as_millis()).unwrap_or(u64::MAX),
        };
        let bytes = serde_json::to_vec(&record).map_err(|e| LeaseError::Io {
            action: "written",
            source: std::io::Error::other(e),
        })?;
        write_atomic(&self.lease_path(), &bytes).map_err(|source| LeaseError::Io {
            action: "written",
            source,
        })
    }

    /// Runs `f` holding `lease.lock`.
    fn locked<T>(&self, f: impl FnOnce() -> Result<T, LeaseError>) -> Result<T, LeaseError> {
        let io = |action| move |source| LeaseError::Io { action, source };
        fs::create_dir_all(&self.dir).map_err(io("created"))?;
        let lock = self.dir.join("lease.lock");
        let started = std::time::Instant::now();
        loop {
            match fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&lock)
            {
                Ok(_) => break,
                Err(e) if e.kind() == ErrorKind::AlreadyExists => {
                    if older_than(&lock, STALE_LOCK) {
                        let _ = fs::remove_file(&lock);
                        continue;
                    }
                    if started.elapsed() > LOCK_WAIT {
                        return Err(io("locked")(e));
                    }
                    std::thread::sleep(Duration::from_millis(2));
                }
                Err(e) => return Err(io("locked")(e)),
            }
        }
        let result = f();
        let _ = fs::remove_file(&lock);
        result
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!(
            "gearbox-lease-{name}-{}",
            uuid::Uuid::new_v4().simple()
        ));
        fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn one_job_at_a_time_and_a_lapsed_lease_is_free() {
        let dir = scratch("one");
        let a = JobLease::new(&dir, "a", Duration::from_millis(200));
        let b = JobLease::new(&dir, "b", Duration::from_millis(200));
        a.acquire("job-1", |_| false).unwrap();
        match b.acquire("job-2", |_| false) {
            Err(LeaseError::Held { job, replica }) => {
                assert_eq!((job, replica), ("job-1".into(), "a".into()))
            }
            other => panic!("{other:?}"),
        }
        a.renew("job-1").unwrap();
        std::thread::sleep(Duration::from_millis(250));
        assert!(a.live_job().is_none());
        b.acquire("job-2", |_| false).unwrap();
        // The stalled owner finds out at its next renewal.
        assert!(matches!(a.renew("job-1"), Err(LeaseError::Lost { .. })));
        // Releasing a lease one does not hold leaves it.
        a.release("job-1");
        assert_eq!(b.live_job().map(|l| l.job), Some("job-2".into()));
        b.release("job-2");
        assert!(b.current().is_none());
        fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn an_ended_job_of_this_replica_does_not_hold_the_next_one_off() {
        let dir = scratch("ended");
        let a = JobLease::new(&dir, "a", Duration::from_secs(10));
        a.acquire("job-1", |_| false).unwrap();
        // job-1 has published its end but not released yet: its replica may start job-2.
        a.acquire("job-2", |held| held.replica == "a" && held.job == "job-1")
            .unwrap();
        assert_eq!(a.live_job().map(|l| l.job), Some("job-2".into()));
        // job-1's late release leaves job-2's lease.
        a.release("job-1");
        assert_eq!(a.live_job().map(|l| l.job), Some("job-2".into()));
        fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn racing_replicas_never_both_hold_the_lease() {
        let dir = scratch("race");
        let won: Vec<bool> = std::thread::scope(|s| {
            let handles: Vec<_> = (0..8)
                .map(|i| {
                    let dir = dir.clone();
                    s.spawn(move || {
                        JobLease::new(&dir, &format!("r{i}"), Duration::from_secs(10))
                            .acquire(&format!("job-{i}"), |_| false)
                            .is_ok()
                    })
                })
                .collect();
            handles.into_iter().map(|h| h.join().unwrap()).collect()
        });
        assert_eq!(won.iter().filter(|w| **w).count(), 1, "{won:?}");
        fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn a_lock_left_by_a_killed_process_is_broken() {
        let dir = scratch("stale");
        let lock = dir.join("lease.lock");
        fs::write(&lock, "").unwrap();
        let old = SystemTime::now() - Duration::from_secs(60);
        fs::File::options()
            .write(true)
            .open(&lock)
            .unwrap()
            .set_modified(old)
            .unwrap();
        JobLease::new(&dir, "a", Duration::from_secs(10))
            .acquire("job-1", |_| false)
            .unwrap();
        assert!(!lock.exists());
        fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn a_cancel_asked_elsewhere_is_seen_and_cleared_on_release() {
        let dir = scratch("cancel");
        let a = JobLease::new(&dir, "a", Duration::from_secs(10));
        let b = JobLease::new(&dir, "b", Duration::from_secs(10));
        a.acquire("job-1", |_| false).unwrap();
        assert!(!a.cancel_requested("job-1"));
        b.request_cancel("job-1").unwrap();
        assert!(a.cancel_requested("job-1"));
        a.release("job-1");
        assert!(!a.cancel_requested("job-1"));
        fs::remove_dir_all(dir).unwrap();
    }
}
