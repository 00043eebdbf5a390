//! Pixel cells and continuous points, with the bounds checks every planner entry point shares.

use super::error::PlanError;
use crate::grid::ClassMap;
use serde::{Deserialize, Serialize};
use std::fmt;

/// A pixel of the map: x to the right, y down, as everywhere in the crate.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize, Default,
)]
pub struct Cell {
    pub x: usize,
    pub y: usize,
}

impl fmt::Display for Cell {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "({}, {})", self.x, self.y)
    }
}

impl Cell {
    pub const fn new(x: usize, y: usize) -> Self {
        Cell { x, y }
    }

    /// Row-major index; the caller has checked the cell lies inside a map of this width.
    pub(crate) fn index(self, width: usize) -> usize {
        self.y * width + self.x
    }

    pub(crate) fn from_index(index: usize, width: usize) -> Self {
        Cell {
            x: index % width,
            y: index / width,
        }
    }

    pub fn in_bounds(self, width: usize, height: usize) -> bool {
        self.x < width && self.y < height
    }

    /// Straight-line distance in pixels.
    pub fn dist(self, other: Cell) -> f64 {
        let dx = self.x.abs_diff(other.x) as f64;
        let dy = self.y.abs_diff(other.y) as f64;
        (dx * dx + dy * dy).sqrt()
    }

    /// Length of the shortest 8-connected route on an empty grid: the A* heuristic.
    pub fn octile(self, other: Cell) -> f64 {
        octile_len(
            self.x.abs_diff(other.x) as f64,
            self.y.abs_diff(other.y) as f64,
        )
    }

    pub fn to_point(self) -> Point {
        Point {
            x: self.x as f64,
            y: self.y as f64,
        }
    }

    pub(crate) fn check(self, what: &str, width: usize, height: usize) -> Result<(), PlanError> {
        if self.in_bounds(width, height) {
            Ok(())
        } else {
            Err(PlanError::OutOfBounds {
                what: what.to_string(),
                cell: self,
                width,
                height,
            })
        }
    }
}

/// A continuous position in pixel units (cluster centres are means, not cells).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Point {
    pub x: f64,
    pub y: f64,
}

impl Point {
    pub fn dist(self, other: Point) -> f64 {
        ((self.x - other.x).powi(2) + (self.y - other.y).powi(2)).sqrt()
    }
}

/// Rejects maps whose public fields disagree, so that later indexing cannot go out of bounds.
pub(crate) fn check_map(what: &str, map: &ClassMap) -> Result<(), PlanError> {
    if map.width == 0 || map.height == 0 {
        return Err(PlanError::invalid(format!("{what} is empty")));
    }
    let expected = map
        .width
        .checked_mul(map.height)
        .ok_or_else(|| PlanError::invalid(format!("{what} dimensions overflow")))?;
    if map.data.len() != expected {
        return Err(PlanError::SizeMismatch {
            what: format!("{what} data"),
            expected,
            got: map.data.len(),
        });
    }
    Ok(())
}

pub(crate) fn check_len(what: &str, got: usize, expected: usize) -> Result<(), PlanError> {
    if got == expected {
        Ok(())
    } else {
        Err(PlanError::SizeMismatch {
            what: what.to_string(),
            expected,
            got,
        })
    }
}

/// The eight moves, orthogonal first, as (dx, dy).
pub const MOVES: [(isize, isize); 8] = [
    (1, 0),
    (-1, 0),
    (0, 1),
    (0, -1),
    (1, 1),
    (1, -1),
    (-1, 1),
    (-1, -1),
];

/// Length of a diagonal move; a straight one is 1.
pub const DIAGONAL: f64 = std::f64::consts::SQRT_2;

/// Length of one 8-connected move from `a` to `b`. Every distance a robot travels or a path
/// measures is a sum of these.
pub fn move_len(a: Cell, b: Cell) -> f64 {
    if a.x != b.x && a.y != b.y {
        DIAGONAL
    } else {
        1.0
    }
}

/// Length of the shortest 8-connected route `dx` across and `dy` along on an empty grid:
/// diagonal moves while both remain, then straight ones.
pub fn octile_len(dx: f64, dy: f64) -> f64 {
    dx.max(dy) + (DIAGONAL - 1.0) * dx.min(dy)
}

/// Length in pixels of a route of 8-connected moves.
pub fn route_len(cells: &[Cell]) -> f64 {
    cells.windows(2).map(|w| move_len(w[0], w[1])).sum()
}

/// The neighbour of `c` by `(dx, dy)` if it lies inside the map.
pub fn offset(c: Cell, d: (isize, isize), width: usize, height: usize) -> Option<Cell> {
    let x = c.x.checked_add_signed(d.0)?;
    let y = c.y.checked_add_signed(d.1)?;
    (x < width && y < height).then_some(Cell { x, y })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn octile_matches_diagonal_then_straight() {
        let a = Cell::new(0, 0);
        assert!((a.octile(Cell::new(3, 1)) - (2.0 + 2f64.sqrt())).abs() < 1e-12);
        assert!((a.octile(Cell::new(2, 2)) - 2.0 * 2f64.sqrt()).abs() < 1e-12);
        assert_eq!(a.octile(a), 0.0);
        assert!((Cell::new(3, 4).dist(a) - 5.0).abs() < 1e-12);
        let route = [a, Cell::new(1, 0), Cell::new(2, 1), Cell::new(2, 2)];
        assert_eq!(move_len(a, Cell::new(1, 0)), 1.0);
        assert!((route_len(&route) - (2.0 + 2f64.sqrt())).abs() < 1e-12);
        assert_eq!(route_len(&route[..1]), 0.0);
    }

    #[test]
    fn offsets_stay_inside() {
        assert_eq!(offset(Cell::new(0, 0), (-1, 0), 3, 3), None);
        assert_eq!(offset(Cell::new(2, 2), (1, 1), 3, 3), None);
        assert_eq!(
            offset(Cell::new(1, 1), (1, -1), 3, 3),
            Some(Cell::new(2, 0))
        );
        assert!(Cell::new(3, 0).check("goal", 3, 3).is_err());
    }
}
