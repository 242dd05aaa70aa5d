//! Closed-form paths for formations built in code: circles, sinusoids and
//! trigonometric paths (with [`crate::path::LinePath`] and the offsets of
//! [`crate::path`]), each with exact derivatives of every order and an exact
//! interval enclosure.

use nalgebra::Vector2;

use crate::enclosure::{IntervalPath, Smoothness};
use crate::interval::Interval;
use crate::path::Path;

/// A circle `ξ(s) = c + ρ (cos(ω s + φ), sin(ω s + φ))`: counter-clockwise for
/// `ω > 0`, speed `|ξ'| = |ρ ω|`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CirclePath {
    /// The centre c.
    pub centre: Vector2<f64>,
    /// The radius ρ.
    pub radius: f64,
    /// The angular rate ω per unit of s.
    pub rate: f64,
    /// The phase φ at s = 0.
    pub phase: f64,
}

impl CirclePath {
    /// A circle of radius `radius` round `centre`, one radian per unit of s, from angle 0.
    pub fn new(centre: Vector2<f64>, radius: f64) -> Self {
        CirclePath { centre, radius, rate: 1.0, phase: 0.0 }
    }
}

/// `(cos, sin)` of `a + k π/2` from `(cos a, sin a)`, exactly: the k-th derivative
/// of `(cos, sin)` in `a`.
fn quarter_turns<T: Copy + std::ops::Neg<Output = T>>(k: usize, c: T, s: T) -> (T, T) {
    match k % 4 {
        0 => (c, s),
        1 => (-s, c),
        2 => (-c, -s),
        _ => (s, -c),
    }
}

impl Path for CirclePath {
    fn max_order(&self) -> usize {
        usize::MAX
    }
    fn eval_into(&self, s: f64, out: &mut [Vector2<f64>]) {
        let a = self.rate * s + self.phase;
        let (c, sn) = (a.cos(), a.sin());
        let mut scale = self.radius;
        for (k, o) in out.iter_mut().enumerate() {
            let (x, y) = quarter_turns(k, c, sn);
            *o = Vector2::new(x, y) * scale;
            if k == 0 {
                *o += self.centre;
            }
            scale *= self.rate;
        }
    }
    fn enclosure(&self) -> Option<&dyn IntervalPath> {
        Some(self)
    }
}

impl IntervalPath for CirclePath {
    fn eval_interval(&self, s: Interval, out: &mut [[Interval; 2]]) -> Smoothness {
        let a = s * self.rate + Interval::point(self.phase);
        let (c, sn) = (a.cos(), a.sin());
        let mut scale = Interval::point(self.radius);
        for (k, o) in out.iter_mut().enumerate() {
            let (x, y) = quarter_turns(k, c, sn);
            *o = [x * scale, y * scale];
            if k == 0 {
                *o = [o[0] + self.centre.x, o[1] + self.centre.y];
            }
            scale *= self.rate;
        }
        Smoothness::Smooth
    }
}

/// A sinusoid along a line: `ξ(s) = o + s d + A sin(k s + φ) d⊥` with `d⊥ = (−d_y, d_x)`
/// (the lateral excursion is `A |d|`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SinusoidPath {
    /// `ξ(0)` less the excursion at s = 0.
    pub origin: Vector2<f64>,
    /// The direction d of travel (per unit of s).
    pub direction: Vector2<f64>,
    /// The amplitude A (in units of |d|).
    pub amplitude: f64,
    /// The wavenumber k (radians per unit of s).
    pub wavenumber: f64,
    /// The phase φ.
    pub phase: f64,
}

impl Path for SinusoidPath {
    fn max_order(&self) -> usize {
        usize::MAX
    }
    fn eval_into(&self, s: f64, out: &mut [Vector2<f64>]) {
        let a = self.wavenumber * s + self.phase;
        let (c, sn) = (a.cos(), a.sin());
        let d = self.direction;
        let normal = Vector2::new(-d.y, d.x);
        let mut scale = self.amplitude;
        for (k, o) in out.iter_mut().enumerate() {
            // d^k/ds^k sin(k s + φ) = wavenumberᵏ sin(a + k π/2), the second of the pair.
            let (_, lateral) = quarter_turns(k, c, sn);
            *o = normal * (scale * lateral);
            match k {
                0 => *o += self.origin + d * s,
                1 => *o += d,
                _ => {}
            }
            scale *= self.wavenumber;
        }
    }
    fn enclosure(&self) -> Option<&dyn IntervalPath> {
        Some(self)
    }
}

impl IntervalPath for SinusoidPath {
    fn eval_interval(&self, s: Interval, out: &mut [[Interval; 2]]) -> Smoothness {
        let a = s * self.wavenumber + Interval::point(self.phase);
        let (c, sn) = (a.cos(), a.sin());
        let d = self.direction;
        let mut scale = Interval::point(self.amplitude);
        for (k, o) in out.iter_mut().enumerate() {
            let (_, lateral) = quarter_turns(k, c, sn);
            let w = lateral * scale;
            *o = [w * -d.y, w * d.x];
            match k {
                0 => *o = [o[0] + (s * d.x + self.origin.x), o[1] + (s * d.y + self.origin.y)],
                1 => *o = [o[0] + d.x, o[1] + d.y],
                _ => {}
            }
            scale *= self.wavenumber;
        }
        Smoothness::Smooth
    }
}

/// One coordinate `f(s) = a s + b + c cos(w s) + d sin(w s)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Trig {
    /// Linear rate a.
    pub a: f64,
    /// Constant b.
    pub b: f64,
    /// Cosine amplitude c.
    pub c: f64,
    /// Sine amplitude d.
    pub d: f64,
    /// Angular rate w.
    pub w: f64,
}

impl Trig {
    /// `f⁽ᵏ⁾(s)`: the k-th derivatives of cos and sin cycle with period 4.
    fn eval(&self, s: f64, k: usize) -> f64 {
        let (sn, cs) = (self.w * s).sin_cos();
        let wk = self.w.powi(k as i32);
        let trig = self.c * [cs, -sn, -cs, sn][k % 4] + self.d * [sn, cs, -sn, -cs][k % 4];
        match k {
            0 => self.a * s + self.b + trig,
            1 => self.a + wk * trig,
            _ => wk * trig,
        }
    }

    /// An enclosure of `f⁽ᵏ⁾` over `s`.
    fn eval_interval(&self, s: Interval, k: usize) -> Interval {
        let arg = s * self.w;
        let (sn, cs) = (arg.sin(), arg.cos());
        let wk = Interval::point(self.w).powi(k as i32);
        let trig = [cs, -sn, -cs, sn][k % 4] * self.c + [sn, cs, -sn, -cs][k % 4] * self.d;
        match k {
            0 => s * self.a + self.b + trig,
            1 => wk * trig + self.a,
            _ => wk * trig,
        }
    }
}

/// A path `ξ(s) = (x(s), y(s))` with [`Trig`] coordinates: lines, the paper's
/// sinusoids (docs/theory.md section 6), ellipses.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrigPath {
    /// x(s).
    pub x: Trig,
    /// y(s).
    pub y: Trig,
}

impl Path for TrigPath {
    fn max_order(&self) -> usize {
        usize::MAX
    }
    fn eval_into(&self, s: f64, out: &mut [Vector2<f64>]) {
        for (k, o) in out.iter_mut().enumerate() {
            *o = Vector2::new(self.x.eval(s, k), self.y.eval(s, k));
        }
    }
    fn enclosure(&self) -> Option<&dyn IntervalPath> {
        Some(self)
    }
}

impl IntervalPath for TrigPath {
    /// Smooth everywhere: sums of a linear function and sinusoids (NaI only for a NaI `s`).
    fn eval_interval(&self, s: Interval, out: &mut [[Interval; 2]]) -> Smoothness {
        for (k, o) in out.iter_mut().enumerate() {
            *o = [self.x.eval_interval(s, k), self.y.eval_interval(s, k)];
        }
        crate::smoothness::entire(&[s])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::path::{BodyOffsetPath, LinePath, WorldOffsetPath};
    use proptest::prelude::*;

    /// Central differences of order k − 1 against order k, and point values inside
    /// the enclosure of a small box round s (the oracle is independent of the
    /// closed forms' derivative bookkeeping).
    fn check(path: &dyn Path, s: f64) {
        let order = path.max_order().min(3);
        let d = path.derivatives(s, order);
        let h = 1e-5;
        let (dp, dm) = (path.derivatives(s + h, order), path.derivatives(s - h, order));
        for k in 1..=order {
            let fd = (dp[k - 1] - dm[k - 1]) / (2.0 * h);
            let scale = 1.0 + d[k].norm();
            assert!((fd - d[k]).norm() < 1e-5 * scale, "order {k} at s = {s}: {fd} vs {}", d[k]);
        }
        let enc = path.enclosure().expect("library paths have enclosures");
        let mut out = [[Interval::ZERO; 2]; 4];
        let b = Interval::new(s - 1e-3, s + 1e-3);
        assert!(enc.eval_interval(b, &mut out[..=order]).is_smooth());
        for t in [s - 1e-3, s - 3e-4, s, s + 7e-4, s + 1e-3] {
            let p = path.derivatives(t, order);
            for k in 0..=order {
                assert!(out[k][0].contains(p[k].x) && out[k][1].contains(p[k].y), "order {k} at {t}");
            }
        }
    }

    fn circle() -> impl Strategy<Value = CirclePath> {
        (-5.0..5.0f64, -5.0..5.0f64, 0.1..10.0f64, -2.0..2.0f64, -3.0..3.0f64).prop_map(|(x, y, r, w, p)| {
            CirclePath {
                centre: Vector2::new(x, y),
                radius: r,
                rate: if w.abs() < 0.1 { 0.5 } else { w },
                phase: p,
            }
        })
    }

    fn sinusoid() -> impl Strategy<Value = SinusoidPath> {
        (-5.0..5.0f64, 0.2..3.0f64, -1.0..1.0f64, 0.0..2.0f64, 0.0..3.0f64, -3.0..3.0f64).prop_map(
            |(o, dx, dy, a, k, p)| SinusoidPath {
                origin: Vector2::new(o, -o),
                direction: Vector2::new(dx, dy),
                amplitude: a,
                wavenumber: k,
                phase: p,
            },
        )
    }

    fn trig() -> impl Strategy<Value = Trig> {
        (-2.0..2.0f64, -5.0..5.0f64, -2.0..2.0f64, -2.0..2.0f64, -1.0..1.0f64)
            .prop_map(|(a, b, c, d, w)| Trig { a, b, c, d, w })
    }

    proptest! {
        #[test]
        fn trig_paths_are_consistent(x in trig(), y in trig(), s in -20.0..20.0f64) {
            check(&TrigPath { x, y }, s);
        }

        #[test]
        fn circles_are_consistent(c in circle(), s in -20.0..20.0f64) {
            check(&c, s);
        }

        #[test]
        fn sinusoids_are_consistent(p in sinusoid(), s in -20.0..20.0f64) {
            check(&p, s);
        }

        #[test]
        fn offsets_of_library_paths_are_consistent(
            c in circle(), lx in -1.0..1.0f64, ly in -1.0..1.0f64, s in -10.0..10.0f64,
        ) {
            let l = LinePath { origin: Vector2::new(lx, ly), direction: Vector2::new(0.1 * ly, -0.05) };
            check(&WorldOffsetPath { centre: c, offset: l }, s);
            check(&BodyOffsetPath { centre: c, offset: l }, s);
        }
    }

    #[test]
    fn a_body_offset_round_a_stop_is_not_smooth() {
        // A line with zero speed: R(θ₀) is undefined everywhere.
        let stop = LinePath { origin: Vector2::zeros(), direction: Vector2::zeros() };
        let p = BodyOffsetPath {
            centre: stop,
            offset: LinePath { origin: Vector2::new(1.0, 0.0), direction: Vector2::zeros() },
        };
        let mut out = [[Interval::ZERO; 2]; 2];
        let flag =
            p.enclosure().expect("parts have enclosures").eval_interval(Interval::new(0.0, 1.0), &mut out);
        assert!(!flag.is_smooth());
        assert!(!out[0][0].is_finite());
    }
}
