//! Multi-robot exploration (the paper's coverage-to-95 %-accuracy figure): a team of robots
//! explores a map under one of the four strategies of `/v1/plan/explore`; after every step the
//! whole map is predicted from what the team has observed, and the run's result is the coverage
//! at which the accuracy of that prediction first reaches the target (95 %).
//!
//! One step, following the step semantics of `mapmae::planning` exactly as
//! `planning::sim::simulate_exploration` does:
//! 1. `POST /v1/plan/explore` with the team's merged knowledge (unobserved pixels transparent),
//!    the robots, the previous centres and phase. The reply carries the targets and the
//!    composite of observed and predicted classes (`prediction_png`; KMeans-U2 also has the
//!    server compute the uncertainty it clusters on).
//! 2. Accuracy = `planning::map_accuracy` of that composite against the truth over all pixels;
//!    coverage = `planning::coverage` (observed non-outside pixels / non-outside pixels). Also
//!    recorded: the accuracy over the building only (the truth's non-outside pixels, the
//!    denominator of coverage). Over all pixels the target can be out of reach even at full
//!    coverage, because the outside beyond the outer walls is never sensed and has to be
//!    predicted; over the building it is reached at full coverage at the latest.
//! 3. Each robot plans **locally** with `planning::astar` on the costmap of what is known
//!    (unknown as free, default inflation) and moves with `planning::advance` under
//!    `MoveRule::ObservedOnly` for at most `max_step` moves, then senses its footprint. This is
//!    the same library code `/v1/plan/navigate` runs with `prediction: false`; calling it
//!    locally saves three HTTP round trips per step without changing a single move, and keeps
//!    the model's work (the part worth measuring over the API) in the one explore call.
//!
//! A run stops once both accuracies have reached the target (with `stop_at_target`, the
//! default: nothing after that changes the result), when the strategy is done, at the step cap, or when a step changed nothing (same
//! robots, same knowledge, same centres: every later step would be identical). "Done" is the
//! server's `done` when nothing is left to explore or KMeans-R's team has gathered at the
//! centre; KMeans-U and -U2 also say `done` as soon as their centres move less than 1 px in a
//! step, which with `until_target` (the default) does not end the run: the paper reports the
//! coverage at 95 % for every run, so the robots keep heading for the (stable) centres.
//!
//! Starts: per (map, run) a seeded base cell in the largest connected free region and the other
//! robots on distinct free cells of that region within 16 px of it (a team deployed together);
//! the same starts and k-means seed for every algorithm.

use std::collections::HashSet;
use std::path::PathBuf;

use crate::dataset::MapSample;
use crate::scoring::summarize;
use mapmae::grid::{Class, ClassMap};
use mapmae::planning::sim::composite;
use mapmae::planning::{
    advance, astar, coverage, map_accuracy, sense, Cell, Costmap, CostmapParams, ExploreAlgorithm,
    ExplorePhase, KnownMap, MoveRule, PlanError, UnknownPolicy,
};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::common::{
    cells_to_field, decode_classes, derive_seed, floats_from_field, floats_to_field,
    free_connectivity, known_request, largest_free_region, markdown_table, progress, write_text,
    ResultsCsv, RunRow,
};
use super::plan_api::{self, ExploreBody};
use super::plot::{histogram_panels, line_chart, save_png, HistPanel, Series, SERIES};
use super::StudyError;
use crate::api::MapmaeClient;

pub const ALGORITHMS: [ExploreAlgorithm; 4] = [
    ExploreAlgorithm::Lawnmower,
    ExploreAlgorithm::KMeansU,
    ExploreAlgorithm::KMeansR,
    ExploreAlgorithm::KMeansU2,
];

/// The API name (`kmeans_u2`).
pub fn api_name(a: ExploreAlgorithm) -> &'static str {
    match a {
        ExploreAlgorithm::Lawnmower => "lawnmower",
        ExploreAlgorithm::KMeansU => "kmeans_u",
        ExploreAlgorithm::KMeansR => "kmeans_r",
        ExploreAlgorithm::KMeansU2 => "kmeans_u2",
    }
}

/// The paper's name (`KMeans-U2`).
pub fn paper_name(a: ExploreAlgorithm) -> &'static str {
    match a {
        ExploreAlgorithm::Lawnmower => "Lawnmower",
        ExploreAlgorithm::KMeansU => "KMeans-U",
        ExploreAlgorithm::KMeansR => "KMeans-R",
        ExploreAlgorithm::KMeansU2 => "KMeans-U2",
    }
}

pub fn parse_algorithm(s: &str) -> Result<ExploreAlgorithm, StudyError> {
    ALGORITHMS
        .iter()
        .copied()
        .find(|&a| api_name(a) == s.trim() || paper_name(a).eq_ignore_ascii_case(s.trim()))
        .ok_or_else(|| {
            StudyError::invalid(format!(
                "unknown algorithm `{s}`: use lawnmower, kmeans_u, kmeans_r or kmeans_u2"
            ))
        })
}

#[derive(Debug, Clone)]
pub struct ExploreConfig {
    pub algorithms: Vec<ExploreAlgorithm>,
    /// Runs (start sets) per map.
    pub runs: usize,
    pub robots: usize,
    pub footprint: usize,
    /// Most moves per robot per step.
    pub max_step: usize,
    /// Step cap per run.
    pub max_steps: usize,
    /// Accuracy the prediction must reach.
    pub target: f64,
    pub stop_at_target: bool,
    /// Ignore a `done` that only says the k-means centres have stabilised (see [`run_one`]).
    pub until_target: bool,
    pub seed: u64,
    /// Maps whose largest free region is smaller are skipped (nothing to explore).
    pub min_free: usize,
    /// Maps whose largest free region holds a smaller share of the free pixels are skipped:
    /// with closed doors (the R2V plans) robots could never leave their room.
    pub min_connected: f64,
    pub out_dir: PathBuf,
    pub quiet: bool,
}

impl Default for ExploreConfig {
    fn default() -> Self {
        ExploreConfig {
            algorithms: ALGORITHMS.to_vec(),
            runs: 10,
            robots: 3,
            footprint: mapmae::planning::sim::DEFAULT_FOOTPRINT,
            max_step: 16,
            max_steps: 200,
            target: 0.95,
            stop_at_target: true,
            until_target: true,
            seed: 0,
            min_free: 2000,
            min_connected: 0.9,
            out_dir: PathBuf::from("results/explore"),
            quiet: false,
        }
    }
}

/// One run: a map, a start set and an algorithm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExploreRow {
    pub map_id: String,
    pub run: usize,
    pub algorithm: String,
    pub seed: u64,
    pub starts: String,
    /// Steps taken (moves of the whole team).
    pub steps: usize,
    /// target | done | cap | stalled
    pub stop: String,
    pub reached: bool,
    /// Coverage when the accuracy first reached the target.
    pub coverage_at_target: Option<f64>,
    pub steps_at_target: Option<usize>,
    /// The same for the accuracy over the building (non-outside pixels of the truth).
    pub coverage_at_target_inside: Option<f64>,
    pub steps_at_target_inside: Option<usize>,
    pub initial_coverage: f64,
    pub initial_accuracy: f64,
    pub final_coverage: f64,
    pub final_accuracy: f64,
    /// Coverage and accuracy after each step (the first entry: after the initial sensing).
    pub coverage_curve: String,
    pub accuracy_curve: String,
}

impl RunRow for ExploreRow {
    fn key(&self) -> String {
        run_key(&self.map_id, self.run, &self.algorithm)
    }
}

fn run_key(map: &str, run: usize, alg: &str) -> String {
    format!("{map}|{run}|{alg}")
}

/// Whether a map suits the study: a free region of at least `min_free` pixels holding at least
/// `min_connected` of the free space.
pub fn usable(map: &ClassMap, cfg: &ExploreConfig) -> bool {
    let (largest, share) = free_connectivity(map);
    largest >= cfg.min_free.max(cfg.robots) && share >= cfg.min_connected
}

/// Seeded start cells (see the module docs), all in the largest free region.
pub fn start_cells(truth: &ClassMap, robots: usize, seed: u64) -> Result<Vec<Cell>, StudyError> {
    let region = largest_free_region(truth);
    if robots == 0 || region.len() < robots {
        return Err(StudyError::invalid(format!(
            "cannot place {robots} robots in a free region of {} cells",
            region.len()
        )));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let base = region[rng.random_range(0..region.len())];
    let near = |c: &Cell| c.x.abs_diff(base.x).max(c.y.abs_diff(base.y));
    let mut others: Vec<Cell> = region
        .iter()
        .copied()
        .filter(|c| *c != base && near(c) <= 16)
        .collect();
    others.shuffle(&mut rng);
    if others.len() < robots - 1 {
        // A cramped spot: fall back to the free cells nearest the base.
        others = region.iter().copied().filter(|c| *c != base).collect();
        others.sort_by_key(|c| (near(c), c.y, c.x));
    }
    let mut out = vec![base];
    out.extend(others.into_iter().take(robots - 1));
    Ok(out)
}

/// What one run produced.
#[derive(Debug, Clone, PartialEq)]
pub struct RunOutcome {
    pub steps: usize,
    pub stop: &'static str,
    pub coverage: Vec<f64>,
    pub accuracy: Vec<f64>,
    pub at_target: Option<(f64, usize)>,
    pub at_target_inside: Option<(f64, usize)>,
}

/// Runs one exploration over the API (see the module docs for the step).
pub async fn run_one(
    client: &MapmaeClient,
    truth: &ClassMap,
    starts: &[Cell],
    algorithm: ExploreAlgorithm,
    seed: u64,
    cfg: &ExploreConfig,
) -> Result<RunOutcome, StudyError> {
    let (w, h) = (truth.width, truth.height);
    let mut known = KnownMap::unknown(w, h);
    for &s in starts {
        sense(truth, &mut known, s, cfg.footprint)?;
    }
    let plan_params = CostmapParams {
        unknown: UnknownPolicy::Free,
        ..CostmapParams::default()
    };
    let mut robots = starts.to_vec();
    let mut prev_centres = vec![];
    let mut phase = ExplorePhase::Explore;
    let mut out = RunOutcome {
        steps: 0,
        stop: "cap",
        coverage: vec![coverage(truth, &known)?],
        accuracy: vec![],
        at_target: None,
        at_target_inside: None,
    };
    let inside: Vec<bool> = truth.data.iter().map(|&c| c != Class::Outside).collect();
    loop {
        let reply = plan_api::explore(
            client,
            &ExploreBody {
                map: known_request(&known)?,
                robots: robots.clone(),
                algorithm,
                footprint: Some(cfg.footprint),
                seed: Some(seed),
                prev_centres: prev_centres.clone(),
                phase,
                predict: Some(true),
            },
        )
        .await?;
        let png = reply.prediction_png.as_deref().ok_or(StudyError::Reply {
            endpoint: "/v1/plan/explore",
            detail: "no prediction_png although predict was true".into(),
        })?;
        let predicted = decode_classes(png, w, h, "/v1/plan/explore")?;
        let comp = composite(&known, &predicted)?;
        let acc = map_accuracy(&comp, truth, None)?;
        let acc_inside = map_accuracy(&comp, truth, Some(&inside))?;
        out.accuracy.push(acc);
        if reply.targets.len() != robots.len() {
            return Err(StudyError::Reply {
                endpoint: "/v1/plan/explore",
                detail: format!(
                    "{} targets for {} robots",
                    reply.targets.len(),
                    robots.len()
                ),
            });
        }
        let now = (*out.coverage.last().unwrap_or(&0.0), out.steps);
        if out.at_target_inside.is_none() && acc_inside >= cfg.target {
            out.at_target_inside = Some(now);
        }
        if out.at_target.is_none() && acc >= cfg.target {
            out.at_target = Some(now);
        }
        if cfg.stop_at_target && out.at_target.is_some() && out.at_target_inside.is_some() {
            out.stop = "target";
            break;
        }
        // KMeans-U and -U2 call themselves done once their centres stop moving; the paper
        // measures the coverage at 95 % for every run, so with `until_target` that only ends a
        // run when nothing is left to explore (or KMeans-R's team has gathered).
        let finished = reply.candidates == 0 || reply.phase == ExplorePhase::Return;
        if reply.done && (finished || !cfg.until_target) {
            out.stop = "done";
            break;
        }
        if out.steps >= cfg.max_steps {
            out.stop = "cap";
            break;
        }
        let costmap = Costmap::build(&known.input(None, None), &plan_params)?;
        let before = (robots.clone(), known.observed());
        for (r, &t) in robots.iter_mut().zip(&reply.targets) {
            if *r == t {
                continue;
            }
            match astar(&costmap, *r, t) {
                Ok(path) => {
                    let step = advance(
                        truth,
                        &mut known,
                        *r,
                        &path.cells,
                        cfg.max_step,
                        cfg.footprint,
                        MoveRule::ObservedOnly,
                    )?;
                    *r = step.position;
                }
                Err(PlanError::NoPath { .. } | PlanError::GoalBlocked(_)) => {}
                Err(e) => return Err(e.into()),
            }
        }
        out.steps += 1;
        out.coverage.push(coverage(truth, &known)?);
        let stalled = before == (robots.clone(), known.observed())
            && reply.phase == phase
            && reply.centres == prev_centres;
        prev_centres = reply.centres;
        phase = reply.phase;
        if stalled {
            // Same knowledge as before the step, hence the same prediction and accuracy.
            if let Some(&a) = out.accuracy.last() {
                out.accuracy.push(a);
            }
            out.stop = "stalled";
            break;
        }
    }
    Ok(out)
}

#[derive(Debug, Clone)]
pub struct ExploreReport {
    pub rows: Vec<ExploreRow>,
    pub markdown: String,
    pub csv: PathBuf,
    pub figures: Vec<PathBuf>,
    pub ran: usize,
    /// Maps left out for too little free space.
    pub skipped_maps: Vec<String>,
}

fn target_table(
    rows: &[ExploreRow],
    algorithms: &[ExploreAlgorithm],
    at: impl Fn(&ExploreRow) -> (Option<f64>, Option<usize>),
) -> String {
    let mut table = Vec::new();
    for &a in algorithms {
        let rs: Vec<&ExploreRow> = rows.iter().filter(|r| r.algorithm == api_name(a)).collect();
        let cov: Vec<f64> = rs.iter().filter_map(|r| at(r).0).collect();
        let steps: Vec<f64> = rs
            .iter()
            .filter_map(|r| at(r).1.map(|s| s as f64))
            .collect();
        let count = |s: &str| {
            rs.iter()
                .filter(|r| at(r).0.is_none() && r.stop == s)
                .count()
        };
        let (median, mean, iqr) = match summarize(&cov) {
            Ok(s) => (
                format!("{:.3}", s.median),
                format!("{:.3}", s.mean),
                format!("{:.3} ({:.3}-{:.3})", s.iqr, s.q1, s.q3),
            ),
            Err(_) => ("-".into(), "-".into(), "-".into()),
        };
        let (smed, smean) = match summarize(&steps) {
            Ok(s) => (format!("{:.1}", s.median), format!("{:.1}", s.mean)),
            Err(_) => ("-".into(), "-".into()),
        };
        table.push(vec![
            paper_name(a).to_string(),
            rs.len().to_string(),
            format!("{}", cov.len()),
            median,
            mean,
            iqr,
            smed,
            smean,
            format!(
                "{} / {} / {}",
                count("done"),
                count("cap"),
                count("stalled")
            ),
        ]);
    }
    markdown_table(
        &[
            "Algorithm",
            "Runs",
            "Reached",
            "Median coverage",
            "Mean coverage",
            "IQR (Q1-Q3)",
            "Median steps",
            "Mean steps",
            "Not reached: done / cap / stalled",
        ],
        &table,
    )
}

/// The summary tables: per algorithm, the coverage (and steps) at which the accuracy first
/// reached the target, over the runs that reached it, plus how the other runs ended; first
/// over all pixels, then over the building only.
pub fn markdown(rows: &[ExploreRow], algorithms: &[ExploreAlgorithm], target: f64) -> String {
    let pct = target * 100.0;
    let mut s = format!(
        "Coverage at which the predicted map first reaches {pct:.0} % pixel accuracy over all \
         pixels (lower is better), over the runs that reached it:\n\n"
    );
    s.push_str(&target_table(rows, algorithms, |r| {
        (r.coverage_at_target, r.steps_at_target)
    }));
    s.push_str(
        "\nThe same with the accuracy taken over the building only (non-outside pixels):\n\n",
    );
    s.push_str(&target_table(rows, algorithms, |r| {
        (r.coverage_at_target_inside, r.steps_at_target_inside)
    }));
    s
}

/// Mean accuracy of the runs at each coverage level: per run the accuracy of its last step at
/// or below the level, over the runs whose coverage range includes the level.
pub fn accuracy_vs_coverage(rows: &[&ExploreRow], levels: &[f64]) -> Vec<(f64, f64)> {
    let curves: Vec<(Vec<f64>, Vec<f64>)> = rows
        .iter()
        .filter_map(|r| {
            let c = floats_from_field(&r.coverage_curve).ok()?;
            let a = floats_from_field(&r.accuracy_curve).ok()?;
            Some((c, a))
        })
        .collect();
    levels
        .iter()
        .filter_map(|&lv| {
            let vals: Vec<f64> = curves
                .iter()
                .filter_map(|(c, a)| {
                    let n = c.len().min(a.len());
                    if n == 0 || c[0] > lv || c[n - 1] < lv {
                        return None;
                    }
                    let i = (0..n).rev().find(|&i| c[i] <= lv)?;
                    Some(a[i])
                })
                .collect();
            summarize(&vals).ok().map(|s| (lv, s.mean))
        })
        .collect()
}

/// Runs every (map, run, algorithm) not yet in `out_dir/explore.csv`, then writes the table
/// (`explore.md`), the histogram of coverage-to-target per algorithm (`explore_hist.png`) and
/// the mean accuracy-vs-coverage curves (`explore_curves.png`).
pub async fn run(
    client: &MapmaeClient,
    maps: &[MapSample],
    cfg: &ExploreConfig,
) -> Result<ExploreReport, StudyError> {
    if cfg.algorithms.is_empty() || cfg.runs == 0 {
        return Err(StudyError::invalid(
            "need at least one algorithm and one run",
        ));
    }
    if !(cfg.target > 0.0 && cfg.target <= 1.0) {
        return Err(StudyError::invalid(format!(
            "target accuracy {} must be in (0, 1]",
            cfg.target
        )));
    }
    let mut kept = Vec::new();
    let mut skipped_maps = Vec::new();
    for m in maps {
        if usable(&m.map, cfg) {
            kept.push(m);
        } else {
            skipped_maps.push(m.id.clone());
        }
    }
    if kept.is_empty() {
        return Err(StudyError::invalid(format!(
            "no map has a connected free region of {} pixels holding {:.0} % of its free space",
            cfg.min_free,
            cfg.min_connected * 100.0
        )));
    }
    let csv_path = cfg.out_dir.join("explore.csv");
    let mut csv = ResultsCsv::<ExploreRow>::open(&csv_path)?;
    let total = kept.len() * cfg.runs * cfg.algorithms.len();
    let pb = progress(total, "explore", cfg.quiet);
    let mut wanted = HashSet::new();
    let mut ran = 0;
    for m in &kept {
        for run in 0..cfg.runs {
            let seed = derive_seed(cfg.seed, &[&m.id, &run.to_string()]);
            let starts = start_cells(&m.map, cfg.robots, seed)?;
            for &alg in &cfg.algorithms {
                let key = run_key(&m.id, run, api_name(alg));
                wanted.insert(key.clone());
                if csv.contains(&key) {
                    pb.inc(1);
                    continue;
                }
                pb.set_message(format!("{} run {run} {}", m.id, api_name(alg)));
                let o = run_one(client, &m.map, &starts, alg, seed, cfg).await?;
                csv.append(ExploreRow {
                    map_id: m.id.clone(),
                    run,
                    algorithm: api_name(alg).into(),
                    seed,
                    starts: cells_to_field(&starts),
                    steps: o.steps,
                    stop: o.stop.into(),
                    reached: o.at_target.is_some(),
                    coverage_at_target: o.at_target.map(|t| t.0),
                    steps_at_target: o.at_target.map(|t| t.1),
                    coverage_at_target_inside: o.at_target_inside.map(|t| t.0),
                    steps_at_target_inside: o.at_target_inside.map(|t| t.1),
                    initial_coverage: o.coverage.first().copied().unwrap_or(0.0),
                    initial_accuracy: o.accuracy.first().copied().unwrap_or(0.0),
                    final_coverage: o.coverage.last().copied().unwrap_or(0.0),
                    final_accuracy: o.accuracy.last().copied().unwrap_or(0.0),
                    coverage_curve: floats_to_field(&o.coverage),
                    accuracy_curve: floats_to_field(&o.accuracy),
                })?;
                ran += 1;
                pb.inc(1);
            }
        }
    }
    pb.finish_and_clear();
    let rows: Vec<ExploreRow> = csv
        .rows()
        .iter()
        .filter(|r| wanted.contains(&r.key()))
        .cloned()
        .collect();
    let mut md = markdown(&rows, &cfg.algorithms, cfg.target);
    if !skipped_maps.is_empty() {
        md.push_str(&format!(
            "\n{} map(s) skipped: free region under {} px or under {:.0} % of the free space.\n",
            skipped_maps.len(),
            cfg.min_free,
            cfg.min_connected * 100.0
        ));
    }
    write_text(&cfg.out_dir.join("explore.md"), &md)?;
    let mut figures = Vec::new();
    for (file, what, inside) in [
        ("explore_hist.png", "ALL PIXELS", false),
        ("explore_hist_inside.png", "BUILDING ONLY", true),
    ] {
        let panels: Vec<HistPanel> = cfg
            .algorithms
            .iter()
            .enumerate()
            .map(|(i, &a)| HistPanel {
                label: paper_name(a).into(),
                values: rows
                    .iter()
                    .filter(|r| r.algorithm == api_name(a))
                    .filter_map(|r| {
                        if inside {
                            r.coverage_at_target_inside
                        } else {
                            r.coverage_at_target
                        }
                    })
                    .collect(),
                colour: SERIES[i % SERIES.len()],
            })
            .collect();
        let path = cfg.out_dir.join(file);
        save_png(
            &histogram_panels(
                &format!("COVERAGE AT {:.0}% ACCURACY ({what})", cfg.target * 100.0),
                "COVERAGE (FRACTION OF NON-OUTSIDE PIXELS OBSERVED)",
                &panels,
                0.0,
                1.0,
                20,
            ),
            &path,
        )?;
        figures.push(path);
    }
    let levels: Vec<f64> = (0..=40).map(|i| i as f64 / 40.0).collect();
    let series: Vec<Series> = cfg
        .algorithms
        .iter()
        .enumerate()
        .map(|(i, &a)| {
            let rs: Vec<&ExploreRow> = rows.iter().filter(|r| r.algorithm == api_name(a)).collect();
            Series {
                label: paper_name(a).into(),
                points: accuracy_vs_coverage(&rs, &levels),
                colour: SERIES[i % SERIES.len()],
            }
        })
        .collect();
    let lo = series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.1))
        .fold(1.0f64, f64::min);
    let curves = cfg.out_dir.join("explore_curves.png");
    save_png(
        &line_chart(
            "MEAN ACCURACY OF THE PREDICTED MAP",
            "COVERAGE",
            "ACCURACY",
            &series,
            (0.0, 1.0),
            (((lo * 20.0).floor() / 20.0).clamp(0.0, 0.9), 1.0),
            Some(cfg.target),
        ),
        &curves,
    )?;
    Ok(ExploreReport {
        rows,
        markdown: md,
        csv: csv_path,
        figures: {
            figures.push(curves);
            figures
        },
        ran,
        skipped_maps,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use mapmae::grid::Class;

    fn row(alg: &str, cov: Option<f64>, stop: &str, curve: (&str, &str)) -> ExploreRow {
        ExploreRow {
            map_id: "m".into(),
            run: 0,
            algorithm: alg.into(),
            seed: 1,
            starts: String::new(),
            steps: 3,
            stop: stop.into(),
            reached: cov.is_some(),
            coverage_at_target: cov,
            steps_at_target: cov.map(|_| 2),
            coverage_at_target_inside: cov.map(|c| c - 0.1),
            steps_at_target_inside: cov.map(|_| 1),
            initial_coverage: 0.1,
            initial_accuracy: 0.5,
            final_coverage: 0.6,
            final_accuracy: 0.95,
            coverage_curve: curve.0.into(),
            accuracy_curve: curve.1.into(),
        }
    }

    #[test]
    fn starts_are_distinct_free_close_and_seeded() {
        let mut m = ClassMap::filled(60, 60, Class::Outside);
        for y in 5..55 {
            for x in 5..55 {
                m.set(x, y, Class::Free);
            }
        }
        for seed in 0..20 {
            let s = start_cells(&m, 3, seed).unwrap();
            assert_eq!(s, start_cells(&m, 3, seed).unwrap());
            assert_eq!(s.len(), 3);
            assert!(s.iter().all(|c| m.get(c.x, c.y) == Class::Free));
            assert!(s[0] != s[1] && s[1] != s[2] && s[0] != s[2]);
            assert!(s
                .iter()
                .all(|c| c.x.abs_diff(s[0].x) <= 16 && c.y.abs_diff(s[0].y) <= 16));
        }
        assert_ne!(
            start_cells(&m, 3, 1).unwrap(),
            start_cells(&m, 3, 2).unwrap()
        );
        // A 2-cell room still takes 2 robots, never 3.
        let mut tiny = ClassMap::filled(5, 5, Class::Occupied);
        tiny.set(1, 1, Class::Free);
        tiny.set(2, 1, Class::Free);
        assert_eq!(start_cells(&tiny, 2, 0).unwrap().len(), 2);
        assert!(start_cells(&tiny, 3, 0).is_err());
    }

    #[test]
    fn algorithms_parse_by_either_name() {
        for a in ALGORITHMS {
            assert_eq!(parse_algorithm(api_name(a)).unwrap(), a);
            assert_eq!(parse_algorithm(paper_name(a)).unwrap(), a);
        }
        assert!(parse_algorithm("frontier").is_err());
    }

    #[test]
    fn table_summarises_reached_runs_and_counts_the_rest() {
        let rows = vec![
            row("lawnmower", Some(0.8), "target", ("", "")),
            row("lawnmower", Some(0.6), "target", ("", "")),
            row("lawnmower", None, "cap", ("", "")),
            row("kmeans_u", None, "done", ("", "")),
        ];
        let md = markdown(&rows, &ALGORITHMS[..2], 0.95);
        assert!(
            md.contains("| Lawnmower | 3 | 2 | 0.700 | 0.700 | 0.100 (0.650-0.750)"),
            "{md}"
        );
        assert!(md.contains("| 0 / 1 / 0 |"));
        assert!(md.contains("| KMeans-U | 1 | 0 | - |"));
        assert!(md.contains("| 1 / 0 / 0 |"));
        // The building-only table has its own coverages (0.7 and 0.5 here).
        assert!(md.contains("| Lawnmower | 3 | 2 | 0.600 | 0.600 |"), "{md}");
    }

    #[test]
    fn accuracy_curves_average_runs_that_span_the_level() {
        let a = row("x", None, "cap", ("0.1;0.3;0.5", "0.6;0.7;0.9"));
        let b = row("x", None, "cap", ("0.2;0.4", "0.5;0.8"));
        let pts = accuracy_vs_coverage(&[&a, &b], &[0.05, 0.3, 0.45, 0.5]);
        // 0.05: below both starts; 0.3: a -> 0.7, b -> 0.5; 0.45: a -> 0.7, b ends at 0.4;
        // 0.5: a -> 0.9.
        assert_eq!(pts.len(), 3);
        assert!((pts[0].1 - 0.6).abs() < 1e-12 && pts[0].0 == 0.3);
        assert!((pts[1].1 - 0.7).abs() < 1e-12);
        assert!((pts[2].1 - 0.9).abs() < 1e-12);
    }
}
