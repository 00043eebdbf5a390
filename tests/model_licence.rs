//! `GET /info` names the served model's licence as its card (`README.md` beside the weights)
//! states it, and says "unknown" rather than guessing when the card states none.

mod common;

use mapmae::server::{self, ServerConfig};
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
