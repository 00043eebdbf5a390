//! One robot's moves along a plan against the true map: how far it gets, and why it stops.

use serde::{Deserialize, Serialize};

use super::sensing::{check_footprint, check_truth, sense, KnownMap};
use crate::grid::{Class, ClassMap};
use crate::planning::cell::Cell;
use crate::planning::error::PlanError;

/// Whether a robot may enter cells it has not observed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MoveRule {
    /// Stop before the first unobserved cell (no prediction).
    ObservedOnly,
    /// Follow the path into unobserved cells (the planner vouched for them with a prediction).
    TrustPath,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "reason")]
pub enum StopReason {
    /// The whole path was travelled.
    EndOfPath,
    /// `max_step` moves were made.
    MaxStep,
    /// The next cell was unobserved under [`MoveRule::ObservedOnly`].
    Frontier,
    /// The next move would enter (or squeeze diagonally past) a cell that is occupied or outside
    /// in the true map.
    Blocked { cell: Cell },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct StepOutcome {
    pub position: Cell,
    pub moved: usize,
    pub stop: StopReason,
    pub newly_observed: usize,
}

fn blocked(map: &ClassMap, c: Cell) -> bool {
    map.get(c.x, c.y) != Class::Free
}

/// The cell of `map` that stops a move from `from` to its neighbour `to`: `to` itself when it is
/// not free, else for a diagonal either orthogonal cell it squeezes between (the planner's
/// no-corner-cutting rule, applied to what is really there). Both cells must lie in the map.
pub fn move_blocker(map: &ClassMap, from: Cell, to: Cell) -> Option<Cell> {
    [to, Cell::new(to.x, from.y), Cell::new(from.x, to.y)]
        .into_iter()
        .find(|&c| blocked(map, c))
}

/// Moves a robot along `path` (which must start at `robot` and be 8-connected) for at most
/// `max_step` moves against the true map, then senses at the final position. The robot never
/// enters, or cuts a corner past, a cell that is blocked in the truth: it stops before it and the
/// step ends there.
pub fn advance(
    truth: &ClassMap,
    known: &mut KnownMap,
    robot: Cell,
    path: &[Cell],
    max_step: usize,
    footprint: usize,
    rule: MoveRule,
) -> Result<StepOutcome, PlanError> {
    check_truth(truth, known)?;
    let (w, h) = (truth.width, truth.height);
    check_footprint(footprint, w, h)?;
    robot.check("robot", w, h)?;
    if blocked(truth, robot) {
        return Err(PlanError::StartBlocked(robot));
    }
    if path.first() != Some(&robot) {
        return Err(PlanError::invalid(format!(
            "path must start at the robot {robot}"
        )));
    }
    for (i, win) in path.windows(2).enumerate() {
        win[1].check("path cell", w, h)?;
        let (dx, dy) = (win[0].x.abs_diff(win[1].x), win[0].y.abs_diff(win[1].y));
        if dx > 1 || dy > 1 || dx + dy == 0 {
            return Err(PlanError::invalid(format!(
                "path is not 8-connected between cells {i} and {}",
                i + 1
            )));
        }
    }
    let mut pos = robot;
    let mut moved = 0;
    let mut stop = StopReason::EndOfPath;
    for &next in &path[1..] {
        if moved == max_step {
            stop = StopReason::MaxStep;
            break;
        }
        if rule == MoveRule::ObservedOnly && !known.is_known(next) {
            stop = StopReason::Frontier;
            break;
        }
        if let Some(cell) = move_blocker(truth, pos, next) {
            stop = StopReason::Blocked { cell };
            break;
        }
        pos = next;
        moved += 1;
    }
    let newly_observed = sense(truth, known, pos, footprint)?;
    Ok(StepOutcome {
        position: pos,
        moved,
        stop,
        newly_observed,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn advance_obeys_the_step_semantics() {
        // A corridor 3 px high, wall at x = 20 that the robot does not know about.
        let mut truth = ClassMap::filled(40, 9, Class::Free);
        for y in 0..9 {
            truth.set(20, y, Class::Occupied);
        }
        let path: Vec<Cell> = (0..30).map(|x| Cell::new(x, 4)).collect();
        let mut k = KnownMap::unknown(40, 9);
        sense(&truth, &mut k, Cell::new(0, 4), 9).unwrap();
        let observed = MoveRule::ObservedOnly;
        // Observed-only: the frontier is at x = 8 (window 0..9 from the clamped start).
        let out = advance(&truth, &mut k, Cell::new(0, 4), &path, 100, 9, observed).unwrap();
        assert_eq!(out.stop, StopReason::Frontier);
        assert_eq!(out.position, Cell::new(8, 4));
        assert!(out.newly_observed > 0);
        // Max step binds first.
        let trust = MoveRule::TrustPath;
        let out = advance(&truth, &mut k, Cell::new(8, 4), &path[8..], 3, 9, trust).unwrap();
        assert_eq!(
            (out.stop, out.position, out.moved),
            (StopReason::MaxStep, Cell::new(11, 4), 3)
        );
        // Trusting the path: the robot runs into the unknown wall, stops before it, and sees it.
        let mut blind = KnownMap::unknown(40, 9);
        sense(&truth, &mut blind, Cell::new(11, 4), 3).unwrap();
        assert!(!blind.is_known(Cell::new(20, 4)));
        let out = advance(
            &truth,
            &mut blind,
            Cell::new(11, 4),
            &path[11..],
            100,
            3,
            trust,
        )
        .unwrap();
        let wall = Cell::new(20, 4);
        assert_eq!(out.stop, StopReason::Blocked { cell: wall });
        assert_eq!(out.position, Cell::new(19, 4));
        assert_eq!(blind.class(wall), Some(Class::Occupied));
        // No diagonal squeeze past a true wall corner.
        let mut t2 = ClassMap::filled(5, 5, Class::Free);
        t2.set(2, 1, Class::Occupied);
        let mut k2 = KnownMap::unknown(5, 5);
        let diag = [Cell::new(1, 1), Cell::new(2, 2)];
        let out = advance(&t2, &mut k2, Cell::new(1, 1), &diag, 5, 3, trust).unwrap();
        let corner = Cell::new(2, 1);
        assert_eq!(out.stop, StopReason::Blocked { cell: corner });
        assert_eq!(out.position, Cell::new(1, 1));
        assert_eq!(
            move_blocker(&t2, Cell::new(1, 2), Cell::new(2, 1)),
            Some(corner)
        );
        assert_eq!(move_blocker(&t2, Cell::new(1, 2), Cell::new(2, 3)), None);
        // Malformed paths and robots in walls are errors, not moves.
        let mut k3 = KnownMap::unknown(40, 9);
        assert!(advance(&truth, &mut k3, Cell::new(1, 4), &path, 5, 9, trust).is_err());
        let jump = [Cell::new(0, 4), Cell::new(2, 4)];
        assert!(advance(&truth, &mut k3, Cell::new(0, 4), &jump, 5, 9, trust).is_err());
        assert_eq!(
            advance(&truth, &mut k3, wall, &[wall], 5, 9, trust),
            Err(PlanError::StartBlocked(wall))
        );
    }
}
