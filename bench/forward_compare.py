"""Side-by-side forward timing: the Rust bench and the PyTorch script on the same checkpoint,
one right after the other, for several interleaved rounds, then the median of each side's
per-round medians and their ratio.

    /work/venv-torch/bin/python bench/forward_compare.py <model_dir> [--rounds 3] [--runs 7]
        [--batches 1,8] [--threads 2] [--rust-bin PATH]

Why interleaved rounds: on a shared machine the load changes from minute to minute, and one
long run of each side would compare two different machines. Running Rust, then PyTorch, then
Rust again puts both sides under the same conditions on average; the median over rounds drops
the rounds a burst of other work spoilt.

--rust-bin is the built `forward` bench executable (default: built and located with
`cargo bench --bench forward --no-run`). RAYON_NUM_THREADS is set to --threads for it, and
PyTorch gets torch.set_num_threads(--threads). Prints the CPU model, the load average before
and after, and a markdown table.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROW = re.compile(r"^\|\s*(\d+)\s*\|\s*(\d+)\s*\|\s*([\d.]+)\s*\|")


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown CPU"


def cpu_simd() -> str:
    try:
        flags = next(
            line for line in Path("/proc/cpuinfo").read_text().splitlines() if line.startswith("flags")
        ).split()
    except (OSError, StopIteration):
        return "?"
    if "avx512f" in flags:
        return "AVX-512"
    return "AVX2" if "avx2" in flags else "no AVX2"


def find_rust_bin() -> str:
    out = subprocess.run(
        ["cargo", "bench", "--bench", "forward", "--no-run", "--message-format=json"],
        cwd=HERE.parent,
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    for line in out.splitlines():
        msg = json.loads(line)
        if msg.get("reason") == "compiler-artifact" and msg.get("target", {}).get("name") == "forward":
            if msg.get("executable"):
                return msg["executable"]
    raise SystemExit("could not find the built forward bench")


def run_rust(bin_path: str, model: str, runs: int, batches: str, threads: int) -> tuple[dict, str]:
    env = dict(os.environ, RAYON_NUM_THREADS=str(threads))
    out = subprocess.run(
        [bin_path, "--model", model, "--runs", str(runs), "--batches", batches],
        check=True,
        capture_output=True,
        text=True,
        env=env,
    ).stdout
    rows = {}
    for line in out.splitlines():
        m = ROW.match(line)
        if m:
            rows[(int(m.group(1)), int(m.group(2)))] = float(m.group(3))
    return rows, out


def run_torch(model: str, runs: int, batches: str, threads: int) -> dict:
    out = subprocess.run(
        [
            sys.executable,
            str(HERE / "pytorch_forward.py"),
            model,
            "--threads",
            str(threads),
            "--runs",
            str(runs),
            "--batches",
            batches,
            "--json",
        ],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    data = json.loads(out.strip().splitlines()[-1])
    return {(r["visible"], r["batch"]): r["median_ms"] for r in data["results"]}


def main() -> None:
    ap = argparse.ArgumentParser(description="interleaved Rust vs PyTorch forward timing")
    ap.add_argument("model_dir")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--batches", default="1,8")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--rust-bin", default=None)
    args = ap.parse_args()
    if args.rounds < 1 or args.runs < 1:
        ap.error("--rounds and --runs must be at least 1")
    rust_bin = args.rust_bin or find_rust_bin()
    load_before = os.getloadavg()[0]
    rust: dict = {}
    torch: dict = {}
    header = ""
    for i in range(args.rounds):
        r, out = run_rust(rust_bin, args.model_dir, args.runs, args.batches, args.threads)
        header = header or next((l for l in out.splitlines() if l.startswith("model ")), "")
        t = run_torch(args.model_dir, args.runs, args.batches, args.threads)
        for k, v in r.items():
            rust.setdefault(k, []).append(v)
        for k, v in t.items():
            torch.setdefault(k, []).append(v)
        print(f"round {i + 1}: rust {sorted(r.items())} torch {sorted(t.items())}", file=sys.stderr)
    load_after = os.getloadavg()[0]
    print(f"{cpu_model()} ({cpu_simd()}), {args.threads} threads; {header}")
    print(
        f"medians of {args.rounds} interleaved rounds of {args.runs} runs; "
        f"load average {load_before:.2f} before, {load_after:.2f} after"
    )
    print("| visible | batch | Rust ms | PyTorch ms | Rust / PyTorch | Rust ms per image |")
    print("|---|---|---|---|---|---|")
    for key in sorted(rust, key=lambda k: (-k[0], k[1])):
        if key not in torch:
            continue
        rm, tm = statistics.median(rust[key]), statistics.median(torch[key])
        print(f"| {key[0]} | {key[1]} | {rm:.1f} | {tm:.1f} | {rm / tm:.2f} | {rm / key[1]:.1f} |")


if __name__ == "__main__":
    main()
