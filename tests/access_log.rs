//! The access log as operators get it from the binary: at the default level, no line per request
//! but a summary per window; each request's line at DEBUG (`mapmae::access`), inside the
//! request's span; with `--json-logs`, every line one JSON object a collector can parse.

mod common;

use common::start_binary;
use serde_json::Value;
use std::process::{Child, Command};
use std::time::Duration;

struct Server {
    child: Child,
    log: std::path::PathBuf,
    _dir: tempfile::TempDir,
    url: String,
}

impl Server {
    fn start(log_filter: Option<&str>) -> Server {
        let dir = tempfile::tempdir().expect("temp dir");
        let log = dir.path().join("stderr.log");
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_mapmae-server"));
        cmd.args(["--port", "0", "--json-logs", "--log-summary-s", "1"])
            .arg("--model")
            .arg(common::tiny_model_dir())
            .env_remove("MAPMAE_LOG")
            .stderr(std::fs::File::create(&log).expect("log file"));
        if let Some(f) = log_filter {
            cmd.env("MAPMAE_LOG", f);
        }
        let (child, addr) = start_binary(&mut cmd, || {
            std::fs::read_to_string(&log).unwrap_or_default()
        });
        Server {
            child,
            log: log.clone(),
            _dir: dir,
            url: format!("http://{addr}"),
        }
    }

    /// Every line written so far, each parsed as JSON (a line that is not fails the test).
    fn lines(&self) -> Vec<Value> {
        std::fs::read_to_string(&self.log)
            .expect("log")
            .lines()
            .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("not JSON ({e}): {l}")))
            .collect()
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Five requests: three 200s, a 404 and a 415.
async fn traffic(url: &str) {
    let http = reqwest::Client::new();
    for _ in 0..2 {
        assert_eq!(
            http.get(format!("{url}/health"))
                .send()
                .await
                .unwrap()
                .status(),
            200
        );
    }
    let map = common::png(&common::floor_map().to_rgb());
    let r = http
        .post(format!("{url}/v1/inpaint?fov_rings=2"))
        .header("content-type", "image/png")
        .header("x-request-id", "access-log-marker")
        .body(map)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    assert_eq!(
        http.get(format!("{url}/nope"))
            .send()
            .await
            .unwrap()
            .status(),
        404
    );
    let r = http
        .post(format!("{url}/v1/inpaint"))
        .header("content-type", "text/plain")
        .body("hi")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 415);
}

fn message(line: &Value) -> &str {
    line["fields"]["message"].as_str().unwrap_or("")
}

fn summaries(lines: &[Value]) -> Vec<&Value> {
    lines
        .iter()
        .filter(|l| l["target"] == "mapmae::access" && message(l) == "requests answered")
        .collect()
}

/// Waits (up to 10 s) until the summaries account for `n` requests.
async fn wait_for_summaries(server: &Server, n: u64) -> Vec<Value> {
    for _ in 0..100 {
        let lines = server.lines();
        let counted: u64 = summaries(&lines)
            .iter()
            .map(|s| s["fields"]["requests"].as_u64().unwrap_or(0))
            .sum();
        if counted >= n {
            return lines;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    panic!("no summary of {n} requests in 10 s:\n{:#?}", server.lines());
}

#[tokio::test]
async fn info_level_logs_a_summary_per_window_and_no_line_per_request() {
    let server = Server::start(None);
    traffic(&server.url).await;
    let lines = wait_for_summaries(&server, 5).await;
    let sum = |k: &str| -> u64 {
        summaries(&lines)
            .iter()
            .map(|s| s["fields"][k].as_u64().unwrap_or(0))
            .sum()
    };
    assert_eq!(
        (
            sum("requests"),
            sum("ok"),
            sum("client_errors"),
            sum("server_errors")
        ),
        (5, 3, 2, 0),
        "{lines:#?}"
    );
    for s in summaries(&lines) {
        assert_eq!(s["level"], "INFO");
        assert_eq!(s["fields"]["window_s"], 1);
        assert!(s["fields"]["max_ms"].is_u64(), "{s}");
    }
    let per_request: Vec<&Value> = lines.iter().filter(|l| message(l) == "answered").collect();
    assert!(
        per_request.is_empty(),
        "per-request lines at INFO: {per_request:#?}"
    );
    let text = std::fs::read_to_string(&server.log).unwrap();
    assert!(
        !text.contains("access-log-marker"),
        "a request's id reached the INFO log: {text}"
    );
}

#[tokio::test]
async fn debug_on_the_access_target_logs_each_request_in_its_span() {
    let server = Server::start(Some("info,mapmae::access=debug"));
    traffic(&server.url).await;
    wait_for_summaries(&server, 5).await;
    let lines = server.lines();
    let answered: Vec<&Value> = lines.iter().filter(|l| message(l) == "answered").collect();
    assert_eq!(answered.len(), 5, "{lines:#?}");
    let marked = answered
        .iter()
        .find(|l| l["span"]["request_id"] == "access-log-marker")
        .unwrap_or_else(|| panic!("no line in the marked request's span: {answered:#?}"));
    assert_eq!(marked["level"], "DEBUG");
    assert_eq!(marked["fields"]["status"], 200);
    assert_eq!(marked["span"]["path"], "/v1/inpaint");
    let statuses: Vec<u64> = answered
        .iter()
        .filter_map(|l| l["fields"]["status"].as_u64())
        .collect();
    assert_eq!(statuses.iter().filter(|s| **s == 200).count(), 3);
    assert!(statuses.contains(&404) && statuses.contains(&415));
}
