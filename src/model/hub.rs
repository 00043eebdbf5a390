//! Checkpoints from the Hugging Face Hub (feature `hub`, online machines only). Build and CI
//! machines here cannot reach the Hub, so this path is compiled by `cargo check --features hub`
//! but never run by the tests; local directories are the tested path.
//!
//! `facebook/vit-mae-large` keeps its `model.safetensors` only on the open conversion pull
//! request, revision `refs/pr/1`; `facebook/vit-mae-base` has it on `main`.

use super::error::{ModelError, Result};
use std::path::PathBuf;

/// The revision that holds `model.safetensors` for the known MAE repositories.
pub fn default_revision(repo_id: &str) -> Option<&'static str> {
    match repo_id {
        "facebook/vit-mae-large" => Some("refs/pr/1"),
        _ => None,
    }
}

/// Downloads `config.json` and `model.safetensors` of `owner/name` (at `revision`, or the
/// known default) into the Hub cache and returns the directory holding both.
pub async fn fetch(repo_id: &str, revision: Option<&str>) -> Result<PathBuf> {
    let (owner, name) = repo_id.split_once('/').ok_or_else(|| {
        ModelError::Invalid(format!(
            "`{repo_id}` is not a Hub id of the form owner/name"
        ))
    })?;
    let client =
        hf_hub::HFClient::new().map_err(|e| ModelError::Invalid(format!("Hub client: {e}")))?;
    let repo = client.model(owner, name);
    let revision = revision.or(default_revision(repo_id)).map(str::to_string);
    let mut dir = None;
    for file in ["config.json", "model.safetensors"] {
        let path = repo
            .download_file()
            .filename(file)
            .maybe_revision(revision.clone())
            .send()
            .await
            .map_err(|e| ModelError::Invalid(format!("downloading {file} of {repo_id}: {e}")))?;
        dir = path.parent().map(|p| p.to_path_buf());
    }
    dir.ok_or_else(|| ModelError::Invalid(format!("no files downloaded for {repo_id}")))
}
