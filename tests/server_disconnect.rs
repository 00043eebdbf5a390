//! Clients that hang up while their work waits for the model: over real sockets on 127.0.0.1,
//! their queued jobs leave the queue without a forward (counted by
//! `mapmae_engine_dropped_total`), and a client that stays is answered as if they never came.

mod common;

use common::*;
use mapmae::server::ServerConfig;
use std::time::{Duration, Instant};
use tokio::io::AsyncWriteExt;
use tokio::net::TcpStream;

/// Clients that send an uncertainty request and hang up before the answer.
const QUITTERS: usize = 12;

async fn dropped_total(base: &str) -> f64 {
    let text = reqwest::get(format!("{base}/metrics"))
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    text.lines()
        .find_map(|l| l.strip_prefix("mapmae_engine_dropped_total "))
        .and_then(|v| v.trim().parse().ok())
        .expect("/metrics reports mapmae_engine_dropped_total")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn queued_work_of_a_client_that_hangs_up_is_withdrawn_and_others_are_unaffected() {
    // The trained default, one worker, one map per forward: a 32-sample uncertainty request is
    // then 32 forwards, so the quitters' work would take seconds if it were computed.
    let mut cfg = ServerConfig::for_model(ServerConfig::default_model_dir().display().to_string());
    cfg.workers = 1;
    cfg.max_batch = 1;
    let server = spawn_server(cfg).await;
    let base = server.url();
    let addr = server.addr;
    let map = png(&floor_map().to_rgb());
    let inpaint = || async {
        reqwest::Client::new()
            .post(format!("{base}/v1/inpaint?fov_rings=2"))
            .header("content-type", "image/png")
            .body(map.clone())
            .timeout(Duration::from_secs(30))
            .send()
            .await
            .expect("the staying client is answered")
    };
    // What the staying client gets from the idle server, before anyone hangs up.
    let idle = inpaint().await.bytes().await.unwrap();
    let before = dropped_total(&base).await;

    let head = format!(
        "POST /v1/uncertainty?n=32&fov_rings=2&output=heatmap HTTP/1.1\r\nhost: {addr}\r\n\
         content-type: image/png\r\ncontent-length: {}\r\n\r\n",
        map.len()
    );
    let mut quitters = Vec::new();
    for _ in 0..QUITTERS {
        let mut s = TcpStream::connect(addr).await.unwrap();
        s.write_all(head.as_bytes()).await.unwrap();
        s.write_all(&map).await.unwrap();
        quitters.push(s);
    }
    // Long enough for every request to be read and queued, far shorter than their work.
    tokio::time::sleep(Duration::from_millis(300)).await;
    drop(quitters);

    // A client that stays: its answer is the one it would get on an idle server, and it does
    // not wait for the quitters' work.
    let t0 = Instant::now();
    let staying = inpaint().await;
    let waited = t0.elapsed();
    assert_eq!(staying.status(), 200);
    let answer = staying.bytes().await.unwrap();
    assert_eq!(
        answer, idle,
        "the answer changed with the quitters' traffic"
    );

    let mut after = dropped_total(&base).await;
    let deadline = Instant::now() + Duration::from_secs(10);
    while after - before < 1.0 && Instant::now() < deadline {
        tokio::time::sleep(Duration::from_millis(50)).await;
        after = dropped_total(&base).await;
    }
    assert!(
        after - before >= 1.0,
        "no queued job was withdrawn (dropped_total {before} -> {after})"
    );
    // 12 x 32 forwards computed would take several seconds; withdrawn, the staying client
    // waits for at most the forwards already running.
    assert!(
        waited < Duration::from_secs(3),
        "the staying client waited {waited:?} behind withdrawn work"
    );
    tokio::time::timeout(Duration::from_secs(20), server.stop())
        .await
        .expect("shuts down")
        .unwrap();
}
