//! The whole HTTP API in-process: arbitrary bodies, content types and query strings sent through
//! the real axum router (every extractor, validation and handler) on the built-in `nearest`
//! baseline predictor, which answers like a model without a model's cost. Input layout: one byte
//! picks the endpoint, one the content type, one the query length, then the query, then the body.
//! No answer may be a 5xx (none is documented for a single caller on an idle server), and every
//! error answer has the one JSON error shape.
#![no_main]
use std::sync::OnceLock;

use axum::body::Body;
use axum::http::Request;
use axum::Router;
use libfuzzer_sys::fuzz_target;
use mapmae::server::{self, ServerConfig};
use mapmae_fuzz::LIMITS;
use tower::ServiceExt;

const ENDPOINTS: [(&str, &str); 8] = [
    ("POST", "/v1/inpaint"),
    ("POST", "/v1/uncertainty"),
    ("POST", "/v1/occupancy/predict"),
    ("POST", "/v1/plan/navigate"),
    ("POST", "/v1/plan/explore"),
    ("GET", "/health"),
    ("GET", "/info"),
    ("POST", "/nowhere"),
];

const TYPES: [&str; 5] = [
    "application/json",
    "image/png",
    "image/x-portable-graymap",
    "text/plain",
    "application/json; charset=utf-8",
];

fn app() -> &'static (tokio::runtime::Runtime, Router) {
    static APP: OnceLock<(tokio::runtime::Runtime, Router)> = OnceLock::new();
    APP.get_or_init(|| {
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .enable_all()
            .build()
            .unwrap();
        let mut config = ServerConfig::for_model("nearest");
        config.workers = 1;
        config.max_pixels = LIMITS.max_pixels;
        config.payload_limit = 1 << 20;
        let router = rt.block_on(async {
            let (predictor, info) = server::load_predictor(config.model.as_deref()).unwrap();
            let state = server::build_state(config, predictor, info);
            state.engine.warm_up().await.unwrap();
            server::router(state)
        });
        (rt, router)
    })
}

fuzz_target!(|data: &[u8]| {
    let [e, t, q, rest @ ..] = data else {
        return;
    };
    let (method, path) = ENDPOINTS[*e as usize % ENDPOINTS.len()];
    let (query, body) = rest.split_at((*q as usize).min(rest.len()));
    let Ok(query) = std::str::from_utf8(query) else {
        return;
    };
    let uri = if query.is_empty() {
        path.to_string()
    } else {
        format!("{path}?{query}")
    };
    let Ok(req) = Request::builder()
        .method(method)
        .uri(uri)
        .header("content-type", TYPES[*t as usize % TYPES.len()])
        .body(Body::from(body.to_vec()))
    else {
        return;
    };
    let (rt, router) = app();
    let (status, bytes) = rt.block_on(async {
        let resp = router
            .clone()
            .oneshot(req)
            .await
            .expect("the router is infallible");
        let status = resp.status();
        let bytes = axum::body::to_bytes(resp.into_body(), usize::MAX)
            .await
            .expect("the body streams");
        (status, bytes)
    });
    assert!(
        !status.is_server_error(),
        "{method} {path}: {status}: {}",
        String::from_utf8_lossy(&bytes)
    );
    if status.is_client_error() {
        let v: serde_json::Value = serde_json::from_slice(&bytes)
            .unwrap_or_else(|_| panic!("{status} body is not JSON: {bytes:?}"));
        assert!(
            v["error"].as_str().is_some_and(|s| !s.is_empty()),
            "no message: {v}"
        );
        assert!(v["error_type"].as_str().is_some(), "no error_type: {v}");
    }
});
