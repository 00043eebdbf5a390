//! Optimal one-to-one assignment of robots to targets (cluster centres, strip cells, return
//! cells): no two robots get the same target and the total cost is minimal.
//!
//! The solver is `pathfinding::kuhn_munkres::kuhn_munkres_min` on fixed-point integer costs
//! (`round(cost * 1000)`, i.e. 1/1000 px), because it needs `Ord` weights and panics when there are
//! more rows than columns; both are guarded here. With more robots than targets the matrix is
//! transposed and the robots left over get `None`.
//!
//! Distance: [`AssignDistance::Euclidean`] (straight line, the default: cheap and what the paper's
//! "assign robots to cluster centres" most plainly reads as) or [`AssignDistance::PathLength`]
//! (A* cost on a costmap; unreachable pairs cost [`UNREACHABLE_COST`], so they are only chosen
//! when nothing else is left).

use super::astar::path_costs_from;
use super::cell::Cell;
use super::costmap::Costmap;
use super::error::PlanError;
use pathfinding::kuhn_munkres::kuhn_munkres_min;
use pathfinding::matrix::Matrix;
use serde::{Deserialize, Serialize};

/// Fixed-point scale of the integer costs handed to the solver.
const SCALE: f64 = 1000.0;
/// Largest cost accepted (pixels): keeps every fixed-point sum far inside `i64`.
pub const MAX_COST: f64 = 1e10;
/// Largest side of a cost matrix accepted (the solver is cubic).
pub const MAX_SIDE: usize = 1024;
/// Cost of a robot-target pair with no path under [`AssignDistance::PathLength`].
pub const UNREACHABLE_COST: f64 = 1e9;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum AssignDistance {
    #[default]
    Euclidean,
    PathLength,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Assignment {
    /// Target index of each row (robot), `None` when there were fewer targets than robots.
    pub target_of: Vec<Option<usize>>,
    /// Sum of the chosen costs, as given (not fixed-point).
    pub total_cost: f64,
}

/// Minimum-cost assignment on a row-major `rows x cols` cost matrix.
pub fn assign_min_cost(costs: &[f64], rows: usize, cols: usize) -> Result<Assignment, PlanError> {
    if rows > MAX_SIDE || cols > MAX_SIDE {
        return Err(PlanError::invalid(format!(
            "assignment of {rows} robots to {cols} targets exceeds {MAX_SIDE} on a side"
        )));
    }
    let expected = rows
        .checked_mul(cols)
        .ok_or_else(|| PlanError::invalid("cost matrix dimensions overflow"))?;
    if costs.len() != expected {
        return Err(PlanError::SizeMismatch {
            what: format!("{rows}x{cols} cost matrix"),
            expected,
            got: costs.len(),
        });
    }
    if let Some(i) = costs
        .iter()
        .position(|c| !(c.is_finite() && (0.0..=MAX_COST).contains(c)))
    {
        return Err(PlanError::invalid(format!(
            "assignment cost {} at row {}, column {} must be finite and in 0..={MAX_COST}",
            costs[i],
            i / cols.max(1),
            i % cols.max(1)
        )));
    }
    if rows == 0 || cols == 0 {
        return Ok(Assignment {
            target_of: vec![None; rows],
            total_cost: 0.0,
        });
    }
    let fixed = |r: usize, c: usize| (costs[r * cols + c] * SCALE).round() as i64;
    let mut target_of = vec![None; rows];
    if rows <= cols {
        let m = Matrix::from_fn(rows, cols, |(r, c)| fixed(r, c));
        let (_, cols_of_rows) = kuhn_munkres_min(&m);
        for (r, c) in cols_of_rows.into_iter().enumerate() {
            target_of[r] = Some(c);
        }
    } else {
        let m = Matrix::from_fn(cols, rows, |(c, r)| fixed(r, c));
        let (_, rows_of_cols) = kuhn_munkres_min(&m);
        for (c, r) in rows_of_cols.into_iter().enumerate() {
            if let Some(slot) = target_of.get_mut(r) {
                *slot = Some(c);
            }
        }
    }
    let total_cost = target_of
        .iter()
        .enumerate()
        .filter_map(|(r, t)| t.map(|c| costs[r * cols + c]))
        .sum();
    Ok(Assignment {
        target_of,
        total_cost,
    })
}

/// Robot-to-target costs under `distance`; `PathLength` needs the costmap to plan on.
pub fn cost_matrix(
    robots: &[Cell],
    targets: &[Cell],
    distance: AssignDistance,
    costmap: Option<&Costmap>,
) -> Result<Vec<f64>, PlanError> {
    let mut costs = Vec::with_capacity(robots.len() * targets.len());
    match distance {
        AssignDistance::Euclidean => {
            for &r in robots {
                costs.extend(targets.iter().map(|&t| r.dist(t)));
            }
        }
        AssignDistance::PathLength => {
            let cm = costmap
                .ok_or_else(|| PlanError::invalid("path-length assignment needs a costmap"))?;
            for &t in targets {
                t.check("target", cm.width(), cm.height())?;
            }
            // One Dijkstra per robot instead of one A* per pair.
            for &r in robots {
                let all = path_costs_from(cm, r)?;
                costs.extend(targets.iter().map(|&t| {
                    let c = all[t.index(cm.width())];
                    if c.is_finite() {
                        c.min(UNREACHABLE_COST)
                    } else {
                        UNREACHABLE_COST
                    }
                }));
            }
        }
    }
    Ok(costs)
}

/// Assigns robots to distinct targets at minimum total distance.
pub fn assign_robots(
    robots: &[Cell],
    targets: &[Cell],
    distance: AssignDistance,
    costmap: Option<&Costmap>,
) -> Result<Assignment, PlanError> {
    let costs = cost_matrix(robots, targets, distance, costmap)?;
    assign_min_cost(&costs, robots.len(), targets.len())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{Class, ClassMap};
    use crate::planning::costmap::CostmapParams;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Minimum over all injective maps of the smaller side into the larger.
    fn brute_force(costs: &[f64], rows: usize, cols: usize) -> f64 {
        fn go(
            r: usize,
            rows: usize,
            cols: usize,
            used: &mut Vec<bool>,
            costs: &[f64],
            t: bool,
        ) -> f64 {
            let (n, m) = if t { (cols, rows) } else { (rows, cols) };
            if r == n {
                return 0.0;
            }
            let mut best = f64::INFINITY;
            for c in 0..m {
                if used[c] {
                    continue;
                }
                used[c] = true;
                let v = if t {
                    costs[c * cols + r]
                } else {
                    costs[r * cols + c]
                };
                best = best.min(v + go(r + 1, rows, cols, used, costs, t));
                used[c] = false;
            }
            best
        }
        let t = rows > cols;
        let m = if t { rows } else { cols };
        go(0, rows, cols, &mut vec![false; m], costs, t)
    }

    #[test]
    fn optimal_against_brute_force_on_small_cases() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..200 {
            let rows = rng.random_range(1..6);
            let cols = rng.random_range(1..6);
            let costs: Vec<f64> = (0..rows * cols)
                .map(|_| rng.random_range(0.0..100.0))
                .collect();
            let a = assign_min_cost(&costs, rows, cols).unwrap();
            let best = brute_force(&costs, rows, cols);
            assert!(
                (a.total_cost - best).abs() < 1e-2 * rows as f64,
                "{} vs {best}",
                a.total_cost
            );
            let chosen: Vec<usize> = a.target_of.iter().flatten().copied().collect();
            assert_eq!(chosen.len(), rows.min(cols));
            let mut dedup = chosen.clone();
            dedup.sort();
            dedup.dedup();
            assert_eq!(dedup.len(), chosen.len(), "two robots on one target");
        }
    }

    #[test]
    fn robots_to_targets_by_euclidean_and_path_length() {
        // Robot A sits just right of a wall with the left target behind it; robot B is below,
        // by the gap. Straight lines send A over the wall to the left target; paths do not.
        let mut m = ClassMap::filled(21, 11, Class::Free);
        for y in 0..10 {
            m.set(5, y, Class::Occupied);
        }
        let robots = [Cell::new(6, 1), Cell::new(8, 9)];
        let targets = [Cell::new(4, 1), Cell::new(12, 1)];
        let e = assign_robots(&robots, &targets, AssignDistance::Euclidean, None).unwrap();
        let cm = crate::planning::costmap::Costmap::from_observed(
            &m,
            &CostmapParams {
                inflation_radius: 0.0,
                ..Default::default()
            },
        )
        .unwrap();
        let p = assign_robots(&robots, &targets, AssignDistance::PathLength, Some(&cm)).unwrap();
        assert_eq!(e.target_of, vec![Some(0), Some(1)]);
        assert_eq!(p.target_of, vec![Some(1), Some(0)]);
        let costs = cost_matrix(&robots, &targets, AssignDistance::PathLength, Some(&cm)).unwrap();
        assert!((p.total_cost - (costs[1] + costs[2])).abs() < 1e-9);
        assert!(p.total_cost < costs[0] + costs[3]);
        // Three robots, two targets: one robot is left out, the two nearest win.
        let three = [Cell::new(0, 0), Cell::new(20, 10), Cell::new(10, 5)];
        let far = [Cell::new(1, 0), Cell::new(19, 10)];
        let a = assign_robots(&three, &far, AssignDistance::Euclidean, None).unwrap();
        assert_eq!(a.target_of, vec![Some(0), Some(1), None]);
        assert!(assign_robots(&three, &far, AssignDistance::PathLength, None).is_err());
    }

    #[test]
    fn guards_against_panics_of_the_solver() {
        assert!(assign_min_cost(&[f64::NAN], 1, 1).is_err());
        assert!(assign_min_cost(&[f64::INFINITY], 1, 1).is_err());
        assert!(assign_min_cost(&[-1.0], 1, 1).is_err());
        assert!(assign_min_cost(&[1.0, 2.0], 2, 2).is_err());
        assert_eq!(assign_min_cost(&[], 3, 0).unwrap().target_of, vec![None; 3]);
        assert!(assign_min_cost(&[], 0, 4).unwrap().target_of.is_empty());
    }
}
