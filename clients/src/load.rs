//! The load generator: a fleet of simulated robots against one local server.
//!
//! Each agent is an exploring robot with its own map, its own connection and its own seeded
//! random stream; it reveals a footprint, asks the service to predict the rest, checks the
//! answer against what it sent, and moves on the prediction. Closed loop (every agent waits for
//! its answer, the shape of a real fleet) or open loop (`rate`: arrivals at a fixed overall rate,
//! latency measured from the scheduled arrival so a slow server cannot hide its queueing).
//! Refusals (429) are expected under overload and retried politely (see
//! [`crate::api::with_retry`]); they are counted, not failed. A run fails on any 5xx, any request
//! without an answer, and any answer that does not match its own request.

pub mod agent;
pub mod stats;
pub mod verify;

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::str::FromStr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use image::RgbImage;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tokio::sync::{mpsc, Mutex};

use mapmae::grid::{ClassMap, MAP_SIZE};
use mapmae::mapio::encode::base64_encode;

use crate::api::{
    with_retry, ClientError, MapRequestBody, MapmaeClient, MaskSpec, PngQuery, Retried,
    RetryPolicy, ServerTiming,
};
pub use agent::Scenario;
use agent::World;
use stats::EndpointAcc;
pub use stats::{EndpointReport, LoadReport, Percentiles, RunSettings, Tally};
use verify::{Marker, Mismatch, Sent};

/// Most agents one run may simulate.
pub const MAX_AGENTS: usize = 1000;
/// Failure messages kept per agent and in the report.
const MAX_SAMPLE_FAILURES: usize = 20;

#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    #[error("invalid settings: {0}")]
    Config(String),
    #[error("server not usable: {0}")]
    Server(#[from] ClientError),
    #[error("maps: {0}")]
    Maps(String),
}

/// Which endpoint the agents call.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Endpoint {
    /// `POST /v1/inpaint`, JSON in and out (base64 PNGs, mask report).
    Inpaint,
    /// `POST /v1/inpaint` with a bare PNG body and a PNG answer (the curl path).
    InpaintPng,
    /// `POST /v1/uncertainty`, JSON.
    Uncertainty,
    /// Inpaint every step and uncertainty every `uncertainty_every`-th step of each agent.
    Mixed,
}

impl Endpoint {
    pub fn name(self) -> &'static str {
        match self {
            Endpoint::Inpaint => "inpaint",
            Endpoint::InpaintPng => "inpaint-png",
            Endpoint::Uncertainty => "uncertainty",
            Endpoint::Mixed => "mixed",
        }
    }
}

impl FromStr for Endpoint {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "inpaint" => Ok(Endpoint::Inpaint),
            "inpaint-png" | "png" => Ok(Endpoint::InpaintPng),
            "uncertainty" => Ok(Endpoint::Uncertainty),
            "mixed" => Ok(Endpoint::Mixed),
            _ => Err(format!(
                "endpoint `{s}` is not one of inpaint, inpaint-png, uncertainty, mixed"
            )),
        }
    }
}

/// Where the agents' maps come from.
#[derive(Debug, Clone, PartialEq)]
pub enum MapSource {
    /// A pool of procedurally generated floor plans (seeded from the run's seed).
    Procgen { pool: usize },
    /// Every 224x224 PNG in a folder, in the 3-class colours (nearest colour is taken).
    Folder(PathBuf),
}

#[derive(Debug, Clone)]
pub struct LoadConfig {
    pub base_url: String,
    pub agents: usize,
    /// Stop starting requests after this long.
    pub duration: Option<Duration>,
    /// Stop after this many logical requests (all agents together).
    pub max_requests: Option<u64>,
    /// Open loop: overall arrivals per second; `None` is closed loop.
    pub rate: Option<f64>,
    pub endpoint: Endpoint,
    /// For [`Endpoint::Mixed`].
    pub uncertainty_every: u32,
    pub scenario: Scenario,
    pub maps: MapSource,
    pub seed: u64,
    /// Side of the square each robot observes around itself, in pixels.
    pub footprint: usize,
    /// A robot starts a new map after this many steps (or when it has seen 95 % of its map).
    pub episode_steps: usize,
    /// Uncertainty samples per request.
    pub samples: usize,
    pub retry: RetryPolicy,
    /// Per-attempt client timeout; past it the request counts as lost.
    pub timeout: Duration,
    /// Print a status line to stderr every few seconds.
    pub progress: bool,
}

impl LoadConfig {
    /// The defaults: 64 closed-loop exploring agents on /v1/inpaint for 20 s.
    pub fn new(base_url: impl Into<String>) -> Self {
        LoadConfig {
            base_url: base_url.into(),
            agents: 64,
            duration: Some(Duration::from_secs(20)),
            max_requests: None,
            rate: None,
            endpoint: Endpoint::Inpaint,
            uncertainty_every: 5,
            scenario: Scenario::Explore,
            maps: MapSource::Procgen { pool: 64 },
            seed: 0,
            footprint: 48,
            episode_steps: 40,
            samples: 8,
            retry: RetryPolicy::default(),
            timeout: crate::api::DEFAULT_TIMEOUT,
            progress: false,
        }
    }

    pub fn validate(&self) -> Result<(), LoadError> {
        let bad = |m: String| Err(LoadError::Config(m));
        if self.agents == 0 || self.agents > MAX_AGENTS {
            return bad(format!(
                "agents must be 1..={MAX_AGENTS}, got {}",
                self.agents
            ));
        }
        if self.duration.is_none() && self.max_requests.is_none() {
            return bad("give a duration and/or a request count: runs are bounded".into());
        }
        if self.duration.is_some_and(|d| d.is_zero()) || self.max_requests == Some(0) {
            return bad("duration and request count must be positive".into());
        }
        if let Some(r) = self.rate {
            if !(r.is_finite() && r > 0.0 && r <= 100_000.0) {
                return bad(format!("rate must be in (0, 100000] req/s, got {r}"));
            }
        }
        if let Scenario::Fov { rings } = self.scenario {
            if !(1..=3).contains(&rings) {
                return bad(format!("fov rings must be 1..=3, got {rings}"));
            }
        }
        if self.footprint == 0 || self.footprint > MAP_SIZE {
            return bad(format!("footprint must be 1..={MAP_SIZE}"));
        }
        if self.episode_steps == 0 || self.uncertainty_every == 0 {
            return bad("episode steps and uncertainty_every must be positive".into());
        }
        if !(2..=32).contains(&self.samples) {
            return bad(format!("samples must be 2..=32, got {}", self.samples));
        }
        if let MapSource::Procgen { pool } = self.maps {
            if pool == 0 || pool > 10_000 {
                return bad(format!("map pool must be 1..=10000, got {pool}"));
            }
        }
        let url = reqwest::Url::parse(&self.base_url)
            .map_err(|e| LoadError::Config(format!("server URL `{}`: {e}", self.base_url)))?;
        crate::api::require_loopback(&url)?;
        Ok(())
    }

    fn settings(&self, info: Option<&crate::api::InfoReply>) -> RunSettings {
        RunSettings {
            base_url: self.base_url.clone(),
            agents: self.agents,
            mode: if self.rate.is_some() {
                "open-loop".into()
            } else {
                "closed-loop".into()
            },
            rate_rps: self.rate,
            endpoint: self.endpoint.name().into(),
            scenario: match self.scenario {
                Scenario::Explore => format!("explore (footprint {} px)", self.footprint),
                Scenario::Fov { rings } => format!("fov_rings={rings}"),
            },
            duration_s: self.duration.map(|d| d.as_secs_f64()),
            max_requests: self.max_requests,
            seed: self.seed,
            model: info.map(|i| i.model.id.clone()),
            server_max_batch: info.map(|i| i.limits.max_batch),
            server_max_concurrent: info.map(|i| i.limits.max_concurrent),
            server_queue_depth: info.map(|i| i.limits.queue_depth),
        }
    }
}

/// `20s`, `500ms`, `2m`, `1.5s` or a bare number of seconds.
pub fn parse_duration(text: &str) -> Result<Duration, String> {
    let t = text.trim();
    let (num, scale) = if let Some(n) = t.strip_suffix("ms") {
        (n, 1e-3)
    } else if let Some(n) = t.strip_suffix('s') {
        (n, 1.0)
    } else if let Some(n) = t.strip_suffix('m') {
        (n, 60.0)
    } else {
        (t, 1.0)
    };
    let v: f64 = num
        .trim()
        .parse()
        .map_err(|_| format!("`{text}` is not a duration like 20s, 500ms or 2m"))?;
    let secs = v * scale;
    if !(secs.is_finite() && secs > 0.0 && secs <= 86_400.0) {
        return Err(format!("`{text}` must be positive and at most a day"));
    }
    Ok(Duration::from_secs_f64(secs))
}

/// CPU seconds (user + system) of this process so far, from /proc (Linux; ticks at 100 Hz).
pub fn process_cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    let rest = &stat[stat.rfind(')')? + 1..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let utime: f64 = f.get(11)?.parse().ok()?;
    let stime: f64 = f.get(12)?.parse().ok()?;
    Some((utime + stime) / 100.0)
}

/// Seeds of independent streams from one run seed (splitmix64 finaliser).
fn mix(seed: u64, stream: u64) -> u64 {
    let mut z = seed ^ stream.wrapping_mul(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The agents' map pool, made before the clock starts so generation never competes with the
/// server during the measurement.
pub fn load_maps(source: &MapSource, seed: u64) -> Result<Vec<ClassMap>, LoadError> {
    let maps = match source {
        MapSource::Procgen { pool } => (0..*pool)
            .map(|i| {
                crate::procgen::generate(
                    &crate::procgen::GeneratorParams::default(),
                    mix(seed, 1_000_000 + i as u64),
                )
                .map_err(|e| LoadError::Maps(format!("procgen map {i}: {e}")))
            })
            .collect::<Result<Vec<_>, _>>()?,
        MapSource::Folder(dir) => {
            let rd = std::fs::read_dir(dir)
                .map_err(|e| LoadError::Maps(format!("{}: {e}", dir.display())))?;
            let mut paths: Vec<PathBuf> = rd
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|x| x.eq_ignore_ascii_case("png")))
                .collect();
            paths.sort();
            let mut maps = Vec::new();
            for p in paths.iter().take(10_000) {
                let img = image::open(p)
                    .map_err(|e| LoadError::Maps(format!("{}: {e}", p.display())))?
                    .to_rgb8();
                if img.dimensions() != (MAP_SIZE as u32, MAP_SIZE as u32) {
                    return Err(LoadError::Maps(format!(
                        "{} is {}x{}; the load generator takes {MAP_SIZE}x{MAP_SIZE} maps \
                         (the dataset module's output)",
                        p.display(),
                        img.width(),
                        img.height()
                    )));
                }
                maps.push(ClassMap::from_rgb_nearest(&img));
            }
            maps
        }
    };
    let usable: Vec<ClassMap> = maps
        .into_iter()
        .filter(|m| m.counts()[mapmae::grid::Class::Free as usize] > 0)
        .collect();
    if usable.is_empty() {
        return Err(LoadError::Maps("no map with free space to stand on".into()));
    }
    Ok(usable)
}

/// Live counters for the progress line.
#[derive(Default)]
struct Live {
    ok: AtomicU64,
    rejected: AtomicU64,
    failed: AtomicU64,
}

struct Shared {
    cfg: LoadConfig,
    maps: Vec<ClassMap>,
    deadline: Option<Instant>,
    issued: AtomicU64,
    tickets: Option<Mutex<mpsc::Receiver<Instant>>>,
    live: Live,
}

/// What one agent measured.
#[derive(Default)]
struct AgentResult {
    tally: Tally,
    endpoints: BTreeMap<&'static str, EndpointAcc>,
    failures: Vec<String>,
}

impl AgentResult {
    fn fail(&mut self, msg: String) {
        if self.failures.len() < MAX_SAMPLE_FAILURES {
            self.failures.push(msg);
        }
    }
}

/// Which call a step makes.
#[derive(Clone, Copy)]
enum Call {
    Json,
    Png,
    Uncertainty,
}

impl Call {
    fn name(self) -> &'static str {
        match self {
            Call::Json => "/v1/inpaint",
            Call::Png => "/v1/inpaint (png)",
            Call::Uncertainty => "/v1/uncertainty",
        }
    }
}

fn new_world(sh: &Shared, rng: &mut ChaCha8Rng) -> World {
    // Maps were filtered for free space, so World::new succeeds on the first usable draw; the
    // bounded loop only guards against a pathological folder map.
    for _ in 0..64 {
        let i = rng.random_range(0..sh.maps.len());
        if let Some(w) = World::new(sh.maps[i].clone(), sh.cfg.footprint, rng) {
            return w;
        }
    }
    World::new(sh.maps[0].clone(), sh.cfg.footprint, rng)
        .unwrap_or_else(|| unreachable!("load_maps keeps only maps with free space"))
}

/// Records one logical request's outcome; returns the predicted map on success.
fn settle<T>(
    res: &mut AgentResult,
    live: &Live,
    call: Call,
    started: Instant,
    r: Retried<T>,
    check: impl FnOnce(T) -> Result<(RgbImage, ServerTiming), Mismatch>,
) -> Option<RgbImage> {
    let rejections = r.rejections() as u64;
    let acc = res.endpoints.entry(call.name()).or_default();
    acc.rejections_429 += rejections;
    res.tally.rejections_429 += rejections;
    live.rejected.fetch_add(rejections, Ordering::Relaxed);
    let last_latency = r.attempts.last().map(|a| a.latency).unwrap_or_default();
    match r.result {
        Ok(v) => match check(v) {
            Ok((img, timing)) => {
                acc.record_ok(last_latency, started.elapsed(), &timing);
                res.tally.ok += 1;
                if rejections > 0 {
                    res.tally.retried_ok += 1;
                }
                live.ok.fetch_add(1, Ordering::Relaxed);
                Some(img)
            }
            Err(m) => {
                if m.is_mixed_up() {
                    res.tally.mixed_up += 1;
                } else {
                    res.tally.mismatched += 1;
                }
                live.failed.fetch_add(1, Ordering::Relaxed);
                res.fail(format!("{}: {m}", call.name()));
                None
            }
        },
        Err(e) if e.is_overloaded() => {
            if r.gave_up_at_deadline {
                res.tally.abandoned_at_deadline += 1;
            } else {
                res.tally.gave_up_429 += 1;
            }
            None
        }
        Err(e) => {
            match &e {
                ClientError::Transport { .. } => res.tally.lost += 1,
                ClientError::BadReply { .. } => res.tally.mismatched += 1,
                ClientError::Status { status, .. } => {
                    *res.tally.errors_by_status.entry(*status).or_default() += 1
                }
                ClientError::BaseUrl { .. } => res.tally.lost += 1,
            }
            live.failed.fetch_add(1, Ordering::Relaxed);
            res.fail(e.to_string());
            None
        }
    }
}

async fn run_agent(id: usize, sh: Arc<Shared>) -> AgentResult {
    let mut res = AgentResult::default();
    let cfg = &sh.cfg;
    // Its own client, hence its own connection: the server's limits are global and must be
    // seen by many connections, as with a real fleet.
    let client = match MapmaeClient::with_timeout(&cfg.base_url, cfg.timeout) {
        Ok(c) => c,
        Err(e) => {
            res.fail(e.to_string());
            return res;
        }
    };
    let mut rng = ChaCha8Rng::seed_from_u64(mix(cfg.seed, id as u64));
    let mut world = new_world(&sh, &mut rng);
    let mut seq: u32 = 0;
    loop {
        let scheduled = match &sh.tickets {
            Some(rx) => match rx.lock().await.recv().await {
                Some(t) => t,
                None => break,
            },
            None => {
                if sh.deadline.is_some_and(|d| Instant::now() >= d) {
                    break;
                }
                if let Some(max) = cfg.max_requests {
                    if sh.issued.fetch_add(1, Ordering::Relaxed) >= max {
                        break;
                    }
                }
                Instant::now()
            }
        };
        res.tally.issued += 1;
        let call = match cfg.endpoint {
            Endpoint::Inpaint => Call::Json,
            Endpoint::InpaintPng => Call::Png,
            Endpoint::Uncertainty => Call::Uncertainty,
            Endpoint::Mixed if seq.wrapping_add(1).is_multiple_of(cfg.uncertainty_every) => {
                Call::Uncertainty
            }
            Endpoint::Mixed => Call::Json,
        };
        let marker = Marker {
            agent: id as u16,
            seq,
        };
        seq = seq.wrapping_add(1);
        let (sent, png) = match world.request(cfg.scenario, marker) {
            Ok(x) => x,
            Err(e) => {
                // Counted as a mismatch so that accounting stays exact; it is a client fault.
                res.tally.mismatched += 1;
                res.fail(e);
                break;
            }
        };
        let started = if sh.tickets.is_some() {
            scheduled
        } else {
            Instant::now()
        };
        let abandoned_before = res.tally.abandoned_at_deadline;
        let predicted = step_call(
            &client, cfg, &sh, &mut rng, &mut res, call, &sent, png, started,
        )
        .await;
        if sh.tickets.is_none() && res.tally.abandoned_at_deadline > abandoned_before {
            // Refused and no time left to retry: a closed-loop agent is done. Going on would
            // only hammer the server with requests that cannot be retried before the end.
            break;
        }
        let fov = matches!(cfg.scenario, Scenario::Fov { .. });
        let moved = match &predicted {
            Some(p) => !fov && world.step(p, &mut rng),
            None => true,
        };
        if fov || !moved || world.steps >= cfg.episode_steps || world.coverage() >= 0.95 {
            world = new_world(&sh, &mut rng);
        }
    }
    res
}

#[allow(clippy::too_many_arguments)]
async fn step_call(
    client: &MapmaeClient,
    cfg: &LoadConfig,
    sh: &Shared,
    rng: &mut ChaCha8Rng,
    res: &mut AgentResult,
    call: Call,
    sent: &Sent,
    png: Vec<u8>,
    started: Instant,
) -> Option<RgbImage> {
    let mask = match cfg.scenario {
        Scenario::Explore => None,
        Scenario::Fov { rings } => Some(MaskSpec::FovRings { rings }),
    };
    let live = &sh.live;
    match call {
        Call::Json => {
            let body = Arc::new(MapRequestBody {
                image: Some(base64_encode(&png)),
                mask,
                ..MapRequestBody::default()
            });
            let r = with_retry(&cfg.retry, rng, sh.deadline, || {
                let (c, b) = (client.clone(), body.clone());
                async move { c.inpaint(&b).await }
            })
            .await;
            settle(res, live, call, started, r, |reply| {
                let img = verify::check_inpaint(sent, &reply)?;
                Ok((img, reply.server_timing))
            })
        }
        Call::Uncertainty => {
            let seed = (u64::from(sent.marker.agent) << 32) | u64::from(sent.marker.seq);
            let body = Arc::new(MapRequestBody {
                image: Some(base64_encode(&png)),
                mask,
                n: Some(cfg.samples),
                seed: Some(seed),
                ..MapRequestBody::default()
            });
            let r = with_retry(&cfg.retry, rng, sh.deadline, || {
                let (c, b) = (client.clone(), body.clone());
                async move { c.uncertainty(&b).await }
            })
            .await;
            let n = cfg.samples;
            settle(res, live, call, started, r, |reply| {
                let img = verify::check_uncertainty(sent, &reply, n, seed)?;
                Ok((img, reply.server_timing))
            })
        }
        Call::Png => {
            let query = PngQuery {
                fov_rings: match cfg.scenario {
                    Scenario::Fov { rings } => Some(rings),
                    Scenario::Explore => None,
                },
                ..PngQuery::default()
            };
            let png = Arc::new(png);
            let r = with_retry(&cfg.retry, rng, sh.deadline, || {
                let (c, b, q) = (client.clone(), png.clone(), query.clone());
                async move { c.inpaint_png_timed(b.to_vec(), &q).await }
            })
            .await;
            settle(res, live, call, started, r, |(bytes, timing)| {
                let img = verify::decode_png(&bytes, "answer")?;
                verify::check_composite(sent, &img)?;
                Ok((img, timing))
            })
        }
    }
}

/// Open loop: one ticket per scheduled arrival; a ticket no agent can take (all busy, the
/// backlog full) is dropped and counted rather than delaying later arrivals.
async fn dispatch(
    tx: mpsc::Sender<Instant>,
    rate: f64,
    deadline: Option<Instant>,
    max: Option<u64>,
) -> u64 {
    let period = Duration::from_secs_f64(1.0 / rate);
    let start = Instant::now();
    let (mut k, mut dropped) = (0u64, 0u64);
    loop {
        let due = start + period.mul_f64(k as f64);
        if deadline.is_some_and(|d| due >= d) || max.is_some_and(|m| k >= m) {
            break;
        }
        tokio::time::sleep_until(due.into()).await;
        match tx.try_send(due) {
            Ok(()) => {}
            Err(mpsc::error::TrySendError::Full(_)) => dropped += 1,
            Err(mpsc::error::TrySendError::Closed(_)) => break,
        }
        k += 1;
    }
    dropped
}

/// Runs the fleet against the server and returns the report (also when checks failed; see
/// [`LoadReport::passed`]). Errors only when the run cannot start.
pub async fn run(cfg: &LoadConfig) -> Result<LoadReport, LoadError> {
    cfg.validate()?;
    let probe = MapmaeClient::new(&cfg.base_url)?;
    probe.wait_ready(Duration::from_secs(30)).await?;
    let info = probe.info().await?;
    let (source, seed) = (cfg.maps.clone(), cfg.seed);
    let maps = tokio::task::spawn_blocking(move || load_maps(&source, seed))
        .await
        .map_err(|e| LoadError::Maps(format!("map generation panicked: {e}")))??;

    let (tickets, tx) = match cfg.rate {
        Some(_) => {
            let (tx, rx) = mpsc::channel(cfg.agents);
            (Some(Mutex::new(rx)), Some(tx))
        }
        None => (None, None),
    };
    let cpu0 = process_cpu_seconds();
    let start = Instant::now();
    let deadline = cfg.duration.map(|d| start + d);
    let sh = Arc::new(Shared {
        cfg: cfg.clone(),
        maps,
        deadline,
        issued: AtomicU64::new(0),
        tickets,
        live: Live::default(),
    });
    let dispatcher = match (tx, cfg.rate) {
        (Some(tx), Some(rate)) => {
            Some(tokio::spawn(dispatch(tx, rate, deadline, cfg.max_requests)))
        }
        _ => None,
    };
    let progress = cfg.progress.then(|| {
        let sh = sh.clone();
        tokio::spawn(async move {
            let mut tick = tokio::time::interval(Duration::from_secs(5));
            tick.tick().await;
            loop {
                tick.tick().await;
                eprintln!(
                    "[{:>5.1} s] ok {} | 429 {} | failed {}",
                    start.elapsed().as_secs_f64(),
                    sh.live.ok.load(Ordering::Relaxed),
                    sh.live.rejected.load(Ordering::Relaxed),
                    sh.live.failed.load(Ordering::Relaxed)
                );
            }
        })
    });
    let mut set = tokio::task::JoinSet::new();
    for id in 0..cfg.agents {
        set.spawn(run_agent(id, sh.clone()));
    }
    let mut tally = Tally::default();
    let mut endpoints: BTreeMap<&'static str, EndpointAcc> = BTreeMap::new();
    let mut sample_failures = Vec::new();
    while let Some(joined) = set.join_next().await {
        match joined {
            Ok(r) => {
                tally.merge(&r.tally);
                for (k, v) in &r.endpoints {
                    endpoints.entry(k).or_default().merge(v);
                }
                for f in r.failures {
                    if sample_failures.len() < MAX_SAMPLE_FAILURES {
                        sample_failures.push(f);
                    }
                }
            }
            Err(e) => sample_failures.push(format!("an agent task failed: {e}")),
        }
    }
    if let Some(d) = dispatcher {
        tally.dropped_arrivals = d.await.unwrap_or(0);
    }
    if let Some(p) = progress {
        p.abort();
    }
    let wall = start.elapsed();
    let client_cpu_s = match (cpu0, process_cpu_seconds()) {
        (Some(a), Some(b)) => Some(b - a),
        _ => None,
    };
    let mut failures = tally.failures();
    if sample_failures
        .iter()
        .any(|f| f.starts_with("an agent task failed"))
    {
        failures.push("an agent task panicked".into());
    }
    Ok(LoadReport {
        settings: cfg.settings(Some(&info)),
        wall_s: wall.as_secs_f64(),
        throughput_rps: tally.ok as f64 / wall.as_secs_f64().max(1e-9),
        endpoints: endpoints
            .iter()
            .map(|(k, v)| EndpointReport::new(k, v, wall))
            .collect(),
        tally,
        client_cpu_s,
        sample_failures,
        passed: failures.is_empty(),
        failures,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn durations_parse_in_the_usual_units() {
        assert_eq!(parse_duration("20s"), Ok(Duration::from_secs(20)));
        assert_eq!(parse_duration("500ms"), Ok(Duration::from_millis(500)));
        assert_eq!(parse_duration("2m"), Ok(Duration::from_secs(120)));
        assert_eq!(parse_duration(" 1.5s "), Ok(Duration::from_millis(1500)));
        assert_eq!(parse_duration("3"), Ok(Duration::from_secs(3)));
        for bad in ["", "s", "-1s", "0", "abc", "1h", "NaNs", "1e9s"] {
            assert!(parse_duration(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn endpoints_parse_by_name() {
        for e in [
            Endpoint::Inpaint,
            Endpoint::InpaintPng,
            Endpoint::Uncertainty,
            Endpoint::Mixed,
        ] {
            assert_eq!(e.name().parse::<Endpoint>(), Ok(e));
        }
        assert!("predict".parse::<Endpoint>().is_err());
    }

    #[test]
    fn settings_are_validated_before_any_request() {
        let ok = LoadConfig::new("http://127.0.0.1:8080");
        assert!(ok.validate().is_ok());
        type Breaks = Box<dyn Fn(&mut LoadConfig)>;
        let cases: Vec<Breaks> = vec![
            Box::new(|c| c.agents = 0),
            Box::new(|c| c.agents = MAX_AGENTS + 1),
            Box::new(|c| {
                c.duration = None;
                c.max_requests = None
            }),
            Box::new(|c| c.rate = Some(0.0)),
            Box::new(|c| c.rate = Some(f64::NAN)),
            Box::new(|c| c.scenario = Scenario::Fov { rings: 4 }),
            Box::new(|c| c.samples = 1),
            Box::new(|c| c.footprint = 0),
            Box::new(|c| c.base_url = "http://192.168.1.5:8080".into()),
            Box::new(|c| c.base_url = "http://example.org".into()),
        ];
        for (i, f) in cases.iter().enumerate() {
            let mut c = ok.clone();
            f(&mut c);
            assert!(c.validate().is_err(), "case {i} accepted");
        }
    }

    #[test]
    fn seeds_give_distinct_deterministic_streams() {
        assert_eq!(mix(1, 2), mix(1, 2));
        assert_ne!(mix(1, 2), mix(1, 3));
        assert_ne!(mix(1, 2), mix(2, 2));
    }

    #[test]
    fn procgen_pool_is_deterministic_and_standable() {
        let a = load_maps(&MapSource::Procgen { pool: 2 }, 9).unwrap();
        let b = load_maps(&MapSource::Procgen { pool: 2 }, 9).unwrap();
        assert_eq!(a, b);
        assert_ne!(a[0], a[1]);
        assert!(a.iter().all(|m| m.width == 224 && m.counts()[0] > 0));
    }

    #[test]
    fn folder_maps_must_be_224_pngs() {
        let dir = std::env::temp_dir().join(format!("mapmae-load-maps-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let good = mapmae::grid::ClassMap::filled(224, 224, mapmae::grid::Class::Free).to_rgb();
        good.save(dir.join("a.png")).unwrap();
        std::fs::write(dir.join("notes.txt"), "ignored").unwrap();
        let maps = load_maps(&MapSource::Folder(dir.clone()), 0).unwrap();
        assert_eq!(maps.len(), 1);
        image::RgbImage::new(10, 10)
            .save(dir.join("b.png"))
            .unwrap();
        let e = load_maps(&MapSource::Folder(dir.clone()), 0).unwrap_err();
        assert!(e.to_string().contains("10x10"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
        assert!(load_maps(&MapSource::Folder(dir), 0).is_err());
    }

    #[test]
    fn cpu_time_is_readable_and_grows() {
        let Some(a) = process_cpu_seconds() else {
            return; // not Linux
        };
        let mut x = 0u64;
        let t = Instant::now();
        while t.elapsed() < Duration::from_millis(250) {
            x = x.wrapping_add(std::hint::black_box(1));
        }
        let b = process_cpu_seconds().unwrap();
        assert!(b > a, "{a} -> {b} after a 250 ms busy loop ({x} spins)");
    }
}
