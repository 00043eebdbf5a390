//! The loss targets of a batch in the decoder's patch layout, made once per batch by the data
//! pipeline so the step reads them as plain slices: class slots, the nearest-known prior and
//! per-pixel weights for class-logit models, target pixels and weights for RGB models. The
//! definitions are the reference objective's (`super::super::loss`), which the parity tests
//! hold this one to.

use mapmae::grid::PatchGrid;
use mapmae::model::MaeConfig;
use mapmae::nearest;

use super::super::error::{Result, TrainError};
pub use super::super::loss::Objective;
use crate::scoring::patch_region;

/// Per sample and patch, in (sample, patch, pixel, channel) order, as the head's output.
#[derive(Debug, Clone)]
pub enum Targets {
    Classes {
        /// The class slot of each pixel (0 occupied, 1 free, 2 outside).
        slots: Vec<u8>,
        /// Logits the nearest-known prior adds (None: the model has no prior).
        prior: Option<Vec<f32>>,
        weights: [f32; 3],
    },
    Pixels {
        values: Vec<f32>,
        weights: Vec<f32>,
    },
}

/// `data` (C, H, W) channel-major into patch order (L, p*p*C), as `imaging::patchify` lays
/// out the decoder's output.
fn patchified(data: &[f32], c: usize, s: usize, p: usize) -> Vec<f32> {
    let g = s / p;
    let mut out = vec![0f32; c * s * s];
    for pr in 0..g {
        for pc in 0..g {
            let base = (pr * g + pc) * p * p * c;
            for i in 0..p {
                for jj in 0..p {
                    let px = (pr * p + i) * s + pc * p + jj;
                    for ch in 0..c {
                        out[base + (i * p + jj) * c + ch] = data[ch * s * s + px];
                    }
                }
            }
        }
    }
    out
}

/// The class slot of a normalised class-colour pixel: the channel above the ImageNet mean
/// (only the class's own colour channel is), free when none is.
fn slot(px: &[f32], hw: usize, j: usize) -> usize {
    (0..3).find(|&s| px[s * hw + j] > 0.0).unwrap_or(1)
}

impl Targets {
    /// The targets of a batch of normalised pixels (B, C, H, W) with its visible sets, and the
    /// loss's denominator (total weight of the hidden patches' pixels).
    pub fn new(
        cfg: &MaeConfig,
        obj: &Objective,
        pixels: &[f32],
        visible: &[Vec<usize>],
    ) -> Result<(Self, f64)> {
        let (c, s, p, l) = (
            cfg.num_channels,
            cfg.image_size,
            cfg.patch_size,
            cfg.num_patches(),
        );
        let (hw, pd) = (s * s, cfg.patch_dim());
        if pixels.len() != visible.len() * c * hw {
            return Err(TrainError::Invalid(format!(
                "{} pixel values for {} samples of {c}x{s}x{s}",
                pixels.len(),
                visible.len()
            )));
        }
        let hidden: Vec<Vec<bool>> = visible
            .iter()
            .map(|v| {
                let mut h = vec![true; l];
                for &j in v {
                    if j < l {
                        h[j] = false;
                    }
                }
                h
            })
            .collect();
        let mut den = 0f64;
        let targets = if cfg.output.is_class_logits() {
            if c != 3 {
                return Err(TrainError::Invalid(format!(
                    "class logits need 3 channel slots, the model has {c}"
                )));
            }
            let w = obj.class_weights;
            if w.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
                return Err(TrainError::Invalid(format!(
                    "class weights must be positive numbers, not {w:?}"
                )));
            }
            let pp = p * p;
            let grid = PatchGrid {
                cols: cfg.grid(),
                rows: cfg.grid(),
                patch: p,
            };
            let b = visible.len();
            // Only hidden patches are read by the loss; the visible ones stay zero.
            let mut slots = vec![0u8; b * l * pp];
            let mut prior = (cfg.nearest_prior != 0.0).then(|| vec![0f32; b * l * pd]);
            let mut plane = vec![0u8; hw];
            for (i, ((px, set), hid)) in pixels.chunks(3 * hw).zip(visible).zip(&hidden).enumerate()
            {
                for (j, v) in plane.iter_mut().enumerate() {
                    *v = slot(px, hw, j) as u8;
                }
                let near = match prior {
                    Some(_) => {
                        let known = patch_region(&grid, set.iter().copied())
                            .map_err(|e| TrainError::Invalid(e.to_string()))?;
                        Some(nearest::nearest_known(&known, s))
                    }
                    None => None,
                };
                for j in (0..l).filter(|&j| hid[j]) {
                    let (pr, pc) = (j / cfg.grid(), j % cfg.grid());
                    let at = (i * l + j) * pp;
                    for r in 0..p {
                        let src_row = (pr * p + r) * s + pc * p;
                        let dst_row = at + r * p;
                        let row = &plane[src_row..src_row + p];
                        slots[dst_row..dst_row + p].copy_from_slice(row);
                        den += row.iter().map(|&t| w[t as usize] as f64).sum::<f64>();
                        if let (Some(prior), Some(near)) = (prior.as_mut(), near.as_ref()) {
                            let cells = &mut prior[dst_row * 3..(dst_row + p) * 3];
                            for (c, n) in cells.chunks_exact_mut(3).zip(&near[src_row..src_row + p])
                            {
                                if let Some(src) = *n {
                                    c[plane[src] as usize] = cfg.nearest_prior;
                                }
                            }
                        }
                    }
                }
            }
            Targets::Classes {
                slots,
                prior,
                weights: w,
            }
        } else {
            let ow = obj.occupied_weight;
            if !(ow.is_finite() && ow > 0.0) {
                return Err(TrainError::Invalid(format!(
                    "occupied weight must be a positive number, not {ow}"
                )));
            }
            let mut values = Vec::with_capacity(pixels.len());
            let mut weights = Vec::with_capacity(pixels.len());
            for (px, hid) in pixels.chunks(c * hw).zip(&hidden) {
                let mut t = patchified(px, c, s, p);
                if cfg.norm_pix_loss {
                    for row in t.chunks_mut(pd) {
                        let mean = row.iter().map(|&v| v as f64).sum::<f64>() / pd as f64;
                        let var = row.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>()
                            / (pd as f64 - 1.0);
                        let sd = (var + 1e-6).sqrt();
                        for v in row.iter_mut() {
                            *v = ((*v as f64 - mean) / sd) as f32;
                        }
                    }
                }
                // A pixel is occupied when its red channel is above the ImageNet mean; its
                // weight applies to all of its channels.
                let occupied: Vec<f32> = (0..hw)
                    .map(|j| if px[j] > 0.0 { ow } else { 1.0 })
                    .collect();
                let occupied: Vec<f32> = (0..c).flat_map(|_| occupied.iter().copied()).collect();
                let wt = patchified(&occupied, c, s, p);
                for (j, row) in wt.chunks(pd).enumerate() {
                    if hid[j] {
                        den += row.iter().map(|&v| v as f64).sum::<f64>();
                    }
                }
                values.extend(t);
                weights.extend(wt);
            }
            Targets::Pixels { values, weights }
        };
        if den <= 0.0 {
            return Err(TrainError::Invalid(
                "the loss needs at least one masked patch".into(),
            ));
        }
        Ok((targets, den))
    }
}
