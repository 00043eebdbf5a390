//! The exploration study's summary tables and figures.

use std::path::PathBuf;

use mapmae::planning::{ExploreAlgorithm, Motion};

use super::{ExploreConfig, ExploreRow, Strategy};
use crate::scoring::summarize;
use crate::studies::common::{
    derive_seed, floats_from_field, format_p, markdown_table, mean_std, paired, source_of,
};
use crate::studies::plot::{histogram_panels, line_chart, save_png, HistPanel, Series, SERIES};
use crate::studies::StudyError;

fn target_table(
    rows: &[ExploreRow],
    strategies: &[Strategy],
    at: impl Fn(&ExploreRow) -> (Option<f64>, Option<usize>),
) -> String {
    let mut table = Vec::new();
    for &a in strategies {
        let rs: Vec<&ExploreRow> = rows.iter().filter(|r| r.algorithm == a.name()).collect();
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
            a.label(),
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

/// The summary tables: per strategy, the coverage (and steps) at which the accuracy first
/// reached the target, over the runs that reached it, plus how the other runs ended; first
/// over all pixels, then over the building only; then the paired comparisons (bootstrap
/// intervals seeded from `seed`).
pub fn markdown(rows: &[ExploreRow], strategies: &[Strategy], target: f64, seed: u64) -> String {
    let pct = target * 100.0;
    let mut s = format!(
        "Coverage at which the predicted map first reaches {pct:.0} % pixel accuracy over all \
         pixels (lower is better), over the runs that reached it:\n\n"
    );
    s.push_str(&target_table(rows, strategies, |r| {
        (r.coverage_at_target, r.steps_at_target)
    }));
    s.push_str(
        "\nThe same with the accuracy taken over the building only (non-outside pixels):\n\n",
    );
    s.push_str(&target_table(rows, strategies, |r| {
        (r.coverage_at_target_inside, r.steps_at_target_inside)
    }));
    s.push_str(&paired_table(rows, strategies, seed));
    s
}

/// Each strategy against Lawnmower, and each KMeans-U2 reading against KMeans-U, paired by
/// (map, run) over the runs where both reached the target over all pixels.
fn paired_table(rows: &[ExploreRow], strategies: &[Strategy], seed: u64) -> String {
    let find = |a: Strategy| strategies.iter().copied().find(|s| *s == a);
    let base_lm = find(Strategy::plain(ExploreAlgorithm::Lawnmower));
    let base_u = find(Strategy::plain(ExploreAlgorithm::KMeansU));
    let mut pairs = Vec::new();
    for &st in strategies {
        for base in [base_lm, base_u].into_iter().flatten() {
            let wanted = base.algorithm == ExploreAlgorithm::Lawnmower
                || st.algorithm == ExploreAlgorithm::KMeansU2;
            if st != base && wanted {
                pairs.push((st, base));
            }
        }
    }
    let mut table = Vec::new();
    for (st, base) in pairs {
        let mut a = Vec::new();
        let mut b = Vec::new();
        for r in rows.iter().filter(|r| r.algorithm == st.name()) {
            let other = rows
                .iter()
                .find(|o| o.algorithm == base.name() && o.map_id == r.map_id && o.run == r.run);
            if let (Some(x), Some(y)) = (
                r.coverage_at_target,
                other.and_then(|o| o.coverage_at_target),
            ) {
                a.push(x);
                b.push(y);
            }
        }
        let cmp = paired(
            &a,
            &b,
            derive_seed(seed, &["explore", &st.name(), &base.name()]),
        );
        table.push(match cmp {
            Some(c) => vec![
                format!("{} - {}", st.label(), base.label()),
                c.n.to_string(),
                mean_std(&a, 3),
                mean_std(&b, 3),
                format!("{:+.3} ({:+.3} to {:+.3})", c.mean_diff, c.ci.0, c.ci.1),
                c.p_value.map_or("-".into(), format_p),
            ],
            None => vec![
                format!("{} - {}", st.label(), base.label()),
                "0".into(),
                "-".into(),
                "-".into(),
                "-".into(),
                "-".into(),
            ],
        });
    }
    if table.is_empty() {
        return String::new();
    }
    let mut s = String::from(
        "\nPaired by map and start set over the runs where both reached the target over all \
         pixels (coverage at the target; 95 % bootstrap interval of the mean difference; \
         two-sided Wilcoxon signed-rank p):\n\n",
    );
    s.push_str(&markdown_table(
        &[
            "Comparison",
            "Runs",
            "Coverage",
            "Baseline coverage",
            "Mean difference (95 % CI)",
            "Wilcoxon p",
        ],
        &table,
    ));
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

/// Writes the histogram of coverage-to-target per algorithm over all pixels
/// (`explore_hist.png`) and over the building (`explore_hist_inside.png`), and the mean
/// accuracy-vs-coverage curves (`explore_curves.png`); returns their paths.
pub(super) fn write_figures(
    rows: &[ExploreRow],
    cfg: &ExploreConfig,
) -> Result<Vec<PathBuf>, StudyError> {
    let mut figures = Vec::new();
    // Pooled, then per kind of map when there are several (`explore_hist_r2v.png`, ...).
    let mut sources: Vec<&str> = rows.iter().map(|r| source_of(&r.map_id)).collect();
    sources.sort_unstable();
    sources.dedup();
    let mut groups: Vec<(String, String, Vec<&ExploreRow>)> =
        vec![(String::new(), String::new(), rows.iter().collect())];
    if sources.len() > 1 {
        for src in sources {
            let subset = rows
                .iter()
                .filter(|r| source_of(&r.map_id) == src)
                .collect();
            groups.push((
                format!("_{src}"),
                format!(", {}", src.to_uppercase()),
                subset,
            ));
        }
    }
    for ((file, what, inside), (suffix, title, rows)) in [
        ("explore_hist", "ALL PIXELS", false),
        ("explore_hist_inside", "BUILDING ONLY", true),
    ]
    .iter()
    .flat_map(|f| groups.iter().map(move |g| (f, g)))
    {
        let panels: Vec<HistPanel> = cfg
            .strategies()
            .iter()
            .enumerate()
            .map(|(i, &a)| HistPanel {
                label: a.label(),
                values: rows
                    .iter()
                    .filter(|r| r.algorithm == a.name())
                    .filter_map(|r| {
                        if *inside {
                            r.coverage_at_target_inside
                        } else {
                            r.coverage_at_target
                        }
                    })
                    .collect(),
                colour: SERIES[i % SERIES.len()],
            })
            .collect();
        let path = cfg.out_dir.join(format!("{file}{suffix}.png"));
        save_png(
            &histogram_panels(
                &format!(
                    "COVERAGE AT {:.0}% ACCURACY ({what}{title})",
                    cfg.sim.target * 100.0
                ),
                match cfg.sim.motion {
                    Motion::Aerial => "COVERAGE (FRACTION OF THE MAP OBSERVED)",
                    Motion::Ground => "COVERAGE (FRACTION OF NON-OUTSIDE PIXELS OBSERVED)",
                },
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
        .strategies()
        .iter()
        .enumerate()
        .map(|(i, &a)| {
            let rs: Vec<&ExploreRow> = rows.iter().filter(|r| r.algorithm == a.name()).collect();
            Series {
                label: a.label(),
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
            Some(cfg.sim.target),
        ),
        &curves,
    )?;
    figures.push(curves);
    Ok(figures)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::studies::explore::ALGORITHMS;

    fn plain(n: usize) -> Vec<Strategy> {
        ALGORITHMS[..n]
            .iter()
            .map(|&a| Strategy::plain(a))
            .collect()
    }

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
    fn table_summarises_reached_runs_and_counts_the_rest() {
        let rows = vec![
            row("lawnmower", Some(0.8), "target", ("", "")),
            row("lawnmower", Some(0.6), "target", ("", "")),
            row("lawnmower", None, "cap", ("", "")),
            row("kmeans_u", None, "done", ("", "")),
        ];
        let md = markdown(&rows, &plain(2), 0.95, 0);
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
    fn strategies_are_paired_with_lawnmower_and_kmeans_u_by_map_and_run() {
        let at = |alg: &str, run: usize, cov: Option<f64>| ExploreRow {
            run,
            ..row(alg, cov, "target", ("", ""))
        };
        let rows = vec![
            at("lawnmower", 0, Some(0.8)),
            at("lawnmower", 1, Some(0.95)),
            at("lawnmower", 2, None),
            at("kmeans_u", 0, Some(0.6)),
            at("kmeans_u", 1, Some(0.7)),
            at("kmeans_u", 2, Some(0.5)),
            at("kmeans_u2", 0, Some(0.5)),
        ];
        let strategies = [
            Strategy::plain(ExploreAlgorithm::Lawnmower),
            Strategy::plain(ExploreAlgorithm::KMeansU),
            Strategy::plain(ExploreAlgorithm::KMeansU2),
        ];
        let md = markdown(&rows, &strategies, 0.95, 0);
        // Run 2 has no Lawnmower result, so 2 pairs: -0.2 and -0.25.
        assert!(
            md.contains("| KMeans-U - Lawnmower | 2 | 0.650 ± 0.050 | 0.875 ± 0.075 | -0.225 (-0.250 to -0.200) | 0.5000 |"),
            "{md}"
        );
        assert!(
            md.contains("| KMeans-U2 (weighted) - Lawnmower | 1 |"),
            "{md}"
        );
        assert!(
            md.contains(
                "| KMeans-U2 (weighted) - KMeans-U | 1 | 0.500 ± 0.000 | 0.600 ± 0.000 | -0.100"
            ),
            "{md}"
        );
        assert!(!md.contains("| KMeans-U - KMeans-U |"), "{md}");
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
