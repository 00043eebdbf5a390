//! The node against a second DDS implementation: Eclipse Cyclone DDS (its Python binding,
//! pinned, in a venv outside the repository) plays the robot. It publishes a real SLAM map and
//! then the same map growing as a robot exploring would see it, on `rt/map` with map_server's
//! QoS, and reads `rt/map_predicted` and `rt/map_uncertainty` with the same QoS and the ROS 2
//! type names, so a node that published another type, a weaker QoS or altered known cells
//! would fail here. Around that: a late-joining subscriber, a malformed grid, an oversized
//! one, the server killed and started again under a running node, and the in-process predictor
//! giving the server's answer. Everything stays on loopback.

mod common;

use std::time::Duration;

use common::*;
use mapmae_ros2::msg::{OccupancyGrid, Time};

const WAIT: Duration = Duration::from_secs(30);
/// The server child's pixel limit: the fixture map fits, the oversized map does not.
const MAX_PIXELS: u64 = 250_000;

#[test]
#[ignore = "the server child of the other tests: they start it"]
fn server_child() {
    serve_if_child();
}

fn stamp(sec: i32) -> Time {
    Time {
        sec,
        nanosec: 250_000_000,
    }
}

/// The answer to `input` on both topics, checked.
fn answer(peer: &mut Peer, input: &OccupancyGrid, node: &Proc) -> (OccupancyGrid, OccupancyGrid) {
    let s = input.header.stamp;
    let p = peer.wait("map_predicted", s, WAIT).unwrap_or_else(|e| {
        panic!(
            "no prediction of map {s}: {e}\nnode log:\n{}",
            node.log_text()
        )
    });
    let u = peer.wait("map_uncertainty", s, WAIT).unwrap_or_else(|e| {
        panic!(
            "no uncertainty of map {s}: {e}\nnode log:\n{}",
            node.log_text()
        )
    });
    check_answer(input, &p, &u);
    (p, u)
}

/// Nothing is published for `s` within `within`.
fn nothing_for(peer: &mut Peer, s: Time, within: Duration) {
    if let Ok(g) = peer.wait("map_predicted", s, within) {
        panic!(
            "map {} was predicted but should not have been",
            g.header.stamp
        );
    }
}

#[test]
fn the_node_serves_a_cyclone_dds_peer_through_faults() {
    let python = cyclonedds_python();
    let logs = tempfile::tempdir().unwrap();
    let log = |name: &str| logs.path().join(name);
    // A domain of its own, so nothing else on the machine talks to this test.
    let domain = 100 + (std::process::id() % 100) as u16;
    let server_args = format!("--host 127.0.0.1 --port 0 --max-pixels {MAX_PIXELS}");
    let (mut server, addr) = start_server("server_child", &server_args, &log("server.log"));
    let url = format!("server_url:=http://{addr}");
    let node = start_node(
        &[
            "--ros-args",
            "-r",
            "__node:=predictor",
            "-p",
            &url,
            "-p",
            "retry_max_delay:=0.5",
        ],
        domain,
        &log("node.log"),
    );
    let mut peer = Peer::start(&python, domain, &log("peer.log"));

    // The real SLAM map, whole: every cell it observed comes back as it was.
    let full = slam_map(1);
    peer.publish(&full);
    let (full_predicted, full_uncertainty) = answer(&mut peer, &full, &node);

    // The map growing as a robot explores it, published faster than it may be predicted: the
    // newest map is always answered, and every answer belongs to a map that was published.
    let shares = [0.3, 0.45, 0.6, 0.75, 0.9];
    let growing: Vec<OccupancyGrid> = shares
        .iter()
        .enumerate()
        .map(|(i, &s)| explored(&full, s, 10 + i as i32))
        .collect();
    for g in &growing {
        peer.publish(g);
        std::thread::sleep(Duration::from_millis(150));
    }
    let last = growing.last().unwrap();
    answer(&mut peer, last, &node);
    let seen = peer.seen("map_predicted");
    let published: Vec<Time> = std::iter::once(full.header.stamp)
        .chain(growing.iter().map(|g| g.header.stamp))
        .collect();
    assert!(
        seen.iter().all(|s| published.contains(s)),
        "unknown stamps: {seen:?}"
    );
    assert!(
        seen.windows(2).all(|w| w[0].as_nanos() < w[1].as_nanos()),
        "out of order or repeated: {seen:?}"
    );
    // Every answer that arrived is right for its own map.
    for g in &growing {
        if seen.contains(&g.header.stamp) {
            answer(&mut peer, g, &node);
        }
    }

    // A subscriber that joins now still gets the last prediction (transient local).
    let late = peer
        .late("map_predicted", WAIT)
        .expect("a late subscriber gets the last prediction");
    assert_eq!(late.header.stamp, last.header.stamp);

    // A malformed grid and a zero resolution are skipped with their reasons; the node goes on.
    let mut short = explored(&full, 0.5, 20);
    short.data.truncate(short.data.len() - 7);
    peer.publish(&short);
    let mut flat = explored(&full, 0.5, 21);
    flat.info.resolution = 0.0;
    peer.publish(&flat);
    let after = explored(&full, 0.55, 22);
    std::thread::sleep(Duration::from_millis(300));
    peer.publish(&after);
    answer(&mut peer, &after, &node);
    nothing_for(&mut peer, short.header.stamp, Duration::ZERO);
    nothing_for(&mut peer, flat.header.stamp, Duration::ZERO);
    let text = node.log_text();
    assert!(
        text.contains("`data` has"),
        "no reason for the short grid:\n{text}"
    );
    assert!(
        text.contains("resolution is 0"),
        "no reason for the zero resolution:\n{text}"
    );

    // A map over the server's limit is skipped, named as such, and the next one is answered.
    let mut big = full.clone();
    big.header.stamp = stamp(30);
    big.info.width = 600;
    big.info.height = 500;
    big.data = vec![-1; 600 * 500];
    big.data[..full.data.len()].copy_from_slice(&full.data);
    peer.publish(&big);
    std::thread::sleep(Duration::from_millis(500));
    let small = explored(&full, 0.65, 31);
    peer.publish(&small);
    answer(&mut peer, &small, &node);
    nothing_for(&mut peer, big.header.stamp, Duration::ZERO);
    let text = node.log_text();
    assert!(
        text.contains("over the predictor's limit"),
        "no reason for the big map:\n{text}"
    );

    // The server dies: the map sent meanwhile is not answered, nothing old is published again,
    // and once the server is back on the same port the node answers it without a restart.
    server.kill();
    let before = peer.seen("map_predicted").len();
    let during = explored(&full, 0.7, 40);
    peer.publish(&during);
    nothing_for(&mut peer, during.header.stamp, Duration::from_secs(2));
    assert_eq!(
        peer.seen("map_predicted").len(),
        before,
        "published while the server was down"
    );
    let restart_args = format!(
        "--host 127.0.0.1 --port {} --max-pixels {MAX_PIXELS}",
        addr.port()
    );
    let (_server, _) = start_server("server_child", &restart_args, &log("server2.log"));
    answer(&mut peer, &during, &node);
    let text = node.log_text();
    assert!(
        text.contains("service unavailable"),
        "no word of the outage:\n{text}"
    );
    assert!(
        text.contains("service available again"),
        "no word of the recovery:\n{text}"
    );
    let mut node = node;
    assert!(node.is_running(), "the node exited:\n{}", node.log_text());
    node.kill();

    // The in-process predictor: a node without a server gives the server's own answer.
    let inproc = start_node(
        &["--in-process", "--ros-args", "-r", "__node:=inproc"],
        domain,
        &log("inproc.log"),
    );
    let again = OccupancyGrid {
        header: mapmae_ros2::msg::Header {
            stamp: stamp(50),
            ..full.header.clone()
        },
        ..full.clone()
    };
    peer.publish(&again);
    let (p, u) = answer(&mut peer, &again, &inproc);
    assert_eq!(
        p.data, full_predicted.data,
        "in-process prediction differs from the server's"
    );
    assert_eq!(
        u.data, full_uncertainty.data,
        "in-process uncertainty differs from the server's"
    );
}
