//! Label agreement of class maps: IoU per class, mIoU and pixel accuracy over a region.

use serde::Serialize;

use mapmae::grid::{Class, ClassMap};

use super::{check_region, in_region, ScoringError};

/// Agreement between a predicted and a true class map over one region.
///
/// Formulas, with `C[t][p]` the number of region pixels of true class `t` predicted as `p`:
/// - `IoU_c = C[c][c] / (sum_p C[c][p] + sum_t C[t][c] - C[c][c])`, defined only when that union
///   is non-empty (the class occurs in the truth or the prediction); otherwise `None`.
/// - `mIoU = mean of the defined IoU_c` — absent classes are skipped, not counted as 0 or 1, so a
///   region that is all free space is not rewarded for "predicting" no walls.
/// - `pixel_accuracy = sum_c C[c][c] / pixels`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LabelScores {
    /// IoU per class in [`Class::ALL`] order; `None` where the class is in neither map.
    pub iou: [Option<f64>; 3],
    pub miou: f64,
    pub pixel_accuracy: f64,
    /// Pixels scored (the region's size).
    pub pixels: usize,
    /// `confusion[truth][pred]` pixel counts, kept so that dataset-level IoU can be computed from
    /// summed counts rather than by averaging per-map ratios.
    pub confusion: [[u64; 3]; 3],
}

impl LabelScores {
    /// Scores from a confusion matrix (`confusion[truth][pred]`), e.g. one summed over a dataset.
    pub fn from_confusion(confusion: [[u64; 3]; 3]) -> Result<Self, ScoringError> {
        let total: u64 = confusion.iter().flatten().sum();
        if total == 0 {
            return Err(ScoringError::EmptyRegion);
        }
        let mut iou = [None; 3];
        let mut correct = 0u64;
        for c in 0..3 {
            let tp = confusion[c][c];
            let truth_c: u64 = confusion[c].iter().sum();
            let pred_c: u64 = confusion.iter().map(|row| row[c]).sum();
            let union = truth_c + pred_c - tp;
            if union > 0 {
                iou[c] = Some(tp as f64 / union as f64);
            }
            correct += tp;
        }
        let defined: Vec<f64> = iou.iter().flatten().copied().collect();
        // total > 0 means some truth class has a non-empty union, so `defined` is not empty.
        let miou = defined.iter().sum::<f64>() / defined.len().max(1) as f64;
        Ok(LabelScores {
            iou,
            miou,
            pixel_accuracy: correct as f64 / total as f64,
            pixels: total as usize,
            confusion,
        })
    }
}

/// [`LabelScores`] of two class maps of the same size, over `region` or the whole map.
pub fn label_scores(
    pred: &ClassMap,
    truth: &ClassMap,
    region: Option<&[bool]>,
) -> Result<LabelScores, ScoringError> {
    for m in [pred, truth] {
        if m.data.len() != m.width * m.height {
            return Err(ScoringError::MalformedMap {
                width: m.width,
                height: m.height,
                len: m.data.len(),
            });
        }
    }
    if (pred.width, pred.height) != (truth.width, truth.height) {
        return Err(ScoringError::SizeMismatch {
            pred_w: pred.width,
            pred_h: pred.height,
            truth_w: truth.width,
            truth_h: truth.height,
        });
    }
    label_scores_slices(&pred.data, &truth.data, region)
}

/// [`LabelScores`] of two label slices of equal length (any shape, same pixel order).
pub fn label_scores_slices(
    pred: &[Class],
    truth: &[Class],
    region: Option<&[bool]>,
) -> Result<LabelScores, ScoringError> {
    if pred.len() != truth.len() {
        return Err(ScoringError::LengthMismatch {
            pred: pred.len(),
            truth: truth.len(),
        });
    }
    check_region(region, pred.len())?;
    let mut confusion = [[0u64; 3]; 3];
    for (i, (&p, &t)) in pred.iter().zip(truth).enumerate() {
        if in_region(region, i) {
            confusion[t as usize][p as usize] += 1;
        }
    }
    LabelScores::from_confusion(confusion)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scoring::close;
    use mapmae::grid::Class::{Free as F, Occupied as O, Outside as X};

    #[test]
    fn iou_miou_and_accuracy_match_a_hand_computed_case() {
        // truth: F F F O | X X ; pred: F F O O | F X
        let truth = [F, F, F, O, X, X];
        let pred = [F, F, O, O, F, X];
        let s = label_scores_slices(&pred, &truth, None).unwrap();
        // Free: tp 2, truth 3, pred 3 -> 2 / 4. Occupied: tp 1, truth 1, pred 2 -> 1 / 2.
        // Outside: tp 1, truth 2, pred 1 -> 1 / 2.
        assert_eq!(s.iou, [Some(0.5), Some(0.5), Some(0.5)]);
        assert!(close(s.miou, 0.5, 1e-15));
        assert!(close(s.pixel_accuracy, 4.0 / 6.0, 1e-15));
        assert_eq!(s.pixels, 6);
        assert_eq!(s.confusion[0], [2, 1, 0]);
        assert_eq!(s.confusion[2], [1, 0, 1]);

        // Uneven case: truth F F F F O O, pred F F F O O O.
        // Free: tp 3, union 4 -> 0.75. Occupied: tp 2, union 3 -> 2/3. Outside absent.
        let truth = [F, F, F, F, O, O];
        let pred = [F, F, F, O, O, O];
        let s = label_scores_slices(&pred, &truth, None).unwrap();
        assert_eq!(s.iou[2], None, "a class in neither map has no IoU");
        assert!(close(s.iou[0].unwrap(), 0.75, 1e-15));
        assert!(close(s.iou[1].unwrap(), 2.0 / 3.0, 1e-15));
        assert!(close(s.miou, (0.75 + 2.0 / 3.0) / 2.0, 1e-15));
        assert!(close(s.pixel_accuracy, 5.0 / 6.0, 1e-15));
    }

    #[test]
    fn predicted_only_class_counts_with_zero_iou() {
        // Outside appears only in the prediction: union 1, tp 0 -> IoU 0, and it drags mIoU down.
        let truth = [F, F, F, F];
        let pred = [F, F, F, X];
        let s = label_scores_slices(&pred, &truth, None).unwrap();
        assert_eq!(s.iou, [Some(0.75), None, Some(0.0)]);
        assert!(close(s.miou, 0.375, 1e-15));
    }

    #[test]
    fn label_region_mask_is_respected() {
        let truth = ClassMap {
            width: 3,
            height: 2,
            data: vec![F, O, X, F, O, X],
        };
        let mut pred = truth.clone();
        pred.set(2, 0, F); // error at (2, 0)
        pred.set(1, 1, X); // error at (1, 1)
        let whole = label_scores(&pred, &truth, None).unwrap();
        assert!(close(whole.pixel_accuracy, 4.0 / 6.0, 1e-15));
        // Region excludes both errors: perfect.
        let region = [true, true, false, true, false, true];
        let s = label_scores(&pred, &truth, Some(&region)).unwrap();
        assert_eq!(s.pixels, 4);
        assert!(close(s.miou, 1.0, 1e-15) && close(s.pixel_accuracy, 1.0, 1e-15));
        // Region of just the two errors, (2,0) truth X pred F and (1,1) truth O pred X: every
        // class present has an empty intersection.
        let region = [false, false, true, false, true, false];
        let s = label_scores(&pred, &truth, Some(&region)).unwrap();
        assert_eq!(s.pixels, 2);
        assert_eq!(s.pixel_accuracy, 0.0);
        assert_eq!(s.iou, [Some(0.0), Some(0.0), Some(0.0)]);
    }

    #[test]
    fn bad_label_input_is_an_error() {
        let a = ClassMap::filled(3, 2, F);
        let b = ClassMap::filled(2, 3, F);
        assert!(matches!(
            label_scores(&a, &b, None),
            Err(ScoringError::SizeMismatch { .. })
        ));
        assert_eq!(
            label_scores(&a, &a, Some(&[true; 5])),
            Err(ScoringError::RegionSize {
                got: 5,
                expected: 6
            })
        );
        assert_eq!(
            label_scores(&a, &a, Some(&[false; 6])),
            Err(ScoringError::EmptyRegion)
        );
        let broken = ClassMap {
            width: 3,
            height: 2,
            data: vec![F; 4],
        };
        assert!(matches!(
            label_scores(&broken, &broken, None),
            Err(ScoringError::MalformedMap { len: 4, .. })
        ));
        assert!(matches!(
            label_scores_slices(&[F], &[F, F], None),
            Err(ScoringError::LengthMismatch { pred: 1, truth: 2 })
        ));
    }
}
