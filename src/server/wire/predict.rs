//! `/v1/inpaint` and `/v1/uncertainty`: query options of a bare-image body and the answers.

use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};

use super::map::{GridAnswer, MaskReport, TimingsMs};
use crate::inference::UncertaintyMethod;
use crate::mapio::{Modality, OccupancyGrid};

/// A bare map image (PNG or PGM bytes) as a body, the curl path; also a bare-image answer.
pub struct ImageBytes;

impl utoipa::PartialSchema for ImageBytes {
    fn schema() -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
        use utoipa::openapi::schema::{ObjectBuilder, SchemaFormat, SchemaType, Type};
        ObjectBuilder::new()
            .schema_type(SchemaType::new(Type::String))
            .format(Some(SchemaFormat::Custom(
                super::map::IMAGE_BYTES_FORMAT.into(),
            )))
            .into()
    }
}

impl ToSchema for ImageBytes {}

/// How to read a bare-image body (`content-type: image/png`), the curl path.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct MapQuery {
    /// How to read the image (default occupancy).
    #[param(inline)]
    pub modality: Option<Modality>,
    /// A mask in query form: `fov_rings:2`, `visible:1,2,3`, `masked:0,13`, `grid:<14 rows split by />`, `unknown_cells`.
    #[param(
        pattern = r"^(unknown_cells|unknown|(fov_rings|fov):[1-3]|(visible|masked):((1[0-8][0-9]|19[0-5]|[1-9]?[0-9])(,(1[0-8][0-9]|19[0-5]|[1-9]?[0-9]))*)?|grid:([01#.]{14}/){13}[01#.]{14})$"
    )]
    pub mask: Option<String>,
    /// Shortcut for `mask=fov_rings:N`, used when `mask` is absent.
    #[param(minimum = 1, maximum = 3)]
    pub fov_rings: Option<usize>,
    /// Known-pixel fraction for a patch to be visible, (0, 1].
    #[param(exclusive_minimum = 0.0, maximum = 1.0)]
    pub threshold: Option<f64>,
    /// Comma-separated `#rrggbb` semantic palette (the `#` may be left out).
    #[param(pattern = r"^#?[0-9a-fA-F]{6}(,#?[0-9a-fA-F]{6})*$")]
    pub palette: Option<String>,
}

/// What a bare-image `/v1/inpaint` answers with.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum InpaintOutput {
    /// The prediction with every known pixel pasted back.
    #[default]
    Composite,
    /// The model's raw output.
    Prediction,
    /// The composite snapped to the palette (the composite for `rgb`).
    Labels,
    /// Class-probability models only (422 otherwise): every pixel's probabilities of
    /// occupied, free and outside as its red, green and blue channel, round(255 p).
    Probabilities,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct InpaintQuery {
    /// What a bare-image answer contains (default composite).
    #[param(inline)]
    pub output: Option<InpaintOutput>,
    /// JSON answers: also send `probabilities_png` (class-probability models only; 422
    /// otherwise).
    pub probabilities: Option<bool>,
}

/// What a bare-image `/v1/uncertainty` answers with.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum UncertaintyOutput {
    /// The uncertainty, min-max scaled.
    #[default]
    Heatmap,
    /// The mean prediction with known pixels pasted back.
    Mean,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct UncertaintyQuery {
    /// What a bare-image answer contains (default heatmap).
    #[param(inline)]
    pub output: Option<UncertaintyOutput>,
    /// How uncertainty is computed (JSON bodies too; default `noise_variance`, the paper's).
    /// `entropy` and `one_minus_max` take one forward and need a model that outputs class
    /// probabilities (`mapmae_output: class_logits` in its config.json); 422 otherwise.
    #[param(inline)]
    pub method: Option<UncertaintyMethod>,
    /// Samples of `noise_variance` (default 8).
    #[param(minimum = 2, maximum = 32)]
    pub n: Option<usize>,
    /// Noise of `noise_variance`, unit pixel range (default 0.05).
    #[param(exclusive_minimum = 0.0, maximum = 0.5)]
    pub sigma: Option<f64>,
    #[param(minimum = 0, maximum = 18446744073709551615u64)]
    pub seed: Option<u64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct InpaintResponse {
    pub model: String,
    pub modality: Modality,
    pub width: usize,
    pub height: usize,
    /// The prediction with every known pixel pasted back, PNG base64.
    pub composite_png: String,
    /// The model's raw output for every pixel, PNG base64; for class-probability models the
    /// colour of each pixel's most likely class.
    pub prediction_png: String,
    /// With `probabilities=true` (class-probability models): every pixel's probabilities of
    /// occupied, free and outside as its red, green and blue channel, round(255 p), PNG
    /// base64. At observed pixels they are the model's own reconstruction.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub probabilities_png: Option<String>,
    /// Labelled modalities: the composite snapped to the palette, PNG base64.
    pub labels_png: Option<String>,
    /// The palette labels refer to, `#rrggbb`.
    pub palette: Option<Vec<String>>,
    pub mask: MaskReport,
    /// For grid input: the same grid with unknown cells predicted.
    pub grid: Option<GridAnswer>,
    pub timings_ms: TimingsMs,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct UncertaintyResponse {
    pub model: String,
    pub width: usize,
    pub height: usize,
    /// How the values were computed; `n` and `sigma` apply to `noise_variance` only.
    pub method: UncertaintyMethod,
    pub n: usize,
    pub sigma: f32,
    pub seed: u64,
    /// Per-pixel uncertainty, little-endian f32, row-major, base64: for `noise_variance` the
    /// variance summed over channels (unit range), for `entropy` the class entropy over ln 3
    /// (0 to 1), for `one_minus_max` 1 - the largest class probability (0 to 2/3). 0 at observed
    /// pixels.
    pub variance_f32: String,
    /// The same values as a JSON array, when `variance_as_array` was set.
    pub variance: Option<Vec<f32>>,
    /// Viewable heatmap of the variance (min-max scaled), PNG base64.
    pub heatmap_png: String,
    pub variance_max: f32,
    pub variance_mean: f32,
    /// Mean of the n predictions with known pixels pasted back, PNG base64 (one-forward
    /// methods: the prediction).
    pub mean_png: String,
    /// With `uncertainty_grid`: the uncertainty as the caller's grid, header and info as sent,
    /// each cell round(100 * value / the method's largest value) (`entropy` 1, `one_minus_max`
    /// 2/3, `noise_variance` 3/4), so 0..100 on the same scale on every map, and 0 where the
    /// cell was observed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub occupancy_grid: Option<OccupancyGrid>,
    pub mask: MaskReport,
    pub timings_ms: TimingsMs,
}
