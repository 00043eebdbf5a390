//! Shared map conventions: the 224x224 image, its 14x14 grid of 16x16 patches, the three map
//! classes and their colours, and patch-set helpers (FoV rings, rectangles, sensor footprints).
//!
//! Every other module speaks these types so that a patch index or a class id means the same thing
//! from the HTTP layer down to the planner. Coordinates: x to the right, y down, pixel (x, y);
//! patch index = row * cols + col, row-major from the top-left.

use std::collections::BTreeSet;

/// Side of the square map the model sees, in pixels.
pub const MAP_SIZE: usize = 224;
/// Side of one patch, in pixels.
pub const PATCH: usize = 16;
/// Patches per side of the default map.
pub const GRID: usize = MAP_SIZE / PATCH;
/// Patches in the default map.
pub const NUM_PATCHES: usize = GRID * GRID;

/// The pixel window `[x0, x1) x [y0, y1)` that a square sensor footprint of side `size` on pixel
/// (x, y) of a `width` x `height` map covers: it starts `size / 2` before the centre, clamped at
/// 0, and runs `size` long, clipped at the far edge. The one footprint rule: the simulated
/// robots sense it, the training and evaluation masks reveal its patches.
///
/// Near the top and left edges the window slides inward instead of shrinking, so an observation
/// is `size` pixels a side wherever the robot stands (a 48 px footprint is always 3x3 patches
/// when aligned); the study results were measured with this rule.
pub fn footprint_window(
    x: usize,
    y: usize,
    size: usize,
    width: usize,
    height: usize,
) -> (usize, usize, usize, usize) {
    let x0 = x.saturating_sub(size / 2);
    let y0 = y.saturating_sub(size / 2);
    (x0, y0, (x0 + size).min(width), (y0 + size).min(height))
}

/// One of the three labels of a top-down map. Unknown is not a class: it is the mask.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u8)]
pub enum Class {
    Free = 0,
    Occupied = 1,
    Outside = 2,
}

impl Class {
    pub const ALL: [Class; 3] = [Class::Free, Class::Occupied, Class::Outside];

    /// The colour the 3-class maps use for this class.
    pub fn rgb(self) -> [u8; 3] {
        match self {
            Class::Free => [0, 255, 0],
            Class::Occupied => [255, 0, 0],
            Class::Outside => [0, 0, 255],
        }
    }

    /// The channel of this class's colour: its slot among a class model's three logits and
    /// probabilities (occupied red 0, free green 1, outside blue 2).
    pub fn slot(self) -> usize {
        match self {
            Class::Occupied => 0,
            Class::Free => 1,
            Class::Outside => 2,
        }
    }

    /// The class of a logit / probability slot ([`Class::slot`]'s inverse); `None` past 2.
    pub fn from_slot(slot: usize) -> Option<Class> {
        [Class::Occupied, Class::Free, Class::Outside]
            .get(slot)
            .copied()
    }

    /// The class whose colour is nearest (squared L2 in RGB) to `rgb`; ties go to the lower id.
    pub fn nearest(rgb: [u8; 3]) -> Class {
        let mut best = Class::Free;
        let mut best_d = u32::MAX;
        for c in Class::ALL {
            let d = color_dist2(rgb, c.rgb());
            if d < best_d {
                best_d = d;
                best = c;
            }
        }
        best
    }
}

/// Squared Euclidean distance between two RGB colours.
pub fn color_dist2(a: [u8; 3], b: [u8; 3]) -> u32 {
    a.iter()
        .zip(b.iter())
        .map(|(&x, &y)| {
            let d = x as i32 - y as i32;
            (d * d) as u32
        })
        .sum()
}

/// A dense map of class ids, row-major, `data[y * width + x]`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ClassMap {
    pub width: usize,
    pub height: usize,
    pub data: Vec<Class>,
}

impl ClassMap {
    pub fn filled(width: usize, height: usize, class: Class) -> Self {
        ClassMap {
            width,
            height,
            data: vec![class; width * height],
        }
    }

    pub fn get(&self, x: usize, y: usize) -> Class {
        self.data[y * self.width + x]
    }

    pub fn set(&mut self, x: usize, y: usize, c: Class) {
        self.data[y * self.width + x] = c;
    }

    /// Pixel count per class, in `Class::ALL` order.
    pub fn counts(&self) -> [usize; 3] {
        let mut n = [0usize; 3];
        for &c in &self.data {
            n[c as usize] += 1;
        }
        n
    }

    /// The map drawn in the standard 3-class colours.
    pub fn to_rgb(&self) -> image::RgbImage {
        let mut img = image::RgbImage::new(self.width as u32, self.height as u32);
        for (i, p) in img.pixels_mut().enumerate() {
            *p = image::Rgb(self.data[i].rgb());
        }
        img
    }

    /// Labels an RGB image by nearest class colour.
    pub fn from_rgb_nearest(img: &image::RgbImage) -> Self {
        ClassMap {
            width: img.width() as usize,
            height: img.height() as usize,
            data: img.pixels().map(|p| Class::nearest(p.0)).collect(),
        }
    }
}

/// The patch grid of an image: `cols x rows` patches of `patch` pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PatchGrid {
    pub cols: usize,
    pub rows: usize,
    pub patch: usize,
}

impl Default for PatchGrid {
    fn default() -> Self {
        PatchGrid {
            cols: GRID,
            rows: GRID,
            patch: PATCH,
        }
    }
}

impl PatchGrid {
    pub fn len(&self) -> usize {
        self.cols * self.rows
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn index(&self, row: usize, col: usize) -> usize {
        row * self.cols + col
    }

    /// (row, col) of a patch index.
    pub fn row_col(&self, index: usize) -> (usize, usize) {
        (index / self.cols, index % self.cols)
    }

    /// The patch that holds pixel (x, y).
    pub fn patch_of_pixel(&self, x: usize, y: usize) -> usize {
        self.index(y / self.patch, x / self.patch)
    }

    /// Patches of the centre block left visible when `rings` border rings are masked: the
    /// paper's field-of-view expansion (1, 2, 3 rings = 1.17x, 1.40x, 1.75x on a 14x14 grid).
    pub fn fov_visible(&self, rings: usize) -> BTreeSet<usize> {
        let mut v = BTreeSet::new();
        for r in rings..self.rows.saturating_sub(rings) {
            for c in rings..self.cols.saturating_sub(rings) {
                v.insert(self.index(r, c));
            }
        }
        v
    }

    /// Patches in the half-open rectangle of patch rows `r0..r1` and columns `c0..c1`, clipped.
    pub fn rect(&self, r0: usize, c0: usize, r1: usize, c1: usize) -> BTreeSet<usize> {
        let mut v = BTreeSet::new();
        for r in r0..r1.min(self.rows) {
            for c in c0..c1.min(self.cols) {
                v.insert(self.index(r, c));
            }
        }
        v
    }

    /// Patches touched by the sensor footprint of `size` pixels on pixel (x, y)
    /// ([`footprint_window`]).
    pub fn footprint(&self, x: usize, y: usize, size: usize) -> BTreeSet<usize> {
        let (x0, y0, x1, y1) =
            footprint_window(x, y, size, self.cols * self.patch, self.rows * self.patch);
        if x0 >= x1 || y0 >= y1 {
            return BTreeSet::new();
        }
        self.rect(
            y0 / self.patch,
            x0 / self.patch,
            (y1 - 1) / self.patch + 1,
            (x1 - 1) / self.patch + 1,
        )
    }

    /// Sorted complement of a patch set.
    pub fn complement(&self, set: &BTreeSet<usize>) -> Vec<usize> {
        (0..self.len()).filter(|i| !set.contains(i)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fov_rings_leave_the_papers_centre_blocks() {
        let g = PatchGrid::default();
        assert_eq!(g.fov_visible(0).len(), 196);
        assert_eq!(g.fov_visible(1).len(), 144);
        assert_eq!(g.fov_visible(2).len(), 100);
        assert_eq!(g.fov_visible(3).len(), 64);
        assert!(!g.fov_visible(1).contains(&0));
        assert!(g.fov_visible(1).contains(&g.index(1, 1)));
        assert!(!g.fov_visible(1).contains(&g.index(13, 5)));
    }

    #[test]
    fn index_and_row_col_round_trip() {
        let g = PatchGrid::default();
        for i in 0..g.len() {
            let (r, c) = g.row_col(i);
            assert_eq!(g.index(r, c), i);
        }
        assert_eq!(g.row_col(15), (1, 1));
        assert_eq!(g.patch_of_pixel(223, 223), 195);
    }

    #[test]
    fn aligned_48px_footprint_is_3x3_patches() {
        let g = PatchGrid::default();
        let f = g.footprint(24 + 32, 24 + 32, 48);
        assert_eq!(f.len(), 9);
        assert!(f.contains(&g.index(2, 2)) && f.contains(&g.index(4, 4)));
        // At the top-left corner the window slides inward and keeps its 3x3 patches; at the
        // bottom-right it is clipped.
        assert_eq!(g.footprint(0, 0, 48).len(), 9);
        assert_eq!(footprint_window(0, 0, 48, 224, 224), (0, 0, 48, 48));
        assert_eq!(g.footprint(223, 223, 48).len(), 4);
        assert_eq!(
            footprint_window(223, 223, 48, 224, 224),
            (199, 199, 224, 224)
        );
    }

    #[test]
    fn slots_are_the_colour_channels_and_invert() {
        for c in Class::ALL {
            assert_eq!(c.rgb()[c.slot()], 255, "{c:?}");
            assert_eq!(Class::from_slot(c.slot()), Some(c));
        }
        assert_eq!(Class::from_slot(3), None);
    }

    #[test]
    fn nearest_colour_labels() {
        assert_eq!(Class::nearest([10, 240, 3]), Class::Free);
        assert_eq!(Class::nearest([200, 30, 30]), Class::Occupied);
        assert_eq!(Class::nearest([0, 0, 180]), Class::Outside);
        let m = ClassMap::filled(2, 2, Class::Occupied);
        assert_eq!(ClassMap::from_rgb_nearest(&m.to_rgb()), m);
        assert_eq!(m.counts(), [0, 4, 0]);
    }
}
