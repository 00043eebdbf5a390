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
//!
//! **Aerial** (`sim.motion = Motion::Aerial`, the paper's protocol and the default of
//! `mapmae-explore`): the robots fly straight lines over obstacles, `sim.flight_step` pixels a
//! step (see `planning::sim::exploration`), never sharing a cell, and sense their 48x48
//! footprint at the end of each step; the team's observations are merged. Starts are random
//! distinct cells anywhere in the map, except that Lawnmower robots start at the start of their
//! scanlines ([`aerial_starts`]). The room's area (the map) is known beforehand, so coverage is
//! the observed share of the whole map, and the result is the coverage at which the prediction
//! of the whole map first reaches 95 % accuracy; runs stop there. Connectivity does not matter
//! to a flying team, so every map with enough free space is used.
//!
//! KMeans-U2 runs once per reading of the paper's rule in [`ExploreConfig::u2_rules`]
//! (`planning::U2Rule`), each its own strategy in the tables ([`Strategy`]). Independent runs
//! go to the server [`ExploreConfig::concurrency`] at a time, so its engine batches them.

mod http;
mod report;
mod starts;

pub use http::HttpExplorer;
pub use report::{accuracy_vs_coverage, markdown};
pub use starts::{aerial_starts, start_cells, usable};

use std::collections::HashSet;
use std::path::PathBuf;

use crate::dataset::MapSample;
use futures::stream::{self, StreamExt};
use mapmae::grid::ClassMap;
use mapmae::planning::sim::{simulate_exploration, ExploreRun, ExploreSimConfig};
use mapmae::planning::{Cell, ExploreAlgorithm, Motion, U2Rule};
use serde::{Deserialize, Serialize};

use super::common::{
    cells_to_field, derive_seed, floats_to_field, per_source, progress, provenance, write_text,
    ResultsCsv, RunRow,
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

/// One row of the tables: an algorithm and, for KMeans-U2, its reading of the rule.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Strategy {
    pub algorithm: ExploreAlgorithm,
    pub u2_rule: U2Rule,
}

impl Strategy {
    pub fn plain(algorithm: ExploreAlgorithm) -> Self {
        Strategy {
            algorithm,
            u2_rule: U2Rule::default(),
        }
    }

    fn is_u2(self) -> bool {
        self.algorithm == ExploreAlgorithm::KMeansU2
    }

    /// The CSV name: the API name, KMeans-U2's non-default readings suffixed
    /// (`kmeans_u2_non_zero`).
    pub fn name(self) -> String {
        match (self.is_u2(), self.u2_rule) {
            (true, U2Rule::NonZero) => "kmeans_u2_non_zero".into(),
            (true, U2Rule::Quantile) => "kmeans_u2_quantile".into(),
            _ => api_name(self.algorithm).into(),
        }
    }

    /// The table name (`KMeans-U2 (non-zero)`).
    pub fn label(self) -> String {
        match (self.is_u2(), self.u2_rule) {
            (true, U2Rule::NonZero) => "KMeans-U2 (non-zero)".into(),
            (true, U2Rule::Quantile) => "KMeans-U2 (quantile)".into(),
            (true, U2Rule::Weighted) => "KMeans-U2 (weighted)".into(),
            _ => paper_name(self.algorithm).into(),
        }
    }
}

/// `weighted`, `non_zero` (or `non-zero`) or `quantile`.
pub fn parse_u2_rule(s: &str) -> Result<U2Rule, StudyError> {
    match s.trim() {
        "weighted" => Ok(U2Rule::Weighted),
        "non_zero" | "non-zero" | "nonzero" => Ok(U2Rule::NonZero),
        "quantile" => Ok(U2Rule::Quantile),
        _ => Err(StudyError::invalid(format!(
            "unknown KMeans-U2 rule `{s}`: use weighted, non_zero or quantile"
        ))),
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
    /// KMeans-U2 runs once per rule, in this order.
    pub u2_rules: Vec<U2Rule>,
    /// Runs in flight at once.
    pub concurrency: usize,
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
            u2_rules: vec![U2Rule::default()],
            concurrency: 4,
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

impl ExploreConfig {
    /// The table rows: each algorithm, KMeans-U2 once per rule.
    pub fn strategies(&self) -> Vec<Strategy> {
        self.algorithms
            .iter()
            .flat_map(|&algorithm| {
                let rules = if algorithm == ExploreAlgorithm::KMeansU2 {
                    self.u2_rules.clone()
                } else {
                    vec![U2Rule::default()]
                };
                rules
                    .into_iter()
                    .map(move |u2_rule| Strategy { algorithm, u2_rule })
            })
            .collect()
    }

    /// The team's starts for one run of `strategy` (module docs).
    pub fn starts(
        &self,
        truth: &ClassMap,
        strategy: Strategy,
        seed: u64,
    ) -> Result<Vec<Cell>, StudyError> {
        match self.sim.motion {
            Motion::Ground => start_cells(truth, self.robots, seed),
            Motion::Aerial => aerial_starts(
                truth,
                self.robots,
                self.sim.footprint,
                strategy.algorithm,
                seed,
            ),
        }
    }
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
    strategy: Strategy,
    seed: u64,
    cfg: &ExploreConfig,
) -> Result<ExploreRun, StudyError> {
    let mut planner = HttpExplorer {
        client,
        algorithm: strategy.algorithm,
        u2_rule: strategy.u2_rule,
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
    if cfg.algorithms.is_empty() || cfg.runs == 0 || cfg.concurrency == 0 {
        return Err(StudyError::invalid(
            "need at least one algorithm, one run and a concurrency of at least 1",
        ));
    }
    if cfg.algorithms.contains(&ExploreAlgorithm::KMeansU2) && cfg.u2_rules.is_empty() {
        return Err(StudyError::invalid("KMeans-U2 needs at least one rule"));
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
    provenance::bind_to_server(&cfg.out_dir, client).await?;
    let csv_path = cfg.out_dir.join("explore.csv");
    let mut csv = ResultsCsv::<ExploreRow>::open(&csv_path)?;
    let strategies = cfg.strategies();
    let total = kept.len() * cfg.runs * strategies.len();
    let pb = progress(total, "explore", cfg.quiet);
    let mut wanted = HashSet::new();
    let mut ran = 0;
    let mut todo = Vec::new();
    for m in &kept {
        for run in 0..cfg.runs {
            let seed = derive_seed(cfg.seed, &[&m.id, &run.to_string()]);
            for &strategy in &strategies {
                let key = run_key(&m.id, run, &strategy.name());
                wanted.insert(key.clone());
                if csv.contains(&key) {
                    pb.inc(1);
                } else {
                    todo.push((*m, run, seed, strategy, cfg.starts(&m.map, strategy, seed)?));
                }
            }
        }
    }
    let mut runs = stream::iter(todo)
        .map(|(m, run, seed, strategy, starts)| async move {
            let o = run_one(client, &m.map, &starts, strategy, seed, cfg).await;
            (m, run, seed, strategy, starts, o)
        })
        .buffer_unordered(cfg.concurrency);
    while let Some((m, run, seed, strategy, starts, o)) = runs.next().await {
        let o = o?;
        pb.set_message(format!("{} run {run} {}", m.id, strategy.name()));
        csv.append(ExploreRow {
            map_id: m.id.clone(),
            run,
            algorithm: strategy.name(),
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
    pb.finish_and_clear();
    let rows: Vec<ExploreRow> = csv
        .rows()
        .iter()
        .filter(|r| wanted.contains(&r.key()))
        .cloned()
        .collect();
    let mut md = per_source(
        &rows,
        |r| &r.map_id,
        |rs| markdown(rs, &strategies, cfg.sim.target, cfg.seed),
    );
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
        assert_eq!(parse_u2_rule("non-zero").unwrap(), U2Rule::NonZero);
        assert!(parse_u2_rule("entropy?").is_err());
    }

    #[test]
    fn kmeans_u2_runs_once_per_rule_under_its_own_name() {
        let cfg = ExploreConfig {
            algorithms: vec![ExploreAlgorithm::KMeansU, ExploreAlgorithm::KMeansU2],
            u2_rules: vec![U2Rule::Weighted, U2Rule::NonZero, U2Rule::Quantile],
            ..ExploreConfig::default()
        };
        let names: Vec<String> = cfg.strategies().iter().map(|s| s.name()).collect();
        assert_eq!(
            names,
            [
                "kmeans_u",
                "kmeans_u2",
                "kmeans_u2_non_zero",
                "kmeans_u2_quantile"
            ]
        );
        let labels: Vec<String> = cfg.strategies().iter().map(|s| s.label()).collect();
        assert_eq!(labels[3], "KMeans-U2 (quantile)");
    }
}
