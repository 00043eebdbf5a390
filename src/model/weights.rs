//! Checkpoint files: the fixed sin-cos position tables, and random-initialised weights written
//! under the Hugging Face hub names (for benchmarks, tests, and as a training starting point).

use super::config::MaeConfig;
use super::error::{ModelError, Result};
use candle_core::{Device, Tensor};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use std::collections::HashMap;
use std::path::Path;

/// The MAE 2-D sin-cos table, (1 + grid^2) rows of `dim`, row 0 (cls) zero. Row 1 + r*grid + c
/// is `[sin(c w) | cos(c w) | sin(r w) | cos(r w)]`, column first (the original code's meshgrid
/// order), w_m = 10000^(-m / (dim/4)), computed in f64 and rounded to f32.
pub fn sincos_table(dim: usize, grid: usize) -> Vec<f32> {
    let d4 = dim / 4;
    let mut out = vec![0f32; (grid * grid + 1) * dim];
    for r in 0..grid {
        for c in 0..grid {
            let row = &mut out[(1 + r * grid + c) * dim..(2 + r * grid + c) * dim];
            for m in 0..d4 {
                let omega = 1.0 / 10000f64.powf(m as f64 / d4 as f64);
                let (a, b) = (c as f64 * omega, r as f64 * omega);
                row[m] = a.sin() as f32;
                row[d4 + m] = a.cos() as f32;
                row[2 * d4 + m] = b.sin() as f32;
                row[3 * d4 + m] = b.cos() as f32;
            }
        }
    }
    out
}

/// Every tensor of a ViT-MAE with its hub name and shape, in a stable order.
pub fn tensor_shapes(cfg: &MaeConfig) -> Vec<(String, Vec<usize>)> {
    let (d, dd, f, fd) = (
        cfg.hidden_size,
        cfg.decoder_hidden_size,
        cfg.intermediate_size,
        cfg.decoder_intermediate_size,
    );
    let (c, p, l1) = (cfg.num_channels, cfg.patch_size, cfg.num_patches() + 1);
    let mut v: Vec<(String, Vec<usize>)> = vec![
        ("vit.embeddings.cls_token".into(), vec![1, 1, d]),
        ("vit.embeddings.position_embeddings".into(), vec![1, l1, d]),
        (
            "vit.embeddings.patch_embeddings.projection.weight".into(),
            vec![d, c, p, p],
        ),
        (
            "vit.embeddings.patch_embeddings.projection.bias".into(),
            vec![d],
        ),
    ];
    let layer = |v: &mut Vec<(String, Vec<usize>)>, pre: String, w: usize, m: usize| {
        for n in ["query", "key", "value"] {
            v.push((format!("{pre}.attention.attention.{n}.weight"), vec![w, w]));
            v.push((format!("{pre}.attention.attention.{n}.bias"), vec![w]));
        }
        v.push((format!("{pre}.attention.output.dense.weight"), vec![w, w]));
        v.push((format!("{pre}.attention.output.dense.bias"), vec![w]));
        v.push((format!("{pre}.intermediate.dense.weight"), vec![m, w]));
        v.push((format!("{pre}.intermediate.dense.bias"), vec![m]));
        v.push((format!("{pre}.output.dense.weight"), vec![w, m]));
        v.push((format!("{pre}.output.dense.bias"), vec![w]));
        for n in ["layernorm_before", "layernorm_after"] {
            v.push((format!("{pre}.{n}.weight"), vec![w]));
            v.push((format!("{pre}.{n}.bias"), vec![w]));
        }
    };
    for i in 0..cfg.num_hidden_layers {
        layer(&mut v, format!("vit.encoder.layer.{i}"), d, f);
    }
    v.push(("vit.layernorm.weight".into(), vec![d]));
    v.push(("vit.layernorm.bias".into(), vec![d]));
    v.push(("decoder.decoder_embed.weight".into(), vec![dd, d]));
    v.push(("decoder.decoder_embed.bias".into(), vec![dd]));
    v.push(("decoder.mask_token".into(), vec![1, 1, dd]));
    v.push(("decoder.decoder_pos_embed".into(), vec![1, l1, dd]));
    for j in 0..cfg.decoder_num_hidden_layers {
        layer(&mut v, format!("decoder.decoder_layers.{j}"), dd, fd);
    }
    v.push(("decoder.decoder_norm.weight".into(), vec![dd]));
    v.push(("decoder.decoder_norm.bias".into(), vec![dd]));
    v.push((
        "decoder.decoder_pred.weight".into(),
        vec![cfg.patch_dim(), dd],
    ));
    v.push(("decoder.decoder_pred.bias".into(), vec![cfg.patch_dim()]));
    v
}

/// Random weights for `cfg` (normal(0, 0.02) matrices and tokens, small random biases and
/// LayerNorm affine terms so no path is an identity), the stored sin-cos tables, seeded.
pub fn random_tensors(cfg: &MaeConfig, seed: u64) -> Result<HashMap<String, Tensor>> {
    cfg.validate().map_err(ModelError::Invalid)?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let normal = Normal::new(0.0f32, 0.02).map_err(|e| ModelError::Invalid(e.to_string()))?;
    let mut out = HashMap::new();
    for (name, shape) in tensor_shapes(cfg) {
        let n: usize = shape.iter().product();
        let data: Vec<f32> = if name.ends_with("position_embeddings") {
            sincos_table(cfg.hidden_size, cfg.grid())
        } else if name.ends_with("decoder_pos_embed") {
            sincos_table(cfg.decoder_hidden_size, cfg.grid())
        } else if name.contains("layernorm") || name.contains("decoder_norm") {
            let base = if name.ends_with("weight") { 1.0 } else { 0.0 };
            (0..n)
                .map(|_| base + 5.0 * normal.sample(&mut rng))
                .collect()
        } else {
            (0..n).map(|_| normal.sample(&mut rng)).collect()
        };
        out.insert(name, Tensor::from_vec(data, shape, &Device::Cpu)?);
    }
    Ok(out)
}

/// Writes `config.json` + `model.safetensors` for a checkpoint directory the server can load.
pub fn save_checkpoint(
    dir: &Path,
    cfg: &MaeConfig,
    tensors: &HashMap<String, Tensor>,
) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|source| ModelError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut json = serde_json::to_value(cfg).map_err(|e| ModelError::Invalid(e.to_string()))?;
    if let Some(obj) = json.as_object_mut() {
        obj.insert("model_type".into(), "vit_mae".into());
        obj.insert(
            "architectures".into(),
            serde_json::json!(["ViTMAEForPreTraining"]),
        );
    }
    let cfg_path = dir.join("config.json");
    let text =
        serde_json::to_string_pretty(&json).map_err(|e| ModelError::Invalid(e.to_string()))?;
    std::fs::write(&cfg_path, text).map_err(|source| ModelError::Io {
        path: cfg_path,
        source,
    })?;
    candle_core::safetensors::save(tensors, dir.join("model.safetensors"))?;
    Ok(())
}

/// Random checkpoint in one call (the `mapmae-random-weights` tool and the benches use it).
pub fn write_random_checkpoint(dir: &Path, cfg: &MaeConfig, seed: u64) -> Result<()> {
    save_checkpoint(dir, cfg, &random_tensors(cfg, seed)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sincos_rows_follow_the_column_first_layout() {
        let t = sincos_table(8, 3);
        assert!(t[..8].iter().all(|&v| v == 0.0), "cls row must be zero");
        // patch (r=0, c=1): [sin(1*w) | cos(1*w) | sin(0) | cos(0)], w = [1, 10000^-0.5]
        let row = &t[2 * 8..3 * 8];
        assert!((row[0] - 1f32.sin()).abs() < 1e-7);
        assert!((row[1] - 0.01f32.sin()).abs() < 1e-7);
        assert!((row[2] - 1f32.cos()).abs() < 1e-7);
        assert_eq!(&row[4..6], &[0.0, 0.0]);
        assert_eq!(&row[6..8], &[1.0, 1.0]);
    }

    #[test]
    fn tensor_inventory_matches_the_hub_counts() {
        // The hub checkpoints of vit-mae-base and vit-mae-large hold 334 and 526 tensors.
        assert_eq!(tensor_shapes(&MaeConfig::vit_base()).len(), 334);
        assert_eq!(tensor_shapes(&MaeConfig::vit_large()).len(), 526);
        let total: usize = tensor_shapes(&MaeConfig::vit_large())
            .iter()
            .map(|(_, s)| s.iter().product::<usize>())
            .sum();
        assert_eq!(total, MaeConfig::vit_large().parameter_count());
    }
}
