//! What kind of map the caller sent, and how each kind becomes a model input.
//!
//! The MAE only ever sees RGB; the modality decides what counts as known, which colours the
//! prediction snaps back to, and so how a response turns pixels into labels again.

use std::str::FromStr;

use image::{DynamicImage, Rgb, RgbImage};
use serde::{Deserialize, Serialize};

use super::composite::NEUTRAL_FILL;
use super::decode::{decode_image, DecodeLimits};
use super::error::{MapIoError, Result};
use super::palette::{to_labels, Palette, DEFAULT_MAX_PALETTE};
use super::MapInput;
use crate::grid::{Class, ClassMap};

/// Gray level at and above which a binary map pixel is free.
pub const BINARY_THRESHOLD: u8 = 128;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Modality {
    /// Any picture; no labels, the prediction is returned as colours.
    Rgb,
    /// Label colours from a palette (the caller's, or the visible distinct colours).
    Semantic,
    /// Bright = free, dark = occupied, thresholded at [`BINARY_THRESHOLD`].
    Binary,
    /// The 3-class colours of `grid::Class` (also what occupancy grids become).
    Occupancy,
}

impl Modality {
    /// The wire name.
    pub fn as_str(self) -> &'static str {
        match self {
            Modality::Rgb => "rgb",
            Modality::Semantic => "semantic",
            Modality::Binary => "binary",
            Modality::Occupancy => "occupancy",
        }
    }
}

impl FromStr for Modality {
    type Err = MapIoError;
    fn from_str(s: &str) -> Result<Modality> {
        match s.trim().to_ascii_lowercase().as_str() {
            "rgb" => Ok(Modality::Rgb),
            "semantic" => Ok(Modality::Semantic),
            "binary" => Ok(Modality::Binary),
            "occupancy" => Ok(Modality::Occupancy),
            _ => Err(MapIoError::UnknownModality { text: s.into() }),
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct ModalityOptions {
    /// The caller's semantic palette; `None` derives it from the visible colours.
    pub palette: Option<Palette>,
    /// Cap on a derived palette.
    pub max_palette: usize,
}

impl Default for ModalityOptions {
    fn default() -> Self {
        ModalityOptions {
            palette: None,
            max_palette: DEFAULT_MAX_PALETTE,
        }
    }
}

/// A decoded map ready for masking and framing.
#[derive(Debug, Clone, PartialEq)]
pub struct DecodedMap {
    pub modality: Modality,
    pub input: MapInput,
    /// The colours predictions snap to; `None` for `Rgb`.
    pub palette: Option<Palette>,
}

/// Decodes image bytes (PNG/PGM) as `modality`.
pub fn decode_map(
    bytes: &[u8],
    modality: Modality,
    opts: &ModalityOptions,
    limits: &DecodeLimits,
) -> Result<DecodedMap> {
    let img = decode_image(bytes, limits)?;
    map_from_image(&img, modality, opts)
}

/// Fully transparent pixels (alpha 0) carry no colour, so they are unknown in every modality;
/// every other pixel is known. Binary maps are cleaned to pure white/black so the model sees the
/// two labels it will be asked to predict, not scanner gray.
pub fn map_from_image(
    img: &DynamicImage,
    modality: Modality,
    opts: &ModalityOptions,
) -> Result<DecodedMap> {
    let (w, h) = (img.width(), img.height());
    if w == 0 || h == 0 {
        return Err(MapIoError::ZeroSize {
            width: w as u64,
            height: h as u64,
        });
    }
    let rgba = img.to_rgba8();
    let known: Vec<bool> = rgba.pixels().map(|p| p[3] > 0).collect();
    let mut rgb = RgbImage::new(w, h);
    for (o, p) in rgb.pixels_mut().zip(rgba.pixels()) {
        *o = Rgb([p[0], p[1], p[2]]);
    }
    let palette = match modality {
        Modality::Rgb => None,
        Modality::Occupancy => Some(Palette::classes()),
        Modality::Binary => {
            let pal = Palette::binary();
            for p in rgb.pixels_mut() {
                let sum = p[0] as u16 + p[1] as u16 + p[2] as u16;
                let free = sum >= 3 * BINARY_THRESHOLD as u16;
                *p = Rgb(pal.colors()[if free { 0 } else { 1 }]);
            }
            Some(pal)
        }
        Modality::Semantic => Some(match &opts.palette {
            Some(p) => p.clone(),
            None => Palette::from_visible(&rgb, &known, opts.max_palette)?,
        }),
    };
    for (p, &k) in rgb.pixels_mut().zip(&known) {
        if !k {
            *p = Rgb(NEUTRAL_FILL);
        }
    }
    Ok(DecodedMap {
        modality,
        input: MapInput::new(rgb, known)?,
        palette,
    })
}

impl DecodedMap {
    /// The map as the classes a planner reads: the 3-class colours by nearest colour, a binary
    /// map as free (bright) and occupied (dark). Other modalities carry no classes.
    pub fn classes(&self) -> Result<ClassMap> {
        let rgb = &self.input.rgb;
        match (self.modality, &self.palette) {
            (Modality::Occupancy, _) => Ok(ClassMap::from_rgb_nearest(rgb)),
            (Modality::Binary, Some(pal)) => Ok(ClassMap {
                width: self.input.width(),
                height: self.input.height(),
                data: to_labels(rgb, pal)
                    .iter()
                    .map(|&l| if l == 0 { Class::Free } else { Class::Occupied })
                    .collect(),
            }),
            (m, _) => Err(MapIoError::NotLabelled {
                modality: m.as_str(),
            }),
        }
    }
}

/// An occupancy grid's classes (image space) as a model input in the 3-class colours.
pub fn map_from_classes(classes: &ClassMap, known: Vec<bool>) -> Result<DecodedMap> {
    let mut rgb = classes.to_rgb();
    if known.len() != classes.data.len() {
        return Err(MapIoError::LengthMismatch {
            what: "known mask",
            expected: classes.data.len(),
            got: known.len(),
        });
    }
    for (p, &k) in rgb.pixels_mut().zip(&known) {
        if !k {
            *p = Rgb(NEUTRAL_FILL);
        }
    }
    Ok(DecodedMap {
        modality: Modality::Occupancy,
        input: MapInput::new(rgb, known)?,
        palette: Some(Palette::classes()),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Class;
    use crate::mapio::decode::tests::png_bytes;
    use crate::mapio::palette::to_labels;

    #[test]
    fn binary_thresholds_at_128_and_labels_as_classes() {
        let g = image::GrayImage::from_raw(4, 1, vec![0, 127, 128, 255]).unwrap();
        let d = map_from_image(
            &DynamicImage::ImageLuma8(g),
            Modality::Binary,
            &ModalityOptions::default(),
        )
        .unwrap();
        let labels = to_labels(&d.input.rgb, d.palette.as_ref().unwrap());
        assert_eq!(
            labels,
            vec![
                Class::Occupied as u8,
                Class::Occupied as u8,
                Class::Free as u8,
                Class::Free as u8
            ]
        );
        assert!(d.input.known.iter().all(|&k| k));
    }

    #[test]
    fn transparent_pixels_are_unknown_and_semantic_palette_is_derived() {
        let rgba =
            image::RgbaImage::from_raw(3, 1, vec![10, 20, 30, 255, 200, 0, 0, 0, 10, 20, 30, 128])
                .unwrap();
        let d = map_from_image(
            &DynamicImage::ImageRgba8(rgba),
            Modality::Semantic,
            &ModalityOptions::default(),
        )
        .unwrap();
        assert_eq!(d.input.known, vec![true, false, true]);
        assert_eq!(d.palette.unwrap().colors(), &[[10, 20, 30]]);
        assert_eq!(d.input.rgb.get_pixel(1, 0).0, NEUTRAL_FILL);
    }

    #[test]
    fn decode_map_from_png_bytes_with_caller_palette() {
        let mut img = RgbImage::new(2, 2);
        img.put_pixel(0, 0, Rgb([250, 5, 5]));
        let pal = Palette::classes();
        let d = decode_map(
            &png_bytes(&img),
            Modality::Semantic,
            &ModalityOptions {
                palette: Some(pal.clone()),
                ..Default::default()
            },
            &DecodeLimits::default(),
        )
        .unwrap();
        assert_eq!(d.palette, Some(pal));
        // Known pixels keep their exact colour (no snapping of the input).
        assert_eq!(d.input.rgb.get_pixel(0, 0).0, [250, 5, 5]);
        let mut many = RgbImage::new(40, 1);
        for (x, _, p) in many.enumerate_pixels_mut() {
            *p = Rgb([x as u8, 0, 0]);
        }
        assert!(matches!(
            decode_map(
                &png_bytes(&many),
                Modality::Semantic,
                &ModalityOptions::default(),
                &DecodeLimits::default()
            ),
            Err(MapIoError::TooManyColours { max: 32 })
        ));
        assert_eq!("Binary".parse::<Modality>().unwrap(), Modality::Binary);
        assert!(matches!(
            "lidar".parse::<Modality>(),
            Err(MapIoError::UnknownModality { .. })
        ));
    }

    #[test]
    fn classes_become_class_colours_with_neutral_unknowns() {
        let mut c = ClassMap::filled(2, 1, Class::Occupied);
        c.set(1, 0, Class::Outside);
        let d = map_from_classes(&c, vec![true, false]).unwrap();
        assert_eq!(d.input.rgb.get_pixel(0, 0).0, [255, 0, 0]);
        assert_eq!(d.input.rgb.get_pixel(1, 0).0, NEUTRAL_FILL);
        assert!(map_from_classes(&c, vec![true]).is_err());
    }
}
