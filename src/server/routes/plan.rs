//! `/v1/plan/navigate` and `/v1/plan/explore`: stateless planning steps. The caller sends the
//! whole state each step (known map, robots, previous centres), so any replica can answer.
//! Step semantics are those of `planning` (see its module docs); this file only maps JSON to
//! those calls and runs the model where the step needs a prediction.

use axum::extract::State;
use axum::response::Response;
use axum::Json;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::grid::{Class, ClassMap};
use crate::inference::{self, Timings, UncertaintyParams};
use crate::mapio::{self, encode, MaskSpec, Modality, PrepareOptions};
use crate::planning::{
    explore_step, navigate_on, AssignDistance, Cell, Costmap, CostmapInput, CostmapParams,
    ExploreAlgorithm, ExploreParams, ExplorePhase, ExploreState, NavigateParams, PlanError, Point,
    UnknownPolicy,
};
use crate::server::error::{ApiError, ErrorBody};
use crate::server::extract::Body;
use crate::server::payload::MapRequest;
use crate::server::state::{Answer, SharedState};

/// Which way `y` runs in the request's cells: `image` (row 0 at the top, the default) or
/// `grid` (ROS OccupancyGrid rows, row 0 at the bottom).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Coords {
    #[default]
    Image,
    Grid,
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize, ToSchema)]
pub struct CellXY {
    pub x: usize,
    pub y: usize,
}

struct Frame {
    coords: Coords,
    height: usize,
}

impl Frame {
    fn to_cell(&self, c: CellXY, what: &str) -> Result<Cell, ApiError> {
        let y = match self.coords {
            Coords::Image => c.y,
            Coords::Grid => self.height.checked_sub(c.y + 1).ok_or_else(|| {
                ApiError::Validation(format!("{what} ({}, {}) is outside the map", c.x, c.y))
            })?,
        };
        Ok(Cell::new(c.x, y))
    }

    fn to_xy(&self, c: Cell) -> CellXY {
        CellXY {
            x: c.x,
            y: match self.coords {
                Coords::Image => c.y,
                Coords::Grid => self.height - 1 - c.y,
            },
        }
    }
}

/// The noise-perturbation settings used when a step needs uncertainty.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct UncertaintyOptions {
    pub n: Option<usize>,
    pub sigma: Option<f32>,
    pub seed: Option<u64>,
}

impl UncertaintyOptions {
    fn params(&self) -> UncertaintyParams {
        UncertaintyParams {
            samples: self.n.unwrap_or(inference::DEFAULT_SAMPLES),
            sigma: self.sigma.unwrap_or(inference::DEFAULT_SIGMA),
            seed: self.seed.unwrap_or(0),
        }
    }
}

/// The known map as classes plus the observed mask; planning needs labelled maps.
struct KnownMap {
    classes: ClassMap,
    known: Vec<bool>,
    input: mapio::MapInput,
}

fn known_map(st: &SharedState, map: &MapRequest) -> Result<KnownMap, ApiError> {
    let loaded = map.load(&st.limits)?;
    let d = loaded.decoded;
    let classes = match d.modality {
        Modality::Occupancy => ClassMap::from_rgb_nearest(&d.input.rgb),
        Modality::Binary => {
            let pal = d.palette.as_ref().ok_or_else(|| ApiError::Internal("binary map without palette".into()))?;
            let labels = mapio::to_labels(&d.input.rgb, pal);
            ClassMap {
                width: d.input.width(),
                height: d.input.height(),
                data: labels.iter().map(|&l| if l == 0 { Class::Free } else { Class::Occupied }).collect(),
            }
        }
        other => {
            return Err(ApiError::Validation(format!(
                "planning needs a labelled map: modality `occupancy` (3-class colours), `binary`, or an occupancy grid, not `{}`",
                serde_json::to_value(other).ok().and_then(|v| v.as_str().map(String::from)).unwrap_or_default()
            )))
        }
    };
    Ok(KnownMap {
        classes,
        known: d.input.known.clone(),
        input: d.input,
    })
}

/// Predicts the unknown part of the map (and optionally its uncertainty, raw or zeroed at
/// known pixels).
async fn predict(
    st: &SharedState,
    km: &KnownMap,
    threshold: Option<f32>,
    uncertainty: Option<(UncertaintyParams, bool)>,
    timings: &mut Timings,
) -> Result<(ClassMap, Option<Vec<f32>>), ApiError> {
    let opts = PrepareOptions {
        threshold: threshold.unwrap_or(mapio::mask::DEFAULT_THRESHOLD),
        limits: st.limits,
        ..PrepareOptions::default()
    };
    let prepared = mapio::prepare(&km.input, &MaskSpec::UnknownCells, &opts)?;
    let out = inference::inpaint(&st.engine, &prepared).await?;
    timings.queue += out.timings.queue;
    timings.inference += out.timings.inference;
    let predicted = st.engine.predictor().labels().classify(&out.composite);
    let variance = match uncertainty {
        None => None,
        Some((params, raw)) => {
            params.validate(st.engine.config().max_batch)?;
            let u = if raw {
                inference::uncertainty_raw(&st.engine, &prepared, &params).await?
            } else {
                inference::uncertainty(&st.engine, &prepared, &params).await?
            };
            timings.queue += u.timings.queue;
            timings.inference += u.timings.inference;
            Some(u.variance)
        }
    };
    Ok((predicted, variance))
}

fn classes_png(m: &ClassMap) -> Result<String, ApiError> {
    Ok(encode::base64_encode(&encode::encode_png_rgb(&m.to_rgb())?))
}

#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct NavigateRequest {
    /// The robot's current knowledge: unknown pixels (transparent, or unknown grid cells) are
    /// what it has not observed.
    pub map: MapRequest,
    pub robot: CellXY,
    pub goal: CellXY,
    #[serde(default)]
    pub coords: Coords,
    /// Use the model's prediction of unobserved cells (default true).
    pub prediction: Option<bool>,
    /// How unobserved cells are costed; default `{"kind": "predicted"}` with prediction,
    /// `{"kind": "free"}` without. `predicted_with_penalty` also computes the uncertainty.
    #[schema(value_type = Option<Object>)]
    pub unknown_policy: Option<UnknownPolicy>,
    /// Inflation and cost shape (pixels); `unknown` inside it is ignored in favour of `unknown_policy`.
    #[schema(value_type = Option<Object>)]
    pub costmap: Option<CostmapParams>,
    /// Most moves in this step (default 16).
    pub max_step: Option<usize>,
    pub uncertainty: Option<UncertaintyOptions>,
    /// Return the predicted map (class colours, PNG base64).
    #[serde(default)]
    pub include_prediction: bool,
    /// Return the Nav2 costmap (0..252 free/inflated, 253 inscribed, 254 lethal, 255 unknown) as a grey PNG, base64.
    #[serde(default)]
    pub include_costmap: bool,
}

#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct NavigateResponse {
    pub path: Vec<CellXY>,
    pub path_length: f64,
    pub path_cost: f64,
    /// Where to move in this step: `path[..=waypoint_index]`.
    pub waypoint: CellXY,
    pub waypoint_index: usize,
    /// Why the waypoint is there: goal, max_step or frontier.
    pub limit: String,
    pub reached: bool,
    pub prediction_used: bool,
    #[schema(value_type = Object)]
    pub unknown_policy: UnknownPolicy,
    pub prediction_png: Option<String>,
    pub costmap_png: Option<String>,
    pub timings_ms: super::predict::TimingsMs,
}

/// One navigation step: plan to the goal on the known (and optionally predicted) map and say
/// how far to move now.
#[utoipa::path(post, path = "/v1/plan/navigate", tag = "plan",
    request_body(content = NavigateRequest, content_type = "application/json"),
    responses(
        (status = 200, body = NavigateResponse),
        (status = 400, body = ErrorBody), (status = 413, body = ErrorBody), (status = 415, body = ErrorBody),
        (status = 422, description = "robot in a wall, goal outside the map, no path, bad parameters", body = ErrorBody),
        (status = 429, body = ErrorBody), (status = 503, body = ErrorBody), (status = 504, body = ErrorBody)
    ))]
pub async fn navigate(State(st): State<SharedState>, body: Body) -> Response {
    let s = st.clone();
    st.run("navigate", async move {
        let req: NavigateRequest = body.json()?;
        let km = known_map(&s, &req.map)?;
        let frame = Frame {
            coords: req.coords,
            height: km.classes.height,
        };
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
        let mut timings = Timings::default();
        let (predicted, uncertainty) = if use_prediction {
            let unc = matches!(policy, UnknownPolicy::PredictedWithPenalty { .. })
                .then(|| (req.uncertainty.unwrap_or_default().params(), false));
            let (p, u) = predict(&s, &km, req.map.threshold, unc, &mut timings).await?;
            (Some(p), u)
        } else {
            (None, None)
        };
        let params = NavigateParams {
            costmap: CostmapParams {
                unknown: policy,
                ..req.costmap.unwrap_or_default()
            },
            max_step: req.max_step.unwrap_or(NavigateParams::default().max_step),
        };
        params.costmap.validate()?;
        let input = CostmapInput {
            map: &km.classes,
            known: Some(&km.known),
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
            path: d.path.cells.iter().map(|&c| frame.to_xy(c)).collect(),
            path_length: d.path.length(),
            path_cost: d.path.cost,
            waypoint: frame.to_xy(d.waypoint),
            waypoint_index: d.waypoint_index,
            limit: serde_json::to_value(d.limit)
                .ok()
                .and_then(|v| v.as_str().map(String::from))
                .unwrap_or_default(),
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
    .await
}

#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ExploreRequest {
    /// The team's merged knowledge; unknown pixels are unexplored.
    pub map: MapRequest,
    pub robots: Vec<CellXY>,
    #[serde(default)]
    pub coords: Coords,
    /// lawnmower | kmeans_u | kmeans_r | kmeans_u2
    #[schema(value_type = String, example = "kmeans_u2")]
    pub algorithm: ExploreAlgorithm,
    /// Sensor footprint side in pixels (default 48 = 3x3 patches).
    pub footprint: Option<usize>,
    /// k-means seed (default 0).
    pub seed: Option<u64>,
    /// Largest centre move in pixels that still counts as stable (default 1).
    pub stable_tol: Option<f64>,
    /// KMeans-U2: explored cells whose variance exceeds this join the clustering. Default: the
    /// `variance_quantile` of the map's variance.
    pub variance_threshold: Option<f32>,
    /// KMeans-U2 default threshold rule, in (0, 1): default 0.9 (the top 10 % most uncertain).
    pub variance_quantile: Option<f32>,
    /// euclidean (default) or path_length.
    #[schema(value_type = Option<String>)]
    pub distance: Option<AssignDistance>,
    /// The `centres` of the previous step's answer (empty on the first step).
    #[serde(default)]
    #[schema(value_type = Vec<Object>)]
    pub prev_centres: Vec<Point>,
    /// The `phase` of the previous step's answer (explore | return).
    #[serde(default)]
    #[schema(value_type = Option<String>)]
    pub phase: ExplorePhase,
    pub uncertainty: Option<UncertaintyOptions>,
    /// Predict the whole map and return it (default true; KMeans-U2 predicts regardless).
    pub predict: Option<bool>,
}

#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct ExploreResponse {
    /// One target per robot, in the robots' order.
    pub targets: Vec<CellXY>,
    #[schema(value_type = Vec<Object>)]
    pub centres: Vec<Point>,
    pub assignment: Vec<Option<usize>>,
    pub stabilised: bool,
    pub done: bool,
    #[schema(value_type = String)]
    pub phase: ExplorePhase,
    pub centre_shift: Option<f64>,
    pub candidates: usize,
    /// Composite of observed and predicted classes (PNG base64), when predicted.
    pub prediction_png: Option<String>,
    /// Fraction of pixels observed.
    pub explored_fraction: f64,
    pub variance_threshold: Option<f32>,
    pub timings_ms: super::predict::TimingsMs,
}

fn quantile(values: &[f32], q: f32) -> f32 {
    let mut v: Vec<f32> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f32::total_cmp);
    v[((v.len() - 1) as f32 * q).round() as usize]
}

/// One multi-robot exploration step: a distinct target per robot under the chosen strategy.
#[utoipa::path(post, path = "/v1/plan/explore", tag = "plan",
    request_body(content = ExploreRequest, content_type = "application/json"),
    responses(
        (status = 200, body = ExploreResponse),
        (status = 400, body = ErrorBody), (status = 413, body = ErrorBody), (status = 415, body = ErrorBody),
        (status = 422, description = "zero or too many robots, robot in a wall, footprint larger than the map, bad parameters", body = ErrorBody),
        (status = 429, body = ErrorBody), (status = 503, body = ErrorBody), (status = 504, body = ErrorBody)
    ))]
pub async fn explore(State(st): State<SharedState>, body: Body) -> Response {
    let s = st.clone();
    st.run("explore", async move {
        let req: ExploreRequest = body.json()?;
        let km = known_map(&s, &req.map)?;
        let frame = Frame {
            coords: req.coords,
            height: km.classes.height,
        };
        let robots = req
            .robots
            .iter()
            .map(|&r| frame.to_cell(r, "robot"))
            .collect::<Result<Vec<_>, _>>()?;
        let defaults = ExploreParams::default();
        let mut params = ExploreParams {
            algorithm: req.algorithm,
            footprint: req.footprint.unwrap_or(defaults.footprint),
            seed: req.seed.unwrap_or(defaults.seed),
            stable_tol: req.stable_tol.unwrap_or(defaults.stable_tol),
            distance: req.distance.unwrap_or(defaults.distance),
            ..defaults
        };
        let q = req.variance_quantile.unwrap_or(0.9);
        if !(q.is_finite() && q > 0.0 && q < 1.0) {
            return Err(ApiError::Validation(format!(
                "variance_quantile {q} must be in (0, 1)"
            )));
        }
        // Cheap checks before any model work.
        params.validate(km.classes.width, km.classes.height)?;
        let precheck = ExploreState {
            known: km.classes.clone(),
            explored: km.known.clone(),
            robots: robots.clone(),
            prev_centres: req.prev_centres.clone(),
            phase: req.phase,
            variance: None,
        };
        if params.algorithm != ExploreAlgorithm::KMeansU2 {
            precheck.validate(&params)?;
        } else if robots.is_empty() || robots.len() > crate::planning::MAX_ROBOTS {
            return Err(PlanError::invalid(format!(
                "need 1..={} robots, got {}",
                crate::planning::MAX_ROBOTS,
                robots.len()
            ))
            .into());
        }
        let mut timings = Timings::default();
        let wants_u2 = params.algorithm == ExploreAlgorithm::KMeansU2;
        let (predicted, variance) = if wants_u2 || req.predict.unwrap_or(true) {
            let unc = wants_u2.then(|| (req.uncertainty.unwrap_or_default().params(), true));
            let (p, v) = predict(&s, &km, req.map.threshold, unc, &mut timings).await?;
            (Some(p), v)
        } else {
            (None, None)
        };
        if let Some(v) = &variance {
            params.variance_threshold = match req.variance_threshold {
                Some(t) => t,
                None => quantile(v, q),
            };
        } else if let Some(t) = req.variance_threshold {
            params.variance_threshold = t;
        }
        let state = ExploreState {
            variance,
            ..precheck
        };
        let d = explore_step(&state, &params)?;
        let explored =
            km.known.iter().filter(|&&k| k).count() as f64 / km.known.len().max(1) as f64;
        let resp = ExploreResponse {
            targets: d.targets.iter().map(|&c| frame.to_xy(c)).collect(),
            centres: d.centres.clone(),
            assignment: d.assignment.clone(),
            stabilised: d.stabilised,
            done: d.done,
            phase: d.phase,
            centre_shift: d.centre_shift,
            candidates: d.candidates,
            prediction_png: predicted.as_ref().map(classes_png).transpose()?,
            explored_fraction: explored,
            variance_threshold: wants_u2.then_some(params.variance_threshold),
            timings_ms: timings.into(),
        };
        Ok(Answer::new(Json(resp), timings))
    })
    .await
}
