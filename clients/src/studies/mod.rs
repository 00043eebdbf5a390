//! The paper's three studies run end to end over the service's HTTP API, exactly as a robot
//! stack would use it: FoV expansion ([`fov`]), multi-robot exploration ([`explore`]) and
//! navigation with and without prediction ([`navigate`]).
//!
//! Every study takes a running server's client and a list of maps, writes one CSV row per
//! finished run (a restarted study skips the runs already there), a Markdown summary and PNG
//! figures into its output folder, and returns the rows and the summary so tests can check them.
//! Random choices (starts, goals, k-means seeds) are derived from the run's identity and a base
//! seed ([`common::derive_seed`]), so every method compared sees the same starts.

pub mod cli;
pub mod common;
pub mod error;
pub mod explore;
mod font;
pub mod fov;
pub mod navigate;
pub mod plan_api;
pub mod plot;

pub use error::StudyError;
