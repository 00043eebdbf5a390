//! Which maps suit the study, and where a team starts on one.

use mapmae::grid::ClassMap;
use mapmae::planning::{scanline_starts, Cell, ExploreAlgorithm, Motion};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::ExploreConfig;
use crate::studies::common::{free_connectivity, largest_free_region};
use crate::studies::StudyError;

/// Whether a map suits the study: a free region of at least `min_free` pixels holding at least
/// `min_connected` of the free space (ground robots); aerial robots fly between regions, so for
/// them only the size counts.
pub fn usable(map: &ClassMap, cfg: &ExploreConfig) -> bool {
    let (largest, share) = free_connectivity(map);
    let connected = cfg.sim.motion == Motion::Aerial || share >= cfg.min_connected;
    largest >= cfg.min_free.max(cfg.robots) && connected
}

/// Aerial starts (the paper's): `robots` distinct cells drawn uniformly from the whole map,
/// over walls and outside alike, except that Lawnmower robots start at the start of their
/// scanlines ([`scanline_starts`]).
pub fn aerial_starts(
    truth: &ClassMap,
    robots: usize,
    footprint: usize,
    algorithm: ExploreAlgorithm,
    seed: u64,
) -> Result<Vec<Cell>, StudyError> {
    let (w, h) = (truth.width, truth.height);
    if robots == 0 || robots > w * h {
        return Err(StudyError::invalid(format!(
            "cannot place {robots} robots on a {w}x{h} map"
        )));
    }
    if algorithm == ExploreAlgorithm::Lawnmower {
        return Ok(scanline_starts(w, h, robots, footprint)?);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out: Vec<Cell> = Vec::with_capacity(robots);
    while out.len() < robots {
        let c = Cell::new(rng.random_range(0..w), rng.random_range(0..h));
        if !out.contains(&c) {
            out.push(c);
        }
    }
    Ok(out)
}

/// Seeded start cells (see the module docs), all in the largest free region.
pub fn start_cells(truth: &ClassMap, robots: usize, seed: u64) -> Result<Vec<Cell>, StudyError> {
    let region = largest_free_region(truth);
    if robots == 0 || region.len() < robots {
        return Err(StudyError::invalid(format!(
            "cannot place {robots} robots in a free region of {} cells",
            region.len()
        )));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let base = region[rng.random_range(0..region.len())];
    let near = |c: &Cell| c.x.abs_diff(base.x).max(c.y.abs_diff(base.y));
    let mut others: Vec<Cell> = region
        .iter()
        .copied()
        .filter(|c| *c != base && near(c) <= 16)
        .collect();
    others.shuffle(&mut rng);
    if others.len() < robots - 1 {
        // A cramped spot: fall back to the free cells nearest the base.
        others = region.iter().copied().filter(|c| *c != base).collect();
        others.sort_by_key(|c| (near(c), c.y, c.x));
    }
    let mut out = vec![base];
    out.extend(others.into_iter().take(robots - 1));
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use mapmae::grid::Class;

    #[test]
    fn starts_are_distinct_free_close_and_seeded() {
        let mut m = ClassMap::filled(60, 60, Class::Outside);
        for y in 5..55 {
            for x in 5..55 {
                m.set(x, y, Class::Free);
            }
        }
        for seed in 0..20 {
            let s = start_cells(&m, 3, seed).unwrap();
            assert_eq!(s, start_cells(&m, 3, seed).unwrap());
            assert_eq!(s.len(), 3);
            assert!(s.iter().all(|c| m.get(c.x, c.y) == Class::Free));
            assert!(s[0] != s[1] && s[1] != s[2] && s[0] != s[2]);
            assert!(s
                .iter()
                .all(|c| c.x.abs_diff(s[0].x) <= 16 && c.y.abs_diff(s[0].y) <= 16));
        }
        assert_ne!(
            start_cells(&m, 3, 1).unwrap(),
            start_cells(&m, 3, 2).unwrap()
        );
        // A 2-cell room still takes 2 robots, never 3.
        let mut tiny = ClassMap::filled(5, 5, Class::Occupied);
        tiny.set(1, 1, Class::Free);
        tiny.set(2, 1, Class::Free);
        assert_eq!(start_cells(&tiny, 2, 0).unwrap().len(), 2);
        assert!(start_cells(&tiny, 3, 0).is_err());
    }

    #[test]
    fn aerial_starts_are_random_anywhere_but_lawnmower_starts_at_its_scanlines() {
        let walls = ClassMap::filled(224, 224, Class::Occupied);
        let k = ExploreAlgorithm::KMeansU;
        let s = aerial_starts(&walls, 3, 48, k, 7).unwrap();
        assert_eq!(s, aerial_starts(&walls, 3, 48, k, 7).unwrap());
        assert_ne!(s, aerial_starts(&walls, 3, 48, k, 8).unwrap());
        assert!(s[0] != s[1] && s[1] != s[2] && s[0] != s[2]);
        // Spread over the map, not deployed together: 20 seeds reach every quadrant.
        let mut quadrants = [false; 4];
        for seed in 0..20 {
            for c in aerial_starts(&walls, 3, 48, k, seed).unwrap() {
                quadrants[usize::from(c.x >= 112) + 2 * usize::from(c.y >= 112)] = true;
            }
        }
        assert_eq!(quadrants, [true; 4]);
        // Lawnmower: the first waypoint of each robot's strip, whatever the seed.
        let lm = ExploreAlgorithm::Lawnmower;
        let expect = vec![Cell::new(23, 23), Cell::new(98, 23), Cell::new(172, 23)];
        for seed in 0..3 {
            assert_eq!(aerial_starts(&walls, 3, 48, lm, seed).unwrap(), expect);
        }
        assert!(aerial_starts(&walls, 0, 48, k, 0).is_err());
    }
}
