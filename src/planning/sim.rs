//! Simulation helpers shared by the tests, the server's tests and the experiment clients: a
//! robot's knowledge ([`KnownMap`]), sensing, one move along a plan against the true map, and the
//! run-level metrics. The rules are the step semantics of the [`crate::planning`] module docs.

use super::astar::astar;
use super::cell::{check_len, check_map, Cell};
use super::costmap::{Costmap, CostmapInput, CostmapParams, UnknownPolicy};
use super::error::PlanError;
use super::explore::{explore_step, ExploreDecision, ExploreParams, ExplorePhase, ExploreState};
use super::navigate::{navigate_step, NavigateParams};
use crate::grid::{Class, ClassMap};
use serde::{Deserialize, Serialize};

/// Default sensor footprint side, pixels: 3x3 patches of 16 px.
pub const DEFAULT_FOOTPRINT: usize = 48;

/// What has been observed: classes where `known` is true (elsewhere `map` holds Free and means
/// nothing).
#[derive(Debug, Clone, PartialEq)]
pub struct KnownMap {
    pub map: ClassMap,
    pub known: Vec<bool>,
}

impl KnownMap {
    /// Nothing observed yet.
    pub fn unknown(width: usize, height: usize) -> Self {
        KnownMap {
            map: ClassMap::filled(width, height, Class::Free),
            known: vec![false; width * height],
        }
    }

    pub fn new(map: ClassMap, known: Vec<bool>) -> Result<Self, PlanError> {
        check_map("known map", &map)?;
        check_len("known mask", known.len(), map.data.len())?;
        Ok(KnownMap { map, known })
    }

    pub fn width(&self) -> usize {
        self.map.width
    }

    pub fn height(&self) -> usize {
        self.map.height
    }

    pub fn is_known(&self, c: Cell) -> bool {
        c.in_bounds(self.width(), self.height()) && self.known[c.index(self.width())]
    }

    /// Observed class of `c`, `None` when unobserved or outside the map.
    pub fn class(&self, c: Cell) -> Option<Class> {
        self.is_known(c).then(|| self.map.get(c.x, c.y))
    }

    pub fn observed(&self) -> usize {
        self.known.iter().filter(|&&k| k).count()
    }

    /// The costmap input this knowledge gives, with an optional prediction.
    pub fn input<'a>(
        &'a self,
        predicted: Option<&'a ClassMap>,
        uncertainty: Option<&'a [f32]>,
    ) -> CostmapInput<'a> {
        CostmapInput {
            map: &self.map,
            known: Some(&self.known),
            predicted,
            uncertainty,
        }
    }
}

/// The pixel window `[x0, x1) x [y0, y1)` a footprint of `size` centred on `c` covers: the same
/// window as [`crate::grid::PatchGrid::footprint`] (start `size / 2` before the centre, clamped at
/// 0, then `size` long, clipped at the far edge), so pixel and patch views agree.
pub fn footprint_window(
    c: Cell,
    size: usize,
    width: usize,
    height: usize,
) -> (usize, usize, usize, usize) {
    let half = size / 2;
    let x0 = c.x.saturating_sub(half);
    let y0 = c.y.saturating_sub(half);
    (x0, y0, (x0 + size).min(width), (y0 + size).min(height))
}

fn check_truth(truth: &ClassMap, known: &KnownMap) -> Result<(), PlanError> {
    check_map("true map", truth)?;
    if truth.width != known.width()
        || truth.height != known.height()
        || known.known.len() != truth.data.len()
    {
        return Err(PlanError::invalid(format!(
            "true map is {}x{} but the known map is {}x{}",
            truth.width,
            truth.height,
            known.width(),
            known.height()
        )));
    }
    Ok(())
}

fn check_footprint(footprint: usize, width: usize, height: usize) -> Result<(), PlanError> {
    // 3 px at least, so a robot always sees its 8 neighbours and can leave its cell.
    if footprint < 3 || footprint > width.min(height) {
        return Err(PlanError::invalid(format!(
            "footprint must be 3..={} pixels for a {width}x{height} map, got {footprint}",
            width.min(height)
        )));
    }
    Ok(())
}

/// Reveals the true map in the footprint around `robot`; returns how many pixels were new.
pub fn sense(
    truth: &ClassMap,
    known: &mut KnownMap,
    robot: Cell,
    footprint: usize,
) -> Result<usize, PlanError> {
    check_truth(truth, known)?;
    let (w, h) = (truth.width, truth.height);
    check_footprint(footprint, w, h)?;
    robot.check("robot", w, h)?;
    let (x0, y0, x1, y1) = footprint_window(robot, footprint, w, h);
    let mut new = 0;
    for y in y0..y1 {
        for x in x0..x1 {
            let i = y * w + x;
            if !known.known[i] {
                known.known[i] = true;
                new += 1;
            }
            known.map.data[i] = truth.data[i];
        }
    }
    Ok(new)
}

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

fn truth_blocked(truth: &ClassMap, c: Cell) -> bool {
    truth.get(c.x, c.y) != Class::Free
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
    if truth_blocked(truth, robot) {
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
        let corners = [Cell::new(next.x, pos.y), Cell::new(pos.x, next.y)];
        if let Some(&cell) = std::iter::once(&next)
            .chain(corners.iter())
            .find(|&&c| truth_blocked(truth, c))
        {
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

/// Observed non-outside pixels over non-outside pixels of the true map (1 when the map has none):
/// what exploration has seen of the space that matters.
pub fn coverage(truth: &ClassMap, known: &KnownMap) -> Result<f64, PlanError> {
    check_truth(truth, known)?;
    let mut inside = 0usize;
    let mut seen = 0usize;
    for (i, &c) in truth.data.iter().enumerate() {
        if c != Class::Outside {
            inside += 1;
            seen += known.known[i] as usize;
        }
    }
    Ok(if inside == 0 {
        1.0
    } else {
        seen as f64 / inside as f64
    })
}

/// Pixel accuracy of `predicted` against `truth`, over `region` (all pixels when `None`). An
/// empty region has accuracy 1.
pub fn map_accuracy(
    predicted: &ClassMap,
    truth: &ClassMap,
    region: Option<&[bool]>,
) -> Result<f64, PlanError> {
    check_map("predicted map", predicted)?;
    check_map("true map", truth)?;
    if predicted.width != truth.width || predicted.height != truth.height {
        return Err(PlanError::invalid("predicted and true maps differ in size"));
    }
    if let Some(r) = region {
        check_len("accuracy region", r.len(), truth.data.len())?;
    }
    let mut n = 0usize;
    let mut hit = 0usize;
    for (i, (&p, &t)) in predicted.data.iter().zip(&truth.data).enumerate() {
        if region.is_none_or(|r| r[i]) {
            n += 1;
            hit += (p == t) as usize;
        }
    }
    Ok(if n == 0 { 1.0 } else { hit as f64 / n as f64 })
}

/// Observed pixels as observed, the rest from the prediction: the map the accuracy is taken on.
pub fn composite(known: &KnownMap, predicted: &ClassMap) -> Result<ClassMap, PlanError> {
    check_map("predicted map", predicted)?;
    if predicted.width != known.width() || predicted.height != known.height() {
        return Err(PlanError::invalid(
            "predicted and known maps differ in size",
        ));
    }
    let mut out = predicted.clone();
    for (i, &k) in known.known.iter().enumerate() {
        if k {
            out.data[i] = known.map.data[i];
        }
    }
    Ok(out)
}

/// Whatever supplies predictions in a simulated run: the model over the API, or an oracle.
pub type Predictor<'a> = dyn FnMut(&KnownMap) -> Result<Prediction, PlanError> + 'a;

/// A model's view of a known map: predicted classes and, optionally, per-pixel uncertainty.
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    pub map: ClassMap,
    pub uncertainty: Option<Vec<f32>>,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct NavSimConfig {
    pub nav: NavigateParams,
    pub footprint: usize,
    pub max_steps: usize,
}

impl Default for NavSimConfig {
    fn default() -> Self {
        NavSimConfig {
            nav: NavigateParams::default(),
            footprint: DEFAULT_FOOTPRINT,
            max_steps: 500,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NavRun {
    pub reached: bool,
    pub steps: usize,
    /// Robot position after each step, starting with the start.
    pub trajectory: Vec<Cell>,
    /// Pixels travelled (1 per straight move, sqrt 2 per diagonal).
    pub distance: f64,
}

/// Runs navigation from `start` to `goal` on `truth`: sense, then per step plan with
/// [`navigate_step`] on what is known (plus `predict`'s output when the policy uses a prediction)
/// and [`advance`] to the waypoint. Stops at the goal, after `max_steps`, or when no path exists.
pub fn simulate_navigation(
    truth: &ClassMap,
    start: Cell,
    goal: Cell,
    cfg: &NavSimConfig,
    predict: &mut Predictor<'_>,
) -> Result<NavRun, PlanError> {
    check_map("true map", truth)?;
    let (w, h) = (truth.width, truth.height);
    start.check("start", w, h)?;
    goal.check("goal", w, h)?;
    if truth_blocked(truth, start) {
        return Err(PlanError::StartBlocked(start));
    }
    if truth_blocked(truth, goal) {
        return Err(PlanError::GoalBlocked(goal));
    }
    let mut known = KnownMap::unknown(w, h);
    sense(truth, &mut known, start, cfg.footprint)?;
    let use_prediction = cfg.nav.costmap.unknown.uses_prediction();
    let rule = if use_prediction {
        MoveRule::TrustPath
    } else {
        MoveRule::ObservedOnly
    };
    let mut pos = start;
    let mut run = NavRun {
        reached: pos == goal,
        steps: 0,
        trajectory: vec![pos],
        distance: 0.0,
    };
    while pos != goal && run.steps < cfg.max_steps {
        let pred = if use_prediction {
            Some(predict(&known)?)
        } else {
            None
        };
        let input = known.input(
            pred.as_ref().map(|p| &p.map),
            pred.as_ref().and_then(|p| p.uncertainty.as_deref()),
        );
        let decision = match navigate_step(&input, pos, goal, &cfg.nav) {
            Ok(d) => d,
            Err(PlanError::NoPath { .. }) => break,
            Err(e) => return Err(e),
        };
        let leg = &decision.path.cells[..=decision.waypoint_index];
        let out = advance(
            truth,
            &mut known,
            pos,
            leg,
            cfg.nav.max_step,
            cfg.footprint,
            rule,
        )?;
        run.distance += leg[..=out.moved]
            .windows(2)
            .map(|s| {
                if s[0].x != s[1].x && s[0].y != s[1].y {
                    std::f64::consts::SQRT_2
                } else {
                    1.0
                }
            })
            .sum::<f64>();
        pos = out.position;
        run.steps += 1;
        run.trajectory.push(pos);
    }
    run.reached = pos == goal;
    Ok(run)
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ExploreSimConfig {
    pub explore: ExploreParams,
    /// Most moves per robot per step.
    pub max_step: usize,
    pub max_steps: usize,
}

impl Default for ExploreSimConfig {
    fn default() -> Self {
        ExploreSimConfig {
            explore: ExploreParams::default(),
            max_step: 16,
            max_steps: 300,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExploreRun {
    pub steps: usize,
    /// The strategy said done (as opposed to running out of steps).
    pub done: bool,
    /// Coverage after each step, starting with the initial sensing.
    pub coverage: Vec<f64>,
    /// Accuracy of the composite map (observed + predicted) against the truth after each step,
    /// when a predictor was given.
    pub accuracy: Vec<f64>,
    pub robots: Vec<Cell>,
    /// Every step's decision, in order (the last one is the `done` one when `done`).
    pub decisions: Vec<ExploreDecision>,
}

/// Runs multi-robot exploration: all robots sense, then per step [`explore_step`] picks targets,
/// each robot plans A* on what it knows (unknown as free, default inflation) and [`advance`]s with
/// [`MoveRule::ObservedOnly`]. Robots are points and do not block each other. A robot with no path
/// to its target holds its cell for the step.
pub fn simulate_exploration(
    truth: &ClassMap,
    starts: &[Cell],
    cfg: &ExploreSimConfig,
    mut predict: Option<&mut Predictor<'_>>,
) -> Result<ExploreRun, PlanError> {
    check_map("true map", truth)?;
    let (w, h) = (truth.width, truth.height);
    let fp = cfg.explore.footprint;
    let mut known = KnownMap::unknown(w, h);
    for (i, &s) in starts.iter().enumerate() {
        s.check(&format!("robot {i}"), w, h)?;
        if truth_blocked(truth, s) {
            return Err(PlanError::RobotBlocked { robot: i, cell: s });
        }
        sense(truth, &mut known, s, fp)?;
    }
    let mut robots = starts.to_vec();
    let mut run = ExploreRun {
        steps: 0,
        done: false,
        coverage: vec![coverage(truth, &known)?],
        accuracy: vec![],
        robots: robots.clone(),
        decisions: vec![],
    };
    let mut prev_centres = vec![];
    let mut phase = ExplorePhase::Explore;
    let plan_params = CostmapParams {
        unknown: UnknownPolicy::Free,
        ..Default::default()
    };
    loop {
        let pred = match predict.as_mut() {
            Some(p) => Some(p(&known)?),
            None => None,
        };
        if let Some(p) = &pred {
            run.accuracy
                .push(map_accuracy(&composite(&known, &p.map)?, truth, None)?);
        }
        if run.steps >= cfg.max_steps {
            break;
        }
        let state = ExploreState {
            known: known.map.clone(),
            explored: known.known.clone(),
            robots: robots.clone(),
            prev_centres: prev_centres.clone(),
            phase,
            variance: pred.as_ref().and_then(|p| p.uncertainty.clone()),
        };
        let d = explore_step(&state, &cfg.explore)?;
        prev_centres = d.centres.clone();
        phase = d.phase;
        let done = d.done;
        let targets = d.targets.clone();
        run.decisions.push(d);
        if done {
            run.done = true;
            break;
        }
        let costmap = Costmap::build(&known.input(None, None), &plan_params)?;
        for (r, &t) in robots.iter_mut().zip(&targets) {
            if *r == t {
                continue;
            }
            match astar(&costmap, *r, t) {
                Ok(path) => {
                    let out = advance(
                        truth,
                        &mut known,
                        *r,
                        &path.cells,
                        cfg.max_step,
                        fp,
                        MoveRule::ObservedOnly,
                    )?;
                    *r = out.position;
                }
                Err(PlanError::NoPath { .. } | PlanError::GoalBlocked(_)) => {}
                Err(e) => return Err(e),
            }
        }
        run.steps += 1;
        run.coverage.push(coverage(truth, &known)?);
    }
    run.robots = robots;
    Ok(run)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::explore::ExploreAlgorithm;

    /// 224x224, an Outside border, a thick wall across the middle with one corridor far to the
    /// right, and a partition wall in the lower half: start and goal face each other across the
    /// wall, so an optimistic planner first heads straight for it.
    fn rooms_and_corridor() -> ClassMap {
        let n = 224;
        let mut m = ClassMap::filled(n, n, Class::Free);
        for y in 0..n {
            for x in 0..n {
                let border = x < 4 || y < 4 || x >= n - 4 || y >= n - 4;
                let wall = (100..124).contains(&y) && !(188..204).contains(&x);
                let partition = x == 120 && (124..180).contains(&y);
                if border {
                    m.set(x, y, Class::Outside);
                } else if wall || partition {
                    m.set(x, y, Class::Occupied);
                }
            }
        }
        m
    }

    fn oracle(truth: &ClassMap) -> impl FnMut(&KnownMap) -> Result<Prediction, PlanError> + '_ {
        move |_| {
            Ok(Prediction {
                map: truth.clone(),
                uncertainty: None,
            })
        }
    }

    #[test]
    fn sensing_reveals_the_true_window() {
        let truth = rooms_and_corridor();
        let mut k = KnownMap::unknown(224, 224);
        assert_eq!(
            sense(&truth, &mut k, Cell::new(100, 100), 48).unwrap(),
            48 * 48
        );
        assert!(k.is_known(Cell::new(76, 76)) && k.is_known(Cell::new(123, 123)));
        assert!(!k.is_known(Cell::new(124, 100)) && !k.is_known(Cell::new(75, 100)));
        assert_eq!(k.class(Cell::new(100, 110)), Some(Class::Occupied));
        assert_eq!(sense(&truth, &mut k, Cell::new(100, 100), 48).unwrap(), 0);
        // At the corner the window is clamped, as PatchGrid::footprint does.
        let mut c = KnownMap::unknown(224, 224);
        assert_eq!(sense(&truth, &mut c, Cell::new(0, 0), 48).unwrap(), 48 * 48);
        assert!(sense(&truth, &mut c, Cell::new(0, 0), 225).is_err());
        assert!(sense(&truth, &mut c, Cell::new(0, 0), 2).is_err());
        assert!(sense(&truth, &mut c, Cell::new(224, 0), 48).is_err());
    }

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
        // Observed-only: frontier at x = 4 (window 0..9 from the clamped start).
        let out = advance(
            &truth,
            &mut k,
            Cell::new(0, 4),
            &path,
            100,
            9,
            MoveRule::ObservedOnly,
        )
        .unwrap();
        assert_eq!(out.stop, StopReason::Frontier);
        assert_eq!(out.position, Cell::new(8, 4));
        assert!(out.newly_observed > 0);
        // Max step binds first.
        let out = advance(
            &truth,
            &mut k,
            Cell::new(8, 4),
            &path[8..],
            3,
            9,
            MoveRule::TrustPath,
        )
        .unwrap();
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
            MoveRule::TrustPath,
        )
        .unwrap();
        assert_eq!(
            out.stop,
            StopReason::Blocked {
                cell: Cell::new(20, 4)
            }
        );
        assert_eq!(out.position, Cell::new(19, 4));
        assert_eq!(blind.class(Cell::new(20, 4)), Some(Class::Occupied));
        // No diagonal squeeze past a true wall corner.
        let mut t2 = ClassMap::filled(5, 5, Class::Free);
        t2.set(2, 1, Class::Occupied);
        let mut k2 = KnownMap::unknown(5, 5);
        let diag = [Cell::new(1, 1), Cell::new(2, 2)];
        let out = advance(
            &t2,
            &mut k2,
            Cell::new(1, 1),
            &diag,
            5,
            3,
            MoveRule::TrustPath,
        )
        .unwrap();
        assert_eq!(
            out.stop,
            StopReason::Blocked {
                cell: Cell::new(2, 1)
            }
        );
        assert_eq!(out.position, Cell::new(1, 1));
        // Malformed paths and robots in walls are errors, not moves.
        let mut k3 = KnownMap::unknown(40, 9);
        assert!(advance(
            &truth,
            &mut k3,
            Cell::new(1, 4),
            &path,
            5,
            9,
            MoveRule::TrustPath
        )
        .is_err());
        let jump = [Cell::new(0, 4), Cell::new(2, 4)];
        assert!(advance(
            &truth,
            &mut k3,
            Cell::new(0, 4),
            &jump,
            5,
            9,
            MoveRule::TrustPath
        )
        .is_err());
        assert_eq!(
            advance(
                &truth,
                &mut k3,
                Cell::new(20, 4),
                &[Cell::new(20, 4)],
                5,
                9,
                MoveRule::TrustPath
            ),
            Err(PlanError::StartBlocked(Cell::new(20, 4)))
        );
    }

    #[test]
    fn metrics_follow_their_definitions() {
        let mut truth = ClassMap::filled(4, 2, Class::Free);
        truth.set(3, 0, Class::Outside);
        truth.set(3, 1, Class::Outside);
        let mut k = KnownMap::unknown(4, 2);
        k.known[0] = true;
        k.known[3] = true; // an outside pixel: not counted
        assert!((coverage(&truth, &k).unwrap() - 1.0 / 6.0).abs() < 1e-12);
        let pred = ClassMap::filled(4, 2, Class::Free);
        assert!((map_accuracy(&pred, &truth, None).unwrap() - 0.75).abs() < 1e-12);
        let region = [false, false, false, true, false, false, false, true];
        assert_eq!(map_accuracy(&pred, &truth, Some(&region)).unwrap(), 0.0);
        k.map.data[3] = Class::Outside;
        let c = composite(&k, &pred).unwrap();
        assert_eq!(c.data[3], Class::Outside);
        assert_eq!(c.data[7], Class::Free);
        assert!(map_accuracy(&ClassMap::filled(2, 2, Class::Free), &truth, None).is_err());
    }

    #[test]
    fn an_oracle_prediction_needs_fewer_steps_than_an_optimistic_planner() {
        let truth = rooms_and_corridor();
        let (start, goal) = (Cell::new(40, 60), Cell::new(40, 170));
        let base = NavSimConfig {
            nav: NavigateParams {
                max_step: 32,
                ..Default::default()
            },
            ..Default::default()
        };
        let mut predictive = base;
        predictive.nav.costmap.unknown = UnknownPolicy::Predicted;
        let mut never = |_: &KnownMap| -> Result<Prediction, PlanError> { unreachable!() };
        let blind = simulate_navigation(&truth, start, goal, &base, &mut never).unwrap();
        let seer =
            simulate_navigation(&truth, start, goal, &predictive, &mut oracle(&truth)).unwrap();
        assert!(blind.reached && seer.reached, "{blind:?} {seer:?}");
        for run in [&blind, &seer] {
            assert_eq!(run.trajectory.first(), Some(&start));
            assert_eq!(run.trajectory.last(), Some(&goal));
            assert!(run
                .trajectory
                .iter()
                .all(|c| truth.get(c.x, c.y) == Class::Free));
            assert_eq!(run.trajectory.len(), run.steps + 1);
        }
        eprintln!(
            "oracle {} steps / {:.0} px, optimistic {} steps / {:.0} px",
            seer.steps, seer.distance, blind.steps, blind.distance
        );
        assert!(
            seer.steps < blind.steps,
            "oracle {} vs optimistic {}",
            seer.steps,
            blind.steps
        );
        assert!(seer.distance < blind.distance);
        // With perfect knowledge each step but the last uses the whole step budget.
        let optimal = astar(
            &Costmap::from_observed(&truth, &base.nav.costmap).unwrap(),
            start,
            goal,
        )
        .unwrap();
        assert_eq!(seer.steps, (optimal.cells.len() - 1).div_ceil(32));
        // The pessimistic planner cannot leave what it has seen and fails cleanly.
        let mut pessimist = base;
        pessimist.nav.costmap.unknown = UnknownPolicy::Lethal;
        let stuck = simulate_navigation(&truth, start, goal, &pessimist, &mut never).unwrap();
        assert!(!stuck.reached);
        assert!(simulate_navigation(&truth, Cell::new(0, 0), goal, &base, &mut never).is_err());
    }

    fn small_world() -> ClassMap {
        // 96x96: border, two rooms and a side room joined by doors.
        let n = 96;
        let mut m = ClassMap::filled(n, n, Class::Free);
        for y in 0..n {
            for x in 0..n {
                let border = x < 2 || y < 2 || x >= n - 2 || y >= n - 2;
                let wall = x == 48 && !(40..50).contains(&y);
                let side = y == 70 && x > 48 && !(70..78).contains(&x);
                if border {
                    m.set(x, y, Class::Outside);
                } else if wall || side {
                    m.set(x, y, Class::Occupied);
                }
            }
        }
        m
    }

    #[test]
    fn every_strategy_explores_and_stops_with_distinct_targets() {
        let truth = small_world();
        let starts = [Cell::new(10, 10), Cell::new(12, 80), Cell::new(30, 45)];
        for algorithm in [
            ExploreAlgorithm::Lawnmower,
            ExploreAlgorithm::KMeansU,
            ExploreAlgorithm::KMeansR,
            ExploreAlgorithm::KMeansU2,
        ] {
            let cfg = ExploreSimConfig {
                explore: ExploreParams {
                    algorithm,
                    footprint: 16,
                    seed: 5,
                    ..Default::default()
                },
                max_step: 8,
                max_steps: 400,
            };
            // U2 needs a variance: the oracle says it is uncertain wherever it has not looked.
            let mut pred = |k: &KnownMap| -> Result<Prediction, PlanError> {
                let unc = k.known.iter().map(|&b| if b { 0.0 } else { 1.0 }).collect();
                Ok(Prediction {
                    map: truth.clone(),
                    uncertainty: Some(unc),
                })
            };
            let run = simulate_exploration(&truth, &starts, &cfg, Some(&mut pred)).unwrap();
            assert!(
                run.done,
                "{algorithm:?} did not finish in {} steps",
                run.steps
            );
            assert!(run.coverage.windows(2).all(|w| w[1] >= w[0]));
            let cov = *run.coverage.last().unwrap();
            for d in &run.decisions {
                let mut t = d.targets.clone();
                t.sort();
                t.dedup();
                assert_eq!(
                    t.len(),
                    d.targets.len(),
                    "{algorithm:?}: shared target in {d:?}"
                );
            }
            assert!(run
                .robots
                .iter()
                .all(|c| truth.get(c.x, c.y) == Class::Free));
            assert_eq!(run.accuracy.len(), run.steps + 1);
            match algorithm {
                // Sweeps end only when every reachable cell is seen.
                ExploreAlgorithm::Lawnmower => assert!(cov > 0.99, "lawnmower coverage {cov}"),
                ExploreAlgorithm::KMeansR => {
                    assert_eq!(run.decisions.last().unwrap().phase, ExplorePhase::Return);
                    let mid = crate::planning::Point { x: 47.5, y: 47.5 };
                    assert!(
                        run.robots.iter().all(|r| r.to_point().dist(mid) < 3.0),
                        "{:?}",
                        run.robots
                    );
                }
                _ => assert!(cov > 0.3, "{algorithm:?} coverage {cov}"),
            }
            eprintln!("{algorithm:?}: {} steps, coverage {cov:.3}", run.steps);
        }
    }

    #[test]
    fn random_requests_get_answers_or_errors_never_panics() {
        use crate::planning::explore::ExploreState;
        use rand::{Rng, SeedableRng};
        use rand_chacha::ChaCha8Rng;
        let mut rng = ChaCha8Rng::seed_from_u64(99);
        let classes = [Class::Free, Class::Free, Class::Occupied, Class::Outside];
        let mut ok = 0;
        for trial in 0..300 {
            let (w, h) = (rng.random_range(1..40), rng.random_range(1..40));
            let mut truth = ClassMap::filled(w, h, Class::Free);
            for c in truth.data.iter_mut() {
                *c = classes[rng.random_range(0..4)];
            }
            let known: Vec<bool> = (0..w * h).map(|_| rng.random_bool(0.5)).collect();
            let cell = |rng: &mut ChaCha8Rng| {
                Cell::new(rng.random_range(0..w + 2), rng.random_range(0..h + 2))
            };
            let odd = [0.0f32, -1.0, f32::NAN, f32::INFINITY, 2.5, 1e9];
            let policy = match trial % 4 {
                0 => UnknownPolicy::Free,
                1 => UnknownPolicy::Lethal,
                2 => UnknownPolicy::Predicted,
                _ => UnknownPolicy::PredictedWithPenalty {
                    threshold: odd[rng.random_range(0..odd.len())],
                    penalty: odd[rng.random_range(0..odd.len())],
                },
            };
            let params = NavigateParams {
                costmap: CostmapParams {
                    inscribed_radius: odd[rng.random_range(0..odd.len())].min(3.0),
                    inflation_radius: odd[rng.random_range(0..odd.len())],
                    unknown: policy,
                    ..Default::default()
                },
                max_step: rng.random_range(0..20),
            };
            let unc: Vec<f32> = (0..w * h).map(|_| rng.random()).collect();
            let input = CostmapInput {
                map: &truth,
                known: Some(&known),
                predicted: rng.random_bool(0.8).then_some(&truth),
                uncertainty: rng.random_bool(0.8).then_some(&unc[..]),
            };
            let (s, g) = (cell(&mut rng), cell(&mut rng));
            if let Ok(d) = navigate_step(&input, s, g, &params) {
                assert_eq!(d.path.start(), Some(s));
                assert_eq!(d.path.goal(), Some(g));
                assert!(d.waypoint_index <= params.max_step);
                ok += 1;
            }
            let robots: Vec<Cell> = (0..rng.random_range(0..5))
                .map(|_| cell(&mut rng))
                .collect();
            let state = ExploreState {
                known: truth.clone(),
                explored: known.clone(),
                robots: robots.clone(),
                prev_centres: vec![],
                phase: if rng.random_bool(0.3) {
                    ExplorePhase::Return
                } else {
                    ExplorePhase::Explore
                },
                variance: rng.random_bool(0.5).then(|| unc.clone()),
            };
            let alg = [
                ExploreAlgorithm::Lawnmower,
                ExploreAlgorithm::KMeansU,
                ExploreAlgorithm::KMeansR,
                ExploreAlgorithm::KMeansU2,
            ][trial % 4];
            let ep = ExploreParams {
                algorithm: alg,
                footprint: rng.random_range(0..12),
                distance: if rng.random_bool(0.5) {
                    crate::planning::AssignDistance::PathLength
                } else {
                    crate::planning::AssignDistance::Euclidean
                },
                ..Default::default()
            };
            if let Ok(d) = explore_step(&state, &ep) {
                assert_eq!(d.targets.len(), robots.len());
                assert!(d.targets.iter().all(|t| t.in_bounds(w, h)));
                ok += 1;
            }
            let mut k = KnownMap::new(truth.clone(), known.clone()).unwrap();
            let path: Vec<Cell> = (0..rng.random_range(0..6))
                .map(|_| cell(&mut rng))
                .collect();
            let _ = advance(
                &truth,
                &mut k,
                s,
                &path,
                3,
                rng.random_range(0..6),
                MoveRule::ObservedOnly,
            );
            let _ = sense(&truth, &mut k, g, rng.random_range(0..8));
        }
        assert!(ok > 30, "too few valid requests to mean anything: {ok}");
    }
}
