//! The HTTP service: axum routes over the engine, the map I/O and the planners. It owns no
//! algorithm; each handler maps a request to library calls and their answers (or errors) back.

pub mod access;
pub mod config;
pub mod error;
pub mod extract;
pub mod metrics;
pub mod openapi;
pub mod payload;
pub mod routes;
pub mod state;
pub mod viewer;
pub mod wire;

use axum::extract::{DefaultBodyLimit, Request, State};
use axum::http::{header, HeaderName, HeaderValue, Method};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::Router;
use hyper_util::rt::{TokioIo, TokioTimer};
use hyper_util::server::graceful::GracefulShutdown;
use hyper_util::service::TowerToHyperService;
use sha2::{Digest, Sha256};
use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};
use subtle::ConstantTimeEq;
use tokio::sync::Semaphore;
use tower_http::catch_panic::CatchPanicLayer;
use tower_http::cors::{AllowOrigin, CorsLayer};
use tower_http::request_id::{MakeRequestUuid, PropagateRequestIdLayer, SetRequestIdLayer};
use tower_http::trace::TraceLayer;
use utoipa_swagger_ui::SwaggerUi;

pub use config::{ApiKey, ServerConfig};
pub use error::ApiError;
pub use state::{AppState, ModelInfo, SharedState};

use crate::engine::{Engine, EngineConfig, Layout};
use crate::mapio::DecodeLimits;
use crate::model::{Mae, ModelError};
use crate::predictor::{Baseline, BaselineKind, MaePredictor, MapPredictor};

/// The header that carries a request's id: kept when the caller sends one, generated (a UUID)
/// otherwise, returned on every answer and recorded on every log line of the request.
pub const REQUEST_ID: HeaderName = HeaderName::from_static("x-request-id");

/// Directory name of the embedded default model under `weights/`.
pub const DEFAULT_MODEL: &str = "mapmae-small";
/// Random weights with the service geometry, served (and flagged untrained) when the trained
/// default is absent.
pub const PLACEHOLDER_MODEL: &str = "placeholder-untrained";

#[derive(Debug, thiserror::Error)]
pub enum StartError {
    #[error("cannot load the model from {path}: {source}")]
    Model {
        path: String,
        #[source]
        source: crate::model::ModelError,
    },
    #[error("{0}")]
    Config(String),
    #[error("cannot bind {addr}: {source}")]
    Bind {
        addr: String,
        #[source]
        source: std::io::Error,
    },
    #[error("warm-up forward failed: {0}")]
    WarmUp(String),
}

fn sha256_file(path: &Path) -> String {
    match std::fs::read(path) {
        Ok(bytes) => format!("{:x}", Sha256::digest(&bytes)),
        Err(_) => String::new(),
    }
}

/// Reads the licence a model card (`README.md` beside the weights) declares on a line of its
/// own, if any. Cards are written for people, so the line may be Markdown (`Licence: **MIT**`,
/// `**License:** MIT.`) or a Hub front-matter key (`license: mit`); either spelling and any
/// case of the key count, and the emphasis and closing full stop are not part of the answer.
fn card_licence(dir: &Path) -> Option<String> {
    let text = std::fs::read_to_string(dir.join("README.md")).ok()?;
    let unmarked = |s: &str| s.replace(['*', '`'], "").trim().to_string();
    text.lines().find_map(|line| {
        let (key, value) = line.split_once(':')?;
        let key = unmarked(key)
            .trim_start_matches(['-', '#', ' '])
            .to_ascii_lowercase();
        let value = unmarked(value).trim_end_matches('.').trim().to_string();
        (matches!(key.as_str(), "licence" | "license") && !value.is_empty()).then_some(value)
    })
}

/// Loads the predictor a `--model` value names.
pub fn load_predictor(
    model: Option<&str>,
) -> Result<(Arc<dyn MapPredictor>, ModelInfo), StartError> {
    let size = crate::grid::MAP_SIZE;
    let patch = crate::grid::PATCH;
    let baseline = |kind, id: &str| -> (Arc<dyn MapPredictor>, ModelInfo) {
        (
            Arc::new(Baseline::new(kind, size, patch)),
            ModelInfo {
                id: id.into(),
                sha256: String::new(),
                learned: false,
                licence: "Apache-2.0".into(),
                untrained: false,
                config: None,
                parameters: None,
                label_bias: [0.0; 3],
            },
        )
    };
    let dir = match model {
        Some("nearest") => return Ok(baseline(BaselineKind::Nearest, "nearest")),
        Some("unknown-as-free") => {
            return Ok(baseline(BaselineKind::UnknownAsFree, "unknown-as-free"))
        }
        Some(m) => std::path::PathBuf::from(m),
        None => ServerConfig::default_model_dir(),
    };
    if !dir.is_dir() {
        return Err(StartError::Config(format!(
            "model `{}` is neither a directory with config.json + model.safetensors nor a baseline \
             (nearest, unknown-as-free); Hub ids need the `hub` feature and a network",
            dir.display()
        )));
    }
    let device = candle_core::Device::Cpu;
    let mae = Mae::load_dir(&dir, &device).map_err(|source| {
        // Name the file at fault: read errors and config errors carry their own path; anything
        // else (truncated file, missing or mis-shaped tensor) is the weights not fitting the
        // shapes config.json declares.
        let path = match &source {
            ModelError::Io { path, .. } | ModelError::Config { path, .. } => path.clone(),
            _ => dir.join("model.safetensors"),
        };
        StartError::Model {
            path: path.display().to_string(),
            source,
        }
    })?;
    let cfg = mae.config().clone();
    let labels =
        crate::labels::LabelRule::load_dir(&dir).map_err(|e| StartError::Config(e.to_string()))?;
    let id = dir
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_else(|| "mae".into());
    let untrained = dir.join("UNTRAINED").exists();
    let licence = card_licence(&dir).unwrap_or_else(|| {
        if id.contains("vit-mae") {
            "CC-BY-NC-4.0 (facebook/vit-mae weights: non-commercial)".into()
        } else {
            "unknown: see the model card".into()
        }
    });
    let info = ModelInfo {
        id: id.clone(),
        sha256: sha256_file(&dir.join("model.safetensors")),
        learned: true,
        licence,
        untrained,
        parameters: Some(cfg.parameter_count()),
        config: Some(cfg),
        label_bias: labels.bias,
    };
    Ok((
        Arc::new(MaePredictor::new(mae, id).with_labels(labels)),
        info,
    ))
}

/// A `--model` that is neither a directory nor a baseline but looks like `owner/name` is
/// downloaded from the Hub when the `hub` feature is on; otherwise it is passed through (and
/// `load_predictor` explains what it accepts).
async fn resolve_model(model: Option<&str>) -> Result<Option<String>, StartError> {
    let Some(m) = model else { return Ok(None) };
    let is_hub_id = !Path::new(m).exists() && m.split('/').count() == 2 && !m.starts_with('.');
    #[cfg(feature = "hub")]
    if is_hub_id {
        tracing::info!(repo = m, "downloading from the Hugging Face Hub");
        let dir = crate::model::hub::fetch(m, None)
            .await
            .map_err(|source| StartError::Model {
                path: m.to_string(),
                source,
            })?;
        return Ok(Some(dir.display().to_string()));
    }
    #[cfg(not(feature = "hub"))]
    if is_hub_id {
        return Err(StartError::Config(format!(
            "`{m}` looks like a Hub id, but this build has no `hub` feature: download config.json + model.safetensors \
             (for facebook/vit-mae-large from revision refs/pr/1) and pass the directory"
        )));
    }
    Ok(Some(m.to_string()))
}

/// Builds the state around an already loaded predictor (tests pass tiny models here).
pub fn build_state(
    config: ServerConfig,
    predictor: Arc<dyn MapPredictor>,
    model: ModelInfo,
) -> SharedState {
    let layout = Layout::choose(
        model.parameters,
        Layout::available_cores(),
        (config.workers > 0).then_some(config.workers),
        (config.threads > 0).then_some(config.threads),
    );
    tracing::info!(
        workers = layout.workers,
        threads = layout.threads,
        "inference layout"
    );
    let engine = Engine::start(
        predictor,
        EngineConfig {
            workers: layout.workers,
            threads: layout.threads,
            max_batch: config.max_batch,
            queue_depth: config.queue_depth,
            batch_wait: Duration::from_millis(config.batch_wait_ms),
        },
    );
    Arc::new(AppState {
        engine,
        access: Arc::default(),
        limits: DecodeLimits {
            max_pixels: config.max_pixels,
        },
        permits: Arc::new(Semaphore::new(config.max_concurrent.max(1))),
        model,
        metrics: metrics::handle(),
        started: Instant::now(),
        config,
    })
}

/// Whether `candidate` is the configured key. Both are hashed first, so the comparison always
/// covers 32 bytes whatever the lengths, and `ct_eq` never stops at the first differing byte:
/// the answer's timing says nothing about how much of a guess was right, nor the key's length.
fn key_matches(key: &str, candidate: Option<&str>) -> bool {
    let Some(candidate) = candidate else {
        return false;
    };
    let want = Sha256::digest(key.as_bytes());
    let got = Sha256::digest(candidate.as_bytes());
    want.as_slice().ct_eq(got.as_slice()).into()
}

async fn require_key(State(st): State<SharedState>, req: Request, next: Next) -> Response {
    if let Some(key) = &st.config.api_key {
        let h = req.headers();
        let bearer = h
            .get(axum::http::header::AUTHORIZATION)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.strip_prefix("Bearer "));
        let plain = h.get("x-api-key").and_then(|v| v.to_str().ok());
        // Both are checked (no short-circuit), so which header carried the key does not show.
        let ok = key_matches(key.as_str(), bearer) | key_matches(key.as_str(), plain);
        if !ok {
            return ApiError::Unauthorized.into_response();
        }
    }
    next.run(req).await
}

/// hyper's read buffer bounds headers only roughly (one read may overshoot it and still parse),
/// so the exact `--max-header-bytes` is enforced here on what was parsed, as HTTP/1 wire bytes.
async fn limit_headers(State(st): State<SharedState>, req: Request, next: Next) -> Response {
    let line = req.method().as_str().len()
        + req.uri().path_and_query().map_or(1, |p| p.as_str().len())
        + " HTTP/1.1\r\n ".len();
    let fields: usize = req
        .headers()
        .iter()
        .map(|(name, value)| name.as_str().len() + value.len() + ": \r\n".len())
        .sum();
    let limit = st.config.max_header_bytes;
    if (line + fields) as u64 > limit {
        return ApiError::HeadersTooLarge(format!(
            "request line and headers exceed {limit} bytes (--max-header-bytes)"
        ))
        .into_response();
    }
    next.run(req).await
}

async fn not_found() -> ApiError {
    ApiError::NotFound("no such endpoint; see /docs".into())
}

/// The router adds `Allow` to this answer, so a client learns the right method from either.
async fn method_not_allowed(method: axum::http::Method) -> ApiError {
    ApiError::MethodNotAllowed(format!(
        "this endpoint does not take {method}; the Allow header lists the methods it does"
    ))
}

fn panic_response(_: Box<dyn std::any::Any + Send + 'static>) -> Response {
    ApiError::Internal("a handler panicked".into()).into_response()
}

/// The full router. The state is attached here (not per connection), so limits are global.
pub fn router(state: SharedState) -> Router {
    let api = Router::new()
        .route("/v1/inpaint", post(routes::predict::inpaint))
        .route("/v1/uncertainty", post(routes::predict::uncertainty))
        .route("/v1/occupancy/predict", post(routes::predict::occupancy))
        .route("/v1/plan/navigate", post(routes::plan::navigate))
        .route("/v1/plan/explore", post(routes::plan::explore))
        .route_layer(middleware::from_fn_with_state(state.clone(), require_key));
    let open = Router::new()
        .route("/health", get(routes::probe::health))
        .route("/live", get(routes::probe::live))
        .route("/info", get(routes::probe::info))
        .route("/metrics", get(routes::probe::metrics));
    let app = Router::new()
        .merge(api)
        .merge(open)
        .merge(viewer::routes())
        .merge(SwaggerUi::new("/docs").url("/openapi.json", openapi::document()))
        .method_not_allowed_fallback(method_not_allowed)
        .fallback(not_found)
        .layer(DefaultBodyLimit::max(state.config.payload_limit))
        .layer(CatchPanicLayer::custom(panic_response));
    let app = match cors(&state.config.cors_origins) {
        Some(layer) => app.layer(layer),
        None => app,
    };
    app.layer(middleware::from_fn_with_state(state.clone(), limit_headers))
        .layer(PropagateRequestIdLayer::x_request_id())
        .layer(
            TraceLayer::new_for_http()
                .make_span_with(request_span)
                .on_response(access::AccessLog(state.access.clone())),
        )
        .layer(SetRequestIdLayer::x_request_id(MakeRequestUuid))
        .with_state(state)
}

/// The span every log line of a request is recorded in: method, path and request id only. No
/// headers (they carry the API key) and no query beyond the path's own (bodies and keys never
/// reach the log).
fn request_span(req: &Request) -> tracing::Span {
    let id = req
        .headers()
        .get(REQUEST_ID)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("-");
    tracing::info_span!(
        "request",
        request_id = %id,
        method = %req.method(),
        path = %req.uri().path(),
    )
}

/// No configured origin, no CORS headers at all: browsers then refuse to hand other sites'
/// pages the answers. Configured origins get exactly what a browser client needs, nothing
/// broader (no wildcard, no credentials).
fn cors(origins: &[HeaderValue]) -> Option<CorsLayer> {
    if origins.is_empty() {
        return None;
    }
    Some(
        CorsLayer::new()
            .allow_origin(AllowOrigin::list(origins.iter().cloned()))
            .allow_methods([Method::GET, Method::POST])
            .allow_headers([
                header::CONTENT_TYPE,
                header::AUTHORIZATION,
                HeaderName::from_static("x-api-key"),
                REQUEST_ID,
            ])
            .expose_headers([REQUEST_ID, header::RETRY_AFTER])
            .max_age(Duration::from_secs(600)),
    )
}

/// Resolves on SIGTERM or Ctrl-C.
pub async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! { _ = ctrl_c => {}, _ = term => {} }
}

/// Loads, warms up, binds and serves until `shutdown` resolves; then reports not ready,
/// accepts no new connections, lets in-flight requests finish (their jobs included), and
/// stops the workers once the queue is empty.
pub async fn serve(
    config: ServerConfig,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
    on_bound: impl FnOnce(std::net::SocketAddr),
) -> Result<(), StartError> {
    let addr = config.addr().map_err(StartError::Config)?;
    let model = resolve_model(config.model.as_deref()).await?;
    let (predictor, info) = load_predictor(model.as_deref())?;
    if info.untrained {
        tracing::warn!(model = %info.id, "serving UNTRAINED placeholder weights: predictions are not meaningful");
    }
    let state = build_state(config, predictor, info);
    let warm = state
        .engine
        .warm_up()
        .await
        .map_err(|e| StartError::WarmUp(e.to_string()))?;
    tracing::info!(model = %state.model.id, warm_up_ms = warm.as_millis() as u64, "model ready");
    let listener = tokio::net::TcpListener::bind(addr)
        .await
        .map_err(|source| StartError::Bind {
            addr: addr.to_string(),
            source,
        })?;
    let bound = listener.local_addr().map_err(|source| StartError::Bind {
        addr: addr.to_string(),
        source,
    })?;
    tracing::info!(%bound, "listening");
    on_bound(bound);
    let engine = state.engine.clone();
    let access = state.access.clone();
    let summary_s = state.config.log_summary_s;
    let summaries = access
        .clone()
        .spawn_summaries(Duration::from_secs(summary_s));
    let http = http1_builder(&state.config);
    let app = router(state);
    let graceful = GracefulShutdown::new();
    tokio::pin!(shutdown);
    loop {
        tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok((stream, _)) => {
                    // Answers leave as soon as they are written: under Nagle's algorithm a
                    // reply's short last segment may wait for the ACK of the one before it.
                    // (On loopback here it made no measurable difference either way.)
                    if let Err(e) = stream.set_nodelay(true) {
                        tracing::debug!(error = %e, "could not set TCP_NODELAY");
                    }
                    let service = TowerToHyperService::new(app.clone());
                    let conn = http.serve_connection(TokioIo::new(stream), service);
                    let conn = graceful.watch(conn);
                    tokio::spawn(async move {
                        // A client that stalls past the header timeout, sends oversized
                        // headers or hangs up ends here: its connection, nothing else.
                        if let Err(e) = conn.await {
                            tracing::debug!(error = %e, "connection closed with an error");
                        }
                    });
                }
                // Out of file descriptors and the like: wait instead of spinning; the
                // connections already open keep being served.
                Err(e) => {
                    tracing::warn!(error = %e, "accept failed");
                    tokio::time::sleep(Duration::from_millis(100)).await;
                }
            },
            _ = &mut shutdown => break,
        }
    }
    drop(listener);
    tracing::info!("shutting down: no new connections, finishing requests in flight");
    engine.mark_draining();
    graceful.shutdown().await;
    let _ = tokio::task::spawn_blocking(move || engine.join()).await;
    summaries.abort();
    // The last, partial window: what the drain answered.
    access.log(summary_s);
    Ok(())
}

/// HTTP/1 with the slow-client limits: the request line and headers must arrive within the
/// header read timeout and fit the header size limit, or the connection is closed (431 for
/// oversized headers).
fn http1_builder(config: &ServerConfig) -> hyper::server::conn::http1::Builder {
    let mut b = hyper::server::conn::http1::Builder::new();
    b.timer(TokioTimer::new())
        .header_read_timeout(Duration::from_millis(config.header_read_timeout_ms))
        .max_buf_size(usize::try_from(config.max_header_bytes).unwrap_or(usize::MAX));
    b
}

/// A server running on a background task, for tests and for applications that embed the
/// service: `spawn` returns once it is bound and ready.
pub struct Spawned {
    pub addr: std::net::SocketAddr,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    handle: tokio::task::JoinHandle<Result<(), StartError>>,
}

impl Spawned {
    /// `http://127.0.0.1:PORT`.
    pub fn url(&self) -> String {
        format!("http://{}", self.addr)
    }

    /// Graceful shutdown (as on SIGTERM), waiting until in-flight work is done.
    pub async fn stop(mut self) -> Result<(), StartError> {
        if let Some(tx) = self.stop.take() {
            let _ = tx.send(());
        }
        match self.handle.await {
            Ok(r) => r,
            Err(e) => Err(StartError::Config(format!("server task failed: {e}"))),
        }
    }
}

/// Starts `serve` on a tokio task and waits until the listener is bound (after warm-up).
pub async fn spawn(config: ServerConfig) -> Result<Spawned, StartError> {
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let (addr_tx, addr_rx) = tokio::sync::oneshot::channel();
    let handle = tokio::spawn(async move {
        serve(
            config,
            async move {
                let _ = stop_rx.await;
            },
            move |a| {
                let _ = addr_tx.send(a);
            },
        )
        .await
    });
    match addr_rx.await {
        Ok(addr) => Ok(Spawned {
            addr,
            stop: Some(stop_tx),
            handle,
        }),
        // The sender was dropped: serve returned before binding; report its error.
        Err(_) => match handle.await {
            Ok(Err(e)) => Err(e),
            Ok(Ok(())) => Err(StartError::Config("server exited before binding".into())),
            Err(e) => Err(StartError::Config(format!("server task failed: {e}"))),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::key_matches;

    #[test]
    fn only_the_exact_key_matches_whatever_the_length() {
        let key = "0123456789abcdef";
        assert!(key_matches(key, Some(key)));
        for wrong in [
            "0123456789abcdeg",
            "1123456789abcdef",
            "0123456789abcde",
            "0123456789abcdef0",
            "",
            "x",
            &"0123456789abcdef".repeat(64),
        ] {
            assert!(!key_matches(key, Some(wrong)), "{wrong} matched");
        }
        assert!(!key_matches(key, None));
    }
}
