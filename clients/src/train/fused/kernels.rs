//! The elementwise passes of the fused training step, forward and backward, on row-major f32
//! buffers. Each is written once as an `#[inline(always)]` body and compiled per instruction-set
//! level by [`mapmae::simd_kernel!`], so the CPU's vector width is picked at run time, as the
//! inference kernels do. Reductions keep [`LANES`] independent accumulators so the compiler
//! may vectorise them (one float accumulator has to stay in order).

use mapmae::model::gelu::{exp_neg, gelu_and_grad};

const LANES: usize = 16;

#[inline(always)]
fn lane_sum2(a: &[f32], b: &[f32], f: impl Fn(f32, f32) -> f32) -> f32 {
    let mut acc = [0f32; LANES];
    let (ca, cb) = (a.chunks_exact(LANES), b.chunks_exact(LANES));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for i in 0..LANES {
            acc[i] += f(x[i], y[i]);
        }
    }
    let mut s: f32 = ra.iter().zip(rb).map(|(&x, &y)| f(x, y)).sum();
    for v in acc {
        s += v;
    }
    s
}

#[inline(always)]
fn ln_fwd_body(
    src: &[f32],
    h: &mut [f32],
    xhat: &mut [f32],
    rstd: &mut [f32],
    g: &[f32],
    b: &[f32],
    eps: f32,
) {
    let w = g.len();
    let inv = 1.0 / w as f32;
    for (((s, h), xh), r) in src
        .chunks_exact(w)
        .zip(h.chunks_exact_mut(w))
        .zip(xhat.chunks_exact_mut(w))
        .zip(rstd.iter_mut())
    {
        let mean = lane_sum2(s, s, |x, _| x) * inv;
        let var = lane_sum2(s, s, |x, _| (x - mean) * (x - mean)) * inv;
        let rs = 1.0 / (var + eps).sqrt();
        *r = rs;
        for ((((hv, xv), &x), &gv), &bv) in h.iter_mut().zip(xh.iter_mut()).zip(s).zip(g).zip(b) {
            let n = (x - mean) * rs;
            *xv = n;
            *hv = n * gv + bv;
        }
    }
}

#[inline(always)]
fn ln_bwd_body(
    dy: &[f32],
    xhat: &[f32],
    rstd: &[f32],
    g: &[f32],
    dx: &mut [f32],
    dg: &mut [f32],
    db: &mut [f32],
) {
    let w = g.len();
    let inv = 1.0 / w as f32;
    for (((d, xh), &rs), dxr) in dy
        .chunks_exact(w)
        .zip(xhat.chunks_exact(w))
        .zip(rstd)
        .zip(dx.chunks_exact_mut(w))
    {
        // dxhat = dy * g; dx = rstd * (dxhat - mean(dxhat) - xhat * mean(dxhat * xhat)).
        let mut a1 = [0f32; LANES];
        let mut a2 = [0f32; LANES];
        let (cd, cx, cg) = (
            d.chunks_exact(LANES),
            xh.chunks_exact(LANES),
            g.chunks_exact(LANES),
        );
        let (rd, rx, rg) = (cd.remainder(), cx.remainder(), cg.remainder());
        for ((dd, xx), gg) in cd.zip(cx).zip(cg) {
            for i in 0..LANES {
                let t = dd[i] * gg[i];
                a1[i] += t;
                a2[i] += t * xx[i];
            }
        }
        let (mut m1, mut m2) = (0f32, 0f32);
        for ((&dd, &xx), &gg) in rd.iter().zip(rx).zip(rg) {
            let t = dd * gg;
            m1 += t;
            m2 += t * xx;
        }
        for i in 0..LANES {
            m1 += a1[i];
            m2 += a2[i];
        }
        let (m1, m2) = (m1 * inv, m2 * inv);
        for (((((o, &dd), &xx), &gg), dgv), dbv) in dxr
            .iter_mut()
            .zip(d)
            .zip(xh)
            .zip(g)
            .zip(dg.iter_mut())
            .zip(db.iter_mut())
        {
            *o += rs * (dd * gg - m1 - xx * m2);
            *dgv += dd * xx;
            *dbv += dd;
        }
    }
}

#[inline(always)]
fn bias_gelu_fwd_body(a: &mut [f32], out: &mut [f32], bias: &[f32]) {
    // `a` becomes GELU'(a + bias): the backward needs only the derivative, and computing it
    // here, where erf and exp are evaluated anyway, saves evaluating them again there.
    let w = bias.len();
    for (ar, or) in a.chunks_exact_mut(w).zip(out.chunks_exact_mut(w)) {
        for ((x, o), &b) in ar.iter_mut().zip(or.iter_mut()).zip(bias) {
            let (g, dg) = gelu_and_grad(*x + b);
            *o = g;
            *x = dg;
        }
    }
}

#[inline(always)]
fn gelu_bwd_body(d: &mut [f32], dgelu: &[f32], db: &mut [f32]) {
    let w = db.len();
    for (dr, gr) in d.chunks_exact_mut(w).zip(dgelu.chunks_exact(w)) {
        for ((dv, &g), dbv) in dr.iter_mut().zip(gr).zip(db.iter_mut()) {
            let v = *dv * g;
            *dv = v;
            *dbv += v;
        }
    }
}

#[inline(always)]
fn colsum_body(src: &[f32], dst: &mut [f32]) {
    let w = dst.len();
    for r in src.chunks_exact(w) {
        for (d, &s) in dst.iter_mut().zip(r) {
            *d += s;
        }
    }
}

#[inline(always)]
fn bias_add_body(dst: &mut [f32], bias: &[f32]) {
    for r in dst.chunks_exact_mut(bias.len()) {
        for (d, &b) in r.iter_mut().zip(bias) {
            *d += b;
        }
    }
}

#[inline(always)]
fn softmax_bwd_body(dp: &mut [f32], p: &[f32], width: usize) {
    for (d, pr) in dp.chunks_exact_mut(width).zip(p.chunks_exact(width)) {
        let dot = lane_sum2(d, pr, |a, b| a * b);
        for (dv, &pv) in d.iter_mut().zip(pr) {
            *dv = pv * (*dv - dot);
        }
    }
}

#[inline(always)]
fn add_body(dst: &mut [f32], src: &[f32]) {
    for (d, &s) in dst.iter_mut().zip(src) {
        *d += s;
    }
}

/// Bias-corrected AdamW constants of one update, in the order the pass uses them.
#[derive(Debug, Clone, Copy)]
pub struct AdamStep {
    pub beta1: f32,
    pub beta2: f32,
    /// 1 / (1 - beta1^t), 1 / (1 - beta2^t).
    pub scale_m: f32,
    pub scale_v: f32,
    pub eps: f32,
    pub lr: f32,
    /// 1 - lr * weight_decay for decayed tensors, 1 for the others.
    pub decay: f32,
}

#[inline(always)]
fn adamw_body(p: &mut [f32], m: &mut [f32], v: &mut [f32], g: &[f32], s: AdamStep) {
    let (c1, c2) = (1.0 - s.beta1, 1.0 - s.beta2);
    for (((pv, mv), vv), &gv) in p.iter_mut().zip(m.iter_mut()).zip(v.iter_mut()).zip(g) {
        let mn = s.beta1 * *mv + c1 * gv;
        let vn = s.beta2 * *vv + c2 * gv * gv;
        *mv = mn;
        *vv = vn;
        let update = (mn * s.scale_m) / ((vn * s.scale_v).sqrt() + s.eps);
        *pv = *pv * s.decay - s.lr * update;
    }
}

/// ln(x) for finite x > 0, branch-free so it vectorises: x = 2^e m with m in [sqrt(1/2),
/// sqrt(2)), ln m by the atanh series in s = (m - 1) / (m + 1) to s^9 (|error| < 3e-8 on m).
#[inline(always)]
pub fn ln_pos(x: f32) -> f32 {
    let bits = x.to_bits();
    // Exponent relative to sqrt(1/2): subtracting its bits puts m in [sqrt(1/2), sqrt(2)).
    let off = bits.wrapping_sub(0x3f35_04f3);
    let e = (off as i32) >> 23;
    let m = f32::from_bits(bits.wrapping_sub((e as u32) << 23));
    let s = (m - 1.0) / (m + 1.0);
    let s2 = s * s;
    let series =
        s * (2.0 + s2 * (0.666_666_7 + s2 * (0.4 + s2 * (0.285_714_3 + s2 * 0.222_222_22))));
    e as f32 * std::f32::consts::LN_2 + series
}

/// [`class_nll_body`] on `LANES` pixels from `first`: the three interleaved slots are first
/// split into one array per slot, so every step after that runs across the lanes.
#[inline(always)]
#[allow(clippy::needless_range_loop, clippy::too_many_arguments)] // i indexes the lane arrays
fn class_nll_lanes(
    z: &[f32],
    prior: &[f32],
    target: &[u8],
    weights: &[f32; 3],
    scale: f32,
    dz: &mut [f32],
    first: usize,
    acc: &mut [f32; LANES],
) {
    let mut v = [[0f32; LANES]; 3];
    let z = &z[3 * first..3 * (first + LANES)];
    let pr = &prior[3 * first..3 * (first + LANES)];
    let t = &target[first..first + LANES];
    for i in 0..LANES {
        for c in 0..3 {
            v[c][i] = z[3 * i + c] + pr[3 * i + c];
        }
    }
    let mut g = [[0f32; LANES]; 3];
    for i in 0..LANES {
        let (a, b, c) = (v[0][i], v[1][i], v[2][i]);
        let m = if a > b { a } else { b };
        let m = if c > m { c } else { m };
        let (ea, eb, ec) = (exp_neg(a - m), exp_neg(b - m), exp_neg(c - m));
        let sum = ea + eb + ec;
        let inv = 1.0 / sum;
        let (t0, t1) = (t[i] == 0, t[i] == 1);
        let zt = if t0 {
            a
        } else if t1 {
            b
        } else {
            c
        };
        let w = if t0 {
            weights[0]
        } else if t1 {
            weights[1]
        } else {
            weights[2]
        };
        acc[i] += w * (ln_pos(sum) + m - zt);
        let ws = w * scale;
        g[0][i] = ws * (ea * inv - t0 as u8 as f32);
        g[1][i] = ws * (eb * inv - t1 as u8 as f32);
        g[2][i] = ws * (ec * inv - (!t0 && !t1) as u8 as f32);
    }
    let dz = &mut dz[3 * first..3 * (first + LANES)];
    for i in 0..LANES {
        for c in 0..3 {
            dz[3 * i + c] = g[c][i];
        }
    }
}

#[inline(always)]
fn class_nll_body(
    z: &[f32],
    prior: &[f32],
    target: &[u8],
    weights: &[f32; 3],
    scale: f32,
    dz: &mut [f32],
) -> f32 {
    // Per pixel: logits z + prior over 3 slots, target slot t, weight w_t; the NLL
    // -log softmax_t and its gradient w_t (softmax - onehot_t) * scale.
    let n = target.len();
    let mut acc = [0f32; LANES];
    let full = n - n % LANES;
    for first in (0..full).step_by(LANES) {
        class_nll_lanes(z, prior, target, weights, scale, dz, first, &mut acc);
    }
    let mut s: f32 = acc.iter().sum();
    if full < n {
        // The remainder through the same lane code, on zero-padded copies.
        let rest = n - full;
        let (mut zp, mut pp, mut tp, mut gp) = (
            [0f32; 3 * LANES],
            [0f32; 3 * LANES],
            [1u8; LANES],
            [0f32; 3 * LANES],
        );
        zp[..3 * rest].copy_from_slice(&z[3 * full..]);
        pp[..3 * rest].copy_from_slice(&prior[3 * full..]);
        tp[..rest].copy_from_slice(&target[full..]);
        let mut tail = [0f32; LANES];
        class_nll_lanes(&zp, &pp, &tp, weights, scale, &mut gp, 0, &mut tail);
        s += tail[..rest].iter().sum::<f32>();
        dz[3 * full..].copy_from_slice(&gp[..3 * rest]);
    }
    s
}

#[inline(always)]
#[allow(clippy::needless_range_loop)] // k = base + i indexes four arrays
fn weighted_sq_body(z: &[f32], t: &[f32], w: &[f32], scale: f32, dz: &mut [f32]) -> f32 {
    let mut acc = [0f32; LANES];
    let n = z.len();
    let full = n - n % LANES;
    for base in (0..full).step_by(LANES) {
        for i in 0..LANES {
            let k = base + i;
            let e = z[k] - t[k];
            acc[i] += w[k] * e * e;
            dz[k] = 2.0 * scale * w[k] * e;
        }
    }
    let mut s = 0f32;
    for k in full..n {
        let e = z[k] - t[k];
        s += w[k] * e * e;
        dz[k] = 2.0 * scale * w[k] * e;
    }
    for v in acc {
        s += v;
    }
    s
}

mapmae::simd_kernel!(
    /// LayerNorm forward of each row: `h = xhat * g + b`, keeping `xhat` and 1/std per row for
    /// the backward.
    pub fn ln_forward => ln_fwd_body(src: &[f32], h: &mut [f32], xhat: &mut [f32], rstd: &mut [f32], g: &[f32], b: &[f32], eps: f32)
);
mapmae::simd_kernel!(
    /// LayerNorm backward: `dx += dL/dx`, `dg += sum dy * xhat`, `db += sum dy` over the rows.
    pub fn ln_backward => ln_bwd_body(dy: &[f32], xhat: &[f32], rstd: &[f32], g: &[f32], dx: &mut [f32], dg: &mut [f32], db: &mut [f32])
);
mapmae::simd_kernel!(
    /// `out = GELU(a + bias)`, and `a := GELU'(a + bias)` for the backward.
    pub fn bias_gelu_forward => bias_gelu_fwd_body(a: &mut [f32], out: &mut [f32], bias: &[f32])
);
mapmae::simd_kernel!(
    /// `d *= dgelu` (the derivative [`bias_gelu_forward`] left) in place, and the bias
    /// gradient `db += sum over rows of d`.
    pub fn gelu_backward => gelu_bwd_body(d: &mut [f32], dgelu: &[f32], db: &mut [f32])
);
mapmae::simd_kernel!(
    /// `dst += sum over rows of src` (a bias gradient).
    pub fn colsum => colsum_body(src: &[f32], dst: &mut [f32])
);
mapmae::simd_kernel!(
    /// `dst[r] += bias` for every row.
    pub fn bias_add => bias_add_body(dst: &mut [f32], bias: &[f32])
);
mapmae::simd_kernel!(
    /// Softmax backward of each row of `width`: `dp := p * (dp - <dp, p>)`.
    pub fn softmax_backward => softmax_bwd_body(dp: &mut [f32], p: &[f32], width: usize)
);
mapmae::simd_kernel!(
    /// `dst += src`.
    pub fn add => add_body(dst: &mut [f32], src: &[f32])
);
mapmae::simd_kernel!(
    /// One AdamW update of `p` with gradient `g`, moments `m`, `v` updated in place.
    pub fn adamw => adamw_body(p: &mut [f32], m: &mut [f32], v: &mut [f32], g: &[f32], s: AdamStep)
);
mapmae::simd_kernel!(
    /// Weighted NLL of class-logit pixels (3 slots each, interleaved as the decoder writes
    /// them) plus `prior`, returning the sum of `w_t * nll` and writing its gradient times
    /// `scale` into `dz`.
    pub fn class_nll => class_nll_body(z: &[f32], prior: &[f32], target: &[u8], weights: &[f32; 3], scale: f32, dz: &mut [f32]) -> f32
);
mapmae::simd_kernel!(
    /// `sum w (z - t)^2`, writing its gradient times `scale` into `dz`.
    pub fn weighted_sq => weighted_sq_body(z: &[f32], t: &[f32], w: &[f32], scale: f32, dz: &mut [f32]) -> f32
);

#[cfg(test)]
mod tests {
    use super::*;
    use mapmae::model::gelu::gelu_one;
    use mapmae::model::Simd;

    fn each_level(check: impl Fn(Simd)) {
        for (name, level) in Simd::all_levels() {
            match level {
                Some(simd) => check(simd),
                None => eprintln!("fused kernels: SKIPPED level {name}: this CPU lacks it"),
            }
        }
    }

    #[test]
    fn ln_pos_matches_the_library_log() {
        for &x in &[
            1e-30f32,
            1e-7,
            0.3,
            std::f32::consts::FRAC_1_SQRT_2,
            0.707_106_9,
            1.0,
            1.5,
            2.0,
            3.0,
            1e6,
            3e38,
        ] {
            let want = (x as f64).ln();
            let got = ln_pos(x) as f64;
            assert!(
                (got - want).abs() < 2e-6 * want.abs().max(1.0),
                "ln {x}: {got} vs {want}"
            );
        }
    }

    /// The backward kernels against central differences of their forwards, in f64.
    #[test]
    fn layer_norm_and_gelu_backward_match_finite_differences() {
        each_level(|simd| {
            for w in [5usize, 17, 40] {
                let x: Vec<f32> = (0..2 * w).map(|i| (i as f32 * 0.77).sin() * 2.0).collect();
                let g: Vec<f32> = (0..w).map(|j| 0.5 + j as f32 * 0.03).collect();
                let b: Vec<f32> = (0..w).map(|j| j as f32 * -0.01).collect();
                let up: Vec<f32> = (0..2 * w).map(|i| (i as f32 * 0.31).cos()).collect();
                let f = |x: &[f32]| -> f64 {
                    let (mut h, mut xh, mut r) =
                        (vec![0f32; x.len()], vec![0f32; x.len()], vec![0f32; 2]);
                    ln_forward(simd, x, &mut h, &mut xh, &mut r, &g, &b, 1e-12);
                    h.iter().zip(&up).map(|(&a, &u)| a as f64 * u as f64).sum()
                };
                let (mut h, mut xh, mut r) = (vec![0f32; 2 * w], vec![0f32; 2 * w], vec![0f32; 2]);
                ln_forward(simd, &x, &mut h, &mut xh, &mut r, &g, &b, 1e-12);
                let (mut dx, mut dg, mut db) = (vec![0f32; 2 * w], vec![0f32; w], vec![0f32; w]);
                ln_backward(simd, &up, &xh, &r, &g, &mut dx, &mut dg, &mut db);
                for i in 0..2 * w {
                    let (mut a, mut c) = (x.clone(), x.clone());
                    a[i] += 1e-3;
                    c[i] -= 1e-3;
                    let num = (f(&a) - f(&c)) / 2e-3;
                    assert!(
                        (num - dx[i] as f64).abs() < 2e-3,
                        "{} w {w} dx[{i}]: {num} vs {}",
                        simd.name(),
                        dx[i]
                    );
                }
                let want_db: Vec<f32> = (0..w).map(|j| up[j] + up[w + j]).collect();
                for j in 0..w {
                    assert!((db[j] - want_db[j]).abs() < 1e-5);
                    let want = up[j] * xh[j] + up[w + j] * xh[w + j];
                    assert!((dg[j] - want).abs() < 1e-5);
                }
            }
            let a: Vec<f32> = (-300..300).map(|i| i as f32 * 0.02).collect();
            let bias = vec![0.1f32; a.len()];
            let (mut pre, mut act) = (a.clone(), vec![0f32; a.len()]);
            bias_gelu_forward(simd, &mut pre, &mut act, &bias);
            let mut d = vec![1f32; a.len()];
            let mut db = vec![0f32; a.len()];
            gelu_backward(simd, &mut d, &pre, &mut db);
            for (i, &x) in a.iter().enumerate() {
                let x = x + 0.1;
                assert!(
                    (act[i] - gelu_one(x)).abs() < 1e-6,
                    "{} gelu at {x}",
                    simd.name()
                );
                let num = (gelu_one(x + 1e-3) as f64 - gelu_one(x - 1e-3) as f64) / 2e-3;
                assert!(
                    (num - d[i] as f64).abs() < 1e-3,
                    "{} gelu' at {x}: {num} vs {}",
                    simd.name(),
                    d[i]
                );
                assert_eq!(db[i], d[i]);
            }
        });
    }

    #[test]
    fn softmax_backward_and_class_nll_match_finite_differences() {
        each_level(|simd| {
            let w = 19;
            let s: Vec<f32> = (0..w).map(|i| (i as f32 * 1.3).sin() * 3.0).collect();
            let up: Vec<f32> = (0..w).map(|i| (i as f32 * 0.4).cos()).collect();
            let soft = |s: &[f32]| -> Vec<f32> {
                let mut p = s.to_vec();
                simd.softmax_rows(&mut p, w);
                p
            };
            let mut dp = up.clone();
            softmax_backward(simd, &mut dp, &soft(&s), w);
            for i in 0..w {
                let (mut a, mut c) = (s.clone(), s.clone());
                a[i] += 1e-3;
                c[i] -= 1e-3;
                let f = |v: &[f32]| {
                    soft(v)
                        .iter()
                        .zip(&up)
                        .map(|(&p, &u)| p as f64 * u as f64)
                        .sum::<f64>()
                };
                let num = (f(&a) - f(&c)) / 2e-3;
                assert!((num - dp[i] as f64).abs() < 1e-3, "{} ds[{i}]", simd.name());
            }
            // 21 pixels (a 16-lane body and a remainder), every target slot.
            let n = 21;
            let z: Vec<f32> = (0..3 * n).map(|i| (i as f32 * 0.9).sin() * 4.0).collect();
            let prior: Vec<f32> = (0..3 * n)
                .map(|i| if i % 5 == 0 { 2.0 } else { 0.0 })
                .collect();
            let t: Vec<u8> = (0..n).map(|k| (k % 3) as u8).collect();
            let wts = [3.0f32, 1.0, 0.5];
            let mut dz = vec![0f32; 3 * n];
            let total = class_nll(simd, &z, &prior, &t, &wts, 1.0, &mut dz);
            let reference = |z: &[f32]| -> f64 {
                (0..n)
                    .map(|k| {
                        let v: Vec<f64> = (0..3)
                            .map(|c| (z[3 * k + c] + prior[3 * k + c]) as f64)
                            .collect();
                        let m = v.iter().cloned().fold(f64::MIN, f64::max);
                        let lse = m + v.iter().map(|x| (x - m).exp()).sum::<f64>().ln();
                        wts[t[k] as usize] as f64 * (lse - v[t[k] as usize])
                    })
                    .sum()
            };
            assert!(
                (total as f64 - reference(&z)).abs() < 1e-4,
                "{} nll {total}",
                simd.name()
            );
            for i in 0..3 * n {
                let (mut a, mut c) = (z.clone(), z.clone());
                a[i] += 1e-3;
                c[i] -= 1e-3;
                let num = (reference(&a) - reference(&c)) / 2e-3;
                assert!(
                    (num - dz[i] as f64).abs() < 1e-3,
                    "{} dz[{i}]: {num} vs {}",
                    simd.name(),
                    dz[i]
                );
            }
        });
    }
}
