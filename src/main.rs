//! `mapmae-server`: serves the map-prediction API. `cargo run --release` with no arguments
//! serves the embedded default model on 127.0.0.1:8080.

use clap::Parser;
use mapmae::server::{serve, shutdown_signal, ServerConfig};
use std::io::IsTerminal;
use std::process::ExitCode;
use tracing_subscriber::EnvFilter;

#[tokio::main]
async fn main() -> ExitCode {
    let config = ServerConfig::parse();
    let filter = EnvFilter::try_from_env("MAPMAE_LOG").unwrap_or_else(|_| EnvFilter::new("info"));
    // Logs go to stderr, so stdout carries only the bound address for whoever started us; no
    // colour codes unless a person is watching.
    let logs = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal());
    if config.json_logs {
        logs.json().init();
    } else {
        logs.init();
    }
    tracing::info!(
        host = %config.host, port = config.port, model = ?config.model, workers = config.workers,
        max_batch = config.max_batch, max_concurrent = config.max_concurrent,
        queue_depth = config.queue_depth, api_key = config.api_key.is_some(), "starting"
    );
    let served = serve(config, shutdown_signal(), |addr| {
        println!("mapmae-server listening on http://{addr}")
    })
    .await;
    // Each start error already states its cause (the file, the flag, the address), so it is
    // printed once as it is rather than as an error chain that repeats it.
    match served {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("mapmae-server: {e}");
            ExitCode::FAILURE
        }
    }
}
