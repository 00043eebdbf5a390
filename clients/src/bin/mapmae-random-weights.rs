//! Writes random ViT-MAE weights under the Hugging Face hub names (config.json +
//! model.safetensors), for benchmarks, tests and the untrained placeholder.
//! `mapmae-random-weights --size large|base|small-map|tiny-service --out DIR [--seed N] [--untrained-marker]`
//! `mapmae-random-weights --config config.json --out DIR`: any architecture, e.g. to time a
//! candidate model before spending a training run on it.

use anyhow::{bail, Context};
use clap::Parser;
use mapmae::model::{weights, MaeConfig};
use std::path::PathBuf;

#[derive(Parser)]
struct Args {
    #[arg(long, default_value = "large")]
    size: String,
    /// A Hugging Face ViT-MAE `config.json`; overrides --size.
    #[arg(long)]
    config: Option<PathBuf>,
    #[arg(long)]
    out: PathBuf,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Also write an UNTRAINED marker file, so the server reports the weights as untrained.
    #[arg(long)]
    untrained_marker: bool,
}

fn preset(size: &str) -> anyhow::Result<MaeConfig> {
    Ok(match size {
        "large" => MaeConfig::vit_large(),
        "base" => MaeConfig::vit_base(),
        "small-map" => MaeConfig::small_map(),
        "tiny-service" => MaeConfig::tiny_service(),
        other => bail!("unknown --size {other}: large, base, small-map or tiny-service"),
    })
}

fn main() -> anyhow::Result<()> {
    let a = Args::parse();
    let cfg = match &a.config {
        Some(path) => MaeConfig::from_file(path).context("reading --config")?,
        None => preset(&a.size)?,
    };
    weights::write_random_checkpoint(&a.out, &cfg, a.seed).context("writing the checkpoint")?;
    if a.untrained_marker {
        std::fs::write(
            a.out.join("UNTRAINED"),
            "random weights: predictions are not meaningful\n",
        )?;
    }
    println!(
        "wrote {} ({} parameters)",
        a.out.display(),
        cfg.parameter_count()
    );
    Ok(())
}
