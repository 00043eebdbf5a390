//! The training loop: one AdamW update per call on a batch that is a pure function of
//! (run seed, step), checkpoints that hold everything a resumed run needs to continue the
//! interrupted one exactly, and the export of the Hugging Face layout the server loads.
//!
//! The updates run on the fused step by default, candle's autograd when asked (the reference;
//! see [`Backend`]); batches are made ahead on a thread of their own.

use std::fs::OpenOptions;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use std::sync::Arc;

use candle_core::{Device, Tensor};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::data::{normalised_chw, TrainData};
use super::error::{Result, TrainError};
use super::fused::Prepared;
use super::loss::{objective, Objective};
use super::masks::MaskMix;
use super::optim::AdamWConfig;
use super::params;
use super::prefetch::Prefetch;
use super::schedule::LrSchedule;
use mapmae::grid::PatchGrid;
use mapmae::model::{weights, Mae, MaeConfig, Mode};

mod engine;
pub use engine::Backend;
use engine::Engine;

/// Everything that decides a run besides its data.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    pub model: MaeConfig,
    /// Seeds the initialisation and, with the step number, every batch.
    pub seed: u64,
    pub batch_size: usize,
    pub schedule: LrSchedule,
    /// The `lr` field is overwritten by the schedule at every step.
    pub adamw: AdamWConfig,
    pub masks: MaskMix,
    /// Loss weight of pixels whose target is occupied (walls), others weigh 1: see
    /// [`Mae::loss_weighted`]. Checkpoints from before the field resume with 1, the plain loss.
    #[serde(default = "unit_weight")]
    pub occupied_weight: f32,
    /// Cross-entropy weights of (occupied, free, outside), the channel-slot order, for models
    /// whose outputs are class logits; unused by RGB models.
    #[serde(default = "unit_class_weights")]
    pub class_weights: [f32; 3],
    /// Train the prior's per-band weights (the model's `prior_weights`) with the network.
    #[serde(default)]
    pub learn_prior: bool,
}

fn unit_weight() -> f32 {
    1.0
}

fn unit_class_weights() -> [f32; 3] {
    [1.0; 3]
}

impl TrainConfig {
    /// Defaults for a short CPU run: batch 32, peak rate 1e-3 after a 5 % warm-up, cosine to
    /// 1e-5, MAE's AdamW settings, the default mask mix.
    pub fn new(model: MaeConfig, total_steps: u64, seed: u64) -> Self {
        TrainConfig {
            model,
            seed,
            batch_size: 32,
            schedule: LrSchedule {
                base_lr: 1e-3,
                min_lr: 1e-5,
                warmup_steps: (total_steps / 20).max(1).min(total_steps),
                total_steps,
                cosine_steps: None,
                cooldown_steps: 0,
            },
            adamw: AdamWConfig::default(),
            masks: MaskMix::default(),
            occupied_weight: 1.0,
            class_weights: unit_class_weights(),
            learn_prior: false,
        }
    }

    /// What the loss weighs.
    pub fn objective(&self) -> Objective {
        Objective {
            class_weights: self.class_weights,
            occupied_weight: self.occupied_weight,
        }
    }

    pub fn validate(&self) -> Result<()> {
        self.model.validate().map_err(TrainError::Invalid)?;
        if self.batch_size == 0 {
            return Err(TrainError::Invalid("batch size must be positive".into()));
        }
        self.schedule.validate()?;
        self.adamw.validate()?;
        if !(self.occupied_weight.is_finite() && self.occupied_weight > 0.0) {
            return Err(TrainError::Invalid(format!(
                "occupied weight must be a positive number, not {}",
                self.occupied_weight
            )));
        }
        if self
            .class_weights
            .iter()
            .any(|w| !(w.is_finite() && *w > 0.0))
        {
            return Err(TrainError::Invalid(format!(
                "class weights must be positive numbers, not {:?}",
                self.class_weights
            )));
        }
        self.masks.validate()
    }
}

/// Where the weights of a new run come from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Start {
    /// MAE's initialisation, seeded by the run seed.
    Scratch,
    /// Fine-tuning: a directory with `config.json` + `model.safetensors` (a hub ViT-MAE such as
    /// `facebook/vit-mae-base`, or an earlier export). Its architecture replaces `model` of the
    /// run's config.
    Checkpoint(PathBuf),
}

/// What one update did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepStats {
    /// Updates done after this one (1 for the first).
    pub step: u64,
    /// The batch loss before the update.
    pub loss: f32,
    pub lr: f64,
}

pub const STATE_FILE: &str = "trainer_state.json";
pub const OPTIMIZER_FILE: &str = "optimizer.safetensors";
const STATE_FORMAT: &str = "mapmae-trainer-v1";

/// Batches made ahead of the one being trained on.
const PREFETCH_DEPTH: usize = 2;

#[derive(Debug, Serialize, Deserialize)]
struct TrainerState {
    format: String,
    /// Updates done; the next batch is the one of this step number.
    step: u64,
    optimizer_steps: u64,
    elapsed_secs: f64,
    data_fingerprint: String,
    /// How batches are drawn, for a reader of the file: the state is (seed, step).
    rng: String,
    started_from: Option<String>,
    config: TrainConfig,
    /// What ran the updates; a resumed run continues on the same, so it continues exactly.
    #[serde(default = "Backend::before_recorded")]
    backend: Backend,
}

pub struct Trainer {
    cfg: TrainConfig,
    engine: Engine,
    step: u64,
    elapsed_before: f64,
    since: Instant,
    data: Arc<TrainData>,
    device: Device,
    started_from: Option<String>,
    prefetch: Option<Prefetch<Prepared>>,
}

impl Trainer {
    /// A new run on the fused step, one shard per thread.
    pub fn new(cfg: TrainConfig, start: &Start, data: TrainData, device: &Device) -> Result<Self> {
        Self::with_backend(cfg, start, data, device, Backend::fused())
    }

    /// A new run on `backend`.
    pub fn with_backend(
        mut cfg: TrainConfig,
        start: &Start,
        data: TrainData,
        device: &Device,
        backend: Backend,
    ) -> Result<Self> {
        let (tensors, started_from) = match start {
            Start::Scratch => {
                cfg.validate()?;
                (params::init_tensors(&cfg.model, cfg.seed)?, None)
            }
            Start::Checkpoint(dir) => {
                cfg.model = MaeConfig::from_file(&dir.join("config.json"))?;
                cfg.validate()?;
                let t = params::load_tensors(dir, &cfg.model, device)?;
                (t, Some(dir.display().to_string()))
            }
        };
        let now = cfg.clone();
        Self::assemble(
            cfg,
            &now,
            &tensors,
            data,
            device,
            backend,
            0,
            0.0,
            started_from,
            None,
        )
    }

    /// Continues the run saved in `dir` (or in its `.old` twin when a save was interrupted
    /// mid-swap) on the backend it ran on. `data` must be the interrupted run's (checked by
    /// fingerprint).
    pub fn resume(dir: &Path, data: TrainData, device: &Device) -> Result<Self> {
        Self::resume_inner(dir, data, device, None)
    }

    /// [`Trainer::resume`] under a new learning-rate schedule, allowed only when it gives the
    /// same rates for every update already made (e.g. moving a cool-down that has not begun),
    /// so the continued run is exactly a fresh run with the new schedule.
    pub fn resume_with_schedule(
        dir: &Path,
        data: TrainData,
        device: &Device,
        schedule: LrSchedule,
    ) -> Result<Self> {
        Self::resume_inner(dir, data, device, Some(schedule))
    }

    fn resume_inner(
        dir: &Path,
        data: TrainData,
        device: &Device,
        schedule: Option<LrSchedule>,
    ) -> Result<Self> {
        let dir = find_checkpoint(dir).ok_or_else(|| TrainError::State {
            path: dir.to_path_buf(),
            message: format!("no {STATE_FILE} here (nor in a .old twin)"),
        })?;
        let state_path = dir.join(STATE_FILE);
        let text =
            std::fs::read_to_string(&state_path).map_err(|e| TrainError::io(&state_path, e))?;
        let state: TrainerState = serde_json::from_str(&text).map_err(|e| TrainError::State {
            path: state_path.clone(),
            message: e.to_string(),
        })?;
        if state.format != STATE_FORMAT {
            return Err(TrainError::State {
                path: state_path,
                message: format!("format `{}`, expected `{STATE_FORMAT}`", state.format),
            });
        }
        if state.data_fingerprint != data.fingerprint() {
            return Err(TrainError::State {
                path: state_path,
                message: "the training data differ from the interrupted run's (same data root, \
                          sources, generator settings and seed are needed to continue it)"
                    .into(),
            });
        }
        let mut state = state;
        if let Some(new) = schedule {
            new.validate()?;
            if !new.agrees_until(&state.config.schedule, state.step) {
                return Err(TrainError::State {
                    path: state_path,
                    message: format!(
                        "the new learning-rate schedule changes some of the {} updates already made; \
                         only the future may change (e.g. a cool-down that has not started)",
                        state.step
                    ),
                });
            }
            state.config.schedule = new;
        }
        state.config.validate()?;
        let tensors = params::load_tensors(&dir, &state.config.model, device)?;
        // The checkpoint's export holds the prior weights as trained so far; the run's config
        // keeps their starting values (resuming compares it with the command line's).
        let saved = MaeConfig::from_file(&dir.join("config.json"))?;
        let mut now = state.config.clone();
        now.model.prior_weights = saved.prior_weights;
        let opt_path = dir.join(OPTIMIZER_FILE);
        let moments = candle_core::safetensors::load(&opt_path, device)?;
        let trainer = Self::assemble(
            state.config,
            &now,
            &tensors,
            data,
            device,
            state.backend,
            state.step,
            state.elapsed_secs,
            state.started_from,
            Some((&moments, state.optimizer_steps, &opt_path)),
        )?;
        Ok(trainer)
    }

    /// `now` is `cfg` with the model's prior weights as they are at this step.
    #[allow(clippy::too_many_arguments)]
    fn assemble(
        cfg: TrainConfig,
        now: &TrainConfig,
        tensors: &std::collections::HashMap<String, Tensor>,
        data: TrainData,
        device: &Device,
        backend: Backend,
        step: u64,
        elapsed_before: f64,
        started_from: Option<String>,
        moments: Option<(&std::collections::HashMap<String, Tensor>, u64, &Path)>,
    ) -> Result<Self> {
        let size = cfg.model.image_size;
        // A cheap probe: the data must be drawable at the model's size.
        data.draw(&mut ChaCha8Rng::seed_from_u64(0)).and_then(|m| {
            if m.width == size && m.height == size {
                Ok(())
            } else {
                Err(TrainError::Data(format!(
                    "maps are {}x{}, the model takes {size}x{size}",
                    m.width, m.height
                )))
            }
        })?;
        let mut engine = Engine::new(backend, now, tensors, device)?;
        if let Some((m, steps, path)) = moments {
            engine.load_moments(m, steps, path)?;
        }
        Ok(Trainer {
            cfg,
            engine,
            step,
            elapsed_before,
            since: Instant::now(),
            data: Arc::new(data),
            device: device.clone(),
            started_from,
            prefetch: None,
        })
    }

    pub fn config(&self) -> &TrainConfig {
        &self.cfg
    }

    pub fn backend(&self) -> Backend {
        self.engine.backend()
    }

    /// Updates done so far.
    pub fn steps_done(&self) -> u64 {
        self.step
    }

    pub fn is_done(&self) -> bool {
        self.step >= self.cfg.schedule.total_steps
    }

    /// Wall time of the run, summed over all its sessions.
    pub fn elapsed_secs(&self) -> f64 {
        self.elapsed_before + self.since.elapsed().as_secs_f64()
    }

    /// Every tensor of the model under its hub name (copies of the current weights).
    pub fn tensors(&self) -> Result<std::collections::HashMap<String, Tensor>> {
        self.engine.tensors()
    }

    /// The model on the current weights.
    pub fn model(&self, mode: Mode) -> Result<Mae> {
        self.engine.model(&self.cfg, mode, &self.device)
    }

    /// The batch of update `step`: normalised pixels (B, 3, H, W) and each sample's visible
    /// patches. ChaCha8 seeded with the run seed, stream `step + 1` (stream 0 is the
    /// initialisation's), so any step's batch can be rebuilt without replaying the run.
    pub fn batch(&self, step: u64) -> Result<(Tensor, Vec<Vec<usize>>)> {
        let (pixels, visible) = draw_batch(&self.cfg, &self.data, step)?;
        let m = &self.cfg.model;
        let shape = (visible.len(), m.num_channels, m.image_size, m.image_size);
        Ok((Tensor::from_vec(pixels, shape, &self.device)?, visible))
    }

    /// The loss of the current weights on a batch, without updating (monitoring, tests).
    pub fn loss_on(&self, x: &Tensor, visible: &[Vec<usize>]) -> Result<f32> {
        let model = self.model(Mode::Inference)?;
        let logits = model.forward(x, visible)?;
        let cfg = model.config();
        Ok(objective(cfg, &self.cfg.objective(), x, &logits, visible)?.to_scalar::<f32>()?)
    }

    /// The prepared batch of the current step, from the prefetch thread (started, or restarted
    /// after a jump in steps, on demand).
    fn next_batch(&mut self) -> Result<Prepared> {
        if self.prefetch.as_ref().map(Prefetch::next_step) != Some(self.step) {
            let (cfg, data) = (self.cfg.clone(), self.data.clone());
            self.prefetch = Some(Prefetch::start(self.step, PREFETCH_DEPTH, move |step| {
                let (pixels, visible) = draw_batch(&cfg, &data, step)?;
                Prepared::new(&cfg.model, &cfg.objective(), pixels, visible)
            }));
        }
        let p = self.prefetch.as_mut().expect("started above");
        p.take(self.step)
    }

    /// One update on the batch of the current step.
    pub fn step(&mut self) -> Result<StepStats> {
        let lr = self.cfg.schedule.lr(self.step);
        let batch = self.next_batch()?;
        let value = self.engine.step(&self.cfg, &batch, lr, &self.device)?;
        if !value.is_finite() {
            return Err(TrainError::Diverged {
                step: self.step,
                loss: value,
            });
        }
        self.step += 1;
        Ok(StepStats {
            step: self.step,
            loss: value,
            lr,
        })
    }

    /// The model's config as it now is: the run's, with the trained prior weights.
    pub fn model_config(&self) -> MaeConfig {
        let mut m = self.cfg.model.clone();
        if let Some(w) = self.engine.prior_weights() {
            m.prior_weights = w;
        }
        m
    }

    /// `config.json` + `model.safetensors` in the hub layout (what the server loads).
    pub fn export(&self, dir: &Path) -> Result<()> {
        weights::save_checkpoint(dir, &self.model_config(), &self.engine.tensors()?)?;
        Ok(())
    }

    /// The export plus optimiser moments and trainer state, written next to `dir` first and
    /// swapped in by renames, so an interrupted save never leaves a half-written checkpoint.
    pub fn save_checkpoint(&self, dir: &Path) -> Result<()> {
        let partial = sibling(dir, "partial");
        let old = sibling(dir, "old");
        if partial.exists() {
            std::fs::remove_dir_all(&partial).map_err(|e| TrainError::io(&partial, e))?;
        }
        self.export(&partial)?;
        candle_core::safetensors::save(&self.engine.moments()?, partial.join(OPTIMIZER_FILE))?;
        let state = TrainerState {
            format: STATE_FORMAT.into(),
            step: self.step,
            optimizer_steps: self.engine.optimizer_steps(),
            elapsed_secs: self.elapsed_secs(),
            data_fingerprint: self.data.fingerprint(),
            rng: format!(
                "ChaCha8Rng::seed_from_u64({}), stream step + 1 per batch",
                self.cfg.seed
            ),
            started_from: self.started_from.clone(),
            config: self.cfg.clone(),
            backend: self.engine.backend(),
        };
        let text =
            serde_json::to_string_pretty(&state).map_err(|e| TrainError::Invalid(e.to_string()))?;
        let state_path = partial.join(STATE_FILE);
        std::fs::write(&state_path, text).map_err(|e| TrainError::io(&state_path, e))?;
        if old.exists() {
            std::fs::remove_dir_all(&old).map_err(|e| TrainError::io(&old, e))?;
        }
        if dir.exists() {
            std::fs::rename(dir, &old).map_err(|e| TrainError::io(dir, e))?;
        }
        std::fs::rename(&partial, dir).map_err(|e| TrainError::io(&partial, e))?;
        if old.exists() {
            std::fs::remove_dir_all(&old).map_err(|e| TrainError::io(&old, e))?;
        }
        Ok(())
    }
}

/// The pixels and visible sets of update `step`'s batch (see [`Trainer::batch`]).
fn draw_batch(
    cfg: &TrainConfig,
    data: &TrainData,
    step: u64,
) -> Result<(Vec<f32>, Vec<Vec<usize>>)> {
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    rng.set_stream(step.wrapping_add(1));
    let m = &cfg.model;
    let grid = PatchGrid {
        cols: m.grid(),
        rows: m.grid(),
        patch: m.patch_size,
    };
    let b = cfg.batch_size;
    let mut pixels = Vec::with_capacity(b * 3 * m.image_size * m.image_size);
    let mut visible = Vec::with_capacity(b);
    for _ in 0..b {
        let map = data.draw(&mut rng)?;
        pixels.extend(normalised_chw(&map));
        visible.push(cfg.masks.draw_visible(&grid, &mut rng)?);
    }
    Ok((pixels, visible))
}

fn sibling(dir: &Path, suffix: &str) -> PathBuf {
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "checkpoint".into());
    dir.with_file_name(format!("{name}.{suffix}"))
}

/// The directory holding a complete checkpoint: `dir`, or its `.old` twin when a save died
/// between its two renames.
pub fn find_checkpoint(dir: &Path) -> Option<PathBuf> {
    [dir.to_path_buf(), sibling(dir, "old")]
        .into_iter()
        .find(|d| d.join(STATE_FILE).is_file())
}

/// The loss log, `step,loss,lr,elapsed_s` per update. On resume, rows past the checkpoint's
/// step (written after the last save by the run that died) are dropped, so the log matches the
/// continued run.
pub struct LossLog {
    file: std::fs::File,
    path: PathBuf,
}

const LOG_HEADER: &str = "step,loss,lr,elapsed_s";

impl LossLog {
    pub fn open(path: &Path, keep_through_step: u64) -> Result<Self> {
        let mut kept = vec![LOG_HEADER.to_string()];
        if keep_through_step > 0 && path.is_file() {
            let text = std::fs::read_to_string(path).map_err(|e| TrainError::io(path, e))?;
            kept.extend(
                text.lines()
                    .skip(1)
                    .filter(|l| {
                        l.split(',')
                            .next()
                            .and_then(|s| s.parse::<u64>().ok())
                            .is_some_and(|s| s <= keep_through_step)
                    })
                    .map(str::to_string),
            );
        }
        if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent).map_err(|e| TrainError::io(parent, e))?;
        }
        let mut body = kept.join("\n");
        body.push('\n');
        std::fs::write(path, body).map_err(|e| TrainError::io(path, e))?;
        let file = OpenOptions::new()
            .append(true)
            .open(path)
            .map_err(|e| TrainError::io(path, e))?;
        Ok(LossLog {
            file,
            path: path.to_path_buf(),
        })
    }

    pub fn append(&mut self, s: &StepStats, elapsed_secs: f64) -> Result<()> {
        writeln!(
            self.file,
            "{},{},{:.6e},{:.3}",
            s.step, s.loss, s.lr, elapsed_secs
        )
        .map_err(|e| TrainError::io(&self.path, e))
    }
}

#[cfg(test)]
mod tests;
