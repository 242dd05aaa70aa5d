//! The rigorous positive-definiteness test of docs/theory.md section 8: a matrix given by
//! interval entries is positive definite if the floating-point Cholesky factorisation
//! of `mid − (r + δ) I` runs to completion, where `r` bounds the spectral norm of the
//! radius matrix and `δ` covers the rounding errors of the factorisation.

use formation_core::interval::Interval;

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
}
