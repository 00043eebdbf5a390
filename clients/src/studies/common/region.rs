//! Connected free space of a true map: start cells and far-apart goals must be reachable in
//! the truth, and a map whose free space falls apart strands its robots.

use mapmae::grid::{Class, ClassMap};
use mapmae::planning::cell::{offset, MOVES};
use mapmae::planning::sim::move_blocker;
use mapmae::planning::Cell;

/// The 8 neighbours of a cell a robot may step to on the truth: the moves
/// [`move_blocker`] lets through.
fn free_moves(map: &ClassMap, c: Cell) -> impl Iterator<Item = Cell> + '_ {
    MOVES.iter().filter_map(move |&d| {
        offset(c, d, map.width, map.height).filter(|&n| move_blocker(map, c, n).is_none())
    })
}

/// The cells of the largest connected free region of `map` (robot moves, see above), sorted
/// row-major; empty when the map has no free cell.
pub fn largest_free_region(map: &ClassMap) -> Vec<Cell> {
    let (w, h) = (map.width, map.height);
    let mut seen = vec![false; map.data.len()];
    let mut best: Vec<Cell> = Vec::new();
    for start in 0..map.data.len().min(w * h) {
        if seen[start] || map.data[start] != Class::Free {
            continue;
        }
        seen[start] = true;
        let mut region = vec![Cell::new(start % w, start / w)];
        let mut head = 0;
        while head < region.len() {
            let c = region[head];
            head += 1;
            for n in free_moves(map, c) {
                let i = n.y * w + n.x;
                if !seen[i] {
                    seen[i] = true;
                    region.push(n);
                }
            }
        }
        if region.len() > best.len() {
            best = region;
        }
    }
    best.sort_by_key(|c| (c.y, c.x));
    best
}

/// Size of the largest connected free region and its share of all free pixels (1 for a map
/// without free pixels): a map whose free space falls apart (closed doors) strands its robots.
pub fn free_connectivity(map: &ClassMap) -> (usize, f64) {
    let free = map.data.iter().filter(|&&c| c == Class::Free).count();
    let largest = largest_free_region(map).len();
    (
        largest,
        if free == 0 {
            1.0
        } else {
            largest as f64 / free as f64
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn largest_region_respects_walls_and_corners() {
        // Two free areas split by a wall; the diagonal gap at the wall's end is a corner cut.
        let mut m = ClassMap::filled(10, 6, Class::Free);
        for y in 0..6 {
            m.set(3, y, Class::Occupied);
        }
        m.set(3, 5, Class::Free);
        m.set(4, 5, Class::Occupied);
        m.set(2, 4, Class::Occupied);
        // (3,5) joins the left region through (2,5); its diagonal to (4,4) would cut the wall
        // corner at (3,4), so the left (18 cells) and right (35 cells) regions stay apart.
        let r = largest_free_region(&m);
        assert!(r.iter().all(|c| c.x >= 4), "{r:?}");
        assert_eq!(r.len(), 6 * 6 - 1);
        assert!(largest_free_region(&ClassMap::filled(4, 4, Class::Outside)).is_empty());
        let (n, share) = free_connectivity(&m);
        assert_eq!(n, 35);
        assert!((share - 35.0 / 53.0).abs() < 1e-12);
    }
}
