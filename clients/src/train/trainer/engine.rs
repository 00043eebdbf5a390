//! The two ways an update runs: the fused step (the default, `super::super::fused`) and
//! candle's autograd with the tensor AdamW, kept as the reference the fused one is tested
//! against. Both save the same checkpoint (hub-named weights, PyTorch-named moments), so the
//! choice is the run's, recorded in its state, and a checkpoint of either loads in the other.

use std::collections::HashMap;
use std::path::Path;

use candle_core::{DType, Device, Tensor};
use candle_nn::{VarBuilder, VarMap};
use serde::{Deserialize, Serialize};

use super::super::error::{Result, TrainError};
use super::super::fused::{Fused, Prepared};
use super::super::loss::objective;
use super::super::optim::AdamW;
use super::super::params;
use super::TrainConfig;
use mapmae::model::{Mae, Mode};

/// Which implementation runs the updates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Backend {
    /// The fused step with the batch cut into `shards` (its numbers depend on the shard count,
    /// never on the threads that run them).
    Fused { shards: usize },
    /// candle's autograd, op by op.
    Reference,
}

impl Backend {
    /// The fused step with one shard per thread of the global pool.
    pub fn fused() -> Self {
        Backend::Fused {
            shards: rayon::current_num_threads().max(1),
        }
    }

    /// What a checkpoint written before the backend was recorded ran on.
    pub fn before_recorded() -> Self {
        Backend::Reference
    }
}

pub(super) enum Engine {
    Reference { varmap: VarMap, opt: AdamW },
    Fused(Box<Fused>),
}

impl Engine {
    pub fn new(
        backend: Backend,
        cfg: &TrainConfig,
        tensors: &HashMap<String, Tensor>,
        device: &Device,
    ) -> Result<Self> {
        Ok(match backend {
            Backend::Reference if cfg.learn_prior => {
                return Err(TrainError::Invalid(
                    "the reference backend trains no prior weights: use the fused one".into(),
                ))
            }
            Backend::Reference => {
                let varmap = params::varmap_from(&cfg.model, tensors, device)?;
                let opt = AdamW::new(params::optimised(&varmap)?, cfg.adamw)?;
                Engine::Reference { varmap, opt }
            }
            Backend::Fused { shards } => {
                if !device.is_cpu() {
                    return Err(TrainError::Invalid(
                        "the fused step runs on the CPU; use the reference backend on other devices"
                            .into(),
                    ));
                }
                let fused = Fused::new(&cfg.model, tensors, shards, cfg.learn_prior)?;
                Engine::Fused(Box::new(fused))
            }
        })
    }

    pub fn backend(&self) -> Backend {
        match self {
            Engine::Reference { .. } => Backend::Reference,
            Engine::Fused(f) => Backend::Fused { shards: f.shards() },
        }
    }

    pub fn load_moments(
        &mut self,
        m: &HashMap<String, Tensor>,
        steps: u64,
        path: &Path,
    ) -> Result<()> {
        match self {
            Engine::Reference { opt, .. } => opt.load_state(m, steps, path),
            Engine::Fused(f) => f.load_moments(m, steps),
        }
    }

    /// The trained prior weights, None when they are not trained.
    pub fn prior_weights(&self) -> Option<Vec<f32>> {
        match self {
            Engine::Fused(f) if f.learns_prior() => Some(f.prior_weights()),
            _ => None,
        }
    }

    pub fn optimizer_steps(&self) -> u64 {
        match self {
            Engine::Reference { opt, .. } => opt.steps(),
            Engine::Fused(f) => f.optimizer_steps(),
        }
    }

    /// Every tensor of the hub layout (copies).
    pub fn tensors(&self) -> Result<HashMap<String, Tensor>> {
        match self {
            Engine::Reference { varmap, .. } => params::export(varmap),
            Engine::Fused(f) => f.tensors(),
        }
    }

    pub fn moments(&self) -> Result<HashMap<String, Tensor>> {
        match self {
            Engine::Reference { opt, .. } => Ok(opt.state_tensors()),
            Engine::Fused(f) => f.moments(),
        }
    }

    /// The model on the current weights (its config's prior weights stay the run's: the
    /// forward does not read them).
    pub fn model(&self, cfg: &TrainConfig, mode: Mode, device: &Device) -> Result<Mae> {
        let vb = match self {
            Engine::Reference { varmap, .. } => VarBuilder::from_varmap(varmap, DType::F32, device),
            Engine::Fused(f) => VarBuilder::from_tensors(f.tensors()?, DType::F32, device),
        };
        Ok(Mae::new(cfg.model.clone(), vb, mode)?)
    }

    /// One update at `lr`; the loss before it. A loss that is not finite leaves the weights
    /// as they were.
    pub fn step(
        &mut self,
        cfg: &TrainConfig,
        batch: &Prepared,
        lr: f64,
        device: &Device,
    ) -> Result<f32> {
        match self {
            Engine::Fused(f) => f.step(batch, &cfg.adamw, lr),
            Engine::Reference { varmap, opt } => {
                let m = &cfg.model;
                let shape = (batch.len(), m.num_channels, m.image_size, m.image_size);
                let x = Tensor::from_vec(batch.pixels.clone(), shape, device)?;
                let vb = VarBuilder::from_varmap(varmap, DType::F32, device);
                let model = Mae::new(m.clone(), vb, Mode::Training)?;
                let logits = model.forward(&x, &batch.visible)?;
                let loss = objective(m, &cfg.objective(), &x, &logits, &batch.visible)?;
                let value = loss.to_scalar::<f32>()?;
                if value.is_finite() {
                    let grads = loss.backward()?;
                    opt.set_lr(lr);
                    opt.step(&grads)?;
                }
                Ok(value)
            }
        }
    }
}
