//! Maps of any size onto the model's 224x224 frame, and per-frame predictions back.
//!
//! Resizing a building to 224 px destroys its 1-3 px walls (data README), so the service never
//! resamples. A map that fits is letterboxed at the top-left corner: map pixel (x, y) is frame
//! pixel (x, y), so patch indices and grid strings in requests and responses mean the caller's own
//! coordinates, and the padding is unknown, hence masked and never pasted back. A larger map is
//! cut into full 224x224 tiles spread evenly with at least `overlap` pixels between neighbours;
//! an axis that fits in 224 is padded the same way. Stitching keeps, for each pixel, the tile
//! where it lies farthest from a seam (a tile edge inside the map; edges on the map boundary are
//! not seams), because MAE predictions are worst where context is cut off.

use image::{Rgb, RgbImage};
use serde::{Deserialize, Serialize};

use super::composite::NEUTRAL_FILL;
use super::error::{MapIoError, Result};
use super::MapInput;
use crate::grid::MAP_SIZE;

/// Side of one frame.
pub const TILE: usize = MAP_SIZE;
/// Default minimum overlap between neighbouring tiles: two patches, so every seam pixel has a
/// tile in which it is at least 16 px from the edge.
pub const DEFAULT_OVERLAP: usize = 32;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct FrameOptions {
    /// Minimum overlap in pixels between neighbouring tiles; below [`TILE`].
    pub overlap: usize,
}

impl Default for FrameOptions {
    fn default() -> Self {
        FrameOptions {
            overlap: DEFAULT_OVERLAP,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum FramingMode {
    /// One frame, map at its top-left, the rest unknown padding.
    Letterbox,
    /// Several full frames.
    Tiles,
}

/// Top-left corner of a tile in map pixels (it may extend past the map on an axis of < 224).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct TileRect {
    pub x: usize,
    pub y: usize,
}

/// How a map was framed: serialisable so a response can state it, and all `unframe` needs.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Framing {
    pub mode: FramingMode,
    pub map_width: usize,
    pub map_height: usize,
    pub tile_size: usize,
    pub overlap: usize,
    /// Tile x offsets (columns) and y offsets (rows); tiles are row-major over these.
    pub xs: Vec<usize>,
    pub ys: Vec<usize>,
    /// Every tile's corner, index = row * xs.len() + col.
    pub tiles: Vec<TileRect>,
}

/// Offsets along one axis: a single 0 if the axis fits, else the fewest tiles whose overlaps
/// are all >= `overlap`, first at 0 and last flush with the end.
fn offsets(len: usize, overlap: usize) -> Vec<usize> {
    if len <= TILE {
        return vec![0];
    }
    let stride = TILE - overlap;
    let n = (len - overlap).div_ceil(stride);
    (0..n).map(|i| i * (len - TILE) / (n - 1)).collect()
}

impl Framing {
    /// The framing of a `width x height` map (geometry only).
    pub fn plan(width: usize, height: usize, opts: &FrameOptions) -> Result<Framing> {
        if width == 0 || height == 0 {
            return Err(MapIoError::ZeroSize {
                width: width as u64,
                height: height as u64,
            });
        }
        if opts.overlap >= TILE {
            return Err(MapIoError::Overlap {
                overlap: opts.overlap,
                tile: TILE,
            });
        }
        let xs = offsets(width, opts.overlap);
        let ys = offsets(height, opts.overlap);
        let tiles = ys
            .iter()
            .flat_map(|&y| xs.iter().map(move |&x| TileRect { x, y }))
            .collect::<Vec<_>>();
        Ok(Framing {
            mode: if tiles.len() == 1 {
                FramingMode::Letterbox
            } else {
                FramingMode::Tiles
            },
            map_width: width,
            map_height: height,
            tile_size: TILE,
            overlap: opts.overlap,
            xs,
            ys,
            tiles,
        })
    }

    pub fn len(&self) -> usize {
        self.tiles.len()
    }

    pub fn is_empty(&self) -> bool {
        self.tiles.is_empty()
    }

    /// For each map coordinate along one axis, the tile offset index that keeps it farthest from
    /// a seam (ties: the earlier tile). Choosing per axis is exact: the score of a tile is the
    /// minimum of its x and y seam distances, and the maximum over a grid of tiles of
    /// min(a_col, b_row) is min(max a_col, max b_row).
    fn best_per_axis(offs: &[usize], len: usize) -> Result<Vec<usize>> {
        (0..len)
            .map(|p| {
                let mut best = None;
                for (i, &o) in offs.iter().enumerate() {
                    if p < o || p >= o + TILE {
                        continue;
                    }
                    let left = if o > 0 { p - o } else { usize::MAX };
                    let right = if o + TILE < len {
                        o + TILE - 1 - p
                    } else {
                        usize::MAX
                    };
                    let score = left.min(right);
                    if best.is_none_or(|(_, b)| score > b) {
                        best = Some((i, score));
                    }
                }
                best.map(|(i, _)| i).ok_or(MapIoError::BadFraming {
                    detail: format!("map coordinate {p} lies in no tile"),
                })
            })
            .collect()
    }
}

/// One 224x224 model frame cut from the map.
#[derive(Debug, Clone, PartialEq)]
pub struct Tile {
    pub rect: TileRect,
    /// Frame pixels; unknown ones (including padding) hold [`NEUTRAL_FILL`].
    pub rgb: RgbImage,
    /// Per frame pixel, row-major; padding is false.
    pub known: Vec<bool>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Framed {
    pub framing: Framing,
    pub tiles: Vec<Tile>,
}

/// Frames a map with the default options.
pub fn frame(map: &MapInput) -> Result<Framed> {
    frame_with(map, &FrameOptions::default())
}

pub fn frame_with(map: &MapInput, opts: &FrameOptions) -> Result<Framed> {
    let (w, h) = (map.width(), map.height());
    let framing = Framing::plan(w, h, opts)?;
    let tiles = framing
        .tiles
        .iter()
        .map(|&rect| {
            let mut rgb = RgbImage::from_pixel(TILE as u32, TILE as u32, Rgb(NEUTRAL_FILL));
            let mut known = vec![false; TILE * TILE];
            for ty in 0..TILE.min(h - rect.y) {
                for tx in 0..TILE.min(w - rect.x) {
                    let (mx, my) = (rect.x + tx, rect.y + ty);
                    if map.known[my * w + mx] {
                        known[ty * TILE + tx] = true;
                        rgb.put_pixel(
                            tx as u32,
                            ty as u32,
                            *map.rgb.get_pixel(mx as u32, my as u32),
                        );
                    }
                }
            }
            Tile { rect, rgb, known }
        })
        .collect();
    Ok(Framed { framing, tiles })
}

/// Stitches per-tile values (each `TILE * TILE`, row-major) into one map-sized vector: the
/// generic core of [`unframe`], also used for variance maps and label maps.
pub fn unframe_values<T: Copy, V: AsRef<[T]>>(framing: &Framing, tiles: &[V]) -> Result<Vec<T>> {
    if framing.tiles.len() != framing.xs.len() * framing.ys.len() {
        return Err(MapIoError::BadFraming {
            detail: "tile list does not match the tile offsets".into(),
        });
    }
    if tiles.len() != framing.tiles.len() {
        return Err(MapIoError::TileCount {
            count: tiles.len(),
            expected: framing.tiles.len(),
        });
    }
    for t in tiles {
        if t.as_ref().len() != TILE * TILE {
            return Err(MapIoError::LengthMismatch {
                what: "tile prediction",
                expected: TILE * TILE,
                got: t.as_ref().len(),
            });
        }
    }
    let (w, h) = (framing.map_width, framing.map_height);
    let bx = Framing::best_per_axis(&framing.xs, w)?;
    let by = Framing::best_per_axis(&framing.ys, h)?;
    let mut out = Vec::with_capacity(w * h);
    for (my, &row) in by.iter().enumerate() {
        for (mx, &col) in bx.iter().enumerate() {
            let t = tiles[row * framing.xs.len() + col].as_ref();
            let (tx, ty) = (mx - framing.xs[col], my - framing.ys[row]);
            out.push(t[ty * TILE + tx]);
        }
    }
    Ok(out)
}

/// Stitches per-tile predicted images back to the map's size.
pub fn unframe(framing: &Framing, predictions: &[RgbImage]) -> Result<RgbImage> {
    for p in predictions {
        if (p.width() as usize, p.height() as usize) != (TILE, TILE) {
            return Err(MapIoError::SizeMismatch {
                what: "tile prediction",
                width: TILE,
                height: TILE,
                got_width: p.width() as usize,
                got_height: p.height() as usize,
            });
        }
    }
    let px: Vec<Vec<[u8; 3]>> = predictions
        .iter()
        .map(|p| p.pixels().map(|q| q.0).collect())
        .collect();
    let vals = unframe_values(framing, &px)?;
    let mut img = RgbImage::new(framing.map_width as u32, framing.map_height as u32);
    for (p, v) in img.pixels_mut().zip(vals) {
        *p = Rgb(v);
    }
    Ok(img)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A map whose every pixel encodes its own coordinates.
    fn coord_map(w: usize, h: usize) -> MapInput {
        let mut rgb = RgbImage::new(w as u32, h as u32);
        for (x, y, p) in rgb.enumerate_pixels_mut() {
            *p = Rgb([
                (x % 256) as u8,
                (y % 256) as u8,
                ((x / 256) * 16 + y / 256) as u8,
            ]);
        }
        let known = (0..w * h).map(|i| (i * 7) % 11 != 0).collect();
        MapInput::new(rgb, known).unwrap()
    }

    #[test]
    fn offsets_cover_with_the_requested_overlap() {
        assert_eq!(offsets(224, 32), vec![0]);
        assert_eq!(offsets(100, 32), vec![0]);
        // 500 px: stride 192 -> ceil(468 / 192) = 3 tiles at 0, 138, 276.
        assert_eq!(offsets(500, 32), vec![0, 138, 276]);
        for len in [225, 300, 415, 416, 417, 1000, 4096] {
            for overlap in [0, 16, 32, 100] {
                let o = offsets(len, overlap);
                assert_eq!(o[0], 0);
                assert_eq!(*o.last().unwrap() + TILE, len, "len {len}");
                for pair in o.windows(2) {
                    assert!(pair[0] + TILE - pair[1] >= overlap, "{len} {overlap} {o:?}");
                }
                // Fewest tiles: one fewer could not cover with that overlap.
                let n = o.len();
                assert!((n - 1) * TILE - (n - 2) * overlap < len);
            }
        }
    }

    #[test]
    fn letterbox_100x150_places_the_map_top_left_and_round_trips() {
        let map = coord_map(100, 150);
        let f = frame(&map).unwrap();
        assert_eq!(f.framing.mode, FramingMode::Letterbox);
        assert_eq!(f.tiles.len(), 1);
        let t = &f.tiles[0];
        assert_eq!(t.rect, TileRect { x: 0, y: 0 });
        assert_eq!(t.rgb.get_pixel(99, 149), map.rgb.get_pixel(99, 149));
        assert_eq!(t.known[149 * TILE + 99], map.known[149 * 100 + 99]);
        assert!(!t.known[10 * TILE + 100], "padding is unknown");
        assert!(!t.known[150 * TILE + 5], "padding is unknown");
        assert_eq!(t.rgb.get_pixel(150, 200).0, NEUTRAL_FILL);
        // Treat the input itself as the prediction: unframing must give the map back exactly.
        let back = unframe(&f.framing, std::slice::from_ref(&t.rgb)).unwrap();
        for (i, (a, b)) in back.pixels().zip(map.rgb.pixels()).enumerate() {
            if map.known[i] {
                assert_eq!(a, b, "pixel {i}");
            }
        }
        let json = serde_json::to_value(&f.framing).unwrap();
        assert_eq!(json["mode"], "letterbox");
        assert_eq!(json["tiles"][0]["x"], 0);
    }

    #[test]
    fn tiles_500x300_round_trip_and_pick_the_tile_farthest_from_a_seam() {
        let map = coord_map(500, 300);
        let full = MapInput::new(map.rgb.clone(), vec![true; 500 * 300]).unwrap();
        let f = frame(&full).unwrap();
        assert_eq!(f.framing.mode, FramingMode::Tiles);
        assert_eq!(f.framing.xs, vec![0, 138, 276]);
        assert_eq!(f.framing.ys, vec![0, 76]);
        assert_eq!(f.tiles.len(), 6);
        assert!(f.tiles.iter().all(|t| t.known.iter().all(|&k| k)));
        let preds: Vec<RgbImage> = f.tiles.iter().map(|t| t.rgb.clone()).collect();
        assert_eq!(unframe(&f.framing, &preds).unwrap(), full.rgb);
        // Tag each tile's prediction with its index to see who wins where.
        let tagged: Vec<Vec<u8>> = (0..6).map(|i| vec![i as u8; TILE * TILE]).collect();
        let who = unframe_values(&f.framing, &tagged).unwrap();
        let at = |x: usize, y: usize| who[y * 500 + x];
        // x = 150 lies in col 0 (seam at 223: 73 away) and col 1 (seam at 138: 12 away).
        assert_eq!(at(150, 10), 0);
        // x = 200: col 0 right seam 23 away, col 1 left seam 62 away -> col 1.
        assert_eq!(at(200, 10), 1);
        // Map edges are not seams: x = 499 only in col 2; y = 299 only in row 1.
        assert_eq!(at(499, 299), 5);
        // y = 150: row 0 seam at 223 (73 away) vs row 1 seam at 76 (74 away) -> row 1.
        assert_eq!(at(0, 150), 3);
        assert_eq!(at(0, 149), 0);
        // Wrong counts and sizes are errors.
        assert!(matches!(
            unframe(&f.framing, &preds[..5]),
            Err(MapIoError::TileCount { count: 5, .. })
        ));
        assert!(unframe(&f.framing, &vec![RgbImage::new(10, 10); 6]).is_err());
    }

    #[test]
    fn mixed_axes_and_framing_errors() {
        // Narrow and tall: padded in x, tiled in y.
        let f = Framing::plan(100, 500, &FrameOptions::default()).unwrap();
        assert_eq!(f.xs, vec![0]);
        assert_eq!(f.ys.len(), 3);
        let map = coord_map(100, 500);
        let fr = frame(&map).unwrap();
        assert!(!fr.tiles[1].known[5 * TILE + 150]);
        let preds: Vec<RgbImage> = fr.tiles.iter().map(|t| t.rgb.clone()).collect();
        let back = unframe(&fr.framing, &preds).unwrap();
        for (i, (a, b)) in back.pixels().zip(map.rgb.pixels()).enumerate() {
            if map.known[i] {
                assert_eq!(a, b);
            }
        }
        assert!(matches!(
            Framing::plan(0, 5, &FrameOptions::default()),
            Err(MapIoError::ZeroSize { .. })
        ));
        assert!(matches!(
            Framing::plan(500, 5, &FrameOptions { overlap: 224 }),
            Err(MapIoError::Overlap { .. })
        ));
    }
}
