//! Image agreement on the 0..255 scale: MSE, PSNR and SSIM (scikit-image's Gaussian-window
//! configuration), each optionally over a region.

use image::RgbImage;
use serde::Serialize;

use super::{check_region, in_region, ScoringError};

/// PSNR reported when two images are identical (MSE = 0), and the ceiling for any PSNR: an
/// infinite value would poison means over a test set, and no real prediction gets near 100 dB
/// (MSE of 6.5e-6 on the 0..255 scale).
pub const PSNR_CAP_DB: f64 = 100.0;
/// Peak value of 8-bit images, the `data_range` of PSNR and SSIM.
pub const DATA_RANGE: f64 = 255.0;
/// Standard deviation of the SSIM Gaussian window (Wang et al. 2004).
pub const SSIM_SIGMA: f64 = 1.5;
/// Radius of the SSIM window: `int(3.5 * 1.5 + 0.5) = 5`, i.e. an 11x11 window, exactly as
/// scikit-image derives it from `truncate = 3.5`.
pub const SSIM_RADIUS: usize = 5;
/// Side of the SSIM window and the smallest image side SSIM accepts (scikit-image refuses smaller
/// images too).
pub const SSIM_WIN: usize = 2 * SSIM_RADIUS + 1;
/// SSIM luminance constant `(K1 * L)^2` with `K1 = 0.01`, `L = 255`.
pub const SSIM_C1: f64 = (0.01 * DATA_RANGE) * (0.01 * DATA_RANGE);
/// SSIM contrast constant `(K2 * L)^2` with `K2 = 0.03`, `L = 255`.
pub const SSIM_C2: f64 = (0.03 * DATA_RANGE) * (0.03 * DATA_RANGE);

fn check_images(a: &RgbImage, b: &RgbImage) -> Result<(usize, usize), ScoringError> {
    if a.dimensions() != b.dimensions() {
        return Err(ScoringError::SizeMismatch {
            pred_w: a.width() as usize,
            pred_h: a.height() as usize,
            truth_w: b.width() as usize,
            truth_h: b.height() as usize,
        });
    }
    Ok((a.width() as usize, a.height() as usize))
}

/// Mean squared error on the 0..255 scale, averaged over region pixels *and* the 3 channels:
/// `MSE = sum_{p in region, c in RGB} (a[p,c] - b[p,c])^2 / (3 * |region|)`.
///
/// This equals `skimage.metrics.mean_squared_error` on the uint8 arrays for the whole image.
pub fn mse(a: &RgbImage, b: &RgbImage, region: Option<&[bool]>) -> Result<f64, ScoringError> {
    let (w, h) = check_images(a, b)?;
    let n = check_region(region, w * h)?;
    // Integer sums are exact (at most 3 * 255^2 per pixel), so the result is correctly rounded.
    let mut sum = 0u64;
    for (i, (pa, pb)) in a.pixels().zip(b.pixels()).enumerate() {
        if in_region(region, i) {
            for c in 0..3 {
                let d = pa.0[c] as i64 - pb.0[c] as i64;
                sum += (d * d) as u64;
            }
        }
    }
    Ok(sum as f64 / (3 * n) as f64)
}

/// `PSNR = 10 log10(255^2 / MSE)` in dB, capped at [`PSNR_CAP_DB`], which is also the value for
/// MSE = 0. A negative or NaN MSE (which [`mse`] never produces) gives NaN rather than a number
/// that could pass for a score.
pub fn psnr_from_mse(mse: f64) -> f64 {
    if mse == 0.0 {
        return PSNR_CAP_DB;
    }
    if mse.is_nan() || mse < 0.0 {
        return f64::NAN;
    }
    (10.0 * (DATA_RANGE * DATA_RANGE / mse).log10()).min(PSNR_CAP_DB)
}

/// PSNR (see [`psnr_from_mse`]) of two images over `region` or the whole image.
pub fn psnr(a: &RgbImage, b: &RgbImage, region: Option<&[bool]>) -> Result<f64, ScoringError> {
    mse(a, b, region).map(psnr_from_mse)
}

/// The SSIM value of every pixel, per channel, as scikit-image's
/// `structural_similarity(a, b, gaussian_weights=True, sigma=1.5, use_sample_covariance=False,
/// data_range=255, channel_axis=-1, full=True)` computes it.
///
/// Per channel, with `G` the normalised 11x11 Gaussian (sigma 1.5, taps `exp(-x^2 / 4.5)` for
/// `x = -5..=5`, applied separably, rows then columns) and reflect padding at the borders
/// (`d c b a | a b c d`, scipy's `mode='reflect'`):
/// `ux = G*a`, `uy = G*b`, `vx = G*(a a) - ux^2`, `vy = G*(b b) - uy^2`, `vxy = G*(a b) - ux uy`
/// (population covariance), and
/// `S = (2 ux uy + C1)(2 vxy + C2) / ((ux^2 + uy^2 + C1)(vx + vy + C2))`.
#[derive(Debug, Clone, PartialEq)]
pub struct SsimMap {
    pub width: usize,
    pub height: usize,
    /// `channels[c][y * width + x]`, c in R, G, B order.
    pub channels: [Vec<f64>; 3],
}

impl SsimMap {
    /// The whole-image SSIM exactly as scikit-image reports it: per channel, the mean of `S` over
    /// the pixels at least [`SSIM_RADIUS`] from every border (the border strip, where the window
    /// hangs over reflected pixels, is cropped away), then the mean over the 3 channels.
    pub fn mean_valid(&self) -> f64 {
        let r = SSIM_RADIUS;
        let mut total = 0.0;
        for ch in &self.channels {
            let mut sum = 0.0;
            let mut n = 0usize;
            for y in r..self.height.saturating_sub(r) {
                for x in r..self.width.saturating_sub(r) {
                    sum += ch[y * self.width + x];
                    n += 1;
                }
            }
            total += sum / n.max(1) as f64;
        }
        total / 3.0
    }

    /// SSIM over a region: per channel, the mean of `S` over *all* region pixels — border pixels
    /// included, because the region of interest (the masked outer rings in the field-of-view
    /// experiments) often lies at the border and cropping would drop a third of it — then the
    /// mean over the 3 channels. Hence `mean_over(all-true)` differs slightly from
    /// [`SsimMap::mean_valid`].
    pub fn mean_over(&self, region: &[bool]) -> Result<f64, ScoringError> {
        let n = check_region(Some(region), self.width * self.height)?;
        let mut total = 0.0;
        for ch in &self.channels {
            let sum: f64 = ch
                .iter()
                .zip(region)
                .filter(|(_, &keep)| keep)
                .map(|(v, _)| v)
                .sum();
            total += sum / n as f64;
        }
        Ok(total / 3.0)
    }

    /// The channel-averaged SSIM of every pixel, for error heat maps.
    pub fn channel_mean(&self) -> Vec<f64> {
        (0..self.width * self.height)
            .map(|i| self.channels.iter().map(|c| c[i]).sum::<f64>() / 3.0)
            .collect()
    }
}

/// scipy's `reflect` boundary: the signal mirrored about its edges, including the edge sample
/// (`d c b a | a b c d | d c b a`), periodic with period `2n` for offsets beyond one length.
fn reflect(i: isize, n: usize) -> usize {
    let n = n as isize;
    let period = 2 * n;
    let m = i.rem_euclid(period);
    (if m < n { m } else { period - 1 - m }) as usize
}

fn gaussian_taps() -> [f64; SSIM_WIN] {
    let mut taps = [0.0; SSIM_WIN];
    for (k, t) in taps.iter_mut().enumerate() {
        let x = k as f64 - SSIM_RADIUS as f64;
        *t = (-0.5 / (SSIM_SIGMA * SSIM_SIGMA) * x * x).exp();
    }
    let sum: f64 = taps.iter().sum();
    taps.iter_mut().for_each(|t| *t /= sum);
    taps
}

/// Source index of every position of an axis of length `n` padded by [`SSIM_RADIUS`] on both
/// sides under reflect padding: entry `j` is the sample that padded position `j - 5` reads, so
/// output `i` reads entries `i ..= i + 10`. Computed once per axis so that the filter loops do no
/// modular arithmetic.
fn padded_sources(n: usize) -> Vec<usize> {
    (0..n + 2 * SSIM_RADIUS)
        .map(|j| reflect(j as isize - SSIM_RADIUS as isize, n))
        .collect()
}

/// Separable Gaussian filter with reflect padding: along y (array axis 0) first, then x, the
/// order scipy's `gaussian_filter` uses. `rows`/`cols` come from [`padded_sources`].
fn gaussian_filter(
    src: &[f64],
    w: usize,
    rows: &[usize],
    cols: &[usize],
    taps: &[f64; SSIM_WIN],
) -> Vec<f64> {
    // Along y: whole source rows are accumulated, which vectorises.
    let mut tmp = vec![0.0; src.len()];
    for (y, out_row) in tmp.chunks_exact_mut(w).enumerate() {
        for (k, &t) in taps.iter().enumerate() {
            let sy = rows[y + k];
            for (o, &v) in out_row.iter_mut().zip(&src[sy * w..(sy + 1) * w]) {
                *o += t * v;
            }
        }
    }
    // Along x: each row is copied into a padded buffer so the taps read contiguous memory.
    let mut padded = vec![0.0; w + 2 * SSIM_RADIUS];
    let mut out = vec![0.0; src.len()];
    for (out_row, in_row) in out.chunks_exact_mut(w).zip(tmp.chunks_exact(w)) {
        for (p, &sx) in padded.iter_mut().zip(cols) {
            *p = in_row[sx];
        }
        for (k, &t) in taps.iter().enumerate() {
            for (o, &v) in out_row.iter_mut().zip(&padded[k..k + w]) {
                *o += t * v;
            }
        }
    }
    out
}

/// The per-pixel SSIM maps of two RGB images (see [`SsimMap`] for the formula).
pub fn ssim_map(a: &RgbImage, b: &RgbImage) -> Result<SsimMap, ScoringError> {
    let (w, h) = check_images(a, b)?;
    if w < SSIM_WIN || h < SSIM_WIN {
        return Err(ScoringError::TooSmallForSsim {
            width: w,
            height: h,
            min: SSIM_WIN,
        });
    }
    let taps = gaussian_taps();
    let (rows, cols) = (padded_sources(h), padded_sources(w));
    let filter = |src: &[f64]| gaussian_filter(src, w, &rows, &cols, &taps);
    let channel = |c: usize| {
        let x: Vec<f64> = a.pixels().map(|p| p.0[c] as f64).collect();
        let y: Vec<f64> = b.pixels().map(|p| p.0[c] as f64).collect();
        let prod =
            |u: &[f64], v: &[f64]| -> Vec<f64> { u.iter().zip(v).map(|(p, q)| p * q).collect() };
        let ux = filter(&x);
        let uy = filter(&y);
        let uxx = filter(&prod(&x, &x));
        let uyy = filter(&prod(&y, &y));
        let uxy = filter(&prod(&x, &y));
        (0..w * h)
            .map(|i| {
                let vx = uxx[i] - ux[i] * ux[i];
                let vy = uyy[i] - uy[i] * uy[i];
                let vxy = uxy[i] - ux[i] * uy[i];
                let a1 = 2.0 * ux[i] * uy[i] + SSIM_C1;
                let a2 = 2.0 * vxy + SSIM_C2;
                let b1 = ux[i] * ux[i] + uy[i] * uy[i] + SSIM_C1;
                let b2 = vx + vy + SSIM_C2;
                (a1 * a2) / (b1 * b2)
            })
            .collect::<Vec<f64>>()
    };
    Ok(SsimMap {
        width: w,
        height: h,
        channels: [channel(0), channel(1), channel(2)],
    })
}

/// SSIM of two RGB images: with `region = None`, scikit-image's whole-image value
/// ([`SsimMap::mean_valid`]); with a region, the mean of the SSIM map over it
/// ([`SsimMap::mean_over`]).
pub fn ssim(a: &RgbImage, b: &RgbImage, region: Option<&[bool]>) -> Result<f64, ScoringError> {
    let map = ssim_map(a, b)?;
    match region {
        None => Ok(map.mean_valid()),
        Some(r) => map.mean_over(r),
    }
}

/// MSE, PSNR and SSIM of one image pair over one region, as the experiment tables report them.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ImageScores {
    pub mse: f64,
    pub psnr: f64,
    pub ssim: f64,
    pub pixels: usize,
}

/// [`mse`], [`psnr`] and [`ssim`] of `pred` against `truth` over `region` or the whole image.
pub fn image_scores(
    pred: &RgbImage,
    truth: &RgbImage,
    region: Option<&[bool]>,
) -> Result<ImageScores, ScoringError> {
    let mse = mse(pred, truth, region)?;
    let ssim = ssim(pred, truth, region)?;
    let pixels = check_region(region, (pred.width() * pred.height()) as usize)?;
    Ok(ImageScores {
        mse,
        psnr: psnr_from_mse(mse),
        ssim,
        pixels,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scoring::{close, label_scores};
    use mapmae::grid::ClassMap;

    fn rel_close(a: f64, b: f64, rel: f64) -> bool {
        (a - b).abs() <= rel * b.abs().max(f64::MIN_POSITIVE)
    }

    #[test]
    fn psnr_of_known_mse() {
        assert!(close(psnr_from_mse(255.0 * 255.0 / 100.0), 20.0, 1e-12));
        assert!(close(psnr_from_mse(255.0 * 255.0), 0.0, 1e-12));
        assert_eq!(psnr_from_mse(0.0), PSNR_CAP_DB);
        assert_eq!(psnr_from_mse(1e-12), PSNR_CAP_DB, "capped, not 168 dB");
        assert!(psnr_from_mse(-1.0).is_nan());

        // 2x2 image, one channel of one pixel off by 10: MSE = 100 / 12.
        let a = RgbImage::from_pixel(2, 2, image::Rgb([10, 20, 30]));
        let mut b = a.clone();
        b.put_pixel(1, 0, image::Rgb([20, 20, 30]));
        let m = mse(&a, &b, None).unwrap();
        assert!(close(m, 100.0 / 12.0, 1e-12));
        let p = psnr(&a, &b, None).unwrap();
        assert!(close(
            p,
            10.0 * (255.0f64 * 255.0 * 12.0 / 100.0).log10(),
            1e-12
        ));
        // Over the one differing pixel only: 100 / 3.
        let region = [false, true, false, false];
        assert!(close(
            mse(&a, &b, Some(&region)).unwrap(),
            100.0 / 3.0,
            1e-12
        ));
        let region = [true, false, true, true];
        assert_eq!(mse(&a, &b, Some(&region)).unwrap(), 0.0);
        assert_eq!(psnr(&a, &b, Some(&region)).unwrap(), PSNR_CAP_DB);
    }

    fn textured(w: u32, h: u32, salt: u32) -> RgbImage {
        RgbImage::from_fn(w, h, |x, y| {
            let v = (x * 37 + y * 91 + salt * 13) ^ (x * y + salt);
            image::Rgb([
                (v % 251) as u8,
                ((v / 3) % 256) as u8,
                ((x * 8 + y * 5) % 256) as u8,
            ])
        })
    }

    #[test]
    fn ssim_of_identical_images_is_one_and_distortion_lowers_it() {
        let a = textured(30, 20, 1);
        assert!(close(ssim(&a, &a, None).unwrap(), 1.0, 1e-12));
        let region: Vec<bool> = (0..600).map(|i| i % 7 == 0).collect();
        assert!(close(ssim(&a, &a, Some(&region)).unwrap(), 1.0, 1e-12));
        let flat = RgbImage::from_pixel(11, 11, image::Rgb([7, 7, 7]));
        assert!(close(ssim(&flat, &flat, None).unwrap(), 1.0, 1e-12));

        let b = textured(30, 20, 2);
        let s_ab = ssim(&a, &b, None).unwrap();
        let s_ba = ssim(&b, &a, None).unwrap();
        assert!(s_ab < 0.9, "different textures scored {s_ab}");
        assert!(close(s_ab, s_ba, 1e-12), "SSIM is symmetric");
    }

    #[test]
    fn ssim_region_only_sees_region_pixels() {
        let a = textured(24, 24, 3);
        let mut b = a.clone();
        // Corrupt the left half only.
        for y in 0..24 {
            for x in 0..12 {
                b.put_pixel(x, y, image::Rgb([255, 0, 255]));
            }
        }
        let map = ssim_map(&a, &b).unwrap();
        // Right-most columns are beyond the window's reach (radius 5) of the corruption.
        let far: Vec<bool> = (0..24 * 24).map(|i| i % 24 >= 18).collect();
        assert!(close(map.mean_over(&far).unwrap(), 1.0, 1e-12));
        let near: Vec<bool> = (0..24 * 24).map(|i| i % 24 < 12).collect();
        assert!(map.mean_over(&near).unwrap() < 0.5);
        // All-true region averages the border too, so it differs from the cropped mean.
        let all = vec![true; 24 * 24];
        let whole_mean: f64 = map.channel_mean().iter().sum::<f64>() / (24.0 * 24.0);
        assert!(close(map.mean_over(&all).unwrap(), whole_mean, 1e-12));
        assert!(!close(map.mean_valid(), whole_mean, 1e-6));
    }

    #[test]
    fn ssim_rejects_small_or_mismatched_images() {
        let a = RgbImage::new(10, 20);
        assert_eq!(
            ssim(&a, &a, None),
            Err(ScoringError::TooSmallForSsim {
                width: 10,
                height: 20,
                min: 11
            })
        );
        let b = RgbImage::new(20, 10);
        assert!(matches!(
            ssim(&a, &b, None),
            Err(ScoringError::SizeMismatch { .. })
        ));
        assert!(matches!(
            mse(&a, &b, None),
            Err(ScoringError::SizeMismatch { .. })
        ));
    }

    #[test]
    fn reflect_matches_scipy_reflect_mode() {
        // scipy 'reflect': d c b a | a b c d | d c b a
        let got: Vec<usize> = (-5..10).map(|i| reflect(i, 5)).collect();
        assert_eq!(got, [4, 3, 2, 1, 0, 0, 1, 2, 3, 4, 4, 3, 2, 1, 0]);
        assert_eq!(reflect(-3, 1), 0);
        assert_eq!(reflect(7, 2), 0);
        let taps = gaussian_taps();
        assert!(close(taps.iter().sum::<f64>(), 1.0, 1e-15));
        assert!(close(taps[5] / taps[4], (0.5f64 / 2.25).exp(), 1e-12));
    }

    fn fixture_dir() -> std::path::PathBuf {
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/ssim")
    }

    fn load_rgb(name: &str) -> RgbImage {
        let path = fixture_dir().join(name);
        image::open(&path)
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
            .to_rgb8()
    }

    fn load_region(name: &str) -> Vec<bool> {
        let path = fixture_dir().join(name);
        let img = image::open(&path)
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
            .to_luma8();
        img.pixels().map(|p| p.0[0] > 127).collect()
    }

    /// Golden values from `clients/tests/fixtures/gen_ssim.py` (scikit-image 0.26). Both sides compute in
    /// f64 with the same kernel and padding, so agreement is ~1e-15; 1e-6 is the contract.
    #[test]
    fn matches_scikit_image_golden_values() {
        let text = std::fs::read_to_string(fixture_dir().join("expected.json")).unwrap();
        let expected: serde_json::Value = serde_json::from_str(&text).unwrap();
        let cases = expected["cases"].as_object().unwrap();
        assert!(cases.len() >= 3, "fixture lost cases");
        let num = |case: &serde_json::Value, key: &str| {
            case[key]
                .as_f64()
                .unwrap_or_else(|| panic!("fixture lacks {key}"))
        };
        for (name, case) in cases {
            let a = load_rgb(&format!("{name}_a.png"));
            let b = load_rgb(&format!("{name}_b.png"));
            let region = load_region(&format!("{name}_region.png"));
            assert_eq!(a.width() as f64, num(case, "width"));
            assert_eq!(a.height() as f64, num(case, "height"));

            let whole = image_scores(&a, &b, None).unwrap();
            let want = num(case, "ssim");
            assert!(
                close(whole.ssim, want, 1e-6),
                "{name}: ssim {} vs {want}",
                whole.ssim
            );
            let want = num(case, "mse");
            assert!(
                rel_close(whole.mse, want, 1e-9),
                "{name}: mse {} vs {want}",
                whole.mse
            );
            let want = num(case, "psnr");
            assert!(
                rel_close(whole.psnr, want, 1e-9),
                "{name}: psnr {} vs {want}",
                whole.psnr
            );

            let part = image_scores(&a, &b, Some(&region)).unwrap();
            let want = num(case, "ssim_region");
            assert!(
                close(part.ssim, want, 1e-6),
                "{name}: region ssim {} vs {want}",
                part.ssim
            );
            let want = num(case, "mse_region");
            assert!(
                rel_close(part.mse, want, 1e-9),
                "{name}: region mse {} vs {want}",
                part.mse
            );
            let want = num(case, "psnr_region");
            assert!(
                rel_close(part.psnr, want, 1e-9),
                "{name}: region psnr {} vs {want}",
                part.psnr
            );

            if case.get("miou_whole").is_some() {
                let pred = ClassMap::from_rgb_nearest(&b);
                let truth = ClassMap::from_rgb_nearest(&a);
                let s = label_scores(&pred, &truth, None).unwrap();
                assert!(
                    close(s.miou, num(case, "miou_whole"), 1e-12),
                    "{name}: miou"
                );
                assert!(close(s.pixel_accuracy, num(case, "accuracy_whole"), 1e-12));
                let s = label_scores(&pred, &truth, Some(&region)).unwrap();
                assert!(
                    close(s.miou, num(case, "miou_region"), 1e-12),
                    "{name}: region miou"
                );
                assert!(close(s.pixel_accuracy, num(case, "accuracy_region"), 1e-12));
            }
        }
    }
}
