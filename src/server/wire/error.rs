//! The one error shape of the API and its closed set of kinds.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// What kind of failure an error answer reports; one kind per way a client must react (fix the
/// request, stop planning this route, back off and retry, wait for readiness, ...).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ErrorKind {
    /// The body is not JSON, or an image or base64 field does not decode.
    BadRequest,
    /// The body is over the payload limit (413), or the request line and headers over the
    /// header limit (431).
    PayloadTooLarge,
    /// The content type is not one the endpoint takes.
    UnsupportedMediaType,
    /// Well-formed but invalid: mask, palette, parameters, robot in a wall, ...
    Validation,
    /// The planner found no route under the chosen costmap: the request was fine.
    NoPath,
    /// Missing or wrong API key.
    Unauthorized,
    /// No such endpoint.
    NotFound,
    /// The endpoint exists but not for this method; `Allow` lists the ones it takes.
    MethodNotAllowed,
    /// Too many requests in flight or queued: retry after `Retry-After`.
    Overloaded,
    /// Warming up or shutting down.
    NotReady,
    /// The request did not finish within the deadline (504), or its body did not arrive in
    /// time (408).
    Timeout,
    /// The service failed; the details are logged, not returned.
    Internal,
}

impl ErrorKind {
    /// The wire name, as in the JSON body.
    pub fn as_str(self) -> &'static str {
        match self {
            ErrorKind::BadRequest => "bad_request",
            ErrorKind::PayloadTooLarge => "payload_too_large",
            ErrorKind::UnsupportedMediaType => "unsupported_media_type",
            ErrorKind::Validation => "validation",
            ErrorKind::NoPath => "no_path",
            ErrorKind::Unauthorized => "unauthorized",
            ErrorKind::NotFound => "not_found",
            ErrorKind::MethodNotAllowed => "method_not_allowed",
            ErrorKind::Overloaded => "overloaded",
            ErrorKind::NotReady => "not_ready",
            ErrorKind::Timeout => "timeout",
            ErrorKind::Internal => "internal",
        }
    }
}

impl std::fmt::Display for ErrorKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ErrorBody {
    /// What went wrong and what to send instead.
    pub error: String,
    /// Machine-readable kind; clients branch on this, never on `error`.
    pub error_type: ErrorKind,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wire_names_match_serde() {
        let all = [
            ErrorKind::BadRequest,
            ErrorKind::PayloadTooLarge,
            ErrorKind::UnsupportedMediaType,
            ErrorKind::Validation,
            ErrorKind::NoPath,
            ErrorKind::Unauthorized,
            ErrorKind::NotFound,
            ErrorKind::MethodNotAllowed,
            ErrorKind::Overloaded,
            ErrorKind::NotReady,
            ErrorKind::Timeout,
            ErrorKind::Internal,
        ];
        for k in all {
            assert_eq!(serde_json::to_value(k).unwrap(), k.as_str());
            let back: ErrorKind = serde_json::from_value(k.as_str().into()).unwrap();
            assert_eq!(back, k);
        }
        assert!(serde_json::from_value::<ErrorKind>("malformed".into()).is_err());
    }
}
