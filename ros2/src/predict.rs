//! One map in, its prediction and uncertainty grids out, through the service's HTTP API or
//! through the same API served in this process. Both speak the service's own wire types and go
//! through its own handlers, so a map gets the same answer, limits and error either way; only
//! the socket differs.
//!
//! Every failure is sorted into the two ways the node must react: the map is refused (a 4xx:
//! skip it, say why, never ask again) or the service is unavailable (no answer, 429, 5xx: try
//! again later, and the newest map then).

use std::time::{Duration, Instant};

use mapmae::mapio::occupancy::{Convention, Thresholds};
use mapmae::server::wire::{
    ErrorBody, GridAnswer, Info, MapRequest, OccupancyRequest, UncertaintyResponse,
};

use crate::msg;
use crate::settings::{Method, Settings};

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PredictError {
    /// The map cannot be predicted as it is; asking again will not help.
    #[error("map refused: {0}")]
    Refused(String),
    /// No usable answer now; the same map may succeed later.
    #[error("service unavailable: {0}")]
    Unavailable(String),
}

/// An answer's status and body.
pub struct Reply {
    pub status: u16,
    pub body: Vec<u8>,
}

/// Where requests go.
pub enum Backend {
    Http {
        client: reqwest::Client,
        /// Sent as `Authorization: Bearer`, for a server started with `--api-key`.
        api_key: Option<String>,
    },
    /// The service's router, its model loaded in this process.
    InProcess(axum::Router),
}

impl Backend {
    pub fn http(api_key: Option<String>) -> Result<Backend, PredictError> {
        let client = reqwest::Client::builder()
            .connect_timeout(Duration::from_secs(5))
            // Below the server's 10 s header-read timeout, which closes idle keep-alive
            // connections: reusing one just as it closes loses the request.
            .pool_idle_timeout(Duration::from_secs(5))
            .tcp_nodelay(true)
            .no_proxy()
            .build()
            .map_err(|e| PredictError::Unavailable(format!("cannot build the HTTP client: {e}")))?;
        Ok(Backend::Http { client, api_key })
    }

    /// Loads the service in this process from its own settings (the `MAPMAE_*` environment
    /// variables, and `model` when given) and answers once it has warmed up.
    pub async fn in_process(model: Option<String>) -> Result<Backend, mapmae::server::StartError> {
        let mut config = mapmae::server::ServerConfig::defaults();
        if model.is_some() {
            config.model = model;
        }
        let (predictor, info) = mapmae::server::load_predictor(config.model.as_deref())?;
        let state = mapmae::server::build_state(config, predictor, info);
        state
            .engine
            .warm_up()
            .await
            .map_err(|e| mapmae::server::StartError::WarmUp(e.to_string()))?;
        Ok(Backend::InProcess(mapmae::server::router(state)))
    }

    async fn call(
        &self,
        base_url: &str,
        path: &str,
        body: Option<Vec<u8>>,
        timeout: Duration,
    ) -> Result<Reply, PredictError> {
        match self {
            Backend::Http { client, api_key } => {
                let url = format!("{}{path}", base_url.trim_end_matches('/'));
                let rb = match body {
                    Some(b) => client
                        .post(&url)
                        .header(reqwest::header::CONTENT_TYPE, "application/json")
                        .body(b),
                    None => client.get(&url),
                };
                let rb = match api_key {
                    Some(k) => rb.bearer_auth(k),
                    None => rb,
                };
                let unavailable =
                    |e: reqwest::Error| PredictError::Unavailable(format!("{url}: {e}"));
                let resp = rb.timeout(timeout).send().await.map_err(unavailable)?;
                let status = resp.status().as_u16();
                let body = resp.bytes().await.map_err(unavailable)?.to_vec();
                Ok(Reply { status, body })
            }
            Backend::InProcess(router) => {
                use tower::ServiceExt;
                let req = match body {
                    Some(b) => axum::http::Request::post(path)
                        .header("content-type", "application/json")
                        .body(axum::body::Body::from(b)),
                    None => axum::http::Request::get(path).body(axum::body::Body::empty()),
                }
                .map_err(|e| PredictError::Refused(format!("{path}: {e}")))?;
                let answer = tokio::time::timeout(timeout, async {
                    let resp = router
                        .clone()
                        .oneshot(req)
                        .await
                        .map_err(|e| PredictError::Unavailable(format!("{path}: {e}")))?;
                    let status = resp.status().as_u16();
                    let body = axum::body::to_bytes(resp.into_body(), usize::MAX)
                        .await
                        .map_err(|e| PredictError::Unavailable(format!("{path}: {e}")))?;
                    Ok(Reply {
                        status,
                        body: body.to_vec(),
                    })
                })
                .await;
                answer.unwrap_or_else(|_| {
                    Err(PredictError::Unavailable(format!(
                        "{path}: no answer within {timeout:?}"
                    )))
                })
            }
        }
    }
}

/// Reads a 2xx body, or sorts the error answer into refused or unavailable.
fn read<T: serde::de::DeserializeOwned>(path: &str, r: Reply) -> Result<T, PredictError> {
    if (200..300).contains(&r.status) {
        return serde_json::from_slice(&r.body).map_err(|e| {
            PredictError::Unavailable(format!(
                "{path}: the answer is not what the API documents: {e}"
            ))
        });
    }
    let message = serde_json::from_slice::<ErrorBody>(&r.body)
        .map(|b| b.error)
        .unwrap_or_else(|_| String::from_utf8_lossy(&r.body).chars().take(200).collect());
    let text = format!("{path}: HTTP {}: {message}", r.status);
    // 408 is the body arriving too slowly and 429 the server being full: both pass.
    if r.status >= 500 || r.status == 429 || r.status == 408 {
        Err(PredictError::Unavailable(text))
    } else {
        Err(PredictError::Refused(text))
    }
}

/// What the node needs to know of the service before sending it a map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Facts {
    pub max_pixels: u64,
    pub payload_limit: usize,
    /// The model outputs class probabilities, so the one-forward methods are available.
    pub class_probabilities: bool,
}

impl Facts {
    pub fn from_info(info: &Info) -> Facts {
        Facts {
            max_pixels: info.limits.max_pixels,
            payload_limit: info.limits.payload_limit,
            class_probabilities: info
                .model
                .config
                .as_ref()
                .is_some_and(|c| c.output.is_class_logits()),
        }
    }

    /// The method `auto` stands for with this model.
    pub fn method(&self, asked: Method) -> Method {
        match asked {
            Method::Auto if self.class_probabilities => Method::Entropy,
            Method::Auto => Method::NoiseVariance,
            m => m,
        }
    }
}

/// A map's answer: the cells to publish on each topic.
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    pub predicted: Vec<i8>,
    /// `None` when uncertainty is off, or when the service refused it (logged) while it
    /// predicted the map.
    pub uncertainty: Option<Vec<i8>>,
    /// The wall time of the service's calls (run side by side).
    pub service_time: Duration,
}

pub struct Predictor {
    backend: Backend,
    facts: Option<Facts>,
}

impl Predictor {
    pub fn new(backend: Backend) -> Predictor {
        Predictor {
            backend,
            facts: None,
        }
    }

    /// The service's limits and model, asked once and again after it was unreachable (it may
    /// have come back with other settings).
    pub async fn facts(&mut self, s: &Settings) -> Result<Facts, PredictError> {
        if let Some(f) = self.facts {
            return Ok(f);
        }
        let r = self
            .backend
            .call(&s.server_url, "/info", None, s.request_timeout)
            .await?;
        let info: Info = read("/info", r)?;
        let f = Facts::from_info(&info);
        self.facts = Some(f);
        Ok(f)
    }

    pub fn forget_facts(&mut self) {
        self.facts = None;
    }

    /// Predicts one map. A map the service cannot take is refused here, before any request,
    /// when its size alone says so.
    pub async fn predict(
        &mut self,
        map: &msg::OccupancyGrid,
        s: &Settings,
    ) -> Result<Prediction, PredictError> {
        let r = self.try_predict(map, s).await;
        if matches!(r, Err(PredictError::Unavailable(_))) {
            self.forget_facts();
        }
        r
    }

    async fn try_predict(
        &mut self,
        map: &msg::OccupancyGrid,
        s: &Settings,
    ) -> Result<Prediction, PredictError> {
        let facts = self.facts(s).await?;
        map.check(facts.max_pixels)
            .map_err(|e| PredictError::Refused(format!("{e} (the server's --max-pixels)")))?;
        let grid = map.to_wire();
        let thresholds = Thresholds {
            occupied: s.occupied_thresh,
            free: s.free_thresh,
            convention: Convention::Auto,
        };
        let method = facts.method(s.uncertainty_method);
        let predict_body = serde_json::to_vec(&OccupancyRequest {
            occupancy_grid: Some(grid.clone()),
            thresholds: Some(thresholds),
            ..OccupancyRequest::default()
        })
        .map_err(|e| PredictError::Refused(e.to_string()))?;
        if predict_body.len() > facts.payload_limit {
            return Err(PredictError::Refused(format!(
                "its request is {} bytes, over the server's payload limit of {} (--payload-limit)",
                predict_body.len(),
                facts.payload_limit
            )));
        }
        let uncertainty = match method.service_name() {
            None => None,
            Some(name) => {
                let noise = method == Method::NoiseVariance;
                let body = serde_json::to_vec(&MapRequest {
                    occupancy_grid: Some(grid),
                    thresholds: Some(thresholds),
                    n: noise.then_some(s.uncertainty_samples as usize),
                    sigma: noise.then_some(s.uncertainty_sigma),
                    seed: Some(0),
                    uncertainty_grid: true,
                    ..MapRequest::default()
                })
                .map_err(|e| PredictError::Refused(e.to_string()))?;
                Some((format!("/v1/uncertainty?method={name}"), body))
            }
        };
        let started = Instant::now();
        let url = &s.server_url;
        let timeout = s.request_timeout;
        let predict = self
            .backend
            .call(url, "/v1/occupancy/predict", Some(predict_body), timeout);
        let uncertain = async {
            match uncertainty {
                Some((path, body)) => {
                    Some(self.backend.call(url, &path, Some(body), timeout).await)
                }
                None => None,
            }
        };
        let (p, u) = tokio::join!(predict, uncertain);
        let service_time = started.elapsed();
        let answer: GridAnswer = read("/v1/occupancy/predict", p?)?;
        let predicted = answer
            .occupancy_grid
            .ok_or_else(|| {
                PredictError::Unavailable("the prediction has no occupancy_grid".into())
            })?
            .data;
        expect_cells("prediction", &predicted, map)?;
        let uncertainty = match u {
            None => None,
            Some(reply) => {
                match reply.and_then(|r| read::<UncertaintyResponse>("/v1/uncertainty", r)) {
                    Ok(resp) => {
                        let cells = resp
                            .occupancy_grid
                            .ok_or_else(|| {
                                PredictError::Unavailable(
                                    "the uncertainty has no occupancy_grid".into(),
                                )
                            })?
                            .data;
                        expect_cells("uncertainty", &cells, map)?;
                        Some(cells)
                    }
                    // The map was predicted; a method the model cannot give must not hold that up.
                    Err(PredictError::Refused(why)) => {
                        tracing::warn!(%why, "uncertainty refused; publishing the prediction without it");
                        None
                    }
                    Err(e) => return Err(e),
                }
            }
        };
        Ok(Prediction {
            predicted,
            uncertainty,
            service_time,
        })
    }
}

fn expect_cells(what: &str, cells: &[i8], map: &msg::OccupancyGrid) -> Result<(), PredictError> {
    if cells.len() as u64 == map.cells() {
        Ok(())
    } else {
        Err(PredictError::Unavailable(format!(
            "the {what} has {} cells for a {}x{} map",
            cells.len(),
            map.info.width,
            map.info.height
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reply(status: u16, body: &str) -> Reply {
        Reply {
            status,
            body: body.as_bytes().to_vec(),
        }
    }

    #[test]
    fn answers_sort_into_refused_and_unavailable() {
        let err = r#"{"error": "grid data has 3 cells", "error_type": "validation"}"#;
        match read::<serde_json::Value>("/p", reply(422, err)) {
            Err(PredictError::Refused(m)) => assert!(m.contains("grid data has 3 cells"), "{m}"),
            other => panic!("{other:?}"),
        }
        for status in [413, 400, 415] {
            assert!(matches!(
                read::<serde_json::Value>("/p", reply(status, err)),
                Err(PredictError::Refused(_))
            ));
        }
        for status in [429, 500, 503, 504, 408] {
            assert!(matches!(
                read::<serde_json::Value>("/p", reply(status, "proxy says no")),
                Err(PredictError::Unavailable(_))
            ));
        }
        assert!(matches!(
            read::<Info>("/info", reply(200, "{}")),
            Err(PredictError::Unavailable(_))
        ));
        assert_eq!(read::<u32>("/x", reply(200, "7")), Ok(7));
    }

    #[test]
    fn auto_picks_the_one_forward_method_when_the_model_has_probabilities() {
        let f = |class_probabilities| Facts {
            max_pixels: 1,
            payload_limit: 1,
            class_probabilities,
        };
        assert_eq!(f(true).method(Method::Auto), Method::Entropy);
        assert_eq!(f(false).method(Method::Auto), Method::NoiseVariance);
        assert_eq!(f(true).method(Method::None), Method::None);
        assert_eq!(f(false).method(Method::OneMinusMax), Method::OneMinusMax);
    }
}
