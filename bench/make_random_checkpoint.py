"""Writes a random-weight ViT-MAE checkpoint directory (config.json + model.safetensors under
the hub tensor names) for benchmarking, when the real facebook/vit-mae-* weights are not at hand.

    /work/venv-torch/bin/python bench/make_random_checkpoint.py --size large --out /tmp/vitl-random --seed 0

Sizes: large = facebook/vit-mae-large config (mae-spec §1), base = facebook/vit-mae-base,
small-map = encoder 192 wide, 6 layers, 3 heads, MLP 768; decoder 128 wide, 2 layers, 4 heads,
MLP 512 (patch 16, image 224) - the small model considered for robot maps.

Why not just random init + save_pretrained: transformers 5.x random init leaves the pos tables,
cls_token and mask_token at zero (a timing-neutral but unrealistic model that a Rust loader
could not distinguish from a broken one), and its save_pretrained writes wrong decoder names.
So the pos tables get the real sin-cos values, cls/mask tokens N(0, 0.02), the file is written
with save_file under hub names, and it is reloaded through from_pretrained to prove the names.
Write it outside the repo (a ViT-L checkpoint is 1.3 GB). Needs the torch venv; never run in CI.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from mae_hf_common import reload_and_verify, save_hub_checkpoint, sincos_pos_table  # noqa: E402
from transformers import ViTMAEConfig, ViTMAEForPreTraining  # noqa: E402

_COMMON = dict(
    image_size=224,
    patch_size=16,
    num_channels=3,
    layer_norm_eps=1e-12,
    hidden_act="gelu",
    qkv_bias=True,
    norm_pix_loss=False,
    mask_ratio=0.75,
    hidden_dropout_prob=0.0,
    attention_probs_dropout_prob=0.0,
    initializer_range=0.02,
)

SIZES = {
    "large": dict(
        hidden_size=1024, num_hidden_layers=24, num_attention_heads=16, intermediate_size=4096,
        decoder_hidden_size=512, decoder_num_hidden_layers=8, decoder_num_attention_heads=16,
        decoder_intermediate_size=2048,
    ),
    "base": dict(
        hidden_size=768, num_hidden_layers=12, num_attention_heads=12, intermediate_size=3072,
        decoder_hidden_size=512, decoder_num_hidden_layers=8, decoder_num_attention_heads=16,
        decoder_intermediate_size=2048,
    ),
    "small-map": dict(
        hidden_size=192, num_hidden_layers=6, num_attention_heads=3, intermediate_size=768,
        decoder_hidden_size=128, decoder_num_hidden_layers=2, decoder_num_attention_heads=4,
        decoder_intermediate_size=512,
    ),
}


def build(size: str, seed: int) -> ViTMAEForPreTraining:
    cfg = ViTMAEConfig(**_COMMON, **SIZES[size])
    torch.manual_seed(seed)
    model = ViTMAEForPreTraining(cfg).eval()
    grid = cfg.image_size // cfg.patch_size
    gen = torch.Generator().manual_seed(seed + 1)
    with torch.no_grad():
        emb = model.vit.embeddings
        emb.position_embeddings.copy_(torch.from_numpy(sincos_pos_table(cfg.hidden_size, grid)).unsqueeze(0))
        emb.cls_token.copy_(0.02 * torch.randn(emb.cls_token.shape, generator=gen))
        dec = model.decoder
        dec.decoder_pos_embed.copy_(
            torch.from_numpy(sincos_pos_table(cfg.decoder_hidden_size, grid)).unsqueeze(0)
        )
        dec.mask_token.copy_(0.02 * torch.randn(dec.mask_token.shape, generator=gen))
    # Random init must have filled every weight matrix; an all-zero one would make the timing
    # model unrepresentative (and hide loader bugs on the Rust side).
    for name, p in model.named_parameters():
        if p.dim() >= 2 and torch.count_nonzero(p) == 0:
            raise AssertionError(f"{name} is all zero after init")
    return model


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", choices=sorted(SIZES), required=True)
    ap.add_argument("--out", required=True, help="output directory (outside the repo)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    t0 = time.perf_counter()
    model = build(args.size, args.seed)
    written = save_hub_checkpoint(model, args.out)
    reload_and_verify(args.out, written)
    n_params = sum(t.numel() for t in written.values())
    size_mb = os.path.getsize(os.path.join(args.out, "model.safetensors")) / 1e6
    print(
        f"wrote {args.out}: {args.size}, seed {args.seed}, {len(written)} tensors, "
        f"{n_params / 1e6:.2f} M params, {size_mb:.1f} MB, {time.perf_counter() - t0:.1f} s"
    )


if __name__ == "__main__":
    main()
