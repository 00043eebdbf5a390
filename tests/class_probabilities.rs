//! A class-probability model behind the HTTP API: clean 3-class answers, probabilities on
//! request, one-forward uncertainty methods; and the refusals an RGB model gives for them.

mod common;

use axum::http::StatusCode;
use common::*;
use mapmae::model::config::OutputKind;
use mapmae::model::weights;
use mapmae::server::ServerConfig;
use std::path::PathBuf;
use std::sync::OnceLock;

/// A tiny random class-logit checkpoint, written once per test binary.
fn class_model_dir() -> PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("mapmae-class-model-{}", std::process::id()));
        let mut cfg = tiny_config();
        cfg.output = OutputKind::ClassLogits;
        weights::write_random_checkpoint(&dir, &cfg, 7).expect("write class model");
        dir
    })
    .clone()
}

async fn class_app() -> axum::Router {
    let mut cfg = ServerConfig::for_model(class_model_dir().display().to_string());
    cfg.port = 0;
    app_with(cfg).await.0
}

const CLASS_COLOURS: [[u8; 3]; 3] = [[0, 255, 0], [255, 0, 0], [0, 0, 255]];

/// A 200, or the server's error message as the failure.
fn assert_ok(status: StatusCode, body: &[u8]) {
    assert_eq!(status, StatusCode::OK, "{}", String::from_utf8_lossy(body));
}

#[tokio::test]
async fn a_three_class_map_comes_back_as_a_clean_three_class_map() {
    let app = class_app().await;
    let map = floor_map();
    let body = png(&map.to_rgb());
    for output in ["composite", "prediction", "labels"] {
        let (status, _, bytes) = send(
            &app,
            post_bytes(
                &format!("/v1/inpaint?fov_rings=2&output={output}"),
                "image/png",
                body.clone(),
            ),
        )
        .await;
        assert_ok(status, &bytes);
        let img = image::load_from_memory(&bytes).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), (224, 224));
        let stray = img
            .pixels()
            .filter(|p| !CLASS_COLOURS.contains(&p.0))
            .count();
        assert_eq!(stray, 0, "{output}: {stray} pixels are no class colour");
        if output != "prediction" {
            // The outer two rings are hidden; the centre is known and comes back as sent.
            for (x, y) in [(112u32, 112u32), (100, 60), (150, 150)] {
                assert_eq!(img.get_pixel(x, y).0, map.get(x as usize, y as usize).rgb());
            }
        }
    }
}

#[tokio::test]
async fn probabilities_come_on_request_and_sum_to_one() {
    let app = class_app().await;
    let body = png(&floor_map().to_rgb());
    let (status, _, bytes) = send(
        &app,
        post_bytes(
            "/v1/inpaint?fov_rings=3&output=probabilities",
            "image/png",
            body.clone(),
        ),
    )
    .await;
    assert_eq!(status, StatusCode::OK);
    let probs = image::load_from_memory(&bytes).unwrap().to_rgb8();
    for p in probs.pixels() {
        let sum: u32 = p.0.iter().map(|&v| v as u32).sum();
        assert!((253..=257).contains(&sum), "{:?} does not sum to 255", p.0);
    }
    let json = serde_json::json!({"image": b64(&body), "mask": {"mode": "fov_rings", "rings": 3}});
    let (status, _, bytes) = send(&app, post_json("/v1/inpaint?probabilities=true", &json)).await;
    assert_eq!(status, StatusCode::OK);
    let v: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
    let with = decode_png(v["probabilities_png"].as_str().expect("probabilities_png"));
    assert_eq!(
        with, probs,
        "JSON and bare answers carry the same probabilities"
    );
    let (_, _, bytes) = send(&app, post_json("/v1/inpaint", &json)).await;
    let v: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
    assert!(v.get("probabilities_png").is_none(), "sent unasked");
    // The prediction is the arg-max of the probabilities.
    let pred = decode_png(v["prediction_png"].as_str().unwrap());
    for (q, p) in pred.pixels().zip(probs.pixels()) {
        let top = (0..3).max_by_key(|&k| p.0[k]).unwrap();
        if p.0.iter().filter(|&&c| c == p.0[top]).count() == 1 {
            assert_eq!(q.0[top], 255, "{:?} vs {:?}", q.0, p.0);
        }
    }
}

#[tokio::test]
async fn one_forward_uncertainty_methods_are_bounded_and_zero_where_observed() {
    let app = class_app().await;
    let map = floor_map();
    let json = serde_json::json!({"image": b64(&png(&map.to_rgb())), "mask": {"mode": "fov_rings", "rings": 2}});
    for (method, max) in [("entropy", 1.0f32), ("one_minus_max", 2.0 / 3.0 + 1e-6)] {
        let (status, _, bytes) = send(
            &app,
            post_json(&format!("/v1/uncertainty?method={method}"), &json),
        )
        .await;
        assert_ok(status, &bytes);
        let v: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
        assert_eq!(v["method"], method);
        let raw =
            mapmae::mapio::encode::base64_decode(v["variance_f32"].as_str().unwrap()).unwrap();
        let vals: Vec<f32> = raw
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
            .collect();
        assert_eq!(vals.len(), 224 * 224);
        assert!(
            vals.iter().all(|&u| (0.0..=max).contains(&u)),
            "{method} out of range"
        );
        // Ring 2 hides the outer 32 px; the centre pixel is observed.
        assert_eq!(vals[112 * 224 + 112], 0.0);
        assert!(
            vals[5 * 224 + 5] > 0.0,
            "{method}: a random model is never certain"
        );
    }
}

#[tokio::test]
async fn an_rgb_model_refuses_what_needs_class_probabilities() {
    let app = app().await;
    let body = png(&floor_map().to_rgb());
    for uri in [
        "/v1/uncertainty?fov_rings=2&method=entropy",
        "/v1/uncertainty?fov_rings=2&method=one_minus_max",
        "/v1/inpaint?fov_rings=2&output=probabilities",
    ] {
        let (status, _, bytes) = send(&app, post_bytes(uri, "image/png", body.clone())).await;
        assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{uri}");
        assert_eq!(error_type(&bytes), "validation", "{uri}");
        let msg = String::from_utf8_lossy(&bytes).to_string();
        assert!(msg.contains("class probabilities"), "{uri}: {msg}");
    }
    let (status, _, _) = send(
        &app,
        post_bytes(
            "/v1/uncertainty?fov_rings=2&method=noise_variance",
            "image/png",
            body,
        ),
    )
    .await;
    assert_eq!(status, StatusCode::OK);
}

/// A class model whose nearest-known prior outweighs its (random) logits answers with the
/// nearest fill: a wall that runs into the hidden rings is continued straight through them, and
/// everything else stays free. What the prior adds reaches the HTTP answer, not only the
/// evaluator.
#[tokio::test]
async fn the_nearest_prior_continues_a_wall_through_the_hidden_rings() {
    let dir = tempfile::tempdir().expect("temp dir");
    let mut model = tiny_config();
    model.output = OutputKind::ClassLogits;
    model.nearest_prior = 50.0;
    weights::write_random_checkpoint(dir.path(), &model, 7).expect("write model");
    let mut cfg = ServerConfig::for_model(dir.path().display().to_string());
    cfg.port = 0;
    let app = app_with(cfg).await.0;
    let mut map = mapmae::grid::ClassMap::filled(224, 224, mapmae::grid::Class::Free);
    for y in 0..224 {
        for x in 110..113 {
            map.set(x, y, mapmae::grid::Class::Occupied);
        }
    }
    let (status, _, bytes) = send(
        &app,
        post_bytes(
            "/v1/inpaint?fov_rings=2&output=labels",
            "image/png",
            png(&map.to_rgb()),
        ),
    )
    .await;
    assert_ok(status, &bytes);
    let img = image::load_from_memory(&bytes).unwrap().to_rgb8();
    let wrong = (0..224u32)
        .flat_map(|y| (0..224u32).map(move |x| (x, y)))
        .filter(|&(x, y)| img.get_pixel(x, y).0 != map.get(x as usize, y as usize).rgb())
        .count();
    assert_eq!(wrong, 0, "{wrong} pixels differ from the continued wall");
}

/// The shipped default is a class model over a nearest prior, and a 3-class map sent as a bare
/// PNG comes back as a clean 3-class map, prediction included.
#[tokio::test]
async fn the_default_model_answers_a_three_class_map_in_class_colours() {
    let dir = ServerConfig::default_model_dir();
    let model = mapmae::model::MaeConfig::from_file(&dir.join("config.json")).expect("config");
    assert_eq!(model.output, OutputKind::ClassLogits, "{}", dir.display());
    assert!(model.nearest_prior > 0.0, "{}", dir.display());
    let mut cfg = ServerConfig::for_model(dir.display().to_string());
    cfg.port = 0;
    let app = app_with(cfg).await.0;
    let (status, _, bytes) = send(
        &app,
        post_bytes(
            "/v1/inpaint?fov_rings=2&output=prediction",
            "image/png",
            png(&floor_map().to_rgb()),
        ),
    )
    .await;
    assert_ok(status, &bytes);
    let img = image::load_from_memory(&bytes).unwrap().to_rgb8();
    let stray = img
        .pixels()
        .filter(|p| !CLASS_COLOURS.contains(&p.0))
        .count();
    assert_eq!(stray, 0, "{stray} pixels are no class colour");
}
