//! The one worker pool: threads pinned to cores that take jobs from a shared counter.
//!
//! Renders and benchmarks both split their work into many small jobs (tiles) of uneven cost, so
//! each worker takes the next job index when it is done with one (dynamic load balancing with a
//! single atomic counter), and every worker is pinned to its own core (round robin when there are
//! more workers than cores) so that its caches stay warm. Each worker keeps its own state (a
//! tracer, scratch buffers) from job to job.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// The most workers a pool runs; more are clamped to this.
pub const MAX_THREADS: usize = 256;

/// The cores this process may run on (`std::thread::available_parallelism`), or 1 when the
/// system does not say: the default worker count.
pub fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// Runs jobs `0..jobs` on `threads` pinned workers (at least one, at most one per job and
/// [`MAX_THREADS`]). Each worker makes its state with `init(worker index)`, which never leaves its
/// thread, and runs `job(&mut state, job index)` until no job is left or `job` returns `None` (the
/// worker stops: cancellation). Returns the result of each job by job index (`None` for jobs not
/// run), or the error of a thread that could not be started (the workers already running stop
/// after their current job).
pub fn run_pinned<S, R, I, J>(threads: usize, jobs: usize, init: I, job: J) -> std::io::Result<Vec<Option<R>>>
where
    R: Send,
    I: Fn(usize) -> S + Sync,
    J: Fn(&mut S, usize) -> Option<R> + Sync,
{
    let threads = threads.clamp(1, jobs.clamp(1, MAX_THREADS));
    let next = AtomicUsize::new(0);
    let failed = AtomicBool::new(false);
    let cores = core_affinity::get_core_ids().unwrap_or_default();
    let worker = |index: usize| {
        if let Some(&core) = cores.get(index % cores.len().max(1)) {
            core_affinity::set_for_current(core);
        }
        let mut state = init(index);
        let mut done = Vec::new();
        loop {
            if failed.load(Ordering::Relaxed) {
                break;
            }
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
    let (finished, spawn_error) = std::thread::scope(|s| {
        let mut handles = Vec::with_capacity(threads);
        let mut spawn_error = None;
        for i in 0..threads {
            let worker = &worker;
            match std::thread::Builder::new()
                .name(format!("rt-worker-{i}"))
                .spawn_scoped(s, move || worker(i))
            {
                Ok(h) => handles.push(h),
                Err(e) => {
                    failed.store(true, Ordering::Relaxed);
                    spawn_error = Some(e);
                    break;
                }
            }
        }
        let finished: Vec<Vec<(usize, R)>> =
            handles.into_iter().map(|h| h.join().unwrap_or_else(|e| std::panic::resume_unwind(e))).collect();
        (finished, spawn_error)
    });
    if let Some(e) = spawn_error {
        return Err(e);
    }
    let mut results: Vec<Option<R>> = (0..jobs).map(|_| None).collect();
    for (j, r) in finished.into_iter().flatten() {
        results[j] = Some(r);
    }
    Ok(results)
}

#[cfg(test)]
mod tests {
    use super::run_pinned;

    #[test]
    fn every_job_runs_once_and_results_come_back_in_job_order() {
        let workers = std::sync::atomic::AtomicUsize::new(0);
        let init = |_| workers.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let results = run_pinned(3, 100, init, |_, j| Some(j * j)).unwrap();
        assert_eq!(workers.into_inner(), 3);
        assert_eq!(results, (0..100).map(|j| Some(j * j)).collect::<Vec<_>>());
    }

    #[test]
    fn a_worker_that_returns_none_stops() {
        let results = run_pinned(1, 10, |_| (), |_, j| (j < 4).then_some(j)).unwrap();
        assert_eq!(results.iter().flatten().count(), 4);
    }
}
