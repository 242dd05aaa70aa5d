//! U's polytopic Lyapunov LMIs (docs/theory.md section 8) solved exactly — every
//! 4×4 block a true PSD constraint — by the barrier method of [`super::lmi`]:
//!
//! - the *slack* at α: `t*(α) = max t` subject to `P ⪰ 0`, `tr P = 1` and
//!   `−(AⱼᵀP + PAⱼ + 2αP) ⪰ t I` at every vertex j. An α is feasible exactly when
//!   `t*(α) > 0`; t* decreases in α, and by the envelope theorem its slope is
//!   `−2 Σⱼ ⟨Zⱼ, P⟩` with the vertex blocks' dual matrices Zⱼ;
//! - the largest α: a safeguarded Newton iteration on `t*(α) = 0` inside
//!   `[lo, cap]`, where every feasible P raises lo to what it shows exactly (its
//!   generalised eigenvalues, [`super::local_rate::alpha_of`]);
//! - constraint generation: the LMIs of a few vertices first (a relaxation), then the
//!   vertices P does worst at join, until P shows at every vertex what the subset
//!   allowed;
//! - the ultimate bound's P, per component k: minimise `λmax(EᵀPE)` subject to
//!   `(P⁻¹)_kk ≤ 1` and the vertex LMIs at the given α.
//!
//! The answers are candidates: the caller re-checks P in interval arithmetic.

use nalgebra::Matrix4;

use super::lmi::{Centred, Lmi};
use super::local_rate::{alpha_of, input_gain, lmi_value, pidx, vertex_rates};

/// Newton iterations on `t*(α) = 0` at most.
const MAX_ROOT_STEPS: usize = 40;
/// Relative width of `[lo, hi]`, or relative Newton step, at which the root is found
/// (U certifies 1e-4 below what P shows, so this is ample).
const ROOT_REL: f64 = 1e-6;
/// Rounds of constraint generation at most.
const MAX_ROUNDS: usize = 12;
/// Vertices added per round (and in the first set).
const ADD_PER_ROUND: usize = 10;

/// The symmetric unit matrix of variable k: 1 at `(i, j)` and `(j, i)`.
fn unit(k: usize) -> Matrix4<f64> {
    Matrix4::from_fn(|i, j| if pidx(i, j) == k { 1.0 } else { 0.0 })
}

fn row_major(m: &Matrix4<f64>) -> Vec<f64> {
    m.transpose().as_slice().to_vec()
}

/// `x = (P in `pidx` order, extra)`.
fn x_of(p: &Matrix4<f64>, extra: f64) -> Vec<f64> {
    let mut x = vec![0.0; 11];
    for i in 0..4 {
        for j in i..4 {
            x[pidx(i, j)] = 0.5 * (p[(i, j)] + p[(j, i)]);
        }
    }
    x[10] = extra;
    x
}

fn p_of(x: &[f64]) -> Matrix4<f64> {
    Matrix4::from_fn(|i, j| x[pidx(i, j)])
}

/// The slack problem's P with `tr P = 1`: `P = E₃₃ + Σ_{k<9} y_k D_k`, where the
/// first nine entries of `pidx` order are free and `P₃₃ = 1 − P₀₀ − P₁₁ − P₂₂`.
/// (With `tr P ≤ 1` instead, P = 0 would give the slack 0 at every infeasible α.)
struct TraceOne {
    /// `D_k`, k < 9.
    dirs: Vec<Matrix4<f64>>,
}

impl TraceOne {
    fn new() -> Self {
        let last = unit(pidx(3, 3));
        let dirs = (0..9).map(|k| if unit(k).trace() != 0.0 { unit(k) - last } else { unit(k) }).collect();
        TraceOne { dirs }
    }

    /// y (nine free entries, then t) from P (scaled to trace 1 by the caller).
    fn y_of(p: &Matrix4<f64>, t: f64) -> Vec<f64> {
        let mut y = x_of(p, 0.0);
        y.truncate(9);
        y.push(t);
        y
    }

    fn p_of(y: &[f64]) -> Matrix4<f64> {
        let mut p = unit(pidx(3, 3));
        for i in 0..4 {
            for j in i..4 {
                let k = pidx(i, j);
                if k < 9 {
                    p[(i, j)] = y[k];
                    p[(j, i)] = y[k];
                }
            }
        }
        p[(3, 3)] = 1.0 - y[0] - y[pidx(1, 1)] - y[pidx(2, 2)];
        p
    }
}

/// The smallest eigenvalue of every vertex LMI at (P, α).
fn smallest_lmi_eigenvalue(verts: &[Matrix4<f64>], p: &Matrix4<f64>, alpha: f64) -> f64 {
    verts
        .iter()
        .map(|a| lmi_value(a, p, alpha).symmetric_part().symmetric_eigenvalues().min())
        .fold(f64::INFINITY, f64::min)
}

/// Adds `−(AⱼᵀP + PAⱼ + 2αP) + c·T ⪰ 0` for every vertex, with
/// `P = P₀ + Σ_k x_k D_k` over the directions `dirs` and one last variable c whose
/// matrix is `T` (−I for the slack t, 0 for a variable that does not enter).
fn add_vertex_blocks(
    lmi: &mut Lmi,
    verts: &[Matrix4<f64>],
    alpha: f64,
    p0: &Matrix4<f64>,
    dirs: &[Matrix4<f64>],
    last: Matrix4<f64>,
) {
    for a in verts {
        lmi.add_block(4, row_major(&lmi_value(a, p0, alpha)), |k| match dirs.get(k) {
            Some(d) => row_major(&lmi_value(a, d, alpha)),
            None => row_major(&last),
        });
    }
}

/// The slack problem at α (variables: P's nine free entries and t).
fn slack_problem(verts: &[Matrix4<f64>], alpha: f64, tr: &TraceOne) -> Lmi {
    let mut lmi = Lmi::new(10);
    let last = unit(pidx(3, 3));
    lmi.add_block(4, row_major(&last), |k| if k < 9 { row_major(&tr.dirs[k]) } else { vec![0.0; 16] });
    add_vertex_blocks(&mut lmi, verts, alpha, &last, &tr.dirs, -Matrix4::identity());
    lmi
}

/// The slack at α from the start `p` (any P ≻ 0): `(t, P, dt/dα)` at the centred
/// point that fixes t's sign, or `None` when the barrier method fails.
fn slack(verts: &[Matrix4<f64>], alpha: f64, p: &Matrix4<f64>) -> Option<(f64, Matrix4<f64>, f64)> {
    let tr = TraceOne::new();
    let lmi = slack_problem(verts, alpha, &tr);
    let p = p.symmetric_part() / p.trace();
    let lowest = smallest_lmi_eigenvalue(verts, &p, alpha);
    let scale =
        verts.iter().map(|a| lmi_value(a, &p, 0.0).abs().max()).fold(0.0, f64::max).max(f64::MIN_POSITIVE);
    let t0 = lowest - 0.1 * (lowest.abs() + scale);
    let mut c = vec![0.0; 10];
    c[9] = -1.0;
    // Until t's sign is sure (t* lies in [t, t + gap]) and its value known to 5 %, or
    // as far as the rounding of the blocks allows.
    let floor = 1e-13 * scale;
    let done = |pt: &Centred| {
        let t = pt.x[9];
        (t > 0.0 || t + pt.gap < 0.0) && pt.gap <= 0.05 * t.abs() || pt.gap <= floor
    };
    let pt = lmi.minimise(&c, TraceOne::y_of(&p, t0), None, floor, done).ok()?;
    let t = pt.x[9];
    let p = TraceOne::p_of(&pt.x);
    let z = lmi.duals(&pt);
    // Block 0 is P ⪰ 0; the vertex blocks follow.
    let slope: f64 = -2.0
        * z[1..]
            .iter()
            .map(|zj| {
                (0..4)
                    .flat_map(|i| (0..4).map(move |j| (i, j)))
                    .map(|(i, j)| zj[i * 4 + j] * p[(i, j)])
                    .sum::<f64>()
            })
            .sum::<f64>();
    Some((t, p, slope))
}

/// The largest α at most `cap` the exact LMIs admit, and a P showing it (in floats):
/// `None` when no α > 0 was found or the barrier method failed at every step.
///
/// By constraint generation: the LMIs of a few vertices are solved (a relaxation, so
/// its α is at least the answer), then P is measured at every vertex; the vertices it
/// does worst at join the set until they agree. Only the α that P shows at every
/// vertex is ever returned.
pub(crate) fn largest_rate(verts: &[Matrix4<f64>], cap: f64) -> Option<(f64, Matrix4<f64>)> {
    let mut start = Matrix4::identity();
    let mut best: Option<(f64, Matrix4<f64>)> = None;
    let mut hi = cap;
    let first = start;
    generate(verts, &first, |subset| {
        let (relaxed, p) = largest_rate_of(subset, hi, &start)?;
        // More vertices can only lower the relaxation's rate.
        hi = hi.min(relaxed * (1.0 + ROOT_REL));
        let rates = vertex_rates(&p, verts);
        let shown = rates.iter().copied().fold(f64::INFINITY, f64::min).min(cap);
        if best.as_ref().is_none_or(|(a, _)| shown > *a) {
            best = Some((shown, p));
        }
        start = p;
        // Agreed, or the vertices below the relaxation's rate join.
        Some((shown < relaxed * (1.0 - ROOT_REL)).then_some((rates, relaxed * (1.0 - ROOT_REL))))
    });
    best.filter(|(a, _)| *a > 0.0)
}

/// Constraint generation: `solve` gets the active vertices, the worst of `start` first;
/// it returns `None` to stop, `Some(None)` when its answer holds at every vertex, or
/// `Some(Some((rates, below)))`, the answer's rate at every vertex, whose worst below
/// `below` among the inactive ones then join. Whether the last answer held: true when
/// it agreed or no inactive vertex is below, false when `solve` stopped or after
/// [`MAX_ROUNDS`].
fn generate(
    verts: &[Matrix4<f64>],
    start: &Matrix4<f64>,
    mut solve: impl FnMut(&[Matrix4<f64>]) -> Option<Option<(Vec<f64>, f64)>>,
) -> bool {
    let mut active: Vec<usize> = Vec::new();
    add_worst(&mut active, &vertex_rates(start, verts), f64::INFINITY);
    for _ in 0..MAX_ROUNDS {
        let subset: Vec<Matrix4<f64>> = active.iter().map(|&j| verts[j]).collect();
        match solve(&subset) {
            None => return false,
            Some(None) => return true,
            Some(Some((rates, below))) => {
                if !add_worst(&mut active, &rates, below) {
                    return true;
                }
            }
        }
    }
    false
}

/// Adds to `active` up to [`ADD_PER_ROUND`] vertices, the worst first, whose rate is
/// below `below` (all vertices count when `below` is infinite); whether any was added.
fn add_worst(active: &mut Vec<usize>, rates: &[f64], below: f64) -> bool {
    let mut order: Vec<usize> =
        (0..rates.len()).filter(|j| !active.contains(j) && rates[*j] < below).collect();
    order.sort_by(|a, b| rates[*a].total_cmp(&rates[*b]));
    order.truncate(ADD_PER_ROUND);
    let added = !order.is_empty();
    active.extend(order);
    added
}

/// [`largest_rate`] on the given vertices only, all of them in every LMI.
fn largest_rate_of(verts: &[Matrix4<f64>], cap: f64, start: &Matrix4<f64>) -> Option<(f64, Matrix4<f64>)> {
    largest_root(cap, ROOT_REL, *start, |p| alpha_of(p, verts).min(cap), |alpha, p| slack(verts, alpha, p))
}

/// The largest α in `(0, cap]` with `t*(α) > 0`, by a safeguarded Newton iteration on
/// `t*(α) = 0` inside a bracket `[lo, hi]`, to the relative precision `rel`:
/// `slack(α, start)` gives `(t*(α), P, dt*/dα)`
/// from the start P (`None` when its solver failed), and `shown(P)` the α a P shows
/// exactly, at most `cap`. Every feasible P raises lo to what it shows; the answer is
/// the best P found and what it shows (`None` when no α > 0 was found).
pub(crate) fn largest_root<P: Clone>(
    cap: f64,
    rel: f64,
    start: P,
    shown: impl Fn(&P) -> f64,
    mut slack: impl FnMut(f64, &P) -> Option<(f64, P, f64)>,
) -> Option<(f64, P)> {
    let (mut lo, mut hi) = (0.0f64, cap);
    let mut best: Option<(f64, P)> = None;
    let a0 = shown(&start);
    if a0 > 0.0 {
        lo = a0;
        best = Some((a0, start.clone()));
    }
    let mut start = start;
    // The slack at the ends of the bracket, once known, for the secant.
    let (mut t_lo, mut t_hi): (Option<f64>, Option<f64>) = (None, None);
    let mut alpha = if lo > 0.0 { 0.5 * (lo + hi) } else { 0.5 * hi };
    for _ in 0..MAX_ROOT_STEPS {
        let Some((t, p, slope)) = slack(alpha, &start) else {
            // No answer at α: look lower (only ever costs rate).
            hi = alpha;
            t_hi = None;
            alpha = 0.5 * (lo + hi);
            if hi - lo <= rel * hi {
                break;
            }
            continue;
        };
        if t > 0.0 {
            let a = shown(&p);
            if best.as_ref().is_none_or(|(b, _)| a > *b) {
                best = Some((a, p.clone()));
            }
            if a > alpha {
                (lo, t_lo) = (a, None);
            } else if alpha > lo {
                (lo, t_lo) = (alpha, Some(t));
            }
            start = p;
        } else if alpha < hi {
            (hi, t_hi) = (alpha, Some(t));
        }
        let newton = alpha - t / slope;
        let step_small = (newton - alpha).abs() <= rel * alpha.abs();
        if hi - lo <= rel * hi || (t > 0.0 && step_small) {
            break;
        }
        alpha = if newton.is_finite() && newton > lo && newton < hi {
            newton
        } else if let (Some(a), Some(b)) = (t_lo, t_hi) {
            // The secant through the bracket's ends, kept off them.
            let x = lo + (hi - lo) * a / (a - b);
            x.clamp(lo + 0.05 * (hi - lo), hi - 0.05 * (hi - lo))
        } else if t <= 0.0 {
            // From the infeasible side Newton points at or below lo: the root is near lo.
            lo + 0.1 * (hi - lo)
        } else {
            0.5 * (lo + hi)
        };
    }
    best.filter(|(a, _)| *a > 0.0)
}

/// The P of the ultimate bound's component k: minimise `λmax(EᵀPE)` (E selects x_e
/// and θ_e) subject to `(P⁻¹)_kk ≤ 1` (the Schur complement
/// `[[P, e_k], [e_kᵀ, 1]] ⪰ 0`) and the vertex LMIs at α, from `p0`, which satisfies
/// them strictly at some rate above α. The bound `sqrt(λmax(EᵀPE) (P⁻¹)_kk)/α` does not
/// change when P is scaled, so this P minimises component k of the bound exactly.
/// Returns candidate P from the most accurate back, for the caller's re-check.
///
/// By constraint generation as in [`largest_rate`]: a P of the subset's problem is
/// kept only if every vertex shows a rate above α.
pub(crate) fn input_gain_p(
    verts: &[Matrix4<f64>],
    alpha: f64,
    p0: &Matrix4<f64>,
    k: usize,
) -> Vec<Matrix4<f64>> {
    let mut points = Vec::new();
    let held = generate(verts, p0, |subset| {
        points = input_gain_p_of(subset, alpha, p0, k);
        let rates = vertex_rates(points.first()?, verts);
        // Strictly above α at every vertex, or the worst vertices join the set.
        Some(Some((rates, alpha * (1.0 + 1e-6))))
    });
    if held {
        points
    } else {
        Vec::new()
    }
}

/// [`input_gain_p`] on the given vertices only.
fn input_gain_p_of(verts: &[Matrix4<f64>], alpha: f64, p0: &Matrix4<f64>, k: usize) -> Vec<Matrix4<f64>> {
    let Some(inv) = p0.symmetric_part().try_inverse() else { return Vec::new() };
    if inv[(k, k)].is_nan() || inv[(k, k)] <= 0.0 {
        return Vec::new();
    }
    // Scaled so that (P⁻¹)_kk = 1/2: strictly inside the Schur block.
    let p = p0.symmetric_part() * (2.0 * inv[(k, k)]);
    let units: Vec<Matrix4<f64>> = (0..10).map(unit).collect();
    let mut lmi = Lmi::new(11);
    // [[P, e_k], [e_kᵀ, 1]] ⪰ 0, 5×5 row-major.
    let mut schur0 = vec![0.0; 25];
    schur0[k * 5 + 4] = 1.0;
    schur0[4 * 5 + k] = 1.0;
    schur0[24] = 1.0;
    lmi.add_block(5, schur0, |v| {
        let mut g = vec![0.0; 25];
        if v < 10 {
            for i in 0..4 {
                for j in 0..4 {
                    g[i * 5 + j] = units[v][(i, j)];
                }
            }
        }
        g
    });
    // τ I − EᵀPE ⪰ 0 with EᵀPE = [[P00, P02], [P02, P22]].
    lmi.add_block(2, vec![0.0; 4], |v| {
        if v == 10 {
            vec![1.0, 0.0, 0.0, 1.0]
        } else {
            let u = &units[v];
            vec![-u[(0, 0)], -u[(0, 2)], -u[(2, 0)], -u[(2, 2)]]
        }
    });
    add_vertex_blocks(&mut lmi, verts, alpha, &Matrix4::zeros(), &units, Matrix4::zeros());
    let tau0 = 2.0 * input_gain(&p) + 1.0;
    let mut c = vec![0.0; 11];
    c[10] = 1.0;
    let mut points: Vec<Matrix4<f64>> = Vec::new();
    let gap = 1e-5 * input_gain(&p);
    let res = lmi.minimise(&c, x_of(&p, tau0), None, gap, |pt| {
        points.push(p_of(&pt.x));
        false
    });
    if let Ok(pt) = res {
        points.push(p_of(&pt.x));
    }
    points.reverse();
    points.dedup();
    points.truncate(4);
    points
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::certificates::local_rate::scenario1;

    fn vertices(k1: f64, k2: f64, eps: f64) -> (Vec<Matrix4<f64>>, f64) {
        let lin = scenario1(k1, k2, eps);
        (lin.vertex_matrices(), lin.eigenvalue_cap())
    }

    #[test]
    fn the_printed_gains_reach_the_closed_form_cap() {
        // docs/theory.md section 8 U: the exact SDP sits at the cap 0.000892868531629.
        let (verts, cap) = vertices(150.0, 70.0, 0.12);
        let (alpha, p) = largest_rate(&verts, cap).unwrap();
        assert!(alpha <= cap && alpha >= cap * (1.0 - 1e-5), "{alpha} vs {cap}");
        assert_eq!(alpha, alpha_of(&p, &verts).min(cap));
    }

    /// The second formulation: every vertex in every LMI from the start, against the
    /// constraint generation of `largest_rate`.
    #[test]
    fn constraint_generation_agrees_with_all_vertices_at_once() {
        for (k1, k2, eps) in [(2.0, 1.0, 0.5), (150.0, 70.0, 0.12), (0.5, 3.0, 0.05)] {
            let (verts, cap) = vertices(k1, k2, eps);
            let (fast, p) = largest_rate(&verts, cap).unwrap();
            let (all, _) = largest_rate_of(&verts, cap, &Matrix4::identity()).unwrap();
            assert!((fast - all).abs() <= 1e-5 * all, "({k1}, {k2}, {eps}): {fast} vs {all}");
            assert!(vertex_rates(&p, &verts).iter().all(|r| *r >= fast));
        }
    }

    #[test]
    fn the_input_gain_p_keeps_every_vertex_and_lowers_the_gain() {
        let (verts, cap) = vertices(2.0, 1.0, 0.5);
        let (alpha, p) = largest_rate(&verts, cap).unwrap();
        let gain = |p: &Matrix4<f64>| {
            let lmin = p.symmetric_part().symmetric_eigenvalues().min();
            let q = p / lmin;
            nalgebra::Matrix2::new(q[(0, 0)], q[(0, 2)], q[(2, 0)], q[(2, 2)]).symmetric_eigenvalues().max()
        };
        for k in 0..4 {
            let found = input_gain_p(&verts, 0.9 * alpha, &p, k);
            let best = found.first().expect("a P");
            assert!(vertex_rates(best, &verts).iter().all(|r| *r > 0.9 * alpha));
            assert!(best.try_inverse().unwrap()[(k, k)] <= 1.0 + 1e-9);
            assert!(gain(best) < 0.5 * gain(&p), "{k}: {} vs {}", gain(best), gain(&p));
        }
    }
}
