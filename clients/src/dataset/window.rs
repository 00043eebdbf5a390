//! Fixed-scale 224x224 windows cut from maps that are bigger than one model input.
//!
//! Shrinking a whole building to 224 px destroys its walls and makes every source a different
//! scale, so the large rasters (KTH, IPA, SLAM) are brought to a fixed scale first and cut into
//! overlapping windows instead.

use super::pool::letterbox;
use super::DatasetError;
use mapmae::grid::{Class, ClassMap, MAP_SIZE};

/// Metres per pixel of the windows cut from maps with a known metric scale (IPA, SLAM): a
/// 224 px window is 22.4 m, a few rooms, close to the extent of an R2V apartment plan.
pub const METRIC_RESOLUTION: f64 = 0.1;

/// How windows are cut and which are kept.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindowOptions {
    /// Side of a window in pixels.
    pub size: usize,
    /// Step between window origins; half a window keeps every structure whole in some window.
    pub stride: usize,
    /// Windows with less free space than this fraction are mostly exterior or noise: dropped.
    pub min_free: f64,
    /// Windows with more free space than this fraction have nothing to predict: dropped.
    pub max_free: f64,
    /// Windows with fewer wall cells than this fraction (open outdoor areas of a campus SLAM
    /// run, say) teach no structure: dropped.
    pub min_occupied: f64,
}

impl Default for WindowOptions {
    fn default() -> Self {
        WindowOptions {
            size: MAP_SIZE,
            stride: MAP_SIZE / 2,
            min_free: 0.10,
            max_free: 0.95,
            min_occupied: 0.005,
        }
    }
}

/// One window and where its top-left corner sits in the (letterboxed) source map.
#[derive(Debug, Clone, PartialEq)]
pub struct Window {
    pub x: usize,
    pub y: usize,
    pub map: ClassMap,
}

/// Window origins along one axis: every `stride`, plus one flush with the far edge so the
/// whole length is covered.
fn origins(len: usize, size: usize, stride: usize) -> Vec<usize> {
    let mut v = Vec::new();
    let mut p = 0;
    while p + size <= len {
        v.push(p);
        p += stride;
    }
    if let Some(&last) = v.last() {
        if last + size < len {
            v.push(len - size);
        }
    }
    v
}

/// Cuts `map` into `size x size` windows. A map narrower than a window on some axis is first
/// centred on an outside canvas of the window's size on that axis.
pub fn cut_windows(map: &ClassMap, opts: &WindowOptions) -> Result<Vec<Window>, DatasetError> {
    if opts.size == 0 || opts.stride == 0 {
        return Err(DatasetError::InvalidArgument(format!(
            "window size {} stride {}",
            opts.size, opts.stride
        )));
    }
    let padded;
    let src = if map.width < opts.size || map.height < opts.size {
        padded = letterbox(
            map,
            map.width.max(opts.size),
            map.height.max(opts.size),
            Class::Outside,
        )?;
        &padded
    } else {
        if map.data.len() != map.width * map.height {
            return Err(DatasetError::InvalidArgument(
                "class map size mismatch".into(),
            ));
        }
        map
    };
    let area = (opts.size * opts.size) as f64;
    let mut out = Vec::new();
    for &y in &origins(src.height, opts.size, opts.stride) {
        for &x in &origins(src.width, opts.size, opts.stride) {
            let mut w = ClassMap::filled(opts.size, opts.size, Class::Outside);
            for r in 0..opts.size {
                let s = (y + r) * src.width + x;
                w.data[r * opts.size..(r + 1) * opts.size]
                    .copy_from_slice(&src.data[s..s + opts.size]);
            }
            let c = w.counts();
            let free = c[Class::Free as usize] as f64 / area;
            let occupied = c[Class::Occupied as usize] as f64 / area;
            if free >= opts.min_free && free <= opts.max_free && occupied >= opts.min_occupied {
                out.push(Window { x, y, map: w });
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn origins_cover_the_length() {
        assert_eq!(origins(224, 224, 112), vec![0]);
        assert_eq!(origins(448, 224, 112), vec![0, 112, 224]);
        assert_eq!(origins(500, 224, 112), vec![0, 112, 224, 276]);
        assert!(origins(100, 224, 112).is_empty());
    }

    #[test]
    fn windows_are_cut_padded_and_filtered() {
        // 300x150 map: left half free, right half outside, one wall pixel.
        let mut m = ClassMap::filled(300, 150, Class::Outside);
        for y in 0..150 {
            for x in 0..150 {
                m.set(x, y, Class::Free);
            }
        }
        m.set(200, 70, Class::Occupied);
        let opts = WindowOptions {
            size: 224,
            stride: 112,
            min_free: 0.0,
            max_free: 1.0,
            min_occupied: 0.0,
        };
        let ws = cut_windows(&m, &opts).unwrap();
        // Height padded to 224 (37 rows above), width 300 -> origins 0, 76.
        assert_eq!(ws.len(), 2);
        assert_eq!((ws[0].x, ws[0].y, ws[1].x), (0, 0, 76));
        assert_eq!(
            ws[0].map.counts(),
            [150 * 150, 1, 224 * 224 - 150 * 150 - 1]
        );
        assert_eq!(ws[1].map.counts(), [74 * 150, 1, 224 * 224 - 74 * 150 - 1]);
        assert_eq!(ws[1].map.get(200 - 76, 70 + 37), Class::Occupied);
        let strict = WindowOptions {
            min_free: 0.3,
            ..opts
        };
        let kept = cut_windows(&m, &strict).unwrap();
        assert_eq!(kept.len(), 1);
        assert_eq!(kept[0].x, 0);
        // One wall cell in 224² is under any positive wall minimum.
        let walled = WindowOptions {
            min_occupied: 1e-4,
            ..opts
        };
        assert!(cut_windows(&m, &walled).unwrap().is_empty());
    }

    #[test]
    fn zero_stride_is_an_error() {
        let m = ClassMap::filled(10, 10, Class::Free);
        let opts = WindowOptions {
            stride: 0,
            ..WindowOptions::default()
        };
        assert!(cut_windows(&m, &opts).is_err());
    }
}
