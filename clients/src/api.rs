//! Typed HTTP client for the mapmae service, shared by every client binary.
//!
//! The clients talk to the server only through its documented HTTP API, exactly as a robot stack
//! would, with the server's own wire types (`mapmae::server::wire`) for every request and reply,
//! so a change in the server's contract breaks this crate at compile time instead of at run time.
//!
//! Overload is part of the contract: the server refuses at once with 429 and `Retry-After`
//! instead of queueing without bound, so every caller needs the same polite retry loop, which
//! lives here ([`RetryPolicy`], [`with_retry`]).

use std::net::IpAddr;
use std::time::{Duration, Instant};

use rand::Rng;
use reqwest::header::HeaderMap;
use reqwest::Url;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

pub use mapmae::mapio::framing::Framing;
pub use mapmae::mapio::{EffectiveMask, MaskSpec, Modality, OccupancyGrid};
pub use mapmae::server::wire::{ErrorBody, ErrorKind, MapServerPayload};

/// The JSON body of `/v1/inpaint` and `/v1/uncertainty`: the server's own request type.
pub type MapRequestBody = mapmae::server::wire::MapRequest;

/// Where the service listens when started with no arguments.
pub const DEFAULT_BASE_URL: &str = "http://127.0.0.1:8080";

/// Per-request time limit of the client; above the server's default 30 s deadline so that the
/// server's 504 (an answer) arrives before the client gives up (no answer).
pub const DEFAULT_TIMEOUT: Duration = Duration::from_secs(60);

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

/// Refuses every target but this machine: these clients exist to benchmark and evaluate a local
/// service, and load must never be pointed at somebody else's host by a typo.
pub fn require_loopback(url: &Url) -> Result<(), ClientError> {
    let bad = |reason: &str| ClientError::BaseUrl {
        url: url.to_string(),
        reason: reason.to_string(),
    };
    if url.scheme() != "http" {
        return Err(bad("only plain http:// is supported (loopback, no TLS)"));
    }
    // The parser has already normalised the host (IPv4 shorthands, case); IPv6 keeps brackets.
    let ok = match url.host_str() {
        Some(h) => {
            let bare = h.trim_start_matches('[').trim_end_matches(']');
            match bare.parse::<IpAddr>() {
                Ok(ip) => ip.is_loopback(),
                Err(_) => h.eq_ignore_ascii_case("localhost"),
            }
        }
        None => false,
    };
    if ok {
        Ok(())
    } else {
        Err(bad(
            "only loopback targets (127.0.0.0/8, localhost, [::1]) are allowed",
        ))
    }
}

/// Reads `Retry-After` in its seconds form; the HTTP-date form is ignored (the server never
/// sends it), which falls back to plain exponential backoff.
pub fn parse_retry_after(headers: &HeaderMap) -> Option<Duration> {
    let v = headers.get(reqwest::header::RETRY_AFTER)?.to_str().ok()?;
    let secs: f64 = v.trim().parse().ok()?;
    (secs.is_finite() && secs >= 0.0).then(|| Duration::from_secs_f64(secs.min(3600.0)))
}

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

/// Query parameters of a bare-image request (`content-type: image/png`), the curl path.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PngQuery {
    pub modality: Option<String>,
    /// Query form of a mask: `fov_rings:2`, `visible:1,2,3`, `unknown_cells`, ...
    pub mask: Option<String>,
    pub fov_rings: Option<usize>,
    pub threshold: Option<f32>,
    pub palette: Option<String>,
    /// composite | prediction | labels (inpaint); heatmap | mean (uncertainty).
    pub output: Option<String>,
    pub n: Option<usize>,
    pub sigma: Option<f32>,
    pub seed: Option<u64>,
}

impl PngQuery {
    fn apply(&self, url: &mut Url) {
        let mut q = url.query_pairs_mut();
        let mut put = |k: &str, v: Option<String>| {
            if let Some(v) = v {
                q.append_pair(k, &v);
            }
        };
        put("modality", self.modality.clone());
        put("mask", self.mask.clone());
        put("fov_rings", self.fov_rings.map(|v| v.to_string()));
        put("threshold", self.threshold.map(|v| v.to_string()));
        put("palette", self.palette.clone());
        put("output", self.output.clone());
        put("n", self.n.map(|v| v.to_string()));
        put("sigma", self.sigma.map(|v| v.to_string()));
        put("seed", self.seed.map(|v| v.to_string()));
        drop(q);
        if url.query() == Some("") {
            url.set_query(None);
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

/// A cheap-to-clone handle on one server. Each clone shares one connection pool; give each
/// simulated robot its own `MapmaeClient::new` to get its own connection, as real robots have.
#[derive(Debug, Clone)]
pub struct MapmaeClient {
    base: Url,
    http: reqwest::Client,
    api_key: Option<String>,
}

impl MapmaeClient {
    /// A client for `base_url` (loopback only, see [`require_loopback`]) with [`DEFAULT_TIMEOUT`].
    pub fn new(base_url: &str) -> Result<Self, ClientError> {
        Self::with_timeout(base_url, DEFAULT_TIMEOUT)
    }

    pub fn with_timeout(base_url: &str, timeout: Duration) -> Result<Self, ClientError> {
        let base = Url::parse(base_url).map_err(|e| ClientError::BaseUrl {
            url: base_url.into(),
            reason: e.to_string(),
        })?;
        require_loopback(&base)?;
        let http = reqwest::Client::builder()
            .timeout(timeout)
            .connect_timeout(Duration::from_secs(10))
            .tcp_nodelay(true)
            .no_proxy()
            .build()
            .map_err(|e| ClientError::BaseUrl {
                url: base_url.into(),
                reason: format!("cannot build the HTTP client: {e}"),
            })?;
        Ok(MapmaeClient {
            base,
            http,
            api_key: None,
        })
    }

    /// Sends `Authorization: Bearer <key>` on every request (servers started with `--api-key`).
    pub fn with_api_key(mut self, key: impl Into<String>) -> Self {
        self.api_key = Some(key.into());
        self
    }

    pub fn base_url(&self) -> &Url {
        &self.base
    }

    fn url(&self, path: &str) -> Result<Url, ClientError> {
        self.base.join(path).map_err(|e| ClientError::BaseUrl {
            url: format!("{}{path}", self.base),
            reason: e.to_string(),
        })
    }

    /// Sends a request and returns the body and headers of a 2xx answer; anything else becomes
    /// [`ClientError::Status`] with the server's error body.
    async fn send(
        &self,
        rb: reqwest::RequestBuilder,
        path: &str,
    ) -> Result<(Vec<u8>, HeaderMap), ClientError> {
        let rb = match &self.api_key {
            Some(k) => rb.bearer_auth(k),
            None => rb,
        };
        let transport = |source| ClientError::Transport {
            path: path.to_string(),
            source,
        };
        let resp = rb.send().await.map_err(transport)?;
        let status = resp.status().as_u16();
        let headers = resp.headers().clone();
        let bytes = resp.bytes().await.map_err(transport)?.to_vec();
        if (200..300).contains(&status) {
            return Ok((bytes, headers));
        }
        let (error, error_type) = match serde_json::from_slice::<ErrorBody>(&bytes) {
            Ok(b) => (b.error, Some(b.error_type)),
            Err(_) => (
                String::from_utf8_lossy(&bytes).chars().take(200).collect(),
                None,
            ),
        };
        Err(ClientError::Status {
            path: path.to_string(),
            status,
            error,
            error_type,
            retry_after: parse_retry_after(&headers),
        })
    }

    fn parse<T: DeserializeOwned>(path: &str, bytes: &[u8]) -> Result<T, ClientError> {
        serde_json::from_slice(bytes).map_err(|e| ClientError::BadReply {
            path: path.to_string(),
            detail: e.to_string(),
        })
    }

    /// POSTs any JSON body and parses the JSON answer (the planning endpoints use this).
    pub async fn post_json<T: DeserializeOwned>(
        &self,
        path: &str,
        body: &impl Serialize,
    ) -> Result<T, ClientError> {
        Ok(self.post_json_timed(path, body).await?.0)
    }

    /// [`MapmaeClient::post_json`] plus the server's timing headers.
    pub async fn post_json_timed<T: DeserializeOwned>(
        &self,
        path: &str,
        body: &impl Serialize,
    ) -> Result<(T, ServerTiming), ClientError> {
        let rb = self.http.post(self.url(path)?).json(body);
        let (bytes, headers) = self.send(rb, path).await?;
        Ok((
            Self::parse(path, &bytes)?,
            ServerTiming::from_headers(&headers),
        ))
    }

    pub async fn get_json<T: DeserializeOwned>(&self, path: &str) -> Result<T, ClientError> {
        let (bytes, _) = self.send(self.http.get(self.url(path)?), path).await?;
        Self::parse(path, &bytes)
    }

    pub async fn inpaint(&self, req: &MapRequestBody) -> Result<InpaintReply, ClientError> {
        let (mut r, t): (InpaintReply, _) = self.post_json_timed("/v1/inpaint", req).await?;
        r.server_timing = t;
        Ok(r)
    }

    /// The curl path: a bare PNG (or PGM) in, a PNG out.
    pub async fn inpaint_png(
        &self,
        bytes: Vec<u8>,
        query: &PngQuery,
    ) -> Result<Vec<u8>, ClientError> {
        Ok(self.post_image("/v1/inpaint", bytes, query).await?.0)
    }

    /// [`MapmaeClient::inpaint_png`] plus the server's timing headers.
    pub async fn inpaint_png_timed(
        &self,
        bytes: Vec<u8>,
        query: &PngQuery,
    ) -> Result<(Vec<u8>, ServerTiming), ClientError> {
        self.post_image("/v1/inpaint", bytes, query).await
    }

    pub async fn uncertainty(&self, req: &MapRequestBody) -> Result<UncertaintyReply, ClientError> {
        let (mut r, t): (UncertaintyReply, _) =
            self.post_json_timed("/v1/uncertainty", req).await?;
        r.server_timing = t;
        Ok(r)
    }

    /// A bare PNG in, the heatmap (or with `output=mean` the mean prediction) PNG out.
    pub async fn uncertainty_png(
        &self,
        bytes: Vec<u8>,
        query: &PngQuery,
    ) -> Result<(Vec<u8>, ServerTiming), ClientError> {
        self.post_image("/v1/uncertainty", bytes, query).await
    }

    async fn post_image(
        &self,
        path: &str,
        bytes: Vec<u8>,
        query: &PngQuery,
    ) -> Result<(Vec<u8>, ServerTiming), ClientError> {
        let mut url = self.url(path)?;
        query.apply(&mut url);
        let content_type = if bytes.starts_with(b"P5") || bytes.starts_with(b"P2") {
            "image/x-portable-graymap"
        } else {
            "image/png"
        };
        let rb = self
            .http
            .post(url)
            .header(reqwest::header::CONTENT_TYPE, content_type)
            .body(bytes);
        let (body, headers) = self.send(rb, path).await?;
        Ok((body, ServerTiming::from_headers(&headers)))
    }

    /// ROS in, ROS out: the same grid with the unknown (-1) cells predicted.
    pub async fn occupancy_predict(
        &self,
        grid: &OccupancyGrid,
    ) -> Result<OccupancyGrid, ClientError> {
        self.post_json("/v1/occupancy/predict", grid).await
    }

    /// Readiness; a server still warming up answers [`ClientError::Status`] 503.
    pub async fn health(&self) -> Result<StatusReply, ClientError> {
        self.get_json("/health").await
    }

    pub async fn live(&self) -> Result<StatusReply, ClientError> {
        self.get_json("/live").await
    }

    pub async fn info(&self) -> Result<InfoReply, ClientError> {
        self.get_json("/info").await
    }

    /// The Prometheus text page.
    pub async fn metrics(&self) -> Result<String, ClientError> {
        let (bytes, _) = self
            .send(self.http.get(self.url("/metrics")?), "/metrics")
            .await?;
        String::from_utf8(bytes).map_err(|e| ClientError::BadReply {
            path: "/metrics".into(),
            detail: e.to_string(),
        })
    }

    /// Polls `/health` until ready, so a client started beside a server need not race its
    /// model load; the last error is returned on timeout.
    pub async fn wait_ready(&self, timeout: Duration) -> Result<(), ClientError> {
        let end = Instant::now() + timeout;
        loop {
            match self.health().await {
                Ok(_) => return Ok(()),
                Err(e) if Instant::now() >= end => return Err(e),
                Err(_) => tokio::time::sleep(Duration::from_millis(200)).await,
            }
        }
    }
}

/// How to retry refused requests: bounded attempts, never earlier than the server's
/// `Retry-After`, plus a random share of an exponentially growing window so that a fleet of
/// refused agents does not come back in lockstep and get refused together again.
#[derive(Debug, Clone, PartialEq)]
pub struct RetryPolicy {
    /// Attempts in total, the first included; at least 1.
    pub max_attempts: u32,
    /// Jitter window of the first retry; doubles per retry.
    pub base_delay: Duration,
    /// Cap on the jitter window.
    pub max_delay: Duration,
    /// Also retry 503 (warming up / shutting down); off by default, since a load test counts 503
    /// as a server failure.
    pub retry_unavailable: bool,
}

impl Default for RetryPolicy {
    fn default() -> Self {
        RetryPolicy {
            max_attempts: 8,
            base_delay: Duration::from_millis(100),
            max_delay: Duration::from_secs(4),
            retry_unavailable: false,
        }
    }
}

impl RetryPolicy {
    pub fn should_retry(&self, e: &ClientError) -> bool {
        match e.status() {
            Some(429) => true,
            Some(503) => self.retry_unavailable,
            _ => false,
        }
    }

    /// Wait before retry number `retry` (0 = the first retry): `Retry-After` (or nothing) plus a
    /// uniform draw from `[0, min(max_delay, base_delay * 2^retry))`.
    pub fn delay(&self, retry: u32, retry_after: Option<Duration>, rng: &mut impl Rng) -> Duration {
        let window = self
            .base_delay
            .saturating_mul(1u32.checked_shl(retry.min(31)).unwrap_or(u32::MAX))
            .min(self.max_delay);
        let jitter = window.mul_f64(rng.random::<f64>());
        retry_after.unwrap_or(Duration::ZERO) + jitter
    }
}

/// One try of a retried call.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Attempt {
    /// HTTP status, `None` when no answer came back.
    pub status: Option<u16>,
    /// Send to full body (or error).
    pub latency: Duration,
}

/// The outcome of [`with_retry`]: the last result and every try.
#[derive(Debug)]
pub struct Retried<T> {
    pub result: Result<T, ClientError>,
    pub attempts: Vec<Attempt>,
    /// Total time slept between tries.
    pub backoff: Duration,
    /// True when a retry was skipped because it would have started after `deadline`.
    pub gave_up_at_deadline: bool,
}

impl<T> Retried<T> {
    /// Refusals (429) among the tries.
    pub fn rejections(&self) -> usize {
        self.attempts
            .iter()
            .filter(|a| a.status == Some(429))
            .count()
    }
}

/// Calls `call` until it succeeds, fails for a reason the policy does not retry, runs out of
/// attempts, or (with `deadline`) would have to start its next try after the deadline.
pub async fn with_retry<T, F, Fut>(
    policy: &RetryPolicy,
    rng: &mut impl Rng,
    deadline: Option<Instant>,
    mut call: F,
) -> Retried<T>
where
    F: FnMut() -> Fut,
    Fut: std::future::Future<Output = Result<T, ClientError>>,
{
    let mut attempts = Vec::new();
    let mut backoff = Duration::ZERO;
    let max = policy.max_attempts.max(1);
    loop {
        let start = Instant::now();
        let result = call().await;
        let latency = start.elapsed();
        let status = match &result {
            Ok(_) | Err(ClientError::BadReply { .. }) => Some(200),
            Err(e) => e.status(),
        };
        attempts.push(Attempt { status, latency });
        let retry = match &result {
            Err(e) if policy.should_retry(e) && (attempts.len() as u32) < max => {
                policy.delay(attempts.len() as u32 - 1, e.retry_after(), rng)
            }
            _ => {
                return Retried {
                    result,
                    attempts,
                    backoff,
                    gave_up_at_deadline: false,
                }
            }
        };
        if deadline.is_some_and(|d| Instant::now() + retry > d) {
            return Retried {
                result,
                attempts,
                backoff,
                gave_up_at_deadline: true,
            };
        }
        tokio::time::sleep(retry).await;
        backoff += retry;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use std::sync::atomic::{AtomicU32, Ordering};

    fn overloaded(retry_after: Option<Duration>) -> ClientError {
        ClientError::Status {
            path: "/v1/inpaint".into(),
            status: 429,
            error: "busy".into(),
            error_type: Some(ErrorKind::Overloaded),
            retry_after,
        }
    }

    #[test]
    fn only_loopback_hosts_are_accepted() {
        for ok in [
            "http://127.0.0.1:8080",
            "http://127.9.8.7/",
            "http://localhost:1",
            "http://LOCALHOST",
            "http://[::1]:8080",
        ] {
            assert!(MapmaeClient::new(ok).is_ok(), "{ok} refused");
        }
        for bad in [
            "http://10.0.0.1:8080",
            "http://example.com",
            "http://localhost.example.com",
            "http://128.0.0.1",
            "https://127.0.0.1",
            "http://[::2]",
            "not a url",
        ] {
            let e = MapmaeClient::new(bad).unwrap_err();
            assert!(matches!(e, ClientError::BaseUrl { .. }), "{bad}: {e}");
        }
    }

    #[test]
    fn retry_after_seconds_are_parsed_and_dates_ignored() {
        let mut h = HeaderMap::new();
        assert_eq!(parse_retry_after(&h), None);
        h.insert(reqwest::header::RETRY_AFTER, "2".parse().unwrap());
        assert_eq!(parse_retry_after(&h), Some(Duration::from_secs(2)));
        h.insert(
            reqwest::header::RETRY_AFTER,
            "Wed, 21 Oct 2015 07:28:00 GMT".parse().unwrap(),
        );
        assert_eq!(parse_retry_after(&h), None);
        h.insert(reqwest::header::RETRY_AFTER, "-1".parse().unwrap());
        assert_eq!(parse_retry_after(&h), None);
    }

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

    #[test]
    fn backoff_never_precedes_retry_after_grows_and_is_capped() {
        let p = RetryPolicy {
            max_attempts: 10,
            base_delay: Duration::from_millis(100),
            max_delay: Duration::from_millis(800),
            retry_unavailable: false,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let ra = Duration::from_secs(1);
        let mut max_seen = [Duration::ZERO; 6];
        for _ in 0..500 {
            for (retry, seen) in max_seen.iter_mut().enumerate() {
                let d = p.delay(retry as u32, Some(ra), &mut rng);
                assert!(d >= ra, "retry {retry}: {d:?} is before Retry-After");
                let window = Duration::from_millis((100u64 << retry).min(800));
                assert!(d < ra + window, "retry {retry}: {d:?} beyond its window");
                *seen = (*seen).max(d - ra);
            }
        }
        // The windows really grow: the largest jitter of retry 3 exceeds retry 0's window.
        assert!(max_seen[3] > Duration::from_millis(100));
        // Deterministic for a seed.
        let a = p.delay(2, None, &mut ChaCha8Rng::seed_from_u64(1));
        let b = p.delay(2, None, &mut ChaCha8Rng::seed_from_u64(1));
        assert_eq!(a, b);
        // Huge retry numbers do not overflow.
        assert!(p.delay(1000, None, &mut rng) < Duration::from_millis(800));
    }

    #[test]
    fn only_429_and_optionally_503_are_retried() {
        let p = RetryPolicy::default();
        assert!(p.should_retry(&overloaded(None)));
        let unavailable = ClientError::Status {
            path: "/".into(),
            status: 503,
            error: "x".into(),
            error_type: Some(ErrorKind::NotReady),
            retry_after: None,
        };
        assert!(!p.should_retry(&unavailable));
        let p2 = RetryPolicy {
            retry_unavailable: true,
            ..p.clone()
        };
        assert!(p2.should_retry(&unavailable));
        let bad = ClientError::BadReply {
            path: "/".into(),
            detail: "x".into(),
        };
        assert!(!p.should_retry(&bad));
    }

    #[tokio::test]
    async fn with_retry_retries_429_until_success_and_bounds_attempts() {
        let policy = RetryPolicy {
            max_attempts: 4,
            base_delay: Duration::from_millis(1),
            max_delay: Duration::from_millis(2),
            retry_unavailable: false,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let calls = AtomicU32::new(0);
        let r = with_retry(&policy, &mut rng, None, || {
            let n = calls.fetch_add(1, Ordering::SeqCst);
            async move {
                if n < 2 {
                    Err(overloaded(Some(Duration::from_millis(5))))
                } else {
                    Ok(n)
                }
            }
        })
        .await;
        assert_eq!(r.attempts.len(), 3);
        assert_eq!(r.rejections(), 2);
        assert_eq!(r.result.unwrap(), 2);
        assert!(r.backoff >= Duration::from_millis(10), "{:?}", r.backoff);

        calls.store(0, Ordering::SeqCst);
        let r = with_retry(&policy, &mut rng, None, || {
            calls.fetch_add(1, Ordering::SeqCst);
            async { Err::<(), _>(overloaded(None)) }
        })
        .await;
        assert!(r.result.unwrap_err().is_overloaded());
        assert_eq!(calls.load(Ordering::SeqCst), 4);
        assert!(!r.gave_up_at_deadline);
    }

    #[tokio::test]
    async fn with_retry_stops_before_a_deadline_it_cannot_meet() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let deadline = Instant::now() + Duration::from_millis(50);
        let r = with_retry(
            &RetryPolicy::default(),
            &mut rng,
            Some(deadline),
            || async { Err::<(), _>(overloaded(Some(Duration::from_secs(1)))) },
        )
        .await;
        assert_eq!(r.attempts.len(), 1);
        assert!(r.gave_up_at_deadline);
        assert_eq!(r.backoff, Duration::ZERO);
    }

    #[test]
    fn png_query_builds_the_documented_parameters() {
        let mut url = Url::parse("http://127.0.0.1:1/v1/inpaint").unwrap();
        PngQuery {
            fov_rings: Some(2),
            output: Some("prediction".into()),
            ..PngQuery::default()
        }
        .apply(&mut url);
        assert_eq!(url.query(), Some("fov_rings=2&output=prediction"));
        let mut url = Url::parse("http://127.0.0.1:1/v1/inpaint").unwrap();
        PngQuery::default().apply(&mut url);
        assert_eq!(url.query(), None);
    }
}
