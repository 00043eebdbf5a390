//! `mapmae-server`: serves the map-prediction API. `cargo run --release` with no arguments
//! serves the embedded default model on 127.0.0.1:8080.

use clap::Parser;
use mapmae::server::{serve, shutdown_signal, ServerConfig};
use tracing_subscriber::EnvFilter;

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    let config = ServerConfig::parse();
    let filter = EnvFilter::try_from_env("MAPMAE_LOG").unwrap_or_else(|_| EnvFilter::new("info"));
    if config.json_logs {
        tracing_subscriber::fmt()
            .with_env_filter(filter)
            .json()
            .init();
    } else {
        tracing_subscriber::fmt().with_env_filter(filter).init();
    }
    tracing::info!(
        host = %config.host, port = config.port, model = ?config.model, workers = config.workers,
        max_batch = config.max_batch, max_concurrent = config.max_concurrent,
        queue_depth = config.queue_depth, api_key = config.api_key.is_some(), "starting"
    );
    serve(config, shutdown_signal(), |addr| {
        println!("mapmae-server listening on http://{addr}")
    })
    .await?;
    Ok(())
}
