//! Fitting the served [`LabelRule`] to a model's raw predictions on the training split.
//!
//! The server only applies a rule (`mapmae::labels`); finding one needs predictions, ground
//! truth and the evaluation's mIoU, all of which are offline concerns, so the search lives here
//! beside the evaluator that feeds it.

use image::RgbImage;
use mapmae::grid::ClassMap;
use mapmae::labels::{class_distances, LabelRule, MAX_BIAS};

use crate::scoring::LabelScores;

#[derive(Debug, thiserror::Error)]
pub enum FitError {
    #[error("prediction, truth and hidden mask differ in size")]
    SizeMismatch,
    #[error("a fit needs samples and at least 2 steps per axis")]
    NothingToSearch,
}

/// The hidden pixels of one prediction, reduced to what a rule needs: the colour distances and
/// the true class. Built once per prediction so a fit can try many rules cheaply.
pub struct FitSample {
    /// Which group (masking scheme) the sample belongs to; the objective averages groups.
    pub group: usize,
    dist: Vec<[f32; 3]>,
    truth: Vec<u8>,
}

impl FitSample {
    /// `painted` is the model's raw output, `truth` the true map, `hidden` the pixels to score.
    pub fn new(
        group: usize,
        painted: &RgbImage,
        truth: &ClassMap,
        hidden: &[bool],
    ) -> Result<FitSample, FitError> {
        let n = truth.width * truth.height;
        if painted.width() as usize != truth.width
            || painted.height() as usize != truth.height
            || hidden.len() != n
            || truth.data.len() != n
        {
            return Err(FitError::SizeMismatch);
        }
        let (mut dist, mut t) = (Vec::new(), Vec::new());
        for (i, p) in painted.pixels().enumerate() {
            if hidden[i] {
                dist.push(class_distances(p.0));
                t.push(truth.data[i] as u8);
            }
        }
        Ok(FitSample {
            group,
            dist,
            truth: t,
        })
    }

    /// Per-map masked mIoU under `rule` (absent classes skipped, as in the evaluation); `None`
    /// when nothing is hidden.
    fn miou(&self, rule: &LabelRule) -> Option<f64> {
        let mut conf = [[0u64; 3]; 3];
        for (d, &t) in self.dist.iter().zip(&self.truth) {
            conf[t as usize][rule.classify_distances(*d) as usize] += 1;
        }
        LabelScores::from_confusion(conf).ok().map(|s| s.miou)
    }
}

/// The mean over groups of the mean per-sample masked mIoU: the evaluation's headline number.
pub fn objective(samples: &[FitSample], rule: &LabelRule) -> f64 {
    let groups = samples.iter().map(|s| s.group + 1).max().unwrap_or(0);
    let mut sum = vec![0f64; groups];
    let mut n = vec![0usize; groups];
    for s in samples {
        if let Some(m) = s.miou(rule) {
            sum[s.group] += m;
            n[s.group] += 1;
        }
    }
    let means: Vec<f64> = sum
        .iter()
        .zip(&n)
        .filter(|(_, &k)| k > 0)
        .map(|(s, &k)| s / k as f64)
        .collect();
    if means.is_empty() {
        0.0
    } else {
        means.iter().sum::<f64>() / means.len() as f64
    }
}

/// Grid search of the occupied and outside offsets (free stays 0: only differences matter),
/// `steps` values per axis over ±[`MAX_BIAS`], then one finer pass around the best. Returns the
/// best rule and its objective; nearest-colour labelling wins ties, so a model whose colours
/// are already clean keeps the plain rule.
pub fn fit(samples: &[FitSample], steps: usize) -> Result<(LabelRule, f64), FitError> {
    if samples.is_empty() || steps < 2 {
        return Err(FitError::NothingToSearch);
    }
    let mut best = LabelRule::NEAREST;
    let mut best_score = objective(samples, &best);
    let search = |lo: [f32; 2], hi: [f32; 2], best: &mut LabelRule, best_score: &mut f64| {
        for i in 0..steps {
            for j in 0..steps {
                let t = |k: usize, a: f32, b: f32| a + (b - a) * k as f32 / (steps - 1) as f32;
                let rule = LabelRule {
                    bias: [
                        0.0,
                        t(i, lo[0], hi[0]).clamp(-MAX_BIAS, MAX_BIAS),
                        t(j, lo[1], hi[1]).clamp(-MAX_BIAS, MAX_BIAS),
                    ],
                };
                let s = objective(samples, &rule);
                if s > *best_score {
                    *best_score = s;
                    *best = rule;
                }
            }
        }
    };
    search([-MAX_BIAS; 2], [MAX_BIAS; 2], &mut best, &mut best_score);
    let cell = 2.0 * MAX_BIAS / (steps - 1) as f32;
    let c = [best.bias[1], best.bias[2]];
    search(
        [c[0] - cell, c[1] - cell],
        [c[0] + cell, c[1] + cell],
        &mut best,
        &mut best_score,
    );
    Ok((best, best_score))
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::Rgb;
    use mapmae::grid::Class;

    /// A painted map whose walls are blurred towards free: the fit must find a positive
    /// occupied offset that recovers them, and score better than nearest-colour labelling.
    #[test]
    fn fit_recovers_blurred_walls() {
        let (w, h) = (16usize, 16usize);
        let mut truth = ClassMap {
            width: w,
            height: h,
            data: vec![Class::Free; w * h],
        };
        let mut painted = RgbImage::from_pixel(w as u32, h as u32, Rgb([0, 255, 0]));
        for y in 0..h {
            truth.data[y * w + 7] = Class::Occupied;
            painted.put_pixel(7, y as u32, Rgb([110, 145, 0]));
        }
        for x in 12..w {
            for y in 0..h {
                truth.data[y * w + x] = Class::Outside;
                painted.put_pixel(x as u32, y as u32, Rgb([0, 60, 200]));
            }
        }
        let hidden = vec![true; w * h];
        let s = vec![FitSample::new(0, &painted, &truth, &hidden).unwrap()];
        let plain = objective(&s, &LabelRule::NEAREST);
        let (rule, score) = fit(&s, 9).unwrap();
        assert!(plain < 0.7, "{plain}");
        assert!((score - 1.0).abs() < 1e-9, "{score} {rule:?}");
        assert!(rule.bias[1] > 0.0);
        assert_eq!(rule.classify(&painted), truth);
    }

    #[test]
    fn mismatched_inputs_and_an_empty_search_are_errors() {
        let truth = ClassMap::filled(4, 4, Class::Free);
        let painted = RgbImage::new(4, 3);
        assert!(matches!(
            FitSample::new(0, &painted, &truth, &[true; 16]),
            Err(FitError::SizeMismatch)
        ));
        let painted = RgbImage::new(4, 4);
        assert!(matches!(
            FitSample::new(0, &painted, &truth, &[true; 15]),
            Err(FitError::SizeMismatch)
        ));
        let s = vec![FitSample::new(0, &painted, &truth, &[true; 16]).unwrap()];
        assert!(matches!(fit(&[], 9), Err(FitError::NothingToSearch)));
        assert!(matches!(fit(&s, 1), Err(FitError::NothingToSearch)));
    }
}
