//! Resumable per-run CSV results, and the encodings of cells and curves in one CSV field.

use std::collections::HashSet;
use std::fs::{File, OpenOptions};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use mapmae::planning::Cell;
use serde::de::DeserializeOwned;
use serde::Serialize;

use crate::studies::StudyError;

/// A row of a study's results CSV: one finished run.
pub trait RunRow: Serialize + DeserializeOwned + Clone {
    /// What identifies the run (map, run index, method...): a row with this key means the run
    /// is done and a restarted study skips it.
    fn key(&self) -> String;
}

/// An append-only CSV of finished runs. Each row is written and flushed as its run ends, so an
/// interrupted study loses at most the run in progress; reopening reads the rows back, drops a
/// last line cut off mid-write, and tells which runs to skip.
pub struct ResultsCsv<R: RunRow> {
    path: PathBuf,
    file: File,
    rows: Vec<R>,
    keys: HashSet<String>,
    header_written: bool,
}

impl<R: RunRow> ResultsCsv<R> {
    pub fn open(path: &Path) -> Result<Self, StudyError> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| StudyError::io(dir, e))?;
        }
        let mut file = OpenOptions::new()
            .create(true)
            .read(true)
            .append(true)
            .open(path)
            .map_err(|e| StudyError::io(path, e))?;
        let mut text = String::new();
        file.read_to_string(&mut text)
            .map_err(|e| StudyError::io(path, e))?;
        if !text.is_empty() && !text.ends_with('\n') {
            // A crash mid-row: keep everything up to the last complete line.
            let keep = text.rfind('\n').map_or(0, |i| i + 1);
            text.truncate(keep);
            file.set_len(keep as u64)
                .map_err(|e| StudyError::io(path, e))?;
        }
        let csv_err = |source| StudyError::Csv {
            path: path.to_path_buf(),
            source,
        };
        let mut rows: Vec<R> = Vec::new();
        let mut rdr = csv::Reader::from_reader(text.as_bytes());
        for rec in rdr.deserialize() {
            rows.push(rec.map_err(csv_err)?);
        }
        let keys = rows.iter().map(RunRow::key).collect();
        Ok(ResultsCsv {
            path: path.to_path_buf(),
            file,
            rows,
            keys,
            header_written: !text.is_empty(),
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn contains(&self, key: &str) -> bool {
        self.keys.contains(key)
    }

    pub fn rows(&self) -> &[R] {
        &self.rows
    }

    /// Writes one finished run (and the header first, in a new file) and flushes it to disk.
    pub fn append(&mut self, row: R) -> Result<(), StudyError> {
        let mut w = csv::WriterBuilder::new()
            .has_headers(!self.header_written)
            .from_writer(Vec::new());
        w.serialize(&row).map_err(|source| StudyError::Csv {
            path: self.path.clone(),
            source,
        })?;
        let bytes = w
            .into_inner()
            .map_err(|e| StudyError::Invalid(e.to_string()))?;
        self.file
            .write_all(&bytes)
            .and_then(|_| self.file.flush())
            .map_err(|e| StudyError::io(&self.path, e))?;
        self.header_written = true;
        self.keys.insert(row.key());
        self.rows.push(row);
        Ok(())
    }
}

/// Cells as `x,y;x,y;...` for one CSV field.
pub fn cells_to_field(cells: &[Cell]) -> String {
    cells
        .iter()
        .map(|c| format!("{},{}", c.x, c.y))
        .collect::<Vec<_>>()
        .join(";")
}

pub fn cells_from_field(s: &str) -> Result<Vec<Cell>, StudyError> {
    if s.is_empty() {
        return Ok(vec![]);
    }
    s.split(';')
        .map(|p| {
            let (x, y) = p
                .split_once(',')
                .ok_or_else(|| StudyError::invalid(format!("bad cell `{p}` in a CSV field")))?;
            let num = |t: &str| {
                t.trim()
                    .parse::<usize>()
                    .map_err(|_| StudyError::invalid(format!("bad cell `{p}` in a CSV field")))
            };
            Ok(Cell::new(num(x)?, num(y)?))
        })
        .collect()
}

/// Numbers as `a;b;c` (4 decimals) for one CSV field.
pub fn floats_to_field(v: &[f64]) -> String {
    v.iter()
        .map(|x| format!("{x:.4}"))
        .collect::<Vec<_>>()
        .join(";")
}

pub fn floats_from_field(s: &str) -> Result<Vec<f64>, StudyError> {
    if s.is_empty() {
        return Ok(vec![]);
    }
    s.split(';')
        .map(|t| {
            t.trim()
                .parse::<f64>()
                .map_err(|_| StudyError::invalid(format!("bad number `{t}` in a CSV field")))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    struct Row {
        map: String,
        run: usize,
        value: Option<f64>,
    }

    impl RunRow for Row {
        fn key(&self) -> String {
            format!("{}|{}", self.map, self.run)
        }
    }

    #[test]
    fn csv_resumes_and_drops_a_cut_off_last_line() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sub/r.csv");
        let mut csv = ResultsCsv::<Row>::open(&path).unwrap();
        assert!(csv.rows().is_empty());
        for (run, value) in [(0, Some(0.5)), (1, None)] {
            csv.append(Row {
                map: "a/b,c".into(), // a comma: must be quoted
                run,
                value,
            })
            .unwrap();
        }
        drop(csv);
        // Simulate a crash in the middle of a third row.
        let mut f = OpenOptions::new().append(true).open(&path).unwrap();
        f.write_all(b"\"a/b,c\",2,0.7").unwrap();
        drop(f);
        let mut csv = ResultsCsv::<Row>::open(&path).unwrap();
        assert_eq!(csv.rows().len(), 2);
        assert!(csv.contains("a/b,c|0") && csv.contains("a/b,c|1"));
        assert!(!csv.contains("a/b,c|2"));
        assert_eq!(csv.rows()[1].value, None);
        csv.append(Row {
            map: "x".into(),
            run: 2,
            value: Some(1.0),
        })
        .unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(text.lines().count(), 4, "{text}"); // one header, three rows
        assert_eq!(text.matches("map,run,value").count(), 1);
        // A file of another shape is refused, not silently misread.
        std::fs::write(&path, "other,columns\n1,2\n").unwrap();
        assert!(ResultsCsv::<Row>::open(&path).is_err());
    }

    #[test]
    fn fields_round_trip_and_bad_ones_are_errors() {
        let cells = vec![Cell::new(1, 2), Cell::new(30, 4)];
        assert_eq!(cells_from_field(&cells_to_field(&cells)).unwrap(), cells);
        assert!(cells_from_field("").unwrap().is_empty());
        assert!(cells_from_field("1;2").is_err());
        let v = floats_from_field(&floats_to_field(&[0.25, 1.0])).unwrap();
        assert_eq!(v, vec![0.25, 1.0]);
        assert!(floats_from_field("x").is_err());
    }
}
