//! Recorded data: `scripts/bag_predict.py` runs a bag's maps through the service and writes the
//! predictions back as a bag. The test writes its own small ROS 2 bag (with `rosbags`, pinned,
//! in a venv outside the repository), converts it against a live server and reads the result.

mod common;

use std::path::Path;
use std::process::Command;

use common::*;
use mapmae_ros2::msg::OccupancyGrid;
use serde_json::Value;

const ROSBAGS: &str = "0.11.9";

fn script() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/bag_predict.py")
}

fn line(g: &OccupancyGrid, time: u64) -> String {
    let mut v = to_json(g);
    v["topic"] = "/map".into();
    v["time"] = time.into();
    v.to_string()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_bags_maps_come_back_predicted_in_a_new_bag() {
    let python =
        tokio::task::spawn_blocking(|| python_with("rosbags", ROSBAGS, "MAPMAE_ROSBAGS_VENV"))
            .await
            .unwrap();
    let config = mapmae::server::ServerConfig {
        host: "127.0.0.1".into(),
        port: 0,
        ..mapmae::server::ServerConfig::defaults()
    };
    let server = mapmae::server::spawn(config)
        .await
        .expect("the server starts");
    let url = server.url();
    let dir = tempfile::tempdir().unwrap();
    let full = slam_map(1);
    let mut malformed = explored(&full, 0.5, 3);
    malformed.data.pop();
    let maps = [explored(&full, 0.4, 2), malformed, full.clone()];
    let times = [1_000_000_000u64, 2_000_000_000, 3_500_000_000];
    let jsonl = dir.path().join("maps.jsonl");
    let text: Vec<String> = maps.iter().zip(times).map(|(g, t)| line(g, t)).collect();
    std::fs::write(&jsonl, text.join("\n")).unwrap();
    let (input, output) = (dir.path().join("in"), dir.path().join("out"));
    let dir_path = dir.path().to_path_buf();
    let summary = tokio::task::spawn_blocking(move || {
        run(
            Command::new(&python)
                .arg(script())
                .arg("write")
                .arg(&jsonl)
                .arg(&input),
            "bag_predict.py write",
        );
        let summary = run(
            Command::new(&python)
                .arg(script())
                .args(["predict", "--server", &url])
                .arg(&input)
                .arg(&output),
            "bag_predict.py predict",
        );
        let dumped = run(
            Command::new(&python).arg(script()).arg("dump").arg(&output),
            "bag_predict.py dump",
        );
        std::fs::write(dir_path.join("dump.jsonl"), dumped).unwrap();
        summary
    })
    .await
    .unwrap();
    server.stop().await.unwrap();

    // The counts are the JSON line of stdout; stderr has the skipped map's reason.
    let line = summary
        .lines()
        .find(|l| l.starts_with("{\"maps\""))
        .unwrap_or_else(|| panic!("no summary in: {summary}"));
    let counts: Value = serde_json::from_str(line).unwrap();
    assert_eq!(counts["maps"], 3, "{summary}");
    assert_eq!(counts["predicted"], 2, "{summary}");
    assert_eq!(counts["skipped"], 1, "{summary}");
    assert_eq!(
        counts["method"], "entropy",
        "auto picks the class model's method"
    );
    assert!(
        summary.contains("skipped"),
        "the skipped map has no reason: {summary}"
    );

    let dumped = std::fs::read_to_string(dir.path().join("dump.jsonl")).unwrap();
    let msgs: Vec<Value> = dumped
        .lines()
        .filter(|l| l.starts_with('{'))
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let on = |topic: &str| -> Vec<(u64, OccupancyGrid)> {
        msgs.iter()
            .filter(|m| m["topic"] == topic)
            .map(|m| (m["time"].as_u64().unwrap(), from_json(m)))
            .collect()
    };
    let inputs = on("/map");
    assert_eq!(inputs.len(), 3, "the input topic is copied whole");
    for ((t, g), (want_t, want)) in inputs.iter().zip(times.iter().zip(&maps)) {
        assert_eq!((t, g), (want_t, want), "input map changed");
    }
    let predicted = on("/map_predicted");
    let uncertainty = on("/map_uncertainty");
    assert_eq!(predicted.len(), 2);
    assert_eq!(uncertainty.len(), 2);
    // The malformed map (the second) has no answer; the others answer at their own times.
    for ((i, (pt, p)), (ut, u)) in [0usize, 2].into_iter().zip(&predicted).zip(&uncertainty) {
        assert_eq!(
            (*pt, *ut),
            (times[i], times[i]),
            "answer at another bag time"
        );
        check_answer(&maps[i], p, u);
    }
}
