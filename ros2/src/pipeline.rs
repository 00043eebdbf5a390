//! Newest map wins. SLAM publishes about once a second and a large map can take longer than that
//! to predict, so maps wait in a slot of one: a map that arrives while another waits replaces it
//! (the older one is dropped and counted, never predicted), and a prediction that has started is
//! finished and published. Memory is bounded by one waiting map and one in work, whatever the
//! publisher does.
//!
//! While the service is unavailable the node retries with doubling waits, and a newer map
//! replaces the one being retried. It publishes only answers to the map whose header they carry,
//! so nothing old is ever sent out again as if it were new.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Mutex, RwLock};
use std::time::{Duration, Instant};

use tokio::sync::Notify;

use crate::msg::OccupancyGrid;
use crate::predict::{PredictError, Prediction, Predictor};
use crate::settings::Settings;

/// A map as it arrived.
#[derive(Debug, Clone)]
pub struct Incoming {
    pub map: OccupancyGrid,
    pub received: Instant,
}

/// A slot of one: putting replaces, taking waits.
pub struct Latest<T> {
    slot: Mutex<Option<T>>,
    ready: Notify,
}

impl<T> Default for Latest<T> {
    fn default() -> Self {
        Latest {
            slot: Mutex::new(None),
            ready: Notify::new(),
        }
    }
}

impl<T> Latest<T> {
    /// Puts `item` in and returns the item it replaced, which nobody had taken.
    pub fn put(&self, item: T) -> Option<T> {
        let old = self
            .slot
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .replace(item);
        self.ready.notify_one();
        old
    }

    pub fn try_take(&self) -> Option<T> {
        self.slot.lock().unwrap_or_else(|p| p.into_inner()).take()
    }

    /// Waits for an item. `notify_one` keeps a permit when nobody waits, so a put between the
    /// check and the wait is not missed.
    pub async fn take(&self) -> T {
        loop {
            if let Some(item) = self.try_take() {
                return item;
            }
            self.ready.notified().await;
        }
    }
}

/// What happened to the maps, for the logs and the tests.
#[derive(Debug, Default)]
pub struct Stats {
    pub received: AtomicU64,
    /// Refused on arrival (malformed).
    pub malformed: AtomicU64,
    /// Replaced by a newer map before their prediction started.
    pub dropped: AtomicU64,
    /// Refused by the predictor (over its limits, or otherwise unreadable to it).
    pub refused: AtomicU64,
    /// Predicted too late for `max_age`.
    pub stale: AtomicU64,
    pub published: AtomicU64,
    /// Attempts that found the service unavailable.
    pub retries: AtomicU64,
}

impl Stats {
    pub fn count(counter: &AtomicU64) -> u64 {
        counter.fetch_add(1, Ordering::Relaxed) + 1
    }

    pub fn get(counter: &AtomicU64) -> u64 {
        counter.load(Ordering::Relaxed)
    }
}

/// Takes a map that arrived: checks what can be checked without the service and puts it in the
/// slot, logging what it refused or displaced. Never fails: a bad message is only logged.
pub fn accept(latest: &Latest<Incoming>, stats: &Stats, map: OccupancyGrid) {
    Stats::count(&stats.received);
    let stamp = map.header.stamp;
    if let Err(why) = map.check(u64::MAX) {
        let n = Stats::count(&stats.malformed);
        tracing::warn!(%stamp, %why, malformed = n, "map skipped");
        return;
    }
    let incoming = Incoming {
        map,
        received: Instant::now(),
    };
    if let Some(old) = latest.put(incoming) {
        let n = Stats::count(&stats.dropped);
        tracing::info!(
            dropped_stamp = %old.map.header.stamp, newer_stamp = %stamp, dropped = n,
            "map dropped unpredicted: a newer one arrived first"
        );
    }
}

/// The prediction side of the worker, so tests can stand in for the service.
#[allow(async_fn_in_trait)]
pub trait Predict {
    async fn predict(
        &mut self,
        map: &OccupancyGrid,
        s: &Settings,
    ) -> Result<Prediction, PredictError>;
}

impl Predict for Predictor {
    async fn predict(
        &mut self,
        map: &OccupancyGrid,
        s: &Settings,
    ) -> Result<Prediction, PredictError> {
        Predictor::predict(self, map, s).await
    }
}

/// Where answers go: the two topics, and the node's clock.
pub trait Output {
    fn publish(&mut self, job: &Incoming, p: &Prediction) -> Result<(), String>;
    /// The node's time in nanoseconds (ROS time, simulated under `use_sim_time`).
    fn now_nanos(&self) -> i64;
}

/// First wait after the service was found unavailable; it doubles up to `retry_max_delay`.
pub const FIRST_RETRY: Duration = Duration::from_millis(200);

fn settings_now(settings: &RwLock<Settings>) -> Settings {
    settings.read().unwrap_or_else(|p| p.into_inner()).clone()
}

/// Waits until `until`, letting a newer map replace `job` meanwhile.
async fn wait_taking_newer(
    until: tokio::time::Instant,
    job: &mut Incoming,
    latest: &Latest<Incoming>,
    stats: &Stats,
) {
    loop {
        tokio::select! {
            _ = tokio::time::sleep_until(until) => return,
            newer = latest.take() => {
                let n = Stats::count(&stats.dropped);
                tracing::info!(
                    dropped_stamp = %job.map.header.stamp, newer_stamp = %newer.map.header.stamp,
                    dropped = n, "map dropped unpredicted: a newer one arrived while waiting"
                );
                *job = newer;
            }
        }
    }
}

/// Predicts and publishes maps from `latest`, one at a time, forever.
pub async fn run<P: Predict, O: Output>(
    latest: &Latest<Incoming>,
    settings: &RwLock<Settings>,
    stats: &Stats,
    mut predictor: P,
    mut out: O,
) {
    let mut next_start = tokio::time::Instant::now();
    loop {
        let mut job = latest.take().await;
        // The rate limit: a map arriving before its turn waits, and a newer one replaces it.
        wait_taking_newer(next_start, &mut job, latest, stats).await;
        next_start = tokio::time::Instant::now() + settings_now(settings).min_interval();
        let mut delay = FIRST_RETRY;
        let mut failures = 0u32;
        loop {
            let s = settings_now(settings);
            match predictor.predict(&job.map, &s).await {
                Ok(p) => {
                    if failures > 0 {
                        tracing::info!(failures, "service available again");
                    }
                    let age = out.now_nanos() - job.map.header.stamp.as_nanos();
                    if !s.max_age.is_zero() && age > s.max_age.as_nanos() as i64 {
                        let n = Stats::count(&stats.stale);
                        tracing::warn!(
                            stamp = %job.map.header.stamp, age_s = age as f64 / 1e9, stale = n,
                            "prediction not published: the map is older than max_age"
                        );
                        break;
                    }
                    match out.publish(&job, &p) {
                        Ok(()) => {
                            let n = Stats::count(&stats.published);
                            tracing::info!(
                                stamp = %job.map.header.stamp,
                                width = job.map.info.width, height = job.map.info.height,
                                latency_ms = job.received.elapsed().as_secs_f64() * 1e3,
                                service_ms = p.service_time.as_secs_f64() * 1e3,
                                uncertainty = p.uncertainty.is_some(), published = n,
                                "prediction published"
                            );
                        }
                        Err(why) => tracing::error!(%why, "publishing failed"),
                    }
                    break;
                }
                Err(PredictError::Refused(why)) => {
                    let n = Stats::count(&stats.refused);
                    tracing::warn!(
                        stamp = %job.map.header.stamp, %why, refused = n, "map skipped"
                    );
                    break;
                }
                Err(PredictError::Unavailable(why)) => {
                    failures += 1;
                    Stats::count(&stats.retries);
                    tracing::warn!(
                        stamp = %job.map.header.stamp, %why, retry_in_s = delay.as_secs_f64(),
                        failures, "service unavailable; retrying (nothing is published meanwhile)"
                    );
                    let until = tokio::time::Instant::now() + delay;
                    wait_taking_newer(until, &mut job, latest, stats).await;
                    delay = (delay * 2).min(s.retry_max_delay.max(FIRST_RETRY));
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::{Header, MapMetaData, Time};
    use std::sync::Arc;
    use tokio::sync::mpsc;

    fn map(sec: i32) -> OccupancyGrid {
        OccupancyGrid {
            header: Header {
                stamp: Time { sec, nanosec: 0 },
                frame_id: "map".into(),
            },
            info: MapMetaData {
                resolution: 0.05,
                width: 2,
                height: 1,
                ..Default::default()
            },
            data: vec![0, -1],
        }
    }

    /// A service the test drives: each call reports the map's stamp and waits for the answer
    /// the test sends.
    struct Scripted {
        calls: mpsc::UnboundedSender<i32>,
        answers: mpsc::UnboundedReceiver<Result<(), PredictError>>,
    }

    impl Predict for Scripted {
        async fn predict(
            &mut self,
            m: &OccupancyGrid,
            _: &Settings,
        ) -> Result<Prediction, PredictError> {
            self.calls.send(m.header.stamp.sec).unwrap();
            self.answers.recv().await.unwrap()?;
            Ok(Prediction {
                predicted: vec![0, 100],
                uncertainty: Some(vec![0, 40]),
                service_time: Duration::ZERO,
            })
        }
    }

    struct Recorded {
        published: mpsc::UnboundedSender<(i32, Vec<i8>)>,
        now_sec: i64,
    }

    impl Output for Recorded {
        fn publish(&mut self, job: &Incoming, p: &Prediction) -> Result<(), String> {
            self.published
                .send((job.map.header.stamp.sec, p.predicted.clone()))
                .unwrap();
            Ok(())
        }
        fn now_nanos(&self) -> i64 {
            self.now_sec * 1_000_000_000
        }
    }

    struct Harness {
        latest: Arc<Latest<Incoming>>,
        stats: Arc<Stats>,
        calls: mpsc::UnboundedReceiver<i32>,
        answer: mpsc::UnboundedSender<Result<(), PredictError>>,
        published: mpsc::UnboundedReceiver<(i32, Vec<i8>)>,
    }

    fn start(settings: Settings, now_sec: i64) -> Harness {
        let latest = Arc::new(Latest::default());
        let stats = Arc::new(Stats::default());
        let (calls_tx, calls) = mpsc::unbounded_channel();
        let (answer, answers) = mpsc::unbounded_channel();
        let (pub_tx, published) = mpsc::unbounded_channel();
        let (l, st) = (latest.clone(), stats.clone());
        tokio::spawn(async move {
            let settings = RwLock::new(settings);
            run(
                &l,
                &settings,
                &st,
                Scripted {
                    calls: calls_tx,
                    answers,
                },
                Recorded {
                    published: pub_tx,
                    now_sec,
                },
            )
            .await
        });
        Harness {
            latest,
            stats,
            calls,
            answer,
            published,
        }
    }

    #[tokio::test]
    async fn a_map_in_work_finishes_and_the_newest_waiting_one_goes_next() {
        let mut h = start(Settings::default(), 0);
        accept(&h.latest, &h.stats, map(1));
        assert_eq!(h.calls.recv().await, Some(1));
        // While map 1 is predicted, maps 2 and 3 arrive: 2 is dropped, never predicted.
        accept(&h.latest, &h.stats, map(2));
        accept(&h.latest, &h.stats, map(3));
        h.answer.send(Ok(())).unwrap();
        assert_eq!(h.published.recv().await.unwrap().0, 1);
        assert_eq!(h.calls.recv().await, Some(3));
        h.answer.send(Ok(())).unwrap();
        assert_eq!(h.published.recv().await.unwrap(), (3, vec![0, 100]));
        assert_eq!(Stats::get(&h.stats.dropped), 1);
        assert_eq!(Stats::get(&h.stats.published), 2);
        assert_eq!(Stats::get(&h.stats.received), 3);
    }

    #[tokio::test]
    async fn an_unavailable_service_is_retried_with_the_newest_map_and_nothing_old_is_published() {
        let s = Settings {
            retry_max_delay: Duration::from_millis(300),
            ..Settings::default()
        };
        let mut h = start(s, 0);
        let t0 = tokio::time::Instant::now();
        accept(&h.latest, &h.stats, map(1));
        for _ in 0..4 {
            assert_eq!(h.calls.recv().await, Some(1));
            h.answer
                .send(Err(PredictError::Unavailable("down".into())))
                .unwrap();
        }
        assert_eq!(h.calls.recv().await, Some(1));
        // Waits double from 0.2 s and are capped: 0.2 + 0.3 + 0.3 + 0.3 before the fifth try.
        assert!(
            t0.elapsed() >= Duration::from_millis(1100),
            "{:?}",
            t0.elapsed()
        );
        h.answer
            .send(Err(PredictError::Unavailable("down".into())))
            .unwrap();
        // A newer map arrives while the worker waits: it replaces the one being retried.
        accept(&h.latest, &h.stats, map(2));
        assert_eq!(h.calls.recv().await, Some(2));
        assert!(
            h.published.try_recv().is_err(),
            "published while unavailable"
        );
        h.answer.send(Ok(())).unwrap();
        assert_eq!(h.published.recv().await.unwrap().0, 2);
        assert_eq!(Stats::get(&h.stats.retries), 5);
        assert_eq!(Stats::get(&h.stats.dropped), 1);
        // Map 1 is never published, then or later.
        tokio::time::sleep(Duration::from_millis(500)).await;
        assert!(h.published.try_recv().is_err());
    }

    #[tokio::test]
    async fn refused_and_malformed_maps_are_skipped_and_the_node_goes_on() {
        let mut h = start(Settings::default(), 0);
        let mut bad = map(1);
        bad.data.push(0);
        accept(&h.latest, &h.stats, bad);
        assert_eq!(Stats::get(&h.stats.malformed), 1);
        accept(&h.latest, &h.stats, map(2));
        assert_eq!(h.calls.recv().await, Some(2));
        h.answer
            .send(Err(PredictError::Refused("too big".into())))
            .unwrap();
        accept(&h.latest, &h.stats, map(3));
        assert_eq!(h.calls.recv().await, Some(3));
        h.answer.send(Ok(())).unwrap();
        assert_eq!(h.published.recv().await.unwrap().0, 3);
        assert_eq!(Stats::get(&h.stats.refused), 1);
    }

    #[tokio::test]
    async fn the_rate_limit_spaces_predictions_and_keeps_only_the_newest() {
        let s = Settings {
            rate: 10.0,
            ..Settings::default()
        };
        let mut h = start(s, 0);
        accept(&h.latest, &h.stats, map(1));
        assert_eq!(h.calls.recv().await, Some(1));
        h.answer.send(Ok(())).unwrap();
        h.published.recv().await.unwrap();
        let t0 = tokio::time::Instant::now();
        accept(&h.latest, &h.stats, map(2));
        accept(&h.latest, &h.stats, map(3));
        assert_eq!(h.calls.recv().await, Some(3));
        // The second start waits out 0.1 s from the first, and takes the newest map.
        assert!(
            t0.elapsed() >= Duration::from_millis(90),
            "{:?}",
            t0.elapsed()
        );
        assert_eq!(Stats::get(&h.stats.dropped), 1);
    }

    #[tokio::test]
    async fn a_prediction_older_than_max_age_is_not_published() {
        let s = Settings {
            max_age: Duration::from_secs(5),
            ..Settings::default()
        };
        // The node's clock reads 100 s: map 90 is 10 s old, map 97 is 3 s old.
        let mut h = start(s, 100);
        accept(&h.latest, &h.stats, map(90));
        assert_eq!(h.calls.recv().await, Some(90));
        h.answer.send(Ok(())).unwrap();
        accept(&h.latest, &h.stats, map(97));
        assert_eq!(h.calls.recv().await, Some(97));
        h.answer.send(Ok(())).unwrap();
        assert_eq!(h.published.recv().await.unwrap().0, 97);
        assert_eq!(Stats::get(&h.stats.stale), 1);
    }
}
