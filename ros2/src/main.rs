//! `mapmae-ros2`: the ROS 2 node. `mapmae-ros2 --ros-args -p server_url:=http://HOST:8080`
//! beside a running `mapmae-server`, or `mapmae-ros2 --in-process` to load the model into the
//! node itself.

use std::io::IsTerminal;
use std::process::ExitCode;

use clap::Parser;
use mapmae_ros2::args;
use mapmae_ros2::predict::{Backend, Predictor};
use tracing_subscriber::EnvFilter;

/// The node's own options; ROS options (remapping, parameters, log level) follow `--ros-args`.
/// Parameters: server_url, occupied_thresh, free_thresh, uncertainty_method (auto,
/// noise_variance, entropy, one_minus_max, none), uncertainty_samples, uncertainty_sigma,
/// rate, request_timeout, retry_max_delay, max_age, use_sim_time.
#[derive(Debug, Parser)]
#[command(
    name = "mapmae-ros2",
    version,
    after_help = "ROS arguments: --ros-args [-r from:=to] [-r __node:=NAME] [-r __ns:=/NS] [-p name:=value] [--params-file FILE] [--log-level LEVEL] [--]"
)]
struct Cli {
    /// Predict in this process instead of asking a server: the service's own code and limits,
    /// configured by the server's `MAPMAE_*` environment variables.
    #[arg(long)]
    in_process: bool,
    /// With --in-process: the model directory (`nearest` and `unknown-as-free` are baselines);
    /// default the model the server would serve.
    #[arg(long, requires = "in_process")]
    model: Option<String>,
    /// Log JSON lines instead of text.
    #[arg(long)]
    json_logs: bool,
}

async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! { _ = ctrl_c => {}, _ = term => {} }
}

async fn run(cli: Cli, ros: args::RosArgs) -> anyhow::Result<()> {
    let backend = if cli.in_process {
        tracing::info!(model = ?cli.model, "loading the model into the node");
        Backend::in_process(cli.model).await?
    } else {
        Backend::http(std::env::var("MAPMAE_API_KEY").ok())?
    };
    Ok(mapmae_ros2::node::run(ros, Predictor::new(backend), shutdown_signal()).await?)
}

#[tokio::main]
async fn main() -> ExitCode {
    let (own, ros) = args::split(std::env::args());
    let cli = Cli::parse_from(own);
    let ros = match args::parse(&ros) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("mapmae-ros2: {e}");
            return ExitCode::from(2);
        }
    };
    // `--log-level` as ROS spells it, else MAPMAE_LOG. RustDDS only for errors: kept to
    // loopback (ROS_LOCALHOST_ONLY) it discovers its own participant and warns many times a
    // second that it has no route to it, which is harmless and would bury everything else.
    let filter = match &ros.log_level {
        Some(level) => EnvFilter::new(format!("{level},rustdds=error,ros2_client=warn")),
        None => EnvFilter::try_from_env("MAPMAE_LOG")
            .unwrap_or_else(|_| EnvFilter::new("info,rustdds=error,ros2_client=warn")),
    };
    let logs = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal());
    if cli.json_logs {
        logs.json().init();
    } else {
        logs.init();
    }
    match run(cli, ros).await {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("mapmae-ros2: {e:#}");
            ExitCode::FAILURE
        }
    }
}
