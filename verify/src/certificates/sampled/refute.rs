//! Refutation of S (docs/theory.md section 10, "Refutation"): a frozen p (and model) whose one-step
//! map `M(p)` has an eigenvalue of modulus > 1, proved by Krawczyk's operator on
//! `(M − λI)x = 0`, `x_k = 1`: for a real λ in the unknowns (λ, x_j, j ≠ k); for a
//! complex pair λ = a + ib, x = u + iv, in the real form
//! `Mu − au + bv = 0, Mv − bu − av = 0` with `u_k = 1, v_k = 0`, unknowns
//! (a, b, u_j, v_j, j ≠ k). No P contracts such an M, so no common P exists for a box
//! that contains p; and wherever the path holds p constant the sampled loop is
//! unstable.

use nalgebra::DMatrix;

use formation_core::interval::Interval;

use super::dual::Dual;
use super::dynamic::DynamicModel;
use super::model::{frozen_window, spectral_radius, Plant, SampledLoop, FROZEN_WINDOW};

/// A proved eigenvalue outside the unit disc.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Eigenvalue {
    /// The enclosure of λ (of its real part for a complex pair).
    pub lambda: (f64, f64),
    /// The enclosure of the imaginary part of the pair's member with Im λ > 0, `None`
    /// for a real eigenvalue.
    pub lambda_im: Option<(f64, f64)>,
    /// A lower bound of |λ| (> 1).
    pub modulus: f64,
    /// The p of the frozen map.
    pub p: [f64; 3],
}

/// `[M] = I + T [N]` at the point p (the midpoint of the sampling coordinate), enclosed.
fn m_enclosure(sl: &SampledLoop, p: [f64; 3]) -> Option<Vec<Vec<Interval>>> {
    let s = sl.sampling_range();
    let s = Interval::point(s.mid());
    let n = sl.n_matrix(p.map(|x| Dual::<0>::constant(Interval::point(x))), s)?;
    let t = sl.periods_of(s);
    Some(
        (0..n.rows)
            .map(|i| {
                (0..n.cols)
                    .map(|j| {
                        let e = t * n.at(i, j).v;
                        if i == j {
                            e + Interval::ONE
                        } else {
                            e
                        }
                    })
                    .collect()
            })
            .collect(),
    )
}

/// The largest frozen spectral radius over the `true_within` box of `model` (its 64
/// vertices, Θ̂ = Θ) and the grid of 3 points per axis of the p-box, with the Θ and p
/// that attain it first (vertices, then grid points, in order): the robust block's
/// screen, by the maps [`SampledLoop::m_at`] (from their enclosures' midpoints; maps
/// not found are skipped). `None` when no map is found.
///
/// With `fast`, the same verdict for less: the floating-point maps
/// ([`SampledLoop::m_at_float`]) equal those to rounding (radii within 1e-9 relative,
/// tested). Where every one is found and their largest radius is below
/// `1 − FROZEN_WINDOW`, that largest and its point are returned (below 1, like the
/// enclosed maps'; the point may be another of nearly equal radius, and the robust
/// block reads only that it is below 1). Otherwise only the points of
/// [`frozen_window`] are screened again with the enclosed maps, so the answer is theirs
/// exactly.
pub(crate) fn frozen_screen(
    sl: &SampledLoop,
    model: &DynamicModel,
    fast: bool,
) -> Option<(f64, [f64; 6], [f64; 3])> {
    let vertex = |theta: [f64; 6]| sl.with_plant(Plant::Dynamic(model.at_theta(theta)));
    let points: Vec<([f64; 6], [f64; 3])> = (0..64u32)
        .flat_map(|mask| {
            let theta: [f64; 6] =
                std::array::from_fn(|j| if mask >> j & 1 == 1 { model.theta[j].1 } else { model.theta[j].0 });
            vertex(theta).grid(3).into_iter().map(move |p| (theta, p))
        })
        .collect();
    let radius = |&(theta, p): &([f64; 6], [f64; 3]), exact: bool| {
        let v = vertex(theta);
        if exact { v.m_at(p) } else { v.m_at_float(p) }.map(spectral_radius)
    };
    let floats: Option<Vec<f64>> =
        if fast { points.iter().map(|q| radius(q, false)).collect() } else { None };
    if let Some(fl) = floats.as_deref().filter(|fl| fl.iter().all(|r| r.is_finite())) {
        let best = fl.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if best < 1.0 - FROZEN_WINDOW {
            let k = fl.iter().position(|&r| r == best)?;
            return Some((best, points[k].0, points[k].1));
        }
    }
    // The first largest radius of the enclosed maps in the window.
    let mut worst: Option<(f64, [f64; 6], [f64; 3])> = None;
    for k in frozen_window(floats.as_deref(), points.len()) {
        let Some(r) = radius(&points[k], true) else { continue };
        if worst.is_none_or(|(w, _, _)| r > w) {
            worst = Some((r, points[k].0, points[k].1));
        }
    }
    worst
}

/// Proves an eigenvalue of `M(p)` with `|λ| > 1`, if floating point finds one: the
/// real one of largest modulus, else the complex pair of largest modulus; `None` when
/// none is proved.
pub(crate) fn unstable_eigenvalue(sl: &SampledLoop, p: [f64; 3]) -> Option<Eigenvalue> {
    let m = m_enclosure(sl, p)?;
    let d = m.len();
    let mid = DMatrix::from_fn(d, d, |i, j| m[i][j].mid());
    let eig = mid.complex_eigenvalues();
    let scale = eig.iter().map(|c| c.norm()).fold(0.0f64, f64::max).max(1.0);
    let real = eig
        .iter()
        .filter(|c| c.im.abs() <= 1e-9 * scale && c.re.abs() > 1.0)
        .map(|c| c.re)
        .max_by(|a, b| a.abs().total_cmp(&b.abs()));
    if let Some(e) = real.and_then(|lambda| real_eigenvalue(&m, &mid, lambda, p)) {
        return Some(e);
    }
    let pair = eig
        .iter()
        .filter(|c| c.im > 1e-9 * scale && c.norm() > 1.0)
        .max_by(|a, b| a.norm().total_cmp(&b.norm()))?;
    complex_eigenvalue(&m, &mid, *pair, p)
}

/// The real eigenpair near `lambda` by Krawczyk's test, if |λ| > 1 is proved.
fn real_eigenvalue(m: &[Vec<Interval>], mid: &DMatrix<f64>, lambda: f64, p: [f64; 3]) -> Option<Eigenvalue> {
    let d = m.len();
    // The eigenvector: the right singular vector of the smallest singular value.
    let shifted = mid - DMatrix::identity(d, d) * lambda;
    let svd = shifted.svd(false, true);
    let v_t = svd.v_t?;
    let k_min = (0..d).min_by(|&a, &b| svd.singular_values[a].total_cmp(&svd.singular_values[b]))?;
    let x: Vec<f64> = (0..d).map(|j| v_t[(k_min, j)]).collect();
    let k = (0..d).max_by(|&a, &b| x[a].abs().total_cmp(&x[b].abs()))?;
    let x: Vec<f64> = x.iter().map(|v| v / x[k]).collect();
    // Unknown 0 is λ, unknown c ≥ 1 is x_{col(c)}.
    let col = |c: usize| if c - 1 < k { c - 1 } else { c };
    let y0: Vec<f64> = std::iter::once(lambda).chain((1..d).map(|c| x[col(c)])).collect();
    let unpack = |y: &[Interval]| {
        let mut xs = vec![Interval::ONE; d];
        for c in 1..d {
            xs[col(c)] = y[c];
        }
        (y[0], xs)
    };
    let f = |y: &[Interval]| -> Vec<Interval> {
        let (l, xs) = unpack(y);
        (0..d).map(|i| (0..d).fold(Interval::ZERO, |s, j| s + m[i][j] * xs[j]) - l * xs[i]).collect()
    };
    // J(y): column 0 is −x, column c is M[:, col(c)] − λ e_{col(c)}.
    let jac = |y: &[Interval]| -> Vec<Vec<Interval>> {
        let (l, xs) = unpack(y);
        (0..d)
            .map(|i| {
                (0..d)
                    .map(|c| {
                        if c == 0 {
                            -xs[i]
                        } else if i == col(c) {
                            m[i][col(c)] - l
                        } else {
                            m[i][col(c)]
                        }
                    })
                    .collect()
            })
            .collect()
    };
    let l = krawczyk(&y0, f, jac)?[0];
    let modulus = if l.lo() > 0.0 { l.lo() } else { -l.hi() };
    (modulus > 1.0).then_some(Eigenvalue { lambda: (l.lo(), l.hi()), lambda_im: None, modulus, p })
}

/// The complex eigenpair near `lambda` (Im λ > 0) by Krawczyk's test on the real
/// form (module doc), if `a² + b² > 1` is proved.
fn complex_eigenvalue(
    m: &[Vec<Interval>],
    mid: &DMatrix<f64>,
    lambda: nalgebra::Complex<f64>,
    p: [f64; 3],
) -> Option<Eigenvalue> {
    use nalgebra::Complex;
    let d = m.len();
    let mc = mid.map(|x| Complex::new(x, 0.0));
    let shifted = &mc - DMatrix::<Complex<f64>>::identity(d, d) * lambda;
    let svd = shifted.svd(false, true);
    let v_t = svd.v_t?;
    let k_min = (0..d).min_by(|&a, &b| svd.singular_values[a].total_cmp(&svd.singular_values[b]))?;
    // The right singular vector is the conjugate of the row of Vᴴ.
    let x: Vec<Complex<f64>> = (0..d).map(|j| v_t[(k_min, j)].conj()).collect();
    let k = (0..d).max_by(|&a, &b| x[a].norm().total_cmp(&x[b].norm()))?;
    let x: Vec<Complex<f64>> = x.iter().map(|v| v / x[k]).collect();
    // Unknowns: 0 = a, 1 = b, 2 + c = u_{col(c)}, 2 + (d − 1) + c = v_{col(c)}, c < d − 1.
    let col = |c: usize| if c < k { c } else { c + 1 };
    let n = 2 * d;
    let mut y0 = vec![lambda.re, lambda.im];
    y0.extend((0..d - 1).map(|c| x[col(c)].re));
    y0.extend((0..d - 1).map(|c| x[col(c)].im));
    let unpack = |y: &[Interval]| {
        let (mut u, mut v) = (vec![Interval::ONE; d], vec![Interval::ZERO; d]);
        for c in 0..d - 1 {
            u[col(c)] = y[2 + c];
            v[col(c)] = y[2 + d - 1 + c];
        }
        (y[0], y[1], u, v)
    };
    let f = |y: &[Interval]| -> Vec<Interval> {
        let (a, b, u, v) = unpack(y);
        let mx = |w: &[Interval], i: usize| (0..d).fold(Interval::ZERO, |s, j| s + m[i][j] * w[j]);
        let mut out: Vec<Interval> = (0..d).map(|i| mx(&u, i) - a * u[i] + b * v[i]).collect();
        out.extend((0..d).map(|i| mx(&v, i) - b * u[i] - a * v[i]));
        out
    };
    let jac = |y: &[Interval]| -> Vec<Vec<Interval>> {
        let (a, b, u, v) = unpack(y);
        (0..n)
            .map(|row| {
                let (i, second) = (row % d, row >= d);
                (0..n)
                    .map(|c| match c {
                        0 => -(if second { v[i] } else { u[i] }),
                        1 => {
                            if second {
                                -u[i]
                            } else {
                                v[i]
                            }
                        }
                        _ => {
                            let (j, of_v) = if c - 2 < d - 1 {
                                (col(c - 2), false)
                            } else {
                                (col(c - 2 - (d - 1)), true)
                            };
                            // r_i = (Mu)_i − a u_i + b v_i, s_i = (Mv)_i − b u_i − a v_i.
                            let diag = |x: Interval| if i == j { x } else { Interval::ZERO };
                            match (second, of_v) {
                                (false, false) => m[i][j] - diag(a),
                                (false, true) => diag(b),
                                (true, false) => -diag(b),
                                (true, true) => m[i][j] - diag(a),
                            }
                        }
                    })
                    .collect()
            })
            .collect()
    };
    let y = krawczyk(&y0, f, jac)?;
    let (a, b) = (y[0], y[1]);
    let modulus = (a.sqr() + b.sqr()).sqrt().lo();
    (modulus > 1.0 && b.lo() > 0.0).then_some(Eigenvalue {
        lambda: (a.lo(), a.hi()),
        lambda_im: Some((b.lo(), b.hi())),
        modulus,
        p,
    })
}

/// Krawczyk's test for `f(y) = 0` near `y0`: with `R ≈ J(y0)⁻¹` and a box Y about
/// y0, `K(Y) = y0 − R f(y0) + (I − R J(Y))(Y − y0) ⊂ int Y` proves a unique zero in Y;
/// returns K(Y). f and J are evaluated in interval arithmetic (over the enclosure of
/// M, so the zero exists for every M in it).
fn krawczyk(
    y0: &[f64],
    f: impl Fn(&[Interval]) -> Vec<Interval>,
    jac: impl Fn(&[Interval]) -> Vec<Vec<Interval>>,
) -> Option<Vec<Interval>> {
    let n = y0.len();
    let yp: Vec<Interval> = y0.iter().map(|&v| Interval::point(v)).collect();
    let j0 = jac(&yp);
    let r = DMatrix::from_fn(n, n, |i, j| j0[i][j].mid()).try_inverse()?;
    let ri = |i: usize, j: usize| Interval::point(r[(i, j)]);
    let fy = f(&yp);
    let rf: Vec<Interval> =
        (0..n).map(|i| (0..n).fold(Interval::ZERO, |s, j| s + ri(i, j) * fy[j])).collect();
    // ε-inflation: radii from the Newton step, grown until K(Y) ⊂ int Y or it fails.
    let mut rad: Vec<f64> = (0..n).map(|i| 10.0 * rf[i].mag() + 1e-12 * (1.0 + y0[i].abs())).collect();
    for _ in 0..8 {
        let ybox: Vec<Interval> =
            (0..n).map(|i| Interval::point(y0[i]) + Interval::new(-rad[i], rad[i])).collect();
        let jy = jac(&ybox);
        let mut kx = Vec::with_capacity(n);
        for i in 0..n {
            let mut s = Interval::point(y0[i]) - rf[i];
            for c in 0..n {
                let rj = (0..n).fold(Interval::ZERO, |a, l| a + ri(i, l) * jy[l][c]);
                let e = if i == c { Interval::ONE - rj } else { -rj };
                s += e * (ybox[c] - Interval::point(y0[c]));
            }
            kx.push(s);
        }
        if (0..n).all(|i| kx[i].lo() > ybox[i].lo() && kx[i].hi() < ybox[i].hi()) {
            return Some(kx);
        }
        rad = rad.iter().map(|r| r * 10.0).collect();
    }
    None
}
