//! Truncated Taylor series ("jets") in one variable, for the derivatives of
//! composite paths. A jet of order n holds the Taylor coefficients
//! `c[k] = f⁽ᵏ⁾(s)/k!` for `k = 0 ..= n`; products are Cauchy products.

use std::ops::{Add, Mul, Sub};

use crate::order::MAX_ORDER;

const LEN: usize = MAX_ORDER + 2;

/// A truncated Taylor series of order at most `MAX_ORDER + 1`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Jet {
    c: [f64; LEN],
    n: usize,
}

fn factorial(k: usize) -> f64 {
    (1..=k).map(|j| j as f64).product()
}

impl Jet {
    /// The jet of order `n` whose k-th derivative is `d(k)`.
    pub fn from_derivatives(n: usize, d: impl Fn(usize) -> f64) -> Self {
        assert!(n < LEN, "jet order {n} too high");
        let mut c = [0.0; LEN];
        for (k, ck) in c.iter_mut().enumerate().take(n + 1) {
            *ck = d(k) / factorial(k);
        }
        Jet { c, n }
    }

    /// The k-th derivative at the expansion point.
    pub fn derivative(&self, k: usize) -> f64 {
        if k > self.n {
            0.0
        } else {
            self.c[k] * factorial(k)
        }
    }

    /// Applies a function given its derivatives `g⁽ʲ⁾(c₀)` at the value, by
    /// composition of Taylor series: g(c₀ + h) with `h = self − c₀`.
    fn compose(self, g: &[f64]) -> Self {
        let mut h = self;
        h.c[0] = 0.0;
        let mut out = Jet { c: [0.0; LEN], n: self.n };
        let mut power = Jet::from_derivatives(self.n, |k| if k == 0 { 1.0 } else { 0.0 });
        for (j, gj) in g.iter().enumerate().take(self.n + 1) {
            let coef = gj / factorial(j);
            for k in 0..=self.n {
                out.c[k] += coef * power.c[k];
            }
            power = power * h;
        }
        out
    }

    /// `1 / self`.
    pub fn recip(self) -> Self {
        let x = self.c[0];
        // d^j/dx^j x^-1 = (-1)^j j! x^-(j+1)
        let g: Vec<f64> =
            (0..=self.n).map(|j| (-1f64).powi(j as i32) * factorial(j) * x.powi(-(j as i32) - 1)).collect();
        self.compose(&g)
    }

    /// `sqrt(self)`.
    pub fn sqrt(self) -> Self {
        let x = self.c[0];
        // d^j/dx^j x^(1/2) = (1/2)(1/2 − 1)…(1/2 − j + 1) x^(1/2 − j)
        let mut g = Vec::with_capacity(self.n + 1);
        let mut coef = 1.0;
        for j in 0..=self.n {
            g.push(coef * x.powf(0.5 - j as f64));
            coef *= 0.5 - j as f64;
        }
        self.compose(&g)
    }
}

impl Add for Jet {
    type Output = Jet;
    fn add(mut self, rhs: Jet) -> Jet {
        for k in 0..=self.n {
            self.c[k] += rhs.c[k];
        }
        self
    }
}

impl Sub for Jet {
    type Output = Jet;
    fn sub(mut self, rhs: Jet) -> Jet {
        for k in 0..=self.n {
            self.c[k] -= rhs.c[k];
        }
        self
    }
}

impl Mul for Jet {
    type Output = Jet;
    #[allow(clippy::suspicious_arithmetic_impl)] // index arithmetic of the Cauchy product
    fn mul(self, rhs: Jet) -> Jet {
        let n = self.n.min(rhs.n);
        let mut c = [0.0; LEN];
        for (k, ck) in c.iter_mut().enumerate().take(n + 1) {
            *ck = (0..=k).map(|j| self.c[j] * rhs.c[k - j]).sum();
        }
        Jet { c, n }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn sqrt_and_recip_match_closed_forms() {
        // f(s) = 1 + s², at s = 0.7: sqrt(f) and 1/f with known derivatives.
        let s = 0.7f64;
        let f = Jet::from_derivatives(3, |k| match k {
            0 => 1.0 + s * s,
            1 => 2.0 * s,
            2 => 2.0,
            _ => 0.0,
        });
        let r = f.sqrt();
        let q = 1.0 + s * s;
        assert_relative_eq!(r.derivative(0), q.sqrt(), epsilon = 1e-14);
        assert_relative_eq!(r.derivative(1), s / q.sqrt(), epsilon = 1e-14);
        assert_relative_eq!(r.derivative(2), q.powf(-1.5), epsilon = 1e-14);
        assert_relative_eq!(r.derivative(3), -3.0 * s * q.powf(-2.5), epsilon = 1e-13);
        let i = f.recip();
        assert_relative_eq!(i.derivative(1), -2.0 * s / (q * q), epsilon = 1e-14);
        assert_relative_eq!(i.derivative(2), (6.0 * s * s - 2.0) / q.powi(3), epsilon = 1e-13);
    }
}
