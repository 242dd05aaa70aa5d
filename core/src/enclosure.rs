//! Interval enclosures of paths and scalar functions (docs/theory.md section 9):
//! what the rigorous claims need of a path besides its point values.
//!
//! A [`crate::Path`] offers its enclosure through [`crate::Path::enclosure`]; the
//! library's own paths ([`crate::path::LinePath`], [`crate::paths::CirclePath`],
//! [`crate::paths::SinusoidPath`], the world- and body-frame offsets) implement it
//! exactly, so a formation built in code gets the same rigorous claims as one
//! compiled from a file.

use std::fmt::Debug;
use std::sync::Arc;

use crate::interval::Interval;
use crate::path::MAX_ORDER;
pub use crate::smoothness::{Singularity, Smoothness};

/// Encloses a robot path and its s-derivatives over an interval of s (docs/theory.md section 9).
pub trait IntervalPath: Send + Sync + Debug {
    /// Writes enclosures of `(x⁽ᵏ⁾, y⁽ᵏ⁾)` over every s in `s` into `out[k]`,
    /// `k = 0 .. out.len()` (at most 4 entries are asked for), and returns whether
    /// the path is smooth on `s`.
    ///
    /// **The flag.** [`Smoothness::Smooth`]: the path is C^∞ on `s`, so `out[k + 1]`
    /// encloses the derivative of `out[k]` there. [`Smoothness::NotSmooth`]: it may
    /// not be (a jump, a kink, a pole or a domain edge may lie in `s`, e.g. `atan2`
    /// across its branch cut); `out[0]` still encloses the path, but the higher
    /// entries enclose derivative *formulas* only, and callers must not use them as
    /// derivatives (no mean-value form, no bound on ξ' or ξ''). Implementations must
    /// never return `Smooth` on a box where the path is not C^∞; returning
    /// `NotSmooth` where it is smooth costs only precision (closed-form paths that
    /// are smooth everywhere return `Smooth`).
    fn eval_interval(&self, s: Interval, out: &mut [[Interval; 2]]) -> Smoothness;

    /// Whether evaluations of fewer orders are prefixes of evaluations of more: for
    /// every `s` and `k < m ≤ 4`, the first `k` entries written by an evaluation into
    /// `m` entries are, bit for bit, those written by one into `k`, and `Smooth` for
    /// `m` entries implies `Smooth` for `k`. A caller may then answer a request for
    /// fewer orders from an evaluation of more (`verify` evaluates each box once for
    /// all of its claims). `false` by default, which costs only evaluations.
    fn orders_nest(&self) -> bool {
        false
    }

    /// The paths this one is evaluated together with, and its index among them:
    /// `Some((family, k))` promises that member k of
    /// [`IntervalPaths::eval_interval_all`] is, bit for bit and flag for flag, what
    /// [`IntervalPath::eval_interval`] of this path writes and returns. Robots whose
    /// paths share most of their instructions (a formation's offsets of one centre
    /// path) are then evaluated once per box for all of them. `None` by default.
    fn family(&self) -> Option<(Arc<dyn IntervalPaths>, usize)> {
        None
    }
}

/// Several paths' enclosures evaluated at once ([`IntervalPath::family`]).
pub trait IntervalPaths: Send + Sync + Debug {
    /// Number of member paths.
    fn members(&self) -> usize;

    /// Evaluates every member on `s`, `m ≤ 4` entries each: member k's entries into
    /// `out[k·m .. (k + 1)·m]` and its flag into `flags[k]`, each exactly what the
    /// member's own [`IntervalPath::eval_interval`] would write and return.
    /// `out` holds `members()·m` entries and `flags` `members()`.
    fn eval_interval_all(&self, s: Interval, m: usize, out: &mut [[Interval; 2]], flags: &mut [Smoothness]);
}

/// Encloses a scalar function such as ω₀(t) over an interval of its argument.
pub trait IntervalFunction: Send + Sync + Debug {
    /// An enclosure of `f(t)` over every t in `t`.
    fn eval_interval(&self, t: Interval) -> Interval;

    /// An enclosure of the derivative `f⁽ᵏ⁾(t)` over `t` (`order` = k ≤ 2), if known
    /// (the dynamic G certificate needs ω₀' for s̈₀), with f's smoothness on `t`: as
    /// for [`IntervalPath::eval_interval`], the enclosure is a derivative only where
    /// the flag is [`Smoothness::Smooth`]. `None` by default.
    fn eval_derivative_interval(&self, _t: Interval, _order: usize) -> Option<(Interval, Smoothness)> {
        None
    }

    /// The relative cost of one evaluation (e.g. instructions), which caps the
    /// work of branch and bound on it; 1 by default.
    fn cost(&self) -> usize {
        1
    }
}

/// Fills `out` with the entire plane and says why: the honest answer of a path
/// whose parts have no enclosure.
pub(crate) fn unknown(out: &mut [[Interval; 2]]) -> Smoothness {
    out.fill([Interval::ENTIRE; 2]);
    Smoothness::NotSmooth(Singularity::Undefined)
}

const LEN: usize = MAX_ORDER + 1;

/// A truncated Taylor series with interval coefficients `c[k] ∋ f⁽ᵏ⁾/k!`, the
/// interval twin of [`crate::jet::Jet`] for the body-frame offset's enclosure.
#[derive(Clone, Copy, Debug)]
pub(crate) struct IntervalJet {
    c: [Interval; LEN],
    n: usize,
}

const FACTORIAL: [f64; LEN] = [1.0, 1.0, 2.0, 6.0, 24.0];

impl IntervalJet {
    /// The jet of order `n` whose k-th derivative is enclosed by `d(k)`.
    pub(crate) fn from_derivatives(n: usize, d: impl Fn(usize) -> Interval) -> Self {
        let mut c = [Interval::ZERO; LEN];
        for (k, ck) in c.iter_mut().enumerate().take(n + 1) {
            // k! ≤ 24 is exact in f64, so the division is the only rounding.
            *ck = d(k) / FACTORIAL[k];
        }
        IntervalJet { c, n }
    }

    /// An enclosure of the k-th derivative.
    pub(crate) fn derivative(&self, k: usize) -> Interval {
        if k > self.n {
            Interval::ZERO
        } else {
            self.c[k] * FACTORIAL[k]
        }
    }

    pub(crate) fn add(self, rhs: Self) -> Self {
        let mut out = self;
        for k in 0..=self.n {
            out.c[k] = self.c[k] + rhs.c[k];
        }
        out
    }

    pub(crate) fn sub(self, rhs: Self) -> Self {
        let mut out = self;
        for k in 0..=self.n {
            out.c[k] = self.c[k] - rhs.c[k];
        }
        out
    }

    /// The Cauchy product.
    pub(crate) fn mul(self, rhs: Self) -> Self {
        let n = self.n.min(rhs.n);
        let mut c = [Interval::ZERO; LEN];
        for (k, ck) in c.iter_mut().enumerate().take(n + 1) {
            *ck = (0..=k).fold(Interval::ZERO, |acc, j| acc + self.c[j] * rhs.c[k - j]);
        }
        IntervalJet { c, n }
    }

    /// `self^(−1/2)` by the power recurrence of `u = f^α` (`f u' = α f' u`):
    /// `k f₀ u_k = Σ_{j=1..k} (α j − (k − j)) f_j u_{k−j}`. `None` unless `f₀ > 0`
    /// on the whole box (then the path is not regular there).
    pub(crate) fn rsqrt(self) -> Option<Self> {
        let f0 = self.c[0];
        if f0.lo().is_nan() || f0.lo() <= 0.0 {
            return None;
        }
        let alpha = -0.5;
        let mut u = [Interval::ZERO; LEN];
        u[0] = f0.sqrt().recip();
        for k in 1..=self.n {
            let sum = (1..=k).fold(Interval::ZERO, |acc, j| {
                acc + self.c[j] * u[k - j] * (alpha * j as f64 - (k - j) as f64)
            });
            u[k] = sum / (f0 * k as f64);
        }
        Some(IntervalJet { c: u, n: self.n })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::jet::Jet;

    #[test]
    fn interval_jets_enclose_the_point_jets() {
        // f = 2 + 0.3 h + 0.1 h² − 0.05 h³ (derivatives), g = −1 + 0.7 h …
        let fd = [2.0, 0.3, 0.2, -0.3];
        let gd = [-1.0, 0.7, -0.4, 0.9];
        let (f, g) = (Jet::from_derivatives(3, |k| fd[k]), Jet::from_derivatives(3, |k| gd[k]));
        let fi = IntervalJet::from_derivatives(3, |k| Interval::point(fd[k]));
        let gi = IntervalJet::from_derivatives(3, |k| Interval::point(gd[k]));
        let cases = [
            (f + g, fi.add(gi)),
            (f - g, fi.sub(gi)),
            (f * g, fi.mul(gi)),
            (f.sqrt().recip(), fi.rsqrt().expect("f₀ > 0")),
        ];
        for (point, enclosure) in cases {
            for k in 0..=3 {
                let (p, e) = (point.derivative(k), enclosure.derivative(k));
                // The point jets round too: allow their error, not the enclosure's.
                let tol = 1e-14 * (1.0 + p.abs());
                assert!(e.lo() - tol <= p && p <= e.hi() + tol, "order {k}: {p} not in {e}");
                assert!(e.width() < 1e-12 * (1.0 + p.abs()), "order {k}: {e} too wide");
            }
        }
        assert!(gi.rsqrt().is_none(), "g₀ < 0 has no real square root");
    }
}
