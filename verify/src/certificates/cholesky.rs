//! The rigorous positive-definiteness test of docs/theory.md section 8: a matrix given by
//! interval entries is positive definite if the floating-point Cholesky factorisation
//! of `mid − (r + δ) I` runs to completion, where `r` bounds the spectral norm of the
//! radius matrix and `δ` covers the rounding errors of the factorisation.

use formation_core::interval::Interval;
use formation_core::interval_lanes::{add_scaled, add_scaled_each};

/// Unit roundoff of f64.
const U: f64 = f64::EPSILON / 2.0;

/// Whether every symmetric matrix inside the interval matrix `m` is positive definite.
///
/// Why it is rigorous: a Cholesky factorisation of `A` that completes in floating
/// point gives `A + ΔA = RᵀR` with `‖ΔA‖₂ ≤ γ_{n+1} tr A`, `γ_k = ku/(1 − ku)`
/// (Rump, BIT 2006), so `λmin(A) ≥ −γ_{n+1} tr A ≥ −δ` with
/// `δ = γ_{n+1} n max Aᵢᵢ` — at least docs/theory.md's `(n+1)u max Mᵢᵢ/(1 − (n+1)u)`.
/// Factoring `A = mid − (r + δ) I` shows `λmin(mid) > r`, and every member differs
/// from `mid` by a symmetric matrix of norm ≤ r (row sums of the radii).
pub(crate) fn is_positive_definite(m: &[Vec<Interval>]) -> bool {
    let n = m.len();
    if n == 0 || m.iter().any(|r| r.len() != n || r.iter().any(|e| e.is_nai() || !e.is_finite())) {
        return false;
    }
    // Midpoints of the symmetrised matrix; radii to cover both (i, j) and (j, i).
    let mut mid = vec![vec![0.0; n]; n];
    let mut r = 0.0f64;
    for i in 0..n {
        let mut row = 0.0f64;
        for j in 0..n {
            let e = m[i][j].hull(m[j][i]);
            mid[i][j] = e.mid();
            let rad = (e.hi() - mid[i][j]).max(mid[i][j] - e.lo()).next_up();
            row = (row + rad).next_up();
        }
        r = r.max(row);
    }
    let max_diag = (0..n).map(|i| mid[i][i]).fold(0.0f64, f64::max);
    let k = (n + 1) as f64 * U;
    let gamma = (k / (1.0 - k)).next_up();
    // Twice the bound, to cover the rounding of the shift itself.
    let delta = (2.0 * gamma * n as f64 * max_diag).next_up() + f64::MIN_POSITIVE;
    let shift = (r + delta).next_up();
    let mut a = mid;
    for (i, row) in a.iter_mut().enumerate() {
        row[i] = (row[i] - shift).next_down();
    }
    cholesky_completes(&mut a)
}

/// A congruence `X ↦ SᵀXS` by an upper-triangular S with a finite, nonzero diagonal
/// (so S is invertible, whatever its rounding): `X ≻ 0` exactly when `SᵀXS ≻ 0`
/// (docs/theory.md section 10, the proof's step 4).
///
/// Why: [`is_positive_definite`] compares `λmin(mid)` with a norm of the radii, which
/// is basis-dependent; on a badly scaled matrix (slow and fast modes side by side) the
/// radii of the heavy coordinates swamp the slack of the light ones. In the basis
/// `S = L⁻ᵀ` of a float `A = LLᵀ` near the matrix tested, `SᵀXS ≈ I` and the test is
/// nearly tight.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Congruence {
    /// S, row-major; zero below the diagonal.
    s: Vec<Vec<f64>>,
}

impl Congruence {
    /// `S = L⁻ᵀ` for the Cholesky factor L of the symmetric `a`; `None` when `a` is not
    /// positive definite in floating point or S is not finite.
    pub(crate) fn of(a: &[Vec<f64>]) -> Option<Self> {
        let n = a.len();
        let mut l: Vec<Vec<f64>> = a.to_vec();
        if l.iter().any(|r| r.len() != n) || !cholesky_completes(&mut l) {
            return None;
        }
        // L⁻¹ by forward substitution (lower triangular), then S = (L⁻¹)ᵀ.
        let mut inv = vec![vec![0.0; n]; n];
        for j in 0..n {
            inv[j][j] = 1.0 / l[j][j];
            for i in j + 1..n {
                let s: f64 = (j..i).map(|k| l[i][k] * inv[k][j]).sum();
                inv[i][j] = -s / l[i][i];
            }
        }
        let s: Vec<Vec<f64>> =
            (0..n).map(|i| (0..n).map(|j| if j >= i { inv[j][i] } else { 0.0 }).collect()).collect();
        let invertible = (0..n).all(|i| s[i][i].is_finite() && s[i][i] != 0.0);
        (invertible && s.iter().flatten().all(|x| x.is_finite())).then_some(Congruence { s })
    }

    /// `XS`, enclosed (S is exact: its entries are the floats stored; `S[k][j] = 0` for
    /// k > j): the oracle's.
    #[cfg(test)]
    fn times_s(&self, x: &[Vec<Interval>]) -> Vec<Vec<Interval>> {
        let n = self.s.len();
        let s = &self.s;
        (0..n)
            .map(|i| {
                (0..n)
                    .map(|j| (0..=j).fold(Interval::ZERO, |a, k| a + x[i][k] * Interval::point(s[k][j])))
                    .collect()
            })
            .collect()
    }

    /// `SᵀXS`, enclosed entry by entry: the oracle of [`Self::apply_symmetric`].
    #[cfg(test)]
    fn apply(&self, x: &[Vec<Interval>]) -> Vec<Vec<Interval>> {
        let n = self.s.len();
        let y = self.times_s(x);
        let entry = |i: usize, j: usize| {
            (0..=i).fold(Interval::ZERO, |a, k| a + Interval::point(self.s[k][i]) * y[k][j])
        };
        (0..n).map(|i| (0..n).map(|j| entry(i, j)).collect()).collect()
    }

    /// `SᵀXS` for the symmetric matrices X of `x`, enclosed: its upper triangle,
    /// mirrored (for symmetric X, `(SᵀXS)ⱼᵢ = (SᵀXS)ᵢⱼ`, and the upper entry is
    /// enclosed for every X of `x`), in about two thirds of the full product's work.
    /// Each entry is the oracle's sum in the oracle's order (`Y = XS`,
    /// `Y_ij = Σ_{k ≤ j} X_ik S_kj`, then `Σ_{k ≤ i} S_ki Y_kj`), the j of a row side by
    /// side ([`formation_core::interval_lanes`]), so the same intervals bit for bit.
    #[inline(always)]
    pub(crate) fn apply_symmetric(&self, x: &[Vec<Interval>]) -> Vec<Vec<Interval>> {
        let n = self.s.len();
        let s = &self.s;
        let (mut ylo, mut yhi) = (vec![0.0; n * n], vec![0.0; n * n]);
        for (i, xi) in x.iter().enumerate().take(n) {
            let (lo, hi) = (&mut ylo[i * n..(i + 1) * n], &mut yhi[i * n..(i + 1) * n]);
            for (k, (xik, sk)) in xi.iter().zip(s).enumerate() {
                add_scaled_each(&mut lo[k..], &mut hi[k..], xik.lo(), xik.hi(), &sk[k..]);
            }
        }
        let mut out = vec![vec![Interval::ZERO; n]; n];
        let (mut lo, mut hi) = (vec![0.0; n], vec![0.0; n]);
        for i in 0..n {
            let (lo, hi) = (&mut lo[i..], &mut hi[i..]);
            lo.fill(0.0);
            hi.fill(0.0);
            for (k, sk) in s.iter().enumerate().take(i + 1) {
                add_scaled(lo, hi, &ylo[k * n + i..(k + 1) * n], &yhi[k * n + i..(k + 1) * n], sk[i]);
            }
            for (j, (l, h)) in (i..n).zip(lo.iter().zip(hi.iter())) {
                out[i][j] = Interval::new(*l, *h);
                out[j][i] = out[i][j];
            }
        }
        out
    }

    /// Whether every symmetric matrix of `x` is positive definite, tested in the basis S.
    #[inline(always)]
    pub(crate) fn is_positive_definite(&self, x: &[Vec<Interval>]) -> bool {
        x.len() == self.s.len() && is_positive_definite(&self.apply_symmetric(x))
    }
}

/// Plain floating-point Cholesky in place; true when every pivot is positive.
fn cholesky_completes(a: &mut [Vec<f64>]) -> bool {
    let n = a.len();
    for j in 0..n {
        let d = a[j][j] - a[j][..j].iter().map(|x| x * x).sum::<f64>();
        if d.is_nan() || d <= 0.0 || !d.is_finite() {
            return false;
        }
        let d = d.sqrt();
        a[j][j] = d;
        for i in j + 1..n {
            let s = a[i][j] - a[i][..j].iter().zip(&a[j][..j]).map(|(x, y)| x * y).sum::<f64>();
            a[i][j] = s / d;
        }
    }
    true
}

/// A float matrix as point intervals.
#[cfg(test)]
fn points(m: &[Vec<f64>]) -> Vec<Vec<Interval>> {
    m.iter().map(|r| r.iter().map(|&v| Interval::point(v)).collect()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accepts_definite_and_rejects_singular_and_indefinite() {
        let pd = points(&[vec![2.0, 1.0], vec![1.0, 2.0]]);
        assert!(is_positive_definite(&pd));
        // Singular: [[1, 1], [1, 1]] — floating eigenvalue 0, must not pass.
        assert!(!is_positive_definite(&points(&[vec![1.0, 1.0], vec![1.0, 1.0]])));
        assert!(!is_positive_definite(&points(&[vec![1.0, 2.0], vec![2.0, 1.0]])));
        // Nearly singular but definite: λmin = 1e-10.
        let e = 1e-10;
        assert!(is_positive_definite(&points(&[vec![1.0, 1.0 - e], vec![1.0 - e, 1.0]])));
        // The same with 1e-17: below the rounding margin, so not proved.
        assert!(!is_positive_definite(&points(&[vec![1.0, 1.0 - 1e-17], vec![1.0 - 1e-17, 1.0]])));
    }

    #[test]
    fn radii_count() {
        // mid [[1, 0], [0, 1]] with off-diagonal radius 0.9: PD; radius 1.1: contains [[1, 1.1], [1.1, 1]].
        let m = |r: f64| {
            vec![vec![Interval::ONE, Interval::new(-r, r)], vec![Interval::new(-r, r), Interval::ONE]]
        };
        assert!(is_positive_definite(&m(0.9)));
        assert!(!is_positive_definite(&m(1.1)));
    }

    /// Slow and fast scales side by side: the plain test compares the light
    /// coordinate's slack with the heavy one's radius and fails; in the basis of the
    /// midpoint every member's definiteness shows.
    #[test]
    fn the_congruence_sees_through_bad_scaling() {
        let m = vec![
            vec![Interval::point(1e-3), Interval::new(-1e-4, 1e-4)],
            vec![Interval::new(-1e-4, 1e-4), Interval::new(999.0, 1001.0)],
        ];
        assert!(!is_positive_definite(&m));
        let s = Congruence::of(&[vec![1e-3, 0.0], vec![0.0, 1e3]]).unwrap();
        assert!(s.is_positive_definite(&m));
        // A member with the off-diagonal at 1.1: [[1e-3, 1.1], [1.1, 1e3]] is indefinite.
        let bad = vec![
            vec![Interval::point(1e-3), Interval::new(-1.1, 1.1)],
            vec![Interval::new(-1.1, 1.1), Interval::point(1e3)],
        ];
        assert!(!s.is_positive_definite(&bad));
        assert!(Congruence::of(&[vec![1.0, 2.0], vec![2.0, 1.0]]).is_none(), "not definite");
        assert!(!s.is_positive_definite(&points(&[vec![1.0]])), "dimension");
    }

    /// The symmetric congruence computes the upper triangle as the full one does and
    /// mirrors it; every symmetric member's `SᵀXS` lies in both of its (i, j) and
    /// (j, i) entries.
    #[test]
    fn the_symmetric_congruence_encloses_every_symmetric_member() {
        use proptest::prelude::*;
        use proptest::test_runner::{Config, TestRunner};
        let strategy = (
            1usize..8,
            proptest::collection::vec(-2.0f64..2.0, 64),
            proptest::collection::vec(0.0f64..0.1, 64),
            proptest::collection::vec(-1.0f64..1.0, 64),
        );
        let mut runner = TestRunner::new(Config { cases: 200, ..Config::default() });
        runner
            .run(&strategy, |(n, a, r, t)| {
                // A symmetric box, an upper-triangular S, a symmetric member at t ∈ [−1, 1].
                let sym = |v: &[f64], i: usize, j: usize| v[i.min(j) * 8 + i.max(j)];
                let x: Vec<Vec<Interval>> = (0..n)
                    .map(|i| {
                        (0..n)
                            .map(|j| {
                                Interval::new(sym(&a, i, j) - sym(&r, i, j), sym(&a, i, j) + sym(&r, i, j))
                            })
                            .collect()
                    })
                    .collect();
                let s = Congruence {
                    s: (0..n)
                        .map(|i| {
                            (0..n)
                                .map(|j| {
                                    if j > i {
                                        a[(j * 8 + i) % 64]
                                    } else if j == i {
                                        1.0 + r[i]
                                    } else {
                                        0.0
                                    }
                                })
                                .collect()
                        })
                        .collect(),
                };
                let full = s.apply(&x);
                let half = s.apply_symmetric(&x);
                let member: Vec<Vec<Interval>> = (0..n)
                    .map(|i| {
                        (0..n)
                            .map(|j| Interval::point(sym(&a, i, j) + sym(&t, i, j) * sym(&r, i, j)))
                            .collect()
                    })
                    .collect();
                let exact = s.apply(&member);
                for i in 0..n {
                    for j in 0..n {
                        if j >= i {
                            let bits = |x: Interval| (x.lo().to_bits(), x.hi().to_bits());
                            prop_assert_eq!(bits(half[i][j]), bits(full[i][j]), "({}, {})", i, j);
                        }
                        prop_assert_eq!(half[i][j], half[j][i]);
                        let (e, h) = (exact[i][j], half[i][j]);
                        prop_assert!(e.lo() <= h.hi() && h.lo() <= e.hi(), "({i}, {j}): {e} outside {h}");
                    }
                }
                Ok(())
            })
            .unwrap();
    }

    /// Random well- and ill-scaled symmetric A = D(QΛQᵀ)D with entry radii r: whatever
    /// the test says of the interval matrix must hold for its members. A member
    /// `mid − r·sign(vvᵀ)` (v the eigenvector of λmin of mid) lies in the box; when it
    /// is not positive definite, the congruence test must not accept.
    #[test]
    fn the_congruence_accepts_no_indefinite_member() {
        use nalgebra::DMatrix;
        use proptest::prelude::*;
        use proptest::test_runner::{Config, TestRunner};
        let strategy = (
            2usize..7,
            proptest::collection::vec(-1.0f64..1.0, 49),
            proptest::collection::vec(-4.0f64..4.0, 7),
            -8.0f64..0.0,
            -6.0f64..0.0,
        );
        let mut runner = TestRunner::new(Config { cases: 400, ..Config::default() });
        let (accepted, rejected_bad) = (std::cell::Cell::new(0), std::cell::Cell::new(0));
        runner
            .run(&strategy, |(n, g, scales, lmin_exp, r_exp)| {
                let b = DMatrix::from_fn(n, n, |i, j| g[i * 7 + j]);
                let d = DMatrix::from_diagonal(&nalgebra::DVector::from_fn(n, |i, _| 10f64.powf(scales[i])));
                let a = &d * (&b * b.transpose() + DMatrix::identity(n, n) * 10f64.powf(lmin_exp)) * &d;
                let a = (&a + a.transpose()) * 0.5;
                let r = 10f64.powf(r_exp) * a.diagonal().min();
                let m: Vec<Vec<Interval>> = (0..n)
                    .map(|i| (0..n).map(|j| Interval::new(a[(i, j)] - r, a[(i, j)] + r)).collect())
                    .collect();
                let rows: Vec<Vec<f64>> = (0..n).map(|i| (0..n).map(|j| a[(i, j)]).collect()).collect();
                let Some(s) = Congruence::of(&rows) else { return Ok(()) };
                // The worst member along λmin's eigenvector of the midpoint.
                let e = a.clone().symmetric_eigen();
                let k = e.eigenvalues.imin();
                let v = e.eigenvectors.column(k).into_owned();
                let member = DMatrix::from_fn(n, n, |i, j| a[(i, j)] - r * (v[i] * v[j]).signum());
                let lmin = member.symmetric_eigen().eigenvalues.min();
                let says = s.is_positive_definite(&m);
                if says {
                    accepted.set(accepted.get() + 1);
                    prop_assert!(lmin > -1e-12 * a.norm(), "accepted a box with a member of λmin {lmin:e}");
                } else if lmin < 0.0 {
                    rejected_bad.set(rejected_bad.get() + 1);
                }
                Ok(())
            })
            .unwrap();
        // Both branches were exercised.
        let (accepted, rejected_bad) = (accepted.get(), rejected_bad.get());
        assert!(
            accepted > 50 && rejected_bad > 20,
            "{accepted} accepted, {rejected_bad} rejected indefinite"
        );
    }
}
