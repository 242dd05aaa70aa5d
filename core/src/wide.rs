//! Hot loops compiled twice, for the baseline x86-64 and for CPUs with FMA and AVX2,
//! and the second picked at run time ([`wide_twin!`](crate::wide_twin!)).
//!
//! Why: the interval arithmetic rounds each product outward from the sign of its
//! exact error `x·y − p`, an `f64::mul_add`. Built for the baseline, every one is a
//! call into the runtime's dispatching `fma` routine, and the call makes the caller
//! spill its registers. The wider build runs it as one instruction, inline, and runs
//! loops written lane by lane ([`crate::interval_lanes`], the barrier's kernels) four
//! to a register. Used by the interpreter of compiled paths over intervals
//! (`Code::eval_interval` in the language crate), the branch and bound's hot loop, and
//! by the verifier's barrier method and sampled-loop vertex test.
//!
//! **The same floats.** Rust never fuses `a * b + c` into an FMA and never reorders a
//! float sum, whatever the target features; `mul_add` is the correctly rounded fused
//! operation in both builds, and the elementary functions are the same library calls. So the wider build computes every result bit for bit as
//! the baseline one (each user of [`wide_twin!`](crate::wide_twin!) tests this against
//! its baseline body). Setting the environment variable `FORMATION_BASELINE` (to any
//! value) runs the baseline build: for measuring what the wider one gains.

/// Whether [`wide_twin!`](crate::wide_twin!) runs its wider build: an x86-64 CPU with
/// FMA and AVX2, and `FORMATION_BASELINE` not set (read once).
#[inline]
pub fn available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        static WIDE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
        *WIDE.get_or_init(|| {
            std::env::var_os("FORMATION_BASELINE").is_none()
                && std::arch::is_x86_feature_detected!("fma")
                && std::arch::is_x86_feature_detected!("avx2")
        })
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Defines a function that runs `body` built for FMA and AVX2 when
/// [`available`] (a twin `wide` with those target features, which inlines the
/// `#[inline(always)]` body), else `body` as it is. Only what is inlined into the twin
/// gets the wider instructions, so `body` holds the hot loop itself. Every result is
/// the same float in both builds (see [the module](crate::wide)).
///
/// ```ignore
/// formation_core::wide_twin! {
///     /// Docs of `eval`.
///     pub fn eval(&self, x: Interval) -> Interval = eval_wide / eval_body
/// }
/// ```
/// defines `eval` and `eval_wide` next to the `#[inline(always)] fn eval_body(&self,
/// x: Interval) -> Interval` the caller writes; free functions work the same without
/// `&self`.
#[macro_export]
macro_rules! wide_twin {
    ($(#[$m:meta])* $vis:vis fn $name:ident(&self $(, $a:ident: $t:ty)* $(,)?) $(-> $ret:ty)? = $wide:ident / $body:ident) => {
        $(#[$m])*
        $vis fn $name(&self $(, $a: $t)*) $(-> $ret)? {
            #[cfg(target_arch = "x86_64")]
            if $crate::wide::available() {
                // SAFETY: `available` checked that this CPU has FMA and AVX2.
                return unsafe { self.$wide($($a),*) };
            }
            self.$body($($a),*)
        }

        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "fma,avx2")]
        fn $wide(&self $(, $a: $t)*) $(-> $ret)? {
            self.$body($($a),*)
        }
    };
    ($(#[$m:meta])* $vis:vis fn $name:ident($($a:ident: $t:ty),* $(,)?) $(-> $ret:ty)? = $wide:ident / $body:ident) => {
        $(#[$m])*
        $vis fn $name($($a: $t),*) $(-> $ret)? {
            #[cfg(target_arch = "x86_64")]
            if $crate::wide::available() {
                // SAFETY: `available` checked that this CPU has FMA and AVX2.
                return unsafe { $wide($($a),*) };
            }
            $body($($a),*)
        }

        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "fma,avx2")]
        fn $wide($($a: $t),*) $(-> $ret)? {
            $body($($a),*)
        }
    };
}

#[cfg(test)]
mod tests {
    use crate::interval::Interval;

    /// A product chain the compiler inlines: the wider build's rounding is the baseline's.
    #[inline(always)]
    fn chain_body(xs: &[(f64, f64)]) -> Vec<(f64, f64)> {
        let mut acc = Interval::point(1.0);
        xs.iter()
            .map(|&(a, b)| {
                acc = acc * Interval::new(a.min(b), a.max(b)) + Interval::point(1e-3);
                (acc.lo(), acc.hi())
            })
            .collect()
    }

    crate::wide_twin! {
        fn chain(xs: &[(f64, f64)]) -> Vec<(f64, f64)> = chain_wide / chain_body
    }

    #[test]
    fn the_wide_build_rounds_as_the_baseline() {
        let mut state = 0x9e37_79b9_7f4a_7c15_u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64 * 4.0 - 2.0
        };
        let xs: Vec<(f64, f64)> = (0..2000).map(|_| (next(), next())).collect();
        let (wide, baseline) = (chain(&xs), chain_body(&xs));
        for (w, b) in wide.iter().zip(&baseline) {
            assert_eq!((w.0.to_bits(), w.1.to_bits()), (b.0.to_bits(), b.1.to_bits()));
        }
    }
}
