//! The transformer pieces of ViT-MAE on flattened token matrices.
//!
//! Every projection, LayerNorm and MLP runs on one `(tokens, width)` matrix holding the tokens of
//! all sequences in the batch, so a batch of maps with different visible-patch counts costs one
//! large matmul per layer and no padding; only attention looks at sequence boundaries (grouped
//! by length, so equal-length sequences still share one batched matmul).

use super::error::{ModelError, Result};
use super::fused::Cpu;
use super::simd::Simd;
use candle_core::{Device, Tensor, D};
use candle_nn::{Init, VarBuilder};

/// Whether ops must be differentiable (training) or may use fused inference kernels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    Inference,
    Training,
}

/// Which implementation runs the forward, chosen once when a model is built, so a forward
/// never re-inspects the device, the CPU's features or the environment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Kernels {
    mode: Mode,
    /// The CPU inference forward on plain buffers (`super::fused`); `None` runs candle's ops.
    cpu: Option<Cpu>,
}

impl Kernels {
    /// The fastest correct choice for `mode` on `device`. The hand-written kernels are CPU f32
    /// and forward-only, so training and other devices get candle's ops. `MAPMAE_CANDLE_OPS`
    /// (any value) runs candle's ops instead, to time one against the other.
    pub fn select(mode: Mode, device: &Device) -> Kernels {
        let cpu_inference = mode == Mode::Inference && device.is_cpu();
        Kernels {
            mode,
            cpu: (cpu_inference && std::env::var_os("MAPMAE_CANDLE_OPS").is_none()).then(|| Cpu {
                threads: candle_core::utils::get_num_threads(),
                simd: Simd::detect(),
            }),
        }
    }

    /// candle's ops only, in `mode`: the reference the fused kernels are tested against.
    pub fn candle(mode: Mode) -> Kernels {
        Kernels { mode, cpu: None }
    }

    /// The CPU inference kernels with their elementwise passes at `simd` (a level of
    /// [`Simd::available`]), to test or time one level against another on one host.
    pub fn cpu_at(simd: Simd) -> Kernels {
        Kernels {
            mode: Mode::Inference,
            cpu: Some(Cpu {
                threads: candle_core::utils::get_num_threads(),
                simd,
            }),
        }
    }

    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// The instruction-set level of the CPU kernels, `None` when candle's ops run.
    pub fn simd(&self) -> Option<Simd> {
        self.cpu.map(|c| c.simd)
    }

    pub(crate) fn cpu(&self) -> Option<Cpu> {
        self.cpu
    }
}

/// Fetches a tensor and checks its shape, so a bad checkpoint names the tensor and both shapes.
/// A VarMap-backed builder (training from scratch) creates the tensor with `init` instead.
pub fn get(vb: &VarBuilder, shape: &[usize], name: &str, init: Init) -> Result<Tensor> {
    let full = if vb.prefix().is_empty() {
        name.to_string()
    } else {
        format!("{}.{}", vb.prefix(), name)
    };
    vb.get_with_hints(shape, name, init)
        .map_err(|e| checkpoint_error(e, full, shape))
}

fn checkpoint_error(e: candle_core::Error, name: String, expected: &[usize]) -> ModelError {
    match e {
        candle_core::Error::WithBacktrace { inner, .. } => checkpoint_error(*inner, name, expected),
        candle_core::Error::Context { inner, .. } => checkpoint_error(*inner, name, expected),
        candle_core::Error::CannotFindTensor { .. } => ModelError::MissingTensor {
            name,
            expected: expected.to_vec(),
        },
        candle_core::Error::UnexpectedShape { got, .. } => ModelError::ShapeMismatch {
            name,
            expected: expected.to_vec(),
            actual: got.dims().to_vec(),
        },
        other => ModelError::Candle(other),
    }
}

const INIT_STD: f64 = 0.02;

/// ViT-MAE's initialisation of the tokens and embeddings a fresh model creates.
pub(crate) fn normal_init() -> Init {
    Init::Randn {
        mean: 0.0,
        stdev: INIT_STD,
    }
}

#[derive(Debug, Clone)]
pub struct Linear {
    pub(super) weight: Tensor,
    pub(super) bias: Tensor,
}

impl Linear {
    pub fn load(vb: &VarBuilder, in_dim: usize, out_dim: usize) -> Result<Self> {
        let weight = get(vb, &[out_dim, in_dim], "weight", xavier(in_dim, out_dim))?;
        let bias = get(vb, &[out_dim], "bias", Init::Const(0.0))?;
        Ok(Linear { weight, bias })
    }

    pub fn from_parts(weight: Tensor, bias: Tensor) -> Self {
        Linear { weight, bias }
    }

    /// x: (n, in) -> (n, out).
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        Ok(x.matmul(&self.weight.t()?)?.broadcast_add(&self.bias)?)
    }
}

fn xavier(fan_in: usize, fan_out: usize) -> Init {
    let bound = (6.0 / (fan_in + fan_out) as f64).sqrt();
    Init::Uniform {
        lo: -bound,
        up: bound,
    }
}

#[derive(Debug, Clone)]
pub struct LayerNorm {
    pub(super) weight: Tensor,
    pub(super) bias: Tensor,
    pub(super) eps: f64,
}

impl LayerNorm {
    pub fn load(vb: &VarBuilder, dim: usize, eps: f64) -> Result<Self> {
        Ok(LayerNorm {
            weight: get(vb, &[dim], "weight", Init::Const(1.0))?,
            bias: get(vb, &[dim], "bias", Init::Const(0.0))?,
            eps,
        })
    }

    pub fn forward(&self, x: &Tensor, mode: Mode) -> Result<Tensor> {
        let y = match mode {
            Mode::Inference => candle_nn::ops::layer_norm(
                &x.contiguous()?,
                &self.weight,
                &self.bias,
                self.eps as f32,
            )?,
            Mode::Training => {
                let mean = x.mean_keepdim(D::Minus1)?;
                let xc = x.broadcast_sub(&mean)?;
                let var = xc.sqr()?.mean_keepdim(D::Minus1)?;
                xc.broadcast_div(&(var + self.eps)?.sqrt()?)?
                    .broadcast_mul(&self.weight)?
                    .broadcast_add(&self.bias)?
            }
        };
        Ok(y)
    }
}

/// One pre-norm ViT layer with query/key/value fused into a single projection at load time.
#[derive(Debug, Clone)]
pub struct Block {
    pub(super) norm1: LayerNorm,
    pub(super) qkv: Linear,
    pub(super) out: Linear,
    pub(super) norm2: LayerNorm,
    pub(super) fc1: Linear,
    pub(super) fc2: Linear,
    pub(super) heads: usize,
    pub(super) width: usize,
}

/// A run of tokens belonging to one sequence: rows `offset..offset + len` of the token matrix.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Span {
    pub offset: usize,
    pub len: usize,
}

impl Block {
    /// Loads the Hugging Face ViT layer names (`attention.attention.query`, ...).
    pub fn load(vb: &VarBuilder, width: usize, heads: usize, mlp: usize, eps: f64) -> Result<Self> {
        let att = vb.pp("attention");
        let q = Linear::load(&att.pp("attention").pp("query"), width, width)?;
        let k = Linear::load(&att.pp("attention").pp("key"), width, width)?;
        let v = Linear::load(&att.pp("attention").pp("value"), width, width)?;
        let qkv = Linear::from_parts(
            Tensor::cat(&[&q.weight, &k.weight, &v.weight], 0)?,
            Tensor::cat(&[&q.bias, &k.bias, &v.bias], 0)?,
        );
        Ok(Block {
            norm1: LayerNorm::load(&vb.pp("layernorm_before"), width, eps)?,
            qkv,
            out: Linear::load(&att.pp("output").pp("dense"), width, width)?,
            norm2: LayerNorm::load(&vb.pp("layernorm_after"), width, eps)?,
            fc1: Linear::load(&vb.pp("intermediate").pp("dense"), width, mlp)?,
            fc2: Linear::load(&vb.pp("output").pp("dense"), mlp, width)?,
            heads,
            width,
        })
    }

    /// x: (tokens, width); `spans` partition the rows into sequences. candle's ops, with a
    /// backward pass in training; inference on CPU runs [`Cpu::block`] instead.
    pub fn forward(&self, x: &Tensor, spans: &[Span], mode: Mode) -> Result<Tensor> {
        let h = self.norm1.forward(x, mode)?;
        let qkv = self.qkv.forward(&h)?;
        let att = attention(&qkv, spans, self.heads, self.width / self.heads, mode)?;
        let x = (x + self.out.forward(&att)?)?;
        let h = self.norm2.forward(&x, mode)?;
        let h = self.fc1.forward(&h)?.gelu_erf()?;
        Ok((&x + self.fc2.forward(&h)?)?)
    }
}

/// Scaled dot-product attention per sequence. Consecutive sequences of equal length are stacked
/// into one batched matmul; the result has the same row layout as `qkv`.
fn attention(
    qkv: &Tensor,
    spans: &[Span],
    heads: usize,
    head_dim: usize,
    mode: Mode,
) -> Result<Tensor> {
    let width = heads * head_dim;
    let scale = 1.0 / (head_dim as f64).sqrt();
    let mut outs = Vec::new();
    let mut i = 0;
    while i < spans.len() {
        let len = spans[i].len;
        let mut j = i + 1;
        while j < spans.len() && spans[j].len == len && spans[j].offset == spans[j - 1].offset + len
        {
            j += 1;
        }
        let b = j - i;
        let rows = qkv.narrow(0, spans[i].offset, b * len)?;
        // (b, len, 3, heads, head_dim) -> three (b, heads, len, head_dim)
        let rows = rows.reshape((b, len, 3, heads, head_dim))?;
        let q = (rows
            .narrow(2, 0, 1)?
            .squeeze(2)?
            .transpose(1, 2)?
            .contiguous()?
            * scale)?;
        let k = rows
            .narrow(2, 1, 1)?
            .squeeze(2)?
            .transpose(1, 2)?
            .contiguous()?;
        let v = rows
            .narrow(2, 2, 1)?
            .squeeze(2)?
            .transpose(1, 2)?
            .contiguous()?;
        let scores = q.matmul(&k.t()?)?;
        let probs = match mode {
            Mode::Inference => candle_nn::ops::softmax_last_dim(&scores)?,
            Mode::Training => candle_nn::ops::softmax(&scores, D::Minus1)?,
        };
        let o = probs.matmul(&v)?; // (b, heads, len, head_dim)
        outs.push(o.transpose(1, 2)?.reshape((b * len, width))?);
        i = j;
    }
    if outs.len() == 1 {
        return Ok(outs.pop().expect("one element"));
    }
    Ok(Tensor::cat(&outs, 0)?)
}
