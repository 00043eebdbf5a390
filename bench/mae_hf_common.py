"""Helpers shared by the Python-side MAE scripts (fixture generator, random checkpoint
writer, PyTorch benchmark). Not run on its own and never in CI.

Why this exists: the Rust loader reads checkpoints under the *hub* tensor names
(`vit.encoder.layer.N.attention.attention.query...`, see shared/notes/mae-spec.md §2), but
transformers 5.x renamed its in-memory modules (`vit.layers.N.attention.q_proj...`) and its
`save_pretrained` mangles decoder names. So every checkpoint we hand to Rust is written with
`safetensors.torch.save_file` under hub names, and then proved correct by reloading it through
`from_pretrained`, which must map every hub name back without a missing/unexpected key.
"""

from __future__ import annotations

import json
import os
import re

import numpy as np
import torch
from safetensors.torch import save_file

# In-memory (transformers 5.x) suffix inside one transformer layer -> hub suffix.
# transformers 4.x already uses the hub names, so none of these match there (identity).
_LAYER_SUFFIX_TO_HUB = [
    ("attention.q_proj.", "attention.attention.query."),
    ("attention.k_proj.", "attention.attention.key."),
    ("attention.v_proj.", "attention.attention.value."),
    ("attention.o_proj.", "attention.output.dense."),
    ("mlp.fc1.", "intermediate.dense."),
    ("mlp.fc2.", "output.dense."),
]

_LAYER_PREFIX = re.compile(r"^(vit\.layers\.|vit\.encoder\.layer\.|decoder\.decoder_layers\.)(\d+)\.(.*)$")


def to_hub_name(name: str) -> str:
    """Maps one in-memory parameter name to the name stored in the hub safetensors."""
    m = _LAYER_PREFIX.match(name)
    if m is None:
        return name
    prefix, idx, rest = m.groups()
    if prefix == "vit.layers.":
        prefix = "vit.encoder.layer."
    for old, new in _LAYER_SUFFIX_TO_HUB:
        if rest.startswith(old):
            rest = new + rest[len(old):]
            break
    return f"{prefix}{idx}.{rest}"


def sincos_pos_table(dim: int, grid: int) -> np.ndarray:
    """Fixed 2D sin-cos table with a zero cls row, laid out as the original MAE code does.

    Row 1 + (r * grid + c) = [sin(c w) | cos(c w) | sin(r w) | cos(r w)], w_m = 10000^(-m / (dim/4)).
    The column (x) half comes first: that is what np.meshgrid(grid_w, grid_h) produced in the
    original code, and the published checkpoints depend on it. Computed in f64, rounded to f32.
    """
    if dim % 4 != 0:
        raise ValueError(f"sin-cos table needs dim divisible by 4, got {dim}")
    quarter = dim // 4
    omega = 1.0 / (10000.0 ** (np.arange(quarter, dtype=np.float64) / quarter))
    idx = np.arange(grid * grid)
    rows = (idx // grid).astype(np.float64)
    cols = (idx % grid).astype(np.float64)
    col_arg = np.outer(cols, omega)
    row_arg = np.outer(rows, omega)
    body = np.concatenate([np.sin(col_arg), np.cos(col_arg), np.sin(row_arg), np.cos(row_arg)], axis=1)
    table = np.concatenate([np.zeros((1, dim)), body], axis=0)
    return table.astype(np.float32)


def check_sincos_against_transformers(dim: int, grid: int) -> None:
    """Cross-checks our table with the builder inside transformers 5.x (when it has one)."""
    try:
        from transformers.models.vit_mae.modeling_vit_mae import build_2d_sinusoidal_position_embedding
    except ImportError:
        return
    ref = build_2d_sinusoidal_position_embedding(height=grid, width=grid, embed_dim=dim, cls_token=True)
    half = ref.shape[-1] // 2
    ref = torch.cat([ref[..., half:], ref[..., :half]], dim=-1).reshape(1 + grid * grid, dim)
    ours = torch.from_numpy(sincos_pos_table(dim, grid))
    diff = (ref.float() - ours).abs().max().item()
    if diff > 1e-6:
        raise AssertionError(f"sin-cos table differs from transformers' builder by {diff} (dim {dim})")


def hub_state_dict(model: torch.nn.Module) -> dict[str, torch.Tensor]:
    """The model's tensors under hub names, detached, contiguous f32 copies."""
    out: dict[str, torch.Tensor] = {}
    for name, tensor in model.state_dict().items():
        hub = to_hub_name(name)
        if hub in out:
            raise AssertionError(f"two parameters map to hub name {hub}")
        out[hub] = tensor.detach().to(torch.float32).contiguous().clone()
    return out


def save_hub_checkpoint(model, out_dir: str) -> dict[str, torch.Tensor]:
    """Writes config.json + model.safetensors (hub names) and returns what was written."""
    os.makedirs(out_dir, exist_ok=True)
    tensors = hub_state_dict(model)
    save_file(tensors, os.path.join(out_dir, "model.safetensors"), metadata={"format": "pt"})
    cfg = model.config.to_dict()
    cfg["architectures"] = ["ViTMAEForPreTraining"]
    required = [
        "hidden_size", "num_hidden_layers", "num_attention_heads", "intermediate_size",
        "decoder_hidden_size", "decoder_num_hidden_layers", "decoder_num_attention_heads",
        "decoder_intermediate_size", "patch_size", "image_size", "num_channels", "layer_norm_eps",
        "hidden_act", "qkv_bias", "norm_pix_loss", "mask_ratio",
    ]
    missing = [k for k in required if k not in cfg]
    if missing:
        raise AssertionError(f"config dict lacks HF fields {missing}")
    with open(os.path.join(out_dir, "config.json"), "w") as f:
        json.dump(cfg, f, indent=2, sort_keys=True)
        f.write("\n")
    return tensors


def reload_and_verify(out_dir: str, written: dict[str, torch.Tensor]):
    """Reloads through from_pretrained and proves every hub name was understood and equal."""
    from transformers import ViTMAEForPreTraining

    model, info = ViTMAEForPreTraining.from_pretrained(out_dir, output_loading_info=True)
    for key in ("missing_keys", "unexpected_keys", "mismatched_keys", "error_msgs"):
        vals = info.get(key) or []
        if len(vals) != 0:
            raise AssertionError(f"from_pretrained reported {key}: {vals}")
    reloaded = hub_state_dict(model)
    if set(reloaded) != set(written):
        raise AssertionError(
            f"reloaded names differ: only written {sorted(set(written) - set(reloaded))[:5]}, "
            f"only reloaded {sorted(set(reloaded) - set(written))[:5]}"
        )
    for name, tensor in written.items():
        if not torch.equal(reloaded[name], tensor):
            raise AssertionError(f"parameter {name} changed on reload")
    return model.eval()
