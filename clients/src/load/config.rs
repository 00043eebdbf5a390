//! What a run is asked to do: the endpoint, the map source, the fleet and its pacing, checked
//! before any request is sent.

use std::path::PathBuf;
use std::str::FromStr;
use std::time::Duration;

use mapmae::grid::MAP_SIZE;

use crate::api::RetryPolicy;

use super::{LoadError, RunSettings, Scenario};

/// Most agents one run may simulate.
pub const MAX_AGENTS: usize = 1000;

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

    pub(super) fn settings(&self, info: Option<&crate::api::InfoReply>) -> RunSettings {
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
}
