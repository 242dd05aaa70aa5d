//! Seeded, platform-independent random numbers and the batched (optionally
//! parallel) driver of the sampled claims.
//!
//! Case `k` of a claim always comes from the same stream, whatever the number of
//! threads: batch `b` draws from `Xoshiro256::stream(seed, salt, b)`, and batch
//! results are merged in batch order, so a parallel run reports exactly what a
//! serial one would. The thread count comes from [`with_threads`], else the
//! environment variable [`THREADS_ENV`] (`FORMATION_THREADS`), else the machine.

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

// The thread machinery is core's, shared with sweeps.
pub use formation_core::parallel::{
    parallel_map, parse_threads, thread_count, threads_from_env, with_threads, THREADS_ENV,
};

/// Runs `cases` cases in batches of [`BATCH`] on [`thread_count`] threads. Each
/// thread builds its own worker state with `make` (scratch space, so the inner loop
/// does not allocate); `run` gets the worker, the batch's generator and the global
/// case indices of the batch. Returns the batch results in batch order, independent
/// of the thread count — or, once `cancel` is set, `None`: batches not yet begun are
/// skipped, and a `run` that checks the flag per case may stop inside its batch
/// (the flag stays set, so the cut-short results are never returned).
pub fn run_batches<W, R, M, F>(
    cases: u64,
    seed: u64,
    salt: u64,
    cancel: Option<&formation_core::Cancel>,
    make: M,
    run: F,
) -> Option<Vec<R>>
where
    R: Send,
    M: Fn() -> W + Sync,
    F: Fn(&mut W, &mut Xoshiro256, std::ops::Range<u64>) -> R + Sync,
{
    let batches = usize::try_from(cases.div_ceil(BATCH)).expect("batch count fits in usize");
    let out = parallel_map(batches, thread_count(batches), make, |worker, b| {
        if crate::control::is_set(cancel) {
            return None;
        }
        let b = b as u64;
        let mut rng = Xoshiro256::stream(seed, salt, b);
        Some(run(worker, &mut rng, b * BATCH..((b + 1) * BATCH).min(cases)))
    });
    let out: Option<Vec<R>> = out.into_iter().collect();
    out.filter(|_| !crate::control::is_set(cancel))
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
    fn batches_are_identical_serial_and_parallel() {
        let run = || {
            run_batches(4 * BATCH + 5, 9, 3, None, || (), |_, rng, range| (range, rng.next_u64(), rng.unit()))
                .expect("not cancelled")
        };
        let serial = with_threads(1, run);
        assert_eq!(serial.len(), 5);
        for threads in [2, 5] {
            assert_eq!(with_threads(threads, run), serial, "{threads} threads");
        }
    }

    #[test]
    fn a_cancel_skips_the_batches_not_begun_and_returns_nothing() {
        let cancel = formation_core::Cancel::new();
        let begun = std::sync::atomic::AtomicU64::new(0);
        let out = with_threads(1, || {
            run_batches(
                10 * BATCH,
                1,
                2,
                Some(&cancel),
                || (),
                |_, _, range| {
                    begun.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    if range.start == 2 * BATCH {
                        cancel.cancel();
                    }
                },
            )
        });
        assert_eq!(out, None);
        assert_eq!(begun.into_inner(), 3, "batches after the cancel are skipped");
        // Set before any work: no batch runs.
        let out = run_batches(10 * BATCH, 1, 2, Some(&cancel), || (), |_, _, _| panic!("ran"));
        assert_eq!(out, None);
        let unset = formation_core::Cancel::new();
        assert_eq!(run_batches(3, 1, 2, Some(&unset), || (), |_, _, r| r).map(|v| v.len()), Some(1));
    }

    #[test]
    fn batches_merge_in_order() {
        let out =
            run_batches(5 * BATCH + 3, 1, 2, None, || (), |_, rng, range| (range.start, rng.next_u64()))
                .expect("not cancelled");
        assert_eq!(out.len(), 6);
        for (b, (start, first)) in out.iter().enumerate() {
            assert_eq!(*start, b as u64 * BATCH);
            assert_eq!(*first, Xoshiro256::stream(1, 2, b as u64).next_u64());
        }
    }
}
