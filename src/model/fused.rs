//! The CPU inference forward of the transformer pieces on plain f32 buffers, reading the
//! weights in place from their tensors.
//!
//! Why not candle's ops: each of them allocates its output, and its elementwise ops above 64 K
//! elements hand the work to a pool of spinning threads of its own, beside rayon's pool that
//! the GEMMs use; on a 2-core host those threads take turns on the cores and a batch-8 forward
//! cost more per image than batch 1. Here one block is 5 GEMMs and 4 elementwise passes, the
//! bias folded into a pass the data needs anyway (GELU after fc1, the residual add), every
//! pass on rayon's pool only, split into row blocks only when the work is big enough to pay
//! for the split.

use super::error::{ModelError, Result};
use super::kernels::{attention, matmul_nt, matmul_nt_acc};
use super::layers::{Block, LayerNorm, Linear, Span};
use super::simd::Simd;
use candle_core::{CpuStorage, Storage, StorageRef, Tensor};
use rayon::prelude::*;

/// Elements per parallel work unit of an elementwise pass: below twice this a pass runs on
/// the calling thread.
const PAR_ELEMS: usize = 16 * 1024;

/// How the CPU forward runs: the threads its GEMMs split over and the instruction-set level of
/// its elementwise kernels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Cpu {
    pub threads: usize,
    pub simd: Simd,
}

/// A tensor's f32 data, borrowed in place for the length of one forward.
pub(crate) struct View<'a> {
    _guard: StorageRef<'a>,
    ptr: *const f32,
    len: usize,
}

impl<'a> View<'a> {
    pub(crate) fn of(t: &'a Tensor) -> Result<Self> {
        let (guard, layout) = t.storage_and_layout();
        let (a, b) = layout.contiguous_offsets().ok_or_else(|| {
            ModelError::Invalid(format!(
                "the CPU kernels need contiguous tensors, got {:?}",
                t.dims()
            ))
        })?;
        let (ptr, len) = match &*guard {
            Storage::Cpu(CpuStorage::F32(v)) => (v[a..b].as_ptr(), b - a),
            _ => {
                return Err(ModelError::Invalid(format!(
                    "the CPU kernels need CPU f32 tensors, got {:?} on {:?}",
                    t.dtype(),
                    t.device()
                )))
            }
        };
        Ok(View {
            _guard: guard,
            ptr,
            len,
        })
    }

    pub(crate) fn slice(&self) -> &[f32] {
        // SAFETY: ptr/len were taken from the storage the read guard keeps alive and unchanged.
        unsafe { std::slice::from_raw_parts(self.ptr, self.len) }
    }
}

/// Rows per parallel unit so that a unit holds about `PAR_ELEMS` elements, or every row when
/// the whole pass is too small to split.
fn rows_per_unit(rows: usize, width: usize) -> usize {
    let total = rows * width;
    if total < 2 * PAR_ELEMS || width == 0 {
        rows.max(1)
    } else {
        PAR_ELEMS.div_ceil(width).max(1)
    }
}

impl Cpu {
    /// `dst += bias` per row, or `dst = GELU(dst + bias)` with `gelu`.
    fn bias_pass(&self, dst: &mut [f32], bias: &[f32], gelu: bool) {
        let width = bias.len();
        let unit = rows_per_unit(dst.len() / width.max(1), width) * width;
        let simd = self.simd;
        let run = |d: &mut [f32]| {
            if gelu {
                simd.bias_gelu(d, bias)
            } else {
                simd.bias_add(d, bias)
            }
        };
        if unit >= dst.len() {
            run(dst);
        } else {
            dst.par_chunks_mut(unit).for_each(run);
        }
    }

    /// LayerNorm of every row of `x` into a new buffer.
    pub(crate) fn layer_norm(&self, ln: &LayerNorm, x: &[f32]) -> Result<Vec<f32>> {
        let (g, b) = (View::of(&ln.weight)?, View::of(&ln.bias)?);
        let (g, b) = (g.slice(), b.slice());
        let eps = ln.eps as f32;
        let width = g.len();
        let mut out = vec![0f32; x.len()];
        let unit = rows_per_unit(x.len() / width.max(1), width) * width;
        let simd = self.simd;
        if unit >= x.len() {
            simd.layer_norm_rows(x, &mut out, g, b, eps);
        } else {
            out.par_chunks_mut(unit)
                .zip(x.par_chunks(unit))
                .for_each(|(d, s)| simd.layer_norm_rows(s, d, g, b, eps));
        }
        Ok(out)
    }

    /// `x (n, in) W^T + b` into a new buffer, with GELU applied when `gelu`.
    pub(crate) fn linear(&self, lin: &Linear, x: &[f32], gelu: bool) -> Result<Vec<f32>> {
        let (w, b) = (View::of(&lin.weight)?, View::of(&lin.bias)?);
        let (w, b) = (w.slice(), b.slice());
        let (out, k) = (b.len(), w.len() / b.len().max(1));
        let n = x.len() / k.max(1);
        let mut dst = matmul_nt(x, w, (n, k, out), self.threads);
        self.bias_pass(&mut dst, b, gelu);
        Ok(dst)
    }

    /// `acc += x W^T + b`: a residual connection without a separate add.
    fn linear_residual(&self, lin: &Linear, x: &[f32], acc: &mut [f32]) -> Result<()> {
        let (w, b) = (View::of(&lin.weight)?, View::of(&lin.bias)?);
        let (w, b) = (w.slice(), b.slice());
        let (out, k) = (b.len(), w.len() / b.len().max(1));
        let n = x.len() / k.max(1);
        self.bias_pass(acc, b, false);
        matmul_nt_acc(acc, x, w, (n, k, out), self.threads);
        Ok(())
    }

    /// One pre-norm ViT layer on the (tokens, width) matrix `x`, in place.
    pub(crate) fn block(&self, blk: &Block, x: &mut [f32], spans: &[Span]) -> Result<()> {
        let h = self.layer_norm(&blk.norm1, x)?;
        let qkv = self.linear(&blk.qkv, &h, false)?;
        let mut att = h;
        attention(
            &qkv,
            &mut att,
            spans,
            (blk.heads, blk.width / blk.heads),
            self.simd,
        );
        drop(qkv);
        self.linear_residual(&blk.out, &att, x)?;
        let h = self.layer_norm(&blk.norm2, x)?;
        let m = self.linear(&blk.fc1, &h, true)?;
        self.linear_residual(&blk.fc2, &m, x)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::super::{weights, Kernels, Mae, MaeConfig, Mode};
    use super::*;
    use candle_core::{DType, Device};
    use candle_nn::VarBuilder;

    fn random_model(cfg: &MaeConfig) -> Mae {
        let tensors = weights::random_tensors(cfg, 7).unwrap();
        let vb = VarBuilder::from_tensors(tensors, DType::F32, &Device::Cpu);
        Mae::new(cfg.clone(), vb, Mode::Inference).unwrap()
    }

    fn max_rel_diff(a: &Tensor, b: &Tensor) -> f32 {
        let a: Vec<f32> = a.flatten_all().unwrap().to_vec1().unwrap();
        let b: Vec<f32> = b.flatten_all().unwrap().to_vec1().unwrap();
        assert_eq!(a.len(), b.len());
        let scale = b.iter().fold(1f32, |m, v| m.max(v.abs()));
        a.iter()
            .zip(&b)
            .map(|(x, y)| (x - y).abs())
            .fold(0f32, f32::max)
            / scale
    }

    /// The default model's shapes, and odd widths that leave remainders after every 16-lane
    /// loop (LayerNorm over 40 and 24, head size 20 and 8, softmax over 5 and 17 keys).
    fn configs() -> Vec<MaeConfig> {
        vec![
            MaeConfig::compact_map(),
            MaeConfig {
                hidden_size: 40,
                num_attention_heads: 2,
                intermediate_size: 72,
                decoder_hidden_size: 24,
                decoder_num_attention_heads: 3,
                decoder_intermediate_size: 40,
                ..MaeConfig::tiny_test()
            },
        ]
    }

    /// Every elementwise level this CPU has runs the whole forward to candle's result; a level
    /// the CPU lacks is named as skipped.
    #[test]
    fn every_simd_level_matches_candle_ops_on_the_whole_forward() {
        for cfg in configs() {
            let model = random_model(&cfg);
            let l = cfg.num_patches();
            let x = Tensor::randn(
                0f32,
                1f32,
                (3, 3, cfg.image_size, cfg.image_size),
                &Device::Cpu,
            )
            .unwrap();
            let sets = vec![
                (0..l).collect::<Vec<_>>(),
                (0..l).step_by(4).collect(),
                vec![],
            ];
            let reference = model
                .clone()
                .with_kernels(Kernels::candle(Mode::Inference))
                .forward(&x, &sets)
                .unwrap();
            for (name, level) in Simd::all_levels() {
                let Some(simd) = level else {
                    eprintln!("forward: SKIPPED level {name}: this CPU lacks it");
                    continue;
                };
                let ours = model
                    .clone()
                    .with_kernels(Kernels::cpu_at(simd))
                    .forward(&x, &sets)
                    .unwrap();
                let d = max_rel_diff(&ours, &reference);
                assert!(
                    d < 2e-5,
                    "{name}, width {}: off by {d} of the range",
                    cfg.hidden_size
                );
            }
        }
    }

    /// A batch of images with different visible counts gives each image what it gets alone.
    #[test]
    fn a_batch_equals_single_calls_on_the_cpu_kernels() {
        for cfg in configs() {
            let model = random_model(&cfg);
            assert!(model.kernels().simd().is_some(), "CPU kernels not selected");
            let l = cfg.num_patches();
            let s = cfg.image_size;
            let x = Tensor::randn(0f32, 1f32, (4, 3, s, s), &Device::Cpu).unwrap();
            let sets = vec![
                (0..l).step_by(3).collect::<Vec<_>>(),
                (0..l).collect(),
                vec![l - 1],
                (1..l).step_by(2).collect(),
            ];
            let batch = model.forward(&x, &sets).unwrap();
            for (i, set) in sets.iter().enumerate() {
                let one = model
                    .forward(&x.narrow(0, i, 1).unwrap(), std::slice::from_ref(set))
                    .unwrap();
                let d = max_rel_diff(&batch.narrow(0, i, 1).unwrap(), &one);
                assert!(d < 1e-6, "image {i}: batch and single differ by {d}");
            }
        }
    }
}
