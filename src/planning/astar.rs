//! A* on a [`Costmap`]: 8-connected, no corner cutting, octile heuristic.
//!
//! A diagonal move needs both orthogonal cells it squeezes between to be passable, so a path never
//! slips through the corner where two walls meet. Entering cell `c` by a step of length `l`
//! (1 or sqrt 2) costs `l * (1 + factor(c))`; with factors >= 0 the octile distance is admissible
//! and consistent, so the first time the goal is popped its cost is optimal.
//!
//! Endpoints: start and goal may be any cell that was not *observed* occupied or outside. They
//! are exempt from the passability test (a robot pressed against a wall sits on an inscribed cell
//! and must still be able to leave; a goal in unknown or predicted-occupied space can still be
//! asked for). Every other cell on the path is passable.

use super::cell::{octile_len, route_len, Cell, DIAGONAL};
use super::costmap::Costmap;
use super::error::PlanError;
use serde::{Deserialize, Serialize};
use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// A planned route from its first cell (the start) to its last (the goal).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Path {
    pub cells: Vec<Cell>,
    /// Total cost under the costmap: sum of `step * (1 + factor)`.
    pub cost: f64,
}

impl Path {
    /// Geometric length in pixels (sum of 1 and sqrt 2 steps).
    pub fn length(&self) -> f64 {
        route_len(&self.cells)
    }

    pub fn start(&self) -> Option<Cell> {
        self.cells.first().copied()
    }

    pub fn goal(&self) -> Option<Cell> {
        self.cells.last().copied()
    }
}

#[derive(PartialEq)]
struct Node {
    f: f64,
    g: f64,
    idx: usize,
}

impl Eq for Node {}

impl Ord for Node {
    fn cmp(&self, other: &Self) -> Ordering {
        // Min-heap on f; among equal f prefer the deeper node (larger g), which reaches the goal
        // with fewer expansions on open ground.
        other
            .f
            .total_cmp(&self.f)
            .then_with(|| other.idx.cmp(&self.idx))
    }
}

impl PartialOrd for Node {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

/// Checks endpoints the way every planner entry point does.
pub(crate) fn check_endpoints(costmap: &Costmap, start: Cell, goal: Cell) -> Result<(), PlanError> {
    let (w, h) = (costmap.width(), costmap.height());
    start.check("start", w, h)?;
    goal.check("goal", w, h)?;
    if costmap.is_observed_lethal(start) {
        return Err(PlanError::StartBlocked(start));
    }
    if costmap.is_observed_lethal(goal) {
        return Err(PlanError::GoalBlocked(goal));
    }
    Ok(())
}

/// Cheapest path from `start` to `goal`, or [`PlanError::NoPath`].
pub fn astar(costmap: &Costmap, start: Cell, goal: Cell) -> Result<Path, PlanError> {
    check_endpoints(costmap, start, goal)?;
    let w = costmap.width();
    let (si, gi) = (start.index(w), goal.index(w));
    let mut through = costmap.passable_slice().to_vec();
    through[si] = true;
    through[gi] = true;
    let s = search(costmap, si, Some(gi), &through, &through)?;
    if !s.g[gi].is_finite() {
        return Err(PlanError::NoPath { start, goal });
    }
    let mut cells = vec![goal];
    let mut cur = gi;
    while cur != si {
        cur = s.parent[cur] as usize;
        cells.push(Cell::from_index(cur, w));
    }
    cells.reverse();
    Ok(Path {
        cells,
        cost: s.g[gi],
    })
}

/// Cost of the cheapest path from `start` to every cell (`INFINITY` where there is none), under
/// the same rules as [`astar`]: every cell but an observed-lethal one can be a goal, and a
/// non-passable cell is reached as a last cell but never passed through.
pub fn path_costs_from(costmap: &Costmap, start: Cell) -> Result<Vec<f64>, PlanError> {
    let w = costmap.width();
    start.check("start", w, costmap.height())?;
    if costmap.is_observed_lethal(start) {
        return Err(PlanError::StartBlocked(start));
    }
    let si = start.index(w);
    let mut through = costmap.passable_slice().to_vec();
    through[si] = true;
    let enter: Vec<bool> = (0..through.len())
        .map(|i| !costmap.is_observed_lethal(Cell::from_index(i, w)))
        .collect();
    Ok(search(costmap, si, None, &through, &enter)?.g)
}

struct Search {
    g: Vec<f64>,
    parent: Vec<u32>,
}

/// Best-first search from `si`: A* towards `goal` with the octile heuristic, or Dijkstra over the
/// whole map without one. Moves enter `enter` cells; only `through` cells are expanded, and a
/// diagonal needs both orthogonal cells in `through` (no corner cutting).
fn search(
    costmap: &Costmap,
    si: usize,
    goal: Option<usize>,
    through: &[bool],
    enter: &[bool],
) -> Result<Search, PlanError> {
    let (w, h) = (costmap.width(), costmap.height());
    let n = w * h;
    if n > u32::MAX as usize {
        return Err(PlanError::invalid("map too large to plan on"));
    }
    let factor = costmap.factor_slice();
    let mut g = vec![f64::INFINITY; n];
    let mut parent = vec![u32::MAX; n];
    let mut heap = BinaryHeap::new();
    let target = goal.map(|gi| ((gi % w) as f64, (gi / w) as f64));
    let heuristic = |i: usize| match target {
        Some((gx, gy)) => {
            let dx = ((i % w) as f64 - gx).abs();
            let dy = ((i / w) as f64 - gy).abs();
            octile_len(dx, dy)
        }
        None => 0.0,
    };
    g[si] = 0.0;
    heap.push(Node {
        f: heuristic(si),
        g: 0.0,
        idx: si,
    });
    while let Some(Node { g: gc, idx, .. }) = heap.pop() {
        // A stale entry: this cell was reached more cheaply after it was pushed.
        if gc > g[idx] {
            continue;
        }
        if Some(idx) == goal {
            break;
        }
        if !through[idx] {
            continue;
        }
        let (x, y) = (idx % w, idx / w);
        let left = x > 0;
        let right = x + 1 < w;
        let up = y > 0;
        let down = y + 1 < h;
        let mut relax = |ni: usize, step: f64| {
            if !enter[ni] {
                return;
            }
            let ng = gc + step * (1.0 + factor[ni] as f64);
            if ng < g[ni] {
                g[ni] = ng;
                parent[ni] = idx as u32;
                heap.push(Node {
                    f: ng + heuristic(ni),
                    g: ng,
                    idx: ni,
                });
            }
        };
        if right {
            relax(idx + 1, 1.0);
        }
        if left {
            relax(idx - 1, 1.0);
        }
        if down {
            relax(idx + w, 1.0);
        }
        if up {
            relax(idx - w, 1.0);
        }
        let r = right && through[idx + 1];
        let l = left && through[idx - 1];
        let d = down && through[idx + w];
        let u = up && through[idx - w];
        let diag = DIAGONAL;
        if r && d {
            relax(idx + w + 1, diag);
        }
        if r && u {
            relax(idx + 1 - w, diag);
        }
        if l && d {
            relax(idx + w - 1, diag);
        }
        if l && u {
            relax(idx - w - 1, diag);
        }
    }
    Ok(Search { g, parent })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{Class, ClassMap};
    use crate::planning::costmap::{CostmapInput, CostmapParams, UnknownPolicy};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn no_inflation() -> CostmapParams {
        CostmapParams {
            inflation_radius: 0.0,
            ..Default::default()
        }
    }

    /// Brute-force reference: Bellman-Ford style relaxation over all cells until nothing changes,
    /// with the move rules written out independently of the planner.
    fn reference_cost(cm: &Costmap, start: Cell, goal: Cell) -> Option<f64> {
        let (w, h) = (cm.width(), cm.height());
        let ok = |x: i64, y: i64| -> bool {
            if x < 0 || y < 0 || x >= w as i64 || y >= h as i64 {
                return false;
            }
            let c = Cell::new(x as usize, y as usize);
            c == start || c == goal || cm.is_passable(c)
        };
        let mut dist = vec![f64::INFINITY; w * h];
        dist[start.y * w + start.x] = 0.0;
        loop {
            let mut changed = false;
            for y in 0..h as i64 {
                for x in 0..w as i64 {
                    let here = dist[y as usize * w + x as usize];
                    if !here.is_finite() {
                        continue;
                    }
                    for dy in -1i64..=1 {
                        for dx in -1i64..=1 {
                            if dx == 0 && dy == 0 {
                                continue;
                            }
                            let (nx, ny) = (x + dx, y + dy);
                            if !ok(nx, ny) {
                                continue;
                            }
                            if dx != 0 && dy != 0 && (!ok(x + dx, y) || !ok(x, y + dy)) {
                                continue;
                            }
                            let f = cm.factor(Cell::new(nx as usize, ny as usize)).unwrap() as f64;
                            let step = if dx != 0 && dy != 0 { 2f64.sqrt() } else { 1.0 };
                            let nd = here + step * (1.0 + f);
                            let j = ny as usize * w + nx as usize;
                            if nd + 1e-12 < dist[j] {
                                dist[j] = nd;
                                changed = true;
                            }
                        }
                    }
                }
            }
            if !changed {
                break;
            }
        }
        let d = dist[goal.y * w + goal.x];
        d.is_finite().then_some(d)
    }

    fn check_path(cm: &Costmap, p: &Path, start: Cell, goal: Cell) {
        assert_eq!(p.start(), Some(start));
        assert_eq!(p.goal(), Some(goal));
        let mut cost = 0.0;
        for win in p.cells.windows(2) {
            let (a, b) = (win[0], win[1]);
            let (dx, dy) = (a.x.abs_diff(b.x), a.y.abs_diff(b.y));
            assert!(dx <= 1 && dy <= 1 && dx + dy > 0, "not a move: {a} -> {b}");
            if b != goal {
                assert!(cm.is_passable(b), "path enters blocked {b}");
            }
            if dx == 1 && dy == 1 {
                for c in [Cell::new(b.x, a.y), Cell::new(a.x, b.y)] {
                    assert!(
                        c == start || c == goal || cm.is_passable(c),
                        "corner cut at {c}"
                    );
                }
            }
            let step = if dx + dy == 2 { 2f64.sqrt() } else { 1.0 };
            cost += step * (1.0 + cm.factor(b).unwrap() as f64);
        }
        assert!((cost - p.cost).abs() < 1e-9, "{cost} vs {}", p.cost);
    }

    #[test]
    fn optimal_on_random_grids_against_brute_force() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut solved = 0;
        let mut refused = 0;
        for trial in 0..120 {
            let (w, h) = (rng.random_range(2..12), rng.random_range(2..12));
            let mut m = ClassMap::filled(w, h, Class::Free);
            let density = rng.random_range(0.0..0.45);
            for i in 0..w * h {
                if rng.random_bool(density) {
                    m.data[i] = if rng.random_bool(0.5) {
                        Class::Occupied
                    } else {
                        Class::Outside
                    };
                }
            }
            let start = Cell::new(rng.random_range(0..w), rng.random_range(0..h));
            let goal = Cell::new(rng.random_range(0..w), rng.random_range(0..h));
            m.set(start.x, start.y, Class::Free);
            m.set(goal.x, goal.y, Class::Free);
            let params = CostmapParams {
                inscribed_radius: if trial % 3 == 0 { 1.0 } else { 0.0 },
                inflation_radius: (trial % 4) as f32,
                inflation_weight: 2.0,
                cost_scaling: 0.7,
                unknown: UnknownPolicy::Free,
            };
            let cm = Costmap::from_observed(&m, &params).unwrap();
            match (astar(&cm, start, goal), reference_cost(&cm, start, goal)) {
                (Ok(p), Some(best)) => {
                    check_path(&cm, &p, start, goal);
                    assert!(
                        (p.cost - best).abs() < 1e-9,
                        "trial {trial}: {} vs {best}",
                        p.cost
                    );
                    solved += 1;
                }
                (Err(PlanError::NoPath { .. }), None) => refused += 1,
                (got, want) => panic!("trial {trial}: astar {got:?}, reference {want:?}"),
            }
        }
        assert!(
            solved > 40 && refused > 5,
            "solved {solved} refused {refused}"
        );
    }

    #[test]
    fn straight_and_diagonal_costs() {
        let m = ClassMap::filled(10, 10, Class::Free);
        let cm = Costmap::from_observed(&m, &no_inflation()).unwrap();
        let p = astar(&cm, Cell::new(0, 0), Cell::new(9, 0)).unwrap();
        assert_eq!(p.cells.len(), 10);
        assert!((p.cost - 9.0).abs() < 1e-12);
        let p = astar(&cm, Cell::new(0, 0), Cell::new(4, 3)).unwrap();
        assert!((p.cost - (1.0 + 3.0 * 2f64.sqrt())).abs() < 1e-12);
        assert!((p.length() - p.cost).abs() < 1e-12);
        let p = astar(&cm, Cell::new(3, 3), Cell::new(3, 3)).unwrap();
        assert_eq!(p.cells, vec![Cell::new(3, 3)]);
        assert_eq!(p.cost, 0.0);
    }

    #[test]
    fn no_corner_cutting_between_touching_walls() {
        // Two walls meet diagonally at the gap between (1,0)-(0,1): the only diagonal squeeze.
        // . X .
        // X . .
        // . . .
        let mut m = ClassMap::filled(3, 3, Class::Free);
        m.set(1, 0, Class::Occupied);
        m.set(0, 1, Class::Occupied);
        let cm = Costmap::from_observed(&m, &no_inflation()).unwrap();
        // (0,0) is enclosed by the two walls: only a corner cut would reach it.
        assert!(matches!(
            astar(&cm, Cell::new(0, 0), Cell::new(2, 2)),
            Err(PlanError::NoPath { .. })
        ));
        let p = astar(&cm, Cell::new(2, 0), Cell::new(0, 2)).unwrap();
        // Around (1,1), not through a corner: 2 diagonals are impossible, so cost is 2 + sqrt2.
        check_path(&cm, &p, Cell::new(2, 0), Cell::new(0, 2));
    }

    #[test]
    fn refuses_blocked_and_outside_endpoints() {
        let mut m = ClassMap::filled(5, 5, Class::Free);
        for y in 0..5 {
            m.set(2, y, Class::Occupied);
        }
        let cm = Costmap::from_observed(&m, &no_inflation()).unwrap();
        let err = astar(&cm, Cell::new(0, 0), Cell::new(4, 4)).unwrap_err();
        assert_eq!(
            err,
            PlanError::NoPath {
                start: Cell::new(0, 0),
                goal: Cell::new(4, 4)
            }
        );
        assert!(err.to_string().contains("no path"));
        assert_eq!(
            astar(&cm, Cell::new(2, 1), Cell::new(0, 0)),
            Err(PlanError::StartBlocked(Cell::new(2, 1)))
        );
        assert_eq!(
            astar(&cm, Cell::new(0, 0), Cell::new(2, 3)),
            Err(PlanError::GoalBlocked(Cell::new(2, 3)))
        );
        assert!(matches!(
            astar(&cm, Cell::new(0, 0), Cell::new(5, 0)),
            Err(PlanError::OutOfBounds { .. })
        ));
    }

    #[test]
    fn inflation_pushes_the_path_off_the_wall() {
        // A block in an open room; without inflation the path hugs it.
        let mut m = ClassMap::filled(30, 21, Class::Free);
        for y in 6..15 {
            for x in 12..18 {
                m.set(x, y, Class::Occupied);
            }
        }
        let (s, g) = (Cell::new(2, 10), Cell::new(27, 10));
        let clearance = |p: &Path| {
            p.cells
                .iter()
                .map(|c| {
                    (0..30 * 21)
                        .filter(|&i| m.data[i] != Class::Free)
                        .map(|i| c.dist(Cell::new(i % 30, i / 30)))
                        .fold(f64::INFINITY, f64::min)
                })
                .fold(f64::INFINITY, f64::min)
        };
        let bare = Costmap::from_observed(&m, &no_inflation()).unwrap();
        let inflated = CostmapParams {
            inflation_radius: 4.0,
            inflation_weight: 5.0,
            cost_scaling: 0.3,
            ..Default::default()
        };
        let cm = Costmap::from_observed(&m, &inflated).unwrap();
        let p0 = astar(&bare, s, g).unwrap();
        let p1 = astar(&cm, s, g).unwrap();
        assert!(clearance(&p0) < 1.5, "bare path hugs the block");
        assert!(
            clearance(&p1) > clearance(&p0) + 1.0,
            "{} vs {}",
            clearance(&p1),
            clearance(&p0)
        );
        assert!(p1.length() > p0.length());
        // An inscribed radius of 2 closes a 3-px doorway.
        let mut d = ClassMap::filled(11, 11, Class::Free);
        for x in 0..11 {
            if !(4..7).contains(&x) {
                d.set(x, 5, Class::Occupied);
            }
        }
        let open = Costmap::from_observed(&d, &no_inflation()).unwrap();
        assert!(astar(&open, Cell::new(5, 0), Cell::new(5, 10)).is_ok());
        let closed = CostmapParams {
            inscribed_radius: 2.0,
            inflation_radius: 2.0,
            ..Default::default()
        };
        let cm = Costmap::from_observed(&d, &closed).unwrap();
        assert!(matches!(
            astar(&cm, Cell::new(5, 0), Cell::new(5, 10)),
            Err(PlanError::NoPath { .. })
        ));
    }

    #[test]
    fn unknown_policies_change_the_route() {
        // Straight corridor row y = 2 crosses an unknown block; a detour exists through row 6.
        let (w, h) = (20, 8);
        let mut m = ClassMap::filled(w, h, Class::Free);
        for x in 1..19 {
            for y in 3..6 {
                m.set(x, y, Class::Occupied);
            }
        }
        let mut known = vec![true; w * h];
        for y in 0..3 {
            for x in 8..12 {
                known[y * w + x] = false;
            }
        }
        let (s, g) = (Cell::new(0, 1), Cell::new(19, 1));
        let through_unknown = |p: &Path| p.cells.iter().any(|c| !known[c.y * w + c.x]);
        let mut pred = m.clone();
        let unc = vec![1.0f32; w * h];
        let plan = |policy, pred: &ClassMap| {
            let input = CostmapInput {
                map: &m,
                known: Some(&known),
                predicted: Some(pred),
                uncertainty: Some(&unc),
            };
            let params = CostmapParams {
                unknown: policy,
                ..no_inflation()
            };
            astar(&Costmap::build(&input, &params).unwrap(), s, g).unwrap()
        };
        assert!(through_unknown(&plan(UnknownPolicy::Free, &pred)));
        assert!(!through_unknown(&plan(UnknownPolicy::Lethal, &pred)));
        // Prediction says the unknown block is free: go through; a wall there: detour.
        assert!(through_unknown(&plan(UnknownPolicy::Predicted, &pred)));
        for x in 8..12 {
            for y in 0..3 {
                pred.set(x, y, Class::Occupied);
            }
        }
        assert!(!through_unknown(&plan(UnknownPolicy::Predicted, &pred)));
        // Uncertain everywhere (1.0 > 0.5): the wall prediction is ignored and the penalty
        // decides. Crossing 4 uncertain cells at +1 each beats the ~10 px detour; at +10 it does not.
        let cheap = UnknownPolicy::PredictedWithPenalty {
            threshold: 0.5,
            penalty: 1.0,
        };
        let dear = UnknownPolicy::PredictedWithPenalty {
            threshold: 0.5,
            penalty: 10.0,
        };
        assert!(through_unknown(&plan(cheap, &pred)));
        assert!(!through_unknown(&plan(dear, &pred)));
        // Confident (threshold above the uncertainty): the wall prediction holds.
        let confident = UnknownPolicy::PredictedWithPenalty {
            threshold: 2.0,
            penalty: 0.0,
        };
        assert!(!through_unknown(&plan(confident, &pred)));
    }

    #[test]
    fn one_to_all_costs_match_astar() {
        let mut rng = ChaCha8Rng::seed_from_u64(19);
        for _ in 0..20 {
            let (w, h) = (rng.random_range(2..14), rng.random_range(2..14));
            let mut m = ClassMap::filled(w, h, Class::Free);
            for c in m.data.iter_mut() {
                if rng.random_bool(0.25) {
                    *c = Class::Occupied;
                }
            }
            let known: Vec<bool> = (0..w * h).map(|_| rng.random_bool(0.8)).collect();
            let start = Cell::new(rng.random_range(0..w), rng.random_range(0..h));
            m.set(start.x, start.y, Class::Free);
            let input = CostmapInput {
                known: Some(&known),
                ..CostmapInput::observed(&m)
            };
            let params = CostmapParams {
                inscribed_radius: 1.0,
                inflation_radius: 2.0,
                unknown: UnknownPolicy::Lethal,
                ..Default::default()
            };
            let cm = Costmap::build(&input, &params).unwrap();
            let all = path_costs_from(&cm, start).unwrap();
            for (i, &best) in all.iter().enumerate() {
                let goal = Cell::from_index(i, w);
                match astar(&cm, start, goal) {
                    Ok(p) => assert!(
                        (p.cost - best).abs() < 1e-9,
                        "{goal}: {} vs {}",
                        p.cost,
                        best
                    ),
                    Err(_) => assert!(
                        best.is_infinite(),
                        "{goal}: astar fails, one-to-all {}",
                        best
                    ),
                }
            }
        }
    }
}
