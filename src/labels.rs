//! How a model's painted colours become map classes again.
//!
//! The MAE is trained with MSE, so where it is unsure between a thin wall and the free space
//! around it, it paints the average of the two colours, and the nearest class colour of that
//! average is free space: walls vanish from every hidden region. A [`LabelRule`] moves the
//! decision boundaries by a per-class offset on the squared colour distance, fitted on the
//! training split ([`fit`]) and shipped with the weights as `labels.json`, so the threshold a
//! blurred wall needs is a measured property of the model, not a constant in the code.
//!
//! The offsets are bounded by [`MAX_BIAS`] so an exact class colour (a known pixel, a
//! baseline's output) always decodes to itself: any rule is the identity on clean maps.

use std::path::Path;

use image::RgbImage;
use serde::{Deserialize, Serialize};

use crate::grid::{Class, ClassMap};
use crate::scoring::LabelScores;

/// The file a model directory may carry next to `config.json`.
pub const FILE_NAME: &str = "labels.json";

/// Exact class colours are 2.0 apart in squared unit RGB; offsets below half of that keep each
/// exact colour nearest to itself.
pub const MAX_BIAS: f32 = 0.99;

#[derive(Debug, thiserror::Error)]
pub enum LabelError {
    #[error("reading {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{path} is not a label rule: {message}")]
    Parse { path: String, message: String },
    #[error("invalid label rule: {0}")]
    Invalid(String),
}

/// Class = argmin over classes of (squared distance in unit RGB to the class colour − bias).
/// All-zero biases are nearest-colour labelling.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LabelRule {
    /// Per class in [`Class::ALL`] order (free, occupied, outside); larger favours the class.
    pub bias: [f32; 3],
}

impl Default for LabelRule {
    fn default() -> Self {
        LabelRule::NEAREST
    }
}

/// What `labels.json` holds: the rule and how it was obtained, for the model card.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LabelFile {
    pub rule: LabelRule,
    /// Free text: data, masks and objective of the fit.
    #[serde(default)]
    pub fitted_on: String,
    /// The objective at the fitted rule and at nearest-colour labelling.
    #[serde(default)]
    pub score: Option<f64>,
    #[serde(default)]
    pub score_nearest: Option<f64>,
}

impl LabelRule {
    pub const NEAREST: LabelRule = LabelRule { bias: [0.0; 3] };

    pub fn validate(&self) -> Result<(), LabelError> {
        if let Some(b) = self
            .bias
            .iter()
            .find(|b| !b.is_finite() || b.abs() > MAX_BIAS)
        {
            return Err(LabelError::Invalid(format!(
                "bias {b} is outside ±{MAX_BIAS}; larger offsets would relabel exact class colours"
            )));
        }
        Ok(())
    }

    /// The class of one painted colour.
    pub fn classify_rgb(&self, rgb: [u8; 3]) -> Class {
        let d = distances(rgb);
        self.pick(d)
    }

    fn pick(&self, d: [f32; 3]) -> Class {
        let mut best = 0;
        let mut best_s = f32::INFINITY;
        for (c, (&dc, &bc)) in d.iter().zip(&self.bias).enumerate() {
            let s = dc - bc;
            if s < best_s {
                best_s = s;
                best = c;
            }
        }
        Class::ALL[best]
    }

    /// Labels a whole painted map.
    pub fn classify(&self, img: &RgbImage) -> ClassMap {
        ClassMap {
            width: img.width() as usize,
            height: img.height() as usize,
            data: img.pixels().map(|p| self.classify_rgb(p.0)).collect(),
        }
    }

    /// The rule shipped in `dir`, or nearest-colour labelling when the directory has none.
    pub fn load_dir(dir: &Path) -> Result<LabelRule, LabelError> {
        let path = dir.join(FILE_NAME);
        if !path.exists() {
            return Ok(LabelRule::NEAREST);
        }
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(&path).map_err(|source| LabelError::Io {
            path: shown.clone(),
            source,
        })?;
        let file: LabelFile = serde_json::from_str(&text).map_err(|e| LabelError::Parse {
            path: shown.clone(),
            message: e.to_string(),
        })?;
        file.rule.validate().map_err(|e| LabelError::Parse {
            path: shown,
            message: e.to_string(),
        })?;
        Ok(file.rule)
    }
}

/// Squared distances in unit RGB from `rgb` to each class colour.
fn distances(rgb: [u8; 3]) -> [f32; 3] {
    Class::ALL.map(|c| {
        let k = c.rgb();
        (0..3)
            .map(|i| {
                let d = (rgb[i] as f32 - k[i] as f32) / 255.0;
                d * d
            })
            .sum()
    })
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
    ) -> Result<FitSample, LabelError> {
        let n = truth.width * truth.height;
        if painted.width() as usize != truth.width
            || painted.height() as usize != truth.height
            || hidden.len() != n
            || truth.data.len() != n
        {
            return Err(LabelError::Invalid(
                "prediction, truth and hidden mask differ in size".into(),
            ));
        }
        let (mut dist, mut t) = (Vec::new(), Vec::new());
        for (i, p) in painted.pixels().enumerate() {
            if hidden[i] {
                dist.push(distances(p.0));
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
            conf[t as usize][rule.pick(*d) as usize] += 1;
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
pub fn fit(samples: &[FitSample], steps: usize) -> Result<(LabelRule, f64), LabelError> {
    if samples.is_empty() || steps < 2 {
        return Err(LabelError::Invalid(
            "a fit needs samples and at least 2 steps per axis".into(),
        ));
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

    #[test]
    fn exact_colours_decode_to_themselves_under_any_valid_rule() {
        for b1 in [-MAX_BIAS, 0.0, MAX_BIAS] {
            for b2 in [-MAX_BIAS, 0.0, MAX_BIAS] {
                for b0 in [-MAX_BIAS, MAX_BIAS] {
                    let r = LabelRule { bias: [b0, b1, b2] };
                    r.validate().unwrap();
                    for c in Class::ALL {
                        assert_eq!(r.classify_rgb(c.rgb()), c, "{r:?}");
                    }
                }
            }
        }
        assert!(LabelRule {
            bias: [0.0, 1.5, 0.0]
        }
        .validate()
        .is_err());
        assert!(LabelRule {
            bias: [f32::NAN, 0.0, 0.0]
        }
        .validate()
        .is_err());
    }

    #[test]
    fn nearest_rule_matches_nearest_colour() {
        for rgb in [
            [10, 240, 3],
            [200, 30, 30],
            [0, 0, 180],
            [128, 128, 0],
            [90, 90, 90],
        ] {
            assert_eq!(LabelRule::NEAREST.classify_rgb(rgb), Class::nearest(rgb));
        }
    }

    #[test]
    fn a_wall_bias_turns_a_blurred_wall_into_a_wall() {
        // Halfway between wall red and free green, a bit greener: nearest says free.
        let blurred = [110, 145, 0];
        assert_eq!(LabelRule::NEAREST.classify_rgb(blurred), Class::Free);
        let r = LabelRule {
            bias: [0.0, 0.3, 0.0],
        };
        assert_eq!(r.classify_rgb(blurred), Class::Occupied);
    }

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
    fn missing_file_is_nearest_and_a_bad_file_is_an_error() {
        let dir = std::env::temp_dir().join(format!("mapmae-labels-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        assert_eq!(LabelRule::load_dir(&dir).unwrap(), LabelRule::NEAREST);
        let file = LabelFile {
            rule: LabelRule {
                bias: [0.0, 0.25, -0.1],
            },
            fitted_on: "test".into(),
            score: Some(0.5),
            score_nearest: None,
        };
        std::fs::write(dir.join(FILE_NAME), serde_json::to_string(&file).unwrap()).unwrap();
        assert_eq!(LabelRule::load_dir(&dir).unwrap(), file.rule);
        std::fs::write(
            dir.join(FILE_NAME),
            r#"{"rule":{"bias":[0,2,0]},"fitted_on":""}"#,
        )
        .unwrap();
        assert!(LabelRule::load_dir(&dir).is_err());
        std::fs::write(dir.join(FILE_NAME), "not json").unwrap();
        assert!(LabelRule::load_dir(&dir).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
