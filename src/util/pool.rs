//! The one worker pool: threads pinned to cores that take jobs from a shared counter.
//!
//! Renders and benchmarks both split their work into many small jobs (tiles) of uneven cost, so
//! each worker takes the next job index when it is done with one (dynamic load balancing with a
//! single atomic counter), and every worker is pinned to its own core (round robin when there are
//! more workers than cores) so that its caches stay warm. Each worker keeps its own state (a
//! tracer, scratch buffers) from job to job.

use std::sync::atomic::{AtomicUsize, Ordering};

/// Runs jobs `0..jobs` on `threads` pinned workers (at least one, at most one per job). Each worker
/// makes its state with `init(worker index)`, which never leaves its thread, and runs
/// `job(&mut state, job index)` until no job is left or `job` returns `None` (the worker stops:
/// cancellation). Returns the result of each job by job index (`None` for jobs not run).
pub fn run_pinned<S, R, I, J>(threads: usize, jobs: usize, init: I, job: J) -> Vec<Option<R>>
where
    R: Send,
    I: Fn(usize) -> S + Sync,
    J: Fn(&mut S, usize) -> Option<R> + Sync,
{
    let threads = threads.clamp(1, jobs.max(1));
    let next = AtomicUsize::new(0);
    let cores = core_affinity::get_core_ids().unwrap_or_default();
    let worker = |index: usize| {
        if let Some(&core) = cores.get(index % cores.len().max(1)) {
            core_affinity::set_for_current(core);
        }
        let mut state = init(index);
        let mut done = Vec::new();
        loop {
            let j = next.fetch_add(1, Ordering::Relaxed);
            if j >= jobs {
                break;
            }
            match job(&mut state, j) {
                Some(r) => done.push((j, r)),
                None => break,
            }
        }
        done
    };
    let finished: Vec<Vec<(usize, R)>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads).map(|i| s.spawn(move || worker(i))).collect();
        handles.into_iter().map(|h| h.join().unwrap_or_else(|e| std::panic::resume_unwind(e))).collect()
    });
    let mut results: Vec<Option<R>> = (0..jobs).map(|_| None).collect();
    for (j, r) in finished.into_iter().flatten() {
        results[j] = Some(r);
    }
    results
}

#[cfg(test)]
mod tests {
    use super::run_pinned;

    #[test]
    fn every_job_runs_once_and_results_come_back_in_job_order() {
        let workers = std::sync::atomic::AtomicUsize::new(0);
        let init = |_| workers.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let results = run_pinned(3, 100, init, |_, j| Some(j * j));
        assert_eq!(workers.into_inner(), 3);
        assert_eq!(results, (0..100).map(|j| Some(j * j)).collect::<Vec<_>>());
    }

    #[test]
    fn a_worker_that_returns_none_stops() {
        let results = run_pinned(1, 10, |_| (), |_, j| (j < 4).then_some(j));
        assert_eq!(results.iter().flatten().count(), 4);
    }
}
