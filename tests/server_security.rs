//! Security basics and hostile clients: the API key, request ids in answers and logs, CORS off
//! unless configured, and (over real sockets on 127.0.0.1) clients that trickle headers or
//! bodies, or send oversized headers.

mod common;

use axum::http::{Request, StatusCode};
use common::*;
use mapmae::server::ServerConfig;
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

const KEY: &str = "k3y-that-must-never-be-logged";

fn keyed_config() -> ServerConfig {
    let mut cfg = config();
    cfg.api_key = Some(KEY.into());
    cfg
}

fn inpaint_with(header: Option<(&str, String)>) -> Request<axum::body::Body> {
    let mut req = Request::post("/v1/inpaint").header("content-type", "image/png");
    if let Some((name, value)) = header {
        req = req.header(name, value);
    }
    req.body(axum::body::Body::from(png(&floor_map().to_rgb())))
        .unwrap()
}

#[tokio::test]
async fn the_right_key_is_accepted_and_wrong_or_missing_keys_are_refused() {
    let (app, _) = app_with(keyed_config()).await;
    for (name, value) in [
        ("authorization", format!("Bearer {KEY}")),
        ("x-api-key", KEY.to_string()),
    ] {
        let (s, _, b) = send(&app, inpaint_with(Some((name, value)))).await;
        assert_eq!(s, StatusCode::OK, "{name}: {}", String::from_utf8_lossy(&b));
    }
    // Same length with the last byte changed, a prefix, an extension, empty, other scheme.
    let mut same_len = KEY.as_bytes().to_vec();
    *same_len.last_mut().unwrap() ^= 1;
    let same_len = String::from_utf8(same_len).unwrap();
    let wrong = [
        ("x-api-key", same_len.clone()),
        ("authorization", format!("Bearer {same_len}")),
        ("x-api-key", KEY[..KEY.len() - 1].to_string()),
        ("x-api-key", format!("{KEY}x")),
        ("x-api-key", String::new()),
        ("authorization", format!("Basic {KEY}")),
        ("authorization", KEY.to_string()),
    ];
    for (name, value) in wrong {
        let (s, _, b) = send(&app, inpaint_with(Some((name, value.clone())))).await;
        assert_eq!(s, StatusCode::UNAUTHORIZED, "{name}: {value} accepted");
        assert_eq!(error_type(&b), "unauthorized");
    }
    let (s, _, b) = send(&app, inpaint_with(None)).await;
    assert_eq!(s, StatusCode::UNAUTHORIZED);
    assert_eq!(error_type(&b), "unauthorized");
}

#[tokio::test]
async fn every_answer_carries_a_request_id_and_a_sent_one_is_echoed() {
    let (app, _) = app_with(keyed_config()).await;
    let map = png(&floor_map().to_rgb());
    let ok = Request::post("/v1/inpaint")
        .header("content-type", "image/png")
        .header("x-api-key", KEY)
        .body(axum::body::Body::from(map))
        .unwrap();
    let answers = [
        ("success", ok, StatusCode::OK),
        ("error", inpaint_with(None), StatusCode::UNAUTHORIZED),
        ("404", get("/no/such/endpoint"), StatusCode::NOT_FOUND),
        ("probe", get("/health"), StatusCode::OK),
    ];
    let mut seen = std::collections::HashSet::new();
    for (what, req, want) in answers {
        let (s, h, _) = send(&app, req).await;
        assert_eq!(s, want, "{what}");
        let id = h
            .get("x-request-id")
            .unwrap_or_else(|| panic!("{what}: no x-request-id"))
            .to_str()
            .unwrap()
            .to_string();
        assert_eq!(id.len(), 36, "{what}: {id} is not a UUID");
        assert!(seen.insert(id), "{what}: request id reused");
    }
    let sent = Request::get("/no/such/endpoint")
        .header("x-request-id", "robot-7-call-42")
        .body(axum::body::Body::empty())
        .unwrap();
    let (s, h, _) = send(&app, sent).await;
    assert_eq!(s, StatusCode::NOT_FOUND);
    assert_eq!(h.get("x-request-id").unwrap(), "robot-7-call-42");
}

/// The server binary as operators run it, logging to a file the test reads back; killed on drop.
struct Binary {
    child: std::process::Child,
    url: String,
    log: std::path::PathBuf,
    _dir: tempfile::TempDir,
}

impl Binary {
    fn start(args: &[&str]) -> Binary {
        let dir = tempfile::tempdir().unwrap();
        let log = dir.path().join("stderr.log");
        let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_mapmae-server"));
        cmd.args(["--port", "0", "--model"])
            .arg(tiny_model_dir())
            .args(args)
            .env("MAPMAE_LOG", "debug")
            .stderr(std::fs::File::create(&log).unwrap());
        let (child, addr) = start_binary(&mut cmd, || {
            format!(
                "stderr: {}",
                std::fs::read_to_string(&log).unwrap_or_default()
            )
        });
        let url = format!("http://{addr}");
        Binary {
            child,
            url,
            log,
            _dir: dir,
        }
    }

    fn logs(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap()
    }
}

impl Drop for Binary {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn logs_carry_the_request_id_and_never_the_key_or_the_body() {
    let server = tokio::task::spawn_blocking(|| Binary::start(&["--api-key", KEY]))
        .await
        .unwrap();
    let body_marker = "BODY-MARKER-0xC0FFEE";
    let c = reqwest::Client::new();
    let inpaint = || c.post(format!("{}/v1/inpaint", server.url));
    let requests = [
        (
            "id-accepted-1",
            inpaint()
                .header("content-type", "image/png")
                .header("authorization", format!("Bearer {KEY}"))
                .body(png(&floor_map().to_rgb())),
            200,
        ),
        (
            "id-bad-json-2",
            inpaint()
                .header("content-type", "application/json")
                .header("x-api-key", KEY)
                .body(format!("{{\"image\": \"{body_marker}\"")),
            400,
        ),
        (
            "id-wrong-key-3",
            inpaint()
                .header("content-type", "application/json")
                .header("x-api-key", format!("{KEY}-wrong"))
                .body(body_marker),
            401,
        ),
    ];
    for (id, req, want) in requests {
        let r = req.header("x-request-id", id).send().await.unwrap();
        assert_eq!(r.status().as_u16(), want, "{id}");
        assert_eq!(r.headers().get("x-request-id").unwrap(), id);
    }
    // The response line is written as the body is handed over; give it a moment.
    let mut text = String::new();
    for _ in 0..50 {
        text = server.logs();
        if text.contains("id-wrong-key-3") && text.matches("finished processing").count() >= 3 {
            break;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    for id in ["id-accepted-1", "id-bad-json-2", "id-wrong-key-3"] {
        let lines: Vec<&str> = text.lines().filter(|l| l.contains(id)).collect();
        assert!(
            lines.iter().any(|l| l.contains("status=")),
            "no response line for {id} in:\n{text}"
        );
    }
    assert!(!text.contains(KEY), "the API key was logged:\n{text}");
    assert!(!text.contains(body_marker), "a body was logged:\n{text}");
    assert!(
        !text.to_ascii_lowercase().contains("authorization"),
        "headers were logged:\n{text}"
    );
}

fn preflight(origin: &str) -> Request<axum::body::Body> {
    Request::options("/v1/inpaint")
        .header("origin", origin)
        .header("access-control-request-method", "POST")
        .header("access-control-request-headers", "content-type,x-api-key")
        .body(axum::body::Body::empty())
        .unwrap()
}

#[tokio::test]
async fn cors_is_off_by_default_and_only_configured_origins_are_allowed() {
    let app = app().await;
    let (_, h, _) = send(&app, preflight("https://app.example.com")).await;
    let cors: Vec<_> = h
        .keys()
        .filter(|k| k.as_str().starts_with("access-control-"))
        .collect();
    assert!(
        cors.is_empty(),
        "CORS headers without configuration: {cors:?}"
    );

    let mut cfg = config();
    cfg.cors_origins = vec!["https://app.example.com".parse().unwrap()];
    let (app, _) = app_with(cfg).await;
    let (s, h, _) = send(&app, preflight("https://app.example.com")).await;
    assert!(s.is_success(), "{s}");
    assert_eq!(
        h.get("access-control-allow-origin").unwrap(),
        "https://app.example.com"
    );
    let methods = h
        .get("access-control-allow-methods")
        .unwrap()
        .to_str()
        .unwrap();
    assert!(methods.contains("POST"), "{methods}");
    let allowed = h
        .get("access-control-allow-headers")
        .unwrap()
        .to_str()
        .unwrap();
    assert!(allowed.contains("x-api-key"), "{allowed}");
    assert!(h.get("access-control-allow-credentials").is_none());

    let (_, h, _) = send(&app, preflight("https://evil.example.com")).await;
    assert!(
        h.get("access-control-allow-origin").is_none(),
        "another origin was allowed: {h:?}"
    );
    // An actual request from the allowed origin can read the request id.
    let req = Request::get("/health")
        .header("origin", "https://app.example.com")
        .body(axum::body::Body::empty())
        .unwrap();
    let (_, h, _) = send(&app, req).await;
    let exposed = h
        .get("access-control-expose-headers")
        .unwrap()
        .to_str()
        .unwrap();
    assert!(exposed.contains("x-request-id"), "{exposed}");
}

/// Reads until the server closes the connection (or resets it); what it sent before.
async fn read_until_closed(stream: &mut TcpStream, within: Duration) -> Vec<u8> {
    let mut got = Vec::new();
    let read = tokio::time::timeout(within, async {
        let mut buf = [0u8; 4096];
        loop {
            match stream.read(&mut buf).await {
                Ok(0) | Err(_) => break,
                Ok(n) => got.extend_from_slice(&buf[..n]),
            }
        }
    })
    .await;
    assert!(read.is_ok(), "the server kept the connection open");
    got
}

/// Sends `request` on a fresh connection and reads the answer until the server closes it.
/// Writing may fail once the server hangs up on an oversized request; what it sent still counts.
async fn raw_answer(addr: std::net::SocketAddr, request: &[u8]) -> Vec<u8> {
    let mut s = TcpStream::connect(addr).await.unwrap();
    let _ = s.write_all(request).await;
    read_until_closed(&mut s, Duration::from_secs(5)).await
}

async fn health_ok(base: &str) {
    let r = reqwest::Client::new()
        .get(format!("{base}/health"))
        .timeout(Duration::from_secs(5))
        .send()
        .await
        .expect("a normal client is answered");
    assert_eq!(r.status(), 200);
}

/// After a hostile client, a normal one is still answered, and shutdown is prompt.
async fn serves_then_stops(server: mapmae::server::Spawned) {
    health_ok(&server.url()).await;
    tokio::time::timeout(Duration::from_secs(10), server.stop())
        .await
        .expect("shuts down")
        .unwrap();
}

/// The `error_type` of a raw HTTP/1 answer's JSON body.
fn raw_error_type(answer: &str) -> String {
    let body = answer.split_once("\r\n\r\n").map_or("", |(_, b)| b);
    error_type(body.as_bytes())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_that_stalls_in_its_headers_is_cut_off_while_others_are_served() {
    let mut cfg = config();
    cfg.header_read_timeout_ms = 300;
    let server = spawn_server(cfg).await;
    let base = server.url();
    // One sends half a request line, one sends headers without the blank line, one nothing.
    let partials: [&[u8]; 3] = [
        b"GET /health HT",
        b"GET /health HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: 1\r\n",
        b"",
    ];
    let mut slow = Vec::new();
    for p in partials {
        let mut s = TcpStream::connect(server.addr).await.unwrap();
        s.write_all(p).await.unwrap();
        slow.push(s);
    }
    let t0 = Instant::now();
    // Meanwhile a normal client on its own connection is answered at once.
    health_ok(&base).await;
    assert!(
        t0.elapsed() < Duration::from_millis(250),
        "{:?}",
        t0.elapsed()
    );
    for (i, s) in slow.iter_mut().enumerate() {
        let got = read_until_closed(s, Duration::from_secs(5)).await;
        let text = String::from_utf8_lossy(&got);
        // hyper either closes silently or answers 408 before closing; never a 200.
        assert!(
            got.is_empty() || text.starts_with("HTTP/1.1 408"),
            "slow client {i} got: {text}"
        );
    }
    let waited = t0.elapsed();
    assert!(
        waited >= Duration::from_millis(200) && waited < Duration::from_secs(3),
        "cut off after {waited:?}, not after the 300 ms header timeout"
    );
    serves_then_stops(server).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_trickled_body_gets_408_after_the_body_timeout() {
    let mut cfg = config();
    cfg.body_read_timeout_ms = 300;
    let server = spawn_server(cfg).await;
    let mut s = TcpStream::connect(server.addr).await.unwrap();
    s.write_all(
        b"POST /v1/inpaint HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: image/png\r\n\
          Content-Length: 100000\r\n\r\n",
    )
    .await
    .unwrap();
    let t0 = Instant::now();
    let (mut rd, mut wr) = s.into_split();
    // One byte every 50 ms: each byte well within any per-read timeout, the whole far past
    // the body deadline.
    let trickle = tokio::spawn(async move {
        for _ in 0..200 {
            if wr.write_all(b"x").await.is_err() {
                break;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    });
    let mut got = Vec::new();
    let mut buf = [0u8; 4096];
    let read = tokio::time::timeout(Duration::from_secs(5), async {
        loop {
            match rd.read(&mut buf).await {
                Ok(0) | Err(_) => break,
                Ok(n) => {
                    got.extend_from_slice(&buf[..n]);
                    if got.windows(4).any(|w| w == b"\r\n\r\n") && got.ends_with(b"}") {
                        break;
                    }
                }
            }
        }
    })
    .await;
    let waited = t0.elapsed();
    trickle.abort();
    assert!(read.is_ok(), "no answer to a trickled body within 5 s");
    let text = String::from_utf8_lossy(&got);
    assert!(text.starts_with("HTTP/1.1 408"), "{text}");
    assert!(text.to_ascii_lowercase().contains("x-request-id"), "{text}");
    assert_eq!(raw_error_type(&text), "timeout");
    assert!(
        waited >= Duration::from_millis(250) && waited < Duration::from_secs(3),
        "answered after {waited:?}, not after the 300 ms body timeout"
    );
    serves_then_stops(server).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn oversized_headers_get_431_or_a_closed_connection_and_the_server_keeps_serving() {
    let server = spawn_server(config()).await;
    let request = |header_bytes: usize| {
        format!(
            "GET /health HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Big: {}\r\nConnection: close\r\n\r\n",
            "a".repeat(header_bytes)
        )
    };
    // 4 KiB of headers is ordinary and answered.
    let got = raw_answer(server.addr, request(4096).as_bytes()).await;
    assert!(
        got.starts_with(b"HTTP/1.1 200"),
        "{}",
        String::from_utf8_lossy(&got)
    );
    // 100 KiB is past the 64 KiB default limit.
    let got = raw_answer(server.addr, request(100 * 1024).as_bytes()).await;
    let text = String::from_utf8_lossy(&got);
    // hyper's buffer bound overshoots by a read, so the server's own limit answers this one,
    // in the JSON error shape and with a request id.
    assert!(
        text.starts_with("HTTP/1.1 431"),
        "100 KiB of headers got: {text}"
    );
    assert!(text.contains("x-request-id"), "{text}");
    assert_eq!(raw_error_type(&text), "payload_too_large");
    // Many small headers: past hyper's count limit of 100.
    let many: String = (0..500).map(|i| format!("X-H{i}: v\r\n")).collect();
    let got = raw_answer(
        server.addr,
        format!("GET /health HTTP/1.1\r\nHost: 127.0.0.1\r\n{many}\r\n").as_bytes(),
    )
    .await;
    let text = String::from_utf8_lossy(&got);
    // hyper refuses these itself, before any of the server's code runs.
    assert!(text.starts_with("HTTP/1.1 431"), "500 headers got: {text}");
    // And a megabyte of headers is cut off (431, or closed while it is still being sent).
    let got = raw_answer(server.addr, request(1024 * 1024).as_bytes()).await;
    let text = String::from_utf8_lossy(&got);
    assert!(
        got.is_empty() || text.starts_with("HTTP/1.1 431"),
        "1 MiB of headers got: {text}"
    );
    serves_then_stops(server).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_closes_idle_connections_at_once_and_stalled_ones_by_the_header_timeout() {
    let mut cfg = config();
    cfg.header_read_timeout_ms = 800;
    let server = spawn_server(cfg).await;
    // An idle keep-alive connection after one answered request...
    let mut idle = TcpStream::connect(server.addr).await.unwrap();
    idle.write_all(b"GET /live HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
        .await
        .unwrap();
    let mut buf = [0u8; 1024];
    let n = idle.read(&mut buf).await.unwrap();
    assert!(buf[..n].starts_with(b"HTTP/1.1 200"));
    // ...and one whose request has begun but stalls: it counts as in flight, so shutdown
    // waits for it, but only until the header timeout cuts it off.
    let mut stalled = TcpStream::connect(server.addr).await.unwrap();
    stalled.write_all(b"GET /live HTTP/1.1\r\n").await.unwrap();
    tokio::time::sleep(Duration::from_millis(100)).await;
    let t0 = Instant::now();
    let stop = tokio::spawn(server.stop());
    let idle_closed = read_until_closed(&mut idle, Duration::from_secs(5)).await;
    assert!(idle_closed.is_empty());
    assert!(
        t0.elapsed() < Duration::from_millis(400),
        "the idle connection stayed open {:?} into shutdown",
        t0.elapsed()
    );
    tokio::time::timeout(Duration::from_secs(5), stop)
        .await
        .expect("shutdown waited past the header timeout")
        .unwrap()
        .unwrap();
    let waited = t0.elapsed();
    assert!(
        waited < Duration::from_secs(3),
        "shutdown took {waited:?} with an 800 ms header timeout"
    );
    let _ = read_until_closed(&mut stalled, Duration::from_secs(1)).await;
}

/// A PNG that claims `width` x `height` pixels in a valid header, followed by the start of a
/// compressed stream and nothing more: what a decompression bomb looks like before its pixels.
fn png_claiming(width: u32, height: u32) -> Vec<u8> {
    let mut png = b"\x89PNG\r\n\x1a\n".to_vec();
    let mut chunk = |kind: &[u8], data: &[u8]| {
        let mut body = kind.to_vec();
        body.extend_from_slice(data);
        png.extend_from_slice(&(data.len() as u32).to_be_bytes());
        png.extend_from_slice(&body);
        png.extend_from_slice(&crc32fast::hash(&body).to_be_bytes());
    };
    let mut ihdr = width.to_be_bytes().to_vec();
    ihdr.extend_from_slice(&height.to_be_bytes());
    ihdr.extend_from_slice(&[8, 2, 0, 0, 0]); // 8-bit RGB, deflate, no filter, no interlace
    chunk(b"IHDR", &ihdr);
    chunk(b"IDAT", &[0x78, 0x9c]); // a zlib header and no data
    chunk(b"IEND", &[]);
    png
}

#[tokio::test]
async fn a_png_header_claiming_too_many_pixels_is_refused_before_any_allocation() {
    let mut cfg = config();
    cfg.max_pixels = 1000 * 1000;
    let (app, _) = app_with(cfg).await;
    // 60000 x 60000 RGB would be 10 GB decoded; the answer must come from the header alone.
    for (w, h) in [(60_000, 60_000), (1001, 1000)] {
        let t0 = Instant::now();
        let (s, _, b) = send(
            &app,
            post_bytes("/v1/inpaint", "image/png", png_claiming(w, h)),
        )
        .await;
        assert_eq!(
            s,
            StatusCode::UNPROCESSABLE_ENTITY,
            "{w}x{h}: {}",
            String::from_utf8_lossy(&b)
        );
        assert_eq!(error_type(&b), "validation");
        let msg = String::from_utf8_lossy(&b);
        assert!(msg.contains(&w.to_string()), "{msg}");
        assert!(
            t0.elapsed() < Duration::from_secs(1),
            "{w}x{h} took {:?}",
            t0.elapsed()
        );
    }
    // The widest row PNG allows would trip the decoder's own allocation budget; the header is
    // read first, so it is the same pixel-limit refusal as any other oversized map.
    let (s, _, b) = send(
        &app,
        post_bytes("/v1/inpaint", "image/png", png_claiming(i32::MAX as u32, 2)),
    )
    .await;
    let msg = String::from_utf8_lossy(&b);
    assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY, "{msg}");
    assert!(msg.contains("\"validation\""), "{msg}");
    // Within the limit the same header is read on and found truncated: 400, not 422.
    let (s, _, b) = send(
        &app,
        post_bytes("/v1/inpaint", "image/png", png_claiming(500, 500)),
    )
    .await;
    assert_eq!(
        s,
        StatusCode::BAD_REQUEST,
        "{}",
        String::from_utf8_lossy(&b)
    );
}
