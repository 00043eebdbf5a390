//! The fused step against candle's autograd on the same weights and batch: the loss, and the
//! gradient of every trained tensor to 1e-4 relative (by norm), for each objective and for
//! shapes that leave remainders after every vector loop; then whole updates.

use std::collections::HashMap;

use candle_core::{DType, Device, Tensor};
use candle_nn::VarBuilder;
use mapmae::model::config::OutputKind;
use mapmae::model::{Mae, MaeConfig, Mode, Simd};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::super::loss::{objective, objective_with_prior, Objective};
use super::super::optim::{AdamW, AdamWConfig};
use super::super::params::{init_tensors, optimised, varmap_from};
use super::{Fused, Prepared};

/// Normalised random class maps (blocks of one class, so edges and runs both occur) of `b`
/// samples, and visible sets of every kind: many, few, none, all but one.
fn batch(cfg: &MaeConfig, b: usize, seed: u64) -> (Vec<f32>, Vec<Vec<usize>>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (s, l) = (cfg.image_size, cfg.num_patches());
    let mut pixels = Vec::with_capacity(b * 3 * s * s);
    let mut visible = Vec::new();
    for i in 0..b {
        let cell = 1 + rng.random_range(0..5);
        let classes: Vec<usize> = (0..(s / cell + 1) * (s / cell + 1))
            .map(|_| rng.random_range(0..3))
            .collect();
        let mut img = vec![0f32; 3 * s * s];
        for y in 0..s {
            for x in 0..s {
                let k = classes[(y / cell) * (s / cell + 1) + x / cell];
                for ch in 0..3 {
                    let unit = if ch == k { 1.0 } else { 0.0 };
                    img[ch * s * s + y * s + x] = (unit
                        - mapmae::model::imaging::IMAGENET_MEAN[ch])
                        / mapmae::model::imaging::IMAGENET_STD[ch];
                }
            }
        }
        pixels.extend(img);
        let keep = match i % 4 {
            0 => l / 4,
            1 => 1,
            2 => 0,
            _ => l - 1,
        };
        let mut v = rand::seq::index::sample(&mut rng, l, keep).into_vec();
        v.sort_unstable();
        visible.push(v);
    }
    (pixels, visible)
}

/// The reference: candle's forward in training mode, the reference objective and autograd
/// (the prior's band weights as a Var, their gradient under the trained weights' name).
fn reference(
    cfg: &MaeConfig,
    tensors: &HashMap<String, Tensor>,
    obj: &Objective,
    pixels: &[f32],
    visible: &[Vec<usize>],
    learn: bool,
) -> (f32, HashMap<String, Tensor>) {
    let dev = Device::Cpu;
    let varmap = varmap_from(cfg, tensors, &dev).unwrap();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &dev);
    let model = Mae::new(cfg.clone(), vb, Mode::Training).unwrap();
    let s = cfg.image_size;
    let x = Tensor::from_vec(
        pixels.to_vec(),
        (visible.len(), cfg.num_channels, s, s),
        &dev,
    )
    .unwrap();
    let logits = model.forward(&x, visible).unwrap();
    let w = cfg.prior_table().1;
    let prior =
        candle_core::Var::from_tensor(&Tensor::from_vec(w.clone(), (w.len(), 1), &dev).unwrap())
            .unwrap();
    let loss = if learn {
        objective_with_prior(cfg, obj, &x, &logits, visible, Some(prior.as_tensor())).unwrap()
    } else {
        objective(cfg, obj, &x, &logits, visible).unwrap()
    };
    let grads = loss.backward().unwrap();
    let mut by_name: HashMap<String, Tensor> = optimised(&varmap)
        .unwrap()
        .into_iter()
        .map(|(name, var, _)| {
            let g = grads
                .get(var.as_tensor())
                .cloned()
                .unwrap_or_else(|| var.as_tensor().zeros_like().unwrap());
            (name, g)
        })
        .collect();
    if let Some(g) = grads.get(prior.as_tensor()) {
        by_name.insert(
            super::layout::PRIOR_WEIGHTS.into(),
            g.flatten_all().unwrap(),
        );
    }
    (loss.to_scalar::<f32>().unwrap(), by_name)
}

fn values(t: &Tensor) -> Vec<f32> {
    t.flatten_all().unwrap().to_vec1::<f32>().unwrap()
}

/// ||a - b|| / ||b||, or ||a|| where b is zero.
fn rel(a: &[f32], b: &[f32]) -> f64 {
    let diff: f64 = a
        .iter()
        .zip(b)
        .map(|(&x, &y)| (x as f64 - y as f64).powi(2))
        .sum::<f64>()
        .sqrt();
    let norm: f64 = b.iter().map(|&y| (y as f64).powi(2)).sum::<f64>().sqrt();
    if norm == 0.0 {
        diff
    } else {
        diff / norm
    }
}

/// Odd widths: LayerNorm over 40 and 24, head sizes 20 and 8, MLPs of 72 and 40.
fn odd() -> MaeConfig {
    MaeConfig {
        hidden_size: 40,
        num_attention_heads: 2,
        intermediate_size: 72,
        decoder_hidden_size: 24,
        decoder_num_attention_heads: 3,
        decoder_intermediate_size: 40,
        ..MaeConfig::tiny_test()
    }
}

fn class_model(mut cfg: MaeConfig, prior: f32) -> MaeConfig {
    cfg.output = OutputKind::ClassLogits;
    cfg.nearest_prior = prior;
    cfg
}

/// The worst relative gradient error over every tensor, after checking the loss; with
/// `learn`, the prior's band weights are differentiated too (a Var in the reference).
fn worst_gap(
    cfg: &MaeConfig,
    obj: &Objective,
    b: usize,
    shards: usize,
    simd: Simd,
    learn: bool,
) -> (f64, String) {
    let tensors = init_tensors(cfg, 3).unwrap();
    // Move off the initialisation (zero biases, unit gains) so every path carries signal.
    let tensors: HashMap<String, Tensor> = tensors
        .into_iter()
        .map(|(n, t)| {
            let jitter = (t.randn_like(0.0, 0.05).unwrap() + &t).unwrap();
            let keep = n.contains("position_embeddings") || n.contains("decoder_pos_embed");
            (n, if keep { t } else { jitter })
        })
        .collect();
    let (pixels, visible) = batch(cfg, b, 11);
    let (want_loss, mut want) = reference(cfg, &tensors, obj, &pixels, &visible, learn);
    let mut fused = Fused::new(cfg, &tensors, shards, learn)
        .unwrap()
        .with_simd(simd);
    let prepared = Prepared::new(cfg, obj, pixels, visible).unwrap();
    let loss = fused.loss_and_grads(&prepared).unwrap();
    assert!(
        ((loss - want_loss) / want_loss).abs() < 1e-5,
        "{}: loss {loss} vs reference {want_loss}",
        simd.name()
    );
    let got = fused.gradients().unwrap();
    if !learn {
        want.remove(super::layout::PRIOR_WEIGHTS);
    }
    assert_eq!(got.len(), want.len());
    let mut worst = (0.0, String::new());
    for (name, g) in &want {
        let (ours, theirs) = (values(&got[name]), values(g));
        if name.ends_with("key.bias") {
            // Adding the same key bias to every key shifts each softmax row by a constant, so
            // its true gradient is zero and both paths hold rounding noise: held absolutely.
            let norm = |v: &[f32]| v.iter().map(|&x| (x as f64).powi(2)).sum::<f64>().sqrt();
            assert!(
                norm(&ours) < 1e-5 && norm(&theirs) < 1e-5,
                "{name}: {} / {}",
                norm(&ours),
                norm(&theirs)
            );
            continue;
        }
        let e = rel(&ours, &theirs);
        if e > worst.0 {
            worst = (e, name.clone());
        }
    }
    worst
}

#[test]
fn gradients_match_autograd_for_every_objective_and_level() {
    let class_weights = [3.0, 1.0, 0.5];
    let cases: Vec<(&str, MaeConfig, Objective)> = vec![
        (
            "class logits + prior",
            class_model(odd(), 2.0),
            Objective {
                class_weights,
                occupied_weight: 1.0,
            },
        ),
        (
            "class logits",
            class_model(MaeConfig::tiny_test(), 0.0),
            Objective {
                class_weights,
                occupied_weight: 1.0,
            },
        ),
        (
            "rgb mse",
            odd(),
            Objective {
                class_weights,
                occupied_weight: 1.0,
            },
        ),
        (
            "rgb weighted mse",
            MaeConfig::tiny_test(),
            Objective {
                class_weights,
                occupied_weight: 3.0,
            },
        ),
        (
            "rgb norm-pix",
            MaeConfig {
                norm_pix_loss: true,
                ..odd()
            },
            Objective {
                class_weights,
                occupied_weight: 1.0,
            },
        ),
    ];
    for (what, cfg, obj) in cases {
        for (name, level) in Simd::all_levels() {
            let Some(simd) = level else {
                eprintln!("fused step: SKIPPED level {name}: this CPU lacks it");
                continue;
            };
            for shards in [1, 3] {
                let (gap, tensor) = worst_gap(&cfg, &obj, 5, shards, simd, false);
                assert!(
                    gap < 1e-4,
                    "{what}, {name}, {shards} shards: {tensor} off by {gap:.2e}"
                );
            }
        }
    }
}

/// The shipped shape (224 px, 16 px patches, 196 patches) with its objective.
#[test]
fn gradients_match_autograd_on_the_default_shape() {
    let cfg = class_model(MaeConfig::compact_map(), 2.0);
    let obj = Objective {
        class_weights: [3.0, 1.0, 1.0],
        occupied_weight: 1.0,
    };
    let (gap, tensor) = worst_gap(&cfg, &obj, 3, 2, Simd::detect(), false);
    assert!(gap < 1e-4, "{tensor} off by {gap:.2e}");
}

/// A prior with distance bands, fixed and trained: the trained weights' gradient is held to
/// autograd's like every tensor's.
#[test]
fn a_banded_prior_and_its_trained_weights_match_autograd() {
    let mut cfg = class_model(odd(), 2.0);
    cfg.prior_edges = vec![2.0, 5.0, 9.0];
    cfg.prior_weights = vec![3.0, 1.5, 0.8, 0.3];
    let obj = Objective {
        class_weights: [3.0, 1.0, 0.5],
        occupied_weight: 1.0,
    };
    for learn in [false, true] {
        let (gap, tensor) = worst_gap(&cfg, &obj, 5, 2, Simd::detect(), learn);
        assert!(gap < 1e-4, "learn {learn}: {tensor} off by {gap:.2e}");
    }
}

/// Whole AdamW updates: the fused optimiser and the reference one from the same start stay
/// together over 200 steps (weights to 1e-3 relative), and the loss falls.
#[test]
fn two_hundred_updates_follow_the_reference() {
    let cfg = class_model(MaeConfig::tiny_test(), 2.0);
    let obj = Objective {
        class_weights: [3.0, 1.0, 1.0],
        occupied_weight: 1.0,
    };
    let adam = AdamWConfig {
        lr: 2e-3,
        ..AdamWConfig::default()
    };
    let tensors = init_tensors(&cfg, 5).unwrap();
    let dev = Device::Cpu;
    let varmap = varmap_from(&cfg, &tensors, &dev).unwrap();
    let mut opt = AdamW::new(optimised(&varmap).unwrap(), adam).unwrap();
    let mut fused = Fused::new(&cfg, &tensors, 2, false).unwrap();
    let (mut first, mut last) = (Vec::new(), Vec::new());
    for step in 0..200u64 {
        let (pixels, visible) = batch(&cfg, 4, 100 + step);
        let s = cfg.image_size;
        let x = Tensor::from_vec(pixels.clone(), (4, 3, s, s), &dev).unwrap();
        let vb = VarBuilder::from_varmap(&varmap, DType::F32, &dev);
        let model = Mae::new(cfg.clone(), vb, Mode::Training).unwrap();
        let logits = model.forward(&x, &visible).unwrap();
        let loss = objective(&cfg, &obj, &x, &logits, &visible).unwrap();
        let want = loss.to_scalar::<f32>().unwrap();
        opt.step(&loss.backward().unwrap()).unwrap();
        let prepared = Prepared::new(&cfg, &obj, pixels, visible).unwrap();
        let got = fused.step(&prepared, &adam, adam.lr).unwrap();
        if step < 20 {
            first.push((want, got));
        }
        if step >= 180 {
            last.push((want, got));
        }
    }
    let mean = |v: &[(f32, f32)], k: usize| {
        v.iter()
            .map(|p| if k == 0 { p.0 } else { p.1 })
            .sum::<f32>()
            / v.len() as f32
    };
    assert!(
        mean(&last, 0) < mean(&first, 0) - 0.05,
        "the reference did not learn: {first:?} .. {last:?}"
    );
    assert!(
        (mean(&last, 1) - mean(&last, 0)).abs() < 0.01,
        "loss curves part: {last:?}"
    );
    let ours = fused.tensors().unwrap();
    for (name, var, _) in optimised(&varmap).unwrap() {
        if name.ends_with("key.bias") {
            continue; // no true gradient (see worst_gap): AdamW amplifies the rounding noise
        }
        let e = rel(&values(&ours[&name]), &values(var.as_tensor()));
        assert!(
            e < 1e-3,
            "{name}: weights part by {e:.2e} after 200 updates"
        );
    }
}

/// The shard count decides the numbers, not the threads that run them.
#[test]
fn a_run_is_the_same_on_one_thread_and_on_two() {
    let cfg = class_model(odd(), 2.0);
    let obj = Objective {
        class_weights: [3.0, 1.0, 1.0],
        occupied_weight: 1.0,
    };
    let adam = AdamWConfig::default();
    let tensors = init_tensors(&cfg, 9).unwrap();
    let run = |threads: usize| -> Vec<f32> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut f = Fused::new(&cfg, &tensors, 2, false).unwrap();
            let mut out: Vec<f32> = (0..5)
                .map(|step| {
                    let (pixels, visible) = batch(&cfg, 6, step);
                    let b = Prepared::new(&cfg, &obj, pixels, visible).unwrap();
                    f.step(&b, &adam, 1e-3).unwrap()
                })
                .collect();
            out.extend(values(&f.tensors().unwrap()["decoder.decoder_pred.weight"]));
            out
        })
    };
    assert_eq!(run(1), run(2));
}

#[test]
fn bad_batches_are_refused() {
    let cfg = class_model(MaeConfig::tiny_test(), 0.0);
    let obj = Objective {
        class_weights: [1.0; 3],
        occupied_weight: 1.0,
    };
    let (pixels, _) = batch(&cfg, 1, 0);
    let all: Vec<usize> = (0..cfg.num_patches()).collect();
    assert!(
        Prepared::new(&cfg, &obj, pixels.clone(), vec![all]).is_err(),
        "nothing hidden"
    );
    assert!(
        Prepared::new(&cfg, &obj, pixels.clone(), vec![vec![3, 1]]).is_err(),
        "unsorted"
    );
    assert!(
        Prepared::new(&cfg, &obj, pixels.clone(), vec![vec![99]]).is_err(),
        "out of range"
    );
    assert!(
        Prepared::new(&cfg, &obj, pixels[1..].to_vec(), vec![vec![]]).is_err(),
        "short pixels"
    );
    let bad = Objective {
        class_weights: [0.0, 1.0, 1.0],
        occupied_weight: 1.0,
    };
    assert!(
        Prepared::new(&cfg, &bad, pixels, vec![vec![]]).is_err(),
        "zero class weight"
    );
}
