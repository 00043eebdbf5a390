//! Label colours: how a predicted RGB image becomes labels again.
//!
//! The MAE paints colours, not labels, and its colours drift (a predicted wall is (231, 40, 35),
//! not (255, 0, 0)). Snapping each pixel to the nearest palette colour is what turns its output
//! back into a label map a planner can trust; the palette is therefore part of the request's
//! meaning and is reported back with the labels.

use std::collections::BTreeSet;

use image::{Rgb, RgbImage};
use serde::{Deserialize, Serialize};

use super::error::{MapIoError, Result};
use crate::grid::{color_dist2, Class};

/// Default cap on palette size: semantic maps in the data sets have a handful of labels; a
/// "semantic" upload with hundreds of colours is a photograph or an anti-aliased drawing, and
/// nearest-colour labelling of it would be meaningless.
pub const DEFAULT_MAX_PALETTE: usize = 32;
/// Hard cap: labels are `u8`.
pub const MAX_PALETTE: usize = 256;

/// An ordered list of distinct label colours; label `i` is drawn in `colors[i]`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "Vec<[u8; 3]>", into = "Vec<[u8; 3]>")]
pub struct Palette {
    colors: Vec<[u8; 3]>,
}

impl TryFrom<Vec<[u8; 3]>> for Palette {
    type Error = MapIoError;
    fn try_from(colors: Vec<[u8; 3]>) -> Result<Self> {
        Palette::new(colors)
    }
}

impl From<Palette> for Vec<[u8; 3]> {
    fn from(p: Palette) -> Self {
        p.colors
    }
}

impl Palette {
    /// Validates a caller's palette: non-empty, at most [`MAX_PALETTE`] colours, no colour twice
    /// (two labels with one colour could never be told apart).
    pub fn new(colors: Vec<[u8; 3]>) -> Result<Palette> {
        if colors.is_empty() {
            return Err(MapIoError::EmptyPalette);
        }
        if colors.len() > MAX_PALETTE {
            return Err(MapIoError::PaletteTooLarge {
                len: colors.len(),
                max: MAX_PALETTE,
            });
        }
        for (j, c) in colors.iter().enumerate() {
            if let Some(i) = colors[..j].iter().position(|d| d == c) {
                return Err(MapIoError::DuplicateColour {
                    colour: hex(*c),
                    first: i,
                    second: j,
                });
            }
        }
        Ok(Palette { colors })
    }

    /// The 3-class palette; label ids equal [`Class`] ids.
    pub fn classes() -> Palette {
        Palette {
            colors: Class::ALL.iter().map(|c| c.rgb()).collect(),
        }
    }

    /// White = free (label 0 = `Class::Free`), black = occupied (label 1 = `Class::Occupied`), so
    /// binary labels can be read as classes directly.
    pub fn binary() -> Palette {
        Palette {
            colors: vec![[255, 255, 255], [0, 0, 0]],
        }
    }

    /// The distinct colours of the known pixels, in ascending RGB order (so the label ids do not
    /// depend on where a colour first appears). Fails once more than `max` colours are seen.
    pub fn from_visible(rgb: &RgbImage, known: &[bool], max: usize) -> Result<Palette> {
        let n = rgb.width() as usize * rgb.height() as usize;
        if known.len() != n {
            return Err(MapIoError::LengthMismatch {
                what: "known mask",
                expected: n,
                got: known.len(),
            });
        }
        let max = max.min(MAX_PALETTE);
        let mut set = BTreeSet::new();
        for (p, &k) in rgb.pixels().zip(known) {
            if k && set.insert(p.0) && set.len() > max {
                return Err(MapIoError::TooManyColours { max });
            }
        }
        if set.is_empty() {
            return Err(MapIoError::EmptyPalette);
        }
        Ok(Palette {
            colors: set.into_iter().collect(),
        })
    }

    /// Parses `"#ff0000,#00ff00"` (commas or whitespace between colours, `#` optional), the form
    /// a query string can carry.
    pub fn parse_hex_list(text: &str) -> Result<Palette> {
        let colors = text
            .split(|c: char| c == ',' || c.is_whitespace())
            .filter(|s| !s.is_empty())
            .map(parse_hex)
            .collect::<Result<Vec<_>>>()?;
        Palette::new(colors)
    }

    pub fn colors(&self) -> &[[u8; 3]] {
        &self.colors
    }

    pub fn len(&self) -> usize {
        self.colors.len()
    }

    pub fn is_empty(&self) -> bool {
        self.colors.is_empty()
    }

    /// Index of the nearest colour (squared L2); ties go to the lower label.
    pub fn nearest(&self, rgb: [u8; 3]) -> u8 {
        let mut best = 0usize;
        let mut best_d = u32::MAX;
        for (i, &c) in self.colors.iter().enumerate() {
            let d = color_dist2(rgb, c);
            if d < best_d {
                best_d = d;
                best = i;
            }
        }
        best as u8
    }
}

/// `#rrggbb`, the spelling used in messages and query strings.
pub fn hex(c: [u8; 3]) -> String {
    format!("#{:02x}{:02x}{:02x}", c[0], c[1], c[2])
}

fn parse_hex(s: &str) -> Result<[u8; 3]> {
    let bad = || MapIoError::BadColour {
        text: s.to_string(),
    };
    let t = s.strip_prefix('#').unwrap_or(s);
    if t.len() != 6 || !t.is_ascii() {
        return Err(bad());
    }
    let mut c = [0u8; 3];
    for (i, v) in c.iter_mut().enumerate() {
        *v = u8::from_str_radix(&t[2 * i..2 * i + 2], 16).map_err(|_| bad())?;
    }
    Ok(c)
}

/// Labels every pixel by its nearest palette colour, row-major.
pub fn to_labels(rgb: &RgbImage, palette: &Palette) -> Vec<u8> {
    rgb.pixels().map(|p| palette.nearest(p.0)).collect()
}

/// Draws labels in their palette colours; a label beyond the palette is the caller's mistake.
pub fn labels_to_rgb(
    labels: &[u8],
    width: usize,
    height: usize,
    palette: &Palette,
) -> Result<RgbImage> {
    if labels.len() != width * height {
        return Err(MapIoError::LengthMismatch {
            what: "label map",
            expected: width * height,
            got: labels.len(),
        });
    }
    let mut img = RgbImage::new(width as u32, height as u32);
    for (i, (p, &l)) in img.pixels_mut().zip(labels).enumerate() {
        let c = palette
            .colors
            .get(l as usize)
            .ok_or(MapIoError::LabelOutOfPalette {
                label: l,
                index: i,
                len: palette.len(),
            })?;
        *p = Rgb(*c);
    }
    Ok(img)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_palette_colour_labels_drifted_predictions() {
        let p = Palette::classes();
        let mut img = RgbImage::new(3, 1);
        img.put_pixel(0, 0, Rgb([20, 230, 40]));
        img.put_pixel(1, 0, Rgb([231, 40, 35]));
        img.put_pixel(2, 0, Rgb([60, 60, 200]));
        assert_eq!(to_labels(&img, &p), vec![0, 1, 2]);
        let back = labels_to_rgb(&[0, 1, 2], 3, 1, &p).unwrap();
        assert_eq!(back.get_pixel(1, 0).0, [255, 0, 0]);
        assert_eq!(to_labels(&back, &p), vec![0, 1, 2]);
    }

    #[test]
    fn ties_go_to_the_lower_label() {
        let p = Palette::new(vec![[0, 0, 0], [2, 0, 0]]).unwrap();
        assert_eq!(p.nearest([1, 0, 0]), 0);
        assert_eq!(p.nearest([2, 0, 0]), 1);
    }

    #[test]
    fn palette_from_visible_ignores_unknown_pixels_and_caps() {
        let mut img = RgbImage::new(4, 1);
        img.put_pixel(0, 0, Rgb([9, 9, 9]));
        img.put_pixel(1, 0, Rgb([1, 2, 3]));
        img.put_pixel(2, 0, Rgb([9, 9, 9]));
        img.put_pixel(3, 0, Rgb([250, 0, 0]));
        let p = Palette::from_visible(&img, &[true, true, true, false], 8).unwrap();
        assert_eq!(p.colors(), &[[1, 2, 3], [9, 9, 9]]);
        assert!(matches!(
            Palette::from_visible(&img, &[true; 4], 2),
            Err(MapIoError::TooManyColours { max: 2 })
        ));
        assert!(Palette::from_visible(&img, &[true; 4], 3).is_ok());
        assert!(matches!(
            Palette::from_visible(&img, &[false; 4], 3),
            Err(MapIoError::EmptyPalette)
        ));
        assert!(matches!(
            Palette::from_visible(&img, &[true; 3], 3),
            Err(MapIoError::LengthMismatch { .. })
        ));
    }

    #[test]
    fn caller_palettes_are_validated() {
        assert!(matches!(
            Palette::new(vec![]),
            Err(MapIoError::EmptyPalette)
        ));
        assert!(matches!(
            Palette::new(vec![[1, 1, 1], [2, 2, 2], [1, 1, 1]]),
            Err(MapIoError::DuplicateColour {
                first: 0,
                second: 2,
                ..
            })
        ));
        let p = Palette::parse_hex_list("#00ff00, ff0000 #0000FF").unwrap();
        assert_eq!(p, Palette::classes());
        assert!(matches!(
            Palette::parse_hex_list("#ff00"),
            Err(MapIoError::BadColour { .. })
        ));
        assert!(matches!(
            Palette::parse_hex_list("#gg0000"),
            Err(MapIoError::BadColour { .. })
        ));
        assert!(matches!(
            Palette::parse_hex_list("#ééé"),
            Err(MapIoError::BadColour { .. })
        ));
        let json: Palette = serde_json::from_str("[[0,0,0],[255,255,255]]").unwrap();
        assert_eq!(json.len(), 2);
        assert!(serde_json::from_str::<Palette>("[[0,0,0],[0,0,0]]").is_err());
        assert_eq!(
            serde_json::to_string(&json).unwrap(),
            "[[0,0,0],[255,255,255]]"
        );
    }

    #[test]
    fn labels_beyond_the_palette_are_refused() {
        let p = Palette::binary();
        assert!(matches!(
            labels_to_rgb(&[0, 2], 2, 1, &p),
            Err(MapIoError::LabelOutOfPalette {
                label: 2,
                index: 1,
                len: 2
            })
        ));
        assert!(matches!(
            labels_to_rgb(&[0], 2, 1, &p),
            Err(MapIoError::LengthMismatch { .. })
        ));
    }
}
