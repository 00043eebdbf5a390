//! The exploration loop: a team senses, asks a strategy for one target per robot, each robot
//! plans its own way there on what the team knows and moves, and the team senses again. After
//! every strategy call the run records coverage and, when the strategy's answer came with a
//! prediction, the accuracy of the observed-plus-predicted map.
//!
//! Two motions ([`Motion`]):
//! - **ground** robots plan A* to their targets on what the team knows and move through observed
//!   free cells only, at most `max_step` moves a step;
//! - **aerial** robots (the paper's: they "fly at a height taller than the obstacles and do not
//!   collide with each other") fly a straight line towards their target, at most `flight_step`
//!   pixels a step (default 16, one patch), over walls and outside alike; a robot whose end cell
//!   another robot holds stays where it is, so no two share a cell. The room's extent is known
//!   beforehand, so coverage counts every pixel of the map, and the accuracy that ends a run is
//!   the whole map's.
//!
//! Either way every robot senses its footprint at the end of each step, not along the way, and
//! the team's observations are merged into one known map.
//!
//! How the targets are obtained is the [`ExplorePlanner`]'s business: [`LocalExplorer`] calls
//! [`explore_step`] in process, the study client asks the server's `/v1/plan/explore`. Each
//! robot's own route is planned here, with the same library call either way.

use std::future::Future;

use serde::{Deserialize, Serialize};

use super::metrics::{composite, coverage, map_accuracy};
use super::motion::{advance, MoveRule};
use super::sensing::{sense, KnownMap, DEFAULT_FOOTPRINT};
use super::Predictor;
use crate::grid::{Class, ClassMap};
use crate::planning::astar::astar;
use crate::planning::cell::{check_map, Cell, Point};
use crate::planning::costmap::{Costmap, CostmapParams, UnknownPolicy};
use crate::planning::error::PlanError;
use crate::planning::explore::{explore_step, ExploreParams, ExplorePhase, ExploreState, Motion};

/// What the loop asks for at each step.
#[derive(Debug, Clone, Copy)]
pub struct ExploreQuery<'a> {
    /// The team's merged knowledge.
    pub known: &'a KnownMap,
    pub robots: &'a [Cell],
    /// The previous answer's centres and phase (none and `Explore` at first).
    pub prev_centres: &'a [Point],
    pub phase: ExplorePhase,
    /// The sensor footprint, also the lawnmower's lane spacing.
    pub footprint: usize,
    pub motion: Motion,
}

/// One strategy answer.
#[derive(Debug, Clone, PartialEq)]
pub struct ExploreAnswer {
    /// One per robot, in the robots' order.
    pub targets: Vec<Cell>,
    pub centres: Vec<Point>,
    pub done: bool,
    pub phase: ExplorePhase,
    /// Cells the strategy considered; 0 when nothing reachable is left to explore.
    pub candidates: usize,
    /// The predicted classes of the whole map the strategy saw, when it predicted; the run's
    /// accuracy is measured on it. The run keeps answers without it.
    pub prediction: Option<ClassMap>,
}

/// Obtains one step's targets.
pub trait ExplorePlanner {
    type Error: From<PlanError>;

    fn targets(
        &mut self,
        query: &ExploreQuery<'_>,
    ) -> impl Future<Output = Result<ExploreAnswer, Self::Error>>;
}

/// Picks targets in process with [`explore_step`].
pub struct LocalExplorer<'a> {
    /// The strategy; each query's footprint replaces `params.footprint`.
    pub params: ExploreParams,
    /// Asked every step when given: its classes are the measured prediction, its uncertainty the
    /// variance KMeans-U2 clusters on.
    pub predict: Option<Box<Predictor<'a>>>,
}

impl ExplorePlanner for LocalExplorer<'_> {
    type Error = PlanError;

    async fn targets(&mut self, q: &ExploreQuery<'_>) -> Result<ExploreAnswer, PlanError> {
        let pred = match self.predict.as_mut() {
            Some(p) => Some(p(q.known)?),
            None => None,
        };
        let (prediction, variance) = match pred {
            Some(p) => (Some(p.map), p.uncertainty),
            None => (None, None),
        };
        let state = ExploreState {
            known: q.known.map.clone(),
            explored: q.known.known.clone(),
            robots: q.robots.to_vec(),
            prev_centres: q.prev_centres.to_vec(),
            phase: q.phase,
            variance,
        };
        let params = ExploreParams {
            footprint: q.footprint,
            motion: q.motion,
            ..self.params
        };
        let d = explore_step(&state, &params)?;
        Ok(ExploreAnswer {
            targets: d.targets,
            centres: d.centres,
            done: d.done,
            phase: d.phase,
            candidates: d.candidates,
            prediction,
        })
    }
}

/// Aerial flight per step, pixels: one patch, a third of the footprint, so consecutive
/// footprints along a flight overlap and leave no gap.
pub const DEFAULT_FLIGHT_STEP: f64 = 16.0;

/// Where a straight flight from `from` towards `to` ends after at most `step` pixels: the cell
/// nearest the point that far along the line, or `to` itself when it is closer.
pub fn fly(from: Cell, to: Cell, step: f64) -> Cell {
    let d = from.dist(to);
    if d <= step {
        return to;
    }
    let t = step / d;
    let along = |a: usize, b: usize| (a as f64 + (b as f64 - a as f64) * t).round() as usize;
    Cell::new(along(from.x, to.x), along(from.y, to.y))
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ExploreSimConfig {
    pub footprint: usize,
    /// Most moves per robot per step (ground).
    pub max_step: usize,
    pub motion: Motion,
    /// Longest straight flight per robot per step, pixels (aerial).
    pub flight_step: f64,
    /// Step cap per run.
    pub max_steps: usize,
    /// Accuracy the prediction must reach; the run records the coverage when it first does.
    pub target: f64,
    /// End the run once both accuracies (all pixels, building only) have reached the target;
    /// aerial runs end once the whole map's has.
    pub stop_at_target: bool,
    /// Ignore a `done` that only says the k-means centres have stabilised: the run then ends
    /// only when nothing is left to explore or KMeans-R's team has gathered.
    pub until_target: bool,
}

impl Default for ExploreSimConfig {
    fn default() -> Self {
        ExploreSimConfig {
            footprint: DEFAULT_FOOTPRINT,
            max_step: 16,
            motion: Motion::Ground,
            flight_step: DEFAULT_FLIGHT_STEP,
            max_steps: 300,
            target: 0.95,
            stop_at_target: false,
            until_target: false,
        }
    }
}

/// Why an exploration run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ExploreStop {
    /// Both accuracies reached the target (with `stop_at_target`).
    Target,
    /// The strategy said done.
    Done,
    /// The step cap.
    Cap,
    /// A step changed nothing (same robots, knowledge, centres and phase), so every later step
    /// would repeat it.
    Stalled,
}

impl ExploreStop {
    pub fn as_str(self) -> &'static str {
        match self {
            ExploreStop::Target => "target",
            ExploreStop::Done => "done",
            ExploreStop::Cap => "cap",
            ExploreStop::Stalled => "stalled",
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct ExploreRun {
    pub steps: usize,
    pub stop: ExploreStop,
    /// Coverage after each step, starting with the initial sensing: the observed share of the
    /// building (the truth's non-outside pixels) for ground robots, of the whole map for aerial
    /// ones.
    pub coverage: Vec<f64>,
    /// Accuracy of the composite map (observed + predicted) against the truth over all pixels,
    /// one per step like `coverage` when the answers carried predictions, else empty.
    pub accuracy: Vec<f64>,
    /// Coverage and step at which the accuracy first reached the target, over all pixels and
    /// over the building only (the truth's non-outside pixels, the denominator of coverage).
    pub at_target: Option<(f64, usize)>,
    pub at_target_inside: Option<(f64, usize)>,
    /// Where the robots ended.
    pub robots: Vec<Cell>,
    /// Every answer in order, without its prediction.
    pub answers: Vec<ExploreAnswer>,
}

/// Runs multi-robot exploration on `truth` from `starts`; see the module docs. Robots are points
/// and do not block each other. Each robot plans A* to its target on what the team knows
/// (unknown as free, default inflation) and moves under [`MoveRule::ObservedOnly`]; a robot
/// already on its target, or with no path to it, holds its cell for the step.
pub async fn simulate_exploration<P: ExplorePlanner>(
    truth: &ClassMap,
    starts: &[Cell],
    cfg: &ExploreSimConfig,
    planner: &mut P,
) -> Result<ExploreRun, P::Error> {
    check_map("true map", truth)?;
    let (w, h) = (truth.width, truth.height);
    let aerial = cfg.motion == Motion::Aerial;
    if aerial && !(cfg.flight_step.is_finite() && cfg.flight_step >= 1.0) {
        return Err(PlanError::invalid(format!(
            "flight_step must be at least 1 pixel, got {}",
            cfg.flight_step
        ))
        .into());
    }
    let mut known = KnownMap::unknown(w, h);
    for (i, &s) in starts.iter().enumerate() {
        s.check(&format!("robot {i}"), w, h)?;
        if !aerial && truth.get(s.x, s.y) != Class::Free {
            return Err(PlanError::RobotBlocked { robot: i, cell: s }.into());
        }
        if aerial && starts[..i].contains(&s) {
            return Err(PlanError::invalid(format!("robots {i} and another start on {s}")).into());
        }
        sense(truth, &mut known, s, cfg.footprint)?;
    }
    let covered = |known: &KnownMap| -> Result<f64, PlanError> {
        if aerial {
            Ok(known.observed() as f64 / known.known.len().max(1) as f64)
        } else {
            coverage(truth, known)
        }
    };
    let plan_params = CostmapParams {
        unknown: UnknownPolicy::Free,
        ..CostmapParams::default()
    };
    let inside: Vec<bool> = truth.data.iter().map(|&c| c != Class::Outside).collect();
    let mut robots = starts.to_vec();
    let mut prev_centres = vec![];
    let mut phase = ExplorePhase::Explore;
    let mut run = ExploreRun {
        steps: 0,
        stop: ExploreStop::Cap,
        coverage: vec![covered(&known)?],
        accuracy: vec![],
        at_target: None,
        at_target_inside: None,
        robots: vec![],
        answers: vec![],
    };
    loop {
        let query = ExploreQuery {
            known: &known,
            robots: &robots,
            prev_centres: &prev_centres,
            phase,
            footprint: cfg.footprint,
            motion: cfg.motion,
        };
        let mut answer = planner.targets(&query).await?;
        if answer.targets.len() != robots.len() {
            return Err(PlanError::invalid(format!(
                "{} targets for {} robots",
                answer.targets.len(),
                robots.len()
            ))
            .into());
        }
        if let Some(predicted) = answer.prediction.take() {
            let comp = composite(&known, &predicted)?;
            let acc = map_accuracy(&comp, truth, None)?;
            let acc_inside = map_accuracy(&comp, truth, Some(&inside))?;
            run.accuracy.push(acc);
            let now = (*run.coverage.last().unwrap_or(&0.0), run.steps);
            if run.at_target_inside.is_none() && acc_inside >= cfg.target {
                run.at_target_inside = Some(now);
            }
            if run.at_target.is_none() && acc >= cfg.target {
                run.at_target = Some(now);
            }
        }
        let reached = run.at_target.is_some() && (aerial || run.at_target_inside.is_some());
        let finished = answer.candidates == 0 || answer.phase == ExplorePhase::Return;
        let targets = answer.targets.clone();
        let (centres, next_phase) = (answer.centres.clone(), answer.phase);
        let done = answer.done;
        run.answers.push(answer);
        if cfg.stop_at_target && reached {
            run.stop = ExploreStop::Target;
            break;
        }
        if done && (finished || !cfg.until_target) {
            run.stop = ExploreStop::Done;
            break;
        }
        if run.steps >= cfg.max_steps {
            run.stop = ExploreStop::Cap;
            break;
        }
        let before = (robots.clone(), known.observed());
        if aerial {
            for i in 0..robots.len() {
                let end = fly(robots[i], targets[i], cfg.flight_step);
                if !robots.contains(&end) {
                    robots[i] = end;
                }
                sense(truth, &mut known, robots[i], cfg.footprint)?;
            }
        }
        let costmap = if aerial {
            None
        } else {
            Some(Costmap::build(&known.input(None, None), &plan_params)?)
        };
        for (r, &t) in robots.iter_mut().zip(&targets) {
            let Some(costmap) = costmap.as_ref().filter(|_| *r != t) else {
                continue;
            };
            match astar(costmap, *r, t) {
                Ok(path) => {
                    let step = advance(
                        truth,
                        &mut known,
                        *r,
                        &path.cells,
                        cfg.max_step,
                        cfg.footprint,
                        MoveRule::ObservedOnly,
                    )?;
                    *r = step.position;
                }
                Err(PlanError::NoPath { .. } | PlanError::GoalBlocked(_)) => {}
                Err(e) => return Err(e.into()),
            }
        }
        run.steps += 1;
        run.coverage.push(covered(&known)?);
        let stalled = before == (robots.clone(), known.observed())
            && next_phase == phase
            && centres == prev_centres;
        prev_centres = centres;
        phase = next_phase;
        if stalled {
            // Same knowledge as before the step, hence the same prediction and accuracy.
            if let Some(&a) = run.accuracy.last() {
                run.accuracy.push(a);
            }
            run.stop = ExploreStop::Stalled;
            break;
        }
    }
    run.robots = robots;
    Ok(run)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::explore::ExploreAlgorithm;
    use crate::planning::sim::test_maps::{ready, small_world};
    use crate::planning::sim::Prediction;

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
                footprint: 16,
                max_step: 8,
                max_steps: 400,
                ..Default::default()
            };
            // U2 needs a variance: the oracle says it is uncertain wherever it has not looked.
            let oracle = truth.clone();
            let mut planner = LocalExplorer {
                params: ExploreParams {
                    algorithm,
                    seed: 5,
                    ..Default::default()
                },
                predict: Some(Box::new(move |k: &KnownMap| {
                    let unc = k.known.iter().map(|&b| if b { 0.0 } else { 1.0 }).collect();
                    Ok(Prediction {
                        map: oracle.clone(),
                        uncertainty: Some(unc),
                    })
                })),
            };
            let run = ready(simulate_exploration(&truth, &starts, &cfg, &mut planner)).unwrap();
            assert_eq!(
                run.stop,
                ExploreStop::Done,
                "{algorithm:?} did not finish in {} steps",
                run.steps
            );
            assert!(run.coverage.windows(2).all(|w| w[1] >= w[0]));
            assert_eq!(run.coverage.len(), run.steps + 1);
            let cov = *run.coverage.last().unwrap();
            for a in &run.answers {
                let mut t = a.targets.clone();
                t.sort();
                t.dedup();
                assert_eq!(
                    t.len(),
                    a.targets.len(),
                    "{algorithm:?}: shared target in {a:?}"
                );
                assert!(a.prediction.is_none());
            }
            assert!(run
                .robots
                .iter()
                .all(|c| truth.get(c.x, c.y) == Class::Free));
            assert_eq!(run.accuracy.len(), run.steps + 1);
            // An oracle's composite is the truth from the first step on.
            assert_eq!(run.at_target, Some((run.coverage[0], 0)));
            match algorithm {
                // Sweeps end only when every reachable cell is seen.
                ExploreAlgorithm::Lawnmower => assert!(cov > 0.99, "lawnmower coverage {cov}"),
                ExploreAlgorithm::KMeansR => {
                    assert_eq!(run.answers.last().unwrap().phase, ExplorePhase::Return);
                    let mid = Point { x: 47.5, y: 47.5 };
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

    /// 96x96: the left half free, a solid wall column at x = 40..44 with no door, the right part
    /// free; an outside band along the bottom.
    fn walled_off() -> ClassMap {
        let mut m = ClassMap::filled(96, 96, Class::Free);
        for y in 0..96 {
            for x in 0..96 {
                if (40..44).contains(&x) {
                    m.set(x, y, Class::Occupied);
                } else if y >= 80 {
                    m.set(x, y, Class::Outside);
                }
            }
        }
        m
    }

    fn aerial_cfg() -> ExploreSimConfig {
        ExploreSimConfig {
            footprint: 16,
            motion: Motion::Aerial,
            flight_step: 8.0,
            max_steps: 400,
            until_target: true,
            ..Default::default()
        }
    }

    #[test]
    fn aerial_robots_fly_over_walls_that_stop_ground_robots() {
        let truth = walled_off();
        let starts = [Cell::new(10, 10), Cell::new(20, 60)];
        let params = ExploreParams {
            algorithm: ExploreAlgorithm::KMeansU,
            seed: 3,
            ..Default::default()
        };
        let ground_cfg = ExploreSimConfig {
            motion: Motion::Ground,
            max_step: 8,
            ..aerial_cfg()
        };
        let mut blind = LocalExplorer {
            params,
            predict: None,
        };
        let ground = ready(simulate_exploration(
            &truth,
            &starts,
            &ground_cfg,
            &mut blind,
        ))
        .unwrap();
        assert!(
            ground.robots.iter().all(|r| r.x < 40),
            "{:?}",
            ground.robots
        );
        let mut flyer = LocalExplorer {
            params,
            predict: None,
        };
        let air = ready(simulate_exploration(
            &truth,
            &starts,
            &aerial_cfg(),
            &mut flyer,
        ))
        .unwrap();
        assert_eq!(air.stop, ExploreStop::Done);
        // Everything seen, the far side included: coverage here is over the whole map.
        assert_eq!(*air.coverage.last().unwrap(), 1.0);
        assert!(*ground.coverage.last().unwrap() < 0.6);
        // Some step ended over the wall or beyond it.
        let mut positions = vec![];
        let mut k = KnownMap::unknown(96, 96);
        for &s in &starts {
            sense(&truth, &mut k, s, 16).unwrap();
        }
        for a in &air.answers {
            positions.extend(a.targets.iter().copied());
        }
        assert!(positions.iter().any(|c| c.x >= 40), "{positions:?}");
        assert!(air.robots.iter().all(|r| r.in_bounds(96, 96)));
        // A robot may start over a wall when it flies, never when it drives.
        let over = [Cell::new(41, 10)];
        assert!(ready(simulate_exploration(
            &truth,
            &over,
            &aerial_cfg(),
            &mut flyer
        ))
        .is_ok());
        assert!(ready(simulate_exploration(&truth, &over, &ground_cfg, &mut blind)).is_err());
        let same = [Cell::new(5, 5), Cell::new(5, 5)];
        assert!(ready(simulate_exploration(
            &truth,
            &same,
            &aerial_cfg(),
            &mut flyer
        ))
        .is_err());
    }

    #[test]
    fn flights_are_straight_bounded_and_never_share_a_cell() {
        assert_eq!(
            fly(Cell::new(0, 0), Cell::new(30, 40), 10.0),
            Cell::new(6, 8)
        );
        assert_eq!(fly(Cell::new(5, 5), Cell::new(8, 9), 10.0), Cell::new(8, 9));
        assert_eq!(
            fly(Cell::new(50, 50), Cell::new(10, 50), 16.0),
            Cell::new(34, 50)
        );
        let truth = walled_off();
        let starts = [Cell::new(10, 10), Cell::new(80, 10), Cell::new(50, 70)];
        for algorithm in [ExploreAlgorithm::Lawnmower, ExploreAlgorithm::KMeansR] {
            let mut planner = LocalExplorer {
                params: ExploreParams {
                    algorithm,
                    seed: 1,
                    ..Default::default()
                },
                predict: None,
            };
            let cfg = aerial_cfg();
            let run = ready(simulate_exploration(&truth, &starts, &cfg, &mut planner)).unwrap();
            assert_eq!(run.stop, ExploreStop::Done, "{algorithm:?}");
            let mut seen = run.robots.clone();
            seen.sort();
            seen.dedup();
            assert_eq!(
                seen.len(),
                3,
                "{algorithm:?} robots share a cell: {:?}",
                run.robots
            );
            assert!(run.coverage.windows(2).all(|w| w[1] >= w[0]));
        }
    }

    #[test]
    fn aerial_runs_end_on_the_whole_map_accuracy() {
        // The predictor says Free everywhere: right on the free floor, wrong on the wall and the
        // outside band, so the whole map is 95 % right only once most of those are observed.
        let truth = walled_off();
        let starts = [Cell::new(10, 10), Cell::new(60, 10)];
        let mut planner = LocalExplorer {
            params: ExploreParams {
                algorithm: ExploreAlgorithm::KMeansU,
                seed: 2,
                ..Default::default()
            },
            predict: Some(Box::new(|_: &KnownMap| {
                Ok(Prediction {
                    map: ClassMap::filled(96, 96, Class::Free),
                    uncertainty: None,
                })
            })),
        };
        let cfg = ExploreSimConfig {
            stop_at_target: true,
            ..aerial_cfg()
        };
        let run = ready(simulate_exploration(&truth, &starts, &cfg, &mut planner)).unwrap();
        assert_eq!(run.stop, ExploreStop::Target, "{run:?}");
        let (cov, step) = run.at_target.unwrap();
        assert_eq!(step, run.steps);
        assert!(run.accuracy[step] >= 0.95);
        assert!(
            run.accuracy[..step].iter().all(|&a| a < 0.95),
            "{:?}",
            run.accuracy
        );
        assert_eq!(cov, run.coverage[step]);
        // Before any move the whole-map accuracy is the free share plus what was seen.
        let wrong = truth.data.iter().filter(|&&c| c != Class::Free).count() as f64;
        assert!(run.accuracy[0] < 1.0 - wrong / (96.0 * 96.0) + 0.06);
    }

    #[test]
    fn runs_stop_at_the_target_the_cap_or_when_done() {
        let truth = small_world();
        let starts = [Cell::new(10, 10), Cell::new(12, 80)];
        let params = ExploreParams {
            algorithm: ExploreAlgorithm::KMeansU,
            seed: 5,
            ..Default::default()
        };
        let base = ExploreSimConfig {
            footprint: 16,
            max_step: 8,
            ..Default::default()
        };
        // Without a predictor nothing is measured and the target is never reached.
        let mut blind = LocalExplorer {
            params,
            predict: None,
        };
        let capped = ExploreSimConfig {
            max_steps: 3,
            stop_at_target: true,
            ..base
        };
        let run = ready(simulate_exploration(&truth, &starts, &capped, &mut blind)).unwrap();
        assert_eq!((run.stop, run.steps), (ExploreStop::Cap, 3));
        assert!(run.accuracy.is_empty() && run.at_target.is_none());
        assert_eq!(run.answers.len(), 4);
        // A perfect prediction meets the target before the first move.
        let oracle = truth.clone();
        let mut seer = LocalExplorer {
            params,
            predict: Some(Box::new(move |_: &KnownMap| {
                Ok(Prediction {
                    map: oracle.clone(),
                    uncertainty: None,
                })
            })),
        };
        let run = ready(simulate_exploration(&truth, &starts, &capped, &mut seer)).unwrap();
        assert_eq!((run.stop, run.steps), (ExploreStop::Target, 0));
        // A robot walled into its cell has nothing left to explore: done before any move.
        let mut cell = ClassMap::filled(20, 20, Class::Occupied);
        cell.set(10, 10, Class::Free);
        let run = ready(simulate_exploration(
            &cell,
            &[Cell::new(10, 10)],
            &capped,
            &mut blind,
        ));
        let run = run.unwrap();
        assert_eq!((run.stop, run.steps), (ExploreStop::Done, 0), "{run:?}");
        assert!(ready(simulate_exploration(
            &truth,
            &[Cell::new(0, 0)],
            &base,
            &mut blind
        ))
        .is_err());
    }
}
