//! Retrain jobs on disk, so `GET /admin/jobs/{id}` still answers after a restart.
//!
//! Each job's status is written atomically to `<model dir>/jobs/<id>.json` when it starts and
//! when it ends. At start-up the newest [`KEPT`] are read back (older files are removed); the
//! job table ([`super::jobs`]) decides what a record left `running` by a crash means. Writing
//! history never fails a job: an error is logged and the job goes on. The records are any
//! serde type, so this store knows nothing of jobs beyond their id and submission time.

use std::fs;
use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;
use serde::Serialize;

use crate::atomic_file::{sweep_stale_temps, write_atomic, STALE_TEMP_AGE};

/// Job records kept on disk and in memory.
pub const KEPT: usize = 50;

/// The `jobs/` folder of a model directory.
#[derive(Debug, Clone)]
pub struct JobHistory {
    dir: PathBuf,
}

impl JobHistory {
    /// The history under `model_dir`.
    pub fn new(model_dir: &Path) -> Self {
        Self {
            dir: model_dir.join("jobs"),
        }
    }

    /// Writes `status` as job `id`'s record (atomically; an error is logged, not returned).
    pub fn save<T: Serialize>(&self, id: &str, status: &T) {
        let write = || -> std::io::Result<()> {
            fs::create_dir_all(&self.dir)?;
            let bytes = serde_json::to_vec_pretty(status).map_err(std::io::Error::other)?;
            write_atomic(&self.dir.join(format!("{id}.json")), &bytes)
        };
        if let Err(e) = write() {
            tracing::warn!(job = %id, error = %e, "cannot write the job's history record");
        }
    }

    /// Job `id`'s record, if it is there and parses (`id` must be a UUID: it becomes a path).
    pub fn read<T: DeserializeOwned>(&self, id: &str) -> Option<T> {
        uuid::Uuid::parse_str(id).ok()?;
        let bytes = fs::read(self.dir.join(format!("{id}.json"))).ok()?;
        serde_json::from_slice(&bytes).ok()
    }

    /// Every record that parses, in no order, changing nothing (other replicas' jobs too).
    pub fn read_all<T: DeserializeOwned>(&self) -> Vec<T> {
        let Ok(entries) = fs::read_dir(&self.dir) else {
            return Vec::new();
        };
        entries
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.extension().and_then(|e| e.to_str()) == Some("json"))
            .filter_map(|p| fs::read(p).ok())
            .filter_map(|b| serde_json::from_slice(&b).ok())
            .collect()
    }

    /// The `jobs/` folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The newest [`KEPT`] records by `submitted_at` (RFC 3339 UTC, which sorts as text),
    /// oldest first; older ones and unreadable files are removed.
    pub fn load<T: DeserializeOwned>(&self, submitted_at: impl Fn(&T) -> &str) -> Vec<T> {
        let _ = sweep_stale_temps(&self.dir, STALE_TEMP_AGE);
        let Ok(entries) = fs::read_dir(&self.dir) else {
            return Vec::new();
        };
        let mut jobs: Vec<(PathBuf, T)> = Vec::new();
        for path in entries.flatten().map(|e| e.path()) {
            if path.extension().and_then(|e| e.to_str()) != Some("json") {
                continue;
            }
            match fs::read(&path)
                .ok()
                .and_then(|b| serde_json::from_slice::<T>(&b).ok())
            {
                Some(status) => jobs.push((path, status)),
                None => {
                    tracing::warn!(path = %path.display(), "removing an unreadable job record");
                    let _ = fs::remove_file(&path);
                }
            }
        }
        jobs.sort_by(|a, b| submitted_at(&a.1).cmp(submitted_at(&b.1)));
        let old = jobs.len().saturating_sub(KEPT);
        for (path, _) in jobs.drain(..old) {
            let _ = fs::remove_file(path);
        }
        jobs.into_iter().map(|(_, status)| status).collect()
    }
}
