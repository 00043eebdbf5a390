//! Evaluation metrics: label agreement (IoU, mIoU, pixel accuracy), image agreement (MSE, PSNR,
//! SSIM), and the sample summaries (mean, std, median, IQR) that experiment tables print.
//!
//! Why this module states every formula: MSE and PSNR are reported with different scales, regions
//! and averagings, to the point that a published MSE column need not follow from the PSNR column
//! beside it, so ours must say exactly which scale, which region and which averaging it uses. Every metric can be restricted to a *region* — a per-pixel boolean
//! mask, usually the masked (predicted) patches — because whole-image numbers are inflated by the
//! pasted-back visible pixels, which are exact copies of the input.
//!
//! Conventions shared by all functions:
//! - A region is a `&[bool]` of `width * height` entries, row-major like [`mapmae::grid::ClassMap`]; `true`
//!   marks a pixel that counts. `None` means the whole image.
//! - Images are 8-bit RGB on the 0..255 scale; nothing is rescaled to 0..1.
//! - Bad input (mismatched sizes, empty regions, images too small for the SSIM window) gives a
//!   [`ScoringError`], never a panic.

use std::collections::BTreeSet;

use thiserror::Error;

use mapmae::grid::PatchGrid;

pub mod calibration;
mod labels;
mod pixels;
mod summary;

pub use labels::{label_scores, label_scores_slices, LabelScores};
pub use pixels::{
    image_scores, mse, psnr, psnr_from_mse, ssim, ssim_map, ImageScores, SsimMap, DATA_RANGE,
    PSNR_CAP_DB, SSIM_C1, SSIM_C2, SSIM_RADIUS, SSIM_SIGMA, SSIM_WIN,
};
pub use summary::{summarize, Summary};

/// Why a metric could not be computed.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ScoringError {
    #[error("size mismatch: prediction is {pred_w}x{pred_h}, truth is {truth_w}x{truth_h}")]
    SizeMismatch {
        pred_w: usize,
        pred_h: usize,
        truth_w: usize,
        truth_h: usize,
    },
    #[error("length mismatch: prediction has {pred} labels, truth has {truth}")]
    LengthMismatch { pred: usize, truth: usize },
    #[error("class map claims {width}x{height} but holds {len} labels")]
    MalformedMap {
        width: usize,
        height: usize,
        len: usize,
    },
    #[error("region mask has {got} entries but the image has {expected} pixels")]
    RegionSize { got: usize, expected: usize },
    #[error("region selects no pixels; a metric over nothing is undefined")]
    EmptyRegion,
    #[error("image is {width}x{height}; SSIM needs both sides >= {min} (its window)")]
    TooSmallForSsim {
        width: usize,
        height: usize,
        min: usize,
    },
    #[error("patch {index} is outside the {len}-patch grid")]
    PatchOutOfRange { index: usize, len: usize },
    #[error("no values to summarize")]
    EmptySample,
    #[error("value #{index} is not finite ({value})")]
    NonFinite { index: usize, value: f64 },
}

/// The pixel region covered by a set of patches, for scoring only the predicted patches.
pub fn patch_region<I>(grid: &PatchGrid, patches: I) -> Result<Vec<bool>, ScoringError>
where
    I: IntoIterator<Item = usize>,
{
    let width = grid.cols * grid.patch;
    let height = grid.rows * grid.patch;
    let mut region = vec![false; width * height];
    let chosen: BTreeSet<usize> = patches.into_iter().collect();
    for &index in &chosen {
        if index >= grid.len() {
            return Err(ScoringError::PatchOutOfRange {
                index,
                len: grid.len(),
            });
        }
        let (row, col) = grid.row_col(index);
        for y in row * grid.patch..(row + 1) * grid.patch {
            let start = y * width + col * grid.patch;
            region[start..start + grid.patch].fill(true);
        }
    }
    Ok(region)
}

pub(crate) fn check_region(region: Option<&[bool]>, pixels: usize) -> Result<usize, ScoringError> {
    match region {
        None if pixels == 0 => Err(ScoringError::EmptyRegion),
        None => Ok(pixels),
        Some(r) if r.len() != pixels => Err(ScoringError::RegionSize {
            got: r.len(),
            expected: pixels,
        }),
        Some(r) => match r.iter().filter(|&&b| b).count() {
            0 => Err(ScoringError::EmptyRegion),
            n => Ok(n),
        },
    }
}

pub(crate) fn in_region(region: Option<&[bool]>, i: usize) -> bool {
    region.is_none_or(|r| r.get(i).copied().unwrap_or(false))
}

/// Absolute-tolerance comparison shared by the metric tests.
#[cfg(test)]
fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn patch_region_covers_exactly_the_chosen_patches() {
        let g = PatchGrid::default();
        let r = patch_region(&g, [0, g.index(13, 13)]).unwrap();
        assert_eq!(r.len(), 224 * 224);
        assert_eq!(r.iter().filter(|&&b| b).count(), 2 * 256);
        assert!(r[0] && r[15 * 224 + 15] && !r[16] && !r[16 * 224]);
        assert!(r[223 * 224 + 223] && r[208 * 224 + 208] && !r[207 * 224 + 208]);
        assert_eq!(
            patch_region(&g, [196]),
            Err(ScoringError::PatchOutOfRange {
                index: 196,
                len: 196
            })
        );
    }
}
