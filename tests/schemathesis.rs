//! The live server against its own OpenAPI document: schemathesis, pinned and installed in a
//! virtual environment outside the repository, generates requests from `/openapi.json` and runs
//! every check it has (`--checks all`): no 5xx, every response (errors, PNGs and headers
//! included) matches its schema, every schema-valid request is accepted and every
//! schema-violating one refused. The run is reproducible (fixed seed) and bounded (examples per
//! operation, a wall-clock limit). `tests/schemathesis/mapmae_hooks.py` generates what JSON
//! Schema cannot describe (real map images, maps and positions that fit each other).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The schemathesis release the checks were written against; options differ between releases.
const PIN: &str = "4.32.5";
const SEED: &str = "1";
const MAX_EXAMPLES: &str = "30";
/// Longest the run may take before the test fails (it takes well under a minute).
const RUN_LIMIT: Duration = Duration::from_secs(240);

mod common;

/// The schemathesis executable, installed on first use.
fn schemathesis() -> PathBuf {
    common::venv::Tool {
        package: "schemathesis",
        version: PIN,
        executable: "schemathesis",
        venv_override: "MAPMAE_SCHEMATHESIS_VENV",
    }
    .install()
}

struct Outcome {
    code: Option<i32>,
    output: String,
}

/// Whether the checkpoint the test serves outputs class probabilities: the hooks fit
/// class-only options of schema-valid cases to the model under test.
fn serves_class_model() -> bool {
    let dir = mapmae::server::ServerConfig::default_model_dir();
    mapmae::model::MaeConfig::from_file(&dir.join("config.json"))
        .expect("the default model's config.json reads")
        .output
        .is_class_logits()
}

fn run_schemathesis(bin: &Path, url: &str) -> Outcome {
    let hooks = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/schemathesis");
    let work = tempfile::tempdir().expect("temp dir");
    let log = work.path().join("schemathesis.log");
    let file = std::fs::File::create(&log).expect("log file");
    let mut child = Command::new(bin)
        .args(["run", url, "--checks", "all", "--seed", SEED])
        .args(["--max-examples", MAX_EXAMPLES, "--workers", "2"])
        .args(["--request-timeout", "60", "--no-color"])
        .env("PYTHONPATH", &hooks)
        .env("SCHEMATHESIS_HOOKS", "mapmae_hooks")
        .env(
            "MAPMAE_CLASS_MODEL",
            if serves_class_model() { "1" } else { "0" },
        )
        .current_dir(work.path())
        .stdin(Stdio::null())
        .stdout(file.try_clone().expect("log handle"))
        .stderr(file)
        .spawn()
        .expect("schemathesis starts");
    let start = Instant::now();
    let code = loop {
        if let Some(status) = child.try_wait().expect("schemathesis status") {
            break status.code();
        }
        if start.elapsed() > RUN_LIMIT {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(200));
    };
    Outcome {
        code,
        output: std::fs::read_to_string(&log).unwrap_or_default(),
    }
}

/// The numbers of the summary's "Test cases:" line: generated and failures found.
fn summary(output: &str) -> Option<(u64, u64)> {
    let line = output.lines().find(|l| l.contains(" generated"))?;
    let number_before = |word: &str| -> Option<u64> {
        let words: Vec<&str> = line.split([',', ' ']).filter(|w| !w.is_empty()).collect();
        let i = words.iter().position(|w| w.starts_with(word))?;
        words.get(i.checked_sub(1)?)?.parse().ok()
    };
    let generated = number_before("generated")?;
    let failures = if line.contains("found") {
        number_before("unique").unwrap_or(1)
    } else {
        0
    };
    Some((generated, failures))
}

#[test]
fn summary_lines_are_read() {
    let ok = "Test cases:\n  2938 generated, 2938 passed\n";
    assert_eq!(summary(ok), Some((2938, 0)));
    let bad = "Test cases:\n  2938 generated, 1 found 1 unique failure\n";
    assert_eq!(summary(bad), Some((2938, 1)));
    assert_eq!(summary("no summary"), None);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn schemathesis_finds_no_failure_against_the_live_server() {
    let bin = tokio::task::spawn_blocking(schemathesis)
        .await
        .expect("install task");
    let config = mapmae::server::ServerConfig {
        host: "127.0.0.1".into(),
        port: 0,
        ..mapmae::server::ServerConfig::defaults()
    };
    let server = mapmae::server::spawn(config)
        .await
        .expect("the default model serves");
    let url = format!("{}/openapi.json", server.url());
    let outcome = tokio::task::spawn_blocking(move || run_schemathesis(&bin, &url))
        .await
        .expect("schemathesis task");
    server.stop().await.expect("graceful stop");
    let tail: String = {
        let lines: Vec<&str> = outcome.output.lines().collect();
        lines[lines.len().saturating_sub(150)..].join("\n")
    };
    let counts = summary(&outcome.output);
    assert!(
        outcome.code == Some(0)
            && counts.is_some_and(|(generated, failures)| generated > 0 && failures == 0),
        "schemathesis exit {:?}, summary {counts:?}:\n{tail}",
        outcome.code
    );
}
