//! Access logging that scales with traffic: one DEBUG line per request (target
//! `mapmae::access`, so `MAPMAE_LOG=info,mapmae::access=debug` turns them on alone) and one INFO
//! summary per window. At a hundred answers a second, a line per request at INFO is tens of
//! megabytes an hour that say less than the summary and `/metrics` do.

use axum::http::Response;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tower_http::trace::OnResponse;

/// The answers of one window, by status class, and their latencies.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct Window {
    pub requests: u64,
    pub ok: u64,
    pub client_errors: u64,
    pub overloaded: u64,
    pub server_errors: u64,
    pub latency_total: Duration,
    pub latency_max: Duration,
}

impl Window {
    fn record(&mut self, status: u16, latency: Duration) {
        self.requests += 1;
        match status {
            429 => self.overloaded += 1,
            500.. => self.server_errors += 1,
            400.. => self.client_errors += 1,
            _ => self.ok += 1,
        }
        self.latency_total += latency;
        self.latency_max = self.latency_max.max(latency);
    }

    fn mean_ms(&self) -> f64 {
        match self.requests {
            0 => 0.0,
            n => self.latency_total.as_secs_f64() * 1e3 / n as f64,
        }
    }
}

/// Counts answers between summaries; shared by every request and the summary task.
#[derive(Debug, Default)]
pub struct AccessSummary {
    window: Mutex<Window>,
}

impl AccessSummary {
    pub fn record(&self, status: u16, latency: Duration) {
        self.lock().record(status, latency);
    }

    /// The window so far, and a new one started.
    pub fn take(&self) -> Window {
        std::mem::take(&mut *self.lock())
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Window> {
        // Counting never panics while holding the lock, so a poisoned one is still consistent.
        self.window.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Logs the window at INFO and starts a new one; an idle window logs nothing, so an idle
    /// replica stays quiet.
    pub fn log(&self, window_s: u64) {
        let w = self.take();
        if w.requests == 0 {
            return;
        }
        tracing::info!(
            target: "mapmae::access",
            window_s,
            requests = w.requests,
            ok = w.ok,
            client_errors = w.client_errors,
            overloaded = w.overloaded,
            server_errors = w.server_errors,
            mean_ms = (w.mean_ms() * 10.0).round() / 10.0,
            max_ms = w.latency_max.as_millis() as u64,
            "requests answered"
        );
    }

    /// Logs a summary every `every` until the returned task is aborted.
    pub fn spawn_summaries(self: Arc<Self>, every: Duration) -> tokio::task::JoinHandle<()> {
        tokio::spawn(async move {
            let mut tick = tokio::time::interval(every);
            tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
            tick.tick().await;
            loop {
                tick.tick().await;
                self.log(every.as_secs());
            }
        })
    }
}

/// The trace layer's response hook: counts the answer and writes its DEBUG line, inside the
/// request's span (method, path, request id).
#[derive(Debug, Clone)]
pub struct AccessLog(pub Arc<AccessSummary>);

impl<B> OnResponse<B> for AccessLog {
    fn on_response(self, response: &Response<B>, latency: Duration, _span: &tracing::Span) {
        let status = response.status().as_u16();
        self.0.record(status, latency);
        tracing::debug!(
            target: "mapmae::access",
            status,
            latency_ms = (latency.as_secs_f64() * 1e4).round() / 10.0,
            "answered"
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn answers_are_counted_by_class_and_a_take_starts_a_new_window() {
        let s = AccessSummary::default();
        for (status, ms) in [(200, 10), (200, 30), (422, 1), (429, 2), (503, 5), (500, 7)] {
            s.record(status, Duration::from_millis(ms));
        }
        let w = s.take();
        assert_eq!(
            (
                w.requests,
                w.ok,
                w.client_errors,
                w.overloaded,
                w.server_errors
            ),
            (6, 2, 1, 1, 2)
        );
        assert_eq!(w.latency_max, Duration::from_millis(30));
        assert!((w.mean_ms() - 55.0 / 6.0).abs() < 1e-9);
        assert_eq!(s.take(), Window::default());
    }
}
