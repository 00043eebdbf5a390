//! Errors of the model core. They name the tensor, the file or the index at fault so that a
//! caller can fix a checkpoint or a request without reading our code.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("cannot read {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("invalid config.json ({path}): {message}")]
    Config { path: PathBuf, message: String },
    #[error("checkpoint is missing tensor `{name}` (expected shape {expected:?})")]
    MissingTensor { name: String, expected: Vec<usize> },
    #[error("tensor `{name}` has shape {actual:?}, expected {expected:?}")]
    ShapeMismatch {
        name: String,
        expected: Vec<usize>,
        actual: Vec<usize>,
    },
    #[error("visible patch index {index} is out of range (the model has {num_patches} patches, 0..{num_patches})")]
    VisibleOutOfRange { index: usize, num_patches: usize },
    #[error("visible patch index {index} is repeated")]
    VisibleRepeated { index: usize },
    #[error("input has {got} images but {visible} visible sets were given")]
    BatchMismatch { got: usize, visible: usize },
    #[error("input shape {actual:?} does not fit the model: expected (batch, {channels}, {size}, {size})")]
    InputShape {
        actual: Vec<usize>,
        channels: usize,
        size: usize,
    },
    #[error("invalid argument: {0}")]
    Invalid(String),
    #[error(transparent)]
    Candle(#[from] candle_core::Error),
}

pub type Result<T> = std::result::Result<T, ModelError>;
