//! `/v1/inpaint`, `/v1/uncertainty`, `/v1/occupancy/predict`: a map in, its prediction out.

use axum::extract::State;
use axum::http::header::CONTENT_TYPE;
use axum::response::{IntoResponse, Response};
use axum::Json;

use crate::inference;
use crate::mapio::{self, encode, MaskSpec, OccupancyGrid, Prepared};
use crate::offload::cpu_bound;
use crate::server::error::{ApiError, ErrorBody};
use crate::server::extract::{integral_numbers, ApiQuery, Body, MediaType};
use crate::server::payload::{grid_answer, uncertainty_params, Loaded};
use crate::server::state::{Answer, SharedState};
use crate::server::wire::predict::ImageBytes;
use crate::server::wire::{
    GridAnswer, HexColour, InpaintOutput, InpaintQuery, InpaintResponse, MapQuery, MapRequest,
    MaskReport, OccupancyAnswer, OccupancyBody, OccupancyRequest, UncertaintyOutput,
    UncertaintyQuery, UncertaintyResponse,
};

impl MapQuery {
    fn to_request(&self) -> Result<MapRequest, ApiError> {
        let mask = match (&self.mask, self.fov_rings) {
            (Some(m), _) => Some(m.parse::<MaskSpec>()?),
            (None, Some(rings)) => Some(MaskSpec::FovRings { rings }),
            (None, None) => None,
        };
        Ok(MapRequest {
            modality: self.modality,
            palette: self
                .palette
                .as_ref()
                .map(|p| p.split(',').map(HexColour::from).collect()),
            mask,
            threshold: self.threshold,
            ..MapRequest::default()
        })
    }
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

fn base64_png(img: &image::RgbImage) -> Result<String, ApiError> {
    Ok(encode::base64_encode(&encode::encode_png_rgb(img)?))
}

/// Splits a body into a JSON request or a bare image read with the query's options; the bool
/// says which. The query is checked either way, so that no option is accepted unread.
fn parse_body(body: &Body, query: &MapQuery) -> Result<(MapRequest, bool), ApiError> {
    let from_query = query.to_request()?;
    from_query.check_options()?;
    match body.media_type {
        MediaType::Json => Ok((body.json::<MapRequest>()?, false)),
        MediaType::Png | MediaType::Pgm => Ok((from_query, true)),
        MediaType::Other => Err(ApiError::UnsupportedMediaType(
            "send application/json, image/png or image/x-portable-graymap".into(),
        )),
    }
}

/// Predict the unknown part of a map.
#[utoipa::path(post, path = "/v1/inpaint", tag = "predict",
    params(MapQuery, InpaintQuery),
    request_body(content(
        (MapRequest = "application/json"),
        (ImageBytes = "image/png"),
        (ImageBytes = "image/x-portable-graymap")
    )),
    responses(
        (status = 200, description = "prediction (JSON, or image/png for a bare-image request)",
            headers(("x-queue-time" = String), ("x-inference-time" = String), ("x-total-time" = String)),
            content((InpaintResponse = "application/json"), (ImageBytes = "image/png"))),
        (status = 400, description = "malformed body or image", body = ErrorBody),
        (status = 401, description = "missing or wrong API key", body = ErrorBody),
        (status = 413, description = "body over the payload limit", body = ErrorBody),
        (status = 415, description = "unsupported content type", body = ErrorBody),
        (status = 422, description = "invalid mask, palette, parameters or map size", body = ErrorBody),
        (status = 429, description = "overloaded; see Retry-After", body = ErrorBody, headers(("retry-after" = u64))),
        (status = 500, description = "internal error", body = ErrorBody),
        (status = 503, description = "not ready or shutting down", body = ErrorBody),
        (status = 504, description = "request timed out", body = ErrorBody)
    ))]
pub async fn inpaint(
    State(st): State<SharedState>,
    ApiQuery(q): ApiQuery<MapQuery>,
    ApiQuery(out_q): ApiQuery<InpaintQuery>,
    body: Body,
) -> Response {
    let s = st.clone();
    st.run("inpaint", async move {
        let (req, is_bare) = cpu_bound(|| parse_body(&body, &q))?;
        let output = out_q.output.unwrap_or_default();
        let wants_probabilities = if is_bare {
            output == InpaintOutput::Probabilities
        } else {
            out_q.probabilities.unwrap_or(false)
        };
        if wants_probabilities {
            inference::require_class_probabilities(&s.engine, "a probabilities image")?;
        }
        let loaded =
            cpu_bound(|| req.prepare(&s.limits, is_bare.then_some(&body.bytes[..]), &req.mask()))?;
        let out = inference::inpaint(&s.engine, &loaded.prepared, wants_probabilities).await?;
        // Labelling, encoding and serialising grow with the map: off the runtime's threads.
        cpu_bound(|| {
            let decoded = &loaded.map.decoded;
            // A bare answer that is not the label image does not pay for labelling.
            let labels = if is_bare && output != InpaintOutput::Labels {
                None
            } else {
                inference::label_image(
                    &s.engine,
                    decoded.modality,
                    decoded.palette.as_ref(),
                    &out.composite,
                )?
            };
            if is_bare {
                let img = match output {
                    InpaintOutput::Composite => &out.composite,
                    InpaintOutput::Prediction => &out.prediction,
                    InpaintOutput::Labels => labels.as_ref().unwrap_or(&out.composite),
                    InpaintOutput::Probabilities => out
                        .probabilities
                        .as_ref()
                        .ok_or_else(|| ApiError::Internal("probabilities went missing".into()))?,
                };
                return Ok(Answer::new(
                    png_response(encode::encode_png_rgb(img)?),
                    out.timings,
                ));
            }
            let grid = match &loaded.map.grid {
                Some(_) => {
                    let classes = inference::classify(&s.engine, &out.composite);
                    grid_answer(&loaded.map, &classes, &loaded.prepared.input.known)?
                }
                None => None,
            };
            let resp = InpaintResponse {
                model: s.model.id.clone(),
                modality: decoded.modality,
                width: out.composite.width() as usize,
                height: out.composite.height() as usize,
                composite_png: base64_png(&out.composite)?,
                prediction_png: base64_png(&out.prediction)?,
                probabilities_png: out.probabilities.as_ref().map(base64_png).transpose()?,
                labels_png: labels.as_ref().map(base64_png).transpose()?,
                palette: decoded
                    .palette
                    .as_ref()
                    .map(|p| p.colors().iter().map(|&c| mapio::palette::hex(c)).collect()),
                mask: report(&loaded.prepared),
                grid,
                timings_ms: out.timings.into(),
            };
            Ok(Answer::new(Json(resp), out.timings))
        })
    })
    .await
}

/// Per-pixel uncertainty: variance of n predictions on noise-perturbed inputs (the default), or
/// from one forward the entropy or 1 - max of the class probabilities (`method`).
#[utoipa::path(post, path = "/v1/uncertainty", tag = "predict",
    params(MapQuery, UncertaintyQuery),
    request_body(content(
        (MapRequest = "application/json"),
        (ImageBytes = "image/png"),
        (ImageBytes = "image/x-portable-graymap")
    )),
    responses(
        (status = 200, description = "variance map (JSON, or a PNG for a bare-image request)",
            headers(("x-queue-time" = String), ("x-inference-time" = String), ("x-total-time" = String)),
            content((UncertaintyResponse = "application/json"), (ImageBytes = "image/png"))),
        (status = 400, body = ErrorBody), (status = 401, body = ErrorBody), (status = 413, body = ErrorBody),
        (status = 415, body = ErrorBody), (status = 422, body = ErrorBody),
        (status = 429, body = ErrorBody, headers(("retry-after" = u64))), (status = 500, body = ErrorBody),
        (status = 503, body = ErrorBody), (status = 504, body = ErrorBody)
    ))]
pub async fn uncertainty(
    State(st): State<SharedState>,
    ApiQuery(q): ApiQuery<MapQuery>,
    ApiQuery(uq): ApiQuery<UncertaintyQuery>,
    body: Body,
) -> Response {
    let s = st.clone();
    st.run("uncertainty", async move {
        let (req, is_bare) = cpu_bound(|| parse_body(&body, &q))?;
        // The query's settings are checked either way; a bare image is read with them.
        let from_query = uncertainty_params(uq.n, uq.sigma, uq.seed)?;
        let mut params = if is_bare {
            from_query
        } else {
            req.uncertainty()?
        };
        params.method = uq.method.unwrap_or_default();
        inference::check_method(&s.engine, params.method)?;
        if req.uncertainty_grid && req.occupancy_grid.is_none() && req.map_server.is_none() {
            return Err(ApiError::Validation(
                "`uncertainty_grid` answers in the map's own grid: give `occupancy_grid` or \
                 `map_server`, or leave it out"
                    .into(),
            ));
        }
        let loaded =
            cpu_bound(|| req.prepare(&s.limits, is_bare.then_some(&body.bytes[..]), &req.mask()))?;
        let u = inference::uncertainty(&s.engine, &loaded.prepared, &params).await?;
        cpu_bound(|| {
            let (w, h) = (
                u.mean_composite.width() as usize,
                u.mean_composite.height() as usize,
            );
            let heat = encode::encode_png_heatmap(&u.variance, w, h)?;
            if is_bare {
                let bytes = match uq.output.unwrap_or_default() {
                    UncertaintyOutput::Heatmap => heat,
                    UncertaintyOutput::Mean => encode::encode_png_rgb(&u.mean_composite)?,
                };
                return Ok(Answer::new(png_response(bytes), u.timings));
            }
            let occupancy_grid = match (&loaded.map.grid, req.uncertainty_grid) {
                (Some(grid), true) => Some(mapio::uncertainty_to_grid(
                    grid,
                    &u.variance,
                    &loaded.prepared.input.known,
                    params.method.full_scale(),
                )?),
                _ => None,
            };
            let raw: Vec<u8> = u.variance.iter().flat_map(|v| v.to_le_bytes()).collect();
            let max = u.variance.iter().copied().fold(0f32, f32::max);
            let mean = u.variance.iter().sum::<f32>() / u.variance.len().max(1) as f32;
            let resp = UncertaintyResponse {
                model: s.model.id.clone(),
                width: w,
                height: h,
                method: params.method,
                n: params.samples,
                sigma: params.sigma,
                seed: params.seed,
                variance_f32: encode::base64_encode(&raw),
                variance: req.variance_as_array.then(|| u.variance.clone()),
                heatmap_png: encode::base64_encode(&heat),
                variance_max: max,
                variance_mean: mean,
                mean_png: base64_png(&u.mean_composite)?,
                occupancy_grid,
                mask: report(&loaded.prepared),
                timings_ms: u.timings.into(),
            };
            Ok(Answer::new(Json(resp), u.timings))
        })
    })
    .await
}

/// ROS in, ROS out: the same OccupancyGrid (or map_server pair) with unknown cells predicted.
#[utoipa::path(post, path = "/v1/occupancy/predict", tag = "predict",
    request_body(content = OccupancyBody, description = "a nav_msgs/OccupancyGrid JSON, or a request object", content_type = "application/json"),
    responses(
        (status = 200, description = "the grid with unknown cells predicted (same header and info)", body = OccupancyAnswer,
            headers(("x-queue-time" = String), ("x-inference-time" = String), ("x-total-time" = String))),
        (status = 400, body = ErrorBody), (status = 401, body = ErrorBody), (status = 413, body = ErrorBody),
        (status = 415, body = ErrorBody), (status = 422, body = ErrorBody),
        (status = 429, body = ErrorBody, headers(("retry-after" = u64))), (status = 500, body = ErrorBody),
        (status = 503, body = ErrorBody), (status = 504, body = ErrorBody)
    ))]
pub async fn occupancy(State(st): State<SharedState>, body: Body) -> Response {
    let s = st.clone();
    st.run("occupancy", async move {
        let (bare_grid, loaded) = cpu_bound(|| read_occupancy(&s, &body))?;
        let p = inference::predict_classes(&s.engine, &loaded.prepared, None).await?;
        cpu_bound(|| {
            let answer = grid_answer(&loaded.map, &p.classes, &loaded.prepared.input.known)?
                .ok_or_else(|| {
                    ApiError::Validation("give `occupancy_grid` or `map_server`".into())
                })?;
            let answer = match (bare_grid, answer.occupancy_grid) {
                (true, Some(g)) => OccupancyAnswer::Grid(g),
                (_, grid) => OccupancyAnswer::Answer(GridAnswer {
                    occupancy_grid: grid,
                    map_server: answer.map_server,
                }),
            };
            Ok(Answer::new(Json(answer), p.timings))
        })
    })
    .await
}

/// An occupancy request's body read and its map prepared; the bool says it was a bare grid.
/// A bare grid (has `info` and `data`) or a request object is told apart by shape, so that
/// serde's message names the field at fault.
fn read_occupancy(s: &SharedState, body: &Body) -> Result<(bool, Loaded), ApiError> {
    let mut value: serde_json::Value = body.json()?;
    integral_numbers(&mut value);
    let bare_grid = value.get("info").is_some() && value.get("data").is_some();
    let req: MapRequest = if bare_grid {
        let grid: OccupancyGrid = serde_json::from_value(value)
            .map_err(|e| ApiError::Validation(format!("invalid OccupancyGrid: {e}")))?;
        MapRequest {
            occupancy_grid: Some(grid),
            ..MapRequest::default()
        }
    } else {
        serde_json::from_value::<OccupancyRequest>(value)
            .map_err(|e| ApiError::Validation(format!("invalid request: {e}")))?
            .into()
    };
    let loaded = req.prepare(&s.limits, None, &req.mask())?;
    Ok((bare_grid, loaded))
}
