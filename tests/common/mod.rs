//! Shared test scaffolding: a tiny random MAE at the service's 224 px / 16 px geometry, the
//! router around it, and small maps.
#![allow(dead_code)]

pub mod venv;

use axum::body::Body;
use axum::http::{Request, StatusCode};
use axum::Router;
use image::RgbImage;
use mapmae::grid::{Class, ClassMap};
use mapmae::model::{weights, MaeConfig};
use mapmae::server::{self, ServerConfig};
use std::path::PathBuf;
use std::sync::OnceLock;
use tower::ServiceExt;

/// A minute model with the service's geometry (224 px maps, 16 px patches).
pub fn tiny_config() -> MaeConfig {
    MaeConfig::tiny_service()
}

/// Directory of the tiny random checkpoint, written once per test binary.
pub fn tiny_model_dir() -> PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("mapmae-test-model-{}", std::process::id()));
        weights::write_random_checkpoint(&dir, &tiny_config(), 42).expect("write tiny model");
        dir
    })
    .clone()
}

pub fn config() -> ServerConfig {
    let mut c = ServerConfig::for_model(tiny_model_dir().display().to_string());
    c.port = 0;
    c
}

pub async fn app_with(config: ServerConfig) -> (Router, server::SharedState) {
    let (p, info) = server::load_predictor(config.model.as_deref()).expect("load model");
    let state = server::build_state(config, p, info);
    state.engine.warm_up().await.expect("warm up");
    (server::router(state.clone()), state)
}

pub async fn app() -> Router {
    app_with(config()).await.0
}

/// The server on a real socket (an ephemeral port on 127.0.0.1), bound within a minute.
pub async fn spawn_server(mut cfg: ServerConfig) -> server::Spawned {
    cfg.port = 0;
    tokio::time::timeout(std::time::Duration::from_secs(60), server::spawn(cfg))
        .await
        .expect("bound in time")
        .expect("server starts")
}

/// A 224x224 floor: outside border, walls, two rooms and a door.
pub fn floor_map() -> ClassMap {
    let mut m = ClassMap::filled(224, 224, Class::Outside);
    for y in 20..204 {
        for x in 20..204 {
            let wall = !(23..201).contains(&y)
                || !(23..201).contains(&x)
                || ((110..113).contains(&x) && !(100..130).contains(&y));
            m.set(x, y, if wall { Class::Occupied } else { Class::Free });
        }
    }
    m
}

pub fn png(img: &RgbImage) -> Vec<u8> {
    mapmae::mapio::encode::encode_png_rgb(img).unwrap()
}

pub fn b64(bytes: &[u8]) -> String {
    mapmae::mapio::encode::base64_encode(bytes)
}

pub async fn send(
    app: &Router,
    req: Request<Body>,
) -> (StatusCode, axum::http::HeaderMap, Vec<u8>) {
    let resp = app.clone().oneshot(req).await.expect("infallible router");
    let status = resp.status();
    let headers = resp.headers().clone();
    let body = axum::body::to_bytes(resp.into_body(), usize::MAX)
        .await
        .unwrap()
        .to_vec();
    (status, headers, body)
}

pub fn post_json(uri: &str, body: &serde_json::Value) -> Request<Body> {
    Request::post(uri)
        .header("content-type", "application/json")
        .body(Body::from(serde_json::to_vec(body).unwrap()))
        .unwrap()
}

pub fn post_bytes(uri: &str, content_type: &str, body: Vec<u8>) -> Request<Body> {
    Request::post(uri)
        .header("content-type", content_type)
        .body(Body::from(body))
        .unwrap()
}

pub fn get(uri: &str) -> Request<Body> {
    Request::get(uri).body(Body::empty()).unwrap()
}

/// Asserts the one JSON error shape and returns its error_type.
pub fn error_type(body: &[u8]) -> String {
    let v: serde_json::Value = serde_json::from_slice(body)
        .unwrap_or_else(|_| panic!("error body is not JSON: {}", String::from_utf8_lossy(body)));
    assert!(
        v["error"].as_str().is_some_and(|s| !s.is_empty()),
        "no error message: {v}"
    );
    v["error_type"].as_str().expect("error_type").to_string()
}

pub fn decode_png(b64: &str) -> RgbImage {
    let bytes = mapmae::mapio::encode::base64_decode(b64).unwrap();
    image::load_from_memory(&bytes).unwrap().to_rgb8()
}

/// Spawns the server binary `cmd` describes (stdin closed, stdout piped) and waits for its
/// `listening on` line, the address it bound (`--port 0` picks a free one). Without that line
/// the child is killed and the panic adds `context()`, e.g. the log it wrote.
pub fn start_binary(
    cmd: &mut std::process::Command,
    context: impl FnOnce() -> String,
) -> (std::process::Child, std::net::SocketAddr) {
    use std::io::BufRead;
    let mut child = cmd
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("the server binary starts");
    let mut line = String::new();
    std::io::BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    match line
        .trim()
        .strip_prefix("mapmae-server listening on http://")
        .and_then(|a| a.parse().ok())
    {
        Some(addr) => (child, addr),
        None => {
            let _ = child.kill();
            panic!("no listening line: {line:?}; {}", context())
        }
    }
}
