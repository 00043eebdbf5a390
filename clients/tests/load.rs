//! The load generator against a real server on 127.0.0.1:0 with a tiny random model: overload
//! must give 429s that the agents retry, never a 5xx, a lost or a mismatched answer; generous
//! limits must give no 429 at all; the open loop must honour its request count.

use std::path::PathBuf;
use std::sync::OnceLock;
use std::time::Duration;

use mapmae::model::{weights, MaeConfig};
use mapmae::server::wire::ProbeStatus;
use mapmae::server::{ServerConfig, Spawned};
use mapmae_clients::api::MapmaeClient;
use mapmae_clients::load::{self, Endpoint, LoadConfig, LoadReport, MapSource, Scenario};

fn tiny_model_dir() -> PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("mapmae-load-model-{}", std::process::id()));
        weights::write_random_checkpoint(&dir, &MaeConfig::tiny_service(), 42)
            .expect("write tiny model");
        dir
    })
    .clone()
}

struct Server {
    base: String,
    spawned: Spawned,
}

async fn start(max_concurrent: usize, queue_depth: usize, max_batch: usize) -> Server {
    let mut cfg = ServerConfig::for_model(tiny_model_dir().display().to_string());
    cfg.port = 0;
    cfg.max_concurrent = max_concurrent;
    cfg.queue_depth = queue_depth;
    cfg.max_batch = max_batch;
    let spawned = tokio::time::timeout(Duration::from_secs(60), mapmae::server::spawn(cfg))
        .await
        .expect("bound in time")
        .expect("server starts");
    Server {
        base: spawned.url(),
        spawned,
    }
}

impl Server {
    async fn stop(self) {
        tokio::time::timeout(Duration::from_secs(30), self.spawned.stop())
            .await
            .expect("shuts down")
            .expect("clean shutdown");
    }
}

fn config(base: &str) -> LoadConfig {
    let mut c = LoadConfig::new(base);
    c.maps = MapSource::Procgen { pool: 8 };
    c.seed = 11;
    c
}

fn assert_clean(r: &LoadReport) {
    eprintln!("{}", r.markdown());
    let t = &r.tally;
    assert!(
        r.passed,
        "run failed: {:?}\n{:?}",
        r.failures, r.sample_failures
    );
    assert_eq!(t.server_errors(), 0, "{t:?}");
    assert_eq!(t.errors(), 0, "{t:?}");
    assert_eq!((t.lost, t.mismatched, t.mixed_up), (0, 0, 0), "{t:?}");
    assert!(t.accounted(), "{t:?}");
    assert!(t.ok > 0 && r.throughput_rps > 0.0, "{t:?}");
    // Every endpoint row is backed by real, positive latencies.
    for e in &r.endpoints {
        if e.ok > 0 {
            assert!(
                e.latency_ms.p50 > 0.0 && e.latency_ms.p99 >= e.latency_ms.p50,
                "{e:?}"
            );
            assert!(e.server_total_ms.is_some_and(|t| t > 0.0), "{e:?}");
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn overload_gives_429s_that_are_retried_and_never_a_5xx_or_a_wrong_answer() {
    let server = start(4, 2, 4).await;
    let mut c = config(&server.base);
    c.agents = 16;
    c.duration = Some(Duration::from_secs(3));
    let r = load::run(&c).await.expect("run starts");
    assert_clean(&r);
    let t = &r.tally;
    assert!(
        t.rejections_429 > 0,
        "no 429 with 16 agents on 4 slots: {t:?}"
    );
    assert!(t.retried_ok > 0, "no request succeeded after a 429: {t:?}");
    // Admitted = answered with anything but 429; all of them were answered and correct.
    assert_eq!(
        t.issued - t.gave_up_429 - t.abandoned_at_deadline,
        t.ok,
        "{t:?}"
    );
    let md = r.markdown();
    assert!(
        md.contains("| /v1/inpaint |") && md.contains("**PASS**"),
        "{md}"
    );
    // The server still serves afterwards.
    let probe = MapmaeClient::new(&server.base).unwrap();
    assert_eq!(probe.health().await.unwrap().status, ProbeStatus::Ready);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn generous_limits_give_no_429_on_mixed_inpaint_and_uncertainty() {
    let server = start(128, 64, 16).await;
    let mut c = config(&server.base);
    c.agents = 6;
    c.duration = Some(Duration::from_secs(2));
    c.endpoint = Endpoint::Mixed;
    c.uncertainty_every = 2;
    c.samples = 4;
    let r = load::run(&c).await.expect("run starts");
    assert_clean(&r);
    assert_eq!(r.tally.rejections_429, 0, "{:?}", r.tally);
    let names: Vec<&str> = r.endpoints.iter().map(|e| e.endpoint.as_str()).collect();
    assert_eq!(names, ["/v1/inpaint", "/v1/uncertainty"]);
    assert!(r.endpoints.iter().all(|e| e.ok > 0), "{:?}", r.endpoints);
    let json = serde_json::to_value(&r).unwrap();
    assert_eq!(json["tally"]["ok"], r.tally.ok);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn open_loop_png_fov_run_honours_its_request_count() {
    let server = start(128, 64, 16).await;
    let mut c = config(&server.base);
    c.agents = 4;
    c.duration = None;
    c.max_requests = Some(30);
    c.rate = Some(60.0);
    c.endpoint = Endpoint::InpaintPng;
    c.scenario = Scenario::Fov { rings: 2 };
    let r = load::run(&c).await.expect("run starts");
    assert_clean(&r);
    let t = &r.tally;
    assert_eq!(t.issued + t.dropped_arrivals, 30, "{t:?}");
    assert_eq!(t.ok, t.issued, "{t:?}");
    // 30 arrivals at 60/s take about half a second; the run cannot end much before.
    assert!(r.wall_s >= 0.45, "{}", r.wall_s);
    server.stop().await;
}

#[tokio::test]
async fn non_loopback_targets_are_refused_before_any_request() {
    let c = config("http://10.1.2.3:8080");
    let e = load::run(&c).await.unwrap_err();
    assert!(e.to_string().contains("loopback"), "{e}");
}
