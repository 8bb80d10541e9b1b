//! Uploaded labelled recordings ("datasets"), stored under the model directory and named by id in
//! retrain requests. This module is the storage and the checks; `upload` is the HTTP side.
//!
//! ```text
//! <model dir>/datasets/<id>/manifest.toml   the manifest, entries naming the files below
//! <model dir>/datasets/<id>/summary.json    what GET /admin/datasets shows
//! <model dir>/datasets/<id>/<file>.csv      the recordings
//! <model dir>/datasets/.upload-<uuid>/      an upload in progress (a [`Staging`])
//! ```
//! An upload writes into its own staging folder; only when every file is on disk, the manifest
//! parses, every entry has its file and every CSV parses (with the same parser training uses,
//! [`Recording::from_csv`] and [`map_channels`]) is the folder renamed to its id. A failed upload
//! removes its staging folder, and one interrupted by a crash is removed at the next start, so a
//! dataset is either complete or absent.
//!
//! Manifest entries name files by the uploaded file name: an entry's `file` matches the part
//! whose file name is its last path component (so the repository's `data/spectraquest.toml`
//! uploads as it is), and the stored manifest names the bare file.

use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::io::BufReader;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::atomic_file::{sync_dir, write_atomic};
use crate::recordings::{map_channels, Manifest, Recording, RecordingError};

/// Folder of the datasets inside the model directory.
const DATASETS_DIR: &str = "datasets";

/// Prefix of staging folders (uploads in progress).
const STAGING_PREFIX: &str = ".upload-";

/// Prefix of folders being deleted.
const DELETING_PREFIX: &str = ".deleting-";

/// The stored manifest's file name.
pub const MANIFEST_FILE: &str = "manifest.toml";

const SUMMARY_FILE: &str = "summary.json";

/// Longest uploaded file name.
const MAX_FILE_NAME: usize = 128;

/// Why an upload or a dataset operation failed.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// A part's file name that cannot be stored as is.
    #[error(
        "uploaded file name `{0}` is not accepted: a CSV file name (letters, digits, `.`, `_`, \
         `-`, ending in `.csv`, at most {MAX_FILE_NAME} characters)"
    )]
    BadFileName(String),
    /// Two parts (or two manifest entries) with the same file name.
    #[error("file `{0}` appears twice")]
    DuplicateFile(String),
    /// No `manifest` part or field.
    #[error("the upload has no manifest (a part named `manifest`, or a `manifest` field)")]
    NoManifest,
    /// A manifest entry whose file was not uploaded.
    #[error("manifest: recording {entry} names `{file}`, but no uploaded file has that name (uploaded: {uploaded})")]
    NotUploaded {
        /// 1-based entry number.
        entry: usize,
        /// The entry's file name.
        file: String,
        /// The uploaded file names.
        uploaded: String,
    },
    /// An uploaded file the manifest does not list.
    #[error("file `{0}` was uploaded but the manifest does not list it")]
    NotListed(String),
    /// A manifest or CSV that does not parse (names file and line).
    #[error(transparent)]
    Recording(#[from] RecordingError),
    /// No dataset with this id.
    #[error("no dataset with id `{0}`; GET /admin/datasets lists them")]
    Unknown(String),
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

fn io_error(action: &'static str, path: &Path) -> impl FnOnce(std::io::Error) -> DatasetError {
    let path = path.display().to_string();
    move |source| DatasetError::Io {
        action,
        path,
        source,
    }
}

/// One recording of a dataset, as the summary lists it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecordingSummary {
    /// File name.
    pub file: String,
    /// Class label.
    pub label: String,
    /// Operating-condition group, if given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub group: Option<String>,
    /// Sampling rate, if known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sample_rate_hz: Option<f64>,
    /// Data rows.
    pub rows: usize,
    /// Channel names after the manifest's mapping.
    pub channels: Vec<String>,
}

/// What a stored dataset holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DatasetSummary {
    /// Dataset id (a UUID), for `POST /admin/retrain` and `DELETE /admin/datasets/{id}`.
    pub id: String,
    /// Upload time, RFC 3339.
    pub created: String,
    /// Recordings (files).
    pub files: usize,
    /// Data rows over all files.
    pub rows: usize,
    /// Bytes of CSV over all files.
    pub bytes: u64,
    /// Recordings per label.
    pub labels: BTreeMap<String, usize>,
    /// Every recording.
    pub recordings: Vec<RecordingSummary>,
}

/// An upload in progress: its own folder, removed on drop unless committed.
#[derive(Debug)]
pub struct Staging {
    dir: PathBuf,
    files: BTreeSet<String>,
    bytes: u64,
    committed: bool,
}

impl Staging {
    /// Checks an uploaded file name and returns where to write the file.
    pub fn add_file(&mut self, name: &str) -> Result<PathBuf, DatasetError> {
        check_file_name(name)?;
        if !self.files.insert(name.to_string()) {
            return Err(DatasetError::DuplicateFile(name.to_string()));
        }
        Ok(self.dir.join(name))
    }

    /// Counts bytes written.
    pub fn add_bytes(&mut self, n: usize) {
        self.bytes += n as u64;
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        if !self.committed {
            let _ = fs::remove_dir_all(&self.dir);
        }
    }
}

fn check_file_name(name: &str) -> Result<(), DatasetError> {
    let ok = !name.is_empty()
        && name.len() <= MAX_FILE_NAME
        && !name.starts_with('.')
        && name.to_ascii_lowercase().ends_with(".csv")
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'.' | b'_' | b'-'));
    if ok {
        Ok(())
    } else {
        Err(DatasetError::BadFileName(name.chars().take(200).collect()))
    }
}

/// The datasets folder of one model directory.
#[derive(Debug, Clone)]
pub struct DatasetStore {
    dir: PathBuf,
}

impl DatasetStore {
    /// The store under `model_dir` (created on the first upload).
    pub fn new(model_dir: &Path) -> Self {
        Self {
            dir: model_dir.join(DATASETS_DIR),
        }
    }

    /// The datasets folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Removes staging and half-deleted folders left by a crash (at startup), once untouched
    /// for [`crate::atomic_file::STALE_TEMP_AGE`]: a younger one may be another replica's upload.
    pub fn remove_stale_uploads(&self) {
        let Ok(entries) = fs::read_dir(&self.dir) else {
            return;
        };
        for entry in entries.flatten() {
            let name = entry.file_name();
            let name = name.to_string_lossy();
            let stale =
                crate::atomic_file::older_than(&entry.path(), crate::atomic_file::STALE_TEMP_AGE);
            if stale && (name.starts_with(STAGING_PREFIX) || name.starts_with(DELETING_PREFIX)) {
                tracing::info!(path = %entry.path().display(), "removing an interrupted upload");
                let _ = fs::remove_dir_all(entry.path());
            }
        }
    }

    /// Starts an upload in a fresh staging folder.
    pub fn stage(&self) -> Result<Staging, DatasetError> {
        let dir = self
            .dir
            .join(format!("{STAGING_PREFIX}{}", uuid::Uuid::new_v4().simple()));
        fs::create_dir_all(&dir).map_err(io_error("cannot create", &dir))?;
        Ok(Staging {
            dir,
            files: BTreeSet::new(),
            bytes: 0,
            committed: false,
        })
    }

    /// Checks a complete upload (manifest against files, every CSV parsed) and stores it under a
    /// new id. Blocking: reads every file.
    pub fn commit(
        &self,
        mut staging: Staging,
        manifest_text: &str,
    ) -> Result<DatasetSummary, DatasetError> {
        let mut manifest = Manifest::parse(manifest_text, "manifest")?;
        match_files(&mut manifest, &staging.files)?;
        let recordings = read_recordings(&staging.dir, &manifest)?;
        let id = uuid::Uuid::new_v4().to_string();
        let summary = summarise(id.clone(), staging.bytes, recordings);
        let manifest_toml = toml::to_string(&manifest).map_err(|e| DatasetError::Io {
            action: "cannot write the manifest of",
            path: staging.dir.display().to_string(),
            source: std::io::Error::other(e),
        })?;
        write_file(&staging.dir.join(MANIFEST_FILE), manifest_toml.as_bytes())?;
        let summary_json = serde_json::to_vec_pretty(&summary).unwrap_or_default();
        write_file(&staging.dir.join(SUMMARY_FILE), &summary_json)?;
        let target = self.dir.join(&id);
        fs::rename(&staging.dir, &target).map_err(io_error("cannot store", &target))?;
        staging.committed = true;
        // The rename is durable only once the directory entry is.
        let _ = sync_dir(&self.dir);
        tracing::info!(dataset = %id, files = summary.files, rows = summary.rows, "dataset stored");
        Ok(summary)
    }

    fn folder(&self, id: &str) -> Result<PathBuf, DatasetError> {
        // Only ids this store made resolve to a path: a UUID cannot climb out of the folder.
        let valid = uuid::Uuid::parse_str(id).is_ok_and(|u| u.hyphenated().to_string() == id);
        let dir = self.dir.join(id);
        if valid && dir.join(SUMMARY_FILE).exists() {
            Ok(dir)
        } else {
            Err(DatasetError::Unknown(id.chars().take(100).collect()))
        }
    }

    /// The stored manifest of a dataset (what a retrain job trains on).
    pub fn manifest_path(&self, id: &str) -> Result<PathBuf, DatasetError> {
        Ok(self.folder(id)?.join(MANIFEST_FILE))
    }

    /// One dataset's summary.
    pub fn get(&self, id: &str) -> Result<DatasetSummary, DatasetError> {
        let path = self.folder(id)?.join(SUMMARY_FILE);
        let text = fs::read(&path).map_err(io_error("cannot read", &path))?;
        serde_json::from_slice(&text).map_err(|e| DatasetError::Io {
            action: "cannot parse",
            path: path.display().to_string(),
            source: std::io::Error::other(e),
        })
    }

    /// Every dataset, newest first.
    pub fn list(&self) -> Result<Vec<DatasetSummary>, DatasetError> {
        let entries = match fs::read_dir(&self.dir) {
            Ok(entries) => entries,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
            Err(e) => return Err(io_error("cannot list", &self.dir)(e)),
        };
        let mut out: Vec<DatasetSummary> = entries
            .flatten()
            .filter_map(|e| e.file_name().to_str().map(str::to_string))
            .filter(|name| !name.starts_with('.'))
            .filter_map(|id| self.get(&id).ok())
            .collect();
        out.sort_by(|a, b| b.created.cmp(&a.created).then_with(|| a.id.cmp(&b.id)));
        Ok(out)
    }

    /// Removes a dataset (renamed aside first, so it disappears at once and whole).
    pub fn delete(&self, id: &str) -> Result<DatasetSummary, DatasetError> {
        let summary = self.get(id)?;
        let dir = self.folder(id)?;
        let aside = self.dir.join(format!(
            "{DELETING_PREFIX}{}",
            uuid::Uuid::new_v4().simple()
        ));
        fs::rename(&dir, &aside).map_err(io_error("cannot remove", &dir))?;
        fs::remove_dir_all(&aside).map_err(io_error("cannot remove", &aside))?;
        tracing::info!(dataset = %id, "dataset deleted");
        Ok(summary)
    }
}

/// Matches every manifest entry to one uploaded file (by its last path component) and every
/// uploaded file to one entry; the entries are rewritten to name the bare file.
fn match_files(manifest: &mut Manifest, uploaded: &BTreeSet<String>) -> Result<(), DatasetError> {
    let mut listed = BTreeSet::new();
    for (i, entry) in manifest.recordings.iter_mut().enumerate() {
        let file = entry
            .file
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or("")
            .to_string();
        if !uploaded.contains(&file) {
            return Err(DatasetError::NotUploaded {
                entry: i + 1,
                file: entry.file.display().to_string(),
                uploaded: if uploaded.is_empty() {
                    "none".into()
                } else {
                    uploaded.iter().cloned().collect::<Vec<_>>().join(", ")
                },
            });
        }
        if !listed.insert(file.clone()) {
            return Err(DatasetError::DuplicateFile(file));
        }
        entry.file = PathBuf::from(file);
    }
    match uploaded.difference(&listed).next() {
        Some(extra) => Err(DatasetError::NotListed(extra.clone())),
        None => Ok(()),
    }
}

/// Parses every CSV of the staging folder as training will, and says what each holds.
fn read_recordings(dir: &Path, manifest: &Manifest) -> Result<Vec<RecordingSummary>, DatasetError> {
    let mut recordings = Vec::with_capacity(manifest.recordings.len());
    for entry in &manifest.recordings {
        let name = entry.file.display().to_string();
        let path = dir.join(&entry.file);
        let file = fs::File::open(&path).map_err(io_error("cannot open", &path))?;
        let recording = Recording::from_csv(BufReader::new(file), &name)?;
        let rows = recording.len();
        let mapped = map_channels(entry, recording)?;
        recordings.push(RecordingSummary {
            file: name,
            label: mapped.label,
            group: entry.group.clone(),
            sample_rate_hz: entry.sample_rate_hz,
            rows,
            channels: mapped.channel_names,
        });
    }
    Ok(recordings)
}

/// The summary of a dataset of `recordings` (`bytes` of CSV) stored as `id` now.
fn summarise(id: String, bytes: u64, recordings: Vec<RecordingSummary>) -> DatasetSummary {
    let mut labels = BTreeMap::new();
    for r in &recordings {
        *labels.entry(r.label.clone()).or_insert(0) += 1;
    }
    DatasetSummary {
        id,
        created: time::OffsetDateTime::now_utc()
            .format(&time::format_description::well_known::Rfc3339)
            .unwrap_or_default(),
        files: recordings.len(),
        rows: recordings.iter().map(|r| r.rows).sum(),
        bytes,
        labels,
        recordings,
    }
}

/// A file of the dataset, whole and durable before the folder is renamed into place.
fn write_file(path: &Path, bytes: &[u8]) -> Result<(), DatasetError> {
    write_atomic(path, bytes).map_err(io_error("cannot write", path))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn store(name: &str) -> DatasetStore {
        let dir = std::env::temp_dir().join(format!(
            "gearbox-datasets-{name}-{}",
            uuid::Uuid::new_v4().simple()
        ));
        DatasetStore::new(&dir)
    }

    fn staged(store: &DatasetStore, files: &[(&str, &str)]) -> Staging {
        let mut staging = store.stage().unwrap();
        for (name, text) in files {
            let path = staging.add_file(name).unwrap();
            fs::write(path, text).unwrap();
            staging.add_bytes(text.len());
        }
        staging
    }

    const MANIFEST: &str = "[[recordings]]\nfile = \"../x/h.csv\"\nlabel = \"healthy\"\n\
                            [[recordings]]\nfile = \"b.csv\"\nlabel = \"broken\"\ngroup = \"g\"\n";

    #[test]
    fn a_complete_upload_is_stored_listed_and_deleted() {
        let store = store("roundtrip");
        let staging = staged(
            &store,
            &[("h.csv", "a,b\n1,2\n3,4\n"), ("b.csv", "a,b\n5,6\n")],
        );
        let summary = store.commit(staging, MANIFEST).unwrap();
        assert_eq!((summary.files, summary.rows), (2, 3));
        assert_eq!(summary.labels["healthy"], 1);
        let manifest = Manifest::load(&store.manifest_path(&summary.id).unwrap()).unwrap();
        assert_eq!(manifest.recordings[0].file, PathBuf::from("h.csv"));
        assert_eq!(manifest.read_all().unwrap().len(), 2);
        assert_eq!(store.list().unwrap(), vec![summary.clone()]);
        store.delete(&summary.id).unwrap();
        assert!(store.list().unwrap().is_empty());
        assert!(matches!(
            store.get(&summary.id),
            Err(DatasetError::Unknown(_))
        ));
        let _ = fs::remove_dir_all(store.dir().parent().unwrap());
    }

    #[test]
    fn a_bad_upload_leaves_nothing_behind_and_names_file_and_line() {
        let store = store("bad");
        let staging = staged(
            &store,
            &[("h.csv", "a,b\n1,2\n3\n"), ("b.csv", "a,b\n5,6\n")],
        );
        let error = store.commit(staging, MANIFEST).unwrap_err();
        assert_eq!(error.to_string(), "h.csv:3: 1 fields, the header has 2");
        let leftovers: Vec<_> = fs::read_dir(store.dir()).unwrap().flatten().collect();
        assert!(leftovers.is_empty(), "{leftovers:?}");
        let staging = staged(&store, &[("h.csv", "a,b\n1,2\n")]);
        assert!(matches!(
            store.commit(staging, MANIFEST),
            Err(DatasetError::NotUploaded { entry: 2, .. })
        ));
        let mut staging = store.stage().unwrap();
        assert!(matches!(
            staging.add_file("../evil.csv"),
            Err(DatasetError::BadFileName(_))
        ));
        assert!(matches!(
            staging.add_file("manifest.toml"),
            Err(DatasetError::BadFileName(_))
        ));
        assert!(store.manifest_path("../../etc").is_err());
        let _ = fs::remove_dir_all(store.dir().parent().unwrap());
    }
}
