//! Request-level inference, between map I/O and the engine: runs the frames of a prepared map
//! through the engine, stitches them, computes the noise-perturbation uncertainty, and turns the
//! result into the class map a planner reads ([`predict_classes`], the one labelling of the
//! service). No HTTP here, so the planners' and the experiment clients' semantics match the
//! endpoints exactly.
//!
//! Uncertainty (the paper's method, after Mi et al.'s "infer-noise"): the MAE is
//! deterministic, so we perturb its *visible input* with Gaussian noise of standard deviation
//! `sigma` (unit pixel range, i.e. sigma = 0.02 is about 5 grey levels), run `n` samples, and
//! report per pixel the variance over the samples summed over the three channels (population
//! variance, i.e. divided by n). Pixels the caller observed are pasted back and have variance 0.

use crate::engine::{Engine, EngineError, JobResult};
use crate::grid::ClassMap;
use crate::mapio::{self, EffectiveMask, MapIoError, Modality, Palette, Prepared};
use crate::predictor::PredictInput;
use image::RgbImage;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use std::ops::{Add, AddAssign};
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

/// Where a request's time went, for the timing headers. Parts of a request add up with `+`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Timings {
    pub queue: Duration,
    pub inference: Duration,
}

impl From<&JobResult> for Timings {
    fn from(r: &JobResult) -> Self {
        Timings {
            queue: r.queue_time,
            inference: r.inference_time,
        }
    }
}

impl Add for Timings {
    type Output = Timings;
    fn add(self, o: Timings) -> Timings {
        Timings {
            queue: self.queue + o.queue,
            inference: self.inference + o.inference,
        }
    }
}

impl AddAssign for Timings {
    fn add_assign(&mut self, o: Timings) {
        *self = *self + o;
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
        timings += Timings::from(&r);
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

#[derive(Debug, Clone, Copy, PartialEq)]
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
    pub fn validate(&self) -> Result<(), InferenceError> {
        if self.samples < 2 || self.samples > MAX_SAMPLES {
            return Err(InferenceError::Params(format!(
                "n = {} must be between 2 and {MAX_SAMPLES}",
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

/// The n perturbed samples of one frame run as one job (several when n is over the engine's
/// batch); frames run one after another.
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
    params.validate()?;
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
        let mut outputs = Vec::with_capacity(samples.len());
        for chunk in samples.chunks(engine.config().max_batch.max(1)) {
            let r = engine.submit(chunk.to_vec()).await?;
            timings += Timings::from(&r);
            outputs.extend(r.outputs);
        }
        let n = outputs.len() as f32;
        let mut mean = vec![0f32; 3 * hw];
        for o in &outputs {
            for (m, v) in mean.iter_mut().zip(o) {
                *m += v / n;
            }
        }
        let mut var = vec![0f32; hw];
        for o in &outputs {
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

/// Which variance a planning prediction also needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Spread {
    /// Variance zeroed at observed pixels ([`uncertainty`]): how unsure the prediction is where
    /// nothing was seen (navigation's uncertainty penalty).
    Unobserved(UncertaintyParams),
    /// The model's own variance everywhere ([`uncertainty_raw`]): KMeans-U2 clusters explored
    /// cells whose prediction is unstable.
    Everywhere(UncertaintyParams),
}

/// A map predicted for planning: its classes and, when asked, its variance.
pub struct ClassPrediction {
    /// The composite labelled with the served model's rule.
    pub classes: ClassMap,
    pub variance: Option<Vec<f32>>,
    pub timings: Timings,
}

/// The class map every planner and grid answer reads: the served model's fitted colour-to-class
/// rule applied to the composite. The one place the service decides how colours become classes.
pub fn classify(engine: &Engine, composite: &RgbImage) -> ClassMap {
    engine.predictor().labels().classify(composite)
}

/// The label image of a composite in the caller's palette: the model's rule for the 3-class
/// colours (so it agrees with [`classify`]), nearest palette colour for other palettes, none
/// for `rgb`.
pub fn label_image(
    engine: &Engine,
    modality: Modality,
    palette: Option<&Palette>,
    composite: &RgbImage,
) -> Result<Option<RgbImage>, InferenceError> {
    let Some(p) = palette else { return Ok(None) };
    if modality == Modality::Occupancy {
        return Ok(Some(classify(engine, composite).to_rgb()));
    }
    let labels = mapio::to_labels(composite, p);
    let (w, h) = (composite.width() as usize, composite.height() as usize);
    Ok(Some(mapio::labels_to_rgb(&labels, w, h, p)?))
}

/// Predicts a prepared map for planning: the classes of the composite and, with `spread`, the
/// variance over noise-perturbed inputs.
pub async fn predict_classes(
    engine: &Engine,
    prepared: &Prepared,
    spread: Option<Spread>,
) -> Result<ClassPrediction, InferenceError> {
    if let Some(Spread::Unobserved(p) | Spread::Everywhere(p)) = &spread {
        p.validate()?;
    }
    let out = inpaint(engine, prepared).await?;
    let mut timings = out.timings;
    let variance = match spread {
        None => None,
        Some(s) => {
            let u = match s {
                Spread::Unobserved(p) => uncertainty(engine, prepared, &p).await?,
                Spread::Everywhere(p) => uncertainty_raw(engine, prepared, &p).await?,
            };
            timings += u.timings;
            Some(u.variance)
        }
    };
    Ok(ClassPrediction {
        classes: classify(engine, &out.composite),
        variance,
        timings,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timings_add_up_field_by_field() {
        let ms = Duration::from_millis;
        let a = Timings {
            queue: ms(2),
            inference: ms(5),
        };
        let mut b = Timings {
            queue: ms(1),
            inference: ms(7),
        };
        b += a;
        assert_eq!(
            b,
            a + Timings {
                queue: ms(1),
                inference: ms(7)
            }
        );
        assert_eq!((b.queue, b.inference), (ms(3), ms(12)));
    }

    #[test]
    fn uncertainty_limits_are_checked() {
        let p = |samples, sigma| UncertaintyParams {
            samples,
            sigma,
            seed: 0,
        };
        assert!(p(2, 0.05).validate().is_ok());
        assert!(p(MAX_SAMPLES, MAX_SIGMA).validate().is_ok());
        assert!(p(1, 0.05).validate().is_err());
        assert!(p(MAX_SAMPLES + 1, 0.05).validate().is_err());
        assert!(p(8, 0.0).validate().is_err());
        assert!(p(8, f32::NAN).validate().is_err());
    }
}
