//! Closed forms, degenerate and infeasible cases, and Clarabel (an interior-point
//! solver) as an independent oracle on random problems.

use super::*;
use approx::assert_relative_eq;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use proptest::prelude::*;

/// The KKT bound the solver promises on well-conditioned problems.
const KKT: f64 = 1e-12;

/// How close warm and cold answers are: both satisfy every row within
/// `FEASIBILITY_TOLERANCE` (1e-12), so on degenerate problems (weights spanning 1e4)
/// they may stop on different active sets that far apart; measured up to 1.6e-12.
const WARM: f64 = 1e-11;

fn problem(weights: &[f64], target: &[f64], rows: &[&[f64]], rhs: &[f64]) -> QpProblem {
    let flat = rows.iter().flat_map(|r| r.iter().copied()).collect();
    QpProblem::new(weights.to_vec(), target.to_vec(), flat, rhs.to_vec()).expect("valid problem")
}

fn solve(p: &QpProblem) -> QpSolution {
    QpSolver::new().solve(p, &[])
}

/// Asserts `Solved` with every KKT residual within [`KKT`].
fn assert_kkt(p: &QpProblem, s: &QpSolution) {
    assert_eq!(s.status, QpStatus::Solved, "{s:?}");
    let r = kkt_residual(p, &s.x, &s.multipliers);
    assert!(r.max() <= KKT, "{r:?} for {s:?}");
}

/// Asserts `Infeasible` with a valid Farkas certificate: `μ ≥ 0`, `Aᵀμ ≈ 0`, `bᵀμ > 0`.
fn assert_certificate(p: &QpProblem, s: &QpSolution) {
    assert_eq!(s.status, QpStatus::Infeasible, "{s:?}");
    let mu = &s.multipliers;
    assert!(mu.iter().all(|&v| v >= 0.0), "{mu:?}");
    let n = p.variables();
    let mut atmu = vec![0.0; n];
    let mut scale = vec![0.0; n];
    for (i, &m) in mu.iter().enumerate() {
        for (k, &a) in p.row(i).iter().enumerate() {
            atmu[k] += m * a;
            scale[k] += (m * a).abs();
        }
    }
    let btmu: f64 = mu.iter().zip(&p.rhs).map(|(m, b)| m * b).sum();
    let bscale: f64 = mu.iter().zip(&p.rhs).map(|(m, b)| (m * b).abs()).sum();
    assert!(btmu > 1e-9 * bscale, "bᵀμ = {btmu}");
    for k in 0..n {
        assert!(atmu[k].abs() <= 1e-9 * (scale[k] + bscale), "(Aᵀμ)_{k} = {}", atmu[k]);
    }
}

/// Clarabel on `min ½xᵀ(2W)x − (2Wx₀)ᵀx` s.t. `−Ax + s = −b`, `s ≥ 0`. (In
/// `δ = x − x₀`, with `q = 0`, Clarabel 0.11.1 can oscillate to its iteration cap.)
fn clarabel(p: &QpProblem, eps: f64) -> (SolverStatus, Vec<f64>) {
    let (n, m) = (p.variables(), p.constraints());
    let diag: Vec<usize> = (0..n).collect();
    let pm =
        CscMatrix::new_from_triplets(n, n, diag.clone(), diag, p.weights.iter().map(|w| 2.0 * w).collect());
    let q: Vec<f64> = p.weights.iter().zip(&p.target).map(|(w, x)| -2.0 * w * x).collect();
    let (mut ai, mut aj, mut av) = (Vec::new(), Vec::new(), Vec::new());
    for i in 0..m {
        for (j, &a) in p.row(i).iter().enumerate() {
            if a != 0.0 {
                ai.push(i);
                aj.push(j);
                av.push(-a);
            }
        }
    }
    let a = CscMatrix::new_from_triplets(m, n, ai, aj, av);
    let b: Vec<f64> = p.rhs.iter().map(|b| -b).collect();
    let cones = [SupportedConeT::NonnegativeConeT(m)];
    let settings = DefaultSettings {
        verbose: false,
        max_iter: 400,
        tol_gap_abs: eps,
        tol_gap_rel: eps,
        tol_feas: eps,
        ..DefaultSettings::default()
    };
    let mut solver = DefaultSolver::new(&pm, &q, &a, &b, &cones, settings).expect("Clarabel setup");
    solver.solve();
    (solver.solution.status, solver.solution.x.clone())
}

fn assert_close(x: &[f64], y: &[f64], tol: f64) {
    assert_eq!(x.len(), y.len());
    for (k, (&a, &b)) in x.iter().zip(y).enumerate() {
        assert!((a - b).abs() <= tol * (1.0 + a.abs().max(b.abs())), "x[{k}]: {a} vs {b} (tolerance {tol})");
    }
}

/// Asserts our answer matches Clarabel's to its accuracy.
fn assert_matches_clarabel(p: &QpProblem, s: &QpSolution) {
    if p.constraints() == 0 {
        assert_eq!(s.x, p.target);
        return;
    }
    // At 1e-9 Clarabel sometimes stalls (InsufficientProgress) on degenerate rows; its
    // default 1e-8 then answers.
    let (mut eps, (mut status, mut x)) = (1e-9, clarabel(p, 1e-9));
    let stalled = |status| matches!(status, SolverStatus::InsufficientProgress | SolverStatus::MaxIterations);
    if stalled(status) {
        eps = 1e-8;
        (status, x) = clarabel(p, eps);
    }
    if stalled(status) {
        // Rare (about 1 in 10⁴ random problems): the oracle abstains. Our answer is
        // still proven by its KKT residual or its checked certificate.
        eprintln!("Clarabel stalled ({status:?}) on {p:?}");
        return;
    }
    match s.status {
        QpStatus::Solved => {
            assert!(
                matches!(status, SolverStatus::Solved | SolverStatus::AlmostSolved),
                "Clarabel: {status:?}"
            );
            // Clarabel stops on a relative cost gap ε of its own cost `f − x₀ᵀWx₀`, so
            // costs agree to about ε·(f + x₀ᵀWx₀); its x only to about √(that) in the
            // W-norm, since strong convexity gives ‖x_c − x*‖²_W ≤ f(x_c) − f* +
            // λᵀ(b − Ax_c)⁺. (Measured at ε = 1e-9: cost differences to ~2e-7, x to
            // ~4e-5, on weights 0.01 and 25.) A wrong active set would be off by far
            // more, and our KKT residual already proves x optimal.
            let cost = |x: &[f64]| -> f64 {
                (0..x.len()).map(|k| p.weights[k] * (x[k] - p.target[k]).powi(2)).sum()
            };
            let (ours, theirs) = (cost(&s.x), cost(&x));
            let scale = 1.0 + ours + cost(&vec![0.0; x.len()]);
            assert!((ours - theirs).abs() <= 10.0 * eps * scale, "cost {ours} vs Clarabel's {theirs}");
            let scaled = |x: &[f64]| x.iter().zip(&p.weights).map(|(x, w)| x * w.sqrt()).collect::<Vec<_>>();
            assert_close(&scaled(&s.x), &scaled(&x), (10.0 * eps * scale).sqrt());
        }
        QpStatus::Infeasible => assert!(
            matches!(status, SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible),
            "Clarabel: {status:?}"
        ),
        QpStatus::Failed => panic!("failed: {s:?}"),
    }
}

// ---------------------------------------------------------------- errors

#[test]
fn error_messages() {
    let err = QpProblem::new(vec![1.0, 2.0], vec![0.0], vec![], vec![]).unwrap_err();
    assert_eq!(err, QpError::Dimension { what: "target", expected: 2, got: 1 });
    assert_eq!(err.to_string(), "target has length 1, expected 2");
    let err = QpProblem::new(vec![1.0, 2.0], vec![0.0, 0.0], vec![1.0; 3], vec![0.0, 0.0]).unwrap_err();
    assert_eq!(err.to_string(), "rows has length 3, expected 4");
    let err = QpProblem::new(vec![1.0], vec![0.0], vec![1.0, f64::NAN], vec![0.0, 0.0]).unwrap_err();
    assert_eq!(err, QpError::NonFinite { what: "rows", index: 1 });
    assert_eq!(err.to_string(), "rows[1] is not finite");
    let err = QpProblem::new(vec![1.0], vec![f64::INFINITY], vec![], vec![]).unwrap_err();
    assert_eq!(err.to_string(), "target[0] is not finite");
    let err = QpProblem::new(vec![1.0], vec![0.0], vec![1.0], vec![f64::NEG_INFINITY]).unwrap_err();
    assert_eq!(err.to_string(), "rhs[0] is not finite");
    let err = QpProblem::new(vec![1.0, 0.0], vec![0.0, 0.0], vec![], vec![]).unwrap_err();
    assert_eq!(err, QpError::Weight { index: 1, value: 0.0 });
    assert_eq!(err.to_string(), "weights[1] = 0 is not a positive finite number");
    for w in [-1.0, f64::NAN, f64::INFINITY] {
        assert!(matches!(
            QpProblem::new(vec![w], vec![0.0], vec![], vec![]),
            Err(QpError::Weight { index: 0, .. })
        ));
    }
    let err = QpProblem::new(vec![-0.5], vec![0.0], vec![], vec![]).unwrap_err();
    assert_eq!(err.to_string(), "weights[0] = -0.5 is not a positive finite number");
    // n = 0 and m = 0 are both allowed.
    assert!(QpProblem::new(vec![], vec![], vec![], vec![0.0]).is_ok());
    assert!(QpProblem::new(vec![1.0], vec![0.0], vec![], vec![]).is_ok());
}

/// Fields edited into inconsistent lengths after `new` give `Failed`, not a panic.
#[test]
fn inconsistent_fields_fail() {
    let mut p = problem(&[1.0], &[0.0], &[&[1.0]], &[1.0]);
    p.rows.push(2.0);
    assert_eq!(solve(&p).status, QpStatus::Failed);
}

// ---------------------------------------------------------------- closed forms

/// One row: the weighted projection onto a half-space,
/// `x = x₀ + max(0, b − aᵀx₀)/(aᵀW⁻¹a) W⁻¹a`, `λ = 2 max(0, b − aᵀx₀)/(aᵀW⁻¹a)`.
#[test]
fn one_row_is_the_weighted_projection() {
    let w = [2.0, 0.5, 10.0];
    let x0 = [0.3, -1.0, 2.0];
    let a = [1.0, -2.0, 0.5];
    for b in [-5.0, 0.0, 3.0, 7.5] {
        let p = problem(&w, &x0, &[&a], &[b]);
        let s = solve(&p);
        let ax0: f64 = a.iter().zip(&x0).map(|(a, x)| a * x).sum();
        let awa: f64 = a.iter().zip(&w).map(|(a, w)| a * a / w).sum();
        let t = (b - ax0).max(0.0) / awa;
        let expected: Vec<f64> = (0..3).map(|k| x0[k] + t * a[k] / w[k]).collect();
        assert_kkt(&p, &s);
        assert_close(&s.x, &expected, 1e-15);
        assert_relative_eq!(s.multipliers[0], 2.0 * t, max_relative = 1e-14);
        assert_eq!(s.active, if t > 0.0 { vec![0] } else { vec![] });
        assert!(!s.rank_deficient);
    }
}

/// Two orthogonal rows `x₀ ≥ 1`, `x₁ ≥ 2`: each coordinate is clipped on its own,
/// `λₖ = 2wₖ(xₖ − x₀ₖ)`.
#[test]
fn two_orthogonal_rows_clip_each_coordinate() {
    let w = [3.0, 0.25];
    let p = problem(&w, &[-1.0, 0.5], &[&[1.0, 0.0], &[0.0, 1.0]], &[1.0, 2.0]);
    let s = solve(&p);
    assert_kkt(&p, &s);
    assert_close(&s.x, &[1.0, 2.0], 1e-15);
    assert_eq!(s.active, vec![0, 1]);
    assert_relative_eq!(s.multipliers[0], 2.0 * 3.0 * 2.0, max_relative = 1e-14);
    assert_relative_eq!(s.multipliers[1], 2.0 * 0.25 * 1.5, max_relative = 1e-14);
    assert_eq!(s.iterations, 2);
}

/// A box `|xₖ| ≤ c` (two rows each): the answer is `clamp(x₀, −c, c)`.
#[test]
fn box_clamps_the_target() {
    let (n, c) = (5, 1.5);
    let w = [1.0, 0.1, 7.0, 3.0, 0.02];
    let x0 = [-4.0, 0.2, 1.5, 2.0, -1.4999];
    let mut rows = Vec::new();
    let mut rhs = Vec::new();
    for k in 0..n {
        for sign in [1.0, -1.0] {
            let mut r = vec![0.0; n];
            r[k] = sign;
            rows.extend(r);
            rhs.push(-c);
        }
    }
    let p = QpProblem::new(w.to_vec(), x0.to_vec(), rows, rhs).unwrap();
    let s = solve(&p);
    assert_kkt(&p, &s);
    let expected: Vec<f64> = x0.iter().map(|x| x.clamp(-c, c)).collect();
    assert_close(&s.x, &expected, 1e-15);
    // x₀ ≥ −c (row 0) and −x₃ ≥ −c (row 7) are active; −x₂ ≥ −c (row 5) is tight at
    // x₀ with a zero multiplier and never added.
    assert_eq!(s.active, vec![0, 7]);
    // Not against Clarabel: an interior-point answer is off by ~1e-5 at row 5, tight
    // without a multiplier (no strict complementarity).
}

// ---------------------------------------------------------------- bit for bit

/// A feasible target comes back bit for bit, with no work done.
#[test]
fn feasible_target_is_returned_bit_for_bit() {
    let x0 = [0.1 + 0.2, 1.0 / 3.0, -7.25e-3];
    // Row 0 is tight in floating point exactly as `QpProblem::slack` evaluates it.
    let a0 = [0.7, -1.3, 11.0];
    let b0 = a0.iter().zip(&x0).fold(0.0, |s, (a, x)| s + a * x);
    let p = problem(&[1.0, 2.0, 3.0], &x0, &[&a0, &[1.0, 1.0, 1.0], &[0.0, 0.0, 0.0]], &[b0, -1.0, 0.0]);
    assert_eq!(p.slack(0, &x0), 0.0);
    assert!(p.is_feasible(&x0));
    let s = QpSolver::new().solve(&p, &[0, 1, 99]);
    assert_eq!(s.status, QpStatus::Solved);
    assert_eq!(s.iterations, 0);
    assert!(s.active.is_empty());
    assert!(s.x.iter().zip(&x0).all(|(a, b)| a.to_bits() == b.to_bits()));
    assert!(s.multipliers.iter().all(|&l| l == 0.0));
}

// ---------------------------------------------------------------- degenerate

/// Duplicated rows and scaled copies of a row: one enters the active set, the answer is
/// the single row's, and the tight rows are reported dependent.
#[test]
fn duplicated_and_scaled_rows() {
    let w = [1.0, 4.0];
    let x0 = [0.0, 0.0];
    let a = [1.0, 1.0];
    let single = solve(&problem(&w, &x0, &[&a], &[1.0]));
    let cases: [(&[&[f64]], &[f64]); 3] = [
        (&[&a, &a], &[1.0, 1.0]),
        (&[&a, &[2.0, 2.0], &[0.5, 0.5], &a], &[1.0, 2.0, 0.5, 1.0]),
        (&[&[3.0, 3.0], &a, &[-1.0, 0.0]], &[3.0, 1.0, -10.0]),
    ];
    for (rows, rhs) in cases {
        let p = problem(&w, &x0, rows, rhs);
        let s = solve(&p);
        assert_kkt(&p, &s);
        assert_close(&s.x, &single.x, 1e-15);
        assert_eq!(s.active.len(), 1);
        assert!(s.rank_deficient, "{s:?}");
        assert_matches_clarabel(&p, &s);
    }
    assert!(!single.rank_deficient);
}

/// Three rows through the vertex (1, 1) in the plane, the target beyond it: two are
/// active, the third is tight and dependent.
#[test]
fn vertex_with_more_tight_rows_than_variables() {
    let rows: [&[f64]; 4] = [&[1.0, 0.0], &[0.0, 1.0], &[1.0, 1.0], &[1.0, 2.0]];
    let p = problem(&[1.0, 1.0], &[0.0, -0.5], &rows, &[1.0, 1.0, 2.0, 3.0]);
    let s = solve(&p);
    assert_kkt(&p, &s);
    assert_close(&s.x, &[1.0, 1.0], 1e-15);
    assert_eq!(s.active.len(), 2);
    assert!(s.rank_deficient);
    assert_matches_clarabel(&p, &s);
    // The same with a warm start naming all four rows (dependent ones are skipped).
    let warm = QpSolver::new().solve(&p, &[3, 2, 1, 0]);
    assert_close(&warm.x, &s.x, 1e-14);
}

/// Redundant rows (implied by others, never tight) do not change the answer.
#[test]
fn redundant_rows() {
    let w = [1.0, 2.0, 0.5];
    let x0 = [-1.0, -1.0, 3.0];
    let base: [&[f64]; 2] = [&[1.0, 0.0, 0.0], &[0.0, 1.0, 1.0]];
    let p = problem(&w, &x0, &base, &[0.0, 1.0]);
    let extra: [&[f64]; 4] = [&[1.0, 0.0, 0.0], &[0.0, 1.0, 1.0], &[1.0, 1.0, 1.0], &[2.0, 0.0, 0.0]];
    let q = problem(
        &w,
        &x0,
        &[base[0], base[1], extra[0], extra[1], extra[2], extra[3]],
        &[0.0, 1.0, -1.0, -5.0, 0.5, -3.0],
    );
    let (s, t) = (solve(&p), solve(&q));
    assert_kkt(&p, &s);
    assert_kkt(&q, &t);
    assert_close(&t.x, &s.x, 1e-15);
    assert_eq!(t.active, s.active);
    assert!(!t.rank_deficient);
    assert_matches_clarabel(&q, &t);
}

/// Zero rows: `0 ≥ b` with `b ≤ 0` always holds (and is skipped), with `b > 0` never.
#[test]
fn zero_rows() {
    let z: &[f64] = &[0.0, 0.0];
    let p = problem(&[1.0, 1.0], &[0.0, 0.0], &[z, &[1.0, 0.0], z], &[0.0, 1.0, -3.0]);
    let s = solve(&p);
    assert_kkt(&p, &s);
    assert_close(&s.x, &[1.0, 0.0], 1e-15);
    assert_eq!(s.active, vec![1]);
    assert!(!s.rank_deficient, "zero rows do not count");
    assert_matches_clarabel(&p, &s);
    let p = problem(&[1.0, 1.0], &[0.0, 0.0], &[&[1.0, 0.0], z], &[1.0, 1e-300]);
    let s = solve(&p);
    assert_certificate(&p, &s);
    assert_eq!(s.active, vec![1]);
    // No variables at all.
    let p = QpProblem::new(vec![], vec![], vec![], vec![0.0, -1.0]).unwrap();
    assert_eq!(solve(&p).status, QpStatus::Solved);
    let p = QpProblem::new(vec![], vec![], vec![], vec![0.0, 1.0]).unwrap();
    assert_eq!(solve(&p).status, QpStatus::Infeasible);
}

// ---------------------------------------------------------------- infeasible

/// `x₀ ≥ 1` and `x₀ ≤ 0`: a gap of 1 between opposite half-spaces.
#[test]
fn opposite_half_spaces_with_a_gap() {
    let p = problem(&[1.0, 5.0], &[0.5, 0.0], &[&[1.0, 0.0], &[0.0, 1.0], &[-1.0, 0.0]], &[1.0, -1.0, 0.0]);
    let s = solve(&p);
    assert_certificate(&p, &s);
    assert_eq!(s.active, vec![0, 2]);
    assert_matches_clarabel(&p, &s);
    // Touching half-spaces (no gap) are feasible, with a single point in x₀.
    let p = problem(&[1.0, 5.0], &[0.5, 0.0], &[&[1.0, 0.0], &[-1.0, 0.0]], &[1.0, -1.0]);
    let s = solve(&p);
    assert_kkt(&p, &s);
    assert_close(&s.x, &[1.0, 0.0], 1e-15);
    assert!(s.rank_deficient);
}

// ---------------------------------------------------------------- warm starts

/// A warm start from the answer's own active set takes no step; stale and invalid sets
/// give the same answer.
#[test]
fn warm_start_from_the_answer_takes_no_step() {
    let rows: [&[f64]; 4] = [&[1.0, 2.0, 0.0], &[0.0, 1.0, -1.0], &[1.0, 0.0, 1.0], &[-1.0, -1.0, -1.0]];
    let p = problem(&[1.0, 2.0, 3.0], &[0.0, 0.0, 0.0], &rows, &[1.0, 0.5, 0.7, -10.0]);
    let mut solver = QpSolver::new();
    let cold = solver.solve(&p, &[]);
    assert_kkt(&p, &cold);
    assert!(cold.iterations > 0);
    let warm = solver.solve(&p, &cold.active);
    assert!(warm.warm_started);
    assert_eq!(warm.iterations, 0);
    assert_close(&warm.x, &cold.x, 1e-15);
    for stale in [&[3usize, 3, 3][..], &[7, 100, usize::MAX], &[0, 1, 2, 3], &[3, 0]] {
        let s = solver.solve(&p, stale);
        assert_kkt(&p, &s);
        assert_close(&s.x, &cold.x, 1e-14);
        assert_eq!(s.active, cold.active);
    }
}

/// `resolve` reuses the answer's vectors: no allocation once warmed.
#[test]
fn resolve_reuses_the_answer() {
    let p = problem(&[1.0, 1.0], &[0.0, 0.0], &[&[1.0, 1.0], &[1.0, -1.0]], &[1.0, 0.5]);
    let mut solver = QpSolver::new();
    let mut out = QpSolution::default();
    solver.solve_into(&p, &[], &mut out);
    assert_kkt(&p, &out);
    let ptrs = (out.x.as_ptr(), out.active.as_ptr(), out.multipliers.as_ptr());
    for _ in 0..3 {
        solver.resolve(&p, &mut out);
        assert_kkt(&p, &out);
        assert_eq!(out.iterations, 0);
        assert_eq!(ptrs, (out.x.as_ptr(), out.active.as_ptr(), out.multipliers.as_ptr()));
    }
}

// ---------------------------------------------------------------- residuals

/// The residual's scalings, by hand.
#[test]
fn kkt_residual_scalings() {
    let p = problem(&[1.0], &[0.0], &[&[2.0]], &[2.0]);
    // Exact: x = 1, 2·1·(1 − 0) = 2λ, λ = 1.
    assert_eq!(kkt_residual(&p, &[1.0], &[1.0]).max(), 0.0);
    // Primal: slack −1 over σ = |b| + |a x| + ‖a/√w‖₁‖√w(x − x₀)‖ = 2 + 1 + 2·0.5.
    let r = kkt_residual(&p, &[0.5], &[0.5]);
    assert_eq!(r.primal, 1.0 / 4.0);
    assert_eq!(r.stationarity, 0.0);
    // Stationarity: |2·1 − 2·0.5| = 1 over 2·1 + |2·0.5| = 3; complementarity 0.
    let r = kkt_residual(&p, &[1.0], &[0.5]);
    assert_eq!((r.stationarity, r.complementarity, r.dual), (1.0 / 3.0, 0.0, 0.0));
    // Dual and complementarity: λ = −1 at x = 2 (slack 2, σ = 2 + 4 + 2·2).
    let r = kkt_residual(&p, &[2.0], &[-1.0]);
    assert_eq!(r.dual, 2.0 / (4.0 + 2.0));
    assert_eq!(r.complementarity, 2.0 / (1.0 * 10.0));
}

// ---------------------------------------------------------------- random problems

/// Weights log-uniform in [0.01, 100].
fn weights(n: usize) -> impl Strategy<Value = Vec<f64>> {
    prop::collection::vec((-2.0f64..2.0).prop_map(|e| 10f64.powf(e)), n)
}

/// Entries in [−1, 1].
fn entries(len: usize) -> impl Strategy<Value = Vec<f64>> {
    prop::collection::vec(-1.0f64..1.0, len)
}

/// Slacks at the feasible point: a third of the rows tight there.
fn slacks(m: usize) -> impl Strategy<Value = Vec<f64>> {
    prop::collection::vec(prop_oneof![Just(0.0), 0.0f64..1.0, 0.0f64..1.0], m)
}

/// A feasible problem: `b = A x* − slack` for a point x* in [−1, 1]ⁿ, the target in
/// [−2, 2]ⁿ (n in 1..8, m in 0..16).
fn feasible_problem() -> impl Strategy<Value = QpProblem> {
    (1usize..8, 0usize..16)
        .prop_flat_map(|(n, m)| (weights(n), entries(n), entries(n), entries(m * n), slacks(m)))
        .prop_map(|(w, x0, xs, rows, sl)| {
            let n = w.len();
            let rhs = sl
                .iter()
                .enumerate()
                .map(|(i, s)| rows[i * n..(i + 1) * n].iter().zip(&xs).map(|(a, x)| a * x).sum::<f64>() - s)
                .collect();
            QpProblem::new(w, x0.iter().map(|x| 2.0 * x).collect(), rows, rhs).unwrap()
        })
}

/// A feasible problem, and the same with degenerate extra rows: copies of its rows
/// scaled by 1, 2 or ½ (the same half-space, or a looser one) and zero rows with
/// `b ≤ 0`, so the feasible set and the answer are the same.
fn degenerate_problem() -> impl Strategy<Value = (QpProblem, QpProblem)> {
    let copy =
        (0usize..64, prop_oneof![Just(1.0), Just(2.0), Just(0.5)], prop_oneof![Just(0.0), 0.0f64..0.5]);
    (feasible_problem(), prop::collection::vec(copy, 1..8), 0usize..3).prop_map(|(base, copies, zeros)| {
        let mut p = base.clone();
        let (n, m) = (p.variables(), p.constraints());
        if m > 0 {
            for (src, factor, looser) in copies {
                let src = src % m;
                let row: Vec<f64> = p.row(src).iter().map(|a| factor * a).collect();
                p.rows.extend(row);
                p.rhs.push(factor * p.rhs[src] - looser);
            }
        }
        for z in 0..zeros {
            p.rows.extend(vec![0.0; n]);
            p.rhs.push(-(z as f64));
        }
        (base, p)
    })
}

/// A problem made infeasible by a Farkas certificate: rows `a₁ … a_k` (k in 2..6)
/// with `Σ yᵢaᵢ = 0` for `y > 0` and `Σ yᵢbᵢ = gap > 0`, among random other rows.
fn infeasible_problem() -> impl Strategy<Value = QpProblem> {
    (1usize..6, 2usize..6, 0usize..6)
        .prop_flat_map(|(n, k, extra)| {
            (
                weights(n),
                entries(n),
                entries((k - 1 + extra) * n),
                prop::collection::vec(0.1f64..1.0, k),
                entries(k + extra),
                0.1f64..1.0,
                Just((k, extra)),
            )
        })
        .prop_map(|(w, x0, mut rows, y, mut rhs, gap, (k, extra))| {
            let n = w.len();
            // Row k − 1 closes the certificate: a = −Σᵢ<ₖ₋₁ yᵢaᵢ / y_{k−1}.
            let last: Vec<f64> =
                (0..n).map(|j| -(0..k - 1).map(|i| y[i] * rows[i * n + j]).sum::<f64>() / y[k - 1]).collect();
            let tail = rows.split_off((k - 1) * n);
            rows.extend(last);
            rows.extend(tail);
            let partial: f64 = (0..k - 1).map(|i| y[i] * rhs[i]).sum();
            rhs[k - 1] = (gap - partial) / y[k - 1];
            assert_eq!(rows.len(), (k + extra) * n);
            QpProblem::new(w, x0, rows, rhs).unwrap()
        })
}

/// A feasible target: `b = A x₀ − slack`, and `b = fl(Σⱼ aᵢⱼx₀ⱼ)` (slack exactly 0)
/// where the slack is 0 or rounding made it negative.
fn feasible_target_problem() -> impl Strategy<Value = QpProblem> {
    (1usize..8, 0usize..16)
        .prop_flat_map(|(n, m)| (weights(n), entries(n), entries(m * n), slacks(m)))
        .prop_map(|(w, x0, rows, sl)| {
            let n = w.len();
            let dot = |i: usize| rows[i * n..(i + 1) * n].iter().zip(&x0).fold(0.0, |s, (a, x)| s + a * x);
            let rhs = (0..sl.len()).map(|i| dot(i) - sl[i]).collect();
            let mut p = QpProblem::new(w, x0.clone(), rows.clone(), rhs).unwrap();
            for i in 0..p.constraints() {
                if p.slack(i, &x0) < 0.0 {
                    p.rhs[i] = dot(i);
                }
            }
            p
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(1000))]

    /// Random feasible problems: KKT within 1e-12, and Clarabel's answer.
    #[test]
    fn random_feasible_matches_clarabel(p in feasible_problem()) {
        let s = solve(&p);
        assert_kkt(&p, &s);
        assert_matches_clarabel(&p, &s);
    }

    /// Random problems with duplicated, scaled and zero rows: KKT within 1e-12, the
    /// answer without them (Clarabel's: it stalls on exactly repeated rows), and warm
    /// starts from the answer or from every row give it again.
    #[test]
    fn random_degenerate_rows_change_nothing((base, p) in degenerate_problem()) {
        let mut solver = QpSolver::new();
        let b = solver.solve(&base, &[]);
        assert_kkt(&base, &b);
        assert_matches_clarabel(&base, &b);
        let s = solver.solve(&p, &[]);
        assert_kkt(&p, &s);
        assert_close(&s.x, &b.x, WARM);
        let all: Vec<usize> = (0..p.constraints()).rev().collect();
        for warm in [&s.active, &all] {
            let t = solver.solve(&p, warm);
            assert_kkt(&p, &t);
            assert_close(&t.x, &s.x, WARM);
        }
    }

    /// Random infeasible problems: `Infeasible` with a valid certificate, as Clarabel.
    #[test]
    fn random_infeasible_matches_clarabel(p in infeasible_problem()) {
        let s = solve(&p);
        assert_certificate(&p, &s);
        assert_matches_clarabel(&p, &s);
    }

    /// Targets inside the feasible set come back unchanged, bit for bit.
    #[test]
    fn random_feasible_target_bit_for_bit(p in feasible_target_problem()) {
        prop_assert!(p.is_feasible(&p.target));
        let s = QpSolver::new().solve(&p, &[0, 1, 2]);
        prop_assert_eq!(s.status, QpStatus::Solved);
        prop_assert_eq!(s.iterations, 0);
        prop_assert!(s.active.is_empty());
        prop_assert!(s.x.iter().zip(&p.target).all(|(a, b)| a.to_bits() == b.to_bits()));
    }

    /// Warm starts (the cold answer's set, a shuffled superset, stale and out-of-range
    /// indices) give the cold answer up to rounding.
    #[test]
    fn random_warm_equals_cold(
        p in feasible_problem(),
        stale in prop::collection::vec(0usize..20, 0..6),
        perturbation in entries(16),
    ) {
        let mut solver = QpSolver::new();
        let cold = solver.solve(&p, &[]);
        assert_kkt(&p, &cold);
        let warm = solver.solve(&p, &cold.active);
        assert_kkt(&p, &warm);
        assert_close(&warm.x, &cold.x, WARM);
        let strict = cold.active.iter().all(|&i| cold.multipliers[i] > 1e-9);
        if !cold.active.is_empty() && !cold.rank_deficient && strict {
            prop_assert!(warm.warm_started && warm.iterations == 0, "{:?}", warm);
        }
        let stale_answer = solver.solve(&p, &stale);
        assert_kkt(&p, &stale_answer);
        assert_close(&stale_answer.x, &cold.x, WARM);
        // The previous answer's set, after the right-hand side moved (a filter's next step).
        let mut moved = p.clone();
        for (b, d) in moved.rhs.iter_mut().zip(&perturbation) {
            *b += 0.05 * d;
        }
        let next_cold = solver.solve(&moved, &[]);
        let next_warm = solver.solve(&moved, &cold.active);
        prop_assert_eq!(next_cold.status, next_warm.status);
        if next_cold.status == QpStatus::Solved {
            assert_kkt(&moved, &next_warm);
            assert_close(&next_warm.x, &next_cold.x, WARM);
        }
    }
}

/// A larger problem (n = 120, m = 900, a random feasible set, many active rows):
/// KKT within 1e-12, warm equals cold, and the warm start from the answer is free.
#[test]
fn larger_problem_is_exact() {
    let (n, m) = (120, 900);
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut uniform = || {
        // xorshift64*: reproducible and dependency-free.
        state ^= state >> 12;
        state ^= state << 25;
        state ^= state >> 27;
        (state.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    let w: Vec<f64> = (0..n).map(|_| 10f64.powf(2.0 * uniform())).collect();
    let x0: Vec<f64> = (0..n).map(|_| 3.0 * uniform()).collect();
    let xs: Vec<f64> = (0..n).map(|_| uniform()).collect();
    let rows: Vec<f64> = (0..m * n).map(|_| uniform()).collect();
    let rhs: Vec<f64> = (0..m)
        .map(|i| rows[i * n..(i + 1) * n].iter().zip(&xs).map(|(a, x)| a * x).sum::<f64>() - uniform().abs())
        .collect();
    let p = QpProblem::new(w, x0, rows, rhs).unwrap();
    let mut solver = QpSolver::new();
    let start = std::time::Instant::now();
    let cold = solver.solve(&p, &[]);
    let elapsed = start.elapsed();
    assert_kkt(&p, &cold);
    eprintln!(
        "n = {n}, m = {m}: {} active, {} iterations, {elapsed:?}, {:?}",
        cold.active.len(),
        cold.iterations,
        kkt_residual(&p, &cold.x, &cold.multipliers)
    );
    let warm = solver.solve(&p, &cold.active);
    assert_close(&warm.x, &cold.x, WARM);
    assert_eq!(warm.iterations, 0);
}
