//! Request extractors whose rejections are [`ApiError`]s, so a malformed body, a wrong content
//! type or an oversized payload gets the same JSON error shape as everything else (axum's own
//! rejections are plain text).

use axum::body::Bytes;
use axum::extract::{FromRequest, FromRequestParts, Query, Request};
use axum::http::header::CONTENT_TYPE;
use axum::http::request::Parts;
use axum::http::StatusCode;
use serde::de::DeserializeOwned;

use super::error::ApiError;

/// The raw body with its media type, for endpoints that take JSON or a bare image.
pub struct Body {
    pub media_type: MediaType,
    pub bytes: Bytes,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MediaType {
    Json,
    Png,
    Pgm,
    Other,
}

impl<S: Send + Sync> FromRequest<S> for Body {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &S) -> Result<Self, Self::Rejection> {
        let ct = req
            .headers()
            .get(CONTENT_TYPE)
            .and_then(|v| v.to_str().ok())
            .unwrap_or("")
            .split(';')
            .next()
            .unwrap_or("")
            .trim()
            .to_ascii_lowercase();
        let media_type = match ct.as_str() {
            "application/json" => MediaType::Json,
            "image/png" => MediaType::Png,
            "image/x-portable-graymap" | "image/x-portable-anymap" => MediaType::Pgm,
            _ => MediaType::Other,
        };
        let bytes = Bytes::from_request(req, state).await.map_err(|r| {
            if r.status() == StatusCode::PAYLOAD_TOO_LARGE {
                ApiError::TooLarge(
                    "request body exceeds the payload limit (see /info `limits.payload_limit`)"
                        .into(),
                )
            } else {
                ApiError::Malformed(format!("cannot read the request body: {r}"))
            }
        })?;
        Ok(Body { media_type, bytes })
    }
}

impl Body {
    /// The body as JSON of type `T`: 415 unless the content type is JSON, 400 for broken JSON,
    /// 422 for JSON of the wrong shape.
    pub fn json<T: DeserializeOwned>(&self) -> Result<T, ApiError> {
        if self.media_type != MediaType::Json {
            return Err(ApiError::UnsupportedMediaType(
                "send `content-type: application/json`".into(),
            ));
        }
        parse_json(&self.bytes)
    }
}

pub fn parse_json<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, ApiError> {
    serde_json::from_slice(bytes).map_err(|e| match e.classify() {
        serde_json::error::Category::Data => ApiError::Validation(format!("invalid request: {e}")),
        _ => ApiError::Malformed(format!("malformed JSON: {e}")),
    })
}

/// Query parameters of type `T`, rejected as 422 with serde's message.
pub struct ApiQuery<T>(pub T);

impl<T: DeserializeOwned, S: Send + Sync> FromRequestParts<S> for ApiQuery<T> {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, Self::Rejection> {
        Query::<T>::from_request_parts(parts, state)
            .await
            .map(|Query(v)| ApiQuery(v))
            .map_err(|e| ApiError::Validation(format!("invalid query string: {}", e.body_text())))
    }
}
