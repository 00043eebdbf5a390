//! Request extractors whose rejections are [`ApiError`]s, so a malformed body, a wrong content
//! type or an oversized payload gets the same JSON error shape as everything else (axum's own
//! rejections are plain text).

use axum::body::Bytes;
use axum::extract::{FromRequest, FromRequestParts, Query, Request};
use axum::http::header::CONTENT_TYPE;
use axum::http::request::Parts;
use axum::http::StatusCode;
use serde::de::DeserializeOwned;
use std::time::Duration;

use super::error::ApiError;
use super::state::SharedState;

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

/// The body is read under the server's body read timeout: a client that trickles its body
/// would otherwise hold its connection and task for as long as it likes.
impl FromRequest<SharedState> for Body {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &SharedState) -> Result<Self, Self::Rejection> {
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
        let limit_ms = state.config.body_read_timeout_ms;
        let read = Bytes::from_request(req, state);
        let read = tokio::time::timeout(Duration::from_millis(limit_ms), read)
            .await
            .map_err(|_| ApiError::BodyTimeout(limit_ms))?;
        let bytes = read.map_err(|r| {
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
    let e = match serde_json::from_slice(bytes) {
        Ok(t) => return Ok(t),
        Err(e) => e,
    };
    if e.classify() != serde_json::error::Category::Data {
        return Err(ApiError::Malformed(format!("malformed JSON: {e}")));
    }
    // The slow path only for bodies serde refused: perhaps an integer written as `2.0`.
    let mut value: serde_json::Value = serde_json::from_slice(bytes)
        .map_err(|e| ApiError::Malformed(format!("malformed JSON: {e}")))?;
    if integral_numbers(&mut value) {
        if let Ok(t) = serde_json::from_value(value) {
            return Ok(t);
        }
    }
    Err(ApiError::Validation(format!("invalid request: {e}")))
}

/// JSON has one number type, and JSON Schema counts `2.0` as the integer 2; serde's integer
/// types refuse it. Rewrites every integral number as an integer (float fields read integers
/// alike) and says whether any changed.
pub fn integral_numbers(v: &mut serde_json::Value) -> bool {
    use serde_json::Value;
    match v {
        Value::Number(n) if n.is_f64() => {
            let f = n.as_f64().unwrap_or(f64::NAN);
            let as_int = if f.fract() != 0.0 {
                None
            } else if (0.0..u64::MAX as f64).contains(&f) {
                Some(serde_json::Number::from(f as u64))
            } else if (i64::MIN as f64..0.0).contains(&f) {
                Some(serde_json::Number::from(f as i64))
            } else {
                None
            };
            match as_int {
                Some(i) => {
                    *n = i;
                    true
                }
                None => false,
            }
        }
        Value::Array(items) => items.iter_mut().fold(false, |c, x| integral_numbers(x) | c),
        Value::Object(map) => map.values_mut().fold(false, |c, x| integral_numbers(x) | c),
        _ => false,
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, serde::Deserialize, PartialEq)]
    struct Counts {
        n: usize,
        sigma: f32,
        cells: Vec<i8>,
    }

    #[test]
    fn integral_floats_read_as_integers_and_fractions_are_refused() {
        let c: Counts = parse_json(br#"{"n": 14.0, "sigma": 2, "cells": [-1.0, 100]}"#).unwrap();
        assert_eq!(
            c,
            Counts {
                n: 14,
                sigma: 2.0,
                cells: vec![-1, 100]
            }
        );
        let e = parse_json::<Counts>(br#"{"n": 14.5, "sigma": 2, "cells": []}"#).unwrap_err();
        assert!(matches!(e, ApiError::Validation(_)), "{e:?}");
        let e = parse_json::<Counts>(b"{").unwrap_err();
        assert!(matches!(e, ApiError::Malformed(_)), "{e:?}");
    }
}
