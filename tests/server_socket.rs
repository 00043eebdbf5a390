//! Real-socket tests on 127.0.0.1:0: the served binary path (model load, warm-up, bind,
//! graceful shutdown), admission under excess load, and the committed OpenAPI document.

mod common;

use common::*;
use std::time::Duration;

fn client() -> reqwest::Client {
    // No connection reuse: every request is its own connection, so limits are tested as
    // global, not per connection.
    reqwest::Client::builder()
        .pool_max_idle_per_host(0)
        .build()
        .unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn excess_load_gets_429_every_admitted_request_is_answered_and_nothing_is_5xx() {
    let mut cfg = config();
    cfg.max_concurrent = 3;
    cfg.queue_depth = 2;
    cfg.max_batch = 2;
    let server = spawn_server(cfg).await;
    let base = server.url();
    let body = png(&floor_map().to_rgb());
    let c = client();
    let mut tasks = Vec::new();
    for i in 0..48 {
        let (c, url, body) = (
            c.clone(),
            format!("{base}/v1/inpaint?fov_rings={}", 1 + i % 3),
            body.clone(),
        );
        tasks.push(tokio::spawn(async move {
            let r = c
                .post(url)
                .header("content-type", "image/png")
                .body(body)
                .send()
                .await
                .unwrap();
            let status = r.status().as_u16();
            let retry = r.headers().get("retry-after").is_some();
            let bytes = r.bytes().await.unwrap();
            (status, retry, bytes)
        }));
    }
    let (mut ok, mut busy) = (0, 0);
    for t in tasks {
        let (status, retry, bytes) = t.await.unwrap();
        match status {
            200 => {
                ok += 1;
                let img =
                    image::load_from_memory(&bytes).expect("an admitted request gets its PNG");
                assert_eq!(img.width(), 224);
            }
            429 => {
                busy += 1;
                assert!(retry, "429 without Retry-After");
                assert_eq!(error_type(&bytes), "overloaded");
            }
            s => panic!("unexpected status {s}: {}", String::from_utf8_lossy(&bytes)),
        }
    }
    assert_eq!(ok + busy, 48);
    assert!(
        busy > 0,
        "no request was refused under 16x the admission limit"
    );
    assert!(ok > 0);
    // Still serving after the burst.
    let r = c.get(format!("{base}/health")).send().await.unwrap();
    assert_eq!(r.status(), 200);
    let m = c
        .get(format!("{base}/metrics"))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(m.contains("mapmae_requests_total"), "{m}");
    tokio::time::timeout(Duration::from_secs(30), server.stop())
        .await
        .expect("shuts down")
        .unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn graceful_shutdown_finishes_in_flight_requests() {
    let server = spawn_server(config()).await;
    let base = server.url();
    let body = png(&floor_map().to_rgb());
    let c = client();
    let mut tasks = Vec::new();
    for _ in 0..6 {
        let (c, url, body) = (
            c.clone(),
            format!("{base}/v1/uncertainty?fov_rings=2&n=8"),
            body.clone(),
        );
        tasks.push(tokio::spawn(async move {
            c.post(url)
                .header("content-type", "image/png")
                .body(body)
                .send()
                .await
                .map(|r| r.status().as_u16())
        }));
    }
    tokio::time::sleep(Duration::from_millis(30)).await;
    let stopping = tokio::spawn(server.stop());
    for t in tasks {
        // Either answered in full, or (sent after the listener closed) refused at connect;
        // never a 5xx.
        if let Ok(status) = t.await.unwrap() {
            assert_eq!(status, 200);
        }
    }
    tokio::time::timeout(Duration::from_secs(30), stopping)
        .await
        .expect("shuts down")
        .unwrap()
        .unwrap();
}

#[tokio::test]
async fn a_bad_model_directory_fails_to_start_with_a_clear_error() {
    let cfg = mapmae::server::ServerConfig::for_model("/definitely/not/here");
    let err = mapmae::server::serve(cfg, async {}, |_| {})
        .await
        .unwrap_err();
    assert!(err.to_string().contains("/definitely/not/here"), "{err}");
}

#[test]
fn openapi_yaml_is_current() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("openapi.yaml");
    let generated = mapmae::server::openapi::yaml();
    if std::env::var_os("MAPMAE_UPDATE_OPENAPI").is_some() {
        std::fs::write(&path, &generated).unwrap();
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        committed == generated,
        "openapi.yaml is out of date with the code: run `MAPMAE_UPDATE_OPENAPI=1 cargo test --release --test server_socket openapi` and commit it"
    );
    for p in [
        "/v1/inpaint",
        "/v1/uncertainty",
        "/v1/occupancy/predict",
        "/health",
        "/info",
        "/metrics",
    ] {
        assert!(generated.contains(p), "{p} missing from the document");
    }
}

#[tokio::test]
async fn a_hub_id_without_the_hub_feature_says_how_to_get_the_weights() {
    let cfg = mapmae::server::ServerConfig::for_model("facebook/vit-mae-large");
    let err = mapmae::server::serve(cfg, async {}, |_| {})
        .await
        .unwrap_err()
        .to_string();
    assert!(err.contains("refs/pr/1") && err.contains("hub"), "{err}");
}
