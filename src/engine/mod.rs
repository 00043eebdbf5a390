//! The inference engine: one loaded predictor shared by a pool of worker threads, a bounded
//! queue with admission control, and dynamic batching.
//!
//! Why this shape: a full queue must answer *at once* (the caller gets 429 and a
//! `Retry-After`), never block and never panic; a request whose caller went away (timeout,
//! disconnect) must leave the queue instead of costing a forward; and on a CPU throughput comes
//! from batching what accumulated while the workers were busy, and from spending the cores the
//! way the model's size favours ([`Layout`]: one multi-threaded forward for a big model, one
//! single-threaded forward per core for a small one). The MAE batches maps with *different*
//! visible-patch counts exactly (flattened tokens, see `model::layers`), so any queued jobs can
//! share a forward; a job is never split. Admission is per request, not per job
//! ([`Admission`]): a request that needs several jobs is refused whole or served whole, so under
//! overload a many-job request is refused no more often than a one-job one.

mod layout;
mod queue;

pub use layout::{Layout, ONE_THREAD_BELOW_PARAMETERS};
pub use queue::{Admission, Engine, EngineConfig, EngineError, JobResult};
