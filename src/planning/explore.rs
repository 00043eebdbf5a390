//! The paper's four multi-robot exploration strategies as one pure step function.
//!
//! A step takes what the team knows and returns one target cell per robot; the caller moves the
//! robots (see [`super::sim`]) and calls again. Nothing is remembered between calls: the previous
//! cluster centres and phase come back in through [`ExploreState`].
//!
//! Shared rules:
//! - A cell is **blocked** when it is explored and its class is Occupied or Outside. Unexplored
//!   cells are unknown, whatever `known` holds there.
//! - A cell is **reachable** when an 8-connected, no-corner-cutting walk over non-blocked cells
//!   leads to it from a robot (unknown counts as open, as for an optimistic planner). Only
//!   reachable cells become targets, so a region walled off from every robot cannot hold the team
//!   forever.
//! - Robot cells are never targets. Hence targets are pairwise distinct whenever the robots stand
//!   on distinct cells (a robot with nothing to do holds its cell).
//!
//! Algorithms:
//! - **Lawnmower**: [`super::lawnmower`] strips over the non-blocked cells, robot `i` on strip `i`
//!   (left to right); each robot's target is, in the first tile of its serpentine that still has
//!   an unexplored cell reachable from it, that cell nearest the tile centre. `centres` are those
//!   tile centres. Done when no robot has such a tile.
//! - **KMeans-U**: k-means (k = number of robots) over the reachable unexplored cells; the
//!   targets are the clusters' medoid cells, assigned to robots by [`super::assign`].
//! - **KMeans-U2**: the paper clusters "the locations with non-zero variance, along with those
//!   yet unexplored"; [`U2Rule`] chooses how that reads:
//!   - `weighted` (the default): the reachable unexplored cells only, each weighted by its
//!     variance, so the centres lean to where the prediction is least sure. It empties with
//!     the unexplored cells, so a run ends on its own like KMeans-U;
//!   - `non_zero`: the reachable unexplored cells plus the explored free cells whose variance is
//!     above `variance_threshold` (default 0: non-zero), unweighted;
//!   - `quantile`: as `non_zero` with the threshold at the `variance_quantile` (default 0.9: the
//!     top 10 % most uncertain pixels) of the map's variance when none is given.
//!
//!   The last two never run out of candidates while the model is unsure of something it has
//!   seen, so they end only when their centres stabilise.
//! - **KMeans-R**: KMeans-U until the centres have stabilised; from then on (phase `Return`) every
//!   robot heads for the map centre: robots are assigned to the `n` reachable non-blocked cells
//!   nearest the map centre, so they gather there without sharing a cell. Done when every robot
//!   stands on its return cell.
//!
//! **Motion** ([`Motion`]): ground robots (the default) move through free space, so only cells
//! reachable from a robot are targets and a robot never stands on a blocked cell. Aerial robots
//! fly over obstacles: every cell is reachable, robots may hover over walls, Lawnmower strips
//! split the whole map into equal bands, and robot-to-target costs are straight-line distances.
//!
//! Centres have **stabilised** when there are as many as before and, matched one to one with the
//! previous centres at minimum total distance, none moved more than `stable_tol` pixels. KMeans-U
//! and -U2 are **done** when the centres have stabilised or no candidate cell is left (full
//! coverage of what the robots can reach); KMeans-R enters `Return` at that point instead.
//!
//! At most [`MAX_KMEANS_POINTS`] candidates are clustered: a larger set is thinned by a fixed
//! stride, which bounds the latency of a step on a 224x224 map without changing the centres much.

use super::assign::{assign_min_cost, assign_robots, AssignDistance};
use super::cell::{check_len, check_map, offset, Cell, Point, MOVES};
use super::costmap::{Costmap, CostmapInput, CostmapParams, UnknownPolicy};
use super::error::PlanError;
use super::kmeans::{kmeans, kmeans_weighted, KMeansParams};
use super::lawnmower::{split_strips, sweep};
use crate::grid::{Class, ClassMap};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// Largest team accepted by one step.
pub const MAX_ROBOTS: usize = 64;
/// Candidates beyond this are thinned before clustering.
pub const MAX_KMEANS_POINTS: usize = 16_384;
/// KMeans-U2 without a threshold: the top 10 % most uncertain pixels count as uncertain.
pub const DEFAULT_VARIANCE_QUANTILE: f32 = 0.9;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
pub enum ExploreAlgorithm {
    #[serde(rename = "lawnmower")]
    Lawnmower,
    #[serde(rename = "kmeans_u")]
    KMeansU,
    #[serde(rename = "kmeans_r")]
    KMeansR,
    #[serde(rename = "kmeans_u2")]
    KMeansU2,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ExplorePhase {
    #[default]
    Explore,
    Return,
}

/// How the robots move, driving through free space or flying over obstacles.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Motion {
    #[default]
    Ground,
    Aerial,
}

/// KMeans-U2's reading of the paper's rule on which cells to cluster.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum U2Rule {
    #[default]
    Weighted,
    NonZero,
    Quantile,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ExploreParams {
    pub algorithm: ExploreAlgorithm,
    /// Side of the square sensor footprint, pixels: the lawnmower's sweep spacing.
    pub footprint: usize,
    pub seed: u64,
    pub kmeans_max_iter: usize,
    pub kmeans_tol: f64,
    /// Largest centre move, in pixels, that still counts as stable.
    pub stable_tol: f64,
    /// KMeans-U2: explored free cells whose variance exceeds this join the candidates; `None`
    /// takes the `variance_quantile` of the map's variance.
    pub variance_threshold: Option<f32>,
    /// KMeans-U2's default threshold rule, in (0, 1).
    pub variance_quantile: f32,
    /// KMeans-U2's reading of the paper's rule.
    pub u2_rule: U2Rule,
    pub motion: Motion,
    /// Robot-to-target cost; `PathLength` plans on the explored map with unknown as free and no
    /// inflation.
    pub distance: AssignDistance,
}

impl Default for ExploreParams {
    fn default() -> Self {
        ExploreParams {
            algorithm: ExploreAlgorithm::KMeansU,
            footprint: 48,
            seed: 0,
            kmeans_max_iter: 100,
            kmeans_tol: 1e-3,
            stable_tol: 1.0,
            variance_threshold: None,
            variance_quantile: DEFAULT_VARIANCE_QUANTILE,
            u2_rule: U2Rule::Weighted,
            motion: Motion::Ground,
            distance: AssignDistance::Euclidean,
        }
    }
}

/// What the team knows at the start of a step.
#[derive(Debug, Clone, PartialEq)]
pub struct ExploreState {
    /// Observed classes; read only where `explored` is true.
    pub known: ClassMap,
    pub explored: Vec<bool>,
    pub robots: Vec<Cell>,
    /// The `centres` of the previous decision (empty on the first step).
    pub prev_centres: Vec<Point>,
    /// The `phase` of the previous decision.
    pub phase: ExplorePhase,
    /// Per-pixel predictive variance, needed by KMeans-U2.
    pub variance: Option<Vec<f32>>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExploreDecision {
    /// One per robot, in the robots' order.
    pub targets: Vec<Cell>,
    pub centres: Vec<Point>,
    /// Index into `centres` of each robot's target; `None` for a robot holding its cell, and for
    /// every robot in the `Return` phase (its target is a return cell, not a centre).
    pub assignment: Vec<Option<usize>>,
    pub stabilised: bool,
    pub done: bool,
    pub phase: ExplorePhase,
    /// Largest matched centre move since the previous step, when one could be measured.
    pub centre_shift: Option<f64>,
    /// Cells the strategy considered (clustered, or pending in strips).
    pub candidates: usize,
    /// KMeans-U2: the variance threshold this step used.
    pub variance_threshold: Option<f32>,
}

impl ExploreParams {
    /// The default footprint on a `width x height` map: 48 px (3x3 patches), or the map's
    /// shorter side on a smaller map.
    pub fn default_footprint(width: usize, height: usize) -> usize {
        ExploreParams::default()
            .footprint
            .min(width.min(height))
            .max(1)
    }

    pub fn validate(&self, width: usize, height: usize) -> Result<(), PlanError> {
        if self.footprint == 0 || self.footprint > width.min(height) {
            return Err(PlanError::invalid(format!(
                "footprint must be 1..={} pixels for a {width}x{height} map, got {}",
                width.min(height),
                self.footprint
            )));
        }
        if !(self.stable_tol.is_finite() && self.stable_tol >= 0.0) {
            return Err(PlanError::invalid(format!(
                "stable_tol must be finite and >= 0, got {}",
                self.stable_tol
            )));
        }
        if let Some(t) = self.variance_threshold.filter(|t| !t.is_finite()) {
            return Err(PlanError::invalid(format!(
                "variance_threshold must be finite, got {t}"
            )));
        }
        let q = self.variance_quantile;
        if !(q.is_finite() && q > 0.0 && q < 1.0) {
            return Err(PlanError::invalid(format!(
                "variance_quantile {q} must be in (0, 1)"
            )));
        }
        self.kmeans(1).validate()
    }

    /// KMeans-U2's threshold on this map's variance for explored cells, `None` under the
    /// `weighted` rule (which clusters no explored cell).
    fn variance_cut(&self, variance: &[f32]) -> Option<f32> {
        match self.u2_rule {
            U2Rule::Weighted => None,
            U2Rule::NonZero => Some(self.variance_threshold.unwrap_or(0.0)),
            U2Rule::Quantile => Some(
                self.variance_threshold
                    .unwrap_or_else(|| quantile(variance, self.variance_quantile)),
            ),
        }
    }

    fn kmeans(&self, k: usize) -> KMeansParams {
        KMeansParams {
            k,
            seed: self.seed,
            max_iter: self.kmeans_max_iter,
            tol: self.kmeans_tol,
        }
    }
}

/// The `q` quantile of the finite values (nearest rank), 0 when there are none.
fn quantile(values: &[f32], q: f32) -> f32 {
    let mut v: Vec<f32> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f32::total_cmp);
    v[((v.len() - 1) as f32 * q).round() as usize]
}

impl ExploreState {
    /// Everything a step checks, so that a caller can refuse a bad step before computing the
    /// variance KMeans-U2 needs (which is the one thing not checked without it).
    pub fn validate_before_variance(&self, params: &ExploreParams) -> Result<(), PlanError> {
        params.validate(self.known.width, self.known.height)?;
        self.check(params, false)
    }

    pub fn validate(&self, params: &ExploreParams) -> Result<(), PlanError> {
        self.check(params, true)
    }

    fn check(&self, params: &ExploreParams, need_variance: bool) -> Result<(), PlanError> {
        check_map("known map", &self.known)?;
        let (w, h) = (self.known.width, self.known.height);
        check_len("explored mask", self.explored.len(), w * h)?;
        if self.robots.is_empty() || self.robots.len() > MAX_ROBOTS {
            return Err(PlanError::invalid(format!(
                "need 1..={MAX_ROBOTS} robots, got {}",
                self.robots.len()
            )));
        }
        for (i, &r) in self.robots.iter().enumerate() {
            r.check(&format!("robot {i}"), w, h)?;
            if params.motion == Motion::Ground && self.is_blocked(r.index(w)) {
                return Err(PlanError::RobotBlocked { robot: i, cell: r });
            }
        }
        if self.prev_centres.len() > MAX_ROBOTS
            || self
                .prev_centres
                .iter()
                .any(|p| !(p.x.is_finite() && p.y.is_finite()))
        {
            return Err(PlanError::invalid(format!(
                "previous centres must be at most {MAX_ROBOTS} finite points"
            )));
        }
        if let Some(v) = &self.variance {
            check_len("variance", v.len(), w * h)?;
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return Err(PlanError::invalid(format!(
                    "variance at pixel {i} is {} (must be finite)",
                    v[i]
                )));
            }
        } else if need_variance && params.algorithm == ExploreAlgorithm::KMeansU2 {
            return Err(PlanError::invalid("kmeans_u2 needs a per-pixel variance"));
        }
        if params.algorithm == ExploreAlgorithm::Lawnmower && self.robots.len() > w {
            return Err(PlanError::invalid(format!(
                "lawnmower needs at most one robot per column ({w}), got {}",
                self.robots.len()
            )));
        }
        Ok(())
    }

    fn is_blocked(&self, i: usize) -> bool {
        self.explored[i] && self.known.data[i] != Class::Free
    }
}

/// Cells an 8-connected, no-corner-cutting walk over non-`blocked` cells reaches from `sources`.
pub(crate) fn reachable(blocked: &[bool], w: usize, h: usize, sources: &[Cell]) -> Vec<bool> {
    let mut seen = vec![false; w * h];
    let mut queue = VecDeque::new();
    for &s in sources {
        let i = s.index(w);
        if !blocked[i] && !seen[i] {
            seen[i] = true;
            queue.push_back(s);
        }
    }
    while let Some(c) = queue.pop_front() {
        for &d in &MOVES {
            let Some(n) = offset(c, d, w, h) else {
                continue;
            };
            let ni = n.index(w);
            if seen[ni] || blocked[ni] {
                continue;
            }
            if d.0 != 0 && d.1 != 0 && (blocked[n.y * w + c.x] || blocked[c.y * w + n.x]) {
                continue;
            }
            seen[ni] = true;
            queue.push_back(n);
        }
    }
    seen
}

/// Largest matched move between two centre sets, `None` when they cannot be matched.
fn centre_shift(prev: &[Point], cur: &[Point]) -> Result<Option<f64>, PlanError> {
    if prev.is_empty() || prev.len() != cur.len() {
        return Ok(None);
    }
    let costs: Vec<f64> = prev
        .iter()
        .flat_map(|p| cur.iter().map(move |c| p.dist(*c).min(1e9)))
        .collect();
    let a = assign_min_cost(&costs, prev.len(), cur.len())?;
    Ok(Some(
        a.target_of
            .iter()
            .enumerate()
            .filter_map(|(i, t)| t.map(|j| costs[i * cur.len() + j]))
            .fold(0.0, f64::max),
    ))
}

pub fn explore_step(
    state: &ExploreState,
    params: &ExploreParams,
) -> Result<ExploreDecision, PlanError> {
    let (w, h) = (state.known.width, state.known.height);
    params.validate(w, h)?;
    state.validate(params)?;
    // An aerial team flies over everything: nothing blocks a walk, and distances are straight.
    let aerial = params.motion == Motion::Aerial;
    let flat;
    let params = if aerial {
        flat = ExploreParams {
            distance: AssignDistance::Euclidean,
            ..*params
        };
        &flat
    } else {
        params
    };
    let blocked: Vec<bool> = (0..w * h).map(|i| !aerial && state.is_blocked(i)).collect();
    let cut = match (params.algorithm, &state.variance) {
        (ExploreAlgorithm::KMeansU2, Some(v)) => params.variance_cut(v),
        _ => None,
    };
    let mut d = match params.algorithm {
        ExploreAlgorithm::Lawnmower => lawnmower_step(state, params, &blocked),
        ExploreAlgorithm::KMeansR if state.phase == ExplorePhase::Return => {
            return_step(state, params, &blocked, state.prev_centres.clone(), None)
        }
        _ => kmeans_step(state, params, &blocked, cut),
    }?;
    d.variance_threshold = cut;
    Ok(d)
}

fn lawnmower_step(
    state: &ExploreState,
    params: &ExploreParams,
    blocked: &[bool],
) -> Result<ExploreDecision, PlanError> {
    let (w, h) = (state.known.width, state.known.height);
    let open: Vec<bool> = blocked.iter().map(|b| !b).collect();
    let strips = split_strips(&open, w, h, state.robots.len())?;
    let mut targets = Vec::with_capacity(state.robots.len());
    let mut centres = vec![];
    let mut assignment = vec![];
    let mut pending_total = 0;
    for (&robot, strip) in state.robots.iter().zip(&strips) {
        let reach = reachable(blocked, w, h, &[robot]);
        let mut chosen = None;
        for tile in sweep(strip, h, params.footprint)? {
            let mut best: Option<(f64, Cell)> = None;
            let mut pending = 0;
            for y in tile.y0..tile.y1 {
                for x in tile.x0..tile.x1 {
                    let c = Cell::new(x, y);
                    let i = c.index(w);
                    if state.explored[i] || !reach[i] || state.robots.contains(&c) {
                        continue;
                    }
                    pending += 1;
                    let d = c.dist(tile.waypoint);
                    if best.is_none_or(|(bd, _)| d < bd) {
                        best = Some((d, c));
                    }
                }
            }
            if let Some((_, c)) = best {
                chosen = Some((tile.waypoint, c));
                pending_total += pending;
                break;
            }
        }
        match chosen {
            Some((waypoint, cell)) => {
                assignment.push(Some(centres.len()));
                centres.push(waypoint.to_point());
                targets.push(cell);
            }
            None => {
                assignment.push(None);
                targets.push(robot);
            }
        }
    }
    Ok(ExploreDecision {
        done: assignment.iter().all(|a| a.is_none()),
        targets,
        centres,
        assignment,
        stabilised: false,
        phase: ExplorePhase::Explore,
        centre_shift: None,
        candidates: pending_total,
        variance_threshold: None,
    })
}

fn kmeans_step(
    state: &ExploreState,
    params: &ExploreParams,
    blocked: &[bool],
    variance_cut: Option<f32>,
) -> Result<ExploreDecision, PlanError> {
    let (w, h) = (state.known.width, state.known.height);
    let reach = reachable(blocked, w, h, &state.robots);
    let uncertain = |i: usize| match (variance_cut, state.variance.as_deref()) {
        (Some(cut), Some(v)) => state.known.data[i] == Class::Free && v[i] > cut,
        _ => false,
    };
    let mut candidates: Vec<Cell> = (0..w * h)
        .filter(|&i| reach[i] && (!state.explored[i] || uncertain(i)))
        .map(|i| Cell::from_index(i, w))
        .filter(|c| !state.robots.contains(c))
        .collect();
    let total = candidates.len();
    if candidates.len() > MAX_KMEANS_POINTS {
        let stride = candidates.len().div_ceil(MAX_KMEANS_POINTS);
        candidates = candidates.into_iter().step_by(stride).collect();
    }
    // KMeans-U2 `weighted`: the candidates (unexplored cells only) pull by their variance.
    let weights: Option<Vec<f64>> = match (params.algorithm, params.u2_rule, &state.variance) {
        (ExploreAlgorithm::KMeansU2, U2Rule::Weighted, Some(v)) => Some(
            candidates
                .iter()
                .map(|c| f64::from(v[c.index(w)].max(0.0)))
                .collect(),
        ),
        _ => None,
    };
    if candidates.is_empty() {
        if params.algorithm == ExploreAlgorithm::KMeansR {
            return return_step(state, params, blocked, state.prev_centres.clone(), Some(0));
        }
        return Ok(ExploreDecision {
            targets: state.robots.clone(),
            centres: vec![],
            assignment: vec![None; state.robots.len()],
            stabilised: false,
            done: true,
            phase: ExplorePhase::Explore,
            centre_shift: None,
            candidates: 0,
            variance_threshold: None,
        });
    }
    let kp = params.kmeans(state.robots.len());
    let clusters = match &weights {
        Some(wt) => kmeans_weighted(&candidates, wt, &kp)?,
        None => kmeans(&candidates, &kp)?,
    };
    let cells = clusters.medoid_cells(&candidates);
    let shift = centre_shift(&state.prev_centres, &clusters.centres)?;
    let stabilised = shift.is_some_and(|s| s <= params.stable_tol);
    if stabilised && params.algorithm == ExploreAlgorithm::KMeansR {
        return return_step(state, params, blocked, clusters.centres, Some(total));
    }
    let costmap = path_costmap(state, params)?;
    let a = assign_robots(&state.robots, &cells, params.distance, costmap.as_ref())?;
    let targets = state
        .robots
        .iter()
        .zip(&a.target_of)
        .map(|(&r, t)| t.map_or(r, |j| cells[j]))
        .collect();
    Ok(ExploreDecision {
        targets,
        centres: clusters.centres,
        assignment: a.target_of,
        stabilised,
        done: stabilised,
        phase: ExplorePhase::Explore,
        centre_shift: shift,
        candidates: total,
        variance_threshold: None,
    })
}

fn path_costmap(
    state: &ExploreState,
    params: &ExploreParams,
) -> Result<Option<Costmap>, PlanError> {
    if params.distance != AssignDistance::PathLength {
        return Ok(None);
    }
    let input = CostmapInput {
        map: &state.known,
        known: Some(&state.explored),
        predicted: None,
        uncertainty: None,
    };
    let cp = CostmapParams {
        inflation_radius: 0.0,
        unknown: UnknownPolicy::Free,
        ..Default::default()
    };
    Costmap::build(&input, &cp).map(Some)
}

/// KMeans-R's second phase: gather at the map centre on distinct cells.
fn return_step(
    state: &ExploreState,
    params: &ExploreParams,
    blocked: &[bool],
    centres: Vec<Point>,
    candidates: Option<usize>,
) -> Result<ExploreDecision, PlanError> {
    let (w, h) = (state.known.width, state.known.height);
    let reach = reachable(blocked, w, h, &state.robots);
    let mid = Point {
        x: (w as f64 - 1.0) / 2.0,
        y: (h as f64 - 1.0) / 2.0,
    };
    let mut cells: Vec<(f64, Cell)> = (0..w * h)
        .filter(|&i| reach[i])
        .map(|i| {
            let c = Cell::from_index(i, w);
            (c.to_point().dist(mid), c)
        })
        .collect();
    cells.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let spots: Vec<Cell> = cells
        .into_iter()
        .take(state.robots.len())
        .map(|(_, c)| c)
        .collect();
    let costmap = path_costmap(state, params)?;
    let a = assign_robots(&state.robots, &spots, params.distance, costmap.as_ref())?;
    let targets: Vec<Cell> = state
        .robots
        .iter()
        .zip(&a.target_of)
        .map(|(&r, t)| t.map_or(r, |j| spots[j]))
        .collect();
    let done = state.robots.iter().zip(&targets).all(|(r, t)| r == t);
    Ok(ExploreDecision {
        targets,
        centres,
        assignment: vec![None; state.robots.len()],
        stabilised: true,
        done,
        phase: ExplorePhase::Return,
        centre_shift: None,
        candidates: candidates.unwrap_or(0),
        variance_threshold: None,
    })
}

#[cfg(test)]
mod tests;
