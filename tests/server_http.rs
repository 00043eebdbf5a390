//! In-process tests of every endpoint: success paths, and bad input getting the documented
//! status and JSON error with the server still serving afterwards.

mod common;

use axum::http::StatusCode;
use common::*;
use mapmae::grid::{Class, ClassMap};
use serde_json::json;

async fn still_serving(app: &axum::Router) {
    let (s, _, _) = send(app, get("/live")).await;
    assert_eq!(s, StatusCode::OK);
    let map = floor_map().to_rgb();
    let body = json!({"image": b64(&png(&map)), "mask": {"mode": "fov_rings", "rings": 1}});
    let (s, _, _) = send(app, post_json("/v1/inpaint", &body)).await;
    assert_eq!(s, StatusCode::OK, "inpaint broke after a bad request");
}

#[tokio::test]
async fn inpaint_json_pastes_known_pixels_back_and_reports_the_mask() {
    let app = app().await;
    let map = floor_map().to_rgb();
    let body = json!({"image": b64(&png(&map)), "mask": {"mode": "fov_rings", "rings": 2}});
    let (s, h, b) = send(&app, post_json("/v1/inpaint", &body)).await;
    assert_eq!(s, StatusCode::OK, "{}", String::from_utf8_lossy(&b));
    for k in ["x-queue-time", "x-inference-time", "x-total-time"] {
        assert!(h.get(k).is_some(), "missing header {k}");
    }
    let v: serde_json::Value = serde_json::from_slice(&b).unwrap();
    assert_eq!(
        v["mask"]["frames"][0]["visible"].as_array().unwrap().len(),
        100
    );
    let comp = decode_png(v["composite_png"].as_str().unwrap());
    assert_eq!((comp.width(), comp.height()), (224, 224));
    // Centre (visible, known) pixels are bit-identical; the masked ring is not the input.
    for (x, y) in [(40u32, 40u32), (112, 112), (150, 60), (183, 183)] {
        assert_eq!(
            comp.get_pixel(x, y),
            map.get_pixel(x, y),
            "known pixel ({x},{y}) changed"
        );
    }
    let labels = decode_png(v["labels_png"].as_str().unwrap());
    for p in labels.pixels() {
        assert!(
            Class::ALL.iter().any(|c| c.rgb() == p.0),
            "label colour {:?} not in palette",
            p.0
        );
    }
    assert_eq!(v["palette"].as_array().unwrap().len(), 3);
}

#[tokio::test]
async fn inpaint_takes_a_bare_png_with_query_options_for_curl() {
    let app = app().await;
    let map = floor_map().to_rgb();
    let (s, h, b) = send(
        &app,
        post_bytes("/v1/inpaint?fov_rings=2", "image/png", png(&map)),
    )
    .await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(h["content-type"], "image/png");
    let img = image::load_from_memory(&b).unwrap().to_rgb8();
    assert_eq!(img.get_pixel(112, 112), map.get_pixel(112, 112));
    let (s, _, b) = send(
        &app,
        post_bytes(
            "/v1/inpaint?mask=visible:0,1,2&output=prediction",
            "image/png",
            png(&map),
        ),
    )
    .await;
    assert_eq!(s, StatusCode::OK);
    assert!(image::load_from_memory(&b).is_ok());
}

#[tokio::test]
async fn uncertainty_is_reproducible_per_seed_and_zero_where_known() {
    let app = app().await;
    let map = floor_map().to_rgb();
    let body = json!({"image": b64(&png(&map)), "mask": {"mode": "fov_rings", "rings": 3},
                      "n": 4, "sigma": 0.1, "seed": 7, "variance_as_array": true});
    let (s, _, b1) = send(&app, post_json("/v1/uncertainty", &body)).await;
    assert_eq!(s, StatusCode::OK, "{}", String::from_utf8_lossy(&b1));
    let (_, _, b2) = send(&app, post_json("/v1/uncertainty", &body)).await;
    let v1: serde_json::Value = serde_json::from_slice(&b1).unwrap();
    let v2: serde_json::Value = serde_json::from_slice(&b2).unwrap();
    assert_eq!(
        v1["variance_f32"], v2["variance_f32"],
        "same seed, different answer"
    );
    let var: Vec<f32> = serde_json::from_value(v1["variance"].clone()).unwrap();
    assert_eq!(var.len(), 224 * 224);
    assert_eq!(var[112 * 224 + 112], 0.0, "known pixel has variance");
    assert!(var[5 * 224 + 5] > 0.0, "masked pixel has no variance");
    assert!(v1["variance_max"].as_f64().unwrap() > 0.0);
    let raw = mapmae::mapio::encode::base64_decode(v1["variance_f32"].as_str().unwrap()).unwrap();
    assert_eq!(raw.len(), 224 * 224 * 4);
    assert!(decode_png(v1["heatmap_png"].as_str().unwrap()).width() == 224);
    let mut other = body.clone();
    other["seed"] = json!(8);
    let (_, _, b3) = send(&app, post_json("/v1/uncertainty", &other)).await;
    let v3: serde_json::Value = serde_json::from_slice(&b3).unwrap();
    assert_ne!(v1["variance_f32"], v3["variance_f32"], "seed is ignored");
}

fn grid_json(w: usize, h: usize) -> serde_json::Value {
    let mut data = vec![0i64; w * h];
    for gy in 0..h {
        for gx in 0..w {
            data[gy * w + gx] = if gx >= w * 2 / 3 {
                -1
            } else if gy == 5 || gx == 9 {
                100
            } else {
                0
            };
        }
    }
    json!({"header": {"frame_id": "map", "stamp": {"sec": 3, "nanosec": 4}},
           "info": {"resolution": 0.05, "width": w, "height": h,
                    "origin": {"position": {"x": -1.5, "y": 2.0, "z": 0.0},
                               "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}},
           "data": data})
}

#[tokio::test]
async fn occupancy_grid_in_same_grid_out_with_unknown_cells_predicted() {
    let app = app().await;
    for (w, h) in [(150usize, 90usize), (300, 250)] {
        let grid = grid_json(w, h);
        let (s, h_, b) = send(&app, post_json("/v1/occupancy/predict", &grid)).await;
        assert_eq!(s, StatusCode::OK, "{}", String::from_utf8_lossy(&b));
        assert!(h_.get("x-inference-time").is_some());
        let out: serde_json::Value = serde_json::from_slice(&b).unwrap();
        assert_eq!(out["info"], grid["info"], "georeferencing changed");
        assert_eq!(out["header"], grid["header"]);
        let (a, o) = (
            grid["data"].as_array().unwrap(),
            out["data"].as_array().unwrap(),
        );
        assert_eq!(a.len(), o.len());
        for (x, y) in a.iter().zip(o) {
            let (x, y) = (x.as_i64().unwrap(), y.as_i64().unwrap());
            if x >= 0 {
                assert_eq!(x, y, "observed cell changed");
            } else {
                assert!(y == 0 || y == 100, "unknown cell not predicted: {y}");
            }
        }
    }
}

#[tokio::test]
async fn uncertainty_comes_back_as_the_callers_grid_when_asked() {
    let app = app().await;
    let (w, h) = (150usize, 90usize);
    let grid = grid_json(w, h);
    let body = json!({"occupancy_grid": grid, "n": 4, "seed": 3,
                      "variance_as_array": true, "uncertainty_grid": true});
    let (s, _, b) = send(&app, post_json("/v1/uncertainty", &body)).await;
    assert_eq!(s, StatusCode::OK, "{}", String::from_utf8_lossy(&b));
    let v: serde_json::Value = serde_json::from_slice(&b).unwrap();
    let out = &v["occupancy_grid"];
    assert_eq!(out["header"], grid["header"]);
    assert_eq!(out["info"], grid["info"], "georeferencing changed");
    let var: Vec<f32> = serde_json::from_value(v["variance"].clone()).unwrap();
    let cells: Vec<i64> = serde_json::from_value(out["data"].clone()).unwrap();
    let input: Vec<i64> = serde_json::from_value(grid["data"].clone()).unwrap();
    assert_eq!(cells.len(), w * h);
    let mut unknown = 0;
    for gy in 0..h {
        for gx in 0..w {
            let cell = cells[gy * w + gx];
            // Grid row 0 is the image's bottom row.
            let value = var[(h - 1 - gy) * w + gx];
            if input[gy * w + gx] >= 0 {
                assert_eq!(cell, 0, "observed cell ({gx}, {gy}) has uncertainty");
            } else {
                unknown += 1;
                let want = (100.0 * (value / 0.75).clamp(0.0, 1.0)).round() as i64;
                assert_eq!(cell, want, "cell ({gx}, {gy}) from variance {value}");
            }
        }
    }
    assert!(unknown > 0);
    // Without the option the answer has no grid; an image has no grid to answer in.
    let mut plain = body.clone();
    plain.as_object_mut().unwrap().remove("uncertainty_grid");
    let (s, _, b) = send(&app, post_json("/v1/uncertainty", &plain)).await;
    assert_eq!(s, StatusCode::OK);
    let v: serde_json::Value = serde_json::from_slice(&b).unwrap();
    assert!(v.get("occupancy_grid").is_none(), "grid sent unasked");
    let map = floor_map().to_rgb();
    let image = json!({"image": b64(&png(&map)), "uncertainty_grid": true});
    let (s, _, b) = send(&app, post_json("/v1/uncertainty", &image)).await;
    assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY);
    assert_eq!(error_type(&b), "validation");
    assert!(String::from_utf8_lossy(&b).contains("uncertainty_grid"));
    still_serving(&app).await;
}

#[tokio::test]
async fn map_server_pair_comes_back_as_a_pair() {
    let app = app().await;
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/maps");
    let yaml = std::fs::read_to_string(dir.join("yujin_inno_room.yaml")).unwrap();
    let pgm = std::fs::read(dir.join("yujin_inno_room.pgm")).unwrap();
    let body = json!({"map_server": {"yaml": yaml, "image": b64(&pgm)}});
    let (s, _, b) = send(&app, post_json("/v1/occupancy/predict", &body)).await;
    assert_eq!(s, StatusCode::OK, "{}", String::from_utf8_lossy(&b));
    let v: serde_json::Value = serde_json::from_slice(&b).unwrap();
    assert!(v["map_server"]["yaml"]
        .as_str()
        .unwrap()
        .contains("resolution"));
    let img =
        mapmae::mapio::encode::base64_decode(v["map_server"]["image"].as_str().unwrap()).unwrap();
    assert!(img.starts_with(b"P5"));
}

#[tokio::test]
async fn probes_info_metrics_docs_and_openapi() {
    let app = app().await;
    let (s, _, b) = send(&app, get("/health")).await;
    assert_eq!(s, StatusCode::OK, "{}", String::from_utf8_lossy(&b));
    let (s, _, b) = send(&app, get("/info")).await;
    assert_eq!(s, StatusCode::OK);
    let info: serde_json::Value = serde_json::from_slice(&b).unwrap();
    assert_eq!(info["model"]["sha256"].as_str().unwrap().len(), 64);
    assert_eq!(info["model"]["config"]["hidden_size"], 32);
    assert!(info["limits"]["max_batch"].as_u64().unwrap() >= 1);
    let (s, _, b) = send(&app, get("/metrics")).await;
    assert_eq!(s, StatusCode::OK);
    let text = String::from_utf8(b).unwrap();
    assert!(
        text.contains("mapmae_queue_size"),
        "metrics page lacks the queue gauge:\n{text}"
    );
    let (s, _, b) = send(&app, get("/docs/")).await;
    assert_eq!(s, StatusCode::OK);
    assert!(
        String::from_utf8_lossy(&b).contains("swagger"),
        "docs page is not Swagger UI"
    );
    let (s, _, b) = send(&app, get("/openapi.json")).await;
    assert_eq!(s, StatusCode::OK);
    let doc: serde_json::Value = serde_json::from_slice(&b).unwrap();
    assert!(doc["paths"]["/v1/inpaint"].is_object());
    let (s, _, b) = send(&app, get("/nope")).await;
    assert_eq!(s, StatusCode::NOT_FOUND);
    assert_eq!(error_type(&b), "not_found");
    // A known path with the wrong method: the JSON shape too, and Allow says what to use.
    for (req, allow) in [
        (get("/v1/inpaint"), "POST"),
        (post_json("/health", &serde_json::json!({})), "GET"),
    ] {
        let (s, h, b) = send(&app, req).await;
        assert_eq!(s, StatusCode::METHOD_NOT_ALLOWED);
        assert_eq!(error_type(&b), "method_not_allowed");
        let allowed = h.get("allow").map(|v| v.to_str().unwrap().to_string());
        assert!(
            allowed.as_deref().is_some_and(|a| a.contains(allow)),
            "Allow should name {allow}: {allowed:?}"
        );
    }
}

#[tokio::test]
async fn bad_inputs_get_the_documented_status_and_the_server_keeps_serving() {
    let app = app().await;
    let map = floor_map().to_rgb();
    let good = png(&map);
    let cases: Vec<(
        &str,
        axum::http::Request<axum::body::Body>,
        StatusCode,
        &str,
    )> = vec![
        (
            "garbage png",
            post_bytes("/v1/inpaint", "image/png", b"definitely not a png".to_vec()),
            StatusCode::BAD_REQUEST,
            "bad_request",
        ),
        (
            "truncated png",
            post_bytes("/v1/inpaint", "image/png", good[..good.len() / 2].to_vec()),
            StatusCode::BAD_REQUEST,
            "bad_request",
        ),
        (
            "broken json",
            post_bytes("/v1/inpaint", "application/json", b"{\"image\": ".to_vec()),
            StatusCode::BAD_REQUEST,
            "bad_request",
        ),
        (
            "wrong json shape",
            post_json("/v1/inpaint", &json!({"image": 5})),
            StatusCode::UNPROCESSABLE_ENTITY,
            "validation",
        ),
        (
            "unknown field",
            post_json("/v1/inpaint", &json!({"image": b64(&good), "colour": 1})),
            StatusCode::UNPROCESSABLE_ENTITY,
            "validation",
        ),
        (
            "no map",
            post_json("/v1/inpaint", &json!({})),
            StatusCode::UNPROCESSABLE_ENTITY,
            "validation",
        ),
        (
            "two maps",
            post_json(
                "/v1/inpaint",
                &json!({"image": b64(&good), "occupancy_grid": grid_json(10, 10)}),
            ),
            StatusCode::UNPROCESSABLE_ENTITY,
            "validation",
        ),
        (
            "bad base64",
            post_json("/v1/inpaint", &json!({"image": "***"})),
            StatusCode::BAD_REQUEST,
            "bad_request",
        ),
        (
            "wrong content type",
            post_bytes("/v1/inpaint", "text/plain", b"hi".to_vec()),
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            "unsupported_media_type",
        ),
        (
            "patch out of range",
            post_json(
                "/v1/inpaint",
                &json!({"image": b64(&good), "mask": {"mode": "visible", "patches": [3, 196]}}),
            ),
            StatusCode::UNPROCESSABLE_ENTITY,
            "validation",
        ),
        (
            "patch repeated",
            post_json(
                "/v1/inpaint",
                &json!({"image": b64(&good), "mask": {"mode": "visible", "patches": [3, 3]}}),
            ),
            StatusCode::UNPROCESSABLE_ENTITY,
            "validation",
        ),
        (
            "rings out of range",
            post_bytes("/v1/inpaint?fov_rings=9", "image/png", good.clone()),
            StatusCode::UNPROCESSABLE_ENTITY,
            "validation",
        ),
        (
            "bad query",
            post_bytes("/v1/inpaint?fov_rings=abc", "image/png", good.clone()),
            StatusCode::UNPROCESSABLE_ENTITY,
            "validation",
        ),
        (
            "nan threshold",
            post_bytes("/v1/inpaint?threshold=NaN", "image/png", good.clone()),
            StatusCode::UNPROCESSABLE_ENTITY,
            "validation",
        ),
        (
            "zero threshold",
            post_json(
                "/v1/inpaint",
                &json!({"image": b64(&good), "threshold": 0.0}),
            ),
            StatusCode::UNPROCESSABLE_ENTITY,
            "validation",
        ),
        (
            "huge n",
            post_json(
                "/v1/uncertainty",
                &json!({"image": b64(&good), "n": 1000000}),
            ),
            StatusCode::UNPROCESSABLE_ENTITY,
            "validation",
        ),
        (
            "nan sigma",
            post_bytes("/v1/uncertainty?sigma=NaN", "image/png", good.clone()),
            StatusCode::UNPROCESSABLE_ENTITY,
            "validation",
        ),
        (
            "huge sigma",
            post_json(
                "/v1/uncertainty",
                &json!({"image": b64(&good), "sigma": 1e30}),
            ),
            StatusCode::UNPROCESSABLE_ENTITY,
            "validation",
        ),
        (
            "grid size mismatch",
            post_json("/v1/occupancy/predict", &{
                let mut g = grid_json(20, 10);
                g["info"]["width"] = json!(21);
                g
            }),
            StatusCode::UNPROCESSABLE_ENTITY,
            "validation",
        ),
        (
            "grid value out of range",
            post_json("/v1/occupancy/predict", &{
                let mut g = grid_json(4, 4);
                g["data"][0] = json!(101);
                g
            }),
            StatusCode::UNPROCESSABLE_ENTITY,
            "validation",
        ),
        (
            "image to occupancy endpoint",
            post_json("/v1/occupancy/predict", &json!({"image": b64(&good)})),
            StatusCode::UNPROCESSABLE_ENTITY,
            "validation",
        ),
        (
            "patch mask on tiled map",
            post_json(
                "/v1/inpaint",
                &json!({"image": b64(&png(&image::RgbImage::new(500, 300))), "mask": {"mode": "visible", "patches": [0]}}),
            ),
            StatusCode::UNPROCESSABLE_ENTITY,
            "validation",
        ),
        (
            "bad palette",
            post_json(
                "/v1/inpaint",
                &json!({"image": b64(&good), "modality": "semantic", "palette": ["#zzzzzz"]}),
            ),
            StatusCode::UNPROCESSABLE_ENTITY,
            "validation",
        ),
    ];
    for (name, req, status, kind) in cases {
        let (s, _, b) = send(&app, req).await;
        assert_eq!(
            s,
            status,
            "{name}: {}",
            String::from_utf8_lossy(&b[..b.len().min(300)])
        );
        assert_eq!(error_type(&b), kind, "{name}");
    }
    still_serving(&app).await;
}

#[tokio::test]
async fn a_50_mb_body_and_a_decompression_bomb_are_refused() {
    let app = app().await;
    let big = vec![0u8; 50 * 1024 * 1024];
    let (s, _, b) = send(&app, post_bytes("/v1/inpaint", "image/png", big)).await;
    assert_eq!(s, StatusCode::PAYLOAD_TOO_LARGE);
    assert_eq!(error_type(&b), "payload_too_large");
    // A valid PNG whose header claims 20000 x 20000 pixels: refused before decoding.
    let mut cfg = config();
    cfg.max_pixels = 1000 * 1000;
    let (small_app, _) = app_with(cfg).await;
    let wide = image::RgbImage::new(2000, 1000);
    let (s, _, b) = send(
        &small_app,
        post_bytes("/v1/inpaint", "image/png", png(&wide)),
    )
    .await;
    assert_eq!(
        s,
        StatusCode::UNPROCESSABLE_ENTITY,
        "{}",
        String::from_utf8_lossy(&b)
    );
    assert_eq!(error_type(&b), "validation");
    still_serving(&app).await;
}

#[tokio::test]
async fn api_key_guards_inference_but_not_probes() {
    let mut cfg = config();
    cfg.api_key = Some("s3cret".into());
    let (app, _) = app_with(cfg).await;
    let map = png(&floor_map().to_rgb());
    let (s, _, b) = send(&app, post_bytes("/v1/inpaint", "image/png", map.clone())).await;
    assert_eq!(s, StatusCode::UNAUTHORIZED);
    assert_eq!(error_type(&b), "unauthorized");
    let req = axum::http::Request::post("/v1/inpaint")
        .header("content-type", "image/png")
        .header("authorization", "Bearer s3cret")
        .body(axum::body::Body::from(map))
        .unwrap();
    let (s, _, _) = send(&app, req).await;
    assert_eq!(s, StatusCode::OK);
    let (s, _, _) = send(&app, get("/health")).await;
    assert_eq!(s, StatusCode::OK);
}

#[tokio::test]
async fn semantic_and_binary_modalities_snap_predictions_to_their_labels() {
    let app = app().await;
    // Binary: a bright map with a dark wall.
    let mut img = image::RgbImage::from_pixel(224, 224, image::Rgb([250, 250, 250]));
    for y in 0..224 {
        for x in 100..104 {
            img.put_pixel(x, y, image::Rgb([5, 5, 5]));
        }
    }
    let body = json!({"image": b64(&png(&img)), "modality": "binary", "mask": {"mode": "fov_rings", "rings": 1}});
    let (s, _, b) = send(&app, post_json("/v1/inpaint", &body)).await;
    assert_eq!(s, StatusCode::OK, "{}", String::from_utf8_lossy(&b));
    let v: serde_json::Value = serde_json::from_slice(&b).unwrap();
    assert_eq!(v["palette"].as_array().unwrap().len(), 2);
    // Semantic with the visible colours as palette.
    let sem = ClassMap::filled(224, 224, Class::Free).to_rgb();
    let body = json!({"image": b64(&png(&sem)), "modality": "semantic", "mask": {"mode": "fov_rings", "rings": 1}});
    let (s, _, b) = send(&app, post_json("/v1/inpaint", &body)).await;
    assert_eq!(s, StatusCode::OK);
    let v: serde_json::Value = serde_json::from_slice(&b).unwrap();
    let labels = decode_png(v["labels_png"].as_str().unwrap());
    assert!(
        labels.pixels().all(|p| p.0 == Class::Free.rgb()),
        "a one-colour palette must label everything with it"
    );
}

/// A model directory's `labels.json` is reported by `/info` and decides every class map the
/// service returns; a broken one stops the server from starting instead of being ignored.
#[tokio::test]
async fn a_shipped_label_rule_labels_the_served_maps() {
    let dir = tempfile::tempdir().unwrap();
    mapmae::model::weights::write_random_checkpoint(dir.path(), &tiny_config(), 42).unwrap();
    let bias = [0.0f32, 0.9, -0.5];
    let rule = mapmae::labels::LabelRule { bias };
    let file = mapmae::labels::LabelFile {
        rule,
        fitted_on: "test".into(),
        score: None,
        score_nearest: None,
    };
    std::fs::write(
        dir.path().join(mapmae::labels::FILE_NAME),
        serde_json::to_string(&file).unwrap(),
    )
    .unwrap();
    let mut cfg = config();
    cfg.model = Some(dir.path().display().to_string());
    let (app, _) = app_with(cfg).await;
    let (s, _, b) = send(&app, get("/info")).await;
    assert_eq!(s, StatusCode::OK);
    let info: serde_json::Value = serde_json::from_slice(&b).unwrap();
    let got: Vec<f64> = info["model"]["label_bias"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(got.len(), 3);
    for (g, b) in got.iter().zip(bias) {
        assert!((g - b as f64).abs() < 1e-6, "{got:?} vs {bias:?}");
    }

    let map = floor_map().to_rgb();
    let body = json!({"image": b64(&png(&map)), "mask": {"mode": "fov_rings", "rings": 3}});
    let (s, _, b) = send(&app, post_json("/v1/inpaint", &body)).await;
    assert_eq!(s, StatusCode::OK, "{}", String::from_utf8_lossy(&b));
    let v: serde_json::Value = serde_json::from_slice(&b).unwrap();
    let comp = decode_png(v["composite_png"].as_str().unwrap());
    let labels = decode_png(v["labels_png"].as_str().unwrap());
    let expect = rule.classify(&comp).to_rgb();
    assert_eq!(labels, expect, "labels_png is not the shipped rule applied");
    let nearest = ClassMap::from_rgb_nearest(&comp).to_rgb();
    assert_ne!(
        expect, nearest,
        "the test rule should relabel some of this random model's colours"
    );

    std::fs::write(dir.path().join(mapmae::labels::FILE_NAME), "{\"rule\": 3}").unwrap();
    let err = mapmae::server::load_predictor(Some(&dir.path().display().to_string()))
        .err()
        .expect("a broken labels.json must refuse to load");
    assert!(err.to_string().contains("labels.json"), "{err}");
}
