//! Files that are either the old version or the complete new one, never half of each.
//!
//! Model files, registry pointers and dataset manifests are all written the same way: a temporary
//! file beside the target (same directory, so the rename cannot cross file systems), fsync, rename
//! over the target, fsync of the directory (the rename is durable only once the directory entry
//! is). A crash between the steps leaves at most a temporary file, which [`sweep_stale_temps`]
//! removes at the next start. This is the one place in the crate that does it.

use std::fs;
use std::io::{self, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Every temporary file this module makes has a name that starts with `.` and contains this, so
/// a sweep can recognise them and nothing else.
pub const TEMP_MARKER: &str = ".tmp-";

/// Writes `bytes` to `path` atomically and durably (temp file, fsync, rename, directory fsync).
///
/// On failure the temporary file is removed and the error names the step's path; `path` itself is
/// left as it was.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> io::Result<()> {
    let dir = parent_dir(path);
    let file_name = path
        .file_name()
        .ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "not a file path"))?;
    let temp = dir.join(temp_name(&file_name.to_string_lossy()));
    let result = write_then_rename(&temp, path, &dir, bytes);
    if result.is_err() {
        let _ = fs::remove_file(&temp);
    }
    result
}

/// Makes `dir`'s entries durable (after a rename into or out of it).
pub fn sync_dir(dir: &Path) -> io::Result<()> {
    fs::File::open(dir)?.sync_all()
}

/// A temporary file older than this was left by a killed writer (a write takes seconds); a
/// younger one may be another process's write in progress (replicas share a model store).
pub const STALE_TEMP_AGE: std::time::Duration = std::time::Duration::from_secs(600);

/// True if `path` was last modified longer than `age` ago.
pub fn older_than(path: &Path, age: std::time::Duration) -> bool {
    fs::metadata(path)
        .and_then(|m| m.modified())
        .ok()
        .and_then(|t| t.elapsed().ok())
        .is_some_and(|elapsed| elapsed >= age)
}

/// Removes the temporary files a killed writer left directly in `dir` (names made by this
/// module, last modified at least `min_age` ago), and returns how many it removed. A missing
/// directory holds none.
pub fn sweep_stale_temps(dir: &Path, min_age: std::time::Duration) -> io::Result<usize> {
    let entries = match fs::read_dir(dir) {
        Ok(entries) => entries,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(0),
        Err(e) => return Err(e),
    };
    let mut removed = 0;
    for entry in entries {
        let entry = entry?;
        let name = entry.file_name();
        let name = name.to_string_lossy();
        if is_temp_name(&name) && entry.file_type()?.is_file() && older_than(&entry.path(), min_age)
        {
            fs::remove_file(entry.path())?;
            removed += 1;
        }
    }
    Ok(removed)
}

/// Whether `name` is one of this module's temporary file names.
pub fn is_temp_name(name: &str) -> bool {
    name.starts_with('.') && name.contains(TEMP_MARKER)
}

fn write_then_rename(temp: &Path, path: &Path, dir: &Path, bytes: &[u8]) -> io::Result<()> {
    let mut file = fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(temp)
        .map_err(|e| at(temp, e))?;
    file.write_all(bytes).map_err(|e| at(temp, e))?;
    file.sync_all().map_err(|e| at(temp, e))?;
    drop(file);
    fs::rename(temp, path).map_err(|e| at(path, e))?;
    sync_dir(dir).map_err(|e| at(dir, e))
}

/// Keeps the OS error's kind (so callers can tell a full disk from a missing directory) and adds
/// the path to its message.
fn at(path: &Path, e: io::Error) -> io::Error {
    io::Error::new(e.kind(), format!("{}: {e}", path.display()))
}

fn parent_dir(path: &Path) -> PathBuf {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// Unique within the process (counter) and across processes (pid), so two writers of one target
/// never share a temporary file.
fn temp_name(file_name: &str) -> String {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    format!(".{file_name}{TEMP_MARKER}{}-{n}", std::process::id())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!(
            "gearbox-atomic-{name}-{}-{}",
            std::process::id(),
            temp_name("x")
        ));
        fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn replaces_whole_file_and_leaves_no_temp() {
        let dir = scratch("replace");
        let target = dir.join("model.bin");
        write_atomic(&target, b"old contents").unwrap();
        write_atomic(&target, b"new").unwrap();
        assert_eq!(fs::read(&target).unwrap(), b"new");
        let names: Vec<_> = fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names.len(), 1, "{names:?}");
    }

    #[test]
    fn failure_keeps_old_file_and_kind() {
        let dir = scratch("fail");
        let missing = dir.join("no-such-dir").join("f");
        let err = write_atomic(&missing, b"x").unwrap_err();
        assert_eq!(err.kind(), io::ErrorKind::NotFound);
        assert!(err.to_string().contains("no-such-dir"), "{err}");
    }

    #[test]
    fn sweep_removes_only_temps() {
        let dir = scratch("sweep");
        fs::write(dir.join(temp_name("model.bin")), b"half").unwrap();
        fs::write(dir.join("model.bin"), b"whole").unwrap();
        fs::write(dir.join(".hidden"), b"keep").unwrap();
        // Young: perhaps another process's write in progress.
        assert_eq!(sweep_stale_temps(&dir, STALE_TEMP_AGE).unwrap(), 0);
        assert_eq!(sweep_stale_temps(&dir, Duration::ZERO).unwrap(), 1);
        assert_eq!(sweep_stale_temps(&dir, Duration::ZERO).unwrap(), 0);
        assert!(dir.join("model.bin").exists() && dir.join(".hidden").exists());
        assert_eq!(
            sweep_stale_temps(&dir.join("absent"), Duration::ZERO).unwrap(),
            0
        );
    }
}
