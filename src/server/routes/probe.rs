//! Probes and introspection: `/health` (ready), `/live`, `/info`, `/metrics`.

use crate::server::error::{ApiError, ErrorBody};
use crate::server::state::SharedState;
use crate::server::wire::{Info, Limits, ProbeStatus, Status};
use axum::extract::State;
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;

/// Readiness: 200 only after the warm-up forward and until shutdown begins.
#[utoipa::path(get, path = "/health", tag = "probe",
    responses((status = 200, body = Status), (status = 503, description = "warming up or shutting down", body = ErrorBody)))]
pub async fn health(State(st): State<SharedState>) -> Response {
    if st.engine.is_ready() {
        Json(Status {
            status: ProbeStatus::Ready,
        })
        .into_response()
    } else {
        ApiError::Unavailable("not ready: warming up or shutting down".into()).into_response()
    }
}

/// Liveness: 200 while the process serves HTTP.
#[utoipa::path(get, path = "/live", tag = "probe", responses((status = 200, body = Status)))]
pub async fn live() -> Json<Status> {
    Json(Status {
        status: ProbeStatus::Alive,
    })
}

/// The served model (id, checksum, licence, config), the limits and the version.
#[utoipa::path(get, path = "/info", tag = "probe", responses((status = 200, body = Info)))]
pub async fn info(State(st): State<SharedState>) -> Json<Info> {
    let c = &st.config;
    Json(Info {
        service: "mapmae".into(),
        version: env!("CARGO_PKG_VERSION").into(),
        model: st.model.clone(),
        limits: Limits {
            workers: st.engine.config().workers,
            max_batch: c.max_batch,
            max_concurrent: c.max_concurrent,
            queue_depth: c.queue_depth,
            payload_limit: c.payload_limit,
            max_pixels: c.max_pixels,
            request_timeout_ms: c.request_timeout_ms,
            max_uncertainty_samples: crate::inference::MAX_SAMPLES,
            max_uncertainty_sigma: crate::inference::MAX_SIGMA,
            max_robots: crate::planning::explore::MAX_ROBOTS,
        },
        api_key_required: c.api_key.is_some(),
        uptime_s: st.started.elapsed().as_secs_f64(),
        queued: st.engine.queue_len(),
        ready: st.engine.is_ready(),
    })
}

/// Prometheus text exposition.
#[utoipa::path(get, path = "/metrics", tag = "probe", responses((status = 200, description = "Prometheus text format", content_type = "text/plain")))]
pub async fn metrics(State(st): State<SharedState>) -> Response {
    (
        StatusCode::OK,
        [(header::CONTENT_TYPE, "text/plain; version=0.0.4")],
        st.metrics.render(),
    )
        .into_response()
}
