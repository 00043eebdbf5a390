//! Flips and quarter turns, scale and wall-thickness jitter. A top-down map has no preferred
//! orientation (north is wherever the robot's SLAM put it), so the eight symmetries of the
//! square are free extra training maps; and maps come at many scales and wall widths (a 3 px
//! rasterised plan wall, a 1-2 px SLAM wall, a thick drawn one), which a model that saw one
//! scale and one width does not transfer across.

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::dataset::resample_priority;
use mapmae::grid::{Class, ClassMap};

/// One of the eight symmetries of the square: `turns` quarter turns clockwise, then a
/// left-right mirror when `mirror`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Dihedral {
    pub turns: u8,
    pub mirror: bool,
}

impl Dihedral {
    pub const IDENTITY: Dihedral = Dihedral {
        turns: 0,
        mirror: false,
    };

    /// All eight, indexed `0..8` (index = turns + 4 * mirror).
    pub fn from_index(i: u8) -> Dihedral {
        Dihedral {
            turns: i % 4,
            mirror: (i / 4) % 2 == 1,
        }
    }

    /// The transformed map; width and height swap after an odd number of turns.
    pub fn apply(&self, map: &ClassMap) -> ClassMap {
        let mut out = map.clone();
        for _ in 0..self.turns % 4 {
            out = rotate_cw(&out);
        }
        if self.mirror {
            out = mirror(&out);
        }
        out
    }
}

/// Random zoom and wall thickening, applied per draw after the symmetry.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Jitter {
    /// Zoom factor drawn uniformly from `[1 - scale, 1 + scale]` (0: off). Above 1 a random
    /// crop is enlarged to the full size; below 1 the map is shrunk by class-priority pooling
    /// and placed at a random spot on an outside canvas, as a map's edge looks to the model.
    pub scale: f64,
    /// Probability that walls are thickened by one pixel on every side.
    pub thicken: f64,
    /// Probability that the map is translated by up to half its side on each axis, the
    /// uncovered part outside. Why: plans are drawn centred on an outside margin, so without
    /// it a model learns that the hidden border ring is outside, which is wrong on every crop
    /// of a larger building (SLAM windows, campus plans) where the ring continues the rooms.
    #[serde(default)]
    pub shift: f64,
    /// Probability that a random window of 1/2 to 4/5 of the side is enlarged to the full map:
    /// a crop whose edges run through the building on every side, as a robot's map window
    /// does. A shift leaves an outside margin on the side it moves away from; a crop leaves
    /// none, so the border ring is outside only where the map says so.
    #[serde(default)]
    pub crop: f64,
}

impl Jitter {
    pub fn is_off(&self) -> bool {
        self.scale == 0.0 && self.thicken == 0.0 && self.shift == 0.0 && self.crop == 0.0
    }

    pub fn validate(&self) -> Result<(), String> {
        if !(0.0..0.9).contains(&self.scale) {
            return Err(format!("scale jitter {} is not in [0, 0.9)", self.scale));
        }
        if !(0.0..=1.0).contains(&self.thicken) {
            return Err(format!(
                "thicken probability {} is not in [0, 1]",
                self.thicken
            ));
        }
        if !(0.0..=1.0).contains(&self.shift) {
            return Err(format!("shift probability {} is not in [0, 1]", self.shift));
        }
        if !(0.0..=1.0).contains(&self.crop) {
            return Err(format!("crop probability {} is not in [0, 1]", self.crop));
        }
        Ok(())
    }

    /// The jittered map, same size as `map` (which must be square). Draws nothing from `rng`
    /// when off, so runs without jitter keep their batches.
    pub fn apply<R: Rng>(&self, map: &ClassMap, rng: &mut R) -> Result<ClassMap, String> {
        let mut out = map.clone();
        if self.scale > 0.0 {
            let z = rng.random_range(1.0 - self.scale..=1.0 + self.scale);
            out = zoom(&out, z, rng)?;
        }
        if self.crop > 0.0 && rng.random_bool(self.crop) {
            out = zoom(&out, rng.random_range(1.25..=2.0), rng)?;
        }
        if self.thicken > 0.0 && rng.random_bool(self.thicken) {
            out = thicken(&out);
        }
        if self.shift > 0.0 && rng.random_bool(self.shift) {
            let half = (out.width / 2) as i64;
            let (dx, dy) = (
                rng.random_range(-half..=half),
                rng.random_range(-half..=half),
            );
            out = translate(&out, dx, dy);
        }
        Ok(out)
    }
}

/// The map moved by (dx, dy) pixels; what moves out is dropped, what is uncovered is outside.
fn translate(map: &ClassMap, dx: i64, dy: i64) -> ClassMap {
    let (w, h) = (map.width as i64, map.height as i64);
    let mut out = ClassMap::filled(map.width, map.height, Class::Outside);
    for y in 0..h {
        let sy = y - dy;
        if !(0..h).contains(&sy) {
            continue;
        }
        for x in 0..w {
            let sx = x - dx;
            if (0..w).contains(&sx) {
                out.data[(y * w + x) as usize] = map.data[(sy * w + sx) as usize];
            }
        }
    }
    out
}

/// Zooms a square map by `z` about a random centre, keeping its size.
fn zoom<R: Rng>(map: &ClassMap, z: f64, rng: &mut R) -> Result<ClassMap, String> {
    let n = map.width;
    if map.height != n {
        return Err(format!("zoom needs a square map, not {}x{}", n, map.height));
    }
    let side = ((n as f64 / z).round() as usize).clamp(1, 4 * n);
    if side == n {
        return Ok(map.clone());
    }
    if side < n {
        let (x0, y0) = (
            rng.random_range(0..=n - side),
            rng.random_range(0..=n - side),
        );
        let mut crop = ClassMap::filled(side, side, Class::Outside);
        for y in 0..side {
            let row = (y0 + y) * n + x0;
            crop.data[y * side..(y + 1) * side].copy_from_slice(&map.data[row..row + side]);
        }
        return resample_priority(&crop, n, n).map_err(|e| e.to_string());
    }
    let small_side = (n * n / side).max(1);
    let small = resample_priority(map, small_side, small_side).map_err(|e| e.to_string())?;
    let mut out = ClassMap::filled(n, n, Class::Outside);
    let (x0, y0) = (
        rng.random_range(0..=n - small_side),
        rng.random_range(0..=n - small_side),
    );
    for y in 0..small_side {
        let row = (y0 + y) * n + x0;
        out.data[row..row + small_side]
            .copy_from_slice(&small.data[y * small_side..(y + 1) * small_side]);
    }
    Ok(out)
}

/// Every pixel next to a wall (4-neighbourhood) becomes wall.
fn thicken(map: &ClassMap) -> ClassMap {
    let (w, h) = (map.width, map.height);
    let mut out = map.clone();
    for y in 0..h {
        for x in 0..w {
            if map.data[y * w + x] != Class::Occupied {
                continue;
            }
            if x > 0 {
                out.data[y * w + x - 1] = Class::Occupied;
            }
            if x + 1 < w {
                out.data[y * w + x + 1] = Class::Occupied;
            }
            if y > 0 {
                out.data[(y - 1) * w + x] = Class::Occupied;
            }
            if y + 1 < h {
                out.data[(y + 1) * w + x] = Class::Occupied;
            }
        }
    }
    out
}

fn rotate_cw(map: &ClassMap) -> ClassMap {
    let (w, h) = (map.width, map.height);
    // Output is h wide, w high: out(x', y') = in(y', h - 1 - x').
    let mut data = Vec::with_capacity(map.data.len());
    for y in 0..w {
        for x in 0..h {
            data.push(map.data[(h - 1 - x) * w + y]);
        }
    }
    ClassMap {
        width: h,
        height: w,
        data,
    }
}

fn mirror(map: &ClassMap) -> ClassMap {
    let mut out = map.clone();
    for row in out.data.chunks_mut(map.width.max(1)) {
        row.reverse();
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use mapmae::grid::Class;

    fn marked() -> ClassMap {
        // 3 wide, 2 high: occupied at (0, 0) top-left, outside at (2, 1) bottom-right.
        let mut m = ClassMap::filled(3, 2, Class::Free);
        m.set(0, 0, Class::Occupied);
        m.set(2, 1, Class::Outside);
        m
    }

    #[test]
    fn quarter_turn_moves_the_top_left_to_the_top_right() {
        let r = Dihedral::from_index(1).apply(&marked());
        assert_eq!((r.width, r.height), (2, 3));
        assert_eq!(r.get(1, 0), Class::Occupied);
        assert_eq!(r.get(0, 2), Class::Outside);
        assert_eq!(r.counts(), marked().counts());
    }

    #[test]
    fn mirror_and_four_turns() {
        let m = Dihedral {
            turns: 0,
            mirror: true,
        }
        .apply(&marked());
        assert_eq!(m.get(2, 0), Class::Occupied);
        assert_eq!(m.get(0, 1), Class::Outside);
        let full = Dihedral {
            turns: 2,
            mirror: false,
        }
        .apply(
            &Dihedral {
                turns: 2,
                mirror: false,
            }
            .apply(&marked()),
        );
        assert_eq!(full, marked());
    }

    #[test]
    fn jitter_zooms_and_thickens_and_is_seeded() {
        use rand::SeedableRng;
        use rand_chacha::ChaCha8Rng;
        // A 1 px wall across the middle of a free 64 px map.
        let mut m = ClassMap::filled(64, 64, Class::Free);
        for x in 0..64 {
            m.set(x, 32, Class::Occupied);
        }
        let thick = Jitter {
            scale: 0.0,
            thicken: 1.0,
            ..Jitter::default()
        };
        let t = thick.apply(&m, &mut ChaCha8Rng::seed_from_u64(0)).unwrap();
        assert_eq!(t.counts()[Class::Occupied as usize], 3 * 64);
        let z = Jitter {
            scale: 0.5,
            thicken: 0.0,
            ..Jitter::default()
        };
        let mut saw_outside = false;
        let mut saw_thin_crop = false;
        for seed in 0..40 {
            let a = z.apply(&m, &mut ChaCha8Rng::seed_from_u64(seed)).unwrap();
            assert_eq!((a.width, a.height), (64, 64));
            assert_eq!(
                a,
                z.apply(&m, &mut ChaCha8Rng::seed_from_u64(seed)).unwrap()
            );
            // Shrinking pads with outside; enlarging a crop makes the wall wider or cuts it out.
            saw_outside |= a.counts()[Class::Outside as usize] > 0;
            saw_thin_crop |= a.counts()[Class::Outside as usize] == 0
                && a.counts()[Class::Occupied as usize] != 64;
        }
        assert!(saw_outside && saw_thin_crop);
        assert!(Jitter {
            scale: 1.0,
            thicken: 0.0,
            ..Jitter::default()
        }
        .validate()
        .is_err());
        assert!(Jitter::default().is_off());
    }

    #[test]
    fn shifts_move_the_map_and_uncover_outside() {
        use rand::SeedableRng;
        use rand_chacha::ChaCha8Rng;
        let mut m = ClassMap::filled(8, 8, Class::Free);
        m.set(2, 3, Class::Occupied);
        let t = translate(&m, 3, -2);
        assert_eq!(t.get(5, 1), Class::Occupied);
        assert_eq!(t.counts()[Class::Occupied as usize], 1);
        // Columns 0-2 and rows 6-7 are uncovered.
        assert_eq!(t.counts()[Class::Outside as usize], 3 * 8 + 2 * 5);
        assert_eq!(translate(&m, 0, 0), m);
        let always = Jitter {
            shift: 1.0,
            ..Jitter::default()
        };
        let moved = (0..20)
            .filter(|&s| always.apply(&m, &mut ChaCha8Rng::seed_from_u64(s)).unwrap() != m)
            .count();
        assert!(moved >= 18, "{moved} of 20 moved");
        assert!(Jitter {
            shift: 1.5,
            ..Jitter::default()
        }
        .validate()
        .is_err());
    }

    #[test]
    fn crops_leave_no_outside_margin() {
        use rand::SeedableRng;
        use rand_chacha::ChaCha8Rng;
        // A building that fills the map: free with a wall every 8 px.
        let mut m = ClassMap::filled(64, 64, Class::Free);
        for y in (0..64).step_by(8) {
            for x in 0..64 {
                m.set(x, y, Class::Occupied);
            }
        }
        let crop = Jitter {
            crop: 1.0,
            ..Jitter::default()
        };
        for seed in 0..10 {
            let c = crop
                .apply(&m, &mut ChaCha8Rng::seed_from_u64(seed))
                .unwrap();
            assert_eq!((c.width, c.height), (64, 64));
            assert_eq!(c.counts()[Class::Outside as usize], 0, "seed {seed}");
            // Enlarged 1.25-2x: the walls run 10-16 px apart instead of 8 (give or take a pixel).
            let walls: Vec<usize> = (1..64)
                .filter(|&y| c.get(0, y) == Class::Occupied && c.get(0, y - 1) != Class::Occupied)
                .collect();
            let gaps: Vec<usize> = walls.windows(2).map(|w| w[1] - w[0]).collect();
            assert!(
                !gaps.is_empty() && gaps.iter().all(|&g| (9..=17).contains(&g)),
                "seed {seed}: wall gaps {gaps:?}"
            );
        }
        assert!(!crop.is_off());
        assert!(Jitter {
            crop: -0.1,
            ..Jitter::default()
        }
        .validate()
        .is_err());
    }

    #[test]
    fn the_eight_symmetries_are_distinct_on_an_asymmetric_map() {
        let mut m = ClassMap::filled(4, 4, Class::Free);
        m.set(1, 0, Class::Occupied);
        let all: Vec<ClassMap> = (0..8).map(|i| Dihedral::from_index(i).apply(&m)).collect();
        for i in 0..8 {
            for j in i + 1..8 {
                assert_ne!(all[i], all[j], "symmetries {i} and {j} coincide");
            }
        }
        assert_eq!(all[0], m);
    }
}
