//! One sample's loss targets in the decoder's patch layout, so the step reads them as plain
//! slices: class slots and the nearest-known prior for class-logit models, target pixels and
//! weights for RGB models. Each shard makes its own samples' targets at the start of its pass,
//! in parallel with the other shards, rather than the batch thread making them all: the
//! prior's distance transform is most of a batch's preparation, and on two cores a third
//! thread competing with the shards made the step wait for whichever shard it slowed. The
//! definitions are the reference objective's (`super::super::loss`), which the parity tests
//! hold this one to.

use mapmae::grid::PatchGrid;
use mapmae::model::MaeConfig;
use mapmae::nearest;

use super::super::error::{Result, TrainError};
pub use super::super::loss::Objective;
use crate::scoring::patch_region;

/// Buffers of one sample's targets, reused from step to step; only hidden patches are
/// written (the loss reads no others), in (patch, pixel, channel) order.
#[derive(Debug, Clone, Default)]
pub struct Targets {
    /// Class models: the slot of each pixel (0 occupied, 1 free, 2 outside).
    pub slots: Vec<u8>,
    /// Class models with a prior: the slot of each pixel's nearest known pixel's class (255:
    /// none known), and the prior's distance band there.
    pub near_slot: Vec<u8>,
    pub band: Vec<u8>,
    /// RGB models: target values and their weights.
    pub values: Vec<f32>,
    pub weights: Vec<f32>,
}

/// The class slot of a normalised class-colour pixel: the channel above the ImageNet mean
/// (only the class's own colour channel is), free when none is.
fn slot(px: &[f32], hw: usize, j: usize) -> usize {
    (0..3).find(|&s| px[s * hw + j] > 0.0).unwrap_or(1)
}

/// Per patch, whether it is hidden.
pub fn hidden(cfg: &MaeConfig, visible: &[usize]) -> Vec<bool> {
    let mut h = vec![true; cfg.num_patches()];
    for &j in visible {
        if let Some(v) = h.get_mut(j) {
            *v = false;
        }
    }
    h
}

/// Image pixel of pixel `k` of patch `j`.
fn pixel_of(cfg: &MaeConfig, j: usize, k: usize) -> usize {
    let (p, g, s) = (cfg.patch_size, cfg.grid(), cfg.image_size);
    (j / g * p + k / p) * s + j % g * p + k % p
}

impl Objective {
    /// Whether the objective fits the model.
    pub fn check(&self, cfg: &MaeConfig) -> Result<()> {
        if cfg.output.is_class_logits() {
            if cfg.num_channels != 3 {
                return Err(TrainError::Invalid(format!(
                    "class logits need 3 channel slots, the model has {}",
                    cfg.num_channels
                )));
            }
            if self
                .class_weights
                .iter()
                .any(|v| !(v.is_finite() && *v > 0.0))
            {
                return Err(TrainError::Invalid(format!(
                    "class weights must be positive numbers, not {:?}",
                    self.class_weights
                )));
            }
        } else if !(self.occupied_weight.is_finite() && self.occupied_weight > 0.0) {
            return Err(TrainError::Invalid(format!(
                "occupied weight must be a positive number, not {}",
                self.occupied_weight
            )));
        }
        Ok(())
    }

    /// One pixel's loss weight, summed over its channels where the loss is per channel.
    fn pixel_weight(&self, cfg: &MaeConfig, px: &[f32], j: usize) -> f64 {
        let hw = cfg.image_size * cfg.image_size;
        if cfg.output.is_class_logits() {
            self.class_weights[slot(px, hw, j)] as f64
        } else {
            // A pixel is occupied when its red channel is above the ImageNet mean; its weight
            // applies to each of its channels.
            let w = if px[j] > 0.0 {
                self.occupied_weight
            } else {
                1.0
            };
            (w * cfg.num_channels as f32) as f64
        }
    }

    /// The total loss weight of one sample's hidden pixels (its share of the loss's
    /// denominator), from its normalised pixels (C, H, W).
    pub fn weight(&self, cfg: &MaeConfig, px: &[f32], hidden: &[bool]) -> f64 {
        let pp = cfg.patch_size * cfg.patch_size;
        let mut total = 0f64;
        for j in (0..hidden.len()).filter(|&j| hidden[j]) {
            for k in 0..pp {
                total += self.pixel_weight(cfg, px, pixel_of(cfg, j, k));
            }
        }
        total
    }

    /// One sample's targets into `out`, for its hidden patches.
    pub fn targets(
        &self,
        cfg: &MaeConfig,
        px: &[f32],
        visible: &[usize],
        out: &mut Targets,
    ) -> Result<()> {
        let (s, p, l, pd) = (
            cfg.image_size,
            cfg.patch_size,
            cfg.num_patches(),
            cfg.patch_dim(),
        );
        let (hw, pp) = (s * s, p * p);
        let hid = hidden(cfg, visible);
        if cfg.output.is_class_logits() {
            out.slots.resize(l * pp, 0);
            let plane: Vec<u8> = (0..hw).map(|j| slot(px, hw, j) as u8).collect();
            let near = if cfg.has_prior() {
                let grid = PatchGrid {
                    cols: cfg.grid(),
                    rows: cfg.grid(),
                    patch: p,
                };
                let known = patch_region(&grid, visible.iter().copied())
                    .map_err(|e| TrainError::Invalid(e.to_string()))?;
                out.near_slot.resize(l * pp, u8::MAX);
                out.band.resize(l * pp, 0);
                Some(nearest::nearest_known(&known, s))
            } else {
                None
            };
            for j in (0..l).filter(|&j| hid[j]) {
                let (pr, pc) = (j / cfg.grid(), j % cfg.grid());
                for r in 0..p {
                    let src = (pr * p + r) * s + pc * p;
                    let dst = j * pp + r * p;
                    out.slots[dst..dst + p].copy_from_slice(&plane[src..src + p]);
                    if let Some(near) = &near {
                        for x in 0..p {
                            let (at, i) = (dst + x, src + x);
                            (out.near_slot[at], out.band[at]) = match near[i] {
                                Some(k) => {
                                    let d = nearest::distance(i, k, s);
                                    (plane[k], cfg.prior_band(d) as u8)
                                }
                                None => (u8::MAX, 0),
                            };
                        }
                    }
                }
            }
            return Ok(());
        }
        let c = cfg.num_channels;
        out.values.resize(l * pd, 0.0);
        out.weights.resize(l * pd, 0.0);
        for j in (0..l).filter(|&j| hid[j]) {
            let (v, w) = (
                &mut out.values[j * pd..(j + 1) * pd],
                &mut out.weights[j * pd..(j + 1) * pd],
            );
            for k in 0..pp {
                let pix = pixel_of(cfg, j, k);
                let wt = if px[pix] > 0.0 {
                    self.occupied_weight
                } else {
                    1.0
                };
                for ch in 0..c {
                    v[k * c + ch] = px[ch * hw + pix];
                    w[k * c + ch] = wt;
                }
            }
            if cfg.norm_pix_loss {
                let mean = v.iter().map(|&x| x as f64).sum::<f64>() / pd as f64;
                let var =
                    v.iter().map(|&x| (x as f64 - mean).powi(2)).sum::<f64>() / (pd as f64 - 1.0);
                let sd = (var + 1e-6).sqrt();
                for x in v.iter_mut() {
                    *x = ((*x as f64 - mean) / sd) as f32;
                }
            }
        }
        Ok(())
    }
}
