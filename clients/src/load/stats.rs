//! Counting and summarising: per-agent tallies merged at the end (no shared locks on the hot
//! path), HDR latency histograms, and the report as JSON and Markdown.

use std::collections::BTreeMap;
use std::time::Duration;

use hdrhistogram::Histogram;
use serde::Serialize;

use crate::api::ServerTiming;

/// Highest latency the histograms hold: 10 minutes, far past any client timeout.
const MAX_MICROS: u64 = 600_000_000;

fn histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, MAX_MICROS, 3).expect("static bounds are valid")
}

fn micros(d: Duration) -> u64 {
    (d.as_micros() as u64).clamp(1, MAX_MICROS)
}

/// One endpoint's successful answers.
#[derive(Debug, Clone)]
pub struct EndpointAcc {
    pub ok: u64,
    pub rejections_429: u64,
    /// Send to full body of the attempt that succeeded.
    pub latency: Histogram<u64>,
    /// First send (or, open loop, the scheduled arrival) to the final answer, backoff included.
    pub e2e: Histogram<u64>,
    queue_ms: f64,
    inference_ms: f64,
    total_ms: f64,
    timed: u64,
}

impl Default for EndpointAcc {
    fn default() -> Self {
        EndpointAcc {
            ok: 0,
            rejections_429: 0,
            latency: histogram(),
            e2e: histogram(),
            queue_ms: 0.0,
            inference_ms: 0.0,
            total_ms: 0.0,
            timed: 0,
        }
    }
}

impl EndpointAcc {
    pub fn record_ok(&mut self, latency: Duration, e2e: Duration, t: &ServerTiming) {
        self.ok += 1;
        self.latency.saturating_record(micros(latency));
        self.e2e.saturating_record(micros(e2e));
        if let (Some(q), Some(i), Some(tot)) = (t.queue_ms, t.inference_ms, t.total_ms) {
            self.queue_ms += q;
            self.inference_ms += i;
            self.total_ms += tot;
            self.timed += 1;
        }
    }

    pub fn merge(&mut self, o: &EndpointAcc) {
        self.ok += o.ok;
        self.rejections_429 += o.rejections_429;
        // Same bounds on both sides, so adding cannot fail.
        let _ = self.latency.add(&o.latency);
        let _ = self.e2e.add(&o.e2e);
        self.queue_ms += o.queue_ms;
        self.inference_ms += o.inference_ms;
        self.total_ms += o.total_ms;
        self.timed += o.timed;
    }
}

/// Counts of what happened to the logical requests (a request retried after 429 is one).
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct Tally {
    /// Logical requests started.
    pub issued: u64,
    /// Answered 200 and passed every check.
    pub ok: u64,
    /// Of `ok`: answered after at least one 429.
    pub retried_ok: u64,
    /// 429 answers seen (attempts, not requests).
    pub rejections_429: u64,
    /// Requests still refused after the last allowed attempt.
    pub gave_up_429: u64,
    /// Requests refused with 429 whose retry would have started after the run's end.
    pub abandoned_at_deadline: u64,
    /// Open loop only: arrivals dropped because every agent was busy (client-side saturation).
    pub dropped_arrivals: u64,
    /// No answer at all (connection refused or reset, client timeout).
    pub lost: u64,
    /// Tries sent again after no answer or a balancer's 5xx (`--retry-failover`; attempts,
    /// not requests).
    pub failover_retries: u64,
    /// 200 answers that failed a check (malformed, wrong known pixels, wrong mask report).
    pub mismatched: u64,
    /// 200 answers that carried another request's marker.
    pub mixed_up: u64,
    /// Final non-429 error statuses (4xx other than 429, 5xx), by status.
    pub errors_by_status: BTreeMap<u16, u64>,
}

impl Tally {
    pub fn merge(&mut self, o: &Tally) {
        self.issued += o.issued;
        self.ok += o.ok;
        self.retried_ok += o.retried_ok;
        self.rejections_429 += o.rejections_429;
        self.gave_up_429 += o.gave_up_429;
        self.abandoned_at_deadline += o.abandoned_at_deadline;
        self.dropped_arrivals += o.dropped_arrivals;
        self.lost += o.lost;
        self.failover_retries += o.failover_retries;
        self.mismatched += o.mismatched;
        self.mixed_up += o.mixed_up;
        for (k, v) in &o.errors_by_status {
            *self.errors_by_status.entry(*k).or_default() += v;
        }
    }

    pub fn server_errors(&self) -> u64 {
        self.errors_by_status
            .iter()
            .filter(|(s, _)| **s >= 500)
            .map(|(_, n)| n)
            .sum()
    }

    pub fn errors(&self) -> u64 {
        self.errors_by_status.values().sum()
    }

    /// Every issued request ended in exactly one of the outcomes.
    pub fn accounted(&self) -> bool {
        self.issued
            == self.ok
                + self.gave_up_429
                + self.abandoned_at_deadline
                + self.lost
                + self.mismatched
                + self.mixed_up
                + self.errors()
    }

    /// Reasons the run failed; empty when it passed.
    pub fn failures(&self) -> Vec<String> {
        let mut f = Vec::new();
        if self.server_errors() > 0 {
            f.push(format!("{} answers were 5xx", self.server_errors()));
        }
        let client_errors = self.errors() - self.server_errors();
        if client_errors > 0 {
            f.push(format!("{client_errors} answers were 4xx other than 429"));
        }
        if self.lost > 0 {
            f.push(format!("{} requests got no answer", self.lost));
        }
        if self.mismatched > 0 {
            f.push(format!("{} answers failed their checks", self.mismatched));
        }
        if self.mixed_up > 0 {
            f.push(format!(
                "{} answers belonged to another request",
                self.mixed_up
            ));
        }
        if self.ok == 0 {
            f.push("no request was answered successfully".into());
        }
        if !self.accounted() {
            f.push(format!(
                "accounting: {} issued but outcomes add up differently: {self:?}",
                self.issued
            ));
        }
        f
    }
}

/// Latency quantiles in milliseconds.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Percentiles {
    pub p50: f64,
    pub p95: f64,
    pub p99: f64,
    pub max: f64,
    pub mean: f64,
}

impl Percentiles {
    pub fn of(h: &Histogram<u64>) -> Self {
        let ms = |v: u64| v as f64 / 1e3;
        if h.is_empty() {
            return Percentiles {
                p50: 0.0,
                p95: 0.0,
                p99: 0.0,
                max: 0.0,
                mean: 0.0,
            };
        }
        Percentiles {
            p50: ms(h.value_at_quantile(0.50)),
            p95: ms(h.value_at_quantile(0.95)),
            p99: ms(h.value_at_quantile(0.99)),
            max: ms(h.max()),
            mean: h.mean() / 1e3,
        }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct EndpointReport {
    pub endpoint: String,
    pub ok: u64,
    pub throughput_rps: f64,
    pub rejections_429: u64,
    pub latency_ms: Percentiles,
    pub e2e_ms: Percentiles,
    /// Means of the server's timing headers over the successful answers.
    pub server_queue_ms: Option<f64>,
    pub server_inference_ms: Option<f64>,
    pub server_total_ms: Option<f64>,
}

impl EndpointReport {
    pub fn new(name: &str, acc: &EndpointAcc, wall: Duration) -> Self {
        let mean = |s: f64| (acc.timed > 0).then(|| s / acc.timed as f64);
        EndpointReport {
            endpoint: name.to_string(),
            ok: acc.ok,
            throughput_rps: acc.ok as f64 / wall.as_secs_f64().max(1e-9),
            rejections_429: acc.rejections_429,
            latency_ms: Percentiles::of(&acc.latency),
            e2e_ms: Percentiles::of(&acc.e2e),
            server_queue_ms: mean(acc.queue_ms),
            server_inference_ms: mean(acc.inference_ms),
            server_total_ms: mean(acc.total_ms),
        }
    }
}

/// The settings the numbers were measured with, echoed into the report.
#[derive(Debug, Clone, Serialize)]
pub struct RunSettings {
    pub base_url: String,
    pub agents: usize,
    /// `closed-loop` or `open-loop`.
    pub mode: String,
    pub rate_rps: Option<f64>,
    pub endpoint: String,
    pub scenario: String,
    pub duration_s: Option<f64>,
    pub max_requests: Option<u64>,
    pub seed: u64,
    pub model: Option<String>,
    pub server_max_batch: Option<usize>,
    pub server_max_concurrent: Option<usize>,
    pub server_queue_depth: Option<usize>,
}

#[derive(Debug, Clone, Serialize)]
pub struct LoadReport {
    pub settings: RunSettings,
    pub wall_s: f64,
    /// Successful answers per second, all endpoints.
    pub throughput_rps: f64,
    pub tally: Tally,
    pub endpoints: Vec<EndpointReport>,
    /// CPU seconds the load generator itself used (it shares the machine with the server).
    pub client_cpu_s: Option<f64>,
    /// The first failure messages, for diagnosis.
    pub sample_failures: Vec<String>,
    pub failures: Vec<String>,
    pub passed: bool,
}

fn opt(v: Option<f64>) -> String {
    v.map(|v| format!("{v:.1}")).unwrap_or_else(|| "-".into())
}

impl LoadReport {
    /// The summary table and the checks, as Markdown.
    pub fn markdown(&self) -> String {
        let s = &self.settings;
        let mut out = String::new();
        let mode = match s.rate_rps {
            Some(r) => format!("open loop at {r} req/s"),
            None => "closed loop".into(),
        };
        out.push_str(&format!(
            "### mapmae-load: {} agents, {mode}, {} / {}, model {}, max_batch {}\n\n",
            s.agents,
            s.endpoint,
            s.scenario,
            s.model.as_deref().unwrap_or("?"),
            s.server_max_batch
                .map(|b| b.to_string())
                .unwrap_or_else(|| "?".into()),
        ));
        out.push_str("| endpoint | ok | req/s | p50 ms | p95 ms | p99 ms | max ms | e2e p99 ms | 429s | server queue ms | server inference ms | server total ms |\n");
        out.push_str("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
        for e in &self.endpoints {
            out.push_str(&format!(
                "| {} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} | {} | {} | {} | {} |\n",
                e.endpoint,
                e.ok,
                e.throughput_rps,
                e.latency_ms.p50,
                e.latency_ms.p95,
                e.latency_ms.p99,
                e.latency_ms.max,
                e.e2e_ms.p99,
                e.rejections_429,
                opt(e.server_queue_ms),
                opt(e.server_inference_ms),
                opt(e.server_total_ms),
            ));
        }
        let t = &self.tally;
        out.push_str(&format!(
            "\n{:.1} s, {:.1} req/s overall; issued {}, ok {} ({} after a 429), 429 answers {}, \
             gave up after 429 {}, abandoned at the end {}, dropped arrivals {}; lost {}, \
             sent again after a failover {}, mismatched {}, mixed up {}, 5xx {}, errors by \
             status {:?}; load generator CPU {}.\n",
            self.wall_s,
            self.throughput_rps,
            t.issued,
            t.ok,
            t.retried_ok,
            t.rejections_429,
            t.gave_up_429,
            t.abandoned_at_deadline,
            t.dropped_arrivals,
            t.lost,
            t.failover_retries,
            t.mismatched,
            t.mixed_up,
            t.server_errors(),
            t.errors_by_status,
            self.client_cpu_s
                .map(|c| format!("{c:.1} s"))
                .unwrap_or_else(|| "unknown".into()),
        ));
        if self.passed {
            out.push_str("\n**PASS**: every request got exactly one well-formed answer matching it; no 5xx.\n");
        } else {
            out.push_str(&format!("\n**FAIL**: {}\n", self.failures.join("; ")));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_follow_the_recorded_values() {
        let mut a = EndpointAcc::default();
        let t = ServerTiming {
            queue_ms: Some(1.0),
            inference_ms: Some(2.0),
            total_ms: Some(4.0),
        };
        for ms in 1..=100u64 {
            a.record_ok(Duration::from_millis(ms), Duration::from_millis(2 * ms), &t);
        }
        let p = Percentiles::of(&a.latency);
        assert!((p.p50 - 50.0).abs() < 0.1, "{p:?}");
        assert!((p.p99 - 99.0).abs() < 0.1, "{p:?}");
        assert!((p.max - 100.0).abs() < 0.1, "{p:?}");
        let e = Percentiles::of(&a.e2e);
        assert!((e.p50 - 100.0).abs() < 0.2, "{e:?}");
        let mut b = EndpointAcc::default();
        b.merge(&a);
        b.merge(&a);
        let r = EndpointReport::new("inpaint", &b, Duration::from_secs(2));
        assert_eq!(r.ok, 200);
        assert!((r.throughput_rps - 100.0).abs() < 1e-9);
        assert_eq!(r.server_total_ms, Some(4.0));
        assert_eq!(Percentiles::of(&histogram()).p99, 0.0);
    }

    #[test]
    fn a_tally_fails_on_5xx_loss_mismatch_and_bad_accounting() {
        let mut t = Tally {
            issued: 10,
            ok: 8,
            gave_up_429: 1,
            abandoned_at_deadline: 1,
            ..Tally::default()
        };
        assert!(t.accounted());
        assert!(t.failures().is_empty(), "{:?}", t.failures());
        let mut u = t.clone();
        u.issued += 1;
        u.errors_by_status.insert(503, 1);
        assert_eq!(u.server_errors(), 1);
        assert_eq!(u.failures().len(), 1, "{:?}", u.failures());
        let mut v = t.clone();
        v.issued += 1;
        assert!(!v.accounted());
        assert!(!v.failures().is_empty());
        t.merge(&u);
        assert_eq!(t.issued, 21);
        assert_eq!(t.errors_by_status.get(&503), Some(&1));
        let w = Tally {
            issued: 2,
            lost: 1,
            mixed_up: 1,
            ..Tally::default()
        };
        assert_eq!(w.failures().len(), 3, "{:?}", w.failures());
    }
}
