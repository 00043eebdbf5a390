//! One pre-norm ViT layer, forward with the activations its backward needs and the backward
//! itself, on the (tokens, width) residual stream of one shard. Every buffer is reused from
//! step to step and only grows, so a step allocates nothing once the largest batch has been
//! seen (fresh pages cost a tenth of a step in the op-by-op trainer).

use mapmae::model::layers::Span;
use mapmae::model::Simd;

use super::attention;
use super::gemm;
use super::kernels::{bias_add, bias_gelu_forward, colsum, gelu_backward, ln_backward, ln_forward};
use super::layout::{BlockAt, Lin, Norm};

/// `buf[..n]`, growing the buffer when it is shorter; what lies beyond an earlier, longer use
/// is left as it was, so every caller writes before it reads.
pub fn grown(buf: &mut Vec<f32>, n: usize) -> &mut [f32] {
    if buf.len() < n {
        buf.resize(n, 0.0);
    }
    &mut buf[..n]
}

/// A LayerNorm's saved forward: normalised rows, 1/std per row, and the output.
#[derive(Default)]
pub struct NormActs {
    pub xhat: Vec<f32>,
    pub rstd: Vec<f32>,
    pub out: Vec<f32>,
}

impl NormActs {
    pub fn forward(&mut self, simd: Simd, p: &[f32], at: Norm, x: &[f32], eps: f32) {
        let rows = x.len() / at.dim;
        let (g, b) = (&p[at.g..at.g + at.dim], &p[at.b..at.b + at.dim]);
        ln_forward(
            simd,
            x,
            grown(&mut self.out, x.len()),
            grown(&mut self.xhat, x.len()),
            grown(&mut self.rstd, rows),
            g,
            b,
            eps,
        );
    }

    /// `dx += dL/dx` from `dy`, the gain and bias gradients into `grads`.
    pub fn backward(
        &self,
        simd: Simd,
        p: &[f32],
        grads: &mut [f32],
        at: Norm,
        dy: &[f32],
        dx: &mut [f32],
    ) {
        let n = dy.len();
        let rows = n / at.dim;
        let (dg, db) = two_mut(grads, at.g, at.b, at.dim);
        ln_backward(
            simd,
            dy,
            &self.xhat[..n],
            &self.rstd[..rows],
            &p[at.g..at.g + at.dim],
            dx,
            dg,
            db,
        );
    }

    pub fn output(&self, n: usize) -> &[f32] {
        &self.out[..n]
    }
}

/// Two disjoint `len`-long windows of one buffer, at `a` and `b`.
pub fn two_mut(buf: &mut [f32], a: usize, b: usize, len: usize) -> (&mut [f32], &mut [f32]) {
    assert!(a + len <= b || b + len <= a, "two_mut: windows overlap");
    if a < b {
        let (lo, hi) = buf.split_at_mut(b);
        (&mut lo[a..a + len], &mut hi[..len])
    } else {
        let (lo, hi) = buf.split_at_mut(a);
        let (bw, aw) = (&mut lo[b..b + len], &mut hi[..len]);
        (aw, bw)
    }
}

/// `y = x W^T + b` for `n` rows.
pub fn linear(simd: Simd, p: &[f32], at: Lin, x: &[f32], y: &mut [f32]) {
    let n = x.len() / at.inp;
    gemm::forward(
        y,
        x,
        &p[at.w..at.w + at.out * at.inp],
        (n, at.inp, at.out),
        false,
    );
    bias_add(simd, y, &p[at.b..at.b + at.out]);
}

/// The weight and bias gradients of a linear layer from its input `x` and output gradient
/// `dy`, and `dx = dy W` when asked for.
pub fn linear_backward(
    simd: Simd,
    p: &[f32],
    grads: &mut [f32],
    at: Lin,
    x: &[f32],
    dy: &[f32],
    dx: Option<&mut [f32]>,
) {
    let n = dy.len() / at.out;
    let dims = (n, at.inp, at.out);
    gemm::weight_grad(&mut grads[at.w..at.w + at.out * at.inp], dy, x, dims);
    colsum(simd, dy, &mut grads[at.b..at.b + at.out]);
    if let Some(dx) = dx {
        gemm::input_grad(dx, dy, &p[at.w..at.w + at.out * at.inp], dims, false);
    }
}

/// What one layer's backward needs from its forward.
#[derive(Default)]
pub struct BlockActs {
    norm1: NormActs,
    qkv: Vec<f32>,
    probs: Vec<f32>,
    att: Vec<f32>,
    norm2: NormActs,
    /// GELU' at fc1's output plus bias.
    dgelu: Vec<f32>,
    act: Vec<f32>,
}

/// Scratch of the backward pass, shared by every layer of a shard.
#[derive(Default)]
pub struct Scratch {
    dh: Vec<f32>,
    dmid: Vec<f32>,
    dqkv: Vec<f32>,
    datt: Vec<f32>,
    dscores: Vec<f32>,
}

impl BlockActs {
    /// The layer on the residual stream `x` (tokens, width), in place.
    pub fn forward(
        &mut self,
        simd: Simd,
        p: &[f32],
        at: &BlockAt,
        x: &mut [f32],
        spans: &[Span],
        eps: f32,
    ) {
        let (w, f) = (at.width(), at.mlp());
        let n = x.len() / w;
        self.norm1.forward(simd, p, at.norm1, x, eps);
        let qkv = grown(&mut self.qkv, n * 3 * w);
        linear(simd, p, at.qkv, self.norm1.output(n * w), qkv);
        let probs = grown(&mut self.probs, attention::probs_len(spans, at.heads));
        let att = grown(&mut self.att, n * w);
        attention::forward(qkv, att, probs, spans, at.heads, simd);
        gemm::forward(x, att, &p[at.out.w..at.out.w + w * w], (n, w, w), true);
        bias_add(simd, x, &p[at.out.b..at.out.b + w]);
        self.norm2.forward(simd, p, at.norm2, x, eps);
        let dgelu = grown(&mut self.dgelu, n * f);
        gemm::forward(
            dgelu,
            self.norm2.output(n * w),
            &p[at.fc1.w..at.fc1.w + f * w],
            (n, w, f),
            false,
        );
        let act = grown(&mut self.act, n * f);
        bias_gelu_forward(simd, dgelu, act, &p[at.fc1.b..at.fc1.b + f]);
        gemm::forward(x, act, &p[at.fc2.w..at.fc2.w + w * f], (n, f, w), true);
        bias_add(simd, x, &p[at.fc2.b..at.fc2.b + w]);
    }

    /// From `dx`, the gradient of the layer's output, to the gradient of its input (in place),
    /// with the layer's parameter gradients added into `grads`.
    #[allow(clippy::too_many_arguments)]
    pub fn backward(
        &self,
        simd: Simd,
        p: &[f32],
        grads: &mut [f32],
        at: &BlockAt,
        dx: &mut [f32],
        spans: &[Span],
        s: &mut Scratch,
    ) {
        let (w, f) = (at.width(), at.mlp());
        let n = dx.len() / w;
        // MLP: x += GELU(norm2(x) W1^T + b1) W2^T + b2.
        let dmid = grown(&mut s.dmid, n * f);
        linear_backward(simd, p, grads, at.fc2, &self.act[..n * f], dx, Some(dmid));
        gelu_backward(
            simd,
            dmid,
            &self.dgelu[..n * f],
            &mut grads[at.fc1.b..at.fc1.b + f],
        );
        let dh = grown(&mut s.dh, n * w);
        gemm::weight_grad(
            &mut grads[at.fc1.w..at.fc1.w + f * w],
            dmid,
            self.norm2.output(n * w),
            (n, w, f),
        );
        gemm::input_grad(dh, dmid, &p[at.fc1.w..at.fc1.w + f * w], (n, w, f), false);
        self.norm2.backward(simd, p, grads, at.norm2, dh, dx);
        // Attention: x += attention(norm1(x) Wqkv^T + bqkv) Wo^T + bo.
        let datt = grown(&mut s.datt, n * w);
        linear_backward(simd, p, grads, at.out, &self.att[..n * w], dx, Some(datt));
        let dqkv = grown(&mut s.dqkv, n * 3 * w);
        attention::backward(
            datt,
            &self.qkv[..n * 3 * w],
            &self.probs,
            dqkv,
            &mut s.dscores,
            spans,
            at.heads,
            simd,
        );
        let dh = grown(&mut s.dh, n * w);
        linear_backward(
            simd,
            p,
            grads,
            at.qkv,
            self.norm1.output(n * w),
            dqkv,
            Some(dh),
        );
        self.norm1.backward(simd, p, grads, at.norm1, dh, dx);
    }
}
