//! Exact-erf GELU and `exp`, branch-free so loops over them vectorise. candle's `gelu_erf`
//! calls libm's scalar `erf` per element, which costs ~75 ms per ViT-L forward on 2 cores;
//! these evaluate erf with a polynomial (Abramowitz & Stegun 7.1.26, |error| < 1.5e-7) and a
//! polynomial `exp`. The loops that call them live in [`super::simd`], compiled per
//! instruction-set level, and the trainer's fused backward uses [`gelu_and_grad`].

/// 1.5 * 2^23: adding it to a float of magnitude below 2^22 rounds that float to the nearest
/// integer (ties to even) and leaves the integer in the low mantissa bits.
const SHIFTER: f32 = 12_582_912.0;

/// exp(x) for x <= 0 to ~1e-7 relative error, branch-free so loops over it vectorise.
#[inline(always)]
pub fn exp_neg(x: f32) -> f32 {
    // exp(x) for x <= 0: x = n ln2 + r, |r| <= ln2/2, e^r by a degree-6 polynomial.
    // Clamped by compare-select, not `f32::max`, so a NaN stays NaN instead of becoming e^-87.
    let x = if x < -87.0 { -87.0 } else { x };
    // n by the shifter trick rather than `round` and an `as i32` cast: the cast saturates, and
    // its range checks made the compiler run this part one lane at a time.
    let t = x * std::f32::consts::LOG2_E + SHIFTER;
    let n = t - SHIFTER;
    let r = x - n * 0.693_145_75 - n * 1.428_606_8e-6;
    let p = 1.0
        + r * (1.0
            + r * (0.5
                + r * (0.166_666_67
                    + r * (0.041_666_668 + r * (0.008_333_334 + r * 0.001_388_889)))));
    // t's bits are SHIFTER's plus n, and -126 <= n <= 0 here, so this is 2^n's exponent field.
    let bits = t.to_bits().wrapping_sub(SHIFTER.to_bits() - 127) << 23;
    p * f32::from_bits(bits)
}

#[inline(always)]
pub fn gelu_one(x: f32) -> f32 {
    let z = x.abs() * std::f32::consts::FRAC_1_SQRT_2;
    let t = 1.0 / (1.0 + 0.327_591_1 * z);
    let poly = t
        * (0.254_829_6
            + t * (-0.284_496_74 + t * (1.421_413_8 + t * (-1.453_152_1 + t * 1.061_405_4))));
    let erf_abs = 1.0 - poly * exp_neg(-z * z);
    let erf = if x < 0.0 { -erf_abs } else { erf_abs };
    0.5 * x * (1.0 + erf)
}

/// GELU(x) and its derivative Φ(x) + x φ(x), from one erf and one exp: the trainer's backward
/// needs both at every MLP activation, and sharing the exp halves its cost.
#[inline(always)]
pub fn gelu_and_grad(x: f32) -> (f32, f32) {
    let z = x.abs() * std::f32::consts::FRAC_1_SQRT_2;
    let t = 1.0 / (1.0 + 0.327_591_1 * z);
    let poly = t
        * (0.254_829_6
            + t * (-0.284_496_74 + t * (1.421_413_8 + t * (-1.453_152_1 + t * 1.061_405_4))));
    let gauss = exp_neg(-z * z);
    let erf_abs = 1.0 - poly * gauss;
    let erf = if x < 0.0 { -erf_abs } else { erf_abs };
    let cdf = 0.5 * (1.0 + erf);
    // φ(x) = exp(-x²/2) / sqrt(2π).
    (x * cdf, cdf + x * gauss * 0.398_942_3)
}
