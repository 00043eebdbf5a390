//! Per-op timing of the small map model's pieces at 197 tokens (development aid).
use candle_core::{Device, Tensor};
use mapmae::model::{Mae, MaeConfig};
use std::time::Instant;

fn t<F: FnMut() -> Tensor>(name: &str, mut f: F) {
    let _ = f();
    let n = 50;
    let s = Instant::now();
    for _ in 0..n {
        let _ = f();
    }
    println!(
        "{name:34} {:8.3} ms",
        s.elapsed().as_secs_f64() * 1e3 / n as f64
    );
}

fn main() {
    let dev = Device::Cpu;
    let (n, d, f) = (197usize, 192usize, 768usize);
    let x = Tensor::randn(0f32, 1., (n, d), &dev).unwrap();
    let w = Tensor::randn(0f32, 0.02, (3 * d, d), &dev).unwrap();
    let b = Tensor::zeros(3 * d, candle_core::DType::F32, &dev).unwrap();
    let w1 = Tensor::randn(0f32, 0.02, (f, d), &dev).unwrap();
    let b1 = Tensor::zeros(f, candle_core::DType::F32, &dev).unwrap();
    let g = Tensor::ones(d, candle_core::DType::F32, &dev).unwrap();
    let bb = Tensor::zeros(d, candle_core::DType::F32, &dev).unwrap();
    t("layernorm", || {
        candle_nn::ops::layer_norm(&x, &g, &bb, 1e-12).unwrap()
    });
    t("residual add", || (&x + &x).unwrap());
    t("qkv linear kernel", || {
        x.apply_op3_no_bwd(&w, &b, &mapmae::model::kernels::LinearOp)
            .unwrap()
    });
    t("fc1 linear kernel", || {
        x.apply_op3_no_bwd(&w1, &b1, &mapmae::model::kernels::LinearOp)
            .unwrap()
    });
    let qkv = x
        .apply_op3_no_bwd(&w, &b, &mapmae::model::kernels::LinearOp)
        .unwrap();
    let spans = vec![mapmae::model::layers::Span { offset: 0, len: n }];
    t("attention kernel", || {
        qkv.apply_op1_no_bwd(&mapmae::model::kernels::AttentionOp {
            spans: spans.clone(),
            heads: 3,
            head_dim: 64,
        })
        .unwrap()
    });
    let h = x
        .apply_op3_no_bwd(&w1, &b1, &mapmae::model::kernels::LinearOp)
        .unwrap();
    t("gelu", || mapmae::model::gelu::gelu(&h).unwrap());
    let dir = std::env::temp_dir().join("prof-small");
    mapmae::model::weights::write_random_checkpoint(&dir, &MaeConfig::small_map(), 0).unwrap();
    let m = Mae::load_dir(&dir, &dev).unwrap();
    let px = Tensor::randn(0f32, 1., (1, 3, 224, 224), &dev).unwrap();
    let all: Vec<usize> = (0..196).collect();
    t("full forward 196", || {
        m.forward(&px, &[all.clone()]).unwrap()
    });
    let lat = m.encode(&px, &[all.clone()]).unwrap();
    t("encode 196", || {
        m.encode(&px, &[all.clone()]).unwrap().tokens
    });
    t("decode", || m.decode(&lat).unwrap());
}
