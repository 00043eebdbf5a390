//! From a map image to native-resolution classes, on top of map_server's pixel rule (which
//! the server's own reader applies, see `super`): the exterior conventions the maps use, and
//! the marks a robot could not have seen.
//!
//! - Black exterior (levinelobby, columbia; more than half the border occupied): the occupied
//!   component(s) touching the border become outside, then a [`BLACK_RIM_PX`]-cell rim of that
//!   outside next to free space is re-marked as wall.
//! - White exterior (drawn plans; more than half the border free): the IPA recipe inside a
//!   footprint (drawn plans always, whatever their border shows). The footprint's walls are the occupied marks in components of at least
//!   [`MIN_MARK_M2`] (so labels and dimension lines of a drawing do not count); the exterior is
//!   the union of disks of radius [`DRAWN_SEAL_M`] that reach the border without touching a
//!   wall (a disk cannot pass a door or window gap narrower than its diameter, which is how
//!   drawn walls with gaps still enclose the building); footprint components under
//!   [`MIN_FOOTPRINT_M2`] are dropped. White inside the footprint is free and the IPA recipe
//!   (walls = dark within 0.2 m of free, enclosed dark blobs under 4 m² = obstacles, other dark
//!   = outside) does the rest.
//! - Stray marks (text such as a date drawn in wall pixels, black squares in a scan's image
//!   corners, a drawing's title and legend): a robot sees an obstacle from free space, so an occupied component with no free
//!   pixel within [`STRAY_MARK_M`] is not an obstacle it saw, and becomes outside.

use super::super::ipa::{classify_free_mask, THICK_WALL_CORE_M};
use super::super::morph::{border_pixels, components, edt_sq, flood_from_border};
use mapmae::grid::{Class, ClassMap};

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
/// Farthest (m) an occupied mark on a scan may lie from free space and still be an obstacle
/// the robot saw.
pub const STRAY_MARK_M: f64 = 1.0;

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
/// module docs). `classes` gives the occupied marks, `white` the floor (white paper, and the
/// grey fill of shaded rooms); sizes are in metres at `resolution` m/px.
pub fn classify_drawn(classes: &ClassMap, white: &[bool], resolution: f64) -> ClassMap {
    classify_drawn_with(classes, white, resolution, DRAWN_SEAL_M)
}

/// [`classify_drawn`] with an explicit seal radius (m).
pub fn classify_drawn_with(
    classes: &ClassMap,
    white: &[bool],
    resolution: f64,
    seal_m: f64,
) -> ClassMap {
    let (w, h) = (classes.width, classes.height);
    let px2 = resolution * resolution;
    // Footprint walls: the occupied marks in components big enough to be walls, so the
    // dimension lines and the labels (small blobs) of a drawing do not enclose white margin.
    let occupied: Vec<bool> = classes.data.iter().map(|&c| c == Class::Occupied).collect();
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
            white[i] && l > 0 && fcomps[l as usize - 1].size as f64 >= min_fp
        })
        .collect();
    classify_free_mask(
        &free,
        w,
        h,
        DRAWN_WALL_M / resolution,
        (DRAWN_OBSTACLE_M2 / px2) as usize,
        (THICK_WALL_CORE_M / resolution).round() as usize,
    )
}

/// Stray marks (see the module docs): occupied components with no free pixel within
/// `reach_px` become outside.
pub fn drop_stray_marks(map: &mut ClassMap, reach_px: f64) {
    let (w, h) = (map.width, map.height);
    let free: Vec<bool> = map.data.iter().map(|&c| c == Class::Free).collect();
    if !free.iter().any(|&f| f) {
        return;
    }
    let d2 = edt_sq(&free, w, h);
    let occupied: Vec<bool> = map.data.iter().map(|&c| c == Class::Occupied).collect();
    let (labels, comps) = components(&occupied, w, h, true);
    let mut nearest = vec![f64::INFINITY; comps.len()];
    for (&l, &d) in labels.iter().zip(&d2) {
        if l > 0 {
            let n = &mut nearest[l as usize - 1];
            *n = n.min(d);
        }
    }
    let reach2 = reach_px * reach_px;
    for (c, &l) in map.data.iter_mut().zip(&labels) {
        if l > 0 && nearest[l as usize - 1] > reach2 {
            *c = Class::Outside;
        }
    }
}

/// How a map image was made, for [`finish`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Made {
    /// A robot's (or a simulator's) scan.
    Scan,
    /// A drawing. `outline`: the building's outer walls are on it, so the drawn recipe finds
    /// its footprint; a plan cut out of a larger building has none, and is read as it is.
    Drawn { outline: bool },
}

/// A scan's classes after its exterior convention and the stray-mark rule; a drawn plan's by
/// the drawn recipe whatever its border shows (a scanned page's dark edges, a title block or a
/// grey margin can hide the paper there).
pub fn finish(mut classes: ClassMap, resolution: f64, made: Made) -> ClassMap {
    let white: Vec<bool> = classes.data.iter().map(|&c| c == Class::Free).collect();
    classes = match (made, detect_exterior(&classes)) {
        (Made::Drawn { outline: false }, _) => classes,
        (Made::Drawn { outline: true }, _) | (Made::Scan, Exterior::White) => {
            classify_drawn(&classes, &white, resolution)
        }
        (Made::Scan, Exterior::Black) => {
            open_black_exterior(&mut classes, BLACK_RIM_PX);
            classes
        }
        (Made::Scan, Exterior::Unknown) => classes,
    };
    // Titles, legends and specks in a drawing's margin are stray marks too.
    drop_stray_marks(&mut classes, STRAY_MARK_M / resolution);
    classes
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stray_marks_far_from_free_space_become_outside() {
        // A free room with its wall, plus a 2x2 mark 12 px from the room in unknown space.
        let mut m = ClassMap::filled(30, 20, Class::Outside);
        for y in 2..10 {
            for x in 2..10 {
                m.set(
                    x,
                    y,
                    if x == 2 || y == 2 {
                        Class::Occupied
                    } else {
                        Class::Free
                    },
                );
            }
        }
        for (x, y) in [(22, 14), (23, 14), (22, 15), (23, 15)] {
            m.set(x, y, Class::Occupied);
        }
        let mut kept = m.clone();
        drop_stray_marks(&mut kept, 20.0);
        assert_eq!(kept, m, "within reach: kept");
        drop_stray_marks(&mut m, 5.0);
        assert_eq!(m.get(22, 14), Class::Outside);
        assert_eq!(
            m.get(2, 5),
            Class::Occupied,
            "the wall next to free space stays"
        );
    }
}
