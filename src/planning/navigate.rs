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

use super::astar::{astar, Path};
use super::cell::Cell;
use super::costmap::{Costmap, CostmapInput, CostmapParams, UnknownPolicy};
use super::error::PlanError;
use crate::grid::Class;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct NavigateParams {
    pub costmap: CostmapParams,
    /// Most moves along the path in one step.
    pub max_step: usize,
}

impl Default for NavigateParams {
    fn default() -> Self {
        NavigateParams {
            costmap: CostmapParams::default(),
            max_step: 16,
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
    /// The next cell is not trusted (unobserved, or not confidently predicted free).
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
    input.validate(params.costmap.unknown)?;
    if costmap.width() != input.map.width || costmap.height() != input.map.height {
        return Err(PlanError::invalid("costmap and map sizes differ"));
    }
    let path = astar(costmap, start, goal)?;
    let w = input.map.width;
    let trusted = |c: Cell| {
        let i = c.index(w);
        if input.is_known(i) {
            return true;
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
