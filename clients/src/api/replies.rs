//! The service's answers as the clients read them: the server's own reply types, plus the
//! timing headers that came with them.

use reqwest::header::HeaderMap;
use serde::{Deserialize, Serialize};

use super::ClientError;

/// The server's own account of a request's time, from the `x-queue-time`, `x-inference-time`
/// and `x-total-time` headers (milliseconds). The client's latency minus `total_ms` is transfer
/// and HTTP overhead; `total_ms - queue_ms - inference_ms` is decoding, masking and encoding.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct ServerTiming {
    pub queue_ms: Option<f64>,
    pub inference_ms: Option<f64>,
    pub total_ms: Option<f64>,
}

impl ServerTiming {
    pub fn from_headers(h: &HeaderMap) -> Self {
        let get = |name: &str| -> Option<f64> {
            h.get(name)?
                .to_str()
                .ok()?
                .trim()
                .parse()
                .ok()
                .filter(|v: &f64| v.is_finite())
        };
        ServerTiming {
            queue_ms: get("x-queue-time"),
            inference_ms: get("x-inference-time"),
            total_ms: get("x-total-time"),
        }
    }
}

/// The server's own reply types, so client and server cannot drift apart.
pub use mapmae::server::wire::{
    GridAnswer, InpaintResponse, MaskReport, TimingsMs, UncertaintyResponse,
};

/// A `/v1/inpaint` answer: the server's [`InpaintResponse`] (fields reachable through `Deref`)
/// plus the timing headers it came with.
#[derive(Debug, Clone, Deserialize)]
pub struct InpaintReply {
    #[serde(flatten)]
    pub body: InpaintResponse,
    #[serde(skip)]
    pub server_timing: ServerTiming,
}

impl std::ops::Deref for InpaintReply {
    type Target = InpaintResponse;
    fn deref(&self) -> &InpaintResponse {
        &self.body
    }
}

/// A `/v1/uncertainty` answer: the server's [`UncertaintyResponse`] plus its timing headers.
#[derive(Debug, Clone, Deserialize)]
pub struct UncertaintyReply {
    #[serde(flatten)]
    pub body: UncertaintyResponse,
    #[serde(skip)]
    pub server_timing: ServerTiming,
}

impl std::ops::Deref for UncertaintyReply {
    type Target = UncertaintyResponse;
    fn deref(&self) -> &UncertaintyResponse {
        &self.body
    }
}

impl UncertaintyReply {
    /// Decodes `variance_f32`; its length must be `width * height`.
    pub fn variance_values(&self) -> Result<Vec<f32>, ClientError> {
        let bad = |detail: String| ClientError::BadReply {
            path: "/v1/uncertainty".into(),
            detail,
        };
        let bytes = mapmae::mapio::encode::base64_decode(&self.variance_f32)
            .map_err(|e| bad(format!("variance_f32: {e}")))?;
        let want = self.width * self.height * 4;
        if bytes.len() != want {
            return Err(bad(format!(
                "variance_f32 has {} bytes, expected {want} for {}x{}",
                bytes.len(),
                self.width,
                self.height
            )));
        }
        Ok(bytes
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect())
    }
}

/// `/health`, `/live` and `/info` answers: the server's own types, so the two cannot drift.
pub use mapmae::server::wire::{
    Info as InfoReply, Limits as LimitsReply, ModelInfo as ModelInfoReply, Status as StatusReply,
};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn server_timing_headers_are_read_and_garbage_dropped() {
        let mut h = HeaderMap::new();
        h.insert("x-queue-time", "1.250".parse().unwrap());
        h.insert("x-inference-time", "8.5".parse().unwrap());
        h.insert("x-total-time", "NaN".parse().unwrap());
        let t = ServerTiming::from_headers(&h);
        assert_eq!(t.queue_ms, Some(1.25));
        assert_eq!(t.inference_ms, Some(8.5));
        assert_eq!(t.total_ms, None);
    }
}
