//! Exact-erf GELU, vectorised. candle's `gelu_erf` calls libm's scalar `erf` per element, which
//! costs ~75 ms per ViT-L forward on 2 cores; this op evaluates erf with a branch-free
//! polynomial (Abramowitz & Stegun 7.1.26, |error| < 1.5e-7) and a polynomial `exp`, so the
//! compiler vectorises the loop, with AVX2+FMA when the CPU has them ([`Simd`], detected once
//! when a model is built). Training uses candle's own op, which has a backward pass; this one
//! is inference only.

use candle_core::{CpuStorage, CustomOp1, Layout, Shape, Tensor};
use rayon::prelude::*;

/// exp(x) for x <= 0 to ~1e-7 relative error, branch-free so loops over it vectorise.
#[inline(always)]
pub(crate) fn exp_neg(x: f32) -> f32 {
    // exp(x) for x <= 0: x = n ln2 + r, |r| <= ln2/2, e^r by a degree-6 polynomial.
    let x = x.max(-87.0);
    let n = (x * std::f32::consts::LOG2_E).round_ties_even();
    let r = x - n * 0.693_145_75 - n * 1.428_606_8e-6;
    let p = 1.0
        + r * (1.0
            + r * (0.5
                + r * (0.166_666_67
                    + r * (0.041_666_668 + r * (0.008_333_334 + r * 0.001_388_889)))));
    let bits = ((n as i32 + 127) as u32) << 23;
    p * f32::from_bits(bits)
}

#[inline(always)]
fn gelu_one(x: f32) -> f32 {
    let z = x.abs() * std::f32::consts::FRAC_1_SQRT_2;
    let t = 1.0 / (1.0 + 0.327_591_1 * z);
    let poly = t
        * (0.254_829_6
            + t * (-0.284_496_74 + t * (1.421_413_8 + t * (-1.453_152_1 + t * 1.061_405_4))));
    let erf_abs = 1.0 - poly * exp_neg(-z * z);
    let erf = if x < 0.0 { -erf_abs } else { erf_abs };
    0.5 * x * (1.0 + erf)
}

#[inline(always)]
fn gelu_slice_generic(src: &[f32], dst: &mut [f32]) {
    for (d, &s) in dst.iter_mut().zip(src.iter()) {
        *d = gelu_one(s);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn gelu_slice_avx2(src: &[f32], dst: &mut [f32]) {
    gelu_slice_generic(src, dst)
}

/// The instruction set the vectorised GELU is compiled for. Only [`Simd::detect`] can name
/// AVX2+FMA, so holding that value proves the CPU has them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Simd(Level);

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Level {
    Baseline,
    #[cfg(target_arch = "x86_64")]
    Avx2Fma,
}

impl Simd {
    /// What the compile target guarantees; always safe to run.
    pub const BASELINE: Simd = Simd(Level::Baseline);

    /// The best level this CPU supports.
    pub fn detect() -> Simd {
        #[cfg(target_arch = "x86_64")]
        {
            if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
                return Simd(Level::Avx2Fma);
            }
        }
        Simd::BASELINE
    }

    fn gelu_slice(self, src: &[f32], dst: &mut [f32]) {
        match self.0 {
            Level::Baseline => gelu_slice_generic(src, dst),
            // SAFETY: `Avx2Fma` is only built by `detect`, after checking both features.
            #[cfg(target_arch = "x86_64")]
            Level::Avx2Fma => unsafe { gelu_slice_avx2(src, dst) },
        }
    }
}

/// Applies GELU to a contiguous f32 buffer, in chunks across the rayon pool.
fn gelu_f32(src: &[f32], simd: Simd) -> Vec<f32> {
    let mut dst = vec![0f32; src.len()];
    const CHUNK: usize = 16 * 1024;
    dst.par_chunks_mut(CHUNK)
        .zip(src.par_chunks(CHUNK))
        .for_each(|(d, s)| simd.gelu_slice(s, d));
    dst
}

struct FastGelu(Simd);

impl CustomOp1 for FastGelu {
    fn name(&self) -> &'static str {
        "fast-gelu-erf"
    }

    fn cpu_fwd(
        &self,
        storage: &CpuStorage,
        layout: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let src = match storage {
            CpuStorage::F32(v) => v,
            _ => candle_core::bail!("fast-gelu-erf supports f32 only"),
        };
        let src = match layout.contiguous_offsets() {
            Some((a, b)) => &src[a..b],
            None => candle_core::bail!("fast-gelu-erf needs a contiguous input"),
        };
        Ok((
            CpuStorage::F32(gelu_f32(src, self.0)),
            layout.shape().clone(),
        ))
    }
}

/// GELU of a CPU f32 tensor with the vectorised kernel at `simd`.
pub fn gelu(x: &Tensor, simd: Simd) -> candle_core::Result<Tensor> {
    x.contiguous()?.apply_op1_no_bwd(&FastGelu(simd))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Both the detected level and the baseline one (what a CPU without AVX2 runs).
    #[test]
    fn matches_libm_erf_gelu() {
        for simd in [Simd::detect(), Simd::BASELINE] {
            let xs: Vec<f32> = (-4000..=4000).map(|i| i as f32 * 0.003).collect();
            let ys = gelu_f32(&xs, simd);
            let mut worst = 0f64;
            for (&x, &y) in xs.iter().zip(&ys) {
                let x64 = x as f64;
                let exact = 0.5 * x64 * (1.0 + libm::erf(x64 / std::f64::consts::SQRT_2));
                worst = worst.max((exact - y as f64).abs());
            }
            assert!(worst < 1e-6, "{simd:?}: max abs error {worst}");
            // Saturation far out: GELU(x) -> x for large x, -> 0 for very negative x.
            let far = gelu_f32(&[30.0, -30.0, 0.0], simd);
            assert_eq!(far, vec![30.0, 0.0, 0.0], "{simd:?}");
        }
    }
}
