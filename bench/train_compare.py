"""Side-by-side training speed: `mapmae-train` and PyTorch (`bench/pytorch_train.py`) on the
same model shape, batch, objective, random 75 % masks and thread count, in interleaved rounds
(Rust, PyTorch, Rust, PyTorch, ...), then the median samples/s of each side and their ratio.

    /tmp/pyserver-venv/bin/python bench/train_compare.py [--preset compact-map] \
        [--threads 1,2] [--rounds 3] [--steps 40] [--warmup 10] [--batch 16]

Why interleaved: on a shared machine the load moves from minute to minute; alternating puts
both sides under the same conditions on average, and the median drops a spoilt round. The Rust
side trains on the model card's data mix (real R2V and SLAM maps plus 30 % generated plans,
with its augmentations), so its figure includes its own data pipeline; it is timed from its
`loss.csv` over the same steps as the PyTorch side. Prints the CPU and a markdown table.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
from forward_compare import cpu_model, cpu_simd  # noqa: E402

PRESETS = {
    # The shipped shape, as `MaeConfig::compact_map`.
    "compact-map": dict(hidden_size=128, num_hidden_layers=4, num_attention_heads=2, intermediate_size=512,
                        decoder_hidden_size=96, decoder_num_hidden_layers=2, decoder_num_attention_heads=3,
                        decoder_intermediate_size=384),
    "small-map": dict(hidden_size=192, num_hidden_layers=6, num_attention_heads=3, intermediate_size=768,
                      decoder_hidden_size=128, decoder_num_hidden_layers=2, decoder_num_attention_heads=4,
                      decoder_intermediate_size=512),
}


def rust_run(bin_path: str, preset: str, threads: int, args, work: Path) -> float:
    run_dir = work / f"rust-{preset}-{threads}"
    cmd = [
        bin_path, "--preset", preset, "--fresh", "--run-dir", str(run_dir), "--out", str(run_dir / "out"),
        "--steps", str(args.steps), "--batch-size", str(args.batch), "--output", "class-logits",
        "--nearest-prior", "2", "--class-weights", "3,1,1", "--lr", "1e-3", "--mask-weights", "1,0,0",
        "--sources", "r2v,slam", "--r2v-door-gaps", "--slam-resolutions", "0.05,0.1", "--scale-jitter", "0.15",
        "--thicken", "0.3", "--crop", "0.6", "--generated-fraction", "0.3", "--log-every", "0",
        "--checkpoint-minutes", "1000", "--data-root", args.data_root,
    ]
    env = dict(os.environ, RAYON_NUM_THREADS=str(threads), CANDLE_NUM_THREADS=str(threads))
    subprocess.run(cmd, check=True, capture_output=True, text=True, env=env, cwd=ROOT)
    with open(run_dir / "loss.csv") as f:
        rows = {int(r["step"]): float(r["elapsed_s"]) for r in csv.DictReader(f)}
    w, n = args.warmup, args.steps
    return args.batch * (n - w) / (rows[n] - rows[w])


def torch_run(preset: str, threads: int, args, work: Path) -> float:
    cfg = dict(PRESETS[preset], patch_size=16, image_size=224, num_channels=3, hidden_act="gelu",
               layer_norm_eps=1e-12, qkv_bias=True, norm_pix_loss=False, mask_ratio=0.75)
    path = work / f"{preset}.json"
    path.write_text(json.dumps(cfg))
    out = subprocess.run(
        [sys.executable, str(HERE / "pytorch_train.py"), "--config", str(path), "--threads", str(threads),
         "--batch", str(args.batch), "--steps", str(args.steps), "--warmup", str(args.warmup),
         "--objective", "class", "--prior", "2", "--class-weights", "3,1,1"],
        check=True, capture_output=True, text=True,
    ).stdout
    return json.loads(out.strip().splitlines()[-1])["samples_per_s"]


def main() -> None:
    ap = argparse.ArgumentParser(description="interleaved Rust vs PyTorch training speed")
    ap.add_argument("--preset", default="compact-map", help="comma-separated: " + ", ".join(PRESETS))
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--warmup", type=int, default=10)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--data-root", default=str(ROOT.parent / "shared" / "data"))
    ap.add_argument("--rust-bin", default=str(ROOT / "target" / "release" / "mapmae-train"))
    args = ap.parse_args()
    if not (0 <= args.warmup < args.steps):
        ap.error("--warmup must be below --steps")
    presets = args.preset.split(",")
    threads = [int(t) for t in args.threads.split(",")]
    load_before = os.getloadavg()[0]
    results: dict = {}
    with tempfile.TemporaryDirectory(dir=ROOT / "target") as tmp:
        work = Path(tmp)
        for i in range(args.rounds):
            for preset in presets:
                for t in threads:
                    r = rust_run(args.rust_bin, preset, t, args, work)
                    p = torch_run(preset, t, args, work)
                    results.setdefault((preset, t), []).append((r, p))
                    print(f"round {i + 1} {preset} {t} threads: rust {r:.1f} torch {p:.1f} samples/s",
                          file=sys.stderr)
    load_after = os.getloadavg()[0]
    print(f"{cpu_model()} ({cpu_simd()}); batch {args.batch}, random 75 % masks, class-weighted CE + prior; "
          f"steps {args.warmup + 1}-{args.steps} timed, {args.rounds} interleaved rounds; "
          f"load average {load_before:.2f} before, {load_after:.2f} after")
    print("| preset | threads | Rust samples/s | PyTorch samples/s | Rust / PyTorch (median of rounds) |")
    print("|---|---|---|---|---|")
    for (preset, t), rows in results.items():
        rm = statistics.median(r for r, _ in rows)
        pm = statistics.median(p for _, p in rows)
        ratio = statistics.median(r / p for r, p in rows)
        print(f"| {preset} | {t} | {rm:.1f} | {pm:.1f} | {ratio:.2f} |")
    for preset in presets:
        if (preset, 1) in results and (preset, 2) in results:
            one = statistics.median(r for r, _ in results[(preset, 1)])
            two = statistics.median(r for r, _ in results[(preset, 2)])
            print(f"{preset}: Rust 2 threads / 1 thread = {two / one:.2f}")


if __name__ == "__main__":
    main()
