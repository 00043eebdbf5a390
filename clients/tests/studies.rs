//! The three study clients end to end against a real server on 127.0.0.1:0: minimal runs (two
//! generated maps, one run, small step caps) whose outputs must have the documented shape and
//! sane values, and whose rerun must skip every finished run; and the library's simulation run
//! with local planners against the same runs with the studies' HTTP planners.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::Duration;

use mapmae::grid::{Class, ClassMap};
use mapmae::model::{weights, MaeConfig};
use mapmae::planning::sim::{
    simulate_exploration, simulate_navigation, ExploreRun, ExploreSimConfig, KnownMap,
    LocalExplorer, LocalNavigator, NavSimConfig, Prediction, Predictor,
};
use mapmae::planning::{CostmapParams, ExploreParams, Horizon, PlanError, UnknownPolicy};
use mapmae::server::{ServerConfig, Spawned};
use mapmae_clients::api::MapmaeClient;
use mapmae_clients::dataset::MapSample;
use mapmae_clients::studies::common::{
    cells_from_field, floats_from_field, known_request, largest_free_region, reply_classes,
    MapSource,
};
use mapmae_clients::studies::explore::{
    self, start_cells, ExploreConfig, HttpExplorer, ALGORITHMS,
};
use mapmae_clients::studies::fov::{self, FovConfig};
use mapmae_clients::studies::navigate::{
    self, pick_pair, predictive, route_is_free, HttpNavigator, NavConfig, DEFAULT_HORIZON,
    NON_PREDICTIVE,
};
use mapmae_clients::studies::plan_api;

fn tiny_model_dir() -> PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("mapmae-studies-model-{}", std::process::id()));
        weights::write_random_checkpoint(&dir, &MaeConfig::tiny_service(), 7)
            .expect("write tiny model");
        dir
    })
    .clone()
}

struct Server {
    client: MapmaeClient,
    spawned: Spawned,
}

async fn start(model: String) -> Server {
    let mut cfg = ServerConfig::for_model(model);
    cfg.port = 0;
    let spawned = mapmae::server::spawn(cfg).await.expect("server starts");
    let client = MapmaeClient::new(&spawned.url()).unwrap();
    client.wait_ready(Duration::from_secs(30)).await.unwrap();
    Server { client, spawned }
}

impl Server {
    async fn stop(self) {
        self.spawned.stop().await.expect("clean shutdown");
    }
}

/// Two generated floor plans written as class-colour PNGs and read back through `--maps`.
fn maps(dir: &Path) -> Vec<MapSample> {
    let folder = dir.join("maps");
    std::fs::create_dir_all(&folder).unwrap();
    for seed in [3u64, 11] {
        let m = mapmae_clients::procgen::generate(
            &mapmae_clients::procgen::GeneratorParams::default(),
            seed,
        )
        .expect("generate");
        let png = mapmae::mapio::encode::encode_png_rgb(&m.to_rgb()).unwrap();
        std::fs::write(folder.join(format!("plan{seed}.png")), png).unwrap();
    }
    let maps = MapSource::Folder(folder).load().expect("load maps");
    assert_eq!(maps.len(), 2);
    maps
}

fn csv_lines(path: &Path) -> usize {
    std::fs::read_to_string(path).unwrap().lines().count()
}

fn assert_png(path: &Path) {
    let img = image::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(
        img.width() > 100 && img.height() > 100,
        "{}",
        path.display()
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn fov_study_scores_every_ring_and_resumes() {
    let tmp = tempfile::tempdir().unwrap();
    let maps = maps(tmp.path());
    let server = start(tiny_model_dir().display().to_string()).await;
    let cfg = FovConfig {
        out_dir: tmp.path().join("fov"),
        samples: 2,
        quiet: true,
        ..FovConfig::default()
    };
    let r = fov::run(&server.client, &maps, &cfg).await.unwrap();
    assert_eq!((r.ran, r.rows.len()), (6, 6));
    for row in &r.rows {
        for v in [
            row.miou_masked,
            row.miou_whole,
            row.acc_masked,
            row.acc_whole,
        ] {
            assert!((0.0..=1.0).contains(&v), "{row:?}");
        }
        for v in [row.ssim_masked, row.ssim_whole] {
            assert!((-1.0..=1.0).contains(&v), "{row:?}");
        }
        assert!(row.mse_masked >= 0.0 && row.psnr_masked > 0.0);
        // Visible pixels are pasted back exactly: the whole image can only score better.
        assert!(row.acc_whole >= row.acc_masked - 1e-12, "{row:?}");
        assert!(row.mse_whole <= row.mse_masked + 1e-9, "{row:?}");
        assert_eq!(row.masked_pixels, [52, 96, 132][row.rings - 1] * 256);
    }
    assert_eq!(csv_lines(&r.csv), 7);
    assert_eq!(r.figures.len(), 3);
    for f in &r.figures {
        assert_png(f);
    }
    let md = std::fs::read_to_string(tmp.path().join("fov/fov.md")).unwrap();
    assert!(
        md.contains("1.40x") && md.contains("0.84 / 17.33 / 0.55"),
        "{md}"
    );
    // Rerun: nothing is recomputed, the same rows come back.
    let again = fov::run(&server.client, &maps, &cfg).await.unwrap();
    assert_eq!(again.ran, 0);
    assert_eq!(again.rows, r.rows);
    assert_eq!(csv_lines(&r.csv), 7);
    server.stop().await;
    // The folder is the tiny model's: a server with another model may not resume into it.
    let other = start("nearest".into()).await;
    let err = fov::run(&other.client, &maps, &cfg).await.unwrap_err();
    assert!(
        matches!(err, mapmae_clients::studies::StudyError::OtherModel { .. }),
        "{err}"
    );
    assert!(err.to_string().contains("`nearest`"), "{err}");
    assert_eq!(csv_lines(&r.csv), 7);
    other.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn explore_study_runs_every_algorithm_from_shared_starts() {
    let tmp = tempfile::tempdir().unwrap();
    let maps = maps(tmp.path());
    let server = start("nearest".into()).await;
    let defaults = ExploreConfig::default();
    let cfg = ExploreConfig {
        runs: 1,
        sim: ExploreSimConfig {
            max_steps: 6,
            ..defaults.sim
        },
        out_dir: tmp.path().join("explore"),
        quiet: true,
        ..defaults
    };
    let r = explore::run(&server.client, &maps, &cfg).await.unwrap();
    assert_eq!((r.ran, r.rows.len()), (8, 8));
    for m in &maps {
        let rows: Vec<_> = r.rows.iter().filter(|x| x.map_id == m.id).collect();
        assert_eq!(rows.len(), 4);
        // Every algorithm starts from the same cells, all free and in one region.
        assert!(rows
            .iter()
            .all(|x| x.starts == rows[0].starts && x.seed == rows[0].seed));
        let starts = cells_from_field(&rows[0].starts).unwrap();
        assert_eq!(starts.len(), 3);
        let region = largest_free_region(&m.map);
        assert!(starts.iter().all(|s| region
            .binary_search_by_key(&(s.y, s.x), |c| (c.y, c.x))
            .is_ok()));
    }
    let mut moved = 0;
    for row in &r.rows {
        let cov = floats_from_field(&row.coverage_curve).unwrap();
        let acc = floats_from_field(&row.accuracy_curve).unwrap();
        assert!(row.steps <= cfg.sim.max_steps, "{row:?}");
        assert_eq!(cov.len(), row.steps + 1, "{row:?}");
        assert_eq!(acc.len(), row.steps + 1, "{row:?}");
        assert!(
            cov.iter().chain(&acc).all(|v| (0.0..=1.0).contains(v)),
            "{row:?}"
        );
        // Coverage never shrinks; the prediction does not get markedly worse as more is seen.
        assert!(cov.windows(2).all(|w| w[1] >= w[0] - 1e-4), "{row:?}");
        assert!(row.final_accuracy >= row.initial_accuracy - 0.05, "{row:?}");
        assert!(row.initial_coverage > 0.0 && row.initial_coverage < 1.0);
        if let Some(c) = row.coverage_at_target {
            assert!(
                row.reached && c >= row.initial_coverage - 1e-9 && c <= row.final_coverage + 1e-9
            );
            assert!(acc.iter().any(|&a| a >= cfg.sim.target - 1e-4));
        } else {
            assert!(!row.reached && acc.iter().all(|&a| a < cfg.sim.target + 1e-4));
        }
        assert!(["target", "done", "cap", "stalled"].contains(&row.stop.as_str()));
        moved += usize::from(row.final_coverage > row.initial_coverage);
    }
    assert!(moved >= 4, "robots hardly explored: {:?}", r.rows);
    for a in ALGORITHMS {
        assert!(
            r.markdown.contains(explore::paper_name(a)),
            "{}",
            r.markdown
        );
    }
    assert_eq!(csv_lines(&r.csv), 9);
    for f in &r.figures {
        assert_png(f);
    }
    let again = explore::run(&server.client, &maps, &cfg).await.unwrap();
    assert_eq!(again.ran, 0);
    assert_eq!(again.rows, r.rows);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn navigate_study_drives_both_methods_on_shared_pairs() {
    let tmp = tempfile::tempdir().unwrap();
    let maps = maps(tmp.path());
    let server = start("nearest".into()).await;
    let cfg = NavConfig {
        maps: 2,
        pairs: 2,
        max_steps: 40,
        examples: 1,
        out_dir: tmp.path().join("nav"),
        quiet: true,
        ..NavConfig::default()
    };
    let r = navigate::run(&server.client, &maps, &cfg).await.unwrap();
    assert_eq!((r.ran, r.rows.len()), (4, 4));
    let mut reached = 0;
    for row in &r.rows {
        let truth = &maps.iter().find(|m| m.id == row.map_id).unwrap().map;
        let start = cells_from_field(&row.start).unwrap()[0];
        let goal = cells_from_field(&row.goal).unwrap()[0];
        let route = cells_from_field(&row.route).unwrap();
        let ends = cells_from_field(&row.waypoints).unwrap();
        assert!(row.steps > 0 && row.steps <= cfg.max_steps, "{row:?}");
        assert_eq!(ends.len(), row.steps + 1);
        assert_eq!(route.first(), Some(&start));
        assert_eq!(ends.first(), Some(&start));
        assert!(route_is_free(truth, &route), "{row:?}");
        assert!(route.windows(2).all(|w| {
            let (dx, dy) = (w[0].x.abs_diff(w[1].x), w[0].y.abs_diff(w[1].y));
            dx <= 1 && dy <= 1 && dx + dy > 0
        }));
        assert!(row.optimal_length >= cfg.min_distance);
        if row.reached {
            reached += 1;
            assert_eq!(route.last(), Some(&goal));
            // Nobody beats the shortest route in the truth.
            assert!(row.distance >= row.optimal_length - 1e-6, "{row:?}");
        } else {
            assert_ne!(ends.last(), Some(&goal));
        }
        assert_eq!(truth.get(goal.x, goal.y), Class::Free);
    }
    assert!(reached >= 2, "{:?}", r.rows);
    // Both methods ran on the same pairs.
    for p in r
        .rows
        .iter()
        .filter(|x| x.method == predictive(DEFAULT_HORIZON))
    {
        let n = r
            .rows
            .iter()
            .find(|x| x.method == NON_PREDICTIVE && x.map_id == p.map_id && x.pair == p.pair)
            .expect("paired run");
        assert_eq!((&n.start, &n.goal), (&p.start, &p.goal));
    }
    assert_eq!(csv_lines(&r.csv), 5);
    assert_eq!(r.figures.len(), 1);
    assert_png(&r.figures[0]);
    assert!(r.markdown.contains("Success"));
    let again = navigate::run(&server.client, &maps, &cfg).await.unwrap();
    assert_eq!(again.ran, 0);
    assert_eq!(again.rows, r.rows);
    server.stop().await;
}

/// The server's prediction of a known map, as `/v1/inpaint` labels it, for a local planner:
/// with it a local step sees exactly the classes the server's step plans on. The planners'
/// predictor is synchronous, so the call blocks this worker while the server runs on the other.
fn served_prediction(client: &MapmaeClient) -> Box<Predictor<'_>> {
    Box::new(move |known: &KnownMap| {
        let fail = |e: String| PlanError::Prediction(format!("/v1/inpaint: {e}"));
        let body = known_request(known).map_err(|e| fail(e.to_string()))?;
        let handle = tokio::runtime::Handle::current();
        let reply =
            tokio::task::block_in_place(|| handle.block_on(plan_api::inpaint(client, &body)))
                .map_err(|e| fail(e.to_string()))?;
        let map = reply_classes(&reply, known.width(), known.height(), "/v1/inpaint")
            .map_err(|e| fail(e.to_string()))?;
        Ok(Prediction {
            map,
            uncertainty: None,
        })
    })
}

/// Runs are equal move for move; centres crossed JSON, so they may differ in the last bits.
fn assert_same_exploration(local: &ExploreRun, http: &ExploreRun, what: &str) {
    assert_eq!(
        (local.steps, local.stop, &local.robots),
        (http.steps, http.stop, &http.robots),
        "{what}"
    );
    assert_eq!(local.coverage, http.coverage, "{what}");
    assert_eq!(local.accuracy, http.accuracy, "{what}");
    assert_eq!(
        (local.at_target, local.at_target_inside),
        (http.at_target, http.at_target_inside),
        "{what}"
    );
    assert_eq!(local.answers.len(), http.answers.len(), "{what}");
    for (l, h) in local.answers.iter().zip(&http.answers) {
        assert_eq!(
            (&l.targets, l.done, l.phase, l.candidates),
            (&h.targets, h.done, h.phase, h.candidates),
            "{what}"
        );
        assert_eq!(l.centres.len(), h.centres.len(), "{what}");
        for (a, b) in l.centres.iter().zip(&h.centres) {
            assert!(a.dist(*b) < 1e-9, "{what}: centre {a:?} vs {b:?}");
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn local_and_http_planners_give_identical_runs() {
    let truth: ClassMap =
        mapmae_clients::procgen::generate(&mapmae_clients::procgen::GeneratorParams::default(), 3)
            .expect("generate");
    let server = start("nearest".into()).await;
    let client = &server.client;
    let pair = pick_pair(&truth, 1, 100.0).unwrap();
    let mut surprised = 0;
    for (policy, horizon) in [
        (UnknownPolicy::Free, Horizon::All),
        (UnknownPolicy::Predicted, Horizon::All),
        (UnknownPolicy::Predicted, Horizon::FovRings(1)),
    ] {
        let cfg = NavSimConfig {
            policy,
            horizon,
            max_step: 32,
            max_steps: 60,
            ..NavSimConfig::default()
        };
        let mut local = LocalNavigator {
            costmap: CostmapParams::default(),
            predict: Some(served_prediction(client)),
        };
        let l = simulate_navigation(&truth, pair.start, pair.goal, &cfg, &mut local)
            .await
            .unwrap();
        let h = simulate_navigation(
            &truth,
            pair.start,
            pair.goal,
            &cfg,
            &mut HttpNavigator { client },
        )
        .await
        .unwrap();
        assert_eq!(l, h, "{policy:?} {horizon}");
        assert!(l.steps > 1 && l.reached(), "{policy:?}: {l:?}");
        surprised += l.surprises + l.fallbacks;
    }
    // The predictive run must have hit what only it can: a wall the prediction hid, or a step
    // the prediction walled off; otherwise only the optimistic rules were compared.
    assert!(surprised > 0, "no surprise and no fallback to compare");
    let starts = start_cells(&truth, 3, 5).unwrap();
    let cfg = ExploreSimConfig {
        max_steps: 8,
        ..ExploreSimConfig::default()
    };
    for algorithm in &ALGORITHMS[..3] {
        let mut local = LocalExplorer {
            params: ExploreParams {
                algorithm: *algorithm,
                seed: 9,
                ..ExploreParams::default()
            },
            predict: Some(served_prediction(client)),
        };
        let mut http = HttpExplorer {
            client,
            algorithm: *algorithm,
            u2_rule: Default::default(),
            seed: 9,
        };
        let l = simulate_exploration(&truth, &starts, &cfg, &mut local)
            .await
            .unwrap();
        let h = simulate_exploration(&truth, &starts, &cfg, &mut http)
            .await
            .unwrap();
        assert_same_exploration(&l, &h, &format!("{algorithm:?}"));
        assert!(
            l.steps > 0 && l.accuracy.len() == l.steps + 1,
            "{algorithm:?}: {l:?}"
        );
        assert!(l.coverage.last() > l.coverage.first(), "{algorithm:?}");
    }
    server.stop().await;
}
