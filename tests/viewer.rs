//! The web viewer in a real browser against a real server: Debian's headless Chromium driven
//! through chromedriver (WebDriver). It reads what a user would see (canvas pixels, the error
//! box, the step counters) rather than the page's internals, so it fails when the page shows
//! something other than what the API answered.
//!
//! Needs `/usr/bin/chromium` and `/usr/bin/chromedriver` (Debian packages `chromium` and
//! `chromium-driver`; `.ci/run` installs them) or `MAPMAE_CHROMIUM` / `MAPMAE_CHROMEDRIVER`.
//! `MAPMAE_VIEWER_MODEL` serves another model than the tiny random one, and
//! `MAPMAE_VIEWER_SCREENSHOT=<path>` saves a 1280x800 screenshot after the first inpaint (how
//! `docs/viewer.png` is made, with the trained default model).

mod common;

use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use fantoccini::{Client, ClientBuilder, Locator};
use serde_json::{json, Value};

const KEY: &str = "viewer-test-key-0123456789";

fn binary(var: &str, default: &str) -> PathBuf {
    let path = std::env::var_os(var).map_or_else(|| PathBuf::from(default), PathBuf::from);
    assert!(
        path.is_file(),
        "{} not found: the viewer test needs Debian's headless Chromium and its WebDriver \
         (`apt-get install chromium chromium-driver`, which .ci/run does), or {var} naming it",
        path.display()
    );
    path
}

/// chromedriver on a free loopback port, stopped when dropped.
struct Driver {
    child: Child,
    port: u16,
}

impl Drop for Driver {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn start_driver() -> Driver {
    let exe = binary("MAPMAE_CHROMEDRIVER", "/usr/bin/chromedriver");
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port();
    let child = Command::new(exe)
        .arg(format!("--port={port}"))
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("chromedriver starts");
    let mut driver = Driver { child, port };
    let start = Instant::now();
    while TcpStream::connect(("127.0.0.1", port)).is_err() {
        if let Some(status) = driver.child.try_wait().expect("chromedriver status") {
            panic!("chromedriver exited at start: {status}");
        }
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "chromedriver did not listen"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    driver.port = port;
    driver
}

/// A fresh headless browser with an empty profile; the flags keep it off the network, which
/// this machine does not have.
async fn browser(driver: &Driver, profile: &Path) -> Client {
    let chromium = binary("MAPMAE_CHROMIUM", "/usr/bin/chromium");
    let args = [
        "--headless=new".to_string(),
        "--no-sandbox".into(),
        "--disable-gpu".into(),
        "--disable-quic".into(),
        "--no-first-run".into(),
        "--disable-background-networking".into(),
        "--disable-component-update".into(),
        "--disable-sync".into(),
        "--disable-dev-shm-usage".into(),
        "--window-size=1280,800".into(),
        format!("--user-data-dir={}", profile.display()),
    ];
    let caps = json!({"goog:chromeOptions": {"binary": chromium, "args": args}});
    let caps = match caps {
        Value::Object(m) => m,
        _ => unreachable!(),
    };
    let c = ClientBuilder::rustls()
        .expect("rustls connector")
        .capabilities(caps)
        .connect(&format!("http://127.0.0.1:{}", driver.port))
        .await
        .expect("chromium session");
    // The page itself gets 1280x800, whatever the window's own frame takes.
    let frame = js(
        &c,
        "return [window.outerWidth - window.innerWidth, window.outerHeight - window.innerHeight];",
    )
    .await;
    let (dw, dh) = (
        frame[0].as_u64().unwrap_or(0),
        frame[1].as_u64().unwrap_or(0),
    );
    c.set_window_size(1280 + dw as u32, 800 + dh as u32)
        .await
        .expect("window size");
    c
}

async fn js(c: &Client, script: &str) -> Value {
    c.execute(script, vec![])
        .await
        .unwrap_or_else(|e| panic!("script failed: {e}\n{script}"))
}

/// What the page shows about its state, for failure messages.
async fn page_state(c: &Client) -> Value {
    js(
        c,
        "return {status: document.getElementById('status').textContent, \
         error: document.getElementById('error').hidden ? null : document.getElementById('error').textContent, \
         errors: window.__viewerErrors, body: Object.assign({}, document.body.dataset)};",
    )
    .await
}

/// Polls `condition` (a JS expression) until it is true.
async fn wait_for(c: &Client, condition: &str, what: &str, limit: Duration) {
    let start = Instant::now();
    loop {
        if js(c, &format!("return Boolean({condition});")).await == Value::Bool(true) {
            return;
        }
        if start.elapsed() > limit {
            panic!(
                "timed out waiting for {what}; page: {}",
                page_state(c).await
            );
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

async fn inpaint_count(c: &Client) -> u64 {
    js(c, "return Number(document.body.dataset.inpainted || 0);")
        .await
        .as_u64()
        .unwrap_or(0)
}

async fn click(c: &Client, id: &str) {
    c.find(Locator::Id(id))
        .await
        .unwrap_or_else(|e| panic!("#{id}: {e}"))
        .click()
        .await
        .unwrap_or_else(|e| panic!("click #{id}: {e}"));
}

async fn no_page_errors(c: &Client, when: &str) {
    let errors = js(c, "return window.__viewerErrors;").await;
    assert_eq!(errors, json!([]), "console errors {when}");
    let shown = js(c, "return document.getElementById('error').hidden;").await;
    assert_eq!(
        shown,
        Value::Bool(true),
        "error box {when}: {}",
        page_state(c).await
    );
}

/// Pixels of the composite that differ from the input, in the outer `rings` of patches and
/// inside them.
async fn ring_and_centre_differences(c: &Client, rings: usize) -> (u64, u64, u64) {
    let script = format!(
        "const a = document.getElementById('input-canvas'), b = document.getElementById('composite-canvas'); \
         if (a.width !== b.width || a.height !== b.height) return null; \
         const pa = a.getContext('2d').getImageData(0, 0, a.width, a.height).data; \
         const pb = b.getContext('2d').getImageData(0, 0, b.width, b.height).data; \
         let ring = 0, centre = 0, centreSize = 0; \
         for (let y = 0; y < a.height; y++) for (let x = 0; x < a.width; x++) {{ \
           const i = (y * a.width + x) * 4; \
           const diff = pa[i] !== pb[i] || pa[i+1] !== pb[i+1] || pa[i+2] !== pb[i+2]; \
           const px = Math.floor(x / 16), py = Math.floor(y / 16); \
           const inRing = px < {rings} || py < {rings} || px >= 14 - {rings} || py >= 14 - {rings}; \
           if (inRing) ring += diff; else {{ centre += diff; centreSize++; }} }} \
         return [ring, centre, centreSize];"
    );
    let v = js(c, &script).await;
    let n = |i: usize| {
        v[i].as_u64()
            .unwrap_or_else(|| panic!("canvas sizes differ: {v}"))
    };
    (n(0), n(1), n(2))
}

/// Saves a screenshot of the stage when `MAPMAE_VIEWER_SHOTS` names a directory (to look at
/// what the checks saw).
async fn shot(c: &Client, stage: &str) {
    if let Some(dir) = std::env::var_os("MAPMAE_VIEWER_SHOTS") {
        let png = c.screenshot().await.expect("screenshot");
        std::fs::write(Path::new(&dir).join(format!("{stage}.png")), png).expect("write");
    }
}

async fn open_viewer(c: &Client, url: &str) {
    c.goto(&format!("{url}/")).await.expect("page opens");
    wait_for(
        c,
        "document.body.dataset.ready === '1'",
        "the page to start",
        Duration::from_secs(30),
    )
    .await;
}

async fn plain_server_checks(c: &Client, url: &str) {
    // Loading: the first sample is loaded and inpainted at the default two hidden rings.
    open_viewer(c, url).await;
    wait_for(
        c,
        "Number(document.body.dataset.inpainted || 0) >= 1",
        "the first inpaint",
        Duration::from_secs(60),
    )
    .await;
    no_page_errors(c, "after loading").await;
    if let Some(path) = std::env::var_os("MAPMAE_VIEWER_SCREENSHOT") {
        let png = c.screenshot().await.expect("screenshot");
        std::fs::write(&path, png).expect("write the screenshot");
    }

    // Ring 2: the ring is the model's, the centre is the input, bit for bit.
    let rings = js(c, "return document.getElementById('rings').value;").await;
    assert_eq!(rings, json!("2"));
    let (ring, centre, centre_size) = ring_and_centre_differences(c, 2).await;
    assert_eq!(centre_size, 160 * 160, "centre of a 224 px map");
    assert_eq!(centre, 0, "the centre must be the input's own pixels");
    eprintln!(
        "ring 2: {ring} ring pixels differ from the input, {centre} of {centre_size} centre pixels"
    );
    assert!(
        ring > 2_000,
        "only {ring} ring pixels differ from the input"
    );
    // The effective mask the server reported is drawn on the composite.
    let hatched = js(
        c,
        "const o = document.getElementById('composite-overlay'); const d = o.getContext('2d').getImageData(0, 0, o.width, o.height).data; \
         let corner = d[3] > 0, middle = d[((112 * o.width) + 112) * 4 + 3] > 0; return [corner, middle];",
    )
    .await;
    assert_eq!(
        hatched,
        json!([true, false]),
        "hidden ring hatched, centre clear"
    );

    // An invalid upload: the page shows the server's own message for it.
    let work = tempfile::tempdir().expect("temp dir");
    let broken = work.path().join("broken.png");
    std::fs::write(&broken, b"\x89PNG\r\n\x1a\n this is not a PNG").expect("write");
    let expected = server_error_for(url, &broken).await;
    let before = inpaint_count(c).await;
    c.find(Locator::Id("upload"))
        .await
        .expect("upload field")
        .send_keys(&broken.display().to_string())
        .await
        .expect("choose the file");
    wait_for(
        c,
        "!document.getElementById('error').hidden",
        "the upload's error",
        Duration::from_secs(30),
    )
    .await;
    let shown = js(c, "return document.getElementById('error').textContent;").await;
    let shown = shown.as_str().unwrap_or_default();
    eprintln!("invalid upload shows: {shown}");
    shot(c, "upload-error").await;
    assert!(
        shown.contains(&expected),
        "page shows {shown:?}, the server said {expected:?}"
    );
    assert_eq!(
        inpaint_count(c).await,
        before,
        "a failed inpaint counted as done"
    );

    // A map_server sample larger than a frame: the page reports the server's tiling.
    choose_sample(c, "uos-avz").await;
    let info = js(c, "return document.getElementById('map-info').textContent;").await;
    let info = info.as_str().unwrap_or_default().to_string();
    eprintln!("map_server sample: {info}");
    let frames: u64 = info
        .split(" in ")
        .nth(1)
        .and_then(|s| s.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or(0);
    assert!(info.contains("975 x 477 px, tiles") && frames > 1, "{info}");
    let tiles = js(
        c,
        "const o = document.getElementById('composite-overlay'); return [o.width, o.height];",
    )
    .await;
    assert_eq!(tiles, json!([975, 477]), "mask overlay at the map's size");

    // Navigation on a sample: both runs reach the goal, side by side.
    choose_sample(c, "r2v-wide").await;
    click(c, "tab-navigate").await;
    click(c, "nav-random").await;
    wait_for(
        c,
        "document.getElementById('nav-goal').value !== ''",
        "a random pair",
        Duration::from_secs(30),
    )
    .await;
    click(c, "nav-play").await;
    wait_for(
        c,
        "document.body.dataset.navDone === '1'",
        "both navigation runs to end",
        Duration::from_secs(150),
    )
    .await;
    shot(c, "navigate").await;
    no_page_errors(c, "after navigating").await;
    for id in ["nav-pred-stats", "nav-plain-stats"] {
        let text = js(
            c,
            &format!("return document.getElementById('{id}').textContent;"),
        )
        .await;
        let text = text.as_str().unwrap_or_default().to_string();
        eprintln!("{id}: {text}");
        assert!(text.contains("reached the goal"), "{id}: {text}");
        let steps: u64 = text
            .split(' ')
            .next()
            .and_then(|s| s.parse().ok())
            .unwrap_or(0);
        assert!(steps >= 1, "{id}: {text}");
    }

    // Exploration: two steps with the first algorithm, coverage charted.
    click(c, "tab-explore").await;
    click(c, "exp-random").await;
    for n in 1..=2 {
        click(c, "exp-step").await;
        wait_for(c, &format!("document.body.dataset.exploreSteps === '{n}' && document.body.dataset.busy === '0'"), "an exploration step", Duration::from_secs(60)).await;
    }
    shot(c, "explore").await;
    no_page_errors(c, "after exploring").await;
    let stats = js(
        c,
        "return document.getElementById('exp-stats').textContent;",
    )
    .await;
    assert!(
        stats
            .as_str()
            .is_some_and(|s| s.starts_with("Step 2, coverage")),
        "{stats}"
    );
}

/// Picks a bundled sample and waits for its inpaint.
async fn choose_sample(c: &Client, id: &str) {
    let before = inpaint_count(c).await;
    c.find(Locator::Id("sample"))
        .await
        .expect("sample list")
        .select_by_value(id)
        .await
        .expect("choose a sample");
    let done = format!("Number(document.body.dataset.inpainted || 0) > {before}");
    wait_for(c, &done, "the sample's inpaint", Duration::from_secs(90)).await;
    no_page_errors(c, &format!("after loading {id}")).await;
}

/// The message the server gives for `file` sent as the page sends an uploaded PNG.
async fn server_error_for(url: &str, file: &Path) -> String {
    let bytes = std::fs::read(file).expect("read");
    let body = json!({"image": common::b64(&bytes), "modality": "occupancy", "mask": {"mode": "fov_rings", "rings": 2}});
    let resp = reqwest::Client::new()
        .post(format!("{url}/v1/inpaint"))
        .json(&body)
        .send()
        .await
        .expect("server answers");
    assert!(resp.status().is_client_error(), "{}", resp.status());
    let v: Value = resp.json().await.expect("JSON error");
    v["error"].as_str().expect("error message").to_string()
}

async fn keyed_server_checks(c: &Client, url: &str) {
    open_viewer(c, url).await;
    wait_for(
        c,
        "!document.getElementById('key-prompt').hidden",
        "the key prompt",
        Duration::from_secs(30),
    )
    .await;
    assert_eq!(inpaint_count(c).await, 0);
    // A wrong key is refused and asked for again; the right one lets the inpaint through.
    for key in ["wrong-key", KEY] {
        let input = c
            .find(Locator::Id("key-prompt-input"))
            .await
            .expect("key field");
        input.clear().await.expect("clear");
        input.send_keys(key).await.expect("type the key");
        click(c, "key-prompt-submit").await;
        if key != KEY {
            wait_for(c, "!document.getElementById('key-prompt').hidden && document.getElementById('key-prompt-reason').textContent.includes('refused')", "the key to be asked for again", Duration::from_secs(30)).await;
        }
    }
    wait_for(
        c,
        "Number(document.body.dataset.inpainted || 0) >= 1",
        "the inpaint with the key",
        Duration::from_secs(60),
    )
    .await;
    shot(c, "keyed").await;
    no_page_errors(c, "with the key").await;
    let stored = js(c, "return sessionStorage.getItem('mapmae.apiKey');").await;
    assert_eq!(stored, json!(KEY), "the key is kept for the tab");
}

async fn headers_of_the_page(url: &str) {
    let resp = reqwest::get(format!("{url}/")).await.expect("page");
    assert_eq!(resp.status(), 200);
    let h = resp.headers();
    let csp = h["content-security-policy"].to_str().unwrap();
    assert!(
        csp.contains("default-src 'self'") && csp.contains("script-src 'self'"),
        "{csp}"
    );
    assert_eq!(h["x-content-type-options"], "nosniff");
    assert!(h.contains_key("etag"));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_viewer_predicts_navigates_and_explores_in_headless_chromium() {
    let mut cfg = common::config();
    if let Some(model) = std::env::var_os("MAPMAE_VIEWER_MODEL") {
        cfg.model = Some(model.to_string_lossy().into_owned());
    }
    let plain = common::spawn_server(cfg.clone()).await;
    let mut keyed_cfg = cfg;
    keyed_cfg.api_key = Some(KEY.into());
    let keyed = common::spawn_server(keyed_cfg).await;
    headers_of_the_page(&plain.url()).await;
    headers_of_the_page(&keyed.url()).await;

    let driver = start_driver();
    let profile = tempfile::tempdir().expect("profile dir");
    let c = browser(&driver, profile.path()).await;
    // The checks run on their own task so that a failing one still lets the browser quit.
    let (checks, urls) = (c.clone(), (plain.url(), keyed.url()));
    let outcome = tokio::spawn(async move {
        plain_server_checks(&checks, &urls.0).await;
        keyed_server_checks(&checks, &urls.1).await;
    })
    .await;
    let _ = c.close().await;
    if let Err(e) = outcome {
        std::panic::resume_unwind(e.into_panic());
    }
    plain.stop().await.expect("stop");
    keyed.stop().await.expect("stop");
}
