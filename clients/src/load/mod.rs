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
mod config;
mod maps;
mod run;
pub mod soak;
pub mod stats;
pub mod verify;

pub use agent::Scenario;
pub use config::{parse_duration, Endpoint, LoadConfig, MapSource, MAX_AGENTS};
pub use maps::load_maps;
pub use run::run;
pub use soak::{soak, SoakConfig, SoakReport};
pub use stats::{EndpointReport, LoadReport, Percentiles, RunSettings, Tally};

use crate::api::ClientError;

#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    #[error("invalid settings: {0}")]
    Config(String),
    #[error("server not usable: {0}")]
    Server(#[from] ClientError),
    #[error("maps: {0}")]
    Maps(String),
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

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::{Duration, Instant};

    /// /proc exists only on Linux; elsewhere the reading is `None` by design.
    #[cfg(target_os = "linux")]
    #[test]
    fn cpu_time_is_readable_and_grows() {
        let a = process_cpu_seconds().expect("/proc/self/stat is readable on Linux");
        let mut x = 0u64;
        let t = Instant::now();
        while t.elapsed() < Duration::from_millis(250) {
            x = x.wrapping_add(std::hint::black_box(1));
        }
        let b = process_cpu_seconds().unwrap();
        assert!(b > a, "{a} -> {b} after a 250 ms busy loop ({x} spins)");
    }
}
