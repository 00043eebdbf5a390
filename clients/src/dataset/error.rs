//! The one error type of the dataset layer.

use std::path::PathBuf;

/// Why a map source could not be turned into samples. Every variant names the file (or the
/// folder) so a broken download is found without a debugger.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    #[error("cannot read {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot decode image {path}: {source}")]
    Image {
        path: PathBuf,
        #[source]
        source: image::ImageError,
    },
    #[error("bad PGM {path}: {reason}")]
    Pgm { path: PathBuf, reason: String },
    #[error("bad map yaml {path}: {reason}")]
    Yaml { path: PathBuf, reason: String },
    #[error("bad R2V annotation {path} line {line}: {reason}")]
    Annotation {
        path: PathBuf,
        line: usize,
        reason: String,
    },
    #[error("bad R2V manifest {path} line {line}: {reason}")]
    Manifest {
        path: PathBuf,
        line: usize,
        reason: String,
    },
    #[error("source folder {path} is missing")]
    MissingSource { path: PathBuf },
    #[error("{path}: {reason}")]
    InvalidMap { path: PathBuf, reason: String },
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
}

impl DatasetError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        DatasetError::Io {
            path: path.into(),
            source,
        }
    }

    pub(crate) fn invalid(path: impl Into<PathBuf>, reason: impl Into<String>) -> Self {
        DatasetError::InvalidMap {
            path: path.into(),
            reason: reason.into(),
        }
    }
}
