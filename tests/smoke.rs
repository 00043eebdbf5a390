//! Runs the curl smoke script (tests/smoke.sh) against the real server binary, so CI checks the
//! path a new user takes: binary start-up, every endpoint over HTTP, SIGTERM shutdown.

#[test]
fn curl_smoke_script_passes_against_the_server_binary() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = std::process::Command::new("bash")
        .arg(root.join("tests/smoke.sh"))
        .env("MAPMAE_SERVER_BIN", env!("CARGO_BIN_EXE_mapmae-server"))
        .env("SMOKE_PORT", "18481")
        .output()
        .expect("bash runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "smoke script failed:\n{stdout}\n{stderr}"
    );
    assert!(stdout.contains("smoke: 19 passed, 0 failed"), "{stdout}");
}
