//! A batch ready for the fused step: the normalised pixels and visible sets the reference path
//! takes, and the loss's normaliser, made off the step's thread (the shards make their
//! samples' targets themselves, see [`super::objective`]).

use mapmae::model::MaeConfig;

use super::super::error::{Result, TrainError};
use super::objective::{hidden, Objective};

#[derive(Debug, Clone)]
pub struct Prepared {
    /// (B, C, H, W), ImageNet-normalised.
    pub pixels: Vec<f32>,
    pub visible: Vec<Vec<usize>>,
    pub objective: Objective,
    /// 1 / the loss's denominator, the same for every shard of the batch.
    pub scale: f32,
    /// A zero prior row, for class models without a prior.
    pub zeros: Vec<f32>,
    channels: usize,
    size: usize,
    patch: usize,
}

impl Prepared {
    pub fn new(
        cfg: &MaeConfig,
        obj: &Objective,
        pixels: Vec<f32>,
        visible: Vec<Vec<usize>>,
    ) -> Result<Self> {
        let l = cfg.num_patches();
        for v in &visible {
            let mut sorted = v.clone();
            sorted.sort_unstable();
            sorted.dedup();
            if sorted != *v || v.iter().any(|&j| j >= l) {
                return Err(TrainError::Invalid(format!(
                    "visible sets must be ascending, distinct patch indices below {l}"
                )));
            }
        }
        obj.check(cfg)?;
        let per = cfg.num_channels * cfg.image_size * cfg.image_size;
        if pixels.len() != visible.len() * per {
            return Err(TrainError::Invalid(format!(
                "{} pixel values for {} samples of {per}",
                pixels.len(),
                visible.len()
            )));
        }
        let den: f64 = pixels
            .chunks(per)
            .zip(&visible)
            .map(|(px, v)| obj.weight(cfg, px, &hidden(cfg, v)))
            .sum();
        if den <= 0.0 {
            return Err(TrainError::Invalid(
                "the loss needs at least one masked patch".into(),
            ));
        }
        Ok(Prepared {
            pixels,
            visible,
            objective: *obj,
            scale: (1.0 / den) as f32,
            zeros: vec![0.0; cfg.patch_dim()],
            channels: cfg.num_channels,
            size: cfg.image_size,
            patch: cfg.patch_size,
        })
    }

    pub fn len(&self) -> usize {
        self.visible.len()
    }

    pub fn is_empty(&self) -> bool {
        self.visible.is_empty()
    }

    /// Sample `b`'s normalised pixels (C, H, W).
    pub fn sample(&self, b: usize) -> &[f32] {
        let per = self.channels * self.size * self.size;
        &self.pixels[b * per..(b + 1) * per]
    }

    /// Patch `j` of sample `b` as the patch embedding reads it, in the conv weight's (c, i, j)
    /// order.
    pub fn patch_vector(&self, b: usize, j: usize, out: &mut [f32]) {
        let (c, s, p) = (self.channels, self.size, self.patch);
        let g = s / p;
        let (pr, pc) = (j / g, j % g);
        let img = &self.pixels[b * c * s * s..(b + 1) * c * s * s];
        for ch in 0..c {
            for i in 0..p {
                let src = (ch * s + pr * p + i) * s + pc * p;
                let dst = (ch * p + i) * p;
                out[dst..dst + p].copy_from_slice(&img[src..src + p]);
            }
        }
    }
}
