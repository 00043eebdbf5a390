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
//!
//! Models that output class probabilities ([`OutputKind::ClassLogits`]) answer with the colour
//! of each pixel's most likely class, so a 3-class map comes back as a clean 3-class map, and
//! keep the probabilities for who asks. They also give uncertainty from one forward: the
//! entropy of the class distribution, or one minus its largest probability
//! ([`UncertaintyMethod`]).

use crate::engine::{Admission, Engine, EngineError, JobResult};
use crate::grid::ClassMap;
use crate::labels::LabelRule;
use crate::mapio::{self, EffectiveMask, MapIoError, Modality, Palette, Prepared};
use crate::model::config::OutputKind;
use crate::model::imaging::unit_chw_to_rgb;
use crate::offload::cpu_bound;
use crate::predictor::PredictInput;
use image::RgbImage;
use rand::SeedableRng;
use rand_distr::Normal;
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
    /// The model's raw prediction for every pixel, stitched; for class-probability models the
    /// colour of each pixel's most likely class.
    pub prediction: RgbImage,
    /// Prediction with every known pixel pasted back bit-identically.
    pub composite: RgbImage,
    /// Class-probability models, when asked for: P(occupied), P(free), P(outside) of every
    /// pixel in its red, green and blue channel, as round(255 p). At observed pixels they are
    /// the model's own reconstruction, not the observation.
    pub probabilities: Option<RgbImage>,
    pub timings: Timings,
}

fn unit_pixels(img: &RgbImage) -> Vec<f32> {
    let hw = (img.width() * img.height()) as usize;
    let mut out = vec![0f32; 3 * hw];
    let (r, rest) = out.split_at_mut(hw);
    let (g, b) = rest.split_at_mut(hw);
    for (i, p) in img.as_raw().chunks_exact(3).enumerate() {
        r[i] = p[0] as f32 / 255.0;
        g[i] = p[1] as f32 / 255.0;
        b[i] = p[2] as f32 / 255.0;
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

/// Each pixel's class under the served model's label rule, painted in its class colour, from
/// the output as RGB8 (`unit_chw_to_rgb`). On class probabilities read as colours,
/// nearest-colour labelling is the argmax, and a fitted rule (`labels.json`) shifts it, exactly
/// as the evaluator scores it.
fn class_colours(rule: LabelRule, painted: &RgbImage) -> RgbImage {
    rule.classify(painted).to_rgb()
}

/// Every frame's unit-range output, in frame order.
async fn frame_outputs(
    admitted: &Admission,
    prepared: &Prepared,
) -> Result<(Vec<Vec<f32>>, Timings), InferenceError> {
    let inputs = cpu_bound(|| frame_inputs(prepared));
    let max = admitted.engine().config().max_batch;
    let mut timings = Timings::default();
    let mut outputs = Vec::with_capacity(inputs.len());
    for chunk in inputs.chunks(max) {
        let r = admitted.submit(chunk.to_vec()).await?;
        timings += Timings::from(&r);
        outputs.extend(r.outputs);
    }
    Ok((outputs, timings))
}

/// Whether the served model outputs class probabilities.
pub fn has_class_probabilities(engine: &Engine) -> bool {
    engine.predictor().output_kind() == OutputKind::ClassLogits
}

/// Runs every frame of the map (as one job when it fits a batch, else one job per frame).
/// `with_probabilities`: also reassemble the class-probability image (class models only), which
/// costs an unframing and is sent only to who asks for it.
pub async fn inpaint(
    engine: &Engine,
    prepared: &Prepared,
    with_probabilities: bool,
) -> Result<Inpainted, InferenceError> {
    inpaint_admitted(&engine.admit()?, prepared, with_probabilities).await
}

/// [`inpaint`] as part of a request the engine has already admitted.
async fn inpaint_admitted(
    admitted: &Admission,
    prepared: &Prepared,
    with_probabilities: bool,
) -> Result<Inpainted, InferenceError> {
    let engine = admitted.engine();
    let side = engine.predictor().image_size();
    let (outputs, timings) = frame_outputs(admitted, prepared).await?;
    let framing = &prepared.framed.framing;
    cpu_bound(|| {
        let raw: Vec<RgbImage> = outputs
            .iter()
            .map(|o| unit_chw_to_rgb(o, side, side))
            .collect();
        let (prediction, probabilities) = if has_class_probabilities(engine) {
            let rule = engine.predictor().labels();
            let classes: Vec<RgbImage> = raw.iter().map(|r| class_colours(rule, r)).collect();
            (
                mapio::unframe(framing, &classes)?,
                with_probabilities
                    .then(|| mapio::unframe(framing, &raw))
                    .transpose()?,
            )
        } else {
            (mapio::unframe(framing, &raw)?, None)
        };
        let composite = mapio::composite(&prepared.input.rgb, &prepared.input.known, &prediction)?;
        Ok(Inpainted {
            prediction,
            composite,
            probabilities,
            timings,
        })
    })
}

/// How per-pixel uncertainty is computed.
#[derive(
    Debug,
    Clone,
    Copy,
    Default,
    PartialEq,
    Eq,
    serde::Serialize,
    serde::Deserialize,
    utoipa::ToSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum UncertaintyMethod {
    /// The paper's: variance over `n` forwards on noise-perturbed inputs, summed over the
    /// three channels (any model).
    #[default]
    NoiseVariance,
    /// Entropy of the class distribution divided by ln 3, so 0 (certain) to 1 (uniform); one
    /// forward, class-probability models only.
    Entropy,
    /// One minus the largest class probability, 0 to 2/3; one forward, class-probability
    /// models only.
    OneMinusMax,
}

impl UncertaintyMethod {
    pub fn needs_class_probabilities(self) -> bool {
        self != UncertaintyMethod::NoiseVariance
    }

    pub fn name(self) -> &'static str {
        match self {
            UncertaintyMethod::NoiseVariance => "noise_variance",
            UncertaintyMethod::Entropy => "entropy",
            UncertaintyMethod::OneMinusMax => "one_minus_max",
        }
    }

    /// The largest value the method can give, so that a value can be stated as a share of it:
    /// entropy is already over ln 3 (1), one minus the largest of three probabilities is at
    /// most 2/3, and the population variance of a value in [0, 1] is at most 1/4 per channel,
    /// 3/4 over the three (an output outside [0, 1] can exceed it; callers clamp).
    pub fn full_scale(self) -> f32 {
        match self {
            UncertaintyMethod::NoiseVariance => 0.75,
            UncertaintyMethod::Entropy => 1.0,
            UncertaintyMethod::OneMinusMax => 2.0 / 3.0,
        }
    }

    /// The uncertainty of one pixel's class probabilities (`None` for noise variance, which
    /// needs several forwards).
    pub fn of_probabilities(self, p: [f32; 3]) -> Option<f32> {
        match self {
            UncertaintyMethod::NoiseVariance => None,
            UncertaintyMethod::Entropy => {
                let h: f32 = p.iter().filter(|&&q| q > 0.0).map(|&q| -q * q.ln()).sum();
                Some((h / 3f32.ln()).clamp(0.0, 1.0))
            }
            UncertaintyMethod::OneMinusMax => {
                Some((1.0 - p[0].max(p[1]).max(p[2])).clamp(0.0, 1.0))
            }
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UncertaintyParams {
    /// Forwards of the noise method (unused by the one-forward methods).
    pub samples: usize,
    /// Noise of the noise method (unused by the one-forward methods).
    pub sigma: f32,
    pub seed: u64,
    pub method: UncertaintyMethod,
}

impl Default for UncertaintyParams {
    fn default() -> Self {
        UncertaintyParams {
            samples: DEFAULT_SAMPLES,
            sigma: DEFAULT_SIGMA,
            seed: 0,
            method: UncertaintyMethod::NoiseVariance,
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
    /// Per map pixel, the method's uncertainty (variance summed over channels for the noise
    /// method); 0 at known pixels (see [`uncertainty_raw`] for the model's own value there).
    pub variance: Vec<f32>,
    /// Mean prediction with the known pixels pasted back (for the one-forward methods, the
    /// prediction itself: the most likely class's colour).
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
    params.validate()?;
    uncertainty_admitted(&engine.admit()?, prepared, params).await
}

/// [`uncertainty`] as part of a request the engine has already admitted.
async fn uncertainty_admitted(
    admitted: &Admission,
    prepared: &Prepared,
    params: &UncertaintyParams,
) -> Result<Uncertainty, InferenceError> {
    let mut u = uncertainty_raw_admitted(admitted, prepared, params).await?;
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
    uncertainty_raw_admitted(&engine.admit()?, prepared, params).await
}

/// [`uncertainty_raw`] as part of a request the engine has already admitted: however many
/// jobs its samples and frames take, none of them can be refused.
async fn uncertainty_raw_admitted(
    admitted: &Admission,
    prepared: &Prepared,
    params: &UncertaintyParams,
) -> Result<Uncertainty, InferenceError> {
    params.validate()?;
    let engine = admitted.engine();
    if params.method.needs_class_probabilities() {
        return probability_uncertainty(admitted, prepared, params.method).await;
    }
    let side = engine.predictor().image_size();
    let hw = side * side;
    let normal =
        Normal::new(0.0f32, params.sigma).map_err(|e| InferenceError::Params(e.to_string()))?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(params.seed);
    let mut timings = Timings::default();
    let mut variances = Vec::new();
    let mut means = Vec::new();
    for base in cpu_bound(|| frame_inputs(prepared)) {
        let n = params.samples;
        let samples: Vec<PredictInput> =
            cpu_bound(|| (0..n).map(|_| base.with_noise(&normal, &mut rng)).collect());
        // One job per worker, all queued at once: on an idle server the samples' forwards run
        // side by side instead of one worker doing all n while the others wait; under load
        // the jobs simply queue like any others.
        let cfg = engine.config();
        let jobs = cfg.workers.clamp(1, samples.len().max(1));
        let per = samples.len().div_ceil(jobs).clamp(1, cfg.max_batch.max(1));
        let mut samples = samples.into_iter().peekable();
        let mut chunks = Vec::with_capacity(jobs);
        while samples.peek().is_some() {
            chunks.push(samples.by_ref().take(per).collect::<Vec<_>>());
        }
        let answers =
            futures_util::future::try_join_all(chunks.into_iter().map(|c| admitted.submit(c)))
                .await?;
        // The jobs ran at the same time: the wall time they took is the longest of each.
        let mut outputs = Vec::with_capacity(n);
        let mut frame = Timings::default();
        for r in answers {
            frame.queue = frame.queue.max(r.queue_time);
            frame.inference = frame.inference.max(r.inference_time);
            outputs.extend(r.outputs);
        }
        timings += frame;
        let (var, mean) = cpu_bound(|| {
            let (var, mean) = mean_and_variance(&outputs, hw);
            (var, unit_chw_to_rgb(&mean, side, side))
        });
        variances.push(var);
        means.push(mean);
    }
    cpu_bound(|| {
        let variance = mapio::unframe_values(&prepared.framed.framing, &variances)?;
        let mean = mapio::unframe(&prepared.framed.framing, &means)?;
        let mean_composite = mapio::composite(&prepared.input.rgb, &prepared.input.known, &mean)?;
        Ok(Uncertainty {
            variance,
            mean_composite,
            timings,
        })
    })
}

/// Per pixel, the population variance over `outputs` (each (3, hw)) summed over the channels,
/// and the mean output.
fn mean_and_variance(outputs: &[Vec<f32>], hw: usize) -> (Vec<f32>, Vec<f32>) {
    let n = outputs.len().max(1) as f32;
    let mut mean = vec![0f32; 3 * hw];
    for o in outputs {
        for (m, v) in mean.iter_mut().zip(o) {
            *m += v / n;
        }
    }
    let mut var = vec![0f32; hw];
    for o in outputs {
        for c in 0..3 {
            for i in 0..hw {
                let d = o[c * hw + i] - mean[c * hw + i];
                var[i] += d * d / n;
            }
        }
    }
    (var, mean)
}

/// The one-forward methods: the uncertainty of each pixel's class probabilities.
async fn probability_uncertainty(
    admitted: &Admission,
    prepared: &Prepared,
    method: UncertaintyMethod,
) -> Result<Uncertainty, InferenceError> {
    let engine = admitted.engine();
    check_method(engine, method)?;
    let (outputs, timings) = frame_outputs(admitted, prepared).await?;
    cpu_bound(|| stitch_probability_uncertainty(engine, prepared, method, &outputs, timings))
}

/// [`probability_uncertainty`] once every frame's output is in: per-pixel values and class
/// colours, stitched.
fn stitch_probability_uncertainty(
    engine: &Engine,
    prepared: &Prepared,
    method: UncertaintyMethod,
    outputs: &[Vec<f32>],
    timings: Timings,
) -> Result<Uncertainty, InferenceError> {
    let side = engine.predictor().image_size();
    let hw = side * side;
    let values: Vec<Vec<f32>> = outputs
        .iter()
        .map(|o| {
            (0..hw)
                .map(|i| {
                    method
                        .of_probabilities([o[i], o[hw + i], o[2 * hw + i]])
                        .unwrap_or(0.0)
                })
                .collect()
        })
        .collect();
    let rule = engine.predictor().labels();
    let classes: Vec<RgbImage> = outputs
        .iter()
        .map(|o| class_colours(rule, &unit_chw_to_rgb(o, side, side)))
        .collect();
    let framing = &prepared.framed.framing;
    let variance = mapio::unframe_values(framing, &values)?;
    let prediction = mapio::unframe(framing, &classes)?;
    let mean_composite = mapio::composite(&prepared.input.rgb, &prepared.input.known, &prediction)?;
    Ok(Uncertainty {
        variance,
        mean_composite,
        timings,
    })
}

/// A clear refusal when `what` needs class probabilities the served model does not give: the
/// one check behind `?probabilities=true`, `output=probabilities` and the one-forward
/// uncertainty methods, so each names the same reason.
pub fn require_class_probabilities(engine: &Engine, what: &str) -> Result<(), InferenceError> {
    if has_class_probabilities(engine) {
        return Ok(());
    }
    Err(InferenceError::Params(format!(
        "{what} needs a model that outputs class probabilities; the served model `{}` paints RGB",
        engine.predictor().id()
    )))
}

/// [`require_class_probabilities`] for the methods that read them.
pub fn check_method(engine: &Engine, method: UncertaintyMethod) -> Result<(), InferenceError> {
    if !method.needs_class_probabilities() {
        return Ok(());
    }
    require_class_probabilities(
        engine,
        &format!(
            "uncertainty method `{}` (use `noise_variance` with this model)",
            method.name()
        ),
    )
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
    // One admission for the prediction and its variance: a planning step is one request.
    let admitted = engine.admit()?;
    let out = inpaint_admitted(&admitted, prepared, false).await?;
    let mut timings = out.timings;
    let variance = match spread {
        None => None,
        Some(s) => {
            let u = match s {
                Spread::Unobserved(p) => uncertainty_admitted(&admitted, prepared, &p).await?,
                Spread::Everywhere(p) => uncertainty_raw_admitted(&admitted, prepared, &p).await?,
            };
            timings += u.timings;
            Some(u.variance)
        }
    };
    Ok(ClassPrediction {
        classes: cpu_bound(|| classify(engine, &out.composite)),
        variance,
        timings,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn variance_sums_the_channels_population_variance_per_pixel() {
        // Two pixels, two samples: pixel 0 differs by 2 in channel 0 only, pixel 1 by 1 in
        // every channel. Population variance is (d/2)^2 per differing channel.
        let a = vec![0.0, 1.0, 5.0, 1.0, 5.0, 1.0];
        let b = vec![2.0, 2.0, 5.0, 2.0, 5.0, 2.0];
        let (var, mean) = mean_and_variance(&[a, b], 2);
        assert_eq!(mean, vec![1.0, 1.5, 5.0, 1.5, 5.0, 1.5]);
        assert_eq!(var, vec![1.0, 0.75]);
        let (var, _) = mean_and_variance(&[vec![0.3; 6]], 2);
        assert_eq!(var, vec![0.0, 0.0], "one sample has no spread");
    }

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
    fn pixel_conversions_match_the_model_imaging_ones() {
        let side = 16;
        let hw = side * side;
        let mut unit: Vec<f32> = (0..3 * hw)
            .map(|i| {
                let k = (i % 260) as f32 - 2.0;
                // Near every rounding boundary: k/255 and (k +- 0.5)/255, nudged by one ulp.
                match i % 5 {
                    0 => k / 255.0,
                    1 => (k + 0.5) / 255.0,
                    2 => (k - 0.5) / 255.0,
                    3 => f32::from_bits(((k + 0.5) / 255.0).to_bits().wrapping_sub(1)),
                    _ => f32::from_bits(((k + 0.5) / 255.0).to_bits() + 1),
                }
            })
            .collect();
        unit[0] = f32::NAN;
        unit[1] = f32::INFINITY;
        unit[2] = f32::NEG_INFINITY;
        unit[3] = -0.0;
        let want = unit_chw_to_rgb(&unit, side, side);
        for (i, p) in want.pixels().enumerate() {
            for c in 0..3 {
                let v = unit[c * hw + i];
                assert_eq!(p.0[c], (v * 255.0).round().clamp(0.0, 255.0) as u8, "{v}");
            }
        }
        let back = unit_pixels(&want);
        for (i, p) in want.pixels().enumerate() {
            for c in 0..3 {
                assert_eq!(back[c * hw + i], p.0[c] as f32 / 255.0);
            }
        }
    }

    #[test]
    fn argmax_colours_and_probability_uncertainties() {
        let side = 2;
        // Pixels: occupied-leaning, free-leaning, outside-leaning, a tie of red and green.
        let unit = [
            0.7, 0.1, 0.2, 0.4, // red
            0.2, 0.8, 0.2, 0.4, // green
            0.1, 0.1, 0.6, 0.2, // blue
        ];
        let px = |rule| -> Vec<[u8; 3]> {
            class_colours(rule, &unit_chw_to_rgb(&unit, side, side))
                .pixels()
                .map(|p| p.0)
                .collect()
        };
        // Nearest colour is the argmax; a tie goes to the first class (free).
        assert_eq!(
            px(LabelRule::NEAREST),
            vec![[255, 0, 0], [0, 255, 0], [0, 0, 255], [0, 255, 0]]
        );
        // A wall bias of 0.3 is 0.15 of probability: the tie and nothing else turns occupied.
        let walls = LabelRule {
            bias: [0.0, 0.3, 0.0],
        };
        assert_eq!(
            px(walls),
            vec![[255, 0, 0], [0, 255, 0], [0, 0, 255], [255, 0, 0]]
        );
        let e = |p| UncertaintyMethod::Entropy.of_probabilities(p).unwrap();
        let m = |p| UncertaintyMethod::OneMinusMax.of_probabilities(p).unwrap();
        assert!(e([1.0, 0.0, 0.0]).abs() < 1e-6);
        assert!((e([1.0 / 3.0; 3]) - 1.0).abs() < 1e-5);
        let h = -(0.5f32 * 0.5f32.ln() * 2.0) / 3f32.ln();
        assert!((e([0.5, 0.5, 0.0]) - h).abs() < 1e-6);
        assert!((m([0.5, 0.3, 0.2]) - 0.5).abs() < 1e-6);
        assert!(m([0.0, 1.0, 0.0]).abs() < 1e-6);
        assert_eq!(
            UncertaintyMethod::NoiseVariance.of_probabilities([0.2; 3]),
            None
        );
        assert_eq!(
            UncertaintyMethod::default(),
            UncertaintyMethod::NoiseVariance
        );
        let parsed: UncertaintyMethod = serde_json::from_str("\"one_minus_max\"").unwrap();
        assert_eq!(parsed, UncertaintyMethod::OneMinusMax);
        // The full scale is each method's largest value: a uniform distribution, and the
        // variance of samples split between 0 and 1 in every channel.
        assert!((e([1.0 / 3.0; 3]) - UncertaintyMethod::Entropy.full_scale()).abs() < 1e-5);
        assert!((m([1.0 / 3.0; 3]) - UncertaintyMethod::OneMinusMax.full_scale()).abs() < 1e-6);
        let (var, _) = mean_and_variance(&[vec![0.0; 3], vec![1.0; 3]], 1);
        assert_eq!(var[0], UncertaintyMethod::NoiseVariance.full_scale());
    }

    #[test]
    fn uncertainty_limits_are_checked() {
        let p = |samples, sigma| UncertaintyParams {
            samples,
            sigma,
            seed: 0,
            ..Default::default()
        };
        assert!(p(2, 0.05).validate().is_ok());
        assert!(p(MAX_SAMPLES, MAX_SIGMA).validate().is_ok());
        assert!(p(1, 0.05).validate().is_err());
        assert!(p(MAX_SAMPLES + 1, 0.05).validate().is_err());
        assert!(p(8, 0.0).validate().is_err());
        assert!(p(8, f32::NAN).validate().is_err());
    }
}
