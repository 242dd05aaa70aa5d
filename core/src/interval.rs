//! Outward-rounded interval arithmetic (docs/theory.md section 9).
//!
//! An [`Interval`] is a closed set `[lo, hi]` of reals (endpoints may be infinite), or
//! NaI, "not an interval", the result of an operation whose argument may leave the
//! function's domain. NaI propagates through every operation.
//!
//! **Guarantee.** Every operation returns an enclosure: for every choice of real
//! arguments inside the argument intervals (and inside the function's domain), the
//! exact real result lies inside the returned interval. Enclosures may be wider than
//! the exact image, never narrower. Every operation is total: it never panics and
//! never produces a NaN endpoint other than NaI.
//!
//! **Rounding.** Rust has no control of the floating-point rounding mode, so each
//! endpoint is computed in round-to-nearest and then stepped outward with
//! [`f64::next_down`] / [`f64::next_up`]. `+ − × ÷` and `sqrt` are correctly rounded
//! (IEEE 754), so the nearest float is within 1 ulp of the exact result: we step 1 ulp
//! outward, except where an error-free transformation (TwoSum, or an FMA residual)
//! proves that the rounding already went outward or was exact, so `2 · 3` stays
//! `[6, 6]`. The platform's `exp`, `sin`, … are not correctly rounded, so their
//! results are stepped [`TRANSCENDENTAL_ULPS`] outward. Ranges are handled exactly:
//! monotone pieces are evaluated at their endpoints and, where an interval may
//! contain a critical point such as `π/2 + 2kπ` for `sin`, the extreme value (here 1)
//! is included. Since π is not a float, "may contain" is decided with a rigorous
//! enclosure of `2x/π`, so a doubtful case includes the extreme.

use std::fmt;
use std::ops::{Add, AddAssign, Div, DivAssign, Mul, MulAssign, Neg, Sub, SubAssign};

/// How many ulps the result of a libm transcendental function is widened by on each
/// side: twice the largest error glibc documents for the functions used here (2 ulp,
/// for `sinh`, `cosh`, `tanh`; about 1 ulp for the others).
pub const TRANSCENDENTAL_ULPS: u32 = 4;

/// Beyond this magnitude `sin` and `cos` return `[-1, 1]` and `tan` NaI: the
/// enclosure of `2x/π` is then too coarse to place the critical points.
const TRIG_ARGUMENT_LIMIT: f64 = 1125899906842624.0; // 2^50

/// `std::f64::consts::PI` is the float just below π, so `[PI, next_up(PI)]` encloses π.
const PI_LO: f64 = std::f64::consts::PI;
const PI_HI: f64 = std::f64::consts::PI.next_up();
/// `FRAC_PI_2` is exactly `PI / 2`, hence also below π/2.
const HALF_PI_HI: f64 = std::f64::consts::FRAC_PI_2.next_up();

/// A closed interval `[lo, hi]` of reals, or NaI ("not an interval": the result of an
/// operation whose argument left the function's domain; it propagates through every
/// operation).
///
/// Invariant: either both endpoints are NaN (NaI), or `lo <= hi`, `lo < +∞` and
/// `hi > −∞`, so the interval contains at least one real.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Interval {
    lo: f64,
    hi: f64,
}

/// `x` rounded down by `n` ulps.
fn down_by(mut x: f64, n: u32) -> f64 {
    for _ in 0..n {
        x = x.next_down();
    }
    x
}

/// `x` rounded up by `n` ulps.
fn up_by(mut x: f64, n: u32) -> f64 {
    for _ in 0..n {
        x = x.next_up();
    }
    x
}

fn down_t(x: f64) -> f64 {
    down_by(x, TRANSCENDENTAL_ULPS)
}

fn up_t(x: f64) -> f64 {
    up_by(x, TRANSCENDENTAL_ULPS)
}

/// Above this magnitude the error terms of `+ × ÷ √` are exactly representable floats.
const NO_UNDERFLOW: f64 = f64::from_bits((1023 - 300) << 52); // 2^-300

// Directed elementary operations. The nearest float is within 1 ulp of the exact
// result; an error-free transformation (TwoSum, or a residual by fused multiply-add)
// gives the sign of the rounding error, so we step outward only when the rounding went
// inward. Where the error term might underflow or overflow we step outward anyway.
// A zero operand makes a product exact, and since endpoints are limits of reals,
// `0 · ∞` is 0 here, never NaN.

/// The rounding error `(x + y) − s` of `s = x + y` (Knuth's TwoSum), for finite `s`.
#[inline]
fn two_sum_err(x: f64, y: f64, s: f64) -> f64 {
    let yy = s - x;
    let xx = s - yy;
    (x - xx) + (y - yy)
}

#[inline]
fn add_down(x: f64, y: f64) -> f64 {
    let s = x + y;
    if s.is_finite() && two_sum_err(x, y, s) >= 0.0 {
        s
    } else {
        s.next_down()
    }
}

#[inline]
fn add_up(x: f64, y: f64) -> f64 {
    let s = x + y;
    if s.is_finite() && two_sum_err(x, y, s) <= 0.0 {
        s
    } else {
        s.next_up()
    }
}

/// The sign of `x·y − p` (exactly `x·y − p` by FMA), if that is reliable.
#[inline]
fn mul_err(x: f64, y: f64, p: f64) -> Option<f64> {
    (p.is_finite() && p.abs() >= NO_UNDERFLOW).then(|| x.mul_add(y, -p))
}

#[inline]
fn mul_down(x: f64, y: f64) -> f64 {
    if x == 0.0 || y == 0.0 {
        return 0.0;
    }
    let p = x * y;
    match mul_err(x, y, p) {
        Some(e) if e >= 0.0 => p,
        _ => p.next_down(),
    }
}

#[inline]
fn mul_up(x: f64, y: f64) -> f64 {
    if x == 0.0 || y == 0.0 {
        return 0.0;
    }
    let p = x * y;
    match mul_err(x, y, p) {
        Some(e) if e <= 0.0 => p,
        _ => p.next_up(),
    }
}

/// The sign of `x/y − q` for `q = x/y` and `y > 0`: the remainder `x − q·y` is exact
/// by FMA away from underflow, and `x/y − q = (x − q·y)/y`.
fn div_err(x: f64, y: f64, q: f64) -> Option<f64> {
    let reliable = q.is_finite() && q.abs() >= NO_UNDERFLOW && x.abs() >= NO_UNDERFLOW && y.is_finite();
    reliable.then(|| (-q).mul_add(y, x))
}

/// Only called with `y > 0` (negative divisors are negated first).
fn div_down(x: f64, y: f64) -> f64 {
    if x == 0.0 {
        return 0.0;
    }
    let q = x / y;
    match div_err(x, y, q) {
        Some(e) if e >= 0.0 => q,
        _ => q.next_down(),
    }
}

fn div_up(x: f64, y: f64) -> f64 {
    if x == 0.0 {
        return 0.0;
    }
    let q = x / y;
    match div_err(x, y, q) {
        Some(e) if e <= 0.0 => q,
        _ => q.next_up(),
    }
}

/// The sign of `x − r²` for `r = √x`, exact by FMA away from underflow.
fn sqrt_err(x: f64, r: f64) -> Option<f64> {
    (x.is_finite() && x >= NO_UNDERFLOW).then(|| (-r).mul_add(r, x))
}

fn sqrt_down(x: f64) -> f64 {
    if x == 0.0 {
        return 0.0;
    }
    let r = x.sqrt();
    match sqrt_err(x, r) {
        Some(e) if e >= 0.0 => r,
        _ => r.next_down().max(0.0),
    }
}

fn sqrt_up(x: f64) -> f64 {
    let r = x.sqrt();
    match sqrt_err(x, r) {
        Some(e) if e <= 0.0 => r,
        _ => r.next_up(),
    }
}

/// `x^n` for `x >= 0`, rounded down: binary powering with every product rounded
/// down (all factors are non-negative, so each partial result stays a lower bound).
fn pow_down(x: f64, mut n: u32) -> f64 {
    let (mut base, mut acc) = (x, 1.0);
    while n > 0 {
        if n & 1 == 1 {
            acc = mul_down(acc, base).max(0.0);
        }
        n >>= 1;
        if n > 0 {
            base = mul_down(base, base).max(0.0);
        }
    }
    acc
}

fn pow_up(x: f64, mut n: u32) -> f64 {
    let (mut base, mut acc) = (x, 1.0);
    while n > 0 {
        if n & 1 == 1 {
            acc = mul_up(acc, base);
        }
        n >>= 1;
        if n > 0 {
            base = mul_up(base, base);
        }
    }
    acc
}

/// Which extremes of a trigonometric function an interval may reach.
struct Extremes {
    max: bool,
    min: bool,
}

impl Interval {
    /// The whole real line `[−∞, +∞]`.
    pub const ENTIRE: Interval = Interval { lo: f64::NEG_INFINITY, hi: f64::INFINITY };
    /// Not an interval: the result of leaving a function's domain.
    pub const NAI: Interval = Interval { lo: f64::NAN, hi: f64::NAN };
    /// `[0, 0]`.
    pub const ZERO: Interval = Interval { lo: 0.0, hi: 0.0 };
    /// `[1, 1]`.
    pub const ONE: Interval = Interval { lo: 1.0, hi: 1.0 };
    /// The tightest enclosure of π, `[PI, next_up(PI)]` (the float `PI` is below π).
    pub const PI: Interval = Interval { lo: PI_LO, hi: PI_HI };

    /// `[lo, hi]`; NaI if `lo > hi`, either is NaN, `lo = +∞` or `hi = −∞` (the last two
    /// contain no real).
    #[inline]
    pub fn new(lo: f64, hi: f64) -> Interval {
        if lo <= hi && lo < f64::INFINITY && hi > f64::NEG_INFINITY {
            Interval { lo, hi }
        } else {
            Interval::NAI
        }
    }

    /// `[x, x]`; NaI for NaN or an infinite `x`.
    #[inline]
    pub fn point(x: f64) -> Interval {
        Interval::new(x, x)
    }

    /// Builds an interval from endpoints an operation has computed. They are valid by
    /// construction; a NaN here would be a bug, and is widened to be safe in release.
    #[inline]
    fn raw(lo: f64, hi: f64) -> Interval {
        debug_assert!(lo <= hi, "interval endpoints out of order: [{lo}, {hi}]");
        let lo = if lo.is_nan() { f64::NEG_INFINITY } else { lo };
        let hi = if hi.is_nan() { f64::INFINITY } else { hi };
        Interval { lo: lo.min(f64::MAX), hi: hi.max(f64::MIN) }
    }

    /// The lower endpoint (NaN for NaI).
    #[inline]
    pub fn lo(self) -> f64 {
        self.lo
    }

    /// The upper endpoint (NaN for NaI).
    #[inline]
    pub fn hi(self) -> f64 {
        self.hi
    }

    /// A float inside the interval, near its centre (0 for ENTIRE, ±`f64::MAX` for a
    /// half-infinite interval, NaN for NaI).
    pub fn mid(self) -> f64 {
        let (lo, hi) = (self.lo, self.hi);
        if self.is_nai() {
            return f64::NAN;
        }
        match (lo == f64::NEG_INFINITY, hi == f64::INFINITY) {
            (true, true) => 0.0,
            (true, false) => f64::MIN,
            (false, true) => f64::MAX,
            (false, false) => {
                let s = lo + hi;
                // Rounding is monotone, so (lo + hi) / 2 stays in [lo, hi] unless lo + hi overflows.
                let m = if s.is_finite() { s / 2.0 } else { lo / 2.0 + hi / 2.0 };
                m.clamp(lo, hi)
            }
        }
    }

    /// `hi − lo`, rounded up (NaN for NaI).
    pub fn width(self) -> f64 {
        add_up(self.hi, -self.lo)
    }

    /// `max |x|` over the interval (NaN for NaI).
    pub fn mag(self) -> f64 {
        self.lo.abs().max(self.hi.abs())
    }

    /// `min |x|` over the interval (NaN for NaI).
    pub fn mig(self) -> f64 {
        if self.is_nai() {
            f64::NAN
        } else if self.contains_zero() {
            0.0
        } else {
            self.lo.abs().min(self.hi.abs())
        }
    }

    /// Whether this is NaI.
    #[inline]
    pub fn is_nai(self) -> bool {
        self.lo.is_nan()
    }

    /// Whether both endpoints are finite (false for NaI).
    pub fn is_finite(self) -> bool {
        self.lo.is_finite() && self.hi.is_finite()
    }

    /// Whether `lo <= x <= hi` (false for NaI or a NaN `x`).
    pub fn contains(self, x: f64) -> bool {
        self.lo <= x && x <= self.hi
    }

    /// Whether 0 lies in the interval.
    pub fn contains_zero(self) -> bool {
        self.contains(0.0)
    }

    /// Whether `self ⊆ other` (false if either is NaI).
    pub fn is_subset_of(self, other: Interval) -> bool {
        other.lo <= self.lo && self.hi <= other.hi
    }

    /// The smallest interval containing both (NaI if either is NaI).
    pub fn hull(self, other: Interval) -> Interval {
        if self.is_nai() || other.is_nai() {
            Interval::NAI
        } else {
            Interval::raw(self.lo.min(other.lo), self.hi.max(other.hi))
        }
    }

    /// `self ∩ other`: `None` if they are disjoint, `Some(NAI)` if either is NaI (so the
    /// error propagates rather than reading as "disjoint").
    pub fn intersect(self, other: Interval) -> Option<Interval> {
        if self.is_nai() || other.is_nai() {
            return Some(Interval::NAI);
        }
        let (lo, hi) = (self.lo.max(other.lo), self.hi.min(other.hi));
        (lo <= hi).then(|| Interval::raw(lo, hi))
    }

    /// The two halves `[lo, mid]`, `[mid, hi]` (both NaI for NaI).
    pub fn bisect(self) -> (Interval, Interval) {
        if self.is_nai() {
            return (Interval::NAI, Interval::NAI);
        }
        let m = self.mid();
        (Interval::raw(self.lo, m), Interval::raw(m, self.hi))
    }

    /// `{x² : x ∈ self}`, tight: `[0, …]` when the interval contains 0.
    pub fn sqr(self) -> Interval {
        if self.is_nai() {
            return Interval::NAI;
        }
        let (mig, mag) = (self.mig(), self.mag());
        Interval::raw(mul_down(mig, mig).max(0.0), mul_up(mag, mag))
    }

    /// `xⁿ`, tight for even and odd `n` (`x⁰ = 1`, including `0⁰`); a negative `n` is the
    /// reciprocal of `x^|n|`, so an interval containing 0 gives a (half-)infinite result.
    pub fn powi(self, n: i32) -> Interval {
        if self.is_nai() {
            return Interval::NAI;
        }
        if n < 0 {
            return self.powi_unsigned(n.unsigned_abs()).recip();
        }
        self.powi_unsigned(n as u32)
    }

    fn powi_unsigned(self, n: u32) -> Interval {
        match n {
            0 => Interval::ONE,
            1 => self,
            _ if n.is_multiple_of(2) => Interval::raw(pow_down(self.mig(), n), pow_up(self.mag(), n)),
            // Odd: increasing; xⁿ = −(−x)ⁿ for negative x.
            _ => {
                let lo = if self.lo >= 0.0 { pow_down(self.lo, n) } else { -pow_up(-self.lo, n) };
                let hi = if self.hi >= 0.0 { pow_up(self.hi, n) } else { -pow_down(-self.hi, n) };
                Interval::raw(lo, hi)
            }
        }
    }

    /// `x^e = exp(e · ln x)`; NaI unless `self.lo() > 0`.
    pub fn powf(self, e: Interval) -> Interval {
        if self.is_nai() || e.is_nai() || self.lo <= 0.0 {
            return Interval::NAI;
        }
        (e * self.ln()).exp()
    }

    /// `1 / x`. ENTIRE if 0 is interior, `[1/b, +∞]` for `[0, b]`, `[−∞, 1/a]` for `[a, 0]`
    /// (and ENTIRE for `[0, 0]`, whose image is empty).
    pub fn recip(self) -> Interval {
        Interval::ONE / self
    }

    /// `√x`; NaI if `lo < 0`.
    pub fn sqrt(self) -> Interval {
        if self.is_nai() || self.lo < 0.0 {
            return Interval::NAI;
        }
        Interval::raw(sqrt_down(self.lo), sqrt_up(self.hi))
    }

    /// `eˣ`.
    pub fn exp(self) -> Interval {
        if self.is_nai() {
            return Interval::NAI;
        }
        Interval::raw(down_t(self.lo.exp()).max(0.0), up_t(self.hi.exp()))
    }

    /// The natural logarithm; NaI if `lo <= 0`.
    pub fn ln(self) -> Interval {
        if self.is_nai() || self.lo <= 0.0 {
            return Interval::NAI;
        }
        Interval::raw(down_t(self.lo.ln()), up_t(self.hi.ln()))
    }

    /// Integers `n` with `nπ/2` possibly inside the interval, as `[n_min, n_max]` (empty
    /// if `n_min > n_max`); `None` if the interval is unbounded or beyond the limit.
    /// Any `n` with `nπ/2 ∈ [a, b]` satisfies `lower(2a/π) ≤ n ≤ upper(2b/π)`.
    fn half_pi_multiples(self) -> Option<(i64, i64)> {
        if !self.is_finite() || self.mag() > TRIG_ARGUMENT_LIMIT {
            return None;
        }
        let two_over = |x: f64| Interval::point(2.0 * x) / Interval::PI;
        let n_min = two_over(self.lo).lo.ceil();
        let n_max = two_over(self.hi).hi.floor();
        Some((n_min as i64, n_max as i64))
    }

    /// The extremes reached if the function has its maximum at `nπ/2` for
    /// `n ≡ max_residue (mod 4)` and its minimum two quarter-turns later.
    fn extremes(self, max_residue: i64) -> Extremes {
        match self.half_pi_multiples() {
            None => Extremes { max: true, min: true },
            Some((n_min, n_max)) if n_max - n_min >= 3 => Extremes { max: true, min: true },
            Some((n_min, n_max)) => {
                let mut e = Extremes { max: false, min: false };
                for n in n_min..=n_max {
                    let r = (n - max_residue).rem_euclid(4);
                    e.max |= r == 0;
                    e.min |= r == 2;
                }
                e
            }
        }
    }

    /// A sine or cosine: monotone between critical points, with values in [−1, 1].
    fn trig(self, f: fn(f64) -> f64, max_residue: i64) -> Interval {
        if self.is_nai() {
            return Interval::NAI;
        }
        let e = self.extremes(max_residue);
        if e.max && e.min {
            return Interval::new(-1.0, 1.0);
        }
        let (fa, fb) = (f(self.lo), f(self.hi));
        let lo = if e.min { -1.0 } else { down_t(fa.min(fb)).max(-1.0) };
        let hi = if e.max { 1.0 } else { up_t(fa.max(fb)).min(1.0) };
        Interval::raw(lo, hi)
    }

    /// `sin x`: maxima at `π/2 + 2kπ`, minima at `−π/2 + 2kπ`; `[−1, 1]` for `|x| > 2⁵⁰`.
    pub fn sin(self) -> Interval {
        self.trig(f64::sin, 1)
    }

    /// `cos x`: maxima at `2kπ`, minima at `π + 2kπ`; `[−1, 1]` for `|x| > 2⁵⁰`.
    pub fn cos(self) -> Interval {
        self.trig(f64::cos, 0)
    }

    /// `tan x`; NaI if the interval may contain a pole `π/2 + kπ` (or `|x| > 2⁵⁰`).
    pub fn tan(self) -> Interval {
        if self.is_nai() {
            return Interval::NAI;
        }
        match self.half_pi_multiples() {
            // Poles are the odd n; between them tan is increasing.
            Some((n_min, n_max)) if n_min > n_max || (n_min == n_max && n_min % 2 == 0) => {
                Interval::raw(down_t(self.lo.tan()), up_t(self.hi.tan()))
            }
            _ => Interval::NAI,
        }
    }

    /// `asin x`; NaI unless the interval lies inside `[−1, 1]`.
    pub fn asin(self) -> Interval {
        if self.is_nai() || self.lo < -1.0 || self.hi > 1.0 {
            return Interval::NAI;
        }
        Interval::raw(down_t(self.lo.asin()).max(-HALF_PI_HI), up_t(self.hi.asin()).min(HALF_PI_HI))
    }

    /// `acos x` (decreasing); NaI unless the interval lies inside `[−1, 1]`.
    pub fn acos(self) -> Interval {
        if self.is_nai() || self.lo < -1.0 || self.hi > 1.0 {
            return Interval::NAI;
        }
        Interval::raw(down_t(self.hi.acos()).max(0.0), up_t(self.lo.acos()).min(PI_HI))
    }

    /// `atan x`.
    pub fn atan(self) -> Interval {
        if self.is_nai() {
            return Interval::NAI;
        }
        Interval::raw(down_t(self.lo.atan()).max(-HALF_PI_HI), up_t(self.hi.atan()).min(HALF_PI_HI))
    }

    /// `atan2(y, x)` with `self` as y, in `[−π, π]`. NaI if the box may contain the
    /// origin; an enclosure of `[−π, π]` if it meets the negative x axis and also has
    /// points below it (the angle jumps there from π to −π).
    pub fn atan2(self, x: Interval) -> Interval {
        let y = self;
        if y.is_nai() || x.is_nai() || (y.contains_zero() && x.contains_zero()) {
            return Interval::NAI;
        }
        if x.lo < 0.0 && y.lo < 0.0 && y.hi >= 0.0 {
            return Interval::raw(-PI_HI, PI_HI);
        }
        // The box is convex and misses the origin and the cut, so the extreme angles
        // are at corners. A real y = 0 has angle π on the negative axis: use +0, not −0.
        let fix = |v: f64| if v == 0.0 { 0.0 } else { v };
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for yy in [fix(y.lo), fix(y.hi)] {
            for xx in [fix(x.lo), fix(x.hi)] {
                let a = yy.atan2(xx);
                lo = lo.min(a);
                hi = hi.max(a);
            }
        }
        Interval::raw(down_t(lo).max(-PI_HI), up_t(hi).min(PI_HI))
    }

    /// `sinh x`.
    pub fn sinh(self) -> Interval {
        if self.is_nai() {
            return Interval::NAI;
        }
        Interval::raw(down_t(self.lo.sinh()), up_t(self.hi.sinh()))
    }

    /// `cosh x`: 1 at 0, increasing in `|x|`.
    pub fn cosh(self) -> Interval {
        if self.is_nai() {
            return Interval::NAI;
        }
        let lo = if self.contains_zero() { 1.0 } else { down_t(self.mig().cosh()).max(1.0) };
        Interval::raw(lo, up_t(self.mag().cosh()))
    }

    /// `tanh x`, in `[−1, 1]`.
    pub fn tanh(self) -> Interval {
        if self.is_nai() {
            return Interval::NAI;
        }
        Interval::raw(down_t(self.lo.tanh()).max(-1.0), up_t(self.hi.tanh()).min(1.0))
    }
}

impl fmt::Display for Interval {
    /// `[lo, hi]` with the shortest decimals that read back as the exact endpoints (so
    /// the printed interval is the enclosure itself), or `NaI`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.is_nai() {
            write!(f, "NaI")
        } else {
            write!(f, "[{:?}, {:?}]", self.lo, self.hi)
        }
    }
}

impl Neg for Interval {
    type Output = Interval;
    #[inline]
    fn neg(self) -> Interval {
        Interval { lo: -self.hi, hi: -self.lo }
    }
}

impl Add for Interval {
    type Output = Interval;
    #[inline]
    fn add(self, rhs: Interval) -> Interval {
        if self.is_nai() || rhs.is_nai() {
            return Interval::NAI;
        }
        // lo < +∞ and hi > −∞, so ∞ − ∞ cannot occur.
        Interval::raw(add_down(self.lo, rhs.lo), add_up(self.hi, rhs.hi))
    }
}

impl Sub for Interval {
    type Output = Interval;
    #[inline]
    fn sub(self, rhs: Interval) -> Interval {
        self + (-rhs)
    }
}

impl Mul for Interval {
    type Output = Interval;
    #[inline(always)]
    fn mul(self, rhs: Interval) -> Interval {
        if self.is_nai() || rhs.is_nai() {
            return Interval::NAI;
        }
        let (a, b) = (self, rhs);
        // By the signs of the factors, the end points that attain the exact extremes:
        // two rounded products instead of eight, except when both straddle 0 (the
        // verifier's branch and bound spends most of its time here).
        let (lo, hi) = if a.lo >= 0.0 {
            if b.lo >= 0.0 {
                (mul_down(a.lo, b.lo), mul_up(a.hi, b.hi))
            } else if b.hi <= 0.0 {
                (mul_down(a.hi, b.lo), mul_up(a.lo, b.hi))
            } else {
                (mul_down(a.hi, b.lo), mul_up(a.hi, b.hi))
            }
        } else if a.hi <= 0.0 {
            if b.lo >= 0.0 {
                (mul_down(a.lo, b.hi), mul_up(a.hi, b.lo))
            } else if b.hi <= 0.0 {
                (mul_down(a.hi, b.hi), mul_up(a.lo, b.lo))
            } else {
                (mul_down(a.lo, b.hi), mul_up(a.lo, b.lo))
            }
        } else if b.lo >= 0.0 {
            (mul_down(a.lo, b.hi), mul_up(a.hi, b.hi))
        } else if b.hi <= 0.0 {
            (mul_down(a.hi, b.lo), mul_up(a.lo, b.lo))
        } else {
            (mul_down(a.lo, b.hi).min(mul_down(a.hi, b.lo)), mul_up(a.lo, b.lo).max(mul_up(a.hi, b.hi)))
        };
        Interval::raw(lo, hi)
    }
}

impl Interval {
    /// `x·self`: the same interval, bit for bit, as `Interval::point(x) * self` and as
    /// `self * Interval::point(x)` (NaI when x is not finite), without the sign cases
    /// of a second interval. For x ≥ 0 the exact extremes are `x·lo` and `x·hi`, for
    /// x < 0 `x·hi` and `x·lo`: the product's cases for a point factor all reduce to
    /// these two, and both end points are rounded by the same routines.
    #[inline(always)]
    pub fn scaled(self, x: f64) -> Interval {
        if self.is_nai() || !x.is_finite() {
            return Interval::NAI;
        }
        if x >= 0.0 {
            Interval::raw(mul_down(x, self.lo), mul_up(x, self.hi))
        } else {
            Interval::raw(mul_down(x, self.hi), mul_up(x, self.lo))
        }
    }
}

impl Div for Interval {
    type Output = Interval;
    /// `a / b`. If `b` contains 0 the result is ENTIRE, or half-infinite where that is
    /// exact (`b = [0, d]` or `[c, 0]` and `a` on one side of 0), or `[0, 0]` for
    /// `a = [0, 0]`; never a panic.
    fn div(self, rhs: Interval) -> Interval {
        let (a, b) = (self, rhs);
        if a.is_nai() || b.is_nai() {
            return Interval::NAI;
        }
        if b.lo > 0.0 {
            // lo uses only a.lo (< +∞) and hi only a.hi (> −∞): no ∞/∞.
            // The sign of the quotient is known, so an underflow cannot cross 0.
            let (lo, hi) = if a.lo >= 0.0 {
                (div_down(a.lo, b.hi).max(0.0), div_up(a.hi, b.lo))
            } else if a.hi <= 0.0 {
                (div_down(a.lo, b.lo), div_up(a.hi, b.hi).min(0.0))
            } else {
                (div_down(a.lo, b.lo), div_up(a.hi, b.lo))
            };
            return Interval::raw(lo, hi);
        }
        if b.hi < 0.0 {
            return -(a / -b);
        }
        // 0 ∈ b.
        if b.lo == 0.0 && b.hi == 0.0 {
            return Interval::ENTIRE;
        }
        if a.lo == 0.0 && a.hi == 0.0 {
            return Interval::ZERO;
        }
        if b.lo < 0.0 && b.hi > 0.0 {
            return Interval::ENTIRE;
        }
        if b.hi == 0.0 {
            // b = [c, 0], c < 0.
            return -(a / -b);
        }
        // b = [0, d], d > 0: the quotient over y ∈ (0, d].
        let d = b.hi;
        if a.lo > 0.0 {
            Interval::raw(div_down(a.lo, d), f64::INFINITY)
        } else if a.hi < 0.0 {
            Interval::raw(f64::NEG_INFINITY, div_up(a.hi, d))
        } else if a.lo == 0.0 {
            Interval::raw(0.0, f64::INFINITY)
        } else if a.hi == 0.0 {
            Interval::raw(f64::NEG_INFINITY, 0.0)
        } else {
            Interval::ENTIRE
        }
    }
}

macro_rules! scalar_ops {
    ($($trait:ident $method:ident $assign_trait:ident $assign_method:ident),*) => {$(
        impl $trait<f64> for Interval {
            type Output = Interval;
            fn $method(self, rhs: f64) -> Interval {
                self.$method(Interval::point(rhs))
            }
        }
        impl $trait<Interval> for f64 {
            type Output = Interval;
            fn $method(self, rhs: Interval) -> Interval {
                Interval::point(self).$method(rhs)
            }
        }
        impl $assign_trait for Interval {
            #[inline]
            fn $assign_method(&mut self, rhs: Interval) {
                *self = (*self).$method(rhs);
            }
        }
        impl $assign_trait<f64> for Interval {
            fn $assign_method(&mut self, rhs: f64) {
                *self = (*self).$method(Interval::point(rhs));
            }
        }
    )*};
}

scalar_ops!(
    Add add AddAssign add_assign,
    Sub sub SubAssign sub_assign,
    Mul mul MulAssign mul_assign,
    Div div DivAssign div_assign
);

#[cfg(test)]
mod tests {
    use super::*;

    fn iv(lo: f64, hi: f64) -> Interval {
        Interval::new(lo, hi)
    }

    /// The sign cases of `*` against the rounded products of all four end-point
    /// pairs, on every combination of signs, zeros (signed), infinities and straddles.
    #[test]
    fn mul_by_sign_cases_matches_the_four_products() {
        let reference = |a: Interval, b: Interval| {
            let pairs = [(a.lo, b.lo), (a.lo, b.hi), (a.hi, b.lo), (a.hi, b.hi)];
            let lo = pairs.iter().map(|&(x, y)| mul_down(x, y)).fold(f64::INFINITY, f64::min);
            let hi = pairs.iter().map(|&(x, y)| mul_up(x, y)).fold(f64::NEG_INFINITY, f64::max);
            Interval::raw(lo, hi)
        };
        let ends = [f64::NEG_INFINITY, -3.7, -1.0 / 3.0, -0.0, 0.0, 0.1, 2.0, 1e300, f64::INFINITY];
        let mut all = Vec::new();
        for &lo in &ends {
            for &hi in &ends {
                let x = Interval::new(lo, hi);
                if !x.is_nai() {
                    all.push(x);
                }
            }
        }
        for &a in &all {
            for &b in &all {
                let (p, r) = (a * b, reference(a, b));
                assert!(p.lo().to_bits() == r.lo().to_bits() || p.lo() == r.lo(), "{a} * {b}: {p} vs {r}");
                assert!(p.hi().to_bits() == r.hi().to_bits() || p.hi() == r.hi(), "{a} * {b}: {p} vs {r}");
            }
        }
    }

    #[test]
    fn pi_constant_encloses_pi() {
        // π = PI + 1.2246467991473532e-16 (the next term of its double-double expansion).
        let tail = 1.2246467991473532e-16;
        assert!(Interval::PI.lo() < Interval::PI.hi());
        assert!(Interval::PI.lo() == std::f64::consts::PI && tail > 0.0);
        assert!(Interval::PI.hi() - std::f64::consts::PI > tail);
    }

    #[test]
    fn constructor_rejects_empty_and_nan() {
        assert!(iv(2.0, 1.0).is_nai());
        assert!(iv(f64::NAN, 1.0).is_nai());
        assert!(Interval::point(f64::NAN).is_nai());
        assert!(Interval::point(f64::INFINITY).is_nai());
        assert!(!iv(f64::NEG_INFINITY, f64::INFINITY).is_nai());
        assert_eq!(iv(1.0, 2.0).lo(), 1.0);
        assert_eq!(iv(1.0, 2.0).hi(), 2.0);
    }

    #[test]
    fn sin_over_one_two_reaches_one() {
        let s = iv(1.0, 2.0).sin();
        assert_eq!(s.hi(), 1.0);
        // min is sin(1) = 0.8414709848078965 (sin 2 = 0.909…).
        assert!(s.lo() <= 0.841_470_984_807_896_5 && s.lo() > 0.841_470_984_807_89);
    }

    #[test]
    fn cos_over_three_reaches_minus_one() {
        let c = iv(3.0, 3.2).cos();
        assert_eq!(c.lo(), -1.0);
        // max is cos(3) = −0.9899924966004454 (cos 3.2 = −0.998…).
        assert!(c.hi() >= -0.989_992_496_600_445_4 && c.hi() < -0.989_992_496_6);
    }

    #[test]
    fn monotone_trig_pieces_do_not_reach_extremes() {
        let s = iv(0.1, 1.5).sin();
        assert!(s.hi() < 1.0 && s.hi() >= 1.5f64.sin());
        let c = iv(0.1, 3.0).cos();
        assert!(c.lo() > -1.0 && c.hi() < 1.0);
        // [π/2 ± tiny] as floats: the float FRAC_PI_2 lies just below π/2, but the
        // rigorous test cannot tell, so 1 is included.
        let h = Interval::point(std::f64::consts::FRAC_PI_2).sin();
        assert_eq!(h.hi(), 1.0);
        assert!(iv(-7.0, 0.0).sin() == iv(-1.0, 1.0));
        assert_eq!(iv(1e300, 1e300).sin(), iv(-1.0, 1.0));
    }

    #[test]
    fn sqr_and_powi_are_tight() {
        let s = iv(-2.0, 1.0).sqr();
        assert_eq!(s.lo(), 0.0);
        // Exact products are not widened (the FMA residual shows them exact).
        assert_eq!(s.hi(), 4.0);
        assert_eq!(iv(-2.0, 1.0).powi(3), iv(-8.0, 1.0));
        assert_eq!(iv(-2.0, 1.0).powi(4), iv(0.0, 16.0));
        assert_eq!(iv(-3.0, -2.0).powi(2), iv(4.0, 9.0));
        // 0.1³ is not a float: outward by one step on each side of the nearest.
        let t = Interval::point(0.1).powi(3);
        assert!(t.lo() < t.hi() && t.width() < 1e-18);
        assert_eq!(iv(-3.0, 5.0).powi(0), Interval::ONE);
        let r = iv(-1.0, 2.0).powi(-2);
        assert!(r.lo() <= 0.25 && r.lo() > 0.249 && r.hi() == f64::INFINITY);
        assert_eq!(iv(-1.0, 2.0).powi(-1), Interval::ENTIRE);
    }

    #[test]
    fn recip_and_division_by_zero_containing_intervals() {
        let r = iv(0.0, 1.0).recip();
        assert!(r.lo() <= 1.0 && r.lo() > 0.999 && r.hi() == f64::INFINITY);
        let r = iv(-2.0, 0.0).recip();
        assert!(r.hi() >= -0.5 && r.hi() < -0.499 && r.lo() == f64::NEG_INFINITY);
        assert_eq!(iv(-1.0, 1.0).recip(), Interval::ENTIRE);
        assert_eq!(Interval::ZERO.recip(), Interval::ENTIRE);
        assert_eq!(Interval::ZERO / iv(-1.0, 1.0), Interval::ZERO);
        assert_eq!(iv(0.0, 1.0) / iv(0.0, 1.0), iv(0.0, f64::INFINITY));
        assert_eq!(iv(-1.0, 1.0) / iv(0.0, 1.0), Interval::ENTIRE);
        let q = iv(1.0, 2.0) / iv(-4.0, -2.0);
        assert!(q.lo() <= -1.0 && q.hi() >= -0.25 && q.width() < 0.750_001);
    }

    #[test]
    fn arithmetic_is_outward_and_exact_with_zero() {
        let s = Interval::point(0.1) + Interval::point(0.2);
        assert!(s.lo() < 0.1 + 0.2 && s.hi() >= 0.1 + 0.2);
        assert_eq!(Interval::ZERO * iv(-3.0, 7.0), Interval::ZERO);
        assert_eq!(iv(2.0, 3.0) + Interval::ZERO, iv(2.0, 3.0));
        assert_eq!(iv(0.0, 1.0) * iv(1.0, f64::INFINITY), iv(0.0, f64::INFINITY));
        assert_eq!(iv(-1.0, 1.0) * iv(0.0, f64::INFINITY), Interval::ENTIRE);
        let m = iv(-1.0, 2.0) * iv(-3.0, 4.0);
        assert!(m.lo() <= -6.0 && m.lo() > -6.000_001 && m.hi() >= 8.0 && m.hi() < 8.000_001);
        // Overflow leaves a finite, valid lower bound.
        let big = Interval::point(f64::MAX) + Interval::point(f64::MAX);
        assert_eq!(big.lo(), f64::MAX);
        assert_eq!(big.hi(), f64::INFINITY);
        assert_eq!((2.0 - iv(0.0, 1.0)).hi(), 2.0);
    }

    #[test]
    fn domain_edges() {
        assert_eq!(iv(0.0, 4.0).sqrt().lo(), 0.0);
        assert!(iv(0.0, 4.0).sqrt().hi() >= 2.0);
        assert!(iv(-1e-300, 4.0).sqrt().is_nai());
        assert!(iv(0.0, 1.0).ln().is_nai());
        let l = iv(1e-300, 1.0).ln();
        assert!(l.lo() <= -690.775_527_898_213_7 && l.hi() >= 0.0);
        let a = iv(-1.0, 1.0).asin();
        assert!(a.lo() <= -std::f64::consts::FRAC_PI_2 && a.hi() >= std::f64::consts::FRAC_PI_2);
        assert!(a.hi() <= HALF_PI_HI);
        assert!(iv(-1.0, 1.000_000_1).asin().is_nai());
        let c = iv(-1.0, 1.0).acos();
        assert_eq!(c.lo(), 0.0);
        assert!(c.hi() >= std::f64::consts::PI && c.hi() <= PI_HI);
        assert!(iv(-1.5, -1.0).acos().is_nai());
        assert_eq!(iv(-2.0, 3.0).cosh().lo(), 1.0);
        assert!(iv(-2.0, 3.0).exp().lo() > 0.0);
        assert_eq!(iv(f64::NEG_INFINITY, 0.0).exp().lo(), 0.0);
    }

    #[test]
    fn tan_rejects_poles() {
        assert!(iv(1.0, 2.0).tan().is_nai());
        assert!(Interval::point(std::f64::consts::FRAC_PI_2).tan().is_nai());
        let t = iv(-1.0, 1.0).tan();
        assert!(t.lo() <= -(1.0f64.tan()) && t.hi() >= 1.0f64.tan());
        let t = iv(2.0, 4.0).tan();
        assert!(t.contains(std::f64::consts::PI.tan()) && t.contains(2.0f64.tan()));
    }

    #[test]
    fn atan2_branch_cut_and_origin() {
        assert!(iv(-1.0, 1.0).atan2(iv(-1.0, 1.0)).is_nai());
        assert!(iv(0.0, 0.0).atan2(iv(0.0, 1.0)).is_nai());
        let w = iv(-1.0, 1.0).atan2(iv(-2.0, -1.0));
        assert!(w.lo() <= -std::f64::consts::PI && w.hi() >= std::f64::consts::PI);
        // y ∈ [−0, 1] on the negative axis: the angle is π (not −π) at y = 0.
        let u = iv(-0.0, 1.0).atan2(iv(-2.0, -1.0));
        assert!(u.hi() >= std::f64::consts::PI && u.lo() > 2.0);
        let q = iv(1.0, 2.0).atan2(iv(1.0, 2.0));
        assert!(q.contains((0.5f64).atan()) && q.contains(2.0f64.atan()));
        assert!(q.width() < 2.0f64.atan() - 0.5f64.atan() + 2e-15);
    }

    #[test]
    fn nai_propagates_everywhere() {
        let n = Interval::NAI;
        let x = iv(1.0, 2.0);
        for r in [
            n + x,
            x - n,
            n * x,
            x / n,
            -n,
            n.sqr(),
            n.powi(3),
            n.powi(0),
            x.powf(n),
            n.recip(),
            n.sqrt(),
            n.exp(),
            n.ln(),
            n.sin(),
            n.cos(),
            n.tan(),
            n.asin(),
            n.acos(),
            n.atan(),
            n.atan2(x),
            x.atan2(n),
            n.sinh(),
            n.cosh(),
            n.tanh(),
            n.hull(x),
            n.bisect().0,
            x.intersect(n).unwrap(),
            n + 1.0,
            1.0 / n,
        ] {
            assert!(r.is_nai(), "{r}");
        }
        assert!(!n.contains(1.0) && !n.is_subset_of(Interval::ENTIRE) && !n.is_finite());
        for v in [n.mid(), n.width(), n.mag(), n.mig(), n.lo(), n.hi()] {
            assert!(v.is_nan());
        }
        assert_eq!(format!("{n}"), "NaI");
        assert_eq!(format!("{}", iv(0.1, 2.0)), "[0.1, 2.0]");
    }

    #[test]
    fn helpers() {
        let x = iv(-3.0, 2.0);
        assert_eq!((x.mag(), x.mig()), (3.0, 0.0));
        assert_eq!(iv(2.0, 5.0).mig(), 2.0);
        assert_eq!(x.mid(), -0.5);
        assert!(x.width() >= 5.0);
        let (a, b) = x.bisect();
        assert_eq!((a.hi(), b.lo()), (-0.5, -0.5));
        assert_eq!(Interval::ENTIRE.mid(), 0.0);
        assert!(iv(0.0, f64::INFINITY).bisect().1.contains(f64::MAX));
        assert_eq!(iv(f64::MAX, f64::MAX).mid(), f64::MAX);
        let t = 5e-324;
        assert_eq!(iv(t, t).mid(), t);
        assert_eq!(iv(1.0, 3.0).intersect(iv(2.0, 5.0)), Some(iv(2.0, 3.0)));
        assert_eq!(iv(1.0, 3.0).intersect(iv(4.0, 5.0)), None);
        assert_eq!(iv(1.0, 3.0).hull(iv(4.0, 5.0)), iv(1.0, 5.0));
        assert!(iv(1.0, 2.0).is_subset_of(iv(0.0, 2.0)) && !iv(1.0, 3.0).is_subset_of(iv(0.0, 2.0)));
        let mut acc = Interval::ZERO;
        acc += 1.0;
        acc *= iv(2.0, 3.0);
        assert!(acc.contains(2.0) && acc.contains(3.0));
    }
}
