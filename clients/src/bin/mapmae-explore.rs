//! `mapmae-explore`: the multi-robot exploration study (coverage at 95 % accuracy per
//! algorithm) against a running server.
//!
//! ```text
//! cargo run --release -p mapmae-clients --bin mapmae-explore -- --maps-limit 10 --runs 2 \
//!   --u2-rules weighted,non_zero
//! ```

use std::process::ExitCode;

use clap::Parser;
use mapmae::planning::sim::{ExploreSimConfig, DEFAULT_FLIGHT_STEP};
use mapmae::planning::Motion;
use mapmae_clients::studies::cli::{self, StudyArgs};
use mapmae_clients::studies::explore::{self, ExploreConfig};

#[derive(Debug, Parser)]
#[command(
    name = "mapmae-explore",
    version,
    about = "Multi-robot exploration study over the mapmae API"
)]
struct Args {
    #[command(flatten)]
    study: StudyArgs,
    /// Algorithms (comma-separated): lawnmower, kmeans_u, kmeans_r, kmeans_u2.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "lawnmower,kmeans_u,kmeans_r,kmeans_u2"
    )]
    algorithms: Vec<String>,
    /// Runs (start sets) per map; default maps x runs = 50 x 10, the paper's 500.
    #[arg(long, default_value_t = 10)]
    runs: usize,
    #[arg(long, default_value_t = 3)]
    robots: usize,
    /// Sensor footprint side, pixels.
    #[arg(long, default_value_t = 48)]
    footprint: usize,
    /// How the robots move: `aerial` (the paper's: straight flights over obstacles, random
    /// starts, whole-map coverage and accuracy) or `ground` (A* through observed free cells,
    /// starts deployed together, building-only coverage).
    #[arg(long, value_enum, default_value = "aerial")]
    motion: MotionArg,
    /// Aerial: longest straight flight per robot per step, pixels.
    #[arg(long, default_value_t = DEFAULT_FLIGHT_STEP)]
    flight_step: f64,
    /// Ground: most moves per robot per step.
    #[arg(long, default_value_t = 16)]
    max_step: usize,
    /// KMeans-U2 readings, one strategy each (comma-separated): weighted (unexplored cells
    /// weighted by uncertainty, the default), non_zero (plus explored cells of non-zero
    /// variance), quantile (plus explored cells above the 0.9 variance quantile).
    #[arg(long, value_delimiter = ',', default_value = "weighted")]
    u2_rules: Vec<String>,
    /// Runs in flight at once (the server batches their forwards).
    #[arg(long, default_value_t = 4)]
    concurrency: usize,
    /// Step cap per run.
    #[arg(long, default_value_t = 200)]
    max_steps: usize,
    /// Accuracy the predicted map must reach.
    #[arg(long, default_value_t = 0.95)]
    target: f64,
    /// Keep exploring after the target is reached (until done or the cap).
    #[arg(long)]
    run_to_end: bool,
    /// End KMeans-U/-U2 runs as soon as their centres stabilise (the server's `done`).
    #[arg(long)]
    stop_when_stable: bool,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum MotionArg {
    Aerial,
    Ground,
}

#[tokio::main]
async fn main() -> ExitCode {
    let args = Args::parse();
    let run = async {
        let algorithms = args
            .algorithms
            .iter()
            .map(|a| explore::parse_algorithm(a))
            .collect::<Result<Vec<_>, _>>()?;
        let u2_rules = args
            .u2_rules
            .iter()
            .map(|r| explore::parse_u2_rule(r))
            .collect::<Result<Vec<_>, _>>()?;
        let client = args.study.connect().await?;
        let cfg = ExploreConfig {
            algorithms,
            u2_rules,
            concurrency: args.concurrency,
            runs: args.runs,
            robots: args.robots,
            sim: ExploreSimConfig {
                footprint: args.footprint,
                max_step: args.max_step,
                motion: match args.motion {
                    MotionArg::Aerial => Motion::Aerial,
                    MotionArg::Ground => Motion::Ground,
                },
                flight_step: args.flight_step,
                max_steps: args.max_steps,
                target: args.target,
                stop_at_target: !args.run_to_end,
                until_target: !args.stop_when_stable,
            },
            seed: args.study.seed,
            out_dir: args.study.out_dir("results/explore"),
            quiet: args.study.quiet,
            ..ExploreConfig::default()
        };
        let maps = args
            .study
            .load_maps_where(Some(50), |m| explore::usable(&m.map, &cfg))?;
        explore::run(&client, &maps, &cfg).await
    };
    cli::exit("mapmae-explore", run.await)
}
