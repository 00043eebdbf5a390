//! The one error type of the training layer. Variants name the file, the tensor or the option at
//! fault, so a bad checkpoint or a bad command line is fixed without reading the trainer.

use std::path::PathBuf;

use mapmae::model::ModelError;

#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error("cannot access {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("bad trainer state {path}: {message}")]
    State { path: PathBuf, message: String },
    #[error("checkpoint {path} lacks tensor `{name}`")]
    MissingTensor { path: PathBuf, name: String },
    #[error("tensor `{name}` in {path} has shape {actual:?}, the model needs {expected:?}")]
    ShapeMismatch {
        path: PathBuf,
        name: String,
        expected: Vec<usize>,
        actual: Vec<usize>,
    },
    #[error("invalid training option: {0}")]
    Invalid(String),
    #[error("training data: {0}")]
    Data(String),
    #[error("the loss became {loss} at step {step}; lower the learning rate")]
    Diverged { step: u64, loss: f32 },
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error(transparent)]
    Candle(#[from] candle_core::Error),
}

impl TrainError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        TrainError::Io {
            path: path.into(),
            source,
        }
    }
}

pub type Result<T> = std::result::Result<T, TrainError>;
