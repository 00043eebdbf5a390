//! The Prometheus recorder. Installed once per process (tests build many apps in one process),
//! with every series described and zeroed at start so `/metrics` is never empty.

use metrics_exporter_prometheus::{Matcher, PrometheusBuilder, PrometheusHandle};
use std::sync::OnceLock;

static HANDLE: OnceLock<PrometheusHandle> = OnceLock::new();

const ENDPOINTS: [&str; 5] = ["inpaint", "uncertainty", "occupancy", "navigate", "explore"];

pub fn handle() -> PrometheusHandle {
    HANDLE
        .get_or_init(|| {
            let buckets = [
                0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0,
            ];
            let handle = PrometheusBuilder::new()
                .set_buckets_for_metric(Matcher::Suffix("_seconds".into()), &buckets)
                .and_then(|b| {
                    b.set_buckets_for_metric(
                        Matcher::Full("mapmae_batch_size".into()),
                        &[1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0],
                    )
                })
                .map(|b| b.install_recorder())
                .expect("valid bucket configuration");
            let handle = match handle {
                Ok(h) => h,
                // Another recorder is installed (an embedding application): build a private one.
                Err(_) => PrometheusBuilder::new().build_recorder().handle(),
            };
            describe();
            handle
        })
        .clone()
}

fn describe() {
    use metrics::{describe_counter, describe_gauge, describe_histogram, Unit};
    describe_counter!(
        "mapmae_requests_total",
        "Requests by endpoint and HTTP status"
    );
    describe_histogram!(
        "mapmae_request_duration_seconds",
        Unit::Seconds,
        "Total request time"
    );
    describe_histogram!(
        "mapmae_queue_duration_seconds",
        Unit::Seconds,
        "Time waiting for the model"
    );
    describe_histogram!(
        "mapmae_inference_duration_seconds",
        Unit::Seconds,
        "Forward time per batch"
    );
    describe_histogram!("mapmae_batch_size", "Maps per forward");
    describe_gauge!("mapmae_queue_size", "Jobs waiting for the model");
    describe_gauge!(
        "mapmae_admitted_requests",
        "Requests admitted to the model (jobs waiting or computing)"
    );
    describe_counter!(
        "mapmae_engine_rejected_total",
        "Requests refused because --queue-depth requests were admitted"
    );
    describe_counter!(
        "mapmae_engine_dropped_total",
        "Queued jobs withdrawn by their caller"
    );
    metrics::gauge!("mapmae_queue_size").set(0.0);
    metrics::gauge!("mapmae_admitted_requests").set(0.0);
    metrics::counter!("mapmae_engine_rejected_total").absolute(0);
    metrics::counter!("mapmae_engine_dropped_total").absolute(0);
    for e in ENDPOINTS {
        metrics::counter!("mapmae_requests_total", "endpoint" => e, "status" => "200").absolute(0);
    }
}
