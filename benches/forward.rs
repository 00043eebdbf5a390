//! Forward-pass benchmark: times the MAE at 196 and 49 visible patches, batch 1 and 8, on a
//! checkpoint directory, so the same files can be timed by `bench/pytorch_forward.py`.
//!
//! `cargo bench --bench forward -- [--model DIR | --size large|base|small-map] [--runs N]
//! [--batches 1,8] [--write DIR]`
//! Without `--model` it writes random weights of `--size` (default large) to a temp dir (or to
//! `--write DIR`, to hand the same files to PyTorch). Prints the median, min and max of N runs
//! after one warm-up, and the process's resident memory after loading and at the end (to
//! compare with the safetensors file size: the weights should be held once).

use candle_core::{Device, Tensor};
use mapmae::model::{weights, Mae, MaeConfig};
use std::path::PathBuf;
use std::time::Instant;

fn arg(args: &[String], name: &str) -> Option<String> {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1).cloned())
}

fn main() -> Result<(), BoxError> {
    let args: Vec<String> = std::env::args().collect();
    let runs: usize = arg(&args, "--runs")
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(5);
    let batches: Vec<usize> = arg(&args, "--batches")
        .unwrap_or_else(|| "1,8".into())
        .split(',')
        .map(|s| s.trim().parse())
        .collect::<Result<_, _>>()?;
    let tmp;
    let dir: PathBuf = match arg(&args, "--model") {
        Some(d) => PathBuf::from(d),
        None => {
            let cfg = match arg(&args, "--size").as_deref().unwrap_or("large") {
                "large" => MaeConfig::vit_large(),
                "base" => MaeConfig::vit_base(),
                "small-map" => MaeConfig::small_map(),
                other => return Err(format!("unknown --size {other}").into()),
            };
            let d = match arg(&args, "--write") {
                Some(d) => PathBuf::from(d),
                None => {
                    tmp = std::env::temp_dir().join(format!("mapmae-bench-{}", std::process::id()));
                    tmp.clone()
                }
            };
            eprintln!("writing random weights to {}", d.display());
            weights::write_random_checkpoint(&d, &cfg, 0)?;
            d
        }
    };
    let model = Mae::load_dir(&dir, &Device::Cpu)?;
    let cfg = model.config().clone();
    let file_mib = std::fs::metadata(dir.join("model.safetensors"))?.len() as f64 / MIB;
    println!(
        "model {} ({} M params, {file_mib:.1} MiB safetensors), threads {}, kernels {:?}",
        dir.display(),
        cfg.parameter_count() / 1_000_000,
        candle_core::utils::get_num_threads(),
        model
            .kernels()
            .simd()
            .map(|s| s.name())
            .unwrap_or("candle ops"),
    );
    print_memory("after load", file_mib);
    // Timed on a pool's own thread, as the engine's workers run their forwards: called from
    // outside a pool, every parallel pass would first hand itself to a sleeping pool thread.
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(rayon::current_num_threads())
        .build()?;
    pool.install(|| time_cases(&model, &batches, runs))?;
    print_memory("at the end", file_mib);
    if arg(&args, "--model").is_none() && arg(&args, "--write").is_none() {
        let _ = std::fs::remove_dir_all(&dir);
    }
    Ok(())
}

/// Times every (visible, batch) case and prints its row.
fn time_cases(model: &Mae, batches: &[usize], runs: usize) -> Result<(), BoxError> {
    let cfg = model.config();
    let l = cfg.num_patches();
    println!("| visible | batch | median ms | min ms | max ms |");
    println!("|---|---|---|---|---|");
    for &visible in &[l, l / 4] {
        for &b in batches {
            let x = Tensor::randn(
                0f32,
                1f32,
                (b, 3, cfg.image_size, cfg.image_size),
                &Device::Cpu,
            )?;
            // A fixed spread-out visible set (every 4th patch at 49), the same for each image.
            let step = l / visible;
            let set: Vec<usize> = (0..visible).map(|i| i * step).collect();
            let sets = vec![set; b];
            model.forward(&x, &sets)?; // warm-up
            let mut times = Vec::with_capacity(runs);
            let mut y = None;
            for _ in 0..runs {
                let t = Instant::now();
                // candle runs CPU ops eagerly: the logits are complete when forward returns.
                y = Some(model.forward(&x, &sets)?);
                times.push(t.elapsed().as_secs_f64() * 1e3);
            }
            if let Some(y) = y {
                let top = y.flatten_all()?.abs()?.max(0)?.to_scalar::<f32>()?;
                if !top.is_finite() {
                    return Err(format!("non-finite logits at {visible} visible, batch {b}").into());
                }
            }
            times.sort_by(f64::total_cmp);
            println!(
                "| {visible} | {b} | {:.1} | {:.1} | {:.1} |",
                times[times.len() / 2],
                times[0],
                times[times.len() - 1]
            );
        }
    }
    Ok(())
}

type BoxError = Box<dyn std::error::Error + Send + Sync>;

const MIB: f64 = 1024.0 * 1024.0;

/// Resident (VmRSS) and peak resident (VmHWM) memory from /proc, against the weights file.
fn print_memory(when: &str, file_mib: f64) {
    let Ok(status) = std::fs::read_to_string("/proc/self/status") else {
        return;
    };
    let field = |name: &str| {
        status
            .lines()
            .find(|l| l.starts_with(name))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|kb| kb.parse::<f64>().ok())
            .map(|kb| kb / 1024.0)
    };
    if let (Some(rss), Some(hwm)) = (field("VmRSS:"), field("VmHWM:")) {
        println!(
            "memory {when}: RSS {rss:.1} MiB ({:.2}x the safetensors), peak {hwm:.1} MiB ({:.2}x)",
            rss / file_mib,
            hwm / file_mib
        );
    }
}
