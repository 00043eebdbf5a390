//! `/v1/inpaint`, `/v1/uncertainty`, `/v1/occupancy/predict`: a map in, its prediction out.

use axum::extract::State;
use axum::http::header::CONTENT_TYPE;
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};

use crate::inference::{self, InferenceError, Timings, UncertaintyParams};
use crate::mapio::framing::Framing;
use crate::mapio::{
    self, encode, EffectiveMask, MaskSpec, Modality, OccupancyGrid, PrepareOptions, Prepared,
};
use crate::server::error::{ApiError, ErrorBody};
use crate::server::extract::{ApiQuery, Body, MediaType};
use crate::server::payload::{grid_answer, GridAnswer, LoadedMap, MapRequest};
use crate::server::state::{Answer, SharedState};

impl From<InferenceError> for ApiError {
    fn from(e: InferenceError) -> Self {
        match e {
            InferenceError::Map(m) => m.into(),
            InferenceError::Engine(e) => e.into(),
            InferenceError::Params(m) => ApiError::Validation(m),
        }
    }
}

/// Query parameters for bare-image bodies (`content-type: image/png`), the curl path.
#[derive(Debug, Clone, Default, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct ImageQuery {
    /// rgb | semantic | binary | occupancy (default).
    pub modality: Option<String>,
    /// A mask in query form: `fov_rings:2`, `visible:1,2,3`, `masked:0,13`, `grid:<rows>`, `unknown_cells`.
    pub mask: Option<String>,
    /// Shortcut for `mask=fov_rings:N` (1..=3).
    pub fov_rings: Option<usize>,
    /// Known-pixel fraction for a patch to be visible, (0, 1].
    pub threshold: Option<f32>,
    /// Comma-separated `#rrggbb` semantic palette.
    pub palette: Option<String>,
    /// What a bare-image answer contains: composite (default), prediction, labels; for
    /// /v1/uncertainty: heatmap (default) or mean.
    pub output: Option<String>,
    /// Uncertainty samples (2..=32).
    pub n: Option<usize>,
    /// Uncertainty noise, unit pixel range (0, 0.5].
    pub sigma: Option<f32>,
    pub seed: Option<u64>,
}

impl ImageQuery {
    fn to_request(&self) -> Result<MapRequest, ApiError> {
        let mask = match (&self.mask, self.fov_rings) {
            (Some(_), Some(_)) => {
                return Err(ApiError::Validation(
                    "give `mask` or `fov_rings`, not both".into(),
                ))
            }
            (Some(m), None) => Some(m.parse::<MaskSpec>()?),
            (None, Some(r)) => Some(format!("fov_rings:{r}").parse::<MaskSpec>()?),
            (None, None) => None,
        };
        Ok(MapRequest {
            modality: self
                .modality
                .as_deref()
                .map(str::parse::<Modality>)
                .transpose()?,
            palette: self
                .palette
                .as_ref()
                .map(|p| p.split(',').map(str::to_string).collect()),
            mask,
            threshold: self.threshold,
            ..MapRequest::default()
        })
    }
}

/// JSON body of `/v1/inpaint` and `/v1/uncertainty` (the uncertainty fields are ignored by
/// `/v1/inpaint`).
pub type PredictRequest = MapRequest;

/// What the service did with the map: the effective patch mask of each frame and the framing.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct MaskReport {
    #[schema(value_type = Vec<Object>)]
    pub frames: Vec<EffectiveMask>,
    /// How the map was placed into 224x224 frames (letterbox or tiles).
    #[schema(value_type = Object)]
    pub framing: Framing,
    /// Pixels the caller observed (pasted back bit-identically).
    pub known_pixels: usize,
}

#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct TimingsMs {
    pub queue: f64,
    pub inference: f64,
}

impl From<Timings> for TimingsMs {
    fn from(t: Timings) -> Self {
        TimingsMs {
            queue: t.queue.as_secs_f64() * 1e3,
            inference: t.inference.as_secs_f64() * 1e3,
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct InpaintResponse {
    pub model: String,
    #[schema(value_type = String)]
    pub modality: Modality,
    pub width: usize,
    pub height: usize,
    /// The prediction with every known pixel pasted back, PNG base64.
    pub composite_png: String,
    /// The model's raw output for every pixel, PNG base64.
    pub prediction_png: String,
    /// Labelled modalities: the composite snapped to the palette, PNG base64.
    pub labels_png: Option<String>,
    /// The palette labels refer to, `#rrggbb`.
    pub palette: Option<Vec<String>>,
    pub mask: MaskReport,
    /// For grid input: the same grid with unknown cells predicted.
    pub grid: Option<GridAnswer>,
    pub timings_ms: TimingsMs,
}

#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct UncertaintyResponse {
    pub model: String,
    pub width: usize,
    pub height: usize,
    pub n: usize,
    pub sigma: f32,
    pub seed: u64,
    /// Per-pixel variance summed over channels (unit range), little-endian f32, row-major, base64.
    pub variance_f32: String,
    /// The same values as a JSON array, when `variance_as_array` was set.
    pub variance: Option<Vec<f32>>,
    /// Viewable heatmap of the variance (min-max scaled), PNG base64.
    pub heatmap_png: String,
    pub variance_max: f32,
    pub variance_mean: f32,
    /// Mean of the n predictions with known pixels pasted back, PNG base64.
    pub mean_png: String,
    pub mask: MaskReport,
    pub timings_ms: TimingsMs,
}

struct Loaded {
    map: LoadedMap,
    prepared: Prepared,
}

fn load(st: &SharedState, req: &MapRequest, raw: Option<&[u8]>) -> Result<Loaded, ApiError> {
    let map = match raw {
        Some(bytes) => LoadedMap {
            decoded: req.decode_image(bytes, &st.limits)?,
            grid: None,
            from_map_server: false,
        },
        None => req.load(&st.limits)?,
    };
    let opts = PrepareOptions {
        threshold: req.threshold.unwrap_or(mapio::mask::DEFAULT_THRESHOLD),
        limits: st.limits,
        ..PrepareOptions::default()
    };
    let prepared = mapio::prepare(&map.decoded.input, &req.mask(), &opts)?;
    Ok(Loaded { map, prepared })
}

fn report(p: &Prepared) -> MaskReport {
    MaskReport {
        frames: p.masks.clone(),
        framing: p.framed.framing.clone(),
        known_pixels: p.input.known.iter().filter(|&&k| k).count(),
    }
}

fn png_response(bytes: Vec<u8>) -> Response {
    ([(CONTENT_TYPE, "image/png")], bytes).into_response()
}

/// Splits a body into a JSON request or a bare image with query parameters.
fn parse_body<T: serde::de::DeserializeOwned>(
    body: &Body,
    query: &ImageQuery,
    wrap: impl FnOnce(MapRequest) -> T,
) -> Result<(T, bool), ApiError> {
    match body.media_type {
        MediaType::Json => Ok((body.json::<T>()?, false)),
        MediaType::Png | MediaType::Pgm => Ok((wrap(query.to_request()?), true)),
        MediaType::Other => Err(ApiError::UnsupportedMediaType(
            "send application/json, image/png or image/x-portable-graymap".into(),
        )),
    }
}

fn bare(map: MapRequest) -> PredictRequest {
    map
}

/// Predict the unknown part of a map.
#[utoipa::path(post, path = "/v1/inpaint", tag = "predict",
    params(ImageQuery),
    request_body(content(
        (MapRequest = "application/json"),
        (Vec<u8> = "image/png")
    )),
    responses(
        (status = 200, description = "prediction (JSON, or image/png for a bare-image request)", body = InpaintResponse),
        (status = 400, description = "malformed body or image", body = ErrorBody),
        (status = 413, description = "body over the payload limit", body = ErrorBody),
        (status = 415, description = "unsupported content type", body = ErrorBody),
        (status = 422, description = "invalid mask, palette, parameters or map size", body = ErrorBody),
        (status = 429, description = "overloaded; see Retry-After", body = ErrorBody),
        (status = 503, description = "not ready or shutting down", body = ErrorBody),
        (status = 504, description = "request timed out", body = ErrorBody)
    ))]
pub async fn inpaint(
    State(st): State<SharedState>,
    ApiQuery(q): ApiQuery<ImageQuery>,
    body: Body,
) -> Response {
    let s = st.clone();
    st.run("inpaint", async move {
        let (req, is_bare) = parse_body(&body, &q, bare)?;
        let loaded = load(&s, &req, is_bare.then_some(&body.bytes[..]))?;
        let out = inference::inpaint(&s.engine, &loaded.prepared).await?;
        let palette = loaded.map.decoded.palette.clone();
        let rule = s.engine.predictor().labels();
        // The 3-class maps are read with the model's fitted rule, like every class map the
        // service returns (labels PNG and grid answer share one labelling); other palettes
        // by nearest colour.
        let classes = (loaded.map.decoded.modality == Modality::Occupancy)
            .then(|| rule.classify(&out.composite));
        let labels = match (&palette, &classes) {
            (Some(_), Some(c)) => Some(c.to_rgb()),
            (Some(p), None) => {
                let l = mapio::to_labels(&out.composite, p);
                Some(mapio::labels_to_rgb(
                    &l,
                    out.composite.width() as usize,
                    out.composite.height() as usize,
                    p,
                )?)
            }
            (None, _) => None,
        };
        if is_bare {
            let img = match q.output.as_deref().unwrap_or("composite") {
                "composite" => &out.composite,
                "prediction" => &out.prediction,
                "labels" => labels.as_ref().unwrap_or(&out.composite),
                other => {
                    return Err(ApiError::Validation(format!(
                        "output `{other}` is not one of composite, prediction, labels"
                    )))
                }
            };
            return Ok(Answer::new(
                png_response(encode::encode_png_rgb(img)?),
                out.timings,
            ));
        }
        let grid = match &loaded.map.grid {
            Some(_) => {
                let classes = classes.unwrap_or_else(|| rule.classify(&out.composite));
                grid_answer(&loaded.map, &classes, &loaded.prepared.input.known)?
            }
            None => None,
        };
        let resp = InpaintResponse {
            model: s.model.id.clone(),
            modality: loaded.map.decoded.modality,
            width: out.composite.width() as usize,
            height: out.composite.height() as usize,
            composite_png: encode::base64_encode(&encode::encode_png_rgb(&out.composite)?),
            prediction_png: encode::base64_encode(&encode::encode_png_rgb(&out.prediction)?),
            labels_png: labels
                .as_ref()
                .map(|l| encode::encode_png_rgb(l).map(|b| encode::base64_encode(&b)))
                .transpose()?,
            palette: palette.map(|p| p.colors().iter().map(|&c| mapio::palette::hex(c)).collect()),
            mask: report(&loaded.prepared),
            grid,
            timings_ms: out.timings.into(),
        };
        Ok(Answer::new(Json(resp), out.timings))
    })
    .await
}

/// Per-pixel uncertainty: variance of n predictions on noise-perturbed inputs.
#[utoipa::path(post, path = "/v1/uncertainty", tag = "predict",
    params(ImageQuery),
    request_body(content(
        (MapRequest = "application/json"),
        (Vec<u8> = "image/png")
    )),
    responses(
        (status = 200, description = "variance map (JSON, or a heatmap PNG for a bare-image request)", body = UncertaintyResponse),
        (status = 400, body = ErrorBody), (status = 413, body = ErrorBody), (status = 415, body = ErrorBody),
        (status = 422, body = ErrorBody), (status = 429, body = ErrorBody), (status = 503, body = ErrorBody),
        (status = 504, body = ErrorBody)
    ))]
pub async fn uncertainty(
    State(st): State<SharedState>,
    ApiQuery(q): ApiQuery<ImageQuery>,
    body: Body,
) -> Response {
    let s = st.clone();
    st.run("uncertainty", async move {
        let (mut req, is_bare) = parse_body(&body, &q, bare)?;
        if is_bare {
            req.n = q.n;
            req.sigma = q.sigma;
            req.seed = q.seed;
        }
        let params = UncertaintyParams {
            samples: req.n.unwrap_or(inference::DEFAULT_SAMPLES),
            sigma: req.sigma.unwrap_or(inference::DEFAULT_SIGMA),
            seed: req.seed.unwrap_or(0),
        };
        params.validate(s.engine.config().max_batch)?;
        let loaded = load(&s, &req, is_bare.then_some(&body.bytes[..]))?;
        let u = inference::uncertainty(&s.engine, &loaded.prepared, &params).await?;
        let (w, h) = (
            u.mean_composite.width() as usize,
            u.mean_composite.height() as usize,
        );
        let heat = encode::encode_png_heatmap(&u.variance, w, h)?;
        if is_bare {
            let bytes = match q.output.as_deref().unwrap_or("heatmap") {
                "heatmap" => heat,
                "mean" => encode::encode_png_rgb(&u.mean_composite)?,
                other => {
                    return Err(ApiError::Validation(format!(
                        "output `{other}` is not one of heatmap, mean"
                    )))
                }
            };
            return Ok(Answer::new(png_response(bytes), u.timings));
        }
        let raw: Vec<u8> = u.variance.iter().flat_map(|v| v.to_le_bytes()).collect();
        let max = u.variance.iter().copied().fold(0f32, f32::max);
        let mean = u.variance.iter().sum::<f32>() / u.variance.len().max(1) as f32;
        let resp = UncertaintyResponse {
            model: s.model.id.clone(),
            width: w,
            height: h,
            n: params.samples,
            sigma: params.sigma,
            seed: params.seed,
            variance_f32: encode::base64_encode(&raw),
            variance: req.variance_as_array.then(|| u.variance.clone()),
            heatmap_png: encode::base64_encode(&heat),
            variance_max: max,
            variance_mean: mean,
            mean_png: encode::base64_encode(&encode::encode_png_rgb(&u.mean_composite)?),
            mask: report(&loaded.prepared),
            timings_ms: u.timings.into(),
        };
        Ok(Answer::new(Json(resp), u.timings))
    })
    .await
}

/// ROS in, ROS out: the same OccupancyGrid (or map_server pair) with unknown cells predicted.
#[utoipa::path(post, path = "/v1/occupancy/predict", tag = "predict",
    request_body(content = Object, description = "a nav_msgs/OccupancyGrid JSON, or {occupancy_grid | map_server, mask, threshold, thresholds}", content_type = "application/json"),
    responses(
        (status = 200, description = "the grid with unknown cells predicted (same header and info)", body = Object),
        (status = 400, body = ErrorBody), (status = 413, body = ErrorBody), (status = 415, body = ErrorBody),
        (status = 422, body = ErrorBody), (status = 429, body = ErrorBody), (status = 503, body = ErrorBody),
        (status = 504, body = ErrorBody)
    ))]
pub async fn occupancy(State(st): State<SharedState>, body: Body) -> Response {
    let s = st.clone();
    st.run("occupancy", async move {
        // A bare grid (has `info` and `data`) or a request object; parsed by shape so that
        // serde's message names the field at fault.
        let value: serde_json::Value = body.json()?;
        let bare_grid = value.get("info").is_some() && value.get("data").is_some();
        let req = if bare_grid {
            let grid: OccupancyGrid = serde_json::from_value(value)
                .map_err(|e| ApiError::Validation(format!("invalid OccupancyGrid: {e}")))?;
            MapRequest {
                occupancy_grid: Some(grid),
                ..MapRequest::default()
            }
        } else {
            serde_json::from_value(value)
                .map_err(|e| ApiError::Validation(format!("invalid request: {e}")))?
        };
        if req.image.is_some() {
            return Err(ApiError::Validation(
                "this endpoint takes occupancy grids; send images to /v1/inpaint".into(),
            ));
        }
        let loaded = load(&s, &req, None)?;
        let out = inference::inpaint(&s.engine, &loaded.prepared).await?;
        let classes = s.engine.predictor().labels().classify(&out.composite);
        let answer = grid_answer(&loaded.map, &classes, &loaded.prepared.input.known)?
            .ok_or_else(|| ApiError::Validation("give `occupancy_grid` or `map_server`".into()))?;
        if bare_grid {
            if let Some(g) = answer.occupancy_grid {
                return Ok(Answer::new(Json(g), out.timings));
            }
        }
        Ok(Answer::new(Json(answer), out.timings))
    })
    .await
}
