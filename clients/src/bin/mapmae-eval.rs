//! Scores predictors — a model directory, `nearest`, `unknown-as-free` — per kind of map and
//! per masking scheme, and prints the tables (also written as CSV). Kinds of map: the held-out
//! buildings of R2V and of the SLAM maps (also each SLAM map alone), freshly generated plans
//! (seeds training never draws), and KTH and IPA whole, which the shipped model never trains
//! on. Pooling them would let the biggest source decide every number.
//!
//! `--fit-labels` instead fits a model's colour-to-class rule (`mapmae::labels`) on maps of
//! the *training* split and writes it into the model directory as `labels.json`, which the
//! evaluation and the server then use. The validation split is never looked at for the fit.

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use candle_core::Device;
use clap::Parser;
use indicatif::{ProgressBar, ProgressStyle};
use mapmae::grid::{ClassMap, MAP_SIZE, PATCH};
use mapmae::labels::{self, LabelFile, LabelRule};
use mapmae::model::{Mae, MaeConfig};
use mapmae::predictor::{Baseline, BaselineKind, MaePredictor, MapPredictor};
use mapmae_clients::calibration::{self, Calibration};
use mapmae_clients::dataset::{Dataset, LicenceFilter, LoadOptions, Source, Split};
use mapmae_clients::eval::{self, default_schemes, EvalOptions};
use mapmae_clients::labels_fit;
use mapmae_clients::procgen::{self, GeneratorParams};
use mapmae_clients::scoring::calibration::Reliability;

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
    /// Kinds of map, each scored on its own: r2v and slam (validation buildings), generated
    /// (fresh plans), kth and ipa (every map: evaluation-only sources).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "r2v,slam,generated,kth,ipa"
    )]
    sources: Vec<String>,
    /// `permissive` (the default model's licence world) or `any` (adds GPL SLAM maps); KTH and
    /// IPA are read whatever this says, for evaluation only.
    #[arg(long, default_value = "permissive")]
    licences: String,
    /// Also score every SLAM validation map on its own.
    #[arg(long)]
    per_slam_map: bool,
    /// Generated plans scored (seeds from a range training never draws from).
    #[arg(long, default_value_t = 64)]
    generated_maps: usize,
    /// Maps per source and scheme that also get the noise-variance uncertainty (8 forwards
    /// each), for its AUROC; 0 skips it.
    #[arg(long, default_value_t = 8)]
    noise_maps: usize,
    /// Write a reliability diagram per (predictor, source) here, for class-probability models.
    #[arg(long)]
    reliability_dir: Option<PathBuf>,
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
    /// Fit the (single) model predictor's label rule on the training split and write
    /// `labels.json` into its directory, instead of evaluating.
    #[arg(long)]
    fit_labels: bool,
    /// Fit the (single) class model's temperature and class offsets on the training split and
    /// fold them into its weights in place (recorded in `calibration.json`; refused when that
    /// file exists), instead of evaluating. Run it before --fit-labels.
    #[arg(long, conflicts_with = "fit_labels")]
    fit_calibration: bool,
    /// Training maps used by --fit-labels, spread evenly over the load order (all sources).
    #[arg(long, default_value_t = 240)]
    fit_maps: usize,
    /// Grid points per offset axis in --fit-labels (a finer pass follows around the best).
    #[arg(long, default_value_t = 13)]
    fit_steps: usize,
}

fn source_of(name: &str) -> Result<Source> {
    match Source::from_name(name) {
        Some(s) if s != Source::Folder => Ok(s),
        _ => bail!("unknown source `{name}` (r2v, slam, drawn, simulated, generated, kth, ipa)"),
    }
}

/// First seed of the generated evaluation plans: training draws its generator seeds from the
/// whole u64 range at random, so a fixed block is as good as unseen (a clash has odds of
/// about 1 in 2^40 over a long run).
const GENERATED_SEED_BASE: u64 = 0xE7A1_0000_0000_0000;

/// The maps of each kind, named.
fn groups(args: &Args, licences: LicenceFilter) -> Result<Vec<(String, Vec<ClassMap>)>> {
    let mut out = Vec::new();
    for name in &args.sources {
        let source = source_of(name.trim())?;
        if source == Source::Generated {
            let params = GeneratorParams::default();
            let maps = (0..args.generated_maps as u64)
                .map(|i| procgen::generate(&params, GENERATED_SEED_BASE + i))
                .collect::<std::result::Result<Vec<_>, _>>()
                .context("generating evaluation plans")?;
            out.push(("generated".to_string(), maps));
            continue;
        }
        let evaluation_only = matches!(source, Source::Kth | Source::Ipa);
        let opts = LoadOptions {
            sources: vec![source],
            licences: if evaluation_only {
                LicenceFilter::Any
            } else {
                licences
            },
            limit: args.limit,
            split: if evaluation_only {
                None
            } else {
                Some(Split::Validation)
            },
            ..LoadOptions::validation()
        };
        let samples = Dataset::load(&args.data_root, &opts)
            .with_context(|| format!("loading {name} maps from {}", args.data_root.display()))?;
        if let Some(s) = samples
            .iter()
            .find(|s| !evaluation_only && s.split() != Split::Validation)
        {
            bail!("loader returned training map {}", s.id);
        }
        if source == Source::Slam && args.per_slam_map {
            let mut by_map: BTreeMap<String, Vec<ClassMap>> = BTreeMap::new();
            for s in &samples {
                by_map
                    .entry(format!("slam/{}", s.building))
                    .or_default()
                    .push(s.map.clone());
            }
            out.extend(by_map);
        }
        out.push((
            source.name().to_string(),
            samples.into_iter().map(|s| s.map).collect(),
        ));
    }
    out.retain(|(_, m)| !m.is_empty());
    Ok(out)
}

fn predictor(spec: &str, device: &Device) -> Result<Box<dyn MapPredictor>> {
    predictor_with(spec, device, true)
}

/// `fitted`: read the model directory's `labels.json` (off when fitting a new one).
fn predictor_with(spec: &str, device: &Device, fitted: bool) -> Result<Box<dyn MapPredictor>> {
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
            let labels = if fitted {
                LabelRule::load_dir(&path)?
            } else {
                LabelRule::NEAREST
            };
            Box::new(MaePredictor::new(model, id).with_labels(labels))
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
    let sources = args
        .sources
        .iter()
        .map(|s| source_of(s.trim()))
        .collect::<Result<Vec<_>>>()?;
    if args.fit_labels {
        return fit_labels(&args, sources, licences, &device);
    }
    if args.fit_calibration {
        return fit_calibration(&args, sources, licences, &device);
    }
    drop(sources);
    let groups = groups(&args, licences)?;
    eprintln!(
        "maps per source: {:?}",
        groups
            .iter()
            .map(|(n, m)| format!("{n} {}", m.len()))
            .collect::<Vec<_>>()
    );
    let schemes = default_schemes();
    let opts = EvalOptions {
        noise_maps: args.noise_maps,
        ..EvalOptions::default()
    };
    let mut rows = Vec::new();
    for spec in &args.predictors {
        let p = predictor(spec, &device)?;
        for (name, maps) in &groups {
            let bar = ProgressBar::new((maps.len() * schemes.len()) as u64);
            bar.set_style(
                ProgressStyle::with_template(
                    "{prefix:>28} {bar:40} {pos}/{len} [{elapsed_precise}] {msg}",
                )
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
            );
            bar.set_prefix(format!("{} on {name}", p.id()));
            let mut done_before = 0u64;
            let mut current = String::new();
            let mut r = eval::evaluate_with(
                p.as_ref(),
                maps,
                &schemes,
                args.seed,
                args.batch,
                &opts,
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
            for row in &mut r {
                row.source = name.clone();
            }
            if let Some(dir) = &args.reliability_dir {
                let mut all = Reliability::default();
                for row in &r {
                    if let Some(rel) = &row.reliability {
                        all.merge(rel);
                    }
                }
                if all.total() > 0 {
                    std::fs::create_dir_all(dir)?;
                    let path = dir.join(format!(
                        "reliability-{}-{}.png",
                        p.id(),
                        name.replace('/', "_")
                    ));
                    all.diagram(300)
                        .save(&path)
                        .with_context(|| format!("writing {}", path.display()))?;
                    eprintln!(
                        "{} on {name}: ECE {:.4} over {} hidden pixels of all schemes; {}",
                        p.id(),
                        all.ece()?,
                        all.total(),
                        path.display()
                    );
                }
            }
            rows.extend(r);
        }
    }
    println!("{}", eval::source_table(&rows));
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

fn fit_labels(
    args: &Args,
    sources: Vec<Source>,
    licences: LicenceFilter,
    device: &Device,
) -> Result<()> {
    let spec = the_model(args, "--fit-labels")?;
    let (maps, stride, total) = training_maps(args, sources, licences)?;
    let p = predictor_with(spec, device, false)?;
    let schemes = default_schemes();
    let samples = eval::label_fit_samples(p.as_ref(), &maps, &schemes, args.seed, args.batch)?;
    let plain = labels_fit::objective(&samples, &LabelRule::NEAREST);
    let (rule, score) = labels_fit::fit(&samples, args.fit_steps)?;
    let file =
        LabelFile {
            rule,
            fitted_on: format!(
            "{} training-split maps (every {:.2}th of {}, sources {:?}), masks {} with seed {}; \
             objective: mean over the schemes of the per-map masked mIoU",
            maps.len(),
            stride,
            total,
            args.sources,
            schemes.iter().map(|s| s.name()).collect::<Vec<_>>().join(", "),
            args.seed
        ),
            score: Some(score),
            score_nearest: Some(plain),
        };
    let path = PathBuf::from(spec).join(labels::FILE_NAME);
    std::fs::write(&path, serde_json::to_string_pretty(&file)? + "\n")
        .with_context(|| format!("writing {}", path.display()))?;
    println!(
        "label rule {:?}: objective {score:.4} (nearest colour {plain:.4}); wrote {}",
        rule.bias,
        path.display()
    );
    Ok(())
}

/// The one model directory a fit works on; the baselines paint exact class colours, so there
/// is nothing to fit on them.
fn the_model<'a>(args: &'a Args, flag: &str) -> Result<&'a str> {
    let [spec] = args.predictors.as_slice() else {
        bail!("{flag} takes exactly one --predictor, a model directory");
    };
    if spec == "nearest" || spec == "unknown-as-free" {
        bail!("{flag} fits a model directory; the baselines paint exact class colours");
    }
    Ok(spec)
}

/// `--fit-maps` training-split maps spread evenly over the load order, the stride, and how
/// many there were: what both fits run on.
fn training_maps(
    args: &Args,
    sources: Vec<Source>,
    licences: LicenceFilter,
) -> Result<(Vec<ClassMap>, f64, usize)> {
    if let Some(s) = sources
        .iter()
        .find(|s| matches!(s, Source::Kth | Source::Ipa))
    {
        bail!(
            "{} is evaluation-only (its licence keeps it out of anything shipped, fitted rules \
             included): fit with --sources r2v,slam",
            s.name()
        );
    }
    let opts = LoadOptions {
        sources,
        licences,
        ..LoadOptions::train()
    };
    let all = Dataset::load(&args.data_root, &opts)
        .with_context(|| format!("loading training maps from {}", args.data_root.display()))?;
    if let Some(s) = all.iter().find(|s| s.split() != Split::Train) {
        bail!("loader returned validation map {}", s.id);
    }
    let n = args.fit_maps.clamp(1, all.len().max(1));
    let stride = all.len() as f64 / n as f64;
    let maps: Vec<_> = (0..n)
        .map(|i| all[(i as f64 * stride) as usize].map.clone())
        .collect();
    eprintln!("fitting on {} of {} training maps", maps.len(), all.len());
    Ok((maps, stride, all.len()))
}

fn fit_calibration(
    args: &Args,
    sources: Vec<Source>,
    licences: LicenceFilter,
    device: &Device,
) -> Result<()> {
    let spec = the_model(args, "--fit-calibration")?;
    let dir = PathBuf::from(spec);
    let record = dir.join("calibration.json");
    if record.exists() {
        bail!(
            "{} exists: this model is calibrated already (folding twice would compound)",
            record.display()
        );
    }
    let (maps, stride, total) = training_maps(args, sources, licences)?;
    let p = predictor_with(spec, device, false)?;
    let schemes = default_schemes();
    let samples = eval::calibration_samples(p.as_ref(), &maps, &schemes, args.seed, args.batch, 7)?;
    let before = samples.nll(&Calibration::IDENTITY);
    let (cal, after) = samples.fit()?;
    drop(p);
    let mut cfg = MaeConfig::from_file(&dir.join("config.json"))?;
    let weights_path = dir.join("model.safetensors");
    let mut tensors = candle_core::safetensors::load(&weights_path, device)
        .with_context(|| format!("reading {}", weights_path.display()))?;
    calibration::fold(&mut cfg, &mut tensors, &cal)?;
    mapmae::model::weights::save_checkpoint(&dir, &cfg, &tensors)?;
    let note = serde_json::json!({
        "temperature": cal.temperature,
        "offsets_occupied_free_outside": cal.offsets,
        "folded_into": "decoder.decoder_pred (weight / T, bias / T + offset) and mapmae_nearest_prior / T",
        "nll_before": before,
        "nll_after": after,
        "fitted_on": format!(
            "{} hidden pixels (every 7th) of {} training-split maps (every {stride:.2}th of {total}, sources {:?}), masks {} with seed {}",
            samples.len(),
            maps.len(),
            args.sources,
            schemes.iter().map(|s| s.name()).collect::<Vec<_>>().join(", "),
            args.seed
        ),
    });
    std::fs::write(&record, serde_json::to_string_pretty(&note)? + "\n")
        .with_context(|| format!("writing {}", record.display()))?;
    println!(
        "calibration T {:.3}, offsets {:?}: NLL {before:.4} -> {after:.4}; folded into {}",
        cal.temperature,
        cal.offsets,
        dir.display()
    );
    Ok(())
}
