//! The matrix kernels of the CPU inference forward, on plain row-major f32 buffers: a linear
//! layer as one GEMM against PyTorch's (out, in) weight read by stride (no transposed copy),
//! and attention that reads q, k and v straight out of the fused qkv matrix by stride and
//! writes each head's output in place, so no head split, transpose or copy happens.
//!
//! Attention runs one task per (sequence, head, block of query rows), each with single-threaded
//! GEMMs: the GEMMs are too small to split across threads, and cutting the query rows into
//! blocks gives enough equal tasks to keep every thread busy even at batch 1 with 3 heads.

use super::layers::Span;
use super::simd::Simd;
use gemm::{gemm, Parallelism};
use rayon::prelude::*;

/// Query rows per attention task: big enough for the GEMM microkernel, small enough that a
/// 197-token sequence splits into 4 tasks per head.
const QUERY_BLOCK: usize = 64;

/// Below this many multiply-adds a GEMM runs on one thread: rayon's fork-join costs more than
/// the second core saves.
const PARALLEL_MACS: usize = 1 << 20;

fn parallelism(threads: usize, macs: usize) -> Parallelism {
    if threads > 1 && macs >= PARALLEL_MACS {
        Parallelism::Rayon(threads)
    } else {
        Parallelism::None
    }
}

/// `dst (n, out) = x (n, k) W^T`, or `dst += x W^T` with `accumulate`; W in PyTorch's
/// (out, in) layout.
pub(crate) fn matmul_nt(
    dst: &mut [f32],
    x: &[f32],
    w: &[f32],
    (n, k, out): (usize, usize, usize),
    accumulate: bool,
    threads: usize,
) {
    assert!(
        dst.len() == n * out && x.len() == n * k && w.len() == out * k,
        "matmul_nt: buffers do not fit ({n}, {k}) x ({out}, {k})^T"
    );
    if n == 0 || out == 0 {
        return;
    }
    if k == 0 {
        if !accumulate {
            dst.fill(0.0);
        }
        return;
    }
    // SAFETY: dst is (n, out) row-major, x is (n, k) row-major and rhs[kk][j] = w[j * k + kk];
    // the lengths were checked above, so every index stays inside the three buffers.
    unsafe {
        gemm(
            n,
            out,
            k,
            dst.as_mut_ptr(),
            1,
            out as isize,
            accumulate,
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
            parallelism(threads, n * k * out),
        )
    };
}

struct SendPtr(*mut f32);
// SAFETY: each attention task writes a disjoint set of output elements (its query rows of its
// head's columns), so sharing the base pointer across threads never aliases a write.
unsafe impl Send for SendPtr {}
unsafe impl Sync for SendPtr {}

impl SendPtr {
    fn get(&self) -> *mut f32 {
        self.0
    }
}

/// One attention task: `rows` query rows starting `first` rows into sequence `span`.
#[derive(Clone, Copy)]
struct Task {
    span: Span,
    head: usize,
    first: usize,
    rows: usize,
}

/// Scaled dot-product attention over a (tokens, 3 * width) qkv matrix into `out`
/// (tokens, width); `spans` partition the rows into sequences.
pub(crate) fn attention(
    qkv: &[f32],
    out: &mut [f32],
    spans: &[Span],
    (heads, head_dim): (usize, usize),
    simd: Simd,
) {
    let w = heads * head_dim;
    let row = 3 * w;
    let tokens = out.len() / w.max(1);
    assert!(
        qkv.len() == tokens * row && out.len() == tokens * w,
        "attention: qkv {} and output {} do not fit width {w}",
        qkv.len(),
        out.len()
    );
    assert!(
        spans.iter().all(|s| s.offset + s.len <= tokens),
        "attention: a span exceeds {tokens} tokens"
    );
    let dst = SendPtr(out.as_mut_ptr());
    let scale = 1.0 / (head_dim as f32).sqrt();
    let mut tasks = Vec::new();
    for &span in spans.iter().filter(|s| s.len > 0) {
        let blocks = span.len.div_ceil(QUERY_BLOCK);
        let per = span.len.div_ceil(blocks);
        for head in 0..heads {
            for first in (0..span.len).step_by(per) {
                tasks.push(Task {
                    span,
                    head,
                    first,
                    rows: per.min(span.len - first),
                });
            }
        }
    }
    tasks
        .par_iter()
        .for_each_init(Vec::new, |scores: &mut Vec<f32>, t| {
            let len = t.span.len;
            scores.clear();
            scores.resize(t.rows * len, 0.0);
            let base = t.span.offset * row + t.head * head_dim;
            // SAFETY: the q, k and v rows of this span lie inside qkv (checked above); scores is
            // rows x len; the output block (this task's query rows, columns head*hd..+hd) is
            // written by this task only.
            unsafe {
                let q = qkv.as_ptr().add(base + t.first * row);
                let k = qkv.as_ptr().add(base + w);
                let v = qkv.as_ptr().add(base + 2 * w);
                gemm(
                    t.rows,
                    len,
                    head_dim,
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
                simd.softmax_rows(scores, len);
                let o = dst
                    .get()
                    .add((t.span.offset + t.first) * w + t.head * head_dim);
                gemm(
                    t.rows,
                    head_dim,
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
}
