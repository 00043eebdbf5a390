//! `/v1/plan/navigate` and `/v1/plan/explore`: stateless planning steps. The caller sends the
//! whole state each step (known map, robots, previous centres), so any replica can answer.
//! Step semantics are those of `planning` (see its module docs), the prediction is
//! `inference::predict_classes`; this file only maps JSON to those calls and back.

use axum::extract::State;
use axum::response::Response;
use axum::Json;

use crate::grid::ClassMap;
use crate::inference::{self, Spread, Timings, UncertaintyParams};
use crate::mapio::{encode, MaskSpec};
use crate::offload::cpu_bound;
use crate::planning::{
    explore_step, navigate_on, Cell, Costmap, CostmapInput, CostmapParams, ExploreAlgorithm,
    ExploreParams, ExploreState, NavigateParams, Point, UnknownPolicy,
};
use crate::server::error::{ApiError, ErrorBody};
use crate::server::extract::Body;
use crate::server::payload::{narrow, uncertainty_params, Loaded};
use crate::server::state::{Answer, SharedState};
use crate::server::wire::{
    Coords, ExploreRequest, ExploreResponse, MapRequest, NavigateRequest, NavigateResponse,
    UncertaintyOptions,
};

/// Converts between the request's cell coordinates and image cells.
struct Frame {
    coords: Coords,
    height: usize,
}

impl Frame {
    fn to_cell(&self, c: Cell, what: &str) -> Result<Cell, ApiError> {
        let y = match self.coords {
            Coords::Image => c.y,
            Coords::Grid => self.height.checked_sub(c.y + 1).ok_or_else(|| {
                ApiError::Validation(format!("{what} ({}, {}) is outside the map", c.x, c.y))
            })?,
        };
        Ok(Cell::new(c.x, y))
    }

    fn to_request(&self, c: Cell) -> Cell {
        match self.coords {
            Coords::Image => c,
            Coords::Grid => Cell::new(c.x, self.height - 1 - c.y),
        }
    }

    /// A continuous point between the request's frame and the image: the same row flip as for
    /// cells, its own inverse.
    fn flip_point(&self, p: Point) -> Point {
        match self.coords {
            Coords::Image => p,
            Coords::Grid => Point {
                x: p.x,
                y: self.height as f64 - 1.0 - p.y,
            },
        }
    }
}

/// The step's uncertainty settings, checked whether or not the step needs them.
fn uncertainty(o: Option<UncertaintyOptions>) -> Result<UncertaintyParams, ApiError> {
    let o = o.unwrap_or_default();
    uncertainty_params(o.n, o.sigma, o.seed)
}

/// The known map of a planning request as classes, framed for predicting what is unknown.
struct KnownMap {
    classes: ClassMap,
    loaded: Loaded,
}

impl KnownMap {
    fn load(st: &SharedState, map: &MapRequest) -> Result<KnownMap, ApiError> {
        let loaded = map.prepare(&st.limits, None, &MaskSpec::UnknownCells)?;
        Ok(KnownMap {
            classes: loaded.map.decoded.classes()?,
            loaded,
        })
    }

    fn known(&self) -> &[bool] {
        &self.loaded.prepared.input.known
    }

    fn frame(&self, coords: Coords) -> Frame {
        Frame {
            coords,
            height: self.classes.height,
        }
    }
}

fn classes_png(m: &ClassMap) -> Result<String, ApiError> {
    Ok(encode::base64_encode(&encode::encode_png_rgb(&m.to_rgb())?))
}

/// One navigation step: plan to the goal on the known (and optionally predicted) map and say
/// how far to move now.
#[utoipa::path(post, path = "/v1/plan/navigate", tag = "plan",
    request_body(content = NavigateRequest, content_type = "application/json"),
    responses(
        (status = 200, body = NavigateResponse,
            headers(("x-queue-time" = String), ("x-inference-time" = String), ("x-total-time" = String))),
        (status = 400, body = ErrorBody), (status = 401, body = ErrorBody), (status = 413, body = ErrorBody),
        (status = 415, body = ErrorBody),
        (status = 422, description = "robot in a wall, goal outside the map, bad parameters (`validation`); no route (`no_path`)", body = ErrorBody),
        (status = 429, body = ErrorBody, headers(("retry-after" = u64))), (status = 500, body = ErrorBody),
        (status = 503, body = ErrorBody), (status = 504, body = ErrorBody)
    ))]
pub async fn navigate(State(st): State<SharedState>, body: Body) -> Response {
    let s = st.clone();
    st.run("navigate", async move {
        let (req, unc, km) = cpu_bound(|| -> Result<_, ApiError> {
            let req: NavigateRequest = body.json()?;
            let unc = uncertainty(req.uncertainty)?;
            let km = KnownMap::load(&s, &req.map)?;
            Ok((req, unc, km))
        })?;
        let frame = km.frame(req.coords);
        let (start, goal) = (
            frame.to_cell(req.robot, "robot")?,
            frame.to_cell(req.goal, "goal")?,
        );
        let use_prediction = req.prediction.unwrap_or(true);
        let policy = req.unknown_policy.unwrap_or(if use_prediction {
            UnknownPolicy::Predicted
        } else {
            UnknownPolicy::Free
        });
        if policy.uses_prediction() && !use_prediction {
            return Err(ApiError::Validation(
                "unknown_policy needs a prediction, but `prediction` is false".into(),
            ));
        }
        let given = req.costmap.unwrap_or_default();
        // Its own `unknown` is overridden below, but checked like the rest: nothing is
        // accepted unread.
        given.validate()?;
        let params = NavigateParams {
            costmap: CostmapParams {
                unknown: policy,
                ..given
            },
            max_step: req.max_step.unwrap_or(NavigateParams::default().max_step),
            horizon: req.horizon.unwrap_or_default(),
        };
        params.costmap.validate()?;
        params.horizon.validate()?;
        let (predicted, uncertainty, timings) = if use_prediction {
            let spread = matches!(policy, UnknownPolicy::PredictedWithPenalty { .. })
                .then_some(Spread::Unobserved(unc));
            let p = inference::predict_classes(&s.engine, &km.loaded.prepared, spread).await?;
            (Some(p.classes), p.variance, p.timings)
        } else {
            (None, None, Timings::default())
        };
        // Costmap, A* and encoding grow with the map: off the runtime's threads.
        cpu_bound(|| {
            let input = CostmapInput {
                map: &km.classes,
                known: Some(km.known()),
                predicted: predicted.as_ref(),
                uncertainty: uncertainty.as_deref(),
            };
            input.validate(policy)?;
            let costmap = Costmap::build(&input, &params.costmap)?;
            let d = navigate_on(&costmap, &input, start, goal, &params)?;
            let costmap_png = if req.include_costmap {
                let img = image::GrayImage::from_raw(
                    costmap.width() as u32,
                    costmap.height() as u32,
                    costmap.to_nav2(),
                )
                .ok_or_else(|| ApiError::Internal("costmap size".into()))?;
                Some(encode::base64_encode(&encode::encode_png_gray(&img)?))
            } else {
                None
            };
            let resp = NavigateResponse {
                path: d.path.cells.iter().map(|&c| frame.to_request(c)).collect(),
                path_length: d.path.length(),
                path_cost: d.path.cost,
                waypoint: frame.to_request(d.waypoint),
                waypoint_index: d.waypoint_index,
                limit: d.limit,
                reached: d.reached,
                prediction_used: predicted.is_some(),
                unknown_policy: policy,
                prediction_png: match (&predicted, req.include_prediction) {
                    (Some(p), true) => Some(classes_png(p)?),
                    _ => None,
                },
                costmap_png,
                timings_ms: timings.into(),
            };
            Ok(Answer::new(Json(resp), timings))
        })
    })
    .await
}

/// One multi-robot exploration step: a distinct target per robot under the chosen strategy.
#[utoipa::path(post, path = "/v1/plan/explore", tag = "plan",
    request_body(content = ExploreRequest, content_type = "application/json"),
    responses(
        (status = 200, body = ExploreResponse,
            headers(("x-queue-time" = String), ("x-inference-time" = String), ("x-total-time" = String))),
        (status = 400, body = ErrorBody), (status = 401, body = ErrorBody), (status = 413, body = ErrorBody),
        (status = 415, body = ErrorBody),
        (status = 422, description = "robot in a wall, footprint larger than the map, bad parameters", body = ErrorBody),
        (status = 429, body = ErrorBody, headers(("retry-after" = u64))), (status = 500, body = ErrorBody),
        (status = 503, body = ErrorBody), (status = 504, body = ErrorBody)
    ))]
pub async fn explore(State(st): State<SharedState>, body: Body) -> Response {
    let s = st.clone();
    st.run("explore", async move {
        let (req, unc, km) = cpu_bound(|| -> Result<_, ApiError> {
            let req: ExploreRequest = body.json()?;
            let unc = uncertainty(req.uncertainty)?;
            let km = KnownMap::load(&s, &req.map)?;
            Ok((req, unc, km))
        })?;
        let frame = km.frame(req.coords);
        let robots = req
            .robots
            .iter()
            .map(|&r| frame.to_cell(r, "robot"))
            .collect::<Result<Vec<_>, _>>()?;
        let defaults = ExploreParams::default();
        let params = ExploreParams {
            algorithm: req.algorithm,
            footprint: req.footprint.unwrap_or(ExploreParams::default_footprint(
                km.classes.width,
                km.classes.height,
            )),
            seed: req.seed.unwrap_or(defaults.seed),
            stable_tol: req.stable_tol.unwrap_or(defaults.stable_tol),
            distance: req.distance.unwrap_or(defaults.distance),
            variance_threshold: req.variance_threshold.map(narrow),
            variance_quantile: req
                .variance_quantile
                .map(narrow)
                .unwrap_or(defaults.variance_quantile),
            u2_rule: req.u2_rule.unwrap_or(defaults.u2_rule),
            motion: req.motion.unwrap_or(defaults.motion),
            ..defaults
        };
        let explored = km.known().to_vec();
        let mut state = ExploreState {
            known: km.classes,
            explored,
            robots,
            prev_centres: req
                .prev_centres
                .iter()
                .map(|&p| frame.flip_point(p))
                .collect(),
            phase: req.phase,
            variance: None,
        };
        // Refuse a bad step before any model work.
        state.validate_before_variance(&params)?;
        let wants_u2 = params.algorithm == ExploreAlgorithm::KMeansU2;
        let (predicted, timings) = if wants_u2 || req.predict.unwrap_or(true) {
            let spread = wants_u2.then_some(Spread::Everywhere(unc));
            let p = inference::predict_classes(&s.engine, &km.loaded.prepared, spread).await?;
            state.variance = p.variance;
            (Some(p.classes), p.timings)
        } else {
            (None, Timings::default())
        };
        cpu_bound(|| {
            let d = explore_step(&state, &params)?;
            let known = &state.explored;
            let explored = known.iter().filter(|&&k| k).count() as f64 / known.len().max(1) as f64;
            let resp = ExploreResponse {
                targets: d.targets.iter().map(|&c| frame.to_request(c)).collect(),
                centres: d.centres.iter().map(|&p| frame.flip_point(p)).collect(),
                assignment: d.assignment,
                stabilised: d.stabilised,
                done: d.done,
                phase: d.phase,
                centre_shift: d.centre_shift,
                candidates: d.candidates,
                prediction_png: predicted.as_ref().map(classes_png).transpose()?,
                explored_fraction: explored,
                variance_threshold: d.variance_threshold,
                timings_ms: timings.into(),
            };
            Ok(Answer::new(Json(resp), timings))
        })
    })
    .await
}
