//! The ultimate bound of certificate S per unit disturbance (docs/theory.md section
//! 10, "Ultimate bound per unit disturbance"). An actuation error d(t), `|d(t)| ≤ 1`, added to the first two held inputs
//! (δv, δω, or the generalised forces f = B̄δτ of the dynamic loop) on top of the held
//! commands, adds to each step of the sampled loop
//!
//! ```text
//! ζ_{k+1} = M ζ_k + (w_k, 0),   w_k = ∫₀^T e^{F r} E d(t_{k+1} − D − r) dr,   E = G[:, 0..2],
//! ```
//!
//! so `‖w_k‖_{P_zz} ≤ T β`, `β = sup_{p, r ∈ [0, T]} ‖P_zz^{1/2} e^{Fr} E‖₂`, and
//! `‖ζ_{k+1}‖_P ≤ ρ‖ζ_k‖_P + Tβ` gives `limsup ‖ζ_k‖_P ≤ Tβ/(1 − ρ)`. Each component
//! then obeys `|z_j| ≤ ‖ζ‖_P sqrt((P⁻¹)_jj)` at the sampling instants `t_k − D`.
//! Everything is enclosed in interval arithmetic over the whole p-box at once (Fr is
//! small, so one enclosure of `e^{Fr}` is tight enough); `(P⁻¹)_jj ≤ t` is proved as
//! `P − e_j e_jᵀ/t ≻ 0` (a Schur complement) by interval Cholesky.

use nalgebra::DMatrix;

use formation_core::interval::Interval;

use super::dual::{phi1, Dual, DualMatrix};
use super::model::SampledLoop;
use crate::certificates::cholesky::is_positive_definite;

/// The relative slack on `(P⁻¹)_jj` the Schur test tries, in order.
const SCHUR_SLACK: [f64; 15] =
    [0.0, 1e-6, 1e-4, 1e-3, 3e-3, 1e-2, 2e-2, 3e-2, 5e-2, 7e-2, 0.1, 0.2, 0.5, 1.0, 3.0];

/// The bound per unit |d| on each coordinate of z, in the order of z, or `None` when
/// an enclosure or the Schur test fails (or ρ is not below 1).
pub(crate) fn per_unit_disturbance(sl: &SampledLoop, p: &DMatrix<f64>, rho: f64) -> Option<Vec<f64>> {
    let d = sl.dim();
    let n = sl.plant.states();
    if p.nrows() != d || p.ncols() != d {
        return None;
    }
    let gap = (Interval::ONE - Interval::point(rho)).lo();
    if gap.is_nan() || gap <= 0.0 {
        return None;
    }
    let b = sl.whole_box();
    let c = |x: Interval| Dual::<0>::constant(x);
    let (f, g, _) = sl.fgk_in([c(b[0]), c(b[1]), c(b[2])], Some([c(b[4]), c(b[5])]));
    let t = sl.periods_of(sl.sampling_range());
    // e^{Fr} = I + Fr φ₁(Fr) for every r ∈ [0, T].
    let x = f.scale(Interval::new(0.0, t.hi()));
    let exp = DualMatrix::identity(n).add(&x.mul(&phi1(&x)?));
    let w = exp.mul(&g.block(0, 0, n, 2));
    let sym = |i: usize, j: usize| Interval::point(0.5 * (p[(i, j)] + p[(j, i)]));
    // S = Wᵀ P_zz W (2 × 2) and its largest eigenvalue, rounded up.
    let s = |a: usize, bb: usize| {
        (0..n).fold(Interval::ZERO, |acc, i| {
            (0..n).fold(acc, |acc, j| acc + w.at(i, a).v * sym(i, j) * w.at(j, bb).v)
        })
    };
    let (s00, s11, s01) = (s(0, 0), s(1, 1), s(0, 1).hull(s(1, 0)));
    let half = Interval::point(0.5);
    let h = Interval::point(((s00 - s11) * half).mag());
    let off = Interval::point(s01.mag());
    let lmax = (s00 + s11) * half + (h.sqr() + off.sqr()).sqrt();
    if !lmax.hi().is_finite() {
        return None;
    }
    let ultimate =
        Interval::point(t.hi()) * Interval::point(lmax.hi().max(0.0)).sqrt() / Interval::point(gap);
    let inverse = DMatrix::from_fn(d, d, |i, j| 0.5 * (p[(i, j)] + p[(j, i)])).try_inverse()?;
    let pi: Vec<Vec<Interval>> = (0..d).map(|a| (0..d).map(|bb| sym(a, bb)).collect()).collect();
    (0..n)
        .map(|j| {
            // The floating-point (P⁻¹)_jj and ever looser slack: a P conditioned badly
            // enough needs more than a percent.
            let first = inverse[(j, j)] * (1.0 + 1e-9) + f64::MIN_POSITIVE;
            for slack in SCHUR_SLACK {
                let bound = first * (1.0 + slack);
                let mut m = pi.clone();
                m[j][j] -= Interval::ONE / Interval::point(bound);
                if bound > 0.0 && is_positive_definite(&m) {
                    return Some((ultimate * Interval::point(bound).sqrt()).hi());
                }
            }
            None
        })
        .collect()
}
