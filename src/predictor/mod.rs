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
use crate::nearest::nearest_known;
use candle_core::Tensor;

mod output;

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
        let logits = logits.flatten_all()?.to_vec1::<f32>()?;
        let cfg = self.model.config();
        let per = cfg.num_patches() * cfg.patch_dim();
        let mut out = Vec::with_capacity(batch.len());
        // The noise uncertainty's samples of one map share its known mask and sit side by
        // side in a batch: their distance transform is made once. Each sample's own (noisy)
        // colours still decide the class it spreads.
        let (mut table, mut weights) = (Vec::new(), Vec::new());
        for (k, (item, z)) in batch.iter().zip(logits.chunks(per)).enumerate() {
            let mut img = vec![0f32; 3 * hw];
            match cfg.output {
                OutputKind::RgbRegression => output::colours(cfg, z, &mut img),
                OutputKind::ClassLogits => {
                    let prior = cfg.has_prior().then(|| {
                        if k == 0 || batch[k - 1].known != item.known {
                            table = nearest_known(&item.known, size);
                            weights = output::weights(cfg, &table);
                        }
                        output::Prior {
                            table: &table[..],
                            weights: &weights[..],
                            slots: output::slots(item, &table, size),
                        }
                    });
                    output::probabilities(cfg, z, prior, &mut img)
                }
            }
            out.push(img);
        }
        Ok(out)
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The one-pass output against candle's ops on the same logits (unpatchify, the prior's
    /// add, a softmax over the channels; denormalising for RGB), for a batch of noisy copies
    /// sharing a mask and a map of its own, with and without a prior.
    #[test]
    fn the_one_pass_output_matches_candle_ops() {
        use crate::model::{weights, MaeConfig};
        use rand::SeedableRng;
        for (output, prior, bands) in [
            (OutputKind::ClassLogits, 2.0, false),
            (OutputKind::ClassLogits, 2.0, true),
            (OutputKind::ClassLogits, 0.0, false),
            (OutputKind::RgbRegression, 0.0, false),
        ] {
            let mut cfg = MaeConfig::tiny_test();
            cfg.output = output;
            cfg.nearest_prior = prior;
            if bands {
                cfg.prior_edges = vec![2.0, 5.0];
                cfg.prior_weights = vec![3.0, 1.0, 0.2];
            }
            let dir = tempfile::tempdir().unwrap();
            weights::write_random_checkpoint(dir.path(), &cfg, 5).unwrap();
            let mae = Mae::load_dir(dir.path(), &candle_core::Device::Cpu).unwrap();
            let p = MaePredictor::new(mae.clone(), "t");
            let (s, hw) = (cfg.image_size, cfg.image_size * cfg.image_size);
            let base = PredictInput {
                pixels: (0..3 * hw)
                    .map(|i| ((i * 7919) % 3 == 0) as u8 as f32)
                    .collect(),
                visible: vec![0, 5, 10, 15],
                known: (0..hw)
                    .map(|i| (i % s) < s / 2 && (i / s) < s / 2)
                    .collect(),
            };
            let normal = rand_distr::Normal::new(0.0, 0.05).unwrap();
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
            let other = PredictInput {
                visible: vec![3, 12],
                known: (0..hw).map(|i| i % s >= s - 8).collect(),
                ..base.clone()
            };
            let batch = vec![
                base.with_noise(&normal, &mut rng),
                base.with_noise(&normal, &mut rng),
                other,
            ];
            let got = p.predict(&batch).unwrap();
            // The reference: the same forward, then candle's ops as the predictor used to.
            let data: Vec<f32> = batch
                .iter()
                .flat_map(|item| {
                    (0..3 * hw).map(move |k| {
                        let c = k / hw;
                        let v = if item.known[k % hw] {
                            item.pixels[k]
                        } else {
                            imaging::UNKNOWN_FILL[c]
                        };
                        (v - imaging::IMAGENET_MEAN[c]) / imaging::IMAGENET_STD[c]
                    })
                })
                .collect();
            let x = Tensor::from_vec(data, (3, 3, s, s), mae.device()).unwrap();
            let sets: Vec<Vec<usize>> = batch.iter().map(|b| b.visible.clone()).collect();
            let img = imaging::unpatchify(
                &mae.forward(&x, &sets).unwrap(),
                cfg.patch_size,
                cfg.grid(),
                3,
            )
            .unwrap();
            let want = match output {
                OutputKind::ClassLogits => {
                    let mut pr = vec![0f32; 3 * 3 * hw];
                    if prior != 0.0 {
                        for (item, out) in batch.iter().zip(pr.chunks_mut(3 * hw)) {
                            let table = nearest_known(&item.known, s);
                            let w = |d| cfg.prior_weight(d);
                            crate::nearest::write_prior(out, &table, s, w, |j| {
                                label_at(item, s, j).slot()
                            });
                        }
                    }
                    let pr = Tensor::from_vec(pr, img.dims(), mae.device()).unwrap();
                    candle_nn::ops::softmax(&(img + pr).unwrap(), 1).unwrap()
                }
                OutputKind::RgbRegression => imaging::denormalise_unit(&img).unwrap(),
            };
            let want = want.flatten_all().unwrap().to_vec1::<f32>().unwrap();
            let got: Vec<f32> = got.concat();
            let worst = got
                .iter()
                .zip(&want)
                .map(|(a, b)| (a - b).abs())
                .fold(0f32, f32::max);
            assert!(
                worst < 1e-6,
                "{output:?} prior {prior} bands {bands}: off by {worst}"
            );
        }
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
        // With a strong nearest-known prior the answer is the nearest fill wherever the
        // random logits are small against it.
        let mut strong = cfg.clone();
        strong.nearest_prior = 50.0;
        let dir = tempfile::tempdir().unwrap();
        weights::write_random_checkpoint(dir.path(), &strong, 3).unwrap();
        let mae = Mae::load_dir(dir.path(), &candle_core::Device::Cpu).unwrap();
        // Column 0 observed occupied (red), the last column observed outside (blue).
        let mut pixels = vec![0f32; 3 * hw];
        for y in 0..size {
            pixels[y * size] = 1.0;
            pixels[2 * hw + y * size + size - 1] = 1.0;
        }
        let input = PredictInput {
            pixels,
            visible: vec![0],
            known: (0..hw)
                .map(|i| i % size == 0 || i % size == size - 1)
                .collect(),
        };
        let p = MaePredictor::new(mae, "t");
        let out = p.predict(std::slice::from_ref(&input)).unwrap().remove(0);
        for i in 0..hw {
            let x = i % size;
            let want = if x < size / 2 { 0 } else { 2 };
            assert!(
                out[want * hw + i] > 0.99,
                "pixel {i}: {}",
                out[want * hw + i]
            );
        }
        // A batch answers each map as it would alone, whether its neighbours share its known
        // mask (noisy copies, whose transform is shared) or not.
        let mut noisy = input.clone();
        for v in noisy.pixels.iter_mut().step_by(5) {
            *v = 1.0 - *v;
        }
        let mut other = input.clone();
        other.known = (0..hw).map(|i| i % size == size - 1).collect();
        let batch = [input.clone(), noisy, other, input];
        let together = p.predict(&batch).unwrap();
        for (k, item) in batch.iter().enumerate() {
            let alone = p.predict(std::slice::from_ref(item)).unwrap().remove(0);
            let worst = alone
                .iter()
                .zip(&together[k])
                .map(|(a, b)| (a - b).abs())
                .fold(0f32, f32::max);
            assert!(worst < 1e-4, "item {k} differs by {worst} in a batch");
        }
        assert!(
            together[0] != together[1] && together[0] != together[2],
            "the noisy copy and the other mask must not reuse item 0's answer"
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
