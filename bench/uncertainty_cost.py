"""What an uncertainty request costs next to an inpaint, as a caller meets it: one client,
the same map, `/v1/inpaint` and `/v1/uncertainty` (noise variance, n samples) sent
alternately to a running `mapmae-server`, and the medians of their round-trip times and their
ratio. Not run in CI.

    target/release/mapmae-server --port 18080 &
    /tmp/pyserver-venv/bin/python bench/uncertainty_cost.py --url http://127.0.0.1:18080 \
        --map tests/fixtures/maps/smoke_map.png --rings 2 --n 8 --runs 40

Alternating puts both kinds of request under the same load; the first `--warmup` pairs are
dropped. Prints the CPU, the server's /info model id and a markdown row. The body is a bare
PNG, so both answers are PNGs (the inpaint's composite, the uncertainty's heatmap), which is
what a client that only wants the picture pays for.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import httpx

sys.path.insert(0, str(Path(__file__).resolve().parent))
from forward_compare import cpu_model, cpu_simd  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--url", default="http://127.0.0.1:18080")
    ap.add_argument("--map", default="tests/fixtures/maps/smoke_map.png")
    ap.add_argument("--rings", type=int, default=2)
    ap.add_argument("--n", type=int, default=8)
    ap.add_argument("--method", default="noise_variance")
    ap.add_argument("--runs", type=int, default=40)
    ap.add_argument("--warmup", type=int, default=5)
    args = ap.parse_args()
    body = Path(args.map).read_bytes()
    headers = {"content-type": "image/png"}
    urls = {
        "inpaint": f"{args.url}/v1/inpaint?fov_rings={args.rings}",
        "uncertainty": f"{args.url}/v1/uncertainty?fov_rings={args.rings}&n={args.n}&seed=1&method={args.method}",
    }
    times: dict[str, list[float]] = {k: [] for k in urls}
    with httpx.Client(timeout=60) as c:
        model = c.get(f"{args.url}/info").json().get("model", {}).get("id", "?")
        for i in range(args.runs + args.warmup):
            for kind, url in urls.items():
                t = time.perf_counter()
                r = c.post(url, content=body, headers=headers)
                dt = time.perf_counter() - t
                if r.status_code != 200:
                    raise SystemExit(f"{kind}: HTTP {r.status_code}: {r.text[:200]}")
                if i >= args.warmup:
                    times[kind].append(dt * 1e3)
    inp, unc = statistics.median(times["inpaint"]), statistics.median(times["uncertainty"])
    print(f"{cpu_model()} ({cpu_simd()}); model {model}; {args.runs} alternated pairs, 1 client, "
          f"{args.rings} hidden rings, {args.method} n={args.n}")
    print("| inpaint ms (median) | uncertainty ms (median) | uncertainty / inpaint |")
    print("|---|---|---|")
    print(f"| {inp:.1f} | {unc:.1f} | {unc / inp:.2f} |")


if __name__ == "__main__":
    main()
