//! Navigation with and without prediction (the paper's A* study): a robot that knows only what
//! it has sensed drives from a start to a far goal by calling `/v1/plan/navigate` every step.
//!
//! - **Predictive**: `prediction: true`, `unknown_policy: predicted` — the server fills the
//!   unobserved cells with the model's prediction, plans A* on it (predicted walls are walls) and
//!   returns a waypoint that may lie in predicted-free space; the robot follows the leg under
//!   `MoveRule::TrustPath`. When the prediction leaves no route to the goal (a door predicted
//!   shut), that step is planned like the non-predictive one (counted as a fallback), so a wrong
//!   prediction costs steps but never strands the robot where the optimistic planner would go on.
//! - **Non-predictive**: `prediction: false`, `unknown_policy: free` — the optimistic planner of
//!   most robot stacks: unknown is free for planning, and the robot only moves through what it
//!   has observed (`MoveRule::ObservedOnly`), so it stops at its frontier.
//!
//! The loop is the library's `planning::sim::simulate_navigation` with an HTTP-backed planner
//! ([`HttpNavigator`]). Both methods move with `planning::advance` against the **true** map: a
//! move into (or diagonally past) a cell that is blocked in the truth stops the robot before it
//! (a surprise), and it senses its 48x48 footprint at the end of every step.
//!
//! **Where a step ends.** The paper's predictive robot moves "to the frontier of every step" of
//! its predicted view, the traditional one "takes a small step at a time" inside what it sees.
//! So each predictive run has a [`Horizon`]: it may cross observed cells and predicted-free cells
//! within `k` rings of 16 px patches of what it has observed (`fov_rings:k`, the paper's 1.17x,
//! 1.40x and 1.75x FoV expansions) or every predicted-free cell (`all`), and its step ends at the
//! frontier of that region or before a surprise. The non-predictive step ends at the frontier of
//! the observed region. `max_step` is the same for both and far above both frontiers (default
//! 2000 moves, several times any route on a 224x224 map), so it never binds. A study runs one
//! predictive method per horizon of [`NavConfig::horizons`] beside the non-predictive one; the
//! default horizon is `fov_rings:3`, the widest expansion whose prediction the paper scores.
//!
//! Runs end at the goal (success), when no path exists, or at the step cap. Independent runs go
//! to the server [`NavConfig::concurrency`] at a time, so its engine batches their forwards.
//!
//! Pairs: on each map (among the maps whose free space is connected, the ones with the largest
//! free region), seeded starts in that region and goals drawn among the cells whose geodesic
//! distance from the start is at least 70 % of the farthest one's (and at least
//! `min_distance`): far apart, reachable in the truth.
//! Both methods run on the same pairs.

mod http;
mod pairs;
mod report;

pub use http::HttpNavigator;
pub use pairs::{largest_maps, pick_pair, Pair};
pub use report::markdown;

use std::collections::HashSet;
use std::path::PathBuf;

use crate::dataset::MapSample;
use futures::stream::{self, StreamExt};
use mapmae::grid::{Class, ClassMap};
use mapmae::planning::sim::{simulate_navigation, NavRun, NavSimConfig};
use mapmae::planning::{sense, Cell, Horizon, KnownMap, UnknownPolicy};
use serde::{Deserialize, Serialize};

use super::common::{
    cells_to_field, derive_seed, free_connectivity, known_request, per_source, progress,
    provenance, reply_classes, write_text, ResultsCsv, RunRow,
};
use super::plan_api;
use super::plot::save_png;
use super::StudyError;
use crate::api::MapmaeClient;

pub const NON_PREDICTIVE: &str = "non_predictive";

/// The method name of predictive runs under `horizon`: `predictive_k1`..`predictive_k3`,
/// `predictive_all`.
pub fn predictive(horizon: Horizon) -> String {
    match horizon {
        Horizon::FovRings(k) => format!("predictive_k{k}"),
        Horizon::All => "predictive_all".into(),
    }
}

/// The horizon of a predictive method name, `None` for any other name.
pub fn horizon_of(method: &str) -> Option<Horizon> {
    match method.strip_prefix("predictive_")? {
        "all" => Some(Horizon::All),
        k => k.strip_prefix('k')?.parse().ok().map(Horizon::FovRings),
    }
}

/// The study's default horizon (module docs).
pub const DEFAULT_HORIZON: Horizon = Horizon::FovRings(3);

#[derive(Debug, Clone)]
pub struct NavConfig {
    /// Maps used: the ones with the largest free region.
    pub maps: usize,
    /// Start-goal pairs in all, spread over the maps.
    pub pairs: usize,
    pub max_step: usize,
    /// One predictive method per horizon, in this order.
    pub horizons: Vec<Horizon>,
    /// Runs in flight at once.
    pub concurrency: usize,
    pub footprint: usize,
    pub max_steps: usize,
    /// Shortest geodesic start-goal distance accepted, pixels.
    pub min_distance: f64,
    pub seed: u64,
    /// Pairs drawn in the example figure (the first pair of each of the first maps).
    pub examples: usize,
    /// Only maps whose largest free region holds this share of the free pixels are used (see
    /// `explore::ExploreConfig::min_connected`).
    pub min_connected: f64,
    pub out_dir: PathBuf,
    pub quiet: bool,
}

impl Default for NavConfig {
    fn default() -> Self {
        NavConfig {
            maps: 5,
            pairs: 20,
            max_step: 2000,
            horizons: vec![DEFAULT_HORIZON],
            concurrency: 4,
            footprint: mapmae::planning::sim::DEFAULT_FOOTPRINT,
            max_steps: 150,
            min_distance: 100.0,
            seed: 0,
            examples: 2,
            min_connected: 0.9,
            out_dir: PathBuf::from("results/navigate"),
            quiet: false,
        }
    }
}

/// Drives one robot from `start` to `goal` over the API (module docs give the rules): predictive
/// under `horizon`, or non-predictive when it is `None`.
pub async fn run_one(
    client: &MapmaeClient,
    truth: &ClassMap,
    pair: Pair,
    horizon: Option<Horizon>,
    cfg: &NavConfig,
) -> Result<NavRun, StudyError> {
    let sim = NavSimConfig {
        policy: if horizon.is_some() {
            UnknownPolicy::Predicted
        } else {
            UnknownPolicy::Free
        },
        max_step: cfg.max_step,
        horizon: horizon.unwrap_or_default(),
        footprint: cfg.footprint,
        max_steps: cfg.max_steps,
    };
    let mut planner = HttpNavigator { client };
    simulate_navigation(truth, pair.start, pair.goal, &sim, &mut planner).await
}

/// One run: a pair and a method.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NavRow {
    pub map_id: String,
    pub pair: usize,
    pub method: String,
    pub start: String,
    pub goal: String,
    pub optimal_length: f64,
    pub reached: bool,
    pub end: String,
    pub steps: usize,
    pub distance: f64,
    pub surprises: usize,
    pub fallbacks: usize,
    pub waypoints: String,
    pub route: String,
}

impl RunRow for NavRow {
    fn key(&self) -> String {
        run_key(&self.map_id, self.pair, &self.method)
    }
}

fn run_key(map: &str, pair: usize, method: &str) -> String {
    format!("{map}|{pair}|{method}")
}

#[derive(Debug, Clone)]
pub struct NavReport {
    pub rows: Vec<NavRow>,
    pub markdown: String,
    pub csv: PathBuf,
    pub figures: Vec<PathBuf>,
    pub ran: usize,
    pub maps: Vec<String>,
}

/// Runs every (pair, method) not yet in `out_dir/navigate.csv`, writes `navigate.md` and the
/// example figure `navigate_paths.png`.
pub async fn run(
    client: &MapmaeClient,
    maps: &[MapSample],
    cfg: &NavConfig,
) -> Result<NavReport, StudyError> {
    if cfg.maps == 0 || cfg.pairs == 0 || cfg.max_step == 0 || cfg.concurrency == 0 {
        return Err(StudyError::invalid(
            "need maps, pairs, max_step and concurrency of at least 1",
        ));
    }
    if cfg.horizons.is_empty() {
        return Err(StudyError::invalid("need at least one horizon"));
    }
    for h in &cfg.horizons {
        h.validate()?;
    }
    let connected: Vec<MapSample> = maps
        .iter()
        .filter(|m| free_connectivity(&m.map).1 >= cfg.min_connected)
        .cloned()
        .collect();
    let chosen = largest_maps(&connected, cfg.maps);
    if chosen.is_empty() {
        return Err(StudyError::invalid("no maps to navigate"));
    }
    provenance::bind_to_server(&cfg.out_dir, client).await?;
    let csv_path = cfg.out_dir.join("navigate.csv");
    let mut csv = ResultsCsv::<NavRow>::open(&csv_path)?;
    let methods: Vec<(String, Option<Horizon>)> = cfg
        .horizons
        .iter()
        .map(|&h| (predictive(h), Some(h)))
        .chain([(NON_PREDICTIVE.to_string(), None)])
        .collect();
    let pb = progress(methods.len() * cfg.pairs, "navigate", cfg.quiet);
    let mut wanted = HashSet::new();
    let mut ran = 0;
    let mut order = Vec::new();
    let mut todo = Vec::new();
    for (i, m) in chosen.iter().enumerate() {
        let count = cfg.pairs / chosen.len() + usize::from(i < cfg.pairs % chosen.len());
        for j in 0..count {
            let pair = pick_pair(
                &m.map,
                derive_seed(cfg.seed, &[&m.id, "pair", &j.to_string()]),
                cfg.min_distance,
            )?;
            order.push((m, j, pair));
            for (method, horizon) in &methods {
                let key = run_key(&m.id, j, method);
                wanted.insert(key.clone());
                if csv.contains(&key) {
                    pb.inc(1);
                } else {
                    todo.push((m, j, pair, method.clone(), *horizon));
                }
            }
        }
    }
    let mut runs = stream::iter(todo)
        .map(|(m, j, pair, method, horizon)| async move {
            let o = run_one(client, &m.map, pair, horizon, cfg).await;
            (m, j, pair, method, o)
        })
        .buffer_unordered(cfg.concurrency);
    while let Some((m, j, pair, method, o)) = runs.next().await {
        let o = o?;
        pb.set_message(format!("{} pair {j} {method}", m.id));
        csv.append(NavRow {
            map_id: m.id.clone(),
            pair: j,
            method,
            start: cells_to_field(&[pair.start]),
            goal: cells_to_field(&[pair.goal]),
            optimal_length: pair.optimal,
            reached: o.reached(),
            end: o.end.as_str().into(),
            steps: o.steps,
            distance: o.distance,
            surprises: o.surprises,
            fallbacks: o.fallbacks,
            waypoints: cells_to_field(&o.waypoints),
            route: cells_to_field(&o.route),
        })?;
        ran += 1;
        pb.inc(1);
    }
    pb.finish_and_clear();
    let rows: Vec<NavRow> = csv
        .rows()
        .iter()
        .filter(|r| wanted.contains(&r.key()))
        .cloned()
        .collect();
    let md = per_source(&rows, |r| &r.map_id, |rs| markdown(rs, cfg.seed));
    write_text(&cfg.out_dir.join("navigate.md"), &md)?;
    // Example figure: the first pair of each map, with the prediction the robot started from,
    // the first horizon's route against the non-predictive one.
    let shown = predictive(cfg.horizons[0]);
    let mut examples = Vec::new();
    for (m, j, pair) in order.iter().filter(|o| o.1 == 0).take(cfg.examples) {
        let find = |method: &str| rows.iter().find(|r| r.key() == run_key(&m.id, *j, method));
        let (Some(p), Some(n)) = (find(&shown), find(NON_PREDICTIVE)) else {
            continue;
        };
        let mut known = KnownMap::unknown(m.map.width, m.map.height);
        sense(&m.map, &mut known, pair.start, cfg.footprint)?;
        let reply = plan_api::inpaint(client, &known_request(&known)?).await?;
        // The classes the planner reads: the server's labels of its prediction.
        let pred = reply_classes(&reply, m.map.width, m.map.height, "/v1/inpaint")?.to_rgb();
        examples.push((m.map.clone(), pred, known.known.clone(), p, n));
    }
    let mut figures = Vec::new();
    if !examples.is_empty() {
        let path = cfg.out_dir.join("navigate_paths.png");
        save_png(&report::example_figure(&examples)?, &path)?;
        figures.push(path);
    }
    Ok(NavReport {
        rows,
        markdown: md,
        csv: csv_path,
        figures,
        ran,
        maps: chosen.iter().map(|m| m.id.clone()).collect(),
    })
}

/// Free cells of the truth that a route passes through: every one must be free.
pub fn route_is_free(truth: &ClassMap, route: &[Cell]) -> bool {
    route
        .iter()
        .all(|c| c.in_bounds(truth.width, truth.height) && truth.get(c.x, c.y) == Class::Free)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn routes_through_walls_are_caught() {
        let mut m = ClassMap::filled(120, 60, Class::Free);
        m.set(60, 10, Class::Occupied);
        assert!(route_is_free(&m, &[Cell::new(10, 10), Cell::new(11, 10)]));
        assert!(!route_is_free(&m, &[Cell::new(60, 10)]));
        assert!(!route_is_free(&m, &[Cell::new(500, 10)]));
    }
}
