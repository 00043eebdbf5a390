//! Scores predictors — a model directory, `nearest`, `unknown-as-free` — on the validation
//! split, per masking scheme, and prints one Markdown table (also written as CSV).

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use candle_core::Device;
use clap::Parser;
use indicatif::{ProgressBar, ProgressStyle};
use mapmae::dataset::{Dataset, LicenceFilter, LoadOptions, Source, Split};
use mapmae::eval::{self, default_schemes};
use mapmae::grid::{MAP_SIZE, PATCH};
use mapmae::model::Mae;
use mapmae::predictor::{Baseline, BaselineKind, MaePredictor, MapPredictor};

#[derive(Debug, Parser)]
#[command(
    about = "Evaluate map predictors on the validation split (mIoU, accuracy, SSIM/PSNR/MSE)"
)]
struct Args {
    /// `nearest`, `unknown-as-free`, or a model directory (config.json + model.safetensors).
    /// Repeat for several; all are scored on identical masks.
    #[arg(long = "predictor", required = true)]
    predictors: Vec<String>,
    #[arg(long, default_value = "../shared/data")]
    data_root: PathBuf,
    #[arg(long, value_delimiter = ',', default_value = "r2v,kth,slam")]
    sources: Vec<String>,
    /// `permissive` (the default model's licence world) or `any` (adds IPA and GPL maps).
    #[arg(long, default_value = "permissive")]
    licences: String,
    /// Seed of the random and footprint masks.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[arg(long, default_value_t = 16)]
    batch: usize,
    /// Score only the first N validation maps (load order).
    #[arg(long)]
    limit: Option<usize>,
    #[arg(long, default_value = "eval.csv")]
    csv: PathBuf,
    /// Also write the Markdown table here.
    #[arg(long)]
    markdown: Option<PathBuf>,
}

fn source_of(name: &str) -> Result<Source> {
    Ok(match name {
        "r2v" => Source::R2v,
        "kth" => Source::Kth,
        "slam" => Source::Slam,
        "ipa" => Source::Ipa,
        other => bail!("unknown source `{other}` (r2v, kth, slam, ipa)"),
    })
}

fn predictor(spec: &str, device: &Device) -> Result<Box<dyn MapPredictor>> {
    Ok(match spec {
        "nearest" => Box::new(Baseline::new(BaselineKind::Nearest, MAP_SIZE, PATCH)),
        "unknown-as-free" => Box::new(Baseline::new(BaselineKind::UnknownAsFree, MAP_SIZE, PATCH)),
        dir => {
            let path = PathBuf::from(dir);
            let model =
                Mae::load_dir(&path, device).with_context(|| format!("loading model {dir}"))?;
            let id = path
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_else(|| dir.to_string());
            Box::new(MaePredictor::new(model, id))
        }
    })
}

fn main() -> Result<()> {
    let args = Args::parse();
    let device = Device::Cpu;
    let licences = match args.licences.as_str() {
        "permissive" => LicenceFilter::Permissive,
        "any" => LicenceFilter::Any,
        other => bail!("--licences takes `permissive` or `any`, not `{other}`"),
    };
    let opts = LoadOptions {
        sources: args
            .sources
            .iter()
            .map(|s| source_of(s.trim()))
            .collect::<Result<_>>()?,
        licences,
        limit: args.limit,
        ..LoadOptions::validation()
    };
    let samples = Dataset::load(&args.data_root, &opts)
        .with_context(|| format!("loading validation maps from {}", args.data_root.display()))?;
    let mut per_source: BTreeMap<&str, usize> = BTreeMap::new();
    for s in &samples {
        if s.split() != Split::Validation {
            bail!("loader returned training map {}", s.id);
        }
        *per_source.entry(s.source.name()).or_default() += 1;
    }
    eprintln!("validation maps: {} {:?}", samples.len(), per_source);
    let maps: Vec<_> = samples.into_iter().map(|s| s.map).collect();
    let schemes = default_schemes();
    let mut rows = Vec::new();
    for spec in &args.predictors {
        let p = predictor(spec, &device)?;
        let bar = ProgressBar::new((maps.len() * schemes.len()) as u64);
        bar.set_style(
            ProgressStyle::with_template(
                "{prefix:>16} {bar:40} {pos}/{len} [{elapsed_precise}] {msg}",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        bar.set_prefix(p.id().to_string());
        let mut done_before = 0u64;
        let mut current = String::new();
        let r = eval::evaluate(
            p.as_ref(),
            &maps,
            &schemes,
            args.seed,
            args.batch,
            |scheme, n| {
                if scheme != current {
                    if !current.is_empty() {
                        done_before += maps.len() as u64;
                    }
                    current = scheme.to_string();
                    bar.set_message(current.clone());
                }
                bar.set_position(done_before + n as u64);
            },
        )?;
        bar.finish_and_clear();
        rows.extend(r);
    }
    let table = eval::markdown_table(&rows);
    println!("{table}");
    std::fs::write(&args.csv, eval::csv(&rows))
        .with_context(|| format!("writing {}", args.csv.display()))?;
    if let Some(md) = &args.markdown {
        std::fs::write(md, &table).with_context(|| format!("writing {}", md.display()))?;
    }
    eprintln!("wrote {}", args.csv.display());
    Ok(())
}
