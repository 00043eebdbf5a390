//! The map part of every request body and of the answers that echo a map back: how a caller
//! hands us a map (an image, a ROS OccupancyGrid, or a map_server YAML + image pair), how it is
//! read, and what the service did with it.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::mapio::framing::Framing;
use crate::mapio::occupancy::Thresholds;
use crate::mapio::{EffectiveMask, MaskSpec, Modality, OccupancyGrid};

/// The OpenAPI format of a map image sent as raw bytes. JSON Schema cannot say "decodes to a
/// PNG", so custom formats name what a field holds (`map-image` for base64 images,
/// `map-server-yaml` for map_server YAML texts) and a schema-driven generator supplies a
/// strategy for each.
pub const IMAGE_BYTES_FORMAT: &str = "map-image-bytes";

/// A map_server pair: the YAML text and the image file (PGM or PNG), base64.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MapServerPayload {
    #[schema(format = "map-server-yaml")]
    pub yaml: String,
    /// Base64 of the PGM/PNG the YAML's `image` names.
    #[schema(format = "map-image")]
    pub image: String,
}

/// The map and how to read it. Exactly one of `image`, `occupancy_grid`, `map_server`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MapRequest {
    /// Base64 PNG or PGM (a `data:` URL is fine). Fully transparent pixels are unknown.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(format = "map-image")]
    pub image: Option<String>,
    /// A `nav_msgs/OccupancyGrid` as JSON (-1 unknown, 0..100; grid row 0 at the bottom).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub occupancy_grid: Option<OccupancyGrid>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub map_server: Option<MapServerPayload>,
    /// How to read `image` (default occupancy: the 3-class colours).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub modality: Option<Modality>,
    /// Semantic label colours as `#rrggbb`; default: the distinct visible colours.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(schema_with = palette_schema)]
    pub palette: Option<Vec<HexColour>>,
    /// Which patches the model sees; default `{"mode": "unknown_cells"}`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mask: Option<MaskSpec>,
    /// Known-pixel fraction a patch needs to be visible, in (0, 1]; default 1.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 1.0)]
    pub threshold: Option<f64>,
    /// Occupancy thresholds for grids (fractions; ROS map_server trinary defaults).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub thresholds: Option<Thresholds>,
    /// Uncertainty only: samples (default 8).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 2, maximum = 32)]
    pub n: Option<usize>,
    /// Uncertainty only: noise standard deviation in unit pixel range (default 0.05).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 0.5)]
    pub sigma: Option<f64>,
    /// Uncertainty only: noise seed (default 0); same request + seed = same answer.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(maximum = 18446744073709551615u64)]
    pub seed: Option<u64>,
    /// Uncertainty only: also return the variance as a JSON array (it is always in `variance_f32`).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub variance_as_array: bool,
    /// Uncertainty only, for an `occupancy_grid` or `map_server` map (422 for an image): also
    /// return the uncertainty as that map's `nav_msgs/OccupancyGrid`, the answer's
    /// `occupancy_grid`, which a ROS stack publishes beside the prediction as it is.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub uncertainty_grid: bool,
}

/// A label colour, `#rrggbb` (the `#` may be left out).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct HexColour(pub String);

/// 1..=256 distinct `#rrggbb` colours.
fn palette_schema() -> utoipa::openapi::schema::Schema {
    use utoipa::openapi::schema::{ArrayBuilder, ObjectBuilder, SchemaType, Type};
    let list = ArrayBuilder::new()
        .items(
            ObjectBuilder::new()
                .schema_type(SchemaType::new(Type::String))
                .pattern(Some("^#?[0-9a-fA-F]{6}$")),
        )
        .min_items(Some(1))
        .max_items(Some(crate::mapio::palette::MAX_PALETTE))
        .unique_items(true);
    super::nullable(list)
}

impl From<&str> for HexColour {
    fn from(s: &str) -> Self {
        HexColour(s.to_string())
    }
}

/// `/v1/occupancy/predict` as a request object: a grid (or map_server pair) and how to read it.
/// Exactly one of `occupancy_grid`, `map_server`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct OccupancyRequest {
    /// The grid as a robot stack publishes it; its header, resolution and origin come back as sent.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub occupancy_grid: Option<OccupancyGrid>,
    /// The files map_server reads, for maps saved to disk rather than published.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub map_server: Option<MapServerPayload>,
    /// Which patches the model sees; default: every patch without unknown cells.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mask: Option<MaskSpec>,
    /// Share of a patch's cells that must be observed for the model to see it, in (0, 1];
    /// default 1, so a partly observed patch is predicted whole.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 1.0)]
    pub threshold: Option<f64>,
    /// Cell values that read as occupied and free (default map_server's trinary thresholds).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub thresholds: Option<Thresholds>,
}

impl From<OccupancyRequest> for MapRequest {
    fn from(r: OccupancyRequest) -> Self {
        MapRequest {
            occupancy_grid: r.occupancy_grid,
            map_server: r.map_server,
            mask: r.mask,
            threshold: r.threshold,
            thresholds: r.thresholds,
            ..MapRequest::default()
        }
    }
}

/// The body of `/v1/occupancy/predict`: a bare grid or a request object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(untagged)]
pub enum OccupancyBody {
    Grid(OccupancyGrid),
    Request(OccupancyRequest),
}

/// The answer of `/v1/occupancy/predict`: a grid for a bare grid, else a [`GridAnswer`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(untagged)]
pub enum OccupancyAnswer {
    Grid(OccupancyGrid),
    Answer(GridAnswer),
}

/// The predicted map in the caller's own format when it came as a grid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct GridAnswer {
    /// Same header and info (georeferencing unchanged); observed cells bit-identical.
    #[schema(required = true)]
    pub occupancy_grid: Option<OccupancyGrid>,
    /// For map_server input: the YAML and the PGM (254 free / 0 occupied / 205 unknown), base64.
    #[schema(required = true)]
    pub map_server: Option<MapServerPayload>,
}

/// What the service did with the map: the effective patch mask of each frame and the framing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct MaskReport {
    pub frames: Vec<EffectiveMask>,
    /// How the map was placed into 224x224 frames (letterbox or tiles).
    pub framing: Framing,
    /// Pixels the caller observed (pasted back bit-identically).
    pub known_pixels: usize,
}

/// Where a request's time went, in milliseconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct TimingsMs {
    pub queue: f64,
    pub inference: f64,
}

impl From<crate::inference::Timings> for TimingsMs {
    fn from(t: crate::inference::Timings) -> Self {
        TimingsMs {
            queue: t.queue.as_secs_f64() * 1e3,
            inference: t.inference.as_secs_f64() * 1e3,
        }
    }
}
