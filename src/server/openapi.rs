//! The OpenAPI document, generated from the handlers' annotations; `openapi.yaml` at the
//! repository root is this document, kept current by a test.

use utoipa::OpenApi;

use super::error::ErrorBody;
use super::payload::{GridAnswer, MapRequest, MapServerPayload};
use super::routes::{plan, predict, probe};

#[derive(OpenApi)]
#[openapi(
    info(
        title = "mapmae",
        description = "Map prediction for robot navigation: a masked autoencoder inpaints the unseen parts of top-down maps (RGB, semantic, binary, ROS occupancy grids), estimates per-pixel uncertainty, and plans with the prediction.",
        license(name = "Apache-2.0")
    ),
    paths(
        predict::inpaint,
        predict::uncertainty,
        predict::occupancy,
        plan::navigate,
        plan::explore,
        probe::health,
        probe::live,
        probe::info,
        probe::metrics,
    ),
    components(schemas(
        ErrorBody,
        MapRequest,
        MapServerPayload,
        GridAnswer,
        predict::InpaintResponse,
        predict::UncertaintyResponse,
        predict::MaskReport,
        predict::TimingsMs,
        plan::NavigateRequest,
        plan::NavigateResponse,
        plan::ExploreRequest,
        plan::ExploreResponse,
        plan::CellXY,
        plan::Coords,
        plan::UncertaintyOptions,
        probe::Status,
        probe::Info,
        probe::Limits,
    )),
    tags(
        (name = "predict", description = "Inpainting and uncertainty"),
        (name = "plan", description = "Navigation and exploration steps"),
        (name = "probe", description = "Health, info and metrics")
    )
)]
pub struct ApiDoc;

pub fn document() -> utoipa::openapi::OpenApi {
    ApiDoc::openapi()
}

/// The document as YAML, exactly as committed in `openapi.yaml`.
pub fn yaml() -> String {
    document()
        .to_yaml()
        .unwrap_or_else(|e| format!("# cannot render: {e}\n"))
}
