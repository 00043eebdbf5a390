//! ROS map_server occupancy grids (real SLAM runs, two drawn plans, and `_simulated/` maps):
//! one folder per map with the image (PGM P5/P2 or PNG) and its yaml.
//!
//! Classes follow map_server: gray v (channel mean), p = (255 - v) / 255 (v / 255 when
//! `negate`), occupied if p > occupied_thresh, free if p < free_thresh, otherwise unknown =
//! outside. The special cases of the data README:
//! - `mode: trinary` with `free_thresh` 0.25: the usual unknown gray 205 (p = 0.196) would read
//!   as free and turn the whole map free; when the image holds 205 the free threshold is capped
//!   at [`FREE_THRESH_CAP`].
//! - Folders without a yaml (Stage worlds, i.e. willow-full): the resolution comes from the
//!   `.world` file's `floorplan` size, and since Stage's unknown gray is 206 (p = 0.192, which
//!   the default thresholds call free) a fixed gray rule is used: v >= 250 free, v <= 100
//!   occupied, else unknown.
//! - Black exterior (levinelobby, columbia; detected as more than half the border occupied):
//!   the occupied component(s) touching the border become outside, then a
//!   [`BLACK_RIM_PX`]-cell rim of that outside next to free space is re-marked as wall.
//! - White exterior (drawn plans uos_avz5floor_plan, yujin_6th_floor_plan; more than half the
//!   border free): the IPA recipe inside a footprint. The footprint's walls are the occupied
//!   marks in components of at least [`MIN_MARK_M2`] (so labels and the gray dimension lines
//!   of a drawing do not count); the exterior is the union of disks of radius
//!   [`DRAWN_SEAL_M`] that reach the border without touching a wall (a disk cannot pass a
//!   door or window gap narrower than its diameter, which is how drawn walls with gaps still
//!   enclose the building); footprint components under [`MIN_FOOTPRINT_M2`] are dropped.
//!   White inside the footprint is free and the IPA recipe (walls = dark within 0.2 m of
//!   free, enclosed dark blobs under 4 m² = obstacles, other dark = outside) does the rest,
//!   so yujin's gray room blocks read as unmapped (outside) behind a wall rim. Tuned by eye on
//!   both plans; a plain fill-holes footprint lets the exterior in through every gap.
//!
//! Every map is then brought to [`METRIC_RESOLUTION`] by class-priority pooling (or nearest
//! upsampling for the 0.25 m/px campus map) and cut into windows. Laser "rays" of free space
//! are kept as they are (inputs and ground truth come from the same map).

use std::path::{Path, PathBuf};

use image::GrayImage;

use super::gray::read_gray;
use super::ipa::classify_free_mask;
use super::morph::{border_pixels, components, edt_sq, flood_from_border};
use super::pool::rescale_to_resolution;
use super::window::METRIC_RESOLUTION;
use super::{
    sorted_entries, window_samples, DatasetError, Licence, LoadOptions, MapSample, Source,
};
use mapmae::grid::{Class, ClassMap};
use mapmae::mapio::map_server::{MapServerYaml, FREE_THRESH_CAP};

/// Width of the wall rim restored next to free space on black-exterior maps.
pub const BLACK_RIM_PX: f64 = 2.0;
/// Radius (m) of the disk that must fit through an opening of a drawn plan's outline for
/// the exterior to pass it.
pub const DRAWN_SEAL_M: f64 = 1.0;
/// Smallest occupied component (m²) that counts as a wall when finding a drawn footprint.
pub const MIN_MARK_M2: f64 = 0.2;
/// Smallest footprint component (m²) kept on drawn plans.
pub const MIN_FOOTPRINT_M2: f64 = 10.0;
/// Wall distance (m) and obstacle size (m²) of the IPA recipe, in metric form.
const DRAWN_WALL_M: f64 = 0.2;
const DRAWN_OBSTACLE_M2: f64 = 4.0;

/// How gray values become classes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Thresholds {
    /// map_server semantics on p (see the module docs).
    MapServer {
        negate: bool,
        occupied: f64,
        free: f64,
    },
    /// Fixed gray cut-offs (for Stage bitmaps): v >= free_min free, v <= occupied_max occupied.
    Gray { free_min: u8, occupied_max: u8 },
}

impl Thresholds {
    pub fn classify(&self, v: u8) -> Class {
        match *self {
            Thresholds::MapServer {
                negate,
                occupied,
                free,
            } => {
                let p = if negate {
                    v as f64 / 255.0
                } else {
                    (255 - v) as f64 / 255.0
                };
                if p > occupied {
                    Class::Occupied
                } else if p < free {
                    Class::Free
                } else {
                    Class::Outside
                }
            }
            Thresholds::Gray {
                free_min,
                occupied_max,
            } => {
                if v >= free_min {
                    Class::Free
                } else if v <= occupied_max {
                    Class::Occupied
                } else {
                    Class::Outside
                }
            }
        }
    }
}

fn yaml_err(path: &Path, reason: impl Into<String>) -> DatasetError {
    DatasetError::Yaml {
        path: path.to_path_buf(),
        reason: reason.into(),
    }
}

/// Parses a map_server yaml with the server's own reader, so a map folder in the data and a map
/// uploaded to `/v1/...` with the same yaml agree on what it says (and on what is an error).
pub fn parse_yaml(text: &str, path: &Path) -> Result<MapServerYaml, DatasetError> {
    MapServerYaml::parse(text).map_err(|e| yaml_err(path, e.to_string()))
}

/// Thresholds for an image under a yaml, with the trinary-205 cap applied.
pub fn thresholds_for(meta: &MapServerYaml, gray: &GrayImage) -> Thresholds {
    let mut free = meta.free_thresh;
    let unknown = if meta.negate { 50 } else { 205 };
    if free > FREE_THRESH_CAP && gray.as_raw().contains(&unknown) {
        free = FREE_THRESH_CAP;
    }
    Thresholds::MapServer {
        negate: meta.negate,
        occupied: meta.occupied_thresh,
        free,
    }
}

/// Which exterior convention a map uses, read from its border.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exterior {
    Unknown,
    Black,
    White,
}

/// Classifies the border: more than half occupied = black exterior, more than half free =
/// white exterior, else the SLAM norm (unknown).
pub fn detect_exterior(map: &ClassMap) -> Exterior {
    let border = border_pixels(map.width, map.height);
    let mut n = [0usize; 3];
    for &i in &border {
        n[map.data[i] as usize] += 1;
    }
    if 2 * n[Class::Occupied as usize] > border.len() {
        Exterior::Black
    } else if 2 * n[Class::Free as usize] > border.len() {
        Exterior::White
    } else {
        Exterior::Unknown
    }
}

/// Black exterior: border-connected occupied -> outside, then outside within `rim` px of
/// free -> occupied (the building's outer wall).
pub fn open_black_exterior(map: &mut ClassMap, rim: f64) {
    let (w, h) = (map.width, map.height);
    let occ: Vec<bool> = map.data.iter().map(|&c| c == Class::Occupied).collect();
    let ext = flood_from_border(&occ, w, h);
    let free: Vec<bool> = map.data.iter().map(|&c| c == Class::Free).collect();
    let d2 = edt_sq(&free, w, h);
    for i in 0..map.data.len() {
        if ext[i] {
            map.data[i] = if d2[i] <= rim * rim {
                Class::Occupied
            } else {
                Class::Outside
            };
        }
    }
}

/// White exterior (drawn plans): the IPA recipe inside the building footprint (see the
/// module docs); sizes are in metres at `resolution` m/px.
pub fn classify_drawn(gray: &GrayImage, thresholds: Thresholds, resolution: f64) -> ClassMap {
    classify_drawn_with(gray, thresholds, resolution, DRAWN_SEAL_M)
}

/// [`classify_drawn`] with an explicit seal radius (m).
pub fn classify_drawn_with(
    gray: &GrayImage,
    thresholds: Thresholds,
    resolution: f64,
    seal_m: f64,
) -> ClassMap {
    let (w, h) = (gray.width() as usize, gray.height() as usize);
    let px2 = resolution * resolution;
    // Footprint walls: the occupied marks in components big enough to be walls, so the
    // dimension lines (gray, read unknown) and the labels (small blobs) of a drawing do not
    // enclose white margin.
    let occupied: Vec<bool> = gray
        .as_raw()
        .iter()
        .map(|&v| thresholds.classify(v) == Class::Occupied)
        .collect();
    let (labels, comps) = components(&occupied, w, h, true);
    let min_mark = MIN_MARK_M2 / px2;
    let walls: Vec<bool> = labels
        .iter()
        .map(|&l| l > 0 && comps[l as usize - 1].size as f64 >= min_mark)
        .collect();
    // Exterior = the union of disks of the seal radius that reach the border without touching
    // a wall: a disk cannot pass a gap narrower than its diameter, so door and window gaps
    // do not let the exterior in.
    let r = seal_m / resolution;
    let d2 = edt_sq(&walls, w, h);
    let roomy: Vec<bool> = d2.iter().map(|&d| d > r * r).collect();
    let centres = flood_from_border(&roomy, w, h);
    let reach = edt_sq(&centres, w, h);
    let footprint: Vec<bool> = (0..w * h).map(|i| walls[i] || reach[i] > r * r).collect();
    let (flabels, fcomps) = components(&footprint, w, h, false);
    let min_fp = MIN_FOOTPRINT_M2 / px2;
    let free: Vec<bool> = (0..w * h)
        .map(|i| {
            let l = flabels[i];
            gray.as_raw()[i] >= super::ipa::FREE_GRAY
                && l > 0
                && fcomps[l as usize - 1].size as f64 >= min_fp
        })
        .collect();
    classify_free_mask(
        &free,
        w,
        h,
        DRAWN_WALL_M / resolution,
        (DRAWN_OBSTACLE_M2 / px2) as usize,
        (super::ipa::THICK_WALL_CORE_M / resolution).round() as usize,
    )
}

/// Native-resolution classes of a map image under its thresholds, with the exterior
/// conventions of the module docs applied.
pub fn classify(gray: &GrayImage, thresholds: Thresholds, resolution: f64) -> ClassMap {
    let mut map = ClassMap {
        width: gray.width() as usize,
        height: gray.height() as usize,
        data: gray
            .as_raw()
            .iter()
            .map(|&v| thresholds.classify(v))
            .collect(),
    };
    match detect_exterior(&map) {
        Exterior::Unknown => {}
        Exterior::Black => open_black_exterior(&mut map, BLACK_RIM_PX),
        Exterior::White => map = classify_drawn(gray, thresholds, resolution),
    }
    map
}

/// Licence of a map folder (name relative to `slam-maps/`), from the data README's table.
/// Folders the table does not know are treated as non-commercial: evaluation only.
pub fn licence_of(folder: &str) -> Licence {
    let name = folder.trim_start_matches("_simulated/");
    if name == "hbrs_brsu-c069" {
        Licence::Gpl3
    } else if name.starts_with("f1tenth_") {
        Licence::Mit
    } else if name.starts_with("willow-garage_")
        || name.starts_with("uos_")
        || name.starts_with("yujin_")
    {
        Licence::Bsd
    } else if name.starts_with("cob_") || name.starts_with("nav2_") || name == "turtlebot3_world" {
        Licence::Apache2
    } else {
        tracing::warn!(
            folder,
            "slam map with no known licence: treated as non-commercial"
        );
        Licence::NonCommercial
    }
}

/// The bitmap and its width in metres from a Stage world file in `dir` (no yaml).
fn stage_world(dir: &Path) -> Result<Option<(PathBuf, f64)>, DatasetError> {
    for p in sorted_entries(dir)? {
        if p.extension().is_none_or(|e| e != "world") {
            continue;
        }
        let text = std::fs::read_to_string(&p).map_err(|e| DatasetError::io(&p, e))?;
        let Some(fp) = text
            .find("floorplan\n(")
            .or_else(|| text.find("floorplan ("))
        else {
            continue;
        };
        let block = &text[fp..];
        let block = &block[..block.find(')').unwrap_or(block.len())];
        let bitmap = block.find("bitmap").and_then(|i| {
            let rest = &block[i + "bitmap".len()..];
            let a = rest.find('"')? + 1;
            let b = rest[a..].find('"')? + a;
            Some(rest[a..b].to_string())
        });
        let size_x = block.find("size").and_then(|i| {
            let rest = &block[i..];
            let a = rest.find('[')? + 1;
            rest[a..].split_whitespace().next()?.parse::<f64>().ok()
        });
        if let (Some(bitmap), Some(sx)) = (bitmap, size_x) {
            if sx.is_finite() && sx > 0.0 {
                return Ok(Some((dir.join(bitmap), sx)));
            }
        }
    }
    Ok(None)
}

/// A map folder read to native-resolution classes plus its resolution.
pub fn read_map(dir: &Path) -> Result<(ClassMap, f64), DatasetError> {
    let yaml = sorted_entries(dir)?
        .into_iter()
        .find(|p| p.extension().is_some_and(|e| e == "yaml" || e == "yml"));
    if let Some(yp) = yaml {
        let text = std::fs::read_to_string(&yp).map_err(|e| DatasetError::io(&yp, e))?;
        let meta = parse_yaml(&text, &yp)?;
        let mut img = dir.join(&meta.image);
        if !img.is_file() {
            // porto.yaml names map.pgm for porto.pgm: fall back to the folder's only image.
            let images: Vec<PathBuf> = sorted_entries(dir)?
                .into_iter()
                .filter(|p| p.extension().is_some_and(|e| e == "pgm" || e == "png"))
                .collect();
            match images.as_slice() {
                [only] => img = only.clone(),
                _ => {
                    return Err(yaml_err(
                        &yp,
                        format!("image {} not found and no single image to use", meta.image),
                    ))
                }
            }
        }
        let gray = read_gray(&img)?;
        let t = thresholds_for(&meta, &gray);
        return Ok((classify(&gray, t, meta.resolution), meta.resolution));
    }
    match stage_world(dir)? {
        Some((img, width_m)) => {
            let gray = read_gray(&img)?;
            let res = width_m / gray.width().max(1) as f64;
            let t = Thresholds::Gray {
                free_min: 250,
                occupied_max: 100,
            };
            Ok((classify(&gray, t, res), res))
        }
        None => Err(DatasetError::invalid(dir, "no map yaml and no Stage world")),
    }
}

/// Map folders under `slam-maps/`, as names relative to it (`_simulated/x` for simulated).
pub fn map_folders(dir: &Path, include_simulated: bool) -> Result<Vec<String>, DatasetError> {
    let mut out = Vec::new();
    for p in sorted_entries(dir)? {
        if !p.is_dir() {
            continue;
        }
        let name = p
            .file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_default();
        if name == "_simulated" {
            if include_simulated {
                for q in sorted_entries(&p)? {
                    if q.is_dir() {
                        if let Some(f) = q.file_name() {
                            out.push(format!("_simulated/{}", f.to_string_lossy()));
                        }
                    }
                }
            }
        } else {
            out.push(name);
        }
    }
    Ok(out)
}

/// Windows of every map folder under `dir` (= `slam-maps/`) that `opts` accepts.
pub fn load(dir: &Path, opts: &LoadOptions) -> Result<Vec<MapSample>, DatasetError> {
    let mut out = Vec::new();
    for folder in map_folders(dir, opts.include_simulated)? {
        if opts.full(out.len()) {
            break;
        }
        let licence = licence_of(&folder);
        if !opts.accepts(Source::Slam, &folder, licence) {
            continue;
        }
        let (native, res) = read_map(&dir.join(&folder))?;
        let map = rescale_to_resolution(&native, res, opts.slam_resolution)?;
        let stem = (opts.slam_resolution != METRIC_RESOLUTION)
            .then(|| format!("{:.0}mm", opts.slam_resolution * 1000.0));
        out.extend(window_samples(
            &map,
            Source::Slam,
            &folder,
            stem.as_deref(),
            licence,
            &opts.window,
        )?);
    }
    if let Some(l) = opts.limit {
        out.truncate(l);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_yaml_is_read_as_the_server_reads_it_and_errors_name_the_file() {
        let text = "image: lab.pgm\nresolution: 0.05\norigin: [-10.0, -5.5, 0.0]\nnegate: 0\n\
                    occupied_thresh: 0.65\nfree_thresh: 0.25\n";
        let y = parse_yaml(text, Path::new("lab.yaml")).unwrap();
        assert_eq!(
            (y.image.as_str(), y.resolution, y.negate),
            ("lab.pgm", 0.05, false)
        );
        assert_eq!(y, MapServerYaml::parse(text).unwrap());
        // The 205 pitfall: capped only when the image holds the unknown gray.
        let with_unknown = GrayImage::from_raw(2, 1, vec![205, 254]).unwrap();
        let without = GrayImage::from_raw(2, 1, vec![0, 254]).unwrap();
        let free_of = |g: &GrayImage| match thresholds_for(&y, g) {
            Thresholds::MapServer { free, .. } => free,
            other => panic!("{other:?}"),
        };
        assert_eq!(
            (free_of(&with_unknown), free_of(&without)),
            (FREE_THRESH_CAP, 0.25)
        );
        assert_eq!(
            thresholds_for(&y, &with_unknown).classify(205),
            Class::Outside
        );
        let err = parse_yaml(
            "image: a.pgm\nresolution: -1\norigin: [0, 0, 0]\n",
            Path::new("bad.yaml"),
        )
        .unwrap_err()
        .to_string();
        assert!(
            err.contains("bad.yaml") && err.contains("resolution"),
            "{err}"
        );
    }
}
