//! The trainable tensors: MAE's initialisation (seeded — candle's own `Init` draws from an
//! unseeded thread RNG), loading a starting checkpoint, the VarMap the model is built from, and
//! which tensors the optimiser may touch.
//!
//! The two position tables are fixed 2-D sin-cos in MAE. They live in the VarMap with their real
//! values (so the saved checkpoint holds them, as hub checkpoints do) but are never optimised.

use std::collections::HashMap;
use std::path::Path;

use candle_core::{DType, Device, Tensor, Var};
use candle_nn::VarMap;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use super::error::{Result, TrainError};
use mapmae::model::weights::{sincos_table, tensor_shapes};
use mapmae::model::MaeConfig;

/// Hub names of the fixed sin-cos tables.
pub const FIXED_TABLES: [&str; 2] = [
    "vit.embeddings.position_embeddings",
    "decoder.decoder_pos_embed",
];

/// MAE's initialisation for `cfg`, seeded: Xavier-uniform linear and patch-embedding weights
/// (query/key/value bounded as the single fused `qkv` of the original code), normal(0, 0.02)
/// cls and mask tokens, zero biases, unit LayerNorm gains, sin-cos position tables.
pub fn init_tensors(cfg: &MaeConfig, seed: u64) -> Result<HashMap<String, Tensor>> {
    cfg.validate().map_err(TrainError::Invalid)?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let normal = Normal::new(0.0f32, 0.02).map_err(|e| TrainError::Invalid(e.to_string()))?;
    let mut out = HashMap::new();
    for (name, shape) in tensor_shapes(cfg) {
        let n: usize = shape.iter().product();
        let data: Vec<f32> = if name == FIXED_TABLES[0] {
            sincos_table(cfg.hidden_size, cfg.grid())
        } else if name == FIXED_TABLES[1] {
            sincos_table(cfg.decoder_hidden_size, cfg.grid())
        } else if name.ends_with("cls_token") || name.ends_with("mask_token") {
            (0..n).map(|_| normal.sample(&mut rng)).collect()
        } else if name.ends_with("bias") {
            vec![0.0; n]
        } else if shape.len() == 1 {
            vec![1.0; n] // LayerNorm gains
        } else {
            let fan_out = shape[0];
            let fan_in: usize = shape[1..].iter().product();
            let qkv = [".query.", ".key.", ".value."]
                .iter()
                .any(|k| name.contains(k));
            let fan_out = if qkv { 3 * fan_out } else { fan_out };
            let bound = (6.0 / (fan_in + fan_out) as f64).sqrt() as f32;
            (0..n).map(|_| rng.random_range(-bound..bound)).collect()
        };
        out.insert(name, Tensor::from_vec(data, shape, &Device::Cpu)?);
    }
    Ok(out)
}

/// Every tensor `cfg` needs, read from `dir/model.safetensors` (a hub or own checkpoint) and
/// checked for presence and shape; extra tensors in the file are ignored.
pub fn load_tensors(
    dir: &Path,
    cfg: &MaeConfig,
    device: &Device,
) -> Result<HashMap<String, Tensor>> {
    let path = dir.join("model.safetensors");
    if !path.is_file() {
        return Err(TrainError::io(
            &path,
            std::io::Error::new(std::io::ErrorKind::NotFound, "no such file"),
        ));
    }
    let mut all = candle_core::safetensors::load(&path, device)?;
    let mut out = HashMap::new();
    for (name, shape) in tensor_shapes(cfg) {
        let t = all.remove(&name).ok_or_else(|| TrainError::MissingTensor {
            path: path.clone(),
            name: name.clone(),
        })?;
        if t.dims() != shape.as_slice() {
            return Err(TrainError::ShapeMismatch {
                path: path.clone(),
                name,
                expected: shape,
                actual: t.dims().to_vec(),
            });
        }
        out.insert(name, t.to_dtype(DType::F32)?);
    }
    Ok(out)
}

/// A VarMap holding a copy of every tensor, so `Mae::new` over it finds all of them (and
/// creates none with candle's unseeded initialisers).
pub fn varmap_from(
    cfg: &MaeConfig,
    tensors: &HashMap<String, Tensor>,
    device: &Device,
) -> Result<VarMap> {
    let map = VarMap::new();
    {
        let mut data = map
            .data()
            .lock()
            .map_err(|_| TrainError::Invalid("VarMap lock poisoned".into()))?;
        for (name, shape) in tensor_shapes(cfg) {
            let t = tensors
                .get(&name)
                .ok_or_else(|| TrainError::MissingTensor {
                    path: "<tensors>".into(),
                    name: name.clone(),
                })?;
            if t.dims() != shape.as_slice() {
                return Err(TrainError::ShapeMismatch {
                    path: "<tensors>".into(),
                    name,
                    expected: shape,
                    actual: t.dims().to_vec(),
                });
            }
            data.insert(name, Var::from_tensor(&t.to_device(device)?.copy()?)?);
        }
    }
    Ok(map)
}

/// Whether AdamW's weight decay applies: matrices only, not biases, norms or tokens (MAE's
/// `no_weight_decay` groups).
pub fn decays(name: &str, dims: usize) -> bool {
    dims >= 2 && !name.ends_with("cls_token") && !name.ends_with("mask_token")
}

/// The optimised variables in name order, the fixed position tables left out.
pub fn optimised(map: &VarMap) -> Result<Vec<(String, Var, bool)>> {
    let data = map
        .data()
        .lock()
        .map_err(|_| TrainError::Invalid("VarMap lock poisoned".into()))?;
    let mut v: Vec<(String, Var, bool)> = data
        .iter()
        .filter(|(name, _)| !FIXED_TABLES.contains(&name.as_str()))
        .map(|(name, var)| (name.clone(), var.clone(), decays(name, var.dims().len())))
        .collect();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    Ok(v)
}

/// A snapshot of every tensor under its hub name (copies, detached from the graph).
pub fn export(map: &VarMap) -> Result<HashMap<String, Tensor>> {
    let data = map
        .data()
        .lock()
        .map_err(|_| TrainError::Invalid("VarMap lock poisoned".into()))?;
    data.iter()
        .map(|(name, var)| Ok((name.clone(), var.as_tensor().detach().copy()?)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn init_is_seeded_complete_and_keeps_the_tables_fixed() {
        let cfg = MaeConfig::tiny_test();
        let a = init_tensors(&cfg, 1).unwrap();
        let b = init_tensors(&cfg, 1).unwrap();
        let c = init_tensors(&cfg, 2).unwrap();
        assert_eq!(a.len(), tensor_shapes(&cfg).len());
        let q = "vit.encoder.layer.0.attention.attention.query.weight";
        let v = |m: &HashMap<String, Tensor>, n: &str| {
            m[n].flatten_all().unwrap().to_vec1::<f32>().unwrap()
        };
        assert_eq!(v(&a, q), v(&b, q));
        assert_ne!(v(&a, q), v(&c, q));
        // Fused-qkv Xavier bound: sqrt(6 / (64 + 192)).
        let bound = (6.0f32 / 256.0).sqrt();
        assert!(v(&a, q).iter().all(|x| x.abs() <= bound));
        assert!(v(&a, q).iter().any(|x| x.abs() > 0.8 * bound));
        assert_eq!(v(&a, FIXED_TABLES[0]), sincos_table(64, 4));
        assert_eq!(v(&a, FIXED_TABLES[1]), sincos_table(32, 4));
        assert!(v(&a, "vit.layernorm.weight").iter().all(|&x| x == 1.0));
        assert!(v(&a, "decoder.decoder_pred.bias").iter().all(|&x| x == 0.0));
        let map = varmap_from(&cfg, &a, &Device::Cpu).unwrap();
        assert_eq!(map.all_vars().len(), a.len());
        let opt = optimised(&map).unwrap();
        assert_eq!(opt.len(), a.len() - 2);
        assert!(opt
            .iter()
            .all(|(n, _, _)| !FIXED_TABLES.contains(&n.as_str())));
        let decayed: Vec<&str> = opt.iter().filter(|p| p.2).map(|p| p.0.as_str()).collect();
        assert!(decayed.contains(&q));
        assert!(!decayed.contains(&"decoder.mask_token"));
        assert!(!decayed.contains(&"vit.layernorm.weight"));
    }
}
