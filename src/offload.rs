//! Where a request's CPU-bound steps run.
//!
//! Decoding, framing, pasting back, labelling, planning and encoding all grow with the map,
//! and a map may have 16 Mpx. The server runs its connections on as many runtime threads as
//! there are cores, so a step that ran on one of them would hold every other connection it
//! carries, `/health` included, until it ends: a probe that times out gets the server
//! restarted while it works.

use tokio::runtime::{Handle, RuntimeFlavor};

/// Runs `f` on the calling thread after the runtime has handed the thread's other tasks to
/// another worker. Unlike a blocking-pool task, `f` may borrow the request's data; the task
/// that calls it waits for it, as it would have anyway. On a single-threaded runtime (tests,
/// embedders) there is no other worker to hand to, and outside a runtime nothing to hand, so
/// `f` simply runs.
pub(crate) fn cpu_bound<T>(f: impl FnOnce() -> T) -> T {
    match Handle::try_current().map(|h| h.runtime_flavor()) {
        Ok(RuntimeFlavor::MultiThread) => tokio::task::block_in_place(f),
        _ => f(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::mpsc;
    use std::time::Duration;

    /// While one task is inside `cpu_bound` on a 1-worker runtime, another task still runs:
    /// `f` waits for a message only that other task sends. Without the hand-off the other task
    /// could not run until the wait gave up, and the message would not arrive.
    #[test]
    fn other_tasks_run_while_a_task_is_cpu_bound() {
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .enable_all()
            .build()
            .unwrap();
        let (tx, rx) = mpsc::channel::<u32>();
        let (entered, is_in) = tokio::sync::oneshot::channel();
        let got = rt.block_on(async move {
            let busy = tokio::spawn(async move {
                cpu_bound(move || {
                    let _ = entered.send(());
                    rx.recv_timeout(Duration::from_secs(20)).ok()
                })
            });
            // The other task is spawned only once the busy one holds the only worker.
            is_in.await.unwrap();
            let other = tokio::spawn(async move { tx.send(7).is_ok() });
            assert!(other.await.unwrap(), "the other task could not send");
            busy.await.unwrap()
        });
        assert_eq!(
            got,
            Some(7),
            "the other task did not run while one was cpu-bound"
        );
    }

    #[test]
    fn runs_inline_on_a_current_thread_runtime_and_outside_one() {
        assert_eq!(cpu_bound(|| 3), 3);
        let rt = tokio::runtime::Builder::new_current_thread()
            .build()
            .unwrap();
        assert_eq!(rt.block_on(async { cpu_bound(|| 4) }), 4);
    }
}
