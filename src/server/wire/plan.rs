//! `/v1/plan/navigate` and `/v1/plan/explore`: one stateless planning step each. The planner's
//! own types (`Cell`, `Point`, `UnknownPolicy`, ...) travel as they serialise; their schemas,
//! which the planner does not carry, are stated here with the limits the planner enforces.

use serde::{Deserialize, Serialize};
use utoipa::openapi::schema::{
    AllOfBuilder, ArrayBuilder, ObjectBuilder, OneOfBuilder, Schema, SchemaType, Type,
};
use utoipa::openapi::{Ref, RefOr};
use utoipa::ToSchema;

use super::map::{MapRequest, TimingsMs};
use crate::planning::costmap::{MAX_COST_FACTOR, MAX_INFLATION_RADIUS};
use crate::planning::navigate::MAX_FOV_RINGS;
use crate::planning::{
    AssignDistance, Cell, CostmapParams, ExploreAlgorithm, ExplorePhase, Horizon, Motion, Point,
    U2Rule, UnknownPolicy, WaypointLimit,
};

/// Which way `y` runs in the request's cells and centres, in and out: `image` (row 0 at the
/// top, the default) or `grid` (ROS OccupancyGrid rows, row 0 at the bottom).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Coords {
    #[default]
    Image,
    Grid,
}

/// The noise-perturbation settings used when a step needs uncertainty.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct UncertaintyOptions {
    /// Noise-perturbed forwards whose variance the step reads (default 8); more samples steady
    /// the variance at a linear cost in CPU.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 2, maximum = 32)]
    pub n: Option<usize>,
    /// Input noise in unit pixel range (default 0.05): large enough to move the prediction
    /// where it is fragile, small enough not to change what is observed.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 0.5)]
    pub sigma: Option<f64>,
    /// Noise seed (default 0), so a replayed step plans the same.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(maximum = 18446744073709551615u64)]
    pub seed: Option<u64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct NavigateRequest {
    /// The robot's current knowledge: unknown pixels (transparent, or unknown grid cells) are
    /// what it has not observed.
    #[schema(schema_with = plan_map_schema)]
    pub map: MapRequest,
    #[schema(schema_with = cell_schema)]
    pub robot: Cell,
    #[schema(schema_with = cell_schema)]
    pub goal: Cell,
    #[serde(default)]
    pub coords: Coords,
    /// Use the model's prediction of unobserved cells (default true).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub prediction: Option<bool>,
    /// How unobserved cells are costed; default `{"kind": "predicted"}` with prediction,
    /// `{"kind": "free"}` without. `predicted_with_penalty` also computes the uncertainty.
    #[serde(
        default,
        deserialize_with = "f32_params",
        skip_serializing_if = "Option::is_none"
    )]
    #[schema(schema_with = optional_unknown_policy_schema)]
    pub unknown_policy: Option<UnknownPolicy>,
    /// Inflation and cost shape (pixels); `unknown` inside it is ignored in favour of `unknown_policy`.
    #[serde(
        default,
        deserialize_with = "f32_params",
        skip_serializing_if = "Option::is_none"
    )]
    #[schema(schema_with = costmap_schema)]
    pub costmap: Option<CostmapParams>,
    /// Most moves in this step (default 16).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 1)]
    pub max_step: Option<usize>,
    /// How far past the observed cells a predictive step may go: `{"fov_rings": k}` trusts
    /// predicted-free cells within k = 1..3 rings of 16 px patches of an observed cell (the
    /// paper's 1.17x, 1.40x, 1.75x FoV expansions), `"all"` (the default) every predicted-free
    /// cell. The path is planned on the whole prediction either way; without prediction the
    /// step ends at the observed frontier and this is ignored.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(schema_with = horizon_schema)]
    pub horizon: Option<Horizon>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub uncertainty: Option<UncertaintyOptions>,
    /// Return the predicted map (class colours, PNG base64).
    #[serde(default)]
    pub include_prediction: bool,
    /// Return the Nav2 costmap (0..252 free/inflated, 253 inscribed, 254 lethal, 255 unknown) as a grey PNG, base64.
    #[serde(default)]
    pub include_costmap: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct NavigateResponse {
    #[schema(schema_with = cells_schema)]
    pub path: Vec<Cell>,
    pub path_length: f64,
    pub path_cost: f64,
    /// Where to move in this step: `path[..=waypoint_index]`.
    #[schema(schema_with = cell_schema)]
    pub waypoint: Cell,
    pub waypoint_index: usize,
    /// Why the waypoint is there: goal, max_step or frontier.
    #[schema(schema_with = limit_schema)]
    pub limit: WaypointLimit,
    pub reached: bool,
    pub prediction_used: bool,
    #[schema(schema_with = answered_unknown_policy_schema)]
    pub unknown_policy: UnknownPolicy,
    pub prediction_png: Option<String>,
    pub costmap_png: Option<String>,
    pub timings_ms: TimingsMs,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ExploreRequest {
    /// The team's merged knowledge; unknown pixels are unexplored.
    #[schema(schema_with = plan_map_schema)]
    pub map: MapRequest,
    #[schema(schema_with = robots_schema)]
    pub robots: Vec<Cell>,
    #[serde(default)]
    pub coords: Coords,
    pub algorithm: ExploreAlgorithm,
    /// Sensor footprint side in pixels, at most the map's shorter side (default 48 = 3x3 patches,
    /// or that side on a smaller map).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 1)]
    pub footprint: Option<usize>,
    /// k-means seed (default 0).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(maximum = 18446744073709551615u64)]
    pub seed: Option<u64>,
    /// Largest centre move in pixels that still counts as stable (default 1).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0)]
    pub stable_tol: Option<f64>,
    /// KMeans-U2: explored cells whose variance exceeds this join the clustering. Default: the
    /// `variance_quantile` of the map's variance.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub variance_threshold: Option<f64>,
    /// KMeans-U2 default threshold rule (default 0.9: the top 10 % most uncertain).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, exclusive_maximum = 1.0)]
    pub variance_quantile: Option<f64>,
    /// KMeans-U2's reading of the paper's rule (default `weighted`: unexplored cells only,
    /// weighted by their variance, so a run ends once everything is seen; `non_zero` and
    /// `quantile` also cluster explored free cells above `variance_threshold`, default 0 and the
    /// `variance_quantile` respectively).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(inline)]
    pub u2_rule: Option<U2Rule>,
    /// How the robots move (default `ground`); `aerial` robots fly over obstacles, so every cell
    /// is reachable, robots may stand over walls and distances are straight lines.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(inline)]
    pub motion: Option<Motion>,
    /// Robot-to-target cost (default euclidean).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(schema_with = distance_schema)]
    pub distance: Option<AssignDistance>,
    /// The `centres` of the previous step's answer (empty on the first step).
    #[serde(default)]
    #[schema(schema_with = prev_centres_schema)]
    pub prev_centres: Vec<Point>,
    /// The `phase` of the previous step's answer.
    #[serde(default)]
    pub phase: ExplorePhase,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub uncertainty: Option<UncertaintyOptions>,
    /// Predict the whole map and return it (default true; KMeans-U2 predicts regardless).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub predict: Option<bool>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ExploreResponse {
    /// One target per robot, in the robots' order.
    #[schema(schema_with = cells_schema)]
    pub targets: Vec<Cell>,
    #[schema(schema_with = points_schema)]
    pub centres: Vec<Point>,
    pub assignment: Vec<Option<usize>>,
    pub stabilised: bool,
    pub done: bool,
    pub phase: ExplorePhase,
    pub centre_shift: Option<f64>,
    pub candidates: usize,
    /// Composite of observed and predicted classes (PNG base64), when predicted.
    pub prediction_png: Option<String>,
    /// Fraction of pixels observed.
    pub explored_fraction: f64,
    /// KMeans-U2: the variance threshold the step used.
    pub variance_threshold: Option<f32>,
    pub timings_ms: TimingsMs,
}

/// A map a planner can read: a [`MapRequest`] whose image, if any, is labelled (`occupancy`
/// colours or `binary`).
fn plan_map_schema() -> Schema {
    let labelled = ObjectBuilder::new().property(
        "modality",
        super::nullable(strings(&["occupancy", "binary"])),
    );
    AllOfBuilder::new()
        .item(Ref::from_schema_name("MapRequest"))
        .item(labelled)
        .into()
}

/// The planner's parameters are `f32`.
const F32_MAX: f64 = f32::MAX as f64;

/// The planner parameters' numeric fields (other fields are ignored, as serde ignores them).
const F32_FIELDS: &[&str] = &[
    "threshold",
    "penalty",
    "inscribed_radius",
    "inflation_radius",
    "inflation_weight",
    "cost_scaling",
];

/// The first number of a parameter object (or of its nested `unknown` policy) beyond what an
/// `f32` holds, if any.
fn beyond_f32(v: &serde_json::Value) -> Option<f64> {
    let o = v.as_object()?;
    F32_FIELDS
        .iter()
        .filter_map(|k| o.get(*k)?.as_f64())
        .find(|x| x.abs() > F32_MAX)
        .or_else(|| beyond_f32(o.get("unknown")?))
}

/// Reads planner parameters, whose numbers are `f32`, refusing numbers an `f32` cannot hold:
/// serde would otherwise round them to the largest `f32` or to infinity depending on the
/// number's path through the parser, so the accepted range would not be the documented one.
fn f32_params<'de, D, T>(d: D) -> Result<Option<T>, D::Error>
where
    D: serde::Deserializer<'de>,
    T: serde::de::DeserializeOwned,
{
    use serde::de::Error;
    let Some(v) = Option::<serde_json::Value>::deserialize(d)? else {
        return Ok(None);
    };
    if let Some(x) = beyond_f32(&v) {
        return Err(D::Error::custom(format!(
            "{x} is beyond the range of the planner's 32-bit numbers (at most {F32_MAX:e})"
        )));
    }
    serde_json::from_value(v)
        .map(Some)
        .map_err(D::Error::custom)
}

fn number(min: f64, max: f64) -> ObjectBuilder {
    ObjectBuilder::new()
        .schema_type(SchemaType::new(Type::Number))
        .minimum(Some(min))
        .maximum(Some(max))
}

/// Any number that reads as a finite `f32`.
fn finite_f32() -> ObjectBuilder {
    number(-F32_MAX, F32_MAX)
}

fn cell_object() -> ObjectBuilder {
    let coord = || {
        ObjectBuilder::new()
            .schema_type(SchemaType::new(Type::Integer))
            .minimum(Some(0.0))
    };
    ObjectBuilder::new()
        .schema_type(SchemaType::new(Type::Object))
        .property("x", coord())
        .property("y", coord())
        .required("x")
        .required("y")
}

fn point_object() -> ObjectBuilder {
    let coord = || ObjectBuilder::new().schema_type(SchemaType::new(Type::Number));
    ObjectBuilder::new()
        .schema_type(SchemaType::new(Type::Object))
        .property("x", coord())
        .property("y", coord())
        .required("x")
        .required("y")
}

/// A pixel cell `{x, y}`.
fn cell_schema() -> Schema {
    cell_object().into()
}

fn cells_schema() -> Schema {
    ArrayBuilder::new().items(cell_object()).into()
}

/// 1..=64 robots (the planner's team limit).
fn robots_schema() -> Schema {
    ArrayBuilder::new()
        .items(cell_object())
        .min_items(Some(1))
        .max_items(Some(crate::planning::MAX_ROBOTS))
        .into()
}

fn points_schema() -> Schema {
    ArrayBuilder::new().items(point_object()).into()
}

fn prev_centres_schema() -> Schema {
    ArrayBuilder::new()
        .items(point_object())
        .max_items(Some(crate::planning::MAX_ROBOTS))
        .into()
}

fn strings(values: &[&str]) -> ObjectBuilder {
    ObjectBuilder::new()
        .schema_type(SchemaType::new(Type::String))
        .enum_values(Some(values.iter().copied()))
}

fn distance_schema() -> Schema {
    super::nullable(strings(&["euclidean", "path_length"]))
}

/// `{"fov_rings": 1..3}` or `"all"`.
fn horizon_schema() -> Schema {
    let rings = ObjectBuilder::new()
        .schema_type(SchemaType::new(Type::Object))
        .property(
            "fov_rings",
            ObjectBuilder::new()
                .schema_type(SchemaType::new(Type::Integer))
                .minimum(Some(1.0))
                .maximum(Some(f64::from(MAX_FOV_RINGS))),
        )
        .required("fov_rings")
        .additional_properties(Some(
            utoipa::openapi::schema::AdditionalProperties::FreeForm(false),
        ));
    let all = OneOfBuilder::new()
        .item(RefOr::T(rings.into()))
        .item(RefOr::T(strings(&["all"]).into()));
    super::nullable(all)
}

fn limit_schema() -> Schema {
    strings(&["goal", "max_step", "frontier"]).into()
}

/// `{"kind": free | lethal | predicted}` or `{"kind": "predicted_with_penalty", threshold, penalty}`.
fn unknown_policy_schema() -> Schema {
    policy_schema(finite_f32())
}

/// As sent back: the threshold as the `f32` it is, whose shortest decimal may lie a rounding
/// step past the request's bound.
fn answered_unknown_policy_schema() -> Schema {
    policy_schema(ObjectBuilder::new().schema_type(SchemaType::new(Type::Number)))
}

fn policy_schema(threshold: ObjectBuilder) -> Schema {
    let plain = ObjectBuilder::new()
        .schema_type(SchemaType::new(Type::Object))
        .property("kind", strings(&["free", "lethal", "predicted"]))
        .required("kind");
    let penalty = ObjectBuilder::new()
        .schema_type(SchemaType::new(Type::Object))
        .property("kind", strings(&["predicted_with_penalty"]))
        .property("threshold", threshold)
        .property("penalty", number(0.0, MAX_COST_FACTOR as f64))
        .required("kind")
        .required("threshold")
        .required("penalty");
    OneOfBuilder::new()
        .item(RefOr::T(plain.into()))
        .item(RefOr::T(penalty.into()))
        .into()
}

fn optional_unknown_policy_schema() -> Schema {
    super::nullable(unknown_policy_schema())
}

/// Costmap shape; every field optional (defaults: no inscribed ring, inflation 3 px).
fn costmap_schema() -> Schema {
    let radius = || number(0.0, MAX_INFLATION_RADIUS as f64);
    let params = ObjectBuilder::new()
        .schema_type(SchemaType::new(Type::Object))
        .property("inscribed_radius", radius())
        .property("inflation_radius", radius())
        .property("inflation_weight", number(0.0, MAX_COST_FACTOR as f64))
        .property("cost_scaling", number(0.0, F32_MAX))
        .property("unknown", unknown_policy_schema());
    super::nullable(params)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn navigate(extra: serde_json::Value) -> Result<NavigateRequest, serde_json::Error> {
        let mut body = json!({"map": {}, "robot": {"x": 1, "y": 2}, "goal": {"x": 3, "y": 4}});
        body.as_object_mut()
            .unwrap()
            .extend(extra.as_object().unwrap().clone());
        serde_json::from_value(body)
    }

    #[test]
    fn planner_numbers_beyond_f32_are_refused_and_other_fields_ignored() {
        let ok = navigate(json!({"costmap": {"cost_scaling": 3.0e38, "note": 1e300}})).unwrap();
        assert_eq!(ok.costmap.unwrap().cost_scaling, 3.0e38);
        assert!(navigate(json!({"costmap": {"cost_scaling": 3.5e38}})).is_err());
        let nested = json!({"costmap": {"unknown": {"kind": "predicted_with_penalty", "threshold": -1e39, "penalty": 1.0}}});
        assert!(navigate(nested).is_err());
        let policy = json!({"unknown_policy": {"kind": "predicted_with_penalty", "threshold": 0.5, "penalty": 2.0, "x": 1e300}});
        assert_eq!(
            navigate(policy).unwrap().unknown_policy,
            Some(UnknownPolicy::PredictedWithPenalty {
                threshold: 0.5,
                penalty: 2.0
            })
        );
        assert_eq!(navigate(json!({})).unwrap().costmap, None);
    }
}
