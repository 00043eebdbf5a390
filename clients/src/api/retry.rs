//! The polite retry loop every caller needs: the server refuses at once with 429 and
//! `Retry-After` instead of queueing without bound.

use std::time::{Duration, Instant};

use rand::Rng;
use reqwest::header::HeaderMap;

use super::ClientError;

/// Reads `Retry-After` in its seconds form; the HTTP-date form is ignored (the server never
/// sends it), which falls back to plain exponential backoff.
pub fn parse_retry_after(headers: &HeaderMap) -> Option<Duration> {
    let v = headers.get(reqwest::header::RETRY_AFTER)?.to_str().ok()?;
    let secs: f64 = v.trim().parse().ok()?;
    (secs.is_finite() && secs >= 0.0).then(|| Duration::from_secs_f64(secs.min(3600.0)))
}

/// How to retry refused requests: bounded attempts, never earlier than the server's
/// `Retry-After`, plus a random share of an exponentially growing window so that a fleet of
/// refused agents does not come back in lockstep and get refused together again.
#[derive(Debug, Clone, PartialEq)]
pub struct RetryPolicy {
    /// Attempts in total, the first included; at least 1.
    pub max_attempts: u32,
    /// Jitter window of the first retry; doubles per retry.
    pub base_delay: Duration,
    /// Cap on the jitter window.
    pub max_delay: Duration,
    /// Also retry 503 (warming up / shutting down); off by default, since a load test counts 503
    /// as a server failure.
    pub retry_unavailable: bool,
    /// Also retry what a replica's failure looks like through a load balancer: no answer at all
    /// (reset, refused), 502, 503, and a 504 that is not the server's own deadline (no API
    /// error shape). Every request of the API is a pure function of its body, so sending it
    /// again, to whichever replica the balancer picks, cannot do anything twice. Off by
    /// default: against one server these are failures a load test must count.
    pub retry_failover: bool,
}

impl Default for RetryPolicy {
    fn default() -> Self {
        RetryPolicy {
            max_attempts: 8,
            base_delay: Duration::from_millis(100),
            max_delay: Duration::from_secs(4),
            retry_unavailable: false,
            retry_failover: false,
        }
    }
}

impl RetryPolicy {
    pub fn should_retry(&self, e: &ClientError) -> bool {
        match e.status() {
            Some(429) => true,
            Some(503) => self.retry_unavailable || self.retry_failover,
            Some(502) => self.retry_failover,
            Some(504) => self.retry_failover && e.error_type().is_none(),
            None => self.retry_failover && e.is_transport(),
            _ => false,
        }
    }

    /// Wait before retry number `retry` (0 = the first retry): `Retry-After` (or nothing) plus a
    /// uniform draw from `[0, min(max_delay, base_delay * 2^retry))`.
    pub fn delay(&self, retry: u32, retry_after: Option<Duration>, rng: &mut impl Rng) -> Duration {
        let window = self
            .base_delay
            .saturating_mul(1u32.checked_shl(retry.min(31)).unwrap_or(u32::MAX))
            .min(self.max_delay);
        let jitter = window.mul_f64(rng.random::<f64>());
        retry_after.unwrap_or(Duration::ZERO) + jitter
    }
}

/// One try of a retried call.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Attempt {
    /// HTTP status, `None` when no answer came back.
    pub status: Option<u16>,
    /// Send to full body (or error).
    pub latency: Duration,
}

/// The outcome of [`with_retry`]: the last result and every try.
#[derive(Debug)]
pub struct Retried<T> {
    pub result: Result<T, ClientError>,
    pub attempts: Vec<Attempt>,
    /// Total time slept between tries.
    pub backoff: Duration,
    /// True when a retry was skipped because it would have started after `deadline`.
    pub gave_up_at_deadline: bool,
}

impl<T> Retried<T> {
    /// Refusals (429) among the tries.
    pub fn rejections(&self) -> usize {
        self.attempts
            .iter()
            .filter(|a| a.status == Some(429))
            .count()
    }

    /// Tries before the last that failed for another reason than a 429: what
    /// [`RetryPolicy::retry_failover`] sent again.
    pub fn failover_retries(&self) -> usize {
        let before_last = self.attempts.len().saturating_sub(1);
        self.attempts[..before_last]
            .iter()
            .filter(|a| a.status != Some(429))
            .count()
    }
}

/// Calls `call` until it succeeds, fails for a reason the policy does not retry, runs out of
/// attempts, or (with `deadline`) would have to start its next try after the deadline.
pub async fn with_retry<T, F, Fut>(
    policy: &RetryPolicy,
    rng: &mut impl Rng,
    deadline: Option<Instant>,
    mut call: F,
) -> Retried<T>
where
    F: FnMut() -> Fut,
    Fut: std::future::Future<Output = Result<T, ClientError>>,
{
    let mut attempts = Vec::new();
    let mut backoff = Duration::ZERO;
    let max = policy.max_attempts.max(1);
    loop {
        let start = Instant::now();
        let result = call().await;
        let latency = start.elapsed();
        let status = match &result {
            Ok(_) | Err(ClientError::BadReply { .. }) => Some(200),
            Err(e) => e.status(),
        };
        attempts.push(Attempt { status, latency });
        let retry = match &result {
            Err(e) if policy.should_retry(e) && (attempts.len() as u32) < max => {
                policy.delay(attempts.len() as u32 - 1, e.retry_after(), rng)
            }
            _ => {
                return Retried {
                    result,
                    attempts,
                    backoff,
                    gave_up_at_deadline: false,
                }
            }
        };
        if deadline.is_some_and(|d| Instant::now() + retry > d) {
            return Retried {
                result,
                attempts,
                backoff,
                gave_up_at_deadline: true,
            };
        }
        tokio::time::sleep(retry).await;
        backoff += retry;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::api::ErrorKind;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use std::sync::atomic::{AtomicU32, Ordering};

    fn overloaded(retry_after: Option<Duration>) -> ClientError {
        ClientError::Status {
            path: "/v1/inpaint".into(),
            status: 429,
            error: "busy".into(),
            error_type: Some(ErrorKind::Overloaded),
            retry_after,
        }
    }

    #[test]
    fn retry_after_seconds_are_parsed_and_dates_ignored() {
        let mut h = HeaderMap::new();
        assert_eq!(parse_retry_after(&h), None);
        h.insert(reqwest::header::RETRY_AFTER, "2".parse().unwrap());
        assert_eq!(parse_retry_after(&h), Some(Duration::from_secs(2)));
        h.insert(
            reqwest::header::RETRY_AFTER,
            "Wed, 21 Oct 2015 07:28:00 GMT".parse().unwrap(),
        );
        assert_eq!(parse_retry_after(&h), None);
        h.insert(reqwest::header::RETRY_AFTER, "-1".parse().unwrap());
        assert_eq!(parse_retry_after(&h), None);
    }

    #[test]
    fn backoff_never_precedes_retry_after_grows_and_is_capped() {
        let p = RetryPolicy {
            max_attempts: 10,
            base_delay: Duration::from_millis(100),
            max_delay: Duration::from_millis(800),
            retry_unavailable: false,
            retry_failover: false,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let ra = Duration::from_secs(1);
        let mut max_seen = [Duration::ZERO; 6];
        for _ in 0..500 {
            for (retry, seen) in max_seen.iter_mut().enumerate() {
                let d = p.delay(retry as u32, Some(ra), &mut rng);
                assert!(d >= ra, "retry {retry}: {d:?} is before Retry-After");
                let window = Duration::from_millis((100u64 << retry).min(800));
                assert!(d < ra + window, "retry {retry}: {d:?} beyond its window");
                *seen = (*seen).max(d - ra);
            }
        }
        // The windows really grow: the largest jitter of retry 3 exceeds retry 0's window.
        assert!(max_seen[3] > Duration::from_millis(100));
        // Deterministic for a seed.
        let a = p.delay(2, None, &mut ChaCha8Rng::seed_from_u64(1));
        let b = p.delay(2, None, &mut ChaCha8Rng::seed_from_u64(1));
        assert_eq!(a, b);
        // Huge retry numbers do not overflow.
        assert!(p.delay(1000, None, &mut rng) < Duration::from_millis(800));
    }

    #[test]
    fn only_429_and_optionally_503_are_retried() {
        let p = RetryPolicy::default();
        assert!(p.should_retry(&overloaded(None)));
        let unavailable = ClientError::Status {
            path: "/".into(),
            status: 503,
            error: "x".into(),
            error_type: Some(ErrorKind::NotReady),
            retry_after: None,
        };
        assert!(!p.should_retry(&unavailable));
        let p2 = RetryPolicy {
            retry_unavailable: true,
            ..p.clone()
        };
        assert!(p2.should_retry(&unavailable));
        let bad = ClientError::BadReply {
            path: "/".into(),
            detail: "x".into(),
        };
        assert!(!p.should_retry(&bad));
    }

    #[test]
    fn failover_retries_what_a_dying_replica_causes_and_nothing_the_server_decided() {
        let status = |status: u16, error_type: Option<ErrorKind>| ClientError::Status {
            path: "/v1/inpaint".into(),
            status,
            error: "x".into(),
            error_type,
            retry_after: None,
        };
        let proxy_502 = status(502, None);
        let proxy_504 = status(504, None);
        let lb_503 = status(503, None);
        let deadline_504 = status(504, Some(ErrorKind::Timeout));
        let invalid = status(422, Some(ErrorKind::Validation));
        let internal = status(500, Some(ErrorKind::Internal));
        let off = RetryPolicy::default();
        let on = RetryPolicy {
            retry_failover: true,
            ..RetryPolicy::default()
        };
        for e in [&proxy_502, &proxy_504, &lb_503] {
            assert!(!off.should_retry(e), "{e} retried without failover");
            assert!(on.should_retry(e), "{e} not retried with failover");
        }
        for e in [&deadline_504, &invalid, &internal] {
            assert!(!on.should_retry(e), "{e} retried");
        }
    }

    #[tokio::test]
    async fn with_retry_retries_429_until_success_and_bounds_attempts() {
        let policy = RetryPolicy {
            max_attempts: 4,
            base_delay: Duration::from_millis(1),
            max_delay: Duration::from_millis(2),
            retry_unavailable: false,
            retry_failover: false,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let calls = AtomicU32::new(0);
        let r = with_retry(&policy, &mut rng, None, || {
            let n = calls.fetch_add(1, Ordering::SeqCst);
            async move {
                if n < 2 {
                    Err(overloaded(Some(Duration::from_millis(5))))
                } else {
                    Ok(n)
                }
            }
        })
        .await;
        assert_eq!(r.attempts.len(), 3);
        assert_eq!(r.rejections(), 2);
        assert_eq!(r.result.unwrap(), 2);
        assert!(r.backoff >= Duration::from_millis(10), "{:?}", r.backoff);

        calls.store(0, Ordering::SeqCst);
        let r = with_retry(&policy, &mut rng, None, || {
            calls.fetch_add(1, Ordering::SeqCst);
            async { Err::<(), _>(overloaded(None)) }
        })
        .await;
        assert!(r.result.unwrap_err().is_overloaded());
        assert_eq!(calls.load(Ordering::SeqCst), 4);
        assert!(!r.gave_up_at_deadline);
    }

    #[tokio::test]
    async fn with_retry_stops_before_a_deadline_it_cannot_meet() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let deadline = Instant::now() + Duration::from_millis(50);
        let r = with_retry(
            &RetryPolicy::default(),
            &mut rng,
            Some(deadline),
            || async { Err::<(), _>(overloaded(Some(Duration::from_secs(1)))) },
        )
        .await;
        assert_eq!(r.attempts.len(), 1);
        assert!(r.gave_up_at_deadline);
        assert_eq!(r.backoff, Duration::ZERO);
    }
}
