//! `mapmae-fov`: the FoV expansion study (paper Tables I-III) against a running server.
//!
//! ```text
//! cargo run --release -p mapmae-clients --bin mapmae-fov -- --maps-limit 100 --out docs/results/fov
//! ```

use std::process::ExitCode;

use clap::Parser;
use mapmae_clients::studies::cli::{self, StudyArgs};
use mapmae_clients::studies::fov::{self, FovConfig};

#[derive(Debug, Parser)]
#[command(
    name = "mapmae-fov",
    version,
    about = "FoV expansion study over the mapmae API"
)]
struct Args {
    #[command(flatten)]
    study: StudyArgs,
    /// Rings of patches hidden (comma-separated, each 1..=3).
    #[arg(long, value_delimiter = ',', default_value = "1,2,3")]
    rings: Vec<usize>,
    /// Maps shown per sample grid.
    #[arg(long, default_value_t = 3)]
    samples: usize,
}

#[tokio::main]
async fn main() -> ExitCode {
    let args = Args::parse();
    let run = async {
        let client = args.study.connect().await?;
        // The FoV maps are fully known, so doors matter only as pixels: keep the source's.
        let mut study = args.study.clone();
        study.r2v_doors.get_or_insert(cli::Doors::Closed);
        let maps = study.load_maps(None)?;
        let cfg = FovConfig {
            rings: args.rings.clone(),
            out_dir: args.study.out_dir("results/fov"),
            samples: args.samples,
            quiet: args.study.quiet,
        };
        fov::run(&client, &maps, &cfg).await
    };
    cli::exit("mapmae-fov", run.await)
}
