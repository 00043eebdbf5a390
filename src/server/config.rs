//! Server settings. Every flag has an environment mirror (`MAPMAE_<NAME>`), so a container or
//! a Kubernetes manifest configures the service without a command line.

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
    /// Inference worker threads sharing the model. 1 suits a CPU, where one forward already
    /// uses every core.
    #[arg(long, env = "MAPMAE_WORKERS", default_value_t = 1)]
    pub workers: usize,
    /// Most maps (samples) in one forward.
    #[arg(long, env = "MAPMAE_MAX_BATCH", default_value_t = 16)]
    pub max_batch: usize,
    /// Most requests in flight (decoding, queued or computing); one more gets 429 at once.
    #[arg(long, env = "MAPMAE_MAX_CONCURRENT", default_value_t = 128)]
    pub max_concurrent: usize,
    /// Most jobs waiting for the model; one more gets 429 at once.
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
    pub api_key: Option<String>,
    /// Log as JSON lines instead of text.
    #[arg(long, env = "MAPMAE_JSON_LOGS", default_value_t = false)]
    pub json_logs: bool,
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
