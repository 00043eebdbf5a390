#!/usr/bin/env python3
"""Runs a bag's maps through mapmae-server and writes the predictions back as a bag.

Recorded data gets what the node gives a live robot, without ROS: every
nav_msgs/msg/OccupancyGrid on the input topic (ROS 1 or ROS 2 bag) is sent to the service as
the node sends it, and the output bag (ROS 2, sqlite3) holds the input topic as it was plus
/map_predicted and /map_uncertainty, each message at its input's bag time with its header and
info, offered with map_server's QoS (reliable, transient local, keep last 1).

Needs `rosbags` (pinned in ros2/README.md; pip install rosbags==0.11.9). Subcommands:

  predict IN OUT --server URL   the conversion
  write JSONL OUT               a ROS 2 bag from grids given as JSON lines (the tests' maps)
  dump BAG                      a bag's grids as JSON lines

A grid as JSON: {"topic", "time" (bag ns), "stamp": [sec, nanosec], "frame_id",
"load": [sec, nanosec], "resolution", "width", "height", "origin": [px, py, pz, qx, qy, qz, qw],
"data": base64 of the int8 cells}.
"""

import argparse
import base64
import json
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import Writer
from rosbags.typesys import Stores, get_typestore

GRID = "nav_msgs/msg/OccupancyGrid"
STORE = get_typestore(Stores.ROS2_HUMBLE)
NEVER = QosTime(sec=0x7FFFFFFF, nsec=0xFFFFFFFF)
MAP_QOS = Qos(
    history=QosHistory.KEEP_LAST,
    depth=1,
    reliability=QosReliability.RELIABLE,
    durability=QosDurability.TRANSIENT_LOCAL,
    deadline=NEVER,
    lifespan=NEVER,
    liveliness=QosLiveliness.AUTOMATIC,
    liveliness_lease_duration=NEVER,
    avoid_ros_namespace_conventions=False,
)


def grid_to_json(msg):
    """A deserialised grid (either ROS version) in the JSON form above."""
    h, i = msg.header, msg.info
    p, q = i.origin.position, i.origin.orientation
    data = np.asarray(msg.data, dtype=np.int8)
    return {
        "stamp": [int(h.stamp.sec), int(h.stamp.nanosec)],
        "frame_id": h.frame_id,
        "load": [int(i.map_load_time.sec), int(i.map_load_time.nanosec)],
        "resolution": float(i.resolution),
        "width": int(i.width),
        "height": int(i.height),
        "origin": [p.x, p.y, p.z, q.x, q.y, q.z, q.w],
        "data": base64.b64encode(data.tobytes()).decode(),
    }


def json_to_msg(g, cells=None):
    """A ROS 2 grid from the JSON form, with `cells` (int8 array) in place of its data if given."""
    T = STORE.types
    time_ = T["builtin_interfaces/msg/Time"]
    o = g["origin"]
    data = cells if cells is not None else np.frombuffer(base64.b64decode(g["data"]), dtype=np.int8)
    return T[GRID](
        header=T["std_msgs/msg/Header"](stamp=time_(sec=g["stamp"][0], nanosec=g["stamp"][1]), frame_id=g["frame_id"]),
        info=T["nav_msgs/msg/MapMetaData"](
            map_load_time=time_(sec=g["load"][0], nanosec=g["load"][1]),
            resolution=g["resolution"],
            width=g["width"],
            height=g["height"],
            origin=T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=o[0], y=o[1], z=o[2]),
                orientation=T["geometry_msgs/msg/Quaternion"](x=o[3], y=o[4], z=o[5], w=o[6]),
            ),
        ),
        data=np.asarray(data, dtype=np.int8),
    )


def service_grid(g):
    """The grid as the service reads it (nav_msgs/OccupancyGrid as JSON, ROS 2 field names)."""
    o = g["origin"]
    t = lambda s: {"sec": s[0], "nanosec": s[1]}
    return {
        "header": {"frame_id": g["frame_id"], "stamp": t(g["stamp"])},
        "info": {
            "map_load_time": t(g["load"]),
            "resolution": g["resolution"],
            "width": g["width"],
            "height": g["height"],
            "origin": {"position": {"x": o[0], "y": o[1], "z": o[2]},
                       "orientation": {"x": o[3], "y": o[4], "z": o[5], "w": o[6]}},
        },
        "data": np.frombuffer(base64.b64decode(g["data"]), dtype=np.int8).tolist(),
    }


class Refused(Exception):
    """The service refused the map (4xx): skip it."""


def call(server, path, body, timeout, attempts):
    """POSTs (or GETs without a body) and returns the JSON answer, retrying while the service is
    unavailable (no answer, 429, 5xx) with doubling waits; a 4xx is the map's fault."""
    delay = 0.2
    for attempt in range(attempts):
        data = None if body is None else json.dumps(body).encode()
        req = urllib.request.Request(server.rstrip("/") + path, data=data,
                                     headers={"content-type": "application/json"})
        try:
            with urllib.request.urlopen(req, timeout=timeout) as r:
                return json.loads(r.read())
        except urllib.error.HTTPError as e:
            text = e.read().decode(errors="replace")[:300]
            if e.code < 500 and e.code not in (408, 429):
                raise Refused(f"{path}: HTTP {e.code}: {text}") from None
            why = f"HTTP {e.code}: {text}"
        except (urllib.error.URLError, OSError) as e:
            why = str(e)
        if attempt + 1 < attempts:
            print(f"{path}: service unavailable ({why}); retrying in {delay:.1f} s", file=sys.stderr)
            time.sleep(delay)
            delay = min(delay * 2, 5.0)
    raise SystemExit(f"{path}: service unavailable after {attempts} attempts: {why}")


def predict(args):
    info = call(args.server, "/info", None, args.timeout, args.attempts)
    method = args.method
    if method == "auto":
        config = info.get("model", {}).get("config") or {}
        method = "entropy" if config.get("mapmae_output") == "class_logits" else "noise_variance"
    thresholds = {"occupied": args.occupied_thresh, "free": args.free_thresh}
    counts = {"maps": 0, "predicted": 0, "skipped": 0}
    with AnyReader([Path(args.input)], default_typestore=STORE) as reader, Writer(Path(args.output), version=9) as writer:
        conns = {}
        for topic, info_ in reader.topics.items():
            conns[topic] = writer.add_connection(topic, info_.msgtype, typestore=STORE,
                                                 offered_qos_profiles=[MAP_QOS] if topic == args.topic else ())
        out_pred = writer.add_connection(args.predicted_topic, GRID, typestore=STORE, offered_qos_profiles=[MAP_QOS])
        out_unc = None
        if method != "none":
            out_unc = writer.add_connection(args.uncertainty_topic, GRID, typestore=STORE, offered_qos_profiles=[MAP_QOS])
        for conn, stamp, raw in reader.messages():
            if conn.msgtype != GRID or conn.topic != args.topic:
                # Not a map: copied as it was (ROS 1 messages re-encoded as ROS 2).
                msg = reader.deserialize(raw, conn.msgtype)
                writer.write(conns[conn.topic], stamp, STORE.serialize_cdr(msg, conn.msgtype))
                continue
            counts["maps"] += 1
            g = grid_to_json(reader.deserialize(raw, conn.msgtype))
            writer.write(conns[conn.topic], stamp, STORE.serialize_cdr(json_to_msg(g), GRID))
            grid = service_grid(g)
            try:
                pred = call(args.server, "/v1/occupancy/predict",
                            {"occupancy_grid": grid, "thresholds": thresholds}, args.timeout, args.attempts)
                unc = None
                if out_unc is not None:
                    body = {"occupancy_grid": grid, "thresholds": thresholds, "seed": 0, "uncertainty_grid": True}
                    unc = call(args.server, f"/v1/uncertainty?method={method}", body, args.timeout, args.attempts)
            except Refused as e:
                counts["skipped"] += 1
                print(f"map at {g['stamp']} skipped: {e}", file=sys.stderr)
                continue
            cells = np.asarray(pred["occupancy_grid"]["data"], dtype=np.int8)
            writer.write(out_pred, stamp, STORE.serialize_cdr(json_to_msg(g, cells), GRID))
            if unc is not None:
                cells = np.asarray(unc["occupancy_grid"]["data"], dtype=np.int8)
                writer.write(out_unc, stamp, STORE.serialize_cdr(json_to_msg(g, cells), GRID))
            counts["predicted"] += 1
    print(json.dumps({**counts, "method": method}))


def write(args):
    with open(args.input) as f:
        grids = [json.loads(line) for line in f if line.strip()]
    with Writer(Path(args.output), version=9) as writer:
        conns = {}
        for g in grids:
            topic = g.get("topic", "/map")
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, GRID, typestore=STORE, offered_qos_profiles=[MAP_QOS])
            writer.write(conns[topic], g["time"], STORE.serialize_cdr(json_to_msg(g), GRID))


def dump(args):
    with AnyReader([Path(args.input)], default_typestore=STORE) as reader:
        for conn, stamp, raw in reader.messages():
            if conn.msgtype == GRID:
                g = grid_to_json(reader.deserialize(raw, conn.msgtype))
                print(json.dumps({"topic": conn.topic, "time": stamp, **g}))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("predict", help="predict every map of a bag")
    p.add_argument("input")
    p.add_argument("output", help="a new ROS 2 bag directory")
    p.add_argument("--server", default="http://127.0.0.1:8080")
    p.add_argument("--topic", default="/map")
    p.add_argument("--predicted-topic", default="/map_predicted")
    p.add_argument("--uncertainty-topic", default="/map_uncertainty")
    p.add_argument("--method", default="auto", choices=["auto", "noise_variance", "entropy", "one_minus_max", "none"])
    p.add_argument("--occupied-thresh", type=float, default=0.65)
    p.add_argument("--free-thresh", type=float, default=0.196)
    p.add_argument("--timeout", type=float, default=60.0)
    p.add_argument("--attempts", type=int, default=8)
    p.set_defaults(run=predict)
    w = sub.add_parser("write", help="a ROS 2 bag from grids as JSON lines")
    w.add_argument("input")
    w.add_argument("output")
    w.set_defaults(run=write)
    d = sub.add_parser("dump", help="a bag's grids as JSON lines")
    d.add_argument("input")
    d.set_defaults(run=dump)
    args = ap.parse_args()
    args.run(args)


if __name__ == "__main__":
    main()
