//! The studies' one error type: every failure says which layer it came from (the server, the
//! map files, the planner, the scorer, the output files) so a long run that stops can be
//! resumed after fixing the right thing.

use std::path::PathBuf;

use crate::api::ClientError;

#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    #[error(transparent)]
    Client(#[from] ClientError),
    #[error("maps: {0}")]
    Dataset(#[from] crate::dataset::DatasetError),
    #[error("planning: {0}")]
    Plan(#[from] mapmae::planning::PlanError),
    #[error("scoring: {0}")]
    Scoring(#[from] crate::scoring::ScoringError),
    #[error("map encoding: {0}")]
    MapIo(#[from] mapmae::mapio::MapIoError),
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: {source}", path.display())]
    Csv {
        path: PathBuf,
        #[source]
        source: csv::Error,
    },
    #[error("{what}: {source}")]
    Image {
        what: String,
        #[source]
        source: image::ImageError,
    },
    /// The server answered 2xx with something the study cannot use.
    #[error("unusable reply from {endpoint}: {detail}")]
    Reply {
        endpoint: &'static str,
        detail: String,
    },
    /// The output folder holds another model's results: resuming would mix or reuse them.
    #[error(
        "{} holds results of {recorded}, but the server serves {serving}; \
         give the study another --out, or remove the folder to start it again",
        dir.display()
    )]
    OtherModel {
        dir: PathBuf,
        recorded: String,
        serving: String,
    },
    #[error("{0}")]
    Invalid(String),
}

impl StudyError {
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        StudyError::Io {
            path: path.into(),
            source,
        }
    }

    pub fn invalid(msg: impl Into<String>) -> Self {
        StudyError::Invalid(msg.into())
    }
}
