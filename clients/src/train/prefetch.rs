//! Batches made ahead of the step on a thread of their own, so drawing maps, masks, targets
//! and the nearest-known prior overlaps the forward and backward instead of preceding them.
//! A batch is a pure function of its step number, so making it early changes nothing: the
//! consumer asks for step k and gets exactly what `make(k)` returns, in order.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{sync_channel, Receiver};
use std::sync::Arc;
use std::thread::JoinHandle;

use super::error::{Result, TrainError};

type Made<T> = (u64, Result<T>);

pub struct Prefetch<T> {
    rx: Receiver<Made<T>>,
    next: u64,
    stop: Arc<AtomicBool>,
    worker: Option<JoinHandle<()>>,
}

impl<T: Send + 'static> Prefetch<T> {
    /// Starts making `make(first)`, `make(first + 1)`, ... keeping at most `depth` ready.
    pub fn start<F>(first: u64, depth: usize, make: F) -> Self
    where
        F: Fn(u64) -> Result<T> + Send + 'static,
    {
        let (tx, rx) = sync_channel::<Made<T>>(depth.max(1));
        let stop = Arc::new(AtomicBool::new(false));
        let halt = stop.clone();
        let worker = std::thread::Builder::new()
            .name("batch-prefetch".into())
            .spawn(move || {
                let mut step = first;
                while !halt.load(Ordering::Relaxed) {
                    let made = make(step);
                    let failed = made.is_err();
                    // A closed channel means the consumer is gone: stop.
                    if tx.send((step, made)).is_err() || failed {
                        return;
                    }
                    step += 1;
                }
            })
            .expect("spawning the prefetch thread");
        Prefetch {
            rx,
            next: first,
            stop,
            worker: Some(worker),
        }
    }

    /// The batch of `step`, which must be the step after the last one taken.
    pub fn take(&mut self, step: u64) -> Result<T> {
        if step != self.next {
            return Err(TrainError::Invalid(format!(
                "prefetch: asked for step {step}, the next made is {}",
                self.next
            )));
        }
        let (made, batch) = self.rx.recv().map_err(|_| {
            TrainError::Data("the batch-making thread stopped (it panicked)".into())
        })?;
        debug_assert_eq!(made, step);
        self.next += 1;
        batch
    }

    /// The next step this prefetch will hand out.
    pub fn next_step(&self) -> u64 {
        self.next
    }
}

impl<T> Drop for Prefetch<T> {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        // Unblocks a worker waiting to send: with the receiver gone its send fails.
        let (_, dead) = sync_channel::<Made<T>>(0);
        drop(std::mem::replace(&mut self.rx, dead));
        if let Some(w) = self.worker.take() {
            let _ = w.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn batches_arrive_in_step_order_and_errors_pass_through() {
        let mut p = Prefetch::start(5, 2, |s| {
            if s == 8 {
                Err(TrainError::Data("bad map".into()))
            } else {
                Ok(s * 10)
            }
        });
        assert_eq!(p.take(5).unwrap(), 50);
        assert!(p.take(7).is_err(), "out of order");
        assert_eq!(p.take(6).unwrap(), 60);
        assert_eq!(p.take(7).unwrap(), 70);
        assert!(matches!(p.take(8), Err(TrainError::Data(_))));
    }

    #[test]
    fn dropping_stops_a_worker_that_is_waiting_to_send() {
        let p = Prefetch::start(0, 1, Ok::<u64, TrainError>);
        std::thread::sleep(std::time::Duration::from_millis(20));
        drop(p); // joins: would hang if the worker stayed blocked on a full channel
    }
}
