//! Property tests of `formation_core::interval`: every enclosure contains the exact
//! result at points drawn from the arguments (endpoints, midpoints, interior points),
//! judged by independent oracles: exact error-free transformations for `+ − ×` (TwoSum,
//! and Dekker's TwoProduct without FMA, while the implementation uses FMA), and
//! double-double evaluations (about 32 digits) for `÷`, `√` and the elementary
//! functions. Each enclosure must also be reasonably tight.

use formation_core::interval::Interval;
use proptest::prelude::*;
use std::f64::consts::{FRAC_PI_2, LN_2, PI};

// ---------------------------------------------------------------- double-double oracle

/// An unevaluated sum `hi + lo`, `|lo| <= ulp(hi)/2`.
#[derive(Clone, Copy, Debug)]
struct Dd {
    hi: f64,
    lo: f64,
}

fn two_sum(a: f64, b: f64) -> Dd {
    let s = a + b;
    let bb = s - a;
    let e = (a - (s - bb)) + (b - bb);
    Dd { hi: s, lo: e }
}

fn fast_two_sum(a: f64, b: f64) -> Dd {
    let s = a + b;
    Dd { hi: s, lo: b - (s - a) }
}

/// Veltkamp splitting: `x = hi + lo` with 26-bit halves.
fn split(x: f64) -> (f64, f64) {
    let c = 134_217_729.0 * x; // 2^27 + 1
    let hi = c - (c - x);
    (hi, x - hi)
}

/// Dekker's TwoProduct, independent of FMA: `a·b = hi + lo` exactly (no over/underflow).
fn two_prod(a: f64, b: f64) -> Dd {
    let p = a * b;
    let (ah, al) = split(a);
    let (bh, bl) = split(b);
    let e = ((ah * bh - p) + ah * bl + al * bh) + al * bl;
    Dd { hi: p, lo: e }
}

impl Dd {
    fn f(x: f64) -> Dd {
        Dd { hi: x, lo: 0.0 }
    }
    fn add(self, o: Dd) -> Dd {
        let s = two_sum(self.hi, o.hi);
        let t = two_sum(self.lo, o.lo);
        let r = fast_two_sum(s.hi, s.lo + t.hi);
        fast_two_sum(r.hi, r.lo + t.lo)
    }
    fn neg(self) -> Dd {
        Dd { hi: -self.hi, lo: -self.lo }
    }
    fn sub(self, o: Dd) -> Dd {
        self.add(o.neg())
    }
    fn mul(self, o: Dd) -> Dd {
        let p = two_prod(self.hi, o.hi);
        fast_two_sum(p.hi, p.lo + (self.hi * o.lo + self.lo * o.hi))
    }
    fn mul_f(self, x: f64) -> Dd {
        self.mul(Dd::f(x))
    }
    fn div(self, o: Dd) -> Dd {
        let q1 = self.hi / o.hi;
        let r = self.sub(o.mul_f(q1));
        let q2 = r.hi / o.hi;
        let r = r.sub(o.mul_f(q2));
        let q3 = r.hi / o.hi;
        fast_two_sum(q1, q2).add(Dd::f(q3))
    }
    fn sqrt(self) -> Dd {
        if self.hi <= 0.0 {
            return Dd::f(0.0);
        }
        let r = self.hi.sqrt();
        let c = self.sub(two_prod(r, r)).hi / (2.0 * r);
        fast_two_sum(r, c)
    }
}

const HALF_PI_3: [f64; 3] = [FRAC_PI_2, 6.123_233_995_736_766e-17, -1.497_384_904_859_169_8e-33];
const LN2_3: [f64; 3] = [LN_2, 2.319_046_813_846_299_6e-17, 5.707_708_438_416_212e-34];

/// `x − k·c` for a constant given to triple precision.
fn reduce(x: Dd, k: f64, c: [f64; 3]) -> Dd {
    x.sub(two_prod(k, c[0])).sub(two_prod(k, c[1])).sub(Dd::f(k * c[2]))
}

/// `(sin r, cos r)` by Taylor series, `|r| <= π/4`.
fn sin_cos_taylor(r: Dd) -> (Dd, Dd) {
    let (mut s, mut c) = (Dd::f(0.0), Dd::f(0.0));
    let mut term = Dd::f(1.0); // r^n / n!
    for n in 0..40 {
        if n > 0 {
            term = term.mul(r).div(Dd::f(n as f64));
        }
        let sign = if (n / 2) % 2 == 0 { 1.0 } else { -1.0 };
        let t = term.mul_f(sign);
        if n % 2 == 0 {
            c = c.add(t);
        } else {
            s = s.add(t);
        }
    }
    (s, c)
}

/// `(sin x, cos x)` in double-double, for moderate `|x|` (≲ 1e4).
fn sin_cos_dd(x: Dd) -> (Dd, Dd) {
    let k = (x.hi / FRAC_PI_2).round();
    let (s, c) = sin_cos_taylor(reduce(x, k, HALF_PI_3));
    match (k as i64).rem_euclid(4) {
        0 => (s, c),
        1 => (c, s.neg()),
        2 => (s.neg(), c.neg()),
        _ => (c.neg(), s),
    }
}

/// `eˣ` in double-double, for `|x| <= 700`.
fn exp_dd(x: Dd) -> Dd {
    let k = (x.hi / LN2_3[0]).round();
    let r = reduce(x, k, LN2_3).mul_f(1.0 / 256.0);
    let mut sum = Dd::f(1.0);
    let mut term = Dd::f(1.0);
    for n in 1..16 {
        term = term.mul(r).div(Dd::f(n as f64));
        sum = sum.add(term);
    }
    for _ in 0..8 {
        sum = sum.mul(sum);
    }
    let scale = 2f64.powi(k as i32);
    Dd { hi: sum.hi * scale, lo: sum.lo * scale }
}

/// `ln x = y₀ + log1p(x e^{−y₀} − 1)` with `y₀` the libm value (one exact Newton step).
fn ln_dd(x: f64) -> Dd {
    let y0 = x.ln();
    let t = Dd::f(x).mul(exp_dd(Dd::f(-y0))).sub(Dd::f(1.0));
    let log1p = t.sub(t.mul(t).mul_f(0.5));
    Dd::f(y0).add(log1p)
}

/// `atan2(y, x)` in double-double: `θ = θ₀ + asin((y cos θ₀ − x sin θ₀)/r)`.
fn atan2_dd(y: Dd, x: Dd) -> Dd {
    let t0 = y.hi.atan2(x.hi);
    let (s, c) = sin_cos_dd(Dd::f(t0));
    let f = y.mul(c).sub(x.mul(s));
    let r = y.hi.hypot(x.hi);
    Dd::f(t0).add(Dd::f(f.hi / r))
}

fn one_minus_sq(x: f64) -> Dd {
    Dd::f(1.0).sub(two_prod(x, x))
}

fn asin_dd(x: f64) -> Dd {
    atan2_dd(Dd::f(x), one_minus_sq(x).sqrt())
}

fn acos_dd(x: f64) -> Dd {
    atan2_dd(one_minus_sq(x).sqrt(), Dd::f(x))
}

fn sinh_dd(x: f64) -> Dd {
    if x.abs() < 0.5 {
        let (x2, mut term, mut sum) = (two_prod(x, x), Dd::f(x), Dd::f(x));
        for k in 1..20 {
            term = term.mul(x2).div(Dd::f(((2 * k) * (2 * k + 1)) as f64));
            sum = sum.add(term);
        }
        sum
    } else {
        let e = exp_dd(Dd::f(x));
        e.sub(Dd::f(1.0).div(e)).mul_f(0.5)
    }
}

fn cosh_dd(x: f64) -> Dd {
    let e = exp_dd(Dd::f(x));
    e.add(Dd::f(1.0).div(e)).mul_f(0.5)
}

// ------------------------------------------------------------------- containment checks

/// `hi + lo >= b` for an exact normalised pair (hi the nearest float to hi + lo).
fn pair_ge(v: Dd, b: f64) -> bool {
    v.hi > b || (v.hi == b && v.lo >= 0.0)
}

fn pair_le(v: Dd, b: f64) -> bool {
    v.hi < b || (v.hi == b && v.lo <= 0.0)
}

/// The exact value of a normalised pair lies in `r`.
fn assert_exact_in(r: Interval, v: Dd, what: &str) -> Result<(), TestCaseError> {
    prop_assert!(
        pair_ge(v, r.lo()) && pair_le(v, r.hi()),
        "{what}: exact {:e} + {:e} not in {r}",
        v.hi,
        v.lo
    );
    Ok(())
}

/// A double-double oracle value (relative error ≲ 1e-30) lies in `r`: fail only if it
/// is outside by more than its own possible error.
fn assert_dd_in(r: Interval, v: Dd, what: &str) -> Result<(), TestCaseError> {
    prop_assert!(!r.is_nai(), "{what}: NaI");
    let tol = 1e-26 * v.hi.abs() + 1e-300;
    let below = r.lo() == f64::NEG_INFINITY || v.sub(Dd::f(r.lo())).hi >= -tol; // v − lo
    let above = r.hi() == f64::INFINITY || Dd::f(r.hi()).sub(v).hi >= -tol; // hi − v
    prop_assert!(below && above, "{what}: oracle {:e} + {:e} not in {r}", v.hi, v.lo);
    Ok(())
}

/// The f64 value itself (what a naive evaluation would give) also lies in `r`.
fn assert_f64_in(r: Interval, v: f64, what: &str) -> Result<(), TestCaseError> {
    prop_assert!(r.contains(v), "{what}: f64 value {v:e} not in {r}");
    Ok(())
}

/// Enclosure is within `ulps` float steps of the f64 range `[lo_ref, hi_ref]`.
fn assert_tight(r: Interval, lo_ref: f64, hi_ref: f64, ulps: u32, what: &str) -> Result<(), TestCaseError> {
    let (mut lo, mut hi) = (lo_ref, hi_ref);
    for _ in 0..ulps {
        lo = lo.next_down();
        hi = hi.next_up();
    }
    prop_assert!(r.lo() >= lo && r.hi() <= hi, "{what}: {r} is loose around [{lo_ref:e}, {hi_ref:e}]");
    Ok(())
}

// -------------------------------------------------------------------------- strategies

/// Floats at rounding edges: not representable decimals, thirds, multiples of π/2 and
/// their neighbours, and the values with an exact float image.
fn edge_f64() -> impl Strategy<Value = f64> {
    let base = prop::sample::select(vec![
        0.0,
        0.1,
        0.2,
        0.3,
        1.0 / 3.0,
        2.0 / 3.0,
        0.5,
        1.0,
        2.0,
        3.0,
        10.0,
        1e-10,
        FRAC_PI_2,
        PI,
        1.5 * PI,
        2.0 * PI,
        std::f64::consts::E,
        std::f64::consts::LN_2,
    ]);
    (base, -3i32..=3, any::<bool>()).prop_map(|(x, steps, neg)| {
        let mut x = x;
        for _ in 0..steps.unsigned_abs() {
            x = if steps > 0 { x.next_up() } else { x.next_down() };
        }
        if neg {
            -x
        } else {
            x
        }
    })
}

/// Finite floats in `[-r, r]`, mixing uniform values, log-uniform magnitudes
/// (down to 1e-20) and rounding edges.
fn float_in(r: f64) -> impl Strategy<Value = f64> {
    prop_oneof![
        3 => -r..=r,
        2 => (-20.0f64..=r.log10(), any::<bool>()).prop_map(|(e, neg)| {
            let m = 10f64.powf(e);
            if neg { -m } else { m }
        }),
        2 => edge_f64().prop_filter("in range", move |x| x.abs() <= r),
    ]
}

/// Intervals with endpoints in `[-r, r]`: general, points, adjacent floats, narrow.
fn interval_in(r: f64) -> impl Strategy<Value = Interval> {
    prop_oneof![
        3 => (float_in(r), float_in(r)).prop_map(|(a, b)| Interval::new(a.min(b), a.max(b))),
        1 => float_in(r).prop_map(Interval::point),
        1 => float_in(r).prop_map(|a| Interval::new(a, a.next_up())),
        2 => (float_in(r), 0.0f64..1e-3).prop_map(|(a, w)| Interval::new(a, a + w)),
    ]
}

fn interval_strategy() -> impl Strategy<Value = Interval> {
    interval_in(1e6)
}

/// Intervals inside `(0, r]`.
fn positive_interval(r: f64) -> impl Strategy<Value = Interval> {
    interval_in(r).prop_map(move |x| {
        let (a, b) = (x.lo().abs().max(1e-20), x.hi().abs().max(1e-20));
        Interval::new(a.min(b), a.max(b))
    })
}

/// Intervals inside `[-1, 1]`, including the endpoints ±1.
fn unit_interval() -> impl Strategy<Value = Interval> {
    let end = prop_oneof![
        3 => -1.0f64..=1.0,
        1 => prop::sample::select(vec![-1.0, 1.0, 0.0, 0.5, -0.5, 1.0f64.next_down(), (-1.0f64).next_up()]),
        1 => (1e-17f64..1e-3).prop_map(|d| 1.0 - d),
    ];
    (end.clone(), end).prop_map(|(a, b)| Interval::new(a.min(b), a.max(b)))
}

/// Intervals at or near multiples of π/2 (within a few ulps, or narrow around them),
/// where the critical-point logic of sin, cos and tan is decided.
fn trig_interval() -> impl Strategy<Value = Interval> {
    let near = (-40i32..=40, -4i32..=4, 0.0f64..1e-6, any::<bool>()).prop_map(|(k, steps, w, wide)| {
        let mut c = f64::from(k) * FRAC_PI_2;
        for _ in 0..steps.unsigned_abs() {
            c = if steps > 0 { c.next_up() } else { c.next_down() };
        }
        if wide {
            Interval::new(c - w, c + w)
        } else {
            Interval::new(c, c)
        }
    });
    prop_oneof![2 => near, 2 => interval_in(60.0)]
}

/// Fractions in [0, 1] choosing interior points.
fn fractions() -> impl Strategy<Value = Vec<f64>> {
    prop::collection::vec(0.0f64..=1.0, 3)
}

/// Points of `x` to test at: both endpoints, the midpoint and interior points.
fn points(x: Interval, fr: &[f64]) -> Vec<f64> {
    let (lo, hi) = (x.lo(), x.hi());
    let mut v = vec![lo, hi, x.mid()];
    for &t in fr {
        v.push((lo + t * (hi - lo)).clamp(lo, hi));
    }
    v.into_iter().map(|p| p + 0.0).collect() // −0 → +0: the same real
}

/// Factors for [`Interval::scaled`]: ordinary floats, signed zeros, magnitudes whose
/// products underflow or overflow, and the non-finite values.
fn scale_factor() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => float_in(1e6),
        1 => prop::sample::select(vec![
            0.0,
            -0.0,
            1e-160,
            -1e-160,
            1e-300,
            5e-324,
            -5e-324,
            1e200,
            -1e300,
            f64::MAX,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
        ]),
    ]
}

/// Intervals for [`Interval::scaled`]: [`interval_strategy`]'s, half-lines, the whole
/// line, tiny and huge ones, and NaI.
fn scaled_interval() -> impl Strategy<Value = Interval> {
    prop_oneof![
        6 => interval_strategy(),
        1 => float_in(1e6).prop_map(|a| Interval::new(a, f64::INFINITY)),
        1 => float_in(1e6).prop_map(|a| Interval::new(f64::NEG_INFINITY, a)),
        1 => prop::sample::select(vec![
            Interval::ENTIRE,
            Interval::NAI,
            Interval::ZERO,
            Interval::new(-0.0, 0.0),
            Interval::new(1e-300, 1e-200),
            Interval::new(-1e-310, 1e-310),
            Interval::new(-f64::MAX, 1e300),
        ]),
    ]
}

fn bits(x: Interval) -> (u64, u64) {
    (x.lo().to_bits(), x.hi().to_bits())
}

// ------------------------------------------------------------------------------ tests

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn add_sub_contain_exact(a in interval_strategy(), b in interval_strategy(), fa in fractions(), fb in fractions()) {
        let (s, d) = (a + b, a - b);
        for x in points(a, &fa) {
            for y in points(b, &fb) {
                assert_exact_in(s, two_sum(x, y), "a + b")?;
                assert_exact_in(d, two_sum(x, -y), "a - b")?;
            }
        }
        assert_tight(s, a.lo() + b.lo(), a.hi() + b.hi(), 1, "a + b")?;
        assert_tight(d, a.lo() - b.hi(), a.hi() - b.lo(), 1, "a - b")?;
        // Interval ∘ f64 is the same as with a point interval.
        prop_assert_eq!(a + b.lo(), a + Interval::point(b.lo()));
        prop_assert_eq!(b.hi() - a, Interval::point(b.hi()) - a);
    }

    /// `scaled` is the product with a point interval, bit for bit, on either side.
    #[test]
    fn scaled_is_the_product_with_a_point(a in scaled_interval(), x in scale_factor()) {
        let want = Interval::point(x) * a;
        prop_assert_eq!(bits(a.scaled(x)), bits(want), "{:?}·{:?}", x, a);
        prop_assert_eq!(bits(a * Interval::point(x)), bits(want));
    }

    #[test]
    fn mul_contains_exact(a in interval_strategy(), b in interval_strategy(), fa in fractions(), fb in fractions()) {
        let p = a * b;
        for x in points(a, &fa) {
            for y in points(b, &fb) {
                assert_exact_in(p, two_prod(x, y), "a * b")?;
            }
        }
        let c = [a.lo() * b.lo(), a.lo() * b.hi(), a.hi() * b.lo(), a.hi() * b.hi()];
        let (lo, hi) = (c.iter().copied().fold(f64::INFINITY, f64::min), c.iter().copied().fold(f64::NEG_INFINITY, f64::max));
        assert_tight(p, lo, hi, 1, "a * b")?;
        prop_assert_eq!(a * b.lo(), a * Interval::point(b.lo()));
    }

    #[test]
    fn div_contains_dd_quotient(a in interval_strategy(), b in interval_strategy(), fa in fractions(), fb in fractions()) {
        let q = a / b;
        prop_assert!(!q.is_nai());
        for x in points(a, &fa) {
            for y in points(b, &fb) {
                if y != 0.0 {
                    // The oracle needs the quotient and divisor in the normal range.
                    if (x / y).abs() < 1e300 && y.abs() > 1e-300 {
                        assert_dd_in(q, Dd::f(x).div(Dd::f(y)), "a / b")?;
                    }
                    assert_f64_in(q, x / y, "a / b")?;
                }
            }
        }
        if !b.contains_zero() {
            let c = [a.lo() / b.lo(), a.lo() / b.hi(), a.hi() / b.lo(), a.hi() / b.hi()];
            let (lo, hi) = (c.iter().copied().fold(f64::INFINITY, f64::min), c.iter().copied().fold(f64::NEG_INFINITY, f64::max));
            assert_tight(q, lo, hi, 1, "a / b")?;
            let r = b.recip();
            assert_tight(r, 1.0 / b.hi(), 1.0 / b.lo(), 1, "1 / b")?;
        } else if b.lo() < 0.0 && b.hi() > 0.0 && !(a.lo() == 0.0 && a.hi() == 0.0) {
            prop_assert_eq!(q, Interval::ENTIRE);
        }
    }

    #[test]
    fn sqr_powi_contain_exact(a in interval_in(1e3), n in -7i32..=9, fa in fractions()) {
        let s = a.sqr();
        let p = a.powi(n);
        for x in points(a, &fa) {
            // The oracles need their partial products in the normal range.
            if x != 0.0 && (x.abs().ln() * f64::from(n.abs().max(2))).abs() > 600.0 {
                continue;
            }
            assert_exact_in(s, two_prod(x, x), "sqr")?;
            if x == 0.0 && n < 0 {
                continue;
            }
            let mut v = Dd::f(1.0);
            for _ in 0..n.unsigned_abs() {
                v = v.mul_f(x);
            }
            if n < 0 {
                v = Dd::f(1.0).div(v);
            }
            assert_dd_in(p, v, "powi")?;
        }
        let (mig, mag) = (a.mig(), a.mag());
        assert_tight(s, mig * mig, mag * mag, 1, "sqr")?;
        if n >= 0 {
            // Binary powering rounds at most 2·log2(n) times outward.
            let f = |x: f64| x.powi(n);
            let (lo, hi) = if n % 2 == 0 { (f(mig), f(mag)) } else { (f(a.lo()), f(a.hi())) };
            let (lo, hi) = if n == 0 { (1.0, 1.0) } else { (lo, hi) };
            assert_tight(p, lo.min(hi), lo.max(hi), 16, "powi")?;
        }
        if n % 2 == 0 && n > 0 && a.contains_zero() {
            prop_assert_eq!(p.lo(), 0.0);
            prop_assert_eq!(s.lo(), 0.0);
        }
    }

    #[test]
    fn sqrt_exp_ln_contain_dd(a in positive_interval(1e6), e in interval_in(30.0), fa in fractions()) {
        let (r, l) = (a.sqrt(), a.ln());
        let x_exp = e.exp();
        for x in points(a, &fa) {
            assert_dd_in(r, Dd::f(x).sqrt(), "sqrt")?;
            assert_f64_in(r, x.sqrt(), "sqrt")?;
            assert_dd_in(l, ln_dd(x), "ln")?;
            assert_f64_in(l, x.ln(), "ln")?;
        }
        for x in points(e, &fa) {
            assert_dd_in(x_exp, exp_dd(Dd::f(x)), "exp")?;
            assert_f64_in(x_exp, x.exp(), "exp")?;
        }
        assert_tight(r, a.lo().sqrt(), a.hi().sqrt(), 1, "sqrt")?;
        assert_tight(l, a.lo().ln(), a.hi().ln(), 6, "ln")?;
        assert_tight(x_exp, e.lo().exp(), e.hi().exp(), 6, "exp")?;
    }

    #[test]
    fn powf_contains_dd(a in positive_interval(1e3), e in interval_in(4.0), fa in fractions(), fe in fractions()) {
        let p = a.powf(e);
        for x in points(a, &fa) {
            for y in points(e, &fe) {
                assert_dd_in(p, exp_dd(ln_dd(x).mul_f(y)), "powf")?;
            }
        }
        // Loose on purpose (exp of a product of enclosures), but not absurd.
        let c = [a.lo().powf(e.lo()), a.lo().powf(e.hi()), a.hi().powf(e.lo()), a.hi().powf(e.hi())];
        let (lo, hi) = (c.iter().copied().fold(f64::INFINITY, f64::min), c.iter().copied().fold(f64::NEG_INFINITY, f64::max));
        prop_assert!(p.lo() >= lo * (1.0 - 1e-12) && p.hi() <= hi * (1.0 + 1e-12), "powf {} loose vs [{}, {}]", p, lo, hi);
    }

    #[test]
    fn sin_cos_contain_dd_and_are_tight(a in trig_interval(), fa in fractions()) {
        let (s, c) = (a.sin(), a.cos());
        for x in points(a, &fa) {
            let (sv, cv) = sin_cos_dd(Dd::f(x));
            assert_dd_in(s, sv, "sin")?;
            assert_dd_in(c, cv, "cos")?;
            assert_f64_in(s, x.sin(), "sin")?;
            assert_f64_in(c, x.cos(), "cos")?;
        }
        // The true range is the hull of the endpoint values and the extremes at the
        // critical points kπ/2 inside; compare with those evaluated in f64.
        let (mut smin, mut smax) = (a.lo().sin().min(a.hi().sin()), a.lo().sin().max(a.hi().sin()));
        let (mut cmin, mut cmax) = (a.lo().cos().min(a.hi().cos()), a.lo().cos().max(a.hi().cos()));
        if a.width() < 100.0 {
            let k0 = (a.lo() / FRAC_PI_2).floor() as i64 - 1;
            let k1 = (a.hi() / FRAC_PI_2).ceil() as i64 + 1;
            for k in k0..=k1 {
                // The critical point's location is uncertain by far less than 1e-14.
                let t = k as f64 * FRAC_PI_2;
                if t >= a.lo() - 1e-14 && t <= a.hi() + 1e-14 {
                    let (sv, cv) = match k.rem_euclid(4) { 0 => (0.0, 1.0), 1 => (1.0, 0.0), 2 => (0.0, -1.0), _ => (-1.0, 0.0) };
                    smin = smin.min(sv); smax = smax.max(sv);
                    cmin = cmin.min(cv); cmax = cmax.max(cv);
                }
            }
            assert_tight(s, smin, smax, 6, "sin")?;
            assert_tight(c, cmin, cmax, 6, "cos")?;
            prop_assert!(s.width() <= a.width() + 4e-15 && c.width() <= a.width() + 4e-15);
        }
        prop_assert!(s.is_subset_of(Interval::new(-1.0, 1.0)) && c.is_subset_of(Interval::new(-1.0, 1.0)));
    }

    #[test]
    fn sin_cos_large_arguments(x in -1e16f64..1e16, w in 0.0f64..10.0) {
        let a = Interval::new(x, x + w);
        let (s, c) = (a.sin(), a.cos());
        for p in [a.lo(), a.hi(), a.mid()] {
            assert_f64_in(s, p.sin(), "sin")?;
            assert_f64_in(c, p.cos(), "cos")?;
        }
    }

    #[test]
    fn tan_contains_dd_or_is_nai_at_poles(a in trig_interval(), fa in fractions()) {
        let t = a.tan();
        // A pole strictly inside (by a margin far above rounding) must give NaI.
        let k0 = (a.lo() / PI - 0.5).ceil();
        let pole = (k0 + 0.5) * PI;
        if pole > a.lo() + 1e-12 && pole < a.hi() - 1e-12 {
            prop_assert!(t.is_nai(), "tan over {} misses the pole {}", a, pole);
        }
        if !t.is_nai() {
            for x in points(a, &fa) {
                let (sv, cv) = sin_cos_dd(Dd::f(x));
                assert_dd_in(t, sv.div(cv), "tan")?;
                assert_f64_in(t, x.tan(), "tan")?;
            }
            assert_tight(t, a.lo().tan(), a.hi().tan(), 8, "tan")?;
        } else {
            // NaI only where a pole may lie: within rounding of some π/2 + kπ.
            let near = (((a.lo() - 1e-9) / PI - 0.5).ceil() + 0.5) * PI;
            prop_assert!(near <= a.hi() + 1e-9, "tan over {} is NaI without a pole", a);
        }
    }

    #[test]
    fn inverse_trig_contain_dd(a in unit_interval(), b in interval_in(1e6), fa in fractions()) {
        let (s, c, t) = (a.asin(), a.acos(), b.atan());
        for x in points(a, &fa) {
            assert_dd_in(s, asin_dd(x), "asin")?;
            assert_dd_in(c, acos_dd(x), "acos")?;
            assert_f64_in(s, x.asin(), "asin")?;
            assert_f64_in(c, x.acos(), "acos")?;
        }
        for x in points(b, &fa) {
            assert_dd_in(t, atan2_dd(Dd::f(x), Dd::f(1.0)), "atan")?;
            assert_f64_in(t, x.atan(), "atan")?;
        }
        assert_tight(s, a.lo().asin(), a.hi().asin(), 6, "asin")?;
        assert_tight(c, a.hi().acos(), a.lo().acos(), 6, "acos")?;
        assert_tight(t, b.lo().atan(), b.hi().atan(), 6, "atan")?;
        // Just outside the domain: NaI.
        prop_assert!(Interval::new(a.lo(), 1.0f64.next_up()).asin().is_nai());
        prop_assert!(Interval::new((-1.0f64).next_down(), a.hi()).acos().is_nai());
    }

    #[test]
    fn atan2_contains_dd(y in interval_in(1e3), x in interval_in(1e3), fy in fractions(), fx in fractions()) {
        let r = y.atan2(x);
        if y.contains_zero() && x.contains_zero() {
            prop_assert!(r.is_nai());
            return Ok(());
        }
        prop_assert!(!r.is_nai());
        for yy in points(y, &fy) {
            for xx in points(x, &fx) {
                assert_dd_in(r, atan2_dd(Dd::f(yy), Dd::f(xx)), "atan2")?;
            }
        }
        let wraps = x.hi() < 0.0 && y.lo() < 0.0 && y.hi() >= 0.0;
        if wraps {
            prop_assert!(r.contains(PI) && r.contains(-PI));
        } else {
            let mut c = vec![];
            for &yy in &[y.lo() + 0.0, y.hi() + 0.0] {
                for &xx in &[x.lo(), x.hi()] {
                    c.push(yy.atan2(xx));
                }
            }
            let (lo, hi) = (c.iter().copied().fold(f64::INFINITY, f64::min), c.iter().copied().fold(f64::NEG_INFINITY, f64::max));
            assert_tight(r, lo, hi, 6, "atan2")?;
        }
    }

    #[test]
    fn hyperbolic_contain_dd(a in interval_in(30.0), fa in fractions()) {
        let (s, c, t) = (a.sinh(), a.cosh(), a.tanh());
        for x in points(a, &fa) {
            let (sv, cv) = (sinh_dd(x), cosh_dd(x));
            assert_dd_in(s, sv, "sinh")?;
            assert_dd_in(c, cv, "cosh")?;
            assert_dd_in(t, sv.div(cv), "tanh")?;
            assert_f64_in(s, x.sinh(), "sinh")?;
            assert_f64_in(c, x.cosh(), "cosh")?;
            assert_f64_in(t, x.tanh(), "tanh")?;
        }
        assert_tight(s, a.lo().sinh(), a.hi().sinh(), 6, "sinh")?;
        assert_tight(c, a.mig().cosh(), a.mag().cosh(), 6, "cosh")?;
        assert_tight(t, a.lo().tanh(), a.hi().tanh(), 6, "tanh")?;
    }

    #[test]
    fn nai_propagates(a in interval_strategy()) {
        let n = Interval::NAI;
        let unary: [fn(Interval) -> Interval; 17] = [
            |x| -x, Interval::sqr, |x| x.powi(3), Interval::recip, Interval::sqrt, Interval::exp,
            Interval::ln, Interval::sin, Interval::cos, Interval::tan, Interval::asin,
            Interval::acos, Interval::atan, Interval::sinh, Interval::cosh, Interval::tanh,
            |x| x.powi(-2),
        ];
        for f in unary {
            prop_assert!(f(n).is_nai());
        }
        for r in [a + n, n - a, a * n, n / a, a.powf(n), n.atan2(a), a.atan2(n), a.hull(n), 1.0 + n, n * 2.0] {
            prop_assert!(r.is_nai());
        }
        // Domain edges: partly outside the domain gives NaI, touching its edge does not.
        if a.lo() < 0.0 {
            prop_assert!(a.sqrt().is_nai());
            prop_assert!(a.ln().is_nai());
        }
        let z = Interval::new(0.0, a.mag());
        prop_assert_eq!(z.sqrt().lo(), 0.0);
        prop_assert!(z.ln().is_nai());
        prop_assert!(!a.sqr().is_nai() && !a.sin().is_nai() && !a.atan().is_nai());
    }

    #[test]
    fn set_operations(a in interval_strategy(), b in interval_strategy()) {
        let (l, r) = a.bisect();
        prop_assert!(l.is_subset_of(a) && r.is_subset_of(a));
        prop_assert_eq!(l.hull(r), a);
        prop_assert_eq!(l.hi(), r.lo());
        prop_assert!(a.contains(a.mid()));
        prop_assert!(a.width() >= a.hi() - a.lo());
        let h = a.hull(b);
        prop_assert!(a.is_subset_of(h) && b.is_subset_of(h));
        match a.intersect(b) {
            Some(i) => prop_assert!(i.is_subset_of(a) && i.is_subset_of(b)),
            None => prop_assert!(a.hi() < b.lo() || b.hi() < a.lo()),
        }
        prop_assert!(a.mag() >= a.mig() && a.contains_zero() == (a.mig() == 0.0));
    }
}
