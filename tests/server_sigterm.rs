//! SIGTERM under load, on the binary operators run: every request the server admitted before
//! the signal gets its complete, correct answer; requests sent after it are refused (a 503 or
//! a refused connection), never half-answered; and the process exits 0 once the drain is done.

mod common;

use common::*;
use mapmae::server::ServerConfig;
use std::process::{Child, Command};
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

/// Clients whose requests are admitted before the signal.
const ADMITTED: usize = 12;
/// How long the admitted requests may take to be read and queued on a loaded machine.
const ADMIT_LIMIT: Duration = Duration::from_secs(20);
/// Longer than the queued work on a loaded 2-core machine, shorter than the 70 s drain bound.
const EXIT_LIMIT: Duration = Duration::from_secs(60);

/// The server process, killed if a failed assertion leaves it running.
struct Server(Child);

impl Drop for Server {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

/// Starts the binary with one worker and one map per forward, so the admitted work queues: a
/// request's samples then run as one job each, one after the other, so each request has at most
/// one job in the queue and at most one job computes.
fn start_server() -> (Server, std::net::SocketAddr) {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_mapmae-server"));
    cmd.args(["--port", "0", "--workers", "1", "--max-batch", "1"])
        .args([
            "--queue-depth",
            "1024",
            "--max-concurrent",
            "256",
            "--model",
        ])
        .arg(ServerConfig::default_model_dir())
        .env("MAPMAE_LOG", "warn");
    let (child, addr) = start_binary(&mut cmd, String::new);
    (Server(child), addr)
}

/// One request on its own connection (`connection: close`), read to the end.
async fn request(addr: std::net::SocketAddr, head: &str, body: &[u8]) -> std::io::Result<Vec<u8>> {
    let mut s = TcpStream::connect(addr).await?;
    s.write_all(head.as_bytes()).await?;
    s.write_all(body).await?;
    let mut answer = Vec::new();
    s.read_to_end(&mut answer).await?;
    Ok(answer)
}

/// Status and body of a complete HTTP/1.1 answer; `None` when it is cut short (fewer body
/// bytes than `content-length` says, or no end of headers).
fn parse(answer: &[u8]) -> Option<(u16, &[u8])> {
    let end = answer.windows(4).position(|w| w == b"\r\n\r\n")?;
    let head = std::str::from_utf8(&answer[..end]).ok()?;
    let status = head.split(' ').nth(1)?.parse().ok()?;
    let length: usize = head.lines().find_map(|l| {
        let (k, v) = l.split_once(':')?;
        k.eq_ignore_ascii_case("content-length")
            .then(|| v.trim().parse().ok())?
    })?;
    let body = &answer[end + 4..];
    (body.len() == length).then_some((status, body))
}

fn queue_size(metrics: &str) -> f64 {
    metrics
        .lines()
        .find_map(|l| l.strip_prefix("mapmae_queue_size "))
        .and_then(|v| v.trim().parse().ok())
        .expect("/metrics reports mapmae_queue_size")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_admitted_request_is_answered_in_full_and_the_server_exits_0() {
    let (mut server, addr) = tokio::task::spawn_blocking(start_server).await.unwrap();
    let map = png(&floor_map().to_rgb());
    let head = |path: &str| {
        format!(
            "POST {path} HTTP/1.1\r\nhost: {addr}\r\nconnection: close\r\n\
             content-type: image/png\r\ncontent-length: {}\r\n\r\n",
            map.len()
        )
    };
    // Eight samples, eight forwards one after the other: a request that stays a while.
    let uncertainty = head("/v1/uncertainty?n=8&fov_rings=2&output=heatmap");
    let inpaint = head("/v1/inpaint?fov_rings=2");
    // What the idle server answers; the same request under load must get the same bytes.
    let reference = request(addr, &uncertainty, &map).await.unwrap();
    let (status, expected) = parse(&reference).expect("complete reference answer");
    assert_eq!(status, 200, "{}", String::from_utf8_lossy(&reference));
    let expected = expected.to_vec();

    let admitted: Vec<_> = (0..ADMITTED)
        .map(|_| {
            let (head, map) = (uncertainty.clone(), map.clone());
            tokio::spawn(async move { request(addr, &head, &map).await })
        })
        .collect();
    // All admitted: one job computing and every other request's next job queued. Until then
    // some request may still be unread, and a request the server never read is not admitted.
    let metrics_get = format!("GET /metrics HTTP/1.1\r\nhost: {addr}\r\nconnection: close\r\n\r\n");
    let waiting = Instant::now();
    let queued = loop {
        let metrics = request(addr, &metrics_get, b"").await.unwrap();
        let queued = queue_size(&String::from_utf8_lossy(&metrics));
        if queued >= (ADMITTED - 1) as f64 {
            break queued;
        }
        assert!(
            waiting.elapsed() < ADMIT_LIMIT,
            "only {queued} jobs queued after {ADMIT_LIMIT:?}: not every request was admitted"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    };
    let signalled = Instant::now();
    let kill = Command::new("kill")
        .args(["-TERM", &server.0.id().to_string()])
        .status()
        .expect("kill runs");
    assert!(kill.success());

    // Late clients keep coming until the server is gone: each is refused, or answered in full.
    let late = tokio::spawn({
        let inpaint = inpaint.clone();
        let map = map.clone();
        async move {
            let (mut refused, mut answered) = (0usize, 0usize);
            while signalled.elapsed() < EXIT_LIMIT {
                match request(addr, &inpaint, &map).await {
                    Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => {
                        refused += 1;
                        break;
                    }
                    // Accepted by the kernel after the listener closed, then reset: not admitted.
                    Err(_) => refused += 1,
                    Ok(answer) => match parse(&answer) {
                        Some((503, _)) => refused += 1,
                        Some((200, _)) => answered += 1,
                        Some((status, body)) => panic!(
                            "late request answered {status}: {}",
                            String::from_utf8_lossy(body)
                        ),
                        // Closed before a byte of the answer: the request was not admitted.
                        None if answer.is_empty() => refused += 1,
                        None => panic!("late request got a truncated answer: {answer:?}"),
                    },
                }
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
            (refused, answered)
        }
    });

    for (i, task) in admitted.into_iter().enumerate() {
        let answer = task
            .await
            .unwrap()
            .unwrap_or_else(|e| panic!("admitted request {i} lost its connection: {e}"));
        let (status, body) =
            parse(&answer).unwrap_or_else(|| panic!("admitted request {i} got a truncated answer"));
        assert_eq!(
            status,
            200,
            "admitted request {i}: {}",
            String::from_utf8_lossy(body)
        );
        assert!(
            body == expected,
            "admitted request {i} got a different heatmap"
        );
    }

    let status = loop {
        if let Some(s) = server.0.try_wait().unwrap() {
            break s;
        }
        if signalled.elapsed() > EXIT_LIMIT {
            panic!("still running {EXIT_LIMIT:?} after SIGTERM");
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    assert!(status.success(), "exit status after SIGTERM: {status}");
    let (refused, answered) = late.await.unwrap();
    assert!(refused + answered > 0, "no late request was tried");
    eprintln!(
        "{ADMITTED} admitted answered in full; {queued} jobs queued at the signal; exit after {:?}; \
         late requests: {refused} refused, {answered} answered",
        signalled.elapsed()
    );
}
