#!/usr/bin/env python3
"""How long a running server takes to answer its health probe while large maps are in flight.

A kubelet (or a robot's watchdog) restarts a server whose probe times out, so the probe must
answer while the server works on large maps. Work done on the async runtime's few threads
(decoding, framing, pasting back, labelling and encoding a large map) queues the probe behind
it; work done off those threads does not.

  python3 bench/probe_stall.py --url http://127.0.0.1:8080 --map MAP.pgm [--senders 2]
      [--seconds 20] [--path /v1/inpaint]

`--senders` threads post the map back to back for `--seconds`, while one thread asks for
`/health` every 20 ms. It prints the probe's latency percentiles with and without the senders
(the idle run first, same duration), and the senders' request count and median. Loopback only;
it stops by itself. Standard library only.
"""

import argparse
import statistics
import threading
import time
import urllib.error
import urllib.request
from urllib.parse import urlparse


def content_type(path):
    if path.endswith(".pgm"):
        return "image/x-portable-graymap"
    if path.endswith(".png"):
        return "image/png"
    raise SystemExit(f"{path}: send a .png or .pgm map")


def probe(url, until, out):
    while time.monotonic() < until:
        s = time.monotonic()
        try:
            with urllib.request.urlopen(url + "/health", timeout=30) as r:
                r.read()
            out.append(time.monotonic() - s)
        except (urllib.error.URLError, TimeoutError) as e:
            out.append(float("inf"))
            print(f"probe failed: {e}")
        time.sleep(0.02)


def send(url, path, body, ctype, until, out, errors):
    while time.monotonic() < until:
        req = urllib.request.Request(url + path, data=body, headers={"content-type": ctype})
        s = time.monotonic()
        try:
            with urllib.request.urlopen(req, timeout=300) as r:
                r.read()
            out.append(time.monotonic() - s)
        except urllib.error.HTTPError as e:
            errors.append(e.code)
            time.sleep(0.05)


def pct(xs, q):
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * len(xs)))]


def report(label, lat):
    ms = [x * 1000 for x in lat]
    print(
        f"{label}: {len(ms)} probes, ms p50 {pct(ms, 0.5):.1f} p90 {pct(ms, 0.9):.1f} "
        f"p99 {pct(ms, 0.99):.1f} max {max(ms):.1f}; over 50 ms: {sum(m > 50 for m in ms)}"
    )


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--url", default="http://127.0.0.1:8080")
    ap.add_argument("--map", required=True)
    ap.add_argument("--path", default="/v1/inpaint")
    ap.add_argument("--senders", type=int, default=2)
    ap.add_argument("--seconds", type=float, default=20.0)
    a = ap.parse_args()
    if urlparse(a.url).hostname not in ("127.0.0.1", "localhost", "::1"):
        raise SystemExit("loopback only")
    body = open(a.map, "rb").read()
    ctype = content_type(a.map)

    idle = []
    probe(a.url, time.monotonic() + a.seconds, idle)
    report("idle", idle)

    until = time.monotonic() + a.seconds
    busy, done, errors = [], [], []
    threads = [
        threading.Thread(target=send, args=(a.url, a.path, body, ctype, until, done, errors))
        for _ in range(a.senders)
    ]
    for t in threads:
        t.start()
    probe(a.url, until, busy)
    for t in threads:
        t.join()
    report(f"{a.senders} senders", busy)
    if done:
        print(
            f"senders: {len(done)} answers, median {statistics.median(done) * 1000:.0f} ms; "
            f"errors {sorted(set(errors)) or 'none'} ({len(errors)})"
        )
    else:
        print(f"senders: no answer in {a.seconds} s; errors {errors[:5]}")


if __name__ == "__main__":
    main()
