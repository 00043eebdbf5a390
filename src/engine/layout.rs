//! How the engine spends the CPU: how many forwards run at once (workers) and how many threads
//! each forward splits over.
//!
//! Why by model size: a small model's GEMMs (128 wide for the default maps model) are too small
//! to split well, so a second thread in the same forward mostly waits at barriers, while a
//! second forward on its own core does full work; on the default model 2 single-threaded
//! forwards at once served more requests per second than one forward over both cores at 1 and
//! 8 clients (the README's serving section has the runs). A ViT-L-sized forward is long and
//! its GEMMs split well, and two of them at once would double the activation memory and each
//! take twice as long, so big models get one worker on every core.

/// Models with fewer parameters than this run one single-threaded forward per core; larger
/// ones run one forward over every core. Between the default maps model (1.3 M) and ViT-B
/// (112 M): the small ones are where thread barriers cost more than they save.
pub const ONE_THREAD_BELOW_PARAMETERS: usize = 20_000_000;

/// Workers x threads per worker.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    pub workers: usize,
    pub threads: usize,
}

impl Layout {
    /// The layout for a model of `parameters` (None: a built-in baseline, whose "forward" is
    /// a cheap single-threaded fill) on `cores` cores, unless the caller fixed `workers` or
    /// `threads`; a fixed one of the two keeps the other filling the cores.
    pub fn choose(
        parameters: Option<usize>,
        cores: usize,
        workers: Option<usize>,
        threads: Option<usize>,
    ) -> Layout {
        let cores = cores.max(1);
        let small = parameters.is_none_or(|p| p < ONE_THREAD_BELOW_PARAMETERS);
        let (w, t) = match (workers, threads) {
            (Some(w), Some(t)) => (w, t),
            (Some(w), None) => (w, (cores / w.max(1)).max(1)),
            (None, Some(t)) => ((cores / t.max(1)).max(1), t),
            (None, None) if small => (cores, 1),
            (None, None) => (1, cores),
        };
        Layout {
            workers: w.max(1),
            threads: t.max(1),
        }
    }

    /// The cores this process may use (its CPU affinity and cgroup quota, as the standard
    /// library reads them).
    pub fn available_cores() -> usize {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn small_models_get_one_single_threaded_worker_per_core_and_big_ones_one_worker() {
        let small = Some(1_300_000);
        let large = Some(330_000_000);
        assert_eq!(
            Layout::choose(small, 2, None, None),
            Layout {
                workers: 2,
                threads: 1
            }
        );
        assert_eq!(
            Layout::choose(None, 4, None, None),
            Layout {
                workers: 4,
                threads: 1
            }
        );
        assert_eq!(
            Layout::choose(large, 2, None, None),
            Layout {
                workers: 1,
                threads: 2
            }
        );
        assert_eq!(
            Layout::choose(Some(ONE_THREAD_BELOW_PARAMETERS), 8, None, None).workers,
            1
        );
    }

    #[test]
    fn a_fixed_count_is_kept_and_the_other_fills_the_cores() {
        let l = |w, t| Layout::choose(Some(1_000), 8, w, t);
        assert_eq!(
            l(Some(2), None),
            Layout {
                workers: 2,
                threads: 4
            }
        );
        assert_eq!(
            l(None, Some(8)),
            Layout {
                workers: 1,
                threads: 8
            }
        );
        assert_eq!(
            l(Some(3), Some(5)),
            Layout {
                workers: 3,
                threads: 5
            }
        );
        assert_eq!(
            l(Some(16), None),
            Layout {
                workers: 16,
                threads: 1
            }
        );
        assert_eq!(
            Layout::choose(None, 0, None, None),
            Layout {
                workers: 1,
                threads: 1
            }
        );
    }
}
