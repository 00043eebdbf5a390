//! Inference kernels for CPU f32 that candle's generic ops pay extra for (the README's
//! benchmark section gives the costs): a linear layer with the bias folded into the GEMM
//! (`dst = bias; dst += x * W^T`), and attention that reads q, k and v straight out of the
//! fused qkv matrix by stride and writes each head's output in place, so no head split,
//! transpose or `contiguous()` copy happens, and the (sequence, head) pairs run in parallel
//! with one single-threaded GEMM each (small GEMMs do not scale across threads). Training uses
//! candle's differentiable ops.

use super::gelu::exp_neg;
use super::layers::Span;
use candle_core::{CpuStorage, CustomOp1, CustomOp3, Layout, Shape};
use gemm::{gemm, Parallelism};
use rayon::prelude::*;

fn contiguous<'a>(s: &'a CpuStorage, l: &Layout, what: &str) -> candle_core::Result<&'a [f32]> {
    let data = match s {
        CpuStorage::F32(v) => v.as_slice(),
        _ => candle_core::bail!("{what}: f32 only"),
    };
    match l.contiguous_offsets() {
        Some((a, b)) => Ok(&data[a..b]),
        None => candle_core::bail!("{what}: needs a contiguous input"),
    }
}

/// `x (n, in) -> x W^T + b`, W in PyTorch's (out, in) layout, the GEMM split over `threads`.
pub struct LinearOp {
    pub threads: usize,
}

impl CustomOp3 for LinearOp {
    fn name(&self) -> &'static str {
        "mapmae-linear"
    }

    fn cpu_fwd(
        &self,
        xs: &CpuStorage,
        xl: &Layout,
        ws: &CpuStorage,
        wl: &Layout,
        bs: &CpuStorage,
        bl: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let (n, k) = xl.shape().dims2()?;
        let (out, k2) = wl.shape().dims2()?;
        if k != k2 || bl.shape().elem_count() != out {
            candle_core::bail!(
                "mapmae-linear: shapes ({n}, {k}) x ({out}, {k2})^T + ({})",
                bl.shape().elem_count()
            );
        }
        let x = contiguous(xs, xl, "linear input")?;
        let w = contiguous(ws, wl, "linear weight")?;
        let b = contiguous(bs, bl, "linear bias")?;
        let mut dst = Vec::with_capacity(n * out);
        for _ in 0..n {
            dst.extend_from_slice(b);
        }
        if n > 0 && k > 0 {
            // SAFETY: dst is (n, out) row-major, x is (n, k) row-major, and rhs[kk][j] =
            // w[j * k + kk]; every index stays inside the three buffers sized above.
            unsafe {
                gemm(
                    n,
                    out,
                    k,
                    dst.as_mut_ptr(),
                    1,
                    out as isize,
                    true,
                    x.as_ptr(),
                    1,
                    k as isize,
                    w.as_ptr(),
                    k as isize,
                    1,
                    1.0,
                    1.0,
                    false,
                    false,
                    false,
                    if self.threads > 1 {
                        Parallelism::Rayon(self.threads)
                    } else {
                        Parallelism::None
                    },
                )
            };
        }
        Ok((CpuStorage::F32(dst), Shape::from((n, out))))
    }
}

/// Scaled dot-product attention over a (tokens, 3 * width) qkv matrix.
pub struct AttentionOp {
    pub spans: Vec<Span>,
    pub heads: usize,
    pub head_dim: usize,
}

struct SendPtr(*mut f32);
// SAFETY: each (sequence, head) task writes a disjoint set of output elements (its rows of its
// head's columns), so sharing the base pointer across threads never aliases a write.
unsafe impl Send for SendPtr {}
unsafe impl Sync for SendPtr {}

impl SendPtr {
    fn get(&self) -> *mut f32 {
        self.0
    }
}

impl CustomOp1 for AttentionOp {
    fn name(&self) -> &'static str {
        "mapmae-attention"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> candle_core::Result<(CpuStorage, Shape)> {
        let (tokens, three_w) = l.shape().dims2()?;
        let (h, hd) = (self.heads, self.head_dim);
        let w = h * hd;
        if three_w != 3 * w {
            candle_core::bail!("mapmae-attention: qkv width {three_w} != 3 * {h} * {hd}");
        }
        if let Some(bad) = self.spans.iter().find(|sp| sp.offset + sp.len > tokens) {
            candle_core::bail!("mapmae-attention: span {bad:?} exceeds {tokens} tokens");
        }
        let qkv = contiguous(s, l, "attention input")?;
        let mut out = vec![0f32; tokens * w];
        let dst = SendPtr(out.as_mut_ptr());
        let scale = 1.0 / (hd as f32).sqrt();
        let tasks: Vec<(Span, usize)> = self
            .spans
            .iter()
            .flat_map(|&sp| (0..h).map(move |head| (sp, head)))
            .filter(|(sp, _)| sp.len > 0)
            .collect();
        tasks
            .par_iter()
            .for_each_init(Vec::new, |scores, &(sp, head)| {
                let len = sp.len;
                scores.clear();
                scores.resize(len * len, 0.0);
                let row = 3 * w;
                let base = sp.offset * row + head * hd;
                // SAFETY: q, k, v rows of this span lie inside qkv (checked above); scores is
                // len x len; the output block rows offset..offset+len, columns head*hd..+hd are
                // written by this task only.
                unsafe {
                    let q = qkv.as_ptr().add(base);
                    let k = qkv.as_ptr().add(base + w);
                    let v = qkv.as_ptr().add(base + 2 * w);
                    gemm(
                        len,
                        len,
                        hd,
                        scores.as_mut_ptr(),
                        1,
                        len as isize,
                        false,
                        q,
                        1,
                        row as isize,
                        k,
                        row as isize,
                        1,
                        0.0,
                        scale,
                        false,
                        false,
                        false,
                        Parallelism::None,
                    );
                    for r in scores.chunks_mut(len) {
                        let m = r.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                        let mut sum = 0.0;
                        for x in r.iter_mut() {
                            *x = exp_neg(*x - m);
                            sum += *x;
                        }
                        let inv = 1.0 / sum;
                        for x in r.iter_mut() {
                            *x *= inv;
                        }
                    }
                    let o = dst.get().add(sp.offset * w + head * hd);
                    gemm(
                        len,
                        hd,
                        len,
                        o,
                        1,
                        w as isize,
                        false,
                        scores.as_ptr(),
                        1,
                        len as isize,
                        v,
                        1,
                        row as isize,
                        0.0,
                        1.0,
                        false,
                        false,
                        false,
                        Parallelism::None,
                    );
                }
            });
        Ok((CpuStorage::F32(out), Shape::from((tokens, w))))
    }
}
