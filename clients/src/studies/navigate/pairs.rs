//! Start-goal pairs: far apart, reachable in the truth, and the maps they are drawn on.

use crate::dataset::MapSample;
use mapmae::grid::ClassMap;
use mapmae::planning::{path_costs_from, Cell, Costmap, CostmapParams};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::studies::common::largest_free_region;
use crate::studies::StudyError;

/// A start, a goal and the length of the shortest route between them in the truth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pair {
    pub start: Cell,
    pub goal: Cell,
    pub optimal: f64,
}

/// The `n` maps with the largest connected free region (ties by id).
pub fn largest_maps(maps: &[MapSample], n: usize) -> Vec<MapSample> {
    let mut sized: Vec<(usize, &MapSample)> = maps
        .iter()
        .map(|m| (largest_free_region(&m.map).len(), m))
        .collect();
    sized.sort_by(|a, b| b.0.cmp(&a.0).then_with(|| a.1.id.cmp(&b.1.id)));
    sized.into_iter().take(n).map(|(_, m)| m.clone()).collect()
}

/// A far-apart pair (see the module docs), deterministic for `seed`.
pub fn pick_pair(truth: &ClassMap, seed: u64, min_distance: f64) -> Result<Pair, StudyError> {
    let region = largest_free_region(truth);
    if region.len() < 2 {
        return Err(StudyError::invalid(
            "the map has no free region to navigate",
        ));
    }
    let costmap = Costmap::from_observed(
        truth,
        &CostmapParams {
            inflation_radius: 0.0,
            ..CostmapParams::default()
        },
    )?;
    let w = truth.width;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for _ in 0..64 {
        let start = region[rng.random_range(0..region.len())];
        // Free cells cost nothing extra without inflation, so path costs are lengths.
        let len = path_costs_from(&costmap, start)?;
        let at = |c: &Cell| len[c.y * w + c.x];
        let far = region
            .iter()
            .map(at)
            .filter(|d| d.is_finite())
            .fold(0.0, f64::max);
        let bar = (0.7 * far).max(min_distance);
        let goals: Vec<Cell> = region
            .iter()
            .copied()
            .filter(|c| at(c).is_finite() && at(c) >= bar)
            .collect();
        if !goals.is_empty() {
            let goal = goals[rng.random_range(0..goals.len())];
            return Ok(Pair {
                start,
                goal,
                optimal: at(&goal),
            });
        }
    }
    Err(StudyError::invalid(format!(
        "no start-goal pair at least {min_distance} px apart"
    )))
}

#[cfg(test)]
mod tests {
    use super::*;
    use mapmae::grid::Class;

    fn corridor_world() -> ClassMap {
        let mut m = ClassMap::filled(120, 60, Class::Outside);
        for y in 5..55 {
            for x in 5..115 {
                m.set(x, y, Class::Free);
            }
        }
        // A wall with a gap at the bottom.
        for y in 5..45 {
            m.set(60, y, Class::Occupied);
        }
        m
    }

    #[test]
    fn pairs_are_far_apart_reachable_and_seeded() {
        let m = corridor_world();
        for seed in 0..10 {
            let p = pick_pair(&m, seed, 40.0).unwrap();
            assert_eq!(p, pick_pair(&m, seed, 40.0).unwrap());
            assert_eq!(m.get(p.start.x, p.start.y), Class::Free);
            assert_eq!(m.get(p.goal.x, p.goal.y), Class::Free);
            // Geodesic length is at least the straight-line distance, and at least the bar.
            assert!(p.optimal + 1e-9 >= p.start.dist(p.goal), "{p:?}");
            assert!(p.optimal >= 40.0);
        }
        assert!(pick_pair(&m, 0, 1e6).is_err());
        assert!(pick_pair(&ClassMap::filled(9, 9, Class::Occupied), 0, 1.0).is_err());
    }

    #[test]
    fn largest_maps_rank_by_free_region() {
        let sample = |id: &str, free: usize| {
            let mut m = ClassMap::filled(20, 20, Class::Occupied);
            for i in 0..free {
                m.set(i % 20, i / 20, Class::Free);
            }
            MapSample {
                id: id.into(),
                source: crate::dataset::Source::Generated,
                building: id.into(),
                licence: crate::dataset::Licence::Generated,
                map: m,
            }
        };
        let maps = [sample("a", 40), sample("b", 200), sample("c", 100)];
        let ids: Vec<String> = largest_maps(&maps, 2).into_iter().map(|m| m.id).collect();
        assert_eq!(ids, ["b", "c"]);
    }
}
