//! Reading the map part of a request body ([`MapRequest`], defined in the wire types) and
//! answering in the caller's own terms (a grid for a grid, a map_server pair for a pair).

use super::error::ApiError;
use super::wire::{GridAnswer, MapRequest, MapServerPayload};
use crate::grid::ClassMap;
use crate::inference::{self, UncertaintyParams};
use crate::mapio::map_server::{load_map_server, write_map_server};
use crate::mapio::modality::map_from_classes;
use crate::mapio::occupancy::ToGridOptions;
use crate::mapio::{
    self, decode_map, encode, grid_to_classes, DecodeLimits, DecodedMap, MaskSpec, Modality,
    ModalityOptions, OccupancyGrid, Palette, PrepareOptions, Prepared,
};

/// The wire carries `f64`, the library computes in `f32`. A value in a range the library accepts
/// stays in it when narrowed: a positive number too small for `f32` becomes the smallest positive
/// one, a number just under 1 stays under 1, and a finite one stays finite, instead of rounding
/// onto a bound the library refuses.
pub fn narrow(v: f64) -> f32 {
    let f = v as f32;
    if v > 0.0 && f == 0.0 {
        f32::MIN_POSITIVE
    } else if v > 0.5 && v < 1.0 && f == 1.0 {
        1.0 - f32::EPSILON / 2.0
    } else if v.is_finite() && f.is_infinite() {
        f32::MAX.copysign(f)
    } else {
        f
    }
}

/// The uncertainty settings of a request, defaults filled in and checked.
pub fn uncertainty_params(
    n: Option<usize>,
    sigma: Option<f64>,
    seed: Option<u64>,
) -> Result<UncertaintyParams, ApiError> {
    let p = UncertaintyParams {
        samples: n.unwrap_or(inference::DEFAULT_SAMPLES),
        sigma: sigma.map(narrow).unwrap_or(inference::DEFAULT_SIGMA),
        seed: seed.unwrap_or(0),
        method: Default::default(),
    };
    p.validate()?;
    Ok(p)
}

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

    /// The uncertainty settings (only `/v1/uncertainty` uses them; every endpoint checks them).
    pub fn uncertainty(&self) -> Result<UncertaintyParams, ApiError> {
        uncertainty_params(self.n, self.sigma, self.seed)
    }

    fn threshold(&self) -> f32 {
        self.threshold
            .map(narrow)
            .unwrap_or(mapio::mask::DEFAULT_THRESHOLD)
    }

    /// Checks every option that can be checked without the map, so that none is accepted
    /// unread: threshold, palette, mask, grid thresholds, uncertainty settings.
    pub fn check_options(&self) -> Result<(), ApiError> {
        mapio::mask::validate_threshold(self.threshold())?;
        self.palette()?;
        self.mask().requested_patches()?;
        self.thresholds.unwrap_or_default().validate()?;
        self.uncertainty()?;
        Ok(())
    }

    fn palette(&self) -> Result<Option<Palette>, ApiError> {
        let Some(list) = &self.palette else {
            return Ok(None);
        };
        let hex: Vec<&str> = list.iter().map(|c| c.0.as_str()).collect();
        Ok(Some(Palette::parse_hex_list(&hex.join(","))?))
    }

    /// Decodes the map (`raw`: a bare-image body read with these options) and frames it for the
    /// model under `mask`.
    pub fn prepare(
        &self,
        limits: &DecodeLimits,
        raw: Option<&[u8]>,
        mask: &MaskSpec,
    ) -> Result<Loaded, ApiError> {
        self.check_options()?;
        let map = match raw {
            Some(bytes) => LoadedMap {
                decoded: self.decode_image(bytes, limits)?,
                grid: None,
                from_map_server: false,
            },
            None => self.load(limits)?,
        };
        let opts = PrepareOptions {
            threshold: self.threshold(),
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
        let opts = ModalityOptions {
            palette: self.palette()?,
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn narrowing_keeps_valid_values_inside_their_range() {
        assert_eq!(narrow(5e-324), f32::MIN_POSITIVE);
        assert!(narrow(0.9999999999999999) < 1.0);
        assert_eq!(narrow(1.0), 1.0);
        assert_eq!(narrow(1e300), f32::MAX);
        assert_eq!(narrow(-1e300), -f32::MAX);
        assert_eq!(narrow(0.25), 0.25);
        assert_eq!(narrow(0.0), 0.0);
        assert!(narrow(-1e-300) <= 0.0);
    }
}
