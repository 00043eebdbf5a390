//! Soak: a long load run that also watches the server's resident memory, because a leak or a
//! slowly growing cache shows only over minutes, never in the seconds of a benchmark.
//!
//! The server's `VmRSS` (from `/proc/<pid>/status`, so the server must run on this machine) is
//! sampled at a fixed period during the run. Allocators keep freed memory and the fleet's work in
//! flight varies from second to second, so one reading against another says little: the level
//! *after warm-up* is the median of the samples in the window that starts once the warm-up is
//! over, the level *at the end* the median of the last window of samples, and the run passes
//! when the end level is at most `max_growth_pct` above the warm level and the load run itself
//! passed (no 5xx, nothing lost or mismatched).

use std::time::{Duration, Instant};

use serde::Serialize;

use super::{run, LoadConfig, LoadError, LoadReport};

/// How the server's memory is watched.
#[derive(Debug, Clone, PartialEq)]
pub struct SoakConfig {
    /// The server process; its `/proc/<pid>/status` must be readable.
    pub pid: u32,
    /// Start-up of the fleet (connections, first maps, allocator growth) not counted as growth.
    pub warm_up: Duration,
    /// Length of the windows whose medians are compared.
    pub window: Duration,
    /// Sampling period.
    pub every: Duration,
    /// Largest accepted growth of the end level over the warm level, in percent.
    pub max_growth_pct: f64,
}

impl SoakConfig {
    /// A minute of warm-up and one-minute windows sampled every 2 s, at most 5 % growth.
    pub fn new(pid: u32) -> Self {
        SoakConfig {
            pid,
            warm_up: Duration::from_secs(60),
            window: Duration::from_secs(60),
            every: Duration::from_secs(2),
            max_growth_pct: 5.0,
        }
    }

    /// Refuses a run whose windows cannot be told apart: the run must outlast the warm-up and
    /// both windows, and each window must hold several samples.
    pub fn validate(&self, load: &LoadConfig) -> Result<(), LoadError> {
        let bad = |m: String| Err(LoadError::Config(m));
        let Some(duration) = load.duration else {
            return bad("a soak needs a duration".into());
        };
        if self.every.is_zero() || self.window < self.every * 3 {
            return bad(format!(
                "the RSS window ({:?}) must hold at least 3 samples every {:?}",
                self.window, self.every
            ));
        }
        if duration < self.warm_up + self.window * 2 {
            return bad(format!(
                "a {duration:?} run cannot hold a {:?} warm-up and two {:?} windows",
                self.warm_up, self.window
            ));
        }
        if !(self.max_growth_pct.is_finite() && self.max_growth_pct >= 0.0) {
            return bad(format!(
                "max growth must be >= 0 %, got {}",
                self.max_growth_pct
            ));
        }
        if vm_rss_kib(self.pid).is_none() {
            return bad(format!(
                "cannot read VmRSS of process {} from /proc (the server must run on this machine)",
                self.pid
            ));
        }
        Ok(())
    }
}

/// One reading of the server's resident memory.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RssSample {
    /// Seconds since the run started.
    pub at_s: f64,
    pub rss_kib: u64,
}

#[derive(Debug, Clone, Serialize)]
pub struct SoakReport {
    pub samples: Vec<RssSample>,
    /// Median RSS of the window right after the warm-up.
    pub warm_rss_kib: u64,
    /// Median RSS of the last window.
    pub end_rss_kib: u64,
    pub peak_rss_kib: u64,
    pub growth_pct: f64,
    pub max_growth_pct: f64,
    pub load: LoadReport,
    pub failures: Vec<String>,
    pub passed: bool,
}

impl SoakReport {
    /// The memory lines and the load generator's own summary, as Markdown.
    pub fn markdown(&self) -> String {
        let mib = |k: u64| k as f64 / 1024.0;
        let t = &self.load.tally;
        format!(
            "### soak: server RSS and answers\n\n\
             | RSS after warm-up | RSS at the end | growth | peak RSS | samples | 5xx | lost | mismatched | mixed up | ok |\n\
             |---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n\
             | {:.1} MiB | {:.1} MiB | {:+.2} % (max {} %) | {:.1} MiB | {} | {} | {} | {} | {} | {} |\n\n\
             {}\n\nsoak {}{}",
            mib(self.warm_rss_kib),
            mib(self.end_rss_kib),
            self.growth_pct,
            self.max_growth_pct,
            mib(self.peak_rss_kib),
            self.samples.len(),
            t.server_errors(),
            t.lost,
            t.mismatched,
            t.mixed_up,
            t.ok,
            self.load.markdown(),
            if self.passed { "PASSED" } else { "FAILED: " },
            self.failures.join("; "),
        )
    }
}

/// `VmRSS` of a process in KiB; `None` when the process is gone or /proc is unreadable.
pub fn vm_rss_kib(pid: u32) -> Option<u64> {
    parse_vm_rss(&std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?)
}

fn parse_vm_rss(status: &str) -> Option<u64> {
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    let mut words = line["VmRSS:".len()..].split_whitespace();
    let value = words.next()?.parse().ok()?;
    (words.next() == Some("kB")).then_some(value)
}

fn median(mut v: Vec<u64>) -> Option<u64> {
    v.sort_unstable();
    v.get(v.len() / 2).copied()
}

/// Median RSS of the window after the warm-up and of the last window; `None` when either
/// window holds no sample.
pub fn rss_levels(
    samples: &[RssSample],
    warm_up: Duration,
    window: Duration,
) -> Option<(u64, u64)> {
    let (from, to) = (warm_up.as_secs_f64(), (warm_up + window).as_secs_f64());
    let last = samples.last()?.at_s;
    let warm = samples
        .iter()
        .filter(|s| s.at_s >= from && s.at_s < to)
        .map(|s| s.rss_kib)
        .collect();
    let end = samples
        .iter()
        .filter(|s| s.at_s > last - window.as_secs_f64())
        .map(|s| s.rss_kib)
        .collect();
    Some((median(warm)?, median(end)?))
}

/// Runs the fleet while sampling the server's memory, and judges both.
pub async fn soak(load: &LoadConfig, cfg: &SoakConfig) -> Result<SoakReport, LoadError> {
    cfg.validate(load)?;
    let (stop, mut stopped) = tokio::sync::oneshot::channel::<()>();
    let (pid, every) = (cfg.pid, cfg.every);
    let sampler = tokio::spawn(async move {
        let start = Instant::now();
        let mut samples = Vec::new();
        let mut tick = tokio::time::interval(every);
        loop {
            tokio::select! {
                _ = tick.tick() => {}
                _ = &mut stopped => break,
            }
            match vm_rss_kib(pid) {
                Some(rss_kib) => samples.push(RssSample {
                    at_s: start.elapsed().as_secs_f64(),
                    rss_kib,
                }),
                None => break,
            }
        }
        samples
    });
    let report = run(load).await;
    let _ = stop.send(());
    let samples = sampler
        .await
        .map_err(|e| LoadError::Config(format!("the RSS sampler failed: {e}")))?;
    let load = report?;
    Ok(judge(samples, load, cfg))
}

fn judge(samples: Vec<RssSample>, load: LoadReport, cfg: &SoakConfig) -> SoakReport {
    let mut failures = load.failures.clone();
    let levels = rss_levels(&samples, cfg.warm_up, cfg.window);
    let (warm, end) = levels.unwrap_or((0, 0));
    let growth_pct = if warm > 0 {
        (end as f64 / warm as f64 - 1.0) * 100.0
    } else {
        0.0
    };
    match levels {
        None => failures.push(format!(
            "too few RSS samples ({}) to compare the warm and the end window (did the server exit?)",
            samples.len()
        )),
        Some(_) if growth_pct > cfg.max_growth_pct => failures.push(format!(
            "server RSS grew {growth_pct:.2} % after warm-up ({warm} -> {end} KiB), more than {} %",
            cfg.max_growth_pct
        )),
        Some(_) => {}
    }
    SoakReport {
        peak_rss_kib: samples.iter().map(|s| s.rss_kib).max().unwrap_or(0),
        samples,
        warm_rss_kib: warm,
        end_rss_kib: end,
        growth_pct,
        max_growth_pct: cfg.max_growth_pct,
        load,
        passed: failures.is_empty(),
        failures,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(at_s: f64, rss_kib: u64) -> RssSample {
        RssSample { at_s, rss_kib }
    }

    #[test]
    fn vm_rss_is_read_in_kib_and_refused_without_its_unit() {
        let status = "Name:\tmapmae-server\nVmPeak:\t  900 kB\nVmRSS:\t  123456 kB\nThreads:\t9\n";
        assert_eq!(parse_vm_rss(status), Some(123_456));
        assert_eq!(parse_vm_rss("VmRSS:\t12 MB\n"), None);
        assert_eq!(parse_vm_rss("VmPeak:\t12 kB\n"), None);
        assert_eq!(parse_vm_rss("VmRSS:\tlots kB\n"), None);
        #[cfg(target_os = "linux")]
        assert!(vm_rss_kib(std::process::id()).is_some_and(|k| k > 0));
    }

    #[test]
    fn levels_are_window_medians_so_one_spike_does_not_count() {
        // Warm-up 0..10 s climbs; warm window 10..20 s sits at 100 with a spike; the end
        // window (last 10 s) sits at 104 with a dip.
        let mut s: Vec<RssSample> = (0..10).map(|t| at(t as f64, 10 * t)).collect();
        s.extend((10..20).map(|t| at(t as f64, if t == 12 { 900 } else { 100 })));
        s.extend((20..40).map(|t| at(t as f64, 102)));
        s.extend((40..50).map(|t| at(t as f64, if t == 45 { 1 } else { 104 })));
        let w = Duration::from_secs(10);
        assert_eq!(rss_levels(&s, w, w), Some((100, 104)));
        assert_eq!(
            rss_levels(&s[..5], w, w),
            None,
            "no sample after the warm-up"
        );
        assert_eq!(rss_levels(&[], w, w), None);
    }

    fn report(growth_to: u64, load_failures: Vec<String>) -> SoakReport {
        let samples: Vec<RssSample> = (0..30)
            .map(|t| at(t as f64, if t < 20 { 1000 } else { growth_to }))
            .collect();
        let load = LoadReport {
            settings: LoadConfig::new("http://127.0.0.1:1").settings(None),
            wall_s: 30.0,
            throughput_rps: 1.0,
            tally: Default::default(),
            endpoints: vec![],
            client_cpu_s: None,
            sample_failures: vec![],
            passed: load_failures.is_empty(),
            failures: load_failures,
        };
        let mut cfg = SoakConfig::new(1);
        cfg.warm_up = Duration::from_secs(5);
        cfg.window = Duration::from_secs(10);
        judge(samples, load, &cfg)
    }

    #[test]
    fn growth_over_the_limit_or_a_failed_load_run_fails_the_soak() {
        let flat = report(1040, vec![]);
        assert!(flat.passed, "{:?}", flat.failures);
        assert!((flat.growth_pct - 4.0).abs() < 1e-9);
        let grew = report(1060, vec![]);
        assert!(!grew.passed);
        assert!(
            grew.failures[0].contains("grew 6.00 %"),
            "{:?}",
            grew.failures
        );
        let lost = report(1000, vec!["3 requests got no answer".into()]);
        assert!(!lost.passed);
        assert!(lost.markdown().contains("FAILED: 3 requests got no answer"));
    }

    #[test]
    fn soak_settings_that_cannot_be_judged_are_refused() {
        let mut load = LoadConfig::new("http://127.0.0.1:8080");
        load.duration = Some(Duration::from_secs(600));
        let me = std::process::id();
        #[cfg(target_os = "linux")]
        assert!(SoakConfig::new(me).validate(&load).is_ok());
        type Breaks = Box<dyn Fn(&mut SoakConfig, &mut LoadConfig)>;
        let cases: Vec<Breaks> = vec![
            Box::new(|_, l| l.duration = Some(Duration::from_secs(170))),
            Box::new(|_, l| {
                l.duration = None;
                l.max_requests = Some(10)
            }),
            Box::new(|s, _| s.every = Duration::ZERO),
            Box::new(|s, _| s.window = Duration::from_secs(4)),
            Box::new(|s, _| s.max_growth_pct = f64::NAN),
            Box::new(|s, _| s.pid = u32::MAX),
        ];
        for (i, f) in cases.iter().enumerate() {
            let (mut s, mut l) = (SoakConfig::new(me), load.clone());
            f(&mut s, &mut l);
            assert!(s.validate(&l).is_err(), "case {i} accepted");
        }
    }
}
