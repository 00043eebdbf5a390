//! Planning on top-down class maps: costmaps, A*, clustering and assignment, the paper's
//! exploration strategies, and the simulation rules they are evaluated under. Independent of the
//! HTTP layer and of the model: everything here is a pure function of its inputs.
//!
//! # Step semantics
//!
//! Written once here: [`sim`] runs both loops for every caller, the library's tests as well as
//! the study clients, which only swap in a planner that asks the server's step endpoints.
//!
//! - **Map and cells.** Pixel cells `(x, y)`, x right, y down. A cell of the true map is
//!   *blocked* when it is Occupied or Outside. Robots are points on cells and do not block each
//!   other.
//! - **Sensing.** A robot observes the true classes in a square footprint of `footprint` pixels
//!   (default [`sim::DEFAULT_FOOTPRINT`] = 48, i.e. 3x3 patches) around its cell
//!   ([`crate::grid::footprint_window`]: near the top or left edge the window slides inward
//!   rather than shrink, the same window the model's footprint masks reveal). It senses once at
//!   the start and once at the end of every step, not while moving.
//! - **Moving.** A step is at most `max_step` moves along the planned path (a move is one
//!   8-connected step, [`cell::MOVES`], of length [`cell::move_len`]: 1 straight, sqrt 2
//!   diagonal; paths never cut corners). *Without prediction* the robot only moves through
//!   observed cells, so it stops at the frontier of what it has observed. *With prediction* it
//!   also moves through unobserved cells that the prediction says are free (and, with an
//!   uncertainty penalty policy, whose uncertainty is at most the threshold) within the step's
//!   [`Horizon`] of what it has observed; see [`navigate`].
//!   When the prediction leaves no route to the goal, that step is planned and moved as without
//!   prediction (a fallback).
//! - **Surprises.** If the next move would enter a cell that is blocked in the truth (a
//!   predicted-free cell that is really occupied), or squeeze diagonally past one
//!   ([`sim::move_blocker`]), the robot stops before it and the step ends; it then senses and
//!   replans next step. A robot never enters a blocked cell of the true map.
//! - **Planning.** A* on a [`Costmap`] ([`costmap`] documents costs, inflation, unknown policies
//!   and the Nav2 export), replanned every step from the current knowledge.
//! - **Navigation ends** when the robot stands on the goal (success), when no path exists, or
//!   after the run's step budget.
//! - **Aerial robots** ([`Motion::Aerial`], exploration only) fly straight lines over obstacles
//!   instead, never sharing a cell ([`sim::exploration`]).
//! - **Exploration ends** when the strategy says `done`: the cluster centres have stabilised, or
//!   no reachable unexplored cell is left (full coverage of what the team can reach); KMeans-R
//!   first returns to the map centre ([`explore`]). A run may also stop once the prediction is
//!   accurate enough, or when a step changed nothing ([`sim::exploration`]).
//! - **Metrics** ([`sim::metrics`]): coverage = observed non-outside pixels / non-outside pixels
//!   of the truth; map accuracy = pixel accuracy of a class map (e.g. the composite of observed
//!   and predicted pixels) against the truth, over all pixels or a given region.
//!
//! Limits a caller can hit: at most [`explore::MAX_ROBOTS`] robots, footprints no larger than the
//! map, inflation radii up to [`costmap::MAX_INFLATION_RADIUS`] pixels; anything else out of range
//! is a [`PlanError`], never a panic.

pub mod assign;
pub mod astar;
pub mod cell;
pub mod costmap;
pub mod error;
pub mod explore;
pub mod kmeans;
pub mod lawnmower;
pub mod navigate;
pub mod sim;

pub use assign::{assign_min_cost, assign_robots, AssignDistance, Assignment};
pub use astar::{astar, path_costs_from, Path};
pub use cell::{Cell, Point};
pub use costmap::{Costmap, CostmapInput, CostmapParams, UnknownPolicy};
pub use error::PlanError;
pub use explore::{
    explore_step, ExploreAlgorithm, ExploreDecision, ExploreParams, ExplorePhase, ExploreState,
    Motion, U2Rule, MAX_ROBOTS,
};
pub use kmeans::{kmeans, kmeans_weighted, Clustering, KMeansParams};
pub use lawnmower::{scanline_starts, split_strips, sweep, Strip, SweepTile};
pub use navigate::{
    navigate_on, navigate_step, Horizon, NavigateDecision, NavigateParams, WaypointLimit,
};
pub use sim::{
    advance, coverage, map_accuracy, sense, KnownMap, MoveRule, Prediction, StepOutcome, StopReason,
};
