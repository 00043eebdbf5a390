//! One interface for everything that fills in a map: the MAE and the baselines (`nearest`,
//! `unknown-as-free`), so the engine, the evaluator and the experiments compare like for like.
//!
//! Inputs and outputs are unit-range (C, H, W) f32 pixels rather than RGB8, so the uncertainty
//! estimate can perturb inputs by less than one grey level and average predictions without
//! quantisation.

use crate::grid::Class;
use crate::labels::LabelRule;
use crate::model::config::OutputKind;
use crate::model::{imaging, Mae, ModelError};
use candle_core::Tensor;

/// One map to complete.
#[derive(Debug, Clone)]
pub struct PredictInput {
    /// Unit-range pixels, (3, size, size) row-major, channel-major.
    pub pixels: Vec<f32>,
    /// Patches the predictor may look at (sorted, distinct).
    pub visible: Vec<usize>,
    /// Per-pixel: observed by the robot. Pixels outside `known` carry no information.
    pub known: Vec<bool>,
}

impl PredictInput {
    /// A copy with Gaussian noise on the observed pixels only, clamped to the unit range: the
    /// sample the noise-variance uncertainty draws, so the server and the evaluator perturb
    /// maps the same way. Unobserved pixels carry no information and stay as they are.
    pub fn with_noise(
        &self,
        normal: &rand_distr::Normal<f32>,
        rng: &mut impl rand::Rng,
    ) -> PredictInput {
        use rand_distr::Distribution;
        let mut s = self.clone();
        let hw = s.known.len();
        for c in 0..3 {
            for i in 0..hw {
                if s.known[i] {
                    let v = s.pixels[c * hw + i] + normal.sample(rng);
                    s.pixels[c * hw + i] = v.clamp(0.0, 1.0);
                }
            }
        }
        s
    }
}

#[derive(Debug, thiserror::Error)]
pub enum PredictError {
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error("input {index}: {message}")]
    Input { index: usize, message: String },
}

impl From<candle_core::Error> for PredictError {
    fn from(e: candle_core::Error) -> Self {
        PredictError::Model(ModelError::Candle(e))
    }
}

/// Something that predicts every pixel of a map from its visible patches.
pub trait MapPredictor: Send + Sync {
    /// Stable identifier reported by `/info` and in results.
    fn id(&self) -> &str;
    /// Side of the square maps it takes.
    fn image_size(&self) -> usize;
    fn patch_size(&self) -> usize;
    /// Whether this is a learned model (false for the baselines).
    fn is_learned(&self) -> bool;
    /// How this predictor's painted colours are read as classes. The baselines paint exact
    /// class colours, so nearest-colour labelling is theirs.
    fn labels(&self) -> LabelRule {
        LabelRule::NEAREST
    }
    /// What [`MapPredictor::predict`]'s three channels hold: painted RGB, or (class-logit
    /// models) the probabilities of occupied, free and outside, in the channels of their colours.
    fn output_kind(&self) -> OutputKind {
        OutputKind::RgbRegression
    }
    /// Unit-range (3, size, size) predictions for every pixel of each input, in input order:
    /// colours, or class probabilities (see [`MapPredictor::output_kind`]).
    fn predict(&self, batch: &[PredictInput]) -> Result<Vec<Vec<f32>>, PredictError>;
}

fn check(batch: &[PredictInput], size: usize) -> Result<(), PredictError> {
    for (index, item) in batch.iter().enumerate() {
        if item.pixels.len() != 3 * size * size || item.known.len() != size * size {
            return Err(PredictError::Input {
                index,
                message: format!("expected a {size}x{size} RGB map with a per-pixel known mask"),
            });
        }
    }
    Ok(())
}

/// The masked autoencoder behind the common interface.
pub struct MaePredictor {
    model: Mae,
    id: String,
    labels: LabelRule,
}

impl MaePredictor {
    pub fn new(model: Mae, id: impl Into<String>) -> Self {
        MaePredictor {
            model,
            id: id.into(),
            labels: LabelRule::NEAREST,
        }
    }

    /// Reads this model's colours with `labels` (usually the model directory's `labels.json`).
    pub fn with_labels(mut self, labels: LabelRule) -> Self {
        self.labels = labels;
        self
    }

    pub fn model(&self) -> &Mae {
        &self.model
    }
}

impl MapPredictor for MaePredictor {
    fn id(&self) -> &str {
        &self.id
    }
    fn image_size(&self) -> usize {
        self.model.config().image_size
    }
    fn patch_size(&self) -> usize {
        self.model.config().patch_size
    }
    fn is_learned(&self) -> bool {
        true
    }
    fn labels(&self) -> LabelRule {
        // Both outputs go through the fitted rule. On probabilities read as colours (each class
        // in its colour's channel) nearest-colour labelling is the argmax, and a bias b_c is
        // the decision rule argmax(2 p_c + b_c): the calibrated probabilities stay as they are,
        // and only where thin walls win a pixel is tuned for the masked mIoU.
        self.labels
    }
    fn output_kind(&self) -> OutputKind {
        self.model.config().output
    }

    fn predict(&self, batch: &[PredictInput]) -> Result<Vec<Vec<f32>>, PredictError> {
        let size = self.image_size();
        check(batch, size)?;
        if batch.is_empty() {
            return Ok(Vec::new());
        }
        let hw = size * size;
        let mut data = Vec::with_capacity(batch.len() * 3 * hw);
        for item in batch {
            for c in 0..3 {
                let (m, s) = (imaging::IMAGENET_MEAN[c], imaging::IMAGENET_STD[c]);
                for i in 0..hw {
                    let v = if item.known[i] {
                        item.pixels[c * hw + i]
                    } else {
                        imaging::UNKNOWN_FILL[c]
                    };
                    data.push((v - m) / s);
                }
            }
        }
        let dev = self.model.device();
        let x = Tensor::from_vec(data, (batch.len(), 3, size, size), dev)?;
        let sets: Vec<Vec<usize>> = batch.iter().map(|b| b.visible.clone()).collect();
        let logits = self.model.forward(&x, &sets)?;
        let cfg = self.model.config();
        let img = imaging::unpatchify(&logits, cfg.patch_size, cfg.grid(), 3)?;
        let img = match cfg.output {
            OutputKind::ClassLogits => candle_nn::ops::softmax(&img, 1)?,
            OutputKind::RgbRegression => imaging::denormalise_unit(&img)?,
        };
        let flat = img.flatten_all()?.to_vec1::<f32>()?;
        Ok(flat.chunks(3 * hw).map(|c| c.to_vec()).collect())
    }
}

/// Which rule a [`Baseline`] applies to unknown pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BaselineKind {
    /// Each unknown pixel takes the label of the nearest known pixel (Euclidean distance).
    Nearest,
    /// Each unknown pixel is free: the optimistic assumption of most planners.
    UnknownAsFree,
}

/// The non-learned comparison points. They output exact class colours; known pixels keep
/// their input value.
pub struct Baseline {
    kind: BaselineKind,
    size: usize,
    patch: usize,
}

impl Baseline {
    pub fn new(kind: BaselineKind, size: usize, patch: usize) -> Self {
        Baseline { kind, size, patch }
    }
}

impl MapPredictor for Baseline {
    fn id(&self) -> &str {
        match self.kind {
            BaselineKind::Nearest => "nearest",
            BaselineKind::UnknownAsFree => "unknown-as-free",
        }
    }
    fn image_size(&self) -> usize {
        self.size
    }
    fn patch_size(&self) -> usize {
        self.patch
    }
    fn is_learned(&self) -> bool {
        false
    }

    fn predict(&self, batch: &[PredictInput]) -> Result<Vec<Vec<f32>>, PredictError> {
        check(batch, self.size)?;
        Ok(batch
            .iter()
            .map(|item| match self.kind {
                BaselineKind::UnknownAsFree => fill_with(item, self.size, |_| Class::Free),
                BaselineKind::Nearest => {
                    let nearest = nearest_known(&item.known, self.size);
                    fill_with(item, self.size, |i| match nearest[i] {
                        Some(j) => label_at(item, self.size, j),
                        None => Class::Free,
                    })
                }
            })
            .collect())
    }
}

fn label_at(item: &PredictInput, size: usize, i: usize) -> Class {
    let hw = size * size;
    let rgb = [0, 1, 2].map(|c| (item.pixels[c * hw + i] * 255.0).round().clamp(0.0, 255.0) as u8);
    Class::nearest(rgb)
}

fn fill_with(item: &PredictInput, size: usize, class_of: impl Fn(usize) -> Class) -> Vec<f32> {
    let hw = size * size;
    let mut out = item.pixels.clone();
    for i in 0..hw {
        if !item.known[i] {
            let rgb = class_of(i).rgb();
            for c in 0..3 {
                out[c * hw + i] = rgb[c] as f32 / 255.0;
            }
        }
    }
    out
}

/// For each pixel, the index of the nearest known pixel (exact Euclidean distance transform,
/// Felzenszwalb-Huttenlocher, two 1-D passes), or None when nothing is known.
fn nearest_known(known: &[bool], size: usize) -> Vec<Option<usize>> {
    const INF: i64 = i64::MAX / 4;
    // Pass 1: per column, nearest known row.
    let mut col_near = vec![INF; size * size]; // row index of nearest known in the column
    for x in 0..size {
        let mut last = INF;
        for y in 0..size {
            if known[y * size + x] {
                last = y as i64;
            }
            col_near[y * size + x] = last;
        }
        let mut next = INF;
        for y in (0..size).rev() {
            if known[y * size + x] {
                next = y as i64;
            }
            let yy = y as i64;
            let cur = col_near[y * size + x];
            let pick = if cur == INF || (next != INF && (next - yy).abs() < (yy - cur).abs()) {
                next
            } else {
                cur
            };
            col_near[y * size + x] = pick;
        }
    }
    // Pass 2: per row, lower envelope of parabolas f(x') + (x - x')^2.
    let mut out = vec![None; size * size];
    let mut v = vec![0usize; size];
    let mut z = vec![0f64; size + 1];
    for y in 0..size {
        let f = |x: usize| -> i64 {
            let r = col_near[y * size + x];
            if r == INF {
                INF
            } else {
                let d = r - y as i64;
                d * d
            }
        };
        let sites: Vec<usize> = (0..size).filter(|&x| f(x) < INF).collect();
        if sites.is_empty() {
            continue;
        }
        let mut k = 0usize;
        v[0] = sites[0];
        z[0] = f64::NEG_INFINITY;
        z[1] = f64::INFINITY;
        for &q in &sites[1..] {
            loop {
                let p = v[k];
                let s = ((f(q) + (q * q) as i64) - (f(p) + (p * p) as i64)) as f64
                    / (2.0 * (q as f64 - p as f64));
                if s <= z[k] && k > 0 {
                    k -= 1;
                    continue;
                }
                if s <= z[k] {
                    // k == 0 and the new parabola dominates from the left edge.
                    v[0] = q;
                    z[1] = f64::INFINITY;
                    break;
                }
                k += 1;
                v[k] = q;
                z[k] = s;
                z[k + 1] = f64::INFINITY;
                break;
            }
        }
        let mut k = 0usize;
        for x in 0..size {
            while z[k + 1] < x as f64 {
                k += 1;
            }
            let sx = v[k];
            let sy = col_near[y * size + sx] as usize;
            out[y * size + x] = Some(sy * size + sx);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brute(known: &[bool], size: usize, i: usize) -> i64 {
        let (x, y) = ((i % size) as i64, (i / size) as i64);
        (0..size * size)
            .filter(|&j| known[j])
            .map(|j| {
                let (a, b) = ((j % size) as i64, (j / size) as i64);
                (a - x) * (a - x) + (b - y) * (b - y)
            })
            .min()
            .unwrap()
    }

    #[test]
    fn class_logit_models_answer_probabilities_and_keep_their_fitted_rule() {
        use crate::model::{weights, MaeConfig};
        let mut cfg = MaeConfig::tiny_test();
        cfg.output = OutputKind::ClassLogits;
        let dir = tempfile::tempdir().unwrap();
        weights::write_random_checkpoint(dir.path(), &cfg, 3).unwrap();
        let mae = Mae::load_dir(dir.path(), &candle_core::Device::Cpu).unwrap();
        let fitted = LabelRule {
            bias: [0.0, -0.3, 0.1],
        };
        let p = MaePredictor::new(mae, "t").with_labels(fitted);
        assert_eq!(
            (p.output_kind(), p.labels()),
            (OutputKind::ClassLogits, fitted)
        );
        let size = cfg.image_size;
        let hw = size * size;
        let input = PredictInput {
            pixels: (0..3 * hw).map(|i| (i % 7) as f32 / 7.0).collect(),
            visible: vec![0, 5, 9],
            known: (0..hw).map(|i| i % 3 == 0).collect(),
        };
        let out = p.predict(&[input]).unwrap().remove(0);
        let mut spread = 0f32;
        for i in 0..hw {
            let ps = [out[i], out[hw + i], out[2 * hw + i]];
            assert!(ps.iter().all(|v| (0.0..=1.0).contains(v)), "{ps:?}");
            assert!((ps.iter().sum::<f32>() - 1.0).abs() < 1e-5, "{ps:?}");
            spread = spread.max(ps[0] - ps[1]);
        }
        assert!(
            spread > 1e-4,
            "random logits should not give a uniform answer"
        );
        let rgb = MaeConfig::tiny_test();
        let dir = tempfile::tempdir().unwrap();
        weights::write_random_checkpoint(dir.path(), &rgb, 3).unwrap();
        let mae = Mae::load_dir(dir.path(), &candle_core::Device::Cpu).unwrap();
        let p = MaePredictor::new(mae, "t").with_labels(fitted);
        assert_eq!(
            (p.output_kind(), p.labels()),
            (OutputKind::RgbRegression, fitted)
        );
    }

    #[test]
    fn nearest_known_is_an_exact_distance_transform() {
        use rand::{Rng, SeedableRng};
        let size = 23;
        for seed in 0..20 {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let p = 0.02 + 0.1 * (seed as f64 / 20.0);
            let known: Vec<bool> = (0..size * size).map(|_| rng.random_bool(p)).collect();
            if !known.iter().any(|&k| k) {
                continue;
            }
            let near = nearest_known(&known, size);
            for (i, n) in near.iter().enumerate() {
                let j = n.expect("some pixel is known");
                assert!(known[j]);
                let (x, y) = ((i % size) as i64, (i / size) as i64);
                let (a, b) = ((j % size) as i64, (j / size) as i64);
                let d = (a - x) * (a - x) + (b - y) * (b - y);
                assert_eq!(d, brute(&known, size, i), "seed {seed} pixel {i}");
            }
        }
    }

    #[test]
    fn baselines_fill_only_unknown_pixels() {
        let size = 4;
        let hw = size * size;
        // Left half occupied (red), known; right half unknown.
        let mut pixels = vec![0f32; 3 * hw];
        let mut known = vec![false; hw];
        for y in 0..size {
            for x in 0..2 {
                pixels[y * size + x] = 1.0;
                known[y * size + x] = true;
            }
        }
        let input = PredictInput {
            pixels: pixels.clone(),
            visible: vec![],
            known,
        };
        let n = Baseline::new(BaselineKind::Nearest, size, 2)
            .predict(std::slice::from_ref(&input))
            .unwrap();
        let f = Baseline::new(BaselineKind::UnknownAsFree, size, 2)
            .predict(&[input])
            .unwrap();
        for y in 0..size {
            for x in 0..size {
                let i = y * size + x;
                // nearest: everything red; unknown-as-free: right half green.
                assert_eq!([n[0][i], n[0][hw + i], n[0][2 * hw + i]], [1.0, 0.0, 0.0]);
                let want = if x < 2 {
                    [1.0, 0.0, 0.0]
                } else {
                    [0.0, 1.0, 0.0]
                };
                assert_eq!([f[0][i], f[0][hw + i], f[0][2 * hw + i]], want);
            }
        }
    }
}
