//! Shared server state and the wrapper every model-backed handler runs in: admission (429),
//! the request deadline (504), request metrics and the timing headers.

use axum::http::{HeaderName, HeaderValue};
use axum::response::{IntoResponse, Response};
use metrics_exporter_prometheus::PrometheusHandle;
use std::future::Future;
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::Semaphore;

use super::config::ServerConfig;
use super::error::ApiError;
pub use super::wire::ModelInfo;
use crate::engine::Engine;
use crate::inference::Timings;
use crate::mapio::DecodeLimits;

pub struct AppState {
    pub engine: Engine,
    pub access: Arc<super::access::AccessSummary>,
    pub config: ServerConfig,
    pub limits: DecodeLimits,
    pub permits: Arc<Semaphore>,
    pub model: ModelInfo,
    pub metrics: PrometheusHandle,
    pub started: Instant,
}

pub type SharedState = Arc<AppState>;

/// A handler's successful answer: the response and where its time went.
pub struct Answer {
    pub response: Response,
    pub timings: Timings,
}

impl Answer {
    pub fn new(response: impl IntoResponse, timings: Timings) -> Self {
        Answer {
            response: response.into_response(),
            timings,
        }
    }
}

fn ms(d: Duration) -> HeaderValue {
    HeaderValue::from_str(&format!("{:.3}", d.as_secs_f64() * 1e3))
        .expect("a number is a valid header")
}

impl AppState {
    /// Runs a model-backed request: refuses at once past `max_concurrent`, enforces the
    /// deadline (dropping the future withdraws queued work), records metrics and adds
    /// `x-queue-time`, `x-inference-time`, `x-total-time` (milliseconds).
    pub async fn run<F>(&self, endpoint: &'static str, work: F) -> Response
    where
        F: Future<Output = Result<Answer, ApiError>>,
    {
        let start = Instant::now();
        let result = match self.permits.clone().try_acquire_owned() {
            Err(_) => Err(ApiError::overloaded(format!(
                "too many requests in flight (limit {}); retry shortly",
                self.config.max_concurrent
            ))),
            Ok(_permit) => {
                let limit = Duration::from_millis(self.config.request_timeout_ms);
                match tokio::time::timeout(limit, work).await {
                    Ok(r) => r,
                    Err(_) => Err(ApiError::Timeout(self.config.request_timeout_ms)),
                }
            }
        };
        let total = start.elapsed();
        let (mut response, timings) = match result {
            Ok(a) => (a.response, Some(a.timings)),
            Err(e) => (e.into_response(), None),
        };
        let status = response.status().as_u16().to_string();
        metrics::counter!("mapmae_requests_total", "endpoint" => endpoint, "status" => status)
            .increment(1);
        metrics::histogram!("mapmae_request_duration_seconds", "endpoint" => endpoint)
            .record(total.as_secs_f64());
        let h = response.headers_mut();
        if let Some(t) = timings {
            metrics::histogram!("mapmae_queue_duration_seconds", "endpoint" => endpoint)
                .record(t.queue.as_secs_f64());
            h.insert(HeaderName::from_static("x-queue-time"), ms(t.queue));
            h.insert(HeaderName::from_static("x-inference-time"), ms(t.inference));
        }
        h.insert(HeaderName::from_static("x-total-time"), ms(total));
        response
    }
}
