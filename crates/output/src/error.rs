//! The crate's error type. Every variant that concerns a file names it.

use std::io;
use std::path::{Path, PathBuf};

/// Everything that can go wrong while writing or reading output.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// An operating-system error (disk full, permission denied, missing folder...) while
    /// `action` was being done on `path`.
    #[error("{action} `{path}` failed: {source}")]
    Io {
        /// What was being done, e.g. "writing" or "renaming into place".
        action: &'static str,
        /// The file or folder concerned.
        path: PathBuf,
        /// The underlying error (its message says e.g. "No space left on device").
        #[source]
        source: io::Error,
    },
    /// The data handed in for `path` is not consistent (wrong lengths, bad names...).
    #[error("invalid data for `{path}`: {message}")]
    InvalidData {
        /// The file that was to be written.
        path: PathBuf,
        /// What was expected and what was found.
        message: String,
    },
    /// A file could not be parsed.
    #[error("cannot parse `{path}` at line {line}: {message}")]
    Parse {
        /// The file being read.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What was expected and what was found.
        message: String,
    },
    /// A history file's header is not the expected one.
    #[error("header of `{path}` does not match: expected columns {expected:?}, found {found:?}")]
    HeaderMismatch {
        /// The history file.
        path: PathBuf,
        /// The columns asked for.
        expected: Vec<String>,
        /// The columns found in the file.
        found: Vec<String>,
    },
    /// The output folder is locked by a running process.
    #[error(
        "output folder `{path}` is in use by running process {pid} (lock file `{lock_file}`); \
         wait for it to finish or choose another output folder"
    )]
    Locked {
        /// The output folder.
        path: PathBuf,
        /// The lock file.
        lock_file: PathBuf,
        /// The process id found in the lock file.
        pid: u32,
    },
    /// Rendering a plot failed.
    #[error("cannot draw plot `{path}`: {message}")]
    Plot {
        /// The PNG file.
        path: PathBuf,
        /// The drawing back-end's message.
        message: String,
    },
    /// In-memory data handed to a pure helper (no file involved) is inconsistent.
    #[error("invalid input `{what}`: {message}")]
    InvalidInput {
        /// Which argument, e.g. "fill-time map b".
        what: String,
        /// What was expected and what was found.
        message: String,
    },
}

impl OutputError {
    /// Builds an [`OutputError::Io`].
    pub fn io(action: &'static str, path: impl AsRef<Path>, source: io::Error) -> Self {
        Self::Io {
            action,
            path: path.as_ref().to_path_buf(),
            source,
        }
    }

    /// Builds an [`OutputError::InvalidData`].
    pub fn invalid(path: impl AsRef<Path>, message: impl Into<String>) -> Self {
        Self::InvalidData {
            path: path.as_ref().to_path_buf(),
            message: message.into(),
        }
    }

    /// Builds an [`OutputError::InvalidInput`].
    pub fn input(what: impl Into<String>, message: impl Into<String>) -> Self {
        Self::InvalidInput {
            what: what.into(),
            message: message.into(),
        }
    }
}
