use crate::predictor::{MapPredictor, PredictInput};
use std::collections::VecDeque;
use std::panic::AssertUnwindSafe;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::oneshot;

/// Sizing of the engine; every field has a CLI flag in the server.
#[derive(Debug, Clone)]
pub struct EngineConfig {
    /// Worker threads sharing the one loaded model: how many forwards run at once.
    pub workers: usize,
    /// Threads each worker's forward may use: its own rayon pool, so workers never compete
    /// for one pool's queue. [`Layout::choose`](super::Layout::choose) picks workers x threads
    /// by model size.
    pub threads: usize,
    /// Most samples (maps) in one forward.
    pub max_batch: usize,
    /// Most requests admitted to the model at once (their jobs waiting or computing); one more
    /// is refused with `Overloaded`. Requests, not jobs: a request is admitted whole, so one
    /// that needs several jobs (the noise samples split over the workers, the tiles of a large
    /// map, a plan's prediction and its uncertainty) is never refused halfway.
    pub queue_depth: usize,
    /// Most a job waits, from its arrival, for others to join its batch while a worker is
    /// idle; zero takes whatever is queued at once. It only matters at low load: under load
    /// jobs pile up behind busy workers and batches fill by themselves.
    pub batch_wait: Duration,
}

impl Default for EngineConfig {
    fn default() -> Self {
        EngineConfig {
            workers: 1,
            threads: 1,
            max_batch: 16,
            queue_depth: 256,
            batch_wait: Duration::ZERO,
        }
    }
}

#[derive(Debug, Clone, thiserror::Error, PartialEq)]
pub enum EngineError {
    #[error("the inference queue is full ({depth} requests admitted); retry shortly")]
    Overloaded { depth: usize },
    #[error("the server is shutting down")]
    ShuttingDown,
    #[error("a job of {samples} samples exceeds the batch limit of {max}")]
    TooLarge { samples: usize, max: usize },
    #[error("prediction failed: {0}")]
    Predict(String),
    #[error("internal error in the inference worker")]
    Internal,
}

/// The answer to one job, with where its time went.
#[derive(Debug, Clone)]
pub struct JobResult {
    pub outputs: Vec<Vec<f32>>,
    pub queue_time: Duration,
    pub inference_time: Duration,
    /// Samples in the forward this job ran in (its own and others').
    pub batch_samples: usize,
}

struct Entry {
    inputs: Vec<PredictInput>,
    tx: oneshot::Sender<Result<JobResult, EngineError>>,
    enqueued: Instant,
}

struct State {
    queue: VecDeque<Entry>,
    closed: bool,
    /// Live [`Admission`]s: what `queue_depth` bounds.
    admitted: usize,
    /// Workers waiting for work: a worker leaves them their share of what is queued.
    idle: usize,
}

struct Inner {
    predictor: Arc<dyn MapPredictor>,
    cfg: EngineConfig,
    state: Mutex<State>,
    wake: Condvar,
    ready: AtomicBool,
}

/// Cloneable handle to the engine.
#[derive(Clone)]
pub struct Engine {
    inner: Arc<Inner>,
    workers: Arc<Mutex<Vec<std::thread::JoinHandle<()>>>>,
}

impl Engine {
    /// Starts the worker threads. The engine reports not ready until [`Engine::warm_up`] ran.
    pub fn start(predictor: Arc<dyn MapPredictor>, cfg: EngineConfig) -> Engine {
        let cfg = EngineConfig {
            workers: cfg.workers.max(1),
            threads: cfg.threads.max(1),
            max_batch: cfg.max_batch.max(1),
            queue_depth: cfg.queue_depth.max(1),
            batch_wait: cfg.batch_wait,
        };
        let inner = Arc::new(Inner {
            predictor,
            cfg: cfg.clone(),
            state: Mutex::new(State {
                queue: VecDeque::new(),
                closed: false,
                admitted: 0,
                idle: 0,
            }),
            wake: Condvar::new(),
            ready: AtomicBool::new(false),
        });
        let handles = (0..cfg.workers)
            .map(|i| {
                let inner = inner.clone();
                std::thread::Builder::new()
                    .name(format!("mapmae-worker-{i}"))
                    .spawn(move || worker(inner))
                    .expect("spawning a worker thread at start-up")
            })
            .collect();
        Engine {
            inner,
            workers: Arc::new(Mutex::new(handles)),
        }
    }

    pub fn predictor(&self) -> &Arc<dyn MapPredictor> {
        &self.inner.predictor
    }

    pub fn config(&self) -> &EngineConfig {
        &self.inner.cfg
    }

    /// Runs one full-size forward of a blank map so the first request pays no one-off costs,
    /// then marks the engine ready (the `/health` probe).
    pub async fn warm_up(&self) -> Result<Duration, EngineError> {
        let size = self.inner.predictor.image_size();
        let patches = (size / self.inner.predictor.patch_size()).pow(2);
        let input = PredictInput {
            pixels: vec![0.5; 3 * size * size],
            visible: (0..patches).collect(),
            known: vec![true; size * size],
        };
        let t = Instant::now();
        self.submit(vec![input]).await?;
        self.inner.ready.store(true, Ordering::SeqCst);
        Ok(t.elapsed())
    }

    /// Turns the readiness probe off (a load balancer stops sending) while still accepting
    /// jobs from requests already in flight; `close` then stops admission.
    pub fn mark_draining(&self) {
        self.inner.ready.store(false, Ordering::SeqCst);
    }

    pub fn is_ready(&self) -> bool {
        self.inner.ready.load(Ordering::SeqCst) && !self.lock().closed
    }

    pub fn queue_len(&self) -> usize {
        self.lock().queue.len()
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, State> {
        // A worker never panics while holding the lock (predictions run outside it), so a
        // poisoned lock still holds a consistent queue.
        self.inner.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Admits one request to the model, or refuses it at once when `queue_depth` requests are
    /// already admitted or the engine is shutting down. Every job the request then submits
    /// through the [`Admission`] is queued without another check, until it is dropped.
    pub fn admit(&self) -> Result<Admission, EngineError> {
        let mut st = self.lock();
        if st.closed {
            return Err(EngineError::ShuttingDown);
        }
        if st.admitted >= self.inner.cfg.queue_depth {
            metrics::counter!("mapmae_engine_rejected_total").increment(1);
            return Err(EngineError::Overloaded {
                depth: self.inner.cfg.queue_depth,
            });
        }
        st.admitted += 1;
        metrics::gauge!("mapmae_admitted_requests").increment(1.0);
        Ok(Admission {
            engine: self.clone(),
        })
    }

    /// A request of one job: admits it, queues the job and waits for its answer. Dropping the
    /// returned future withdraws the job.
    pub async fn submit(&self, inputs: Vec<PredictInput>) -> Result<JobResult, EngineError> {
        self.admit()?.submit(inputs).await
    }

    /// Stops admitting; queued jobs, and those admitted requests still submit, still run.
    /// `join` waits for the workers to finish them.
    pub fn close(&self) {
        self.lock().closed = true;
        self.inner.wake.notify_all();
    }

    /// Closes and waits until every admitted request is over and every queued job answered.
    pub fn join(&self) {
        self.close();
        let handles: Vec<_> =
            std::mem::take(&mut *self.workers.lock().unwrap_or_else(|p| p.into_inner()));
        for h in handles {
            let _ = h.join();
        }
    }
}

/// One request's place in the engine, from its first job to its last answer. Its jobs are
/// queued unconditionally (only [`Engine::admit`] refuses), so a request admitted under load
/// gets all of its forwards, and the workers keep running after [`Engine::close`] until every
/// admission is dropped.
pub struct Admission {
    engine: Engine,
}

impl Admission {
    pub fn engine(&self) -> &Engine {
        &self.engine
    }

    /// Queues one job of the admitted request and waits for its answer. Dropping the returned
    /// future withdraws the job.
    pub async fn submit(&self, inputs: Vec<PredictInput>) -> Result<JobResult, EngineError> {
        let inner = &self.engine.inner;
        if inputs.len() > inner.cfg.max_batch {
            return Err(EngineError::TooLarge {
                samples: inputs.len(),
                max: inner.cfg.max_batch,
            });
        }
        let (tx, rx) = oneshot::channel();
        self.engine.lock().queue.push_back(Entry {
            inputs,
            tx,
            enqueued: Instant::now(),
        });
        metrics::gauge!("mapmae_queue_size").increment(1.0);
        // Every worker re-checks: an idle one may take the job, and one holding a batch open
        // for `batch_wait` may now have enough to start.
        inner.wake.notify_all();
        rx.await.map_err(|_| EngineError::Internal)?
    }
}

impl Drop for Admission {
    fn drop(&mut self) {
        let mut st = self.engine.lock();
        st.admitted = st.admitted.saturating_sub(1);
        drop(st);
        metrics::gauge!("mapmae_admitted_requests").decrement(1.0);
        // A closed engine's workers wait for the last admission before they stop.
        self.engine.inner.wake.notify_all();
    }
}

/// Takes the next batch: whole jobs in FIFO order while their samples fit `max_batch`,
/// skipping (and counting) jobs whose caller is gone. While the batch is not full it stays
/// open until its oldest job has waited `batch_wait`. None once closed, drained, and no
/// admitted request can submit more.
fn next_batch(inner: &Inner) -> Option<Vec<Entry>> {
    let mut st = inner.state.lock().unwrap_or_else(|p| p.into_inner());
    loop {
        drop_withdrawn(&mut st.queue);
        let Some(oldest) = st.queue.front().map(|e| e.enqueued) else {
            if st.closed && st.admitted == 0 {
                return None;
            }
            st.idle += 1;
            st = inner.wake.wait(st).unwrap_or_else(|p| p.into_inner());
            st.idle -= 1;
            continue;
        };
        let deadline = oldest + inner.cfg.batch_wait;
        let now = Instant::now();
        let queued = queued_samples(&st.queue);
        if st.closed || now >= deadline || queued >= inner.cfg.max_batch {
            // With other workers idle, take only a fair share: a request of several jobs
            // (the noise uncertainty's) then runs on every idle core instead of in one
            // worker's batch. Under load no worker is idle and batches fill as before.
            let share = queued.div_ceil(st.idle + 1).min(inner.cfg.max_batch);
            let batch = take_batch(&mut st.queue, share);
            if !st.queue.is_empty() && st.idle > 0 {
                inner.wake.notify_all();
            }
            return Some(batch);
        }
        st.idle += 1;
        st = inner
            .wake
            .wait_timeout(st, deadline - now)
            .unwrap_or_else(|p| p.into_inner())
            .0;
        st.idle -= 1;
    }
}

/// Removes queued jobs whose caller went away, so they cost no forward.
fn drop_withdrawn(queue: &mut VecDeque<Entry>) {
    let before = queue.len();
    queue.retain(|e| !e.tx.is_closed());
    let dropped = before - queue.len();
    if dropped > 0 {
        metrics::gauge!("mapmae_queue_size").decrement(dropped as f64);
        metrics::counter!("mapmae_engine_dropped_total").increment(dropped as u64);
    }
}

fn queued_samples(queue: &VecDeque<Entry>) -> usize {
    queue.iter().map(|e| e.inputs.len()).sum()
}

/// Whole jobs from the front while their samples fit `max_batch` (a first job always fits:
/// `submit` refuses larger ones).
fn take_batch(queue: &mut VecDeque<Entry>, max_batch: usize) -> Vec<Entry> {
    let mut batch: Vec<Entry> = Vec::new();
    let mut samples = 0;
    while let Some(front) = queue.front() {
        if !batch.is_empty() && samples + front.inputs.len() > max_batch {
            break;
        }
        let e = queue.pop_front().expect("front exists");
        metrics::gauge!("mapmae_queue_size").decrement(1.0);
        samples += e.inputs.len();
        batch.push(e);
    }
    batch
}

/// The worker's own pool of `threads` threads, so the parallel parts of its forwards stay on
/// threads no other worker uses. (Not `use_current_thread`: that leaks the pool, and an engine
/// stopped in a test must take its threads with it.)
fn worker_pool(threads: usize) -> Option<rayon::ThreadPool> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|i| format!("mapmae-forward-{i}"))
        .build();
    match pool {
        Ok(p) => Some(p),
        Err(e) => {
            tracing::warn!(error = %e, "no per-worker thread pool; forwards use the global one");
            None
        }
    }
}

fn worker(inner: Arc<Inner>) {
    let pool = worker_pool(inner.cfg.threads);
    while let Some(mut batch) = next_batch(&inner) {
        let started = Instant::now();
        let counts: Vec<usize> = batch.iter().map(|e| e.inputs.len()).collect();
        let inputs: Vec<PredictInput> = batch
            .iter_mut()
            .flat_map(|e| std::mem::take(&mut e.inputs))
            .collect();
        let samples = inputs.len();
        let forward = || inner.predictor.predict(&inputs);
        let result = std::panic::catch_unwind(AssertUnwindSafe(|| match &pool {
            Some(p) => p.install(forward),
            None => forward(),
        }));
        let inference_time = started.elapsed();
        metrics::histogram!("mapmae_batch_size").record(samples as f64);
        metrics::histogram!("mapmae_inference_duration_seconds")
            .record(inference_time.as_secs_f64());
        match result {
            Ok(Ok(outputs)) if outputs.len() == samples => {
                let mut outputs = outputs.into_iter();
                for (e, n) in batch.into_iter().zip(counts) {
                    let mine: Vec<Vec<f32>> = outputs.by_ref().take(n).collect();
                    let _ = e.tx.send(Ok(JobResult {
                        outputs: mine,
                        queue_time: started.saturating_duration_since(e.enqueued),
                        inference_time,
                        batch_samples: samples,
                    }));
                }
            }
            Ok(Ok(_)) => fail_all(batch, EngineError::Internal),
            Ok(Err(err)) => {
                tracing::warn!(error = %err, "prediction failed");
                fail_all(batch, EngineError::Predict(err.to_string()));
            }
            Err(_) => {
                tracing::error!("the predictor panicked; the batch is answered with 500");
                fail_all(batch, EngineError::Internal);
            }
        }
    }
}

fn fail_all(batch: Vec<Entry>, err: EngineError) {
    for e in batch {
        let _ = e.tx.send(Err(err.clone()));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::predictor::{PredictError, PredictInput};
    use std::sync::atomic::AtomicUsize;

    /// Echoes its input after a delay and records batch sizes; panics on a marked input.
    struct Slow {
        delay: Duration,
        batches: Mutex<Vec<usize>>,
        calls: AtomicUsize,
        /// The size of the rayon pool each forward ran in.
        pools: Mutex<Vec<usize>>,
    }

    impl MapPredictor for Slow {
        fn id(&self) -> &str {
            "slow-echo"
        }
        fn image_size(&self) -> usize {
            2
        }
        fn patch_size(&self) -> usize {
            1
        }
        fn is_learned(&self) -> bool {
            false
        }
        fn predict(&self, batch: &[PredictInput]) -> Result<Vec<Vec<f32>>, PredictError> {
            self.calls.fetch_add(1, Ordering::SeqCst);
            self.batches.lock().unwrap().push(batch.len());
            self.pools
                .lock()
                .unwrap()
                .push(rayon::current_num_threads());
            std::thread::sleep(self.delay);
            if batch.iter().any(|b| b.pixels[0] < 0.0) {
                panic!("marked input");
            }
            Ok(batch.iter().map(|b| b.pixels.clone()).collect())
        }
    }

    fn input(v: f32) -> PredictInput {
        PredictInput {
            pixels: vec![v; 12],
            visible: vec![0],
            known: vec![true; 4],
        }
    }

    fn slow(ms: u64) -> Arc<Slow> {
        Arc::new(Slow {
            delay: Duration::from_millis(ms),
            batches: Mutex::new(vec![]),
            calls: AtomicUsize::new(0),
            pools: Mutex::new(vec![]),
        })
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn concurrent_jobs_batch_and_each_gets_its_own_answer() {
        let p = slow(30);
        let engine = Engine::start(
            p.clone(),
            EngineConfig {
                workers: 1,
                max_batch: 8,
                queue_depth: 100,
                ..EngineConfig::default()
            },
        );
        let mut handles = Vec::new();
        for i in 0..20 {
            let e = engine.clone();
            handles.push(tokio::spawn(async move {
                (i, e.submit(vec![input(i as f32)]).await)
            }));
        }
        for h in handles {
            let (i, r) = h.await.unwrap();
            let r = r.unwrap();
            assert_eq!(
                r.outputs,
                vec![vec![i as f32; 12]],
                "job {i} got someone else's answer"
            );
        }
        let batches = p.batches.lock().unwrap().clone();
        assert_eq!(batches.iter().sum::<usize>(), 20);
        assert!(
            batches.iter().any(|&b| b > 1),
            "no batching happened: {batches:?}"
        );
        assert!(batches.iter().all(|&b| b <= 8));
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_full_queue_refuses_at_once_and_admitted_jobs_finish() {
        let p = slow(100);
        let engine = Engine::start(
            p,
            EngineConfig {
                workers: 1,
                max_batch: 1,
                queue_depth: 2,
                ..EngineConfig::default()
            },
        );
        let mut handles = Vec::new();
        for i in 0..8 {
            let e = engine.clone();
            handles.push(tokio::spawn(async move {
                e.submit(vec![input(i as f32)]).await
            }));
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        let mut ok = 0;
        let mut overloaded = 0;
        for h in handles {
            match h.await.unwrap() {
                Ok(_) => ok += 1,
                Err(EngineError::Overloaded { depth: 2 }) => overloaded += 1,
                Err(e) => panic!("unexpected {e}"),
            }
        }
        assert!(overloaded >= 4, "only {overloaded} refused");
        assert_eq!(ok + overloaded, 8);
        assert!(ok >= 2);
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn withdrawn_jobs_leave_the_queue_without_a_forward() {
        let p = slow(150);
        let engine = Engine::start(
            p.clone(),
            EngineConfig {
                workers: 1,
                max_batch: 1,
                queue_depth: 10,
                ..EngineConfig::default()
            },
        );
        let e = engine.clone();
        let first = tokio::spawn(async move { e.submit(vec![input(1.0)]).await });
        tokio::time::sleep(Duration::from_millis(20)).await;
        // Give up on the second after 10 ms, while the first still runs.
        let r =
            tokio::time::timeout(Duration::from_millis(10), engine.submit(vec![input(2.0)])).await;
        assert!(r.is_err());
        first.await.unwrap().unwrap();
        let third = engine.submit(vec![input(3.0)]).await.unwrap();
        assert_eq!(third.outputs[0][0], 3.0);
        assert_eq!(
            p.calls.load(Ordering::SeqCst),
            2,
            "the withdrawn job was computed"
        );
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_panicking_predictor_answers_internal_and_the_engine_keeps_serving() {
        let p = slow(1);
        let engine = Engine::start(p, EngineConfig::default());
        assert_eq!(
            engine.submit(vec![input(-1.0)]).await.unwrap_err(),
            EngineError::Internal
        );
        assert!(engine.submit(vec![input(4.0)]).await.is_ok());
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn close_refuses_new_jobs_but_drains_queued_ones() {
        let p = slow(50);
        let engine = Engine::start(
            p,
            EngineConfig {
                workers: 1,
                max_batch: 1,
                queue_depth: 10,
                ..EngineConfig::default()
            },
        );
        let mut handles = Vec::new();
        for i in 0..3 {
            let e = engine.clone();
            handles.push(tokio::spawn(async move {
                e.submit(vec![input(i as f32)]).await
            }));
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
        engine.close();
        assert_eq!(
            engine.submit(vec![input(9.0)]).await.unwrap_err(),
            EngineError::ShuttingDown
        );
        for h in handles {
            assert!(h.await.unwrap().is_ok());
        }
        let e2 = engine.clone();
        tokio::task::spawn_blocking(move || e2.join())
            .await
            .unwrap();
        assert!(!engine.is_ready());
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn uncertainty_sized_jobs_stay_whole_and_oversized_ones_are_refused() {
        let p = slow(5);
        let engine = Engine::start(
            p.clone(),
            EngineConfig {
                workers: 1,
                max_batch: 4,
                queue_depth: 10,
                ..EngineConfig::default()
            },
        );
        let r = engine
            .submit((0..4).map(|i| input(i as f32)).collect())
            .await
            .unwrap();
        assert_eq!(r.outputs.len(), 4);
        assert_eq!(r.batch_samples, 4);
        assert!(matches!(
            engine
                .submit((0..5).map(|i| input(i as f32)).collect())
                .await,
            Err(EngineError::TooLarge { samples: 5, max: 4 })
        ));
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn an_admitted_request_is_never_refused_halfway_and_others_wait_their_turn() {
        // A slow worker and room for one request: the admitted one queues four jobs at once
        // (more than the depth), all answered; a second request is refused whole meanwhile.
        let p = slow(60);
        let engine = Engine::start(
            p.clone(),
            EngineConfig {
                workers: 1,
                max_batch: 1,
                queue_depth: 1,
                ..EngineConfig::default()
            },
        );
        let admitted = engine.admit().unwrap();
        let jobs =
            futures_util::future::join_all((0..4).map(|i| admitted.submit(vec![input(i as f32)])));
        let refused = async {
            tokio::time::sleep(Duration::from_millis(20)).await;
            engine.submit(vec![input(9.0)]).await
        };
        let (answers, refused) = tokio::join!(jobs, refused);
        for (i, a) in answers.into_iter().enumerate() {
            assert_eq!(a.unwrap().outputs[0][0], i as f32, "job {i}");
        }
        assert_eq!(refused.unwrap_err(), EngineError::Overloaded { depth: 1 });
        assert!(matches!(
            engine.admit(),
            Err(EngineError::Overloaded { .. })
        ));
        drop(admitted);
        assert_eq!(
            engine.submit(vec![input(5.0)]).await.unwrap().outputs[0][0],
            5.0
        );
        assert_eq!(p.calls.load(Ordering::SeqCst), 5, "the refused request ran");
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_closed_engine_finishes_admitted_requests_before_its_workers_stop() {
        let p = slow(20);
        let engine = Engine::start(p, EngineConfig::default());
        let admitted = engine.admit().unwrap();
        engine.close();
        assert_eq!(engine.admit().err(), Some(EngineError::ShuttingDown));
        // Submitted after the close, as a tiled request's second frame would be.
        for i in 0..3 {
            let r = admitted.submit(vec![input(i as f32)]).await.unwrap();
            assert_eq!(r.outputs[0][0], i as f32);
        }
        let e = engine.clone();
        let joined = tokio::task::spawn_blocking(move || e.join());
        tokio::time::sleep(Duration::from_millis(50)).await;
        assert!(
            !joined.is_finished(),
            "the workers stopped under a live admission"
        );
        drop(admitted);
        tokio::time::timeout(Duration::from_secs(5), joined)
            .await
            .expect("workers stop once the last admission is dropped")
            .unwrap();
    }

    fn waiting(wait_ms: u64, max_batch: usize) -> EngineConfig {
        EngineConfig {
            max_batch,
            queue_depth: 100,
            batch_wait: Duration::from_millis(wait_ms),
            ..EngineConfig::default()
        }
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_lone_job_is_held_for_the_batch_wait_and_no_longer() {
        let p = slow(1);
        let engine = Engine::start(p.clone(), waiting(80, 8));
        for _ in 0..3 {
            let t = Instant::now();
            let r = engine.submit(vec![input(1.0)]).await.unwrap();
            let total = t.elapsed();
            assert_eq!(r.batch_samples, 1);
            assert!(
                r.queue_time >= Duration::from_millis(75),
                "not held for the wait: {:?}",
                r.queue_time
            );
            assert!(
                total < Duration::from_millis(80 + 120),
                "held past the wait: {total:?}"
            );
        }
        let engine = Engine::start(p, waiting(0, 8));
        let r = engine.submit(vec![input(1.0)]).await.unwrap();
        assert!(
            r.queue_time < Duration::from_millis(40),
            "a zero wait still held the job {:?}",
            r.queue_time
        );
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn jobs_arriving_within_the_wait_share_one_forward() {
        let p = slow(1);
        let engine = Engine::start(p.clone(), waiting(300, 8));
        let mut handles = Vec::new();
        for i in 0..3 {
            let e = engine.clone();
            handles.push(tokio::spawn(async move {
                e.submit(vec![input(i as f32)]).await
            }));
            tokio::time::sleep(Duration::from_millis(30)).await;
        }
        for (i, h) in handles.into_iter().enumerate() {
            let r = h.await.unwrap().unwrap();
            assert_eq!(
                r.batch_samples, 3,
                "job {i} ran in a forward of {}",
                r.batch_samples
            );
            assert_eq!(r.outputs, vec![vec![i as f32; 12]]);
        }
        assert_eq!(*p.batches.lock().unwrap(), vec![3]);
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_full_batch_starts_without_waiting() {
        let p = slow(1);
        let engine = Engine::start(p.clone(), waiting(5_000, 4));
        let t = Instant::now();
        let r = engine
            .submit((0..4).map(|i| input(i as f32)).collect())
            .await
            .unwrap();
        assert_eq!(r.batch_samples, 4);
        assert!(
            t.elapsed() < Duration::from_millis(1_000),
            "{:?}",
            t.elapsed()
        );
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn workers_run_forwards_side_by_side_each_in_its_own_pool() {
        let p = slow(150);
        let engine = Engine::start(
            p.clone(),
            EngineConfig {
                workers: 2,
                threads: 3,
                max_batch: 1,
                queue_depth: 10,
                ..EngineConfig::default()
            },
        );
        let t = Instant::now();
        let (a, b) = tokio::join!(
            engine.submit(vec![input(1.0)]),
            engine.submit(vec![input(2.0)])
        );
        let elapsed = t.elapsed();
        assert_eq!(a.unwrap().outputs[0][0], 1.0);
        assert_eq!(b.unwrap().outputs[0][0], 2.0);
        assert!(
            elapsed < Duration::from_millis(290),
            "two 150 ms forwards took {elapsed:?}: not side by side"
        );
        assert_eq!(*p.pools.lock().unwrap(), vec![3, 3]);
    }

    /// A request's jobs queued at once go to the idle workers, one each, even though one
    /// batch could hold them all: otherwise the first worker to wake runs both and the other
    /// core waits (the noise uncertainty's copies took twice as long).
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn one_request_s_jobs_are_shared_among_idle_workers() {
        let p = slow(150);
        let engine = Engine::start(
            p.clone(),
            EngineConfig {
                workers: 2,
                threads: 1,
                max_batch: 16,
                queue_depth: 10,
                ..EngineConfig::default()
            },
        );
        // Let both workers reach their wait.
        tokio::time::sleep(Duration::from_millis(50)).await;
        let admitted = engine.admit().unwrap();
        let t = Instant::now();
        let (a, b) = tokio::join!(
            admitted.submit(vec![input(1.0); 4]),
            admitted.submit(vec![input(2.0); 4])
        );
        let elapsed = t.elapsed();
        assert_eq!(a.unwrap().outputs.len(), 4);
        assert_eq!(b.unwrap().outputs.len(), 4);
        assert_eq!(*p.batches.lock().unwrap(), vec![4, 4]);
        assert!(
            elapsed < Duration::from_millis(290),
            "{elapsed:?}: not side by side"
        );
    }
}
