//! Request and reply shapes of `/v1/plan/navigate` and `/v1/plan/explore` as the studies send
//! them. The server's request structs only deserialize, so they are mirrored here field for
//! field (the server refuses unknown fields, which keeps the two in step: a renamed field is a
//! 422 in the integration tests, not a silently ignored option). Optional fields are left out
//! when `None` so the server's documented defaults apply.

use mapmae::planning::{Cell, CostmapParams, ExploreAlgorithm, ExplorePhase, Point, UnknownPolicy};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::api::{with_retry, MapRequestBody, MapmaeClient, RetryPolicy};
use crate::ClientError;

#[derive(Debug, Clone, Serialize)]
pub struct NavigateBody {
    pub map: MapRequestBody,
    pub robot: Cell,
    pub goal: Cell,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub prediction: Option<bool>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub unknown_policy: Option<UnknownPolicy>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub costmap: Option<CostmapParams>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_step: Option<usize>,
    pub include_prediction: bool,
    pub include_costmap: bool,
}

#[derive(Debug, Clone, Deserialize)]
pub struct NavigateReply {
    pub path: Vec<Cell>,
    pub path_length: f64,
    pub path_cost: f64,
    pub waypoint: Cell,
    pub waypoint_index: usize,
    /// goal | max_step | frontier
    pub limit: String,
    pub reached: bool,
    pub prediction_used: bool,
    pub prediction_png: Option<String>,
}

#[derive(Debug, Clone, Serialize)]
pub struct ExploreBody {
    pub map: MapRequestBody,
    pub robots: Vec<Cell>,
    pub algorithm: ExploreAlgorithm,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub footprint: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    pub prev_centres: Vec<Point>,
    pub phase: ExplorePhase,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub predict: Option<bool>,
}

#[derive(Debug, Clone, Deserialize)]
pub struct ExploreReply {
    pub targets: Vec<Cell>,
    pub centres: Vec<Point>,
    pub stabilised: bool,
    pub done: bool,
    pub phase: ExplorePhase,
    pub candidates: usize,
    /// Composite of the observed and the predicted classes, PNG base64.
    pub prediction_png: Option<String>,
    pub explored_fraction: f64,
}

/// POSTs with the shared retry policy: a study that shares the server with other clients waits
/// out 429s instead of failing a long run.
async fn post<T: DeserializeOwned>(
    client: &MapmaeClient,
    path: &str,
    body: &impl Serialize,
) -> Result<T, ClientError> {
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    with_retry(&RetryPolicy::default(), &mut rng, None, || {
        client.post_json::<T>(path, body)
    })
    .await
    .result
}

pub async fn navigate(
    client: &MapmaeClient,
    body: &NavigateBody,
) -> Result<NavigateReply, ClientError> {
    post(client, "/v1/plan/navigate", body).await
}

pub async fn explore(
    client: &MapmaeClient,
    body: &ExploreBody,
) -> Result<ExploreReply, ClientError> {
    post(client, "/v1/plan/explore", body).await
}

/// `/v1/inpaint` with the same retry policy.
pub async fn inpaint(
    client: &MapmaeClient,
    body: &MapRequestBody,
) -> Result<crate::api::InpaintReply, ClientError> {
    post(client, "/v1/inpaint", body).await
}

/// True when the server refused a navigation step because no route exists (a 422 carrying the
/// planner's no-path message), which ends a run as a failure rather than an error.
pub fn is_no_path(e: &ClientError) -> bool {
    match e {
        ClientError::Status { status, body, .. } => {
            *status == 422 && body.error.starts_with("no path from")
        }
        _ => false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::api::ErrorBody;

    #[test]
    fn optional_fields_are_left_to_the_server() {
        let body = NavigateBody {
            map: MapRequestBody::default(),
            robot: Cell::new(1, 2),
            goal: Cell::new(3, 4),
            prediction: Some(false),
            unknown_policy: None,
            costmap: None,
            max_step: Some(32),
            include_prediction: false,
            include_costmap: false,
        };
        let v = serde_json::to_value(&body).unwrap();
        assert_eq!(v["robot"], serde_json::json!({"x": 1, "y": 2}));
        assert_eq!(v["max_step"], 32);
        assert!(v.get("unknown_policy").is_none() && v.get("costmap").is_none());
        let e = ExploreBody {
            map: MapRequestBody::default(),
            robots: vec![Cell::new(5, 6)],
            algorithm: ExploreAlgorithm::KMeansU2,
            footprint: Some(48),
            seed: None,
            prev_centres: vec![],
            phase: ExplorePhase::Explore,
            predict: Some(true),
        };
        let v = serde_json::to_value(&e).unwrap();
        assert_eq!(v["algorithm"], "kmeans_u2");
        assert_eq!(v["phase"], "explore");
        assert!(v.get("seed").is_none());
    }

    #[test]
    fn only_the_planners_no_path_422_counts_as_no_path() {
        let status = |status: u16, msg: &str| ClientError::Status {
            path: "/v1/plan/navigate".into(),
            status,
            body: ErrorBody {
                error: msg.into(),
                error_type: "validation".into(),
            },
            retry_after: None,
        };
        assert!(is_no_path(&status(
            422,
            "no path from (1, 1) to (5, 5): every route is blocked under the chosen costmap"
        )));
        assert!(!is_no_path(&status(
            422,
            "goal (5, 5) is an observed occupied or outside cell"
        )));
        assert!(!is_no_path(&status(500, "no path from x")));
    }
}
