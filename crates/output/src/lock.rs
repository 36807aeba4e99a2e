//! Exclusive use of an output folder: two runs writing into the same folder would interleave
//! frames and histories, so a run takes a lock first.
//!
//! The lock is a file `<folder>/.lock`, created with `create_new` (atomic on POSIX and Windows)
//! and holding the owner's process id. A lock whose process is no longer alive (no
//! `/proc/<pid>` on Linux) is stale — left by a run that was killed — and is taken over. The
//! lock file is removed when the [`OutputDir`] is dropped.
//!
//! Limits: where `/proc` is not available every recorded process is taken to be alive (remove
//! the lock file by hand); two processes taking over the same stale lock at the same instant
//! may both succeed.

use std::fs::{self, OpenOptions};
use std::io::{ErrorKind, Write};
use std::path::{Path, PathBuf};

use crate::OutputError;

/// Name of the lock file inside a locked folder.
pub const LOCK_FILE: &str = ".lock";

/// An output folder held exclusively by this process until dropped.
#[derive(Debug)]
pub struct OutputDir {
    path: PathBuf,
    lock_file: PathBuf,
    token: String,
}

/// `true` unless the process is known to be gone.
fn process_alive(pid: u32) -> bool {
    let proc_root = Path::new("/proc");
    if !proc_root.join("self").exists() {
        return true;
    }
    proc_root.join(pid.to_string()).exists()
}

impl OutputDir {
    /// Creates `path` (and its parents) if needed and takes its lock.
    ///
    /// Fails with [`OutputError::Locked`] while another live process — or another `OutputDir`
    /// of this process — holds it.
    pub fn lock(path: impl AsRef<Path>) -> Result<Self, OutputError> {
        let path = path.as_ref().to_path_buf();
        fs::create_dir_all(&path).map_err(|e| OutputError::io("creating folder", &path, e))?;
        let lock_file = path.join(LOCK_FILE);
        let pid = std::process::id();
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos());
        let token = format!("{pid}\n{nanos}\n");
        // Two attempts: the second after removing a stale lock.
        for _ in 0..2 {
            match OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&lock_file)
            {
                Ok(mut f) => {
                    f.write_all(token.as_bytes())
                        .and_then(|()| f.sync_all())
                        .map_err(|e| {
                            let _ = fs::remove_file(&lock_file);
                            OutputError::io("writing lock file", &lock_file, e)
                        })?;
                    return Ok(Self {
                        path,
                        lock_file,
                        token,
                    });
                }
                Err(e) if e.kind() == ErrorKind::AlreadyExists => {
                    let content = fs::read_to_string(&lock_file).unwrap_or_default();
                    let holder = content
                        .lines()
                        .next()
                        .and_then(|l| l.trim().parse::<u32>().ok());
                    match holder {
                        Some(other) if other == pid || process_alive(other) => {
                            return Err(OutputError::Locked {
                                path,
                                lock_file,
                                pid: other,
                            });
                        }
                        // Stale (dead process) or unreadable: take it over.
                        _ => match fs::remove_file(&lock_file) {
                            Ok(()) => {}
                            Err(e) if e.kind() == ErrorKind::NotFound => {}
                            Err(e) => {
                                return Err(OutputError::io(
                                    "removing stale lock file",
                                    &lock_file,
                                    e,
                                ))
                            }
                        },
                    }
                }
                Err(e) => return Err(OutputError::io("creating lock file", &lock_file, e)),
            }
        }
        Err(OutputError::io(
            "creating lock file",
            &lock_file,
            std::io::Error::new(
                ErrorKind::WouldBlock,
                "another process took the lock at the same time",
            ),
        ))
    }

    /// The folder.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// `<folder>/<name>`.
    pub fn join(&self, name: impl AsRef<Path>) -> PathBuf {
        self.path.join(name)
    }

    /// Creates (if needed) and returns the sub-folder `name`, e.g. `frames`.
    pub fn subdir(&self, name: impl AsRef<Path>) -> Result<PathBuf, OutputError> {
        let p = self.path.join(name);
        fs::create_dir_all(&p).map_err(|e| OutputError::io("creating folder", &p, e))?;
        Ok(p)
    }
}

impl Drop for OutputDir {
    fn drop(&mut self) {
        // Remove the lock only if it is still ours.
        if fs::read_to_string(&self.lock_file).is_ok_and(|c| c == self.token) {
            let _ = fs::remove_file(&self.lock_file);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::TempDir;

    #[test]
    fn second_lock_fails_until_first_is_dropped() {
        let dir = TempDir::new("lock");
        let out = dir.path().join("out").join("case");
        let first = OutputDir::lock(&out).unwrap();
        assert!(out.join(LOCK_FILE).exists());
        let content = fs::read_to_string(out.join(LOCK_FILE)).unwrap();
        assert_eq!(
            content.lines().next().unwrap(),
            std::process::id().to_string()
        );
        let err = OutputDir::lock(&out).unwrap_err();
        match &err {
            OutputError::Locked { pid, .. } => assert_eq!(*pid, std::process::id()),
            other => panic!("expected Locked, found {other}"),
        }
        let msg = err.to_string();
        assert!(msg.contains("case") && msg.contains("in use"), "{msg}");
        let frames = first.subdir("frames").unwrap();
        assert!(frames.is_dir());
        assert_eq!(first.join("history.csv"), out.join("history.csv"));
        drop(first);
        assert!(!out.join(LOCK_FILE).exists());
        let again = OutputDir::lock(&out).unwrap();
        drop(again);
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn stale_lock_of_dead_process_is_taken_over() {
        let dir = TempDir::new("lock_stale");
        // A process id that is not alive: spawn a short process and wait for it to exit.
        let mut child = std::process::Command::new("true").spawn().unwrap();
        let dead = child.id();
        child.wait().unwrap();
        assert!(!process_alive(dead));
        fs::write(dir.path().join(LOCK_FILE), format!("{dead}\n0\n")).unwrap();
        let lock = OutputDir::lock(dir.path()).unwrap();
        let content = fs::read_to_string(dir.path().join(LOCK_FILE)).unwrap();
        assert_eq!(
            content.lines().next().unwrap(),
            std::process::id().to_string()
        );
        drop(lock);
        // A garbage lock file is also taken over.
        fs::write(dir.path().join(LOCK_FILE), "not a pid").unwrap();
        drop(OutputDir::lock(dir.path()).unwrap());
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn lock_of_live_process_is_respected() {
        let dir = TempDir::new("lock_live");
        // pid 1 is always alive.
        fs::write(dir.path().join(LOCK_FILE), "1\n0\n").unwrap();
        let err = OutputDir::lock(dir.path()).unwrap_err();
        assert!(matches!(err, OutputError::Locked { pid: 1, .. }), "{err}");
        // Dropping nothing must not remove the other process's lock.
        assert!(dir.path().join(LOCK_FILE).exists());
    }
}
