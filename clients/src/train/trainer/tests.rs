//! Trainer tests on the tiny 32 px model: the loss falls, exports reload to the same outputs,
//! the two forward modes agree, and a resumed run equals the uninterrupted one.

use std::sync::Arc;

use candle_core::Device;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::*;
use crate::train::data::Generator;
use crate::train::loss::{class_loss, loss, loss_weighted, occupied_weights};
use mapmae::grid::{Class, ClassMap};

/// A walled rectangular room with one inner wall and a door, on an outside background.
fn room(seed: u64, size: usize) -> Result<ClassMap> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut m = ClassMap::filled(size, size, Class::Outside);
    let x0 = rng.random_range(0..size / 4);
    let y0 = rng.random_range(0..size / 4);
    let x1 = rng.random_range(3 * size / 4..size);
    let y1 = rng.random_range(3 * size / 4..size);
    for y in y0..=y1 {
        for x in x0..=x1 {
            let wall = x == x0 || x == x1 || y == y0 || y == y1;
            m.set(x, y, if wall { Class::Occupied } else { Class::Free });
        }
    }
    let split = rng.random_range(x0 + 3..x1 - 3);
    let door = rng.random_range(y0 + 2..y1 - 3);
    for y in y0..=y1 {
        if !(door..door + 3).contains(&y) {
            m.set(split, y, Class::Occupied);
        }
    }
    Ok(m)
}

fn tiny_data(augment: bool) -> TrainData {
    let real: Vec<ClassMap> = (0..6).map(|s| room(1000 + s, 32).unwrap()).collect();
    let gen: Generator = Arc::new(|seed| room(seed, 32).map_err(|e| e.to_string()));
    TrainData::new(real, Some(gen), 0.5, augment, 32).unwrap()
}

fn tiny_config(steps: u64) -> TrainConfig {
    let mut cfg = TrainConfig::new(MaeConfig::tiny_test(), steps, 7);
    cfg.batch_size = 8;
    cfg.schedule.base_lr = 3e-3;
    cfg.schedule.warmup_steps = 3;
    cfg
}

fn max_abs_diff(a: &Tensor, b: &Tensor) -> f32 {
    (a - b)
        .unwrap()
        .abs()
        .unwrap()
        .flatten_all()
        .unwrap()
        .max(0)
        .unwrap()
        .to_scalar::<f32>()
        .unwrap()
}

#[test]
fn a_few_steps_lower_the_loss_deterministically() {
    let dev = Device::Cpu;
    let mut t = Trainer::new(tiny_config(60), &Start::Scratch, tiny_data(true), &dev).unwrap();
    // A held-out batch (a step number training never reaches).
    let (x, vis) = t.batch(10_000).unwrap();
    let before = t.loss_on(&x, &vis).unwrap();
    let mut losses = Vec::new();
    while !t.is_done() {
        losses.push(t.step().unwrap().loss);
    }
    let after = t.loss_on(&x, &vis).unwrap();
    // The bar: predicting every pixel as the batch's mean colour, i.e. knowing the colour
    // statistics but nothing about where walls and rooms are.
    let model = t.model(Mode::Inference).unwrap();
    let mean = x
        .mean_keepdim(0)
        .unwrap()
        .mean_keepdim(2)
        .unwrap()
        .mean_keepdim(3)
        .unwrap();
    let flat = mapmae::model::imaging::patchify(
        &mean.broadcast_as(x.shape()).unwrap().contiguous().unwrap(),
        8,
    )
    .unwrap();
    let constant = loss(model.config(), &x, &flat, &vis)
        .unwrap()
        .to_scalar::<f32>()
        .unwrap();
    eprintln!("held-out loss {before} -> {after}; mean-colour predictor {constant}");
    assert!(
        after < constant,
        "held-out loss {after} is not below the mean-colour predictor's {constant}"
    );
    assert!(after < before, "held-out loss {before} -> {after}");
    let first: f32 = losses[..3].iter().sum::<f32>() / 3.0;
    let last: f32 = losses[losses.len() - 3..].iter().sum::<f32>() / 3.0;
    assert!(last < first, "training loss {first} -> {last}");

    // Same seed, same run.
    let mut again = Trainer::new(tiny_config(60), &Start::Scratch, tiny_data(true), &dev).unwrap();
    let replay: Vec<f32> = (0..5).map(|_| again.step().unwrap().loss).collect();
    assert_eq!(replay, losses[..5].to_vec());
}

#[test]
fn export_reloads_to_identical_outputs_and_modes_agree() {
    let dev = Device::Cpu;
    let mut t = Trainer::new(tiny_config(10), &Start::Scratch, tiny_data(false), &dev).unwrap();
    for _ in 0..3 {
        t.step().unwrap();
    }
    let dir = tempfile::tempdir().unwrap();
    t.export(dir.path()).unwrap();
    let loaded = Mae::load_dir(dir.path(), &dev).unwrap();
    assert_eq!(loaded.config(), &t.config().model);
    let (x, vis) = t.batch(99).unwrap();
    let ours = t.model(Mode::Inference).unwrap().forward(&x, &vis).unwrap();
    let theirs = loaded.forward(&x, &vis).unwrap();
    assert_eq!(max_abs_diff(&ours, &theirs), 0.0);

    // The saved position tables are the real sin-cos ones, not zeros.
    let saved = candle_core::safetensors::load(dir.path().join("model.safetensors"), &dev).unwrap();
    let pos = saved["vit.embeddings.position_embeddings"]
        .flatten_all()
        .unwrap()
        .to_vec1::<f32>()
        .unwrap();
    assert_eq!(pos, weights::sincos_table(64, 4));

    // Differentiable ops (training) and fused kernels (inference) compute the same function.
    let train = t.model(Mode::Training).unwrap().forward(&x, &vis).unwrap();
    let d = max_abs_diff(&train, &ours);
    assert!(d < 1e-5, "training vs inference forward differ by {d}");
}

#[test]
fn position_tables_are_not_trained() {
    let dev = Device::Cpu;
    let mut t = Trainer::new(tiny_config(5), &Start::Scratch, tiny_data(false), &dev).unwrap();
    let before = t.tensors().unwrap();
    t.step().unwrap();
    t.step().unwrap();
    let after = t.tensors().unwrap();
    for name in params::FIXED_TABLES {
        assert_eq!(
            max_abs_diff(&before[name], &after[name]),
            0.0,
            "{name} moved"
        );
    }
    let q = "vit.encoder.layer.0.attention.attention.query.weight";
    assert!(
        max_abs_diff(&before[q], &after[q]) > 0.0,
        "query weights did not move"
    );
}

#[test]
fn resume_continues_the_interrupted_run_exactly() {
    let dev = Device::Cpu;
    let mut straight =
        Trainer::new(tiny_config(8), &Start::Scratch, tiny_data(true), &dev).unwrap();
    let reference: Vec<f32> = (0..6).map(|_| straight.step().unwrap().loss).collect();

    let dir = tempfile::tempdir().unwrap();
    let ckpt = dir.path().join("checkpoint");
    let mut first = Trainer::new(tiny_config(8), &Start::Scratch, tiny_data(true), &dev).unwrap();
    let mut losses: Vec<f32> = (0..3).map(|_| first.step().unwrap().loss).collect();
    first.save_checkpoint(&ckpt).unwrap();
    // A later save replaces the earlier one in place.
    first.save_checkpoint(&ckpt).unwrap();
    drop(first);
    assert!(!sibling(&ckpt, "old").exists() && !sibling(&ckpt, "partial").exists());

    let mut resumed = Trainer::resume(&ckpt, tiny_data(true), &dev).unwrap();
    assert_eq!(resumed.steps_done(), 3);
    losses.extend((0..3).map(|_| resumed.step().unwrap().loss));
    assert_eq!(losses, reference);
    let (a, b) = (straight.tensors().unwrap(), resumed.tensors().unwrap());
    for (name, t) in &a {
        assert_eq!(
            max_abs_diff(t, &b[name]),
            0.0,
            "{name} differs after resume"
        );
    }

    // Other data: refused rather than silently continuing a different run.
    let other = TrainData::new(vec![room(1, 32).unwrap()], None, 0.0, true, 32).unwrap();
    let err = Trainer::resume(&ckpt, other, &dev)
        .err()
        .expect("resume with other data must fail");
    assert!(err.to_string().contains("training data differ"), "{err}");

    // Fine-tuning starts from the checkpoint's weights (step 0, fresh optimiser).
    let tuned = Trainer::new(
        tiny_config(8),
        &Start::Checkpoint(ckpt.clone()),
        tiny_data(true),
        &dev,
    )
    .unwrap();
    let (x, vis) = tuned.batch(50).unwrap();
    assert_eq!(tuned.steps_done(), 0);
    assert_eq!(
        tuned.loss_on(&x, &vis).unwrap(),
        resumed_loss_at_3(&ckpt, &x, &vis)
    );
}

fn resumed_loss_at_3(ckpt: &Path, x: &Tensor, vis: &[Vec<usize>]) -> f32 {
    let model = Mae::load_dir(ckpt, &Device::Cpu).unwrap();
    let logits = model.forward(x, vis).unwrap();
    loss(model.config(), x, &logits, vis)
        .unwrap()
        .to_scalar::<f32>()
        .unwrap()
}

#[test]
fn loss_log_drops_rows_past_the_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("loss.csv");
    let mut log = LossLog::open(&path, 0).unwrap();
    for step in 1..=5 {
        log.append(
            &StepStats {
                step,
                loss: step as f32,
                lr: 1e-3,
            },
            step as f64,
        )
        .unwrap();
    }
    drop(log);
    let mut log = LossLog::open(&path, 3).unwrap();
    log.append(
        &StepStats {
            step: 4,
            loss: 0.5,
            lr: 1e-3,
        },
        9.0,
    )
    .unwrap();
    drop(log);
    let text = std::fs::read_to_string(&path).unwrap();
    let steps: Vec<&str> = text.lines().map(|l| l.split(',').next().unwrap()).collect();
    assert_eq!(steps, vec!["step", "1", "2", "3", "4"]);
    assert!(text.lines().last().unwrap().starts_with("4,0.5,"));
}

#[test]
fn bad_options_are_refused() {
    let dev = Device::Cpu;
    let mut cfg = tiny_config(10);
    cfg.batch_size = 0;
    assert!(Trainer::new(cfg, &Start::Scratch, tiny_data(false), &dev).is_err());
    let big = TrainData::new(
        vec![ClassMap::filled(64, 64, Class::Free)],
        None,
        0.0,
        false,
        64,
    )
    .unwrap();
    let err = Trainer::new(tiny_config(10), &Start::Scratch, big, &dev)
        .err()
        .unwrap();
    assert!(err.to_string().contains("64x64"), "{err}");
    let missing = Trainer::new(
        tiny_config(10),
        &Start::Checkpoint("/nonexistent".into()),
        tiny_data(false),
        &dev,
    );
    assert!(missing.is_err());
}

#[test]
fn resume_may_change_only_the_future_schedule() {
    let dev = Device::Cpu;
    let mut planned = tiny_config(12);
    planned.schedule.warmup_steps = 2;
    // The same run planned for 12 steps, cut to 8 with a 3-step cool-down from step 5.
    let mut cut = planned.clone();
    cut.schedule.total_steps = 8;
    cut.schedule.cosine_steps = Some(12);
    cut.schedule.cooldown_steps = 3;
    let mut fresh = Trainer::new(cut.clone(), &Start::Scratch, tiny_data(true), &dev).unwrap();
    let reference: Vec<f32> =
        std::iter::from_fn(|| (!fresh.is_done()).then(|| fresh.step().unwrap().loss)).collect();
    assert_eq!(reference.len(), 8);

    let dir = tempfile::tempdir().unwrap();
    let ckpt = dir.path().join("checkpoint");
    let mut first = Trainer::new(planned.clone(), &Start::Scratch, tiny_data(true), &dev).unwrap();
    let mut losses: Vec<f32> = (0..4).map(|_| first.step().unwrap().loss).collect();
    first.save_checkpoint(&ckpt).unwrap();
    let mut resumed =
        Trainer::resume_with_schedule(&ckpt, tiny_data(true), &dev, cut.schedule).unwrap();
    while !resumed.is_done() {
        losses.push(resumed.step().unwrap().loss);
    }
    assert_eq!(losses, reference);
    assert_eq!(resumed.config(), &cut);

    // A schedule that rewrites updates already made is refused.
    let mut past = planned.schedule;
    past.base_lr *= 2.0;
    let err = Trainer::resume_with_schedule(&ckpt, tiny_data(true), &dev, past)
        .err()
        .expect("must refuse");
    assert!(err.to_string().contains("already made"), "{err}");
}

/// The wall-weighted objective: weight 1 is the plain MAE loss, and a larger weight is the
/// weighted mean computed by hand (occupied pixels found from the normalised red channel).
#[test]
fn occupied_weight_reweights_only_wall_pixels() {
    let dev = Device::Cpu;
    let t = Trainer::new(tiny_config(5), &Start::Scratch, tiny_data(false), &dev).unwrap();
    let (x, vis) = t.batch(3).unwrap();
    let model = t.model(Mode::Inference).unwrap();
    let logits = model.forward(&x, &vis).unwrap();
    let plain = loss(model.config(), &x, &logits, &vis)
        .unwrap()
        .to_scalar::<f32>()
        .unwrap();
    let ones = occupied_weights(&x, 1.0).unwrap();
    let same = loss_weighted(model.config(), &x, &logits, &vis, Some(&ones))
        .unwrap()
        .to_scalar::<f32>()
        .unwrap();
    assert!((plain - same).abs() < 1e-5 * plain, "{plain} vs {same}");

    let w = occupied_weights(&x, 4.0).unwrap();
    let weighted = loss_weighted(model.config(), &x, &logits, &vis, Some(&w))
        .unwrap()
        .to_scalar::<f32>()
        .unwrap();
    // By hand, pixel by pixel over the masked patches.
    let cfg = &t.config().model;
    let (p, g, s) = (cfg.patch_size, cfg.grid(), cfg.image_size);
    let img = mapmae::model::imaging::unpatchify(&logits, p, g, 3).unwrap();
    let xs: Vec<f32> = x.flatten_all().unwrap().to_vec1().unwrap();
    let ys: Vec<f32> = img.flatten_all().unwrap().to_vec1().unwrap();
    let (mut num, mut den, mut walls) = (0f64, 0f64, 0usize);
    for (b, set) in vis.iter().enumerate() {
        for py in 0..g {
            for px in 0..g {
                if set.contains(&(py * g + px)) {
                    continue;
                }
                for yy in py * p..(py + 1) * p {
                    for xx in px * p..(px + 1) * p {
                        let at = |c: usize| ((b * 3 + c) * s + yy) * s + xx;
                        let wall = xs[at(0)] > 0.0;
                        walls += wall as usize;
                        let wt = if wall { 4.0 } else { 1.0 };
                        for c in 0..3 {
                            let d = (ys[at(c)] - xs[at(c)]) as f64;
                            num += wt * d * d;
                            den += wt;
                        }
                    }
                }
            }
        }
    }
    assert!(walls > 0, "the batch has no hidden wall pixels");
    let expect = (num / den) as f32;
    assert!(
        (weighted - expect).abs() < 1e-4 * expect,
        "{weighted} vs {expect}"
    );
    assert!(
        (weighted - plain).abs() > 1e-3 * plain,
        "weighting changed nothing"
    );

    let mut cfg = tiny_config(5);
    cfg.occupied_weight = 0.0;
    assert!(cfg.validate().is_err());
}

/// A class-logit model trains on the cross-entropy: after a short run its held-out loss is
/// below that of the best constant answer, the class frequencies of the batch itself.
#[test]
fn a_class_logit_model_learns_more_than_the_class_frequencies() {
    use mapmae::model::config::OutputKind;
    let dev = Device::Cpu;
    let mut cfg = tiny_config(60);
    cfg.model.output = OutputKind::ClassLogits;
    let mut t = Trainer::new(cfg, &Start::Scratch, tiny_data(true), &dev).unwrap();
    let (x, vis) = t.batch(10_000).unwrap();
    let before = t.loss_on(&x, &vis).unwrap();
    while !t.is_done() {
        t.step().unwrap();
    }
    let after = t.loss_on(&x, &vis).unwrap();
    let onehot = x
        .gt(0f64)
        .unwrap()
        .to_dtype(candle_core::DType::F32)
        .unwrap();
    let freq: Vec<f32> = onehot
        .sum((0, 2, 3))
        .unwrap()
        .to_vec1::<f32>()
        .unwrap()
        .iter()
        .map(|n| n / (x.dims()[0] * 32 * 32) as f32)
        .collect();
    let cfg = &t.config().model;
    let (l, pp) = (cfg.num_patches(), cfg.patch_size * cfg.patch_size);
    let prior: Vec<f32> = (0..x.dims()[0] * l * pp)
        .flat_map(|_| freq.iter().map(|f| f.max(1e-6).ln()))
        .collect();
    let prior = Tensor::from_vec(prior, (x.dims()[0], l, pp * 3), &dev).unwrap();
    let constant = class_loss(cfg, &x, &prior, &vis, [1.0; 3])
        .unwrap()
        .to_scalar::<f32>()
        .unwrap();
    eprintln!("held-out cross-entropy {before} -> {after}; class frequencies {constant}");
    assert!(after < before, "{before} -> {after}");
    assert!(
        after < constant,
        "{after} is not below the prior's {constant}"
    );
}

/// A trained, banded prior: its weights move, resume continues them exactly (they come back
/// from the checkpoint's config, not the run's starting values), and the export's config
/// carries them for the server.
#[test]
fn a_trained_banded_prior_moves_resumes_exactly_and_is_exported() {
    let dev = Device::Cpu;
    let cfg = || {
        let mut c = tiny_config(6);
        c.model.output = mapmae::model::config::OutputKind::ClassLogits;
        c.model.nearest_prior = 1.0;
        c.model.prior_edges = vec![2.0, 6.0];
        c.model.prior_weights = vec![1.0; 3];
        c.learn_prior = true;
        c.schedule.base_lr = 5e-2;
        c
    };
    let mut straight = Trainer::new(cfg(), &Start::Scratch, tiny_data(true), &dev).unwrap();
    let want: Vec<f32> = (0..6).map(|_| straight.step().unwrap().loss).collect();
    let learnt = straight.model_config().prior_weights;
    assert!(learnt.iter().any(|&w| (w - 1.0).abs() > 1e-3), "{learnt:?}");

    let dir = tempfile::tempdir().unwrap();
    let ckpt = dir.path().join("checkpoint");
    let mut first = Trainer::new(cfg(), &Start::Scratch, tiny_data(true), &dev).unwrap();
    let mut got: Vec<f32> = (0..3).map(|_| first.step().unwrap().loss).collect();
    first.save_checkpoint(&ckpt).unwrap();
    drop(first);
    let mut resumed = Trainer::resume(&ckpt, tiny_data(true), &dev).unwrap();
    assert_eq!(
        resumed.config(),
        &cfg(),
        "the run's config keeps the starting weights"
    );
    got.extend((0..3).map(|_| resumed.step().unwrap().loss));
    assert_eq!(got, want);
    assert_eq!(resumed.model_config().prior_weights, learnt);
    let out = dir.path().join("out");
    resumed.export(&out).unwrap();
    let exported = MaeConfig::from_file(&out.join("config.json")).unwrap();
    assert_eq!(exported.prior_weights, learnt);
    // The reference backend does not train prior weights, and says so.
    let err = Trainer::with_backend(
        cfg(),
        &Start::Scratch,
        tiny_data(true),
        &dev,
        Backend::Reference,
    )
    .err()
    .expect("refused");
    assert!(err.to_string().contains("prior"), "{err}");
}
