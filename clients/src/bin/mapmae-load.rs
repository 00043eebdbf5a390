//! `mapmae-load`: N simulated robots against a local mapmae server; prints a Markdown summary,
//! optionally writes the full report as JSON, and exits non-zero when any request got a 5xx, no
//! answer, or an answer that does not match it.
//!
//! ```text
//! cargo run --release -p mapmae-clients --bin mapmae-load -- --agents 64 --duration 20s
//! cargo run --release -p mapmae-clients --bin mapmae-load -- --endpoint inpaint-png --scenario fov --rate 200
//! bench/soak.sh 10m 1000   # a soak: the same run, plus the server's memory (--soak-pid)
//! ```

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::{Parser, ValueEnum};
use mapmae_clients::api::{RetryPolicy, DEFAULT_BASE_URL};
use mapmae_clients::load::{self, Endpoint, LoadConfig, MapSource, Scenario, MAX_AGENTS};

#[derive(Debug, Clone, Copy, ValueEnum)]
enum ScenarioArg {
    /// Exploring robots: reveal a footprint each step, send what is known (transparent = unknown).
    Explore,
    /// Whole maps with the outer `--fov-rings` patch rings hidden (the FoV benchmark shape).
    Fov,
}

#[derive(Debug, Parser)]
#[command(
    name = "mapmae-load",
    version,
    about = "Concurrent-agent load generator for a local mapmae server (loopback only)"
)]
struct Args {
    /// Server base URL; only 127.0.0.0/8, localhost and [::1] are accepted.
    #[arg(long, env = "MAPMAE_SERVER", default_value = DEFAULT_BASE_URL)]
    server: String,
    /// Simulated agents, each with its own connection (1..=1000).
    #[arg(long, default_value_t = 64)]
    agents: usize,
    /// Stop starting requests after this long (20s, 500ms, 2m).
    #[arg(long, value_parser = load::parse_duration)]
    duration: Option<Duration>,
    /// Stop after this many requests, all agents together.
    #[arg(long)]
    requests: Option<u64>,
    /// Open loop: overall arrival rate in requests/s (default: closed loop).
    #[arg(long)]
    rate: Option<f64>,
    /// inpaint (JSON), inpaint-png (bare PNG), uncertainty (JSON), mixed.
    #[arg(long, default_value = "inpaint", value_parser = |s: &str| s.parse::<Endpoint>())]
    endpoint: Endpoint,
    /// With --endpoint mixed: every k-th step of an agent is an uncertainty request.
    #[arg(long, default_value_t = 5)]
    uncertainty_every: u32,
    #[arg(long, value_enum, default_value = "explore")]
    scenario: ScenarioArg,
    /// Rings hidden in the fov scenario (1..=3).
    #[arg(long, default_value_t = 2)]
    fov_rings: usize,
    /// Folder of 224x224 3-class PNG maps (default: procedurally generated floor plans).
    #[arg(long)]
    maps: Option<PathBuf>,
    /// Size of the generated map pool.
    #[arg(long, default_value_t = 64)]
    map_pool: usize,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Side of the square each robot observes around itself, in pixels.
    #[arg(long, default_value_t = 48)]
    footprint: usize,
    /// Steps before a robot starts on a new map.
    #[arg(long, default_value_t = 40)]
    episode_steps: usize,
    /// Uncertainty samples per request.
    #[arg(long, default_value_t = 8)]
    samples: usize,
    /// Attempts per request, the first included (429s are retried after Retry-After + jitter).
    #[arg(long, default_value_t = 8)]
    max_attempts: u32,
    /// Also retry (within --max-attempts) what a replica's failure behind a load balancer
    /// looks like: no answer, 502, 503, and a 504 that is not the server's own deadline. For
    /// failover tests; without it those count as lost or 5xx.
    #[arg(long)]
    retry_failover: bool,
    /// Per-attempt client timeout.
    #[arg(long, default_value = "60s", value_parser = load::parse_duration)]
    timeout: Duration,
    /// Write the full report as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
    /// No status lines on stderr.
    #[arg(long)]
    quiet: bool,
    /// Soak: also sample this local server process's resident memory during the run, and fail
    /// when it grows past --max-rss-growth after the warm-up.
    #[arg(long)]
    soak_pid: Option<u32>,
    /// Soak: time before the first memory window.
    #[arg(long, default_value = "60s", value_parser = load::parse_duration)]
    warm_up: Duration,
    /// Soak: length of the memory windows (after warm-up, and at the end) whose medians are compared.
    #[arg(long, default_value = "60s", value_parser = load::parse_duration)]
    rss_window: Duration,
    /// Soak: memory sampling period.
    #[arg(long, default_value = "2s", value_parser = load::parse_duration)]
    rss_every: Duration,
    /// Soak: largest accepted memory growth after warm-up, in percent.
    #[arg(long, default_value_t = 5.0)]
    max_rss_growth: f64,
}

impl Args {
    fn config(&self) -> LoadConfig {
        let mut c = LoadConfig::new(self.server.clone());
        c.agents = self.agents;
        c.duration = self.duration;
        c.max_requests = self.requests;
        if c.duration.is_none() && c.max_requests.is_none() {
            c.duration = Some(Duration::from_secs(20));
        }
        c.rate = self.rate;
        c.endpoint = self.endpoint;
        c.uncertainty_every = self.uncertainty_every;
        c.scenario = match self.scenario {
            ScenarioArg::Explore => Scenario::Explore,
            ScenarioArg::Fov => Scenario::Fov {
                rings: self.fov_rings,
            },
        };
        c.maps = match &self.maps {
            Some(dir) => MapSource::Folder(dir.clone()),
            None => MapSource::Procgen {
                pool: self.map_pool,
            },
        };
        c.seed = self.seed;
        c.footprint = self.footprint;
        c.episode_steps = self.episode_steps;
        c.samples = self.samples;
        c.retry = RetryPolicy {
            max_attempts: self.max_attempts,
            retry_failover: self.retry_failover,
            ..RetryPolicy::default()
        };
        c.timeout = self.timeout;
        c.progress = !self.quiet;
        c
    }
}

fn main() -> ExitCode {
    let args = Args::parse();
    let cfg = args.config();
    if cfg.agents > MAX_AGENTS {
        eprintln!("error: at most {MAX_AGENTS} agents");
        return ExitCode::from(2);
    }
    let rt = match tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("error: cannot start the async runtime: {e}");
            return ExitCode::from(2);
        }
    };
    let outcome = match args.soak_pid {
        Some(pid) => {
            let soak = load::SoakConfig {
                pid,
                warm_up: args.warm_up,
                window: args.rss_window,
                every: args.rss_every,
                max_growth_pct: args.max_rss_growth,
            };
            rt.block_on(load::soak(&cfg, &soak)).map(|r| {
                let json = serde_json::to_string_pretty(&r);
                (r.markdown(), r.load.sample_failures.clone(), json, r.passed)
            })
        }
        None => rt.block_on(load::run(&cfg)).map(|r| {
            let json = serde_json::to_string_pretty(&r);
            (r.markdown(), r.sample_failures.clone(), json, r.passed)
        }),
    };
    let (markdown, sample_failures, json, passed) = match outcome {
        Ok(o) => o,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    println!("{markdown}");
    for f in &sample_failures {
        eprintln!("failure: {f}");
    }
    if let Some(path) = &args.json {
        let text = match json {
            Ok(t) => t,
            Err(e) => {
                eprintln!("error: cannot serialise the report: {e}");
                return ExitCode::from(2);
            }
        };
        if let Err(e) = std::fs::write(path, text) {
            eprintln!("error: cannot write {}: {e}", path.display());
            return ExitCode::from(2);
        }
    }
    if passed {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    }
}
