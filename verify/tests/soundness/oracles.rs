//! Independent attempts to falsify what `verify` proved. Each oracle uses only the
//! file's meaning (the compiled paths and ω₀ evaluated in f64, the closed-loop vector
//! field integrated by our own [`super::ode`]) and the numbers in the report; none
//! uses the verifier's bounds, enclosures or solvers.

use formation_core::closed_loop::{ClosedLoop, ROBOT_STATES};
use formation_core::dynamic_loop::{DynamicLoop, DYNAMIC_ROBOT_STATES};
use formation_core::path::Path;
use formation_core::safety::filter::SafetyFilter;
use formation_core::safety::{FilteredLoop, Obstacle, SafetySpec};
use formation_core::{Pose, SimulationSettings};
use formation_verify::{Problem, Report};
use nalgebra::{DMatrix, Matrix4, Vector2};

use super::gen::Rng;
use super::ids;
use super::ode;

/// A proved claim (or a certified number) shown false.
#[derive(Clone, Debug)]
pub struct Falsified {
    pub claim: &'static str,
    /// What was bounded, e.g. `r1 |y_e|` or `eps1`.
    pub what: String,
    pub bound: f64,
    pub value: f64,
    /// Where: `s = …`, `t = … from start …`.
    pub at: String,
}

impl std::fmt::Display for Falsified {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}: {} bound {:.6e}, falsifying value {:.6e} at {}",
            self.claim, self.what, self.bound, self.value, self.at
        )
    }
}

/// How hard the oracles try.
#[derive(Clone, Copy, Debug)]
pub struct Effort {
    /// Samples of s (paths) and of t (ω₀) before the local searches.
    pub s_samples: usize,
    pub t_samples: usize,
    /// Random starts per start box, besides the file's start.
    pub box_starts: usize,
    /// Integrator tolerances.
    pub rtol: f64,
    pub atol: f64,
    /// Attempted integration steps per run (a stiff file gives up, never falsifies).
    pub max_steps: u64,
}

impl Effort {
    pub const FAST: Effort = Effort {
        s_samples: 3000,
        t_samples: 40_000,
        box_starts: 2,
        rtol: 1e-9,
        atol: 1e-11,
        max_steps: 40_000,
    };
    pub const LONG: Effort = Effort {
        s_samples: 20_000,
        t_samples: 200_000,
        box_starts: 6,
        rtol: 1e-9,
        atol: 1e-11,
        max_steps: 300_000,
    };
}

/// Golden-section search for a minimum of `f` on `[a, b]`.
fn golden(f: &dyn Fn(f64) -> f64, mut a: f64, mut b: f64) -> (f64, f64) {
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let mut c = b - g * (b - a);
    let mut d = a + g * (b - a);
    let (mut fc, mut fd) = (f(c), f(d));
    for _ in 0..80 {
        if b - a <= 1e-15 * (1.0 + a.abs()) || b.is_nan() || a.is_nan() {
            break;
        }
        if fc < fd {
            b = d;
            d = c;
            fd = fc;
            c = b - g * (b - a);
            fc = f(c);
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + g * (b - a);
            fd = f(d);
        }
    }
    if fc < fd {
        (c, fc)
    } else {
        (d, fd)
    }
}

/// The minimum of `f` over `[lo, hi]`: `n` samples, the `extra` points, then a
/// golden-section search in the bracket of every sampled local minimum (the 200
/// lowest). Non-finite values are skipped (a pole is not a small value).
pub fn dense_min(f: &dyn Fn(f64) -> f64, (lo, hi): (f64, f64), n: usize, extra: &[f64]) -> (f64, f64) {
    let h = (hi - lo) / n as f64;
    let xs: Vec<f64> = (0..=n).map(|k| if k == n { hi } else { lo + h * k as f64 }).collect();
    let fs: Vec<f64> = xs.iter().map(|&x| f(x)).collect();
    let mut best = (f64::NAN, f64::INFINITY);
    let mut take = |x: f64, v: f64| {
        if v.is_finite() && v < best.1 {
            best = (x, v);
        }
    };
    for (&x, &v) in xs.iter().zip(&fs) {
        take(x, v);
    }
    let mut brackets: Vec<(f64, usize)> = (0..=n)
        .filter(|&k| {
            let v = fs[k];
            v.is_finite()
                && (k == 0 || fs[k - 1] >= v || fs[k - 1].is_nan())
                && (k == n || fs[k + 1] >= v || fs[k + 1].is_nan())
        })
        .map(|k| (fs[k], k))
        .collect();
    brackets.sort_by(|a, b| a.0.total_cmp(&b.0));
    for &(_, k) in brackets.iter().take(200) {
        let a = xs[k.saturating_sub(1)];
        let b = xs[(k + 1).min(n)];
        let (x, v) = golden(f, a, b);
        take(x, v);
    }
    for &e in extra {
        for d in [0.0, -1e-9, 1e-9, -1e-6, 1e-6, -1e-3, 1e-3] {
            let x = e + d * (1.0 + e.abs());
            if (lo..=hi).contains(&x) {
                take(x, f(x));
                let (x2, v2) = golden(f, (x - h).max(lo), (x + h).min(hi));
                take(x2, v2);
            }
        }
    }
    best
}

fn derivs(p: &dyn Path, s: f64) -> [Vector2<f64>; 3] {
    let mut out = [Vector2::zeros(); 3];
    p.eval_into(s, &mut out);
    out
}

/// |ξ'(s)|² confirmed by a finite difference of ξ itself (one-sided on each side): the
/// smallest of the analytic value and the one-sided difference quotients, so that a
/// wrong symbolic derivative cannot hide a small speed, and an analytic value below ε₁
/// is only trusted where a difference quotient agrees.
fn speed2_confirmed(p: &dyn Path, s: f64) -> (f64, f64) {
    let d = derivs(p, s);
    let analytic = d[1].norm_squared();
    let h = 1e-6 * (1.0 + s.abs());
    let x0 = derivs(p, s)[0];
    let fd = |sign: f64| ((derivs(p, s + sign * h)[0] - x0) / h).norm_squared();
    (analytic, fd(1.0).min(fd(-1.0)))
}

/// assumption1.regular proved with ε₁: |ξᵢ'|² ≥ ε₁ on s_range for every robot.
pub fn regularity(p: &Problem, r: &Report, hints: &[f64], e: Effort, out: &mut Vec<Falsified>) {
    let Some(c) = ids::proved(r, ids::REGULAR) else { return };
    let Some(eps1) = ids::eps1(c) else { return };
    let range = (r.s_range[0], r.s_range[1]);
    for robot in &p.formation().robots {
        let path = robot.path.as_ref();
        let f = |s: f64| derivs(path, s)[1].norm_squared();
        let (s, m) = dense_min(&f, range, e.s_samples, hints);
        let scale = f(range.0).abs().max(f(range.1).abs()).max(eps1);
        let tol = 1e-9 * scale + 1e-300;
        if m < eps1 - tol {
            let (_, fd) = speed2_confirmed(path, s);
            // A difference quotient on one side must agree to within its own error.
            if fd < eps1 - tol || fd < 1.01 * m + 1e-6 * scale.sqrt() {
                out.push(Falsified {
                    claim: ids::REGULAR,
                    what: format!("{} min |ξ'|² (ε₁)", robot.name),
                    bound: eps1,
                    value: m,
                    at: format!("s = {s:.17} (one-sided difference quotient {fd:.6e})"),
                });
            }
        }
    }
}

/// eq21.gain_condition proved with ε₂: ω₀(t)(1 − κ1)(1 − κ3) − ε_ω ≥ ε₂ on [0, t_end].
pub fn gain21(p: &Problem, r: &Report, hints: &[f64], e: Effort, out: &mut Vec<Falsified>) {
    let Some(c) = ids::proved(r, ids::GAIN21) else { return };
    let Some(eps2) = ids::eps2(c) else { return };
    let s = &p.formation().sync;
    let w = s.omega0.clone();
    let k = (1.0 - s.kappa1) * (1.0 - s.kappa3);
    let g = |t: f64| w.value(t) * k - s.eps_omega;
    let (t, m) = dense_min(&g, (r.t_range[0], r.t_range[1]), e.t_samples, hints);
    let tol = 1e-9 * (eps2.abs() + s.eps_omega + w.value(t).abs());
    if m < eps2 - tol {
        out.push(Falsified {
            claim: ids::GAIN21,
            what: "min ω₀(t)(1−κ1)(1−κ3) − ε_ω (ε₂)".into(),
            bound: eps2,
            value: m,
            at: format!("t = {t:.17}, ω₀(t) = {:.6e}", w.value(t)),
        });
    }
}

/// formation.sanity proved: starts distinct; desired positions at equal s at least the
/// safety radius apart (and not closer than the certified lower distance).
pub fn sanity(p: &Problem, r: &Report, hints: &[f64], e: Effort, out: &mut Vec<Falsified>) {
    let Some(c) = ids::proved(r, ids::SANITY) else { return };
    let robots = &p.formation().robots;
    for i in 0..robots.len() {
        for j in i + 1..robots.len() {
            let (a, b) = (robots[i].start, robots[j].start);
            let d = ((a.x - b.x).powi(2) + (a.y - b.y).powi(2)).sqrt();
            if d == 0.0 {
                out.push(Falsified {
                    claim: ids::SANITY,
                    what: format!("start distance {}–{}", robots[i].name, robots[j].name),
                    bound: 0.0,
                    value: d,
                    at: "t = 0".into(),
                });
            }
        }
    }
    let radius = p.formation().safety_radius;
    let lower = ids::sanity_distance_lower(c);
    let Some(bound) = [radius, lower].into_iter().flatten().reduce(f64::max) else { return };
    let range = (r.s_range[0], r.s_range[1]);
    for i in 0..robots.len() {
        for j in i + 1..robots.len() {
            let (pi, pj) = (robots[i].path.as_ref(), robots[j].path.as_ref());
            let f = |s: f64| (derivs(pi, s)[0] - derivs(pj, s)[0]).norm();
            let (s, m) = dense_min(&f, range, e.s_samples, hints);
            let tol = 1e-9 * (1.0 + bound);
            for (what, b) in [("safety radius", radius), ("certified distance_lower", lower)] {
                if let Some(b) = b {
                    if m < b - tol {
                        out.push(Falsified {
                            claim: ids::SANITY,
                            what: format!("{}–{} desired distance ({what})", robots[i].name, robots[j].name),
                            bound: b,
                            value: m,
                            at: format!("s = {s:.17}"),
                        });
                    }
                }
            }
        }
    }
}

fn wrap(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut w = a - two_pi * (a / two_pi).round();
    if w <= -std::f64::consts::PI {
        w += two_pi;
    }
    if w > std::f64::consts::PI {
        w -= two_pi;
    }
    w
}

/// The tracking errors (7) of a pose against the path at s, computed here.
fn errors(path: &dyn Path, (x, y, th): (f64, f64, f64), s: f64) -> (f64, f64, f64) {
    let d = derivs(path, s);
    let (dx, dy) = (x - d[0].x, y - d[0].y);
    let (sn, cs) = th.sin_cos();
    let theta_d = d[1].y.atan2(d[1].x);
    (cs * dx + sn * dy, -sn * dx + cs * dy, wrap(th - theta_d))
}

/// Per robot: (v, ω) (dynamic: α), ν_e and τ at the visited state.
type Inputs<'a> = dyn Fn(usize) -> ((f64, f64), (f64, f64), (f64, f64)) + 'a;

/// One observed quantity against its bound, keeping the worst excess.
struct Watch {
    claim: &'static str,
    what: String,
    bound: f64,
    /// Gain from the state error to this quantity (for the integration tolerance).
    gain: f64,
    worst: Option<(f64, f64)>,
}

/// The initial states to try: the file's start, then random starts in each start box
/// (the other robots at their own start, or in their boxes too).
/// A labelled initial pose of every robot.
type Start = (String, Vec<(f64, f64, f64)>);

fn starts(p: &Problem, n: usize, seed: u64) -> Vec<Start> {
    let file: Vec<(f64, f64, f64)> =
        p.formation().robots.iter().map(|r| (r.start.x, r.start.y, r.start.theta)).collect();
    let mut out = vec![("the file's start".to_string(), file.clone())];
    if p.start_boxes().iter().all(Option::is_none) {
        return out;
    }
    let mut rng = Rng::new(seed);
    for k in 0..n {
        let poses = p
            .start_boxes()
            .iter()
            .zip(&file)
            .map(|(b, &f)| match b {
                Some(b) => {
                    // Corners and edges are where V(t₀) is largest: draw them often.
                    let pick = |rng: &mut Rng, (lo, hi): (f64, f64)| {
                        if rng.chance(0.5) {
                            if rng.chance(0.5) {
                                lo
                            } else {
                                hi
                            }
                        } else {
                            rng.u(lo, hi)
                        }
                    };
                    (pick(&mut rng, b[0]), pick(&mut rng, b[1]), pick(&mut rng, b[2]))
                }
                None => f,
            })
            .collect();
        out.push((format!("random start {k} in the start boxes"), poses));
    }
    out
}

/// cert.bounds (and cert.input_bounds) and cert.gains proved: simulate the unsaturated
/// loop with our own integrator from every start and compare every bound for t ≤ T*.
pub fn trajectories(
    p: &Problem,
    r: &Report,
    t_hints: &[f64],
    e: Effort,
    seed: u64,
    out: &mut Vec<Falsified>,
) {
    let bounds = ids::robot_bounds(r);
    let gains = ids::proved(r, ids::GAINS);
    let horizon_b = ids::bounds_horizon(r);
    let horizon_g = gains.and_then(ids::horizon);
    if horizon_b.is_none() && horizon_g.is_none() {
        return;
    }
    let f = p.formation();
    let t_end = p.simulation().t_end;
    let t_stop = horizon_b.into_iter().chain(horizon_g).fold(0.0, f64::max).min(t_end);
    if t_stop.is_nan() || t_stop <= 0.0 {
        return;
    }
    for (label, poses) in starts(p, e.box_starts, seed) {
        let mut watches: Vec<(usize, usize, Watch)> = Vec::new();
        // (robot, quantity index, watch). Quantities: 0 xe, 1 ye, 2 θe, 3 σ, 4 v, 5 ω,
        // 6 ν_ev, 7 ν_eω, 8.. Θ̂ⱼ (lo/hi as 8+2j, 9+2j), 20 τ_r, 21 τ_l, 22 v_max, 23 ω_max.
        for (i, robot) in f.robots.iter().enumerate() {
            let k = robot.gains.k1 + robot.gains.k2 + 1.0;
            let mut add = |q: usize, claim: &'static str, what: &str, b: Option<f64>, gain: f64| {
                if let Some(b) = b {
                    watches.push((
                        i,
                        q,
                        Watch { claim, what: format!("{} {what}", robot.name), bound: b, gain, worst: None },
                    ));
                }
            };
            if let (Some(b), Some(_)) = (bounds.get(i), horizon_b) {
                let split = r.claims.iter().any(|c| c.id == ids::INPUT_BOUNDS);
                let ic = if split { ids::INPUT_BOUNDS } else { ids::BOUNDS };
                add(0, ids::BOUNDS, "|x_e|", b.xe, 1.0);
                add(1, ids::BOUNDS, "|y_e|", b.ye, 1.0);
                add(2, ids::BOUNDS, "|θ_e|", b.thetae, 1.0);
                add(3, ids::BOUNDS, "|sᵢ − s₀|", b.sigma, 1.0);
                add(4, ic, "|v| (α_v when dynamic)", b.v, k);
                add(5, ic, "|ω| (α_ω when dynamic)", b.omega, k);
                add(6, ids::BOUNDS, "|ν_ev|", b.nu_ev, k);
                add(7, ids::BOUNDS, "|ν_eω|", b.nu_eomega, k);
                if let Some(th) = &b.theta_hat {
                    for (j, &(lo, hi)) in th.iter().enumerate().take(6) {
                        add(8 + 2 * j, ids::BOUNDS, &format!("Θ̂{} ≥ lo", j + 1), Some(-lo), 1.0);
                        add(9 + 2 * j, ids::BOUNDS, &format!("Θ̂{} ≤ hi", j + 1), Some(hi), 1.0);
                    }
                }
            }
            if gains.is_some() {
                if p.dynamics().is_some() {
                    add(20, ids::GAINS, "|τ_right|", robot.limits.tau_max, 10.0 * k);
                    add(21, ids::GAINS, "|τ_left|", robot.limits.tau_max, 10.0 * k);
                } else {
                    add(22, ids::GAINS, "|v| ≤ v_max", robot.limits.v_max, k);
                    add(23, ids::GAINS, "|ω| ≤ ω_max", robot.limits.omega_max, k);
                }
            }
        }
        if watches.is_empty() {
            return;
        }
        let horizon_of = |claim: &str| if claim == ids::GAINS { horizon_g } else { horizon_b };
        let values = |i: usize,
                      q: usize,
                      y: &[f64],
                      kin: (f64, f64),
                      nu_e: (f64, f64),
                      tau: (f64, f64),
                      stride: usize|
         -> f64 {
            let b = stride * i;
            let robot = &f.robots[i];
            let s = y[b + 3];
            let s0 = y[y.len() - 1];
            match q {
                0..=2 => {
                    let (xe, ye, te) = errors(robot.path.as_ref(), (y[b], y[b + 1], y[b + 2]), s);
                    [xe, ye, te][q].abs()
                }
                3 => (s - s0).abs(),
                4 | 22 => kin.0.abs(),
                5 | 23 => kin.1.abs(),
                6 => nu_e.0.abs(),
                7 => nu_e.1.abs(),
                8..=19 => {
                    let j = (q - 8) / 2;
                    let v = y[b + 6 + j];
                    if q.is_multiple_of(2) {
                        -v
                    } else {
                        v
                    }
                }
                20 => tau.0.abs(),
                21 => tau.1.abs(),
                _ => unreachable!(),
            }
        };
        let rt = (e.rtol, e.atol);
        let mut stops: Vec<f64> = t_hints.to_vec();
        stops.sort_by(f64::total_cmp);
        let settings =
            super::ode::Settings { tol: rt, h_max: t_stop / 500.0, max_steps: e.max_steps, stops: &stops };
        let mut observe = |t: f64, y: &[f64], err: f64, kin: &Inputs<'_>, stride: usize| {
            for (i, q, w) in watches.iter_mut() {
                if horizon_of(w.claim).is_some_and(|h| t > h) {
                    continue;
                }
                let (k, n, ta) = kin(*i);
                let v = values(*i, *q, y, k, n, ta, stride);
                let tol = 10.0 * rt.0 * w.bound.abs().max(v.abs()).max(1.0)
                    + w.gain * err * 10.0
                    + 1e-9 * w.bound.abs();
                if v.is_finite() && v > w.bound + tol && w.worst.is_none_or(|(_, x)| v > x) {
                    w.worst = Some((t, v));
                }
            }
            true
        };
        match p.dynamics() {
            None => {
                let mut lp = ClosedLoop::new(f);
                let mut lp2 = ClosedLoop::new(f);
                let mut y0 = lp.initial_state();
                for (i, &(x, yy, th)) in poses.iter().enumerate() {
                    y0[ROBOT_STATES * i..ROBOT_STATES * i + 3].copy_from_slice(&[x, yy, th]);
                }
                let mut field = |t: f64, y: &[f64], dy: &mut [f64]| lp.rhs(t, y, dy).is_ok();
                let _ = super::ode::integrate(&mut field, &y0, t_stop, &settings, &mut |st| {
                    if lp2.evaluate(st.t, st.y).is_err() {
                        return false;
                    }
                    let ev = lp2.robots();
                    let kin = |i: usize| ((ev[i].command.v, ev[i].command.omega), (0.0, 0.0), (0.0, 0.0));
                    observe(st.t, st.y, st.err, &kin, ROBOT_STATES)
                });
            }
            Some(d) => {
                let mut lp = DynamicLoop::new(f, d);
                let mut lp2 = DynamicLoop::new(f, d);
                let mut y0 = lp.initial_state();
                for (i, &(x, yy, th)) in poses.iter().enumerate() {
                    let b = DYNAMIC_ROBOT_STATES * i;
                    y0[b..b + 3].copy_from_slice(&[x, yy, th]);
                }
                let mut field = |t: f64, y: &[f64], dy: &mut [f64]| lp.rhs(t, y, dy).is_ok();
                let _ = super::ode::integrate(&mut field, &y0, t_stop, &settings, &mut |st| {
                    if lp2.evaluate(st.t, st.y).is_err() {
                        return false;
                    }
                    let ev = lp2.robots();
                    let kin = |i: usize| {
                        let c = ev[i].kinematic.command;
                        ((c.v, c.omega), (ev[i].nu_e.x, ev[i].nu_e.y), (ev[i].tau.x, ev[i].tau.y))
                    };
                    observe(st.t, st.y, st.err, &kin, DYNAMIC_ROBOT_STATES)
                });
            }
        }
        for (_, q, w) in watches {
            if let Some((t, v)) = w.worst {
                let (bound, value) =
                    if (8..=19).contains(&q) && q % 2 == 0 { (-w.bound, -v) } else { (w.bound, v) };
                out.push(Falsified {
                    claim: w.claim,
                    what: w.what,
                    bound,
                    value,
                    at: format!("t = {t:.6} from {label}"),
                });
            }
        }
    }
}

/// A(p) of the local linearisation, written here from its definition (docs/theory.md section 8 U
/// in our own words: the linear part of the error dynamics at zero error).
pub fn a_matrix(k1: f64, k2: f64, g: f64, e: f64, v: f64, w: f64, pw: f64) -> Matrix4<f64> {
    Matrix4::new(
        -k1 - e * v * v,
        w * pw,
        -e * v * w,
        e * g * v,
        -w * pw,
        0.0,
        v * pw,
        0.0,
        -e * v * w,
        -v * pw,
        -k2 - e * w * w,
        e * g * w,
        e * v,
        0.0,
        e * w,
        -e * g,
    )
}

/// max Re λ(A).
pub fn max_re(a: &Matrix4<f64>) -> f64 {
    a.complex_eigenvalues().iter().map(|c| c.re).fold(f64::NEG_INFINITY, f64::max)
}

/// cert.local_rate proved α: at sampled p = (v̄, w̄, ϖ) inside the certificate's box,
/// every eigenvalue of A(p) has real part ≤ −α (no Lyapunov P can certify more).
pub fn local_rate(p: &Problem, r: &Report, e: Effort, out: &mut Vec<Falsified>) {
    let Some(c) = ids::proved(r, ids::LOCAL_RATE) else { return };
    let f = p.formation();
    let s = &f.sync;
    let (t0, t1) = (r.t_range[0], r.t_range[1]);
    // ϖ values that lie in [W̲(1 − κ1), W̄]: ω₀(t)(1 − κ1) and ω₀(t).
    let n_t = 2000;
    let mut w_lo = f64::INFINITY;
    let mut w_hi = f64::NEG_INFINITY;
    for k in 0..=n_t {
        let w = s.omega0.value(t0 + (t1 - t0) * k as f64 / n_t as f64);
        if w.is_finite() {
            w_lo = w_lo.min(w);
            w_hi = w_hi.max(w);
        }
    }
    if w_lo.is_nan() || w_lo <= 0.0 {
        return;
    }
    let varpis = [w_lo * (1.0 - s.kappa1), w_hi, 0.5 * (w_lo * (1.0 - s.kappa1) + w_hi)];
    let range = (r.s_range[0], r.s_range[1]);
    let n_s = (e.s_samples / 4).max(200);
    let rates = ids::local_rates(c);
    let mut worst_all = f64::NEG_INFINITY;
    let mut where_all = String::new();
    for (i, robot) in f.robots.iter().enumerate() {
        let path = robot.path.as_ref();
        let (mut vs, mut ws) = (Vec::new(), Vec::new());
        for k in 0..=n_s {
            let sv = range.0 + (range.1 - range.0) * k as f64 / n_s as f64;
            let d = derivs(path, sv);
            let sp = d[1].norm_squared();
            let vb = sp.sqrt();
            let wb = (d[1].x * d[2].y - d[2].x * d[1].y) / sp;
            if vb.is_finite() && wb.is_finite() && vb > 0.0 {
                vs.push(vb);
                ws.push(wb);
            }
        }
        if vs.is_empty() {
            continue;
        }
        let mut v_pick: Vec<f64> =
            vec![vs.iter().copied().fold(f64::INFINITY, f64::min), vs.iter().copied().fold(0.0, f64::max)];
        let mut w_pick: Vec<f64> = vec![
            ws.iter().copied().fold(f64::INFINITY, f64::min),
            ws.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        ];
        // w̄ = 0 if w̄ changes sign (the cap is attained there): the closest sample.
        if let Some(&w0) = ws.iter().min_by(|a, b| a.abs().total_cmp(&b.abs())) {
            w_pick.push(w0);
        }
        v_pick.extend(vs.iter().step_by((vs.len() / 8).max(1)));
        let g = robot.gains;
        let mut worst = (f64::NEG_INFINITY, String::new());
        for &v in &v_pick {
            for &w in &w_pick {
                for &pw in &varpis {
                    let a = a_matrix(g.k1, g.k2, g.gamma, s.eps_omega, v, w, pw);
                    let m = max_re(&a);
                    if m > worst.0 {
                        worst = (m, format!("v̄ = {v:.6e}, w̄ = {w:.6e}, ϖ = {pw:.6e}"));
                    }
                }
            }
        }
        let a_norm = g.k1
            + g.k2
            + s.eps_omega
                * (1.0 + g.gamma)
                * (1.0 + v_pick[1] + w_pick[0].abs().max(w_pick[1].abs())).powi(2)
            + w_hi * (v_pick[1] + w_pick[1].abs());
        let tol = 1e-10 * a_norm;
        for (name, robot_ix, alpha) in &rates {
            if *robot_ix == i && worst.0 > -alpha + tol {
                out.push(Falsified {
                    claim: ids::LOCAL_RATE,
                    what: format!("{} {name} ≤ −max Re λ(A(p))", robot.name),
                    bound: *alpha,
                    value: -worst.0,
                    at: worst.1.clone(),
                });
            }
        }
        if worst.0 > worst_all {
            worst_all = worst.0;
            where_all = format!("{}: {}", robot.name, worst.1);
        }
    }
    for (name, robot_ix, alpha) in &rates {
        if *robot_ix == usize::MAX && worst_all > -alpha + 1e-9 * alpha.abs().max(1e-12) {
            out.push(Falsified {
                claim: ids::LOCAL_RATE,
                what: format!("formation {name} ≤ −max Re λ(A(p))"),
                bound: *alpha,
                value: -worst_all,
                at: where_all.clone(),
            });
        }
    }
}

/// F, G, K of the linearised sampled loop at p (docs/theory.md section 10), written
/// here from the linearisation of (8) with the held inputs u = (δv, δω, δṡᵢ) and the
/// linearised law (12), (18), (22).
fn sampled_fgk(
    k1: f64,
    k2: f64,
    g: f64,
    e: f64,
    v: f64,
    w: f64,
    pw: f64,
) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
    #[rustfmt::skip]
    let f = DMatrix::from_row_slice(4, 4, &[
        0.0, w * pw, 0.0, 0.0,
        -w * pw, 0.0, v * pw, 0.0,
        0.0, 0.0, 0.0, 0.0,
        0.0, 0.0, 0.0, 0.0,
    ]);
    #[rustfmt::skip]
    let gm = DMatrix::from_row_slice(4, 3, &[
        1.0, 0.0, -v,
        0.0, 0.0, 0.0,
        0.0, 1.0, -w,
        0.0, 0.0, 1.0,
    ]);
    #[rustfmt::skip]
    let k = DMatrix::from_row_slice(3, 4, &[
        k1, 0.0, 0.0, 0.0,
        0.0, v * pw, k2, 0.0,
        -e * v, 0.0, -e * w, e * g,
    ]);
    (f, gm, k)
}

/// The one-step map of the sampled loop with the state `(z_k, u_{k−1}, …, u_{k−ℓ−1})`,
/// by Van Loan's block exponential `exp([[F, G], [0, 0]] r) = [[e^{Fr}, ∫₀^r e^{Fs} ds G], [0, I]]`.
fn sampled_map(fgk: &(DMatrix<f64>, DMatrix<f64>, DMatrix<f64>), t: f64, d: f64, ell: usize) -> DMatrix<f64> {
    let (f, g, k) = fgk;
    let block = |r: f64| {
        let mut a = DMatrix::<f64>::zeros(7, 7);
        a.view_mut((0, 0), (4, 4)).copy_from(&(f * r));
        a.view_mut((0, 4), (4, 3)).copy_from(&(g * r));
        a.exp()
    };
    let frac = d - ell as f64 * t;
    let (ea, eb) = (block(t - frac), block(frac));
    let phi = block(t).view((0, 0), (4, 4)).into_owned();
    let gamma0 = ea.view((0, 4), (4, 3)).into_owned();
    let gamma1 = ea.view((0, 0), (4, 4)) * eb.view((0, 4), (4, 3));
    let n = 4 + 3 * (ell + 1);
    let slot = |s: usize| 4 + 3 * s;
    let mut m = DMatrix::<f64>::zeros(n, n);
    m.view_mut((0, 0), (4, 4)).copy_from(&phi);
    if ell == 0 {
        let z = &phi - &gamma0 * k;
        m.view_mut((0, 0), (4, 4)).copy_from(&z);
    } else {
        m.view_mut((0, slot(ell - 1)), (4, 3)).copy_from(&gamma0);
    }
    m.view_mut((0, slot(ell)), (4, 3)).copy_from(&gamma1);
    m.view_mut((4, 0), (3, 4)).copy_from(&(-k));
    for s in 1..=ell {
        m.view_mut((slot(s), slot(s - 1)), (3, 3)).copy_from(&DMatrix::identity(3, 3));
    }
    m
}

/// cert.sampled proved ρ with P (kinematic files): at p = (v̄, w̄, ϖ) sampled from the
/// paths over s_range and from ω₀ (as for cert.local_rate: the box the claim covers must
/// contain them), the frozen one-step map M(p) built here has spectral radius ≤ ρ, and
/// P contracts it: `ρ²P − MᵀPM ⪰ 0` up to rounding; so does every ultimate-bound
/// component's own P at its own ρ (`own_p`).
pub fn sampled(p: &Problem, r: &Report, e: Effort, out: &mut Vec<Falsified>) {
    let Some(c) = ids::proved(r, ids::SAMPLED) else { return };
    if p.dynamics().is_some() {
        return;
    }
    let ev = &c.evidence;
    let (Some(t), Some(d), Some(ell)) = (ids::num(ev, "T"), ids::num(ev, "D"), ev["ell"].as_u64()) else {
        return;
    };
    let f = p.formation();
    let s = &f.sync;
    let (t0, t1) = (r.t_range[0], r.t_range[1]);
    let n_t = 400;
    let omegas: Vec<f64> = (0..=n_t)
        .map(|k| s.omega0.value(t0 + (t1 - t0) * k as f64 / n_t as f64))
        .filter(|w| w.is_finite())
        .collect();
    let (w_lo, w_hi) =
        omegas.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &w| (a.min(w), b.max(w)));
    if w_lo.is_nan() || w_lo <= 0.0 {
        return;
    }
    let varpis = [w_lo * (1.0 - s.kappa1), w_hi, 0.5 * (w_lo * (1.0 - s.kappa1) + w_hi)];
    let range = (r.s_range[0], r.s_range[1]);
    let n_s = (e.s_samples / 16).max(40);
    let Some(rows) = ev.get("robots").and_then(serde_json::Value::as_array) else { return };
    for (robot, row) in f.robots.iter().zip(rows) {
        let (Some(rho), Some(pm)) =
            (ids::num(row, "rho"), row.get("p").and_then(serde_json::Value::as_array))
        else {
            continue;
        };
        let n = pm.len();
        let pmat = DMatrix::from_fn(n, n, |i, j| pm[i][j].as_f64().unwrap_or(f64::NAN));
        if n != 4 + 3 * (ell as usize + 1) {
            out.push(Falsified {
                claim: ids::SAMPLED,
                what: format!("{} P of dimension 4 + 3(ℓ + 1)", robot.name),
                bound: (4 + 3 * (ell + 1)) as f64,
                value: n as f64,
                at: "the evidence".into(),
            });
            continue;
        }
        // The rate's P, and each ultimate-bound component's own P at its own ρ.
        let mut lyapunov = vec![(String::new(), rho, pmat)];
        let owns = row["ultimate_bound_per_unit_d"]["own_p"].as_array().cloned().unwrap_or_default();
        for own in &owns {
            let (Some(rho_k), Some(pk)) =
                (ids::num(own, "rho"), own.get("p").and_then(serde_json::Value::as_array))
            else {
                continue;
            };
            let pk = DMatrix::from_fn(n, n, |i, j| pk.get(i).and_then(|r| r[j].as_f64()).unwrap_or(f64::NAN));
            lyapunov.push((format!(" (own P of {})", own["component"].as_str().unwrap_or("?")), rho_k, pk));
        }
        let g = robot.gains;
        for (label, rho, pmat) in &lyapunov {
            let (rho, scale) = (*rho, pmat.abs().max());
            let mut worst = (f64::NEG_INFINITY, f64::INFINITY, String::new());
            for k in 0..=n_s {
                let sv = range.0 + (range.1 - range.0) * k as f64 / n_s as f64;
                let dd = derivs(robot.path.as_ref(), sv);
                let sp = dd[1].norm_squared();
                let (v, w) = (sp.sqrt(), (dd[1].x * dd[2].y - dd[2].x * dd[1].y) / sp);
                if !(v.is_finite() && w.is_finite() && v > 0.0) {
                    continue;
                }
                for &pw in &varpis {
                    let m = sampled_map(
                        &sampled_fgk(g.k1, g.k2, g.gamma, s.eps_omega, v, w, pw),
                        t,
                        d,
                        ell as usize,
                    );
                    let radius = m.complex_eigenvalues().iter().map(|z| z.norm()).fold(0.0, f64::max);
                    let q = pmat * (rho * rho) - m.transpose() * pmat * &m;
                    let lmin = ((&q + q.transpose()) * 0.5).symmetric_eigen().eigenvalues.min();
                    let at = format!("s = {sv:.6e}: v̄ = {v:.6e}, w̄ = {w:.6e}, ϖ = {pw:.6e}");
                    if radius > worst.0 {
                        worst.0 = radius;
                        worst.2 = at.clone();
                    }
                    if lmin.is_nan() || lmin < -1e-10 * scale {
                        out.push(Falsified {
                            claim: ids::SAMPLED,
                            what: format!("{} λmin(ρ²P − MᵀPM) ≥ 0{label}", robot.name),
                            bound: 0.0,
                            value: lmin,
                            at,
                        });
                        return;
                    }
                    worst.1 = worst.1.min(lmin);
                }
            }
            if worst.0 > rho * (1.0 + 1e-12) {
                out.push(Falsified {
                    claim: ids::SAMPLED,
                    what: format!("{} ρ ≥ spectral radius of M(p){label}", robot.name),
                    bound: rho,
                    value: worst.0,
                    at: worst.2,
                });
            }
        }
    }
}

/// Every oracle on one verified file.
pub fn all(
    p: &Problem,
    r: &Report,
    s_hints: &[f64],
    t_hints: &[f64],
    e: Effort,
    seed: u64,
) -> Vec<Falsified> {
    let mut out = Vec::new();
    regularity(p, r, s_hints, e, &mut out);
    gain21(p, r, t_hints, e, &mut out);
    sanity(p, r, s_hints, e, &mut out);
    trajectories(p, r, t_hints, e, seed, &mut out);
    local_rate(p, r, e, &mut out);
    sampled(p, r, e, &mut out);
    safety(p, r, s_hints, e, seed, &mut out);
    out
}

/// The look-ahead barrier h of every pair and robot–obstacle at `poses`, computed
/// here from the definitions (docs/theory.md section 11.1).
fn barrier_values(spec: &SafetySpec, poses: &[(f64, f64, f64)]) -> Vec<(String, f64)> {
    let lambda = spec.lookahead;
    let big_r = spec.radius + 2.0 * lambda;
    let la: Vec<(f64, f64)> =
        poses.iter().map(|&(x, y, th)| (x + lambda * th.cos(), y + lambda * th.sin())).collect();
    let mut out = Vec::new();
    for i in 0..la.len() {
        for j in i + 1..la.len() {
            let d2 = (la[i].0 - la[j].0).powi(2) + (la[i].1 - la[j].1).powi(2);
            out.push((format!("pair {i}–{j}"), d2 - big_r * big_r));
        }
        for (o, obstacle) in spec.obstacles.iter().enumerate() {
            let h = match *obstacle {
                Obstacle::Circle { centre, radius } => {
                    let keep = radius + spec.radius / 2.0 + lambda;
                    (la[i].0 - centre.x).powi(2) + (la[i].1 - centre.y).powi(2) - keep * keep
                }
                Obstacle::Wall { point, normal } => {
                    normal.x * (la[i].0 - point.x) + normal.y * (la[i].1 - point.y)
                        - spec.radius / 2.0
                        - lambda
                }
            };
            out.push((format!("robot {i} – obstacle {o}"), h));
        }
    }
    out
}

/// The safety claims proved:
/// - `safety.formation_safe`: the desired look-ahead points, sampled densely over
///   s_range with local refinement, keep every barrier positive;
/// - `safety.invariance`: the filtered run (continuous: integrated by the harness's
///   own Dormand–Prince at tight tolerance; sampled: the plant's exact arcs, output at
///   a tenth of the period) keeps every h ≥ 0, up to the integration error;
/// - `safety.feasible`: at random states in the safe set near the desired formation
///   (perturbed, so that barriers bind), the filter never falls back.
pub fn safety(p: &Problem, r: &Report, hints: &[f64], e: Effort, seed: u64, out: &mut Vec<Falsified>) {
    let Some(spec) = p.safety() else { return };
    let f = p.formation();
    let n = f.robots.len();
    if ids::proved(r, ids::SAFE_FORMATION).is_some() {
        let range = (r.s_range[0], r.s_range[1]);
        let at = |i: usize, s: f64| {
            let d = derivs(f.robots[i].path.as_ref(), s);
            let th = d[1].y.atan2(d[1].x);
            (d[0].x, d[0].y, th)
        };
        for k in 0..barrier_values(spec, &vec![(0.0, 0.0, 0.0); n]).len() {
            let h = |s: f64| {
                let poses: Vec<_> = (0..n).map(|i| at(i, s)).collect();
                barrier_values(spec, &poses)[k].1
            };
            let (s, m) = dense_min(&h, range, e.s_samples / 4, hints);
            if m < -1e-9 {
                out.push(Falsified {
                    claim: ids::SAFE_FORMATION,
                    what: format!(
                        "desired look-ahead barrier {}",
                        barrier_values(spec, &vec![(0.0, 0.0, 0.0); n])[k].0
                    ),
                    bound: 0.0,
                    value: m,
                    at: format!("s = {s:.17}"),
                });
            }
        }
    }
    if ids::proved(r, ids::SAFE_INVARIANCE).is_some() {
        let settings = *p.simulation();
        let mut worst: Option<(f64, f64, String)> = None;
        let mut note = |t: f64, poses: &[(f64, f64, f64)], slack: f64| {
            for (what, h) in barrier_values(spec, poses) {
                if h < -slack && worst.as_ref().is_none_or(|w| h < w.0) {
                    worst = Some((h, t, what));
                }
            }
        };
        match p.sampled() {
            Some(sc) => {
                let fine = SimulationSettings { output_step: sc.period / 10.0, ..settings };
                let options = formation_core::plant::PlantOptions { saturate: true, sampled: Some(sc) };
                let _ = formation_core::plant::simulate_sampled_filtered_with(
                    f,
                    &fine,
                    &options,
                    spec,
                    formation_core::RunControl::default(),
                    |s| {
                        let poses: Vec<_> = s.robots.iter().map(|q| (q.x, q.y, q.theta)).collect();
                        note(s.t, &poses, 1e-9);
                        Ok(())
                    },
                );
            }
            None => {
                if let Ok(mut lp) = FilteredLoop::new(f, spec) {
                    use formation_core::integrator::OdeSystem;
                    let y0: Vec<f64> = f
                        .robots
                        .iter()
                        .flat_map(|q| [q.start.x, q.start.y, q.start.theta, q.s_start])
                        .chain([f.sync.s0_start])
                        .collect();
                    let mut field = |t: f64, y: &[f64], dy: &mut [f64]| lp.rhs(t, y, dy).is_ok();
                    let ode = ode::Settings {
                        tol: (e.rtol, e.atol),
                        h_max: (settings.t_end / 2000.0).min(0.05),
                        max_steps: e.max_steps,
                        stops: &[],
                    };
                    let _ = ode::integrate(&mut field, &y0, settings.t_end, &ode, &mut |step| {
                        let poses: Vec<_> = (0..n)
                            .map(|i| {
                                (
                                    step.y[ROBOT_STATES * i],
                                    step.y[ROBOT_STATES * i + 1],
                                    step.y[ROBOT_STATES * i + 2],
                                )
                            })
                            .collect();
                        // The integration error moves each point by at most err.
                        note(step.t, &poses, 1e-9 + 10.0 * step.err * (1.0 + spec.radius));
                        true
                    });
                }
            }
        }
        if let Some((h, t, what)) = worst {
            out.push(Falsified {
                claim: ids::SAFE_INVARIANCE,
                what: format!("barrier {what} along the filtered run"),
                bound: 0.0,
                value: h,
                at: format!("t = {t:.17}"),
            });
        }
    }
    if ids::proved(r, ids::SAFE_FEASIBLE).is_some() {
        let mut rng = Rng::new(seed ^ 0xFEA5);
        let timing = match p.sampled() {
            Some(sc) => formation_core::safety::barrier::Timing::Sampled { period: sc.period },
            None => formation_core::safety::barrier::Timing::Continuous,
        };
        let limits: Vec<_> = f.robots.iter().map(|q| q.limits).collect();
        let names: Vec<&str> = f.robots.iter().map(|q| q.name.as_str()).collect();
        if let Ok(mut filter) = SafetyFilter::new(spec, timing, &limits, &names) {
            let floor = formation_core::safety::TOLERANCE / timing.effective_gain(spec.gain);
            for _ in 0..400 {
                let poses: Vec<Pose> = f
                    .robots
                    .iter()
                    .map(|q| Pose {
                        x: q.start.x + rng.u(-1.0, 1.0) * spec.radius,
                        y: q.start.y + rng.u(-1.0, 1.0) * spec.radius,
                        theta: q.start.theta + rng.u(-1.5, 1.5),
                    })
                    .collect();
                let tuples: Vec<_> = poses.iter().map(|q| (q.x, q.y, q.theta)).collect();
                if barrier_values(spec, &tuples).iter().any(|(_, h)| *h < 2.0 * floor) {
                    continue;
                }
                let nominal: Vec<[f64; 2]> = (0..n).map(|_| [rng.u(-3.0, 3.0), rng.u(-5.0, 5.0)]).collect();
                let mut u = vec![[0.0; 2]; n];
                let before = filter.stats().fallbacks;
                filter.apply(&poses, &nominal, &mut u);
                if filter.stats().fallbacks > before {
                    out.push(Falsified {
                        claim: ids::SAFE_FEASIBLE,
                        what: "the filter fell back to u = 0 on the safe set".into(),
                        bound: 0.0,
                        value: 1.0,
                        at: format!("poses {poses:?}, nominal {nominal:?}"),
                    });
                    break;
                }
            }
        }
    }
}
