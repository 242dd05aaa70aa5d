//! Whether a function is smooth on a box, primitive by primitive (docs/theory.md section 9).
//!
//! Interval enclosures of a derivative are enclosures of the *derivative formula*;
//! they enclose the derivative of the function only where the function is
//! differentiable. The mean-value (centred) form `f(S) ⊆ f(m) + f'(S)(S − m)`, and
//! every bound that reads an enclosure of ξ' as the velocity of the path, need the
//! function to be C¹ on the box S. An expression is C^∞ (here even analytic) on S
//! when every primitive it evaluates is analytic on the enclosure of its
//! argument(s): that is what [`Smoothness`] records, and the functions of this
//! module decide it for one primitive each.
//!
//! Analytic everywhere: `+ − ×`, negation, integer powers `≥ 0`, `sin cos exp sinh
//! cosh tanh atan`. The others are analytic only on part of their domain:
//!
//! | primitive | not smooth when the argument enclosure … |
//! |---|---|
//! | `atan2(y, x)` | has `0 ∈ y` and `x.lo ≤ 0` (the branch cut on the negative x axis, where the angle jumps by 2π, or the origin) |
//! | `sqrt x` | has `lo ≤ 0` (the derivative `1/(2√x)` is unbounded at 0) |
//! | `ln x` | has `lo ≤ 0` |
//! | `asin x`, `acos x` | reaches `±1` (`lo ≤ −1` or `hi ≥ 1`: the derivative is unbounded there) |
//! | `tan x` | may contain a pole `π/2 + kπ` (exactly when [`Interval::tan`] is NaI) |
//! | `a / b` | has `0 ∈ b` |
//! | `x^n`, integer `n < 0` | has `0 ∈ x` |
//! | `a^b`, real or variable `b` | has `a.lo ≤ 0` |
//!
//! An argument that is NaI (it may have left some domain already) is never smooth.

use std::fmt;

use crate::interval::Interval;

/// Why a primitive is not known to be smooth on the enclosure of its argument.
#[non_exhaustive]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Singularity {
    /// `atan2(y, x)` with `0 ∈ y` and `x.lo ≤ 0`: the branch cut (negative x axis,
    /// a jump by 2π) or the origin.
    Atan2Cut,
    /// `sqrt` of an enclosure with `lo ≤ 0`.
    Sqrt,
    /// `ln` of an enclosure with `lo ≤ 0`.
    Ln,
    /// `asin` of an enclosure reaching ±1.
    Asin,
    /// `acos` of an enclosure reaching ±1.
    Acos,
    /// `tan` of an enclosure that may contain a pole `π/2 + kπ`.
    TanPole,
    /// A division by an enclosure containing 0.
    DivisionByZero,
    /// A negative integer power of an enclosure containing 0.
    NegativePowerAtZero,
    /// `a ^ b` with a non-integer or non-constant exponent and `a.lo ≤ 0`.
    PowerBase,
    /// An argument enclosure is NaI (an earlier primitive may have left its domain).
    Undefined,
}

impl Singularity {
    /// The primitive's name as the language writes it.
    pub fn primitive(self) -> &'static str {
        match self {
            Singularity::Atan2Cut => "atan2",
            Singularity::Sqrt => "sqrt",
            Singularity::Ln => "ln",
            Singularity::Asin => "asin",
            Singularity::Acos => "acos",
            Singularity::TanPole => "tan",
            Singularity::DivisionByZero => "/",
            Singularity::NegativePowerAtZero | Singularity::PowerBase => "^",
            Singularity::Undefined => "?",
        }
    }
}

impl fmt::Display for Singularity {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Singularity::Atan2Cut => {
                "atan2 crosses its branch cut (the negative x axis, where it jumps by 2π) or the origin"
            }
            Singularity::Sqrt => "sqrt reaches 0, where its derivative is unbounded",
            Singularity::Ln => "ln reaches 0",
            Singularity::Asin => "asin reaches ±1, where its derivative is unbounded",
            Singularity::Acos => "acos reaches ±1, where its derivative is unbounded",
            Singularity::TanPole => "tan may reach a pole π/2 + kπ",
            Singularity::DivisionByZero => "a divisor may be 0",
            Singularity::NegativePowerAtZero => "a negative integer power of a base that may be 0",
            Singularity::PowerBase => {
                "a power with a non-integer or variable exponent of a base that may be ≤ 0"
            }
            Singularity::Undefined => "an intermediate value is undefined (NaI)",
        })
    }
}

/// Whether a function is C^∞ on a box: every primitive it evaluated was analytic on
/// the enclosure of its argument(s). Conservative: `NotSmooth` means "not known to be
/// smooth", not "proved singular".
///
/// `Smooth` is the only state in which an enclosure of a derivative formula may be
/// read as an enclosure of the derivative: a path evaluator returning `Smooth` for
/// `s` promises that `out[k + 1]` encloses the derivative of `out[k]` on `s`.
#[must_use = "a derivative enclosure is a derivative only where the function is smooth"]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
// Exhaustive on purpose: smooth or not is the whole dichotomy, and a caller must
// handle each.
pub enum Smoothness {
    /// C^∞ on the box.
    Smooth,
    /// Not known to be smooth: the first primitive found that may be singular.
    NotSmooth(Singularity),
}

impl Smoothness {
    /// Whether this is [`Smoothness::Smooth`].
    pub fn is_smooth(self) -> bool {
        self == Smoothness::Smooth
    }

    /// The singularity, if not smooth.
    pub fn singularity(self) -> Option<Singularity> {
        match self {
            Smoothness::Smooth => None,
            Smoothness::NotSmooth(s) => Some(s),
        }
    }

    /// Both smooth; otherwise the first singularity (of `self`, then of `other`).
    pub fn and(self, other: Smoothness) -> Smoothness {
        if self.is_smooth() {
            other
        } else {
            self
        }
    }

    /// `Smooth` if `ok`, else `NotSmooth(why)`.
    pub fn unless_singular(ok: bool, why: Singularity) -> Smoothness {
        if ok {
            Smoothness::Smooth
        } else {
            Smoothness::NotSmooth(why)
        }
    }
}

fn defined(args: &[Interval], then: impl FnOnce() -> Smoothness) -> Smoothness {
    if args.iter().any(|a| a.is_nai()) {
        Smoothness::NotSmooth(Singularity::Undefined)
    } else {
        then()
    }
}

/// A primitive analytic on all of ℝ (`+ − ×`, `sin`, `exp`, …): smooth unless an
/// argument is NaI.
pub fn entire(args: &[Interval]) -> Smoothness {
    defined(args, || Smoothness::Smooth)
}

/// `atan2(y, x)`: not smooth if `0 ∈ y` and `x.lo ≤ 0`.
pub fn atan2(y: Interval, x: Interval) -> Smoothness {
    defined(&[y, x], || {
        Smoothness::unless_singular(!(y.contains_zero() && x.lo() <= 0.0), Singularity::Atan2Cut)
    })
}

/// `sqrt x`: not smooth if `x.lo ≤ 0`.
pub fn sqrt(x: Interval) -> Smoothness {
    defined(&[x], || Smoothness::unless_singular(x.lo() > 0.0, Singularity::Sqrt))
}

/// `ln x`: not smooth if `x.lo ≤ 0`.
pub fn ln(x: Interval) -> Smoothness {
    defined(&[x], || Smoothness::unless_singular(x.lo() > 0.0, Singularity::Ln))
}

/// `asin x`: not smooth if the enclosure reaches ±1.
pub fn asin(x: Interval) -> Smoothness {
    defined(&[x], || Smoothness::unless_singular(x.lo() > -1.0 && x.hi() < 1.0, Singularity::Asin))
}

/// `acos x`: not smooth if the enclosure reaches ±1.
pub fn acos(x: Interval) -> Smoothness {
    defined(&[x], || Smoothness::unless_singular(x.lo() > -1.0 && x.hi() < 1.0, Singularity::Acos))
}

/// `tan x`: not smooth if the enclosure may contain a pole, i.e. exactly when
/// [`Interval::tan`] gives NaI (one rigorous test of "contains `π/2 + kπ`").
pub fn tan(x: Interval) -> Smoothness {
    defined(&[x], || Smoothness::unless_singular(!x.tan().is_nai(), Singularity::TanPole))
}

/// `a / b`: not smooth if `0 ∈ b`.
pub fn div(a: Interval, b: Interval) -> Smoothness {
    defined(&[a, b], || Smoothness::unless_singular(!b.contains_zero(), Singularity::DivisionByZero))
}

/// `xⁿ` for an integer n: analytic for `n ≥ 0`; for `n < 0` not smooth if `0 ∈ x`.
pub fn powi(x: Interval, n: i32) -> Smoothness {
    defined(&[x], || {
        Smoothness::unless_singular(n >= 0 || !x.contains_zero(), Singularity::NegativePowerAtZero)
    })
}

/// `a ^ b` with a real (non-integer or non-constant) exponent, `exp(b ln a)`: not
/// smooth if `a.lo ≤ 0`.
pub fn powf(a: Interval, b: Interval) -> Smoothness {
    defined(&[a, b], || Smoothness::unless_singular(a.lo() > 0.0, Singularity::PowerBase))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn iv(lo: f64, hi: f64) -> Interval {
        Interval::new(lo, hi)
    }

    fn singular(s: Smoothness, why: Singularity) -> bool {
        s == Smoothness::NotSmooth(why)
    }

    #[test]
    fn each_primitive_at_its_singularity_and_away_from_it() {
        use Singularity::*;
        // atan2: the cut (x < 0, y ∋ 0), the origin, touching y = 0 from above; and away.
        assert!(singular(atan2(iv(-0.1, 0.1), iv(-2.0, -1.0)), Atan2Cut));
        assert!(singular(atan2(iv(0.0, 0.1), iv(-2.0, -1.0)), Atan2Cut));
        assert!(singular(atan2(iv(-0.1, 0.1), iv(0.0, 1.0)), Atan2Cut));
        assert!(atan2(iv(-0.1, 0.1), iv(1e-300, 1.0)).is_smooth());
        assert!(atan2(iv(0.1, 0.2), iv(-2.0, -1.0)).is_smooth());
        assert!(atan2(iv(-0.2, -0.1), iv(-2.0, 2.0)).is_smooth());
        // sqrt and ln at 0 (touching and crossing) and away.
        for f in [sqrt as fn(Interval) -> Smoothness, ln] {
            let why = if f(iv(-1.0, 1.0)) == Smoothness::NotSmooth(Sqrt) { Sqrt } else { Ln };
            assert!(singular(f(iv(0.0, 1.0)), why));
            assert!(singular(f(iv(-1.0, 1.0)), why));
            assert!(singular(f(iv(-2.0, -1.0)), why));
            assert!(f(iv(1e-300, 1.0)).is_smooth());
        }
        assert!(singular(sqrt(iv(0.0, 0.0)), Sqrt) && singular(ln(iv(0.0, 1.0)), Ln));
        // asin and acos at ±1 and away.
        for (f, why) in [(asin as fn(Interval) -> Smoothness, Asin), (acos, Acos)] {
            assert!(singular(f(iv(0.5, 1.0)), why));
            assert!(singular(f(iv(-1.0, -0.5)), why));
            assert!(singular(f(iv(0.5, 2.0)), why));
            assert!(f(iv(-0.999, 0.999)).is_smooth());
        }
        // tan at π/2 (a float on either side of it) and at kπ (no pole).
        let h = std::f64::consts::FRAC_PI_2;
        assert!(singular(tan(iv(1.0, 2.0)), TanPole));
        assert!(singular(tan(Interval::point(h)), TanPole));
        assert!(singular(tan(iv(h.next_up(), 2.0)), TanPole) || tan(iv(h.next_up(), 2.0)).is_smooth());
        assert!(tan(iv(-1.5, 1.5)).is_smooth());
        assert!(tan(iv(2.0, 4.0)).is_smooth());
        assert!(singular(tan(Interval::ENTIRE), TanPole));
        // Division, negative and non-integer powers.
        assert!(singular(div(Interval::ONE, iv(0.0, 1.0)), DivisionByZero));
        assert!(singular(div(Interval::ONE, iv(-1.0, 1.0)), DivisionByZero));
        assert!(div(Interval::ONE, iv(1e-300, 1.0)).is_smooth());
        assert!(singular(powi(iv(0.0, 1.0), -1), NegativePowerAtZero));
        assert!(powi(iv(0.0, 1.0), 3).is_smooth() && powi(iv(0.5, 1.0), -2).is_smooth());
        assert!(singular(powf(iv(0.0, 1.0), Interval::point(0.5)), PowerBase));
        assert!(singular(powf(iv(-1.0, 1.0), Interval::point(2.5)), PowerBase));
        assert!(powf(iv(1e-3, 1.0), Interval::point(0.5)).is_smooth());
        // The analytic ones, even on unbounded boxes; NaI is never smooth.
        assert!(entire(&[Interval::ENTIRE, iv(-1.0, 1.0)]).is_smooth());
        assert!(singular(entire(&[Interval::NAI]), Undefined));
        assert!(singular(sqrt(Interval::NAI), Undefined));
        assert!(singular(atan2(Interval::NAI, Interval::ONE), Undefined));
    }

    #[test]
    fn and_keeps_the_first_singularity() {
        let s = Smoothness::Smooth;
        let a = Smoothness::NotSmooth(Singularity::Sqrt);
        let b = Smoothness::NotSmooth(Singularity::TanPole);
        assert_eq!(s.and(a), a);
        assert_eq!(a.and(b), a);
        assert_eq!(a.and(s), a);
        assert_eq!(s.and(s), s);
        assert_eq!(b.singularity(), Some(Singularity::TanPole));
        assert_eq!(s.singularity(), None);
        assert!(Singularity::Atan2Cut.to_string().contains("branch cut"));
        assert_eq!(Singularity::Atan2Cut.primitive(), "atan2");
    }

    /// A primitive with its derivative, the flag under test, and where it is
    /// singular mathematically (the box `[lo, hi]` meets the singular set).
    type Prim =
        (&'static str, fn(f64) -> f64, fn(f64) -> f64, fn(Interval) -> Smoothness, fn(f64, f64) -> bool);

    fn unary() -> Vec<Prim> {
        let pole = |lo: f64, hi: f64| {
            (-3..=3)
                .map(|k| std::f64::consts::FRAC_PI_2 + k as f64 * std::f64::consts::PI)
                .any(|p| lo <= p && p <= hi)
        };
        vec![
            ("sqrt", f64::sqrt, |x| 0.5 / x.sqrt(), sqrt, |lo, _| lo <= 0.0),
            ("ln", f64::ln, |x| 1.0 / x, ln, |lo, _| lo <= 0.0),
            ("asin", f64::asin, |x| 1.0 / (1.0 - x * x).sqrt(), asin, |lo, hi| lo <= -1.0 || hi >= 1.0),
            ("acos", f64::acos, |x| -1.0 / (1.0 - x * x).sqrt(), acos, |lo, hi| lo <= -1.0 || hi >= 1.0),
            ("tan", f64::tan, |x| 1.0 / x.cos().powi(2), tan, pole),
            (
                "recip",
                |x| 1.0 / x,
                |x| -1.0 / (x * x),
                |x| div(Interval::ONE, x),
                |lo, hi| lo <= 0.0 && hi >= 0.0,
            ),
            ("x^-2", |x| x.powi(-2), |x| -2.0 * x.powi(-3), |x| powi(x, -2), |lo, hi| lo <= 0.0 && hi >= 0.0),
            (
                "x^0.5",
                |x| x.powf(0.5),
                |x| 0.5 * x.powf(-0.5),
                |x| powf(x, Interval::point(0.5)),
                |lo, _| lo <= 0.0,
            ),
        ]
    }

    proptest! {
        /// On a box flagged smooth, the function is defined at a sampled point and
        /// its difference quotient matches the analytic derivative there (an oracle
        /// independent of the flag's rules); a box flagged not smooth lies within
        /// 1e-9 of the primitive's mathematical singular set; and a box meeting that
        /// set is never flagged smooth.
        #[test]
        fn smooth_flag_matches_the_singular_set(lo in -3.0f64..3.0, width in 1e-6f64..2.0, t in 0.0f64..1.0) {
            let hi = lo + width;
            let b = iv(lo, hi);
            for (name, f, df, flag, meets) in unary() {
                // A point at least width/4 inside the box, and a step far below that.
                let x = lo + width * (0.25 + 0.5 * t);
                if flag(b).is_smooth() {
                    prop_assert!(!meets(lo, hi), "{name} smooth on [{lo}, {hi}]");
                    let h = 2.5e-5 * width;
                    let fd = (f(x + h) - f(x - h)) / (2.0 * h);
                    let d = df(x);
                    prop_assert!(f(x).is_finite() && d.is_finite(), "{name} at {x} in [{lo}, {hi}]");
                    prop_assert!((fd - d).abs() <= 1e-3 * (1.0 + d.abs()), "{name}: fd {fd} vs {d} at {x}");
                } else {
                    prop_assert!(meets(lo - 1e-9, hi + 1e-9), "{name} flagged on [{lo}, {hi}]");
                }
            }
        }

        /// atan2 against the angle's continuity: on a box flagged smooth, the angle
        /// of every sampled point differs from the angle at the box's centre by less
        /// than π (no jump across the cut), and the origin is outside.
        #[test]
        fn atan2_flag_means_no_jump(ylo in -2.0f64..2.0, yw in 1e-6f64..1.0, xlo in -2.0f64..2.0, xw in 1e-6f64..1.0,
                                    ty in 0.0f64..1.0, tx in 0.0f64..1.0) {
            let (y, x) = (iv(ylo, ylo + yw), iv(xlo, xlo + xw));
            let cut = y.contains_zero() && x.lo() < 0.0;
            if atan2(y, x).is_smooth() {
                let (py, px) = (ylo + ty * yw, xlo + tx * xw);
                let a = py.atan2(px) - y.mid().atan2(x.mid());
                prop_assert!(a.abs() < std::f64::consts::PI, "jump on {y} × {x}");
                let origin = y.contains_zero() && x.contains_zero();
                prop_assert!(!cut && !origin);
            } else {
                prop_assert!(y.contains_zero() && x.lo() <= 0.0);
            }
        }
    }
}
