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
//! Both move with `planning::advance` against the **true** map: a move into (or diagonally past)
//! a cell that is blocked in the truth stops the robot before it (a surprise), and it senses its
//! 48x48 footprint at the end of every step. A step is at most `max_step` moves; the default 32
//! is larger than the 24 px the robot sees ahead of itself, so the non-predictive robot is held
//! by its frontier rather than by the step length, which is the situation the comparison is
//! about. Runs end at the goal (success), when no path exists, or at the step cap.
//!
//! Pairs: on each map (among the maps whose free space is connected, the ones with the largest
//! free region), seeded starts in that
//! region and goals drawn among the cells whose geodesic distance from the start is at least
//! 70 % of the farthest one's (and at least `min_distance`): far apart, reachable in the truth.
//! Both methods run on the same pairs.

use std::collections::HashSet;
use std::path::PathBuf;

use crate::dataset::MapSample;
use crate::scoring::summarize;
use image::RgbImage;
use mapmae::grid::{Class, ClassMap};
use mapmae::planning::{
    advance, path_costs_from, sense, Cell, Costmap, CostmapParams, KnownMap, MoveRule, StopReason,
    UnknownPolicy,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::common::{
    cells_from_field, cells_to_field, derive_seed, free_connectivity, known_request,
    largest_free_region, markdown_table, mean_std, progress, reply_classes, write_text, ResultsCsv,
    RunRow,
};
use super::plan_api::{self, NavigateBody};
use super::plot::{save_png, Canvas, BLACK, WHITE};
use super::StudyError;
use crate::api::MapmaeClient;

pub const PREDICTIVE: &str = "predictive";
pub const NON_PREDICTIVE: &str = "non_predictive";

#[derive(Debug, Clone)]
pub struct NavConfig {
    /// Maps used: the ones with the largest free region.
    pub maps: usize,
    /// Start-goal pairs in all, spread over the maps.
    pub pairs: usize,
    pub max_step: usize,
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
            max_step: 32,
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

/// A start, a goal and the length of the shortest route between them in the truth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pair {
    pub start: Cell,
    pub goal: Cell,
    pub optimal: f64,
}

/// The `n` maps with the largest connected free region (ties by id).
pub fn largest_maps(maps: &[MapSample], n: usize) -> Vec<MapSample> {
    let mut sized: Vec<(usize, &MapSample)> = maps
        .iter()
        .map(|m| (largest_free_region(&m.map).len(), m))
        .collect();
    sized.sort_by(|a, b| b.0.cmp(&a.0).then_with(|| a.1.id.cmp(&b.1.id)));
    sized.into_iter().take(n).map(|(_, m)| m.clone()).collect()
}

/// A far-apart pair (see the module docs), deterministic for `seed`.
pub fn pick_pair(truth: &ClassMap, seed: u64, min_distance: f64) -> Result<Pair, StudyError> {
    let region = largest_free_region(truth);
    if region.len() < 2 {
        return Err(StudyError::invalid(
            "the map has no free region to navigate",
        ));
    }
    let costmap = Costmap::from_observed(
        truth,
        &CostmapParams {
            inflation_radius: 0.0,
            ..CostmapParams::default()
        },
    )?;
    let w = truth.width;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for _ in 0..64 {
        let start = region[rng.random_range(0..region.len())];
        // Free cells cost nothing extra without inflation, so path costs are lengths.
        let len = path_costs_from(&costmap, start)?;
        let at = |c: &Cell| len[c.y * w + c.x];
        let far = region
            .iter()
            .map(at)
            .filter(|d| d.is_finite())
            .fold(0.0, f64::max);
        let bar = (0.7 * far).max(min_distance);
        let goals: Vec<Cell> = region
            .iter()
            .copied()
            .filter(|c| at(c).is_finite() && at(c) >= bar)
            .collect();
        if !goals.is_empty() {
            let goal = goals[rng.random_range(0..goals.len())];
            return Ok(Pair {
                start,
                goal,
                optimal: at(&goal),
            });
        }
    }
    Err(StudyError::invalid(format!(
        "no start-goal pair at least {min_distance} px apart"
    )))
}

/// One navigation run.
#[derive(Debug, Clone, PartialEq)]
pub struct NavOutcome {
    pub reached: bool,
    /// goal | no_path | cap
    pub end: &'static str,
    pub steps: usize,
    /// Pixels travelled (1 per straight move, sqrt 2 per diagonal).
    pub distance: f64,
    /// Steps that ended before a cell that was blocked in the truth.
    pub surprises: usize,
    /// Predictive steps planned without the prediction because it left no route to the goal.
    pub fallbacks: usize,
    /// Position after each step, the start first.
    pub waypoints: Vec<Cell>,
    /// Every cell travelled through, the start first.
    pub route: Vec<Cell>,
}

fn move_len(a: Cell, b: Cell) -> f64 {
    if a.x != b.x && a.y != b.y {
        std::f64::consts::SQRT_2
    } else {
        1.0
    }
}

/// Drives one robot from `start` to `goal` over the API (module docs give the rules).
pub async fn run_one(
    client: &MapmaeClient,
    truth: &ClassMap,
    pair: Pair,
    predictive: bool,
    cfg: &NavConfig,
) -> Result<NavOutcome, StudyError> {
    let mut known = KnownMap::unknown(truth.width, truth.height);
    sense(truth, &mut known, pair.start, cfg.footprint)?;
    let rule = if predictive {
        MoveRule::TrustPath
    } else {
        MoveRule::ObservedOnly
    };
    let mut pos = pair.start;
    let mut out = NavOutcome {
        reached: false,
        end: "cap",
        steps: 0,
        distance: 0.0,
        surprises: 0,
        fallbacks: 0,
        waypoints: vec![pos],
        route: vec![pos],
    };
    while pos != pair.goal && out.steps < cfg.max_steps {
        let map = known_request(&known)?;
        let request = |predict: bool| NavigateBody {
            map: map.clone(),
            robot: pos,
            goal: pair.goal,
            prediction: Some(predict),
            unknown_policy: Some(if predict {
                UnknownPolicy::Predicted
            } else {
                UnknownPolicy::Free
            }),
            costmap: None,
            max_step: Some(cfg.max_step),
            include_prediction: false,
            include_costmap: false,
        };
        let mut rule = rule;
        let reply = match plan_api::navigate(client, &request(predictive)).await {
            Ok(r) => r,
            Err(e) if predictive && plan_api::is_no_path(&e) => {
                // The prediction walls the goal off (a door predicted shut, say): plan this
                // step like the optimistic robot and trust only what has been observed.
                out.fallbacks += 1;
                rule = MoveRule::ObservedOnly;
                match plan_api::navigate(client, &request(false)).await {
                    Ok(r) => r,
                    Err(e) if plan_api::is_no_path(&e) => {
                        out.end = "no_path";
                        break;
                    }
                    Err(e) => return Err(e.into()),
                }
            }
            Err(e) if plan_api::is_no_path(&e) => {
                out.end = "no_path";
                break;
            }
            Err(e) => return Err(e.into()),
        };
        let leg = reply
            .path
            .get(..=reply.waypoint_index)
            .filter(|l| l.first() == Some(&pos))
            .ok_or_else(|| StudyError::Reply {
                endpoint: "/v1/plan/navigate",
                detail: format!(
                    "path of {} cells from {:?} with waypoint index {} does not start at the robot {pos}",
                    reply.path.len(),
                    reply.path.first(),
                    reply.waypoint_index
                ),
            })?;
        let step = advance(
            truth,
            &mut known,
            pos,
            leg,
            cfg.max_step,
            cfg.footprint,
            rule,
        )?;
        for m in leg[..=step.moved].windows(2) {
            out.distance += move_len(m[0], m[1]);
            out.route.push(m[1]);
        }
        if matches!(step.stop, StopReason::Blocked { .. }) {
            out.surprises += 1;
        }
        pos = step.position;
        out.steps += 1;
        out.waypoints.push(pos);
    }
    if pos == pair.goal {
        out.reached = true;
        out.end = "goal";
    }
    Ok(out)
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

/// Per-method table, then the paired comparison over the pairs both methods solved.
pub fn markdown(rows: &[NavRow]) -> String {
    let mut table = Vec::new();
    for method in [PREDICTIVE, NON_PREDICTIVE] {
        let rs: Vec<&NavRow> = rows.iter().filter(|r| r.method == method).collect();
        let ok: Vec<&NavRow> = rs.iter().copied().filter(|r| r.reached).collect();
        let steps: Vec<f64> = ok.iter().map(|r| r.steps as f64).collect();
        let dist: Vec<f64> = ok.iter().map(|r| r.distance).collect();
        let ratio: Vec<f64> = ok
            .iter()
            .filter(|r| r.optimal_length > 0.0)
            .map(|r| r.distance / r.optimal_length)
            .collect();
        let surprises: Vec<f64> = rs.iter().map(|r| r.surprises as f64).collect();
        let fallbacks: Vec<f64> = rs.iter().map(|r| r.fallbacks as f64).collect();
        table.push(vec![
            if method == PREDICTIVE {
                "Predictive (unknown = predicted)".to_string()
            } else {
                "Non-predictive (unknown = free)".to_string()
            },
            rs.len().to_string(),
            format!(
                "{}/{} ({:.0} %)",
                ok.len(),
                rs.len(),
                100.0 * ok.len() as f64 / rs.len().max(1) as f64
            ),
            mean_std(&steps, 1),
            mean_std(&dist, 1),
            mean_std(&ratio, 2),
            mean_std(&surprises, 2),
            mean_std(&fallbacks, 2),
        ]);
    }
    let mut s = String::from("Per method (steps and lengths over the successful runs):\n\n");
    s.push_str(&markdown_table(
        &[
            "Method",
            "Pairs",
            "Success",
            "Steps",
            "Path length (px)",
            "Length / shortest",
            "Surprises per run",
            "Fallback steps per run",
        ],
        &table,
    ));
    // Paired: pairs solved by both.
    let mut both = Vec::new();
    for p in rows.iter().filter(|r| r.method == PREDICTIVE && r.reached) {
        if let Some(n) = rows.iter().find(|r| {
            r.method == NON_PREDICTIVE && r.reached && r.map_id == p.map_id && r.pair == p.pair
        }) {
            both.push((p.steps as f64, n.steps as f64, p.distance, n.distance));
        }
    }
    if both.is_empty() {
        s.push_str("\nNo pair was solved by both methods.\n");
        return s;
    }
    let sp: Vec<f64> = both.iter().map(|b| b.0).collect();
    let sn: Vec<f64> = both.iter().map(|b| b.1).collect();
    let fewer = both.iter().filter(|b| b.0 < b.1).count();
    let equal = both.iter().filter(|b| b.0 == b.1).count();
    let (mp, mn) = (
        summarize(&sp).map(|x| x.mean).unwrap_or(f64::NAN),
        summarize(&sn).map(|x| x.mean).unwrap_or(f64::NAN),
    );
    s.push_str(&format!(
        "\nPaired over the {} pairs both methods solved: predictive {} steps, non-predictive {} \
         steps ({:+.0} %); predictive needed fewer steps on {fewer}, as many on {equal}, more on {}.\n",
        both.len(),
        mean_std(&sp, 1),
        mean_std(&sn, 1),
        100.0 * (mp - mn) / mn,
        both.len() - fewer - equal
    ));
    s
}

/// Draws `route` (and a dot per step end) on a map panel scaled `s` times.
fn draw_route(
    cv: &mut Canvas,
    ox: i64,
    oy: i64,
    s: usize,
    route: &[Cell],
    ends: &[Cell],
    c: [u8; 3],
) {
    let p = |cell: &Cell| -> (i64, i64) {
        (
            ox + (cell.x * s + s / 2) as i64,
            oy + (cell.y * s + s / 2) as i64,
        )
    };
    for seg in route.windows(2) {
        let (a, b) = (p(&seg[0]), p(&seg[1]));
        cv.line(a.0, a.1, b.0, b.1, c, 2);
    }
    for e in ends {
        let q = p(e);
        cv.rect(q.0 - 2, q.1 - 2, 5, 5, c);
    }
}

const START_COLOUR: [u8; 3] = [255, 230, 0];
const GOAL_COLOUR: [u8; 3] = [255, 0, 255];

/// One figure row per example: the prediction the robot had at its start (predicted pixels
/// lightened) and the truth, each with both routes.
fn example_figure(
    examples: &[(ClassMap, RgbImage, Vec<bool>, &NavRow, &NavRow)],
) -> Result<RgbImage, StudyError> {
    let s = 2usize;
    let side = 224 * s;
    let (gap, head) = (10usize, 34usize);
    let w = 2 * side + 3 * gap;
    let h = examples.len() * (side + head + gap) + gap;
    let mut cv = Canvas::new(w, h, WHITE);
    for (i, (truth, pred, known, p, n)) in examples.iter().enumerate() {
        let top = (i * (side + head + gap) + gap) as i64;
        cv.text(
            gap as i64,
            top,
            &format!(
                "{}  WHITE: PREDICTIVE {} STEPS  BLACK: NON-PREDICTIVE {} STEPS",
                p.map_id.to_uppercase(),
                p.steps,
                n.steps
            ),
            1,
            BLACK,
        );
        cv.text(
            gap as i64,
            top + 12,
            "LEFT: PREDICTED CLASSES AT THE START (LIGHT = PREDICTED)",
            1,
            BLACK,
        );
        cv.text(
            (2 * gap + side) as i64,
            top + 12,
            "RIGHT: TRUE MAP",
            1,
            BLACK,
        );
        let mut shown = pred.clone();
        for (px, &k) in shown.pixels_mut().zip(known) {
            if !k {
                for ch in px.0.iter_mut() {
                    *ch = ((*ch as u16 + 255 * 2) / 3) as u8;
                }
            }
        }
        let y = top + head as i64 - 8;
        let xs = [gap as i64, (2 * gap + side) as i64];
        cv.blit(&shown, xs[0], y, s);
        cv.blit(&truth.to_rgb(), xs[1], y, s);
        for &x in &xs {
            for (row, colour) in [(*n, BLACK), (*p, WHITE)] {
                let route = cells_from_field(&row.route)?;
                let ends = cells_from_field(&row.waypoints)?;
                draw_route(&mut cv, x, y, s, &route, &ends, colour);
            }
            for (field, colour) in [(&p.start, START_COLOUR), (&p.goal, GOAL_COLOUR)] {
                if let Some(c) = cells_from_field(field)?.first() {
                    cv.rect(
                        x + (c.x * s) as i64 - 5,
                        y + (c.y * s) as i64 - 5,
                        11,
                        11,
                        BLACK,
                    );
                    cv.rect(
                        x + (c.x * s) as i64 - 4,
                        y + (c.y * s) as i64 - 4,
                        9,
                        9,
                        colour,
                    );
                }
            }
        }
    }
    Ok(cv.into_image())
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
    if cfg.maps == 0 || cfg.pairs == 0 || cfg.max_step == 0 {
        return Err(StudyError::invalid(
            "need maps, pairs and max_step of at least 1",
        ));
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
    let csv_path = cfg.out_dir.join("navigate.csv");
    let mut csv = ResultsCsv::<NavRow>::open(&csv_path)?;
    let pb = progress(2 * cfg.pairs, "navigate", cfg.quiet);
    let mut wanted = HashSet::new();
    let mut ran = 0;
    let mut order = Vec::new();
    for (i, m) in chosen.iter().enumerate() {
        let count = cfg.pairs / chosen.len() + usize::from(i < cfg.pairs % chosen.len());
        for j in 0..count {
            let pair = pick_pair(
                &m.map,
                derive_seed(cfg.seed, &[&m.id, "pair", &j.to_string()]),
                cfg.min_distance,
            )?;
            order.push((m, j, pair));
            for (method, predictive) in [(PREDICTIVE, true), (NON_PREDICTIVE, false)] {
                let key = run_key(&m.id, j, method);
                wanted.insert(key.clone());
                if csv.contains(&key) {
                    pb.inc(1);
                    continue;
                }
                pb.set_message(format!("{} pair {j} {method}", m.id));
                let o = run_one(client, &m.map, pair, predictive, cfg).await?;
                csv.append(NavRow {
                    map_id: m.id.clone(),
                    pair: j,
                    method: method.into(),
                    start: cells_to_field(&[pair.start]),
                    goal: cells_to_field(&[pair.goal]),
                    optimal_length: pair.optimal,
                    reached: o.reached,
                    end: o.end.into(),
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
        }
    }
    pb.finish_and_clear();
    let rows: Vec<NavRow> = csv
        .rows()
        .iter()
        .filter(|r| wanted.contains(&r.key()))
        .cloned()
        .collect();
    let md = markdown(&rows);
    write_text(&cfg.out_dir.join("navigate.md"), &md)?;
    // Example figure: the first pair of each map, with the prediction the robot started from.
    let mut examples = Vec::new();
    for (m, j, pair) in order.iter().filter(|o| o.1 == 0).take(cfg.examples) {
        let find = |method: &str| rows.iter().find(|r| r.key() == run_key(&m.id, *j, method));
        let (Some(p), Some(n)) = (find(PREDICTIVE), find(NON_PREDICTIVE)) else {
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
        save_png(&example_figure(&examples)?, &path)?;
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

    fn corridor_world() -> ClassMap {
        let mut m = ClassMap::filled(120, 60, Class::Outside);
        for y in 5..55 {
            for x in 5..115 {
                m.set(x, y, Class::Free);
            }
        }
        // A wall with a gap at the bottom.
        for y in 5..45 {
            m.set(60, y, Class::Occupied);
        }
        m
    }

    #[test]
    fn pairs_are_far_apart_reachable_and_seeded() {
        let m = corridor_world();
        for seed in 0..10 {
            let p = pick_pair(&m, seed, 40.0).unwrap();
            assert_eq!(p, pick_pair(&m, seed, 40.0).unwrap());
            assert_eq!(m.get(p.start.x, p.start.y), Class::Free);
            assert_eq!(m.get(p.goal.x, p.goal.y), Class::Free);
            // Geodesic length is at least the straight-line distance, and at least the bar.
            assert!(p.optimal + 1e-9 >= p.start.dist(p.goal), "{p:?}");
            assert!(p.optimal >= 40.0);
        }
        assert!(pick_pair(&m, 0, 1e6).is_err());
        assert!(pick_pair(&ClassMap::filled(9, 9, Class::Occupied), 0, 1.0).is_err());
    }

    #[test]
    fn largest_maps_rank_by_free_region() {
        let sample = |id: &str, free: usize| {
            let mut m = ClassMap::filled(20, 20, Class::Occupied);
            for i in 0..free {
                m.set(i % 20, i / 20, Class::Free);
            }
            MapSample {
                id: id.into(),
                source: crate::dataset::Source::Generated,
                building: id.into(),
                licence: crate::dataset::Licence::Generated,
                map: m,
            }
        };
        let maps = [sample("a", 40), sample("b", 200), sample("c", 100)];
        let ids: Vec<String> = largest_maps(&maps, 2).into_iter().map(|m| m.id).collect();
        assert_eq!(ids, ["b", "c"]);
    }

    fn nav_row(method: &str, pair: usize, reached: bool, steps: usize, dist: f64) -> NavRow {
        NavRow {
            map_id: "m".into(),
            pair,
            method: method.into(),
            start: "1,1".into(),
            goal: "9,9".into(),
            optimal_length: 10.0,
            reached,
            end: if reached { "goal" } else { "cap" }.into(),
            steps,
            distance: dist,
            surprises: 1,
            fallbacks: 0,
            waypoints: String::new(),
            route: String::new(),
        }
    }

    #[test]
    fn table_reports_success_steps_and_the_paired_comparison() {
        let rows = vec![
            nav_row(PREDICTIVE, 0, true, 4, 12.0),
            nav_row(NON_PREDICTIVE, 0, true, 8, 16.0),
            nav_row(PREDICTIVE, 1, true, 6, 10.0),
            nav_row(NON_PREDICTIVE, 1, false, 150, 90.0),
        ];
        let md = markdown(&rows);
        assert!(
            md.contains("| 2/2 (100 %) | 5.0 ± 1.0 | 11.0 ± 1.0 | 1.10 ± 0.10"),
            "{md}"
        );
        assert!(md.contains("| 1/2 (50 %) | 8.0 ± 0.0 |"), "{md}");
        assert!(md.contains("Paired over the 1 pairs"), "{md}");
        assert!(md.contains("(-50 %)"), "{md}");
        assert!(
            md.contains("fewer steps on 1, as many on 0, more on 0"),
            "{md}"
        );
    }

    #[test]
    fn routes_through_walls_are_caught() {
        let m = corridor_world();
        assert!(route_is_free(&m, &[Cell::new(10, 10), Cell::new(11, 10)]));
        assert!(!route_is_free(&m, &[Cell::new(60, 10)]));
        assert!(!route_is_free(&m, &[Cell::new(500, 10)]));
    }
}
