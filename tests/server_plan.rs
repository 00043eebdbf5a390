//! Planning endpoints with a tiny model: paths stay off lethal cells and join robot to goal,
//! explore targets are distinct, and bad requests get 422 with a clear message.

mod common;

use axum::http::StatusCode;
use common::*;
use image::{Rgba, RgbaImage};
use mapmae::grid::{Class, ClassMap};
use serde_json::{json, Value};

/// The floor map with everything right of x = 120 unobserved (transparent).
fn partial_png(truth: &ClassMap, known_until_x: u32) -> Vec<u8> {
    let rgb = truth.to_rgb();
    let img = RgbaImage::from_fn(224, 224, |x, y| {
        let p = rgb.get_pixel(x, y).0;
        Rgba([p[0], p[1], p[2], if x < known_until_x { 255 } else { 0 }])
    });
    let mut out = Vec::new();
    image::DynamicImage::ImageRgba8(img)
        .write_to(&mut std::io::Cursor::new(&mut out), image::ImageFormat::Png)
        .unwrap();
    out
}

async fn post(app: &axum::Router, uri: &str, body: Value) -> (StatusCode, Value) {
    let (s, _, b) = send(app, post_json(uri, &body)).await;
    let v = serde_json::from_slice(&b).unwrap_or(Value::Null);
    (s, v)
}

#[tokio::test]
async fn navigate_paths_join_robot_and_goal_and_never_cross_known_walls() {
    // The `nearest` baseline as the predictor: a deterministic prediction with a path to the
    // goal (a random tiny model may legitimately predict walls everywhere).
    let (app, _) = app_with(mapmae::server::ServerConfig::for_model("nearest")).await;
    let truth = floor_map();
    let map = partial_png(&truth, 120);
    for prediction in [true, false] {
        let body = json!({"map": {"image": b64(&map)}, "robot": {"x": 40, "y": 40}, "goal": {"x": 180, "y": 180},
                          "prediction": prediction, "include_prediction": true, "include_costmap": true, "max_step": 400});
        let (s, v) = post(&app, "/v1/plan/navigate", body).await;
        assert_eq!(s, StatusCode::OK, "{v}");
        let path = v["path"].as_array().unwrap();
        assert_eq!(path[0], json!({"x": 40, "y": 40}));
        assert_eq!(path[path.len() - 1], json!({"x": 180, "y": 180}));
        for w in path.windows(2) {
            let (ax, ay) = (w[0]["x"].as_i64().unwrap(), w[0]["y"].as_i64().unwrap());
            let (bx, by) = (w[1]["x"].as_i64().unwrap(), w[1]["y"].as_i64().unwrap());
            assert!((ax - bx).abs() <= 1 && (ay - by).abs() <= 1, "path jumps");
        }
        for c in path {
            let (x, y) = (
                c["x"].as_u64().unwrap() as usize,
                c["y"].as_u64().unwrap() as usize,
            );
            if x < 120 {
                assert_eq!(
                    truth.get(x, y),
                    Class::Free,
                    "path crosses a known wall at ({x},{y})"
                );
            }
        }
        let wi = v["waypoint_index"].as_u64().unwrap() as usize;
        assert!(wi <= 400);
        assert_eq!(v["waypoint"], path[wi]);
        assert_eq!(v["prediction_used"], json!(prediction));
        assert_eq!(v["prediction_png"].is_string(), prediction);
        assert!(v["costmap_png"].is_string());
        if !prediction {
            // Without prediction the robot stops at the frontier of what it observed.
            assert_eq!(v["limit"], "frontier");
            assert!(v["waypoint"]["x"].as_u64().unwrap() < 120);
        }
    }
}

#[tokio::test]
async fn navigate_with_uncertainty_penalty_and_grid_coordinates() {
    let app = app().await;
    let truth = floor_map();
    let map = partial_png(&truth, 120);
    let body = json!({"map": {"image": b64(&map)}, "robot": {"x": 40, "y": 183}, "goal": {"x": 60, "y": 43},
                      "coords": "grid", "unknown_policy": {"kind": "predicted_with_penalty", "threshold": 0.01, "penalty": 5.0},
                      "uncertainty": {"n": 3, "sigma": 0.05, "seed": 1}});
    let (s, v) = post(&app, "/v1/plan/navigate", body).await;
    assert_eq!(s, StatusCode::OK, "{v}");
    // Grid y is flipped: robot (40, 183) in grid rows is image (40, 40).
    assert_eq!(v["path"][0], json!({"x": 40, "y": 183}));
    assert_eq!(v["reached"], json!(false));
}

#[tokio::test]
async fn navigate_bad_requests_are_422_with_a_message() {
    let app = app().await;
    let map = b64(&png(&floor_map().to_rgb()));
    let cases = [
        (
            "robot in wall",
            json!({"map": {"image": map}, "robot": {"x": 21, "y": 21}, "goal": {"x": 100, "y": 100}}),
        ),
        (
            "goal outside map",
            json!({"map": {"image": map}, "robot": {"x": 40, "y": 40}, "goal": {"x": 500, "y": 100}}),
        ),
        (
            "goal in outside area",
            json!({"map": {"image": map}, "robot": {"x": 40, "y": 40}, "goal": {"x": 5, "y": 5}}),
        ),
        (
            "zero max step",
            json!({"map": {"image": map}, "robot": {"x": 40, "y": 40}, "goal": {"x": 100, "y": 100}, "max_step": 0}),
        ),
        (
            "nan inflation",
            json!({"map": {"image": map}, "robot": {"x": 40, "y": 40}, "goal": {"x": 100, "y": 100}, "costmap": {"inflation_radius": -1.0}}),
        ),
        (
            "policy without prediction",
            json!({"map": {"image": map}, "robot": {"x": 40, "y": 40}, "goal": {"x": 100, "y": 100}, "prediction": false, "unknown_policy": {"kind": "predicted"}}),
        ),
        (
            "rgb map",
            json!({"map": {"image": map, "modality": "rgb"}, "robot": {"x": 40, "y": 40}, "goal": {"x": 100, "y": 100}}),
        ),
    ];
    for (name, body) in cases {
        let (s, v) = post(&app, "/v1/plan/navigate", body).await;
        assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY, "{name}: {v}");
        assert_eq!(v["error_type"], "validation", "{name}");
        assert!(!v["error"].as_str().unwrap().is_empty());
    }
}

#[tokio::test]
async fn explore_targets_are_distinct_for_every_algorithm() {
    let app = app().await;
    let truth = floor_map();
    let map = partial_png(&truth, 80);
    for algo in ["lawnmower", "kmeans_u", "kmeans_r", "kmeans_u2"] {
        let body = json!({"map": {"image": b64(&map)}, "robots": [{"x": 30, "y": 30}, {"x": 50, "y": 100}, {"x": 40, "y": 180}],
                          "algorithm": algo, "seed": 3, "uncertainty": {"n": 3}});
        let (s, v) = post(&app, "/v1/plan/explore", body.clone()).await;
        assert_eq!(s, StatusCode::OK, "{algo}: {v}");
        let t = v["targets"].as_array().unwrap();
        assert_eq!(t.len(), 3);
        for i in 0..3 {
            for j in i + 1..3 {
                assert_ne!(t[i], t[j], "{algo}: robots {i} and {j} share a target");
            }
        }
        assert!(v["prediction_png"].is_string());
        assert!((v["explored_fraction"].as_f64().unwrap() - 80.0 / 224.0).abs() < 1e-9);
        // Deterministic for a seed.
        let (_, v2) = post(&app, "/v1/plan/explore", body).await;
        assert_eq!(v["targets"], v2["targets"], "{algo} is not deterministic");
        if algo == "kmeans_u2" {
            // The default reading weights unexplored cells and thresholds nothing.
            assert!(v["variance_threshold"].is_null(), "{v}");
        }
    }
    // The readings that add explored cells above a variance threshold report it.
    for rule in ["non_zero", "quantile"] {
        let body = json!({"map": {"image": b64(&map)}, "robots": [{"x": 30, "y": 30}, {"x": 50, "y": 100}],
                          "algorithm": "kmeans_u2", "u2_rule": rule, "uncertainty": {"n": 3}});
        let (s, v) = post(&app, "/v1/plan/explore", body).await;
        assert_eq!(s, StatusCode::OK, "{rule}: {v}");
        let t = v["variance_threshold"].as_f64().unwrap();
        assert_eq!(t == 0.0, rule == "non_zero", "{rule}: {t}");
    }
}

#[tokio::test]
async fn explore_bad_requests_are_422_with_a_message() {
    let app = app().await;
    let map = b64(&partial_png(&floor_map(), 80));
    let many: Vec<Value> = (0..10_000)
        .map(|i| json!({"x": 30 + i % 50, "y": 30}))
        .collect();
    let cases = [
        (
            "zero robots",
            json!({"map": {"image": map}, "robots": [], "algorithm": "kmeans_u"}),
        ),
        (
            "10000 robots",
            json!({"map": {"image": map}, "robots": many, "algorithm": "kmeans_u"}),
        ),
        (
            "10000 robots u2",
            json!({"map": {"image": map}, "robots": many, "algorithm": "kmeans_u2"}),
        ),
        (
            "robot in wall",
            json!({"map": {"image": map}, "robots": [{"x": 21, "y": 50}], "algorithm": "kmeans_u"}),
        ),
        (
            "robot off map",
            json!({"map": {"image": map}, "robots": [{"x": 400, "y": 50}], "algorithm": "lawnmower"}),
        ),
        (
            "footprint too large",
            json!({"map": {"image": map}, "robots": [{"x": 40, "y": 50}], "algorithm": "kmeans_u", "footprint": 1000}),
        ),
        (
            "unknown u2 rule",
            json!({"map": {"image": map}, "robots": [{"x": 40, "y": 50}], "algorithm": "kmeans_u2", "u2_rule": "entropy?"}),
        ),
        (
            "unknown motion",
            json!({"map": {"image": map}, "robots": [{"x": 40, "y": 50}], "algorithm": "kmeans_u", "motion": "swim"}),
        ),
        (
            "bad quantile",
            json!({"map": {"image": map}, "robots": [{"x": 40, "y": 50}], "algorithm": "kmeans_u2", "variance_quantile": 1.5}),
        ),
    ];
    for (name, body) in cases {
        let (s, v) = post(&app, "/v1/plan/explore", body).await;
        assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY, "{name}: {v}");
        assert_eq!(v["error_type"], "validation", "{name}");
    }
    let (s, v) = post(
        &app,
        "/v1/plan/explore",
        json!({"map": {"image": map}, "robots": [{"x": 40, "y": 50}], "algorithm": "spiral"}),
    )
    .await;
    assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY, "{v}");
}

#[tokio::test]
async fn a_walled_off_goal_is_no_path_not_a_validation_error() {
    let app = app().await;
    let mut walled = ClassMap::filled(224, 224, Class::Free);
    for y in 0..224 {
        walled.set(100, y, Class::Occupied);
    }
    let map = b64(&partial_png(&walled, 224));
    let body = json!({"map": {"image": map}, "robot": {"x": 40, "y": 40}, "goal": {"x": 180, "y": 180},
                      "prediction": false});
    let (s, v) = post(&app, "/v1/plan/navigate", body).await;
    assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY, "{v}");
    assert_eq!(v["error_type"], "no_path", "{v}");
    // The same map with the goal on the robot's side plans fine.
    let body = json!({"map": {"image": map}, "robot": {"x": 40, "y": 40}, "goal": {"x": 80, "y": 180},
                      "prediction": false});
    let (s, v) = post(&app, "/v1/plan/navigate", body).await;
    assert_eq!(s, StatusCode::OK, "{v}");
}

#[tokio::test]
async fn navigate_horizons_bound_the_predictive_step_and_bad_ones_are_422() {
    let (app, _) = app_with(mapmae::server::ServerConfig::for_model("nearest")).await;
    let truth = floor_map();
    // Observed: every column left of x = 120, so a cell's distance to what is observed is
    // x - 119 and k rings reach x = 119 + 16 k.
    let map = b64(&partial_png(&truth, 120));
    let step = |horizon: Value| {
        json!({"map": {"image": map}, "robot": {"x": 40, "y": 40}, "goal": {"x": 180, "y": 180},
               "max_step": 2000, "horizon": horizon})
    };
    let mut reach = vec![];
    for (horizon, bound) in [
        (json!({"fov_rings": 1}), Some(135)),
        (json!({"fov_rings": 2}), Some(151)),
        (json!({"fov_rings": 3}), Some(167)),
        (json!("all"), None),
    ] {
        let (s, v) = post(&app, "/v1/plan/navigate", step(horizon.clone())).await;
        assert_eq!(s, StatusCode::OK, "{horizon}: {v}");
        let wi = v["waypoint_index"].as_u64().unwrap() as usize;
        let path = v["path"].as_array().unwrap();
        if let Some(b) = bound {
            for c in &path[..=wi] {
                assert!(
                    c["x"].as_u64().unwrap() <= b,
                    "{horizon}: {c} beyond the horizon"
                );
            }
            if v["limit"] == "frontier" {
                // Every path cell is passable, so predicted free: only the horizon stops it.
                let next = &path[wi + 1];
                assert!(
                    next["x"].as_u64().unwrap() > b,
                    "{horizon}: stopped before {next}"
                );
            }
        }
        reach.push(wi);
    }
    // One plan (on the whole prediction) cut at ever wider horizons.
    assert!(reach.windows(2).all(|w| w[0] <= w[1]), "{reach:?}");
    for bad in [
        json!({"fov_rings": 0}),
        json!({"fov_rings": 4}),
        json!({"fov_rings": 300}),
        json!("some"),
        json!({"fov_rings": 1, "extra": 2}),
    ] {
        let (s, v) = post(&app, "/v1/plan/navigate", step(bad.clone())).await;
        assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY, "{bad}: {v}");
        assert_eq!(v["error_type"], "validation", "{bad}");
    }
}

#[tokio::test]
async fn explore_grid_coordinates_flip_centres_as_well_as_targets() {
    let app = app().await;
    let map = b64(&partial_png(&floor_map(), 80));
    let robots = [(30usize, 30usize), (50, 100), (40, 180)];
    let body = |coords: &str, prev: Value| {
        let flip = |y: usize| if coords == "grid" { 223 - y } else { y };
        let rs: Vec<Value> = robots
            .iter()
            .map(|&(x, y)| json!({"x": x, "y": flip(y)}))
            .collect();
        json!({"map": {"image": map}, "robots": rs, "algorithm": "kmeans_u", "seed": 3,
               "coords": coords, "prev_centres": prev, "predict": false})
    };
    let (s, image) = post(&app, "/v1/plan/explore", body("image", json!([]))).await;
    assert_eq!(s, StatusCode::OK, "{image}");
    let (s, grid) = post(&app, "/v1/plan/explore", body("grid", json!([]))).await;
    assert_eq!(s, StatusCode::OK, "{grid}");
    let ys = |v: &Value, key: &str| -> Vec<f64> {
        v[key]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p["y"].as_f64().unwrap())
            .collect()
    };
    for key in ["targets", "centres"] {
        let (a, b) = (ys(&image, key), ys(&grid, key));
        assert_eq!(a.len(), b.len());
        for (ia, gb) in a.iter().zip(&b) {
            assert!(
                (223.0 - ia - gb).abs() < 1e-9,
                "{key}: image {a:?} grid {b:?}"
            );
        }
    }
    // Each frame's centres sent back in its own frame give the same stability verdict.
    let (_, image2) = post(
        &app,
        "/v1/plan/explore",
        body("image", image["centres"].clone()),
    )
    .await;
    let (_, grid2) = post(
        &app,
        "/v1/plan/explore",
        body("grid", grid["centres"].clone()),
    )
    .await;
    // (The grid frame's centres come back through two row flips: equal up to rounding.)
    for v in [&image2, &grid2] {
        assert!(v["centre_shift"].as_f64().unwrap() < 1e-9, "{v}");
    }
    assert_eq!(grid2["stabilised"], json!(true));
}

#[tokio::test]
async fn aerial_robots_may_hover_over_walls_ground_robots_may_not() {
    let app = app().await;
    let map = b64(&partial_png(&floor_map(), 80));
    let over_wall = json!([{"x": 21, "y": 50}, {"x": 40, "y": 100}]);
    let body = |motion: &str| json!({"map": {"image": map}, "robots": over_wall, "algorithm": "kmeans_u", "motion": motion});
    let (s, v) = post(&app, "/v1/plan/explore", body("ground")).await;
    assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY, "{v}");
    let (s, v) = post(&app, "/v1/plan/explore", body("aerial")).await;
    assert_eq!(s, StatusCode::OK, "{v}");
    // Every unexplored cell is a candidate for a flying team (nothing is out of reach).
    assert_eq!(v["candidates"].as_u64().unwrap() as usize, 224 * (224 - 80));
}
