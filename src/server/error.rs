//! The one error shape of the HTTP API: `{"error": "...", "error_type": "..."}` with a status
//! that says whose fault it is. Every rejection (bad JSON, wrong content type, body too large)
//! is converted to it; internal errors are logged and their details hidden.

use axum::http::{header, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;

pub use super::wire::{ErrorBody, ErrorKind};
use crate::engine::EngineError;
use crate::inference::InferenceError;
use crate::mapio::MapIoError;
use crate::planning::PlanError;

#[derive(Debug, Clone, thiserror::Error)]
pub enum ApiError {
    #[error("{0}")]
    Malformed(String),
    #[error("{0}")]
    TooLarge(String),
    #[error("{0}")]
    HeadersTooLarge(String),
    #[error("{0}")]
    UnsupportedMediaType(String),
    #[error("{0}")]
    Validation(String),
    #[error("{0}")]
    NoPath(String),
    #[error("missing or wrong API key: send `Authorization: Bearer <key>`")]
    Unauthorized,
    #[error("{0}")]
    NotFound(String),
    #[error("{0}")]
    MethodNotAllowed(String),
    #[error("{message}")]
    Overloaded { message: String, retry_after_s: u64 },
    #[error("{0}")]
    Unavailable(String),
    #[error("the request did not finish within {0} ms")]
    Timeout(u64),
    #[error("the request body did not arrive within {0} ms")]
    BodyTimeout(u64),
    #[error("internal error")]
    Internal(String),
}

impl ApiError {
    pub fn status(&self) -> StatusCode {
        match self {
            ApiError::Malformed(_) => StatusCode::BAD_REQUEST,
            ApiError::TooLarge(_) => StatusCode::PAYLOAD_TOO_LARGE,
            ApiError::HeadersTooLarge(_) => StatusCode::REQUEST_HEADER_FIELDS_TOO_LARGE,
            ApiError::UnsupportedMediaType(_) => StatusCode::UNSUPPORTED_MEDIA_TYPE,
            ApiError::Validation(_) | ApiError::NoPath(_) => StatusCode::UNPROCESSABLE_ENTITY,
            ApiError::Unauthorized => StatusCode::UNAUTHORIZED,
            ApiError::NotFound(_) => StatusCode::NOT_FOUND,
            ApiError::MethodNotAllowed(_) => StatusCode::METHOD_NOT_ALLOWED,
            ApiError::Overloaded { .. } => StatusCode::TOO_MANY_REQUESTS,
            ApiError::Unavailable(_) => StatusCode::SERVICE_UNAVAILABLE,
            ApiError::Timeout(_) => StatusCode::GATEWAY_TIMEOUT,
            ApiError::BodyTimeout(_) => StatusCode::REQUEST_TIMEOUT,
            ApiError::Internal(_) => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }

    pub fn kind(&self) -> ErrorKind {
        match self {
            ApiError::Malformed(_) => ErrorKind::BadRequest,
            ApiError::TooLarge(_) | ApiError::HeadersTooLarge(_) => ErrorKind::PayloadTooLarge,
            ApiError::UnsupportedMediaType(_) => ErrorKind::UnsupportedMediaType,
            ApiError::Validation(_) => ErrorKind::Validation,
            ApiError::NoPath(_) => ErrorKind::NoPath,
            ApiError::Unauthorized => ErrorKind::Unauthorized,
            ApiError::NotFound(_) => ErrorKind::NotFound,
            ApiError::MethodNotAllowed(_) => ErrorKind::MethodNotAllowed,
            ApiError::Overloaded { .. } => ErrorKind::Overloaded,
            ApiError::Unavailable(_) => ErrorKind::NotReady,
            ApiError::Timeout(_) | ApiError::BodyTimeout(_) => ErrorKind::Timeout,
            ApiError::Internal(_) => ErrorKind::Internal,
        }
    }

    pub fn overloaded(message: impl Into<String>) -> Self {
        ApiError::Overloaded {
            message: message.into(),
            retry_after_s: 1,
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let status = self.status();
        if let ApiError::Internal(detail) = &self {
            tracing::error!(%detail, "internal error");
        }
        let body = ErrorBody {
            error: self.to_string(),
            error_type: self.kind(),
        };
        let mut resp = (status, Json(body)).into_response();
        if let ApiError::Overloaded { retry_after_s, .. } = &self {
            resp.headers_mut()
                .insert(header::RETRY_AFTER, HeaderValue::from(*retry_after_s));
        }
        resp
    }
}

impl From<MapIoError> for ApiError {
    fn from(e: MapIoError) -> Self {
        if !e.is_caller_error() {
            return ApiError::Internal(e.to_string());
        }
        match e {
            MapIoError::UnknownFormat { .. }
            | MapIoError::Truncated { .. }
            | MapIoError::Decode { .. }
            | MapIoError::Base64 { .. } => ApiError::Malformed(e.to_string()),
            _ => ApiError::Validation(e.to_string()),
        }
    }
}

impl From<EngineError> for ApiError {
    fn from(e: EngineError) -> Self {
        match e {
            EngineError::Overloaded { .. } => ApiError::overloaded(e.to_string()),
            EngineError::ShuttingDown => ApiError::Unavailable(e.to_string()),
            EngineError::TooLarge { .. } => ApiError::Validation(e.to_string()),
            EngineError::Predict(m) => ApiError::Internal(m),
            EngineError::Internal => ApiError::Internal("inference worker failed".into()),
        }
    }
}

impl From<PlanError> for ApiError {
    fn from(e: PlanError) -> Self {
        match e {
            PlanError::NoPath { .. } => ApiError::NoPath(e.to_string()),
            _ => ApiError::Validation(e.to_string()),
        }
    }
}

impl From<InferenceError> for ApiError {
    fn from(e: InferenceError) -> Self {
        match e {
            InferenceError::Map(m) => m.into(),
            InferenceError::Engine(e) => e.into(),
            InferenceError::Params(m) => ApiError::Validation(m),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::Cell;

    #[test]
    fn the_planners_no_path_is_its_own_kind() {
        let no_path = ApiError::from(PlanError::NoPath {
            start: Cell::new(1, 1),
            goal: Cell::new(5, 5),
        });
        assert_eq!(no_path.kind(), ErrorKind::NoPath);
        assert_eq!(no_path.status(), StatusCode::UNPROCESSABLE_ENTITY);
        let blocked = ApiError::from(PlanError::GoalBlocked(Cell::new(5, 5)));
        assert_eq!(blocked.kind(), ErrorKind::Validation);
    }
}
