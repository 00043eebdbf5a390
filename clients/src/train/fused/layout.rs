//! Where every trained tensor lives in one flat f32 buffer, so the step reads weights, writes
//! gradients and runs AdamW on plain slices, and the checkpoint still names each tensor as the
//! Hugging Face layout does. Query, key and value of a layer sit back to back (weights, then
//! biases), so the fused (3w, w) projection the forward needs is a slice, not a copy.

use std::collections::HashMap;

use candle_core::{Device, Tensor};
use mapmae::model::weights::tensor_shapes;
use mapmae::model::MaeConfig;

use super::super::error::{Result, TrainError};
use super::super::params::{decays, FIXED_TABLES};

/// A linear layer: weight (out, in) at `w`, bias (out) at `b`.
#[derive(Debug, Clone, Copy)]
pub struct Lin {
    pub w: usize,
    pub b: usize,
    pub inp: usize,
    pub out: usize,
}

/// A LayerNorm's gain and bias, `dim` each.
#[derive(Debug, Clone, Copy)]
pub struct Norm {
    pub g: usize,
    pub b: usize,
    pub dim: usize,
}

/// One pre-norm ViT layer.
#[derive(Debug, Clone, Copy)]
pub struct BlockAt {
    pub norm1: Norm,
    pub qkv: Lin,
    pub out: Lin,
    pub norm2: Norm,
    pub fc1: Lin,
    pub fc2: Lin,
    pub heads: usize,
}

impl BlockAt {
    pub fn width(&self) -> usize {
        self.out.out
    }

    pub fn mlp(&self) -> usize {
        self.fc1.out
    }
}

/// One Hugging Face tensor inside the buffer.
#[derive(Debug, Clone)]
pub struct Named {
    pub name: String,
    pub shape: Vec<usize>,
    pub offset: usize,
    pub len: usize,
    pub decay: bool,
}

#[derive(Debug, Clone)]
pub struct Layout {
    pub cfg: MaeConfig,
    /// Elements of the flat buffer.
    pub total: usize,
    /// Every optimised tensor, in buffer order (the fixed position tables are not here).
    pub named: Vec<Named>,
    /// Patch embedding as a linear layer over (c, i, j)-ordered patch vectors.
    pub patch: Lin,
    pub cls: usize,
    pub encoder: Vec<BlockAt>,
    pub encoder_norm: Norm,
    pub decoder_embed: Lin,
    pub mask_token: usize,
    pub decoder: Vec<BlockAt>,
    pub decoder_norm: Norm,
    pub pred: Lin,
    /// The prior's per-band weights when they are trained: offset and band count.
    pub prior: Option<(usize, usize)>,
}

/// The trained prior weights' name in checkpoints (not a Hugging Face tensor: the export
/// writes them into `config.json` as `mapmae_prior_weights`).
pub const PRIOR_WEIGHTS: &str = "mapmae.prior_weights";

struct Builder {
    total: usize,
    named: Vec<Named>,
    shapes: HashMap<String, Vec<usize>>,
}

impl Builder {
    fn put(&mut self, name: &str) -> usize {
        let shape = self.shapes[name].clone();
        let len = shape.iter().product();
        let offset = self.total;
        self.named.push(Named {
            name: name.to_string(),
            decay: decays(name, shape.len()),
            shape,
            offset,
            len,
        });
        self.total += len;
        offset
    }

    fn lin(&mut self, pre: &str, inp: usize, out: usize) -> Lin {
        let w = self.put(&format!("{pre}.weight"));
        let b = self.put(&format!("{pre}.bias"));
        Lin { w, b, inp, out }
    }

    fn norm(&mut self, pre: &str, dim: usize) -> Norm {
        let g = self.put(&format!("{pre}.weight"));
        let b = self.put(&format!("{pre}.bias"));
        Norm { g, b, dim }
    }

    fn block(&mut self, pre: &str, width: usize, mlp: usize, heads: usize) -> BlockAt {
        let norm1 = self.norm(&format!("{pre}.layernorm_before"), width);
        let att = format!("{pre}.attention.attention");
        let w = self.put(&format!("{att}.query.weight"));
        self.put(&format!("{att}.key.weight"));
        self.put(&format!("{att}.value.weight"));
        let b = self.put(&format!("{att}.query.bias"));
        self.put(&format!("{att}.key.bias"));
        self.put(&format!("{att}.value.bias"));
        let qkv = Lin {
            w,
            b,
            inp: width,
            out: 3 * width,
        };
        let out = self.lin(&format!("{pre}.attention.output.dense"), width, width);
        let norm2 = self.norm(&format!("{pre}.layernorm_after"), width);
        let fc1 = self.lin(&format!("{pre}.intermediate.dense"), width, mlp);
        let fc2 = self.lin(&format!("{pre}.output.dense"), mlp, width);
        BlockAt {
            norm1,
            qkv,
            out,
            norm2,
            fc1,
            fc2,
            heads,
        }
    }
}

impl Layout {
    /// The layout of `cfg`'s tensors, plus the prior's band weights when `learn_prior`.
    pub fn new(cfg: &MaeConfig, learn_prior: bool) -> Result<Self> {
        cfg.validate().map_err(TrainError::Invalid)?;
        if learn_prior && !cfg.has_prior() {
            return Err(TrainError::Invalid(
                "a prior can only be trained on a model that has one (--nearest-prior)".into(),
            ));
        }
        let mut b = Builder {
            total: 0,
            named: Vec::new(),
            shapes: tensor_shapes(cfg).into_iter().collect(),
        };
        let (d, dd) = (cfg.hidden_size, cfg.decoder_hidden_size);
        let cpp = cfg.patch_dim();
        let patch = b.lin("vit.embeddings.patch_embeddings.projection", cpp, d);
        let cls = b.put("vit.embeddings.cls_token");
        let encoder = (0..cfg.num_hidden_layers)
            .map(|i| {
                let pre = format!("vit.encoder.layer.{i}");
                b.block(&pre, d, cfg.intermediate_size, cfg.num_attention_heads)
            })
            .collect();
        let encoder_norm = b.norm("vit.layernorm", d);
        let decoder_embed = b.lin("decoder.decoder_embed", d, dd);
        let mask_token = b.put("decoder.mask_token");
        let decoder = (0..cfg.decoder_num_hidden_layers)
            .map(|i| {
                let pre = format!("decoder.decoder_layers.{i}");
                let (f, h) = (
                    cfg.decoder_intermediate_size,
                    cfg.decoder_num_attention_heads,
                );
                b.block(&pre, dd, f, h)
            })
            .collect();
        let decoder_norm = b.norm("decoder.decoder_norm", dd);
        let pred = b.lin("decoder.decoder_pred", dd, cfg.patch_dim());
        let expected = b.shapes.len() - FIXED_TABLES.len();
        let hub_tensors = b.named.len();
        let prior = learn_prior.then(|| {
            let bands = cfg.prior_table().1.len();
            b.shapes.insert(PRIOR_WEIGHTS.into(), vec![bands]);
            (b.put(PRIOR_WEIGHTS), bands)
        });
        if hub_tensors != expected {
            return Err(TrainError::Invalid(format!(
                "fused layout holds {} tensors, the model has {expected} trained ones",
                b.named.len()
            )));
        }
        Ok(Layout {
            cfg: cfg.clone(),
            total: b.total,
            named: b.named,
            patch,
            cls,
            encoder,
            encoder_norm,
            decoder_embed,
            mask_token,
            decoder,
            decoder_norm,
            pred,
            prior,
        })
    }

    /// The buffer holding `tensors` (every trained tensor by its hub name, shapes checked),
    /// and the prior weights of the config when they are trained.
    pub fn pack(&self, tensors: &HashMap<String, Tensor>) -> Result<Vec<f32>> {
        let mut flat = vec![0f32; self.total];
        if let Some((at, k)) = self.prior {
            flat[at..at + k].copy_from_slice(&self.cfg.prior_table().1);
        }
        for n in self.named.iter().filter(|n| n.name != PRIOR_WEIGHTS) {
            let t = tensors
                .get(&n.name)
                .ok_or_else(|| TrainError::MissingTensor {
                    path: "<tensors>".into(),
                    name: n.name.clone(),
                })?;
            if t.dims() != n.shape.as_slice() {
                return Err(TrainError::ShapeMismatch {
                    path: "<tensors>".into(),
                    name: n.name.clone(),
                    expected: n.shape.clone(),
                    actual: t.dims().to_vec(),
                });
            }
            let v = t.flatten_all()?.to_vec1::<f32>()?;
            flat[n.offset..n.offset + n.len].copy_from_slice(&v);
        }
        Ok(flat)
    }

    /// Every trained tensor of `flat` under its hub name, with `prefix` before the name.
    pub fn unpack(&self, flat: &[f32], prefix: &str) -> Result<HashMap<String, Tensor>> {
        self.named
            .iter()
            .map(|n| {
                let v = flat[n.offset..n.offset + n.len].to_vec();
                let t = Tensor::from_vec(v, n.shape.as_slice(), &Device::Cpu)?;
                Ok((format!("{prefix}{}", n.name), t))
            })
            .collect()
    }
}
