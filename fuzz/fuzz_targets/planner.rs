//! The planners' inputs built from arbitrary bytes on maps of at most 24x24 pixels: costmap
//! parameters and unknown policies, start and goal, the exploration team (robots, previous
//! centres, phase, variance, footprint, k-means knobs) and raw assignment matrices. Every call
//! goes through the library's own validation; what it accepts must come back consistent.
#![no_main]
use arbitrary::Arbitrary;
use libfuzzer_sys::fuzz_target;
use mapmae::grid::{Class, ClassMap};
use mapmae::planning::explore::{
    explore_step, ExploreAlgorithm, ExploreParams, ExplorePhase, ExploreState, Motion, U2Rule,
};
use mapmae::planning::navigate::{navigate_step, Horizon, NavigateParams};
use mapmae::planning::{
    assign_min_cost, AssignDistance, Cell, Costmap, CostmapInput, CostmapParams, Point,
    UnknownPolicy,
};

const SIDE: u8 = 24;

#[derive(Debug, Arbitrary)]
struct Input {
    width: u8,
    height: u8,
    classes: Vec<u8>,
    known: Vec<bool>,
    /// Sized to the map when true, taken verbatim (usually a mismatch) when false.
    fit: [bool; 4],
    predicted: Option<Vec<u8>>,
    uncertainty: Option<Vec<f32>>,
    costmap: [f32; 4],
    policy: u8,
    penalty: [f32; 2],
    start: (u8, u8),
    goal: (u8, u8),
    max_step: u8,
    horizon: Option<u8>,
    algorithm: u8,
    footprint: u8,
    seed: u64,
    kmeans_max_iter: u16,
    kmeans_tol: f64,
    stable_tol: f64,
    variance_threshold: Option<f32>,
    variance_quantile: f32,
    path_distance: bool,
    aerial: bool,
    u2_rule: u8,
    robots: Vec<(u8, u8)>,
    prev_centres: Vec<(f64, f64)>,
    returning: bool,
    variance: Option<Vec<f32>>,
    costs: Vec<f64>,
    rows: u8,
    cols: u8,
}

/// `v` cycled to `n` values when `fit` (empty stays empty), else `v` itself.
fn sized<T: Clone>(v: &[T], n: usize, fit: bool) -> Vec<T> {
    if fit && !v.is_empty() {
        v.iter().cycle().take(n).cloned().collect()
    } else {
        v.to_vec()
    }
}

fn class(b: u8) -> Class {
    Class::ALL[b as usize % 3]
}

fn cell((x, y): (u8, u8)) -> Cell {
    Cell::new(x as usize, y as usize)
}

fn adjacent(a: Cell, b: Cell) -> bool {
    a != b && a.x.abs_diff(b.x) <= 1 && a.y.abs_diff(b.y) <= 1
}

fn check_navigate(inp: &Input, inputs: &CostmapInput<'_>, params: &NavigateParams) {
    let (start, goal) = (cell(inp.start), cell(inp.goal));
    let Ok(d) = navigate_step(inputs, start, goal, params) else {
        return;
    };
    let costmap = Costmap::build(inputs, &params.costmap).expect("navigate built this costmap");
    let cells = &d.path.cells;
    assert_eq!(cells.first(), Some(&start));
    assert_eq!(cells.last(), Some(&goal));
    assert!(
        cells.windows(2).all(|w| adjacent(w[0], w[1])),
        "path jumps: {cells:?}"
    );
    // Start and goal may be unpassable (an unknown cell under the lethal policy, an inscribed
    // one): the robot stands on the first and may stop on the last; it never passes through one.
    let inner = &cells[1..cells.len().saturating_sub(1).max(1)];
    assert!(
        inner.iter().all(|&c| costmap.is_passable(c)),
        "path through a blocked cell"
    );
    assert!(
        cells.iter().all(|&c| !costmap.is_observed_lethal(c)),
        "path on an observed wall"
    );
    assert!(
        d.path.cost + 1e-6 >= d.path.length(),
        "cost {} < length",
        d.path.cost
    );
    assert_eq!(cells.get(d.waypoint_index), Some(&d.waypoint));
    assert!(d.waypoint_index <= params.max_step);
    assert_eq!(d.reached, d.waypoint == goal);
}

fn check_explore(inp: &Input, map: &ClassMap, explored: Vec<bool>) {
    let (w, h) = (map.width, map.height);
    let params = ExploreParams {
        algorithm: [
            ExploreAlgorithm::Lawnmower,
            ExploreAlgorithm::KMeansU,
            ExploreAlgorithm::KMeansR,
            ExploreAlgorithm::KMeansU2,
        ][inp.algorithm as usize % 4],
        footprint: inp.footprint as usize % (SIDE as usize + 2),
        seed: inp.seed,
        kmeans_max_iter: inp.kmeans_max_iter as usize % 1100,
        kmeans_tol: inp.kmeans_tol,
        stable_tol: inp.stable_tol,
        variance_threshold: inp.variance_threshold,
        variance_quantile: inp.variance_quantile,
        distance: if inp.path_distance {
            AssignDistance::PathLength
        } else {
            AssignDistance::Euclidean
        },
        u2_rule: [U2Rule::Weighted, U2Rule::NonZero, U2Rule::Quantile][inp.u2_rule as usize % 3],
        motion: if inp.aerial {
            Motion::Aerial
        } else {
            Motion::Ground
        },
    };
    let state = ExploreState {
        known: map.clone(),
        explored,
        robots: inp.robots.iter().take(80).map(|&r| cell(r)).collect(),
        prev_centres: inp
            .prev_centres
            .iter()
            .take(80)
            .map(|&(x, y)| Point { x, y })
            .collect(),
        phase: if inp.returning {
            ExplorePhase::Return
        } else {
            ExplorePhase::Explore
        },
        variance: inp.variance.as_ref().map(|v| sized(v, w * h, inp.fit[3])),
    };
    let before = state.validate_before_variance(&params);
    let Ok(d) = explore_step(&state, &params) else {
        return;
    };
    assert!(
        before.is_ok(),
        "step accepted what validation refused: {before:?}"
    );
    let n = state.robots.len();
    assert_eq!(d.targets.len(), n);
    assert_eq!(d.assignment.len(), n);
    assert!(
        d.targets.iter().all(|t| t.in_bounds(w, h)),
        "target off the map"
    );
    assert!(d.centres.iter().all(|c| c.x.is_finite() && c.y.is_finite()));
    for a in d.assignment.iter().flatten() {
        assert!(
            *a < d.centres.len(),
            "assigned to centre {a} of {}",
            d.centres.len()
        );
    }
}

fn check_assign(inp: &Input) {
    let (rows, cols) = (inp.rows as usize % 20, inp.cols as usize % 20);
    let Ok(a) = assign_min_cost(&inp.costs, rows, cols) else {
        return;
    };
    assert_eq!(a.target_of.len(), rows);
    let chosen: Vec<usize> = a.target_of.iter().flatten().copied().collect();
    assert_eq!(chosen.len(), rows.min(cols), "not a full matching");
    let mut distinct = chosen.clone();
    distinct.sort_unstable();
    distinct.dedup();
    assert_eq!(distinct.len(), chosen.len(), "a target assigned twice");
    assert!(chosen.iter().all(|&c| c < cols));
}

fuzz_target!(|inp: Input| {
    check_assign(&inp);
    let (w, h) = (
        (inp.width % (SIDE + 1)) as usize,
        (inp.height % (SIDE + 1)) as usize,
    );
    let n = w * h;
    let classes: Vec<Class> = sized(&inp.classes, n, inp.fit[0])
        .into_iter()
        .map(class)
        .collect();
    let map = ClassMap {
        width: w,
        height: h,
        data: classes,
    };
    let known = sized(&inp.known, n, inp.fit[1]);
    let predicted = inp.predicted.as_ref().map(|p| ClassMap {
        width: w,
        height: h,
        data: sized(p, n, inp.fit[2]).into_iter().map(class).collect(),
    });
    let uncertainty = inp.uncertainty.as_ref().map(|u| sized(u, n, inp.fit[2]));
    let [inscribed_radius, inflation_radius, inflation_weight, cost_scaling] = inp.costmap;
    let unknown = match inp.policy % 4 {
        0 => UnknownPolicy::Free,
        1 => UnknownPolicy::Lethal,
        2 => UnknownPolicy::Predicted,
        _ => UnknownPolicy::PredictedWithPenalty {
            threshold: inp.penalty[0],
            penalty: inp.penalty[1],
        },
    };
    let params = NavigateParams {
        costmap: CostmapParams {
            inscribed_radius,
            inflation_radius,
            inflation_weight,
            cost_scaling,
            unknown,
        },
        max_step: inp.max_step as usize,
        horizon: inp.horizon.map_or(Horizon::All, Horizon::FovRings),
    };
    let inputs = CostmapInput {
        map: &map,
        known: (!known.is_empty()).then_some(known.as_slice()),
        predicted: predicted.as_ref(),
        uncertainty: uncertainty.as_deref(),
    };
    check_navigate(&inp, &inputs, &params);
    check_explore(
        &inp,
        &map,
        if known.is_empty() {
            vec![true; n]
        } else {
            known.clone()
        },
    );
});
