//! Certificate U (docs/theory.md section 8): the local exponential rate α and the ultimate
//! bound of the linearised per-robot error dynamics `ż = A(p) z + E d`,
//! `z = (x_e, y_e, θ_e, σ)`, by the polytopic Lyapunov LMI
//! `AⱼᵀP + PAⱼ + 2αP ⪯ 0` at every vertex of the q-box, never above the eigenvalue cap.
//! The LMIs are solved exactly (true 4×4 PSD blocks) by the barrier method of
//! [`super::exact_rate`]; where its P fails the re-check, PSD constraints become SDD
//! inner approximations (sums of 2×2 SOC blocks, Clarabel) in a basis taken from a
//! first solve, with α by bisection. Every answer is re-checked: P and each
//! `−(AⱼᵀP + PAⱼ + 2αP)` enclosed in interval arithmetic and shown positive definite
//! by the interval Cholesky test. U is local: it says nothing about large errors.

use nalgebra::Matrix4;

use formation_core::closed_loop::ClosedLoop;
use formation_core::interval::Interval;
use formation_core::parallel::{parallel_map, thread_count};
use formation_core::simulate::simulate_loop_with;
use formation_core::{Cancel, Formation, Pose};

use super::cholesky::is_positive_definite;
use super::socp::{constrain_sdd, psd2_rows, Affine, AffineMatrix, Cone, Socp, SolveError};
use super::PathRanges;
use crate::control::{check, run_control};

/// Bisection steps per pass.
const BISECTION_STEPS: usize = 14;
/// Relative gap at which bisection stops.
const BISECTION_REL: f64 = 2e-3;

/// One robot's linearisation data: gains and the certified q-box of section 8.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Linearisation {
    /// k1 of (12).
    pub k1: f64,
    /// k2 of (18).
    pub k2: f64,
    /// γ of (14).
    pub gamma: f64,
    /// ε_ω of (18).
    pub eps: f64,
    /// Certified bounds of `q = (v̄², v̄w̄, w̄², v̄ϖ, w̄ϖ, v̄, w̄)`.
    pub q: [(f64, f64); 7],
    /// The p-box `(v̄, w̄, ϖ)` the q-box encloses.
    pub p: [(f64, f64); 3],
}

/// Grid points per dimension of the p-box for the eigenvalue cap (plus w̄ = 0).
const CAP_GRID: usize = 9;

impl Linearisation {
    /// The q-box from the path ranges and `ϖ ∈ [W̲(1 − κ1), W̄]`, in interval arithmetic.
    pub fn new(k1: f64, k2: f64, gamma: f64, eps: f64, pr: &PathRanges, varpi: (f64, f64)) -> Self {
        let v = Interval::new(pr.v.0.max(0.0), pr.v.1);
        let w = Interval::new(pr.w.0, pr.w.1);
        let vw = Interval::new(pr.vw.0, pr.vw.1);
        let p = Interval::new(varpi.0, varpi.1);
        let b = |x: Interval| (x.lo(), x.hi());
        Linearisation {
            k1,
            k2,
            gamma,
            eps,
            q: [b(v.sqr()), b(vw), b(w.sqr()), b(v * p), b(w * p), b(v), b(w)],
            p: [b(v), b(w), b(p)],
        }
    }

    /// The distinct vertices of the q-box.
    fn vertices(&self) -> Vec<[f64; 7]> {
        // A coordinate whose interval is a point contributes one value, not two: the
        // masks over the others give the distinct vertices, in the order of the masks.
        let mut out: Vec<[f64; 7]> = Vec::new();
        for mask in 0..128u32 {
            if (0..7).any(|k| mask >> k & 1 == 1 && self.q[k].0 == self.q[k].1) {
                continue;
            }
            out.push(std::array::from_fn(|k| if mask >> k & 1 == 1 { self.q[k].1 } else { self.q[k].0 }));
        }
        out
    }

    /// A at every distinct vertex of the q-box.
    pub(crate) fn vertex_matrices(&self) -> Vec<Matrix4<f64>> {
        self.vertices().iter().map(|q| self.a(q)).collect()
    }

    /// A(q) of section 8, in floating point (for the tests of other certificates).
    #[cfg(test)]
    pub(crate) fn a_at(&self, q: &[f64; 7]) -> Matrix4<f64> {
        self.a(q)
    }

    /// A(q) of section 8, in floating point.
    fn a(&self, q: &[f64; 7]) -> Matrix4<f64> {
        let (k1, k2, g, e) = (self.k1, self.k2, self.gamma, self.eps);
        Matrix4::new(
            -k1 - e * q[0],
            q[4],
            -e * q[1],
            e * g * q[5],
            -q[4],
            0.0,
            q[3],
            0.0,
            -e * q[1],
            -q[3],
            -k2 - e * q[2],
            e * g * q[6],
            e * q[5],
            0.0,
            e * q[6],
            -e * g,
        )
    }

    /// A(q), enclosed.
    fn a_interval(&self, q: &[f64; 7]) -> [[Interval; 4]; 4] {
        let i = Interval::point;
        let (k1, k2, g, e) = (i(self.k1), i(self.k2), i(self.gamma), i(self.eps));
        let z = Interval::ZERO;
        let q: [Interval; 7] = std::array::from_fn(|k| i(q[k]));
        [
            [-k1 - e * q[0], q[4], -(e * q[1]), e * g * q[5]],
            [-q[4], z, q[3], z],
            [-(e * q[1]), -q[3], -k2 - e * q[2], e * g * q[6]],
            [e * q[5], z, e * q[6], -(e * g)],
        ]
    }

    /// `−max Re λ(A(q))`, in floating point: the rate of one frozen A.
    fn rate_at(&self, q: &[f64; 7]) -> f64 {
        -self.a(q).complex_eigenvalues().iter().map(|c| c.re).fold(f64::NEG_INFINITY, f64::max)
    }

    /// `min over the q-box's vertices of −max Re λ(Aⱼ)`: a valid cap (the vertices
    /// are in the hull the LMIs cover), but loose — the vertices are not points of
    /// the path. `tune` ranks its candidates by it.
    pub fn vertex_bound(&self) -> f64 {
        self.vertices().iter().map(|q| self.rate_at(q)).fold(f64::INFINITY, f64::min)
    }

    /// The eigenvalue cap alone: `caps().0`.
    #[cfg(test)]
    pub fn eigenvalue_cap(&self) -> f64 {
        self.caps().0
    }

    /// The eigenvalue cap of section 8 U: the vertex LMIs force `Re λ(A) ≤ −α` for
    /// every A in the hull of the vertices, so `α ≤ −max Re λ(A(q(p)))` for every p of
    /// the p-box whose `q(p) = (v̄², v̄w̄, w̄², v̄ϖ, w̄ϖ, v̄, w̄)` lies in the q-box; the
    /// minimum over a grid of the p-box (with w̄ = 0, where the (y_e, θ_e) block has
    /// the eigenvalue `(−k2 + sqrt(k2² − 4(v̄ϖ)²))/2`) and over the vertices. No P can
    /// certify more; a candidate above it is never reported as certified.
    ///
    /// Returned with [`Self::vertex_bound`], whose eigenvalues it computes once:
    /// `(eigenvalue_cap, vertex_bound)`.
    pub(crate) fn caps(&self) -> (f64, f64) {
        let axis = |(lo, hi): (f64, f64), zero: bool| {
            let mut v: Vec<f64> =
                (0..CAP_GRID).map(|k| lo + (hi - lo) * k as f64 / (CAP_GRID - 1) as f64).collect();
            if zero && lo < 0.0 && hi > 0.0 {
                v.push(0.0);
            }
            v
        };
        let inside = |q: &[f64; 7]| q.iter().zip(&self.q).all(|(x, (lo, hi))| (*lo..=*hi).contains(x));
        let vertex = self.vertex_bound();
        let mut cap = vertex;
        for &v in &axis(self.p[0], false) {
            for &w in &axis(self.p[1], true) {
                for &varpi in &axis(self.p[2], false) {
                    let q = [v * v, v * w, w * w, v * varpi, w * varpi, v, w];
                    if inside(&q) {
                        cap = cap.min(self.rate_at(&q));
                    }
                }
            }
        }
        (cap, vertex)
    }
}

/// Index of `P[i][j]` among the 10 variables of a symmetric 4×4 P.
pub(crate) fn pidx(i: usize, j: usize) -> usize {
    let (i, j) = (i.min(j), i.max(j));
    // Rows of the upper triangle: 0..4, 4..7, 7..9, 9.
    [0, 4, 7, 9][i] + (j - i)
}

fn p_affine() -> AffineMatrix {
    (0..4).map(|i| (0..4).map(|j| Affine::var(pidx(i, j), 1.0)).collect()).collect()
}

/// `−(AᵀP + PA + 2αP)` as affine expressions in P.
fn lmi(a: &Matrix4<f64>, alpha: f64) -> AffineMatrix {
    let mut m: AffineMatrix = vec![vec![Affine::default(); 4]; 4];
    for i in 0..4 {
        for j in 0..4 {
            let e = &mut m[i][j];
            for k in 0..4 {
                e.add_var(pidx(k, j), -a[(k, i)]);
                e.add_var(pidx(i, k), -a[(k, j)]);
            }
            e.add_var(pidx(i, j), -2.0 * alpha);
        }
    }
    m
}

fn p_from(x: &[f64]) -> Matrix4<f64> {
    Matrix4::from_fn(|i, j| x[pidx(i, j)])
}

/// `−(AᵀP + PA + 2αP)` in floating point.
pub(crate) fn lmi_value(a: &Matrix4<f64>, p: &Matrix4<f64>, alpha: f64) -> Matrix4<f64> {
    -(a.transpose() * p + p * a + p * (2.0 * alpha))
}

/// `L = chol(M)⁻ᵀ`, so that `Lᵀ M L = I`: the basis change of section 8.
fn basis(m: &Matrix4<f64>) -> Option<Vec<Vec<f64>>> {
    let l = m.symmetric_part().cholesky()?.l().try_inverse()?.transpose();
    Some((0..4).map(|i| (0..4).map(|j| l[(i, j)]).collect()).collect())
}

/// Bases for `P − I` and each vertex LMI, or `None` for the identity.
#[derive(Clone, Debug, Default)]
struct Bases {
    p: Option<Vec<Vec<f64>>>,
    lmis: Vec<Option<Vec<Vec<f64>>>>,
}

/// What the optimisation asks for beyond feasibility.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Goal {
    /// Minimise tr P.
    Trace,
    /// Minimise λmax(EᵀPE) (an exact 2×2 SOC), for the ultimate bound.
    InputGain,
}

/// Solves the vertex LMIs at α; `Ok(None)` when the solver finds no P.
fn solve_at(
    lin: &Linearisation,
    verts: &[Matrix4<f64>],
    alpha: f64,
    bases: &Bases,
    goal: Goal,
) -> Result<Option<Matrix4<f64>>, SolveError> {
    let mut s = Socp::new(10);
    let mut pm = p_affine();
    for (k, row) in pm.iter_mut().enumerate() {
        row[k].constant -= 1.0;
    }
    constrain_sdd(&mut s, &pm, bases.p.as_deref());
    for (j, a) in verts.iter().enumerate() {
        constrain_sdd(&mut s, &lmi(a, alpha), bases.lmis.get(j).and_then(|b| b.as_deref()));
    }
    match goal {
        Goal::Trace => {
            for k in 0..4 {
                s.minimise_linear(pidx(k, k), 1.0);
            }
        }
        Goal::InputGain => {
            // t I − EᵀPE ⪰ 0 with EᵀPE = [[P00, P02], [P02, P22]].
            let t = s.add_vars(1);
            s.minimise_linear(t, 1.0);
            let mut a = Affine::var(t, 1.0);
            a.add_var(pidx(0, 0), -1.0);
            let mut b = Affine::var(t, 1.0);
            b.add_var(pidx(2, 2), -1.0);
            let c = Affine::var(pidx(0, 2), -1.0);
            s.constrain(Cone::Soc, psd2_rows(&a, &b, &c));
        }
    }
    let _ = lin;
    let sol = s.solve()?;
    Ok(sol.solved().then(|| p_from(&sol.x)))
}

/// The largest α in `[lo, hi]` the solver finds a P for, by bisection; stopped by
/// `cancel` before every solve.
fn bisect(
    lin: &Linearisation,
    verts: &[Matrix4<f64>],
    lo: f64,
    hi: f64,
    bases: &Bases,
    cancel: Option<&Cancel>,
) -> Result<Option<(f64, Matrix4<f64>)>, RateFailure> {
    let solve = |alpha: f64| {
        check(cancel).map_err(|_| RateFailure::Cancelled)?;
        solve_at(lin, verts, alpha, bases, Goal::Trace).map_err(RateFailure::Solver)
    };
    let mut best = match solve(lo)? {
        Some(p) => (lo, p),
        None => return Ok(None),
    };
    let (mut a, mut b) = (lo, hi);
    for _ in 0..BISECTION_STEPS {
        if b - a <= BISECTION_REL * b {
            break;
        }
        let m = 0.5 * (a + b);
        match solve(m)? {
            Some(p) => {
                best = (m, p);
                a = m;
            }
            None => b = m,
        }
    }
    Ok(Some(best))
}

/// The largest α that P certifies at every vertex (generalised eigenvalues), in floats.
pub(crate) fn alpha_of(p: &Matrix4<f64>, verts: &[Matrix4<f64>]) -> f64 {
    vertex_rates(p, verts).into_iter().fold(f64::INFINITY, f64::min)
}

/// Per vertex, the largest α that P certifies there: `λmin(L⁻¹(−AⱼᵀP − PAⱼ)L⁻ᵀ)/2`
/// with `P = LLᵀ`; `−∞` everywhere when P is not positive definite in floats.
pub(crate) fn vertex_rates(p: &Matrix4<f64>, verts: &[Matrix4<f64>]) -> Vec<f64> {
    let li = p.symmetric_part().cholesky().and_then(|ch| ch.l().try_inverse());
    let Some(li) = li else {
        return vec![f64::NEG_INFINITY; verts.len()];
    };
    verts
        .iter()
        .map(|a| {
            let s = lmi_value(a, p, 0.0);
            let m = li * s * li.transpose();
            m.symmetric_part().symmetric_eigenvalues().min() / 2.0
        })
        .collect()
}

/// The rigorous re-check: P ≻ 0 and `−(AⱼᵀP + PAⱼ + 2αP) ≻ 0` at every vertex, all
/// entries enclosed, by the interval Cholesky test of section 8.
pub(crate) fn recheck(lin: &Linearisation, p: &Matrix4<f64>, alpha: f64) -> bool {
    let pi: Vec<Vec<Interval>> =
        (0..4).map(|i| (0..4).map(|j| Interval::point(0.5 * (p[(i, j)] + p[(j, i)]))).collect()).collect();
    if !is_positive_definite(&pi) {
        return false;
    }
    let al = Interval::point(alpha) * 2.0;
    lin.vertices().iter().all(|q| {
        let a = lin.a_interval(q);
        let m: Vec<Vec<Interval>> = (0..4)
            .map(|i| {
                (0..4)
                    .map(|j| {
                        let mut e = pi[i][j] * al;
                        for k in 0..4 {
                            e = e + a[k][i] * pi[k][j] + pi[i][k] * a[k][j];
                        }
                        -e
                    })
                    .collect()
            })
            .collect();
        is_positive_definite(&m)
    })
}

/// Which solver found a certified rate's P.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Solver {
    /// The exact LMIs by the barrier method ([`super::exact_rate`]).
    Exact,
    /// The SDD inner approximation with Clarabel, bisection on α (the fallback).
    Sdd,
}

impl Solver {
    /// The name in the evidence.
    pub(crate) fn name(self) -> &'static str {
        match self {
            Solver::Exact => "exact LMI (barrier method)",
            Solver::Sdd => "SDD inner approximation (Clarabel)",
        }
    }
}

/// A certified rate.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Rate {
    /// Certified α (re-checked).
    pub alpha: f64,
    /// P certifying α.
    pub p: Matrix4<f64>,
    /// A candidate, not certified: the α the solver's P shows in floating point,
    /// before the re-check.
    pub candidate: f64,
    /// The solver that found P.
    pub solver: Solver,
    /// The eigenvalue cap over the p-box ([`Linearisation::caps`]).
    pub eigenvalue_cap: f64,
    /// The looser cap over the q-box's vertices only.
    pub vertex_bound: f64,
    /// Vertices of the q-box.
    pub vertices: usize,
    /// Per unit actuation error: ultimate bound on each of (x_e, y_e, θ_e, σ), with P
    /// re-optimised at 0.9 α; `None` when that P did not re-check.
    pub ultimate: Option<[f64; 4]>,
}

/// Why U gave no rate.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum RateFailure {
    /// The solver failed or panicked.
    Solver(SolveError),
    /// No α > 0 was found, or the eigenvalue bound is ≤ 0.
    NoRate(String),
    /// The solver's answer failed the rigorous re-check.
    Recheck(String),
    /// The caller's flag stopped the bisection: no answer.
    Cancelled,
}

impl std::fmt::Display for RateFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RateFailure::Solver(e) => write!(f, "{e}"),
            RateFailure::NoRate(m) | RateFailure::Recheck(m) => f.write_str(m),
            RateFailure::Cancelled => f.write_str("cancelled"),
        }
    }
}

/// Certificate U for one robot's linearisation; `cancel` stops its bisections
/// ([`RateFailure::Cancelled`]).
///
/// First the exact LMIs by the barrier method ([`super::exact_rate`]); if that finds
/// no P that re-checks, the SDD inner approximation with Clarabel, as before the exact
/// path existed. Either way α is certified slightly below what P shows in floating
/// point, and only after the interval re-check.
pub(crate) fn certify(
    lin: &Linearisation,
    with_ultimate: bool,
    cancel: Option<&Cancel>,
) -> Result<Rate, RateFailure> {
    let verts = lin.vertex_matrices();
    // Each cap is a grid of eigenvalue problems: computed once for the answer.
    let caps = lin.caps();
    let eig = caps.0;
    if eig.is_nan() || eig <= 0.0 || !eig.is_finite() {
        return Err(RateFailure::NoRate(format!("the eigenvalue cap is {eig}: no α > 0 exists")));
    }
    check(cancel).map_err(|_| RateFailure::Cancelled)?;
    if let Some((shown, p)) = super::exact_rate::largest_rate(&verts, eig) {
        if let Some(alpha) = certified_below(lin, &p, &verts, eig) {
            let mut r = rate_of(caps, &verts, p, alpha, shown, Solver::Exact);
            if with_ultimate {
                check(cancel).map_err(|_| RateFailure::Cancelled)?;
                r.ultimate = exact_ultimate(lin, &verts, &p, 0.9 * alpha)
                    .or_else(|| ultimate_bound(lin, &verts, &p, 0.9 * alpha));
            }
            return Ok(r);
        }
    }
    certify_sdd(lin, &verts, caps, with_ultimate, cancel)
}

/// A [`Rate`] without its ultimate bound, with the linearisation's caps
/// ([`Linearisation::caps`]).
fn rate_of(
    (eigenvalue_cap, vertex_bound): (f64, f64),
    verts: &[Matrix4<f64>],
    p: Matrix4<f64>,
    alpha: f64,
    candidate: f64,
    solver: Solver,
) -> Rate {
    Rate { alpha, p, candidate, solver, eigenvalue_cap, vertex_bound, vertices: verts.len(), ultimate: None }
}

/// Certificate U by the SDD inner approximation alone (Clarabel, bisection on α with a
/// basis change from the first solution): the fallback of [`certify`].
/// `verts` are the vertex matrices and `caps` the linearisation's `(eigenvalue_cap,
/// vertex_bound)` (the first positive).
fn certify_sdd(
    lin: &Linearisation,
    verts: &[Matrix4<f64>],
    caps: (f64, f64),
    with_ultimate: bool,
    cancel: Option<&Cancel>,
) -> Result<Rate, RateFailure> {
    let eig = caps.0;
    let lo = 1e-6 * eig;
    let Some((a1, p1)) = bisect(lin, verts, lo, eig, &Bases::default(), cancel)? else {
        return Err(RateFailure::NoRate(format!("no P found even at α = {lo:.3e}")));
    };
    // Basis change from the first solution at α₁/2, where it is strictly feasible.
    let half = 0.5 * a1;
    let mut pm = p1;
    for k in 0..4 {
        pm[(k, k)] -= 0.5;
    }
    let bases =
        Bases { p: basis(&pm), lmis: verts.iter().map(|a| basis(&lmi_value(a, &p1, half))).collect() };
    let (a2, p2) = match bisect(lin, verts, half, eig, &bases, cancel)? {
        Some((a2, p2)) if a2 > a1 => (a2, p2),
        _ => (a1, p1),
    };
    let Some(alpha) = certified_below(lin, &p2, verts, eig) else {
        return Err(RateFailure::Recheck(format!(
            "the solver's P for α = {a2:.6e} failed the interval Cholesky re-check"
        )));
    };
    let mut r = rate_of(caps, verts, p2, alpha, a2, Solver::Sdd);
    if with_ultimate {
        r.ultimate = ultimate_bound(lin, verts, &p2, 0.9 * alpha);
    }
    Ok(r)
}

/// The rate certified with P: slightly below what P shows in floats (and never above
/// the cap), if the rigorous re-check passes there or at 1 % less.
fn certified_below(lin: &Linearisation, p: &Matrix4<f64>, verts: &[Matrix4<f64>], cap: f64) -> Option<f64> {
    let alpha = alpha_of(p, verts).min(cap) * (1.0 - 1e-4);
    if alpha.is_nan() || alpha <= 0.0 {
        return None;
    }
    [alpha, 0.99 * alpha].into_iter().find(|a| recheck(lin, p, *a))
}

/// `‖P^{1/2}E‖ / α · sqrt((P⁻¹)_kk)` with P re-optimised at `alpha` to minimise
/// λmax(EᵀPE) under `P ⪰ I` (so `(P⁻¹)_kk ≤ 1`); only if that P re-checks.
fn ultimate_bound(
    lin: &Linearisation,
    verts: &[Matrix4<f64>],
    p0: &Matrix4<f64>,
    alpha: f64,
) -> Option<[f64; 4]> {
    let mut pm = *p0;
    for k in 0..4 {
        pm[(k, k)] -= 0.5;
    }
    let bases =
        Bases { p: basis(&pm), lmis: verts.iter().map(|a| basis(&lmi_value(a, p0, alpha))).collect() };
    let p = solve_at(lin, verts, alpha, &bases, Goal::InputGain).ok().flatten()?;
    ultimate_of(lin, &p, alpha)
}

/// The ultimate bound with the exact LMIs: component k from the P that minimises it
/// ([`super::exact_rate::input_gain_p`]), each P re-checked at α; `None` if one fails.
fn exact_ultimate(
    lin: &Linearisation,
    verts: &[Matrix4<f64>],
    p0: &Matrix4<f64>,
    alpha: f64,
) -> Option<[f64; 4]> {
    // The four components are four independent problems: side by side.
    let found = parallel_map(
        4,
        thread_count(4),
        || (),
        |_, k| {
            super::exact_rate::input_gain_p(verts, alpha, p0, k)
                .iter()
                .find_map(|p| ultimate_of(lin, p, alpha))
        },
    );
    let mut out = [0.0; 4];
    for (k, (o, u)) in out.iter_mut().zip(found).enumerate() {
        *o = u?[k];
    }
    Some(out)
}

/// `‖P^{1/2}E‖ / α · sqrt((P⁻¹)_kk)` for P, if P re-checks at α.
fn ultimate_of(lin: &Linearisation, p: &Matrix4<f64>, alpha: f64) -> Option<[f64; 4]> {
    if !recheck(lin, p, alpha) {
        return None;
    }
    let inv = p.symmetric_part().try_inverse()?;
    let g = input_gain(p).sqrt() / alpha * (1.0 + 1e-9);
    Some(std::array::from_fn(|k| g * inv[(k, k)].max(0.0).sqrt()))
}

/// `λmax(EᵀPE)`, `EᵀPE = [[P₀₀, P₀₂], [P₀₂, P₂₂]]` (E selects x_e and θ_e): the square
/// of `‖P^{1/2}E‖` in the ultimate bound of section 8 U, in closed form for 2×2.
pub(crate) fn input_gain(p: &Matrix4<f64>) -> f64 {
    let (a, b, c) = (p[(0, 0)], p[(2, 2)], 0.5 * (p[(0, 2)] + p[(2, 0)]));
    0.5 * (a + b) + (0.25 * (a - b) * (a - b) + c * c).sqrt()
}

/// The sampled check of the nonlinear loop near the formation: each robot starts at
/// its desired pose shifted sideways by `offset` (y_e = offset), at sᵢ = s₀; the
/// Lyapunov norm `sqrt(zᵀPz)` must shrink by at least `e^{−αT}` up to `slack`.
/// Returns per robot `(ratio, bound)`.
pub(crate) fn sampled_decay(
    f: &Formation,
    settings: &formation_core::SimulationSettings,
    rates: &[Option<(f64, Matrix4<f64>)>],
    horizon: f64,
    offset: f64,
    cancel: Option<&Cancel>,
) -> Result<Vec<Option<(f64, f64)>>, String> {
    let mut g = f.clone();
    g.sync.s0_start = f.robots.first().map_or(f.sync.s0_start, |r| r.s_start);
    for r in &mut g.robots {
        r.s_start = g.sync.s0_start;
        let d = r.path.derivatives(r.s_start, 1);
        let t = d[1] / d[1].norm();
        r.start = Pose { x: d[0].x - offset * t.y, y: d[0].y + offset * t.x, theta: t.y.atan2(t.x) };
    }
    let mut s = *settings;
    s.t_end = horizon;
    s.output_step = horizon / 10.0;
    let mut first: Option<Vec<[f64; 4]>> = None;
    let mut last: Vec<[f64; 4]> = Vec::new();
    let res = simulate_loop_with(ClosedLoop::new(&g), &s, run_control(cancel), |smp| {
        let z: Vec<[f64; 4]> = smp.robots.iter().map(|r| [r.xe, r.ye, r.thetae, r.s - smp.s0]).collect();
        if first.is_none() {
            first = Some(z.clone());
        }
        last = z;
        Ok(())
    });
    res.map_err(|e| e.to_string())?;
    let first = first.ok_or("no samples")?;
    let norm = |p: &Matrix4<f64>, z: &[f64; 4]| {
        let v = nalgebra::Vector4::from_column_slice(z);
        (v.transpose() * p * v)[0].max(0.0).sqrt()
    };
    Ok(rates
        .iter()
        .enumerate()
        .map(|(i, r)| {
            r.as_ref().map(|(alpha, p)| {
                let ratio = norm(p, &last[i]) / norm(p, &first[i]);
                (ratio, (-alpha * horizon).exp())
            })
        })
        .collect())
}

/// Scenario 1 of docs/theory.md section 8 U (v̄ ∈ [0.1, 0.112], w̄ ∈ [−0.05, 0.05],
/// ϖ ∈ [2.5, 5], γ = 1) with the given gains: the reference case of U and S.
#[cfg(test)]
pub(crate) fn scenario1(k1: f64, k2: f64, eps: f64) -> Linearisation {
    let pr = PathRanges { v: (0.1, 0.112), w: (-0.05, 0.05), vw: (-0.0056, 0.0056) };
    Linearisation::new(k1, k2, 1.0, eps, &pr, (2.5, 5.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_lmi_indexing_matches_a_direct_product() {
        let lin = scenario1(2.0, 1.0, 0.5);
        let a = lin.a(&lin.vertices()[5]);
        let p = Matrix4::from_fn(|i, j| 1.0 + (i + j) as f64 + if i == j { 5.0 } else { 0.0 });
        let x: Vec<f64> = (0..10)
            .map(|k| {
                (0..4)
                    .flat_map(|i| (0..4).map(move |j| (i, j)))
                    .find(|&(i, j)| pidx(i, j) == k)
                    .map(|(i, j)| p[(i, j)])
                    .unwrap()
            })
            .collect();
        let m = lmi(&a, 0.3);
        let want = lmi_value(&a, &p, 0.3);
        for i in 0..4 {
            for j in 0..4 {
                assert!((m[i][j].eval(&x) - want[(i, j)]).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn scenario1_rates_match_the_spec() {
        // Spec section 8: exact SDP 0.0669 (fig4-tuned, 0.06689 here, below its cap
        // 0.06699) and 0.00089 (printed, at its cap 0.000892868531629).
        // A flag set beforehand stops the bisection before its first solve.
        let cancel = Cancel::new();
        cancel.cancel();
        assert!(matches!(
            certify(&scenario1(2.0, 1.0, 0.5), false, Some(&cancel)),
            Err(RateFailure::Cancelled)
        ));
        let r = certify(&scenario1(2.0, 1.0, 0.5), false, Some(&Cancel::new())).unwrap();
        assert_eq!(r.solver, Solver::Exact);
        assert!(r.alpha <= r.eigenvalue_cap && r.alpha > 0.06688, "{r:?}");
        let r = certify(&scenario1(150.0, 70.0, 0.12), false, None).unwrap();
        assert!(r.alpha <= 0.000892868531629 && r.alpha > 0.000892868531629 * (1.0 - 2e-4), "{r:?}");
    }

    /// The fallback alone: SDD is an inner approximation, so it certifies no more than
    /// the exact LMIs (up to their common margin), and within 1 % on scenario 1.
    #[test]
    fn the_sdd_fallback_certifies_no_more_than_the_exact_lmis() {
        for (k1, k2, eps) in [(2.0, 1.0, 0.5), (150.0, 70.0, 0.12)] {
            let lin = scenario1(k1, k2, eps);
            let exact = certify(&lin, true, None).unwrap();
            let sdd = certify_sdd(&lin, &lin.vertex_matrices(), lin.caps(), true, None).unwrap();
            assert_eq!(sdd.solver, Solver::Sdd);
            assert!(
                sdd.alpha <= exact.alpha * (1.0 + 1e-5) && sdd.alpha > 0.99 * exact.alpha,
                "{sdd:?} vs {exact:?}"
            );
            assert!(recheck(&lin, &sdd.p, sdd.alpha));
            let (e, s) = (exact.ultimate.unwrap(), sdd.ultimate.unwrap());
            // Each exact component is minimised on its own: no worse than SDD's.
            assert!(e.iter().zip(&s).all(|(e, s)| *e <= s * (1.0 + 1e-6)), "{e:?} vs {s:?}");
        }
    }

    /// A q-box that is one point: the exact LMI's rate is the spectral abscissa
    /// `−max Re λ(A)` (closed form for one matrix), approached to the certificate's
    /// margin.
    #[test]
    fn one_vertex_gives_the_spectral_abscissa() {
        for (k1, k2, eps, v, w, varpi) in
            [(2.0, 1.0, 0.5, 0.1, 0.02, 3.0), (1.0, 4.0, 0.2, 1.0, -0.5, 1.0), (0.3, 0.8, 1.5, 0.5, 0.3, 0.7)]
        {
            let pr = PathRanges { v: (v, v), w: (w, w), vw: (v * w, v * w) };
            let lin = Linearisation::new(k1, k2, 1.0, eps, &pr, (varpi, varpi));
            let a = lin.vertex_matrices()[0];
            let abscissa = -a.complex_eigenvalues().iter().map(|c| c.re).fold(f64::NEG_INFINITY, f64::max);
            let r = certify(&lin, false, None).unwrap();
            assert_eq!(r.solver, Solver::Exact);
            assert!(r.alpha <= abscissa && r.alpha >= abscissa * (1.0 - 1e-3), "{} vs {abscissa}", r.alpha);
        }
    }

    /// The closed form of section 8 U at w̄ = 0 with the smallest v̄ϖ = 0.25:
    /// `(k2 − sqrt(k2² − 4 (v̄ϖ)²)) / 2`.
    fn closed_form_cap(k2: f64) -> f64 {
        (k2 - (k2 * k2 - 4.0 * 0.25f64.powi(2)).sqrt()) / 2.0
    }

    #[test]
    fn the_cap_is_the_p_box_minimum_and_nothing_beats_it() {
        // Spec section 8 U: 0.000892868531629 (printed gains) and 0.0669872981 (tuned).
        for (k1, k2, eps, exact) in [(150.0, 70.0, 0.12, 0.000892868531629), (2.0, 1.0, 0.5, 0.0669872981)] {
            let lin = scenario1(k1, k2, eps);
            assert!((closed_form_cap(k2) - exact).abs() <= 1e-9 * exact);
            let cap = lin.eigenvalue_cap();
            assert!((cap - exact).abs() <= 1e-9 * exact, "cap {cap} vs exact {exact}");
            // The q-vertex bound is valid but looser (47 % on the printed gains).
            assert!(lin.vertex_bound() >= cap);
            let r = certify(&lin, false, None).unwrap();
            assert!(r.alpha <= exact * (1.0 + 1e-12), "certified {} above the exact {exact}", r.alpha);
        }
        assert!(scenario1(150.0, 70.0, 0.12).vertex_bound() > 1.4 * 0.000892868531629);
    }

    #[test]
    fn the_recheck_rejects_too_large_a_rate() {
        let lin = scenario1(2.0, 1.0, 0.5);
        let r = certify(&lin, false, None).unwrap();
        assert!(recheck(&lin, &r.p, r.alpha));
        assert!(!recheck(&lin, &r.p, r.eigenvalue_cap * 1.01));
        assert!(!recheck(&lin, &Matrix4::identity(), r.alpha));
    }
}
