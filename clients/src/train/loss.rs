//! The training objective, computed from a model's outputs: only the trainer (and its tests)
//! needs it, so the served model carries no loss.

use candle_core::{DType, Tensor, D};
use mapmae::model::imaging::patchify;
use mapmae::model::MaeConfig;

use super::error::{Result, TrainError};

/// The MAE objective: mean squared error per masked patch, averaged over masked patches,
/// in normalised pixel space (per-patch standardised targets when `norm_pix_loss`).
/// `logits` are the model's (B, L, p*p*C) predictions of `pixel_values` (B, C, H, W) given the
/// `visible` patch sets.
pub fn loss(
    cfg: &MaeConfig,
    pixel_values: &Tensor,
    logits: &Tensor,
    visible: &[Vec<usize>],
) -> Result<Tensor> {
    loss_weighted(cfg, pixel_values, logits, visible, None)
}

/// [`loss`] with a weight per target pixel, (B, C, H, W) like `pixel_values`: the weighted
/// mean of the squared error over the masked patches' pixels. With all weights 1 it is the
/// plain MAE loss. Why: on maps the thin walls are a few percent of the pixels, so the
/// unweighted mean lets a model blur them away at almost no cost.
pub fn loss_weighted(
    cfg: &MaeConfig,
    pixel_values: &Tensor,
    logits: &Tensor,
    visible: &[Vec<usize>],
    pixel_weights: Option<&Tensor>,
) -> Result<Tensor> {
    let target = patchify(pixel_values, cfg.patch_size)?;
    let target = if cfg.norm_pix_loss {
        let mean = target.mean_keepdim(D::Minus1)?;
        let var = target.broadcast_sub(&mean)?.sqr()?.sum_keepdim(D::Minus1)?
            / (cfg.patch_dim() as f64 - 1.0);
        target
            .broadcast_sub(&mean)?
            .broadcast_div(&(var? + 1e-6)?.sqrt()?)?
    } else {
        target
    };
    let l = cfg.num_patches();
    let mut mask = vec![1f32; visible.len() * l];
    for (b, set) in visible.iter().enumerate() {
        for &j in set {
            if j < l {
                mask[b * l + j] = 0.0;
            }
        }
    }
    let masked: f32 = mask.iter().sum();
    if masked == 0.0 {
        return Err(TrainError::Invalid(
            "the loss needs at least one masked patch".into(),
        ));
    }
    let mask = Tensor::from_vec(mask, (visible.len(), l), pixel_values.device())?;
    let sq = (logits - target)?.sqr()?;
    match pixel_weights {
        None => {
            let per_patch = sq.mean(D::Minus1)?;
            Ok(((per_patch * mask)?.sum_all()? / masked as f64)?)
        }
        Some(w) => {
            if w.dims() != pixel_values.dims() {
                return Err(TrainError::Invalid(format!(
                    "pixel weights have shape {:?}, the pixels {:?}",
                    w.dims(),
                    pixel_values.dims()
                )));
            }
            let w = patchify(w, cfg.patch_size)?;
            let num = (sq * &w)?.sum(D::Minus1)?;
            let den = w.sum(D::Minus1)?;
            let den = (den * &mask)?.sum_all()?;
            Ok((num * mask)?.sum_all()?.broadcast_div(&den)?)
        }
    }
}

/// Per-pixel loss weights for normalised 3-class maps (B, 3, H, W): `weight` where the target
/// is occupied, 1 elsewhere. Occupied (255, 0, 0) is the only class colour with a red channel
/// above the ImageNet mean, so a positive normalised red value identifies it.
pub fn occupied_weights(x: &Tensor, weight: f32) -> Result<Tensor> {
    let occ = x.narrow(1, 0, 1)?.gt(0f64)?.to_dtype(DType::F32)?;
    let w = ((occ * (weight as f64 - 1.0))? + 1.0)?;
    Ok(w.broadcast_as(x.dims())?.contiguous()?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;
    use mapmae::model::Mae;
    use std::path::PathBuf;

    /// The tiny checkpoint and Hugging Face's outputs on it, shared with the model's parity
    /// tests in the root crate.
    fn fixture_dir() -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/mae_tiny")
    }

    #[test]
    fn loss_matches_hf() {
        let model = Mae::load_dir(&fixture_dir(), &Device::Cpu).unwrap();
        let fx =
            candle_core::safetensors::load(fixture_dir().join("fixture.safetensors"), &Device::Cpu)
                .unwrap();
        let noise = fx["noise"].to_vec2::<f32>().unwrap();
        let out = model
            .forward_noise(&fx["pixel_values"], &noise, 0.75)
            .unwrap();
        let visible: Vec<Vec<usize>> = out
            .mask
            .iter()
            .map(|m| (0..m.len()).filter(|&j| m[j] == 0.0).collect())
            .collect();
        let loss: f32 = loss(model.config(), &fx["pixel_values"], &out.logits, &visible)
            .unwrap()
            .to_scalar()
            .unwrap();
        let hf: f32 = fx["loss"].to_vec1::<f32>().unwrap()[0];
        assert!(
            (loss - hf).abs() < 1e-5 * hf.abs().max(1.0),
            "loss {loss} vs HF {hf}"
        );
    }

    #[test]
    fn a_loss_without_masked_patches_or_with_misshaped_weights_is_an_error() {
        let cfg = MaeConfig::tiny_test();
        let dev = Device::Cpu;
        let s = cfg.image_size;
        let x = Tensor::zeros((1, 3, s, s), DType::F32, &dev).unwrap();
        let logits =
            Tensor::zeros((1, cfg.num_patches(), cfg.patch_dim()), DType::F32, &dev).unwrap();
        let all: Vec<usize> = (0..cfg.num_patches()).collect();
        assert!(matches!(
            loss(&cfg, &x, &logits, &[all]),
            Err(TrainError::Invalid(_))
        ));
        let w = Tensor::ones((1, 1, s, s), DType::F32, &dev).unwrap();
        assert!(matches!(
            loss_weighted(&cfg, &x, &logits, &[vec![0]], Some(&w)),
            Err(TrainError::Invalid(_))
        ));
    }
}
