//! The simulation the planners are evaluated under, written once for every caller: the library's
//! tests, the server's tests and the study clients. The rules are the step semantics of the
//! [`crate::planning`] module docs.
//!
//! - [`sensing`]: a robot's knowledge ([`KnownMap`]) and sensing its footprint
//!   ([`crate::grid::footprint_window`]);
//! - [`motion`]: one robot's moves along a plan against the true map ([`advance`]);
//! - [`navigation`]: the navigation loop ([`simulate_navigation`]);
//! - [`exploration`]: the multi-robot exploration loop ([`simulate_exploration`]);
//! - [`metrics`]: coverage and map accuracy.
//!
//! Both loops are generic over how a step's decision is obtained ([`NavigatePlanner`],
//! [`ExplorePlanner`]): in process ([`LocalNavigator`], [`LocalExplorer`]) or from a server over
//! HTTP (the study clients). The loops are `async` for the HTTP case; the local planners never
//! wait, so their runs complete on the first poll of any executor.

pub mod exploration;
pub mod metrics;
pub mod motion;
pub mod navigation;
pub mod sensing;

pub use exploration::{
    fly, simulate_exploration, ExploreAnswer, ExplorePlanner, ExploreQuery, ExploreRun,
    ExploreSimConfig, ExploreStop, LocalExplorer, DEFAULT_FLIGHT_STEP,
};
pub use metrics::{composite, coverage, map_accuracy};
pub use motion::{advance, move_blocker, MoveRule, StepOutcome, StopReason};
pub use navigation::{
    simulate_navigation, LocalNavigator, NavEnd, NavQuery, NavRun, NavSimConfig, NavigatePlanner,
};
pub use sensing::{sense, KnownMap, DEFAULT_FOOTPRINT};

use super::error::PlanError;
use crate::grid::ClassMap;

/// Whatever supplies a local planner's predictions: a model, or an oracle in tests.
pub type Predictor<'a> = dyn FnMut(&KnownMap) -> Result<Prediction, PlanError> + 'a;

/// A model's view of a known map: predicted classes and, optionally, per-pixel uncertainty.
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    pub map: ClassMap,
    pub uncertainty: Option<Vec<f32>>,
}

#[cfg(test)]
pub(crate) mod test_maps {
    use super::{KnownMap, PlanError, Prediction};
    use crate::grid::{Class, ClassMap};
    use std::future::Future;
    use std::task::{Context, Poll, Waker};

    /// The output of a future that completes without waiting, as the local planners' runs do.
    pub fn ready<F: Future>(fut: F) -> F::Output {
        let mut fut = std::pin::pin!(fut);
        match fut.as_mut().poll(&mut Context::from_waker(Waker::noop())) {
            Poll::Ready(out) => out,
            Poll::Pending => panic!("a local simulation waited"),
        }
    }

    /// 224x224, an Outside border, a thick wall across the middle with one corridor far to the
    /// right, and a partition wall in the lower half: start and goal face each other across the
    /// wall, so an optimistic planner first heads straight for it.
    pub fn rooms_and_corridor() -> ClassMap {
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

    /// 96x96: border, two rooms and a side room joined by doors.
    pub fn small_world() -> ClassMap {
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

    /// A predictor that knows the truth.
    pub fn oracle(truth: &ClassMap) -> impl FnMut(&KnownMap) -> Result<Prediction, PlanError> + '_ {
        move |_| {
            Ok(Prediction {
                map: truth.clone(),
                uncertainty: None,
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Class;
    use crate::planning::cell::Cell;
    use crate::planning::costmap::{CostmapInput, CostmapParams, UnknownPolicy};
    use crate::planning::explore::{explore_step, ExploreAlgorithm, ExploreParams, ExplorePhase};
    use crate::planning::navigate::{navigate_step, NavigateParams};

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
                horizon: [
                    crate::planning::navigate::Horizon::All,
                    crate::planning::navigate::Horizon::FovRings(rng.random_range(0..5)),
                ][rng.random_range(0..2)],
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
