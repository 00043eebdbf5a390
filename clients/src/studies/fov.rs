//! FoV expansion (the paper's Tables I-III): hide the outer 1, 2 or 3 rings of 16 px patches of
//! a fully known map (a 1.17x, 1.40x or 1.75x linear expansion of the 12, 10 or 8 patch wide
//! view), ask `/v1/inpaint` for the composite, and score it against the truth.
//!
//! Scores per map and ring (formulas in [`crate::scoring`]):
//! - labels: the server's labels of the composite (the model's fitted rule), against the true classes:
//!   mIoU (mean IoU over the classes present in truth or prediction) and pixel accuracy, over
//!   the masked patches and over the whole image;
//! - image: the composite as RGB against the truth drawn in class colours: SSIM (11x11 Gaussian
//!   window, sigma 1.5; whole image as scikit-image reports it, masked region as the mean of the
//!   SSIM map over it), PSNR `10 log10(255^2 / MSE)` and MSE on the 0..255 scale averaged over
//!   pixels and channels, over the masked region and the whole image.
//!
//! Whole-image values include the pasted-back visible pixels (exact copies), so they are always
//! better than the masked-region values; the paper's table is most likely whole-image.

use std::path::PathBuf;

use crate::dataset::MapSample;
use crate::scoring::{image_scores, label_scores, patch_region, summarize};
use image::RgbImage;
use mapmae::grid::{ClassMap, PatchGrid, MAP_SIZE};
use mapmae::mapio::MaskSpec;
use serde::{Deserialize, Serialize};

use super::common::{
    decode_rgb, markdown_table, masked_request, mean_std, progress, provenance, reply_classes,
    spread, write_text, ResultsCsv, RunRow,
};
use super::plan_api;
use super::plot::{save_png, Canvas, BLACK, GREY, WHITE};
use super::StudyError;
use crate::api::MapmaeClient;

/// The paper's rings and their linear expansion factors (14 / (14 - 2 rings)).
pub fn expansion(rings: usize) -> f64 {
    let g = mapmae::grid::GRID as f64;
    g / (g - 2.0 * rings as f64)
}

/// Paper numbers per ring (1, 2, 3) as (SSIM, PSNR dB, mIoU), as the paper reports them for
/// indoor semantic maps and outdoor binary maps; context for our table, not a target.
pub const PAPER_INDOOR_SEMANTIC: [(f64, f64, f64); 3] = [
    (0.94, 23.06, 0.86),
    (0.84, 17.33, 0.55),
    (0.78, 14.90, 0.34),
];
pub const PAPER_OUTDOOR_BINARY: [(f64, f64, f64); 3] = [
    (0.95, 30.36, 0.90),
    (0.76, 22.05, 0.78),
    (0.56, 17.81, 0.64),
];

#[derive(Debug, Clone)]
pub struct FovConfig {
    /// Rings to hide, each in 1..=3.
    pub rings: Vec<usize>,
    pub out_dir: PathBuf,
    /// Maps shown in each ring's sample grid (spread over the selection).
    pub samples: usize,
    pub quiet: bool,
}

impl Default for FovConfig {
    fn default() -> Self {
        FovConfig {
            rings: vec![1, 2, 3],
            out_dir: PathBuf::from("results/fov"),
            samples: 3,
            quiet: false,
        }
    }
}

/// One map at one ring.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FovRow {
    pub map_id: String,
    pub rings: usize,
    pub expansion: f64,
    pub masked_pixels: usize,
    pub miou_masked: f64,
    pub miou_whole: f64,
    pub acc_masked: f64,
    pub acc_whole: f64,
    pub ssim_masked: f64,
    pub ssim_whole: f64,
    pub psnr_masked: f64,
    pub psnr_whole: f64,
    pub mse_masked: f64,
    pub mse_whole: f64,
}

impl RunRow for FovRow {
    fn key(&self) -> String {
        format!("{}|{}", self.map_id, self.rings)
    }
}

fn check_rings(rings: usize) -> Result<(), StudyError> {
    if (1..=3).contains(&rings) {
        Ok(())
    } else {
        Err(StudyError::invalid(format!(
            "fov rings must be 1, 2 or 3, got {rings}"
        )))
    }
}

/// Pixels of the patches hidden at `rings`.
pub fn masked_region(rings: usize) -> Result<Vec<bool>, StudyError> {
    check_rings(rings)?;
    let grid = PatchGrid::default();
    Ok(patch_region(
        &grid,
        grid.complement(&grid.fov_visible(rings)),
    )?)
}

/// Scores a served answer against the truth (see the module docs for every metric): `labels`
/// for the class metrics, the `composite` image for the pixel metrics.
pub fn score(
    map_id: &str,
    truth: &ClassMap,
    composite: &RgbImage,
    labels: &ClassMap,
    rings: usize,
) -> Result<FovRow, StudyError> {
    let region = masked_region(rings)?;
    if truth.data.len() != region.len() {
        return Err(StudyError::invalid(format!(
            "map {map_id} is {}x{}, the FoV study needs {MAP_SIZE}x{MAP_SIZE}",
            truth.width, truth.height
        )));
    }
    let truth_rgb = truth.to_rgb();
    let lm = label_scores(labels, truth, Some(&region))?;
    let lw = label_scores(labels, truth, None)?;
    let im = image_scores(composite, &truth_rgb, Some(&region))?;
    let iw = image_scores(composite, &truth_rgb, None)?;
    Ok(FovRow {
        map_id: map_id.to_string(),
        rings,
        expansion: expansion(rings),
        masked_pixels: lm.pixels,
        miou_masked: lm.miou,
        miou_whole: lw.miou,
        acc_masked: lm.pixel_accuracy,
        acc_whole: lw.pixel_accuracy,
        ssim_masked: im.ssim,
        ssim_whole: iw.ssim,
        psnr_masked: im.psnr,
        psnr_whole: iw.psnr,
        mse_masked: im.mse,
        mse_whole: iw.mse,
    })
}

/// The served composite and the classes the server gave it.
async fn composite_for(
    client: &MapmaeClient,
    truth: &ClassMap,
    rings: usize,
) -> Result<(RgbImage, ClassMap), StudyError> {
    let req = masked_request(truth, MaskSpec::FovRings { rings })?;
    let reply = plan_api::inpaint(client, &req).await?;
    let (w, h) = (truth.width, truth.height);
    Ok((
        decode_rgb(&reply.composite_png, w, h, "/v1/inpaint")?,
        reply_classes(&reply, w, h, "/v1/inpaint")?,
    ))
}

/// Per-ring means over the maps of the selection.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FovSummary {
    pub rings: usize,
    pub expansion: f64,
    pub maps: usize,
    pub miou_masked: f64,
    pub miou_whole: f64,
    pub acc_masked: f64,
    pub acc_whole: f64,
    pub ssim_masked: f64,
    pub ssim_whole: f64,
    pub psnr_masked: f64,
    pub psnr_whole: f64,
    pub mse_masked: f64,
    pub mse_whole: f64,
}

#[derive(Debug, Clone)]
pub struct FovReport {
    pub rows: Vec<FovRow>,
    pub summary: Vec<FovSummary>,
    pub markdown: String,
    pub csv: PathBuf,
    pub figures: Vec<PathBuf>,
    /// Runs done in this call (the rest were already in the CSV).
    pub ran: usize,
}

fn mean(rows: &[&FovRow], f: impl Fn(&FovRow) -> f64) -> f64 {
    let v: Vec<f64> = rows.iter().map(|r| f(r)).collect();
    summarize(&v).map(|s| s.mean).unwrap_or(f64::NAN)
}

fn summarise(rows: &[FovRow], rings: &[usize]) -> Vec<FovSummary> {
    rings
        .iter()
        .map(|&k| {
            let rs: Vec<&FovRow> = rows.iter().filter(|r| r.rings == k).collect();
            FovSummary {
                rings: k,
                expansion: expansion(k),
                maps: rs.len(),
                miou_masked: mean(&rs, |r| r.miou_masked),
                miou_whole: mean(&rs, |r| r.miou_whole),
                acc_masked: mean(&rs, |r| r.acc_masked),
                acc_whole: mean(&rs, |r| r.acc_whole),
                ssim_masked: mean(&rs, |r| r.ssim_masked),
                ssim_whole: mean(&rs, |r| r.ssim_whole),
                psnr_masked: mean(&rs, |r| r.psnr_masked),
                psnr_whole: mean(&rs, |r| r.psnr_whole),
                mse_masked: mean(&rs, |r| r.mse_masked),
                mse_whole: mean(&rs, |r| r.mse_whole),
            }
        })
        .collect()
}

/// The two Markdown tables: ours in full, then ours beside the paper's.
pub fn markdown(rows: &[FovRow], rings: &[usize]) -> String {
    let col = |k: usize, f: &dyn Fn(&FovRow) -> f64, d: usize| -> String {
        let v: Vec<f64> = rows.iter().filter(|r| r.rings == k).map(f).collect();
        mean_std(&v, d)
    };
    let ours: Vec<Vec<String>> = rings
        .iter()
        .map(|&k| {
            let n = rows.iter().filter(|r| r.rings == k).count();
            vec![
                format!(
                    "{:.2}x ({k} ring{})",
                    expansion(k),
                    if k > 1 { "s" } else { "" }
                ),
                n.to_string(),
                col(k, &|r| r.miou_masked, 3),
                col(k, &|r| r.miou_whole, 3),
                col(k, &|r| r.acc_masked, 3),
                col(k, &|r| r.ssim_masked, 3),
                col(k, &|r| r.ssim_whole, 3),
                col(k, &|r| r.psnr_masked, 2),
                col(k, &|r| r.psnr_whole, 2),
                col(k, &|r| r.mse_masked, 0),
                col(k, &|r| r.mse_whole, 0),
            ]
        })
        .collect();
    let mut s = String::from("Ours, mean ± std over maps (masked = the hidden rings only):\n\n");
    s.push_str(&markdown_table(
        &[
            "Expansion",
            "Maps",
            "mIoU masked",
            "mIoU whole",
            "Pixel acc. masked",
            "SSIM masked",
            "SSIM whole",
            "PSNR masked",
            "PSNR whole",
            "MSE masked",
            "MSE whole",
        ],
        &ours,
    ));
    let summary = summarise(rows, rings);
    let beside: Vec<Vec<String>> = summary
        .iter()
        .filter(|s| (1..=3).contains(&s.rings))
        .map(|s| {
            let (ps, pp, pm) = PAPER_INDOOR_SEMANTIC[s.rings - 1];
            let (bs, bp, bm) = PAPER_OUTDOOR_BINARY[s.rings - 1];
            vec![
                format!("{:.2}x", s.expansion),
                format!(
                    "{:.2} / {:.2} / {:.2}",
                    s.ssim_whole, s.psnr_whole, s.miou_whole
                ),
                format!("{ps:.2} / {pp:.2} / {pm:.2}"),
                format!("{bs:.2} / {bp:.2} / {bm:.2}"),
                format!(
                    "{:.2} / {:.2} / {:.2}",
                    s.ssim_masked, s.psnr_masked, s.miou_masked
                ),
            ]
        })
        .collect();
    s.push_str("\nBeside the paper (SSIM / PSNR dB / mIoU):\n\n");
    s.push_str(&markdown_table(
        &[
            "Expansion",
            "Ours, whole image",
            "Paper, indoor semantic",
            "Paper, outdoor binary",
            "Ours, masked only",
        ],
        &beside,
    ));
    s
}

/// Rows of sample maps: the input as the model sees it (hidden patches grey), the composite,
/// and the truth.
fn sample_grid(rings: usize, samples: &[(&MapSample, RgbImage)]) -> Result<RgbImage, StudyError> {
    let region = masked_region(rings)?;
    let (cell, gap, head) = (MAP_SIZE, 8usize, 28usize);
    let w = 3 * cell + 4 * gap;
    let h = head + samples.len() * (cell + gap) + gap;
    let mut cv = Canvas::new(w, h, WHITE);
    for (i, title) in ["INPUT (HIDDEN = GREY)", "PREDICTION", "TRUTH"]
        .iter()
        .enumerate()
    {
        cv.text_centred(
            (gap + i * (cell + gap) + cell / 2) as i64,
            4,
            title,
            1,
            BLACK,
        );
    }
    cv.text(
        gap as i64,
        15,
        &format!(
            "{:.2}X EXPANSION ({rings} RING{})",
            expansion(rings),
            if rings > 1 { "S" } else { "" }
        ),
        1,
        GREY,
    );
    for (row, (m, composite)) in samples.iter().enumerate() {
        let y = (head + row * (cell + gap)) as i64;
        let truth = m.map.to_rgb();
        let mut input = truth.clone();
        for (p, &hidden) in input.pixels_mut().zip(&region) {
            if hidden {
                p.0 = GREY;
            }
        }
        cv.blit(&input, gap as i64, y, 1);
        cv.blit(composite, (2 * gap + cell) as i64, y, 1);
        cv.blit(&truth, (3 * gap + 2 * cell) as i64, y, 1);
    }
    Ok(cv.into_image())
}

/// Runs the study on `maps` (resuming from `out_dir/fov.csv`), writes `fov.md` and one sample
/// grid `fov_ring{k}.png` per ring, and returns the rows of this selection.
pub async fn run(
    client: &MapmaeClient,
    maps: &[MapSample],
    cfg: &FovConfig,
) -> Result<FovReport, StudyError> {
    for &k in &cfg.rings {
        check_rings(k)?;
    }
    if maps.is_empty() {
        return Err(StudyError::invalid("the FoV study needs at least one map"));
    }
    provenance::bind_to_server(&cfg.out_dir, client).await?;
    let csv_path = cfg.out_dir.join("fov.csv");
    let mut csv = ResultsCsv::<FovRow>::open(&csv_path)?;
    let plan: Vec<(&MapSample, usize)> = maps
        .iter()
        .flat_map(|m| cfg.rings.iter().map(move |&k| (m, k)))
        .collect();
    let pb = progress(plan.len(), "fov", cfg.quiet);
    let mut ran = 0;
    for (m, k) in &plan {
        let key = format!("{}|{k}", m.id);
        if !csv.contains(&key) {
            let (composite, labels) = composite_for(client, &m.map, *k).await?;
            csv.append(score(&m.id, &m.map, &composite, &labels, *k)?)?;
            ran += 1;
        }
        pb.inc(1);
    }
    pb.finish_and_clear();
    let wanted: std::collections::HashSet<String> =
        plan.iter().map(|(m, k)| format!("{}|{k}", m.id)).collect();
    let rows: Vec<FovRow> = csv
        .rows()
        .iter()
        .filter(|r| wanted.contains(&r.key()))
        .cloned()
        .collect();
    let mut figures = Vec::new();
    let shown = spread(maps, cfg.samples);
    for &k in &cfg.rings {
        let mut samples = Vec::new();
        for m in &shown {
            samples.push((m, composite_for(client, &m.map, k).await?.0));
        }
        if samples.is_empty() {
            continue;
        }
        let path = cfg.out_dir.join(format!("fov_ring{k}.png"));
        save_png(&sample_grid(k, &samples)?, &path)?;
        figures.push(path);
    }
    let md = markdown(&rows, &cfg.rings);
    write_text(&cfg.out_dir.join("fov.md"), &md)?;
    Ok(FovReport {
        summary: summarise(&rows, &cfg.rings),
        rows,
        markdown: md,
        csv: csv_path,
        figures,
        ran,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use mapmae::grid::Class;

    fn rooms() -> ClassMap {
        let mut m = ClassMap::filled(224, 224, Class::Outside);
        for y in 10..214 {
            for x in 10..214 {
                let wall =
                    !(13..211).contains(&x) || !(13..211).contains(&y) || (x == 100 && y % 50 > 10);
                m.set(x, y, if wall { Class::Occupied } else { Class::Free });
            }
        }
        m
    }

    #[test]
    fn expansions_are_the_papers() {
        assert!((expansion(1) - 1.1667).abs() < 1e-3);
        assert!((expansion(2) - 1.40).abs() < 1e-9);
        assert!((expansion(3) - 1.75).abs() < 1e-9);
        assert_eq!(
            masked_region(1).unwrap().iter().filter(|&&b| b).count(),
            52 * 256
        );
        assert_eq!(
            masked_region(3).unwrap().iter().filter(|&&b| b).count(),
            132 * 256
        );
        assert!(masked_region(0).is_err() && masked_region(4).is_err());
    }

    #[test]
    fn a_perfect_composite_scores_perfectly_and_a_wrong_ring_only_hurts_the_ring() {
        let truth = rooms();
        let perfect = score("m", &truth, &truth.to_rgb(), &truth, 2).unwrap();
        assert_eq!(perfect.miou_masked, 1.0);
        assert_eq!(perfect.acc_whole, 1.0);
        assert_eq!(perfect.mse_whole, 0.0);
        assert!((perfect.ssim_masked - 1.0).abs() < 1e-12);
        assert_eq!(perfect.psnr_masked, crate::scoring::PSNR_CAP_DB);
        // Paint the hidden ring all free: the masked scores drop, the whole-image ones less.
        let region = masked_region(2).unwrap();
        let mut wrong = truth.to_rgb();
        for (p, &m) in wrong.pixels_mut().zip(&region) {
            if m {
                p.0 = Class::Free.rgb();
            }
        }
        let r = score("m", &truth, &wrong, &ClassMap::from_rgb_nearest(&wrong), 2).unwrap();
        assert!(r.acc_masked < 0.9, "{r:?}");
        assert!(r.acc_whole > r.acc_masked);
        assert!(r.miou_whole > r.miou_masked);
        assert!(r.mse_masked > r.mse_whole && r.mse_whole > 0.0);
        assert!(r.psnr_masked < r.psnr_whole);
        assert!(r.ssim_masked < r.ssim_whole);
        // Hand check of the masked accuracy: share of free pixels of the truth in the ring.
        let ring_free = truth
            .data
            .iter()
            .zip(&region)
            .filter(|(c, &m)| m && **c == Class::Free)
            .count();
        assert!((r.acc_masked - ring_free as f64 / (96.0 * 256.0)).abs() < 1e-12);
        let small = ClassMap::filled(8, 8, Class::Free);
        assert!(score("m", &small, &wrong, &small, 2).is_err());
    }

    #[test]
    fn tables_hold_one_line_per_ring_with_the_papers_numbers() {
        let truth = rooms();
        let rows: Vec<FovRow> = [1, 2, 3]
            .iter()
            .map(|&k| score("m", &truth, &truth.to_rgb(), &truth, k).unwrap())
            .collect();
        let md = markdown(&rows, &[1, 2, 3]);
        assert!(md.contains("| 1.17x (1 ring) | 1 | 1.000 ± 0.000"), "{md}");
        assert!(md.contains("0.94 / 23.06 / 0.86"));
        assert!(md.contains("0.56 / 17.81 / 0.64"));
        assert_eq!(summarise(&rows, &[1, 2, 3]).len(), 3);
    }

    #[test]
    fn sample_grid_shows_input_prediction_and_truth() {
        let truth = rooms();
        let m = MapSample {
            id: "m".into(),
            source: crate::dataset::Source::Generated,
            building: "b".into(),
            licence: crate::dataset::Licence::Generated,
            map: truth.clone(),
        };
        let img = sample_grid(1, &[(&m, truth.to_rgb())]).unwrap();
        assert_eq!(img.width() as usize, 3 * 224 + 32);
        // The input panel's corner patch is hidden (grey); the truth panel's is outside (blue).
        assert_eq!(img.get_pixel(8 + 2, 28 + 2).0, GREY);
        assert_eq!(
            img.get_pixel(8 * 3 + 448 + 2, 28 + 2).0,
            Class::Outside.rgb()
        );
    }
}
