//! One navigation step as a pure function: plan on the costmap of what is known (and, with a
//! prediction, of what is predicted), then say how far along the plan the robot may go now.
//!
//! The plan is an [`astar`] path from start to goal. The **waypoint** is the furthest cell along it
//! that is at most `max_step` moves away (a move is one 8-connected step, diagonal or not) and
//! reached only through *trusted* cells:
//! - an observed cell is trusted (it is on the path, so it is free);
//! - an unobserved cell is trusted only under a prediction policy, when it is predicted free and,
//!   under `PredictedWithPenalty`, its uncertainty is at most the threshold.
//!
//! So without prediction a robot stops at the frontier of what it has observed, and with
//! prediction it may cross confidently predicted space. `reached` says the waypoint is the goal.
//!
//! The [`Horizon`] bounds how far beyond its observations the prediction is trusted: with
//! `FovRings(k)` only predicted-free cells within `k` rings of 16 px patches of an observed cell
//! (Chebyshev distance at most `16 k`, the square rings the paper's FoV expansion masks: 1.17x,
//! 1.40x, 1.75x of a view) are trusted, so a predictive step ends at the frontier of that expanded
//! view; `All` trusts every predicted-free cell. The path itself is still planned on the whole
//! prediction: the horizon limits how far the robot goes now, not what it plans around.

use super::astar::{astar, Path};
use super::cell::Cell;
use super::costmap::{Costmap, CostmapInput, CostmapParams, UnknownPolicy};
use super::error::PlanError;
use crate::grid::Class;
use serde::{Deserialize, Serialize};

/// Side of a model patch, pixels: the unit of the FoV rings.
pub const PATCH_PX: usize = 16;
/// Most FoV rings a horizon may name: the paper's largest expansion (1.75x of the view).
pub const MAX_FOV_RINGS: u8 = 3;

/// How far beyond what has been observed a predictive step may go (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Horizon {
    /// Predicted-free cells within this many 16 px rings (1..=3) of an observed cell.
    FovRings(u8),
    /// Every predicted-free cell.
    #[default]
    All,
}

impl Horizon {
    pub fn validate(self) -> Result<(), PlanError> {
        match self {
            Horizon::FovRings(k) if !(1..=MAX_FOV_RINGS).contains(&k) => Err(PlanError::invalid(
                format!("horizon fov_rings must be 1..={MAX_FOV_RINGS}, got {k}"),
            )),
            _ => Ok(()),
        }
    }

    /// Reach beyond the observed cells in pixels, `None` for no bound.
    pub fn reach(self) -> Option<usize> {
        match self {
            Horizon::FovRings(k) => Some(usize::from(k) * PATCH_PX),
            Horizon::All => None,
        }
    }

    /// The cells within the horizon of the `known` cells of a `width`-wide map, `None` for
    /// every cell (`All`).
    pub fn region(self, known: &[bool], width: usize) -> Option<Vec<bool>> {
        self.reach().map(|r| dilate_square(known, width, r))
    }
}

impl std::fmt::Display for Horizon {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Horizon::FovRings(k) => write!(f, "fov_rings:{k}"),
            Horizon::All => write!(f, "all"),
        }
    }
}

impl std::str::FromStr for Horizon {
    type Err = PlanError;

    /// `all`, or the ring count `1`..`3` (also written `fov_rings:2`).
    fn from_str(s: &str) -> Result<Self, PlanError> {
        let s = s.trim();
        if s == "all" {
            return Ok(Horizon::All);
        }
        let k = s.strip_prefix("fov_rings:").unwrap_or(s);
        let h = k.parse::<u8>().map(Horizon::FovRings).map_err(|_| {
            PlanError::invalid(format!(
                "horizon must be 1..={MAX_FOV_RINGS} or `all`, got `{s}`"
            ))
        })?;
        h.validate()?;
        Ok(h)
    }
}

/// Cells with a `set` cell within Chebyshev distance `r` (a square of side `2r + 1`), in two
/// separable passes of running counts, so its cost does not grow with `r`.
fn dilate_square(set: &[bool], width: usize, r: usize) -> Vec<bool> {
    if width == 0 {
        return vec![];
    }
    let height = set.len() / width;
    let line = |get: &dyn Fn(usize) -> bool, len: usize, out: &mut dyn FnMut(usize, bool)| {
        let mut prefix = vec![0usize; len + 1];
        for i in 0..len {
            prefix[i + 1] = prefix[i] + usize::from(get(i));
        }
        for i in 0..len {
            let (a, b) = (i.saturating_sub(r), (i + r + 1).min(len));
            out(i, prefix[b] > prefix[a]);
        }
    };
    let mut rows = vec![false; set.len()];
    for y in 0..height {
        line(&|x| set[y * width + x], width, &mut |x, v| {
            rows[y * width + x] = v
        });
    }
    let mut out = vec![false; set.len()];
    for x in 0..width {
        line(&|y| rows[y * width + x], height, &mut |y, v| {
            out[y * width + x] = v
        });
    }
    out
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct NavigateParams {
    pub costmap: CostmapParams,
    /// Most moves along the path in one step.
    pub max_step: usize,
    /// How far past the observed cells the prediction is trusted.
    pub horizon: Horizon,
}

impl Default for NavigateParams {
    fn default() -> Self {
        NavigateParams {
            costmap: CostmapParams::default(),
            max_step: 16,
            horizon: Horizon::All,
        }
    }
}

/// Why the waypoint is where it is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WaypointLimit {
    /// The waypoint is the goal.
    Goal,
    /// `max_step` moves used up.
    MaxStep,
    /// The next cell is not trusted (unobserved, not confidently predicted free, or beyond the
    /// horizon).
    Frontier,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NavigateDecision {
    pub path: Path,
    pub waypoint: Cell,
    /// Index of the waypoint in `path.cells`: the robot moves along `path.cells[..=index]`.
    pub waypoint_index: usize,
    pub limit: WaypointLimit,
    pub reached: bool,
}

/// Builds the costmap for `input` and takes one step on it.
pub fn navigate_step(
    input: &CostmapInput<'_>,
    start: Cell,
    goal: Cell,
    params: &NavigateParams,
) -> Result<NavigateDecision, PlanError> {
    let costmap = Costmap::build(input, &params.costmap)?;
    navigate_on(&costmap, input, start, goal, params)
}

/// One step on a costmap the caller already built from `input` (to export it as well).
pub fn navigate_on(
    costmap: &Costmap,
    input: &CostmapInput<'_>,
    start: Cell,
    goal: Cell,
    params: &NavigateParams,
) -> Result<NavigateDecision, PlanError> {
    if params.max_step == 0 {
        return Err(PlanError::invalid("max_step must be at least 1"));
    }
    params.horizon.validate()?;
    input.validate(params.costmap.unknown)?;
    if costmap.width() != input.map.width || costmap.height() != input.map.height {
        return Err(PlanError::invalid("costmap and map sizes differ"));
    }
    let path = astar(costmap, start, goal)?;
    let w = input.map.width;
    let region = match (params.costmap.unknown.uses_prediction(), input.known) {
        (true, Some(known)) => params.horizon.region(known, w),
        _ => None,
    };
    let trusted = |c: Cell| {
        let i = c.index(w);
        if input.is_known(i) {
            return true;
        }
        if region.as_ref().is_some_and(|r| !r[i]) {
            return false;
        }
        let predicted_free = input
            .predicted
            .and_then(|p| p.data.get(i))
            .is_some_and(|&k| k == Class::Free);
        match params.costmap.unknown {
            UnknownPolicy::Predicted => predicted_free,
            UnknownPolicy::PredictedWithPenalty { threshold, .. } => {
                predicted_free
                    && input
                        .uncertainty
                        .and_then(|u| u.get(i))
                        .is_some_and(|&u| u <= threshold)
            }
            UnknownPolicy::Free | UnknownPolicy::Lethal => false,
        }
    };
    let last = path.cells.len() - 1;
    let mut index = 0;
    let mut limit = WaypointLimit::Goal;
    while index < last {
        if index == params.max_step {
            limit = WaypointLimit::MaxStep;
            break;
        }
        if !trusted(path.cells[index + 1]) {
            limit = WaypointLimit::Frontier;
            break;
        }
        index += 1;
    }
    let waypoint = path.cells[index];
    Ok(NavigateDecision {
        reached: waypoint == goal,
        waypoint,
        waypoint_index: index,
        limit,
        path,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::ClassMap;

    fn corridor() -> (ClassMap, Vec<bool>) {
        let m = ClassMap::filled(40, 3, Class::Free);
        let known = (0..120).map(|i| i % 40 < 10).collect();
        (m, known)
    }

    #[test]
    fn without_prediction_the_waypoint_stops_at_the_frontier() {
        let (m, known) = corridor();
        let input = CostmapInput {
            known: Some(&known),
            ..CostmapInput::observed(&m)
        };
        let p = NavigateParams {
            max_step: 30,
            ..Default::default()
        };
        let d = navigate_step(&input, Cell::new(0, 1), Cell::new(39, 1), &p).unwrap();
        assert_eq!(d.path.start(), Some(Cell::new(0, 1)));
        assert_eq!(d.path.goal(), Some(Cell::new(39, 1)));
        assert_eq!(d.waypoint, Cell::new(9, 1));
        assert_eq!(d.limit, WaypointLimit::Frontier);
        assert!(!d.reached);
    }

    #[test]
    fn with_prediction_it_crosses_confident_cells_only() {
        let (m, known) = corridor();
        let pred = m.clone();
        let mut unc = vec![0.0f32; 120];
        for y in 0..3 {
            unc[y * 40 + 25] = 0.9;
        }
        let input = CostmapInput {
            map: &m,
            known: Some(&known),
            predicted: Some(&pred),
            uncertainty: Some(&unc),
        };
        let mut p = NavigateParams {
            max_step: 30,
            ..Default::default()
        };
        p.costmap.unknown = UnknownPolicy::Predicted;
        let d = navigate_step(&input, Cell::new(0, 1), Cell::new(39, 1), &p).unwrap();
        assert_eq!(d.waypoint_index, 30);
        assert_eq!(d.limit, WaypointLimit::MaxStep);
        p.costmap.unknown = UnknownPolicy::PredictedWithPenalty {
            threshold: 0.5,
            penalty: 0.5,
        };
        let d = navigate_step(&input, Cell::new(0, 1), Cell::new(39, 1), &p).unwrap();
        assert_eq!(d.waypoint.x, 24, "stops before the uncertain column");
        assert_eq!(d.limit, WaypointLimit::Frontier);
        p.max_step = 100;
        p.costmap.unknown = UnknownPolicy::Predicted;
        let d = navigate_step(&input, Cell::new(0, 1), Cell::new(39, 1), &p).unwrap();
        assert!(d.reached);
        assert_eq!(d.limit, WaypointLimit::Goal);
        assert_eq!(d.waypoint, Cell::new(39, 1));
    }

    /// 200x5 corridor, all free in the truth and the prediction, the first 20 columns observed.
    fn horizon_step(horizon: Horizon, unknown: UnknownPolicy) -> NavigateDecision {
        let m = ClassMap::filled(200, 5, Class::Free);
        let known: Vec<bool> = (0..1000).map(|i| i % 200 < 20).collect();
        let input = CostmapInput {
            map: &m,
            known: Some(&known),
            predicted: Some(&m),
            uncertainty: None,
        };
        let p = NavigateParams {
            max_step: 10_000,
            horizon,
            costmap: CostmapParams {
                unknown,
                ..Default::default()
            },
        };
        navigate_step(&input, Cell::new(0, 2), Cell::new(199, 2), &p).unwrap()
    }

    #[test]
    fn a_predictive_step_ends_at_the_frontier_of_its_horizon() {
        // Observed up to x = 19; k rings reach 16 k pixels further.
        for (k, last) in [(1u8, 35), (2, 51), (3, 67)] {
            let d = horizon_step(Horizon::FovRings(k), UnknownPolicy::Predicted);
            assert_eq!(d.waypoint, Cell::new(last, 2), "k = {k}");
            assert_eq!(d.limit, WaypointLimit::Frontier);
        }
        let all = horizon_step(Horizon::All, UnknownPolicy::Predicted);
        assert!(all.reached && all.limit == WaypointLimit::Goal);
        // Without prediction the horizon changes nothing: the observed frontier holds.
        for h in [Horizon::FovRings(3), Horizon::All] {
            let d = horizon_step(h, UnknownPolicy::Free);
            assert_eq!(
                (d.waypoint, d.limit),
                (Cell::new(19, 2), WaypointLimit::Frontier)
            );
        }
    }

    #[test]
    fn the_horizon_region_is_the_square_rings_around_what_was_observed() {
        // One observed cell at (40, 40) of an 80x80 map.
        let w = 80;
        let mut known = vec![false; w * w];
        known[40 * w + 40] = true;
        assert_eq!(Horizon::All.region(&known, w), None);
        for k in 1..=3u8 {
            let r = Horizon::FovRings(k).region(&known, w).unwrap();
            let reach = 16 * usize::from(k);
            for y in 0..w {
                for x in 0..w {
                    let inside = x.abs_diff(40) <= reach && y.abs_diff(40) <= reach;
                    assert_eq!(r[y * w + x], inside, "k = {k} at ({x}, {y})");
                }
            }
        }
        // Clipped at the map edge rather than wrapped into the next row.
        let mut edge = vec![false; w * w];
        edge[10 * w + 79] = true;
        let r = Horizon::FovRings(1).region(&edge, w).unwrap();
        assert!(r[10 * w + 63] && !r[10 * w + 62] && !r[11 * w]);
    }

    #[test]
    fn predicted_walls_inside_the_horizon_are_never_crossed() {
        // The prediction walls off the corridor at x = 30 except one gap at y = 0: the path bends
        // through the gap and the step still ends at the horizon frontier, beyond the wall.
        let m = ClassMap::filled(200, 5, Class::Free);
        let mut pred = m.clone();
        for y in 1..5 {
            pred.set(30, y, Class::Occupied);
        }
        let known: Vec<bool> = (0..1000).map(|i| i % 200 < 20).collect();
        let input = CostmapInput {
            map: &m,
            known: Some(&known),
            predicted: Some(&pred),
            uncertainty: None,
        };
        let mut p = NavigateParams {
            max_step: 10_000,
            horizon: Horizon::FovRings(1),
            ..Default::default()
        };
        p.costmap.unknown = UnknownPolicy::Predicted;
        p.costmap.inflation_radius = 0.0;
        let d = navigate_step(&input, Cell::new(0, 2), Cell::new(199, 2), &p).unwrap();
        let leg = &d.path.cells[..=d.waypoint_index];
        assert!(leg.iter().all(|c| pred.get(c.x, c.y) == Class::Free));
        assert!(leg.iter().any(|c| c.x == 30 && c.y == 0), "{leg:?}");
        assert_eq!(d.waypoint.x, 35);
    }

    #[test]
    fn horizons_parse_and_out_of_range_rings_are_refused() {
        assert_eq!("all".parse::<Horizon>().unwrap(), Horizon::All);
        assert_eq!("2".parse::<Horizon>().unwrap(), Horizon::FovRings(2));
        assert_eq!(
            "fov_rings:3".parse::<Horizon>().unwrap(),
            Horizon::FovRings(3)
        );
        for bad in ["0", "4", "fov_rings:9", "some", ""] {
            assert!(bad.parse::<Horizon>().is_err(), "{bad}");
        }
        let json: Horizon = serde_json::from_str(r#"{"fov_rings": 2}"#).unwrap();
        assert_eq!(json, Horizon::FovRings(2));
        assert_eq!(serde_json::to_string(&Horizon::All).unwrap(), r#""all""#);
        let (m, known) = corridor();
        let input = CostmapInput {
            known: Some(&known),
            ..CostmapInput::observed(&m)
        };
        let p = NavigateParams {
            horizon: Horizon::FovRings(4),
            ..Default::default()
        };
        let e = navigate_step(&input, Cell::new(0, 1), Cell::new(39, 1), &p).unwrap_err();
        assert!(e.to_string().contains("fov_rings"), "{e}");
    }

    #[test]
    fn bad_requests_get_clear_errors() {
        let (mut m, known) = corridor();
        m.set(5, 1, Class::Occupied);
        let input = CostmapInput {
            known: Some(&known),
            ..CostmapInput::observed(&m)
        };
        let p = NavigateParams::default();
        assert_eq!(
            navigate_step(&input, Cell::new(5, 1), Cell::new(39, 1), &p),
            Err(PlanError::StartBlocked(Cell::new(5, 1)))
        );
        assert!(matches!(
            navigate_step(&input, Cell::new(0, 1), Cell::new(40, 1), &p),
            Err(PlanError::OutOfBounds { .. })
        ));
        let zero = NavigateParams { max_step: 0, ..p };
        assert!(navigate_step(&input, Cell::new(0, 1), Cell::new(3, 1), &zero).is_err());
        let at = navigate_step(&input, Cell::new(3, 1), Cell::new(3, 1), &p).unwrap();
        assert!(at.reached);
        assert_eq!(at.path.cells, vec![Cell::new(3, 1)]);
    }
}
