//! A broken model directory stops the server at start-up with an error that names the file to
//! fix, instead of a panic, a half-working server or a message about some tensor without saying
//! where it came from. Each case starts from the tiny committed checkpoint and breaks one thing.

use std::path::{Path, PathBuf};

use mapmae::server::load_predictor;

fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/mae_tiny")
}

/// A copy of the tiny checkpoint (config.json + model.safetensors) to break.
fn copy() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    for f in ["config.json", "model.safetensors"] {
        std::fs::copy(fixture().join(f), dir.path().join(f)).unwrap();
    }
    dir
}

/// The start-up error for `dir`, which must fail to load.
fn start_error(dir: &Path) -> String {
    match load_predictor(Some(dir.to_str().unwrap())) {
        Ok(_) => panic!("{} loaded although it is broken", dir.display()),
        Err(e) => e.to_string(),
    }
}

fn assert_names(msg: &str, file: &Path) {
    assert!(
        msg.contains(&file.display().to_string()),
        "the error should name {}: {msg}",
        file.display()
    );
}

#[test]
fn the_intact_copy_loads() {
    // The cases below fail because of what they break, not because the copy is incomplete.
    let dir = copy();
    assert!(load_predictor(Some(dir.path().to_str().unwrap())).is_ok());
}

#[test]
fn a_missing_directory_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let gone = dir.path().join("no-such-model");
    assert_names(&start_error(&gone), &gone);
}

#[test]
fn missing_files_are_named() {
    let dir = copy();
    std::fs::remove_file(dir.path().join("model.safetensors")).unwrap();
    assert_names(
        &start_error(dir.path()),
        &dir.path().join("model.safetensors"),
    );
    std::fs::remove_file(dir.path().join("config.json")).unwrap();
    assert_names(&start_error(dir.path()), &dir.path().join("config.json"));
}

#[test]
fn a_truncated_checkpoint_is_named() {
    let dir = copy();
    let weights = dir.path().join("model.safetensors");
    let bytes = std::fs::read(&weights).unwrap();
    for keep in [0, 5, 1000, bytes.len() / 2, bytes.len() - 1] {
        std::fs::write(&weights, &bytes[..keep]).unwrap();
        assert_names(&start_error(dir.path()), &weights);
    }
}

#[test]
fn a_corrupt_tensor_is_named() {
    let dir = copy();
    let weights = dir.path().join("model.safetensors");
    let mut bytes = std::fs::read(&weights).unwrap();
    // The header is JSON after an 8-byte length: relabel the first tensor's dtype with one of
    // the same spelling length, so the header still parses but its byte range no longer fits.
    let at = bytes
        .windows(5)
        .position(|w| w == b"\"F32\"")
        .expect("the fixture stores f32 tensors");
    bytes[at + 1..at + 4].copy_from_slice(b"I64");
    std::fs::write(&weights, &bytes).unwrap();
    let msg = start_error(dir.path());
    assert_names(&msg, &weights);
}

#[test]
fn a_config_that_lies_about_the_shapes_is_caught_and_the_weights_named() {
    let dir = copy();
    let cfg_path = dir.path().join("config.json");
    let mut cfg: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&cfg_path).unwrap()).unwrap();
    // Valid on its own (divisible by the head count), but not the checkpoint's width.
    cfg["hidden_size"] = serde_json::json!(128);
    std::fs::write(&cfg_path, cfg.to_string()).unwrap();
    let msg = start_error(dir.path());
    assert_names(&msg, &dir.path().join("model.safetensors"));
    assert!(
        msg.contains("128"),
        "the error should state the expected shape: {msg}"
    );
}

#[test]
fn an_unreadable_config_is_named() {
    let dir = copy();
    let cfg_path = dir.path().join("config.json");
    for text in ["{ not json", "[]", r#"{"hidden_size": "wide"}"#] {
        std::fs::write(&cfg_path, text).unwrap();
        assert_names(&start_error(dir.path()), &cfg_path);
    }
}

#[test]
fn a_broken_label_rule_is_named() {
    let dir = copy();
    let labels = dir.path().join("labels.json");
    std::fs::write(&labels, "{\"bias\": [0.1]}").unwrap();
    assert!(
        start_error(dir.path()).contains("labels.json"),
        "the error should name labels.json"
    );
}
