//! Refutation of S (docs/theory.md section 10): a frozen p (and model) whose one-step
//! map `M(p)` has a real eigenvalue of modulus > 1, proved by Krawczyk's operator on
//! `(M − λI)x = 0`, `x_k = 1`. No P contracts such an M, so no common P exists for a
//! box that contains p; and wherever the path holds p constant the sampled loop is
//! unstable. Complex eigenvalues are not enclosed here (they stay evidence).

use nalgebra::DMatrix;

use formation_core::interval::Interval;

use super::dual::Dual;
use super::model::SampledLoop;

/// A proved eigenvalue outside the unit disc.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Eigenvalue {
    /// The enclosure of λ (real).
    pub lambda: (f64, f64),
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

/// Proves a real eigenvalue of `M(p)` with `|λ| > 1`, if floating point finds one
/// (the one of largest modulus among the real ones); `None` when none is proved.
pub(crate) fn unstable_eigenvalue(sl: &SampledLoop, p: [f64; 3]) -> Option<Eigenvalue> {
    let m = m_enclosure(sl, p)?;
    let d = m.len();
    let mid = DMatrix::from_fn(d, d, |i, j| m[i][j].mid());
    let eig = mid.complex_eigenvalues();
    let scale = eig.iter().map(|c| c.norm()).fold(0.0f64, f64::max);
    let lambda = eig
        .iter()
        .filter(|c| c.im.abs() <= 1e-9 * scale.max(1.0) && c.re.abs() > 1.0)
        .map(|c| c.re)
        .max_by(|a, b| a.abs().total_cmp(&b.abs()))?;
    // The eigenvector: the right singular vector of the smallest singular value.
    let shifted = &mid - DMatrix::identity(d, d) * lambda;
    let svd = shifted.svd(false, true);
    let v_t = svd.v_t?;
    let k_min = (0..d).min_by(|&a, &b| svd.singular_values[a].total_cmp(&svd.singular_values[b]))?;
    let x: Vec<f64> = (0..d).map(|j| v_t[(k_min, j)]).collect();
    let k = (0..d).max_by(|&a, &b| x[a].abs().total_cmp(&x[b].abs()))?;
    let x: Vec<f64> = x.iter().map(|v| v / x[k]).collect();
    krawczyk(&m, lambda, &x, k)
        .and_then(|l| (l.lo() > 1.0 || l.hi() < -1.0).then_some(Eigenvalue { lambda: (l.lo(), l.hi()), p }))
}

/// Krawczyk's test for `f(λ, x) = ([M] − λI)x = 0` with `x_k = 1`, unknowns
/// `y = (λ, x_j for j ≠ k)`: with `R ≈ J(ỹ)⁻¹` and a box Y about ỹ,
/// `K(Y) = ỹ − R f(ỹ) + (I − R J(Y))(Y − ỹ) ⊂ int Y` proves a unique zero in Y for
/// every M in [M] — the enclosure of λ is K's first entry.
fn krawczyk(m: &[Vec<Interval>], lambda: f64, x: &[f64], k: usize) -> Option<Interval> {
    let d = m.len();
    // Unknown 0 is λ, unknown c ≥ 1 is x_{col(c)}.
    let col = |c: usize| if c - 1 < k { c - 1 } else { c };
    let y0: Vec<f64> = std::iter::once(lambda).chain((1..d).map(|c| x[col(c)])).collect();
    // x and λ of a y (interval), x_k = 1.
    let unpack = |y: &[Interval]| {
        let mut xs = vec![Interval::ONE; d];
        for c in 1..d {
            xs[col(c)] = y[c];
        }
        (y[0], xs)
    };
    let f_at = |y: &[Interval]| -> Vec<Interval> {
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
    let yp: Vec<Interval> = y0.iter().map(|&v| Interval::point(v)).collect();
    let j0 = jac(&yp);
    let r = DMatrix::from_fn(d, d, |i, j| j0[i][j].mid()).try_inverse()?;
    let ri = |i: usize, j: usize| Interval::point(r[(i, j)]);
    let fy = f_at(&yp);
    let rf: Vec<Interval> =
        (0..d).map(|i| (0..d).fold(Interval::ZERO, |s, j| s + ri(i, j) * fy[j])).collect();
    // ε-inflation: radii from the Newton step, grown until K(Y) ⊂ int Y or it fails.
    let mut rad: Vec<f64> = (0..d).map(|i| 10.0 * rf[i].mag() + 1e-12 * (1.0 + y0[i].abs())).collect();
    for _ in 0..8 {
        let ybox: Vec<Interval> =
            (0..d).map(|i| Interval::point(y0[i]) + Interval::new(-rad[i], rad[i])).collect();
        let jy = jac(&ybox);
        let mut kx = Vec::with_capacity(d);
        for i in 0..d {
            let mut s = Interval::point(y0[i]) - rf[i];
            for c in 0..d {
                let rj = (0..d).fold(Interval::ZERO, |a, l| a + ri(i, l) * jy[l][c]);
                let e = if i == c { Interval::ONE - rj } else { -rj };
                s += e * (ybox[c] - Interval::point(y0[c]));
            }
            kx.push(s);
        }
        let inside = (0..d).all(|i| kx[i].lo() > ybox[i].lo() && kx[i].hi() < ybox[i].hi());
        if inside {
            return Some(kx[0]);
        }
        rad = rad.iter().map(|r| r * 10.0).collect();
    }
    None
}
