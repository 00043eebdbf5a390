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

/// Below this many multiply-adds a GEMM runs on one thread: waking a second thread and packing
/// for it costs more than that thread saves. Measured on the default model at batch 1 (every
/// GEMM 10-20 M multiply-adds, 0.1-0.3 ms): splitting them made the whole forward slower on 2
/// threads than on 1 (9.2 against 7.0 ms at 196 visible, on a 2-core AVX-512 Xeon), while at batch 8 the same GEMMs,
/// eight times larger, gain from the split.
const PARALLEL_MACS: usize = 1 << 25;

fn parallelism(threads: usize, macs: usize) -> Parallelism {
    if threads > 1 && macs >= PARALLEL_MACS {
        Parallelism::Rayon(threads)
    } else {
        Parallelism::None
    }
}

/// Token rows up to which a GEMM against a large weight matrix writes its result column-major.
/// gemm then reads PyTorch's (out, in) weights in place: with a row-major result it transposes
/// the problem and re-packs the whole weight matrix on every call, which at batch 1 of ViT-L
/// was a third of the forward (1.2 GB packed per forward, little arithmetic per packed byte).
/// The result is transposed back while it is still in cache.
const STREAM_ROWS: usize = 256;

/// Weight matrices from this many elements up are worth that detour; smaller ones pack in
/// less time than the transpose back takes.
const STREAM_WEIGHTS: usize = 1 << 20;

fn streams_weights((n, k, out): (usize, usize, usize)) -> bool {
    n <= STREAM_ROWS && k * out >= STREAM_WEIGHTS
}

/// `dst (n, out) += x (n, k) W^T`, W in PyTorch's (out, in) layout.
pub(crate) fn matmul_nt_acc(
    dst: &mut [f32],
    x: &[f32],
    w: &[f32],
    dims: (usize, usize, usize),
    threads: usize,
) {
    matmul_nt_acc_with(dst, x, w, dims, threads, streams_weights(dims))
}

fn matmul_nt_acc_with(
    dst: &mut [f32],
    x: &[f32],
    w: &[f32],
    dims: (usize, usize, usize),
    threads: usize,
    stream: bool,
) {
    let (n, _, out) = dims;
    assert_eq!(dst.len(), n * out, "matmul_nt_acc: output does not fit");
    if stream {
        let cm = matmul_nt_colmajor(x, w, dims, threads);
        transpose_rows(&cm, dst, (n, out), true);
    } else {
        // SAFETY: dst holds n * out initialised elements (checked above).
        unsafe {
            gemm_nt(
                dst.as_mut_ptr(),
                (1, out as isize),
                x,
                w,
                dims,
                true,
                threads,
            )
        }
    }
}

/// `x (n, k) W^T` into a new (n, out) buffer. The buffer is never zero-filled: the GEMM writes
/// every element without reading it, and the fill cost as much as a small layer's bias pass.
pub(crate) fn matmul_nt(
    x: &[f32],
    w: &[f32],
    dims: (usize, usize, usize),
    threads: usize,
) -> Vec<f32> {
    matmul_nt_with(x, w, dims, threads, streams_weights(dims))
}

fn matmul_nt_with(
    x: &[f32],
    w: &[f32],
    dims: (usize, usize, usize),
    threads: usize,
    stream: bool,
) -> Vec<f32> {
    let (n, k, out) = dims;
    if k == 0 {
        return vec![0.0; n * out];
    }
    if stream {
        let cm = matmul_nt_colmajor(x, w, dims, threads);
        let mut dst = vec![0f32; n * out];
        transpose_rows(&cm, &mut dst, (n, out), false);
        return dst;
    }
    let mut dst = Vec::with_capacity(n * out);
    // SAFETY: the capacity holds n * out elements; with k > 0 and no accumulation the GEMM
    // writes each of them exactly once without reading it, so all are initialised before
    // `set_len`.
    unsafe {
        gemm_nt(
            dst.as_mut_ptr(),
            (1, out as isize),
            x,
            w,
            dims,
            false,
            threads,
        );
        dst.set_len(n * out);
    }
    dst
}

/// `x W^T` as a column-major (n, out) buffer: element (i, j) at `j * n + i`.
fn matmul_nt_colmajor(
    x: &[f32],
    w: &[f32],
    (n, k, out): (usize, usize, usize),
    threads: usize,
) -> Vec<f32> {
    let mut cm = vec![0f32; n * out];
    // SAFETY: cm holds n * out elements, addressed column-major (column stride n, row
    // stride 1).
    unsafe {
        gemm_nt(
            cm.as_mut_ptr(),
            (n as isize, 1),
            x,
            w,
            (n, k, out),
            false,
            threads,
        )
    };
    cm
}

/// Row-major `dst (n, out)` from column-major `cm`, added to `dst` with `add`. Tiles of
/// `TILE` columns keep the column-major reads inside L1.
fn transpose_rows(cm: &[f32], dst: &mut [f32], (n, out): (usize, usize), add: bool) {
    const TILE: usize = 32;
    let rows_per_task = (16 * 1024 / out.max(1)).max(1);
    dst.par_chunks_mut(rows_per_task * out)
        .enumerate()
        .for_each(|(t, block)| {
            let i0 = t * rows_per_task;
            for j0 in (0..out).step_by(TILE) {
                let j1 = (j0 + TILE).min(out);
                for (r, row) in block.chunks_exact_mut(out).enumerate() {
                    let i = i0 + r;
                    for (j, d) in (j0..j1).zip(&mut row[j0..j1]) {
                        let v = cm[j * n + i];
                        *d = if add { *d + v } else { v };
                    }
                }
            }
        });
}

/// `dst (n, out) (+)= x W^T` with `dst` addressed by (column stride, row stride): (1, out) is
/// row-major, (n, 1) column-major.
///
/// # Safety
/// `dst` must be valid for writes of n * out elements at those strides (and reads too when
/// `accumulate`).
unsafe fn gemm_nt(
    dst: *mut f32,
    (dst_cs, dst_rs): (isize, isize),
    x: &[f32],
    w: &[f32],
    (n, k, out): (usize, usize, usize),
    accumulate: bool,
    threads: usize,
) {
    assert!(
        x.len() == n * k && w.len() == out * k,
        "matmul: buffers do not fit ({n}, {k}) x ({out}, {k})^T"
    );
    if n == 0 || out == 0 || k == 0 {
        return;
    }
    // SAFETY: dst is (n, out) at the given strides (the caller's contract), x is (n, k)
    // row-major and rhs[kk][j] = w[j * k + kk]; the lengths were checked above.
    unsafe {
        gemm(
            n,
            out,
            k,
            dst,
            dst_cs,
            dst_rs,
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Both ways of running a linear layer's GEMM (packed weights with a row-major result, and
    /// weights read in place with a column-major result turned back) give the naive product,
    /// fresh and accumulated, at sizes with remainders and on 1 and 2 threads.
    #[test]
    fn both_gemm_orientations_match_the_naive_product() {
        for (n, k, out) in [(1, 3, 5), (50, 64, 96), (197, 40, 33)] {
            let x: Vec<f32> = (0..n * k)
                .map(|i| ((i * 7 % 13) as f32 - 6.0) * 0.1)
                .collect();
            let w: Vec<f32> = (0..out * k)
                .map(|i| ((i * 5 % 11) as f32 - 5.0) * 0.1)
                .collect();
            let base: Vec<f32> = (0..n * out).map(|i| (i % 3) as f32).collect();
            let mut want = vec![0f32; n * out];
            for i in 0..n {
                for j in 0..out {
                    want[i * out + j] = (0..k).map(|kk| x[i * k + kk] * w[j * k + kk]).sum();
                }
            }
            for threads in [1, 2] {
                for stream in [false, true] {
                    let got = matmul_nt_with(&x, &w, (n, k, out), threads, stream);
                    let mut acc = base.clone();
                    matmul_nt_acc_with(&mut acc, &x, &w, (n, k, out), threads, stream);
                    for i in 0..n * out {
                        let tag =
                            format!("({n}, {k}, {out}) threads {threads} stream {stream} at {i}");
                        assert!(
                            (got[i] - want[i]).abs() < 1e-4,
                            "{tag}: {} vs {}",
                            got[i],
                            want[i]
                        );
                        assert!(
                            (acc[i] - base[i] - want[i]).abs() < 1e-4,
                            "{tag}: accumulated"
                        );
                    }
                }
            }
        }
    }
}
