//! Named models: the service keeps several models side by side (the synthetic `default`, one per
//! plant, the bundled `spectraquest`), each with its own registry of versions and its own active
//! pointer.
//!
//! ```text
//! <model dir>/
//!   active, versions/            the registry of `default` (the layout of the first version)
//!   named/<name>/active          the registry of every other name
//!   named/<name>/versions/
//!   spectraquest.model           a bundled model: serves its name until that name has a pointer
//! ```
//! `default` keeps the top-level layout so a model directory written before names existed keeps
//! working. A name is letters, digits, `_` and `-` (at most 64), so it is always a safe single
//! path component.
//!
//! What serves a name when its registry has no `active` pointer: for `default` the model compiled
//! into the binary; for a bundled name its file at the top of the model directory, read at
//! startup, or without one the copy compiled into the binary. A bundled file that is there but
//! does not load (a checksum mismatch, a truncation) stops startup with its path and the reason,
//! as a corrupt active version does: served without it, the name would silently be missing.
//! The repository's `models/` is the default model directory, so `cargo run --release -- serve`
//! on a fresh clone serves the bundled models committed there.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use super::registry::{ModelRegistry, RegistryError, MODEL_EXTENSION, VERSIONS_DIR};
use crate::learn::DiagnosisModel;
use crate::model_io::ModelFileIo;

/// The name used when a request names no model.
pub const DEFAULT_MODEL: &str = "default";

/// Models shipped beside the binary as `<model dir>/<name>.model`, served without a pointer.
pub const BUNDLED_MODELS: &[&str] = &["spectraquest"];

/// The bundled models compiled into the binary, served when the model directory has no file of
/// that name, so a fresh model directory (a container volume) still serves them.
const EMBEDDED_BUNDLED: &[(&str, &[u8])] = &[(
    "spectraquest",
    include_bytes!("../../models/spectraquest.model"),
)];

/// The compiled-in bundled model of this name, parsed and checked once per process (listings
/// ask for it on every call).
fn embedded_bundled(name: &str) -> Option<&'static Result<DiagnosisModel, String>> {
    static PARSED: std::sync::OnceLock<Vec<Result<DiagnosisModel, String>>> =
        std::sync::OnceLock::new();
    let parsed = PARSED.get_or_init(|| {
        EMBEDDED_BUNDLED
            .iter()
            .map(|(_, bytes)| DiagnosisModel::from_bytes(bytes).map_err(|e| e.to_string()))
            .collect()
    });
    EMBEDDED_BUNDLED
        .iter()
        .position(|(n, _)| *n == name)
        .map(|i| &parsed[i])
}

/// Folder of the registries of names other than `default`.
const NAMED_DIR: &str = "named";

/// Longest model name.
pub const MAX_NAME_LEN: usize = 64;

/// A checked model name: 1 to 64 letters, digits, `_` or `-`.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(into = "String", try_from = "String")]
pub struct ModelName(String);

impl From<ModelName> for String {
    fn from(name: ModelName) -> String {
        name.0
    }
}

impl TryFrom<String> for ModelName {
    type Error = BadModelName;

    fn try_from(text: String) -> Result<Self, BadModelName> {
        Self::parse(&text)
    }
}

/// A string that cannot be a model name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{0}` is not a model name (letters, digits, `_` and `-`, 1 to {MAX_NAME_LEN} characters)")]
pub struct BadModelName(pub String);

/// A model name no model is served under.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("no model named `{name}` is served; served: {}", list(served))]
pub struct UnknownModel {
    /// The name asked for.
    pub name: ModelName,
    /// The names served now.
    pub served: Vec<ModelName>,
}

fn list(names: &[ModelName]) -> String {
    let names: Vec<&str> = names.iter().map(ModelName::as_str).collect();
    names.join(", ")
}

impl ModelName {
    /// Checks `text`.
    pub fn parse(text: &str) -> Result<Self, BadModelName> {
        let ok = !text.is_empty()
            && text.len() <= MAX_NAME_LEN
            && text
                .bytes()
                .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'_' | b'-'));
        if ok {
            Ok(Self(text.to_string()))
        } else {
            Err(BadModelName(text.chars().take(100).collect()))
        }
    }

    /// `default`.
    pub fn default_name() -> Self {
        Self(DEFAULT_MODEL.to_string())
    }

    /// The name.
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// True for `default`.
    pub fn is_default(&self) -> bool {
        self.0 == DEFAULT_MODEL
    }
}

impl std::fmt::Display for ModelName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// The `?model=NAME` query parameter of the routes that take a model name (`default` without).
#[derive(Debug, Clone, Default, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelQuery {
    /// The model name.
    pub model: Option<String>,
}

/// Where the active model came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ModelSource {
    /// A version file in the model directory.
    Registry,
    /// The default model compiled into the binary.
    Embedded,
    /// A bundled model file at the top of the model directory (`<name>.model`).
    Bundled,
}

impl ModelSource {
    /// The serialised name.
    pub fn name(self) -> &'static str {
        match self {
            ModelSource::Registry => "registry",
            ModelSource::Embedded => "embedded",
            ModelSource::Bundled => "bundled",
        }
    }
}

/// A model in service, with where it came from.
#[derive(Debug)]
pub struct ActiveModel {
    /// The model.
    pub model: DiagnosisModel,
    /// Registry, embedded or bundled.
    pub source: ModelSource,
}

/// The models in service, by name. Swapped as a whole (see `AppState::activate`).
pub type ModelTable = BTreeMap<ModelName, Arc<ActiveModel>>;

/// Name and version of a model, and where it comes from.
#[derive(Debug, Clone, Serialize)]
pub struct ModelSummary {
    /// The model's own name (from its file).
    pub name: String,
    /// Its version.
    pub version: String,
    /// Registry, embedded or bundled.
    pub source: ModelSource,
}

impl ModelSummary {
    /// Summary of a model from `source`.
    pub fn of(model: &DiagnosisModel, source: ModelSource) -> Self {
        Self {
            name: model.name().to_string(),
            version: model.version().to_string(),
            source,
        }
    }
}

/// The model directory, seen as registries by name.
#[derive(Debug, Clone)]
pub struct ModelStore {
    dir: PathBuf,
}

impl ModelStore {
    /// The store in `dir` (created on the first write).
    pub fn new(dir: &Path) -> Self {
        Self {
            dir: dir.to_path_buf(),
        }
    }

    /// The model directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The registry of `name`.
    pub fn registry(&self, name: &ModelName) -> ModelRegistry {
        if name.is_default() {
            ModelRegistry::new(&self.dir)
        } else {
            ModelRegistry::new(&self.dir.join(NAMED_DIR).join(name.as_str()))
        }
    }

    /// Where a bundled model's file would be; `None` for a name that is not bundled.
    fn bundled_path(&self, name: &ModelName) -> Option<PathBuf> {
        BUNDLED_MODELS
            .contains(&name.as_str())
            .then(|| self.dir.join(format!("{name}.{MODEL_EXTENSION}")))
    }

    /// What serves `name` without a pointer: the embedded default for `default`, the bundled
    /// file for a bundled name (a warning, and `None`, if it is corrupt).
    pub fn fallback(&self, name: &ModelName) -> Option<(DiagnosisModel, ModelSource)> {
        self.load_fallback(name).unwrap_or_else(|e| {
            tracing::warn!(model = %name, error = %e, "bundled model not served");
            None
        })
    }

    /// [`Self::fallback`] without the warnings (for listings).
    pub fn fallback_quiet(&self, name: &ModelName) -> Option<(DiagnosisModel, ModelSource)> {
        self.load_fallback(name).ok().flatten()
    }

    /// The fallback of `name`, or why a bundled file that is there does not load.
    fn load_fallback(
        &self,
        name: &ModelName,
    ) -> Result<Option<(DiagnosisModel, ModelSource)>, RegistryError> {
        if name.is_default() {
            return Ok(Some((crate::learn::default_model(), ModelSource::Embedded)));
        }
        let Some(path) = self.bundled_path(name) else {
            return Ok(None);
        };
        if !path.exists() {
            // Not in this model directory (a container's volume, say): the copy compiled in.
            return match embedded_bundled(name.as_str()) {
                None => Ok(None),
                Some(Ok(model)) => Ok(Some((model.clone(), ModelSource::Embedded))),
                Some(Err(e)) => {
                    tracing::warn!(model = %name, error = %e, "embedded bundled model cannot be loaded; not served");
                    Ok(None)
                }
            };
        }
        match DiagnosisModel::load(&path) {
            Ok(model) => Ok(Some((model, ModelSource::Bundled))),
            Err(source) => Err(RegistryError::CorruptBundled {
                path: path.display().to_string(),
                source,
            }),
        }
    }

    /// Removes the temporary files a writer killed mid-write left in the registries (older
    /// than [`crate::atomic_file::STALE_TEMP_AGE`]: a younger one may be another replica's write) (the
    /// model directory, `versions/`, `named/*/` and their `versions/`); returns how many.
    /// A directory that cannot be swept is a warning: serving does not depend on it.
    pub fn sweep_stale_temps(&self) -> usize {
        let mut dirs = vec![self.dir.clone()];
        if let Ok(entries) = std::fs::read_dir(self.dir.join(NAMED_DIR)) {
            dirs.extend(entries.flatten().map(|e| e.path()).filter(|p| p.is_dir()));
        }
        let mut removed = 0;
        for dir in dirs {
            for d in [dir.join(VERSIONS_DIR), dir] {
                match crate::atomic_file::sweep_stale_temps(&d, crate::atomic_file::STALE_TEMP_AGE)
                {
                    Ok(n) => removed += n,
                    Err(e) => {
                        tracing::warn!(dir = %d.display(), error = %e, "cannot sweep stale temporary files")
                    }
                }
            }
        }
        if removed > 0 {
            tracing::info!(removed, dir = %self.dir.display(), "removed stale temporary files left by an interrupted write");
        }
        removed
    }

    /// Every name with a registry or a bundled model: `default` first, then the others sorted.
    pub fn names(&self) -> Vec<ModelName> {
        let mut names = vec![ModelName::default_name()];
        names.extend(
            BUNDLED_MODELS
                .iter()
                .filter_map(|n| ModelName::parse(n).ok()),
        );
        if let Ok(entries) = std::fs::read_dir(self.dir.join(NAMED_DIR)) {
            names.extend(
                entries
                    .flatten()
                    .filter(|e| e.path().is_dir())
                    .filter_map(|e| {
                        e.file_name()
                            .to_str()
                            .and_then(|n| ModelName::parse(n).ok())
                    }),
            );
        }
        names.sort_by(|a, b| (!a.is_default(), a).cmp(&(!b.is_default(), b)));
        names.dedup();
        names
    }

    /// The models to serve at startup: each name's active version, or its fallback.
    ///
    /// A pointer that names a missing or corrupt file is an error for every name (see
    /// `AppState::new`), and so is a bundled file that is there but does not load (its
    /// checksum, say); a name with neither pointer nor fallback is not served.
    pub fn load_all(&self) -> Result<ModelTable, RegistryError> {
        let mut table = ModelTable::new();
        for name in self.names() {
            let served = match self.registry(&name).load_active()? {
                Some(model) => Some((model, ModelSource::Registry)),
                None => self.load_fallback(&name)?,
            };
            if let Some((model, source)) = served {
                let (file_name, version) = (model.name(), model.version());
                match source {
                    ModelSource::Embedded => tracing::warn!(
                        model = %name,
                        name = file_name,
                        version,
                        dir = %self.dir.display(),
                        "no active model in the model directory; serving the embedded default model"
                    ),
                    _ => tracing::info!(
                        model = %name,
                        name = file_name,
                        version,
                        source = source.name(),
                        "loaded model"
                    ),
                }
                table.insert(name, Arc::new(ActiveModel { model, source }));
            }
        }
        Ok(table)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_single_safe_path_components() {
        for good in ["default", "plant-7", "line_2", "A", &"x".repeat(64)] {
            assert!(ModelName::parse(good).is_ok(), "{good}");
        }
        for bad in ["", "..", "a/b", "a.b", "a b", "ü", &"x".repeat(65)] {
            assert!(ModelName::parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn default_keeps_the_top_level_layout_and_others_live_under_named() {
        let store = ModelStore::new(Path::new("/m"));
        let default = store.registry(&ModelName::default_name());
        assert_eq!(default.dir(), Path::new("/m"));
        let plant = store.registry(&ModelName::parse("plant-7").unwrap());
        assert_eq!(plant.dir(), Path::new("/m/named/plant-7"));
    }
}
