//! AdamW with decoupled weight decay, the update of `candle_nn::AdamW`, written out because
//! candle's keeps its moments and step count private: without them a resumed run restarts the
//! moment estimates and no longer continues the interrupted one exactly. It also takes a
//! per-parameter decay flag, since MAE exempts biases, norms and tokens from weight decay.

use std::collections::HashMap;
use std::path::Path;

use candle_core::backprop::GradStore;
use candle_core::{Tensor, Var};
use serde::{Deserialize, Serialize};

use super::error::{Result, TrainError};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AdamWConfig {
    pub lr: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
    pub weight_decay: f64,
}

impl Default for AdamWConfig {
    /// MAE pre-training: betas (0.9, 0.95), weight decay 0.05.
    fn default() -> Self {
        AdamWConfig {
            lr: 1.5e-4,
            beta1: 0.9,
            beta2: 0.95,
            eps: 1e-8,
            weight_decay: 0.05,
        }
    }
}

impl AdamWConfig {
    pub fn validate(&self) -> Result<()> {
        let unit = |b: f64| (0.0..1.0).contains(&b);
        if !unit(self.beta1) || !unit(self.beta2) {
            return Err(TrainError::Invalid("AdamW betas must lie in [0, 1)".into()));
        }
        if !(self.eps > 0.0 && self.weight_decay >= 0.0 && self.lr >= 0.0) {
            return Err(TrainError::Invalid(
                "AdamW needs eps > 0, weight decay >= 0 and lr >= 0".into(),
            ));
        }
        Ok(())
    }
}

/// One optimised tensor.
#[derive(Debug)]
pub struct Param {
    pub name: String,
    pub var: Var,
    pub decay: bool,
    m: Tensor,
    v: Tensor,
}

#[derive(Debug)]
pub struct AdamW {
    params: Vec<Param>,
    t: u64,
    cfg: AdamWConfig,
}

const M_PREFIX: &str = "exp_avg.";
const V_PREFIX: &str = "exp_avg_sq.";

impl AdamW {
    /// `params` are (name, variable, apply weight decay).
    pub fn new(params: Vec<(String, Var, bool)>, cfg: AdamWConfig) -> Result<Self> {
        cfg.validate()?;
        let params = params
            .into_iter()
            .map(|(name, var, decay)| {
                let m = var.as_tensor().zeros_like()?.detach();
                let v = m.clone();
                Ok(Param {
                    name,
                    var,
                    decay,
                    m,
                    v,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(AdamW { params, t: 0, cfg })
    }

    pub fn set_lr(&mut self, lr: f64) {
        self.cfg.lr = lr;
    }

    pub fn config(&self) -> &AdamWConfig {
        &self.cfg
    }

    /// Updates taken so far (the bias-correction exponent).
    pub fn steps(&self) -> u64 {
        self.t
    }

    pub fn params(&self) -> &[Param] {
        &self.params
    }

    /// One update from `grads`; parameters without a gradient are left untouched (their
    /// moments too), as in candle and PyTorch.
    pub fn step(&mut self, grads: &GradStore) -> Result<()> {
        self.t += 1;
        let AdamWConfig {
            lr,
            beta1,
            beta2,
            eps,
            weight_decay,
        } = self.cfg;
        let t = i32::try_from(self.t).unwrap_or(i32::MAX);
        let scale_m = 1.0 / (1.0 - beta1.powi(t));
        let scale_v = 1.0 / (1.0 - beta2.powi(t));
        for p in self.params.iter_mut() {
            let Some(g) = grads.get(p.var.as_tensor()) else {
                continue;
            };
            let g = g.detach();
            let m = ((&p.m * beta1)? + (&g * (1.0 - beta1))?)?.detach();
            let v = ((&p.v * beta2)? + (g.sqr()? * (1.0 - beta2))?)?.detach();
            let update = ((&m * scale_m)? / ((&v * scale_v)?.sqrt()? + eps)?)?;
            let decay = if p.decay {
                1.0 - lr * weight_decay
            } else {
                1.0
            };
            let theta = ((p.var.as_tensor().detach() * decay)? - (update * lr)?)?;
            p.var.set(&theta)?;
            p.m = m;
            p.v = v;
        }
        Ok(())
    }

    /// The moments under `exp_avg.<name>` / `exp_avg_sq.<name>` (PyTorch's state names).
    pub fn state_tensors(&self) -> HashMap<String, Tensor> {
        let mut out = HashMap::new();
        for p in &self.params {
            out.insert(format!("{M_PREFIX}{}", p.name), p.m.clone());
            out.insert(format!("{V_PREFIX}{}", p.name), p.v.clone());
        }
        out
    }

    /// Restores moments and step count saved by [`AdamW::state_tensors`]; every parameter must
    /// be present with its own shape (`path` only names the file in errors).
    pub fn load_state(
        &mut self,
        tensors: &HashMap<String, Tensor>,
        steps: u64,
        path: &Path,
    ) -> Result<()> {
        let device = self
            .params
            .first()
            .map(|p| p.var.device().clone())
            .unwrap_or(candle_core::Device::Cpu);
        let mut restored = Vec::with_capacity(self.params.len());
        for p in &self.params {
            let mut pair = Vec::with_capacity(2);
            for prefix in [M_PREFIX, V_PREFIX] {
                let name = format!("{prefix}{}", p.name);
                let t = tensors
                    .get(&name)
                    .ok_or_else(|| TrainError::MissingTensor {
                        path: path.to_path_buf(),
                        name: name.clone(),
                    })?;
                if t.dims() != p.var.dims() {
                    return Err(TrainError::ShapeMismatch {
                        path: path.to_path_buf(),
                        name,
                        expected: p.var.dims().to_vec(),
                        actual: t.dims().to_vec(),
                    });
                }
                pair.push(t.to_device(&device)?.detach());
            }
            restored.push(pair);
        }
        for (p, mut pair) in self.params.iter_mut().zip(restored) {
            p.v = pair.pop().expect("two moments");
            p.m = pair.pop().expect("two moments");
        }
        self.t = steps;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device};
    use candle_nn::Optimizer;

    fn quadratic_loss(vars: &[&Var]) -> Tensor {
        // sum_i (w_i - i)^2 over two small tensors: a non-trivial gradient for each.
        let mut total = Tensor::zeros((), DType::F32, &Device::Cpu).unwrap();
        for (k, v) in vars.iter().enumerate() {
            let n = v.elem_count();
            let target: Vec<f32> = (0..n).map(|i| (i + k) as f32 * 0.3).collect();
            let target = Tensor::from_vec(target, v.shape(), &Device::Cpu).unwrap();
            let d = (v.as_tensor() - target).unwrap();
            total = (total + d.sqr().unwrap().sum_all().unwrap()).unwrap();
        }
        total
    }

    fn vars() -> (Var, Var) {
        let a = Var::from_vec(vec![0.5f32, -1.0, 2.0, 0.25], (2, 2), &Device::Cpu).unwrap();
        let b = Var::from_vec(vec![1.0f32, -0.5, 0.1], 3, &Device::Cpu).unwrap();
        (a, b)
    }

    #[test]
    fn matches_candles_adamw_when_everything_decays() {
        let cfg = AdamWConfig {
            lr: 0.05,
            ..Default::default()
        };
        let (a1, b1) = vars();
        let (a2, b2) = vars();
        let mut ours = AdamW::new(
            vec![
                ("a".into(), a1.clone(), true),
                ("b".into(), b1.clone(), true),
            ],
            cfg,
        )
        .unwrap();
        let mut theirs = candle_nn::AdamW::new(
            vec![a2.clone(), b2.clone()],
            candle_nn::ParamsAdamW {
                lr: cfg.lr,
                beta1: cfg.beta1,
                beta2: cfg.beta2,
                eps: cfg.eps,
                weight_decay: cfg.weight_decay,
            },
        )
        .unwrap();
        for _ in 0..7 {
            ours.step(&quadratic_loss(&[&a1, &b1]).backward().unwrap())
                .unwrap();
            theirs.backward_step(&quadratic_loss(&[&a2, &b2])).unwrap();
        }
        for (x, y) in [(&a1, &a2), (&b1, &b2)] {
            let d = (x.as_tensor() - y.as_tensor())
                .unwrap()
                .abs()
                .unwrap()
                .max_all()
                .unwrap();
            assert!(d.to_scalar::<f32>().unwrap() < 1e-6);
        }
        assert_eq!(ours.steps(), 7);
    }

    #[test]
    fn no_decay_parameters_ignore_weight_decay_and_state_round_trips() {
        // Same values, same gradient: the decayed copy ends lower by exactly lr * wd * theta.
        let w = Var::from_vec(vec![1.0f32, 2.0], 2, &Device::Cpu).unwrap();
        let n = Var::from_vec(vec![1.0f32, 2.0], 2, &Device::Cpu).unwrap();
        let cfg = AdamWConfig {
            lr: 0.1,
            weight_decay: 0.5,
            ..Default::default()
        };
        let mut opt = AdamW::new(
            vec![
                ("w".into(), w.clone(), true),
                ("n".into(), n.clone(), false),
            ],
            cfg,
        )
        .unwrap();
        opt.step(&quadratic_loss(&[&w, &n]).backward().unwrap())
            .unwrap();
        let (wv, nv) = (
            w.as_tensor().to_vec1::<f32>().unwrap(),
            n.as_tensor().to_vec1::<f32>().unwrap(),
        );
        for (i, theta) in [1.0f32, 2.0].into_iter().enumerate() {
            // First Adam step moves by lr * sign(g) = 0.1 (bias-corrected m / sqrt(v) = +-1).
            let plain = nv[i];
            assert!(
                (plain - theta).abs() > 0.09,
                "no-decay parameter did not take the Adam step"
            );
            assert!(
                (plain - wv[i] - 0.1 * 0.5 * theta).abs() < 1e-6,
                "{} vs {}",
                wv[i],
                plain
            );
        }

        // Moments survive a save/restore into a fresh optimizer.
        let (a, b) = vars();
        let mut first = AdamW::new(
            vec![
                ("a".into(), a.clone(), true),
                ("b".into(), b.clone(), false),
            ],
            cfg,
        )
        .unwrap();
        for _ in 0..3 {
            first
                .step(&quadratic_loss(&[&a, &b]).backward().unwrap())
                .unwrap();
        }
        let state = first.state_tensors();
        assert_eq!(state.len(), 4);
        let a2 = Var::from_tensor(&a.as_tensor().copy().unwrap()).unwrap();
        let b2 = Var::from_tensor(&b.as_tensor().copy().unwrap()).unwrap();
        let mut second = AdamW::new(
            vec![
                ("a".into(), a2.clone(), true),
                ("b".into(), b2.clone(), false),
            ],
            cfg,
        )
        .unwrap();
        second
            .load_state(&state, first.steps(), Path::new("mem"))
            .unwrap();
        first
            .step(&quadratic_loss(&[&a, &b]).backward().unwrap())
            .unwrap();
        second
            .step(&quadratic_loss(&[&a2, &b2]).backward().unwrap())
            .unwrap();
        assert_eq!(
            a.as_tensor().to_vec2::<f32>().unwrap(),
            a2.as_tensor().to_vec2::<f32>().unwrap()
        );
        assert_eq!(
            b.as_tensor().to_vec1::<f32>().unwrap(),
            b2.as_tensor().to_vec1::<f32>().unwrap()
        );

        let mut missing = state.clone();
        missing.remove("exp_avg.b");
        let err = second
            .load_state(&missing, 3, Path::new("opt.safetensors"))
            .unwrap_err();
        assert!(err.to_string().contains("exp_avg.b"), "{err}");
    }
}
