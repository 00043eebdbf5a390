//! The one error shape of the HTTP API: `{"error": "...", "error_type": "..."}` with a status
//! that says whose fault it is. Every rejection (bad JSON, wrong content type, body too large)
//! is converted to it; internal errors are logged and their details hidden.

use axum::http::{header, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::engine::EngineError;
use crate::mapio::MapIoError;
use crate::planning::PlanError;

#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct ErrorBody {
    /// What went wrong and what to send instead.
    pub error: String,
    /// Machine-readable kind: malformed, too_large, unsupported_media_type, validation,
    /// unauthorized, not_found, overloaded, unavailable, timeout, internal.
    pub error_type: String,
}

#[derive(Debug, Clone, thiserror::Error)]
pub enum ApiError {
    #[error("{0}")]
    Malformed(String),
    #[error("{0}")]
    TooLarge(String),
    #[error("{0}")]
    UnsupportedMediaType(String),
    #[error("{0}")]
    Validation(String),
    #[error("missing or wrong API key: send `Authorization: Bearer <key>`")]
    Unauthorized,
    #[error("{0}")]
    NotFound(String),
    #[error("{message}")]
    Overloaded { message: String, retry_after_s: u64 },
    #[error("{0}")]
    Unavailable(String),
    #[error("the request did not finish within {0} ms")]
    Timeout(u64),
    #[error("internal error")]
    Internal(String),
}

impl ApiError {
    pub fn status(&self) -> StatusCode {
        match self {
            ApiError::Malformed(_) => StatusCode::BAD_REQUEST,
            ApiError::TooLarge(_) => StatusCode::PAYLOAD_TOO_LARGE,
            ApiError::UnsupportedMediaType(_) => StatusCode::UNSUPPORTED_MEDIA_TYPE,
            ApiError::Validation(_) => StatusCode::UNPROCESSABLE_ENTITY,
            ApiError::Unauthorized => StatusCode::UNAUTHORIZED,
            ApiError::NotFound(_) => StatusCode::NOT_FOUND,
            ApiError::Overloaded { .. } => StatusCode::TOO_MANY_REQUESTS,
            ApiError::Unavailable(_) => StatusCode::SERVICE_UNAVAILABLE,
            ApiError::Timeout(_) => StatusCode::GATEWAY_TIMEOUT,
            ApiError::Internal(_) => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }

    pub fn kind(&self) -> &'static str {
        match self {
            ApiError::Malformed(_) => "malformed",
            ApiError::TooLarge(_) => "too_large",
            ApiError::UnsupportedMediaType(_) => "unsupported_media_type",
            ApiError::Validation(_) => "validation",
            ApiError::Unauthorized => "unauthorized",
            ApiError::NotFound(_) => "not_found",
            ApiError::Overloaded { .. } => "overloaded",
            ApiError::Unavailable(_) => "unavailable",
            ApiError::Timeout(_) => "timeout",
            ApiError::Internal(_) => "internal",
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
            error_type: self.kind().to_string(),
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
        ApiError::Validation(e.to_string())
    }
}
