//! The planning layer's single error type. Every check on caller data ends here, so the HTTP
//! layer can turn any variant into a 422 with the message as it stands.

use super::cell::Cell;
use thiserror::Error;

#[derive(Debug, Clone, PartialEq, Error)]
pub enum PlanError {
    #[error("no path from {start} to {goal}: every route is blocked under the chosen costmap")]
    NoPath { start: Cell, goal: Cell },
    #[error("start {0} is an observed occupied or outside cell")]
    StartBlocked(Cell),
    #[error("goal {0} is an observed occupied or outside cell")]
    GoalBlocked(Cell),
    #[error("robot {robot} at {cell} is inside an occupied or outside cell")]
    RobotBlocked { robot: usize, cell: Cell },
    #[error("{what} {cell} lies outside the {width}x{height} map")]
    OutOfBounds {
        what: String,
        cell: Cell,
        width: usize,
        height: usize,
    },
    #[error("{what} has {got} values but the map has {expected} pixels")]
    SizeMismatch {
        what: String,
        expected: usize,
        got: usize,
    },
    #[error("invalid parameter: {0}")]
    InvalidParameter(String),
    /// A simulation's predictor could not predict; the planners never raise it themselves.
    #[error("prediction failed: {0}")]
    Prediction(String),
}

impl PlanError {
    pub(crate) fn invalid(msg: impl Into<String>) -> Self {
        PlanError::InvalidParameter(msg.into())
    }
}
