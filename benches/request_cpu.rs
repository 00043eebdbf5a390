//! The per-request CPU a bare-PNG `/v1/inpaint?fov_rings=2` costs outside the forward: every
//! stage of the handler timed on its own, and the whole request through the real router with
//! a predictor that does no work, so what is left is the service's own overhead (decode, masks,
//! framing, stitching, paste-back, labels, PNG encode, the engine hand-off, axum).
//!
//! `cargo bench --bench request_cpu -- [--map PNG] [--runs N]` prints the median and the 10th
//! and 90th percentiles of N runs (default 400) per stage, in microseconds.

use axum::body::Body;
use axum::http::Request;
use mapmae::mapio::{
    self, composite, decode_map, encode, unframe, DecodeLimits, MaskSpec, Modality,
    ModalityOptions, PrepareOptions,
};
use mapmae::predictor::{MapPredictor, PredictError, PredictInput};
use mapmae::server::{build_state, load_predictor, router, ServerConfig};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tower::ServiceExt;

fn arg(args: &[String], name: &str) -> Option<String> {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1).cloned())
}

/// Hands its input pixels back unchanged: a forward that costs nothing, so the router's time
/// is all overhead.
struct Echo;

impl MapPredictor for Echo {
    fn id(&self) -> &str {
        "echo"
    }
    fn image_size(&self) -> usize {
        mapmae::grid::MAP_SIZE
    }
    fn patch_size(&self) -> usize {
        mapmae::grid::PATCH
    }
    fn is_learned(&self) -> bool {
        false
    }
    fn predict(&self, batch: &[PredictInput]) -> Result<Vec<Vec<f32>>, PredictError> {
        Ok(batch.iter().map(|b| b.pixels.clone()).collect())
    }
}

/// p10, median and p90.
fn quantiles(mut t: Vec<Duration>) -> [Duration; 3] {
    t.sort();
    let n = t.len();
    [t[n / 10], t[n / 2], t[n * 9 / 10]]
}

fn time<T>(runs: usize, mut f: impl FnMut() -> T) -> [Duration; 3] {
    quantiles(
        (0..runs)
            .map(|_| {
                let s = Instant::now();
                std::hint::black_box(f());
                s.elapsed()
            })
            .collect(),
    )
}

/// Quantiles of each (predictor, batch) over `runs` predicts, after one warm-up each, the cases
/// alternated run by run so that a noisy neighbour slows them alike.
fn alternated(
    runs: usize,
    cases: &[(&dyn MapPredictor, &[PredictInput])],
) -> Result<Vec<[Duration; 3]>, PredictError> {
    for (p, batch) in cases {
        p.predict(batch)?;
    }
    let mut t = vec![Vec::with_capacity(runs); cases.len()];
    for _ in 0..runs {
        for ((p, batch), t) in cases.iter().zip(&mut t) {
            let s = Instant::now();
            std::hint::black_box(p.predict(batch)?);
            t.push(s.elapsed());
        }
    }
    Ok(t.into_iter().map(quantiles).collect())
}

fn row(name: &str, t: [Duration; 3]) {
    let us = |d: Duration| d.as_secs_f64() * 1e6;
    println!(
        "| {name} | {:.0} | {:.0} | {:.0} |",
        us(t[1]),
        us(t[0]),
        us(t[2])
    );
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let map = arg(&args, "--map").unwrap_or_else(|| {
        concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/fixtures/maps/smoke_map.png"
        )
        .into()
    });
    let runs: usize = arg(&args, "--runs")
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(400)
        .max(10);
    let bytes = std::fs::read(&map)?;
    let limits = DecodeLimits::default();
    let spec = MaskSpec::FovRings { rings: 2 };
    let opts = PrepareOptions::default();
    let side = mapmae::grid::MAP_SIZE;

    println!("map {map}, {runs} runs");
    println!("| stage | median us | p10 us | p90 us |");
    println!("|---|---|---|---|");
    let modality = ModalityOptions::default();
    let decode = || decode_map(&bytes, Modality::Occupancy, &modality, &limits).unwrap();
    row("decode PNG + classes", time(runs, decode));
    let decoded = decode();
    row(
        "mask + frame (prepare)",
        time(runs, || {
            mapio::prepare(&decoded.input, &spec, &opts).unwrap()
        }),
    );
    let prepared = mapio::prepare(&decoded.input, &spec, &opts)?;
    let tile = &prepared.framed.tiles[0];
    let unit: Vec<f32> = {
        let hw = side * side;
        let mut out = vec![0f32; 3 * hw];
        for (i, p) in tile.rgb.pixels().enumerate() {
            for c in 0..3 {
                out[c * hw + i] = p.0[c] as f32 / 255.0;
            }
        }
        out
    };
    row(
        "prediction to RGB8",
        time(runs, || {
            mapmae::model::imaging::unit_chw_to_rgb(&unit, side, side)
        }),
    );
    let pred = mapmae::model::imaging::unit_chw_to_rgb(&unit, side, side);
    let framing = &prepared.framed.framing;
    row(
        "unframe",
        time(runs, || {
            unframe(framing, std::slice::from_ref(&pred)).unwrap()
        }),
    );
    let stitched = unframe(framing, std::slice::from_ref(&pred))?;
    let known = &prepared.input.known;
    row(
        "paste-back (composite)",
        time(runs, || {
            composite(&prepared.input.rgb, known, &stitched).unwrap()
        }),
    );
    let comp = composite(&prepared.input.rgb, known, &stitched)?;
    let labels = mapmae::labels::LabelRule::NEAREST;
    row(
        "labels (JSON or output=labels only)",
        time(runs, || labels.classify(&comp).to_rgb()),
    );
    row(
        "PNG encode",
        time(runs, || encode::encode_png_rgb(&comp).unwrap()),
    );
    // What a class model with a nearest-known prior adds inside its predict, per map: the
    // exact distance transform of the tile's known mask and the prior's logit planes.
    let tile_known = &tile.known;
    row(
        "nearest prior (class models)",
        time(runs, || {
            mapmae::nearest::prior_logits(tile_known, side, |_| 2.0, |j| j % 3)
        }),
    );

    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    let (_, info) = load_predictor(Some("nearest"))?;
    let state = build_state(ServerConfig::for_model("echo"), Arc::new(Echo), info);
    let app = router(state);
    let request = || {
        Request::post("/v1/inpaint?fov_rings=2")
            .header("content-type", "image/png")
            .body(Body::from(bytes.clone()))
            .unwrap()
    };
    let whole = rt.block_on(async {
        let once = |app: axum::Router| async move {
            let r = app.oneshot(request()).await.unwrap();
            assert!(r.status().is_success(), "{}", r.status());
            axum::body::to_bytes(r.into_body(), usize::MAX)
                .await
                .unwrap()
        };
        once(app.clone()).await;
        let mut t = Vec::with_capacity(runs);
        for _ in 0..runs {
            let s = Instant::now();
            std::hint::black_box(once(app.clone()).await);
            t.push(s.elapsed());
        }
        quantiles(t)
    });
    row("whole request, no-op forward (router)", whole);
    prior_against_forward(&tile.known, &prepared.masks[0].visible, &unit, runs)?;
    Ok(())
}

/// The default model's whole `predict` on the tile, with its nearest prior and with the same
/// weights and the prior off, alternated run by run on one worker thread: the anchor for the
/// prior's cost is the predict it is part of, measured in the same run.
fn prior_against_forward(
    known: &[bool],
    visible: &[usize],
    unit: &[f32],
    runs: usize,
) -> Result<(), Box<dyn std::error::Error>> {
    use mapmae::model::{Mae, MaeConfig};
    use mapmae::predictor::MaePredictor;
    let dir = ServerConfig::default_model_dir();
    let with = Mae::load_dir(&dir, &candle_core::Device::Cpu)?;
    if with.config().nearest_prior == 0.0 {
        println!("(the default model has no nearest prior: nothing to compare)");
        return Ok(());
    }
    let off_dir = tempfile::tempdir()?;
    let mut cfg: MaeConfig = with.config().clone();
    cfg.nearest_prior = 0.0;
    std::fs::write(
        off_dir.path().join("config.json"),
        serde_json::to_string(&cfg)?,
    )?;
    std::fs::copy(
        dir.join("model.safetensors"),
        off_dir.path().join("model.safetensors"),
    )?;
    let without = Mae::load_dir(off_dir.path(), &candle_core::Device::Cpu)?;
    let (with, without) = (
        MaePredictor::new(with, "with prior"),
        MaePredictor::new(without, "prior off"),
    );
    let input = vec![PredictInput {
        pixels: unit.to_vec(),
        visible: visible.to_vec(),
        known: known.to_vec(),
    }];
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
    let median = |t: &[Duration; 3]| t[1].as_secs_f64();
    let t = pool.install(|| alternated(runs, &[(&with, &input), (&without, &input)]))?;
    row("default model predict, nearest prior on", t[0]);
    row("default model predict, nearest prior off", t[1]);
    println!(
        "prior on / off, medians: {:.3}",
        median(&t[0]) / median(&t[1])
    );
    // The noise uncertainty's batch: 8 noisy copies of the tile share its known mask, so
    // the predictor makes their distance transform once. The same batch with each copy's mask
    // one pixel apart (an unknown pixel marked known; its value is the tile's) makes 8, as
    // every batch did before the transform was shared; with the prior off there is none.
    use rand::SeedableRng;
    let normal = rand_distr::Normal::new(0.0f32, 0.05)?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let shared: Vec<PredictInput> = (0..8)
        .map(|_| input[0].with_noise(&normal, &mut rng))
        .collect();
    let unknown: Vec<usize> = (0..known.len()).filter(|&i| !known[i]).collect();
    let apart: Vec<PredictInput> = shared
        .iter()
        .zip(&unknown)
        .map(|(p, &i)| {
            let mut p = p.clone();
            p.known[i] = true;
            p
        })
        .collect();
    let t = pool.install(|| {
        alternated(
            (runs / 8).max(10),
            &[(&with, &shared), (&with, &apart), (&without, &shared)],
        )
    })?;
    row("8 noisy copies, prior on, one shared transform", t[0]);
    row("8 copies, masks 1 px apart, prior on, 8 transforms", t[1]);
    row("8 noisy copies, prior off", t[2]);
    println!(
        "batch of 8, medians: shared / 8 transforms {:.3}, shared / prior off {:.3}",
        median(&t[0]) / median(&t[1]),
        median(&t[0]) / median(&t[2])
    );
    Ok(())
}
