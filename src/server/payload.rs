//! Reading the map part of a request body ([`MapRequest`], defined in the wire types) and
//! answering in the caller's own terms (a grid for a grid, a map_server pair for a pair).

use super::error::ApiError;
use super::wire::{GridAnswer, MapRequest, MapServerPayload};
use crate::grid::ClassMap;
use crate::mapio::map_server::{load_map_server, write_map_server};
use crate::mapio::modality::map_from_classes;
use crate::mapio::occupancy::ToGridOptions;
use crate::mapio::{
    self, decode_map, encode, grid_to_classes, DecodeLimits, DecodedMap, MaskSpec, Modality,
    ModalityOptions, OccupancyGrid, Palette, PrepareOptions, Prepared,
};

/// A decoded request map, with what is needed to answer in the caller's format.
pub struct LoadedMap {
    pub decoded: DecodedMap,
    pub grid: Option<OccupancyGrid>,
    pub from_map_server: bool,
}

/// A request map decoded and cut into model frames.
pub struct Loaded {
    pub map: LoadedMap,
    pub prepared: Prepared,
}

impl MapRequest {
    pub fn mask(&self) -> MaskSpec {
        self.mask.clone().unwrap_or_default()
    }

    /// Decodes the map (`raw`: a bare-image body read with these options) and frames it for the
    /// model under `mask`.
    pub fn prepare(
        &self,
        limits: &DecodeLimits,
        raw: Option<&[u8]>,
        mask: &MaskSpec,
    ) -> Result<Loaded, ApiError> {
        let map = match raw {
            Some(bytes) => LoadedMap {
                decoded: self.decode_image(bytes, limits)?,
                grid: None,
                from_map_server: false,
            },
            None => self.load(limits)?,
        };
        let opts = PrepareOptions {
            threshold: self.threshold.unwrap_or(mapio::mask::DEFAULT_THRESHOLD),
            limits: *limits,
            ..PrepareOptions::default()
        };
        let prepared = mapio::prepare(&map.decoded.input, mask, &opts)?;
        Ok(Loaded { map, prepared })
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
            Some(list) => {
                let hex: Vec<&str> = list.iter().map(|c| c.0.as_str()).collect();
                Some(Palette::parse_hex_list(&hex.join(","))?)
            }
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
