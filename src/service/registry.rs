//! The model registry on disk: one file per version and a pointer to the active one.
//!
//! ```text
//! <model dir>/
//!   active                     the active version's name and a newline (written atomically)
//!   versions/<version>.model   one DiagnosisModel each (written by DiagnosisModel::save_atomic)
//! ```
//! The versions live in their own folder so that other files in the model directory (the
//! repository's `models/` holds `default.model` and the configuration that trained it) are
//! never mistaken for versions.
//! Both are written with [`crate::atomic_file`] (temporary file, fsync, rename, directory fsync),
//! so a crash leaves either the old file or the new one. The pointer is what survives a restart; the in-memory
//! swap is done by the caller after the pointer is on disk.

use std::fs;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::atomic_file::write_atomic;
use crate::learn::{DiagnosisModel, ModelFileError};
use crate::model_io::ModelFileIo;

/// Extension of model version files.
pub const MODEL_EXTENSION: &str = "model";

/// Name of the pointer file.
const ACTIVE_FILE: &str = "active";

/// Folder of the version files.
pub const VERSIONS_DIR: &str = "versions";

/// Why a registry operation failed.
#[derive(Debug, thiserror::Error)]
pub enum RegistryError {
    /// A version name that cannot be a file name.
    #[error("`{0}` is not a model version (letters, digits, `.`, `_` and `-`, at most 128)")]
    BadVersion(String),
    /// No file for this version (the message names no server path: it goes to clients).
    #[error("no model version `{version}` in this model's registry (GET /admin/models lists the versions)")]
    UnknownVersion {
        /// The version asked for.
        version: String,
    },
    /// A version file holds another version than its name says (a file copied over another).
    #[error(
        "model file {path} holds version `{inside}`, not `{version}`: it was copied or \
             renamed over another version's file; restore `{version}` or save the model under \
             its own name"
    )]
    VersionMismatch {
        /// The file.
        path: String,
        /// The version its name says.
        version: String,
        /// The version inside it.
        inside: String,
    },
    /// A bundled model file that is present but does not load: served silently without it, a
    /// plant would get answers from whatever else the name falls back to, so startup stops.
    #[error(
        "bundled model file {path} cannot be loaded: {source}; replace it with a good copy, \
             or remove it to serve the copy compiled into the binary"
    )]
    CorruptBundled {
        /// The file.
        path: String,
        /// What is wrong with it.
        source: ModelFileError,
    },
    /// The file exists but is not a valid model.
    #[error("model file {path} cannot be loaded: {source}")]
    Corrupt {
        /// The file.
        path: String,
        /// What is wrong with it.
        source: ModelFileError,
    },
    /// A model file could not be written (the disk, not the model).
    #[error("cannot write model file {path}: {source}")]
    Write {
        /// The file.
        path: String,
        /// The OS error, with its kind.
        source: ModelFileError,
    },
    /// A file system operation failed.
    #[error("{action} {path}: {source}")]
    Io {
        /// What was being done.
        action: &'static str,
        /// The file.
        path: String,
        /// The OS error.
        source: std::io::Error,
    },
}

/// One version on disk, as `GET /admin/models` lists it.
#[derive(Debug, Clone, Serialize)]
pub struct VersionEntry {
    /// The version name.
    pub version: String,
    /// The model name inside the file, if it loads.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// Held-out accuracy recorded at training, if the file loads.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub held_out_accuracy: Option<f64>,
    /// File size.
    pub size_bytes: u64,
    /// Last modification, RFC 3339.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub modified: Option<String>,
    /// True for the version the pointer names.
    pub active: bool,
    /// Why the file does not load, if it does not.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

/// The registry in one directory.
#[derive(Debug, Clone)]
pub struct ModelRegistry {
    dir: PathBuf,
}

/// Checks that `version` is safe as a file name (no separators, no leading dot).
pub fn check_version(version: &str) -> Result<(), RegistryError> {
    let ok = !version.is_empty()
        && version.len() <= 128
        && !version.starts_with('.')
        && version
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'.' | b'_' | b'-'));
    if ok {
        Ok(())
    } else {
        Err(RegistryError::BadVersion(version.to_string()))
    }
}

fn io_error(action: &'static str, path: &Path) -> impl FnOnce(std::io::Error) -> RegistryError {
    let path = path.display().to_string();
    move |source| RegistryError::Io {
        action,
        path,
        source,
    }
}

impl ModelRegistry {
    /// The registry in `dir` (created on the first write).
    pub fn new(dir: &Path) -> Self {
        Self {
            dir: dir.to_path_buf(),
        }
    }

    /// The model directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Path of a version's file.
    pub fn path_of(&self, version: &str) -> Result<PathBuf, RegistryError> {
        check_version(version)?;
        Ok(self
            .dir
            .join(VERSIONS_DIR)
            .join(format!("{version}.{MODEL_EXTENSION}")))
    }

    /// The version the pointer names, if there is a pointer.
    pub fn active_version(&self) -> Result<Option<String>, RegistryError> {
        let path = self.dir.join(ACTIVE_FILE);
        match fs::read_to_string(&path) {
            Ok(text) => {
                let version = text.trim().to_string();
                check_version(&version)?;
                Ok(Some(version))
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(io_error("cannot read", &path)(e)),
        }
    }

    /// Loads the model the pointer names; `None` without a pointer.
    pub fn load_active(&self) -> Result<Option<DiagnosisModel>, RegistryError> {
        match self.active_version()? {
            Some(version) => self.load(&version).map(Some),
            None => Ok(None),
        }
    }

    /// Loads one version.
    pub fn load(&self, version: &str) -> Result<DiagnosisModel, RegistryError> {
        let path = self.path_of(version)?;
        if !path.exists() {
            return Err(RegistryError::UnknownVersion {
                version: version.to_string(),
            });
        }
        let model = DiagnosisModel::load(&path).map_err(|source| RegistryError::Corrupt {
            path: path.display().to_string(),
            source,
        })?;
        // The file name is what the pointer and the API say; the version inside is what
        // /diagnose reports. They must agree, or answers carry a version nobody activated.
        if model.version() != version {
            return Err(RegistryError::VersionMismatch {
                path: path.display().to_string(),
                version: version.to_string(),
                inside: model.version().to_string(),
            });
        }
        Ok(model)
    }

    /// True if a file for `version` exists.
    pub fn contains(&self, version: &str) -> bool {
        self.path_of(version).is_ok_and(|p| p.exists())
    }

    /// Writes `model` as the file of its version (atomically; an existing file is replaced).
    pub fn save(&self, model: &DiagnosisModel) -> Result<PathBuf, RegistryError> {
        let path = self.path_of(model.version())?;
        let versions = self.dir.join(VERSIONS_DIR);
        fs::create_dir_all(&versions).map_err(io_error("cannot create", &versions))?;
        // A failed write is the disk's (full, read-only), never the model's: not `Corrupt`.
        model
            .save_atomic(&path)
            .map_err(|source| RegistryError::Write {
                path: path.display().to_string(),
                source,
            })?;
        Ok(path)
    }

    /// Points `active` at `version` (written by [`write_atomic`]).
    pub fn set_active(&self, version: &str) -> Result<(), RegistryError> {
        check_version(version)?;
        fs::create_dir_all(&self.dir).map_err(io_error("cannot create", &self.dir))?;
        let target = self.dir.join(ACTIVE_FILE);
        write_atomic(&target, format!("{version}\n").as_bytes())
            .map_err(io_error("cannot write", &target))
    }

    /// Every version file, newest first, with what its file says about it.
    pub fn list(&self) -> Result<Vec<VersionEntry>, RegistryError> {
        let active = self.active_version().ok().flatten();
        let versions = self.dir.join(VERSIONS_DIR);
        let entries = match fs::read_dir(&versions) {
            Ok(entries) => entries,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
            Err(e) => return Err(io_error("cannot list", &versions)(e)),
        };
        let mut out = Vec::new();
        for entry in entries.flatten() {
            let path = entry.path();
            let Some(version) = path
                .file_name()
                .and_then(|n| n.to_str())
                .and_then(|n| n.strip_suffix(&format!(".{MODEL_EXTENSION}")))
                .filter(|v| check_version(v).is_ok())
                .map(str::to_string)
            else {
                continue;
            };
            let meta = entry.metadata().ok();
            let modified = meta
                .as_ref()
                .and_then(|m| m.modified().ok())
                .map(time::OffsetDateTime::from);
            let (name, held_out_accuracy, error) = match DiagnosisModel::load(&path) {
                Ok(model) if model.version() != version => (
                    Some(model.name().to_string()),
                    None,
                    Some(format!(
                        "the file holds version `{}`, not `{version}`",
                        model.version()
                    )),
                ),
                Ok(model) => (
                    Some(model.name().to_string()),
                    Some(model.held_out_accuracy()),
                    None,
                ),
                Err(e) => (None, None, Some(e.to_string())),
            };
            out.push((
                modified,
                VersionEntry {
                    active: active.as_deref() == Some(version.as_str()),
                    version,
                    name,
                    held_out_accuracy,
                    size_bytes: meta.map_or(0, |m| m.len()),
                    modified: modified.and_then(|t| {
                        t.format(&time::format_description::well_known::Rfc3339)
                            .ok()
                    }),
                    error,
                },
            ));
        }
        out.sort_by(|a, b| b.0.cmp(&a.0).then_with(|| a.1.version.cmp(&b.1.version)));
        Ok(out.into_iter().map(|(_, e)| e).collect())
    }
}
