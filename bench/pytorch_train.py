"""Training speed of the field's standard tool on a map MAE: Hugging Face
`ViTMAEForPreTraining` on CPU PyTorch with AdamW, random 75 % masks, the same shape, batch and
objective as a `mapmae-train` run. Prints one JSON line with samples/s. Not run in CI (needs
torch); `bench/train_compare.py` runs it beside the Rust trainer.

    python bench/pytorch_train.py --config weights/mapmae-small/config.json --threads 2 \
        --batch 16 --steps 40 --warmup 10 --objective class --prior 2 --class-weights 3,1,1

The objective is the trainer's: `class` is the class-weighted cross-entropy over the hidden
patches' pixels of the logits plus a nearest-known prior (a precomputed tensor; its values do
not change the work), `mse` is HF's own MAE loss. The inputs are random class maps made before
the clock starts, so the Python side pays nothing for data; the Rust side's figure includes
its data pipeline.
"""

from __future__ import annotations

import argparse
import json
import time

import torch
from transformers import ViTMAEConfig, ViTMAEForPreTraining

MEAN = torch.tensor([0.485, 0.456, 0.406]).view(1, 3, 1, 1)
STD = torch.tensor([0.229, 0.224, 0.225]).view(1, 3, 1, 1)


def class_maps(b: int, size: int, gen: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """Blocky random 3-class maps: normalised pixels and the class slot of each pixel."""
    cells = torch.randint(0, 3, (b, size // 8, size // 8), generator=gen)
    slots = cells.repeat_interleave(8, 1).repeat_interleave(8, 2)
    onehot = torch.nn.functional.one_hot(slots, 3).permute(0, 3, 1, 2).float()
    return (onehot - MEAN) / STD, slots


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", required=True, help="a config.json (mapmae fields are ignored)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--warmup", type=int, default=10, help="steps left out of the timing")
    ap.add_argument("--objective", choices=["class", "mse"], default="class")
    ap.add_argument("--prior", type=float, default=2.0)
    ap.add_argument("--class-weights", default="3,1,1")
    ap.add_argument("--lr", type=float, default=1e-3)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    with open(args.config) as f:
        raw = json.load(f)
    keep = {k: v for k, v in raw.items() if not k.startswith("mapmae_")}
    cfg = ViTMAEConfig(**keep)
    cfg.mask_ratio = 0.75
    model = ViTMAEForPreTraining(cfg)
    model.train()
    opt = torch.optim.AdamW(model.parameters(), lr=args.lr, betas=(0.9, 0.95), weight_decay=0.05)
    size, p = cfg.image_size, cfg.patch_size
    l, pp = (size // p) ** 2, p * p
    gen = torch.Generator().manual_seed(1)
    pool = []
    for _ in range(8):
        x, slots = class_maps(args.batch, size, gen)
        noise = torch.rand(args.batch, l, generator=gen)
        # Per patch and pixel, in the decoder's (patch, pixel, channel) order.
        target = slots.view(args.batch, size // p, p, size // p, p).permute(0, 1, 3, 2, 4).reshape(args.batch, l, pp)
        prior = torch.nn.functional.one_hot(target, 3).float() * args.prior
        pool.append((x, noise, target, prior))
    weights = torch.tensor([float(w) for w in args.class_weights.split(",")])
    times = []
    for step in range(args.steps):
        x, noise, target, prior = pool[step % len(pool)]
        t0 = time.perf_counter()
        out = model(pixel_values=x, noise=noise)
        if args.objective == "mse":
            loss = out.loss
        else:
            logits = out.logits.view(args.batch, l, pp, 3) + prior
            logp = torch.log_softmax(logits, -1)
            nll = -logp.gather(-1, target.unsqueeze(-1)).squeeze(-1)
            w = weights[target] * out.mask.unsqueeze(-1)
            loss = (nll * w).sum() / w.sum()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        times.append(time.perf_counter() - t0)
    timed = times[args.warmup:]
    print(
        json.dumps(
            {
                "samples_per_s": args.batch * len(timed) / sum(timed),
                "steps_timed": len(timed),
                "threads": args.threads,
                "batch": args.batch,
                "objective": args.objective,
                "torch": torch.__version__,
                "last_loss": float(loss),
            }
        )
    )


if __name__ == "__main__":
    main()
