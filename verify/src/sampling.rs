//! Seeded, platform-independent random numbers and the batched (optionally
//! parallel) driver of the sampled claims.
//!
//! Case `k` of a claim always comes from the same stream, whatever the number of
//! threads: batch `b` draws from `Xoshiro256::stream(seed, salt, b)`, and batch
//! results are merged in batch order, so a parallel run reports exactly what a
//! serial one would. The thread count comes from [`with_threads`], else the
//! environment variable [`THREADS_ENV`] (`FORMATION_THREADS`), else the machine.

use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Cases per batch: large enough to amortise a thread hand-off, small enough to
/// balance two cores.
pub const BATCH: u64 = 2048;

/// SplitMix64 (Steele, Lea, Flood 2014), [`formation_core::random::splitmix64`]:
/// used only to seed [`Xoshiro256`].
#[derive(Clone, Debug)]
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        formation_core::random::splitmix64(&mut self.0)
    }
}

/// xoshiro256** (Blackman, Vigna 2018), the generator of
/// [`formation_core::random::Xoshiro256`], with the seeding by streams and the
/// uniform draws of the sampled claims: a fixed, documented stream on every platform.
#[derive(Clone, Debug)]
pub struct Xoshiro256(formation_core::random::Xoshiro256);

impl Xoshiro256 {
    /// The generator of stream `(seed, salt, index)`: `salt` separates claims,
    /// `index` separates batches.
    pub fn stream(seed: u64, salt: u64, index: u64) -> Self {
        let mut key = SplitMix64(seed);
        let a = key.next_u64() ^ salt.wrapping_mul(0xD1B5_4A32_D192_ED03);
        let b = SplitMix64(a).next_u64() ^ index.wrapping_mul(0x8CB9_2BA7_2F3D_8DD7);
        let mut sm = SplitMix64(b);
        let s = [sm.next_u64(), sm.next_u64(), sm.next_u64(), sm.next_u64()];
        Xoshiro256(formation_core::random::Xoshiro256::from_state(s))
    }

    /// The next 64 random bits.
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        self.0.next_u64()
    }

    /// Uniform in `[0, 1)`, from the top 53 bits (exact, so identical everywhere).
    #[inline]
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in `[lo, hi]`.
    #[inline]
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    /// True with probability `1 / n`.
    #[inline]
    pub fn one_in(&mut self, n: u64) -> bool {
        self.next_u64().is_multiple_of(n)
    }
}

/// A stable 64-bit salt from a claim id (FNV-1a), so each claim has its own streams.
pub fn salt(id: &str) -> u64 {
    id.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3))
}

/// The environment variable that sets how many threads the sampled claims of
/// `verify` and the points of a sweep run on: a positive integer (1: serial). Unset
/// or empty: the machine's parallelism. Results never depend on it.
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
/// [`run_batches`] and [`thread_count`] called from this thread during `f`,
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

/// Runs `cases` cases in batches of [`BATCH`] on [`thread_count`] threads. Each
/// thread builds its own worker state with `make` (scratch space, so the inner loop
/// does not allocate); `run` gets the worker, the batch's generator and the global
/// case indices of the batch. Returns the batch results in batch order, independent
/// of the thread count.
pub fn run_batches<W, R, M, F>(cases: u64, seed: u64, salt: u64, make: M, run: F) -> Vec<R>
where
    R: Send,
    M: Fn() -> W + Sync,
    F: Fn(&mut W, &mut Xoshiro256, std::ops::Range<u64>) -> R + Sync,
{
    let batches = usize::try_from(cases.div_ceil(BATCH)).expect("batch count fits in usize");
    parallel_map(batches, thread_count(batches), make, |worker, b| {
        let b = b as u64;
        let mut rng = Xoshiro256::stream(seed, salt, b);
        run(worker, &mut rng, b * BATCH..((b + 1) * BATCH).min(cases))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splitmix_matches_reference_values() {
        // Reference outputs of Vigna's splitmix64.c seeded with 0.
        let mut g = SplitMix64(0);
        assert_eq!(g.next_u64(), 0xe220_a839_7b1d_cdaf);
        assert_eq!(g.next_u64(), 0x6e78_9e6a_a1b9_65f4);
        assert_eq!(g.next_u64(), 0x06c4_5d18_8009_454f);
    }

    #[test]
    fn xoshiro_matches_reference_values() {
        // Reference outputs of xoshiro256starstar.c from the state [1, 2, 3, 4].
        let mut g = Xoshiro256(formation_core::random::Xoshiro256::from_state([1, 2, 3, 4]));
        let out: Vec<u64> = (0..4).map(|_| g.next_u64()).collect();
        assert_eq!(out, [11520, 0, 1_509_978_240, 1_215_971_899_390_074_240]);
    }

    #[test]
    fn stream_values_are_pinned() {
        // Computed independently (a Python transcription of the seeding and the
        // generator): changing either would change every sampled claim's cases.
        let mut g = Xoshiro256::stream(7, 1, 0);
        let out: Vec<u64> = (0..3).map(|_| g.next_u64()).collect();
        assert_eq!(out, [0x5b5d_8616_061c_e290, 0xe635_b06b_ccda_d4e4, 0xfd48_73ec_c866_b07f]);
    }

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: Vec<u64> = (0..4)
            .map({
                let mut g = Xoshiro256::stream(7, 1, 0);
                move |_| g.next_u64()
            })
            .collect();
        let mut g = Xoshiro256::stream(7, 1, 0);
        let b: Vec<u64> = (0..4).map(|_| g.next_u64()).collect();
        assert_eq!(a, b);
        let mut h = Xoshiro256::stream(7, 1, 1);
        assert_ne!(a[0], h.next_u64());
        let u = Xoshiro256::stream(0, 0, 0).unit();
        assert!((0.0..1.0).contains(&u));
    }

    #[test]
    fn parallel_map_is_in_job_order_for_any_thread_count() {
        let serial = parallel_map(
            37,
            1,
            || 0u64,
            |calls, k| {
                *calls += 1;
                Xoshiro256::stream(5, 6, k as u64).next_u64()
            },
        );
        for threads in [2, 3, 8, 100] {
            let parallel = parallel_map(
                37,
                threads,
                || 0u64,
                |calls, k| {
                    *calls += 1;
                    Xoshiro256::stream(5, 6, k as u64).next_u64()
                },
            );
            assert_eq!(parallel, serial, "{threads} threads");
        }
        assert!(parallel_map(0, 4, || (), |_, k| k).is_empty());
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

    #[test]
    fn batches_are_identical_serial_and_parallel() {
        let run =
            || run_batches(4 * BATCH + 5, 9, 3, || (), |_, rng, range| (range, rng.next_u64(), rng.unit()));
        let serial = with_threads(1, run);
        assert_eq!(serial.len(), 5);
        for threads in [2, 5] {
            assert_eq!(with_threads(threads, run), serial, "{threads} threads");
        }
    }

    #[test]
    fn batches_merge_in_order() {
        let out = run_batches(5 * BATCH + 3, 1, 2, || (), |_, rng, range| (range.start, rng.next_u64()));
        assert_eq!(out.len(), 6);
        for (b, (start, first)) in out.iter().enumerate() {
            assert_eq!(*start, b as u64 * BATCH);
            assert_eq!(*first, Xoshiro256::stream(1, 2, b as u64).next_u64());
        }
    }
}
