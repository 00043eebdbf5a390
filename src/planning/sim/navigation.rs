//! The navigation loop: one robot senses, asks for a plan on what it knows, follows it against
//! the true map, and repeats until it stands on the goal, no path is left, or its steps run out.
//!
//! How a step's plan is obtained is the [`NavigatePlanner`]'s business: [`LocalNavigator`] calls
//! [`navigate_step`] in process, the study client asks the server's `/v1/plan/navigate`. Both see
//! the same [`NavQuery`], so a run differs between them only if their answers do.

use std::future::Future;

use serde::{Deserialize, Serialize};

use super::motion::{advance, MoveRule, StopReason};
use super::sensing::{sense, KnownMap, DEFAULT_FOOTPRINT};
use super::Predictor;
use crate::grid::{Class, ClassMap};
use crate::planning::cell::{check_map, move_len, Cell};
use crate::planning::costmap::{CostmapParams, UnknownPolicy};
use crate::planning::error::PlanError;
use crate::planning::navigate::{navigate_step, Horizon, NavigateParams};

/// What the loop asks for at each step.
#[derive(Debug, Clone, Copy)]
pub struct NavQuery<'a> {
    pub known: &'a KnownMap,
    pub robot: Cell,
    pub goal: Cell,
    /// How unobserved cells are costed; a policy that uses a prediction has the planner predict
    /// the unobserved cells from `known`.
    pub policy: UnknownPolicy,
    /// Most moves of the leg.
    pub max_step: usize,
    /// How far past the observed cells a predictive leg may go.
    pub horizon: Horizon,
}

/// Obtains one step's plan.
pub trait NavigatePlanner {
    type Error: From<PlanError>;

    /// The leg the robot should follow now: the planned path from `query.robot` up to and
    /// including its waypoint (see [`crate::planning::navigate`]), or `None` when no path to
    /// the goal exists under the query's policy.
    fn plan(
        &mut self,
        query: &NavQuery<'_>,
    ) -> impl Future<Output = Result<Option<Vec<Cell>>, Self::Error>>;
}

/// Plans in process with [`navigate_step`].
pub struct LocalNavigator<'a> {
    /// Costmap shape; each query's policy replaces its `unknown`.
    pub costmap: CostmapParams,
    /// Asked whenever a query's policy uses a prediction.
    pub predict: Option<Box<Predictor<'a>>>,
}

impl NavigatePlanner for LocalNavigator<'_> {
    type Error = PlanError;

    async fn plan(&mut self, q: &NavQuery<'_>) -> Result<Option<Vec<Cell>>, PlanError> {
        let pred = if q.policy.uses_prediction() {
            let predict = self.predict.as_mut().ok_or_else(|| {
                PlanError::invalid("a prediction policy needs a predictor to navigate with")
            })?;
            Some(predict(q.known)?)
        } else {
            None
        };
        let input = q.known.input(
            pred.as_ref().map(|p| &p.map),
            pred.as_ref().and_then(|p| p.uncertainty.as_deref()),
        );
        let params = NavigateParams {
            costmap: CostmapParams {
                unknown: q.policy,
                ..self.costmap
            },
            max_step: q.max_step,
            horizon: q.horizon,
        };
        match navigate_step(&input, q.robot, q.goal, &params) {
            Ok(d) => Ok(Some(d.path.cells[..=d.waypoint_index].to_vec())),
            Err(PlanError::NoPath { .. }) => Ok(None),
            Err(e) => Err(e),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct NavSimConfig {
    pub policy: UnknownPolicy,
    /// Most moves per step.
    pub max_step: usize,
    /// How far past the observed cells a predictive step may go.
    pub horizon: Horizon,
    pub footprint: usize,
    /// Step cap per run.
    pub max_steps: usize,
}

impl Default for NavSimConfig {
    fn default() -> Self {
        NavSimConfig {
            policy: UnknownPolicy::Free,
            max_step: NavigateParams::default().max_step,
            horizon: Horizon::All,
            footprint: DEFAULT_FOOTPRINT,
            max_steps: 500,
        }
    }
}

/// How a navigation run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NavEnd {
    Goal,
    NoPath,
    /// The step cap.
    Cap,
}

impl NavEnd {
    pub fn as_str(self) -> &'static str {
        match self {
            NavEnd::Goal => "goal",
            NavEnd::NoPath => "no_path",
            NavEnd::Cap => "cap",
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NavRun {
    pub end: NavEnd,
    pub steps: usize,
    /// Pixels travelled (1 per straight move, sqrt 2 per diagonal).
    pub distance: f64,
    /// Steps that ended before a cell that was blocked in the truth.
    pub surprises: usize,
    /// Steps planned without the prediction because it left no route to the goal.
    pub fallbacks: usize,
    /// Position after each step, the start first.
    pub waypoints: Vec<Cell>,
    /// Every cell travelled through, the start first.
    pub route: Vec<Cell>,
}

impl NavRun {
    /// Whether the robot ended on the goal.
    pub fn reached(&self) -> bool {
        self.end == NavEnd::Goal
    }
}

/// Drives one robot from `start` to `goal` on `truth`: it senses, then every step follows the
/// leg `planner` gives for what it knows, under [`MoveRule::TrustPath`] when the policy uses a
/// prediction and [`MoveRule::ObservedOnly`] otherwise, and senses again. When the prediction
/// leaves no route to the goal (a door predicted shut, say), that step is planned with unknown
/// as free and trusts only what has been observed (a fallback), so a wrong prediction costs
/// steps but never strands the robot where the optimistic planner would go on.
pub async fn simulate_navigation<P: NavigatePlanner>(
    truth: &ClassMap,
    start: Cell,
    goal: Cell,
    cfg: &NavSimConfig,
    planner: &mut P,
) -> Result<NavRun, P::Error> {
    check_map("true map", truth)?;
    let (w, h) = (truth.width, truth.height);
    start.check("start", w, h)?;
    goal.check("goal", w, h)?;
    if truth.get(start.x, start.y) != Class::Free {
        return Err(PlanError::StartBlocked(start).into());
    }
    if truth.get(goal.x, goal.y) != Class::Free {
        return Err(PlanError::GoalBlocked(goal).into());
    }
    let mut known = KnownMap::unknown(w, h);
    sense(truth, &mut known, start, cfg.footprint)?;
    let mut pos = start;
    let mut run = NavRun {
        end: NavEnd::Cap,
        steps: 0,
        distance: 0.0,
        surprises: 0,
        fallbacks: 0,
        waypoints: vec![pos],
        route: vec![pos],
    };
    while pos != goal && run.steps < cfg.max_steps {
        let mut policy = cfg.policy;
        let ask = |policy| NavQuery {
            known: &known,
            robot: pos,
            goal,
            policy,
            max_step: cfg.max_step,
            horizon: cfg.horizon,
        };
        let mut leg = planner.plan(&ask(policy)).await?;
        if leg.is_none() && policy.uses_prediction() {
            run.fallbacks += 1;
            policy = UnknownPolicy::Free;
            leg = planner.plan(&ask(policy)).await?;
        }
        let Some(leg) = leg else {
            run.end = NavEnd::NoPath;
            break;
        };
        let rule = if policy.uses_prediction() {
            MoveRule::TrustPath
        } else {
            MoveRule::ObservedOnly
        };
        let step = advance(
            truth,
            &mut known,
            pos,
            &leg,
            cfg.max_step,
            cfg.footprint,
            rule,
        )?;
        for m in leg[..=step.moved].windows(2) {
            run.distance += move_len(m[0], m[1]);
            run.route.push(m[1]);
        }
        if matches!(step.stop, StopReason::Blocked { .. }) {
            run.surprises += 1;
        }
        pos = step.position;
        run.steps += 1;
        run.waypoints.push(pos);
    }
    if pos == goal {
        run.end = NavEnd::Goal;
    }
    Ok(run)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::astar::astar;
    use crate::planning::cell::route_len;
    use crate::planning::costmap::Costmap;
    use crate::planning::sim::test_maps::{oracle, ready, rooms_and_corridor};

    #[test]
    fn an_oracle_prediction_needs_fewer_steps_than_an_optimistic_planner() {
        let truth = rooms_and_corridor();
        let (start, goal) = (Cell::new(40, 60), Cell::new(40, 170));
        let base = NavSimConfig {
            max_step: 32,
            ..Default::default()
        };
        let predictive = NavSimConfig {
            policy: UnknownPolicy::Predicted,
            ..base
        };
        let mut blind = LocalNavigator {
            costmap: CostmapParams::default(),
            predict: None,
        };
        let mut seer = LocalNavigator {
            costmap: CostmapParams::default(),
            predict: Some(Box::new(oracle(&truth))),
        };
        let optimistic =
            ready(simulate_navigation(&truth, start, goal, &base, &mut blind)).unwrap();
        let foreseen = ready(simulate_navigation(
            &truth,
            start,
            goal,
            &predictive,
            &mut seer,
        ))
        .unwrap();
        assert!(
            optimistic.reached() && foreseen.reached(),
            "{optimistic:?} {foreseen:?}"
        );
        for run in [&optimistic, &foreseen] {
            assert_eq!(run.end, NavEnd::Goal);
            assert_eq!(run.waypoints.first(), Some(&start));
            assert_eq!(run.waypoints.last(), Some(&goal));
            assert_eq!(run.route.first(), Some(&start));
            assert_eq!(run.route.last(), Some(&goal));
            assert!(run.route.iter().all(|c| truth.get(c.x, c.y) == Class::Free));
            assert_eq!(run.waypoints.len(), run.steps + 1);
            assert!((run.distance - route_len(&run.route)).abs() < 1e-9);
            assert_eq!(run.fallbacks, 0);
        }
        // Trusting a perfect prediction never runs into a wall.
        assert_eq!(foreseen.surprises, 0);
        eprintln!(
            "oracle {} steps / {:.0} px, optimistic {} steps / {:.0} px",
            foreseen.steps, foreseen.distance, optimistic.steps, optimistic.distance
        );
        assert!(foreseen.steps < optimistic.steps);
        assert!(foreseen.distance < optimistic.distance);
        // With perfect knowledge each step but the last uses the whole step budget.
        let optimal = astar(
            &Costmap::from_observed(&truth, &CostmapParams::default()).unwrap(),
            start,
            goal,
        )
        .unwrap();
        assert_eq!(foreseen.steps, (optimal.cells.len() - 1).div_ceil(32));
        // The pessimistic planner cannot leave what it has seen and fails cleanly.
        let pessimist = NavSimConfig {
            policy: UnknownPolicy::Lethal,
            ..base
        };
        let stuck = ready(simulate_navigation(
            &truth, start, goal, &pessimist, &mut blind,
        ))
        .unwrap();
        assert_eq!((stuck.reached(), stuck.end), (false, NavEnd::NoPath));
        let cap = NavSimConfig {
            max_steps: 2,
            ..base
        };
        let short = ready(simulate_navigation(&truth, start, goal, &cap, &mut blind)).unwrap();
        assert_eq!((short.end, short.steps), (NavEnd::Cap, 2));
        let wall = Cell::new(0, 0);
        assert!(ready(simulate_navigation(&truth, wall, goal, &base, &mut blind)).is_err());
        // A prediction policy without a predictor is an error, not a silent optimist.
        assert!(ready(simulate_navigation(
            &truth,
            start,
            goal,
            &predictive,
            &mut blind
        ))
        .is_err());
    }

    #[test]
    fn wider_horizons_need_no_more_steps_and_a_blind_guess_meets_surprises() {
        let truth = rooms_and_corridor();
        let (start, goal) = (Cell::new(40, 60), Cell::new(40, 170));
        let cfg = |horizon| NavSimConfig {
            policy: UnknownPolicy::Predicted,
            max_step: 10_000,
            horizon,
            ..Default::default()
        };
        let horizons = [
            Horizon::FovRings(1),
            Horizon::FovRings(2),
            Horizon::FovRings(3),
            Horizon::All,
        ];
        let mut steps = vec![];
        for h in horizons {
            let mut seer = LocalNavigator {
                costmap: CostmapParams::default(),
                predict: Some(Box::new(oracle(&truth))),
            };
            let run = ready(simulate_navigation(&truth, start, goal, &cfg(h), &mut seer)).unwrap();
            assert!(run.reached() && run.surprises == 0, "{h}: {run:?}");
            // Every leg ends within the horizon of what was observed when it began: with k
            // rings the robot is never more than 16 k + 24 px (half the footprint) from the
            // previous step end.
            if let Some(reach) = h.reach() {
                for w in run.waypoints.windows(2) {
                    let d = w[0].x.abs_diff(w[1].x).max(w[0].y.abs_diff(w[1].y));
                    assert!(d <= reach + 24, "{h}: leg {w:?}");
                }
            }
            steps.push(run.steps);
        }
        assert!(steps.windows(2).all(|s| s[1] <= s[0]), "{steps:?}");
        assert!(steps[0] > steps[3], "{steps:?}");
        // A predictor that sees no walls at all: the robot runs into the wall it did not see
        // coming, stops before it, senses it and still arrives.
        let open = ClassMap::filled(224, 224, Class::Free);
        let mut guess = LocalNavigator {
            costmap: CostmapParams::default(),
            predict: Some(Box::new(oracle(&open))),
        };
        let run = ready(simulate_navigation(
            &truth,
            start,
            goal,
            &cfg(Horizon::FovRings(2)),
            &mut guess,
        ))
        .unwrap();
        assert!(run.reached() && run.surprises > 0, "{run:?}");
        assert!(run.route.iter().all(|c| truth.get(c.x, c.y) == Class::Free));
    }

    #[test]
    fn a_prediction_that_walls_the_goal_off_falls_back_to_the_observed_map() {
        let truth = rooms_and_corridor();
        let (start, goal) = (Cell::new(40, 60), Cell::new(40, 170));
        // A predictor that sees the corridor shut: no predicted route ever exists.
        let mut shut = truth.clone();
        for y in 100..124 {
            for x in 188..204 {
                shut.set(x, y, Class::Occupied);
            }
        }
        let mut wrong = LocalNavigator {
            costmap: CostmapParams::default(),
            predict: Some(Box::new(move |_: &KnownMap| {
                Ok(super::super::Prediction {
                    map: shut.clone(),
                    uncertainty: None,
                })
            })),
        };
        let cfg = NavSimConfig {
            policy: UnknownPolicy::Predicted,
            max_step: 32,
            ..Default::default()
        };
        let run = ready(simulate_navigation(&truth, start, goal, &cfg, &mut wrong)).unwrap();
        assert!(run.reached(), "{run:?}");
        assert!(run.fallbacks > 0 && run.fallbacks <= run.steps, "{run:?}");
    }
}
