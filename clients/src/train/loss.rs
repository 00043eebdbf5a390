//! The training objective, computed from a model's outputs: only the trainer (and its tests)
//! needs it, so the served model carries no loss.

use candle_core::{DType, Tensor, D};
use mapmae::grid::PatchGrid;
use mapmae::model::imaging::patchify;
use mapmae::model::MaeConfig;
use mapmae::nearest;

use super::error::{Result, TrainError};
use crate::scoring::patch_region;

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
    let mask = masked_patches(cfg, visible, pixel_values.device())?;
    let masked = mask.sum_all()?.to_scalar::<f32>()?;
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

/// Class-weighted cross-entropy over the masked patches, for models whose outputs are class
/// logits ([`mapmae::model::config::OutputKind::ClassLogits`]): each output pixel's three
/// channel slots are logits of (occupied, free, outside), the classes whose colours are pure
/// red, green and blue, so the target class of a pixel is the slot where its normalised colour
/// is positive. `class_weights` are in that slot order; the loss is the weighted mean of the
/// pixels' negative log-likelihoods, so with unit weights it is the plain mean. Why weights:
/// walls are a few percent of the pixels, and the plain mean lets them be painted away.
pub fn class_loss(
    cfg: &MaeConfig,
    pixel_values: &Tensor,
    logits: &Tensor,
    visible: &[Vec<usize>],
    class_weights: [f32; 3],
) -> Result<Tensor> {
    if cfg.num_channels != 3 {
        return Err(TrainError::Invalid(format!(
            "class logits need 3 channel slots, the model has {}",
            cfg.num_channels
        )));
    }
    if class_weights.iter().any(|w| !(w.is_finite() && *w > 0.0)) {
        return Err(TrainError::Invalid(format!(
            "class weights must be positive numbers, not {class_weights:?}"
        )));
    }
    let (b, l) = (visible.len(), cfg.num_patches());
    let pp = cfg.patch_size * cfg.patch_size;
    let mask = masked_patches(cfg, visible, pixel_values.device())?;
    let onehot = patchify(
        &pixel_values.gt(0f64)?.to_dtype(DType::F32)?,
        cfg.patch_size,
    )?
    .reshape((b, l, pp, 3))?;
    let logp = candle_nn::ops::log_softmax(&logits.reshape((b, l, pp, 3))?, D::Minus1)?;
    let nll = (onehot.clone() * logp)?.sum(D::Minus1)?.neg()?;
    let w = Tensor::from_vec(class_weights.to_vec(), (1, 1, 1, 3), pixel_values.device())?;
    let pixel_w = onehot.broadcast_mul(&w)?.sum(D::Minus1)?;
    let pixel_w = pixel_w.broadcast_mul(&mask.unsqueeze(2)?)?;
    let den = pixel_w.sum_all()?;
    Ok((nll * pixel_w)?.sum_all()?.broadcast_div(&den)?)
}

/// The nearest-known prior of a batch ([`MaeConfig::prior_table`]) in the logits' patch layout
/// (B, L, p*p*3), or None when the model has none: [`prior_bands`] times the config's weights.
pub fn nearest_prior(
    cfg: &MaeConfig,
    pixel_values: &Tensor,
    visible: &[Vec<usize>],
) -> Result<Option<Tensor>> {
    let Some(bands) = prior_bands(cfg, pixel_values, visible)? else {
        return Ok(None);
    };
    let w = cfg.prior_table().1;
    let w = Tensor::from_vec(w.clone(), (w.len(), 1), pixel_values.device())?;
    Ok(Some(weigh_bands(&bands, &w)?))
}

/// `bands` (B, L, pd, K) times per-band weights (K, 1): the prior they make.
pub fn weigh_bands(bands: &Tensor, weights: &Tensor) -> Result<Tensor> {
    let (b, l, pd, k) = bands.dims4()?;
    Ok(bands
        .reshape((b * l * pd, k))?
        .matmul(weights)?
        .reshape((b, l, pd))?)
}

/// Per distance band of the prior, its pattern (B, L, p*p*3, K): 1 in the slot of the nearest
/// known pixel's class, for the pixels whose nearest known pixel lies in that band; None
/// without a prior. The known pixels are those of the visible patches and a pixel's class is
/// the slot where its normalised colour is positive, so the trainer adds exactly what the
/// predictor adds at inference.
pub fn prior_bands(
    cfg: &MaeConfig,
    pixel_values: &Tensor,
    visible: &[Vec<usize>],
) -> Result<Option<Tensor>> {
    if !cfg.has_prior() {
        return Ok(None);
    }
    let (b, _, h, w) = pixel_values.dims4()?;
    if b != visible.len() || h != w || h != cfg.image_size {
        return Err(TrainError::Invalid(format!(
            "prior of {} visible sets over pixels {:?}",
            visible.len(),
            pixel_values.dims()
        )));
    }
    let (p, hw, k) = (cfg.patch_size, h * w, cfg.prior_table().1.len());
    let grid = PatchGrid {
        cols: cfg.grid(),
        rows: cfg.grid(),
        patch: p,
    };
    let values = pixel_values.flatten_all()?.to_vec1::<f32>()?;
    let mut per_band = vec![Vec::with_capacity(b * 3 * hw); k];
    for (px, set) in values.chunks(3 * hw).zip(visible) {
        let known = patch_region(&grid, set.iter().copied())
            .map_err(|e| TrainError::Invalid(e.to_string()))?;
        let table = nearest::nearest_known(&known, h);
        for (band, out) in per_band.iter_mut().enumerate() {
            let mut plane = vec![0f32; 3 * hw];
            let one_band = |d: f32| (cfg.prior_band(d) == band) as u8 as f32;
            nearest::write_prior(&mut plane, &table, h, one_band, |j| {
                (0..3).find(|&s| px[s * hw + j] > 0.0).unwrap_or(1)
            });
            out.extend(plane);
        }
    }
    let dev = pixel_values.device();
    let planes = per_band
        .into_iter()
        .map(|v| patchify(&Tensor::from_vec(v, (b, 3, h, w), dev)?, p).map_err(TrainError::from))
        .collect::<Result<Vec<_>>>()?;
    Ok(Some(Tensor::stack(&planes, 3)?))
}

/// What the run's objective weighs, from its training config.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Objective {
    /// Cross-entropy weights of (occupied, free, outside), for class-logit models.
    pub class_weights: [f32; 3],
    /// MSE weight of pixels whose target is occupied, for RGB models.
    pub occupied_weight: f32,
}

/// The run's objective on a model's `logits`: class-weighted cross-entropy (over the logits
/// plus the nearest-known prior) for class-logit models, else the MAE loss, wall-weighted when
/// `occupied_weight` is not 1. The reference the fused step's loss is held to.
pub fn objective(
    cfg: &MaeConfig,
    obj: &Objective,
    x: &Tensor,
    logits: &Tensor,
    visible: &[Vec<usize>],
) -> Result<Tensor> {
    objective_with_prior(cfg, obj, x, logits, visible, None)
}

/// [`objective`] with the prior's band weights given as a tensor (K, 1) instead of read from
/// the config, so autograd differentiates them too (the reference for a trained prior).
pub fn objective_with_prior(
    cfg: &MaeConfig,
    obj: &Objective,
    x: &Tensor,
    logits: &Tensor,
    visible: &[Vec<usize>],
    prior_weights: Option<&Tensor>,
) -> Result<Tensor> {
    if cfg.output.is_class_logits() {
        let prior = match prior_weights {
            Some(w) => match prior_bands(cfg, x, visible)? {
                Some(bands) => Some(weigh_bands(&bands, w)?),
                None => None,
            },
            None => nearest_prior(cfg, x, visible)?,
        };
        let logits = match prior {
            Some(prior) => (logits + prior)?,
            None => logits.clone(),
        };
        return class_loss(cfg, x, &logits, visible, obj.class_weights);
    }
    if obj.occupied_weight == 1.0 {
        return loss(cfg, x, logits, visible);
    }
    let w = occupied_weights(x, obj.occupied_weight)?;
    loss_weighted(cfg, x, logits, visible, Some(&w))
}

/// 1 for each masked patch, 0 for each visible one, (B, L); an error when nothing is masked.
fn masked_patches(
    cfg: &MaeConfig,
    visible: &[Vec<usize>],
    device: &candle_core::Device,
) -> Result<Tensor> {
    let l = cfg.num_patches();
    let mut mask = vec![1f32; visible.len() * l];
    for (b, set) in visible.iter().enumerate() {
        for &j in set {
            if j < l {
                mask[b * l + j] = 0.0;
            }
        }
    }
    if mask.iter().all(|&m| m == 0.0) {
        return Err(TrainError::Invalid(
            "the loss needs at least one masked patch".into(),
        ));
    }
    Ok(Tensor::from_vec(mask, (visible.len(), l), device)?)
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

    /// A (B, 3, H, W) normalised 3-class map from class indices in slot order
    /// (0 occupied, 1 free, 2 outside).
    fn normalised(cfg: &MaeConfig, slots: &[usize]) -> Tensor {
        let s = cfg.image_size;
        let hw = s * s;
        let mut v = vec![0f32; 3 * hw];
        for (i, &k) in slots.iter().enumerate() {
            for ch in 0..3 {
                let unit = if ch == k { 1.0 } else { 0.0 };
                v[ch * hw + i] = (unit - mapmae::model::imaging::IMAGENET_MEAN[ch])
                    / mapmae::model::imaging::IMAGENET_STD[ch];
            }
        }
        Tensor::from_vec(v, (1, 3, s, s), &Device::Cpu).unwrap()
    }

    #[test]
    fn class_loss_is_the_weighted_nll_of_the_masked_pixels() {
        let cfg = MaeConfig::tiny_test();
        let (s, p) = (cfg.image_size, cfg.patch_size);
        // Left half free, right half occupied (patch columns 0-1 free, 2-3 occupied).
        let slots: Vec<usize> = (0..s * s)
            .map(|i| if i % s < s / 2 { 1 } else { 0 })
            .collect();
        let x = normalised(&cfg, &slots);
        // Logits: slot 1 favoured everywhere by log(3), so p(free) = 3/5, p(occupied) = 1/5.
        let (l, pd) = (cfg.num_patches(), cfg.patch_dim());
        let mut z = vec![0f32; l * pd];
        for k in 0..l * p * p {
            z[k * 3 + 1] = 3f32.ln();
        }
        let logits = Tensor::from_vec(z, (1, l, pd), &Device::Cpu).unwrap();
        // Patch 0 (free) and patch 2 (occupied) visible; the rest masked: 14 patches, 7 of each.
        let visible = vec![vec![0, 2]];
        let value = |w: [f32; 3]| -> f32 {
            class_loss(&cfg, &x, &logits, &visible, w)
                .unwrap()
                .to_scalar()
                .unwrap()
        };
        let (nll_free, nll_occ) = (-(0.6f32).ln(), -(0.2f32).ln());
        let plain = value([1.0, 1.0, 1.0]);
        assert!((plain - (nll_free + nll_occ) / 2.0).abs() < 1e-5, "{plain}");
        let weighted = value([3.0, 1.0, 1.0]);
        let want = (nll_free + 3.0 * nll_occ) / 4.0;
        assert!((weighted - want).abs() < 1e-5, "{weighted} vs {want}");
        // Only masked patches count: showing all occupied patches leaves the free NLL alone.
        let occupied_patches: Vec<usize> = (0..l).filter(|j| j % 4 >= 2).collect();
        let only_free: f32 = class_loss(&cfg, &x, &logits, &[occupied_patches], [3.0, 1.0, 1.0])
            .unwrap()
            .to_scalar()
            .unwrap();
        assert!((only_free - nll_free).abs() < 1e-5, "{only_free}");
        assert!(class_loss(&cfg, &x, &logits, &visible, [0.0, 1.0, 1.0]).is_err());
    }

    #[test]
    fn the_nearest_prior_favours_the_visible_class_next_door() {
        let mut cfg = MaeConfig::tiny_test();
        let (s, l, pd) = (cfg.image_size, cfg.num_patches(), cfg.patch_dim());
        // Left half free, right half occupied; patch 0 (free) and patch 3 (occupied) visible.
        let slots: Vec<usize> = (0..s * s)
            .map(|i| if i % s < s / 2 { 1 } else { 0 })
            .collect();
        let x = normalised(&cfg, &slots);
        let visible = vec![vec![0, 3]];
        assert!(nearest_prior(&cfg, &x, &visible).unwrap().is_none());
        cfg.output = mapmae::model::config::OutputKind::ClassLogits;
        cfg.nearest_prior = 2.0;
        let prior = nearest_prior(&cfg, &x, &visible).unwrap().unwrap();
        assert_eq!(prior.dims(), &[1, l, pd]);
        let v = prior.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        // Patch 4 (row 1, column 0) sits under the free patch: every pixel's prior is on free.
        // Patch 7 (row 1, column 3) under the occupied one: on occupied.
        for (patch, slot) in [(4usize, 1usize), (7, 0)] {
            for k in 0..pd / 3 {
                let px = &v[patch * pd + 3 * k..patch * pd + 3 * k + 3];
                let mut want = [0f32; 3];
                want[slot] = 2.0;
                assert_eq!(px, want, "patch {patch} pixel {k}");
            }
        }
        // Added to flat logits, a prior that matches these targets lowers the loss.
        let flat = Tensor::zeros((1, l, pd), DType::F32, &Device::Cpu).unwrap();
        let loss_of = |z: &Tensor| -> f32 {
            class_loss(&cfg, &x, z, &visible, [1.0; 3])
                .unwrap()
                .to_scalar()
                .unwrap()
        };
        assert!(loss_of(&(flat.clone() + prior).unwrap()) < loss_of(&flat) - 0.5);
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
