//! Command-line options every study binary shares, and the start-up they share: connect, wait
//! for the server to be ready, load and select the maps.

use std::path::PathBuf;
use std::time::Duration;

use crate::dataset::MapSample;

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
    #[arg(long, conflicts_with = "procgen")]
    pub maps: Option<PathBuf>,
    /// Use this many procedurally generated floor plans instead of the validation split.
    #[arg(long)]
    pub procgen: Option<usize>,
    /// R2V plans of the validation split with their doors `open` (gaps cut in the walls, so
    /// rooms connect; the default of the navigation and exploration studies) or `closed` (as
    /// the source draws them; the default of the FoV study).
    #[arg(long, value_enum)]
    pub r2v_doors: Option<Doors>,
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

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Doors {
    Open,
    Closed,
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

    pub fn source(&self) -> MapSource {
        match self.procgen {
            Some(count) => MapSource::Procgen {
                count,
                seed: MapSource::PROCGEN_SEED.wrapping_add(self.seed),
            },
            None => MapSource::from_args(
                self.data.clone(),
                self.maps.clone(),
                self.r2v_doors.unwrap_or(Doors::Open) == Doors::Open,
            ),
        }
    }

    /// The maps of the source, cut to `--maps-limit` (or `default_limit`).
    pub fn load_maps(&self, default_limit: Option<usize>) -> Result<Vec<MapSample>, StudyError> {
        self.load_maps_where(default_limit, |_| true)
    }

    /// As [`StudyArgs::load_maps`], keeping only the maps a study can use before the limit
    /// picks among them.
    pub fn load_maps_where(
        &self,
        default_limit: Option<usize>,
        keep: impl Fn(&MapSample) -> bool,
    ) -> Result<Vec<MapSample>, StudyError> {
        let source = self.source();
        let loaded = source.load()?;
        let total = loaded.len();
        let all: Vec<MapSample> = loaded.into_iter().filter(|m| keep(m)).collect();
        if all.is_empty() {
            return Err(StudyError::invalid(format!(
                "none of the {total} maps of the {} suits this study",
                source.describe()
            )));
        }
        let all_len = all.len();
        let maps = match self.maps_limit.or(default_limit) {
            Some(n) => spread(&all, n),
            None => all,
        };
        eprintln!(
            "using {} of {total} maps from the {} ({} suit this study)",
            maps.len(),
            source.describe(),
            all_len
        );
        Ok(maps)
    }
}

/// What every study's report tells the user when the run ends.
pub trait Finished {
    fn markdown(&self) -> &str;
    fn ran(&self) -> usize;
    fn csv(&self) -> &std::path::Path;
    fn figures(&self) -> &[PathBuf];
}

macro_rules! finished {
    ($($t:ty),*) => {$(
        impl Finished for $t {
            fn markdown(&self) -> &str {
                &self.markdown
            }
            fn ran(&self) -> usize {
                self.ran
            }
            fn csv(&self) -> &std::path::Path {
                &self.csv
            }
            fn figures(&self) -> &[PathBuf] {
                &self.figures
            }
        }
    )*};
}
finished!(
    super::fov::FovReport,
    super::explore::ExploreReport,
    super::navigate::NavReport
);

/// The end of a study binary: the table on stdout and where the files went on stderr, or the
/// error, and the matching exit code.
pub fn exit(binary: &str, result: Result<impl Finished, StudyError>) -> std::process::ExitCode {
    match result {
        Ok(r) => {
            println!("{}", r.markdown());
            eprintln!(
                "{} new runs; results in {}; figures: {:?}",
                r.ran(),
                r.csv().display(),
                r.figures()
            );
            std::process::ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("{binary}: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}
