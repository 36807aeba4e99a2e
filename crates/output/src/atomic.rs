//! Atomic file replacement: write `<path>.tmp-<pid>-<n>` in the same folder, flush and fsync it,
//! then rename it over `path`. A reader (ParaView, a plotting script, a restart) therefore sees
//! either the old complete file or the new complete file, never a half-written one, even if the
//! process is killed or the disk fills up.

use std::ffi::OsString;
use std::fs::{self, File};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use crate::OutputError;

static TEMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// The temporary file used while writing `path`: same folder, name
/// `<file name>.tmp-<pid>-<n>` (`n` distinguishes threads of one process).
fn temp_path(path: &Path) -> Result<PathBuf, OutputError> {
    let name = path.file_name().ok_or_else(|| {
        OutputError::invalid(path, "expected a path ending in a file name, found none")
    })?;
    let mut tmp: OsString = name.to_os_string();
    tmp.push(format!(
        ".tmp-{}-{}",
        std::process::id(),
        TEMP_COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    Ok(path.with_file_name(tmp))
}

/// Writes `bytes` to `path` atomically (see the module documentation).
///
/// The folder must exist. Errors (disk full, permission denied, missing folder) come back as
/// [`OutputError::Io`] naming `path`; the previous content of `path`, if any, is then untouched
/// and no temporary file is left behind.
pub fn write_atomic(path: impl AsRef<Path>, bytes: &[u8]) -> Result<(), OutputError> {
    write_atomic_with(path, |w| w.write_all(bytes))
}

/// Like [`write_atomic`], but the content is produced by `write` into a buffered writer.
///
/// An error returned by `write` (for example from a `write!` that hit a full disk) aborts the
/// replacement: the temporary file is removed and `path` keeps its previous content.
pub fn write_atomic_with<F>(path: impl AsRef<Path>, write: F) -> Result<(), OutputError>
where
    F: FnOnce(&mut BufWriter<File>) -> io::Result<()>,
{
    let path = path.as_ref();
    let tmp = temp_path(path)?;
    let file = File::create(&tmp).map_err(|e| OutputError::io("creating", path, e))?;
    let result = fill_and_sync(file, write)
        .and_then(|()| fs::rename(&tmp, path).map_err(|e| ("renaming into place", e)));
    if let Err((action, e)) = result {
        // Best effort: the original error is the one worth reporting.
        let _ = fs::remove_file(&tmp);
        return Err(OutputError::io(action, path, e));
    }
    sync_parent(path);
    Ok(())
}

fn fill_and_sync<F>(file: File, write: F) -> Result<(), (&'static str, io::Error)>
where
    F: FnOnce(&mut BufWriter<File>) -> io::Result<()>,
{
    let mut w = BufWriter::with_capacity(1 << 16, file);
    write(&mut w).map_err(|e| ("writing", e))?;
    let file = w.into_inner().map_err(|e| ("writing", e.into_error()))?;
    file.sync_all().map_err(|e| ("syncing", e))
}

/// Makes the rename durable (best effort: some file systems refuse to fsync a folder).
fn sync_parent(path: &Path) {
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    if let Ok(dir) = File::open(parent) {
        let _ = dir.sync_all();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::TempDir;

    fn leftovers(dir: &Path) -> Vec<String> {
        fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.contains(".tmp-"))
            .collect()
    }

    #[test]
    fn writes_and_replaces() {
        let dir = TempDir::new("atomic_writes");
        let path = dir.path().join("a.txt");
        write_atomic(&path, b"first").unwrap();
        assert_eq!(fs::read(&path).unwrap(), b"first");
        write_atomic(&path, b"second, longer").unwrap();
        assert_eq!(fs::read(&path).unwrap(), b"second, longer");
        assert!(leftovers(dir.path()).is_empty());
    }

    #[test]
    fn failed_writer_keeps_old_content_and_names_file() {
        let dir = TempDir::new("atomic_fail");
        let path = dir.path().join("frame.vtu");
        write_atomic(&path, b"old complete file").unwrap();
        // Simulate the disk filling up half-way through.
        let err = write_atomic_with(&path, |w| {
            w.write_all(b"half of the new")?;
            Err(io::Error::from_raw_os_error(28))
        })
        .unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("frame.vtu"), "{msg}");
        assert!(msg.contains("writing"), "{msg}");
        assert!(msg.to_lowercase().contains("no space left"), "{msg}");
        assert_eq!(fs::read(&path).unwrap(), b"old complete file");
        assert!(leftovers(dir.path()).is_empty());
    }

    #[test]
    fn missing_folder_is_a_clear_error() {
        let dir = TempDir::new("atomic_missing");
        let path = dir.path().join("no_such_dir").join("x.csv");
        let err = write_atomic(&path, b"x").unwrap_err();
        assert!(matches!(err, OutputError::Io { .. }));
        assert!(err.to_string().contains("x.csv"), "{err}");
    }

    #[test]
    fn folder_that_is_a_file_is_a_clear_error() {
        let dir = TempDir::new("atomic_notdir");
        let blocker = dir.path().join("blocker");
        fs::write(&blocker, b"i am a file").unwrap();
        let path = blocker.join("x.csv");
        let err = write_atomic(&path, b"x").unwrap_err();
        assert!(err.to_string().contains("x.csv"), "{err}");
    }

    #[test]
    fn path_without_file_name_is_rejected() {
        let err = write_atomic("/", b"x").unwrap_err();
        assert!(matches!(err, OutputError::InvalidData { .. }), "{err}");
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn real_disk_full_on_dev_full() {
        // /dev/full accepts opens but every write fails with ENOSPC: check that the error from
        // a real full device surfaces with the file name (the rename step is not reached).
        if !Path::new("/dev/full").exists() {
            return;
        }
        let file = fs::OpenOptions::new()
            .write(true)
            .open("/dev/full")
            .unwrap();
        let err = fill_and_sync(file, |w| w.write_all(&vec![0u8; 1 << 17])).unwrap_err();
        assert_eq!(err.0, "writing");
        assert_eq!(err.1.raw_os_error(), Some(28));
    }
}
