//! The elementwise kernels of the CPU forward (bias + GELU, softmax, LayerNorm), each compiled
//! three times from one generic body: for the baseline target, for AVX2+FMA and for AVX-512.
//! [`Simd::detect`] picks the widest level the CPU has once, when a model is built, so a forward
//! never re-checks features and a CPU without AVX-512 keeps the AVX2 code.
//!
//! The bodies are written so the compiler vectorises them at every level: no branches inside
//! the loops, and sums and maxima kept in [`LANES`] independent accumulators (a float sum in
//! one accumulator has to stay in order and cannot be vectorised).

use super::gelu::{exp_neg, gelu_one};

/// Accumulators per reduction: one AVX-512 register of f32, two AVX2 ones.
const LANES: usize = 16;

/// An instruction-set level the kernels run at. Only [`Simd::detect`] and [`Simd::available`]
/// can name a level above the baseline, and both check the CPU first, so holding such a value
/// proves the CPU has its features.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Simd(Level);

/// The levels themselves, public only so that [`simd_kernel!`](crate::simd_kernel) can
/// dispatch on them from other crates; a `Level` cannot be turned back into a [`Simd`].
#[doc(hidden)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    Baseline,
    #[cfg(target_arch = "x86_64")]
    Avx2Fma,
    #[cfg(target_arch = "x86_64")]
    Avx512,
}

#[cfg(target_arch = "x86_64")]
fn has_avx2_fma() -> bool {
    std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")
}

#[cfg(target_arch = "x86_64")]
fn has_avx512() -> bool {
    has_avx2_fma()
        && std::is_x86_feature_detected!("avx512f")
        && std::is_x86_feature_detected!("avx512bw")
        && std::is_x86_feature_detected!("avx512dq")
        && std::is_x86_feature_detected!("avx512vl")
}

impl Simd {
    /// What the compile target guarantees; always safe to run.
    pub const BASELINE: Simd = Simd(Level::Baseline);

    /// The widest level this CPU supports.
    pub fn detect() -> Simd {
        Simd::available().pop().unwrap_or(Simd::BASELINE)
    }

    /// Every level this CPU can run, narrowest first (the baseline always).
    pub fn available() -> Vec<Simd> {
        #[allow(unused_mut)]
        let mut v = vec![Simd::BASELINE];
        #[cfg(target_arch = "x86_64")]
        {
            if has_avx2_fma() {
                v.push(Simd(Level::Avx2Fma));
            }
            if has_avx512() {
                v.push(Simd(Level::Avx512));
            }
        }
        v
    }

    /// Every level this build knows, by name, with whether this CPU can run it: what a test
    /// reports as skipped instead of silently passing.
    pub fn all_levels() -> Vec<(&'static str, Option<Simd>)> {
        let have = Simd::available();
        let mut v = vec![("baseline", Some(Simd::BASELINE))];
        #[cfg(target_arch = "x86_64")]
        {
            let avx2 = Simd(Level::Avx2Fma);
            let avx512 = Simd(Level::Avx512);
            v.push(("avx2+fma", have.contains(&avx2).then_some(avx2)));
            v.push(("avx512f/bw/dq/vl", have.contains(&avx512).then_some(avx512)));
        }
        let _ = have;
        v
    }

    #[doc(hidden)]
    pub fn level(self) -> Level {
        self.0
    }

    pub fn name(self) -> &'static str {
        match self.0 {
            Level::Baseline => "baseline",
            #[cfg(target_arch = "x86_64")]
            Level::Avx2Fma => "avx2+fma",
            #[cfg(target_arch = "x86_64")]
            Level::Avx512 => "avx512",
        }
    }
}

/// Defines `fn $name(simd: Simd, args..)` that runs one generic body at the level `simd` names:
/// the body is compiled three times (baseline, AVX2+FMA, AVX-512) and the match picks one, so a
/// kernel is written once and still vectorised at the CPU's width. Exported for the trainer's
/// kernels, which live with the trainer. The body must be `#[inline(always)]`, so that it is
/// compiled inside each level's function rather than called at the baseline level.
#[macro_export]
macro_rules! simd_kernel {
    ($(#[$doc:meta])* $vis:vis fn $name:ident => $body:ident ($($arg:ident: $ty:ty),*) $(-> $ret:ty)?) => {
        $(#[$doc])*
        #[allow(clippy::too_many_arguments)]
        $vis fn $name(simd: $crate::model::Simd, $($arg: $ty),*) $(-> $ret)? {
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx2,fma")]
            #[allow(clippy::too_many_arguments)]
            unsafe fn avx2($($arg: $ty),*) $(-> $ret)? {
                $body($($arg),*)
            }
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx2,fma,avx512f,avx512bw,avx512dq,avx512vl")]
            #[allow(clippy::too_many_arguments)]
            unsafe fn avx512($($arg: $ty),*) $(-> $ret)? {
                $body($($arg),*)
            }
            match simd.level() {
                $crate::model::simd::Level::Baseline => $body($($arg),*),
                // SAFETY: a `Simd` naming these levels is only built after the CPU check.
                #[cfg(target_arch = "x86_64")]
                $crate::model::simd::Level::Avx2Fma => unsafe { avx2($($arg),*) },
                #[cfg(target_arch = "x86_64")]
                $crate::model::simd::Level::Avx512 => unsafe { avx512($($arg),*) },
            }
        }
    };
}

/// A `Simd` method over a [`simd_kernel!`](crate::simd_kernel) function.
macro_rules! leveled {
    ($(#[$doc:meta])* $name:ident => $body:ident ($($arg:ident: $ty:ty),*)) => {
        impl Simd {
            $(#[$doc])*
            pub fn $name(self, $($arg: $ty),*) {
                crate::simd_kernel!(fn run => $body($($arg: $ty),*));
                run(self, $($arg),*)
            }
        }
    };
}

leveled!(
    /// `dst[r][j] = GELU(dst[r][j] + bias[j])` over whole rows of `bias.len()`.
    bias_gelu => bias_gelu_body(dst: &mut [f32], bias: &[f32])
);
leveled!(
    /// `dst[r][j] += bias[j]` over whole rows of `bias.len()`.
    bias_add => bias_add_body(dst: &mut [f32], bias: &[f32])
);
leveled!(
    /// GELU of `src` into `dst` (same length).
    gelu_into => gelu_body(src: &[f32], dst: &mut [f32])
);
leveled!(
    /// In-place softmax of each row of `width` in `rows`.
    softmax_rows => softmax_body(rows: &mut [f32], width: usize)
);
leveled!(
    /// LayerNorm of each row of `weight.len()` from `src` into `dst`: (x - mean) / sqrt(var +
    /// eps) * weight + bias, with the biased variance as PyTorch computes it.
    layer_norm_rows => layer_norm_body(src: &[f32], dst: &mut [f32], weight: &[f32], bias: &[f32], eps: f32)
);

#[inline(always)]
fn bias_gelu_body(dst: &mut [f32], bias: &[f32]) {
    for row in dst.chunks_exact_mut(bias.len()) {
        for (d, &b) in row.iter_mut().zip(bias) {
            *d = gelu_one(*d + b);
        }
    }
}

#[inline(always)]
fn bias_add_body(dst: &mut [f32], bias: &[f32]) {
    for row in dst.chunks_exact_mut(bias.len()) {
        for (d, &b) in row.iter_mut().zip(bias) {
            *d += b;
        }
    }
}

#[inline(always)]
fn gelu_body(src: &[f32], dst: &mut [f32]) {
    for (d, &s) in dst.iter_mut().zip(src) {
        *d = gelu_one(s);
    }
}

#[inline(always)]
fn lane_sum(x: &[f32], f: impl Fn(f32) -> f32) -> f32 {
    let mut acc = [0f32; LANES];
    let mut chunks = x.chunks_exact(LANES);
    for c in &mut chunks {
        for i in 0..LANES {
            acc[i] += f(c[i]);
        }
    }
    let mut s: f32 = chunks.remainder().iter().map(|&v| f(v)).sum();
    for a in acc {
        s += a;
    }
    s
}

#[inline(always)]
fn lane_max(x: &[f32]) -> f32 {
    let mut acc = [f32::NEG_INFINITY; LANES];
    let mut chunks = x.chunks_exact(LANES);
    for c in &mut chunks {
        for i in 0..LANES {
            // A plain compare-select (not `f32::max`, whose NaN rule blocks vectorising); a
            // NaN score still ends up NaN in the output through the exp and sum below.
            acc[i] = if c[i] > acc[i] { c[i] } else { acc[i] };
        }
    }
    let mut m = f32::NEG_INFINITY;
    for &v in acc.iter().chain(chunks.remainder()) {
        m = if v > m { v } else { m };
    }
    m
}

#[inline(always)]
fn softmax_body(rows: &mut [f32], width: usize) {
    for r in rows.chunks_exact_mut(width) {
        let m = lane_max(r);
        for x in r.iter_mut() {
            *x = exp_neg(*x - m);
        }
        let inv = 1.0 / lane_sum(r, |v| v);
        for x in r.iter_mut() {
            *x *= inv;
        }
    }
}

#[inline(always)]
fn layer_norm_body(src: &[f32], dst: &mut [f32], weight: &[f32], bias: &[f32], eps: f32) {
    let w = weight.len();
    let inv_w = 1.0 / w as f32;
    for (s, d) in src.chunks_exact(w).zip(dst.chunks_exact_mut(w)) {
        let mean = lane_sum(s, |v| v) * inv_w;
        let var = lane_sum(s, |v| (v - mean) * (v - mean)) * inv_w;
        let rstd = 1.0 / (var + eps).sqrt();
        for (((d, &x), &g), &b) in d.iter_mut().zip(s).zip(weight).zip(bias) {
            *d = (x - mean) * rstd * g + b;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn erf_gelu(x: f64) -> f64 {
        0.5 * x * (1.0 + libm::erf(x / std::f64::consts::SQRT_2))
    }

    /// Runs `check` at every level this CPU has and names the ones it lacks, so a host without
    /// AVX-512 shows that path as skipped rather than passing it unseen.
    fn each_level(what: &str, check: impl Fn(Simd)) {
        for (name, level) in Simd::all_levels() {
            match level {
                Some(simd) => check(simd),
                None => eprintln!("{what}: SKIPPED level {name}: this CPU lacks it"),
            }
        }
    }

    /// Widths that exercise both the 16-lane body and the remainder.
    const WIDTHS: [usize; 4] = [1, 17, 96, 197];

    #[test]
    fn gelu_matches_libm_erf_at_every_level() {
        each_level("gelu", |simd| {
            let xs: Vec<f32> = (-4000..=4000).map(|i| i as f32 * 0.003).collect();
            let mut ys = vec![0f32; xs.len()];
            simd.gelu_into(&xs, &mut ys);
            let worst = xs
                .iter()
                .zip(&ys)
                .map(|(&x, &y)| (erf_gelu(x as f64) - y as f64).abs())
                .fold(0f64, f64::max);
            assert!(worst < 1e-6, "{}: max abs error {worst}", simd.name());
            // Saturation far out: GELU(x) -> x for large x, -> 0 for very negative x.
            let mut far = [0f32; 3];
            simd.gelu_into(&[30.0, -30.0, 0.0], &mut far);
            assert_eq!(far, [30.0, 0.0, 0.0], "{}", simd.name());
        });
    }

    #[test]
    fn bias_gelu_and_bias_add_match_the_scalar_reference_at_every_level() {
        each_level("bias", |simd| {
            for w in WIDTHS {
                let bias: Vec<f32> = (0..w).map(|j| j as f32 * 0.01 - 0.3).collect();
                let x: Vec<f32> = (0..3 * w).map(|i| (i as f32 * 0.37).sin() * 3.0).collect();
                let mut g = x.clone();
                simd.bias_gelu(&mut g, &bias);
                let mut a = x.clone();
                simd.bias_add(&mut a, &bias);
                for i in 0..x.len() {
                    let v = x[i] as f64 + bias[i % w] as f64;
                    let e = (g[i] as f64 - erf_gelu(v)).abs();
                    assert!(e < 1e-6, "{} w={w} i={i}: gelu off by {e}", simd.name());
                    assert!((a[i] as f64 - v).abs() < 1e-6, "{} add at {i}", simd.name());
                }
            }
        });
    }

    #[test]
    fn softmax_matches_the_f64_reference_at_every_level() {
        each_level("softmax", |simd| {
            for w in WIDTHS {
                let x: Vec<f32> = (0..4 * w).map(|i| (i as f32 * 0.71).cos() * 20.0).collect();
                let mut y = x.clone();
                simd.softmax_rows(&mut y, w);
                for (xr, yr) in x.chunks(w).zip(y.chunks(w)) {
                    let m = xr.iter().map(|&v| v as f64).fold(f64::MIN, f64::max);
                    let z: f64 = xr.iter().map(|&v| (v as f64 - m).exp()).sum();
                    for (&xv, &yv) in xr.iter().zip(yr) {
                        let want = (xv as f64 - m).exp() / z;
                        let e = (yv as f64 - want).abs();
                        assert!(
                            e < 1e-6 * want.max(1e-3),
                            "{} w={w}: off by {e}",
                            simd.name()
                        );
                    }
                }
            }
            // A NaN score poisons its row instead of vanishing.
            let mut y = [0.0, f32::NAN, 1.0];
            simd.softmax_rows(&mut y, 3);
            assert!(y.iter().any(|v| v.is_nan()), "{}: {y:?}", simd.name());
        });
    }

    #[test]
    fn layer_norm_matches_the_f64_reference_at_every_level() {
        each_level("layer_norm", |simd| {
            for w in WIDTHS {
                let x: Vec<f32> = (0..3 * w).map(|i| 5.0 + (i as f32 * 1.3).sin()).collect();
                let g: Vec<f32> = (0..w).map(|j| 1.0 + j as f32 * 0.01).collect();
                let b: Vec<f32> = (0..w).map(|j| j as f32 * -0.02).collect();
                let mut y = vec![0f32; x.len()];
                simd.layer_norm_rows(&x, &mut y, &g, &b, 1e-12);
                for (xr, yr) in x.chunks(w).zip(y.chunks(w)) {
                    let n = w as f64;
                    let mean = xr.iter().map(|&v| v as f64).sum::<f64>() / n;
                    let var = xr.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / n;
                    for j in 0..w {
                        let want = (xr[j] as f64 - mean) / (var + 1e-12).sqrt() * g[j] as f64
                            + b[j] as f64;
                        let e = (yr[j] as f64 - want).abs();
                        assert!(e < 2e-5, "{} w={w} j={j}: off by {e}", simd.name());
                    }
                }
            }
        });
    }
}
