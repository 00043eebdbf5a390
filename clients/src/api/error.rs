//! What a call to the service can end in besides an answer: no answer, the API's error shape
//! (its kind and message), or a reply that is not what the API documents.

use std::time::Duration;

use super::ErrorKind;

#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    #[error("base URL `{url}` is not usable: {reason}")]
    BaseUrl { url: String, reason: String },
    #[error("{path}: no answer: {source}")]
    Transport {
        path: String,
        #[source]
        source: reqwest::Error,
    },
    #[error("{path}: HTTP {status} ({}): {error}", error_type.map_or("not the API's error shape", ErrorKind::as_str))]
    Status {
        path: String,
        status: u16,
        /// The server's message, or the start of the body when it was not the error shape.
        error: String,
        /// The server's error kind; `None` when the body was not the API's error shape (a proxy
        /// in between, say).
        error_type: Option<ErrorKind>,
        /// From the `Retry-After` header (seconds form), on 429 and 503.
        retry_after: Option<Duration>,
    },
    #[error("{path}: the reply is not what the API documents: {detail}")]
    BadReply { path: String, detail: String },
}

impl ClientError {
    /// HTTP status, when the server answered.
    pub fn status(&self) -> Option<u16> {
        match self {
            ClientError::Status { status, .. } => Some(*status),
            _ => None,
        }
    }

    pub fn retry_after(&self) -> Option<Duration> {
        match self {
            ClientError::Status { retry_after, .. } => *retry_after,
            _ => None,
        }
    }

    /// The server's machine-readable error kind (`overloaded`, `validation`, ...).
    pub fn error_type(&self) -> Option<ErrorKind> {
        match self {
            ClientError::Status { error_type, .. } => *error_type,
            _ => None,
        }
    }

    pub fn is_overloaded(&self) -> bool {
        self.status() == Some(429)
    }

    pub fn is_server_error(&self) -> bool {
        self.status().is_some_and(|s| s >= 500)
    }

    /// True when no answer came back at all (refused connection, reset, client timeout).
    pub fn is_transport(&self) -> bool {
        matches!(self, ClientError::Transport { .. })
    }
}
