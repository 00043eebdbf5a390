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
use super::kernels::{attention, matmul_nt};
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
        let mut dst = vec![0f32; n * out];
        matmul_nt(&mut dst, x, w, (n, k, out), false, self.threads);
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
        matmul_nt(acc, x, w, (n, k, out), true, self.threads);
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
