//! What the node's tests drive: pinned Python tools in virtual environments outside the
//! repository (installed on first use, as the server's schemathesis test does), the server as a
//! process of its own, the node binary, and maps from the repository's fixtures.
#![allow(dead_code)]

use std::io::{BufRead, BufReader, Write};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::time::{Duration, Instant};

use mapmae::mapio::encode::{base64_decode, base64_encode};
use mapmae_ros2::msg::{Header, MapMetaData, OccupancyGrid, Point, Pose, Quaternion, Time};
use serde_json::{json, Value};

/// Runs `cmd` to completion, failing the test with its output if it cannot start or fails.
pub fn run(cmd: &mut Command, what: &str) -> String {
    let out = cmd
        .output()
        .unwrap_or_else(|e| panic!("cannot run {what}: {e} (python3 with venv and pip is needed)"));
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{what} failed:\n{text}");
    text
}

/// The Python of a venv holding `package==version`, under `~/.cache/mapmae/` (or the directory
/// `override_var` names), installed unless the pin is already there.
pub fn python_with(package: &str, version: &str, override_var: &str) -> PathBuf {
    let venv = match std::env::var_os(override_var) {
        Some(dir) => PathBuf::from(dir),
        None => std::env::var_os("HOME")
            .map_or_else(std::env::temp_dir, PathBuf::from)
            .join(".cache/mapmae")
            .join(format!("{package}-{version}-venv")),
    };
    let python = venv.join("bin/python");
    let probe = format!("import importlib.metadata as m; print(m.version('{package}'))");
    let installed = Command::new(&python)
        .args(["-c", &probe])
        .output()
        .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == version);
    if !installed {
        run(
            Command::new("python3").args(["-m", "venv"]).arg(&venv),
            "python3 -m venv",
        );
        run(
            Command::new(venv.join("bin/pip"))
                .args(["install", "--quiet", "--disable-pip-version-check"])
                .arg(format!("{package}=={version}")),
            &format!("pip install {package}=={version}"),
        );
    }
    python
}

/// Eclipse Cyclone DDS's Python binding, which ships its own C library.
pub const CYCLONEDDS: &str = "11.0.1";

pub fn cyclonedds_python() -> PathBuf {
    python_with("cyclonedds", CYCLONEDDS, "MAPMAE_CYCLONEDDS_VENV")
}

pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// A process the test kills when it is done with it, whatever happened.
pub struct Proc {
    pub child: Child,
    pub what: &'static str,
    pub log: Option<PathBuf>,
}

impl Proc {
    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    pub fn log_text(&self) -> String {
        self.log
            .as_ref()
            .and_then(|p| std::fs::read_to_string(p).ok())
            .unwrap_or_default()
    }

    pub fn is_running(&mut self) -> bool {
        matches!(self.child.try_wait(), Ok(None))
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        self.kill();
    }
}

/// Environment variable that makes this test binary serve, as the server child.
pub const SERVE_ARGS: &str = "MAPMAE_ROS2_TEST_SERVE_ARGS";

/// Serves the service as `mapmae-server` does (its own settings parsing, loopback), when this
/// binary was started as the server child; returns at once otherwise. Each test file calls it
/// from an ignored test of its own.
pub fn serve_if_child() {
    let Ok(args) = std::env::var(SERVE_ARGS) else {
        return;
    };
    use clap::Parser;
    let argv = std::iter::once("mapmae-server".to_string())
        .chain(args.split_whitespace().map(str::to_string));
    let config = mapmae::server::ServerConfig::parse_from(argv);
    let rt = tokio::runtime::Runtime::new().expect("runtime");
    rt.block_on(async {
        mapmae::server::serve(config, mapmae::server::shutdown_signal(), |addr| {
            println!("mapmae-server listening on http://{addr}");
        })
        .await
        .expect("the server child serves");
    });
}

/// The service as a process of its own, so the test can kill it outright: this test binary
/// started again on its server test with `args` as the server's flags.
pub fn start_server(serve_test: &str, args: &str, log: &Path) -> (Proc, SocketAddr) {
    let exe = std::env::current_exe().expect("test binary");
    let mut child = Command::new(exe)
        .args([
            serve_test,
            "--exact",
            "--ignored",
            "--nocapture",
            "--test-threads",
            "1",
        ])
        .env(SERVE_ARGS, args)
        .env("MAPMAE_LOG", "info")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(std::fs::File::create(log).expect("server log"))
        .spawn()
        .expect("the server child starts");
    // libtest writes its own words around the child's, so the address is looked for anywhere
    // in a line, read on a thread so that a silent child cannot hang the test.
    let stdout = child.stdout.take().expect("stdout");
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    let end = Instant::now() + Duration::from_secs(120);
    const SAYS: &str = "mapmae-server listening on http://";
    while let Ok(line) = rx.recv_timeout(end.saturating_duration_since(Instant::now())) {
        if let Some(at) = line.find(SAYS) {
            let addr = line[at + SAYS.len()..].trim().parse().expect("address");
            return (
                Proc {
                    child,
                    what: "server",
                    log: Some(log.to_path_buf()),
                },
                addr,
            );
        }
    }
    let _ = child.kill();
    let _ = child.wait();
    panic!(
        "the server child did not say where it listens: {}",
        std::fs::read_to_string(log).unwrap_or_default()
    );
}

/// The node binary with `args`, on DDS domain `domain`, kept to loopback.
pub fn start_node(args: &[&str], domain: u16, log: &Path) -> Proc {
    let child = Command::new(env!("CARGO_BIN_EXE_mapmae-ros2"))
        .args(args)
        .env("ROS_DOMAIN_ID", domain.to_string())
        .env("ROS_LOCALHOST_ONLY", "1")
        .env_remove("MAPMAE_LOG")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(log).expect("node log"))
        .spawn()
        .expect("the node starts");
    Proc {
        child,
        what: "node",
        log: Some(log.to_path_buf()),
    }
}

/// Cyclone DDS kept to loopback: no multicast, unicast discovery of the peers on 127.0.0.1.
pub const CYCLONE_LOOPBACK: &str = "<CycloneDDS><Domain Id=\"any\"><General><Interfaces>\
<NetworkInterface address=\"127.0.0.1\"/></Interfaces><AllowMulticast>false</AllowMulticast>\
</General><Discovery><ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>20\
</MaxAutoParticipantIndex><Peers><Peer address=\"127.0.0.1\"/></Peers></Discovery></Domain>\
</CycloneDDS>";

/// The Cyclone DDS peer (`tests/peer/dds_peer.py`), driven line by line.
pub struct Peer {
    proc: Proc,
    stdin: ChildStdin,
    stdout: BufReader<ChildStdout>,
}

impl Peer {
    pub fn start(python: &Path, domain: u16, log: &Path) -> Peer {
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/peer/dds_peer.py");
        let mut child = Command::new(python)
            .arg(script)
            .env("ROS_DOMAIN_ID", domain.to_string())
            .env("CYCLONEDDS_URI", CYCLONE_LOOPBACK)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(log).expect("peer log"))
            .spawn()
            .expect("the Cyclone DDS peer starts");
        let stdin = child.stdin.take().expect("stdin");
        let stdout = BufReader::new(child.stdout.take().expect("stdout"));
        let mut peer = Peer {
            proc: Proc {
                child,
                what: "peer",
                log: Some(log.to_path_buf()),
            },
            stdin,
            stdout,
        };
        let ready = peer.read();
        assert_eq!(ready["ready"], true, "peer: {ready}");
        peer
    }

    fn read(&mut self) -> Value {
        let mut line = String::new();
        self.stdout.read_line(&mut line).expect("peer answer");
        serde_json::from_str(&line).unwrap_or_else(|_| {
            panic!("the peer said {line:?}; its log:\n{}", self.proc.log_text())
        })
    }

    pub fn cmd(&mut self, cmd: Value) -> Value {
        writeln!(self.stdin, "{cmd}").expect("peer stdin");
        self.stdin.flush().expect("peer stdin");
        self.read()
    }

    pub fn publish(&mut self, g: &OccupancyGrid) {
        let r = self.cmd(json!({"op": "publish", "grid": to_json(g)}));
        assert_eq!(r["ok"], true, "publish: {r}");
    }

    /// The sample on `topic` whose header has `stamp`, waiting up to `timeout`.
    pub fn wait(
        &mut self,
        topic: &str,
        stamp: Time,
        timeout: Duration,
    ) -> Result<OccupancyGrid, Value> {
        let r = self.cmd(
            json!({"op": "wait", "topic": topic, "stamp": [stamp.sec, stamp.nanosec],
                                "timeout": timeout.as_secs_f64()}),
        );
        if r["ok"] == true {
            Ok(from_json(&r["grid"]))
        } else {
            Err(r)
        }
    }

    /// Every stamp seen on `topic` so far, in arrival order.
    pub fn seen(&mut self, topic: &str) -> Vec<Time> {
        let r = self.cmd(json!({"op": "seen", "topic": topic}));
        r["stamps"]
            .as_array()
            .expect("stamps")
            .iter()
            .map(|s| Time {
                sec: s[0].as_i64().unwrap() as i32,
                nanosec: s[1].as_u64().unwrap() as u32,
            })
            .collect()
    }

    pub fn late(&mut self, topic: &str, timeout: Duration) -> Result<OccupancyGrid, Value> {
        let r = self.cmd(json!({"op": "late", "topic": topic, "timeout": timeout.as_secs_f64()}));
        if r["ok"] == true {
            Ok(from_json(&r["grid"]))
        } else {
            Err(r)
        }
    }
}

impl Drop for Peer {
    fn drop(&mut self) {
        let _ = writeln!(self.stdin, "{}", json!({"op": "quit"}));
    }
}

pub fn to_json(g: &OccupancyGrid) -> Value {
    let o = g.info.origin;
    let bytes: Vec<u8> = g.data.iter().map(|&c| c as u8).collect();
    json!({
        "stamp": [g.header.stamp.sec, g.header.stamp.nanosec],
        "frame_id": g.header.frame_id,
        "load": [g.info.map_load_time.sec, g.info.map_load_time.nanosec],
        "resolution": g.info.resolution,
        "width": g.info.width,
        "height": g.info.height,
        "origin": [o.position.x, o.position.y, o.position.z,
                   o.orientation.x, o.orientation.y, o.orientation.z, o.orientation.w],
        "data": base64_encode(&bytes),
    })
}

pub fn from_json(v: &Value) -> OccupancyGrid {
    let f = |x: &Value| x.as_f64().expect("number");
    let time = |t: &Value| Time {
        sec: t[0].as_i64().unwrap() as i32,
        nanosec: t[1].as_u64().unwrap() as u32,
    };
    let o: Vec<f64> = v["origin"].as_array().unwrap().iter().map(f).collect();
    OccupancyGrid {
        header: Header {
            stamp: time(&v["stamp"]),
            frame_id: v["frame_id"].as_str().unwrap().to_string(),
        },
        info: MapMetaData {
            map_load_time: time(&v["load"]),
            resolution: f(&v["resolution"]) as f32,
            width: v["width"].as_u64().unwrap() as u32,
            height: v["height"].as_u64().unwrap() as u32,
            origin: Pose {
                position: Point {
                    x: o[0],
                    y: o[1],
                    z: o[2],
                },
                orientation: Quaternion {
                    x: o[3],
                    y: o[4],
                    z: o[5],
                    w: o[6],
                },
            },
        },
        data: base64_decode(v["data"].as_str().unwrap())
            .unwrap()
            .into_iter()
            .map(|b| b as i8)
            .collect(),
    }
}

/// The real SLAM map of the fixtures (map_server YAML + PGM) as a ROS 2 message, stamped.
pub fn slam_map(sec: i32) -> OccupancyGrid {
    let dir = repo().join("tests/fixtures/maps");
    let yaml = std::fs::read_to_string(dir.join("yujin_inno_room.yaml")).unwrap();
    let pgm = std::fs::read(dir.join("yujin_inno_room.pgm")).unwrap();
    let loaded = mapmae::mapio::map_server::load_map_server(&yaml, &pgm, &Default::default())
        .expect("the fixture loads");
    let g = loaded.grid;
    let q = g.info.origin.orientation;
    OccupancyGrid {
        header: Header {
            stamp: Time {
                sec,
                nanosec: 250_000_000,
            },
            frame_id: "map".into(),
        },
        info: MapMetaData {
            map_load_time: Time { sec: 7, nanosec: 8 },
            resolution: g.info.resolution as f32,
            width: g.info.width,
            height: g.info.height,
            origin: Pose {
                position: Point {
                    x: g.info.origin.position.x - 3.0,
                    y: g.info.origin.position.y + 1.5,
                    z: 0.0,
                },
                orientation: Quaternion {
                    x: q.x,
                    y: q.y,
                    z: q.z,
                    w: q.w,
                },
            },
        },
        data: g.data,
    }
}

/// `full` as a robot exploring from its centre would have seen it: cells within `share` of the
/// half-diagonal observed, the rest unknown.
pub fn explored(full: &OccupancyGrid, share: f64, sec: i32) -> OccupancyGrid {
    let (w, h) = (full.info.width as f64, full.info.height as f64);
    let (cx, cy) = (w / 2.0, h / 2.0);
    let radius = share * (cx * cx + cy * cy).sqrt();
    let mut g = full.clone();
    g.header.stamp = Time {
        sec,
        nanosec: 250_000_000,
    };
    for gy in 0..full.info.height as usize {
        for gx in 0..full.info.width as usize {
            let (dx, dy) = (gx as f64 - cx, gy as f64 - cy);
            if (dx * dx + dy * dy).sqrt() > radius {
                g.data[gy * full.info.width as usize + gx] = -1;
            }
        }
    }
    g
}

/// Observed under the node's default thresholds (map_server's trinary rule).
pub fn observed(cell: i8) -> bool {
    (0..=19).contains(&cell) || (66..=100).contains(&cell)
}

/// Checks a prediction and its uncertainty against the map they answer.
pub fn check_answer(input: &OccupancyGrid, predicted: &OccupancyGrid, uncertainty: &OccupancyGrid) {
    for (what, out) in [("prediction", predicted), ("uncertainty", uncertainty)] {
        assert_eq!(out.header, input.header, "{what}: header changed");
        assert_eq!(out.info, input.info, "{what}: info changed");
        assert_eq!(out.data.len(), input.data.len(), "{what}: cell count");
    }
    let mut unknown = 0;
    for (i, (&cell, (&p, &u))) in input
        .data
        .iter()
        .zip(predicted.data.iter().zip(&uncertainty.data))
        .enumerate()
    {
        assert!((0..=100).contains(&u), "uncertainty {u} at cell {i}");
        if observed(cell) {
            assert_eq!(p, cell, "observed cell {i} changed from {cell} to {p}");
            assert_eq!(u, 0, "observed cell {i} has uncertainty {u}");
        } else {
            unknown += 1;
            assert!(p == 0 || p == 100, "unknown cell {i} not filled: {p}");
        }
    }
    assert!(unknown > 0, "the map had nothing to predict");
}
