"""Proves that a class-logit map MAE directory (config.json with `mapmae_output:
class_logits` + model.safetensors) still loads in Hugging Face transformers as a plain
ViTMAEForPreTraining, every tensor mapped, and that its outputs read as class probabilities.

Why: the project keeps the hub layout so the weights stay usable outside this service; the
extra config field must not break that. Not run in CI (it needs torch).

Usage: python bench/check_hf_class_logits.py DIR
"""

from __future__ import annotations

import json
import sys

import torch
from transformers import ViTMAEConfig, ViTMAEForPreTraining


def main(path: str) -> None:
    with open(f"{path}/config.json") as f:
        raw = json.load(f)
    assert raw.get("mapmae_output") == "class_logits", "not a class-logit model"
    cfg = ViTMAEConfig.from_pretrained(path)
    assert getattr(cfg, "mapmae_output", None) == "class_logits", "field lost by transformers"
    model, info = ViTMAEForPreTraining.from_pretrained(path, output_loading_info=True)
    missing, unexpected = info["missing_keys"], info["unexpected_keys"]
    assert not missing and not unexpected, f"missing {missing}, unexpected {unexpected}"
    model.eval()
    size, p = cfg.image_size, cfg.patch_size
    # A walled room: free inside, a 3 px occupied border, outside around it, in normalised RGB.
    mean = torch.tensor([0.485, 0.456, 0.406]).view(3, 1, 1)
    std = torch.tensor([0.229, 0.224, 0.225]).view(3, 1, 1)
    img = torch.zeros(3, size, size)
    img[2] = 1.0
    img[:, 40:184, 40:184] = torch.tensor([1.0, 0.0, 0.0]).view(3, 1, 1)
    img[:, 43:181, 43:181] = torch.tensor([0.0, 1.0, 0.0]).view(3, 1, 1)
    x = ((img - mean) / std).unsqueeze(0)
    with torch.no_grad():
        out = model(pixel_values=x, noise=torch.arange((size // p) ** 2).float().unsqueeze(0))
    logits = out.logits  # (1, L, p*p*3), channel fastest
    probs = logits.view(1, -1, p * p, 3).softmax(-1)
    total = probs.sum(-1)
    assert torch.allclose(total, torch.ones_like(total), atol=1e-5)
    shares = probs.argmax(-1).flatten().bincount(minlength=3).float() / probs[..., 0].numel()
    print(
        f"{path}: transformers {__import__('transformers').__version__} loads it with no missing "
        f"or unexpected keys; logits {tuple(logits.shape)}; arg-max shares occupied/free/outside "
        f"{shares.tolist()}"
    )


if __name__ == "__main__":
    main(sys.argv[1])
