//! Command-line options every study binary shares, and the start-up they share: connect, wait
//! for the server to be ready, load and select the maps.

use std::path::PathBuf;
use std::time::Duration;

use mapmae::dataset::MapSample;

use super::common::{spread, MapSource};
use super::StudyError;
use crate::api::{MapmaeClient, DEFAULT_BASE_URL};

#[derive(Debug, Clone, clap::Args)]
pub struct StudyArgs {
    /// Base URL of a running mapmae server (loopback only); the study starts none itself.
    #[arg(long, env = "MAPMAE_SERVER", default_value = DEFAULT_BASE_URL)]
    pub server: String,
    /// Shared data root; its validation split is used.
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// A folder of 3-class colour PNGs to use instead of the validation split.
    #[arg(long)]
    pub maps: Option<PathBuf>,
    /// Use at most this many maps, spread evenly over the sorted list.
    #[arg(long)]
    pub maps_limit: Option<usize>,
    /// Output folder (CSV, Markdown, PNGs); rerunning with the same folder resumes.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Base seed of every random choice.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

impl StudyArgs {
    pub fn out_dir(&self, default: &str) -> PathBuf {
        self.out.clone().unwrap_or_else(|| PathBuf::from(default))
    }

    /// A client for `--server`, once its `/health` says ready (a server started beside the
    /// study may still be loading its model).
    pub async fn connect(&self) -> Result<MapmaeClient, StudyError> {
        let client = MapmaeClient::new(&self.server)?;
        client.wait_ready(Duration::from_secs(120)).await?;
        Ok(client)
    }

    /// The maps of `--maps` or the validation split, cut to `--maps-limit` (or `default_limit`).
    pub fn load_maps(&self, default_limit: Option<usize>) -> Result<Vec<MapSample>, StudyError> {
        let source = MapSource::from_args(self.data.clone(), self.maps.clone());
        let all = source.load()?;
        let total = all.len();
        let maps = match self.maps_limit.or(default_limit) {
            Some(n) => spread(&all, n),
            None => all,
        };
        eprintln!(
            "using {} of {total} maps from the {}",
            maps.len(),
            source.describe()
        );
        Ok(maps)
    }
}
