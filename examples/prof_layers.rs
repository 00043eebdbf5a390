//! Rough per-op timing of one ViT-L encoder layer at 197 tokens (development aid).
use candle_core::{Device, Tensor, D};
use std::time::Instant;

fn t<F: FnMut() -> Tensor>(name: &str, mut f: F) {
    let _ = f();
    let n = 5;
    let s = Instant::now();
    for _ in 0..n {
        let y = f();
        let _ = y.sum_all().unwrap().to_scalar::<f32>().unwrap();
    }
    println!(
        "{name:30} {:8.2} ms",
        s.elapsed().as_secs_f64() * 1e3 / n as f64
    );
}

fn main() {
    let dev = Device::Cpu;
    let (n, d, f, h) = (197usize, 1024usize, 4096usize, 16usize);
    let x = Tensor::randn(0f32, 1., (n, d), &dev).unwrap();
    let wqkv = Tensor::randn(0f32, 0.02, (3 * d, d), &dev).unwrap();
    let w1 = Tensor::randn(0f32, 0.02, (f, d), &dev).unwrap();
    let w1c = w1.t().unwrap().contiguous().unwrap();
    let w2 = Tensor::randn(0f32, 0.02, (d, f), &dev).unwrap();
    let b1 = Tensor::randn(0f32, 0.02, f, &dev).unwrap();
    let g = Tensor::ones(d, candle_core::DType::F32, &dev).unwrap();
    let bb = Tensor::zeros(d, candle_core::DType::F32, &dev).unwrap();
    t("layernorm", || {
        candle_nn::ops::layer_norm(&x, &g, &bb, 1e-12).unwrap()
    });
    t("qkv matmul (w.t view)", || {
        x.matmul(&wqkv.t().unwrap()).unwrap()
    });
    t("fc1 matmul (w.t view)", || {
        x.matmul(&w1.t().unwrap()).unwrap()
    });
    t("fc1 matmul (pre-transposed)", || x.matmul(&w1c).unwrap());
    t("fc1 + bias", || {
        x.matmul(&w1.t().unwrap())
            .unwrap()
            .broadcast_add(&b1)
            .unwrap()
    });
    let hmid = x.matmul(&w1.t().unwrap()).unwrap();
    t("gelu fast", || mapmae::model::gelu::gelu(&hmid).unwrap());
    t("gelu candle", || hmid.gelu_erf().unwrap());
    let hm = mapmae::model::gelu::gelu(&hmid).unwrap();
    t("fc2 matmul", || hm.matmul(&w2.t().unwrap()).unwrap());
    let qkv = x.matmul(&wqkv.t().unwrap()).unwrap();
    t("attention split+contig", || {
        let r = qkv.reshape((1, n, 3, h, 64)).unwrap();
        let q = r
            .narrow(2, 0, 1)
            .unwrap()
            .squeeze(2)
            .unwrap()
            .transpose(1, 2)
            .unwrap()
            .contiguous()
            .unwrap();
        q
    });
    t("attention full", || {
        let r = qkv.reshape((1, n, 3, h, 64)).unwrap();
        let q = (r
            .narrow(2, 0, 1)
            .unwrap()
            .squeeze(2)
            .unwrap()
            .transpose(1, 2)
            .unwrap()
            .contiguous()
            .unwrap()
            * 0.125)
            .unwrap();
        let k = r
            .narrow(2, 1, 1)
            .unwrap()
            .squeeze(2)
            .unwrap()
            .transpose(1, 2)
            .unwrap()
            .contiguous()
            .unwrap();
        let v = r
            .narrow(2, 2, 1)
            .unwrap()
            .squeeze(2)
            .unwrap()
            .transpose(1, 2)
            .unwrap()
            .contiguous()
            .unwrap();
        let s = q.matmul(&k.t().unwrap()).unwrap();
        let p = candle_nn::ops::softmax_last_dim(&s).unwrap();
        p.matmul(&v)
            .unwrap()
            .transpose(1, 2)
            .unwrap()
            .reshape((n, d))
            .unwrap()
    });
    let _ = D::Minus1;
}
