//! `GET /info` names the served model's licence as its card (`README.md` beside the weights)
//! states it, and says "unknown" rather than guessing when the card states none. It identifies
//! the model (id, sha256, licence, config) without revealing where the host keeps it.

mod common;

use mapmae::server::{self, ServerConfig};
use sha2::{Digest, Sha256};
use std::path::Path;

const UNKNOWN: &str = "unknown: see the model card";

async fn info_licence(config: ServerConfig) -> String {
    let (app, _) = common::app_with(config).await;
    let (status, _, body) = common::send(&app, common::get("/info")).await;
    assert_eq!(status, 200, "{}", String::from_utf8_lossy(&body));
    let info: serde_json::Value = serde_json::from_slice(&body).expect("/info is JSON");
    info["model"]["licence"]
        .as_str()
        .expect("/info has model.licence")
        .to_string()
}

/// A copy of the tiny test model with the given card (none if `card` is `None`).
fn model_with_card(card: Option<&str>) -> tempfile::TempDir {
    let dir = tempfile::tempdir().expect("temp dir");
    for entry in std::fs::read_dir(common::tiny_model_dir()).expect("tiny model") {
        let entry = entry.expect("entry");
        std::fs::copy(entry.path(), dir.path().join(entry.file_name())).expect("copy");
    }
    if let Some(text) = card {
        std::fs::write(dir.path().join("README.md"), text).expect("card");
    }
    dir
}

fn licence_of(dir: &Path) -> String {
    server::load_predictor(Some(&dir.display().to_string()))
        .expect("loads")
        .1
        .licence
}

#[tokio::test]
async fn info_names_the_default_models_licence_from_its_card() {
    let dir = ServerConfig::default_model_dir();
    assert!(
        dir.ends_with(server::DEFAULT_MODEL),
        "the trained default model is missing: {}",
        dir.display()
    );
    let licence = info_licence(ServerConfig::for_model(dir.display().to_string())).await;
    assert_eq!(licence, "Apache-2.0");
    // The card's own licence section says the same of the weights, so the line the server reads
    // and the text people read cannot drift apart unnoticed.
    let card = std::fs::read_to_string(dir.join("README.md")).expect("card");
    assert!(
        card.contains(&format!("- Weights: {licence}.")),
        "the card's Licences section does not state {licence} for the weights"
    );
}

#[tokio::test]
async fn a_card_without_a_licence_line_reports_unknown() {
    let no_card = model_with_card(None);
    let config = ServerConfig::for_model(no_card.path().display().to_string());
    assert_eq!(info_licence(config).await, UNKNOWN);
    let silent = model_with_card(Some(
        "# a model\n\nTrained on maps; see the licence note below.\n\n## Licences\n\n- Weights: MIT.\n",
    ));
    assert_eq!(licence_of(silent.path()), UNKNOWN);
}

#[test]
fn licence_lines_are_read_in_the_forms_cards_use() {
    for (card, want) in [
        ("licence: Apache-2.0\n", "Apache-2.0"),
        ("---\nlicense: mit\n---\n# card\n", "mit"),
        (
            "# card\n\nLicence: **BSD-3-Clause**\n(why)\n",
            "BSD-3-Clause",
        ),
        ("**License:** CC-BY-4.0.\n", "CC-BY-4.0"),
        ("- Licence: `MIT`\n", "MIT"),
        ("Licence:\n\nlicense: MIT\n", "MIT"),
    ] {
        let dir = model_with_card(Some(card));
        assert_eq!(licence_of(dir.path()), want, "card {card:?}");
    }
}

/// Every string anywhere in a JSON value, with where it sits.
fn strings(v: &serde_json::Value, at: &str, out: &mut Vec<(String, String)>) {
    match v {
        serde_json::Value::String(s) => out.push((at.to_string(), s.clone())),
        serde_json::Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                strings(x, &format!("{at}[{i}]"), out);
            }
        }
        serde_json::Value::Object(o) => {
            for (k, x) in o {
                strings(x, &format!("{at}.{k}"), out);
            }
        }
        _ => {}
    }
}

/// A model in a directory whose path is distinctive, served through the router: `/info` must
/// state its id, checksum, licence and config, and no string in it may name any part of the
/// host's layout (the directory, its parent, the checkout the binary was built from).
#[tokio::test]
async fn info_identifies_the_model_without_any_host_path() {
    let parent = tempfile::Builder::new()
        .prefix("host-layout-secret-")
        .tempdir()
        .expect("temp dir");
    let dir = parent.path().join("maps-model");
    std::fs::create_dir(&dir).expect("model dir");
    for entry in std::fs::read_dir(common::tiny_model_dir()).expect("tiny model") {
        let entry = entry.expect("entry");
        std::fs::copy(entry.path(), dir.join(entry.file_name())).expect("copy");
    }
    std::fs::write(dir.join("README.md"), "licence: MIT\n").expect("card");
    let weights = std::fs::read(dir.join("model.safetensors")).expect("weights");
    let want_sha = format!("{:x}", Sha256::digest(&weights));

    let (app, _) = common::app_with(ServerConfig::for_model(dir.display().to_string())).await;
    let (status, _, body) = common::send(&app, common::get("/info")).await;
    assert_eq!(status, 200, "{}", String::from_utf8_lossy(&body));
    let info: serde_json::Value = serde_json::from_slice(&body).expect("/info is JSON");
    let model = &info["model"];
    assert_eq!(model["id"], "maps-model");
    assert_eq!(model["sha256"], want_sha.as_str());
    assert_eq!(model["licence"], "MIT");
    assert_eq!(
        model["config"]["hidden_size"],
        common::tiny_config().hidden_size
    );

    let mut found = Vec::new();
    strings(&info, "info", &mut found);
    let forbidden = [
        dir.display().to_string(),
        parent.path().display().to_string(),
        "host-layout-secret".to_string(),
        std::env::temp_dir().display().to_string(),
        env!("CARGO_MANIFEST_DIR").to_string(),
    ];
    for (at, s) in &found {
        for f in &forbidden {
            assert!(!s.contains(f.as_str()), "{at} = {s:?} reveals {f:?}");
        }
        assert!(!s.starts_with('/'), "{at} = {s:?} is an absolute path");
    }
    // The default model too, whose directory is inside the checkout.
    let (app, _) = common::app_with(ServerConfig::defaults()).await;
    let (_, _, body) = common::send(&app, common::get("/info")).await;
    let text = String::from_utf8_lossy(&body);
    assert!(
        !text.contains(env!("CARGO_MANIFEST_DIR")),
        "/info of the default model names the checkout: {text}"
    );
}
