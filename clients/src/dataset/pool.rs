//! Class-priority downsampling and letterboxing: the only ways maps change size in this crate.
//!
//! Walls are 1-3 px thick at native resolution, so averaging class ids or nearest-neighbour
//! sampling erases them once the factor passes ~3. Every resize therefore pools with the
//! priority occupied > free > outside: a cell is occupied if any wall pixel lands in it, else
//! free if any free pixel does, else outside.

use super::DatasetError;
use mapmae::grid::{Class, ClassMap};

/// Pooling rank of a class; higher wins.
pub fn rank(c: Class) -> u8 {
    match c {
        Class::Occupied => 2,
        Class::Free => 1,
        Class::Outside => 0,
    }
}

/// The higher-priority of two classes.
pub fn stronger(a: Class, b: Class) -> Class {
    if rank(a) >= rank(b) {
        a
    } else {
        b
    }
}

fn check_map(map: &ClassMap) -> Result<(), DatasetError> {
    if map.width == 0 || map.height == 0 || map.data.len() != map.width * map.height {
        return Err(DatasetError::InvalidArgument(format!(
            "class map {}x{} with {} cells",
            map.width,
            map.height,
            map.data.len()
        )));
    }
    Ok(())
}

/// Pools `factor x factor` blocks by class priority. A ragged last row/column of blocks pools
/// only the pixels that exist, so the output is `ceil(w / factor) x ceil(h / factor)`.
pub fn pool_priority(map: &ClassMap, factor: usize) -> Result<ClassMap, DatasetError> {
    check_map(map)?;
    if factor == 0 {
        return Err(DatasetError::InvalidArgument("pool factor 0".into()));
    }
    let ow = map.width.div_ceil(factor);
    let oh = map.height.div_ceil(factor);
    let mut out = ClassMap::filled(ow, oh, Class::Outside);
    for (y, row) in map.data.chunks_exact(map.width).enumerate() {
        let orow = &mut out.data[(y / factor) * ow..(y / factor + 1) * ow];
        for (x, &c) in row.iter().enumerate() {
            let o = &mut orow[x / factor];
            *o = stronger(*o, c);
        }
    }
    Ok(out)
}

/// For each output index along one axis, the half-open range of source indices it pools.
/// Shrinking partitions the source (each source pixel lands in exactly one cell, so no wall is
/// lost or doubled); growing samples the source pixel under each cell centre.
fn axis_ranges(src: usize, dst: usize) -> Vec<(usize, usize)> {
    (0..dst)
        .map(|i| {
            if dst >= src {
                let s = ((2 * i + 1) * src) / (2 * dst);
                (s, s + 1)
            } else {
                let lo = i * src / dst;
                let hi = ((i + 1) * src / dst).max(lo + 1);
                (lo, hi.min(src))
            }
        })
        .collect()
}

/// Resamples to `out_w x out_h` by class-priority pooling; the non-integer-factor twin of
/// [`pool_priority`], used to bring maps to a fixed metric resolution.
pub fn resample_priority(
    map: &ClassMap,
    out_w: usize,
    out_h: usize,
) -> Result<ClassMap, DatasetError> {
    check_map(map)?;
    if out_w == 0 || out_h == 0 {
        return Err(DatasetError::InvalidArgument(format!(
            "resample to {out_w}x{out_h}"
        )));
    }
    let xr = axis_ranges(map.width, out_w);
    let yr = axis_ranges(map.height, out_h);
    let mut out = ClassMap::filled(out_w, out_h, Class::Outside);
    for (oy, &(y0, y1)) in yr.iter().enumerate() {
        for (ox, &(x0, x1)) in xr.iter().enumerate() {
            let mut best = Class::Outside;
            'cell: for y in y0..y1 {
                for &c in &map.data[y * map.width + x0..y * map.width + x1] {
                    best = stronger(best, c);
                    if best == Class::Occupied {
                        break 'cell;
                    }
                }
            }
            out.data[oy * out_w + ox] = best;
        }
    }
    Ok(out)
}

/// Brings a map from `from_res` to `to_res` metres per pixel (rounding the size to whole pixels).
pub fn rescale_to_resolution(
    map: &ClassMap,
    from_res: f64,
    to_res: f64,
) -> Result<ClassMap, DatasetError> {
    if !(from_res.is_finite() && to_res.is_finite() && from_res > 0.0 && to_res > 0.0) {
        return Err(DatasetError::InvalidArgument(format!(
            "resolution {from_res} -> {to_res} m/px"
        )));
    }
    let scale = from_res / to_res;
    let w = ((map.width as f64 * scale).round() as usize).max(1);
    let h = ((map.height as f64 * scale).round() as usize).max(1);
    if w == map.width && h == map.height {
        check_map(map)?;
        return Ok(map.clone());
    }
    resample_priority(map, w, h)
}

/// Centres `map` on a `width x height` canvas of `fill` (the map must fit), so maps that are
/// not square keep their aspect instead of being stretched.
pub fn letterbox(
    map: &ClassMap,
    width: usize,
    height: usize,
    fill: Class,
) -> Result<ClassMap, DatasetError> {
    check_map(map)?;
    if map.width > width || map.height > height {
        return Err(DatasetError::InvalidArgument(format!(
            "{}x{} map does not fit a {width}x{height} letterbox",
            map.width, map.height
        )));
    }
    let ox = (width - map.width) / 2;
    let oy = (height - map.height) / 2;
    let mut out = ClassMap::filled(width, height, fill);
    for (y, row) in map.data.chunks_exact(map.width).enumerate() {
        let start = (y + oy) * width + ox;
        out.data[start..start + map.width].copy_from_slice(row);
    }
    Ok(out)
}

/// Fits a whole map into `size x size`: priority-pooled so the longer side is `size` when it
/// is bigger (never enlarged), then letterboxed with outside.
pub fn fit_square(map: &ClassMap, size: usize) -> Result<ClassMap, DatasetError> {
    check_map(map)?;
    if size == 0 {
        return Err(DatasetError::InvalidArgument("fit into size 0".into()));
    }
    let long = map.width.max(map.height);
    let shrunk = if long > size {
        let w = ((map.width * size + long / 2) / long).clamp(1, size);
        let h = ((map.height * size + long / 2) / long).clamp(1, size);
        resample_priority(map, w, h)?
    } else {
        map.clone()
    };
    letterbox(&shrunk, size, size, Class::Outside)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn map_from(rows: &[&str]) -> ClassMap {
        let h = rows.len();
        let w = rows[0].len();
        let data = rows
            .iter()
            .flat_map(|r| {
                r.chars().map(|ch| match ch {
                    '#' => Class::Occupied,
                    '.' => Class::Free,
                    _ => Class::Outside,
                })
            })
            .collect();
        ClassMap {
            width: w,
            height: h,
            data,
        }
    }

    #[test]
    fn priority_is_occupied_then_free_then_outside() {
        let m = map_from(&["#ooo..", "oooo.o", "oooooo", "oooooo"]);
        let p = pool_priority(&m, 2).unwrap();
        assert_eq!((p.width, p.height), (3, 2));
        assert_eq!(
            p.data,
            vec![
                Class::Occupied,
                Class::Outside,
                Class::Free,
                Class::Outside,
                Class::Outside,
                Class::Outside
            ]
        );
    }

    #[test]
    fn a_single_wall_pixel_survives_any_factor() {
        let mut m = ClassMap::filled(100, 60, Class::Free);
        m.set(97, 31, Class::Occupied);
        for f in [2, 3, 7, 16, 100] {
            let p = pool_priority(&m, f).unwrap();
            assert_eq!(p.counts()[1], 1, "factor {f}");
            assert_eq!(p.get(97 / f, 31 / f), Class::Occupied);
        }
        // Non-integer factors keep exactly one wall cell too.
        for (w, h) in [(37, 23), (50, 30), (13, 7)] {
            let r = resample_priority(&m, w, h).unwrap();
            assert_eq!(r.counts()[1], 1, "{w}x{h}");
            assert_eq!(r.counts()[2], 0);
        }
    }

    #[test]
    fn ragged_blocks_pool_what_exists() {
        let m = map_from(&["..o", "ooo", "oo#"]);
        let p = pool_priority(&m, 2).unwrap();
        assert_eq!((p.width, p.height), (2, 2));
        assert_eq!(p.get(0, 0), Class::Free);
        assert_eq!(p.get(1, 0), Class::Outside);
        assert_eq!(p.get(0, 1), Class::Outside);
        assert_eq!(p.get(1, 1), Class::Occupied);
    }

    #[test]
    fn resample_matches_pool_on_integer_factors() {
        let mut m = ClassMap::filled(12, 8, Class::Outside);
        for (i, c) in m.data.iter_mut().enumerate() {
            *c = Class::ALL[(i * 7 + i / 5) % 3];
        }
        assert_eq!(
            resample_priority(&m, 6, 4).unwrap(),
            pool_priority(&m, 2).unwrap()
        );
        assert_eq!(
            resample_priority(&m, 3, 2).unwrap(),
            pool_priority(&m, 4).unwrap()
        );
    }

    #[test]
    fn growing_repeats_pixels() {
        let m = map_from(&["#.", "o."]);
        let r = resample_priority(&m, 4, 4).unwrap();
        assert_eq!(r.counts(), [8, 4, 4]);
        assert_eq!(r.get(1, 1), Class::Occupied);
        assert_eq!(r.get(0, 3), Class::Outside);
        let same = rescale_to_resolution(&m, 0.1, 0.1).unwrap();
        assert_eq!(same, m);
        assert_eq!(rescale_to_resolution(&m, 0.2, 0.1).unwrap(), r);
    }

    #[test]
    fn letterbox_and_fit_pad_with_outside() {
        let m = ClassMap::filled(4, 2, Class::Free);
        let l = letterbox(&m, 6, 6, Class::Outside).unwrap();
        assert_eq!(l.counts(), [8, 0, 28]);
        assert_eq!(l.get(1, 2), Class::Free);
        assert_eq!(l.get(0, 2), Class::Outside);
        assert_eq!(l.get(1, 1), Class::Outside);
        let big = ClassMap::filled(448, 224, Class::Free);
        let f = fit_square(&big, 224).unwrap();
        assert_eq!((f.width, f.height), (224, 224));
        assert_eq!(f.counts(), [224 * 112, 0, 224 * 112]);
        assert!(letterbox(&big, 224, 224, Class::Outside).is_err());
    }

    #[test]
    fn bad_arguments_are_errors() {
        let m = ClassMap::filled(4, 4, Class::Free);
        assert!(pool_priority(&m, 0).is_err());
        assert!(resample_priority(&m, 0, 3).is_err());
        assert!(rescale_to_resolution(&m, 0.0, 0.1).is_err());
        assert!(rescale_to_resolution(&m, 0.1, f64::NAN).is_err());
        let broken = ClassMap {
            width: 3,
            height: 3,
            data: vec![Class::Free; 4],
        };
        assert!(pool_priority(&broken, 2).is_err());
    }
}
