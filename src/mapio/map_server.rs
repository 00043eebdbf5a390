//! ROS map_server's YAML + image pair, read into an [`OccupancyGrid`] exactly as map_server would
//! publish it, and written back the way map_saver does.
//!
//! Going through the grid (instead of straight to classes) means a map_server upload and an
//! OccupancyGrid upload of the same map give the same classes, the same known mask and the same
//! georeferencing, because from there on they share one code path.

use image::DynamicImage;
use serde::{Deserialize, Deserializer, Serialize};

use super::decode::{decode_image, DecodeLimits};
use super::error::{MapIoError, Result};
use super::occupancy::{
    Header, MapMetaData, OccupancyGrid, Point, Pose, Quaternion, Thresholds, UNKNOWN,
};

/// How map_server turns a pixel probability into a cell value.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MapMode {
    /// > occupied_thresh -> 100, < free_thresh -> 0, else -1.
    #[default]
    Trinary,
    /// As trinary at the ends, linear 0..99 in between, and -1 for non-opaque pixels.
    Scale,
    /// The gray value itself. Only 0..=100 and 255 (map_server's int8 wrap to -1) make sense as
    /// occupancy; other values are refused rather than wrapped into nonsense negatives.
    Raw,
}

/// The map_server YAML. Required as in ROS 1: `image`, `resolution`, `origin`; the rest default to
/// what map_saver writes (negate 0, 0.65 / 0.196, trinary).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapServerYaml {
    pub image: String,
    #[serde(default)]
    pub mode: MapMode,
    pub resolution: f64,
    /// `[x, y, yaw]` of the lower-left pixel.
    pub origin: Vec<f64>,
    #[serde(default, deserialize_with = "bool_or_int")]
    pub negate: bool,
    #[serde(default = "default_occ")]
    pub occupied_thresh: f64,
    #[serde(default = "default_free")]
    pub free_thresh: f64,
}

fn default_occ() -> f64 {
    0.65
}
fn default_free() -> f64 {
    0.196
}

/// `negate: 0`, `negate: 1`, `negate: true`: all three appear in real map files.
fn bool_or_int<'de, D: Deserializer<'de>>(d: D) -> std::result::Result<bool, D::Error> {
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum B {
        Bool(bool),
        Int(i64),
    }
    match B::deserialize(d)? {
        B::Bool(b) => Ok(b),
        B::Int(0) => Ok(false),
        B::Int(1) => Ok(true),
        B::Int(n) => Err(serde::de::Error::custom(format!(
            "negate must be 0 or 1, got {n}"
        ))),
    }
}

/// The largest free threshold that still leaves map_saver's unknown gray (205, p = 50/255 =
/// 0.19608) unknown.
pub const FREE_THRESH_CAP: f64 = 0.196;
/// map_saver's unknown gray value.
pub const UNKNOWN_GRAY: u8 = 205;
/// map_saver's free gray value.
pub const FREE_GRAY: u8 = 254;
/// map_saver's occupied gray value.
pub const OCCUPIED_GRAY: u8 = 0;

impl MapServerYaml {
    pub fn parse(text: &str) -> Result<MapServerYaml> {
        let y: MapServerYaml = serde_yaml::from_str(text).map_err(|e| MapIoError::Yaml {
            detail: format!(
                "{e}; expected image, resolution, origin [x, y, yaw] and optionally negate, occupied_thresh, free_thresh, mode"
            ),
        })?;
        y.validate()?;
        Ok(y)
    }

    pub fn validate(&self) -> Result<()> {
        if !(self.resolution.is_finite() && self.resolution > 0.0) {
            return Err(MapIoError::NotPositive {
                field: "resolution",
                value: self.resolution,
            });
        }
        if self.origin.len() != 3 {
            return Err(MapIoError::YamlField {
                field: "origin",
                detail: format!("has {} numbers; write it as [x, y, yaw]", self.origin.len()),
            });
        }
        if let Some(v) = self.origin.iter().find(|v| !v.is_finite()) {
            return Err(MapIoError::NotFinite {
                field: "origin",
                value: *v,
            });
        }
        Thresholds {
            occupied: self.occupied_thresh,
            free: self.free_thresh,
            ..Default::default()
        }
        .validate()
    }

    /// The pose of the lower-left pixel as a ROS pose (yaw about z).
    pub fn origin_pose(&self) -> Pose {
        let (x, y, yaw) = match self.origin.as_slice() {
            [x, y, yaw] => (*x, *y, *yaw),
            _ => (0.0, 0.0, 0.0),
        };
        Pose {
            position: Point { x, y, z: 0.0 },
            orientation: Quaternion::from_yaw(yaw),
        }
    }
}

/// A map_server map as the grid map_server would publish, plus what the response should say.
#[derive(Debug, Clone, PartialEq)]
pub struct MapServerMap {
    pub grid: OccupancyGrid,
    pub yaml: MapServerYaml,
    /// The free threshold actually used; lower than the YAML's when the 205 pitfall applied.
    pub free_thresh_used: f64,
    /// Whether the free threshold was capped at [`FREE_THRESH_CAP`] because the image holds the
    /// unknown gray 205 and the YAML's threshold (Nav2's default 0.25) would have read it as free,
    /// turning the whole unexplored area into free space.
    pub free_thresh_capped: bool,
}

/// Parses YAML text and image bytes (PGM or PNG; the YAML's `image` name is not opened).
pub fn load_map_server(
    yaml_text: &str,
    image_bytes: &[u8],
    limits: &DecodeLimits,
) -> Result<MapServerMap> {
    let yaml = MapServerYaml::parse(yaml_text)?;
    let img = decode_image(image_bytes, limits)?;
    image_to_grid(&yaml, &img)
}

/// map_server's pixel rule on an already decoded image. Gray is the mean of R, G, B (alpha is
/// not averaged in: ROS 1 trinary mode averages it in, which turns an opaque unknown 205 into
/// 217.5 = free; Nav2 does not); alpha below 255 is unknown in scale mode, as in Nav2.
pub fn image_to_grid(yaml: &MapServerYaml, img: &DynamicImage) -> Result<MapServerMap> {
    yaml.validate()?;
    let (w, h) = (img.width() as usize, img.height() as usize);
    if w == 0 || h == 0 {
        return Err(MapIoError::ZeroSize {
            width: w as u64,
            height: h as u64,
        });
    }
    let rgba = img.to_rgba8();
    // Effective gray after negation, kept as the exact sum of three channels (0..=765) so the
    // 205 test below is exact.
    let sum3: Vec<u16> = rgba
        .pixels()
        .map(|p| {
            let s = p[0] as u16 + p[1] as u16 + p[2] as u16;
            if yaml.negate {
                765 - s
            } else {
                s
            }
        })
        .collect();
    let has_unknown_gray = sum3.iter().any(|&s| s == 3 * UNKNOWN_GRAY as u16);
    let capped =
        yaml.mode != MapMode::Raw && has_unknown_gray && yaml.free_thresh > FREE_THRESH_CAP;
    let free = if capped {
        FREE_THRESH_CAP
    } else {
        yaml.free_thresh
    };
    let occ = yaml.occupied_thresh;
    let mut data = vec![UNKNOWN; w * h];
    for (i, (&s, px)) in sum3.iter().zip(rgba.pixels()).enumerate() {
        let (x, y) = (i % w, i / w);
        let gi = (h - 1 - y) * w + x;
        let gray = s as f64 / 3.0;
        let p = (255.0 - gray) / 255.0;
        data[gi] = match yaml.mode {
            MapMode::Raw => {
                // map_server's raw mode stores the (negated, if asked) gray value itself.
                let v = gray.round() as u8;
                match v {
                    0..=100 => v as i8,
                    255 => UNKNOWN,
                    value => return Err(MapIoError::RawValue { index: i, value }),
                }
            }
            _ if p > occ => 100,
            _ if p < free => 0,
            MapMode::Trinary => UNKNOWN,
            MapMode::Scale => {
                if px[3] < 255 {
                    UNKNOWN
                } else {
                    // map_server assigns the double to int8, truncating.
                    (99.0 * (p - free) / (occ - free)) as i8
                }
            }
        };
    }
    let grid = OccupancyGrid {
        header: Header {
            frame_id: "map".into(),
            ..Default::default()
        },
        info: MapMetaData {
            map_load_time: None,
            resolution: yaml.resolution,
            width: w as u32,
            height: h as u32,
            origin: yaml.origin_pose(),
        },
        data,
    };
    Ok(MapServerMap {
        grid,
        yaml: yaml.clone(),
        free_thresh_used: free,
        free_thresh_capped: capped,
    })
}

/// A map_saver-style pair: the YAML text and the PGM bytes it names.
#[derive(Debug, Clone, PartialEq)]
pub struct MapServerFiles {
    pub yaml: String,
    pub pgm: Vec<u8>,
}

/// Writes a grid as map_saver does: P5, rows top-down (image row 0 = grid row height-1),
/// 254 free / 0 occupied / 205 unknown, with the YAML's thresholds (0.65 / 0.196) chosen so that
/// reading the pair back with map_server gives the same classes and known cells as reading
/// `grid` with the default [`Thresholds`]: a value is written free iff p < 0.196, occupied iff
/// p > 0.65. Roll and pitch of the origin are dropped (map_server has only yaw).
pub fn write_map_server(grid: &OccupancyGrid, image_name: &str) -> Result<MapServerFiles> {
    let (w, h) = (grid.width(), grid.height());
    if grid.data.len() != w * h {
        return Err(MapIoError::GridLength {
            len: grid.data.len(),
            width: grid.info.width,
            height: grid.info.height,
            expected: w as u64 * h as u64,
        });
    }
    if image_name.is_empty() || image_name.contains(['\n', '\r', '/', '\\']) {
        return Err(MapIoError::YamlField {
            field: "image",
            detail: format!("{image_name:?} must be a plain file name"),
        });
    }
    let t = Thresholds::default();
    let mut pgm = format!("P5\n# CREATOR: mapmae\n{w} {h}\n255\n").into_bytes();
    pgm.reserve(w * h);
    for y in 0..h {
        for x in 0..w {
            let v = grid.data[grid.cell_index(x, y)];
            pgm.push(match t.classify_percent(v) {
                Some(crate::grid::Class::Free) => FREE_GRAY,
                Some(_) => OCCUPIED_GRAY,
                None => UNKNOWN_GRAY,
            });
        }
    }
    let o = &grid.info.origin;
    let yaml = MapServerYaml {
        image: image_name.to_string(),
        mode: MapMode::Trinary,
        resolution: grid.info.resolution,
        origin: vec![o.position.x, o.position.y, o.orientation.yaw()],
        negate: false,
        occupied_thresh: t.occupied,
        free_thresh: t.free,
    };
    let text = serde_yaml::to_string(&yaml).map_err(|e| MapIoError::Encode {
        format: "YAML",
        detail: e.to_string(),
    })?;
    Ok(MapServerFiles { yaml: text, pgm })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Class;
    use crate::mapio::decode::decode_pgm;
    use crate::mapio::occupancy::{grid_to_classes, Thresholds};

    const YUJIN_PGM: &[u8] = include_bytes!("../../tests/fixtures/maps/yujin_inno_room.pgm");
    const YUJIN_YAML: &str = include_str!("../../tests/fixtures/maps/yujin_inno_room.yaml");

    /// Raw pixel bytes of a P5 file with a `255\n` maxval line, found without the crate's reader.
    fn raw_pixels(pgm: &[u8]) -> &[u8] {
        let pos = pgm
            .windows(4)
            .position(|w| w == b"255\n")
            .expect("maxval line");
        &pgm[pos + 4..]
    }

    #[test]
    fn yujin_inno_room_classes_match_an_independent_count() {
        let m = load_map_server(YUJIN_YAML, YUJIN_PGM, &DecodeLimits::default()).unwrap();
        assert_eq!((m.grid.info.width, m.grid.info.height), (184, 193));
        assert_eq!(m.grid.info.resolution, 0.05);
        assert!(!m.free_thresh_capped);
        let gc =
            grid_to_classes(&m.grid, &Thresholds::default(), &DecodeLimits::default()).unwrap();
        // Independent rule in integers: p = (255 - v)/255 < 0.196 <=> v >= 206;
        // p > 0.65 <=> v <= 89.
        let px = raw_pixels(YUJIN_PGM);
        assert_eq!(px.len(), 184 * 193);
        let free = px.iter().filter(|&&v| v >= 206).count();
        let occ = px.iter().filter(|&&v| v <= 89).count();
        let unknown = px.len() - free - occ;
        let known = gc.known.iter().filter(|&&k| k).count();
        assert_eq!(known, free + occ);
        let counts = gc.classes.counts();
        assert_eq!(counts[Class::Free as usize], free);
        assert_eq!(counts[Class::Occupied as usize], occ);
        assert_eq!(counts[Class::Outside as usize], unknown);
        // The map's own values: 205 unknown dominates, 254/255 free, 0 occupied.
        assert!(unknown >= px.iter().filter(|&&v| v == 205).count());
        assert!(free >= px.iter().filter(|&&v| v == 254).count());
        // Image space keeps the PGM's top-down order: pixel (x, y) is byte y*w + x.
        for (i, &v) in px.iter().enumerate() {
            let c = gc.classes.data[i];
            if v >= 206 {
                assert_eq!(c, Class::Free, "pixel {i}");
            } else if v <= 89 {
                assert_eq!(c, Class::Occupied, "pixel {i}");
            }
        }
    }

    #[test]
    fn write_then_read_gives_the_same_classes_and_georeferencing() {
        let m = load_map_server(YUJIN_YAML, YUJIN_PGM, &DecodeLimits::default()).unwrap();
        let mut g = m.grid.clone();
        g.info.origin = MapServerYaml {
            origin: vec![-3.5, 1.25, 0.7],
            ..m.yaml.clone()
        }
        .origin_pose();
        let files = write_map_server(&g, "out.pgm").unwrap();
        // Written bytes are map_saver's three values only, top-down.
        let written = decode_pgm(&files.pgm, &DecodeLimits::default()).unwrap();
        assert!(written.as_raw().iter().all(|v| [0, 205, 254].contains(v)));
        let back = load_map_server(&files.yaml, &files.pgm, &DecodeLimits::default()).unwrap();
        assert_eq!(back.grid.info.width, g.info.width);
        assert_eq!(back.grid.info.resolution, g.info.resolution);
        let (a, b) = (&back.grid.info.origin, &g.info.origin);
        assert_eq!(a.position, b.position);
        assert!((a.orientation.yaw() - 0.7).abs() < 1e-12);
        let t = Thresholds::default();
        let lim = DecodeLimits::default();
        let ca = grid_to_classes(&back.grid, &t, &lim).unwrap();
        let cb = grid_to_classes(&g, &t, &lim).unwrap();
        assert_eq!(ca.known, cb.known);
        assert_eq!(ca.classes, cb.classes);
        assert!(files.yaml.contains("image: out.pgm"));
        assert!(write_map_server(&g, "../x.pgm").is_err());
    }

    #[test]
    fn pitfall_205_with_free_thresh_025_stays_unknown() {
        let yaml = "image: m.pgm\nmode: trinary\nresolution: 0.05\norigin: [-15.1, -25, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.25\n";
        // Row 0 (top) = 254 205; row 1 (bottom) = 0 210.
        let pgm = b"P5 2 2 255\n\xfe\xcd\x00\xd2";
        let m = load_map_server(yaml, pgm, &DecodeLimits::default()).unwrap();
        assert!(m.free_thresh_capped);
        assert_eq!(m.free_thresh_used, FREE_THRESH_CAP);
        // Grid rows bottom-up: [0 -> 100, 210 -> p = 0.176 -> free], [254 -> 0, 205 -> -1].
        assert_eq!(m.grid.data, vec![100, 0, 0, -1]);
        assert_eq!(m.grid.info.origin.position.x, -15.1);
        assert_eq!(m.grid.info.origin.position.y, -25.0);
        // Without any 205 the YAML's threshold is honoured: 200 (p = 0.216) is free under 0.25.
        let pgm2 = b"P5 2 1 255\n\xfe\xc8";
        let m2 = load_map_server(yaml, pgm2, &DecodeLimits::default()).unwrap();
        assert!(!m2.free_thresh_capped);
        assert_eq!(m2.grid.data, vec![0, 0]);
    }

    #[test]
    fn negate_scale_raw_and_rgba() {
        let base = "image: m.png\nresolution: 0.1\norigin: [0, 0, 0]\n";
        // negate: white is occupied.
        let y = MapServerYaml::parse(&format!("{base}negate: 1\n")).unwrap();
        let img = DynamicImage::ImageLuma8(image::GrayImage::from_raw(2, 1, vec![255, 0]).unwrap());
        assert_eq!(image_to_grid(&y, &img).unwrap().grid.data, vec![100, 0]);
        // scale: p = 0.5 -> 99 * (0.5 - 0.196) / (0.65 - 0.196) = 66.29 -> 66; transparent -> -1.
        let y = MapServerYaml::parse(&format!("{base}mode: scale\n")).unwrap();
        let g = (255.0f64 * 0.5).round() as u8; // 128 -> p = 0.498
        let rgba =
            image::RgbaImage::from_raw(3, 1, vec![g, g, g, 255, g, g, g, 0, 255, 255, 255, 255])
                .unwrap();
        let out = image_to_grid(&y, &DynamicImage::ImageRgba8(rgba)).unwrap();
        let p = (255.0 - g as f64) / 255.0;
        let expect = (99.0 * (p - 0.196) / (0.65 - 0.196)) as i8;
        assert_eq!(out.grid.data, vec![expect, -1, 0]);
        // RGB averaged, alpha ignored in trinary: (205,205,205,255) stays unknown.
        let y = MapServerYaml::parse(base).unwrap();
        let rgba =
            image::RgbaImage::from_raw(2, 1, vec![205, 205, 205, 255, 10, 40, 70, 255]).unwrap();
        let out = image_to_grid(&y, &DynamicImage::ImageRgba8(rgba)).unwrap();
        assert_eq!(out.grid.data, vec![-1, 100]);
        // raw.
        let y = MapServerYaml::parse(&format!("{base}mode: raw\n")).unwrap();
        let img =
            DynamicImage::ImageLuma8(image::GrayImage::from_raw(3, 1, vec![0, 100, 255]).unwrap());
        assert_eq!(image_to_grid(&y, &img).unwrap().grid.data, vec![0, 100, -1]);
        let img = DynamicImage::ImageLuma8(image::GrayImage::from_raw(1, 1, vec![205]).unwrap());
        assert!(matches!(
            image_to_grid(&y, &img),
            Err(MapIoError::RawValue { value: 205, .. })
        ));
    }

    #[test]
    fn yaml_errors_say_what_to_fix() {
        assert!(matches!(
            MapServerYaml::parse("image: a.pgm\nresolution: 0.05\n"),
            Err(MapIoError::Yaml { .. })
        ));
        assert!(matches!(
            MapServerYaml::parse("image: a.pgm\nresolution: 0.05\norigin: [1, 2]\n"),
            Err(MapIoError::YamlField {
                field: "origin",
                ..
            })
        ));
        assert!(matches!(
            MapServerYaml::parse("image: a.pgm\nresolution: 0\norigin: [1, 2, 0]\n"),
            Err(MapIoError::NotPositive { .. })
        ));
        assert!(matches!(
            MapServerYaml::parse("image: a.pgm\nresolution: 0.1\norigin: [1, 2, 0]\nnegate: 2\n"),
            Err(MapIoError::Yaml { .. })
        ));
        assert!(matches!(
            MapServerYaml::parse(
                "image: a.pgm\nresolution: 0.1\norigin: [1, 2, 0]\nfree_thresh: 0.9\n"
            ),
            Err(MapIoError::OutOfRange { .. })
        ));
        assert!(matches!(
            MapServerYaml::parse(": : :"),
            Err(MapIoError::Yaml { .. })
        ));
        let y = MapServerYaml::parse(
            "image: a.pgm\nresolution: 0.1\norigin: [1, 2, 0]\nnegate: true\n",
        )
        .unwrap();
        assert!(y.negate);
        assert!(matches!(
            load_map_server(
                "image: a.pgm\nresolution: 0.1\norigin: [1, 2, 0]\n",
                b"junk",
                &DecodeLimits::default()
            ),
            Err(MapIoError::UnknownFormat { .. })
        ));
    }
}
