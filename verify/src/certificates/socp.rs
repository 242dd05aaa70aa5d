//! A small builder for Clarabel problems `min ½xᵀPx + qᵀx` s.t. `e(x) ∈ K`, with every
//! conic row written as an affine expression `e(x) = d + Σ cⱼ xⱼ` (Clarabel's
//! `s = b − Ax` with `b = d`, `A = −c`), and a solve that turns a panic inside the
//! solver into an error (docs/theory.md section 8: a panic must become `inconclusive`).

use std::panic::{catch_unwind, AssertUnwindSafe};

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use thiserror::Error;

/// An affine expression `d + Σ cⱼ xⱼ` in the problem's variables.
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) struct Affine {
    /// `(variable, coefficient)` pairs; repeats are summed.
    pub terms: Vec<(usize, f64)>,
    /// The constant d.
    pub constant: f64,
}

impl Affine {
    /// The constant `d`.
    pub fn constant(d: f64) -> Self {
        Affine { terms: Vec::new(), constant: d }
    }
    /// `c · x_var`.
    pub fn var(var: usize, c: f64) -> Self {
        Affine { terms: vec![(var, c)], constant: 0.0 }
    }
    /// `self + c · other`.
    pub fn add_scaled(&mut self, other: &Affine, c: f64) {
        if c == 0.0 {
            return;
        }
        self.terms.extend(other.terms.iter().map(|&(j, a)| (j, a * c)));
        self.constant += other.constant * c;
    }
    /// `self + c · x_var`.
    pub fn add_var(&mut self, var: usize, c: f64) {
        if c != 0.0 {
            self.terms.push((var, c));
        }
    }
    /// The value at `x`.
    #[cfg(test)]
    pub fn eval(&self, x: &[f64]) -> f64 {
        self.constant + self.terms.iter().map(|&(j, a)| a * x[j]).sum::<f64>()
    }
}

/// Which cone a block of rows lies in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Cone {
    /// `e = 0`.
    Zero,
    /// `e ≥ 0` (each row).
    Nonneg,
    /// `e₀ ≥ ‖(e₁, …)‖₂`.
    Soc,
}

/// The problem under construction.
#[derive(Clone, Debug, Default)]
pub(crate) struct Socp {
    vars: usize,
    q: Vec<f64>,
    /// Upper-triangular entries of P.
    p: Vec<(usize, usize, f64)>,
    blocks: Vec<(Cone, Vec<Affine>)>,
    /// Clarabel's gap and feasibility tolerances when not its defaults (1e-8).
    tolerance: Option<f64>,
}

/// Clarabel's answer.
#[derive(Clone, Debug)]
pub(crate) struct Solution {
    /// Solver status.
    pub status: SolverStatus,
    /// Primal point (or the dual-infeasibility ray).
    pub x: Vec<f64>,
    /// Dual variables (or the primal-infeasibility certificate), one per row in block order.
    pub z: Vec<f64>,
    /// Start row of each block in `z`.
    pub block_rows: Vec<usize>,
}

impl Solution {
    /// Whether the solver found a solution (full or reduced accuracy).
    pub fn solved(&self) -> bool {
        matches!(self.status, SolverStatus::Solved | SolverStatus::AlmostSolved)
    }
    /// Whether the solver found a primal-infeasibility certificate.
    pub fn infeasible(&self) -> bool {
        matches!(self.status, SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible)
    }
    /// The dual variables of block `b`.
    pub fn block_duals(&self, b: usize) -> &[f64] {
        let end = self.block_rows.get(b + 1).copied().unwrap_or(self.z.len());
        &self.z[self.block_rows[b]..end]
    }
}

/// Why no answer came back.
#[derive(Clone, Debug, Error, PartialEq)]
pub(crate) enum SolveError {
    /// Clarabel rejected the problem data.
    #[error("Clarabel setup failed: {message}")]
    Setup {
        /// Clarabel's message.
        message: String,
    },
    /// Clarabel stopped without a solution or an infeasibility certificate (e.g.
    /// `InsufficientProgress`, `MaxIterations`).
    #[error("Clarabel stopped without an answer (status {status}){also}")]
    Stalled {
        /// Clarabel's status.
        status: String,
        /// What else was tried and why it did not decide (empty: nothing).
        also: String,
    },
    /// Clarabel panicked; the panic was caught.
    #[error("Clarabel panicked: {message}")]
    Panicked {
        /// The panic payload, if it was a string.
        message: String,
    },
}

impl Socp {
    /// A problem with `vars` variables and zero objective.
    pub fn new(vars: usize) -> Self {
        Socp { vars, q: vec![0.0; vars], ..Socp::default() }
    }
    /// Solves to the gap and feasibility tolerance `tol` instead of Clarabel's 1e-8
    /// (for floating-point searches whose answers are proved afterwards).
    pub fn set_tolerance(&mut self, tol: f64) {
        self.tolerance = Some(tol);
    }
    /// Adds `n` variables; returns the index of the first.
    pub fn add_vars(&mut self, n: usize) -> usize {
        let first = self.vars;
        self.vars += n;
        self.q.resize(self.vars, 0.0);
        first
    }
    /// Adds `c · x_var` to the linear objective.
    pub fn minimise_linear(&mut self, var: usize, c: f64) {
        self.q[var] += c;
    }
    /// Adds `½ w (x_var − target)²` to the objective (up to a constant).
    pub fn add_square(&mut self, var: usize, w: f64, target: f64) {
        self.p.push((var, var, w));
        self.q[var] -= w * target;
    }
    /// Adds a block of rows in `cone`; returns the block's index.
    pub fn constrain(&mut self, cone: Cone, rows: Vec<Affine>) -> usize {
        self.blocks.push((cone, rows));
        self.blocks.len() - 1
    }

    /// Solves with Clarabel (quietly), catching any panic.
    pub fn solve(&self) -> Result<Solution, SolveError> {
        let n = self.vars;
        let (mut ai, mut aj, mut av, mut b, mut cones, mut block_rows) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for (cone, rows) in &self.blocks {
            block_rows.push(b.len());
            for row in rows {
                let r = b.len();
                for &(j, c) in &row.terms {
                    ai.push(r);
                    aj.push(j);
                    av.push(-c);
                }
                b.push(row.constant);
            }
            cones.push(match cone {
                Cone::Zero => SupportedConeT::ZeroConeT(rows.len()),
                Cone::Nonneg => SupportedConeT::NonnegativeConeT(rows.len()),
                Cone::Soc => SupportedConeT::SecondOrderConeT(rows.len()),
            });
        }
        let m = b.len();
        let (ai, aj, av) = column_major(n, ai, aj, av);
        let (pi, pj, pv): (Vec<_>, Vec<_>, Vec<_>) = {
            let mut i = Vec::new();
            let mut j = Vec::new();
            let mut v = Vec::new();
            for &(r, c, w) in &self.p {
                i.push(r.min(c));
                j.push(r.max(c));
                v.push(w);
            }
            (i, j, v)
        };
        let q = self.q.clone();
        let tolerance = self.tolerance;
        let run = move || -> Result<Solution, SolveError> {
            let a = CscMatrix::new_from_triplets(m, n, ai, aj, av);
            let p = CscMatrix::new_from_triplets(n, n, pi, pj, pv);
            let mut settings =
                DefaultSettings { verbose: false, max_iter: 200, ..DefaultSettings::default() };
            if let Some(tol) = tolerance {
                (settings.tol_gap_abs, settings.tol_gap_rel, settings.tol_feas) = (tol, tol, tol);
            }
            let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings)
                .map_err(|e| SolveError::Setup { message: e.to_string() })?;
            solver.solve();
            let s = &solver.solution;
            Ok(Solution { status: s.status, x: s.x.clone(), z: s.z.clone(), block_rows })
        };
        catch_unwind(AssertUnwindSafe(run)).unwrap_or_else(|payload| {
            let message = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "(no message)".into());
            Err(SolveError::Panicked { message })
        })
    }
}

/// The SOC rows of `[[a, c], [c, b]] ⪰ 0`: `(a + b, a − b, 2c)`, since
/// `a + b ≥ ‖(a − b, 2c)‖₂ ⟺ a, b ≥ 0 and ab ≥ c²`.
pub(crate) fn psd2_rows(a: &Affine, b: &Affine, c: &Affine) -> Vec<Affine> {
    let mut s = a.clone();
    s.add_scaled(b, 1.0);
    let mut d = a.clone();
    d.add_scaled(b, -1.0);
    let mut o = Affine::default();
    o.add_scaled(c, 2.0);
    vec![s, d, o]
}

/// A symmetric n×n matrix of affine expressions.
pub(crate) type AffineMatrix = Vec<Vec<Affine>>;

/// Constrains `Lᵀ M L` to be scaled diagonally dominant (a sum of 2×2 PSD blocks
/// on index pairs, each an exact SOC), an inner approximation of `M ⪰ 0` for any
/// invertible basis L (docs/theory.md section 8). `l = None`: the identity.
pub(crate) fn constrain_sdd(socp: &mut Socp, m: &AffineMatrix, l: Option<&[Vec<f64>]>) {
    let n = m.len();
    // T = Lᵀ M L, entry by entry.
    let t: AffineMatrix = match l {
        None => m.clone(),
        Some(l) => (0..n)
            .map(|i| {
                (0..n)
                    .map(|j| {
                        let mut e = Affine::default();
                        for a in 0..n {
                            for b in 0..n {
                                let c = l[a][i] * l[b][j];
                                if c != 0.0 {
                                    e.add_scaled(&m[a][b], c);
                                }
                            }
                        }
                        e
                    })
                    .collect()
            })
            .collect(),
    };
    if n == 1 {
        socp.constrain(Cone::Nonneg, vec![t[0][0].clone()]);
        return;
    }
    if n == 2 {
        socp.constrain(Cone::Soc, psd2_rows(&t[0][0], &t[1][1], &t[0][1]));
        return;
    }
    // Blocks (a_ij, b_ij, c_ij) per pair i < j; T_kk = Σ diagonal parts, T_ij = c_ij.
    let mut diag: Vec<Affine> = vec![Affine::default(); n];
    let mut eqs = Vec::new();
    for i in 0..n {
        for j in i + 1..n {
            let v = socp.add_vars(3);
            let (a, b, c) = (Affine::var(v, 1.0), Affine::var(v + 1, 1.0), Affine::var(v + 2, 1.0));
            socp.constrain(Cone::Soc, psd2_rows(&a, &b, &c));
            diag[i].add_var(v, 1.0);
            diag[j].add_var(v + 1, 1.0);
            let mut e = t[i][j].clone();
            e.add_var(v + 2, -1.0);
            eqs.push(e);
        }
    }
    for (k, d) in diag.iter().enumerate() {
        let mut e = t[k][k].clone();
        e.add_scaled(d, -1.0);
        eqs.push(e);
    }
    socp.constrain(Cone::Zero, eqs);
}

/// The triplets of A in column-major order, stably (rows stay in the order they were
/// emitted, ascending): Clarabel's triplet constructor sorts by (column, row) with a
/// stable sort, which on an already sorted run takes linear time. The matrix it builds
/// is the same, repeated entries summed in the same order; the sort of row-major
/// triplets was a fifth of the dynamic S's run time.
fn column_major(
    n: usize,
    ai: Vec<usize>,
    aj: Vec<usize>,
    av: Vec<f64>,
) -> (Vec<usize>, Vec<usize>, Vec<f64>) {
    let mut start = vec![0usize; n + 1];
    for &j in &aj {
        start[j + 1] += 1;
    }
    for k in 0..n {
        start[k + 1] += start[k];
    }
    let mut order = vec![0usize; aj.len()];
    for (t, &j) in aj.iter().enumerate() {
        order[start[j]] = t;
        start[j] += 1;
    }
    (
        order.iter().map(|&t| ai[t]).collect(),
        order.iter().map(|&t| aj[t]).collect(),
        order.iter().map(|&t| av[t]).collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn constant_matrix(m: &[[f64; 3]; 3]) -> AffineMatrix {
        m.iter().map(|r| r.iter().map(|&v| Affine::constant(v)).collect()).collect()
    }

    #[test]
    fn the_2x2_soc_encoding_matches_psd() {
        // [[2, 1], [1, 1]] is PSD (det 1), [[1, 2], [2, 1]] is not (det −3).
        let row = |a: f64, b: f64, c: f64| {
            let r = psd2_rows(&Affine::constant(a), &Affine::constant(b), &Affine::constant(c));
            let v: Vec<f64> = r.iter().map(|e| e.constant).collect();
            v[0] - (v[1] * v[1] + v[2] * v[2]).sqrt()
        };
        assert_eq!(
            psd2_rows(&Affine::constant(2.0), &Affine::constant(1.0), &Affine::constant(1.0))
                .iter()
                .map(|e| e.constant)
                .collect::<Vec<_>>(),
            vec![3.0, 1.0, 2.0]
        );
        assert!(row(2.0, 1.0, 1.0) > 0.0);
        assert!(row(1.0, 2.0, 2.0) < 0.0);
        // On the boundary: [[1, 1], [1, 1]] is singular PSD.
        assert!(row(1.0, 1.0, 1.0).abs() < 1e-15);
    }

    #[test]
    fn a_small_socp_solves() {
        // min x + y s.t. (1, x − 0.5, y − 0.5)... i.e. ‖(x, y) − (0.5, 0.5)‖ ≤ 1: x = y = 0.5 − 1/√2.
        let mut s = Socp::new(2);
        s.minimise_linear(0, 1.0);
        s.minimise_linear(1, 1.0);
        let mut dx = Affine::var(0, 1.0);
        dx.constant = -0.5;
        let mut dy = Affine::var(1, 1.0);
        dy.constant = -0.5;
        s.constrain(Cone::Soc, vec![Affine::constant(1.0), dx, dy]);
        let sol = s.solve().unwrap();
        assert!(sol.solved());
        let want = 0.5 - 1.0 / 2f64.sqrt();
        assert!((sol.x[0] - want).abs() < 1e-6 && (sol.x[1] - want).abs() < 1e-6, "{:?}", sol.x);
    }

    #[test]
    fn sdd_accepts_a_dominant_matrix_and_rejects_an_indefinite_one() {
        // Feasibility of M − t I ∈ SDD, maximise t: for [[4,1,1],[1,4,1],[1,1,4]] the
        // SDD optimum is 4 − 2 = 2 (diagonal dominance is tight), the eigenvalue min is 3.
        let check = |m: [[f64; 3]; 3]| {
            let mut s = Socp::new(1);
            s.minimise_linear(0, -1.0);
            let mut a = constant_matrix(&m);
            for (k, row) in a.iter_mut().enumerate() {
                row[k].add_var(0, -1.0);
            }
            constrain_sdd(&mut s, &a, None);
            s.constrain(
                Cone::Nonneg,
                vec![{
                    let mut e = Affine::var(0, -1.0);
                    e.constant = 10.0;
                    e
                }],
            );
            let sol = s.solve().unwrap();
            assert!(sol.solved(), "{:?}", sol.status);
            sol.x[0]
        };
        let t = check([[4.0, 1.0, 1.0], [1.0, 4.0, 1.0], [1.0, 1.0, 4.0]]);
        assert!((t - 2.0).abs() < 1e-6, "{t}");
        // [[1, 2, 0], [2, 1, 0], [0, 0, 1]] has eigenvalue −1: the largest t is ≤ −1.
        let t = check([[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);
        assert!(t < -1.0 + 1e-6, "{t}");
    }

    #[test]
    fn a_basis_change_makes_a_non_dominant_matrix_sdd() {
        // M = [[1, .9, .9], [.9, 1, .9], [.9, .9, 1]] ≻ 0 but not SDD; with L = chol(M)⁻ᵀ,
        // LᵀML = I, so M − tI is feasible for small t > 0 only with the basis.
        let m = [[1.0, 0.9, 0.9], [0.9, 1.0, 0.9], [0.9, 0.9, 1.0]];
        let mat = nalgebra::Matrix3::from_fn(|i, j| m[i][j]);
        let chol = mat.cholesky().unwrap().l();
        let linv = chol.try_inverse().unwrap().transpose();
        let l: Vec<Vec<f64>> = (0..3).map(|i| (0..3).map(|j| linv[(i, j)]).collect()).collect();
        let feasible = |basis: Option<&[Vec<f64>]>| {
            let mut s = Socp::new(0);
            let mut a = constant_matrix(&m);
            for (k, row) in a.iter_mut().enumerate() {
                row[k].constant -= 0.05;
            }
            constrain_sdd(&mut s, &a, basis);
            s.solve().unwrap().solved()
        };
        assert!(!feasible(None));
        assert!(feasible(Some(&l)));
    }
}
