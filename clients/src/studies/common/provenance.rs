//! Which model a study folder's rows came from (`model.json` beside the CSV).
//!
//! A study resumes by skipping the runs its CSV already holds, and a run's key names the map
//! and the method, not the server. Without a record, rerunning a study into its folder against
//! another model would report the old model's rows as the new one's, or a mix of both, with
//! nothing to show it. The record makes that an error that names both models.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::api::{MapmaeClient, ModelInfoReply};
use crate::studies::StudyError;

/// The file a study folder's model record lives in.
pub const RECORD: &str = "model.json";

/// What decides a study's predictions: the weights and the colour-to-class rule.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ServedModel {
    /// The server's name for it (the directory, or a baseline's name).
    pub id: String,
    /// sha256 of model.safetensors; empty for the built-in baselines.
    pub sha256: String,
    /// Offsets of the colour-to-class rule the server labels with.
    pub label_bias: [f32; 3],
    /// Free text for the reader (how the record was made); never compared.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}

impl From<&ModelInfoReply> for ServedModel {
    fn from(m: &ModelInfoReply) -> Self {
        ServedModel {
            id: m.id.clone(),
            sha256: m.sha256.clone(),
            label_bias: m.label_bias,
            note: None,
        }
    }
}

impl ServedModel {
    /// The model `client`'s server serves now.
    pub async fn of(client: &MapmaeClient) -> Result<Self, StudyError> {
        Ok(ServedModel::from(&client.info().await?.model))
    }

    /// Whether rows made by `self` and by `other` are rows of one model. Weights are named by
    /// their hash, so the same file under another directory name is the same model; a
    /// baseline has no weights and is named by its id.
    pub fn same_as(&self, other: &ServedModel) -> bool {
        let weights = if self.sha256.is_empty() && other.sha256.is_empty() {
            self.id == other.id
        } else {
            self.sha256 == other.sha256
        };
        weights && self.label_bias == other.label_bias
    }

    fn describe(&self) -> String {
        if self.sha256.is_empty() {
            format!("`{}`", self.id)
        } else {
            format!(
                "`{}` (sha256 {}, label bias {:?})",
                self.id,
                &self.sha256[..self.sha256.len().min(12)],
                self.label_bias
            )
        }
    }
}

/// Binds `dir` to `served` before a study writes there: a folder with no record gets one, a
/// folder recorded for `served` is resumed, and a folder recorded for another model is refused.
/// A folder with results but no record (written before records existed) is taken to be
/// `served`'s, and says so on stderr.
pub fn bind(dir: &Path, served: &ServedModel) -> Result<(), StudyError> {
    let path = dir.join(RECORD);
    match std::fs::read_to_string(&path) {
        Ok(text) => {
            let recorded: ServedModel = serde_json::from_str(&text).map_err(|e| {
                StudyError::invalid(format!(
                    "{}: not a model record ({e}); fix or delete it",
                    path.display()
                ))
            })?;
            if recorded.same_as(served) {
                Ok(())
            } else {
                Err(StudyError::OtherModel {
                    dir: dir.to_path_buf(),
                    recorded: recorded.describe(),
                    serving: served.describe(),
                })
            }
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            let earlier = csv_files(dir);
            if !earlier.is_empty() {
                eprintln!(
                    "{} holds results ({}) but no {RECORD}: taking them to be {}'s",
                    dir.display(),
                    earlier.join(", "),
                    served.describe()
                );
            }
            let text = serde_json::to_string_pretty(served)
                .map_err(|e| StudyError::invalid(e.to_string()))?;
            super::write_text(&path, &(text + "\n"))
        }
        Err(e) => Err(StudyError::io(path, e)),
    }
}

/// Binds `dir` to the model `client`'s server serves now.
pub async fn bind_to_server(dir: &Path, client: &MapmaeClient) -> Result<(), StudyError> {
    bind(dir, &ServedModel::of(client).await?)
}

fn csv_files(dir: &Path) -> Vec<String> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut names: Vec<String> = entries
        .filter_map(|e| e.ok().map(|e| PathBuf::from(e.file_name())))
        .filter(|p| p.extension().is_some_and(|x| x == "csv"))
        .map(|p| p.display().to_string())
        .collect();
    names.sort();
    names
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model(id: &str, sha: &str, bias: f32) -> ServedModel {
        ServedModel {
            id: id.into(),
            sha256: sha.into(),
            label_bias: [0.0, bias, 0.0],
            note: None,
        }
    }

    #[test]
    fn a_folder_is_bound_to_the_first_model_and_refuses_another() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("study");
        let v2 = model("mapmae-small", "97d5ea17aa", 0.8);
        bind(&dir, &v2).unwrap();
        let written = std::fs::read_to_string(dir.join(RECORD)).unwrap();
        assert_eq!(serde_json::from_str::<ServedModel>(&written).unwrap(), v2);
        // The same weights under another directory name resume.
        bind(&dir, &model("copy-of-v2", "97d5ea17aa", 0.8)).unwrap();
        // Other weights, another label rule, or a baseline are refused, naming both.
        for other in [
            model("mapmae-small", "958327126a", 0.8),
            model("mapmae-small", "97d5ea17aa", -0.3),
            model("nearest", "", 0.0),
        ] {
            let err = bind(&dir, &other).unwrap_err().to_string();
            assert!(
                err.contains("97d5ea17aa") && err.contains(&format!("`{}`", other.id)),
                "{err}"
            );
        }
        assert_eq!(std::fs::read_to_string(dir.join(RECORD)).unwrap(), written);
    }

    #[test]
    fn baselines_are_told_apart_by_name_and_notes_are_not_compared() {
        let mut nearest = model("nearest", "", 0.0);
        assert!(nearest.same_as(&model("nearest", "", 0.0)));
        assert!(!nearest.same_as(&model("unknown-as-free", "", 0.0)));
        nearest.note = Some("recorded from history".into());
        assert!(nearest.same_as(&model("nearest", "", 0.0)));
    }

    #[test]
    fn an_unreadable_record_is_an_error_and_is_left_alone() {
        let tmp = tempfile::tempdir().unwrap();
        std::fs::write(tmp.path().join(RECORD), "{not json").unwrap();
        let err = bind(tmp.path(), &model("m", "ab", 0.0)).unwrap_err();
        assert!(err.to_string().contains("not a model record"), "{err}");
        assert_eq!(
            std::fs::read_to_string(tmp.path().join(RECORD)).unwrap(),
            "{not json"
        );
    }
}
