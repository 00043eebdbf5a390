//! Which patches the model sees: the caller's mask request, rounded to whole patches.
//!
//! The MAE sees whole 16x16 patches or nothing, but real observations have ragged holes (LiDAR
//! shadows, unknown cells). The rounding rule is explicit and reported back: a patch is visible
//! iff at least `threshold` of its pixels are known (default 1.0: fully known). Rounding never
//! discards data: known pixels of a masked patch are still pasted back over the prediction, and
//! unknown pixels of a visible patch get the neutral fill (see `composite`).

use std::collections::BTreeSet;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use super::decode::{decode_image, DecodeLimits};
use super::encode::base64_decode;
use super::error::{MapIoError, Result};
use crate::grid::{PatchGrid, GRID, NUM_PATCHES};

/// Default known-pixel fraction a patch needs to be visible: strict, so the model never sees a
/// patch that is partly made up.
pub const DEFAULT_THRESHOLD: f32 = 1.0;

/// A caller's mask request. JSON: `{"mode": "visible", "patches": [..]}`, `{"mode": "masked",
/// "patches": [..]}`, `{"mode": "grid", "grid": "1110.../..."}`, `{"mode": "fov_rings", "rings": 2}`,
/// `{"mode": "pixel_mask", "png": "<base64>"}`, `{"mode": "unknown_cells"}`. Query strings: see
/// [`MaskSpec::from_str`]. Patch-level variants address the 14x14 grid of one 224x224 frame.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(tag = "mode", rename_all = "snake_case")]
pub enum MaskSpec {
    /// These patches are visible (where their pixels are known); all others are hidden.
    Visible {
        #[schema(schema_with = patches_schema)]
        patches: Vec<usize>,
    },
    /// These patches are hidden; all others are visible where known.
    Masked {
        #[schema(schema_with = patches_schema)]
        patches: Vec<usize>,
    },
    /// 14 rows of 14 characters, '1'/'#' visible, '0'/'.' hidden, rows split by newline or '/'.
    Grid {
        #[schema(
            pattern = r"^([ \t\r]*[\n/])*[ \t\r]*[01#.]{14}[ \t\r]*(([\n/][ \t\r]*)+[01#.]{14}[ \t\r]*){13}([\n/][ \t\r]*)*$"
        )]
        grid: String,
    },
    /// The paper's field-of-view expansion: the outer 1..=3 rings of patches hidden.
    #[serde(alias = "fov_ring", alias = "fov")]
    FovRings {
        #[schema(minimum = 1, maximum = 3)]
        rings: usize,
    },
    /// A PNG of the map's size, white (and opaque) = known, base64.
    PixelMask {
        #[schema(format = "map-image")]
        png: String,
    },
    /// Predict exactly what the input does not know (unknown occupancy cells, transparent pixels).
    #[serde(alias = "unknown")]
    #[default]
    UnknownCells,
}

/// Distinct patch indices of the 14x14 grid.
fn patches_schema() -> utoipa::openapi::schema::Array {
    use utoipa::openapi::schema::{ArrayBuilder, ObjectBuilder, SchemaType, Type};
    ArrayBuilder::new()
        .items(
            ObjectBuilder::new()
                .schema_type(SchemaType::new(Type::Integer))
                .minimum(Some(0.0))
                .maximum(Some((GRID * GRID - 1) as f64)),
        )
        .unique_items(true)
        .build()
}

impl FromStr for MaskSpec {
    type Err = MapIoError;

    /// `visible:1,2,3` | `masked:0,13` | `grid:<rows>` | `fov_rings:2` (or `fov:2`) |
    /// `pixel_mask:<base64>` | `unknown_cells` (or `unknown`). Validates as it parses. A patch
    /// listed twice in a query list counts once (a query string has no way to say "distinct").
    fn from_str(text: &str) -> Result<MaskSpec> {
        let err = |detail: &str| MapIoError::MaskParse {
            text: text.chars().take(64).collect(),
            detail: detail.to_string(),
        };
        let (kind, arg) = match text.split_once(':') {
            Some((k, a)) => (k.trim(), Some(a)),
            None => (text.trim(), None),
        };
        let list = |a: Option<&str>| -> Result<Vec<usize>> {
            let a = a.ok_or_else(|| err("give a comma-separated patch list after ':'"))?;
            a.split(',')
                .map(str::trim)
                .filter(|s| !s.is_empty())
                .map(|s| {
                    s.parse::<usize>()
                        .map_err(|_| err(&format!("{s:?} is not a patch index")))
                })
                .collect::<Result<BTreeSet<usize>>>()
                .map(|set| set.into_iter().collect())
        };
        let spec = match kind {
            "visible" => MaskSpec::Visible {
                patches: list(arg)?,
            },
            "masked" => MaskSpec::Masked {
                patches: list(arg)?,
            },
            "grid" => MaskSpec::Grid {
                grid: arg.ok_or_else(|| err("give the 14 rows after 'grid:'"))?.into(),
            },
            "fov_rings" | "fov_ring" | "fov" => {
                let a = arg.ok_or_else(|| err("give the ring count after ':', e.g. fov_rings:2"))?;
                MaskSpec::FovRings {
                    rings: a
                        .trim()
                        .parse()
                        .map_err(|_| err(&format!("{a:?} is not a ring count")))?,
                }
            }
            "pixel_mask" => MaskSpec::PixelMask {
                png: arg
                    .ok_or_else(|| err("give the base64 PNG after 'pixel_mask:'"))?
                    .into(),
            },
            "unknown_cells" | "unknown" if arg.is_none() => MaskSpec::UnknownCells,
            _ => {
                return Err(err(
                    "use visible:<list>, masked:<list>, grid:<rows>, fov_rings:<1-3>, pixel_mask:<base64> or unknown_cells",
                ))
            }
        };
        spec.validate()?;
        Ok(spec)
    }
}

impl MaskSpec {
    /// Short name for messages and responses.
    pub fn name(&self) -> &'static str {
        match self {
            MaskSpec::Visible { .. } => "visible",
            MaskSpec::Masked { .. } => "masked",
            MaskSpec::Grid { .. } => "grid",
            MaskSpec::FovRings { .. } => "fov_rings",
            MaskSpec::PixelMask { .. } => "pixel_mask",
            MaskSpec::UnknownCells => "unknown_cells",
        }
    }

    /// Checks everything that can be checked without the map (the pixel mask's PNG is decoded,
    /// and its size checked, by [`MaskSpec::pixel_known`]).
    pub fn validate(&self) -> Result<()> {
        self.requested_patches().map(|_| ())
    }

    /// The patches the caller allows to be visible, or `None` for pixel-level specs.
    pub fn requested_patches(&self) -> Result<Option<BTreeSet<usize>>> {
        let g = PatchGrid::default();
        Ok(Some(match self {
            MaskSpec::Visible { patches } => patch_set(patches)?,
            MaskSpec::Masked { patches } => {
                let m = patch_set(patches)?;
                (0..NUM_PATCHES).filter(|i| !m.contains(i)).collect()
            }
            MaskSpec::Grid { grid } => parse_grid(grid)?,
            MaskSpec::FovRings { rings } => {
                if !(1..=3).contains(rings) {
                    return Err(MapIoError::FovRings { rings: *rings });
                }
                g.fov_visible(*rings)
            }
            MaskSpec::PixelMask { .. } | MaskSpec::UnknownCells => return Ok(None),
        }))
    }

    /// The pixel mask of a `PixelMask` spec at the map's size, or `None` for other specs.
    /// Known iff gray >= 128 and alpha >= 128 (the same bright = yes rule as binary maps).
    pub fn pixel_known(
        &self,
        width: usize,
        height: usize,
        limits: &DecodeLimits,
    ) -> Result<Option<Vec<bool>>> {
        let MaskSpec::PixelMask { png } = self else {
            return Ok(None);
        };
        let img = decode_image(&base64_decode(png)?, limits)?;
        let (w, h) = (img.width() as usize, img.height() as usize);
        if (w, h) != (width, height) {
            return Err(MapIoError::SizeMismatch {
                what: "pixel mask",
                width,
                height,
                got_width: w,
                got_height: h,
            });
        }
        Ok(Some(
            img.to_luma_alpha8()
                .pixels()
                .map(|p| p[0] >= 128 && p[1] >= 128)
                .collect(),
        ))
    }
}

fn patch_set(patches: &[usize]) -> Result<BTreeSet<usize>> {
    let mut set = BTreeSet::new();
    for &index in patches {
        if index >= NUM_PATCHES {
            return Err(MapIoError::PatchIndex {
                index,
                max: NUM_PATCHES - 1,
            });
        }
        if !set.insert(index) {
            return Err(MapIoError::DuplicatePatch { index });
        }
    }
    Ok(set)
}

/// Parses the 14x14 grid string into the set of visible patches.
pub fn parse_grid(text: &str) -> Result<BTreeSet<usize>> {
    let rows: Vec<&str> = text
        .split(['\n', '/'])
        .map(|r| r.trim_matches(|c: char| c == '\r' || c == ' ' || c == '\t'))
        .filter(|r| !r.is_empty())
        .collect();
    if rows.len() != GRID {
        return Err(MapIoError::MaskGridRows { found: rows.len() });
    }
    let mut set = BTreeSet::new();
    for (row, r) in rows.iter().enumerate() {
        let len = r.chars().count();
        if len != GRID {
            return Err(MapIoError::MaskGridRowLength { row, len });
        }
        for (col, ch) in r.chars().enumerate() {
            match ch {
                '1' | '#' => {
                    set.insert(row * GRID + col);
                }
                '0' | '.' => {}
                _ => return Err(MapIoError::MaskGridChar { row, col, ch }),
            }
        }
    }
    Ok(set)
}

/// The 14x14 grid string of a visible set: rows of '1' (visible) / '0' (masked) joined by '/',
/// the form [`parse_grid`] reads back and a query string can carry.
pub fn grid_string(visible: &BTreeSet<usize>) -> String {
    (0..GRID)
        .map(|r| {
            (0..GRID)
                .map(|c| {
                    if visible.contains(&(r * GRID + c)) {
                        '1'
                    } else {
                        '0'
                    }
                })
                .collect::<String>()
        })
        .collect::<Vec<_>>()
        .join("/")
}

/// Checks the visibility threshold: a known-pixel fraction in (0, 1].
pub fn validate_threshold(threshold: f32) -> Result<f32> {
    if threshold.is_finite() && threshold > 0.0 && threshold <= 1.0 {
        Ok(threshold)
    } else {
        Err(MapIoError::Threshold { value: threshold })
    }
}

/// The mask actually applied to one 224x224 frame, as the response states it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct EffectiveMask {
    /// Visible patch indices, ascending.
    pub visible: Vec<usize>,
    /// Per frame pixel: known after the request narrowed it (what is pasted back). Not
    /// serialised: it is the size of the image.
    #[serde(skip)]
    #[schema(ignore)]
    pub known: Vec<bool>,
    /// Fraction of patches hidden from the model.
    pub mask_ratio: f32,
    /// `visible` as a 14x14 grid string (see [`grid_string`]).
    pub grid_string: String,
}

impl EffectiveMask {
    pub fn visible_set(&self) -> BTreeSet<usize> {
        self.visible.iter().copied().collect()
    }

    /// Hidden patch indices, ascending.
    pub fn masked(&self) -> Vec<usize> {
        PatchGrid::default().complement(&self.visible_set())
    }
}

/// Rounds one frame's known pixels to patches. `frame_known` is the 224x224 known mask of the
/// frame; `requested` (from a patch-level spec) additionally hides every pixel outside the
/// requested patches, so they are predicted, not pasted back: a FoV-expansion study must not get
/// its ground truth back. A patch is visible iff known pixels >= `threshold` * 256.
pub fn effective_mask(
    frame_known: &[bool],
    requested: Option<&BTreeSet<usize>>,
    threshold: f32,
) -> Result<EffectiveMask> {
    let threshold = validate_threshold(threshold)?;
    let g = PatchGrid::default();
    let side = g.cols * g.patch;
    if frame_known.len() != side * side {
        return Err(MapIoError::LengthMismatch {
            what: "frame known mask",
            expected: side * side,
            got: frame_known.len(),
        });
    }
    let mut known = frame_known.to_vec();
    let mut counts = vec![0usize; g.len()];
    // One set lookup per patch, not per pixel: this runs on every request.
    let hidden: Vec<bool> = (0..g.len())
        .map(|p| requested.is_some_and(|r| !r.contains(&p)))
        .collect();
    for y in 0..side {
        for x in 0..side {
            let p = g.patch_of_pixel(x, y);
            let i = y * side + x;
            if hidden[p] {
                known[i] = false;
            }
            if known[i] {
                counts[p] += 1;
            }
        }
    }
    let need = threshold as f64 * (g.patch * g.patch) as f64;
    let visible: BTreeSet<usize> = (0..g.len()).filter(|&p| counts[p] as f64 >= need).collect();
    Ok(EffectiveMask {
        mask_ratio: (g.len() - visible.len()) as f32 / g.len() as f32,
        grid_string: grid_string(&visible),
        visible: visible.into_iter().collect(),
        known,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::MAP_SIZE;

    fn known_except(hidden: impl Fn(usize, usize) -> bool) -> Vec<bool> {
        (0..MAP_SIZE * MAP_SIZE)
            .map(|i| !hidden(i % MAP_SIZE, i / MAP_SIZE))
            .collect()
    }

    #[test]
    fn patch_lists_are_validated_naming_the_index() {
        assert!(matches!(
            MaskSpec::Visible {
                patches: vec![3, 196]
            }
            .validate(),
            Err(MapIoError::PatchIndex {
                index: 196,
                max: 195
            })
        ));
        assert!(matches!(
            MaskSpec::Masked {
                patches: vec![5, 7, 5]
            }
            .validate(),
            Err(MapIoError::DuplicatePatch { index: 5 })
        ));
        let m = MaskSpec::Masked {
            patches: vec![0, 195],
        }
        .requested_patches()
        .unwrap()
        .unwrap();
        assert_eq!(m.len(), 194);
        assert!(!m.contains(&0) && m.contains(&1));
    }

    #[test]
    fn grid_strings_parse_and_round_trip() {
        let mut rows = vec!["0".repeat(14); 14];
        rows[2] = "..#...........".into();
        rows[13] = "00000000000001".into();
        let text = rows.join("\n");
        let set = parse_grid(&text).unwrap();
        assert_eq!(
            set.iter().copied().collect::<Vec<_>>(),
            vec![2 * 14 + 2, 195]
        );
        assert_eq!(parse_grid(&grid_string(&set)).unwrap(), set);
        assert_eq!(
            parse_grid(&format!("{}\r\n", rows.join("\r\n"))).unwrap(),
            set
        );
        assert!(matches!(
            parse_grid(&rows[..13].join("/")),
            Err(MapIoError::MaskGridRows { found: 13 })
        ));
        let mut bad = rows.clone();
        bad[4] = "0".repeat(13);
        assert!(matches!(
            parse_grid(&bad.join("/")),
            Err(MapIoError::MaskGridRowLength { row: 4, len: 13 })
        ));
        bad[4] = "000000x0000000".into();
        assert!(matches!(
            parse_grid(&bad.join("/")),
            Err(MapIoError::MaskGridChar {
                row: 4,
                col: 6,
                ch: 'x'
            })
        ));
    }

    #[test]
    fn query_and_json_forms_parse() {
        assert_eq!(
            "visible: 1, 2,3".parse::<MaskSpec>().unwrap(),
            MaskSpec::Visible {
                patches: vec![1, 2, 3]
            }
        );
        assert_eq!(
            "visible:9,4,9".parse::<MaskSpec>().unwrap(),
            MaskSpec::Visible {
                patches: vec![4, 9]
            }
        );
        assert_eq!(
            "fov:2".parse::<MaskSpec>().unwrap(),
            MaskSpec::FovRings { rings: 2 }
        );
        assert_eq!(
            "unknown".parse::<MaskSpec>().unwrap(),
            MaskSpec::UnknownCells
        );
        assert!(matches!(
            "fov_rings:4".parse::<MaskSpec>(),
            Err(MapIoError::FovRings { rings: 4 })
        ));
        assert!(matches!(
            "fov_rings:0".parse::<MaskSpec>(),
            Err(MapIoError::FovRings { rings: 0 })
        ));
        assert!(matches!(
            "masked:1,x".parse::<MaskSpec>(),
            Err(MapIoError::MaskParse { .. })
        ));
        assert!(matches!(
            "masked:1,200".parse::<MaskSpec>(),
            Err(MapIoError::PatchIndex { index: 200, .. })
        ));
        assert!(matches!(
            "everything".parse::<MaskSpec>(),
            Err(MapIoError::MaskParse { .. })
        ));
        assert!(matches!(
            "grid:0101".parse::<MaskSpec>(),
            Err(MapIoError::MaskGridRows { found: 1 })
        ));
        let j: MaskSpec = serde_json::from_str(r#"{"mode":"fov_ring","rings":3}"#).unwrap();
        assert_eq!(j, MaskSpec::FovRings { rings: 3 });
        let j: MaskSpec = serde_json::from_str(r#"{"mode":"unknown_cells"}"#).unwrap();
        assert_eq!(j, MaskSpec::UnknownCells);
        let v = MaskSpec::Visible {
            patches: vec![4, 9],
        };
        let s = serde_json::to_string(&v).unwrap();
        assert_eq!(s, r#"{"mode":"visible","patches":[4,9]}"#);
        assert_eq!(serde_json::from_str::<MaskSpec>(&s).unwrap(), v);
    }

    #[test]
    fn rounding_rule_at_the_threshold() {
        // Patch 0 misses exactly 128 of 256 pixels (left half of rows 0..16, x < 8).
        let known = known_except(|x, y| x < 8 && y < 16);
        let strict = effective_mask(&known, None, 1.0).unwrap();
        assert!(!strict.visible.contains(&0));
        assert_eq!(strict.visible.len(), 195);
        assert!((strict.mask_ratio - 1.0 / 196.0).abs() < 1e-7);
        assert!(strict.grid_string.starts_with("01111111111111/"));
        let half = effective_mask(&known, None, 0.5).unwrap();
        assert!(half.visible.contains(&0), "128/256 >= 0.5 must be visible");
        let above = effective_mask(&known, None, 0.501).unwrap();
        assert!(!above.visible.contains(&0));
        // Known pixels stay known even in a masked patch (they are pasted back).
        assert!(strict.known[8]);
        assert!(!strict.known[0]);
        for t in [0.0, -0.1, 1.01, f32::NAN, f32::INFINITY] {
            assert!(matches!(
                effective_mask(&known, None, t),
                Err(MapIoError::Threshold { .. })
            ));
        }
        assert!(matches!(
            effective_mask(&known[..10], None, 1.0),
            Err(MapIoError::LengthMismatch { .. })
        ));
    }

    #[test]
    fn requested_patches_hide_their_pixels() {
        let known = vec![true; MAP_SIZE * MAP_SIZE];
        let req = MaskSpec::FovRings { rings: 1 }
            .requested_patches()
            .unwrap()
            .unwrap();
        let m = effective_mask(&known, Some(&req), 1.0).unwrap();
        assert_eq!(m.visible.len(), 144);
        assert_eq!(m.masked().len(), 52);
        assert!((m.mask_ratio - 52.0 / 196.0).abs() < 1e-6);
        // Pixel (0,0) is in ring 1: hidden, predicted. Pixel (20,20) is in patch (1,1): known.
        assert!(!m.known[0]);
        assert!(m.known[20 * MAP_SIZE + 20]);
        assert_eq!(m.known.iter().filter(|&&k| k).count(), 144 * 256);
        let json = serde_json::to_value(&m).unwrap();
        assert!(json.get("known").is_none());
        assert_eq!(json["visible"].as_array().unwrap().len(), 144);
    }

    #[test]
    fn pixel_mask_png_is_decoded_and_size_checked() {
        use crate::mapio::encode::{base64_encode, encode_png_gray};
        let g = image::GrayImage::from_raw(3, 1, vec![255, 127, 128]).unwrap();
        let spec = MaskSpec::PixelMask {
            png: base64_encode(&encode_png_gray(&g).unwrap()),
        };
        assert_eq!(
            spec.pixel_known(3, 1, &DecodeLimits::default()).unwrap(),
            Some(vec![true, false, true])
        );
        assert!(matches!(
            spec.pixel_known(4, 1, &DecodeLimits::default()),
            Err(MapIoError::SizeMismatch { .. })
        ));
        assert_eq!(
            MaskSpec::UnknownCells
                .pixel_known(3, 1, &DecodeLimits::default())
                .unwrap(),
            None
        );
    }
}
