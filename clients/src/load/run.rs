//! One run: the agents' loops, their calls and the checks of each answer, and the report.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use image::RgbImage;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tokio::sync::{mpsc, Mutex};

use mapmae::grid::ClassMap;
use mapmae::mapio::encode::base64_encode;

use crate::api::{
    with_retry, ClientError, MapQuery, MapRequestBody, MapmaeClient, MaskSpec, PngQuery, Retried,
    ServerTiming,
};

use super::agent::World;
use super::maps::{load_maps, mix};
use super::stats::EndpointAcc;
use super::verify::{self, Marker, Mismatch, Sent};
use super::{
    process_cpu_seconds, Endpoint, EndpointReport, LoadConfig, LoadError, LoadReport, Scenario,
    Tally,
};

/// Failure messages kept per agent and in the report.
const MAX_SAMPLE_FAILURES: usize = 20;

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
    res.tally.failover_retries += r.failover_retries() as u64;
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
                map: MapQuery {
                    fov_rings: match cfg.scenario {
                        Scenario::Fov { rings } => Some(rings),
                        Scenario::Explore => None,
                    },
                    ..MapQuery::default()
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
