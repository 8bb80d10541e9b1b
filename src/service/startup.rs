//! Start-up check that the model directory can be written, before the server says it is ready.
//!
//! A retrain or an upload writes into the model directory only at its end, so an unwritable
//! directory (a volume mounted root-owned, a read-only mount) would otherwise let the server start
//! ready and fail the first retrain minutes later with "Permission denied". The check writes and
//! removes a probe file in the directory and in every folder below it, the way a retrain writes
//! (temporary file, fsync, rename: [`crate::atomic_file`]), so what passes here passes there. It
//! runs only when the admin API is on: without it nothing writes there, and a read-only model
//! directory is a valid deployment.

use std::fs;
use std::io;
use std::path::{Path, PathBuf};

use crate::atomic_file;

/// Name of the probe file (a crash between write and removal leaves it; it holds nothing).
const PROBE_FILE: &str = ".write-probe";

/// The model directory, or a folder in it, cannot be written.
#[derive(Debug, thiserror::Error)]
#[error(
    "the model directory is not writable: {path}: {source} (the admin API writes retrained \
     models and uploads there; give the server's user write access, e.g. chown the volume to \
     the image's 10001:10001, or unset the admin token to serve read-only)"
)]
pub struct UnwritableModelDir {
    /// The directory that failed.
    pub path: String,
    /// The OS error.
    pub source: io::Error,
}

/// Creates `model_dir` if it is missing and checks that it and every folder in it can be written.
pub fn check_model_dir_writable(model_dir: &Path) -> Result<(), UnwritableModelDir> {
    let fail = |path: &Path, source| UnwritableModelDir {
        path: path.display().to_string(),
        source,
    };
    fs::create_dir_all(model_dir).map_err(|e| fail(model_dir, e))?;
    let mut pending: Vec<PathBuf> = vec![model_dir.to_path_buf()];
    while let Some(dir) = pending.pop() {
        // Named per process: replicas starting together on one store must not remove each
        // other's probe.
        let probe = dir.join(format!("{PROBE_FILE}-{}", std::process::id()));
        atomic_file::write_atomic(&probe, b"")
            .and_then(|()| fs::remove_file(&probe))
            .map_err(|e| fail(&dir, e))?;
        for entry in fs::read_dir(&dir).map_err(|e| fail(&dir, e))? {
            let entry = entry.map_err(|e| fail(&dir, e))?;
            // Symlinked folders are not followed: a loop would never end.
            if entry.file_type().map_err(|e| fail(&dir, e))?.is_dir() {
                pending.push(entry.path());
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("gearbox-startup-{name}-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        dir
    }

    #[test]
    fn creates_a_missing_directory_and_leaves_no_probe() {
        let dir = scratch("missing").join("models");
        check_model_dir_writable(&dir).unwrap();
        assert!(dir.is_dir());
        assert_eq!(fs::read_dir(&dir).unwrap().count(), 0);
    }

    #[test]
    fn a_path_that_cannot_be_a_directory_is_named() {
        // Permission bits do not stop root, who runs the tests here; a file where the directory
        // should be fails for every user (the container test covers the unwritable volume).
        let parent = scratch("file");
        fs::create_dir_all(&parent).unwrap();
        let file = parent.join("models");
        fs::write(&file, b"not a directory").unwrap();
        let err = check_model_dir_writable(&file.join("inner")).unwrap_err();
        assert!(err.path.ends_with("inner"), "{err}");
        assert!(err.to_string().contains("not writable"), "{err}");
    }
}
