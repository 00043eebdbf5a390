//! Fraunhofer IPA room-segmentation maps (Bormann et al., ICRA 2016): gray PNGs at 0.05 m/px
//! where white is free and walls, furniture and the exterior are all dark. Licence: academic
//! and non-commercial only, so every sample is tagged [`Licence::NonCommercial`] and the
//! default (permissive) load skips them.
//!
//! Recipe (the data README's): free = gray >= 250; a dark pixel within
//! [`WALL_DISTANCE`] px (Euclidean, 0.2 m) of free is occupied (walls); the remaining dark
//! "cores" that touch no image border and are smaller than [`MAX_OBSTACLE_CORE`] px (4 m²:
//! furniture, trash bins) are occupied too; all other dark pixels are outside (the exterior
//! and enclosed courtyards - a plain fill-holes footprint would turn courtyards into solid
//! walls). One addition: thick walls (office_g's are up to ~1 m) would keep an outside core
//! between their two 4 px rims, so outside runs of at most [`THICK_WALL_CORE_M`] between
//! walls along a row or column are filled as wall, as for KTH's hollow walls. The map is then
//! pooled to [`METRIC_RESOLUTION`] and cut into windows.
//!
//! Files: `<building>[_furnitures][_trashbins].png` and the unfurnished plans
//! `freiburg_building<N>.png` / `lab_<x>.png` are one building each (so all variants share a
//! split). `_gt_segmentation` images (room partitions drawn as black lines) are ground truth
//! for another task and skipped, and `map.pgm` is skipped because it is byte-identical to
//! `slam-maps/_simulated/cob_ipa-apartment/map.pgm`, which the SLAM loader reads under its
//! Apache-2.0 licence.

use std::path::Path;

use image::GrayImage;

use super::gray::read_gray;
use super::morph::{components, edt_sq, fill_short_runs};
use super::pool::rescale_to_resolution;
use super::window::METRIC_RESOLUTION;
use super::{
    sorted_entries, window_samples, DatasetError, Licence, LoadOptions, MapSample, Source,
};
use mapmae::grid::{Class, ClassMap};

/// Metres per pixel of the IPA maps.
pub const RESOLUTION: f64 = 0.05;
/// Gray at or above which a pixel is free.
pub const FREE_GRAY: u8 = 250;
/// Dark pixels this close to free space (px) are walls.
pub const WALL_DISTANCE: f64 = 4.0;
/// Enclosed dark cores smaller than this (px) are obstacles, larger ones are outside.
pub const MAX_OBSTACLE_CORE: usize = 1600;
/// Cores of thick walls up to this width (m) between two wall rims are filled as wall.
pub const THICK_WALL_CORE_M: f64 = 0.6;

/// The IPA recipe at native resolution (see the module docs).
pub fn classify(gray: &GrayImage) -> Result<ClassMap, DatasetError> {
    let (w, h) = (gray.width() as usize, gray.height() as usize);
    if w == 0 || h == 0 {
        return Err(DatasetError::InvalidArgument("empty IPA map".into()));
    }
    let free: Vec<bool> = gray.as_raw().iter().map(|&v| v >= FREE_GRAY).collect();
    Ok(classify_free_mask(
        &free,
        w,
        h,
        WALL_DISTANCE,
        MAX_OBSTACLE_CORE,
        (THICK_WALL_CORE_M / RESOLUTION).round() as usize,
    ))
}

/// The recipe on a precomputed free mask, with the wall distance, obstacle size and
/// thick-wall core width in pixels of the map at hand (drawn SLAM plans at other resolutions
/// reuse it).
pub fn classify_free_mask(
    free: &[bool],
    w: usize,
    h: usize,
    wall_distance: f64,
    max_core: usize,
    max_wall_core: usize,
) -> ClassMap {
    let d2 = edt_sq(free, w, h);
    let wall_d2 = wall_distance * wall_distance;
    let mut data: Vec<Class> = free
        .iter()
        .zip(&d2)
        .map(|(&f, &d)| {
            if f {
                Class::Free
            } else if d <= wall_d2 {
                Class::Occupied
            } else {
                Class::Outside
            }
        })
        .collect();
    let core: Vec<bool> = data.iter().map(|&c| c == Class::Outside).collect();
    let (labels, comps) = components(&core, w, h, false);
    for (c, &l) in data.iter_mut().zip(&labels) {
        if l > 0 {
            let comp = comps[l as usize - 1];
            if !comp.touches_border && comp.size < max_core {
                *c = Class::Occupied;
            }
        }
    }
    let mut map = ClassMap {
        width: w,
        height: h,
        data,
    };
    fill_short_runs(&mut map, max_wall_core, Class::Occupied, Class::Occupied);
    map
}

/// Building of an IPA file stem, or `None` for files that are not maps to learn from.
pub fn building_of(stem: &str) -> Option<String> {
    if stem.ends_with("_gt_segmentation") {
        return None;
    }
    let mut b = stem;
    for suffix in ["_trashbins", "_furnitures", "_scan"] {
        b = b.strip_suffix(suffix).unwrap_or(b);
    }
    if let Some(n) = b.strip_prefix("freiburg_building") {
        return Some(format!("Freiburg{n}"));
    }
    (!b.is_empty()).then(|| b.to_string())
}

/// Windows of every IPA map under `dir` (= `ipa-room-segmentation/`) that `opts` accepts.
pub fn load(dir: &Path, opts: &LoadOptions) -> Result<Vec<MapSample>, DatasetError> {
    let mut out = Vec::new();
    for path in sorted_entries(dir)? {
        if opts.full(out.len()) {
            break;
        }
        if path.extension().is_none_or(|e| e != "png") {
            continue;
        }
        let stem = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let Some(building) = building_of(&stem) else {
            continue;
        };
        if !opts.accepts(Source::Ipa, &building, Licence::NonCommercial) {
            continue;
        }
        let native = classify(&read_gray(&path)?)?;
        let map = rescale_to_resolution(&native, RESOLUTION, METRIC_RESOLUTION)?;
        out.extend(window_samples(
            &map,
            Source::Ipa,
            &building,
            Some(&stem),
            Licence::NonCommercial,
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

    /// Free | dark band of `band` px running to the top and bottom border | free, 100 rows.
    fn banded(band: u32) -> GrayImage {
        let w = 40 + band;
        GrayImage::from_fn(w, 100, |x, _| {
            image::Luma([if (20..20 + band).contains(&x) { 0 } else { 255 }])
        })
    }

    #[test]
    fn thick_wall_cores_are_filled_up_to_the_limit() {
        // 20 px band: 4 px rims + a 12 px (0.6 m) core touching the border -> all wall.
        let m = classify(&banded(20)).unwrap();
        assert_eq!(m.counts(), [4000, 2000, 0]);
        // 22 px band: a 14 px core is wider than the limit and stays outside.
        let m = classify(&banded(22)).unwrap();
        assert_eq!(m.counts(), [4000, 800, 1400]);
        assert_eq!(m.get(30, 50), Class::Outside);
        assert_eq!(m.get(23, 50), Class::Occupied);
    }

    #[test]
    fn empty_image_is_an_error() {
        assert!(classify(&GrayImage::new(0, 0)).is_err());
    }
}
