//! Calibrating a class model after training: a temperature and per-class logit offsets, chosen
//! on training-split predictions to minimise the hidden pixels' negative log-likelihood, then
//! folded into the decoder's output layer and the nearest-known prior.
//!
//! Why fold instead of storing them: the served file stays a plain Hugging Face checkpoint whose
//! softmax is already calibrated, so the server, the planners and `transformers` users need
//! nothing new. Why a fit at all: the class-weighted loss that keeps thin walls alive also
//! inflates their probability, and a weighted loss is not a proper scoring rule.

use std::collections::HashMap;

use candle_core::Tensor;
use mapmae::grid::ClassMap;
use mapmae::model::MaeConfig;

#[derive(Debug, thiserror::Error)]
pub enum CalibrationError {
    #[error("prediction, truth and hidden mask differ in size")]
    SizeMismatch,
    #[error("no hidden pixels to fit on")]
    NothingToFit,
    #[error("calibration applies to class-logit models only")]
    NotClassLogits,
    #[error("the checkpoint has no tensor {0}")]
    MissingTensor(String),
    #[error(transparent)]
    Candle(#[from] candle_core::Error),
}

/// `softmax(ln p / temperature + offsets)`, offsets in slot order (occupied, free, outside).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Calibration {
    pub temperature: f32,
    pub offsets: [f32; 3],
}

impl Calibration {
    pub const IDENTITY: Calibration = Calibration {
        temperature: 1.0,
        offsets: [0.0; 3],
    };

    /// The calibrated distribution of one pixel.
    pub fn apply(&self, p: [f32; 3]) -> [f32; 3] {
        let z = [0, 1, 2].map(|c| p[c].max(1e-12).ln() / self.temperature + self.offsets[c]);
        let m = z[0].max(z[1]).max(z[2]);
        let e = z.map(|v| (v - m).exp());
        let s = e[0] + e[1] + e[2];
        e.map(|v| v / s)
    }
}

/// Hidden pixels' predicted probabilities (slot order) and true slots, every `stride`-th one.
#[derive(Debug, Default)]
pub struct CalibrationSamples {
    probs: Vec<[f32; 3]>,
    truth: Vec<u8>,
}

impl CalibrationSamples {
    /// `pred` is a class model's (3, H, W) output, `hidden` the pixels it did not see.
    pub fn add(
        &mut self,
        pred: &[f32],
        truth: &ClassMap,
        hidden: &[bool],
        stride: usize,
    ) -> Result<(), CalibrationError> {
        let hw = truth.width * truth.height;
        if pred.len() != 3 * hw || hidden.len() != hw || truth.data.len() != hw {
            return Err(CalibrationError::SizeMismatch);
        }
        let mut k = 0usize;
        for i in (0..hw).filter(|&i| hidden[i]) {
            k += 1;
            if !k.is_multiple_of(stride.max(1)) {
                continue;
            }
            self.probs.push([pred[i], pred[hw + i], pred[2 * hw + i]]);
            self.truth.push(truth.data[i].slot() as u8);
        }
        Ok(())
    }

    pub fn len(&self) -> usize {
        self.truth.len()
    }

    pub fn is_empty(&self) -> bool {
        self.truth.is_empty()
    }

    /// Mean negative log-likelihood of the true slots under `cal`.
    pub fn nll(&self, cal: &Calibration) -> f64 {
        let sum: f64 = self
            .probs
            .iter()
            .zip(&self.truth)
            .map(|(p, &t)| -(cal.apply(*p)[t as usize].max(1e-12) as f64).ln())
            .sum();
        sum / self.len().max(1) as f64
    }

    /// Coordinate descent over the temperature (log-spaced 0.4..4) and the occupied and outside
    /// offsets (free is the reference, ±3), a grid per axis, three sweeps, then a finer pass.
    pub fn fit(&self) -> Result<(Calibration, f64), CalibrationError> {
        if self.is_empty() {
            return Err(CalibrationError::NothingToFit);
        }
        let mut best = Calibration::IDENTITY;
        let mut best_nll = self.nll(&best);
        for (t_span, o_span) in [(10f32, 3f32), (10.0, 3.0), (10.0, 3.0), (1.5, 0.5)] {
            let t0 = best.temperature;
            for k in 0..=16 {
                let t = t0 * t_span.powf(k as f32 / 16.0 * 2.0 - 1.0);
                let cand = Calibration {
                    temperature: t.clamp(0.4, 4.0),
                    ..best
                };
                let v = self.nll(&cand);
                if v < best_nll {
                    (best, best_nll) = (cand, v);
                }
            }
            for slot in [0usize, 2] {
                let o0 = best.offsets[slot];
                for k in 0..=16 {
                    let mut cand = best;
                    cand.offsets[slot] = (o0 + o_span * (k as f32 / 8.0 - 1.0)).clamp(-3.0, 3.0);
                    let v = self.nll(&cand);
                    if v < best_nll {
                        (best, best_nll) = (cand, v);
                    }
                }
            }
        }
        Ok((best, best_nll))
    }
}

/// Folds `cal` into a class model's tensors and config: the decoder's output rows of slot c
/// become W/T and b/T + o_c, and the nearest prior w/T, so the file's softmax is the
/// calibrated one (logits are `ln p` plus a per-pixel constant, which the softmax ignores).
pub fn fold(
    cfg: &mut MaeConfig,
    tensors: &mut HashMap<String, Tensor>,
    cal: &Calibration,
) -> Result<(), CalibrationError> {
    if !cfg.output.is_class_logits() {
        return Err(CalibrationError::NotClassLogits);
    }
    let (wn, bn) = ("decoder.decoder_pred.weight", "decoder.decoder_pred.bias");
    let get = |n: &str| {
        tensors
            .get(n)
            .cloned()
            .ok_or_else(|| CalibrationError::MissingTensor(n.into()))
    };
    let (w, b) = (get(wn)?, get(bn)?);
    let inv = 1.0 / cal.temperature as f64;
    let rows = b.dims1()?;
    let shift: Vec<f32> = (0..rows).map(|r| cal.offsets[r % 3]).collect();
    let shift = Tensor::from_vec(shift, rows, b.device())?;
    let b = ((b * inv)? + shift)?;
    tensors.insert(wn.into(), (w * inv)?);
    tensors.insert(bn.into(), b);
    cfg.nearest_prior = (cfg.nearest_prior as f64 * inv) as f32;
    for w in cfg.prior_weights.iter_mut() {
        *w = (*w as f64 * inv) as f32;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use mapmae::grid::Class;

    /// Over-confident predictions: the model says 0.95 for the class it picks, but is right
    /// only 70 % of the time.
    fn overconfident() -> CalibrationSamples {
        let mut s = CalibrationSamples::default();
        for i in 0..1000 {
            s.probs.push([0.025, 0.95, 0.025]);
            s.truth.push(if i % 10 < 7 { 1 } else { 0 });
        }
        s
    }

    #[test]
    fn the_fit_tempers_an_overconfident_model() {
        let s = overconfident();
        let (cal, nll) = s.fit().unwrap();
        assert!(nll < s.nll(&Calibration::IDENTITY) - 0.1, "{nll}");
        let p = cal.apply([0.025, 0.95, 0.025]);
        assert!((p[1] - 0.7).abs() < 0.03, "{p:?} ({cal:?})");
        assert!((p[0] - 0.3).abs() < 0.03, "{p:?}");
        assert!(CalibrationSamples::default().fit().is_err());
        assert_eq!(
            Calibration::IDENTITY
                .apply([0.2, 0.5, 0.3])
                .map(|v| (v * 1e4).round()),
            [2e3, 5e3, 3e3]
        );
    }

    #[test]
    fn samples_take_hidden_pixels_in_slot_order() {
        let mut truth = ClassMap::filled(2, 2, Class::Free);
        truth.set(1, 0, Class::Occupied);
        truth.set(0, 1, Class::Outside);
        let pred: Vec<f32> = (0..12).map(|i| i as f32).collect();
        let mut s = CalibrationSamples::default();
        s.add(&pred, &truth, &[false, true, true, true], 1).unwrap();
        assert_eq!(s.truth, vec![0, 2, 1]);
        assert_eq!(s.probs[0], [1.0, 5.0, 9.0]);
        let mut every_other = CalibrationSamples::default();
        every_other.add(&pred, &truth, &[true; 4], 2).unwrap();
        assert_eq!(every_other.len(), 2);
        assert!(s.add(&pred[..11], &truth, &[true; 4], 1).is_err());
    }

    #[test]
    fn folding_gives_the_calibrated_softmax() {
        use candle_core::Device;
        use mapmae::model::{config::OutputKind, weights};
        let mut cfg = MaeConfig::tiny_test();
        cfg.output = OutputKind::ClassLogits;
        cfg.nearest_prior = 2.0;
        let tensors = weights::random_tensors(&cfg, 1).unwrap();
        let cal = Calibration {
            temperature: 1.7,
            offsets: [0.4, 0.0, -0.6],
        };
        let (mut cfg2, mut t2) = (cfg.clone(), tensors.clone());
        fold(&mut cfg2, &mut t2, &cal).unwrap();
        assert!((cfg2.nearest_prior - 2.0 / 1.7).abs() < 1e-6);
        // One decoder feature vector through the output layer, before and after.
        let h = Tensor::randn(0f32, 1f32, (1, cfg.decoder_hidden_size), &Device::Cpu).unwrap();
        let logits = |t: &HashMap<String, Tensor>| -> Vec<f32> {
            let w = &t["decoder.decoder_pred.weight"];
            let b = &t["decoder.decoder_pred.bias"];
            h.matmul(&w.t().unwrap())
                .unwrap()
                .broadcast_add(b)
                .unwrap()
                .flatten_all()
                .unwrap()
                .to_vec1()
                .unwrap()
        };
        let (before, after) = (logits(&tensors), logits(&t2));
        let softmax = |z: &[f32]| {
            let m = z.iter().cloned().fold(f32::MIN, f32::max);
            let e: Vec<f32> = z.iter().map(|v| (v - m).exp()).collect();
            let s: f32 = e.iter().sum();
            [e[0] / s, e[1] / s, e[2] / s]
        };
        for px in 0..before.len() / 3 {
            // The prior on slot 1 for this pixel, before and after.
            let mut zb = before[3 * px..3 * px + 3].to_vec();
            let mut za = after[3 * px..3 * px + 3].to_vec();
            zb[1] += cfg.nearest_prior;
            za[1] += cfg2.nearest_prior;
            let want = cal.apply(softmax(&zb));
            let got = softmax(&za);
            for c in 0..3 {
                assert!(
                    (want[c] - got[c]).abs() < 1e-4,
                    "pixel {px}: {want:?} vs {got:?}"
                );
            }
        }
        let mut rgb = MaeConfig::tiny_test();
        assert!(fold(&mut rgb, &mut tensors.clone(), &cal).is_err());
    }
}
