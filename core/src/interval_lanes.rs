//! Interval sums of products, many at once: `acc[j] + b[j]·x` for every j, with the
//! end points stored apart (`lo` and `hi` slices). Each result is the interval that
//! [`Interval`](crate::interval::Interval)'s operators give, bit for bit: the same
//! roundings (TwoSum and a fused residual pick the direction, one step outward where
//! the rounding went inward or the residual is not reliable), the same clamping and
//! the same NaI. What differs is the form: every step is a select, not a branch, so
//! the compiler runs the j side by side in vectors (four to a register in the FMA/AVX2
//! builds of [`crate::wide`]).
//!
//! Why: a sampled loop's proof tests `Q ≻ 0` at the vertices of every sub-box, and its
//! products there (`PN`, `Nᵀ(PN)`, `SᵀQS`) are nearly two thousand such sums per
//! vertex.

#[cfg(test)]
use crate::interval::Interval;

/// Above this magnitude the error terms of `+` and `×` are exactly representable
/// (`interval`'s threshold).
const NO_UNDERFLOW: f64 = f64::from_bits((1023 - 300) << 52); // 2^-300
const SIGN: u64 = 1 << 63;

/// `f64::next_down`, as selects.
#[inline(always)]
fn next_down(x: f64) -> f64 {
    let bits = x.to_bits();
    let abs = bits & !SIGN;
    let stepped = if abs == 0 {
        (-f64::from_bits(1)).to_bits()
    } else if bits == abs {
        bits.wrapping_sub(1)
    } else {
        bits.wrapping_add(1)
    };
    let keep = x.is_nan() | (bits == f64::NEG_INFINITY.to_bits());
    f64::from_bits(if keep { bits } else { stepped })
}

/// `f64::next_up`, as selects.
#[inline(always)]
fn next_up(x: f64) -> f64 {
    let bits = x.to_bits();
    let abs = bits & !SIGN;
    let stepped = if abs == 0 {
        1
    } else if bits == abs {
        bits.wrapping_add(1)
    } else {
        bits.wrapping_sub(1)
    };
    let keep = x.is_nan() | (bits == f64::INFINITY.to_bits());
    f64::from_bits(if keep { bits } else { stepped })
}

/// The rounding error of `s = x + y` (TwoSum), for finite s.
#[inline(always)]
fn two_sum_err(x: f64, y: f64, s: f64) -> f64 {
    let yy = s - x;
    let xx = s - yy;
    (x - xx) + (y - yy)
}

#[inline(always)]
fn add_down(x: f64, y: f64) -> f64 {
    let s = x + y;
    if s.is_finite() & (two_sum_err(x, y, s) >= 0.0) {
        s
    } else {
        next_down(s)
    }
}

#[inline(always)]
fn add_up(x: f64, y: f64) -> f64 {
    let s = x + y;
    if s.is_finite() & (two_sum_err(x, y, s) <= 0.0) {
        s
    } else {
        next_up(s)
    }
}

/// Whether the fused residual of `p = x·y` is reliable.
#[inline(always)]
fn reliable(p: f64) -> bool {
    p.is_finite() & (p.abs() >= NO_UNDERFLOW)
}

#[inline(always)]
fn mul_down(x: f64, y: f64) -> f64 {
    let p = x * y;
    let exact = reliable(p) & (x.mul_add(y, -p) >= 0.0);
    let r = if exact { p } else { next_down(p) };
    if (x == 0.0) | (y == 0.0) {
        0.0
    } else {
        r
    }
}

#[inline(always)]
fn mul_up(x: f64, y: f64) -> f64 {
    let p = x * y;
    let exact = reliable(p) & (x.mul_add(y, -p) <= 0.0);
    let r = if exact { p } else { next_up(p) };
    if (x == 0.0) | (y == 0.0) {
        0.0
    } else {
        r
    }
}

/// [`Interval`]'s construction from computed end points: NaN widened, `lo ≤ MAX`,
/// `hi ≥ MIN`.
#[inline(always)]
fn raw(lo: f64, hi: f64) -> (f64, f64) {
    let lo = if lo.is_nan() { f64::NEG_INFINITY } else { lo };
    let hi = if hi.is_nan() { f64::INFINITY } else { hi };
    (lo.min(f64::MAX), hi.max(f64::MIN))
}

/// `acc[j] ← acc[j] + b[j]·x` for every j: the same intervals, bit for bit, as
/// `Interval::new(acc_lo[j], acc_hi[j]) + Interval::new(b_lo[j], b_hi[j]).scaled(x)`
/// on intervals (NaI where either is NaI, or x is not finite). All four slices have
/// the same length.
#[inline(always)]
pub fn add_scaled(acc_lo: &mut [f64], acc_hi: &mut [f64], b_lo: &[f64], b_hi: &[f64], x: f64) {
    let n = acc_lo.len();
    let (acc_hi, b_lo, b_hi) = (&mut acc_hi[..n], &b_lo[..n], &b_hi[..n]);
    let finite = x.is_finite();
    // The end points of b that attain x·b's extremes.
    let (lo_of, hi_of) = if x >= 0.0 { (b_lo, b_hi) } else { (b_hi, b_lo) };
    for j in 0..n {
        let (al, ah) = (acc_lo[j], acc_hi[j]);
        let (pl, ph) = raw(mul_down(x, lo_of[j]), mul_up(x, hi_of[j]));
        let (sl, sh) = raw(add_down(al, pl), add_up(ah, ph));
        // NaI: a NaN lower end (an interval's never is otherwise).
        let nai = !finite | al.is_nan() | b_lo[j].is_nan();
        acc_lo[j] = if nai { f64::NAN } else { sl };
        acc_hi[j] = if nai { f64::NAN } else { sh };
    }
}

/// `acc[j] ← acc[j] + b·xs[j]` for every j: the same intervals, bit for bit, as
/// `Interval::new(acc_lo[j], acc_hi[j]) + b.scaled(xs[j])` (NaI where acc or b is
/// NaI, or `xs[j]` is not finite). The three slices have the same length.
#[inline(always)]
pub fn add_scaled_each(acc_lo: &mut [f64], acc_hi: &mut [f64], b_lo: f64, b_hi: f64, xs: &[f64]) {
    let n = acc_lo.len();
    let (acc_hi, xs) = (&mut acc_hi[..n], &xs[..n]);
    let b_nai = b_lo.is_nan();
    for j in 0..n {
        let (al, ah, x) = (acc_lo[j], acc_hi[j], xs[j]);
        let up = x >= 0.0;
        let (lo_of, hi_of) = (if up { b_lo } else { b_hi }, if up { b_hi } else { b_lo });
        let (pl, ph) = raw(mul_down(x, lo_of), mul_up(x, hi_of));
        let (sl, sh) = raw(add_down(al, pl), add_up(ah, ph));
        let nai = !x.is_finite() | al.is_nan() | b_nai;
        acc_lo[j] = if nai { f64::NAN } else { sl };
        acc_hi[j] = if nai { f64::NAN } else { sh };
    }
}

/// `Interval`'s product `[al, ah]·[bl, bh]` (valid intervals): by the signs of the
/// factors, the end points that attain the exact extremes (both straddling 0: the
/// extremes of two pairs), as selects on b's signs.
#[inline(always)]
fn product(al: f64, ah: f64, bl: f64, bh: f64) -> (f64, f64) {
    let (b_pos, b_neg) = (bl >= 0.0, bh <= 0.0);
    if al >= 0.0 {
        let lo = mul_down(if b_pos { al } else { ah }, bl);
        let hi = mul_up(if !b_pos & b_neg { al } else { ah }, bh);
        (lo, hi)
    } else if ah <= 0.0 {
        let lo = mul_down(if !b_pos & b_neg { ah } else { al }, bh);
        let hi = mul_up(if b_pos { ah } else { al }, bl);
        (lo, hi)
    } else {
        let (l1, l2) = (mul_down(al, bh), mul_down(ah, bl));
        let (h1, h2) = (mul_up(al, bl), mul_up(ah, bh));
        let lo = if b_pos {
            l1
        } else if b_neg {
            l2
        } else {
            l1.min(l2)
        };
        let hi = if b_pos {
            h2
        } else if b_neg {
            h1
        } else {
            h1.max(h2)
        };
        (lo, hi)
    }
}

/// `acc[j] ← acc[j] + a·b[j]` for every j: the same intervals, bit for bit, as
/// `Interval::new(acc_lo[j], acc_hi[j]) + a * Interval::new(b_lo[j], b_hi[j])` (NaI
/// where any of them is NaI). The product's sign cases of a are taken once, those of
/// each `b[j]` by selects. The four slices have the same length.
#[inline(always)]
pub fn add_product(acc_lo: &mut [f64], acc_hi: &mut [f64], (al, ah): (f64, f64), b_lo: &[f64], b_hi: &[f64]) {
    let n = acc_lo.len();
    let (acc_hi, b_lo, b_hi) = (&mut acc_hi[..n], &b_lo[..n], &b_hi[..n]);
    let a_nai = al.is_nan();
    for j in 0..n {
        let (acl, ach, bl, bh) = (acc_lo[j], acc_hi[j], b_lo[j], b_hi[j]);
        let (pl, ph) = product(al, ah, bl, bh);
        let (pl, ph) = raw(pl, ph);
        let (sl, sh) = raw(add_down(acl, pl), add_up(ach, ph));
        let nai = a_nai | acl.is_nan() | bl.is_nan();
        acc_lo[j] = if nai { f64::NAN } else { sl };
        acc_hi[j] = if nai { f64::NAN } else { sh };
    }
}

/// `add_scaled` on [`Interval`]s, one at a time: the reference.
#[cfg(test)]
fn add_scaled_reference(acc: Interval, b: Interval, x: f64) -> Interval {
    acc + b.scaled(x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Floats of every kind: any bit pattern, and the edges (zeros, the smallest
    /// subnormals, the underflow threshold's neighbours, the largest finite, infinities).
    fn any_float() -> impl Strategy<Value = f64> {
        prop_oneof![
            3 => any::<u64>().prop_map(f64::from_bits),
            3 => -1e6f64..1e6,
            2 => prop::sample::select(vec![
                0.0,
                -0.0,
                f64::from_bits(1),
                -f64::from_bits(1),
                NO_UNDERFLOW,
                NO_UNDERFLOW.next_down(),
                -NO_UNDERFLOW,
                1e-160,
                -1e-160,
                f64::MAX,
                -f64::MAX,
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::NAN,
                1.0,
                -1.0,
                0.1,
                1.0 / 3.0,
            ]),
        ]
    }

    /// Intervals of every kind: from two floats (NaI when they do not make one).
    fn any_interval() -> impl Strategy<Value = Interval> {
        prop_oneof![
            4 => (any_float(), any_float()).prop_map(|(a, b)| Interval::new(a.min(b), a.max(b))),
            2 => (-1e3f64..1e3, 0.0f64..1e-3).prop_map(|(a, w)| Interval::new(a, a + w)),
            1 => any_float().prop_map(Interval::point),
            1 => Just(Interval::NAI),
            1 => Just(Interval::ENTIRE),
        ]
    }

    fn bits(x: Interval) -> (u64, u64) {
        (x.lo().to_bits(), x.hi().to_bits())
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(4096))]

        /// Products of intervals, lane by lane: the interval operators' results, bit for
        /// bit, for every sign case of both factors.
        #[test]
        fn lanes_of_products_are_the_interval_operators(
            lanes in prop::collection::vec((any_interval(), any_interval()), 1..11),
            a in any_interval(),
        ) {
            let (mut lo, mut hi): (Vec<f64>, Vec<f64>) = lanes.iter().map(|(c, _)| (c.lo(), c.hi())).unzip();
            let (blo, bhi): (Vec<f64>, Vec<f64>) = lanes.iter().map(|(_, b)| (b.lo(), b.hi())).unzip();
            add_product(&mut lo, &mut hi, (a.lo(), a.hi()), &blo, &bhi);
            for (j, (c, b)) in lanes.iter().enumerate() {
                let want = *c + a * *b;
                prop_assert_eq!((lo[j].to_bits(), hi[j].to_bits()), bits(want), "{:?} + {:?}·{:?}", c, a, b);
            }
        }

        /// With a factor per lane, the interval operators' results, bit for bit.
        #[test]
        fn lanes_with_their_own_factors_are_the_interval_operators(
            lanes in prop::collection::vec((any_interval(), any_float()), 1..11),
            b in any_interval(),
        ) {
            let (mut lo, mut hi): (Vec<f64>, Vec<f64>) = lanes.iter().map(|(a, _)| (a.lo(), a.hi())).unzip();
            let xs: Vec<f64> = lanes.iter().map(|(_, x)| *x).collect();
            add_scaled_each(&mut lo, &mut hi, b.lo(), b.hi(), &xs);
            for (j, (a, x)) in lanes.iter().enumerate() {
                let want = add_scaled_reference(*a, b, *x);
                prop_assert_eq!((lo[j].to_bits(), hi[j].to_bits()), bits(want), "{:?} + {:?}·{:?}", a, b, x);
            }
        }

        /// The selects are `next_down` and `next_up`, on every bit pattern.
        #[test]
        fn the_steps_are_the_standard_ones(x in any_float()) {
            prop_assert_eq!(next_down(x).to_bits(), x.next_down().to_bits());
            prop_assert_eq!(next_up(x).to_bits(), x.next_up().to_bits());
        }

        /// Lane by lane, the interval operators' results, bit for bit.
        #[test]
        fn lanes_are_the_interval_operators(
            pairs in prop::collection::vec((any_interval(), any_interval()), 1..11),
            x in any_float(),
        ) {
            let (mut lo, mut hi): (Vec<f64>, Vec<f64>) = pairs.iter().map(|(a, _)| (a.lo(), a.hi())).unzip();
            let (blo, bhi): (Vec<f64>, Vec<f64>) = pairs.iter().map(|(_, b)| (b.lo(), b.hi())).unzip();
            add_scaled(&mut lo, &mut hi, &blo, &bhi, x);
            for (j, (a, b)) in pairs.iter().enumerate() {
                let want = add_scaled_reference(*a, *b, x);
                prop_assert_eq!((lo[j].to_bits(), hi[j].to_bits()), bits(want), "{:?} + {:?}·{:?}", a, b, x);
            }
        }
    }
}
