//! `/health`, `/live` and `/info`.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ProbeStatus {
    Ready,
    Alive,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Status {
    pub status: ProbeStatus,
}

/// Facts about the served model, for `/info` and the responses. It names the model (its
/// directory's name, or the baseline's), never where it was loaded from: a caller needs to know
/// which weights answer and under which licence, not the layout of the host that serves them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ModelInfo {
    /// The model directory's name (`mapmae-small`), or the baseline's (`nearest`).
    pub id: String,
    /// sha256 of model.safetensors (empty for baselines).
    pub sha256: String,
    pub learned: bool,
    /// Licence of the weights being served.
    pub licence: String,
    /// True for random (untrained) weights: predictions are noise.
    pub untrained: bool,
    #[schema(value_type = Option<Object>)]
    pub config: Option<crate::model::MaeConfig>,
    pub parameters: Option<usize>,
    /// Offsets of the colour-to-class rule (free, occupied, outside) fitted for this model
    /// (`labels.json`, see `mapmae::labels`); all zero is nearest-colour labelling. Every
    /// class map the service returns is labelled with it (read from the predictor; this copy
    /// is what `/info` reports).
    #[serde(default)]
    pub label_bias: [f32; 3],
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Limits {
    pub workers: usize,
    pub max_batch: usize,
    pub max_concurrent: usize,
    pub queue_depth: usize,
    pub payload_limit: usize,
    pub max_pixels: u64,
    pub request_timeout_ms: u64,
    pub max_uncertainty_samples: usize,
    pub max_uncertainty_sigma: f32,
    pub max_robots: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Info {
    pub service: String,
    pub version: String,
    pub model: ModelInfo,
    pub limits: Limits,
    pub api_key_required: bool,
    pub uptime_s: f64,
    /// Current queue length.
    pub queued: usize,
    pub ready: bool,
}
