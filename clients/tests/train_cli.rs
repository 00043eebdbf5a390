//! `mapmae-train` as a user runs it: a run killed with SIGKILL and started again by the same
//! command ends on the same loss curve, bit for bit, as a run that was never interrupted; and
//! a bad data root, an empty source or an unknown preset is refused before the run directory
//! is touched.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/data")
}

/// The shipped shape on the fixtures' three R2V plans, checkpointed every 10 steps.
fn train(run_dir: &Path, steps: u64) -> Command {
    train_on(&fixtures(), run_dir, steps)
}

fn train_on(root: &Path, run_dir: &Path, steps: u64) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_mapmae-train"));
    c.arg("--data-root")
        .arg(root)
        .args(["--sources", "r2v", "--generated-fraction", "0"])
        .args(["--output", "class-logits", "--nearest-prior", "2"])
        .args(["--class-weights", "3,1,1", "--batch-size", "4"])
        .args(["--steps", &steps.to_string(), "--checkpoint-steps", "10"])
        .args(["--log-every", "0", "--shards", "2"])
        .arg("--run-dir")
        .arg(run_dir)
        .arg("--out")
        .arg(run_dir.join("out"))
        .env("RUST_BACKTRACE", "0");
    c
}

fn ok(out: Output) -> Output {
    assert!(
        out.status.success(),
        "mapmae-train failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// `step,loss` of every row of a run's loss log (the elapsed time differs between runs).
fn curve(run_dir: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(run_dir.join("loss.csv")).unwrap();
    text.lines()
        .skip(1)
        .map(|l| l.split(',').take(2).collect::<Vec<_>>().join(","))
        .collect()
}

fn checkpoint_step(run_dir: &Path) -> Option<u64> {
    let text = std::fs::read_to_string(run_dir.join("checkpoint/trainer_state.json")).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    v["step"].as_u64()
}

#[test]
fn a_killed_run_restarted_by_the_same_command_ends_on_the_same_loss_curve() {
    let tmp = tempfile::tempdir().unwrap();
    let (straight, killed) = (tmp.path().join("straight"), tmp.path().join("killed"));
    let steps = 60;
    ok(train(&straight, steps).output().unwrap());
    let want = curve(&straight);
    assert_eq!(want.len(), steps as usize);

    let mut child = train(&killed, steps)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t = Instant::now();
    while checkpoint_step(&killed).is_none() {
        assert!(
            t.elapsed() < Duration::from_secs(120),
            "no checkpoint written"
        );
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended before a checkpoint"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let at = checkpoint_step(&killed).unwrap();
    assert!(at < steps, "killed after the end (checkpoint at step {at})");
    let rows = curve(&killed).len() as u64;
    assert!(
        rows >= at && rows < steps,
        "{rows} rows logged before the kill"
    );

    let out = ok(train(&killed, steps).output().unwrap());
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(log.contains("resuming at step"), "{log}");
    assert_eq!(
        curve(&killed),
        want,
        "the resumed run left the uninterrupted one's curve"
    );
    let (a, b) = (
        std::fs::read(straight.join("out/model.safetensors")).unwrap(),
        std::fs::read(killed.join("out/model.safetensors")).unwrap(),
    );
    assert!(a == b, "the exported weights differ");
}

fn refused(cmd: &mut Command, says: &[&str], run_dir: &Path) {
    let out = cmd.output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "accepted: {err}");
    for s in says {
        assert!(err.contains(s), "the error does not say `{s}`: {err}");
    }
    assert!(
        !run_dir.exists(),
        "the run directory was created before the refusal"
    );
}

#[test]
fn bad_data_an_empty_source_and_an_unknown_preset_are_refused_before_any_work() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    let missing = tmp.path().join("no-such-root");
    let mut c = train_on(&missing, &run, 5);
    refused(
        &mut c,
        &["--data-root", "no-such-root", "not a directory"],
        &run,
    );

    let empty = tmp.path().join("empty");
    std::fs::create_dir_all(empty.join("r2v-floorplans/annotations")).unwrap();
    std::fs::write(
        empty.join("r2v-floorplans/manifest.csv"),
        "file,original_path,outer_wall_leak_flag,sha256_16\n",
    )
    .unwrap();
    let mut c = train_on(&empty, &run, 5);
    refused(&mut c, &["source `r2v` has no training maps"], &run);

    let mut c = train(&run, 5);
    c.args(["--preset", "huge-map"]);
    refused(&mut c, &["huge-map", "compact-map"], &run);

    let mut c = train(&run, 5);
    c.args(["--sources", "kth"]);
    refused(&mut c, &["kth", "evaluation"], &run);
}
