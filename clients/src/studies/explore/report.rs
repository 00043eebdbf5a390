//! The exploration study's summary tables and figures.

use std::path::PathBuf;

use mapmae::planning::ExploreAlgorithm;

use super::{api_name, paper_name, ExploreConfig, ExploreRow};
use crate::scoring::summarize;
use crate::studies::common::{floats_from_field, markdown_table};
use crate::studies::plot::{histogram_panels, line_chart, save_png, HistPanel, Series, SERIES};
use crate::studies::StudyError;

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

/// Writes the histogram of coverage-to-target per algorithm over all pixels
/// (`explore_hist.png`) and over the building (`explore_hist_inside.png`), and the mean
/// accuracy-vs-coverage curves (`explore_curves.png`); returns their paths.
pub(super) fn write_figures(
    rows: &[ExploreRow],
    cfg: &ExploreConfig,
) -> Result<Vec<PathBuf>, StudyError> {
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
                &format!(
                    "COVERAGE AT {:.0}% ACCURACY ({what})",
                    cfg.sim.target * 100.0
                ),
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
