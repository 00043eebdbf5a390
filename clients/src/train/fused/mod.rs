//! The fused training step: forward and backward of the whole MAE on plain f32 buffers with
//! hand-written backward kernels, and AdamW in one pass, instead of candle's autograd op by op
//! (which allocates every intermediate and spends most of a step outside the matrix products).
//! candle's path stays as the reference the parity tests hold this one to.
//!
//! Threads: a batch is cut into a fixed number of shards, each with its own activations and
//! gradient buffer, run in parallel with single-threaded products; the shard gradients are
//! then summed in shard order. The shard count is part of the run (kept in its checkpoint),
//! so a run gives the same numbers whatever number of threads runs or resumes it.

pub mod attention;
pub mod batch;
pub mod block;
pub mod gemm;
pub mod kernels;
pub mod layout;
pub mod objective;
pub mod pass;

use std::collections::HashMap;

use candle_core::{Device, Tensor};
use mapmae::model::{MaeConfig, Simd};
use rayon::prelude::*;

use super::error::{Result, TrainError};
use super::optim::AdamWConfig;
use super::params::FIXED_TABLES;
pub use batch::Prepared;
use kernels::AdamStep;
use layout::Layout;
pub use objective::{Objective, Targets};
use pass::{Shard, Weights};

/// Elements per parallel unit of the optimiser and gradient-sum passes.
const CHUNK: usize = 1 << 15;

pub struct Fused {
    layout: Layout,
    params: Vec<f32>,
    /// The prior's band weights when they are not trained.
    fixed_prior: Vec<f32>,
    enc_pos: Vec<f32>,
    dec_pos: Vec<f32>,
    m: Vec<f32>,
    v: Vec<f32>,
    /// AdamW updates so far (the bias-correction exponent).
    t: u64,
    shards: Vec<Shard>,
    simd: Simd,
}

impl Fused {
    /// The model of `cfg` with `tensors` (every tensor of the hub layout, position tables too),
    /// fresh optimiser moments, and the batch cut into `shards`; the prior's band weights are
    /// trained too when `learn_prior`.
    pub fn new(
        cfg: &MaeConfig,
        tensors: &HashMap<String, Tensor>,
        shards: usize,
        learn_prior: bool,
    ) -> Result<Self> {
        if shards == 0 {
            return Err(TrainError::Invalid(
                "the fused step needs at least one shard".into(),
            ));
        }
        let layout = Layout::new(cfg, learn_prior)?;
        let params = layout.pack(tensors)?;
        let table = |name: &str| -> Result<Vec<f32>> {
            let t = tensors.get(name).ok_or_else(|| TrainError::MissingTensor {
                path: "<tensors>".into(),
                name: name.to_string(),
            })?;
            Ok(t.flatten_all()?.to_vec1::<f32>()?)
        };
        let (enc_pos, dec_pos) = (table(FIXED_TABLES[0])?, table(FIXED_TABLES[1])?);
        let l1 = cfg.num_patches() + 1;
        if enc_pos.len() != l1 * cfg.hidden_size || dec_pos.len() != l1 * cfg.decoder_hidden_size {
            return Err(TrainError::Invalid(
                "position tables do not fit the config".into(),
            ));
        }
        let total = layout.total;
        Ok(Fused {
            fixed_prior: cfg.prior_table().1,
            layout,
            params,
            enc_pos,
            dec_pos,
            m: vec![0.0; total],
            v: vec![0.0; total],
            t: 0,
            shards: (0..shards).map(|_| Shard::default()).collect(),
            simd: Simd::detect(),
        })
    }

    /// Runs the kernels at `simd` instead of the widest level (to test each level).
    pub fn with_simd(mut self, simd: Simd) -> Self {
        self.simd = simd;
        self
    }

    pub fn shards(&self) -> usize {
        self.shards.len()
    }

    pub fn optimizer_steps(&self) -> u64 {
        self.t
    }

    /// Restores AdamW's moments (`exp_avg.<name>`, `exp_avg_sq.<name>`, PyTorch's names, as
    /// the reference optimiser saves them) and its step count.
    pub fn load_moments(&mut self, moments: &HashMap<String, Tensor>, steps: u64) -> Result<()> {
        let get = |prefix: &str, name: &str| -> Result<&Tensor> {
            moments
                .get(&format!("{prefix}{name}"))
                .ok_or_else(|| TrainError::MissingTensor {
                    path: "<optimizer state>".into(),
                    name: format!("{prefix}{name}"),
                })
        };
        for n in &self.layout.named {
            for (prefix, buf) in [("exp_avg.", &mut self.m), ("exp_avg_sq.", &mut self.v)] {
                let t = get(prefix, &n.name)?;
                if t.dims() != n.shape.as_slice() {
                    return Err(TrainError::ShapeMismatch {
                        path: "<optimizer state>".into(),
                        name: format!("{prefix}{}", n.name),
                        expected: n.shape.clone(),
                        actual: t.dims().to_vec(),
                    });
                }
                buf[n.offset..n.offset + n.len]
                    .copy_from_slice(&t.flatten_all()?.to_vec1::<f32>()?);
            }
        }
        self.t = steps;
        Ok(())
    }

    /// Whether the prior's band weights are trained.
    pub fn learns_prior(&self) -> bool {
        self.layout.prior.is_some()
    }

    /// The prior's band weights as they now are (trained or fixed).
    pub fn prior_weights(&self) -> Vec<f32> {
        match self.layout.prior {
            Some((at, k)) => self.params[at..at + k].to_vec(),
            None => self.fixed_prior.clone(),
        }
    }

    /// Every tensor of the hub layout, the fixed tables included (the trained prior weights
    /// are not a hub tensor: see [`Fused::prior_weights`]).
    pub fn tensors(&self) -> Result<HashMap<String, Tensor>> {
        let mut out = self.layout.unpack(&self.params, "")?;
        out.remove(layout::PRIOR_WEIGHTS);
        let cfg = &self.layout.cfg;
        let l1 = cfg.num_patches() + 1;
        for (name, data, dim) in [
            (FIXED_TABLES[0], &self.enc_pos, cfg.hidden_size),
            (FIXED_TABLES[1], &self.dec_pos, cfg.decoder_hidden_size),
        ] {
            out.insert(
                name.to_string(),
                Tensor::from_vec(data.clone(), (1, l1, dim), &Device::Cpu)?,
            );
        }
        Ok(out)
    }

    /// AdamW's moments under PyTorch's names.
    pub fn moments(&self) -> Result<HashMap<String, Tensor>> {
        let mut out = self.layout.unpack(&self.m, "exp_avg.")?;
        out.extend(self.layout.unpack(&self.v, "exp_avg_sq.")?);
        Ok(out)
    }

    /// The loss of the current weights on `batch` and its gradient, summed into the first
    /// shard's buffer (returned, in layout order; see [`Fused::gradients`]).
    pub fn loss_and_grads(&mut self, batch: &Prepared) -> Result<f32> {
        if batch.is_empty() {
            return Err(TrainError::Invalid("an empty batch".into()));
        }
        let plan = assign(&self.layout.cfg, batch, self.shards.len());
        let wt = Weights {
            layout: &self.layout,
            params: &self.params,
            enc_pos: &self.enc_pos,
            dec_pos: &self.dec_pos,
            prior: match self.layout.prior {
                Some((at, k)) => &self.params[at..at + k],
                None => &self.fixed_prior,
            },
            simd: self.simd,
        };
        let sums: Vec<f64> = self
            .shards
            .par_iter_mut()
            .zip(plan.par_iter())
            .map(|(shard, samples)| shard.run(&wt, batch, samples))
            .collect::<Result<_>>()?;
        let simd = self.simd;
        let (first, rest) = self.shards.split_at_mut(1);
        let total = &mut first[0].grads[..self.layout.total];
        for other in rest.iter() {
            total
                .par_chunks_mut(CHUNK)
                .zip(other.grads[..self.layout.total].par_chunks(CHUNK))
                .for_each(|(d, s)| kernels::add(simd, d, s));
        }
        Ok((sums.iter().sum::<f64>() * batch.scale as f64) as f32)
    }

    /// The gradient [`Fused::loss_and_grads`] left, as hub-named tensors (tests compare it
    /// with the reference path's).
    pub fn gradients(&self) -> Result<HashMap<String, Tensor>> {
        self.layout
            .unpack(&self.shards[0].grads[..self.layout.total], "")
    }

    /// One AdamW update on `batch` at learning rate `lr`; returns the loss before the update.
    pub fn step(&mut self, batch: &Prepared, adam: &AdamWConfig, lr: f64) -> Result<f32> {
        let loss = self.loss_and_grads(batch)?;
        if !loss.is_finite() {
            return Ok(loss);
        }
        self.t += 1;
        let t = i32::try_from(self.t).unwrap_or(i32::MAX);
        let base = AdamStep {
            beta1: adam.beta1 as f32,
            beta2: adam.beta2 as f32,
            scale_m: (1.0 / (1.0 - adam.beta1.powi(t))) as f32,
            scale_v: (1.0 / (1.0 - adam.beta2.powi(t))) as f32,
            eps: adam.eps as f32,
            lr: lr as f32,
            decay: 1.0,
        };
        let decayed = AdamStep {
            decay: (1.0 - lr * adam.weight_decay) as f32,
            ..base
        };
        let grads = &self.shards[0].grads[..self.layout.total];
        let (mut p, mut m, mut v, mut g) = (
            &mut self.params[..],
            &mut self.m[..],
            &mut self.v[..],
            grads,
        );
        let mut units = Vec::new();
        let mut at = 0;
        for n in &self.layout.named {
            debug_assert_eq!(n.offset, at);
            let s = if n.decay { decayed } else { base };
            let mut left = n.len;
            while left > 0 {
                let len = left.min(CHUNK);
                let (pc, pr) = std::mem::take(&mut p).split_at_mut(len);
                let (mc, mr) = std::mem::take(&mut m).split_at_mut(len);
                let (vc, vr) = std::mem::take(&mut v).split_at_mut(len);
                let (gc, gr) = g.split_at(len);
                units.push((pc, mc, vc, gc, s));
                (p, m, v, g) = (pr, mr, vr, gr);
                left -= len;
                at += len;
            }
        }
        let simd = self.simd;
        units
            .into_par_iter()
            .for_each(|(p, m, v, g, s)| kernels::adamw(simd, p, m, v, g, s));
        Ok(loss)
    }
}

/// Which samples each shard runs: costliest first onto the least-loaded shard, each shard's
/// samples then in batch order. A sample's cost is its multiply-adds per token of the encoder
/// (its visible patches and cls), the decoder (every patch) and the head (its hidden patches).
/// Deterministic for a batch and a shard count.
fn assign(cfg: &MaeConfig, batch: &Prepared, shards: usize) -> Vec<Vec<usize>> {
    let layer = |w: usize, f: usize| 4 * w * w + 2 * w * f;
    let enc = cfg.num_hidden_layers * layer(cfg.hidden_size, cfg.intermediate_size);
    let dec = cfg.decoder_num_hidden_layers
        * layer(cfg.decoder_hidden_size, cfg.decoder_intermediate_size);
    let head = cfg.decoder_hidden_size * cfg.patch_dim();
    let l = cfg.num_patches();
    let cost = |b: usize| {
        let v = batch.visible[b].len();
        (v + 1) * enc + (l + 1) * dec + (l - v) * head
    };
    let mut order: Vec<usize> = (0..batch.len()).collect();
    order.sort_by_key(|&b| (std::cmp::Reverse(cost(b)), b));
    let mut load = vec![0usize; shards];
    let mut plan = vec![Vec::new(); shards];
    for b in order {
        let s = (0..shards).min_by_key(|&s| (load[s], s)).unwrap_or(0);
        load[s] += cost(b);
        plan[s].push(b);
    }
    for p in &mut plan {
        p.sort_unstable();
    }
    plan
}

#[cfg(test)]
mod tests;
