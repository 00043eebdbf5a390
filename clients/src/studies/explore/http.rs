//! The exploration planner the study runs the library's loop with: each step is one
//! `/v1/plan/explore` call on the team's known map, which also returns the server's prediction.

use mapmae::planning::sim::{ExploreAnswer, ExplorePlanner, ExploreQuery};
use mapmae::planning::{ExploreAlgorithm, U2Rule};

use crate::api::MapmaeClient;
use crate::studies::common::{decode_classes, known_request};
use crate::studies::plan_api::{self, ExploreBody};
use crate::studies::StudyError;

const ENDPOINT: &str = "/v1/plan/explore";

/// Asks the server for every step's targets under one strategy and k-means seed, with the
/// prediction of the whole map the run's accuracy is measured on.
pub struct HttpExplorer<'a> {
    pub client: &'a MapmaeClient,
    pub algorithm: ExploreAlgorithm,
    /// KMeans-U2's reading of the paper's rule (sent only for KMeans-U2).
    pub u2_rule: U2Rule,
    pub seed: u64,
}

impl ExplorePlanner for HttpExplorer<'_> {
    type Error = StudyError;

    async fn targets(&mut self, q: &ExploreQuery<'_>) -> Result<ExploreAnswer, StudyError> {
        let body = ExploreBody {
            map: known_request(q.known)?,
            robots: q.robots.to_vec(),
            algorithm: self.algorithm,
            footprint: Some(q.footprint),
            seed: Some(self.seed),
            prev_centres: q.prev_centres.to_vec(),
            phase: q.phase,
            predict: Some(true),
            coords: Default::default(),
            stable_tol: None,
            variance_threshold: None,
            variance_quantile: None,
            distance: None,
            uncertainty: None,
            u2_rule: (self.algorithm == ExploreAlgorithm::KMeansU2).then_some(self.u2_rule),
            motion: Some(q.motion),
        };
        let reply = plan_api::explore(self.client, &body).await?;
        let png = reply.prediction_png.as_deref().ok_or(StudyError::Reply {
            endpoint: ENDPOINT,
            detail: "no prediction_png although predict was true".into(),
        })?;
        let prediction = decode_classes(png, q.known.width(), q.known.height(), ENDPOINT)?;
        Ok(ExploreAnswer {
            targets: reply.targets,
            centres: reply.centres,
            done: reply.done,
            phase: reply.phase,
            candidates: reply.candidates,
            prediction: Some(prediction),
        })
    }
}
