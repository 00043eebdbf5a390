#!/usr/bin/env python3
"""Measures the ROS 2 node (`mapmae-ros2`) against a real `mapmae-server`, on loopback, with a
Cyclone DDS peer (ros2/tests/peer/dds_peer.py) publishing /map as slam_toolbox would.

  soak     maps at --hz for --minutes; the node's VmRSS every 2 s; passes when the median RSS
           of the last minute is at most 5 % above the median of the minute after --warm-up,
           every published map got exactly one prediction and one uncertainty, in order, and
           nothing else was published (nothing lost, nothing stale or repeated).
  latency  one map at a time, --runs times: the node's own receive-to-publish time and the
           time of its service calls (from its JSON log), next to the same HTTP calls made
           alone from here with the body pre-encoded (median and p99 of each).

Run it in the cyclonedds venv the interop test installs
(~/.cache/mapmae/cyclonedds-11.0.1-venv/bin/python) after
`cargo build --release -p mapmae --bin mapmae-server -p mapmae-ros2`. The map is a real SLAM
map (uos_avz from ../shared/data, BSD-3-Clause): a --size x --size window of it, observed
within a radius that changes from map to map, as an exploring robot's map does.
"""

import argparse
import http.client
import json
import os
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "ros2/tests/peer"))
CYCLONE_LOOPBACK = (
    '<CycloneDDS><Domain Id="any"><General><Interfaces><NetworkInterface address="127.0.0.1"/>'
    "</Interfaces><AllowMulticast>false</AllowMulticast></General><Discovery>"
    "<ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>20</MaxAutoParticipantIndex>"
    '<Peers><Peer address="127.0.0.1"/></Peers></Discovery></Domain></CycloneDDS>'
)
os.environ.setdefault("CYCLONEDDS_URI", CYCLONE_LOOPBACK)

import dds_peer as peer  # noqa: E402  (needs CYCLONEDDS_URI first)
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402


def read_pgm_map(yaml_path):
    """map_server's trinary reading of a YAML + PGM pair: 100 occupied, 0 free, -1 unknown;
    rows flipped to the grid's bottom-up order."""
    meta = {}
    for line in Path(yaml_path).read_text().splitlines():
        if ":" in line:
            k, v = line.split(":", 1)
            meta[k.strip()] = v.strip()
    raw = (Path(yaml_path).parent / meta["image"]).read_bytes()
    tokens, pos = [], 0
    while len(tokens) < 4:
        while raw[pos:pos + 1].isspace():
            pos += 1
        if raw[pos:pos + 1] == b"#":
            pos = raw.index(b"\n", pos)
            continue
        end = pos
        while not raw[end:end + 1].isspace():
            end += 1
        tokens.append(raw[pos:end])
        pos = end
    w, h = int(tokens[1]), int(tokens[2])
    pixels = raw[pos + 1:pos + 1 + w * h]
    occ_t, free_t = float(meta.get("occupied_thresh", 0.65)), float(meta.get("free_thresh", 0.196))
    negate = meta.get("negate", "0") == "1"
    cells = []
    for gy in range(h):
        row = pixels[(h - 1 - gy) * w:(h - gy) * w]
        for p in row:
            occ = p / 255.0 if negate else (255 - p) / 255.0
            cells.append(100 if occ > occ_t else 0 if occ < free_t else -1)
    return w, h, float(meta["resolution"]), cells


def window(full, size, share):
    """A size x size window of the map, observed within `share` of its half-diagonal."""
    w, h, res, cells = full
    x0, y0 = max(0, (w - size) // 2), max(0, (h - size) // 2)
    out = []
    c = size / 2
    r2 = (share * (2 * c * c) ** 0.5) ** 2
    for gy in range(size):
        for gx in range(size):
            sx, sy = x0 + gx, y0 + gy
            v = cells[sy * w + sx] if sx < w and sy < h else -1
            out.append(v if (gx - c) ** 2 + (gy - c) ** 2 <= r2 else -1)
    return res, out


def message(size, res, cells, sec):
    return peer.OccupancyGrid(
        header=peer.Header(stamp=peer.Time(sec, 0), frame_id="map"),
        info=peer.MapMetaData(
            map_load_time=peer.Time(0, 0),
            resolution=res,
            width=size,
            height=size,
            origin=peer.Pose(peer.Point(-10.0, -10.0, 0.0), peer.Quaternion(0.0, 0.0, 0.0, 1.0)),
        ),
        data=cells,
    )


def start(cmd, env=None, log=None):
    return subprocess.Popen(cmd, env={**os.environ, **(env or {})}, stdin=subprocess.DEVNULL,
                            stdout=subprocess.PIPE, stderr=log or subprocess.DEVNULL, text=True)


def rss_mib(pid):
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def quantile(xs, q):
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * len(xs)))]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("mode", choices=["soak", "latency"])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--hz", type=float, default=1.0)
    ap.add_argument("--warm-up", type=float, default=120.0, help="seconds before the reference minute")
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--size", type=int, default=400)
    ap.add_argument("--map", default=str(ROOT.parent / "shared/data/slam-maps/uos_avz/avz.yaml"))
    ap.add_argument("--target", default=str(ROOT / "target/release"))
    ap.add_argument("--domain", type=int, default=77)
    ap.add_argument("--log", default="/tmp/mapmae-ros2-bench.log")
    a = ap.parse_args()

    full = read_pgm_map(a.map)
    shares = [0.5 + 0.05 * (i % 8) for i in range(8)]
    maps = [window(full, a.size, s) for s in shares]
    server = start([f"{a.target}/mapmae-server", "--port", "0"])
    url = server.stdout.readline().strip().rsplit(" ", 1)[-1]
    host, port = url.removeprefix("http://").split(":")
    log = open(a.log, "w")
    node_env = {"ROS_DOMAIN_ID": str(a.domain), "ROS_LOCALHOST_ONLY": "1"}
    node = start([f"{a.target}/mapmae-ros2", "--json-logs", "--ros-args", "-p", f"server_url:={url}"],
                 env=node_env, log=log)
    os.environ["ROS_DOMAIN_ID"] = str(a.domain)
    dp = DomainParticipant(a.domain)
    writer = DataWriter(dp, Topic(dp, "rt/map", peer.OccupancyGrid), qos=peer.MAP_QOS)
    pred = peer.Collector(dp, "map_predicted")
    unc = peer.Collector(dp, "map_uncertainty")
    time.sleep(3)  # discovery
    cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), "?")
    result = {"mode": a.mode, "cpu": cpu, "size": a.size, "loadavg_start": os.getloadavg()}
    try:
        if a.mode == "soak":
            result.update(soak(a, maps, writer, pred, unc, node))
        else:
            result.update(latency(a, maps, writer, pred, host, int(port)))
    finally:
        result["loadavg_end"] = os.getloadavg()
        node.terminate()
        server.terminate()
        node.wait(10)
        server.wait(10)
        log.close()
    print(json.dumps(result, indent=1))


def soak(a, maps, writer, pred, unc, node):
    total = a.minutes * 60
    period = 1.0 / a.hz
    rss = []
    published = []
    start_t = time.monotonic()
    next_pub = start_t
    next_rss = start_t
    sec = 1000
    while time.monotonic() - start_t < total:
        now = time.monotonic()
        if now >= next_pub:
            res, cells = maps[sec % len(maps)]
            writer.write(message(a.size, res, cells, sec))
            published.append([sec, 0])
            sec += 1
            next_pub += period
        if now >= next_rss:
            rss.append((now - start_t, rss_mib(node.pid)))
            next_rss += 2.0
        time.sleep(max(0.0, min(next_pub, next_rss) - time.monotonic()))
    time.sleep(5)  # the last answers
    got_p, got_u = pred.stamps(), unc.stamps()
    ref = [m for t, m in rss if a.warm_up <= t < a.warm_up + 60]
    last = [m for t, m in rss if t >= total - 60]
    growth = statistics.median(last) / statistics.median(ref) - 1
    in_order = all(x < y for x, y in zip(got_p, got_p[1:]))
    # Maps the node dropped by design (a newer one arrived before their prediction started),
    # from its own log: a map missing here and not logged as dropped was lost on the way.
    a_log = open(a.log).read()
    dropped = a_log.count("map dropped unpredicted")
    lat = [json.loads(l)["fields"]["latency_ms"] for l in a_log.splitlines() if "prediction published" in l]
    return {
        "dropped_by_the_node_logged": dropped,
        "latency_ms_median": round(statistics.median(lat), 1) if lat else None,
        "latency_ms_p99": round(quantile(lat, 0.99), 1) if lat else None,
        "published_maps": len(published),
        "predictions": len(got_p),
        "uncertainties": len(got_u),
        "lost": len([s for s in published if s not in got_p]),
        "unexpected": len([s for s in got_p if s not in published]),
        "repeated_or_out_of_order": not in_order,
        "rss_mib_after_warm_up": statistics.median(ref),
        "rss_mib_last_minute": statistics.median(last),
        "rss_growth": growth,
        "rss_peak_mib": max(m for _, m in rss),
        "rss_per_minute": [round(statistics.median([m for t, m in rss if i * 60 <= t < (i + 1) * 60]), 1)
                           for i in range(int(a.minutes))],
        "pass": growth <= 0.05 and len(got_p) == len(published) == len(got_u) and in_order,
    }


def http_alone(host, port, path, body):
    c = http.client.HTTPConnection(host, port, timeout=60)
    t = time.perf_counter()
    c.request("POST", path, body=body, headers={"content-type": "application/json"})
    r = c.getresponse()
    r.read()
    dt = time.perf_counter() - t
    c.close()
    assert r.status == 200, r.status
    return dt * 1e3


def latency(a, maps, writer, pred, host, port):
    res, cells = maps[3]
    seen_before = len(pred.stamps())
    for i in range(a.runs):
        sec = 5000 + i
        writer.write(message(a.size, res, cells, sec))
        got, _ = pred.wait([sec, 0], 30)
        assert got is not None, f"no prediction of map {sec}"
        time.sleep(0.2)
    time.sleep(1)
    node_lat, node_service = [], []
    for line in open(a.log):
        try:
            rec = json.loads(line)
        except ValueError:
            continue
        f = rec.get("fields", {})
        if f.get("message") == "prediction published" and str(f.get("stamp", "")).startswith("5"):
            node_lat.append(f["latency_ms"])
            node_service.append(f["service_ms"])
    grid = {
        "header": {"frame_id": "map", "stamp": {"sec": 1, "nanosec": 0}},
        "info": {"resolution": res, "width": a.size, "height": a.size,
                 "origin": {"position": {"x": -10.0, "y": -10.0, "z": 0.0},
                            "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}},
        "data": cells,
    }
    thresholds = {"occupied": 0.65, "free": 0.196}
    pbody = json.dumps({"occupancy_grid": grid, "thresholds": thresholds}).encode()
    ubody = json.dumps({"occupancy_grid": grid, "thresholds": thresholds, "seed": 0,
                        "uncertainty_grid": True}).encode()
    alone, pair = [], []
    for _ in range(a.runs):
        alone.append(http_alone(host, port, "/v1/occupancy/predict", pbody))
        out = {}
        t = time.perf_counter()
        th = threading.Thread(target=lambda: out.update(u=http_alone(host, port, "/v1/uncertainty?method=entropy", ubody)))
        th.start()
        http_alone(host, port, "/v1/occupancy/predict", pbody)
        th.join()
        pair.append((time.perf_counter() - t) * 1e3)
    q = lambda xs: {"n": len(xs), "median_ms": round(statistics.median(xs), 1), "p99_ms": round(quantile(xs, 0.99), 1)}
    return {
        "predictions_seen": len(pred.stamps()) - seen_before,
        "node_receive_to_publish": q(node_lat),
        "node_service_calls": q(node_service),
        "http_predict_alone": q(alone),
        "http_predict_and_uncertainty_together": q(pair),
    }


if __name__ == "__main__":
    main()
