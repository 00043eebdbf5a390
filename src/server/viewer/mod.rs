//! The web viewer: a static page at `/` and its files under `/viewer/`, compiled into the
//! binary so that a fresh `cargo run` serves it with nothing to fetch, build or install. The
//! page is plain JavaScript that calls the same public API as any client (with the API key it
//! is given), so it can show nothing the API does not offer and needs no key to load.

use std::sync::OnceLock;

use axum::extract::Path;
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::Router;
use sha2::{Digest, Sha256};

use super::error::ApiError;
use super::state::SharedState;

/// No inline script or style and nothing from another origin: the page's own files, plus
/// `data:`/`blob:` images because the API returns its maps as base64 PNGs. `connect-src
/// 'self'` keeps the page's key from being sent anywhere but this server.
pub const CONTENT_SECURITY_POLICY: &str = "default-src 'self'; script-src 'self'; \
     style-src 'self'; img-src 'self' data: blob:; connect-src 'self'; object-src 'none'; \
     base-uri 'none'; form-action 'none'; frame-ancestors 'none'";

/// One embedded file: its name under `/viewer/`, its media type and its bytes.
struct Asset {
    name: &'static str,
    media_type: &'static str,
    bytes: &'static [u8],
}

macro_rules! asset {
    ($name:literal, $media_type:literal) => {
        Asset {
            name: $name,
            media_type: $media_type,
            bytes: include_bytes!(concat!("static/", $name)),
        }
    };
}

const INDEX: &str = "index.html";

static ASSETS: &[Asset] = &[
    asset!("index.html", "text/html; charset=utf-8"),
    asset!("app.js", "text/javascript; charset=utf-8"),
    asset!("api.js", "text/javascript; charset=utf-8"),
    asset!("maps.js", "text/javascript; charset=utf-8"),
    asset!("sim.js", "text/javascript; charset=utf-8"),
    asset!("style.css", "text/css; charset=utf-8"),
    asset!("samples/index.json", "application/json"),
    asset!("samples/r2v-tall.png", "image/png"),
    asset!("samples/r2v-stepped.png", "image/png"),
    asset!("samples/r2v-wide.png", "image/png"),
    asset!("samples/uos-avz.png", "image/png"),
    asset!("samples/uos-avz.yaml", "application/yaml"),
    asset!("samples/LICENCES.md", "text/markdown; charset=utf-8"),
];

/// Quoted content hashes, one per asset in `ASSETS` order: the files never change while the
/// binary runs, so a browser revalidates with `If-None-Match` and gets a 304 until the next
/// build changes a file.
fn etags() -> &'static [HeaderValue] {
    static TAGS: OnceLock<Vec<HeaderValue>> = OnceLock::new();
    TAGS.get_or_init(|| {
        ASSETS
            .iter()
            .map(|a| {
                let hash = Sha256::digest(a.bytes);
                let hex: String = hash[..12].iter().map(|b| format!("{b:02x}")).collect();
                HeaderValue::from_str(&format!("\"{hex}\"")).expect("hex is a valid header")
            })
            .collect()
    })
}

/// `/` and `/viewer/{file}`; both stay outside the API key's layer, as the page is static.
pub fn routes() -> Router<SharedState> {
    Router::new()
        .route("/", get(index))
        .route("/viewer/{*file}", get(file))
}

async fn index(headers: HeaderMap) -> Response {
    serve(INDEX, &headers)
}

async fn file(Path(name): Path<String>, headers: HeaderMap) -> Response {
    serve(&name, &headers)
}

fn serve(name: &str, request: &HeaderMap) -> Response {
    let Some(i) = ASSETS.iter().position(|a| a.name == name) else {
        return ApiError::NotFound(format!("the viewer has no file `{name}`")).into_response();
    };
    let asset = &ASSETS[i];
    let etag = etags()[i].clone();
    let fresh = request
        .get_all(header::IF_NONE_MATCH)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .any(|t| t.trim() == etag || t.trim() == "*");
    let mut response = if fresh {
        StatusCode::NOT_MODIFIED.into_response()
    } else {
        (
            [(
                header::CONTENT_TYPE,
                HeaderValue::from_static(asset.media_type),
            )],
            asset.bytes,
        )
            .into_response()
    };
    let h = response.headers_mut();
    h.insert(header::ETAG, etag);
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    h.insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(CONTENT_SECURITY_POLICY),
    );
    h.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    h.insert(
        header::REFERRER_POLICY,
        HeaderValue::from_static("no-referrer"),
    );
    response
}

#[cfg(test)]
mod tests {
    use super::*;

    fn get(name: &str, if_none_match: Option<&str>) -> Response {
        let mut h = HeaderMap::new();
        if let Some(t) = if_none_match {
            h.insert(header::IF_NONE_MATCH, HeaderValue::from_str(t).unwrap());
        }
        serve(name, &h)
    }

    #[test]
    fn every_asset_is_served_with_its_type_policy_and_a_distinct_etag() {
        let mut seen = std::collections::HashSet::new();
        for a in ASSETS {
            let r = get(a.name, None);
            assert_eq!(r.status(), StatusCode::OK, "{}", a.name);
            let h = r.headers();
            assert_eq!(h[header::CONTENT_TYPE], a.media_type);
            assert_eq!(h[header::CONTENT_SECURITY_POLICY], CONTENT_SECURITY_POLICY);
            assert_eq!(h[header::X_CONTENT_TYPE_OPTIONS], "nosniff");
            assert!(
                seen.insert(h[header::ETAG].clone()),
                "{} etag repeats",
                a.name
            );
            assert!(!a.bytes.is_empty(), "{} is empty", a.name);
        }
    }

    #[test]
    fn a_matching_etag_gets_not_modified_and_another_the_file() {
        let tag = get("app.js", None).headers()[header::ETAG].clone();
        let tag = tag.to_str().unwrap();
        let r = get("app.js", Some(&format!("\"other\", {tag}")));
        assert_eq!(r.status(), StatusCode::NOT_MODIFIED);
        assert_eq!(r.headers()[header::ETAG], tag);
        assert_eq!(get("app.js", Some("\"other\"")).status(), StatusCode::OK);
    }

    #[test]
    fn unknown_names_are_not_found_and_never_escape_the_table() {
        for name in ["nope.js", "../Cargo.toml", "samples/../../mod.rs", ""] {
            assert_eq!(get(name, None).status(), StatusCode::NOT_FOUND, "{name}");
        }
    }

    #[test]
    fn the_page_loads_only_its_own_files_and_no_inline_script() {
        let html = std::str::from_utf8(ASSETS[0].bytes).unwrap();
        for tag in html.split("<script").skip(1) {
            let open = &tag[..tag.find('>').unwrap()];
            assert!(
                open.contains("src=\"/viewer/"),
                "inline or foreign script: {open}"
            );
        }
        assert!(!html.contains("style=\""), "inline style attribute");
        assert!(!html.contains("http://") && !html.contains("https://"));
        let policy = CONTENT_SECURITY_POLICY;
        assert!(policy.contains("script-src 'self';") && !policy.contains("unsafe"));
    }
}
