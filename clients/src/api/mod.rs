//! Typed HTTP client for the mapmae service, shared by every client binary.
//!
//! The clients talk to the server only through its documented HTTP API, exactly as a robot stack
//! would, with the server's own wire types (`mapmae::server::wire`) for every request and reply,
//! so a change in the server's contract breaks this crate at compile time instead of at run time.
//!
//! Overload is part of the contract: the server refuses at once with 429 and `Retry-After`
//! instead of queueing without bound, so every caller needs the same polite retry loop, which
//! lives here ([`RetryPolicy`], [`with_retry`]).

mod error;
mod replies;
mod retry;

use std::net::IpAddr;
use std::time::{Duration, Instant};

use reqwest::header::HeaderMap;
use reqwest::Url;
use serde::de::DeserializeOwned;
use serde::Serialize;

pub use error::ClientError;
pub use replies::*;
pub use retry::{parse_retry_after, with_retry, Attempt, Retried, RetryPolicy};

pub use mapmae::mapio::framing::Framing;
pub use mapmae::mapio::{EffectiveMask, MaskSpec, Modality, OccupancyGrid};
pub use mapmae::server::wire::{
    ErrorBody, ErrorKind, InpaintOutput, InpaintQuery, MapQuery, MapServerPayload,
    UncertaintyOutput, UncertaintyQuery,
};

/// The JSON body of `/v1/inpaint` and `/v1/uncertainty`: the server's own request type.
pub type MapRequestBody = mapmae::server::wire::MapRequest;

/// Where the service listens when started with no arguments.
pub const DEFAULT_BASE_URL: &str = "http://127.0.0.1:8080";

/// Per-request time limit of the client; above the server's default 30 s deadline so that the
/// server's 504 (an answer) arrives before the client gives up (no answer).
pub const DEFAULT_TIMEOUT: Duration = Duration::from_secs(60);

/// How long an idle pooled connection is kept: half the server's default header-read timeout,
/// after which the server closes it.
pub const POOL_IDLE_TIMEOUT: Duration = Duration::from_secs(5);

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

/// The query of a bare-image request (`content-type: image/png`), the curl path: the server's
/// own query types, so a renamed parameter breaks this crate at compile time.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PngQuery {
    /// How to read the image (modality, mask, threshold, palette).
    pub map: MapQuery,
    /// `/v1/inpaint`'s answer.
    pub inpaint: InpaintQuery,
    /// `/v1/uncertainty`'s answer and noise.
    pub uncertainty: UncertaintyQuery,
}

impl PngQuery {
    /// Appends every given parameter (the parts share the name `output`, so each part is
    /// written on its own and only its given values count).
    fn apply(&self, url: &mut Url) {
        let parts = [
            serde_json::to_value(&self.map),
            serde_json::to_value(&self.inpaint),
            serde_json::to_value(&self.uncertainty),
        ];
        let mut q = url.query_pairs_mut();
        for part in parts {
            let Ok(serde_json::Value::Object(fields)) = part else {
                continue;
            };
            for (k, v) in fields {
                match v {
                    serde_json::Value::Null => {}
                    serde_json::Value::String(s) => {
                        q.append_pair(&k, &s);
                    }
                    other => {
                        q.append_pair(&k, &other.to_string());
                    }
                }
            }
        }
        drop(q);
        if url.query() == Some("") {
            url.set_query(None);
        }
    }
}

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
            // The server closes a keep-alive connection that sits idle past its header-read
            // timeout (10 s by default); a pooled connection reused right then fails with
            // "error sending request". Dropping idle connections well before that avoids the
            // race (it lost 2 of 66,056 requests in a 10-minute soak).
            .pool_idle_timeout(POOL_IDLE_TIMEOUT)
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

#[cfg(test)]
mod tests {
    use super::*;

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
    fn png_query_builds_the_documented_parameters() {
        let mut url = Url::parse("http://127.0.0.1:1/v1/inpaint").unwrap();
        PngQuery {
            map: MapQuery {
                fov_rings: Some(2),
                ..MapQuery::default()
            },
            inpaint: InpaintQuery {
                output: Some(InpaintOutput::Prediction),
                probabilities: None,
            },
            ..PngQuery::default()
        }
        .apply(&mut url);
        let mut pairs: Vec<(String, String)> = url.query_pairs().into_owned().collect();
        pairs.sort();
        assert_eq!(
            pairs,
            [
                ("fov_rings".to_string(), "2".to_string()),
                ("output".to_string(), "prediction".to_string())
            ]
        );
        let mut url = Url::parse("http://127.0.0.1:1/v1/inpaint").unwrap();
        PngQuery::default().apply(&mut url);
        assert_eq!(url.query(), None);
    }
}
