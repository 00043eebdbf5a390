//! KTH campus floor plans as preprocessed by MapEx: `occ_map.png` (0 = wall) and
//! `valid_space.png` (0 = outside the building, 1..N = room/corridor id).
//!
//! occupied = `occ == 0`; free = `occ > 0 && valid > 0`; outside = `occ > 0 && valid == 0`,
//! then two repairs:
//! - separators: neighbouring spaces are split by 1-3 px lines of id 0, which the literal
//!   recipe paints as thin outside strips across doorways. Runs of outside of at most
//!   [`MAX_SEPARATOR_RUN`] px along a row or column with free at both ends become free (both
//!   passes read the unrepaired map, so the result does not depend on their order).
//! - hollow walls: thick walls are drawn as an occupied outline around a non-wall core, which
//!   would read as thin outside slivers inside the building. Runs of outside of at most
//!   [`MAX_WALL_CORE_RUN`] px with walls at both ends are filled as occupied (inputs and
//!   ground truth both come from this function, so they agree).
//!
//! Scale: the repo states no metric resolution; the plans are used at native resolution (doors
//! come out about 8-10 px wide, so roughly 0.1 m/px, like the metric windows of the other
//! sources) and cut into 224 px windows with stride 112.
//!
//! Buildings: the KTH ids group as 5001053x (3 floors) and 500527xx (7 floors); the first six
//! digits name the building, so all floors of a building share a split.

use std::path::Path;

use image::{GrayImage, ImageBuffer, Luma};

use super::morph::fill_short_runs;
use super::{
    sorted_entries, window_samples, DatasetError, Licence, LoadOptions, MapSample, Source,
};
use mapmae::grid::{Class, ClassMap};

/// Longest id-0 run bridged as a separator.
pub const MAX_SEPARATOR_RUN: usize = 6;
/// Widest hollow-wall core filled as wall.
pub const MAX_WALL_CORE_RUN: usize = 4;

/// The literal recipe plus the two repairs of the module docs.
pub fn classify(
    occ: &GrayImage,
    valid: &ImageBuffer<Luma<u16>, Vec<u16>>,
    path: &Path,
) -> Result<ClassMap, DatasetError> {
    if occ.dimensions() != valid.dimensions() {
        return Err(DatasetError::invalid(
            path,
            format!(
                "occ_map is {:?} but valid_space is {:?}",
                occ.dimensions(),
                valid.dimensions()
            ),
        ));
    }
    let (w, h) = (occ.width() as usize, occ.height() as usize);
    if w == 0 || h == 0 {
        return Err(DatasetError::invalid(path, "empty map"));
    }
    let data = occ
        .as_raw()
        .iter()
        .zip(valid.as_raw())
        .map(|(&o, &v)| {
            if o == 0 {
                Class::Occupied
            } else if v > 0 {
                Class::Free
            } else {
                Class::Outside
            }
        })
        .collect();
    let mut map = ClassMap {
        width: w,
        height: h,
        data,
    };
    fill_short_runs(&mut map, MAX_SEPARATOR_RUN, Class::Free, Class::Free);
    fill_short_runs(
        &mut map,
        MAX_WALL_CORE_RUN,
        Class::Occupied,
        Class::Occupied,
    );
    Ok(map)
}

/// Building of a KTH map folder: the first six digits of its id.
pub fn building_of(folder: &str) -> String {
    folder.chars().take(6).collect()
}

/// Reads one map folder (`occ_map.png` + `valid_space.png`).
pub fn read_map(dir: &Path) -> Result<ClassMap, DatasetError> {
    let open = |name: &str| {
        let p = dir.join(name);
        let bytes = std::fs::read(&p).map_err(|e| DatasetError::io(&p, e))?;
        image::load_from_memory_with_format(&bytes, image::ImageFormat::Png)
            .map_err(|e| DatasetError::Image { path: p, source: e })
    };
    let occ = open("occ_map.png")?.to_luma8();
    // 16-bit view keeps every nonzero id nonzero whatever the file's bit depth.
    let valid = open("valid_space.png")?.to_luma16();
    classify(&occ, &valid, dir)
}

/// Windows of every map folder under `dir` (= `kth-mapex/`) that `opts` accepts.
pub fn load(dir: &Path, opts: &LoadOptions) -> Result<Vec<MapSample>, DatasetError> {
    let mut out = Vec::new();
    for sub in sorted_entries(dir)? {
        if opts.full(out.len()) {
            break;
        }
        if !sub.join("occ_map.png").is_file() {
            continue;
        }
        let folder = sub
            .file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_default();
        let building = building_of(&folder);
        if !opts.accepts(Source::Kth, &building, Licence::Bsd3Clear) {
            continue;
        }
        let map = read_map(&sub)?;
        out.extend(window_samples(
            &map,
            Source::Kth,
            &building,
            Some(&folder),
            Licence::Bsd3Clear,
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

    fn build(occ_rows: &[&str]) -> (GrayImage, ImageBuffer<Luma<u16>, Vec<u16>>) {
        // '#' wall, digits room id, '.' outside (id 0, no wall).
        let h = occ_rows.len() as u32;
        let w = occ_rows[0].len() as u32;
        let mut occ = GrayImage::new(w, h);
        let mut val = ImageBuffer::new(w, h);
        for (y, r) in occ_rows.iter().enumerate() {
            for (x, ch) in r.chars().enumerate() {
                let (o, v) = match ch {
                    '#' => (0u8, 0u16),
                    '.' => (254, 0),
                    d => (254, d.to_digit(10).unwrap_or(0) as u16),
                };
                occ.put_pixel(x as u32, y as u32, Luma([o]));
                val.put_pixel(x as u32, y as u32, Luma([v]));
            }
        }
        (occ, val)
    }

    #[test]
    fn recipe_separators_and_wall_cores() {
        let (occ, val) = build(&[
            "1.2.......3", // 1 px between rooms -> free; 7 px stays outside
            "1......2...", // 6 px between rooms -> free; open-ended run stays outside
            "#.#....#1.#", // cores of 1 and 4 px between walls -> wall; room/wall run stays
            "#.....#....", // 5 px between walls stays outside
        ]);
        let m = classify(&occ, &val, Path::new("t")).unwrap();
        let row = |y: usize| -> String {
            (0..m.width)
                .map(|x| match m.get(x, y) {
                    Class::Free => 'f',
                    Class::Occupied => '#',
                    Class::Outside => 'o',
                })
                .collect()
        };
        assert_eq!(row(0), "fffooooooof");
        assert_eq!(row(1), "ffffffffooo");
        assert_eq!(row(2), "########fo#");
        assert_eq!(row(3), "#ooooo#oooo");
        assert_eq!(m.counts(), [13, 11, 20]);
    }

    #[test]
    fn runs_are_bridged_along_columns_too() {
        let mut m = ClassMap::filled(1, 5, Class::Outside);
        m.set(0, 0, Class::Free);
        m.set(0, 4, Class::Free);
        fill_short_runs(&mut m, 3, Class::Free, Class::Free);
        assert_eq!(m.counts(), [5, 0, 0]);
        let mut m = ClassMap::filled(1, 6, Class::Outside);
        m.set(0, 0, Class::Free);
        m.set(0, 5, Class::Free);
        fill_short_runs(&mut m, 3, Class::Free, Class::Free);
        assert_eq!(m.counts(), [2, 0, 4]);
    }

    #[test]
    fn mismatched_rasters_are_an_error() {
        let occ = GrayImage::new(4, 3);
        let val = ImageBuffer::new(3, 4);
        assert!(classify(&occ, &val, Path::new("t")).is_err());
        assert_eq!(building_of("50010535_PLAN2"), "500105");
        assert_eq!(building_of("50052749"), "500527");
    }
}
