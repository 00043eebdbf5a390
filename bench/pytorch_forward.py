"""PyTorch reference timing of the full ViT-MAE forward (encoder + decoder -> logits), the
anchor the candle port is compared against.

    /work/venv-torch/bin/python bench/pytorch_forward.py <model_dir> [--threads 2] [--runs 7] [--json]

<model_dir> holds config.json + model.safetensors under the hub tensor names: a real
facebook/vit-mae-* download, or a random one from bench/make_random_checkpoint.py. It is loaded
with ViTMAEForPreTraining.from_pretrained, put in eval mode, and run under
torch.inference_mode() with torch.set_num_threads(threads).

Pairing with the Rust bench: `cargo bench --bench forward` times the same checkpoint
directory. For a fair comparison give both the SAME directory, the same thread count (candle
uses rayon: RAYON_NUM_THREADS=2 for --threads 2), the same batch sizes (1 and 8) and visible
counts (all L = 196 patches, mask_ratio 0.0; and 49, mask_ratio 0.75), and run them back to
back on the same idle machine, e.g.

    /work/venv-torch/bin/python bench/make_random_checkpoint.py --size large --out /tmp/vitl-random
    RAYON_NUM_THREADS=2 cargo bench --bench forward -- --model /tmp/vitl-random --runs 7
    /work/venv-torch/bin/python bench/pytorch_forward.py /tmp/vitl-random --threads 2 --runs 7

(the Rust bench can also write the directory itself with `-- --size large --write DIR`).

On a shared, busy box (other sessions compiling/training) 2-thread timings are inflated up to
30x by OpenMP barrier stalls, and plain `nice` does nothing because of autogroup scheduling.
What gave stable numbers here: run BOTH benches from a fresh session whose own autogroup has
a raised weight, which affects only that session's processes, e.g.
    setsid bash -c 'echo -19 > /proc/$$/autogroup; exec <bench command>'
and check the "others cpu" column. Compare only numbers taken on the same CPU model: the
anchor in mae-spec.md came from an AVX-512 Xeon; later sessions ran on a 2 GHz AVX2 AMD EPYC. Inputs are random (torch.manual_seed(0) randn pixels, fixed
noise): timing does not depend on pixel content, only on shapes.

What is timed: one call of model(pixel_values=..., noise=...) per run, after one untimed
warm-up per configuration; the median (and min/max) over --runs is reported, because this VM
shows sporadic 3-10x slow runs. Model loading is timed separately and not included.

Output: a table on stdout, with the 1-min load average and, per row, the CPU other processes
used during the timed runs ("others cpu", in cores): discard rows where anything else ran; with --json the table goes to stderr and stdout gets one JSON
object (versions, threads, model_dir, per-configuration median_ms/min_ms/max_ms/runs_ms).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time

import torch
import transformers
from transformers import ViTMAEForPreTraining


def _busy_jiffies() -> tuple[int, int] | None:
    """(busy jiffies of the whole machine, of this process) from /proc; None off Linux.

    Their difference over a timed run is CPU that other processes took while we ran, which is
    what makes multi-threaded torch timings worthless (see the load warning in main)."""
    try:
        with open("/proc/stat") as f:
            fields = [int(x) for x in f.readline().split()[1:]]
        with open("/proc/self/stat") as f:
            own = f.read().rsplit(")", 1)[1].split()
        # /proc/stat: user nice system idle iowait irq softirq steal ...; idle + iowait are idle.
        busy = sum(fields) - fields[3] - (fields[4] if len(fields) > 4 else 0)
        return busy, int(own[11]) + int(own[12])  # utime + stime of all our threads
    except (OSError, ValueError, IndexError):
        return None


def mask_ratio_for(visible: int, num_patches: int) -> float:
    """mask_ratio that makes HF keep exactly `visible` patches (int(L * (1 - r)) == visible)."""
    if visible == num_patches:
        return 0.0
    if visible * 4 == num_patches:
        return 0.75
    return 1.0 - (visible + 0.5) / num_patches


def main() -> None:
    ap = argparse.ArgumentParser(description="PyTorch ViT-MAE forward timing")
    ap.add_argument("model_dir")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--batches", default="1,8", help="comma-separated batch sizes")
    ap.add_argument("--visible", default=None, help="comma-separated visible counts (default: L and L/4)")
    ap.add_argument("--attn", default="sdpa", choices=["sdpa", "eager"], help="attention implementation")
    ap.add_argument("--json", action="store_true", help="JSON on stdout, table on stderr")
    args = ap.parse_args()
    if args.runs < 1 or args.threads < 1:
        ap.error("--runs and --threads must be at least 1")

    torch.set_num_threads(args.threads)
    table_out = sys.stderr if args.json else sys.stdout
    # Other work on the cores (e.g. a cargo build) wrecks multi-threaded torch far beyond its
    # share of CPU: OpenMP threads spin at every op's barrier and stall whenever one of them is
    # descheduled (seen: a 3.4 M-param model going from ~100 ms to ~1.5 s at 2 threads).
    # Record the load so such numbers can be recognised and discarded.
    load_before = os.getloadavg()
    if load_before[0] > 0.5:
        print(f"WARNING: 1-min load average {load_before[0]:.2f} before start; timings may be inflated", file=sys.stderr)

    t0 = time.perf_counter()
    model = ViTMAEForPreTraining.from_pretrained(args.model_dir, attn_implementation=args.attn).eval()
    load_s = time.perf_counter() - t0
    cfg = model.config
    grid = cfg.image_size // cfg.patch_size
    num_patches = grid * grid

    batches = [int(b) for b in args.batches.split(",")]
    visible = (
        [int(v) for v in args.visible.split(",")] if args.visible else [num_patches, num_patches // 4]
    )
    max_batch = max(batches)
    torch.manual_seed(0)
    pixels_all = torch.randn(max_batch, cfg.num_channels, cfg.image_size, cfg.image_size)
    noise_all = torch.rand(max_batch, num_patches, generator=torch.Generator().manual_seed(1))

    results = []
    for batch in batches:
        pixels = pixels_all[:batch].contiguous()
        noise = noise_all[:batch].contiguous()
        for k in visible:
            if not 0 <= k <= num_patches:
                ap.error(f"visible count {k} outside 0..{num_patches}")
            ratio = mask_ratio_for(k, num_patches)
            model.config.mask_ratio = ratio
            with torch.inference_mode():
                out = model(pixel_values=pixels, noise=noise)  # warm-up
                kept = int((out.mask[0] == 0).sum())
                if kept != k or tuple(out.logits.shape) != (batch, num_patches, cfg.patch_size**2 * 3):
                    raise AssertionError(f"expected {k} visible, got {kept}; logits {tuple(out.logits.shape)}")
                times = []
                j0, t_all0 = _busy_jiffies(), time.perf_counter()
                for _ in range(args.runs):
                    t = time.perf_counter()
                    model(pixel_values=pixels, noise=noise)
                    times.append((time.perf_counter() - t) * 1000.0)
                j1, wall = _busy_jiffies(), time.perf_counter() - t_all0
            others_cpu = None
            if j0 is not None and j1 is not None and wall > 0:
                hz = os.sysconf("SC_CLK_TCK")
                others_cpu = max(0.0, ((j1[0] - j0[0]) - (j1[1] - j0[1])) / hz / wall)
            results.append(
                dict(
                    batch=batch,
                    visible=k,
                    mask_ratio=ratio,
                    median_ms=statistics.median(times),
                    min_ms=min(times),
                    max_ms=max(times),
                    runs_ms=[round(x, 3) for x in times],
                    others_cpu=others_cpu,
                )
            )

    load_after = os.getloadavg()
    n_params = sum(p.numel() for p in model.parameters())
    print(
        f"model {args.model_dir}: {n_params / 1e6:.2f} M params, enc {cfg.hidden_size}x{cfg.num_hidden_layers}, "
        f"dec {cfg.decoder_hidden_size}x{cfg.decoder_num_hidden_layers}; torch {torch.__version__}, "
        f"transformers {transformers.__version__}, threads {args.threads}, attn {args.attn}, "
        f"runs {args.runs}, load {load_s:.1f} s, loadavg before/after {load_before[0]:.2f}/{load_after[0]:.2f}",
        file=table_out,
    )
    print(
        f"{'batch':>5} {'visible':>7} {'median ms':>10} {'min ms':>9} {'max ms':>9} {'ms/image':>9} {'others cpu':>10}",
        file=table_out,
    )
    for r in results:
        others = "n/a" if r["others_cpu"] is None else f"{r['others_cpu']:.2f}"
        print(
            f"{r['batch']:>5} {r['visible']:>7} {r['median_ms']:>10.1f} {r['min_ms']:>9.1f} "
            f"{r['max_ms']:>9.1f} {r['median_ms'] / r['batch']:>9.1f} {others:>10}",
            file=table_out,
        )
    print(
        "others cpu = cores' worth of CPU used by other processes during the timed runs; "
        "distrust rows where it is above ~0.1",
        file=table_out,
    )
    if args.json:
        json.dump(
            dict(
                model_dir=args.model_dir,
                params=n_params,
                torch=torch.__version__,
                transformers=transformers.__version__,
                threads=args.threads,
                attn=args.attn,
                runs=args.runs,
                load_s=load_s,
                loadavg_before=load_before[0],
                loadavg_after=load_after[0],
                results=results,
            ),
            sys.stdout,
        )
        sys.stdout.write("\n")


if __name__ == "__main__":
    main()
