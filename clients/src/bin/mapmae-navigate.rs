//! `mapmae-navigate`: predictive against non-predictive navigation over `/v1/plan/navigate`.
//!
//! ```text
//! cargo run --release -p mapmae-clients --bin mapmae-navigate -- --pairs 20 --nav-maps 5 \
//!   --horizon 1,2,3,all
//! ```

use std::process::ExitCode;

use clap::Parser;
use mapmae::planning::Horizon;
use mapmae_clients::studies::cli::{self, StudyArgs};
use mapmae_clients::studies::navigate::{self, NavConfig};

#[derive(Debug, Parser)]
#[command(
    name = "mapmae-navigate",
    version,
    about = "Navigation with and without prediction over the mapmae API"
)]
struct Args {
    #[command(flatten)]
    study: StudyArgs,
    /// Maps navigated: the ones with the largest connected free region.
    #[arg(long, default_value_t = 5)]
    nav_maps: usize,
    /// Start-goal pairs in all, spread over the maps.
    #[arg(long, default_value_t = 20)]
    pairs: usize,
    /// Most moves per step, the same for both methods; the default is far above both
    /// frontiers, so the frontier, not this, ends a step.
    #[arg(long, default_value_t = 2000)]
    max_step: usize,
    /// Horizons of the predictive runs, one method each: ring counts 1..3 (the FoV expansions
    /// 1.17x, 1.40x, 1.75x) or `all`, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "3")]
    horizon: Vec<Horizon>,
    /// Runs in flight at once (the server batches their forwards).
    #[arg(long, default_value_t = 4)]
    concurrency: usize,
    #[arg(long, default_value_t = 48)]
    footprint: usize,
    /// Step cap per run.
    #[arg(long, default_value_t = 150)]
    max_steps: usize,
    /// Shortest start-goal route accepted, pixels.
    #[arg(long, default_value_t = 100.0)]
    min_distance: f64,
    /// Pairs drawn in the example figure.
    #[arg(long, default_value_t = 2)]
    examples: usize,
}

#[tokio::main]
async fn main() -> ExitCode {
    let args = Args::parse();
    let run = async {
        let client = args.study.connect().await?;
        let maps = args.study.load_maps(None)?;
        let cfg = NavConfig {
            maps: args.nav_maps,
            pairs: args.pairs,
            max_step: args.max_step,
            horizons: args.horizon.clone(),
            concurrency: args.concurrency,
            footprint: args.footprint,
            max_steps: args.max_steps,
            min_distance: args.min_distance,
            seed: args.study.seed,
            examples: args.examples,
            out_dir: args.study.out_dir("results/navigate"),
            quiet: args.study.quiet,
            ..NavConfig::default()
        };
        navigate::run(&client, &maps, &cfg).await
    };
    cli::exit("mapmae-navigate", run.await)
}
