//! An exact dense active-set solver for the small quadratic programs of a safety filter
//! (control barrier functions): Goldfarb and Idnani's dual method (1983, "A numerically
//! stable dual method for solving strictly convex quadratic programs", Math.
//! Programming 27, 1–33).
//!
//! **Problem.** Given weights `w > 0`, a target `x₀ ∈ ℝⁿ`, a dense `m×n` matrix `A`
//! (rows `aᵢ`) and `b ∈ ℝᵐ`,
//!
//! ```text
//! minimise  Σₖ wₖ (xₖ − x₀ₖ)²   subject to  A x ≥ b.
//! ```
//!
//! The cost is strictly convex, so a feasible problem has exactly one minimiser `x*`,
//! characterised by multipliers `λ ≥ 0` with (KKT)
//!
//! ```text
//! 2 W (x* − x₀) = Aᵀλ,   A x* ≥ b,   λᵢ (aᵢᵀx* − bᵢ) = 0.
//! ```
//!
//! **Method.** In `y = W^½ (x − x₀)` the cost is `‖y‖²` and row `i` reads `nᵢᵀy ≥ cᵢ`
//! with the unit normal `nᵢ = W^−½ aᵢ / νᵢ`, `νᵢ = ‖W^−½ aᵢ‖₂` and
//! `cᵢ = (bᵢ − aᵢᵀx₀) / νᵢ`, so every tolerance below is an angle or a distance. The
//! Hessian is then the identity and the dual method runs with `L = I`: from the
//! unconstrained minimum `y = 0` it repeatedly takes the most violated row `p` (the
//! largest distance `cₚ − nₚᵀy`), moves along the primal direction `z = J₂J₂ᵀnₚ` and the
//! dual direction `r = R⁻¹J₁ᵀnₚ`, and drops an active row whose multiplier would turn
//! negative (a partial step) before adding `p` (a full step). The active normals are
//! kept factored, `N_Aᵀ = J₁R` with `J = [J₁ J₂]` orthogonal and `R` upper triangular,
//! updated by Givens rotations in O(n²) per add or drop. Every iterate minimises the cost
//! subject to its active rows with multipliers `≥ 0`, and the cost strictly rises, so no
//! active set repeats (up to degenerate zero steps; the iteration cap guards those).
//!
//! **Degeneracy.** A violated row whose normal lies within [`DEPENDENCE_TOLERANCE`] (an
//! angle, in radians) of the span of the active normals cannot be added: a pure dual
//! step then drops an active row, and when none can be dropped (`r ≤ 0`) the problem is
//! infeasible, with the Farkas certificate `μ ≥ 0`, `Aᵀμ = 0`, `bᵀμ > 0` built from `r`.
//! So duplicated or proportional rows, and vertices with more tight rows than
//! variables, never enter the active set twice; the active rows at the answer are
//! always independent, and [`QpSolution::rank_deficient`] reports whether the *tight*
//! rows are not.
//!
//! **Exactness.** If `x₀` satisfies every row, as [`QpProblem::is_feasible`] evaluates
//! it, the answer is `x₀` itself, bit for bit. Otherwise, after the dual method stops,
//! `x` is recomputed once from the final active set's equality problem
//! (`y = J₁R⁻ᵀc_A`, `u = R⁻¹R⁻ᵀc_A`), and kept if that lowers the [`KktResidual`];
//! rows count as satisfied within [`FEASIBILITY_TOLERANCE`] of their own rounding
//! scale.

use thiserror::Error;

/// Row `i` counts as satisfied at `x` when its slack `aᵢᵀx − bᵢ` is at least
/// `−FEASIBILITY_TOLERANCE · σᵢ(x)`, with the slack's rounding scale
/// `σᵢ(x) = |bᵢ| + Σⱼ |aᵢⱼxⱼ| + ‖W^−½aᵢ‖₁ ‖W^½(x − x₀)‖₂`: the last term is the error
/// `x` inherits from being computed as `x₀ + W^−½y` (about `u‖y‖` in each `yⱼ`), and
/// it vanishes at `x₀`. Why not 0: after a row is added its slack is zero only up to
/// rounding, and a row tight by construction (a duplicate) must not re-enter by a
/// rounding error.
pub const FEASIBILITY_TOLERANCE: f64 = 1e-12;

/// A unit row normal within this distance (the sine of the angle) of the span of the
/// active normals counts as linearly dependent on them.
pub const DEPENDENCE_TOLERANCE: f64 = 1e-10;

/// Row `i` counts as tight at `x` when `|aᵢᵀx − bᵢ| ≤ TIGHT_TOLERANCE · σᵢ(x)` (with
/// σᵢ as for [`FEASIBILITY_TOLERANCE`]), for [`QpSolution::rank_deficient`].
pub const TIGHT_TOLERANCE: f64 = 1e-10;

/// Why a [`QpProblem`] cannot be built.
#[derive(Clone, Debug, PartialEq, Error)]
#[non_exhaustive]
pub enum QpError {
    /// A vector of the wrong length.
    #[error("{what} has length {got}, expected {expected}")]
    Dimension {
        /// Which field.
        what: &'static str,
        /// The length it must have.
        expected: usize,
        /// The length it has.
        got: usize,
    },
    /// A NaN or infinite entry.
    #[error("{what}[{index}] is not finite")]
    NonFinite {
        /// Which field.
        what: &'static str,
        /// The entry's position in that field (row-major for `rows`).
        index: usize,
    },
    /// A weight that is not a positive finite number.
    #[error("weights[{index}] = {value} is not a positive finite number")]
    Weight {
        /// Its position.
        index: usize,
        /// Its value.
        value: f64,
    },
}

/// `minimise Σₖ wₖ (xₖ − x₀ₖ)² subject to A x ≥ b`, as plain data.
///
/// Build it with [`QpProblem::new`], which checks the invariants the solver relies on;
/// [`QpSolver`] reports [`QpStatus::Failed`] for fields of inconsistent lengths.
#[derive(Clone, Debug, PartialEq)]
pub struct QpProblem {
    /// `w`, one per variable, each positive and finite.
    pub weights: Vec<f64>,
    /// `x₀`, the unconstrained minimiser.
    pub target: Vec<f64>,
    /// `A`, `m×n` row-major (`rows[i·n + j] = aᵢⱼ`).
    pub rows: Vec<f64>,
    /// `b`, one per row (`m` may be 0).
    pub rhs: Vec<f64>,
}

impl QpProblem {
    /// Checks lengths (`target` n, `rows` m·n for `m = rhs.len()`), finiteness and
    /// `w > 0`.
    pub fn new(weights: Vec<f64>, target: Vec<f64>, rows: Vec<f64>, rhs: Vec<f64>) -> Result<Self, QpError> {
        let n = weights.len();
        if let Some((index, &value)) = weights.iter().enumerate().find(|(_, w)| !(w.is_finite() && **w > 0.0))
        {
            return Err(QpError::Weight { index, value });
        }
        if target.len() != n {
            return Err(QpError::Dimension { what: "target", expected: n, got: target.len() });
        }
        let expected = rhs.len().saturating_mul(n);
        if rows.len() != expected {
            return Err(QpError::Dimension { what: "rows", expected, got: rows.len() });
        }
        for (what, v) in [("target", &target), ("rows", &rows), ("rhs", &rhs)] {
            if let Some(index) = v.iter().position(|x| !x.is_finite()) {
                return Err(QpError::NonFinite { what, index });
            }
        }
        Ok(QpProblem { weights, target, rows, rhs })
    }

    /// n.
    pub fn variables(&self) -> usize {
        self.weights.len()
    }

    /// m.
    pub fn constraints(&self) -> usize {
        self.rhs.len()
    }

    /// Row `aᵢ`.
    pub fn row(&self, i: usize) -> &[f64] {
        let n = self.variables();
        &self.rows[i * n..(i + 1) * n]
    }

    /// The slack `aᵢᵀx − bᵢ`, summed left to right from 0 and then reduced by `bᵢ`:
    /// the evaluation behind the bit-for-bit guarantee.
    pub fn slack(&self, i: usize, x: &[f64]) -> f64 {
        slack_and_scale(self.row(i), self.rhs[i], x).0
    }

    /// Whether every [`slack`](Self::slack) at `x` is `≥ 0` (NaN counts as violated).
    /// When this holds at the target, [`QpSolver`] returns the target unchanged.
    pub fn is_feasible(&self, x: &[f64]) -> bool {
        (0..self.constraints()).all(|i| self.slack(i, x) >= 0.0)
    }
}

/// The slack `aᵀx − b` and the first part `|b| + Σⱼ |aⱼxⱼ|` of its rounding scale σ
/// (see [`FEASIBILITY_TOLERANCE`]). The slack's operations do not depend on the
/// scale's, so it is the same float as [`QpProblem::slack`].
#[inline]
fn slack_and_scale(a: &[f64], b: f64, x: &[f64]) -> (f64, f64) {
    let (mut s, mut scale) = (0.0, b.abs());
    for (&aj, &xj) in a.iter().zip(x) {
        let t = aj * xj;
        s += t;
        scale += t.abs();
    }
    (s - b, scale)
}

/// How a solve ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum QpStatus {
    /// `x` is the minimiser and `multipliers` its KKT multipliers.
    Solved,
    /// No `x` satisfies `A x ≥ b`; `multipliers` is a Farkas certificate.
    Infeasible,
    /// The iteration cap was reached, the arithmetic overflowed, or the problem's fields
    /// have inconsistent lengths; `x` is the last iterate.
    Failed,
}

/// The answer of [`QpSolver::solve`].
#[derive(Clone, Debug, PartialEq)]
pub struct QpSolution {
    /// How the solve ended.
    pub status: QpStatus,
    /// The minimiser (`Solved`), else the last iterate.
    pub x: Vec<f64>,
    /// `Solved`: the active rows, ascending (independent, a subset of the tight rows).
    /// `Infeasible`: the rows of the certificate.
    pub active: Vec<usize>,
    /// One per row. `Solved`: `λ ≥ 0` with `2W(x − x₀) = Aᵀλ`, zero off `active`.
    /// `Infeasible`: a Farkas certificate `μ ≥ 0` with `Aᵀμ ≈ 0` and `bᵀμ > 0`.
    pub multipliers: Vec<f64>,
    /// Steps of the dual method (adds and drops); 0 when the target or the warm start's
    /// point was the answer.
    pub iterations: usize,
    /// Whether the nonzero rows tight at `x` (within [`TIGHT_TOLERANCE`]) are linearly
    /// dependent (within [`DEPENDENCE_TOLERANCE`]), so the multipliers are not unique.
    pub rank_deficient: bool,
    /// Whether the dual method started from the warm set's active rows.
    pub warm_started: bool,
}

impl Default for QpSolution {
    /// An empty `Failed` answer, to be filled by [`QpSolver::solve_into`].
    fn default() -> Self {
        QpSolution {
            status: QpStatus::Failed,
            x: Vec::new(),
            active: Vec::new(),
            multipliers: Vec::new(),
            iterations: 0,
            rank_deficient: false,
            warm_started: false,
        }
    }
}

/// The relative KKT residuals of a candidate `(x, λ)`, each the worst violation divided
/// by the magnitude of the terms that make it up (so about `n·1e-16` is the rounding
/// floor, and each is invariant under scaling the weights or a row):
///
/// - `stationarity = ‖2W(x − x₀) − Aᵀλ‖_∞ / maxₖ (2wₖ(|xₖ| + |x₀ₖ|) + Σᵢ |aᵢₖλᵢ|)`; the
///   scale includes `|x|` because `x − x₀` cannot be evaluated closer than `u·|x|`;
/// - `primal = maxᵢ max(0, bᵢ − aᵢᵀx) / σᵢ(x)`, row by row, with the slack's rounding
///   scale `σᵢ(x) = |bᵢ| + Σⱼ |aᵢⱼxⱼ| + ‖W^−½aᵢ‖₁ ‖W^½(x − x₀)‖₂` (the last term: the
///   error `x` inherits from `x₀ + W^−½y`);
/// - `dual = maxᵢ max(0, −λᵢ) ‖aᵢ‖_∞` over the same scale as `stationarity`;
/// - `complementarity = maxᵢ |λᵢ(aᵢᵀx − bᵢ)| / maxᵢ |λᵢ| σᵢ(x)`.
///
/// A zero scale comes with a zero numerator, and gives 0.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KktResidual {
    /// Relative stationarity residual.
    pub stationarity: f64,
    /// Relative primal infeasibility.
    pub primal: f64,
    /// Relative negativity of the multipliers.
    pub dual: f64,
    /// Relative complementarity gap.
    pub complementarity: f64,
}

impl KktResidual {
    /// The largest of the four.
    pub fn max(&self) -> f64 {
        self.stationarity.max(self.primal).max(self.dual).max(self.complementarity)
    }
}

/// The [`KktResidual`] of `(x, multipliers)` for `p`.
///
/// # Panics
/// If `x` or `multipliers` do not have the problem's dimensions.
pub fn kkt_residual(p: &QpProblem, x: &[f64], multipliers: &[f64]) -> KktResidual {
    let n = p.variables();
    assert_eq!(x.len(), n, "x has the wrong length");
    assert_eq!(multipliers.len(), p.constraints(), "multipliers has the wrong length");
    let (mut g, mut gs) = (vec![0.0; n], vec![0.0; n]);
    let dinv: Vec<f64> = p.weights.iter().map(|w| 1.0 / w.sqrt()).collect();
    let nonzero = multipliers.iter().enumerate().filter(|(_, l)| **l != 0.0).map(|(i, &l)| (i, l));
    kkt_core(p, x, nonzero, &dinv, &mut g, &mut gs)
}

/// `num / den`, with `0/0 = 0`.
fn ratio(num: f64, den: f64) -> f64 {
    if num == 0.0 {
        0.0
    } else {
        num / den
    }
}

/// `‖W^½(x − x₀)‖₂`, the distance moved in the scaled variables.
fn moved(p: &QpProblem, x: &[f64]) -> f64 {
    p.weights.iter().zip(x).zip(&p.target).map(|((w, x), x0)| w * (x - x0) * (x - x0)).sum::<f64>().sqrt()
}

/// `‖W^−½a‖₁`.
fn scaled_l1(a: &[f64], dinv: &[f64]) -> f64 {
    a.iter().zip(dinv).map(|(a, d)| (a * d).abs()).sum()
}

/// [`kkt_residual`] over the nonzero multipliers only, with `dinv = 1/√w` and scratch
/// `g`, `gs` of length n.
fn kkt_core(
    p: &QpProblem,
    x: &[f64],
    nonzero: impl Iterator<Item = (usize, f64)> + Clone,
    dinv: &[f64],
    g: &mut [f64],
    gs: &mut [f64],
) -> KktResidual {
    let dist = moved(p, x);
    let sigma = |i: usize, partial: f64| partial + scaled_l1(p.row(i), dinv) * dist;
    for (k, (gk, sk)) in g.iter_mut().zip(gs.iter_mut()).enumerate() {
        let w2 = 2.0 * p.weights[k];
        *gk = w2 * (x[k] - p.target[k]);
        *sk = w2 * (x[k].abs() + p.target[k].abs());
    }
    for (i, l) in nonzero.clone() {
        for ((gk, sk), &a) in g.iter_mut().zip(gs.iter_mut()).zip(p.row(i)) {
            *gk -= l * a;
            *sk += (l * a).abs();
        }
    }
    let stat_num = g.iter().fold(0.0f64, |acc, v| acc.max(v.abs()));
    let stat_scale = gs.iter().fold(0.0f64, |acc, &v| acc.max(v));
    let mut primal = 0.0f64;
    for i in 0..p.constraints() {
        let (s, partial) = slack_and_scale(p.row(i), p.rhs[i], x);
        if s < 0.0 {
            primal = primal.max(-s / sigma(i, partial));
        }
    }
    let (mut dual, mut comp, mut comp_scale) = (0.0f64, 0.0f64, 0.0f64);
    for (i, l) in nonzero {
        if l < 0.0 {
            dual = dual.max(-l * p.row(i).iter().fold(0.0f64, |acc, a| acc.max(a.abs())));
        }
        let (s, partial) = slack_and_scale(p.row(i), p.rhs[i], x);
        comp = comp.max((l * s).abs());
        comp_scale = comp_scale.max(l.abs() * sigma(i, partial));
    }
    KktResidual {
        stationarity: ratio(stat_num, stat_scale),
        primal,
        dual: ratio(dual, stat_scale),
        complementarity: ratio(comp, comp_scale),
    }
}

/// The Givens rotation `(c, s, ρ)` with `c·a + s·b = ρ` and `c·b − s·a = 0`.
fn givens(a: f64, b: f64) -> (f64, f64, f64) {
    let rho = a.hypot(b);
    (a / rho, b / rho, rho)
}

/// `(x, y) ← (c·x + s·y, c·y − s·x)`, entry by entry.
fn rotate(x: &mut [f64], y: &mut [f64], c: f64, s: f64) {
    for (xi, yi) in x.iter_mut().zip(y.iter_mut()) {
        let (a, b) = (*xi, *yi);
        *xi = c * a + s * b;
        *yi = c * b - s * a;
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn norm(a: &[f64]) -> f64 {
    dot(a, a).sqrt()
}

/// `y ← y + t·x`.
fn axpy(t: f64, x: &[f64], y: &mut [f64]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += t * xi;
    }
}

/// How the dual method stopped.
enum Outcome {
    Solved,
    /// Row `p` could not be added and no active row could be dropped.
    Infeasible {
        p: usize,
    },
    Failed,
}

/// The reusable workspace of the dual method: after the first solve of a given size
/// (n, m, and warm sets no longer than before), solves allocate nothing.
#[derive(Clone, Debug, Default)]
pub struct QpSolver {
    n: usize,
    /// `1/√wₖ`.
    dinv: Vec<f64>,
    /// `νᵢ = ‖W^−½ aᵢ‖₂`.
    nu: Vec<f64>,
    /// `‖W^−½ aᵢ‖₁`, for the rounding scale σᵢ.
    nu1: Vec<f64>,
    /// J, n×n column-major: columns `0..q` span the active normals.
    j: Vec<f64>,
    /// R, n×n column-major, upper triangular in its first q columns.
    r: Vec<f64>,
    q: usize,
    /// Row index of each active position.
    active: Vec<usize>,
    /// Multiplier `uⱼ` of each active position, in the y-problem (`½‖y‖²`).
    u: Vec<f64>,
    in_active: Vec<bool>,
    /// The current iterate, in x.
    x: Vec<f64>,
    /// Unit normal of the row being added.
    np: Vec<f64>,
    /// `Jᵀnₚ`.
    d: Vec<f64>,
    /// The primal direction z, in y.
    z: Vec<f64>,
    /// The dual direction r.
    step: Vec<f64>,
    /// The equality solution: c_A then `R⁻ᵀc_A`, `y`, `x`, `u`.
    v: Vec<f64>,
    y: Vec<f64>,
    x_alt: Vec<f64>,
    u_alt: Vec<f64>,
    /// Orthonormal basis of the tight rows' components outside the active span.
    basis: Vec<f64>,
    tight: Vec<usize>,
    warm: Vec<usize>,
    /// KKT scratch.
    g: Vec<f64>,
    gs: Vec<f64>,
}

impl QpSolver {
    /// An empty workspace; it grows to the problem's size on the first solve.
    pub fn new() -> Self {
        Self::default()
    }

    /// Solves `p`, warm-started from `warm` (the previous active rows; indices out of
    /// range, repeated, zero or dependent rows are ignored).
    ///
    /// The warm rows' equality problem is solved first; if its multipliers are `≥ 0` the
    /// dual method starts from there (if that point is also feasible within
    /// [`FEASIBILITY_TOLERANCE`], it is the answer), otherwise from the unconstrained
    /// minimum. Either way the answer is the same minimiser, up to rounding.
    pub fn solve(&mut self, p: &QpProblem, warm: &[usize]) -> QpSolution {
        let mut out = QpSolution::default();
        self.solve_into(p, warm, &mut out);
        out
    }

    /// [`solve`](Self::solve) into `out`, reusing its vectors.
    pub fn solve_into(&mut self, p: &QpProblem, warm: &[usize], out: &mut QpSolution) {
        self.warm.clear();
        self.warm.extend_from_slice(warm);
        self.run(p, out);
    }

    /// [`solve_into`](Self::solve_into) warm-started from `out.active`, the previous
    /// answer's active rows: allocation-free once warmed.
    pub fn resolve(&mut self, p: &QpProblem, out: &mut QpSolution) {
        self.warm.clear();
        self.warm.extend_from_slice(&out.active);
        self.run(p, out);
    }

    fn run(&mut self, p: &QpProblem, out: &mut QpSolution) {
        let (n, m) = (p.variables(), p.constraints());
        out.status = QpStatus::Failed;
        out.x.clear();
        out.x.extend_from_slice(&p.target);
        out.active.clear();
        out.multipliers.clear();
        out.multipliers.resize(m, 0.0);
        (out.iterations, out.rank_deficient, out.warm_started) = (0, false, false);
        if p.target.len() != n || Some(p.rows.len()) != m.checked_mul(n) {
            return;
        }
        self.size(n, m);

        // The target, if feasible, is the answer, bit for bit.
        self.tight.clear();
        let mut feasible = true;
        for i in 0..m {
            let (s, scale) = slack_and_scale(p.row(i), p.rhs[i], &p.target);
            // NaN counts as violated, as in `is_feasible`.
            if s < 0.0 || s.is_nan() {
                feasible = false;
                break;
            }
            if s <= TIGHT_TOLERANCE * scale {
                self.tight.push(i);
            }
        }
        if feasible {
            out.status = QpStatus::Solved;
            if self.tight.len() >= 2 && self.prepare(p) {
                self.reset_factors();
                out.rank_deficient = self.tight_rows_dependent(p);
            }
            return;
        }

        if !self.prepare(p) {
            return;
        }
        // A zero row is satisfied by every x when bᵢ ≤ 0 and by none when bᵢ > 0.
        if let Some(i) = (0..m).find(|&i| self.nu[i] == 0.0 && p.rhs[i] > 0.0) {
            out.status = QpStatus::Infeasible;
            out.active.push(i);
            out.multipliers[i] = 1.0;
            return;
        }
        self.reset_factors();
        self.x.copy_from_slice(&p.target);
        out.warm_started = self.warm_start(p);
        let outcome = self.dual_method(p, &mut out.iterations);
        match outcome {
            Outcome::Solved => {
                if out.iterations > 0 {
                    self.polish(p);
                }
                out.status = QpStatus::Solved;
                self.write_active(out);
                self.collect_tight(p);
                out.rank_deficient = self.tight_rows_dependent(p);
            }
            Outcome::Infeasible { p: row } => {
                out.status = QpStatus::Infeasible;
                out.x.copy_from_slice(&self.x);
                out.active.push(row);
                out.multipliers[row] = 1.0 / self.nu[row];
                for l in 0..self.q {
                    if self.step[l] < 0.0 {
                        let i = self.active[l];
                        out.active.push(i);
                        out.multipliers[i] = -self.step[l] / self.nu[i];
                    }
                }
                out.active.sort_unstable();
            }
            Outcome::Failed => self.write_active(out),
        }
        let finite = out.x.iter().chain(&out.multipliers).all(|v| v.is_finite());
        if !finite {
            out.status = QpStatus::Failed;
        }
    }

    /// Copies the iterate, the active rows and their multipliers `λᵢ = 2uᵢ/νᵢ` to `out`.
    fn write_active(&self, out: &mut QpSolution) {
        out.x.copy_from_slice(&self.x);
        for l in 0..self.q {
            let i = self.active[l];
            out.active.push(i);
            out.multipliers[i] = 2.0 * self.u[l] / self.nu[i];
        }
        out.active.sort_unstable();
    }

    /// Sizes every buffer for n variables and m rows (allocating only when growing).
    fn size(&mut self, n: usize, m: usize) {
        self.n = n;
        for v in [&mut self.j, &mut self.r, &mut self.basis] {
            v.resize(n * n, 0.0);
        }
        for v in [
            &mut self.dinv,
            &mut self.x,
            &mut self.np,
            &mut self.d,
            &mut self.z,
            &mut self.step,
            &mut self.v,
            &mut self.y,
            &mut self.x_alt,
            &mut self.u_alt,
            &mut self.g,
            &mut self.gs,
        ] {
            v.resize(n, 0.0);
        }
        self.nu.resize(m, 0.0);
        self.nu1.resize(m, 0.0);
        self.in_active.resize(m, false);
        self.active.reserve(n);
        self.u.reserve(n);
        self.tight.reserve(m);
    }

    /// `1/√w` and the row norms ν; false (the answer is `Failed`) if they overflow or a
    /// nonzero row underflows to ν = 0.
    fn prepare(&mut self, p: &QpProblem) -> bool {
        for (d, &w) in self.dinv.iter_mut().zip(&p.weights) {
            *d = 1.0 / w.sqrt();
        }
        for i in 0..p.constraints() {
            let row = p.row(i);
            let nu = row.iter().zip(&self.dinv).map(|(a, d)| (a * d) * (a * d)).sum::<f64>().sqrt();
            if !nu.is_finite() || (nu == 0.0 && row.iter().any(|&a| a != 0.0)) {
                return false;
            }
            self.nu[i] = nu;
            self.nu1[i] = scaled_l1(row, &self.dinv);
        }
        true
    }

    /// Empty active set, `J = I`.
    fn reset_factors(&mut self) {
        let n = self.n;
        self.j.fill(0.0);
        for k in 0..n {
            self.j[k * n + k] = 1.0;
        }
        self.q = 0;
        self.active.clear();
        self.u.clear();
        self.in_active.fill(false);
    }

    /// `np ← nᵢ = W^−½ aᵢ / νᵢ`.
    fn load_normal(&mut self, p: &QpProblem, i: usize) {
        let nu = self.nu[i];
        for ((e, &a), &d) in self.np.iter_mut().zip(p.row(i)).zip(&self.dinv) {
            *e = a * d / nu;
        }
    }

    /// `d ← Jᵀ np`, and the distance `‖J₂ᵀnp‖` of np from the active span.
    fn project(&mut self) -> f64 {
        let n = self.n;
        for (k, dk) in self.d.iter_mut().enumerate() {
            *dk = dot(&self.j[k * n..(k + 1) * n], &self.np);
        }
        norm(&self.d[self.q..n])
    }

    /// `z ← J₂ d₂`.
    fn primal_direction(&mut self) {
        let n = self.n;
        self.z.fill(0.0);
        for k in self.q..n {
            axpy(self.d[k], &self.j[k * n..(k + 1) * n], &mut self.z);
        }
    }

    /// `out ← R⁻¹ rhs` (the first q entries), by columns.
    fn back_substitute(r: &[f64], n: usize, q: usize, rhs: &[f64], out: &mut [f64]) {
        out[..q].copy_from_slice(&rhs[..q]);
        for k in (0..q).rev() {
            out[k] /= r[k * n + k];
            let t = out[k];
            for i in 0..k {
                out[i] -= r[k * n + i] * t;
            }
        }
    }

    /// Adds row i with multiplier u_i; `d = Jᵀnᵢ` must be current and `‖d₂‖` nonzero.
    /// Rotations from the bottom fold `d₂` into its first entry, which becomes R's new
    /// diagonal.
    fn add_constraint(&mut self, i: usize, u_i: f64) {
        let (n, q) = (self.n, self.q);
        for col in (q + 1..n).rev() {
            let (a, b) = (self.d[col - 1], self.d[col]);
            if b == 0.0 {
                continue;
            }
            let (c, s, rho) = givens(a, b);
            (self.d[col - 1], self.d[col]) = (rho, 0.0);
            let (left, right) = self.j.split_at_mut(col * n);
            rotate(&mut left[(col - 1) * n..], &mut right[..n], c, s);
        }
        self.r[q * n..q * n + q + 1].copy_from_slice(&self.d[..=q]);
        self.active.push(i);
        self.u.push(u_i);
        self.in_active[i] = true;
        self.q += 1;
    }

    /// Drops active position l: deletes R's column l and restores the triangle with
    /// rotations of rows (c, c+1), applied to J's columns (c, c+1) too.
    fn drop_constraint(&mut self, l: usize) {
        let (n, q) = (self.n, self.q);
        let i = self.active.remove(l);
        self.u.remove(l);
        self.in_active[i] = false;
        self.r.copy_within((l + 1) * n..q * n, l * n);
        for c in l..q - 1 {
            let (a, b) = (self.r[c * n + c], self.r[c * n + c + 1]);
            if b == 0.0 {
                continue;
            }
            let (cs, sn, rho) = givens(a, b);
            (self.r[c * n + c], self.r[c * n + c + 1]) = (rho, 0.0);
            for col in c + 1..q - 1 {
                let (x, y) = (self.r[col * n + c], self.r[col * n + c + 1]);
                self.r[col * n + c] = cs * x + sn * y;
                self.r[col * n + c + 1] = cs * y - sn * x;
            }
            let (left, right) = self.j.split_at_mut((c + 1) * n);
            rotate(&mut left[c * n..], &mut right[..n], cs, sn);
        }
        self.q -= 1;
    }

    /// Factors the warm rows and starts from their equality solution if its multipliers
    /// are `≥ 0` (true); otherwise leaves the cold start (false).
    fn warm_start(&mut self, p: &QpProblem) -> bool {
        let m = p.constraints();
        for w in 0..self.warm.len() {
            let i = self.warm[w];
            if i >= m || self.q == self.n || self.in_active[i] || self.nu[i] == 0.0 {
                continue;
            }
            self.load_normal(p, i);
            if self.project() > DEPENDENCE_TOLERANCE {
                self.add_constraint(i, 0.0);
            }
        }
        if self.q == 0 {
            return false;
        }
        self.equality_solution(p);
        if self.u_alt[..self.q].iter().all(|&u| u >= 0.0) {
            self.x.copy_from_slice(&self.x_alt);
            self.u.copy_from_slice(&self.u_alt[..self.q]);
            true
        } else {
            self.reset_factors();
            false
        }
    }

    /// The active rows' equality problem from scratch: `c_A`, `v = R⁻ᵀc_A`, `y = J₁v`,
    /// `x_alt = x₀ + W^−½y` and `u_alt = R⁻¹v`.
    fn equality_solution(&mut self, p: &QpProblem) {
        let (n, q) = (self.n, self.q);
        for l in 0..q {
            let i = self.active[l];
            let (s, _) = slack_and_scale(p.row(i), p.rhs[i], &p.target);
            // Forward substitution with Rᵀ: column l of R holds R[0..l, l].
            let col = &self.r[l * n..l * n + l + 1];
            let v = (-s / self.nu[i] - dot(&col[..l], &self.v[..l])) / col[l];
            self.v[l] = v;
        }
        self.y.fill(0.0);
        for l in 0..q {
            axpy(self.v[l], &self.j[l * n..(l + 1) * n], &mut self.y);
        }
        for k in 0..n {
            self.x_alt[k] = p.target[k] + self.dinv[k] * self.y[k];
        }
        Self::back_substitute(&self.r, n, q, &self.v, &mut self.u_alt);
    }

    /// The most violated inactive row at the iterate (largest distance `−sᵢ/νᵢ`), if any
    /// violates [`FEASIBILITY_TOLERANCE`].
    fn most_violated(&self, p: &QpProblem) -> Option<usize> {
        let mut best: Option<(usize, f64)> = None;
        let dist = moved(p, &self.x);
        for i in 0..p.constraints() {
            if self.in_active[i] || self.nu[i] == 0.0 {
                continue;
            }
            let (s, partial) = slack_and_scale(p.row(i), p.rhs[i], &self.x);
            if s < -FEASIBILITY_TOLERANCE * (partial + self.nu1[i] * dist) {
                let distance = -s / self.nu[i];
                if best.is_none_or(|(_, b)| distance > b) {
                    best = Some((i, distance));
                }
            }
        }
        best.map(|(i, _)| i)
    }

    /// Goldfarb–Idnani from the current S-pair (iterate optimal for its active set).
    fn dual_method(&mut self, p: &QpProblem, iterations: &mut usize) -> Outcome {
        let (n, m) = (self.n, p.constraints());
        let cap = 10 * (m + n) + 100;
        while let Some(row) = self.most_violated(p) {
            self.load_normal(p, row);
            let mut u_row = 0.0;
            loop {
                if *iterations >= cap {
                    return Outcome::Failed;
                }
                *iterations += 1;
                let free = self.project();
                let q = self.q;
                Self::back_substitute(&self.r, n, q, &self.d, &mut self.step);
                // Partial step: the first active multiplier to reach zero.
                let (mut t1, mut drop) = (f64::INFINITY, 0);
                for l in 0..q {
                    if self.step[l] > 0.0 {
                        let t = self.u[l] / self.step[l];
                        if t < t1 {
                            (t1, drop) = (t, l);
                        }
                    }
                }
                // Full step: the row's slack reaches zero.
                let dependent = free <= DEPENDENCE_TOLERANCE;
                let t2 = if dependent {
                    f64::INFINITY
                } else {
                    self.primal_direction();
                    let s = p.slack(row, &self.x) / self.nu[row];
                    (-s / (free * free)).max(0.0)
                };
                if t1 == f64::INFINITY && t2 == f64::INFINITY {
                    return Outcome::Infeasible { p: row };
                }
                let t = t1.min(t2);
                if !dependent {
                    for ((x, &d), &z) in self.x.iter_mut().zip(&self.dinv).zip(&self.z) {
                        *x += t * d * z;
                    }
                }
                for (u, &r) in self.u.iter_mut().zip(&self.step) {
                    *u = (*u - t * r).max(0.0);
                }
                u_row += t;
                if t2 <= t1 {
                    self.add_constraint(row, u_row);
                    break;
                }
                self.drop_constraint(drop);
            }
        }
        Outcome::Solved
    }

    /// Recomputes the iterate from the final active set's equality problem, and keeps it
    /// if its KKT residual is no larger.
    fn polish(&mut self, p: &QpProblem) {
        self.equality_solution(p);
        let q = self.q;
        let (active, nu) = (&self.active, &self.nu);
        let before = {
            let u = &self.u;
            let nz = (0..q).map(|l| (active[l], 2.0 * u[l] / nu[active[l]]));
            kkt_core(p, &self.x, nz, &self.dinv, &mut self.g, &mut self.gs).max()
        };
        let after = {
            let u = &self.u_alt;
            let nz = (0..q).map(|l| (active[l], 2.0 * u[l] / nu[active[l]]));
            kkt_core(p, &self.x_alt, nz, &self.dinv, &mut self.g, &mut self.gs).max()
        };
        if after <= before {
            self.x.copy_from_slice(&self.x_alt);
            self.u.copy_from_slice(&self.u_alt[..q]);
        }
    }

    /// The rows tight at the iterate, into `tight`.
    fn collect_tight(&mut self, p: &QpProblem) {
        self.tight.clear();
        let dist = moved(p, &self.x);
        for i in 0..p.constraints() {
            let (s, partial) = slack_and_scale(p.row(i), p.rhs[i], &self.x);
            if s.abs() <= TIGHT_TOLERANCE * (partial + self.nu1[i] * dist) {
                self.tight.push(i);
            }
        }
    }

    /// Whether the nonzero rows in `tight` are linearly dependent: the active ones are
    /// independent by construction, so each other one's component outside the active
    /// span (`J₂ᵀnᵢ`) is orthogonalised, twice, against those of the ones before it.
    fn tight_rows_dependent(&mut self, p: &QpProblem) -> bool {
        let (n, q) = (self.n, self.q);
        let free = n - q;
        let mut k = 0;
        for t in 0..self.tight.len() {
            let i = self.tight[t];
            if self.in_active[i] || self.nu[i] == 0.0 {
                continue;
            }
            if k == free {
                return true;
            }
            self.load_normal(p, i);
            self.project();
            let e = &mut self.d[q..n];
            for _ in 0..2 {
                for b in 0..k {
                    let v = &self.basis[b * n..b * n + free];
                    axpy(-dot(v, e), v, e);
                }
            }
            let size = norm(e);
            if size <= DEPENDENCE_TOLERANCE {
                return true;
            }
            for (bv, &ev) in self.basis[k * n..k * n + free].iter_mut().zip(e.iter()) {
                *bv = ev / size;
            }
            k += 1;
        }
        false
    }
}

#[cfg(test)]
mod tests;
