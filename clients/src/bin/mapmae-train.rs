//! Trains a ViT-MAE on top-down maps and writes it in the Hugging Face layout the server loads.
//!
//! One command both starts and continues a run: when `<run-dir>/checkpoint` exists the run
//! resumes from it exactly (same batches, same optimiser state), so a killed `nohup` job is
//! restarted with the very command that started it. `--fresh` discards an old run instead.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use candle_core::Device;
use clap::{Parser, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use mapmae::model::config::OutputKind;
use mapmae::model::MaeConfig;
use mapmae_clients::dataset::{Dataset, LoadOptions, Source, Split};
use mapmae_clients::procgen::{self, GeneratorParams};
use mapmae_clients::train::augment::Jitter;
use mapmae_clients::train::{
    find_checkpoint, Backend, Generator, LossLog, Start, TrainConfig, TrainData, Trainer,
};

#[derive(Debug, Clone, Copy, ValueEnum)]
enum Preset {
    /// 128 wide, 4 layers, 2 heads; decoder 96, 2 layers, 3 heads (the shipped default).
    CompactMap,
    /// 192 wide, 6 layers, 3 heads; decoder 128, 2 layers, 4 heads (the first shipped model).
    SmallMap,
    /// 32 px, 8 px patches: seconds per hundred steps, for smoke tests.
    TinyTest,
    /// facebook/vit-mae-base's shape (use `--init` to fine-tune the real weights).
    VitBase,
}

/// How the decoder's outputs are read (written to `config.json` as `mapmae_output`).
#[derive(Debug, Clone, Copy, ValueEnum)]
enum Output {
    /// ImageNet-normalised RGB, trained with MAE's MSE (the first map models).
    Rgb,
    /// Three class logits per pixel, trained with class-weighted cross-entropy.
    ClassLogits,
}

#[derive(Debug, Parser)]
#[command(
    about = "Train a map MAE (MSE or class cross-entropy on masked patches) with AdamW, warm-up and cosine decay"
)]
struct Args {
    /// Where the final `config.json` + `model.safetensors` go.
    #[arg(long, default_value = "weights/mapmae-small")]
    out: PathBuf,
    /// Holds `checkpoint/`, `loss.csv` and `summary.json` of the run.
    #[arg(long, default_value = "target/train-runs/mapmae-small")]
    run_dir: PathBuf,
    /// Start over even if the run directory holds a checkpoint (the old run is deleted).
    #[arg(long)]
    fresh: bool,
    /// Architecture when training from scratch.
    #[arg(long, value_enum, default_value = "compact-map")]
    preset: Preset,
    /// Fine-tune from this checkpoint directory (config.json + model.safetensors, e.g. a local
    /// copy of facebook/vit-mae-base) instead of starting from scratch.
    #[arg(long)]
    init: Option<PathBuf>,
    #[arg(long, default_value_t = 1800)]
    steps: u64,
    #[arg(long, default_value_t = 16)]
    batch_size: usize,
    /// Peak learning rate, reached after the warm-up.
    #[arg(long, default_value_t = 6e-4)]
    lr: f64,
    #[arg(long, default_value_t = 1e-5)]
    min_lr: f64,
    /// Warm-up steps (default: 5 % of --steps).
    #[arg(long)]
    warmup: Option<u64>,
    /// Horizon of the cosine when longer than --steps: the cosine of a longer plan, cut short
    /// by --cooldown (lets a run be shortened, while its cool-down has not begun, and still
    /// be exactly reproducible by one command).
    #[arg(long)]
    cosine_steps: Option<u64>,
    /// The last N steps decay linearly to --min-lr.
    #[arg(long, default_value_t = 0)]
    cooldown: u64,
    #[arg(long, default_value_t = 0.05)]
    weight_decay: f64,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Root of the real maps (the folder with r2v-floorplans/, kth-mapex/, ...).
    #[arg(long, default_value = "../shared/data")]
    data_root: PathBuf,
    /// Real sources to train on (permissive licences and the training split only, always;
    /// KTH and IPA are evaluation-only). Each source is drawn equally often, whatever its size.
    #[arg(long, value_delimiter = ',', default_value = "r2v,slam")]
    sources: Vec<String>,
    /// Read the decoder's outputs as RGB or as class logits.
    #[arg(long, value_enum, default_value = "rgb")]
    output: Output,
    /// Logit added to the class of the nearest visible pixel before the softmax (class-logit
    /// models; written to config.json, and the server adds it too): the model learns where the
    /// nearest-known fill is wrong instead of a whole map. Default: the preset's or --init's.
    #[arg(long)]
    nearest_prior: Option<f32>,
    /// Distance bands of the prior (upper edges in px, comma-separated; the last band is
    /// open), each with its own weight, starting at --nearest-prior (written to config.json).
    #[arg(long, value_delimiter = ',')]
    prior_bands: Vec<f32>,
    /// Train the prior's weights (one per band) with the network.
    #[arg(long)]
    learn_prior: bool,
    /// Cross-entropy weights of occupied, free, outside (class-logit models).
    #[arg(long, value_delimiter = ',', default_value = "1,1,1")]
    class_weights: Vec<f32>,
    /// Also train on every R2V plan with its doors open (gaps in the walls).
    #[arg(long)]
    r2v_door_gaps: bool,
    /// Metres per pixel at which SLAM maps are cut into windows; several values give crops
    /// of each map at several scales.
    #[arg(long, value_delimiter = ',', default_value = "0.1")]
    slam_resolutions: Vec<f64>,
    /// Random zoom in [1 - s, 1 + s] per sample (0: off).
    #[arg(long, default_value_t = 0.0)]
    scale_jitter: f64,
    /// Probability that a sample's walls are thickened by one pixel.
    #[arg(long, default_value_t = 0.0)]
    thicken: f64,
    /// Probability that a sample is translated by up to half its side (uncovered: outside), so
    /// the map's edge is not always an outside margin.
    #[arg(long, default_value_t = 0.0)]
    shift: f64,
    /// Probability that a sample is a random window of 1/2 to 4/5 of its side, enlarged to
    /// the full map, so the map's edge runs through the building, as in a robot's map window.
    #[arg(long, default_value_t = 0.0)]
    crop: f64,
    /// Train on generated maps only.
    #[arg(long)]
    no_real: bool,
    /// Share of samples drawn from the procedural generator (the rest from real maps).
    #[arg(long, default_value_t = 0.5)]
    generated_fraction: f64,
    /// Disable the random flips and quarter turns.
    #[arg(long)]
    no_augment: bool,
    /// Loss weight of pixels whose target is a wall (occupied); others weigh 1. Above 1 it
    /// keeps the thin walls from being averaged away by the MSE.
    #[arg(long, default_value_t = 1.0)]
    occupied_weight: f32,
    /// Relative weights of random 75 % masks, FoV rings (1-3) and footprint unions.
    #[arg(long, value_delimiter = ',', default_value = "1,1,1")]
    mask_weights: Vec<f64>,
    /// Save a checkpoint every this many minutes (and at the end).
    #[arg(long, default_value_t = 5.0)]
    checkpoint_minutes: f64,
    /// Also save every this many steps (0: only by time).
    #[arg(long, default_value_t = 0)]
    checkpoint_steps: u64,
    /// Stop this session after so many minutes (checkpointed; rerun the command to continue).
    #[arg(long)]
    max_minutes: Option<f64>,
    /// Print a plain log line every this many steps (for logs of non-interactive runs).
    #[arg(long, default_value_t = 10)]
    log_every: u64,
    /// What runs the updates: the fused CPU step, or candle's autograd (the reference it is
    /// tested against; slower). A resumed run keeps the backend it started on.
    #[arg(long, value_enum, default_value = "fused")]
    backend: BackendArg,
    /// Shards the fused step cuts each batch into (default: one per thread). The run's
    /// numbers depend on it, not on the thread count, so a run resumed on another machine
    /// continues exactly.
    #[arg(long)]
    shards: Option<usize>,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum BackendArg {
    Fused,
    Reference,
}

fn source_of(name: &str) -> Result<Source> {
    Ok(match Source::from_name(name) {
        Some(s @ (Source::R2v | Source::Slam | Source::Drawn | Source::Simulated)) => s,
        Some(Source::Kth) => bail!(
            "kth is research-use only (the KTH floor plans carry no licence of their own): \
             it may be used for evaluation, never for the shipped model's training"
        ),
        Some(Source::Ipa) => {
            bail!("ipa is non-commercial: it may be used for evaluation, never for training")
        }
        _ => bail!("unknown training source `{name}` (r2v, slam, drawn, simulated)"),
    })
}

/// The variants of one source to load: R2V closed (and open when asked), SLAM at each
/// resolution.
fn variants(args: &Args, source: Source) -> Vec<LoadOptions> {
    let base = LoadOptions {
        sources: vec![source],
        ..LoadOptions::train()
    };
    match source {
        Source::R2v if args.r2v_door_gaps => vec![
            base.clone(),
            LoadOptions {
                r2v_door_gaps: true,
                ..base
            },
        ],
        s if s.is_metric() => args
            .slam_resolutions
            .iter()
            .map(|&r| LoadOptions {
                slam_resolution: r,
                ..base.clone()
            })
            .collect(),
        _ => vec![base],
    }
}

fn training_data(args: &Args, size: usize) -> Result<TrainData> {
    let mut groups = Vec::new();
    if !args.no_real {
        if !args.data_root.is_dir() {
            bail!(
                "--data-root {} is not a directory (it should hold r2v-floorplans/, slam-maps/, ...)",
                args.data_root.display()
            );
        }
        let sources = args
            .sources
            .iter()
            .map(|s| source_of(s.trim()))
            .collect::<Result<Vec<_>>>()?;
        let mut per_source: BTreeMap<String, usize> = BTreeMap::new();
        for source in sources {
            let mut group = Vec::new();
            for opts in variants(args, source) {
                let samples = Dataset::load(&args.data_root, &opts).with_context(|| {
                    format!("loading training maps from {}", args.data_root.display())
                })?;
                for s in &samples {
                    // The loader filters already; checked again because a leak here would put
                    // validation, research-only or non-commercial maps into shipped weights.
                    if s.split() != Split::Train
                        || !s.licence.is_permissive()
                        || matches!(s.source, Source::Kth | Source::Ipa)
                    {
                        bail!(
                            "loader returned {} ({:?}, {:?}): refusing to train on it",
                            s.id,
                            s.split(),
                            s.licence
                        );
                    }
                }
                *per_source.entry(source.name().to_string()).or_default() += samples.len();
                group.extend(samples.into_iter().map(|s| s.map));
            }
            if group.is_empty() {
                bail!(
                    "source `{}` has no training maps under {}: check --data-root, or leave the \
                     source out of --sources",
                    source.name(),
                    args.data_root.display()
                );
            }
            if size != mapmae::grid::MAP_SIZE {
                group = group
                    .iter()
                    .map(|m| mapmae_clients::dataset::resample_priority(m, size, size))
                    .collect::<std::result::Result<_, _>>()?;
            }
            groups.push(group);
        }
        eprintln!(
            "real training maps: {} {:?}",
            groups.iter().map(Vec::len).sum::<usize>(),
            per_source
        );
    }
    let params = GeneratorParams {
        size,
        ..GeneratorParams::default()
    };
    let no_real = groups.iter().all(Vec::is_empty);
    let generator: Option<Generator> = if args.generated_fraction > 0.0 || no_real {
        params
            .validate()
            .context("procedural generator parameters for this map size")?;
        Some(Arc::new(move |seed| {
            procgen::generate(&params, seed).map_err(|e| e.to_string())
        }))
    } else {
        None
    };
    let data = TrainData::grouped(
        groups,
        generator,
        args.generated_fraction,
        !args.no_augment,
        size,
    )?;
    Ok(data.with_jitter(Jitter {
        scale: args.scale_jitter,
        thicken: args.thicken,
        shift: args.shift,
        crop: args.crop,
    })?)
}

fn config(args: &Args) -> Result<TrainConfig> {
    let model = match args.preset {
        Preset::CompactMap => MaeConfig::compact_map(),
        Preset::SmallMap => MaeConfig::small_map(),
        Preset::TinyTest => MaeConfig::tiny_test(),
        Preset::VitBase => MaeConfig::vit_base(),
    };
    let model = match &args.init {
        Some(dir) => MaeConfig::from_file(&dir.join("config.json"))?,
        None => model,
    };
    let mut model = model;
    model.output = match args.output {
        Output::Rgb => OutputKind::RgbRegression,
        Output::ClassLogits => OutputKind::ClassLogits,
    };
    if let Some(w) = args.nearest_prior {
        model.nearest_prior = w;
    }
    if !args.prior_bands.is_empty() {
        model.prior_edges = args.prior_bands.clone();
        model.prior_weights = vec![model.nearest_prior; args.prior_bands.len() + 1];
    }
    let mut cfg = TrainConfig::new(model, args.steps, args.seed);
    match args.class_weights.as_slice() {
        [o, f, u] => cfg.class_weights = [*o, *f, *u],
        _ => bail!("--class-weights takes three numbers: occupied,free,outside"),
    }
    cfg.batch_size = args.batch_size;
    cfg.schedule.base_lr = args.lr;
    cfg.schedule.min_lr = args.min_lr;
    if let Some(w) = args.warmup {
        cfg.schedule.warmup_steps = w;
    }
    cfg.schedule.cosine_steps = args.cosine_steps;
    cfg.schedule.cooldown_steps = args.cooldown;
    if let (Some(c), None) = (args.cosine_steps, args.warmup) {
        // The default warm-up follows the plan, not the cut.
        cfg.schedule.warmup_steps = (c / 20).max(1).min(args.steps);
    }
    cfg.adamw.weight_decay = args.weight_decay;
    cfg.learn_prior = args.learn_prior;
    cfg.occupied_weight = args.occupied_weight;
    match args.mask_weights.as_slice() {
        [r, f, p] => {
            cfg.masks.random_weight = *r;
            cfg.masks.fov_weight = *f;
            cfg.masks.footprint_weight = *p;
        }
        _ => bail!("--mask-weights takes three numbers: random,fov,footprints"),
    }
    cfg.validate()?;
    Ok(cfg)
}

/// Samples per second and the loss, each smoothed over the last steps, for the progress bar.
#[derive(Default)]
struct Rate {
    last: Option<Instant>,
    per_s: f64,
    loss: f32,
}

impl Rate {
    const KEEP: f64 = 0.9;

    fn tick(&mut self, samples: usize) -> f64 {
        let now = Instant::now();
        if let Some(t) = self.last.replace(now) {
            let r = samples as f64 / (now - t).as_secs_f64().max(1e-9);
            self.per_s = if self.per_s == 0.0 {
                r
            } else {
                Self::KEEP * self.per_s + (1.0 - Self::KEEP) * r
            };
        }
        self.per_s
    }

    fn loss(&mut self, loss: f32) -> f32 {
        let k = Self::KEEP as f32;
        self.loss = if self.loss == 0.0 {
            loss
        } else {
            k * self.loss + (1.0 - k) * loss
        };
        self.loss
    }
}

fn main() -> Result<()> {
    let args = Args::parse();
    let device = Device::Cpu;
    let ckpt_dir = args.run_dir.join("checkpoint");
    // Everything the command line decides is checked, and the data loaded, before the run
    // directory is touched: a typo must not cost an old run (--fresh) or leave an empty one.
    let cfg = config(&args)?;
    let data = training_data(&args, cfg.model.image_size)?;
    if args.fresh && args.run_dir.exists() {
        std::fs::remove_dir_all(&args.run_dir)
            .with_context(|| format!("removing {}", args.run_dir.display()))?;
    }
    std::fs::create_dir_all(&args.run_dir)?;
    let mut trainer = match find_checkpoint(&ckpt_dir) {
        Some(_) => {
            let t = Trainer::resume_with_schedule(&ckpt_dir, data, &device, cfg.schedule)?;
            if t.config() != &cfg {
                bail!(
                    "{} was made with other options; rerun with the same options, or --fresh",
                    ckpt_dir.display()
                );
            }
            eprintln!(
                "resuming at step {} ({:.0} s so far)",
                t.steps_done(),
                t.elapsed_secs()
            );
            t
        }
        None => {
            let start = match &args.init {
                Some(dir) => Start::Checkpoint(dir.clone()),
                None => Start::Scratch,
            };
            let backend = match args.backend {
                BackendArg::Reference => Backend::Reference,
                BackendArg::Fused => match args.shards {
                    Some(0) => bail!("--shards must be at least 1"),
                    Some(shards) => Backend::Fused { shards },
                    None => Backend::fused(),
                },
            };
            Trainer::with_backend(cfg.clone(), &start, data, &device, backend)?
        }
    };
    eprintln!(
        "model: {} parameters; batch {}, {} steps, peak lr {:e}; {:?} on {} threads",
        trainer.config().model.parameter_count(),
        cfg.batch_size,
        cfg.schedule.total_steps,
        cfg.schedule.base_lr,
        trainer.backend(),
        rayon::current_num_threads()
    );
    let mut log = LossLog::open(&args.run_dir.join("loss.csv"), trainer.steps_done())?;
    let bar = ProgressBar::new(cfg.schedule.total_steps);
    bar.set_position(trainer.steps_done());
    bar.set_style(
        ProgressStyle::with_template(
            "{bar:30} {pos}/{len} steps [{elapsed_precise}, {eta_precise} left] {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let session = Instant::now();
    let every = Duration::from_secs_f64(args.checkpoint_minutes.max(0.1) * 60.0);
    let mut last_save = Instant::now();
    let mut recent = Vec::new();
    let mut rate = Rate::default();
    while !trainer.is_done() {
        let s = trainer.step()?;
        log.append(&s, trainer.elapsed_secs())?;
        recent.push(s.loss);
        bar.set_position(s.step);
        let per_s = rate.tick(cfg.batch_size);
        bar.set_message(format!(
            "{per_s:.0} samples/s, loss {:.4}, lr {:.2e}",
            rate.loss(s.loss),
            s.lr
        ));
        if args.log_every > 0 && s.step % args.log_every == 0 {
            let mean = recent.iter().sum::<f32>() / recent.len() as f32;
            recent.clear();
            bar.suspend(|| {
                println!(
                    "step {} loss {:.4} (mean of last {}) lr {:.3e} elapsed {:.0} s",
                    s.step,
                    mean,
                    args.log_every,
                    s.lr,
                    trainer.elapsed_secs()
                )
            });
        }
        let by_steps = args.checkpoint_steps > 0 && s.step % args.checkpoint_steps == 0;
        if by_steps || last_save.elapsed() >= every {
            trainer.save_checkpoint(&ckpt_dir)?;
            last_save = Instant::now();
        }
        if args
            .max_minutes
            .is_some_and(|m| session.elapsed().as_secs_f64() >= m * 60.0)
        {
            trainer.save_checkpoint(&ckpt_dir)?;
            bar.abandon_with_message("session time limit: checkpointed, rerun to continue");
            return Ok(());
        }
    }
    trainer.save_checkpoint(&ckpt_dir)?;
    trainer.export(&args.out)?;
    bar.finish_with_message("done");
    let summary = serde_json::json!({
        "steps": trainer.steps_done(),
        "wall_time_secs": trainer.elapsed_secs(),
        "config": trainer.config(),
        "init": args.init.as_ref().map(|p| p.display().to_string()),
        "output": args.out.display().to_string(),
    });
    std::fs::write(
        args.run_dir.join("summary.json"),
        serde_json::to_string_pretty(&summary)?,
    )?;
    println!(
        "wrote {} after {} steps, {:.1} min of training",
        args.out.display(),
        trainer.steps_done(),
        trainer.elapsed_secs() / 60.0
    );
    Ok(())
}
