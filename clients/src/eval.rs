//! Scores any [`MapPredictor`] on held-out maps, per masking scheme, with the metrics of
//! [`crate::scoring`]: the offline twin of what the experiment clients later do over HTTP, so
//! the model and the baselines are graded on the very same masks.
//!
//! Per map and scheme: the visible patches are drawn (fixed seed, stream = map index, so every
//! predictor sees identical masks), the pixels of hidden patches are withheld (set to the
//! unknown-pixel fill, never shown), the predictor fills the map, its output is labelled by the
//! predictor's [`LabelRule`] (nearest class colour unless the model ships a fitted
//! `labels.json`) and the known pixels are pasted back. Then
//! - mIoU and pixel accuracy over the hidden pixels ("masked") and over the whole map ("full"),
//!   per map and averaged over maps (see [`LabelScores`] for the absent-class rule), plus the
//!   masked mIoU of the confusion matrix summed over all maps ("pooled");
//! - MSE, PSNR and SSIM of the composite RGB image (known pixels pasted into the predictor's
//!   raw output) against the true map over the whole image, on the 0..255 scale (formulas in
//!   [`crate::scoring`]), averaged over maps;
//! - for models that output class probabilities, over the hidden pixels: the expected
//!   calibration error and reliability counts of the top class, and the AUROC against pixel
//!   error of the entropy and of one minus the top probability
//!   ([`crate::scoring::calibration`]);
//! - for any model, with [`EvalOptions::noise_maps`], the AUROC of the paper's noise variance
//!   on the first maps (it takes `samples` extra forwards per map).

use image::RgbImage;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::Normal;
use serde::Serialize;

use crate::scoring::calibration::{auroc, Reliability};
use mapmae::grid::Class;
use mapmae::inference::UncertaintyMethod;
use mapmae::model::config::OutputKind;

use crate::calibration::{CalibrationError, CalibrationSamples};
use crate::labels_fit::{FitError, FitSample};
use crate::scoring::{self, LabelScores, ScoringError};
use crate::train::{FootprintWalk, MaskScheme, TrainError};
use mapmae::grid::{ClassMap, PatchGrid};
use mapmae::labels::LabelRule;
use mapmae::model::imaging::UNKNOWN_FILL;
use mapmae::predictor::{MapPredictor, PredictError, PredictInput};

#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error(transparent)]
    Predict(#[from] PredictError),
    #[error(transparent)]
    Scoring(#[from] ScoringError),
    #[error(transparent)]
    Mask(#[from] TrainError),
    #[error(transparent)]
    Fit(#[from] FitError),
    #[error(transparent)]
    Calibration(#[from] CalibrationError),
    #[error("invalid evaluation input: {0}")]
    Invalid(String),
}

/// The evaluation's schemes: FoV rings 1, 2, 3 (a robot's growing field of view), random 75 %
/// (MAE's pre-training masking), and footprint unions (what an exploring robot has seen).
pub fn default_schemes() -> Vec<MaskScheme> {
    vec![
        MaskScheme::FovRings { rings: 1 },
        MaskScheme::FovRings { rings: 2 },
        MaskScheme::FovRings { rings: 3 },
        MaskScheme::Random { ratio: 0.75 },
        MaskScheme::Footprints(FootprintWalk::default()),
    ]
}

/// One map's scores under one mask.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MapScores {
    /// Over the hidden pixels; `None` when the mask hides nothing.
    pub masked: Option<LabelScores>,
    pub full: LabelScores,
    pub mse: f64,
    pub psnr: f64,
    pub ssim: f64,
}

/// Unit-range (3, H, W) pixels to RGB8, rounding to nearest.
pub fn unit_to_rgb(pixels: &[f32], width: usize, height: usize) -> Result<RgbImage, EvalError> {
    let hw = width * height;
    if pixels.len() != 3 * hw {
        return Err(EvalError::Invalid(format!(
            "prediction has {} values, a {width}x{height} RGB map needs {}",
            pixels.len(),
            3 * hw
        )));
    }
    let mut img = RgbImage::new(width as u32, height as u32);
    for (i, p) in img.pixels_mut().enumerate() {
        for c in 0..3 {
            let v = pixels[c * hw + i];
            p.0[c] = if v.is_finite() {
                (v * 255.0).round().clamp(0.0, 255.0) as u8
            } else {
                0
            };
        }
    }
    Ok(img)
}

/// Scores one prediction (unit-range (3, H, W)) of `truth` where `known` pixels were shown,
/// reading the painted colours with `rule`.
pub fn score_prediction(
    truth: &ClassMap,
    prediction: &[f32],
    known: &[bool],
    rule: &LabelRule,
) -> Result<MapScores, EvalError> {
    let (w, h) = (truth.width, truth.height);
    if known.len() != w * h || truth.data.len() != w * h {
        return Err(EvalError::Invalid(format!(
            "known mask has {} entries, truth {} labels, for a {w}x{h} map",
            known.len(),
            truth.data.len()
        )));
    }
    let raw = unit_to_rgb(prediction, w, h)?;
    let truth_rgb = truth.to_rgb();
    let mut composite = raw.clone();
    let mut labels = Vec::with_capacity(w * h);
    for (i, p) in composite.pixels_mut().enumerate() {
        if known[i] {
            p.0 = truth_rgb.as_raw()[3 * i..3 * i + 3]
                .try_into()
                .expect("3 channels");
            labels.push(truth.data[i]);
        } else {
            labels.push(rule.classify_rgb(p.0));
        }
    }
    let hidden: Vec<bool> = known.iter().map(|&k| !k).collect();
    let masked = if hidden.iter().any(|&x| x) {
        Some(scoring::label_scores_slices(
            &labels,
            &truth.data,
            Some(&hidden),
        )?)
    } else {
        None
    };
    let full = scoring::label_scores_slices(&labels, &truth.data, None)?;
    let img = scoring::image_scores(&composite, &truth_rgb, None)?;
    Ok(MapScores {
        masked,
        full,
        mse: img.mse,
        psnr: img.psnr,
        ssim: img.ssim,
    })
}

/// One table row: a predictor under one scheme, averaged over the maps.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SchemeRow {
    /// The kind of map scored (set by the caller; empty for one pool).
    pub source: String,
    pub predictor: String,
    pub scheme: String,
    pub maps: usize,
    /// Mean share of patches hidden.
    pub hidden_share: f64,
    pub miou_masked: f64,
    pub miou_masked_pooled: f64,
    /// Per-class IoU of the pooled masked confusion (free, occupied, outside); NaN when a
    /// class is in neither truth nor prediction. Thin walls make `occupied` the hard one.
    pub iou_masked_pooled: [f64; 3],
    pub miou_full: f64,
    pub acc_masked: f64,
    pub acc_full: f64,
    pub mse: f64,
    pub psnr: f64,
    pub ssim: f64,
    /// Class-probability models: expected calibration error of the hidden pixels' top class.
    pub ece: Option<f64>,
    /// AUROC against hidden-pixel error of the entropy, 1 - max probability, and (on the first
    /// [`EvalOptions::noise_maps`] maps) the noise variance; `None` where not computed.
    pub auroc_entropy: Option<f64>,
    pub auroc_one_minus_max: Option<f64>,
    pub auroc_noise_variance: Option<f64>,
    /// The counts behind `ece`, for the reliability diagram.
    #[serde(skip)]
    pub reliability: Option<Reliability>,
}

/// What the evaluation computes besides the label and image scores.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EvalOptions {
    /// Maps (the first of each scheme) that also get the noise-variance uncertainty; 0: none.
    pub noise_maps: usize,
    /// Forwards and noise of the noise variance (the server's defaults).
    pub noise_samples: usize,
    pub noise_sigma: f32,
}

impl Default for EvalOptions {
    fn default() -> Self {
        EvalOptions {
            noise_maps: 0,
            noise_samples: mapmae::inference::DEFAULT_SAMPLES,
            noise_sigma: mapmae::inference::DEFAULT_SIGMA,
        }
    }
}

/// Hidden-pixel uncertainty scores and errors of one scheme.
#[derive(Debug, Default)]
struct Uncertainties {
    reliability: Reliability,
    entropy: Vec<f32>,
    one_minus_max: Vec<f32>,
    wrong: Vec<bool>,
    noise: Vec<f32>,
    noise_wrong: Vec<bool>,
    maps_with_noise: usize,
}

impl Uncertainties {
    /// Adds the hidden pixels of one probability prediction.
    fn add_probabilities(&mut self, truth: &ClassMap, pred: &[f32], known: &[bool]) {
        let hw = truth.data.len();
        for i in (0..hw).filter(|&i| !known[i]) {
            let p = [pred[i], pred[hw + i], pred[2 * hw + i]];
            let top = (0..3).fold(0, |b, k| if p[k] > p[b] { k } else { b });
            let wrong = Class::from_slot(top) != Some(truth.data[i]);
            self.reliability.add(p[top], !wrong);
            self.entropy.push(
                UncertaintyMethod::Entropy
                    .of_probabilities(p)
                    .unwrap_or(0.0),
            );
            self.one_minus_max.push(
                UncertaintyMethod::OneMinusMax
                    .of_probabilities(p)
                    .unwrap_or(0.0),
            );
            self.wrong.push(wrong);
        }
    }

    /// AUROC, or `None` when a group is empty (a map with no errors, say).
    fn auroc(scores: &[f32], wrong: &[bool]) -> Option<f64> {
        auroc(scores, wrong).ok()
    }
}

/// The noise-variance uncertainty of one masked input (the server's method: Gaussian noise on
/// the known pixels, variance of the outputs summed over channels) at its hidden pixels.
fn noise_variance(
    predictor: &dyn MapPredictor,
    input: &PredictInput,
    opts: &EvalOptions,
    seed: u64,
) -> Result<Vec<f32>, EvalError> {
    let hw = input.known.len();
    let normal = Normal::new(0.0f32, opts.noise_sigma)
        .map_err(|e| EvalError::Invalid(format!("noise sigma: {e}")))?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let samples: Vec<PredictInput> = (0..opts.noise_samples.max(2))
        .map(|_| input.with_noise(&normal, &mut rng))
        .collect();
    let outs = predictor.predict(&samples)?;
    let n = outs.len() as f32;
    let mut var = vec![0f32; hw];
    for c in 0..3 {
        for i in 0..hw {
            let mean = outs.iter().map(|o| o[c * hw + i]).sum::<f32>() / n;
            var[i] += outs
                .iter()
                .map(|o| (o[c * hw + i] - mean).powi(2))
                .sum::<f32>()
                / n;
        }
    }
    Ok((0..hw)
        .filter(|&i| !input.known[i])
        .map(|i| var[i])
        .collect())
}

/// The known pixels and visible patches of map `index` under `scheme`.
pub fn eval_mask(
    scheme: &MaskScheme,
    grid: &PatchGrid,
    seed: u64,
    index: usize,
) -> Result<(Vec<usize>, Vec<bool>), EvalError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(index as u64);
    let visible = scheme.visible(grid, &mut rng)?;
    let known = scoring::patch_region(grid, visible.iter().copied())?;
    Ok((visible, known))
}

/// Model input for `map` with only `known` pixels shown.
pub fn masked_input(map: &ClassMap, visible: Vec<usize>, known: Vec<bool>) -> PredictInput {
    let hw = map.width * map.height;
    let mut pixels = vec![0f32; 3 * hw];
    for (i, &c) in map.data.iter().enumerate() {
        let rgb = c.rgb();
        for ch in 0..3 {
            pixels[ch * hw + i] = if known[i] {
                rgb[ch] as f32 / 255.0
            } else {
                UNKNOWN_FILL[ch]
            };
        }
    }
    PredictInput {
        pixels,
        visible,
        known,
    }
}

/// Scores `predictor` on `maps` under each scheme; masks come from `seed` (see the module
/// docs), predictions are made `batch` maps at a time. `progress` is called after each batch
/// with the number of maps done in the current scheme.
pub fn evaluate(
    predictor: &dyn MapPredictor,
    maps: &[ClassMap],
    schemes: &[MaskScheme],
    seed: u64,
    batch: usize,
    progress: impl FnMut(&str, usize),
) -> Result<Vec<SchemeRow>, EvalError> {
    evaluate_with(
        predictor,
        maps,
        schemes,
        seed,
        batch,
        &EvalOptions::default(),
        progress,
    )
}

/// [`evaluate`] with the uncertainty scores of `opts`.
pub fn evaluate_with(
    predictor: &dyn MapPredictor,
    maps: &[ClassMap],
    schemes: &[MaskScheme],
    seed: u64,
    batch: usize,
    opts: &EvalOptions,
    mut progress: impl FnMut(&str, usize),
) -> Result<Vec<SchemeRow>, EvalError> {
    let rule = predictor.labels();
    let probabilities = predictor.output_kind() == OutputKind::ClassLogits;
    let mut scores: Vec<Vec<MapScores>> = vec![Vec::new(); schemes.len()];
    let mut unc: Vec<Uncertainties> = (0..schemes.len()).map(|_| Default::default()).collect();
    let hidden = predict_masked(
        predictor,
        maps,
        schemes,
        seed,
        batch,
        |k, map, input, pred| {
            scores[k].push(score_prediction(map, pred, &input.known, &rule)?);
            if probabilities {
                unc[k].add_probabilities(map, pred, &input.known);
            }
            let u = &mut unc[k];
            if predictor.is_learned() && u.maps_with_noise < opts.noise_maps {
                let var = noise_variance(predictor, input, opts, seed ^ u.maps_with_noise as u64)?;
                let painted = unit_to_rgb(pred, map.width, map.height)?;
                let wrong = (0..input.known.len())
                    .filter(|&i| !input.known[i])
                    .map(|i| {
                        rule.classify_rgb(
                            painted.as_raw()[3 * i..3 * i + 3]
                                .try_into()
                                .expect("3 channels"),
                        ) != map.data[i]
                    });
                u.noise.extend(var);
                u.noise_wrong.extend(wrong);
                u.maps_with_noise += 1;
            }
            progress(&schemes[k].name(), scores[k].len());
            Ok(())
        },
    )?;
    let cells = (maps.len() * (predictor.image_size() / predictor.patch_size()).pow(2)) as f64;
    schemes
        .iter()
        .zip(&scores)
        .zip(&hidden)
        .zip(&unc)
        .map(|(((scheme, sc), &h), u)| {
            let mut row = summarise(predictor.id(), &scheme.name(), sc, h as f64 / cells)?;
            if probabilities {
                row.ece = u.reliability.ece().ok();
                row.reliability = Some(u.reliability.clone());
                row.auroc_entropy = Uncertainties::auroc(&u.entropy, &u.wrong);
                row.auroc_one_minus_max = Uncertainties::auroc(&u.one_minus_max, &u.wrong);
            }
            row.auroc_noise_variance = Uncertainties::auroc(&u.noise, &u.noise_wrong);
            Ok(row)
        })
        .collect()
}

/// The hidden pixels of `predictor`'s raw predictions on `maps` under each scheme (group =
/// scheme index), on the same masks as [`evaluate`]: the input of [`crate::labels_fit::fit`].
pub fn label_fit_samples(
    predictor: &dyn MapPredictor,
    maps: &[ClassMap],
    schemes: &[MaskScheme],
    seed: u64,
    batch: usize,
) -> Result<Vec<FitSample>, EvalError> {
    let mut out = Vec::new();
    predict_masked(
        predictor,
        maps,
        schemes,
        seed,
        batch,
        |k, map, input, pred| {
            let painted = unit_to_rgb(pred, map.width, map.height)?;
            let hidden: Vec<bool> = input.known.iter().map(|&k| !k).collect();
            out.push(FitSample::new(k, &painted, map, &hidden)?);
            Ok(())
        },
    )?;
    Ok(out)
}

/// A class model's hidden-pixel probabilities on `maps` under `schemes` (every `stride`-th
/// hidden pixel), on the same masks as [`evaluate`]: the input of
/// [`crate::calibration::CalibrationSamples::fit`].
pub fn calibration_samples(
    predictor: &dyn MapPredictor,
    maps: &[ClassMap],
    schemes: &[MaskScheme],
    seed: u64,
    batch: usize,
    stride: usize,
) -> Result<CalibrationSamples, EvalError> {
    if predictor.output_kind() != OutputKind::ClassLogits {
        return Err(EvalError::Calibration(CalibrationError::NotClassLogits));
    }
    let mut out = CalibrationSamples::default();
    predict_masked(
        predictor,
        maps,
        schemes,
        seed,
        batch,
        |_, map, input, pred| {
            let hidden: Vec<bool> = input.known.iter().map(|&k| !k).collect();
            out.add(pred, map, &hidden, stride)?;
            Ok(())
        },
    )?;
    Ok(out)
}

/// Runs `predictor` on every map under every scheme, `batch` maps at a time, and hands each
/// (scheme index, map, masked input, prediction) to `visit`. Returns the hidden patch count per
/// scheme.
fn predict_masked(
    predictor: &dyn MapPredictor,
    maps: &[ClassMap],
    schemes: &[MaskScheme],
    seed: u64,
    batch: usize,
    mut visit: impl FnMut(usize, &ClassMap, &PredictInput, &[f32]) -> Result<(), EvalError>,
) -> Result<Vec<usize>, EvalError> {
    let size = predictor.image_size();
    let patch = predictor.patch_size();
    if maps.is_empty() || batch == 0 {
        return Err(EvalError::Invalid(
            "need at least one map and a positive batch".into(),
        ));
    }
    if patch == 0 || !size.is_multiple_of(patch) {
        return Err(EvalError::Invalid(format!(
            "patch {patch} does not tile a {size} px map"
        )));
    }
    if let Some((i, m)) = maps
        .iter()
        .enumerate()
        .find(|(_, m)| m.width != size || m.height != size || m.data.len() != size * size)
    {
        return Err(EvalError::Invalid(format!(
            "map {i} is {}x{}, the predictor takes {size}x{size}",
            m.width, m.height
        )));
    }
    let grid = PatchGrid {
        cols: size / patch,
        rows: size / patch,
        patch,
    };
    let mut hidden = vec![0usize; schemes.len()];
    for (k, scheme) in schemes.iter().enumerate() {
        for (chunk_index, chunk) in maps.chunks(batch).enumerate() {
            let mut inputs = Vec::with_capacity(chunk.len());
            for (j, map) in chunk.iter().enumerate() {
                let (visible, known) = eval_mask(scheme, &grid, seed, chunk_index * batch + j)?;
                hidden[k] += grid.len() - visible.len();
                inputs.push(masked_input(map, visible, known));
            }
            let preds = predictor.predict(&inputs)?;
            if preds.len() != inputs.len() {
                return Err(EvalError::Invalid(format!(
                    "{} returned {} predictions for {} maps",
                    predictor.id(),
                    preds.len(),
                    inputs.len()
                )));
            }
            for ((map, input), pred) in chunk.iter().zip(&inputs).zip(&preds) {
                visit(k, map, input, pred)?;
            }
        }
    }
    Ok(hidden)
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 {
        f64::NAN
    } else {
        s / n as f64
    }
}

fn summarise(
    predictor: &str,
    scheme: &str,
    scores: &[MapScores],
    hidden_share: f64,
) -> Result<SchemeRow, EvalError> {
    let masked: Vec<&LabelScores> = scores.iter().filter_map(|s| s.masked.as_ref()).collect();
    let mut pooled = [[0u64; 3]; 3];
    for m in &masked {
        for (row, add) in pooled.iter_mut().zip(&m.confusion) {
            for (cell, &n) in row.iter_mut().zip(add) {
                *cell += n;
            }
        }
    }
    let (miou_masked_pooled, iou_masked_pooled) = if masked.is_empty() {
        (f64::NAN, [f64::NAN; 3])
    } else {
        let p = LabelScores::from_confusion(pooled)?;
        (p.miou, p.iou.map(|v| v.unwrap_or(f64::NAN)))
    };
    Ok(SchemeRow {
        source: String::new(),
        predictor: predictor.to_string(),
        scheme: scheme.to_string(),
        maps: scores.len(),
        hidden_share,
        miou_masked: mean(masked.iter().map(|m| m.miou)),
        miou_masked_pooled,
        iou_masked_pooled,
        miou_full: mean(scores.iter().map(|s| s.full.miou)),
        acc_masked: mean(masked.iter().map(|m| m.pixel_accuracy)),
        acc_full: mean(scores.iter().map(|s| s.full.pixel_accuracy)),
        // PSNR of a perfect map is infinite; the mean of PSNR is taken over finite values.
        mse: mean(scores.iter().map(|s| s.mse)),
        psnr: mean(scores.iter().map(|s| s.psnr).filter(|p| p.is_finite())),
        ssim: mean(scores.iter().map(|s| s.ssim)),
        ece: None,
        auroc_entropy: None,
        auroc_one_minus_max: None,
        auroc_noise_variance: None,
        reliability: None,
    })
}

const COLUMNS: [&str; 20] = [
    "source",
    "predictor",
    "scheme",
    "maps",
    "hidden_share",
    "miou_masked",
    "miou_masked_pooled",
    "iou_free_masked_pooled",
    "iou_occupied_masked_pooled",
    "iou_outside_masked_pooled",
    "miou_full",
    "acc_masked",
    "acc_full",
    "mse",
    "psnr",
    "ssim",
    "ece",
    "auroc_entropy",
    "auroc_one_minus_max",
    "auroc_noise_variance",
];

fn optional(v: Option<f64>) -> String {
    v.map(|v| format!("{v:.4}")).unwrap_or_else(|| "-".into())
}

fn cells(r: &SchemeRow) -> [String; 20] {
    [
        r.source.clone(),
        r.predictor.clone(),
        r.scheme.clone(),
        r.maps.to_string(),
        format!("{:.3}", r.hidden_share),
        format!("{:.4}", r.miou_masked),
        format!("{:.4}", r.miou_masked_pooled),
        format!("{:.4}", r.iou_masked_pooled[0]),
        format!("{:.4}", r.iou_masked_pooled[1]),
        format!("{:.4}", r.iou_masked_pooled[2]),
        format!("{:.4}", r.miou_full),
        format!("{:.4}", r.acc_masked),
        format!("{:.4}", r.acc_full),
        format!("{:.1}", r.mse),
        format!("{:.2}", r.psnr),
        format!("{:.4}", r.ssim),
        optional(r.ece),
        optional(r.auroc_entropy),
        optional(r.auroc_one_minus_max),
        optional(r.auroc_noise_variance),
    ]
}

/// The rows as a Markdown table, grouped by scheme so predictors sit next to each other.
pub fn markdown_table(rows: &[SchemeRow]) -> String {
    let mut sorted: Vec<&SchemeRow> = rows.iter().collect();
    let order: Vec<&str> = {
        let mut seen = Vec::new();
        for r in rows {
            if !seen.contains(&r.scheme.as_str()) {
                seen.push(r.scheme.as_str());
            }
        }
        seen
    };
    sorted.sort_by_key(|r| order.iter().position(|s| *s == r.scheme));
    let mut out = format!("| {} |\n", COLUMNS.join(" | "));
    out.push_str(&format!("|{}\n", "---|".repeat(COLUMNS.len())));
    for r in sorted {
        out.push_str(&format!("| {} |\n", cells(r).join(" | ")));
    }
    out
}

/// The headline numbers per source and scheme, predictors side by side: masked mIoU,
/// masked pixel accuracy, occupied IoU of the hidden pixels (pooled), and ECE where known.
pub fn source_table(rows: &[SchemeRow]) -> String {
    let mut out = String::from(
        "| source | scheme | predictor | maps | mIoU masked | acc masked | occupied IoU masked | ECE |\n\
         |---|---|---|---|---|---|---|---|\n",
    );
    let mut keys: Vec<(&str, &str)> = Vec::new();
    for r in rows {
        if !keys.contains(&(r.source.as_str(), r.scheme.as_str())) {
            keys.push((r.source.as_str(), r.scheme.as_str()));
        }
    }
    for (source, scheme) in keys {
        for r in rows
            .iter()
            .filter(|r| r.source == source && r.scheme == scheme)
        {
            out.push_str(&format!(
                "| {} | {} | {} | {} | {:.3} | {:.3} | {:.3} | {} |\n",
                r.source,
                r.scheme,
                r.predictor,
                r.maps,
                r.miou_masked,
                r.acc_masked,
                r.iou_masked_pooled[1],
                r.ece
                    .map(|e| format!("{e:.3}"))
                    .unwrap_or_else(|| "-".into())
            ));
        }
    }
    out
}

/// The rows as CSV with a header line (no field needs quoting: names are identifiers).
pub fn csv(rows: &[SchemeRow]) -> String {
    let mut out = COLUMNS.join(",");
    out.push('\n');
    for r in rows {
        out.push_str(&cells(r).join(","));
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use mapmae::grid::Class;
    use mapmae::predictor::{Baseline, BaselineKind};

    /// Left half free, right half occupied, on a 32 px map with 8 px patches.
    fn halves() -> ClassMap {
        let mut m = ClassMap::filled(32, 32, Class::Free);
        for y in 0..32 {
            for x in 16..32 {
                m.set(x, y, Class::Occupied);
            }
        }
        m
    }

    /// Returns the truth itself: the upper bound of every metric.
    struct Oracle(ClassMap);
    impl MapPredictor for Oracle {
        fn id(&self) -> &str {
            "oracle"
        }
        fn image_size(&self) -> usize {
            32
        }
        fn patch_size(&self) -> usize {
            8
        }
        fn is_learned(&self) -> bool {
            false
        }
        fn predict(&self, batch: &[PredictInput]) -> Result<Vec<Vec<f32>>, PredictError> {
            let hw = 32 * 32;
            Ok(batch
                .iter()
                .map(|_| {
                    let mut v = vec![0f32; 3 * hw];
                    for (i, c) in self.0.data.iter().enumerate() {
                        for ch in 0..3 {
                            v[ch * hw + i] = c.rgb()[ch] as f32 / 255.0;
                        }
                    }
                    v
                })
                .collect())
        }
    }

    #[test]
    fn an_oracle_scores_perfectly_and_unknown_as_free_is_graded_by_hand() {
        let maps = vec![halves(), halves()];
        let schemes = [MaskScheme::FovRings { rings: 1 }];
        let rows = evaluate(&Oracle(halves()), &maps, &schemes, 0, 1, |_, _| {}).unwrap();
        let r = &rows[0];
        assert_eq!(
            (r.maps, r.miou_masked, r.miou_full, r.acc_full),
            (2, 1.0, 1.0, 1.0)
        );
        assert_eq!((r.mse, r.ssim), (0.0, 1.0));
        // Ring 1 of a 4x4 grid hides 12 of 16 patches.
        assert!((r.hidden_share - 0.75).abs() < 1e-12);

        // unknown-as-free: the hidden ring is all free. Hidden pixels: 768, of which the right
        // half (384) is occupied, so masked accuracy 0.5; IoU free = 384 / 768, occupied 0.
        let free = Baseline::new(BaselineKind::UnknownAsFree, 32, 8);
        let r = &evaluate(&free, &maps, &schemes, 0, 2, |_, _| {}).unwrap()[0];
        assert!((r.acc_masked - 0.5).abs() < 1e-12);
        assert!((r.miou_masked - 0.25).abs() < 1e-12, "{}", r.miou_masked);
        assert_eq!(r.iou_masked_pooled[..2], [0.5, 0.0]);
        assert!(r.iou_masked_pooled[2].is_nan(), "outside is in neither map");
        // Whole map: 1024 px, 640 correct (512 free + 128 known occupied).
        assert!((r.acc_full - 640.0 / 1024.0).abs() < 1e-12);
        assert!(r.mse > 0.0 && r.ssim < 1.0);
    }

    /// Says the same class probabilities everywhere: occupied 0.2, free 0.7, outside 0.1.
    struct Constant;
    impl MapPredictor for Constant {
        fn id(&self) -> &str {
            "constant"
        }
        fn image_size(&self) -> usize {
            32
        }
        fn patch_size(&self) -> usize {
            8
        }
        fn is_learned(&self) -> bool {
            true
        }
        fn output_kind(&self) -> OutputKind {
            OutputKind::ClassLogits
        }
        fn predict(&self, batch: &[PredictInput]) -> Result<Vec<Vec<f32>>, PredictError> {
            let hw = 32 * 32;
            let mut v = vec![0.2f32; hw];
            v.extend(vec![0.7f32; hw]);
            v.extend(vec![0.1f32; hw]);
            Ok(batch.iter().map(|_| v.clone()).collect())
        }
    }

    /// Free is said everywhere with confidence 0.7; on the hidden ring of the halves map half
    /// the pixels are free, so accuracy 0.5 and ECE |0.5 - 0.7| = 0.2. A constant uncertainty
    /// ranks nothing: AUROC 0.5, and the noise variance (inputs ignored) is 0 everywhere.
    #[test]
    fn calibration_and_uncertainty_ranking_by_hand() {
        let maps = vec![halves(), halves()];
        let schemes = [MaskScheme::FovRings { rings: 1 }];
        let opts = EvalOptions {
            noise_maps: 1,
            ..EvalOptions::default()
        };
        let rows = evaluate_with(&Constant, &maps, &schemes, 0, 2, &opts, |_, _| {}).unwrap();
        let r = &rows[0];
        assert!((r.acc_masked - 0.5).abs() < 1e-12);
        assert!((r.ece.unwrap() - 0.2).abs() < 1e-6, "{:?}", r.ece);
        assert_eq!(r.auroc_entropy, Some(0.5));
        assert_eq!(r.auroc_one_minus_max, Some(0.5));
        assert_eq!(r.auroc_noise_variance, Some(0.5));
        assert_eq!(r.reliability.as_ref().unwrap().total(), 2 * 768);
        // A baseline gets none of them.
        let free = Baseline::new(BaselineKind::UnknownAsFree, 32, 8);
        let r = &evaluate_with(&free, &maps, &schemes, 0, 2, &opts, |_, _| {}).unwrap()[0];
        assert_eq!(
            (r.ece, r.auroc_entropy, r.auroc_noise_variance),
            (None, None, None)
        );
    }

    /// The label fit optimises exactly the evaluation's headline number: its objective under
    /// nearest-colour labelling equals the mean over schemes of `miou_masked`.
    #[test]
    fn label_fit_objective_is_the_evaluation_metric() {
        let maps = vec![halves(), halves(), halves()];
        let schemes = [
            MaskScheme::FovRings { rings: 1 },
            MaskScheme::Random { ratio: 0.5 },
        ];
        let p = Baseline::new(BaselineKind::UnknownAsFree, 32, 8);
        let rows = evaluate(&p, &maps, &schemes, 5, 2, |_, _| {}).unwrap();
        let samples = label_fit_samples(&p, &maps, &schemes, 5, 2).unwrap();
        assert_eq!(samples.len(), 6);
        let want = rows.iter().map(|r| r.miou_masked).sum::<f64>() / 2.0;
        let got = crate::labels_fit::objective(&samples, &LabelRule::NEAREST);
        assert!((want - got).abs() < 1e-12, "{want} vs {got}");
    }

    #[test]
    fn masks_are_identical_for_every_predictor_and_hide_the_pixels() {
        let grid = PatchGrid {
            cols: 4,
            rows: 4,
            patch: 8,
        };
        let s = MaskScheme::Random { ratio: 0.75 };
        let a = eval_mask(&s, &grid, 11, 3).unwrap();
        assert_eq!(a, eval_mask(&s, &grid, 11, 3).unwrap());
        assert_ne!(a.0, eval_mask(&s, &grid, 11, 4).unwrap().0);
        assert_eq!(a.0.len(), 4);
        assert_eq!(a.1.iter().filter(|&&k| k).count(), 4 * 64);
        let input = masked_input(&halves(), a.0.clone(), a.1.clone());
        for (i, &k) in a.1.iter().enumerate() {
            if !k {
                assert_eq!(input.pixels[i], UNKNOWN_FILL[0], "hidden pixel {i} leaks");
            }
        }
    }

    #[test]
    fn tables_and_bad_inputs() {
        let maps = vec![halves()];
        let rows = evaluate(
            &Oracle(halves()),
            &maps,
            &default_schemes()[..1],
            0,
            4,
            |_, _| {},
        )
        .unwrap();
        let md = markdown_table(&rows);
        assert!(md.starts_with("| source | predictor | scheme |"));
        assert!(md.contains("|  | oracle | fov_rings_1 | 1 |"));
        let text = csv(&rows);
        assert_eq!(text.lines().count(), 2);
        assert!(text
            .lines()
            .nth(1)
            .unwrap()
            .starts_with(",oracle,fov_rings_1,1,"));
        let mut named = rows.clone();
        named[0].source = "r2v".into();
        assert!(source_table(&named).contains("| r2v | fov_rings_1 | oracle | 1 | 1.000 |"));
        let wrong = vec![ClassMap::filled(16, 16, Class::Free)];
        assert!(evaluate(
            &Oracle(halves()),
            &wrong,
            &default_schemes(),
            0,
            4,
            |_, _| {}
        )
        .is_err());
        assert!(
            score_prediction(&halves(), &[0.0; 5], &vec![true; 1024], &LabelRule::NEAREST).is_err()
        );
    }
}
