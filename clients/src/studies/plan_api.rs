//! The planning calls the studies make, over HTTP with the shared retry policy. The bodies and
//! replies are the server's own wire types (`mapmae::server::wire`), so a renamed field breaks
//! this crate at compile time; optional fields left `None` are not sent, so the server's
//! documented defaults apply.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::de::DeserializeOwned;
use serde::Serialize;

pub use mapmae::server::wire::{
    Coords, ExploreRequest as ExploreBody, ExploreResponse as ExploreReply,
    NavigateRequest as NavigateBody, NavigateResponse as NavigateReply,
};

use crate::api::{with_retry, ErrorKind, MapRequestBody, MapmaeClient, RetryPolicy};
use crate::ClientError;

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

/// True when the server refused a navigation step because no route exists, which ends a run
/// as a failure rather than an error.
pub fn is_no_path(e: &ClientError) -> bool {
    e.error_type() == Some(ErrorKind::NoPath)
}

#[cfg(test)]
mod tests {
    use super::*;
    use mapmae::planning::{Cell, ExploreAlgorithm, ExplorePhase};

    #[test]
    fn optional_fields_are_left_to_the_server() {
        let body = NavigateBody {
            map: MapRequestBody::default(),
            robot: Cell::new(1, 2),
            goal: Cell::new(3, 4),
            coords: Coords::Image,
            prediction: Some(false),
            unknown_policy: None,
            costmap: None,
            max_step: Some(32),
            horizon: None,
            uncertainty: None,
            include_prediction: false,
            include_costmap: false,
        };
        let v = serde_json::to_value(&body).unwrap();
        assert_eq!(v["robot"], serde_json::json!({"x": 1, "y": 2}));
        assert_eq!(v["max_step"], 32);
        assert!(v.get("unknown_policy").is_none() && v.get("costmap").is_none());
        assert_eq!(v["map"], serde_json::json!({}));
        let e = ExploreBody {
            map: MapRequestBody::default(),
            robots: vec![Cell::new(5, 6)],
            coords: Coords::Image,
            algorithm: ExploreAlgorithm::KMeansU2,
            footprint: Some(48),
            seed: None,
            stable_tol: None,
            variance_threshold: None,
            variance_quantile: None,
            distance: None,
            prev_centres: vec![],
            phase: ExplorePhase::Explore,
            uncertainty: None,
            predict: Some(true),
            u2_rule: None,
            motion: None,
        };
        let v = serde_json::to_value(&e).unwrap();
        assert_eq!(v["algorithm"], "kmeans_u2");
        assert_eq!(v["phase"], "explore");
        assert!(v.get("seed").is_none() && v.get("variance_quantile").is_none());
        let back: ExploreBody = serde_json::from_value(v).unwrap();
        assert_eq!(back, e);
    }

    #[test]
    fn only_the_no_path_kind_counts_as_no_path() {
        let status = |status: u16, kind: Option<ErrorKind>| ClientError::Status {
            path: "/v1/plan/navigate".into(),
            status,
            error: "no path from (1, 1) to (5, 5)".into(),
            error_type: kind,
            retry_after: None,
        };
        assert!(is_no_path(&status(422, Some(ErrorKind::NoPath))));
        assert!(!is_no_path(&status(422, Some(ErrorKind::Validation))));
        assert!(!is_no_path(&status(502, None)));
    }
}
