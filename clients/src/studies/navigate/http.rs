//! The navigation planner the study runs the library's loop with: each step is one
//! `/v1/plan/navigate` call on the known map.

use mapmae::planning::sim::{NavQuery, NavigatePlanner};
use mapmae::planning::Cell;

use crate::api::MapmaeClient;
use crate::studies::common::known_request;
use crate::studies::plan_api::{self, NavigateBody};
use crate::studies::StudyError;

/// Asks the server for every step's leg; the server predicts the unobserved cells when the
/// query's policy uses a prediction.
pub struct HttpNavigator<'a> {
    pub client: &'a MapmaeClient,
}

impl NavigatePlanner for HttpNavigator<'_> {
    type Error = StudyError;

    async fn plan(&mut self, q: &NavQuery<'_>) -> Result<Option<Vec<Cell>>, StudyError> {
        let body = NavigateBody {
            map: known_request(q.known)?,
            robot: q.robot,
            goal: q.goal,
            prediction: Some(q.policy.uses_prediction()),
            unknown_policy: Some(q.policy),
            costmap: None,
            max_step: Some(q.max_step),
            horizon: Some(q.horizon),
            include_prediction: false,
            include_costmap: false,
            coords: Default::default(),
            uncertainty: None,
        };
        let reply = match plan_api::navigate(self.client, &body).await {
            Ok(r) => r,
            Err(e) if plan_api::is_no_path(&e) => return Ok(None),
            Err(e) => return Err(e.into()),
        };
        let leg = reply
            .path
            .get(..=reply.waypoint_index)
            .filter(|l| l.first() == Some(&q.robot))
            .ok_or_else(|| StudyError::Reply {
                endpoint: "/v1/plan/navigate",
                detail: format!(
                    "path of {} cells from {:?} with waypoint index {} does not start at the \
                     robot {}",
                    reply.path.len(),
                    reply.path.first(),
                    reply.waypoint_index,
                    q.robot
                ),
            })?;
        Ok(Some(leg.to_vec()))
    }
}
