//! Multi-robot exploration (the paper's coverage-to-95 %-accuracy figure): a team of robots
//! explores a map under one of the four strategies of `/v1/plan/explore`; after every step the
//! whole map is predicted from what the team has observed, and the run's result is the coverage
//! at which the accuracy of that prediction first reaches the target (95 %).
//!
//! A run is the library's `planning::sim::simulate_exploration` with an HTTP-backed planner
//! ([`HttpExplorer`]). One step:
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
//! default: nothing after that changes the result), when the strategy is done, at the step cap,
//! or when a step changed nothing (same robots, same knowledge, same centres: every later step
//! would be identical). "Done" is the server's `done` when nothing is left to explore or
//! KMeans-R's team has gathered at the centre; KMeans-U and -U2 also say `done` as soon as their
//! centres move less than 1 px in a step, which with `until_target` (the default) does not end
//! the run: the paper reports the coverage at 95 % for every run, so the robots keep heading for
//! the (stable) centres.
//!
//! Starts: per (map, run) a seeded base cell in the largest connected free region and the other
//! robots on distinct free cells of that region within 16 px of it (a team deployed together);
//! the same starts and k-means seed for every algorithm.

mod http;
mod report;
mod starts;

pub use http::HttpExplorer;
pub use report::{accuracy_vs_coverage, markdown};
pub use starts::{start_cells, usable};

use std::collections::HashSet;
use std::path::PathBuf;

use crate::dataset::MapSample;
use mapmae::grid::ClassMap;
use mapmae::planning::sim::{simulate_exploration, ExploreRun, ExploreSimConfig};
use mapmae::planning::{Cell, ExploreAlgorithm};
use serde::{Deserialize, Serialize};

use super::common::{
    cells_to_field, derive_seed, floats_to_field, progress, write_text, ResultsCsv, RunRow,
};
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
    /// Footprint, step length and cap, target accuracy and when a run stops.
    pub sim: ExploreSimConfig,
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
            sim: ExploreSimConfig {
                max_steps: 200,
                stop_at_target: true,
                until_target: true,
                ..ExploreSimConfig::default()
            },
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

/// Runs one exploration over the API (see the module docs for the step).
pub async fn run_one(
    client: &MapmaeClient,
    truth: &ClassMap,
    starts: &[Cell],
    algorithm: ExploreAlgorithm,
    seed: u64,
    cfg: &ExploreConfig,
) -> Result<ExploreRun, StudyError> {
    let mut planner = HttpExplorer {
        client,
        algorithm,
        seed,
    };
    simulate_exploration(truth, starts, &cfg.sim, &mut planner).await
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
    if !(cfg.sim.target > 0.0 && cfg.sim.target <= 1.0) {
        return Err(StudyError::invalid(format!(
            "target accuracy {} must be in (0, 1]",
            cfg.sim.target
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
                    stop: o.stop.as_str().into(),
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
    let mut md = markdown(&rows, &cfg.algorithms, cfg.sim.target);
    if !skipped_maps.is_empty() {
        md.push_str(&format!(
            "\n{} map(s) skipped: free region under {} px or under {:.0} % of the free space.\n",
            skipped_maps.len(),
            cfg.min_free,
            cfg.min_connected * 100.0
        ));
    }
    write_text(&cfg.out_dir.join("explore.md"), &md)?;
    let figures = report::write_figures(&rows, cfg)?;
    Ok(ExploreReport {
        rows,
        markdown: md,
        csv: csv_path,
        figures,
        ran,
        skipped_maps,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn algorithms_parse_by_either_name() {
        for a in ALGORITHMS {
            assert_eq!(parse_algorithm(api_name(a)).unwrap(), a);
            assert_eq!(parse_algorithm(paper_name(a)).unwrap(), a);
        }
        assert!(parse_algorithm("frontier").is_err());
    }
}
