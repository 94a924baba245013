//! The one worker pool: threads pinned to cores that take jobs from a shared counter.
//!
//! Renders and benchmarks both split their work into many small jobs (tiles) of uneven cost, so
//! each worker takes the next run of consecutive jobs when it is done with one (dynamic load
//! balancing with a single atomic counter; the runs shrink towards the end, see `next_run`),
//! queues the run's jobs and runs them in order; a worker that finds the counter at the end
//! takes half of what another has queued and not started (work stealing, Blumofe and Leiserson
//! 1999, on `crossbeam-deque`'s queues), so that a worker whose core is taken from it (a virtual
//! machine's host descheduling its vCPU) holds back only the job it is running. Every worker is
//! pinned to its own core (round robin when there are more workers than cores) so that its
//! caches stay warm. Each worker keeps its own state (a tracer, scratch
//! buffers) from job to job. [`run_pinned_timed`] is the benchmarks' form: it times the jobs
//! alone.

use crossbeam_deque::{Steal, Stealer, Worker};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::time::Instant;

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
    run(threads, jobs, init, job, None)
}

/// [`run_pinned`] timed as a benchmark times: the clock starts once every worker has made its
/// state and stops when the last job ends, so thread start-up, `init` and the join are outside
/// the time. The workers wait for each other spinning rather than asleep: on a machine whose idle
/// cores sleep (a virtual machine's halted vCPUs), waking one takes from 0.05 to over 1 ms, which
/// would be timed as the first jobs' work.
pub fn run_pinned_timed<S, R, I, J>(
    threads: usize,
    jobs: usize,
    init: I,
    job: J,
) -> std::io::Result<(std::time::Duration, Vec<Option<R>>)>
where
    R: Send,
    I: Fn(usize) -> S + Sync,
    J: Fn(&mut S, usize) -> Option<R> + Sync,
{
    let clock = Clock::new(worker_count(threads, jobs));
    let results = run(threads, jobs, init, job, Some(&clock))?;
    Ok((clock.elapsed(), results))
}

fn worker_count(threads: usize, jobs: usize) -> usize {
    threads.clamp(1, jobs.clamp(1, MAX_THREADS))
}

/// The start line and finish of [`run_pinned_timed`]: nanoseconds since `base`.
struct Clock {
    base: Instant,
    workers: usize,
    ready: AtomicUsize,
    start: AtomicU64,
    end: AtomicU64,
}

impl Clock {
    fn new(workers: usize) -> Clock {
        Clock {
            base: Instant::now(),
            workers,
            ready: AtomicUsize::new(0),
            start: AtomicU64::new(0),
            end: AtomicU64::new(0),
        }
    }

    fn now(&self) -> u64 {
        u64::try_from(self.base.elapsed().as_nanos()).unwrap_or(u64::MAX)
    }

    /// Called by each worker once its state is made: the last to arrive starts the clock, the
    /// others spin until it does (or a thread failed to start, and no more will come).
    fn arrive(&self, failed: &AtomicBool) {
        if self.ready.fetch_add(1, Ordering::AcqRel) + 1 == self.workers {
            self.start.store(self.now(), Ordering::Release);
            return;
        }
        let mut spins = 0u32;
        while self.ready.load(Ordering::Acquire) < self.workers && !failed.load(Ordering::Relaxed) {
            spins = spins.wrapping_add(1);
            // More workers than cores: let the ones not yet running have the core.
            if spins % 1024 == 0 {
                std::thread::yield_now();
            } else {
                std::hint::spin_loop();
            }
        }
    }

    /// Called by each worker when it has no job left.
    fn finish(&self) {
        self.end.fetch_max(self.now(), Ordering::AcqRel);
    }

    fn elapsed(&self) -> std::time::Duration {
        let (start, end) = (self.start.load(Ordering::Acquire), self.end.load(Ordering::Acquire));
        std::time::Duration::from_nanos(end.saturating_sub(start))
    }
}

/// Runs of consecutive jobs are at most this long.
pub const MAX_RUN: usize = 16;

/// The next run of consecutive jobs from the shared counter `next`, or `None` when all are
/// taken: a quarter of each worker's share of what is left, from one job to [`MAX_RUN`]
/// (guided self-scheduling, Polychronopoulos and Kuck 1987, with a cap). Neighbouring tiles
/// read the same nodes and triangles, so a worker that takes them in runs finds more of them in
/// its own cache than one that takes every other tile; the runs shrink to single jobs at the
/// end so that the workers still finish together, and the cap bounds what one run can hold of
/// an image whose cost gathers in a few tiles.
fn next_run(next: &AtomicUsize, jobs: usize, workers: usize) -> Option<std::ops::Range<usize>> {
    let mut first = next.load(Ordering::Relaxed);
    loop {
        if first >= jobs {
            return None;
        }
        let len = ((jobs - first) / (4 * workers)).clamp(1, MAX_RUN);
        match next.compare_exchange_weak(first, first + len, Ordering::Relaxed, Ordering::Relaxed) {
            Ok(_) => return Some(first..first + len),
            Err(now) => first = now,
        }
    }
}

/// Worker `me`'s next job: the next of its queue; else the first of a new run from the shared
/// counter `next`, the rest queued; else, once the counter is at the end, half of the jobs
/// another worker has queued and not started (its queue's front half: the jobs it would have
/// run next). `None` when no job is left to start anywhere.
fn next_job(
    queue: &Worker<usize>,
    stealers: &[Stealer<usize>],
    me: usize,
    next: &AtomicUsize,
    jobs: usize,
) -> Option<usize> {
    if let Some(j) = queue.pop() {
        return Some(j);
    }
    if let Some(run) = next_run(next, jobs, stealers.len()) {
        for j in run {
            queue.push(j);
        }
        return queue.pop();
    }
    loop {
        let mut contended = false;
        for k in 1..stealers.len() {
            match stealers[(me + k) % stealers.len()].steal_batch_and_pop(queue) {
                Steal::Success(j) => return Some(j),
                Steal::Retry => contended = true,
                Steal::Empty => {}
            }
        }
        if !contended {
            return None;
        }
    }
}

/// Sets its flag if dropped while its thread unwinds.
struct StopOnPanic<'a>(&'a AtomicBool);

impl Drop for StopOnPanic<'_> {
    fn drop(&mut self) {
        if std::thread::panicking() {
            self.0.store(true, Ordering::Relaxed);
        }
    }
}

fn run<S, R, I, J>(
    threads: usize,
    jobs: usize,
    init: I,
    job: J,
    clock: Option<&Clock>,
) -> std::io::Result<Vec<Option<R>>>
where
    R: Send,
    I: Fn(usize) -> S + Sync,
    J: Fn(&mut S, usize) -> Option<R> + Sync,
{
    let threads = worker_count(threads, jobs);
    let next = AtomicUsize::new(0);
    let failed = AtomicBool::new(false);
    let cores = core_affinity::get_core_ids().unwrap_or_default();
    let queues: Vec<Worker<usize>> = (0..threads).map(|_| Worker::new_fifo()).collect();
    let stealers: Vec<Stealer<usize>> = queues.iter().map(Worker::stealer).collect();
    let worker = |index: usize, queue: Worker<usize>| {
        // A worker that panics stops the others (the panic is raised again at the join), and
        // lets none wait for it at the clock's start line.
        let _stop_on_panic = StopOnPanic(&failed);
        if let Some(&core) = cores.get(index % cores.len().max(1)) {
            core_affinity::set_for_current(core);
        }
        let mut state = init(index);
        if let Some(clock) = clock {
            clock.arrive(&failed);
        }
        let mut done = Vec::new();
        while !failed.load(Ordering::Relaxed) {
            let Some(j) = next_job(&queue, &stealers, index, &next, jobs) else { break };
            match job(&mut state, j) {
                Some(r) => done.push((j, r)),
                None => break,
            }
        }
        if let Some(clock) = clock {
            clock.finish();
        }
        done
    };
    let (finished, spawn_error) = std::thread::scope(|s| {
        let mut handles = Vec::with_capacity(threads);
        let mut spawn_error = None;
        for (i, queue) in queues.into_iter().enumerate() {
            let worker = &worker;
            match std::thread::Builder::new()
                .name(format!("rt-worker-{i}"))
                .spawn_scoped(s, move || worker(i, queue))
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
    fn runs_cover_every_job_once_and_shrink_to_single_jobs() {
        let next = std::sync::atomic::AtomicUsize::new(0);
        let runs: Vec<_> = std::iter::from_fn(|| super::next_run(&next, 1000, 2)).collect();
        assert_eq!(runs[0], 0..super::MAX_RUN, "a quarter of a worker's share, capped");
        assert!(runs.windows(2).all(|w| w[0].end == w[1].start && w[0].len() >= w[1].len()));
        assert_eq!(runs.last().unwrap().end, 1000);
        assert!(runs.iter().rev().take(8).all(|r| r.len() == 1), "{runs:?}");
        let next = std::sync::atomic::AtomicUsize::new(0);
        let runs: Vec<_> = std::iter::from_fn(|| super::next_run(&next, 40, 2)).collect();
        assert_eq!(runs[0], 0..5);
    }

    #[test]
    fn the_timed_pool_leaves_start_up_out_of_the_time() {
        let pause = std::time::Duration::from_millis(300);
        let (time, results) = super::run_pinned_timed(
            2,
            4,
            |_| std::thread::sleep(pause),
            |_, j| {
                std::thread::sleep(std::time::Duration::from_millis(5));
                Some(j)
            },
        )
        .unwrap();
        assert_eq!(results, (0..4).map(Some).collect::<Vec<_>>());
        // Four jobs of 5 ms on two workers (or on one, if the other was late to start).
        assert!(time >= std::time::Duration::from_millis(10), "{time:?}");
        assert!(time < pause, "the workers' 300 ms start-up was timed: {time:?}");
    }

    #[test]
    fn an_idle_worker_takes_the_queued_jobs_of_a_held_up_one() {
        use std::sync::atomic::{AtomicUsize, Ordering};
        // Job 0 does not end until every other job has. The jobs of its run queued behind it
        // (1..8 of 64 on two workers) can then only run if the other worker takes them.
        let jobs = 64;
        let others_done = AtomicUsize::new(0);
        let results = run_pinned(
            2,
            jobs,
            |worker| worker,
            |&mut worker, j| {
                if j == 0 {
                    let start = std::time::Instant::now();
                    while others_done.load(Ordering::Acquire) < jobs - 1 {
                        let waited = start.elapsed();
                        assert!(
                            waited.as_secs() < 10,
                            "{} jobs done in {waited:?}",
                            others_done.load(Ordering::Acquire)
                        );
                        std::thread::sleep(std::time::Duration::from_millis(1));
                    }
                } else {
                    others_done.fetch_add(1, Ordering::Release);
                }
                Some(worker)
            },
        )
        .unwrap();
        let held_up = results[0].expect("job 0 ran");
        assert!(results[1..].iter().all(|&w| w.is_some_and(|w| w != held_up)), "{results:?}");
    }

    #[test]
    fn a_worker_that_returns_none_stops() {
        let results = run_pinned(1, 10, |_| (), |_, j| (j < 4).then_some(j)).unwrap();
        assert_eq!(results.iter().flatten().count(), 4);
    }
}
