//! Request-level inference, between map I/O and the engine: runs the frames of a prepared map
//! through the engine, stitches them, and computes the noise-perturbation uncertainty. No HTTP
//! here, so the planners' and the experiment clients' semantics match the endpoints exactly.
//!
//! Uncertainty (the paper's method, after Mi et al.'s "infer-noise"): the MAE is
//! deterministic, so we perturb its *visible input* with Gaussian noise of standard deviation
//! `sigma` (unit pixel range, i.e. sigma = 0.02 is about 5 grey levels), run `n` samples, and
//! report per pixel the variance over the samples summed over the three channels (population
//! variance, i.e. divided by n). Pixels the caller observed are pasted back and have variance 0.

use crate::engine::{Engine, EngineError};
use crate::mapio::{self, EffectiveMask, MapIoError, Prepared};
use crate::predictor::PredictInput;
use image::RgbImage;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use std::time::Duration;

/// Hard limits on uncertainty parameters, so no request can ask for unbounded work.
pub const MAX_SAMPLES: usize = 32;
pub const MAX_SIGMA: f32 = 0.5;
pub const DEFAULT_SAMPLES: usize = 8;
pub const DEFAULT_SIGMA: f32 = 0.05;

#[derive(Debug, thiserror::Error)]
pub enum InferenceError {
    #[error(transparent)]
    Map(#[from] MapIoError),
    #[error(transparent)]
    Engine(#[from] EngineError),
    #[error("invalid uncertainty parameters: {0}")]
    Params(String),
}

/// Where a request's time went, for the timing headers.
#[derive(Debug, Clone, Copy, Default)]
pub struct Timings {
    pub queue: Duration,
    pub inference: Duration,
}

impl Timings {
    fn add(&mut self, r: &crate::engine::JobResult) {
        self.queue += r.queue_time;
        self.inference += r.inference_time;
    }
}

pub struct Inpainted {
    /// The model's raw prediction for every pixel, stitched.
    pub prediction: RgbImage,
    /// Prediction with every known pixel pasted back bit-identically.
    pub composite: RgbImage,
    pub timings: Timings,
}

fn unit_pixels(img: &RgbImage) -> Vec<f32> {
    let hw = (img.width() * img.height()) as usize;
    let mut out = vec![0f32; 3 * hw];
    for (i, p) in img.pixels().enumerate() {
        for c in 0..3 {
            out[c * hw + i] = p.0[c] as f32 / 255.0;
        }
    }
    out
}

fn frame_inputs(prepared: &Prepared) -> Vec<PredictInput> {
    prepared
        .framed
        .tiles
        .iter()
        .zip(&prepared.masks)
        .map(|(tile, mask): (_, &EffectiveMask)| PredictInput {
            pixels: unit_pixels(&tile.rgb),
            visible: mask.visible.clone(),
            known: tile.known.clone(),
        })
        .collect()
}

fn to_rgb(unit: &[f32], side: usize) -> RgbImage {
    crate::model::imaging::unit_chw_to_rgb(unit, side, side)
}

/// Runs every frame of the map (as one job when it fits a batch, else one job per frame).
pub async fn inpaint(engine: &Engine, prepared: &Prepared) -> Result<Inpainted, InferenceError> {
    let inputs = frame_inputs(prepared);
    let side = engine.predictor().image_size();
    let max = engine.config().max_batch;
    let mut timings = Timings::default();
    let mut outputs = Vec::with_capacity(inputs.len());
    for chunk in inputs.chunks(max) {
        let r = engine.submit(chunk.to_vec()).await?;
        timings.add(&r);
        outputs.extend(r.outputs);
    }
    let preds: Vec<RgbImage> = outputs.iter().map(|o| to_rgb(o, side)).collect();
    let prediction = mapio::unframe(&prepared.framed.framing, &preds)?;
    let composite = mapio::composite(&prepared.input.rgb, &prepared.input.known, &prediction)?;
    Ok(Inpainted {
        prediction,
        composite,
        timings,
    })
}

#[derive(Debug, Clone, Copy)]
pub struct UncertaintyParams {
    pub samples: usize,
    pub sigma: f32,
    pub seed: u64,
}

impl Default for UncertaintyParams {
    fn default() -> Self {
        UncertaintyParams {
            samples: DEFAULT_SAMPLES,
            sigma: DEFAULT_SIGMA,
            seed: 0,
        }
    }
}

impl UncertaintyParams {
    pub fn validate(&self, max_batch: usize) -> Result<(), InferenceError> {
        let cap = MAX_SAMPLES.min(max_batch);
        if self.samples < 2 || self.samples > cap {
            return Err(InferenceError::Params(format!(
                "n = {} must be between 2 and {cap}",
                self.samples
            )));
        }
        if !self.sigma.is_finite() || self.sigma <= 0.0 || self.sigma > MAX_SIGMA {
            return Err(InferenceError::Params(format!(
                "sigma = {} must be in (0, {MAX_SIGMA}] (unit pixel range)",
                self.sigma
            )));
        }
        Ok(())
    }
}

pub struct Uncertainty {
    /// Per map pixel, variance summed over channels; 0 at known pixels (see
    /// [`uncertainty_raw`] for the model's own variance there).
    pub variance: Vec<f32>,
    /// Mean prediction with the known pixels pasted back.
    pub mean_composite: RgbImage,
    pub timings: Timings,
}

/// The n perturbed samples of one frame run as one job; frames run one after another.
pub async fn uncertainty(
    engine: &Engine,
    prepared: &Prepared,
    params: &UncertaintyParams,
) -> Result<Uncertainty, InferenceError> {
    let mut u = uncertainty_raw(engine, prepared, params).await?;
    for (v, &k) in u.variance.iter_mut().zip(&prepared.input.known) {
        if k {
            *v = 0.0;
        }
    }
    Ok(u)
}

/// Like [`uncertainty`], but keeps the variance of the model's own reconstruction at known
/// pixels: how sensitive the prediction is there. KMeans-U2 clusters explored cells whose
/// prediction is unstable, which needs this.
pub async fn uncertainty_raw(
    engine: &Engine,
    prepared: &Prepared,
    params: &UncertaintyParams,
) -> Result<Uncertainty, InferenceError> {
    params.validate(engine.config().max_batch)?;
    let side = engine.predictor().image_size();
    let hw = side * side;
    let normal =
        Normal::new(0.0f32, params.sigma).map_err(|e| InferenceError::Params(e.to_string()))?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(params.seed);
    let mut timings = Timings::default();
    let mut variances = Vec::new();
    let mut means = Vec::new();
    for base in frame_inputs(prepared) {
        let samples: Vec<PredictInput> = (0..params.samples)
            .map(|_| {
                let mut s = base.clone();
                for c in 0..3 {
                    for i in 0..hw {
                        if s.known[i] {
                            let v = s.pixels[c * hw + i] + normal.sample(&mut rng);
                            s.pixels[c * hw + i] = v.clamp(0.0, 1.0);
                        }
                    }
                }
                s
            })
            .collect();
        let r = engine.submit(samples).await?;
        timings.add(&r);
        let n = r.outputs.len() as f32;
        let mut mean = vec![0f32; 3 * hw];
        for o in &r.outputs {
            for (m, v) in mean.iter_mut().zip(o) {
                *m += v / n;
            }
        }
        let mut var = vec![0f32; hw];
        for o in &r.outputs {
            for c in 0..3 {
                for i in 0..hw {
                    let d = o[c * hw + i] - mean[c * hw + i];
                    var[i] += d * d / n;
                }
            }
        }
        variances.push(var);
        means.push(to_rgb(&mean, side));
    }
    let variance = mapio::unframe_values(&prepared.framed.framing, &variances)?;
    let mean = mapio::unframe(&prepared.framed.framing, &means)?;
    let mean_composite = mapio::composite(&prepared.input.rgb, &prepared.input.known, &mean)?;
    Ok(Uncertainty {
        variance,
        mean_composite,
        timings,
    })
}
