"""A ROS 2 peer on Eclipse Cyclone DDS, for the node's interoperability test.

It plays the rest of a robot: it publishes maps on `rt/map` as map_server and slam_toolbox do
(reliable, transient local, keep last 1) and reads `rt/map_predicted` and `rt/map_uncertainty`
with the same QoS, so a node that offers a weaker QoS, or a different type name, never matches.
ROS 2 topics are DDS topics named `rt/<name>`, typed `<package>::msg::dds_::<Type>_`.

The Rust test drives it over stdin and stdout, one JSON object per line:
  {"op": "publish", "grid": G}                       -> {"ok": true}
  {"op": "wait", "topic": T, "stamp": [s, ns], "timeout": S}
                                                     -> {"ok": true, "grid": G, "count": N}
  {"op": "seen", "topic": T}                         -> {"ok": true, "stamps": [[s, ns], ...]}
  {"op": "late", "topic": T, "timeout": S}           -> {"ok": true, "grid": G}
  {"op": "quit"}
where G is {"stamp", "frame_id", "load", "resolution", "width", "height", "origin", "data"}:
stamps and the load time as [sec, nanosec], origin as [px, py, pz, qx, qy, qz, qw], data as
base64 of the int8 cells. "late" reads the topic from a participant created on the spot, as a
subscriber that joins after the fact, and answers with the sample it holds once the history has
arrived.
"""

import base64
import json
import os
import struct
import sys
import threading
import time
from dataclasses import dataclass

from cyclonedds.core import Qos, Policy
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import float32, float64, int8, int32, sequence, uint32
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration


@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32
    nanosec: uint32


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time
    frame_id: str


@dataclass
class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    x: float64
    y: float64
    z: float64


@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: float64
    y: float64
    z: float64
    w: float64


@dataclass
class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    position: Point
    orientation: Quaternion


@dataclass
class MapMetaData(IdlStruct, typename="nav_msgs::msg::dds_::MapMetaData_"):
    map_load_time: Time
    resolution: float32
    width: uint32
    height: uint32
    origin: Pose


@dataclass
class OccupancyGrid(IdlStruct, typename="nav_msgs::msg::dds_::OccupancyGrid_"):
    header: Header
    info: MapMetaData
    data: sequence[int8]


# What map_server and slam_toolbox publish /map with, and what Nav2's static layer asks for.
MAP_QOS = Qos(
    Policy.Reliability.Reliable(max_blocking_time=duration(seconds=1)),
    Policy.Durability.TransientLocal,
    Policy.History.KeepLast(1),
)


def to_msg(g):
    cells = base64.b64decode(g["data"])
    o = g["origin"]
    return OccupancyGrid(
        header=Header(stamp=Time(*g["stamp"]), frame_id=g["frame_id"]),
        info=MapMetaData(
            map_load_time=Time(*g["load"]),
            resolution=g["resolution"],
            width=g["width"],
            height=g["height"],
            origin=Pose(Point(*o[:3]), Quaternion(*o[3:])),
        ),
        data=list(struct.unpack(f"{len(cells)}b", cells)),
    )


def from_msg(m):
    p, q = m.info.origin.position, m.info.origin.orientation
    return {
        "stamp": [m.header.stamp.sec, m.header.stamp.nanosec],
        "frame_id": m.header.frame_id,
        "load": [m.info.map_load_time.sec, m.info.map_load_time.nanosec],
        "resolution": m.info.resolution,
        "width": m.info.width,
        "height": m.info.height,
        "origin": [p.x, p.y, p.z, q.x, q.y, q.z, q.w],
        "data": base64.b64encode(struct.pack(f"{len(m.data)}b", *m.data)).decode(),
    }


def stamp(m):
    return [m.header.stamp.sec, m.header.stamp.nanosec]


class Collector:
    """Takes every sample of a topic as it arrives, in order, on a thread of its own."""

    def __init__(self, participant, name):
        self.topic = Topic(participant, f"rt/{name}", OccupancyGrid)
        self.reader = DataReader(participant, self.topic, qos=MAP_QOS)
        self.samples = []
        self.cond = threading.Condition()
        threading.Thread(target=self._run, daemon=True).start()

    def _run(self):
        for s in self.reader.take_iter():
            with self.cond:
                self.samples.append(s)
                self.cond.notify_all()

    def wait(self, want, timeout):
        end = time.monotonic() + timeout
        with self.cond:
            while True:
                hits = [s for s in self.samples if stamp(s) == want]
                if hits:
                    return hits[-1], len(hits)
                left = end - time.monotonic()
                if left <= 0:
                    return None, 0
                self.cond.wait(left)

    def stamps(self):
        with self.cond:
            return [stamp(s) for s in self.samples]


def domain():
    """ROS_DOMAIN_ID, as a ROS 2 node reads it (Cyclone DDS itself does not)."""
    return int(os.environ.get("ROS_DOMAIN_ID", "0") or 0)


def main():
    participant = DomainParticipant(domain())
    writer = DataWriter(participant, Topic(participant, "rt/map", OccupancyGrid), qos=MAP_QOS)
    readers = {name: Collector(participant, name) for name in ("map_predicted", "map_uncertainty")}
    out = sys.stdout
    print(json.dumps({"ready": True}), file=out, flush=True)
    for line in sys.stdin:
        cmd = json.loads(line)
        op = cmd["op"]
        try:
            if op == "publish":
                writer.write(to_msg(cmd["grid"]))
                reply = {"ok": True}
            elif op == "wait":
                sample, count = readers[cmd["topic"]].wait(cmd["stamp"], cmd["timeout"])
                reply = (
                    {"ok": True, "grid": from_msg(sample), "count": count}
                    if sample is not None
                    else {"ok": False, "error": "timeout", "seen": readers[cmd["topic"]].stamps()}
                )
            elif op == "seen":
                reply = {"ok": True, "stamps": readers[cmd["topic"]].stamps()}
            elif op == "late":
                late = DomainParticipant(domain())
                reader = DataReader(late, Topic(late, f"rt/{cmd['topic']}", OccupancyGrid), qos=MAP_QOS)
                # What a late subscriber holds once the writer's history has reached it: its
                # reader keeps the last sample (depth 1), whatever order the history came in.
                got, end = None, time.monotonic() + cmd["timeout"]
                while time.monotonic() < end:
                    time.sleep(1.0)
                    taken = reader.take(N=64)
                    if taken:
                        got = taken[-1]
                    elif got is not None:
                        break
                reply = {"ok": True, "grid": from_msg(got)} if got else {"ok": False, "error": "timeout"}
                del reader, late
            elif op == "quit":
                break
            else:
                reply = {"ok": False, "error": f"unknown op {op}"}
        except Exception as e:  # the test reads the reason
            reply = {"ok": False, "error": f"{type(e).__name__}: {e}"}
        print(json.dumps(reply), file=out, flush=True)


if __name__ == "__main__":
    main()
