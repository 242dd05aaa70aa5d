//! The body-frame offset of section 1 with its derivatives, in Taylor coefficients
//! and straight-line code: the hot path of compiled body-frame paths (the language's
//! programs call it; [`crate::path::BodyOffsetPath`] is the same mathematics by jets).
//! Reached as [`crate::path::body_offset_into`].

use nalgebra::Vector2;

use crate::order::MAX_ORDER;

const LEN: usize = MAX_ORDER + 2;

/// `k!` for the orders of [`body_offset_into`].
const FACT: [f64; LEN] = [1.0, 1.0, 2.0, 6.0, 24.0, 120.0];

/// The body-frame offset of section 1 with its derivatives:
/// `out[k] = ξ₀⁽ᵏ⁾ + (R(θ₀) l)⁽ᵏ⁾` for `k < out.len()`, from `centre[k] = ξ₀⁽ᵏ⁾`
/// (`k ≤ out.len()`: one order more) and `offset[k] = l⁽ᵏ⁾` (`k < out.len()`).
///
/// `R(θ₀) l = (x₀' lx − y₀' ly, y₀' lx + x₀' ly) · r` with `r = (x₀'² + y₀'²)^(−1/2)`,
/// all in Taylor coefficients: Cauchy products and, for r, the recurrence of a power
/// `u = f^α` (`f u' = α f' u`): `k f₀ u_k = Σ_{j=1..k} (α j − (k − j)) f_j u_{k−j}`.
/// The jets must be regular (`ξ₀' ≠ 0`), as the path itself requires.
/// Straight-line code with no allocation, for the hot path of compiled paths.
pub fn body_offset_into(centre: &[Vector2<f64>], offset: &[Vector2<f64>], out: &mut [Vector2<f64>]) {
    match out.len() {
        0 => {}
        1 => body::<1>(centre, offset, out),
        2 => body::<2>(centre, offset, out),
        3 => body::<3>(centre, offset, out),
        4 => body::<4>(centre, offset, out),
        5 => body::<5>(centre, offset, out),
        n => panic!("body-frame order {} above {}", n - 1, LEN - 2),
    }
}

#[inline(always)]
fn body<const N: usize>(centre: &[Vector2<f64>], offset: &[Vector2<f64>], out: &mut [Vector2<f64>]) {
    const INV_FACT: [f64; LEN] = [1.0, 1.0, 0.5, 1.0 / 6.0, 1.0 / 24.0, 1.0 / 120.0];
    let (centre, offset) = (&centre[..N + 1], &offset[..N]);
    // Taylor coefficients of x₀', y₀', lx, ly.
    let mut a = [0.0; N];
    let mut b = [0.0; N];
    let mut p = [0.0; N];
    let mut q = [0.0; N];
    for k in 0..N {
        a[k] = centre[k + 1].x * INV_FACT[k];
        b[k] = centre[k + 1].y * INV_FACT[k];
        p[k] = offset[k].x * INV_FACT[k];
        q[k] = offset[k].y * INV_FACT[k];
    }
    // f = x₀'² + y₀'², u = x₀' lx − y₀' ly, v = y₀' lx + x₀' ly.
    let mut f = [0.0; N];
    let mut u = [0.0; N];
    let mut v = [0.0; N];
    for k in 0..N {
        for j in 0..=k {
            f[k] += a[j] * a[k - j] + b[j] * b[k - j];
        }
    }
    if offset[1..].iter().all(|d| d.x == 0.0 && d.y == 0.0) {
        // A constant offset (the common case): the Cauchy products have one term.
        for k in 0..N {
            u[k] = a[k] * p[0] - b[k] * q[0];
            v[k] = b[k] * p[0] + a[k] * q[0];
        }
    } else {
        for k in 0..N {
            for j in 0..=k {
                u[k] += a[j] * p[k - j] - b[j] * q[k - j];
                v[k] += b[j] * p[k - j] + a[j] * q[k - j];
            }
        }
    }
    // r = f^(−1/2) = r₀ g with r₀ = f₀^(−1/2) and g = (1 + H)^(−1/2), H = f/f₀ − 1 =
    // Σ h_j t^j: g needs only 1/f₀, so it and the products u g, v g run while the
    // square root is in flight, and its coefficients in closed form (the binomial
    // series 1 − H/2 + 3H²/8 − 5H³/16 + 35H⁴/128) have short dependency chains.
    let inv_f0 = 1.0 / f[0];
    let r0 = f[0].sqrt() * inv_f0;
    let mut h = [0.0; LEN];
    for k in 1..N {
        h[k] = f[k] * inv_f0;
    }
    let mut g = [0.0; N];
    g[0] = 1.0;
    if N > 1 {
        g[1] = -0.5 * h[1];
    }
    if N > 2 {
        g[2] = -0.5 * h[2] + 0.375 * h[1] * h[1];
    }
    if N > 3 {
        g[3] = -0.5 * h[3] + 0.75 * h[1] * h[2] - 0.3125 * h[1] * h[1] * h[1];
    }
    if N > 4 {
        let h11 = h[1] * h[1];
        g[4] = -0.5 * h[4] + 0.375 * h[2] * h[2] + 0.75 * h[1] * h[3] - 0.9375 * h11 * h[2]
            + 0.2734375 * h11 * h11;
    }
    for k in 0..N {
        let (mut x, mut y) = (0.0, 0.0);
        for j in 0..=k {
            x += u[j] * g[k - j];
            y += v[j] * g[k - j];
        }
        out[k] = centre[k] + Vector2::new(x, y) * (FACT[k] * r0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn body_offset_into_matches_the_jet_composite() {
        use crate::path::{BodyOffsetPath, LinePath, Path};
        #[derive(Debug)]
        struct Wavy;
        impl Path for Wavy {
            fn max_order(&self) -> usize {
                usize::MAX
            }
            fn eval_into(&self, s: f64, out: &mut [Vector2<f64>]) {
                // (s + 0.3 sin 2s, 0.7 cos s): derivatives in closed form.
                for (k, o) in out.iter_mut().enumerate() {
                    let ph = k as f64 * std::f64::consts::FRAC_PI_2;
                    let x =
                        0.3 * 2f64.powi(k as i32) * (2.0 * s + ph).sin() + [s, 1.0, 0.0, 0.0, 0.0, 0.0][k];
                    *o = Vector2::new(x, 0.7 * (s + ph).cos());
                }
            }
        }
        let offset = LinePath { origin: Vector2::new(0.4, -0.9), direction: Vector2::new(0.1, 0.05) };
        let oracle = BodyOffsetPath { centre: Wavy, offset };
        for &s in &[-2.0, 0.0, 0.4, 1.3, 7.0] {
            for n in 1..=4 {
                let c = Wavy.derivatives(s, n);
                let l = offset.derivatives(s, n - 1);
                let mut out = vec![Vector2::zeros(); n];
                body_offset_into(&c, &l, &mut out);
                let want = oracle.derivatives(s, n - 1);
                for (k, (o, w)) in out.iter().zip(&want).enumerate() {
                    assert_relative_eq!(*o, *w, epsilon = 1e-11 * (1.0 + w.norm()));
                    let _ = k;
                }
            }
        }
    }
}
