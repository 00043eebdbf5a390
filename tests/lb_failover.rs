//! Failover behind the project's own load balancer, without images: three `mapmae-server`
//! processes and Debian's `haproxy` on loopback, HAProxy reading `docker/haproxy.cfg` itself
//! (its fixed-address mode, chosen by the `MAPMAE_REPLICA_*` variables), so the health checks,
//! timeouts and retries tested here are the ones compose runs.
//!
//! Clients drive distinct requests through the balancer and compare every answer with the one
//! a replica gave for that request beforehand, byte for byte, and check that it carries their
//! own request id. One replica is killed with SIGKILL (requests in flight on it are cut off)
//! and started again; then every replica in turn gets SIGTERM (drain) and is started again. The
//! clients retry what a dying replica causes (no answer, the balancer's 502/503/504): with that,
//! no answer may be lost or mismatched, and the dead replica must leave the pool within the
//! checks' detection window. `MAPMAE_FAILOVER_NO_RETRY=1` turns the retry off, to see that the
//! kill does cost answers without it. A body over the payload limit must get its 413 through
//! the balancer every time.
//!
//! Needs `haproxy` (Debian's package; `.ci/run` installs it) or `MAPMAE_HAPROXY` naming it, and
//! curl (as `tests/smoke.sh` does) for the oversized-body check.

mod common;

use common::start_binary;
use mapmae::server::ServerConfig;
use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const AGENTS: usize = 6;

fn haproxy_cfg() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("docker/haproxy.cfg")
}

fn haproxy_binary() -> String {
    let bin = std::env::var("MAPMAE_HAPROXY").unwrap_or_else(|_| "haproxy".into());
    let ok = Command::new(&bin)
        .arg("-v")
        .output()
        .is_ok_and(|o| o.status.success());
    assert!(
        ok,
        "`{bin}` does not run: install Debian's haproxy (`apt-get install haproxy`, which \
         .ci/run does), or set MAPMAE_HAPROXY to it"
    );
    bin
}

/// A loopback port nobody listens on now (the OS picks it; the listener is closed again).
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

/// Milliseconds of a HAProxy time value as this config writes them (`1s`, `250ms`).
fn haproxy_ms(v: &str) -> u64 {
    if let Some(ms) = v.strip_suffix("ms") {
        ms.parse().expect("ms value")
    } else if let Some(s) = v.strip_suffix('s') {
        s.parse::<u64>().expect("s value") * 1000
    } else {
        v.parse().expect("a HAProxy time in ms")
    }
}

/// How long the config lets a dead replica stay in the pool: the next check, then `fall - 1`
/// more failed ones at `fastinter` (the `default-server` line's settings).
fn detection_window() -> Duration {
    let cfg = std::fs::read_to_string(haproxy_cfg()).expect("haproxy.cfg");
    let line = cfg
        .lines()
        .find(|l| l.trim_start().starts_with("default-server"))
        .expect("a default-server line");
    let words: Vec<&str> = line.split_whitespace().collect();
    let value = |key: &str| {
        words
            .iter()
            .position(|w| *w == key)
            .and_then(|i| words.get(i + 1))
            .unwrap_or_else(|| panic!("default-server sets no {key}: {line}"))
            .to_string()
    };
    let inter = haproxy_ms(&value("inter"));
    let fastinter = haproxy_ms(&value("fastinter"));
    let fall: u64 = value("fall").parse().expect("fall");
    Duration::from_millis(inter + (fall - 1) * fastinter)
}

struct Replica {
    port: u16,
    child: Option<Child>,
}

impl Replica {
    fn start(port: u16) -> Replica {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_mapmae-server"));
        // One forward of one map at a time: every answer is computed the same way whichever
        // replica gives it, so answers compare byte for byte.
        cmd.args(["--port", &port.to_string()])
            .args(["--workers", "1", "--threads", "1", "--max-batch", "1"])
            .arg("--model")
            .arg(ServerConfig::default_model_dir())
            .env("MAPMAE_LOG", "warn")
            .stderr(Stdio::null());
        let (child, addr) = start_binary(&mut cmd, String::new);
        assert_eq!(addr.port(), port);
        Replica {
            port,
            child: Some(child),
        }
    }

    fn addr(&self) -> SocketAddr {
        SocketAddr::from(([127, 0, 0, 1], self.port))
    }

    fn sigkill(&mut self) {
        let mut child = self.child.take().expect("running");
        child.kill().expect("SIGKILL");
        child.wait().expect("reaped");
    }

    /// SIGTERM, then wait for the drain to end (the process exits 0 once its requests are
    /// answered).
    fn sigterm(&mut self) {
        let mut child = self.child.take().expect("running");
        let sent = Command::new("kill")
            .args(["-TERM", &child.id().to_string()])
            .status()
            .expect("kill runs");
        assert!(sent.success());
        let until = Instant::now() + Duration::from_secs(60);
        loop {
            if let Some(status) = child.try_wait().expect("wait") {
                assert!(status.success(), "exit after SIGTERM: {status}");
                return;
            }
            assert!(Instant::now() < until, "still draining 60 s after SIGTERM");
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    fn restart(&mut self) {
        assert!(self.child.is_none());
        *self = Replica::start(self.port);
    }
}

impl Drop for Replica {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

struct Balancer {
    child: Child,
    url: String,
    stats: String,
    log: PathBuf,
    _dir: tempfile::TempDir,
}

impl Balancer {
    fn start(replicas: &[Replica]) -> Balancer {
        let dir = tempfile::tempdir().expect("temp dir");
        let log = dir.path().join("haproxy.log");
        let (port, stats_port) = (free_port(), free_port());
        let mut cmd = Command::new(haproxy_binary());
        cmd.arg("-db")
            .arg("-f")
            .arg(haproxy_cfg())
            .env("MAPMAE_LB_BIND", format!("127.0.0.1:{port}"))
            .env("MAPMAE_LB_STATS_BIND", format!("127.0.0.1:{stats_port}"))
            .stdin(Stdio::null())
            .stdout(std::fs::File::create(&log).expect("log"))
            .stderr(std::fs::File::create(dir.path().join("haproxy.err")).expect("err"));
        for (i, r) in replicas.iter().enumerate() {
            cmd.env(format!("MAPMAE_REPLICA_{}", i + 1), r.addr().to_string());
        }
        Balancer {
            child: cmd.spawn().expect("haproxy starts"),
            url: format!("http://127.0.0.1:{port}"),
            stats: format!("http://127.0.0.1:{stats_port}/stats;csv"),
            log,
            _dir: dir,
        }
    }

    /// Each server's status (`UP`, `DOWN`, `UP 1/2`, ...) as the stats page reports it.
    async fn states(&self, http: &reqwest::Client) -> BTreeMap<String, String> {
        let Ok(r) = http.get(&self.stats).send().await else {
            return BTreeMap::new();
        };
        let text = r.text().await.unwrap_or_default();
        text.lines()
            .filter(|l| l.starts_with("mapmae,mapmae"))
            .filter_map(|l| {
                let f: Vec<&str> = l.split(',').collect();
                Some((f.get(1)?.to_string(), f.get(17)?.to_string()))
            })
            .collect()
    }

    /// Waits until `server`'s status satisfies `want`; returns when it did.
    async fn wait_for(
        &self,
        http: &reqwest::Client,
        server: &str,
        want: impl Fn(&str) -> bool,
        limit: Duration,
    ) -> Instant {
        let until = Instant::now() + limit;
        loop {
            let states = self.states(http).await;
            if states.get(server).is_some_and(|s| want(s.as_str())) {
                return Instant::now();
            }
            assert!(
                Instant::now() < until,
                "{server} not there within {limit:?}: {states:?}\nhaproxy log:\n{}",
                std::fs::read_to_string(&self.log).unwrap_or_default()
            );
            tokio::time::sleep(Duration::from_millis(25)).await;
        }
    }
}

impl Drop for Balancer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The requests the clients send: the smoke map with different hidden patches, so each has
/// an answer of its own.
fn requests() -> Vec<String> {
    let mut out: Vec<String> = (1..=3).map(|r| format!("fov_rings={r}")).collect();
    for k in 0..9usize {
        let patches: Vec<String> = (0..196usize)
            .filter(|p| (p * 7 + k * 13) % 10 < 6)
            .map(|p| p.to_string())
            .collect();
        out.push(format!("mask=visible:{}", patches.join(",")));
    }
    out
}

#[derive(Default)]
struct Tally {
    ok: AtomicU64,
    /// Tries sent again after no answer or a balancer's 5xx.
    retried: AtomicU64,
    /// Requests with no good answer after the last try.
    lost: AtomicU64,
    /// Answers that are not the answer to their request, or carry another's request id.
    mismatched: AtomicU64,
}

#[derive(Debug)]
enum Try {
    Answer(Vec<u8>, Option<String>),
    /// Worth another try: no answer, or what a balancer says when a replica fails.
    Failover(String),
    Final(String),
}

async fn send(http: &reqwest::Client, url: &str, body: &[u8], id: &str) -> Try {
    let r = http
        .post(url)
        .header("content-type", "image/png")
        .header("x-request-id", id)
        .body(body.to_vec())
        .send()
        .await;
    let r = match r {
        Ok(r) => r,
        Err(e) => return Try::Failover(format!("no answer: {e}")),
    };
    let status = r.status().as_u16();
    let echoed = r
        .headers()
        .get("x-request-id")
        .and_then(|v| v.to_str().ok())
        .map(str::to_string);
    let bytes = match r.bytes().await {
        Ok(b) => b.to_vec(),
        Err(e) => return Try::Failover(format!("answer cut off: {e}")),
    };
    match status {
        200 => Try::Answer(bytes, echoed),
        429 | 502..=504 => Try::Failover(format!("HTTP {status}")),
        _ => Try::Final(format!(
            "HTTP {status}: {}",
            String::from_utf8_lossy(&bytes[..bytes.len().min(200)])
        )),
    }
}

struct Load {
    stop: Arc<AtomicBool>,
    tally: Arc<Tally>,
    failures: Arc<Mutex<Vec<String>>>,
    tasks: Vec<tokio::task::JoinHandle<()>>,
}

fn drive(url: &str, body: Arc<Vec<u8>>, references: Arc<Vec<(String, Vec<u8>)>>) -> Load {
    let attempts = if std::env::var_os("MAPMAE_FAILOVER_NO_RETRY").is_some() {
        1
    } else {
        10
    };
    let stop = Arc::new(AtomicBool::new(false));
    let tally = Arc::new(Tally::default());
    let failures = Arc::new(Mutex::new(Vec::new()));
    let tasks = (0..AGENTS)
        .map(|agent| {
            let (stop, tally, failures) = (stop.clone(), tally.clone(), failures.clone());
            let (body, references, base) = (body.clone(), references.clone(), url.to_string());
            tokio::spawn(async move {
                // Idle connections are dropped well before the balancer's keep-alive ends.
                let http = reqwest::Client::builder()
                    .pool_idle_timeout(Duration::from_secs(2))
                    .timeout(Duration::from_secs(30))
                    .build()
                    .expect("client");
                let mut n = agent;
                while !stop.load(Ordering::Relaxed) {
                    let (query, want) = &references[n % references.len()];
                    let url = format!("{base}/v1/inpaint?{query}");
                    let mut outcome = None;
                    for attempt in 0..attempts {
                        let id = format!("agent{agent}-req{n}-try{attempt}");
                        match send(&http, &url, &body, &id).await {
                            Try::Answer(bytes, echoed) => {
                                outcome = Some(if &bytes != want {
                                    Err(format!("{id}: not the answer to {query}"))
                                } else if echoed.as_deref() != Some(id.as_str()) {
                                    Err(format!("{id}: answered with request id {echoed:?}"))
                                } else {
                                    Ok(())
                                });
                                break;
                            }
                            Try::Final(why) => {
                                outcome = Some(Err(format!("{id}: {why}")));
                                break;
                            }
                            Try::Failover(why) => {
                                if attempt + 1 == attempts {
                                    failures.lock().unwrap().push(format!("{id}: {why}"));
                                } else {
                                    tally.retried.fetch_add(1, Ordering::Relaxed);
                                    tokio::time::sleep(Duration::from_millis(50)).await;
                                }
                            }
                        }
                    }
                    match outcome {
                        Some(Ok(())) => tally.ok.fetch_add(1, Ordering::Relaxed),
                        Some(Err(why)) => {
                            failures.lock().unwrap().push(why);
                            tally.mismatched.fetch_add(1, Ordering::Relaxed)
                        }
                        None => tally.lost.fetch_add(1, Ordering::Relaxed),
                    };
                    n += AGENTS;
                }
            })
        })
        .collect();
    Load {
        stop,
        tally,
        failures,
        tasks,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_replica_killed_or_restarted_under_load_costs_no_answer_through_the_balancer() {
    let started = Instant::now();
    let window = detection_window();
    let mut replicas: Vec<Replica> = (0..3).map(|_| Replica::start(free_port())).collect();
    let lb = Balancer::start(&replicas);
    let http = reqwest::Client::new();
    for name in ["mapmae1", "mapmae2", "mapmae3"] {
        lb.wait_for(&http, name, |s| s == "UP", Duration::from_secs(30))
            .await;
    }

    // A body over the replicas' payload limit gets their 413, every time: refused by the
    // balancer from its declared length, before a replica could close on a half-sent body.
    // curl's way (50 MB, `Expect: 100-continue`, waiting for it): without the balancer's own
    // check, 4 of 8 such tries got only HAProxy's `100 Continue` and no final answer.
    let big = tempfile::NamedTempFile::new().expect("temp file");
    std::fs::write(big.path(), vec![0u8; 50 * 1024 * 1024]).expect("50 MB");
    for _ in 0..6 {
        let out = Command::new("curl")
            .args([
                "-s",
                "-w",
                "\\n%{http_code}",
                "-H",
                "content-type: image/png",
            ])
            .arg("--data-binary")
            .arg(format!("@{}", big.path().display()))
            .arg(format!("{}/v1/inpaint", lb.url))
            .output()
            .expect("curl runs");
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(
            text.ends_with("\n413") && text.contains("\"error_type\":\"payload_too_large\""),
            "an oversized body through the balancer got {text:?}"
        );
    }

    // Each request's answer, from one replica directly, before any load.
    let body = std::fs::read(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/maps/smoke_map.png"),
    )
    .expect("smoke map");
    let mut references = Vec::new();
    for query in requests() {
        let url = format!("http://{}/v1/inpaint?{query}", replicas[0].addr());
        match send(&http, &url, &body, "reference").await {
            Try::Answer(bytes, _) => references.push((query, bytes)),
            other => panic!("reference for {query}: {other:?}"),
        }
    }
    let distinct: std::collections::BTreeSet<&Vec<u8>> = references.iter().map(|r| &r.1).collect();
    assert_eq!(
        distinct.len(),
        references.len(),
        "two requests share an answer"
    );

    let load = drive(&lb.url, Arc::new(body), Arc::new(references));
    tokio::time::sleep(Duration::from_secs(2)).await;

    // SIGKILL: the requests on that replica are cut off mid-way.
    let before_kill = load.tally.ok.load(Ordering::Relaxed);
    replicas[1].sigkill();
    let killed = Instant::now();
    let down = lb
        .wait_for(
            &http,
            "mapmae2",
            |s| s.starts_with("DOWN"),
            Duration::from_secs(20),
        )
        .await;
    let detection = down - killed;
    let retried_at_kill = load.tally.retried.load(Ordering::Relaxed);
    tokio::time::sleep(Duration::from_secs(1)).await;
    replicas[1].restart();
    lb.wait_for(&http, "mapmae2", |s| s == "UP", Duration::from_secs(30))
        .await;

    // Rolling restart: one replica at a time, each drained by SIGTERM, started again and back
    // in the pool before the next one goes.
    let retried_before_roll = load.tally.retried.load(Ordering::Relaxed);
    let mut drains = Vec::new();
    for (i, r) in replicas.iter_mut().enumerate() {
        let t = Instant::now();
        r.sigterm();
        drains.push(t.elapsed());
        r.restart();
        lb.wait_for(
            &http,
            &format!("mapmae{}", i + 1),
            |s| s == "UP",
            Duration::from_secs(30),
        )
        .await;
    }
    let retried_in_roll = load.tally.retried.load(Ordering::Relaxed) - retried_before_roll;
    tokio::time::sleep(Duration::from_secs(1)).await;

    load.stop.store(true, Ordering::Relaxed);
    for t in load.tasks {
        t.await.expect("agent");
    }
    let t = &load.tally;
    let (ok, lost, mismatched) = (
        t.ok.load(Ordering::Relaxed),
        t.lost.load(Ordering::Relaxed),
        t.mismatched.load(Ordering::Relaxed),
    );
    let failures = load.failures.lock().unwrap().clone();
    eprintln!(
        "lb_failover: {ok} answers, {lost} lost, {mismatched} mismatched, {} tries sent again \
         ({retried_at_kill} by the kill's detection, {retried_in_roll} in the rolling restart); \
         dead replica out of the pool {detection:?} after SIGKILL (window {window:?}); drains \
         {drains:?}; {:?} in all",
        t.retried.load(Ordering::Relaxed),
        started.elapsed()
    );
    assert_eq!(lost, 0, "answers lost: {failures:#?}");
    assert_eq!(mismatched, 0, "answers mismatched: {failures:#?}");
    assert!(before_kill > 0, "no answer before the kill");
    assert!(ok > before_kill, "no answer after the kill");
    // The checks run every `inter`; the stats are polled every 25 ms and read over HTTP on a
    // busy machine, so allow those a quarter second beyond the configured window.
    assert!(
        detection <= window + Duration::from_millis(250),
        "the dead replica stayed in the pool {detection:?}, past the checks' window {window:?}"
    );
}

#[test]
fn the_detection_window_is_read_from_the_config() {
    assert_eq!(haproxy_ms("250ms"), 250);
    assert_eq!(haproxy_ms("2s"), 2000);
    assert_eq!(detection_window(), Duration::from_millis(1250));
}
