//! How a model's painted colours become map classes again.
//!
//! The MAE is trained with MSE, so where it is unsure between a thin wall and the free space
//! around it, it paints the average of the two colours, and the nearest class colour of that
//! average is free space: walls vanish from every hidden region. A [`LabelRule`] moves the
//! decision boundaries by a per-class offset on the squared colour distance, fitted offline on
//! the training split (`mapmae-eval --fit-labels`) and shipped with the weights as
//! `labels.json`, so the threshold a blurred wall needs is a measured property of the model,
//! not a constant in the code.
//!
//! The offsets are bounded by [`MAX_BIAS`] so an exact class colour (a known pixel, a
//! baseline's output) always decodes to itself: any rule is the identity on clean maps.

use std::path::Path;

use image::RgbImage;
use serde::{Deserialize, Serialize};

use crate::grid::{Class, ClassMap};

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
        self.classify_distances(class_distances(rgb))
    }

    /// The class given the squared distances to each class colour ([`class_distances`]), so a
    /// fit can compute the distances once and try many rules on them.
    pub fn classify_distances(&self, d: [f32; 3]) -> Class {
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

/// Squared distances in unit RGB from `rgb` to each class colour, in [`Class::ALL`] order.
pub fn class_distances(rgb: [u8; 3]) -> [f32; 3] {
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

#[cfg(test)]
mod tests {
    use super::*;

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
