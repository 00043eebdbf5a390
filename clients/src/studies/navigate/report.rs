//! The navigation study's summary table and example figure.

use image::RgbImage;
use mapmae::grid::ClassMap;
use mapmae::planning::Cell;

use super::{horizon_of, NavRow, NON_PREDICTIVE};
use crate::scoring::summarize;
use crate::studies::common::{
    cells_from_field, derive_seed, format_p, markdown_table, mean_std, paired,
};
use crate::studies::plot::{Canvas, BLACK, WHITE};
use crate::studies::StudyError;

/// The methods present in `rows`: predictive ones from the narrowest horizon to `all`, then the
/// non-predictive one.
fn methods(rows: &[NavRow]) -> Vec<String> {
    let mut m: Vec<String> = rows.iter().map(|r| r.method.clone()).collect();
    m.sort_by_key(|name| match horizon_of(name) {
        Some(mapmae::planning::Horizon::FovRings(k)) => (0, k),
        Some(mapmae::planning::Horizon::All) => (1, 0),
        None => (2, 0),
    });
    m.dedup();
    m
}

fn label(method: &str) -> String {
    match horizon_of(method) {
        Some(mapmae::planning::Horizon::FovRings(k)) => {
            format!(
                "Predictive, horizon {k} ring{}",
                if k == 1 { "" } else { "s" }
            )
        }
        Some(mapmae::planning::Horizon::All) => "Predictive, horizon all".into(),
        None if method == NON_PREDICTIVE => "Non-predictive (unknown = free)".into(),
        None => method.into(),
    }
}

/// Per-method table, then each predictive method paired with the non-predictive one over the
/// pairs both solved: the mean step difference with its bootstrap 95 % interval (seeded from
/// `seed`) and the Wilcoxon signed-rank p-value.
pub fn markdown(rows: &[NavRow], seed: u64) -> String {
    let mut table = Vec::new();
    let all = methods(rows);
    for method in &all {
        let rs: Vec<&NavRow> = rows.iter().filter(|r| &r.method == method).collect();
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
            label(method),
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
    let mut paired_rows = Vec::new();
    for method in all.iter().filter(|m| horizon_of(m).is_some()) {
        let mut both = Vec::new();
        for p in rows.iter().filter(|r| &r.method == method && r.reached) {
            if let Some(n) = rows.iter().find(|r| {
                r.method == NON_PREDICTIVE && r.reached && r.map_id == p.map_id && r.pair == p.pair
            }) {
                both.push((p.steps as f64, n.steps as f64));
            }
        }
        let sp: Vec<f64> = both.iter().map(|b| b.0).collect();
        let sn: Vec<f64> = both.iter().map(|b| b.1).collect();
        let Some(cmp) = paired(&sp, &sn, derive_seed(seed, &["navigate", method])) else {
            paired_rows.push(vec![
                label(method),
                "0".into(),
                "-".into(),
                "-".into(),
                "-".into(),
                "-".into(),
                "-".into(),
                "-".into(),
            ]);
            continue;
        };
        let mean_of = |v: &[f64]| summarize(v).map(|x| x.mean).unwrap_or(f64::NAN);
        let mn = mean_of(&sn);
        let fewer = both.iter().filter(|b| b.0 < b.1).count();
        let equal = both.iter().filter(|b| b.0 == b.1).count();
        paired_rows.push(vec![
            label(method),
            cmp.n.to_string(),
            mean_std(&sp, 1),
            mean_std(&sn, 1),
            format!("{:+.0} %", 100.0 * cmp.mean_diff / mn),
            format!(
                "{:+.2} ({:+.2} to {:+.2})",
                cmp.mean_diff, cmp.ci.0, cmp.ci.1
            ),
            cmp.p_value.map_or("-".into(), format_p),
            format!("{fewer} / {equal} / {}", cmp.n - fewer - equal),
        ]);
    }
    if !paired_rows.is_empty() {
        s.push_str(
            "\nPaired with the non-predictive robot over the pairs both solved (steps; 95 % \
             bootstrap interval of the mean difference; two-sided Wilcoxon signed-rank p):\n\n",
        );
        s.push_str(&markdown_table(
            &[
                "Method",
                "Pairs",
                "Predictive steps",
                "Non-predictive steps",
                "Change",
                "Mean difference (95 % CI)",
                "Wilcoxon p",
                "Fewer / equal / more",
            ],
            &paired_rows,
        ));
    }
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
pub(super) fn example_figure(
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

#[cfg(test)]
mod tests {
    use super::*;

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
            nav_row("predictive_k3", 0, true, 4, 12.0),
            nav_row(NON_PREDICTIVE, 0, true, 8, 16.0),
            nav_row("predictive_k3", 1, true, 6, 10.0),
            nav_row(NON_PREDICTIVE, 1, false, 150, 90.0),
            nav_row("predictive_all", 0, true, 8, 16.0),
        ];
        let md = markdown(&rows, 0);
        assert!(
            md.contains("| 2/2 (100 %) | 5.0 ± 1.0 | 11.0 ± 1.0 | 1.10 ± 0.10"),
            "{md}"
        );
        assert!(md.contains("| 1/2 (50 %) | 8.0 ± 0.0 |"), "{md}");
        // One pair solved by both: -4 steps, -50 %, a degenerate interval, p = 1 (n = 1).
        assert!(
            md.contains("| Predictive, horizon 3 rings | 1 | 4.0 ± 0.0 | 8.0 ± 0.0 | -50 % | -4.00 (-4.00 to -4.00) | 1.0000 | 1 / 0 / 0 |"),
            "{md}"
        );
        // Rows sorted narrowest horizon first, non-predictive last; equal steps give no p.
        let k3 = md.find("| Predictive, horizon 3 rings | 2 |").unwrap();
        let all = md.find("| Predictive, horizon all | 1 |").unwrap();
        let non = md.find("| Non-predictive").unwrap();
        assert!(k3 < all && all < non, "{md}");
        assert!(
            md.contains("| +0 % | +0.00 (+0.00 to +0.00) | - | 0 / 1 / 0 |"),
            "{md}"
        );
    }
}
