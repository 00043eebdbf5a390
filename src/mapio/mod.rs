//! Map I/O: the one place where caller bytes become model inputs and model outputs become
//! caller formats again. No HTTP, no tensors: the HTTP layer maps [`MapIoError`] to status
//! codes, the engine receives 224x224 frames and their effective masks.
//!
//! Request path: decode ([`decode`], [`map_server`], [`occupancy`]) -> [`modality`] -> [`prepare`]
//! (pixel mask, [`framing`], patch rounding in [`mask`]) -> model -> [`assemble`] (stitch +
//! paste-back in [`composite`]) -> labels ([`palette`]) / grids ([`occupancy`], [`map_server`]) /
//! images ([`encode`]).

pub mod composite;
pub mod decode;
pub mod encode;
pub mod error;
pub mod framing;
pub mod map_server;
pub mod mask;
pub mod modality;
pub mod occupancy;
pub mod palette;

use image::RgbImage;

pub use composite::{composite, neutral_filled, NEUTRAL_FILL};
pub use decode::{decode_image, DecodeLimits};
pub use error::{MapIoError, Result};
pub use framing::{frame, frame_with, unframe, unframe_values, FrameOptions, Framed, Framing};
pub use mask::{effective_mask, EffectiveMask, MaskSpec};
pub use modality::{decode_map, DecodedMap, Modality, ModalityOptions};
pub use occupancy::{classes_to_grid, grid_to_classes, uncertainty_to_grid, OccupancyGrid};
pub use palette::{labels_to_rgb, to_labels, Palette};

/// A map of any size in model colours, with the pixels the caller actually observed.
#[derive(Debug, Clone, PartialEq)]
pub struct MapInput {
    pub rgb: RgbImage,
    /// Per pixel, row-major `y * width + x`.
    pub known: Vec<bool>,
}

impl MapInput {
    pub fn new(rgb: RgbImage, known: Vec<bool>) -> Result<MapInput> {
        let n = rgb.width() as usize * rgb.height() as usize;
        if known.len() != n {
            return Err(MapIoError::LengthMismatch {
                what: "known mask",
                expected: n,
                got: known.len(),
            });
        }
        Ok(MapInput { rgb, known })
    }

    pub fn width(&self) -> usize {
        self.rgb.width() as usize
    }

    pub fn height(&self) -> usize {
        self.rgb.height() as usize
    }
}

/// Knobs of [`prepare`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PrepareOptions {
    /// Known-pixel fraction a patch needs to be visible, in (0, 1].
    pub threshold: f32,
    pub frame: FrameOptions,
    /// Limits for decoding a pixel-mask PNG.
    pub limits: DecodeLimits,
}

impl Default for PrepareOptions {
    fn default() -> Self {
        PrepareOptions {
            threshold: mask::DEFAULT_THRESHOLD,
            frame: FrameOptions::default(),
            limits: DecodeLimits::default(),
        }
    }
}

/// Everything the engine needs, and everything [`assemble`] needs afterwards.
#[derive(Debug, Clone, PartialEq)]
pub struct Prepared {
    /// The map with `known` narrowed by the mask request: exactly the pixels pasted back.
    pub input: MapInput,
    /// Model frames: each tile's `rgb` is neutral-filled wherever its `known` is false, and its
    /// `known` equals its mask's `known`.
    pub framed: Framed,
    /// One effective mask per tile, in tile order.
    pub masks: Vec<EffectiveMask>,
}

/// Applies a mask request to a map and cuts it into model frames. Patch-level requests address
/// the single frame of a map of at most 224x224 (top-left placement, so patch indices are the
/// caller's); on a tiled map they are refused.
pub fn prepare(map: &MapInput, spec: &MaskSpec, opts: &PrepareOptions) -> Result<Prepared> {
    mask::validate_threshold(opts.threshold)?;
    let requested = spec.requested_patches()?;
    let (w, h) = (map.width(), map.height());
    let mut known = map.known.clone();
    if let Some(pk) = spec.pixel_known(w, h, &opts.limits)? {
        for (k, p) in known.iter_mut().zip(pk) {
            *k &= p;
        }
    }
    let mut input = MapInput::new(map.rgb.clone(), known)?;
    let mut framed = frame_with(&input, &opts.frame)?;
    if requested.is_some() && framed.tiles.len() > 1 {
        return Err(MapIoError::PatchMaskOnTiledMap {
            spec: spec.name(),
            width: w,
            height: h,
        });
    }
    let mut masks = Vec::with_capacity(framed.tiles.len());
    for tile in &mut framed.tiles {
        let m = effective_mask(&tile.known, requested.as_ref(), opts.threshold)?;
        tile.rgb = neutral_filled(&tile.rgb, &m.known)?;
        tile.known = m.known.clone();
        masks.push(m);
    }
    if requested.is_some() {
        // Single top-left frame: frame pixel (x, y) is map pixel (x, y).
        let side = framing::TILE;
        for y in 0..h {
            for x in 0..w {
                input.known[y * w + x] = framed.tiles[0].known[y * side + x];
            }
        }
    }
    Ok(Prepared {
        input,
        framed,
        masks,
    })
}

/// Stitches per-tile predictions and pastes every known pixel back bit-identically.
pub fn assemble(prepared: &Prepared, predictions: &[RgbImage]) -> Result<RgbImage> {
    let stitched = unframe(&prepared.framed.framing, predictions)?;
    composite(&prepared.input.rgb, &prepared.input.known, &stitched)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{Class, ClassMap};
    use crate::mapio::occupancy::{Thresholds, ToGridOptions};
    use image::Rgb;

    fn fully_known(rgb: RgbImage) -> MapInput {
        let n = rgb.width() as usize * rgb.height() as usize;
        MapInput::new(rgb, vec![true; n]).unwrap()
    }

    #[test]
    fn occupancy_grid_end_to_end_keeps_observed_cells_and_georeferencing() {
        // 300x120 grid (tiled in x), unknown right third, asymmetric walls.
        let (w, h) = (300usize, 120usize);
        let mut data = vec![0i8; w * h];
        for gy in 0..h {
            for gx in 0..w {
                let i = gy * w + gx;
                data[i] = if gx >= 200 {
                    -1
                } else if gy == 3 || gx == 17 {
                    100
                } else {
                    0
                };
            }
        }
        let mut grid = occupancy::tests::grid(w as u32, h as u32, data.clone());
        grid.header.frame_id = "odom".into();
        let gc = grid_to_classes(&grid, &Thresholds::default(), &DecodeLimits::default()).unwrap();
        let d = modality::map_from_classes(&gc.classes, gc.known.clone()).unwrap();
        let p = prepare(
            &d.input,
            &MaskSpec::UnknownCells,
            &PrepareOptions::default(),
        )
        .unwrap();
        assert_eq!(p.framed.tiles.len(), 2);
        // A fake model: predicts occupied everywhere.
        let preds: Vec<RgbImage> = p
            .framed
            .tiles
            .iter()
            .map(|_| RgbImage::from_pixel(224, 224, Rgb(Class::Occupied.rgb())))
            .collect();
        let comp = assemble(&p, &preds).unwrap();
        let classes = ClassMap::from_rgb_nearest(&comp);
        // Grid row 3 is image row h-1-3: still a wall after the round trip; a free cell stays free.
        assert_eq!(classes.get(50, h - 1 - 3), Class::Occupied);
        assert_eq!(classes.get(50, h - 1 - 4), Class::Free);
        let out = classes_to_grid(
            &grid,
            &classes,
            &p.input.known,
            None,
            &ToGridOptions::default(),
        )
        .unwrap();
        assert_eq!(out.header, grid.header);
        assert_eq!(out.info, grid.info);
        for (i, (&a, &b)) in data.iter().zip(&out.data).enumerate() {
            if a >= 0 {
                assert_eq!(a, b, "observed cell {i}");
            } else {
                assert_eq!(b, 100, "predicted cell {i}");
            }
        }
    }

    #[test]
    fn fov_rings_hide_ground_truth_from_paste_back() {
        let mut rgb = RgbImage::new(224, 224);
        for (x, y, p) in rgb.enumerate_pixels_mut() {
            *p = Rgb([x as u8, y as u8, 9]);
        }
        let map = fully_known(rgb.clone());
        let p = prepare(
            &map,
            &MaskSpec::FovRings { rings: 2 },
            &PrepareOptions::default(),
        )
        .unwrap();
        assert_eq!(p.masks[0].visible.len(), 100);
        assert!((p.masks[0].mask_ratio - 0.4898).abs() < 1e-3);
        // The model input hides the ring: neutral there, original in the centre.
        assert_eq!(p.framed.tiles[0].rgb.get_pixel(5, 5).0, NEUTRAL_FILL);
        assert_eq!(
            p.framed.tiles[0].rgb.get_pixel(100, 100),
            rgb.get_pixel(100, 100)
        );
        let pred = RgbImage::from_pixel(224, 224, Rgb([1, 2, 3]));
        let out = assemble(&p, &[pred]).unwrap();
        assert_eq!(
            out.get_pixel(5, 5).0,
            [1, 2, 3],
            "ring pixel must be predicted"
        );
        assert_eq!(out.get_pixel(100, 100), rgb.get_pixel(100, 100));
    }

    #[test]
    fn pixel_mask_and_patch_masks_on_tiled_maps() {
        use crate::mapio::encode::{base64_encode, encode_png_gray};
        let map = fully_known(RgbImage::new(300, 100));
        let err = prepare(
            &map,
            &MaskSpec::Visible { patches: vec![0] },
            &PrepareOptions::default(),
        );
        assert!(matches!(err, Err(MapIoError::PatchMaskOnTiledMap { .. })));
        // Pixel mask: the left 40 columns known.
        let m =
            image::GrayImage::from_fn(300, 100, |x, _| image::Luma([if x < 40 { 255 } else { 0 }]));
        let spec = MaskSpec::PixelMask {
            png: base64_encode(&encode_png_gray(&m).unwrap()),
        };
        let p = prepare(&map, &spec, &PrepareOptions::default()).unwrap();
        assert_eq!(p.input.known.iter().filter(|&&k| k).count(), 40 * 100);
        // Tile 0: columns 0..2 of patches fully known in rows 0..6 (100 px = 6.25 patch rows).
        assert_eq!(p.masks[0].visible.len(), 2 * 6);
        assert!(p.masks[1].visible.is_empty());
        assert!(matches!(
            prepare(
                &map,
                &MaskSpec::UnknownCells,
                &PrepareOptions {
                    threshold: 0.0,
                    ..Default::default()
                }
            ),
            Err(MapIoError::Threshold { .. })
        ));
    }
}
