//! `slam-maps/MANIFEST.csv`: what each map folder is (a robot's SLAM run, a drawn plan, a
//! simulated map, or both a scan and a plan) and under which licence, and whether weights may
//! be trained on it. The loader reads these facts from the manifest, never from folder names,
//! so a new folder is refused until somebody has stated its licence.

use std::collections::BTreeMap;
use std::path::Path;

use super::super::{DatasetError, Licence};

pub const FILE: &str = "MANIFEST.csv";

/// How a folder's maps were made.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Real,
    Drawn,
    Simulated,
    /// A real scan and a drawn plan of one building (the scan is real, the plan drawn).
    RealAndDrawn,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Entry {
    pub kind: Kind,
    /// The licence as the manifest states it; a permissive one becomes evaluation-only when
    /// `train` is no.
    pub licence: Licence,
}

/// The licence an SPDX name from the manifest stands for.
fn licence_of(spdx: &str) -> Option<Licence> {
    Some(match spdx {
        "MIT" | "MIT-0" => Licence::Mit,
        "BSD" | "BSD-2-Clause" | "BSD-3-Clause" => Licence::Bsd,
        "BSD-3-Clause-Clear" => Licence::Bsd3Clear,
        "Apache-2.0" => Licence::Apache2,
        "GPL-3.0" | "GPL-3.0-only" | "GPL-3.0-or-later" => Licence::Gpl3,
        _ => return None,
    })
}

/// Reads the manifest of `dir` (the `slam-maps/` folder): folder name (relative, with
/// `_simulated/` where it applies) to entry.
pub fn read(dir: &Path) -> Result<BTreeMap<String, Entry>, DatasetError> {
    let path = dir.join(FILE);
    let text = std::fs::read_to_string(&path).map_err(|e| DatasetError::io(&path, e))?;
    let bad = |line: usize, reason: String| DatasetError::Manifest {
        path: path.clone(),
        line,
        reason,
    };
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(true)
        .from_reader(text.as_bytes());
    let headers = reader.headers().map_err(|e| bad(1, e.to_string()))?.clone();
    let col = |name: &str| {
        headers
            .iter()
            .position(|h| h.trim() == name)
            .ok_or_else(|| {
                bad(
                    1,
                    format!("no `{name}` column (folder,kind,licence,train,note)"),
                )
            })
    };
    let (folder, kind, licence, train) =
        (col("folder")?, col("kind")?, col("licence")?, col("train")?);
    let mut out = BTreeMap::new();
    for (i, rec) in reader.records().enumerate() {
        let line = i + 2;
        let rec = rec.map_err(|e| bad(line, e.to_string()))?;
        let field = |c: usize| rec.get(c).unwrap_or("").trim();
        let name = field(folder).trim_end_matches('/').to_string();
        let kind = match field(kind) {
            "real" => Kind::Real,
            "drawn" => Kind::Drawn,
            "simulated" => Kind::Simulated,
            "real+drawn" => Kind::RealAndDrawn,
            other => {
                return Err(bad(
                    line,
                    format!("kind `{other}` (real, drawn, simulated, real+drawn)"),
                ))
            }
        };
        let stated = licence_of(field(licence)).ok_or_else(|| {
            bad(
                line,
                format!("licence `{}` is not one this loader knows", field(licence)),
            )
        })?;
        let licence = match field(train) {
            "yes" => stated,
            "no" if !stated.is_permissive() => stated,
            "no" => Licence::EvaluationOnly,
            other => return Err(bad(line, format!("train `{other}` (yes or no)"))),
        };
        if name.is_empty() || out.insert(name.clone(), Entry { kind, licence }).is_some() {
            return Err(bad(
                line,
                format!("folder `{name}` is empty or listed twice"),
            ));
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_give_kind_and_licence_and_bad_rows_name_their_line() {
        let dir = tempfile::tempdir().unwrap();
        let write = |body: &str| std::fs::write(dir.path().join(FILE), body).unwrap();
        write("folder,kind,licence,train,note\na,real,BSD,yes,\n_simulated/b,simulated,MIT-0,yes,x\nc,real,GPL-3.0,no,\ne,real,MIT,no,\nd,real+drawn,Apache-2.0,yes,\"q, r\"\n");
        let m = read(dir.path()).unwrap();
        assert_eq!(
            m["a"],
            Entry {
                kind: Kind::Real,
                licence: Licence::Bsd
            }
        );
        assert_eq!(m["_simulated/b"].licence, Licence::Mit);
        assert_eq!(m["c"].licence, Licence::Gpl3);
        assert_eq!(m["e"].licence, Licence::EvaluationOnly);
        assert!(!m["e"].licence.is_permissive());
        assert_eq!(m["d"].kind, Kind::RealAndDrawn);
        write("folder,kind,licence,train,note\na,real,WTFPL,yes,\n");
        let e = read(dir.path()).unwrap_err().to_string();
        assert!(e.contains("line 2") && e.contains("WTFPL"), "{e}");
        write("folder,kind,licence,train,note\na,painted,MIT,yes,\n");
        assert!(read(dir.path())
            .unwrap_err()
            .to_string()
            .contains("painted"));
        write("folder,kind,licence,note\na,real,MIT,\n");
        assert!(read(dir.path()).unwrap_err().to_string().contains("train"));
    }
}
