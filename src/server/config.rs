//! Server settings. Every flag has an environment mirror (`MAPMAE_<NAME>`), so a container or
//! a Kubernetes manifest configures the service without a command line.

use axum::http::{HeaderValue, Uri};
use clap::Parser;
use std::net::SocketAddr;
use std::path::PathBuf;

#[derive(Debug, Clone, Parser)]
#[command(
    name = "mapmae-server",
    version,
    about = "Map prediction service: MAE inpainting, uncertainty and planning for robot maps"
)]
pub struct ServerConfig {
    /// Address to listen on. Loopback by default; use 0.0.0.0 inside a container.
    #[arg(long, env = "MAPMAE_HOST", default_value = "127.0.0.1")]
    pub host: String,
    /// Port to listen on (0 picks a free one and logs it).
    #[arg(long, env = "MAPMAE_PORT", default_value_t = 8080)]
    pub port: u16,
    /// Model to serve: a local directory with config.json + model.safetensors, `nearest` or
    /// `unknown-as-free` (baselines), or (with the `hub` feature, online) a Hub id such as
    /// facebook/vit-mae-large. Default: the embedded model in weights/.
    #[arg(long, env = "MAPMAE_MODEL")]
    pub model: Option<String>,
    /// Inference workers sharing the model: how many forwards run at once. 0 (the default)
    /// picks by model size: one single-threaded worker per core below 20 M parameters (the
    /// default maps model, the baselines), one worker over every core above (ViT-B, ViT-L).
    #[arg(long, env = "MAPMAE_WORKERS", default_value_t = 0)]
    pub workers: usize,
    /// Threads each worker's forward uses (its own pool). 0 (the default) fills the cores:
    /// cores / workers.
    #[arg(long, env = "MAPMAE_THREADS", default_value_t = 0)]
    pub threads: usize,
    /// Most maps (samples) in one forward.
    #[arg(long, env = "MAPMAE_MAX_BATCH", default_value_t = 16)]
    pub max_batch: usize,
    /// Most milliseconds a request waits, while a worker is idle, for others to share its
    /// forward; 0 starts at once. Under load batches fill by themselves behind busy workers,
    /// so this only trades a lone request's latency for batching at low load.
    #[arg(long, env = "MAPMAE_BATCH_WAIT_MS", default_value_t = 0, value_parser = clap::value_parser!(u64).range(0..=1000))]
    pub batch_wait_ms: u64,
    /// Most requests in flight (decoding, queued or computing); one more gets 429 at once.
    #[arg(long, env = "MAPMAE_MAX_CONCURRENT", default_value_t = 128)]
    pub max_concurrent: usize,
    /// Most requests admitted to the model at once (waiting for it or computing); one more
    /// gets 429 at once. A request is admitted whole, however many jobs it needs.
    #[arg(long, env = "MAPMAE_QUEUE_DEPTH", default_value_t = 64)]
    pub queue_depth: usize,
    /// Largest request body, in bytes.
    #[arg(long, env = "MAPMAE_PAYLOAD_LIMIT", default_value_t = 8 * 1024 * 1024)]
    pub payload_limit: usize,
    /// Largest decoded map, in pixels (guards against decompression bombs).
    #[arg(long, env = "MAPMAE_MAX_PIXELS", default_value_t = 4096 * 4096)]
    pub max_pixels: u64,
    /// Per-request time limit in milliseconds; past it the request gets 504 and leaves the queue.
    #[arg(long, env = "MAPMAE_REQUEST_TIMEOUT_MS", default_value_t = 30_000)]
    pub request_timeout_ms: u64,
    /// If set, inference and planning endpoints need `Authorization: Bearer <key>` (or
    /// `x-api-key`); health, metrics and docs stay open.
    #[arg(long, env = "MAPMAE_API_KEY", hide_env_values = true)]
    pub api_key: Option<ApiKey>,
    /// Most time, in milliseconds, a client may take to send a request's line and headers;
    /// past it the connection is closed, so a client that trickles headers cannot hold a
    /// connection open.
    #[arg(long, env = "MAPMAE_HEADER_READ_TIMEOUT_MS", default_value_t = 10_000, value_parser = clap::value_parser!(u64).range(1..))]
    pub header_read_timeout_ms: u64,
    /// Most time, in milliseconds, a client may take to send a request's body once its headers
    /// are in; past it the request gets 408, so a trickled body cannot hold a connection open.
    #[arg(long, env = "MAPMAE_BODY_READ_TIMEOUT_MS", default_value_t = 30_000, value_parser = clap::value_parser!(u64).range(1..))]
    pub body_read_timeout_ms: u64,
    /// Largest request line plus headers, in bytes; more gets 431 and the connection closes.
    #[arg(long, env = "MAPMAE_MAX_HEADER_BYTES", default_value_t = 64 * 1024, value_parser = clap::value_parser!(u64).range(8192..=16 * 1024 * 1024))]
    pub max_header_bytes: u64,
    /// Browser origin (`scheme://host[:port]`) allowed to call the API cross-origin; repeat the
    /// flag or give a comma list. None by default: no CORS headers are sent, so browsers keep
    /// other sites' pages from reading the answers.
    #[arg(long = "cors-origin", env = "MAPMAE_CORS_ORIGIN", value_delimiter = ',', value_parser = parse_origin)]
    pub cors_origins: Vec<HeaderValue>,
    /// Log as JSON lines instead of text (one object per line, for log collectors).
    #[arg(long, env = "MAPMAE_JSON_LOGS", default_value_t = false)]
    pub json_logs: bool,
    /// Seconds between the INFO summaries of the requests answered (counts by status class,
    /// mean and largest latency). Each request's own line is logged at DEBUG (target
    /// `mapmae::access`).
    #[arg(long, env = "MAPMAE_LOG_SUMMARY_S", default_value_t = 60, value_parser = clap::value_parser!(u64).range(1..=86_400))]
    pub log_summary_s: u64,
}

impl ServerConfig {
    pub fn addr(&self) -> Result<SocketAddr, String> {
        format!("{}:{}", self.host, self.port)
            .parse()
            .map_err(|e| format!("bad --host/--port: {e}"))
    }

    /// The defaults (and any `MAPMAE_*` environment variables), as with no flags.
    pub fn defaults() -> Self {
        ServerConfig::parse_from(["mapmae-server"])
    }

    /// Settings for tests: everything default, a given model.
    pub fn for_model(model: impl Into<String>) -> Self {
        let mut c = ServerConfig::parse_from(["mapmae-server"]);
        c.model = Some(model.into());
        c
    }

    /// The embedded default model directory: the trained maps model, or (in a checkout that
    /// lacks it) the untrained placeholder, which the server flags as untrained.
    pub fn default_model_dir() -> PathBuf {
        let weights = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("weights");
        let trained = weights.join(super::DEFAULT_MODEL);
        if trained.join("model.safetensors").is_file() {
            trained
        } else {
            weights.join(super::PLACEHOLDER_MODEL)
        }
    }
}

/// The API key, kept out of `Debug` output so a logged or printed configuration cannot leak it.
#[derive(Clone, PartialEq, Eq)]
pub struct ApiKey(String);

impl ApiKey {
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl std::fmt::Debug for ApiKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("ApiKey(<redacted>)")
    }
}

impl From<&str> for ApiKey {
    fn from(s: &str) -> Self {
        ApiKey(s.to_string())
    }
}

impl std::str::FromStr for ApiKey {
    type Err = std::convert::Infallible;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Ok(ApiKey(s.to_string()))
    }
}

/// An origin as browsers send it: a scheme and a host, nothing after. A path or a trailing slash
/// would never match the `Origin` header, so it is refused here rather than silently ignored.
fn parse_origin(s: &str) -> Result<HeaderValue, String> {
    let s = s.trim();
    let uri: Uri = s
        .parse()
        .map_err(|e| format!("`{s}` is not an origin like https://app.example.com: {e}"))?;
    let scheme_ok = matches!(uri.scheme_str(), Some("http" | "https"));
    if !scheme_ok
        || uri.authority().is_none()
        || uri.query().is_some()
        || s.ends_with('/')
        || uri.path() != "/"
    {
        return Err(format!(
            "`{s}` is not an origin: give scheme://host[:port] with no path, e.g. https://app.example.com"
        ));
    }
    HeaderValue::from_str(s).map_err(|e| format!("`{s}`: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cors_origins_parse_from_repeats_and_comma_lists_and_bad_ones_are_refused() {
        let c = ServerConfig::parse_from([
            "mapmae-server",
            "--cors-origin",
            "https://a.example.com,http://localhost:3000",
            "--cors-origin",
            "https://b.example.com",
        ]);
        let got: Vec<&str> = c.cors_origins.iter().map(|v| v.to_str().unwrap()).collect();
        assert_eq!(
            got,
            [
                "https://a.example.com",
                "http://localhost:3000",
                "https://b.example.com"
            ]
        );
        for bad in [
            "a.example.com",
            "https://a.example.com/",
            "https://a.example.com/app",
            "ftp://a.example.com",
            "*",
        ] {
            let r = ServerConfig::try_parse_from(["mapmae-server", "--cors-origin", bad]);
            assert!(r.is_err(), "{bad} accepted");
        }
        assert!(ServerConfig::parse_from(["mapmae-server"])
            .cors_origins
            .is_empty());
    }

    #[test]
    fn the_api_key_never_shows_in_debug_output() {
        let c = ServerConfig::parse_from(["mapmae-server", "--api-key", "hunter2-secret"]);
        assert_eq!(
            c.api_key.as_ref().map(ApiKey::as_str),
            Some("hunter2-secret")
        );
        let printed = format!("{c:?}");
        assert!(!printed.contains("hunter2"), "{printed}");
        assert!(printed.contains("redacted"), "{printed}");
    }

    #[test]
    fn slow_client_timeouts_refuse_zero() {
        for flag in ["--header-read-timeout-ms", "--body-read-timeout-ms"] {
            assert!(ServerConfig::try_parse_from(["mapmae-server", flag, "0"]).is_err());
        }
        assert!(
            ServerConfig::try_parse_from(["mapmae-server", "--max-header-bytes", "100"]).is_err()
        );
    }
}
