//! Model files on disk: [`DiagnosisModel`] read from and written to a path.
//!
//! The learning core turns a model into bytes and back ([`DiagnosisModel::from_bytes`],
//! [`DiagnosisModel::to_bytes`]) and touches no file; the CLI and the service, which own the
//! file system, read and write through this trait, so `DiagnosisModel::load(path)` reads the
//! same everywhere and every write goes through [`crate::atomic_file`]. It lives beside
//! `atomic_file` rather than in `cli` or `service` because both edges use it.

use std::path::Path;

use crate::atomic_file::write_atomic;
use crate::learn::model_file::MAX_MODEL_BYTES;
use crate::learn::{DiagnosisModel, ModelFileError};

/// Reading and writing a model file (bring the trait into scope to call them).
pub trait ModelFileIo: Sized {
    /// Reads and checks a model file.
    fn load(path: &Path) -> Result<Self, ModelFileError>;

    /// Writes the model so that `path` is either the old file or the complete new one.
    fn save_atomic(&self, path: &Path) -> Result<(), ModelFileError>;
}

fn io_error(path: &Path, e: &std::io::Error) -> ModelFileError {
    ModelFileError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
        kind: e.kind(),
    }
}

impl ModelFileIo for DiagnosisModel {
    fn load(path: &Path) -> Result<Self, ModelFileError> {
        let meta = std::fs::metadata(path).map_err(|e| io_error(path, &e))?;
        if meta.len() > MAX_MODEL_BYTES as u64 {
            return Err(ModelFileError::NotAModel(format!(
                "{}: {} bytes is more than the {MAX_MODEL_BYTES} accepted",
                path.display(),
                meta.len()
            )));
        }
        let bytes = std::fs::read(path).map_err(|e| io_error(path, &e))?;
        Self::from_bytes(&bytes)
    }

    fn save_atomic(&self, path: &Path) -> Result<(), ModelFileError> {
        write_atomic(path, &self.to_bytes()).map_err(|e| io_error(path, &e))
    }
}
