//! Planar paths ξ(s) with analytic derivatives (docs/theory.md section 1).
//!
//! A [`Path`] yields ξ and its derivatives up to a requested order at one parameter
//! value. The robot paths of section 1 are built from paths: [`WorldOffsetPath`]
//! `ξ₀(s) + l(s)`, [`BodyOffsetPath`] `ξ₀(s) + R(θ₀(s)) l(s)` and any explicit path.
//! The language compiles each robot's path symbolically; the composites here are the
//! same mathematics written a second way, which the tests use as an oracle.

use std::fmt::Debug;

use nalgebra::Vector2;

use crate::enclosure::{IntervalFunction, IntervalJet, IntervalPath, Smoothness};
use crate::interval::Interval;
use crate::jet::Jet;

pub use crate::body_offset::body_offset_into;
pub use crate::order::MAX_ORDER;

/// A planar path `ξ(s) = (x(s), y(s))` with analytic derivatives.
pub trait Path: Send + Sync + Debug {
    /// The highest derivative order [`Path::eval_into`] can produce.
    fn max_order(&self) -> usize;

    /// Writes `ξ⁽ᵏ⁾(s)` into `out[k]` for `k = 0 .. out.len()`.
    ///
    /// `out.len()` must not exceed `max_order() + 1`; implementations may panic
    /// otherwise (a programming error, never a consequence of user input).
    fn eval_into(&self, s: f64, out: &mut [Vector2<f64>]);

    /// `Some((base, c))` if this path is `base(s) + c` for a constant `c` and `base`
    /// may be shared by many paths (e.g. robots at constant world-frame offsets on
    /// one centre): a caller evaluating many paths runs the shared base, hot in
    /// cache, and adds `c` to order 0 itself. Evaluating `base` and adding `c` must
    /// give exactly what [`Path::eval_into`] gives.
    fn split_offset(&self) -> Option<(&dyn Path, Vector2<f64>)> {
        None
    }

    /// The path's interval enclosure, if it has one (docs/theory.md section 9). The
    /// rigorous claims on a path without one are inconclusive; every path of this
    /// crate has one, and so has every path the language compiles.
    fn enclosure(&self) -> Option<&dyn IntervalPath> {
        None
    }

    /// `ξ⁽ᵏ⁾(s)` for `k = 0 ..= order`, allocated (for tests and reports, not hot loops).
    fn derivatives(&self, s: f64, order: usize) -> Vec<Vector2<f64>> {
        let mut out = vec![Vector2::zeros(); order + 1];
        self.eval_into(s, &mut out);
        out
    }
}

/// A scalar function of one variable with analytic derivatives, such as ω₀(t) of (20).
pub trait ScalarFunction: Send + Sync + Debug {
    /// The highest derivative order [`ScalarFunction::eval_into`] can produce.
    fn max_order(&self) -> usize;

    /// Writes `f⁽ᵏ⁾(t)` into `out[k]` for `k = 0 .. out.len()`.
    fn eval_into(&self, t: f64, out: &mut [f64]);

    /// The function's interval enclosure, if it has one (needed to prove ω₀ > 0 and
    /// the gain condition (21)).
    fn enclosure(&self) -> Option<&dyn IntervalFunction> {
        None
    }

    /// `f(t)` alone.
    fn value(&self, t: f64) -> f64 {
        let mut out = [0.0];
        self.eval_into(t, &mut out);
        out[0]
    }
}

/// A constant scalar function, e.g. `ω₀(t) = 5`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ConstantFunction(pub f64);

impl ScalarFunction for ConstantFunction {
    fn max_order(&self) -> usize {
        usize::MAX
    }
    fn eval_into(&self, _t: f64, out: &mut [f64]) {
        out.fill(0.0);
        if let Some(v) = out.first_mut() {
            *v = self.0;
        }
    }
    fn enclosure(&self) -> Option<&dyn IntervalFunction> {
        Some(self)
    }
}

impl IntervalFunction for ConstantFunction {
    fn eval_interval(&self, _t: Interval) -> Interval {
        Interval::point(self.0)
    }
    fn eval_derivative_interval(&self, _t: Interval, order: usize) -> Option<(Interval, Smoothness)> {
        let v = if order == 0 { Interval::point(self.0) } else { Interval::ZERO };
        Some((v, Smoothness::Smooth))
    }
}

/// A straight line `ξ(s) = origin + s · direction`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinePath {
    /// `ξ(0)`.
    pub origin: Vector2<f64>,
    /// `ξ'(s)`, constant.
    pub direction: Vector2<f64>,
}

impl LinePath {
    /// The constant path `ξ(s) = c`, e.g. a fixed offset.
    pub fn constant(c: Vector2<f64>) -> Self {
        LinePath { origin: c, direction: Vector2::zeros() }
    }
}

impl Path for LinePath {
    fn max_order(&self) -> usize {
        usize::MAX
    }
    fn eval_into(&self, s: f64, out: &mut [Vector2<f64>]) {
        for (k, o) in out.iter_mut().enumerate() {
            *o = match k {
                0 => self.origin + self.direction * s,
                1 => self.direction,
                _ => Vector2::zeros(),
            };
        }
    }
    fn enclosure(&self) -> Option<&dyn IntervalPath> {
        Some(self)
    }
}

impl IntervalPath for LinePath {
    fn eval_interval(&self, s: Interval, out: &mut [[Interval; 2]]) -> Smoothness {
        let (o, d) = (self.origin, self.direction);
        for (k, e) in out.iter_mut().enumerate() {
            *e = match k {
                0 => [Interval::point(o.x) + s * d.x, Interval::point(o.y) + s * d.y],
                1 => [Interval::point(d.x), Interval::point(d.y)],
                _ => [Interval::ZERO; 2],
            };
        }
        Smoothness::Smooth
    }
}

/// World-frame offset (section 1): `ξᵢ(s) = ξ₀(s) + lᵢ(s)`.
#[derive(Debug)]
pub struct WorldOffsetPath<C, L> {
    /// The centre path ξ₀.
    pub centre: C,
    /// The offset lᵢ(s), itself a path.
    pub offset: L,
}

impl<C: Path, L: Path> Path for WorldOffsetPath<C, L> {
    fn max_order(&self) -> usize {
        self.centre.max_order().min(self.offset.max_order())
    }
    fn eval_into(&self, s: f64, out: &mut [Vector2<f64>]) {
        let n = out.len();
        assert!(n <= MAX_ORDER + 1, "order {} above MAX_ORDER", n - 1);
        let mut l = [Vector2::zeros(); MAX_ORDER + 1];
        self.centre.eval_into(s, out);
        self.offset.eval_into(s, &mut l[..n]);
        for (o, lk) in out.iter_mut().zip(&l) {
            *o += lk;
        }
    }
    fn enclosure(&self) -> Option<&dyn IntervalPath> {
        (self.centre.enclosure().is_some() && self.offset.enclosure().is_some()).then_some(self as _)
    }
}

impl<C: Path, L: Path> IntervalPath for WorldOffsetPath<C, L> {
    fn eval_interval(&self, s: Interval, out: &mut [[Interval; 2]]) -> Smoothness {
        let (Some(centre), Some(offset)) = (self.centre.enclosure(), self.offset.enclosure()) else {
            return crate::enclosure::unknown(out);
        };
        let n = out.len().min(MAX_ORDER + 1);
        let mut l = [[Interval::ZERO; 2]; MAX_ORDER + 1];
        let flag = centre.eval_interval(s, &mut out[..n]).and(offset.eval_interval(s, &mut l[..n]));
        for (o, lk) in out.iter_mut().zip(&l) {
            *o = [o[0] + lk[0], o[1] + lk[1]];
        }
        flag
    }
}

/// Body-frame offset (section 1): `ξᵢ(s) = ξ₀(s) + R(θ₀(s)) lᵢ(s)`, computed as
/// `ξ₀ + (x₀' l_x − y₀' l_y, y₀' l_x + x₀' l_y) / |ξ₀'|`, which needs no atan2.
/// Order k of ξᵢ needs order k + 1 of ξ₀. Derivatives by Taylor-jet arithmetic.
#[derive(Debug)]
pub struct BodyOffsetPath<C, L> {
    /// The centre path ξ₀.
    pub centre: C,
    /// The offset lᵢ(s) in the centre's own frame.
    pub offset: L,
}

impl<C: Path, L: Path> Path for BodyOffsetPath<C, L> {
    fn max_order(&self) -> usize {
        self.centre.max_order().saturating_sub(1).min(self.offset.max_order()).min(MAX_ORDER - 1)
    }
    fn eval_into(&self, s: f64, out: &mut [Vector2<f64>]) {
        let n = out.len();
        if n == 0 {
            return;
        }
        assert!(n <= MAX_ORDER, "order {} above the body-frame limit", n - 1);
        let mut c = [Vector2::zeros(); MAX_ORDER + 1];
        let mut l = [Vector2::zeros(); MAX_ORDER + 1];
        self.centre.eval_into(s, &mut c[..n + 1]);
        self.offset.eval_into(s, &mut l[..n]);
        // Jets of order n − 1: the outputs are derivatives 0 ..= n − 1.
        let jet = |f: &dyn Fn(usize) -> f64| Jet::from_derivatives(n - 1, f);
        let dx0 = jet(&|k| c[k + 1].x);
        let dy0 = jet(&|k| c[k + 1].y);
        let lx = jet(&|k| l[k].x);
        let ly = jet(&|k| l[k].y);
        let inv_norm = (dx0 * dx0 + dy0 * dy0).sqrt().recip();
        let rx = (dx0 * lx - dy0 * ly) * inv_norm;
        let ry = (dy0 * lx + dx0 * ly) * inv_norm;
        for (k, o) in out.iter_mut().enumerate() {
            *o = c[k] + Vector2::new(rx.derivative(k), ry.derivative(k));
        }
    }
    fn enclosure(&self) -> Option<&dyn IntervalPath> {
        (self.centre.enclosure().is_some() && self.offset.enclosure().is_some()).then_some(self as _)
    }
}

impl<C: Path, L: Path> IntervalPath for BodyOffsetPath<C, L> {
    /// The same formula as [`Path::eval_into`] in interval Taylor arithmetic; not
    /// smooth (and unbounded) where the centre's speed `|ξ₀'|` may vanish.
    fn eval_interval(&self, s: Interval, out: &mut [[Interval; 2]]) -> Smoothness {
        let (Some(centre), Some(offset)) = (self.centre.enclosure(), self.offset.enclosure()) else {
            return crate::enclosure::unknown(out);
        };
        let n = out.len().min(MAX_ORDER);
        if n == 0 {
            return Smoothness::Smooth;
        }
        let mut c = [[Interval::ZERO; 2]; MAX_ORDER + 1];
        let mut l = [[Interval::ZERO; 2]; MAX_ORDER + 1];
        let flag = centre.eval_interval(s, &mut c[..n + 1]).and(offset.eval_interval(s, &mut l[..n]));
        let jet = |f: &dyn Fn(usize) -> Interval| IntervalJet::from_derivatives(n - 1, f);
        let dx0 = jet(&|k| c[k + 1][0]);
        let dy0 = jet(&|k| c[k + 1][1]);
        let lx = jet(&|k| l[k][0]);
        let ly = jet(&|k| l[k][1]);
        let Some(inv_norm) = dx0.mul(dx0).add(dy0.mul(dy0)).rsqrt() else {
            let _ = crate::enclosure::unknown(out);
            return Smoothness::NotSmooth(crate::smoothness::Singularity::DivisionByZero);
        };
        let rx = dx0.mul(lx).sub(dy0.mul(ly)).mul(inv_norm);
        let ry = dy0.mul(lx).add(dx0.mul(ly)).mul(inv_norm);
        for (k, o) in out.iter_mut().enumerate() {
            *o = if k < n {
                [c[k][0] + rx.derivative(k), c[k][1] + ry.derivative(k)]
            } else {
                // Orders beyond the body-frame limit are not derivatives.
                [Interval::ENTIRE; 2]
            };
        }
        if out.len() > n {
            return flag.and(Smoothness::NotSmooth(crate::smoothness::Singularity::Undefined));
        }
        flag
    }
}

impl<P: Path + ?Sized> Path for &P {
    fn max_order(&self) -> usize {
        (**self).max_order()
    }
    fn eval_into(&self, s: f64, out: &mut [Vector2<f64>]) {
        (**self).eval_into(s, out)
    }
    fn split_offset(&self) -> Option<(&dyn Path, Vector2<f64>)> {
        (**self).split_offset()
    }
    fn enclosure(&self) -> Option<&dyn IntervalPath> {
        (**self).enclosure()
    }
}

impl<P: Path + ?Sized> Path for std::sync::Arc<P> {
    fn max_order(&self) -> usize {
        (**self).max_order()
    }
    fn eval_into(&self, s: f64, out: &mut [Vector2<f64>]) {
        (**self).eval_into(s, out)
    }
    fn split_offset(&self) -> Option<(&dyn Path, Vector2<f64>)> {
        (**self).split_offset()
    }
    fn enclosure(&self) -> Option<&dyn IntervalPath> {
        (**self).enclosure()
    }
}

impl<P: Path + ?Sized> Path for Box<P> {
    fn max_order(&self) -> usize {
        (**self).max_order()
    }
    fn eval_into(&self, s: f64, out: &mut [Vector2<f64>]) {
        (**self).eval_into(s, out)
    }
    fn split_offset(&self) -> Option<(&dyn Path, Vector2<f64>)> {
        (**self).split_offset()
    }
    fn enclosure(&self) -> Option<&dyn IntervalPath> {
        (**self).enclosure()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    /// A circle of radius ρ: ξ₀ = ρ (cos s, sin s), derivatives in closed form.
    #[derive(Debug)]
    struct Circle(f64);

    impl Path for Circle {
        fn max_order(&self) -> usize {
            usize::MAX
        }
        fn eval_into(&self, s: f64, out: &mut [Vector2<f64>]) {
            for (k, o) in out.iter_mut().enumerate() {
                let a = s + k as f64 * std::f64::consts::FRAC_PI_2;
                *o = Vector2::new(a.cos(), a.sin()) * self.0;
            }
        }
    }

    #[test]
    fn body_offset_on_a_circle_is_a_circle_of_another_radius() {
        // Ahead-and-left offset (lx, ly) in the frame of a counter-clockwise circle: the
        // offset point moves on a circle of radius |(ρ − ly, lx)|, at the same rate.
        let (rho, lx, ly) = (2.0, 0.3, 0.5);
        let p = BodyOffsetPath {
            centre: Circle(rho),
            offset: LinePath { origin: Vector2::new(lx, ly), direction: Vector2::zeros() },
        };
        assert_eq!(p.max_order(), MAX_ORDER - 1);
        for &s in &[0.0, 0.7, 2.0, -3.1] {
            let d = p.derivatives(s, 3);
            // ξ = ρ(cos, sin) + R(s + π/2)(lx, ly) = (ρ − ly)(cos, sin) + lx(−sin, cos)
            let expect = |k: usize| {
                let a = s + k as f64 * std::f64::consts::FRAC_PI_2;
                Vector2::new(a.cos(), a.sin()) * (rho - ly) + Vector2::new(-a.sin(), a.cos()) * lx
            };
            for (k, dk) in d.iter().enumerate() {
                assert_relative_eq!(*dk, expect(k), epsilon = 1e-12);
            }
        }
    }
}
