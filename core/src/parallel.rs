//! Independent jobs on several threads with results in job order, and the thread
//! count (`FORMATION_THREADS`): the machinery of `verify`'s sampled claims, U's
//! distinct robot loops, the margin searches, `tune`'s first proofs and sweeps.
//! Results never depend on the thread count.

use std::cell::Cell;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc;

/// The environment variable that sets how many threads the sampled claims of
/// `verify`, U's distinct robot loops, the margin searches, `tune`'s first proofs and
/// the points of a sweep run on: a positive integer (1: serial). Unset or empty: the
/// machine's parallelism. Results never depend on it.
pub const THREADS_ENV: &str = "FORMATION_THREADS";

thread_local! {
    /// The thread count installed by [`with_threads`] on this thread.
    static INSTALLED: Cell<Option<usize>> = const { Cell::new(None) };
}

/// Parses a thread count as [`THREADS_ENV`] takes it: `Ok(None)` when empty.
pub fn parse_threads(value: &str) -> Result<Option<usize>, String> {
    let v = value.trim();
    if v.is_empty() {
        return Ok(None);
    }
    match v.parse::<usize>() {
        Ok(n) if n >= 1 => Ok(Some(n)),
        _ => Err(format!("{THREADS_ENV} = `{value}`: expected a positive number of threads")),
    }
}

/// The thread count [`THREADS_ENV`] asks for: `Ok(None)` when it is unset or empty,
/// an error message when it is not a positive integer.
pub fn threads_from_env() -> Result<Option<usize>, String> {
    match std::env::var(THREADS_ENV) {
        Ok(v) => parse_threads(&v),
        Err(std::env::VarError::NotPresent) => Ok(None),
        Err(std::env::VarError::NotUnicode(v)) => Err(format!("{THREADS_ENV} = {v:?}: not a number")),
    }
}

/// Runs `f` with `threads` (at least 1) as the thread count of every
/// [`thread_count`] called from this thread during `f`,
/// overriding [`THREADS_ENV`] (tests use it to compare serial and parallel runs).
pub fn with_threads<T>(threads: usize, f: impl FnOnce() -> T) -> T {
    struct Restore(Option<usize>);
    impl Drop for Restore {
        fn drop(&mut self) {
            INSTALLED.with(|c| c.set(self.0));
        }
    }
    let _restore = Restore(INSTALLED.with(|c| c.replace(Some(threads.max(1)))));
    f()
}

/// Threads to use for `jobs` independent jobs: the count installed by
/// [`with_threads`], else [`THREADS_ENV`] (an invalid value counts as unset; callers
/// report it up front with [`threads_from_env`]), else the machine's parallelism; at
/// most `jobs`, at least 1.
pub fn thread_count(jobs: usize) -> usize {
    let wanted = INSTALLED.with(Cell::get).or_else(|| threads_from_env().ok().flatten());
    let n = wanted.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    n.min(jobs).max(1)
}

/// `run(worker, k)` for every `k` in `0..jobs`, on `threads` threads (1: on the
/// calling thread), each with its own worker state from `make`; jobs are handed out
/// one at a time, and the results come back in job order, so they do not depend on
/// the thread count as long as `run` depends only on `k` (not on what the worker
/// did before). A panic in a job is resumed on the calling thread.
pub fn parallel_map<W, R, M, F>(jobs: usize, threads: usize, make: M, run: F) -> Vec<R>
where
    R: Send,
    M: Fn() -> W + Sync,
    F: Fn(&mut W, usize) -> R + Sync,
{
    let threads = threads.min(jobs).max(1);
    if threads == 1 {
        let mut worker = make();
        return (0..jobs).map(|k| run(&mut worker, k)).collect();
    }
    let next = AtomicUsize::new(0);
    let work = || {
        let mut worker = make();
        let mut done = Vec::new();
        loop {
            let k = next.fetch_add(1, Ordering::Relaxed);
            if k >= jobs {
                break done;
            }
            done.push((k, run(&mut worker, k)));
        }
    };
    let mut slots: Vec<Option<R>> = std::iter::repeat_with(|| None).take(jobs).collect();
    std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads).map(|_| scope.spawn(work)).collect();
        for h in handles {
            match h.join() {
                Ok(done) => done.into_iter().for_each(|(k, r)| slots[k] = Some(r)),
                Err(panic) => std::panic::resume_unwind(panic),
            }
        }
    });
    slots.into_iter().map(|r| r.expect("every job ran")).collect()
}

/// `(a(), b())` for two independent jobs of different kinds: side by side when
/// [`thread_count`] gives two threads (`b` on a second thread, with the caller's
/// thread count installed there), else one after the other on the calling thread. A
/// panic in `b` is resumed on the calling thread.
pub fn join<RA, RB>(a: impl FnOnce() -> RA, b: impl FnOnce() -> RB + Send) -> (RA, RB)
where
    RB: Send,
{
    if thread_count(2) < 2 {
        return (a(), b());
    }
    let threads = thread_count(usize::MAX);
    std::thread::scope(|scope| {
        let second = scope.spawn(move || with_threads(threads, b));
        let first = a();
        (first, second.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic)))
    })
}

/// `run(k)` for every job `k` in `0..jobs` on `threads` threads (1: on the calling
/// thread, in job order), started in the order `start` lists them (the jobs it leaves
/// out follow in job order), with the caller's thread count installed on each thread;
/// every result goes to `take(k, result)` on the calling thread in job order, as soon
/// as it and every earlier one are in. So the results never depend on the thread count
/// or the start order as long as `run` depends only on `k`, while the longest jobs,
/// started first, overlap the rest. When `take` returns an error no further job starts,
/// the running ones are waited for and the error is returned; a panic in a job is
/// resumed on the calling thread the same way.
pub fn in_order<R, E>(
    jobs: usize,
    threads: usize,
    start: &[usize],
    run: impl Fn(usize) -> R + Sync,
    mut take: impl FnMut(usize, R) -> Result<(), E>,
) -> Result<(), E>
where
    R: Send,
{
    let threads = threads.min(jobs).max(1);
    if threads == 1 {
        return (0..jobs).try_for_each(|k| take(k, run(k)));
    }
    let mut listed = vec![false; jobs];
    let order: Vec<usize> = start
        .iter()
        .copied()
        .chain(0..jobs)
        .filter(|&k| k < jobs && !std::mem::replace(&mut listed[k], true))
        .collect();
    let installed = thread_count(usize::MAX);
    let next = AtomicUsize::new(0);
    let stop = AtomicBool::new(false);
    let (sender, results) = mpsc::channel();
    std::thread::scope(|scope| {
        for _ in 0..threads {
            let sender = sender.clone();
            let (run, order, next, stop) = (&run, &order, &next, &stop);
            scope.spawn(move || {
                with_threads(installed, || {
                    while !stop.load(Ordering::SeqCst) {
                        let Some(&k) = order.get(next.fetch_add(1, Ordering::SeqCst)) else { break };
                        let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| run(k)));
                        // A failed send: the caller has stopped taking results.
                        if sender.send((k, result)).is_err() {
                            break;
                        }
                    }
                })
            });
        }
        drop(sender);
        // However the caller's side ends (an error, a panic resumed or raised in
        // `take`), no job starts after it.
        struct StopOnDrop<'a>(&'a AtomicBool);
        impl Drop for StopOnDrop<'_> {
            fn drop(&mut self) {
                self.0.store(true, Ordering::SeqCst);
            }
        }
        let _stop = StopOnDrop(&stop);
        let mut slots: Vec<Option<R>> = std::iter::repeat_with(|| None).take(jobs).collect();
        let mut taken = 0;
        while taken < jobs {
            let Ok((k, result)) = results.recv() else { break };
            slots[k] = Some(result.unwrap_or_else(|panic| std::panic::resume_unwind(panic)));
            while let Some(r) = slots.get_mut(taken).and_then(Option::take) {
                take(taken, r)?;
                taken += 1;
            }
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn join_runs_both_and_keeps_the_thread_count() {
        let caller = std::thread::current().id();
        // One thread: both on the caller's.
        let (a, b) = with_threads(1, || join(|| std::thread::current().id(), || std::thread::current().id()));
        assert_eq!((a, b), (caller, caller));
        // Two or more: the second elsewhere, seeing the caller's count.
        let (a, (b, count)) = with_threads(3, || {
            join(|| std::thread::current().id(), || (std::thread::current().id(), thread_count(99)))
        });
        assert_eq!(a, caller);
        assert_ne!(b, caller);
        assert_eq!(count, 3);
    }

    #[test]
    fn parallel_map_is_in_job_order_for_any_thread_count() {
        let serial = parallel_map(
            37,
            1,
            || 0u64,
            |calls, k| {
                *calls += 1;
                crate::random::Xoshiro256::seed_from(5 + k as u64).next_u64()
            },
        );
        for threads in [2, 3, 8, 100] {
            let parallel = parallel_map(
                37,
                threads,
                || 0u64,
                |calls, k| {
                    *calls += 1;
                    crate::random::Xoshiro256::seed_from(5 + k as u64).next_u64()
                },
            );
            assert_eq!(parallel, serial, "{threads} threads");
        }
        assert!(parallel_map(0, 4, || (), |_, k| k).is_empty());
    }

    #[test]
    fn in_order_takes_the_results_in_job_order_whatever_starts_first() {
        let value = |k: usize| crate::random::Xoshiro256::seed_from(11 + k as u64).next_u64();
        for threads in [1, 2, 3, 8] {
            for start in [&[][..], &[6, 2], &[12, 0, 12, 40]] {
                let mut seen = Vec::new();
                let out: Result<(), ()> = in_order(13, threads, start, value, |k, v| {
                    seen.push((k, v));
                    Ok(())
                });
                assert_eq!(out, Ok(()));
                let expected: Vec<(usize, u64)> = (0..13).map(|k| (k, value(k))).collect();
                assert_eq!(seen, expected, "{threads} threads, start {start:?}");
            }
        }
        let nothing: Result<(), ()> = in_order(0, 4, &[], |k| k, |_, _| panic!("no job"));
        assert_eq!(nothing, Ok(()));
    }

    #[test]
    fn in_order_installs_the_callers_thread_count_on_its_threads() {
        let counts = with_threads(3, || {
            let mut counts = Vec::new();
            in_order::<_, ()>(
                5,
                3,
                &[4],
                |_| thread_count(99),
                |_, c| {
                    counts.push(c);
                    Ok(())
                },
            )
            .map(|()| counts)
        });
        assert_eq!(counts, Ok(vec![3; 5]));
    }

    #[test]
    fn in_order_stops_starting_jobs_at_the_first_error() {
        let started = AtomicUsize::new(0);
        let run = |k: usize| {
            started.fetch_add(1, Ordering::SeqCst);
            std::thread::sleep(std::time::Duration::from_millis(1));
            k
        };
        let mut taken = Vec::new();
        let out = in_order(1000, 2, &[], run, |k, v| {
            taken.push(v);
            if k == 2 {
                Err(format!("stop at {k}"))
            } else {
                Ok(())
            }
        });
        assert_eq!(out, Err("stop at 2".to_string()));
        assert_eq!(taken, vec![0, 1, 2]);
        // Without the stop all 1000 would run (half a second on two threads).
        assert!(started.load(Ordering::SeqCst) < 1000);
    }

    #[test]
    fn in_order_resumes_a_jobs_panic_on_the_caller() {
        let caught = std::panic::catch_unwind(|| {
            let _: Result<(), ()> = in_order(
                6,
                2,
                &[5],
                |k| {
                    assert_ne!(k, 3, "job three fails");
                    k
                },
                |_, _| Ok(()),
            );
        });
        let panic = caught.expect_err("the panic reaches the caller");
        let message = panic.downcast_ref::<String>().cloned().unwrap_or_default();
        assert!(message.contains("job three fails"), "{message}");
    }

    #[test]
    fn thread_count_follows_with_threads_and_is_restored() {
        let outside = thread_count(1000);
        assert_eq!(with_threads(3, || thread_count(1000)), 3);
        assert_eq!(with_threads(3, || thread_count(2)), 2, "never more threads than jobs");
        assert_eq!(with_threads(0, || thread_count(5)), 1);
        assert_eq!(with_threads(4, || with_threads(1, || thread_count(9))), 1);
        let caught = std::panic::catch_unwind(|| with_threads(7, || panic!("inside")));
        assert!(caught.is_err());
        assert_eq!(thread_count(1000), outside, "restored after a panic too");
    }

    #[test]
    fn thread_counts_parse() {
        assert_eq!(parse_threads(""), Ok(None));
        assert_eq!(parse_threads(" 4 "), Ok(Some(4)));
        assert_eq!(parse_threads("1"), Ok(Some(1)));
        for bad in ["0", "-2", "two", "1.5"] {
            let e = parse_threads(bad).unwrap_err();
            assert!(e.contains("FORMATION_THREADS") && e.contains(bad), "{e}");
        }
    }
}
