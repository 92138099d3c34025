//! The one error type of the library: every failure names the file it came from and, where known, the line.

use std::path::{Path, PathBuf};

/// Why loading a scene, reading rays or writing an image failed.
///
/// `Display` gives one line, `FILE:LINE: message` (or `FILE: message` when no line is known), so the CLI can print
/// it as it is.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file could not be opened, read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What the operating system said.
        #[source]
        source: std::io::Error,
    },
    /// A file's contents are malformed or describe something raystream rejects.
    #[error("{}{}: {message}", path.display(), line.map(|l| format!(":{l}")).unwrap_or_default())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The 1-based line, where known.
        line: Option<usize>,
        /// What is wrong, without the file name.
        message: String,
    },
    /// A setting given through the library or the command line is out of range.
    #[error("{0}")]
    Setting(String),
}

impl Error {
    /// An [`Error::Invalid`] for `path`, with no line.
    pub fn invalid(path: impl AsRef<Path>, message: impl Into<String>) -> Self {
        Error::Invalid { path: path.as_ref().to_path_buf(), line: None, message: message.into() }
    }

    /// An [`Error::Invalid`] for `path` at 1-based `line`.
    pub fn at_line(path: impl AsRef<Path>, line: usize, message: impl Into<String>) -> Self {
        Error::Invalid { path: path.as_ref().to_path_buf(), line: Some(line), message: message.into() }
    }

    /// An [`Error::Io`] for `path`.
    pub fn io(path: impl AsRef<Path>, source: std::io::Error) -> Self {
        Error::Io { path: path.as_ref().to_path_buf(), source }
    }
}

/// The library's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;
