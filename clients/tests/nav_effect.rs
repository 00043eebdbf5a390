//! The product's navigation claim, end to end: on one validation map, a fixed start-goal pair and seed, the
//! predictive navigator (shipped default model, unknown cells costed by the prediction) reaches
//! the goal in fewer steps than the non-predictive one (unknown as free, moving only through
//! observed cells), both driven over the HTTP API under the same step semantics.

use mapmae::server::ServerConfig;
use mapmae_clients::dataset::{Dataset, LoadOptions, Source};
use mapmae_clients::studies::navigate::{
    largest_maps, pick_pair, run_one, NavConfig, DEFAULT_HORIZON,
};
use mapmae_clients::MapmaeClient;
use std::path::Path;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn predictive_navigation_needs_fewer_steps_than_non_predictive() {
    // shared/ lies beside the checkout, here and in CI.
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data");
    let opts = LoadOptions {
        sources: vec![Source::R2v],
        ..LoadOptions::validation()
    };
    let maps = Dataset::load(&root, &opts).expect("the validation split loads");
    let map = largest_maps(&maps, 1).pop().expect("a validation map");
    let pair = pick_pair(&map.map, 0, 100.0).expect("a far-apart pair");

    let mut cfg = ServerConfig::defaults();
    cfg.port = 0;
    let server = mapmae::server::spawn(cfg)
        .await
        .expect("default model serves");
    let client = MapmaeClient::new(&server.url()).unwrap();
    let nav = NavConfig {
        quiet: true,
        ..NavConfig::default()
    };
    let with = run_one(&client, &map.map, pair, Some(DEFAULT_HORIZON), &nav)
        .await
        .unwrap();
    let without = run_one(&client, &map.map, pair, None, &nav).await.unwrap();
    server.stop().await.unwrap();
    eprintln!(
        "map {}: predictive {} steps ({:.0} px, {} surprises), non-predictive {} steps ({:.0} px)",
        map.id, with.steps, with.distance, with.surprises, without.steps, without.distance
    );
    assert!(
        with.reached() && without.reached(),
        "both must reach the goal: {with:?} / {without:?}"
    );
    assert!(
        with.steps < without.steps,
        "predictive {} steps vs non-predictive {}",
        with.steps,
        without.steps
    );
}
