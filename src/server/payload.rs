//! The map part of every request body: how a caller hands us a map (an image, a ROS
//! OccupancyGrid, or a map_server YAML + image pair) and how we answer in the same terms.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::error::ApiError;
use crate::grid::ClassMap;
use crate::mapio::map_server::{load_map_server, write_map_server};
use crate::mapio::modality::map_from_classes;
use crate::mapio::occupancy::{Thresholds, ToGridOptions};
use crate::mapio::{
    decode_map, encode, grid_to_classes, DecodeLimits, DecodedMap, MaskSpec, Modality,
    ModalityOptions, OccupancyGrid, Palette,
};

/// A map_server pair: the YAML text and the image file (PGM or PNG), base64.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct MapServerPayload {
    pub yaml: String,
    /// Base64 of the PGM/PNG the YAML's `image` names.
    pub image: String,
}

/// The map and how to read it. Exactly one of `image`, `occupancy_grid`, `map_server`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MapRequest {
    /// Base64 PNG or PGM (a `data:` URL is fine). Fully transparent pixels are unknown.
    pub image: Option<String>,
    /// A `nav_msgs/OccupancyGrid` as JSON (-1 unknown, 0..100; grid row 0 at the bottom).
    #[schema(value_type = Option<Object>)]
    pub occupancy_grid: Option<OccupancyGrid>,
    pub map_server: Option<MapServerPayload>,
    /// How to read `image`: rgb, semantic, binary or occupancy (3-class colours, the default).
    #[schema(value_type = Option<String>, example = "occupancy")]
    pub modality: Option<Modality>,
    /// Semantic label colours as `#rrggbb`; default: the distinct visible colours.
    pub palette: Option<Vec<String>>,
    /// Which patches the model sees; default `{"mode": "unknown_cells"}`.
    #[schema(value_type = Option<Object>, example = json!({"mode": "fov_rings", "rings": 2}))]
    pub mask: Option<MaskSpec>,
    /// Known-pixel fraction a patch needs to be visible, in (0, 1]; default 1.
    pub threshold: Option<f32>,
    /// Occupancy thresholds for grids (percent; ROS map_server trinary defaults).
    #[schema(value_type = Option<Object>)]
    pub thresholds: Option<Thresholds>,
    /// Uncertainty only: samples (2..=32, default 8).
    pub n: Option<usize>,
    /// Uncertainty only: noise standard deviation in unit pixel range (default 0.05, max 0.5).
    pub sigma: Option<f32>,
    /// Uncertainty only: noise seed (default 0); same request + seed = same answer.
    pub seed: Option<u64>,
    /// Uncertainty only: also return the variance as a JSON array (it is always in `variance_f32`).
    #[serde(default)]
    pub variance_as_array: bool,
}

/// A decoded request map, with what is needed to answer in the caller's format.
pub struct LoadedMap {
    pub decoded: DecodedMap,
    pub grid: Option<OccupancyGrid>,
    pub from_map_server: bool,
}

impl MapRequest {
    pub fn mask(&self) -> MaskSpec {
        self.mask.clone().unwrap_or_default()
    }

    pub fn load(&self, limits: &DecodeLimits) -> Result<LoadedMap, ApiError> {
        let given = [
            self.image.is_some(),
            self.occupancy_grid.is_some(),
            self.map_server.is_some(),
        ]
        .iter()
        .filter(|&&b| b)
        .count();
        if given != 1 {
            return Err(ApiError::Validation(
                "give exactly one of `image`, `occupancy_grid` or `map_server`".into(),
            ));
        }
        let thresholds = self.thresholds.unwrap_or_default();
        if let Some(b64) = &self.image {
            let bytes = encode::base64_decode(b64)?;
            return Ok(LoadedMap {
                decoded: self.decode_image(&bytes, limits)?,
                grid: None,
                from_map_server: false,
            });
        }
        let (grid, from_map_server) = match (&self.occupancy_grid, &self.map_server) {
            (Some(g), _) => (g.clone(), false),
            (_, Some(ms)) => {
                let bytes = encode::base64_decode(&ms.image)?;
                (load_map_server(&ms.yaml, &bytes, limits)?.grid, true)
            }
            _ => unreachable!("exactly one source was checked above"),
        };
        let gc = grid_to_classes(&grid, &thresholds, limits)?;
        Ok(LoadedMap {
            decoded: map_from_classes(&gc.classes, gc.known)?,
            grid: Some(grid),
            from_map_server,
        })
    }

    /// A bare image body (curl): same rules as `image`.
    pub fn decode_image(
        &self,
        bytes: &[u8],
        limits: &DecodeLimits,
    ) -> Result<DecodedMap, ApiError> {
        let palette = match &self.palette {
            Some(list) => Some(Palette::parse_hex_list(&list.join(","))?),
            None => None,
        };
        let opts = ModalityOptions {
            palette,
            ..ModalityOptions::default()
        };
        Ok(decode_map(
            bytes,
            self.modality.unwrap_or(Modality::Occupancy),
            &opts,
            limits,
        )?)
    }
}

/// The predicted map in the caller's own format when it came as a grid.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct GridAnswer {
    /// Same header and info (georeferencing unchanged); observed cells bit-identical.
    #[schema(value_type = Option<Object>)]
    pub occupancy_grid: Option<OccupancyGrid>,
    /// For map_server input: the YAML and the PGM (254 free / 0 occupied / 205 unknown), base64.
    pub map_server: Option<MapServerPayload>,
}

pub fn grid_answer(
    loaded: &LoadedMap,
    classes: &ClassMap,
    known: &[bool],
) -> Result<Option<GridAnswer>, ApiError> {
    let Some(grid) = &loaded.grid else {
        return Ok(None);
    };
    let out = crate::mapio::classes_to_grid(grid, classes, known, None, &ToGridOptions::default())?;
    if loaded.from_map_server {
        let files = write_map_server(&out, "map.pgm")?;
        return Ok(Some(GridAnswer {
            occupancy_grid: None,
            map_server: Some(MapServerPayload {
                yaml: files.yaml,
                image: encode::base64_encode(&files.pgm),
            }),
        }));
    }
    Ok(Some(GridAnswer {
        occupancy_grid: Some(out),
        map_server: None,
    }))
}
