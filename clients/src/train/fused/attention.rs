//! Multi-head self-attention per sequence, forward and backward, reading q, k and v straight
//! out of the fused (tokens, 3w) projection by stride and writing each head's columns in place,
//! so no head is split out, transposed or copied. The softmax probabilities are kept from the
//! forward: at these sequence lengths (at most 197) they are a few MB, cheaper to keep than to
//! recompute.

use mapmae::model::layers::Span;
use mapmae::model::Simd;

use super::gemm::{product, Operand};
use super::kernels::softmax_backward;

/// Elements of the probabilities all `spans` need for `heads` heads.
pub fn probs_len(spans: &[Span], heads: usize) -> usize {
    spans.iter().map(|s| heads * s.len * s.len).sum()
}

/// `att = softmax(q k^T / sqrt(hd)) v` per sequence and head; `probs` keeps the softmax.
pub fn forward(
    qkv: &[f32],
    att: &mut [f32],
    probs: &mut [f32],
    spans: &[Span],
    heads: usize,
    simd: Simd,
) {
    let w = att.len() / spans_rows(spans).max(1);
    let hd = w / heads;
    let scale = 1.0 / (hd as f32).sqrt();
    let row = 3 * w;
    let mut at = 0;
    for s in spans {
        let n = s.len;
        for h in 0..heads {
            let p = &mut probs[at..at + n * n];
            at += n * n;
            let q = &qkv[s.offset * row + h * hd..];
            let k = &qkv[s.offset * row + w + h * hd..];
            let v = &qkv[s.offset * row + 2 * w + h * hd..];
            product(
                p,
                n,
                (n, n, hd),
                Operand::rows(q, row),
                Operand::transposed(k, row),
                scale,
                false,
            );
            simd.softmax_rows(p, n);
            let o = &mut att[s.offset * w + h * hd..];
            product(
                o,
                w,
                (n, hd, n),
                Operand::rows(p, n),
                Operand::rows(v, row),
                1.0,
                false,
            );
        }
    }
}

/// The gradient of [`forward`] with respect to `qkv`, written into `dqkv` (every element of the
/// spans' rows), from the gradient `datt` of its output. `scratch` grows to the largest n x n.
#[allow(clippy::too_many_arguments)]
pub fn backward(
    datt: &[f32],
    qkv: &[f32],
    probs: &[f32],
    dqkv: &mut [f32],
    scratch: &mut Vec<f32>,
    spans: &[Span],
    heads: usize,
    simd: Simd,
) {
    let w = datt.len() / spans_rows(spans).max(1);
    let hd = w / heads;
    let scale = 1.0 / (hd as f32).sqrt();
    let row = 3 * w;
    let mut at = 0;
    for s in spans {
        let n = s.len;
        if scratch.len() < n * n {
            scratch.resize(n * n, 0.0);
        }
        for h in 0..heads {
            let p = &probs[at..at + n * n];
            at += n * n;
            let base = s.offset * row + h * hd;
            let dout = &datt[s.offset * w + h * hd..];
            let ds = &mut scratch[..n * n];
            // dP = dO V^T, then dS = P * (dP - <dP, P>) in place.
            let v = &qkv[base + 2 * w..];
            product(
                ds,
                n,
                (n, n, hd),
                Operand::rows(dout, w),
                Operand::transposed(v, row),
                1.0,
                false,
            );
            softmax_backward(simd, ds, p, n);
            // dV = P^T dO.
            product(
                &mut dqkv[base + 2 * w..],
                row,
                (n, hd, n),
                Operand::transposed(p, n),
                Operand::rows(dout, w),
                1.0,
                false,
            );
            // dQ = dS K / sqrt(hd); dK = dS^T Q / sqrt(hd).
            let k = &qkv[base + w..];
            product(
                &mut dqkv[base..],
                row,
                (n, hd, n),
                Operand::rows(ds, n),
                Operand::rows(k, row),
                scale,
                false,
            );
            let q = &qkv[base..];
            product(
                &mut dqkv[base + w..],
                row,
                (n, hd, n),
                Operand::transposed(ds, n),
                Operand::rows(q, row),
                scale,
                false,
            );
        }
    }
}

fn spans_rows(spans: &[Span]) -> usize {
    spans.last().map_or(0, |s| s.offset + s.len)
}
