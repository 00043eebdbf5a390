//! Parity of the candle MAE with Hugging Face `ViTMAEForPreTraining` on the committed tiny
//! fixture (tests/fixtures/gen_parity.py), plus the checkpoint and visible-set error paths.

use candle_core::{DType, Device, Tensor};
use mapmae::model::{weights, Kernels, Mae, MaeConfig, Mode, ModelError};
use std::collections::HashMap;
use std::path::PathBuf;

fn fixture_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/mae_tiny")
}

fn load() -> (Mae, HashMap<String, Tensor>) {
    let model = Mae::load_dir(&fixture_dir(), &Device::Cpu).expect("tiny model loads");
    let fx =
        candle_core::safetensors::load(fixture_dir().join("fixture.safetensors"), &Device::Cpu)
            .expect("fixture loads");
    (model, fx)
}

fn max_abs_diff(a: &Tensor, b: &Tensor) -> f32 {
    assert_eq!(a.dims(), b.dims(), "shapes differ");
    (a - b)
        .unwrap()
        .abs()
        .unwrap()
        .flatten_all()
        .unwrap()
        .max(0)
        .unwrap()
        .to_scalar()
        .unwrap()
}

fn rows_i64(t: &Tensor) -> Vec<Vec<usize>> {
    t.to_dtype(DType::I64)
        .unwrap()
        .to_vec2::<i64>()
        .unwrap()
        .into_iter()
        .map(|r| r.into_iter().map(|v| v as usize).collect())
        .collect()
}

fn noise_rows(fx: &HashMap<String, Tensor>) -> Vec<Vec<f32>> {
    fx["noise"].to_vec2::<f32>().unwrap()
}

#[test]
fn logits_mask_and_ids_restore_match_hf_at_ratio_075() {
    let (model, fx) = load();
    let out = model
        .forward_noise(&fx["pixel_values"], &noise_rows(&fx), 0.75)
        .unwrap();
    let d = max_abs_diff(&out.logits, &fx["logits"]);
    assert!(d < 1e-5, "logits differ by {d}");
    assert_eq!(out.mask, fx["mask"].to_vec2::<f32>().unwrap());
    assert_eq!(out.ids_restore, rows_i64(&fx["ids_restore"]));
}

#[test]
fn logits_match_hf_at_ratio_0() {
    let (model, fx) = load();
    let out = model
        .forward_noise(&fx["pixel_values"], &noise_rows(&fx), 0.0)
        .unwrap();
    let d = max_abs_diff(&out.logits, &fx["logits_ratio0"]);
    assert!(d < 1e-5, "logits differ by {d}");
    assert_eq!(out.ids_restore, rows_i64(&fx["ids_restore_ratio0"]));
    assert!(out.mask.iter().flatten().all(|&m| m == 0.0));
}

#[test]
fn explicit_visible_sets_match_hf() {
    let (model, fx) = load();
    let sets = rows_i64(&fx["visible_k5"]);
    let logits = model.forward(&fx["pixel_values"], &sets).unwrap();
    let d = max_abs_diff(&logits, &fx["logits_k5"]);
    assert!(d < 1e-5, "logits differ by {d}");
    // Order of the given set must not matter.
    let reversed: Vec<Vec<usize>> = sets
        .iter()
        .map(|s| s.iter().rev().copied().collect())
        .collect();
    let again = model.forward(&fx["pixel_values"], &reversed).unwrap();
    assert!(max_abs_diff(&again, &logits) < 1e-6);
}

#[test]
fn a_batch_with_different_visible_counts_equals_single_hf_runs() {
    let (model, fx) = load();
    let v0 = rows_i64(&fx["visible_mixed0"].unsqueeze(0).unwrap()).remove(0);
    let v1 = rows_i64(&fx["visible_mixed1"].unsqueeze(0).unwrap()).remove(0);
    assert_ne!(v0.len(), v1.len());
    let logits = model
        .forward(&fx["pixel_values"], &[v0.clone(), v1.clone()])
        .unwrap();
    let d = max_abs_diff(&logits, &fx["logits_mixed"]);
    assert!(d < 1e-5, "batched logits differ from HF single runs by {d}");
    // And equal to our own one-at-a-time calls.
    for (b, set) in [v0, v1].into_iter().enumerate() {
        let one = model
            .forward(&fx["pixel_values"].narrow(0, b, 1).unwrap(), &[set])
            .unwrap();
        let d = max_abs_diff(&one, &logits.narrow(0, b, 1).unwrap());
        assert!(d < 1e-6, "batch row {b} differs from its single run by {d}");
    }
}

#[test]
fn empty_visible_set_sees_only_the_cls_token() {
    let (model, fx) = load();
    let logits = model
        .forward(&fx["pixel_values"], &[vec![], vec![]])
        .unwrap();
    let d = max_abs_diff(&logits, &fx["logits_k0"]);
    assert!(d < 1e-5, "logits differ by {d}");
    // With nothing visible the input cannot matter.
    let other = (&fx["pixel_values"] * 3.0).unwrap();
    let again = model.forward(&other, &[vec![], vec![]]).unwrap();
    assert!(max_abs_diff(&again, &logits) < 1e-6);
}

#[test]
fn latent_matches_hf_last_hidden_state_up_to_token_order() {
    let (model, fx) = load();
    let noise = noise_rows(&fx);
    let l = model.config().num_patches();
    let keep = l / 4;
    let mut sets = Vec::new();
    let mut shuffles = Vec::new();
    for row in &noise {
        let mut s: Vec<usize> = (0..l).collect();
        s.sort_by(|&a, &b| row[a].total_cmp(&row[b]));
        shuffles.push(s[..keep].to_vec());
        let mut v = s[..keep].to_vec();
        v.sort_unstable();
        sets.push(v);
    }
    let latent = model.encode(&fx["pixel_values"], &sets).unwrap();
    let hf = &fx["last_hidden_state"]; // (2, 1 + keep, 64), visible tokens in noise order
    for b in 0..2 {
        let ours = latent
            .tokens
            .narrow(0, latent.spans[b].offset, keep + 1)
            .unwrap();
        let theirs = hf.get(b).unwrap();
        let d = max_abs_diff(&ours.get(0).unwrap(), &theirs.get(0).unwrap());
        assert!(d < 1e-5, "cls token differs by {d}");
        for (rank, patch) in shuffles[b].iter().enumerate() {
            let pos = sets[b].iter().position(|p| p == patch).unwrap();
            let d = max_abs_diff(&ours.get(pos + 1).unwrap(), &theirs.get(rank + 1).unwrap());
            assert!(d < 1e-5, "token of patch {patch} differs by {d}");
        }
    }
}

/// The fused CPU kernels are an optimisation, not a second model: candle's reference ops on the
/// same weights give the same logits, and each path still matches Hugging Face.
#[test]
fn fused_kernels_and_candle_ops_agree() {
    let (fused, fx) = load();
    assert_eq!(
        fused.kernels(),
        Kernels::select(Mode::Inference, &Device::Cpu)
    );
    assert_ne!(fused.kernels(), Kernels::candle(Mode::Inference));
    let reference = fused.clone().with_kernels(Kernels::candle(Mode::Inference));
    let sets = rows_i64(&fx["visible_k5"]);
    let a = fused.forward(&fx["pixel_values"], &sets).unwrap();
    let b = reference.forward(&fx["pixel_values"], &sets).unwrap();
    let d = max_abs_diff(&a, &b);
    assert!(d < 1e-5, "fused and candle logits differ by {d}");
    let d = max_abs_diff(&b, &fx["logits_k5"]);
    assert!(d < 1e-5, "candle-op logits differ from HF by {d}");
}

#[test]
fn bad_visible_sets_are_rejected_with_the_index() {
    let (model, fx) = load();
    let x = &fx["pixel_values"];
    match model.forward(x, &[vec![1, 16], vec![0]]) {
        Err(ModelError::VisibleOutOfRange {
            index: 16,
            num_patches: 16,
        }) => {}
        other => panic!("expected out-of-range error, got {other:?}"),
    }
    match model.forward(x, &[vec![3, 1, 3], vec![0]]) {
        Err(ModelError::VisibleRepeated { index: 3 }) => {}
        other => panic!("expected repeated-index error, got {other:?}"),
    }
    assert!(matches!(
        model.forward(x, &[vec![0]]),
        Err(ModelError::BatchMismatch { got: 2, visible: 1 })
    ));
    let wrong = Tensor::zeros((1, 3, 16, 16), DType::F32, &Device::Cpu).unwrap();
    assert!(matches!(
        model.forward(&wrong, &[vec![0]]),
        Err(ModelError::InputShape { .. })
    ));
}

fn copy_checkpoint(edit: impl FnOnce(&mut HashMap<String, Tensor>)) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let mut t =
        candle_core::safetensors::load(fixture_dir().join("model.safetensors"), &Device::Cpu)
            .unwrap();
    edit(&mut t);
    let cfg = MaeConfig::from_file(&fixture_dir().join("config.json")).unwrap();
    weights::save_checkpoint(dir.path(), &cfg, &t).unwrap();
    dir
}

#[test]
fn a_missing_tensor_is_named() {
    let dir = copy_checkpoint(|t| {
        t.remove("decoder.decoder_layers.1.attention.attention.key.weight");
    });
    match Mae::load_dir(dir.path(), &Device::Cpu) {
        Err(ModelError::MissingTensor { name, expected }) => {
            assert_eq!(
                name,
                "decoder.decoder_layers.1.attention.attention.key.weight"
            );
            assert_eq!(expected, vec![32, 32]);
        }
        other => panic!("expected a missing-tensor error, got {other:?}"),
    }
}

#[test]
fn a_mis_shaped_tensor_names_both_shapes() {
    let dir = copy_checkpoint(|t| {
        t.insert(
            "vit.encoder.layer.0.intermediate.dense.weight".into(),
            Tensor::zeros((100, 64), DType::F32, &Device::Cpu).unwrap(),
        );
    });
    let err = Mae::load_dir(dir.path(), &Device::Cpu).unwrap_err();
    match &err {
        ModelError::ShapeMismatch {
            name,
            expected,
            actual,
        } => {
            assert_eq!(name, "vit.encoder.layer.0.intermediate.dense.weight");
            assert_eq!(expected, &vec![128, 64]);
            assert_eq!(actual, &vec![100, 64]);
        }
        other => panic!("expected a shape error, got {other:?}"),
    }
    let msg = err.to_string();
    assert!(
        msg.contains("[100, 64]") && msg.contains("[128, 64]"),
        "{msg}"
    );
}

#[test]
fn random_checkpoints_round_trip_through_the_loader() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = MaeConfig::tiny_test();
    weights::write_random_checkpoint(dir.path(), &cfg, 7).unwrap();
    let m = Mae::load_dir(dir.path(), &Device::Cpu).unwrap();
    assert_eq!(m.config(), &cfg);
    let x = Tensor::randn(0f32, 1f32, (1, 3, 32, 32), &Device::Cpu).unwrap();
    let y = m.forward(&x, &[vec![0, 5, 9]]).unwrap();
    assert_eq!(y.dims(), &[1, 16, 192]);
    // Same seed, same weights: identical output from a second copy.
    let dir2 = tempfile::tempdir().unwrap();
    weights::write_random_checkpoint(dir2.path(), &cfg, 7).unwrap();
    let m2 = Mae::load_dir(dir2.path(), &Device::Cpu).unwrap();
    assert_eq!(
        max_abs_diff(&m2.forward(&x, &[vec![0, 5, 9]]).unwrap(), &y),
        0.0
    );
}

/// Opt-in: `MAPMAE_VIT_MAE_BASE_DIR` names a local copy of `facebook/vit-mae-base`
/// (config.json + model.safetensors) holding also `pixel_values.safetensors` from
/// tests/fixtures/gen_hf_base_inputs.py; checks Hugging Face's own integration expectation.
#[test]
#[ignore = "needs MAPMAE_VIT_MAE_BASE_DIR (a local facebook/vit-mae-base); run with --ignored"]
fn real_vit_mae_base_matches_hf_expectation() {
    let dir = std::env::var("MAPMAE_VIT_MAE_BASE_DIR")
        .map(PathBuf::from)
        .expect("MAPMAE_VIT_MAE_BASE_DIR must name a local facebook/vit-mae-base directory");
    let model = Mae::load_dir(&dir, &Device::Cpu).unwrap();
    let inputs =
        candle_core::safetensors::load(dir.join("pixel_values.safetensors"), &Device::Cpu).unwrap();
    let noise = inputs["noise"].to_vec2::<f32>().unwrap();
    let out = model
        .forward_noise(&inputs["pixel_values"], &noise, 0.75)
        .unwrap();
    let got = out
        .logits
        .get(0)
        .unwrap()
        .narrow(0, 0, 3)
        .unwrap()
        .narrow(1, 0, 3)
        .unwrap();
    let expected = Tensor::new(
        &[
            [-0.0548f32, -1.7023, -0.9325],
            [0.3721, -0.5670, -0.2233],
            [0.8235, -1.3878, -0.3524],
        ],
        &Device::Cpu,
    )
    .unwrap();
    let d = max_abs_diff(&got, &expected);
    assert!(
        d < 1e-4,
        "logits[0,:3,:3] differ from HF's expectation by {d}"
    );
}
