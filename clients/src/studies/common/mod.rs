//! What the three studies share: where the maps come from and which of them a study uses
//! (`maps`), seeds derived from run identities, connected free space (`region`), the known
//! map as the API wants it (`requests`), resumable CSV output (`results`) bound to the model
//! that wrote it (`provenance`), progress bars and Markdown tables.

mod maps;
pub mod provenance;
mod region;
mod requests;
mod results;
mod stats;

pub use maps::{spread, MapSource};
pub use region::{free_connectivity, largest_free_region};
pub use requests::{decode_classes, decode_rgb, known_request, masked_request, reply_classes};
pub use results::{
    cells_from_field, cells_to_field, floats_from_field, floats_to_field, ResultsCsv, RunRow,
};
pub use stats::{bootstrap_mean_ci, format_p, paired, wilcoxon_signed_rank, Paired};

use std::path::Path;

use indicatif::{ProgressBar, ProgressStyle};

use super::StudyError;

/// FNV-1a over the parts, mixed with `base`: every run gets its own seed from its identity, so
/// a resumed or reordered study draws exactly the same starts.
pub fn derive_seed(base: u64, parts: &[&str]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325 ^ base.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    for p in parts {
        for b in p.bytes().chain(std::iter::once(0xff)) {
            h ^= b as u64;
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    }
    h
}

/// A progress bar on stderr; hidden when `quiet` (tests, pipes).
pub fn progress(total: usize, what: &str, quiet: bool) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(total as u64);
    if let Ok(style) = ProgressStyle::with_template(
        "{prefix} [{elapsed_precise}] {wide_bar} {pos}/{len} eta {eta} {msg}",
    ) {
        pb.set_style(style);
    }
    pb.set_prefix(what.to_string());
    pb
}

/// A GitHub-flavoured Markdown table.
pub fn markdown_table(headers: &[&str], rows: &[Vec<String>]) -> String {
    let mut s = format!("| {} |\n|", headers.join(" | "));
    for _ in headers {
        s.push_str("---|");
    }
    s.push('\n');
    for r in rows {
        s.push_str(&format!("| {} |\n", r.join(" | ")));
    }
    s
}

/// `mean ± std` (population std) with `digits` decimals, `-` for an empty sample.
pub fn mean_std(values: &[f64], digits: usize) -> String {
    match crate::scoring::summarize(values) {
        Ok(s) => format!("{:.*} ± {:.*}", digits, s.mean, digits, s.std),
        Err(_) => "-".into(),
    }
}

/// The kind of map a map id names: its first path segment (`r2v`, `slam`, `generated`).
pub fn source_of(map_id: &str) -> &str {
    map_id.split('/').next().unwrap_or(map_id)
}

/// A report over all rows, then, when the rows come from more than one kind of map, the same
/// report per kind (sorted by name), so a result is never only the pooled one.
pub fn per_source<T: Clone>(
    rows: &[T],
    map_id: impl Fn(&T) -> &str,
    render: impl Fn(&[T]) -> String,
) -> String {
    let mut sources: Vec<&str> = rows.iter().map(|r| source_of(map_id(r))).collect();
    sources.sort_unstable();
    sources.dedup();
    let maps = |rs: &[T]| {
        let mut ids: Vec<&str> = rs.iter().map(&map_id).collect();
        ids.sort_unstable();
        ids.dedup();
        ids.len()
    };
    let mut s = format!("### All maps ({} maps)\n\n{}", maps(rows), render(rows));
    if sources.len() > 1 {
        for src in sources {
            let subset: Vec<T> = rows
                .iter()
                .filter(|r| source_of(map_id(r)) == src)
                .cloned()
                .collect();
            s.push_str(&format!(
                "\n### Source `{src}` ({} maps)\n\n{}",
                maps(&subset),
                render(&subset)
            ));
        }
    }
    s
}

/// Writes a text file, creating its folder.
pub fn write_text(path: &Path, text: &str) -> Result<(), StudyError> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| StudyError::io(dir, e))?;
    }
    std::fs::write(path, text).map_err(|e| StudyError::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reports_are_split_by_source_when_there_are_several() {
        let rows = ["r2v/a", "r2v/b", "slam/x/y", "r2v/a"];
        let s = per_source(&rows, |r| r, |rs| format!("{} rows\n", rs.len()));
        assert_eq!(
            s,
            "### All maps (3 maps)\n\n4 rows\n\n### Source `r2v` (2 maps)\n\n3 rows\n\n\
             ### Source `slam` (1 maps)\n\n1 rows\n"
        );
        let one = per_source(&rows[..2], |r| r, |rs| format!("{}\n", rs.len()));
        assert_eq!(one, "### All maps (2 maps)\n\n2\n");
        assert_eq!(source_of("generated/5"), "generated");
    }

    #[test]
    fn seeds_depend_on_every_part() {
        let a = derive_seed(1, &["map", "0"]);
        assert_eq!(a, derive_seed(1, &["map", "0"]));
        assert_ne!(a, derive_seed(2, &["map", "0"]));
        assert_ne!(a, derive_seed(1, &["map", "1"]));
        assert_ne!(derive_seed(1, &["ab", "c"]), derive_seed(1, &["a", "bc"]));
    }

    #[test]
    fn tables_and_summaries_have_the_documented_shape() {
        assert_eq!(
            markdown_table(&["a", "b"], &[vec!["1".into(), "2".into()]]),
            "| a | b |\n|---|---|\n| 1 | 2 |\n"
        );
        assert_eq!(mean_std(&[1.0, 3.0], 1), "2.0 ± 1.0");
        assert_eq!(mean_std(&[], 1), "-");
    }
}
