//! Certificate G for the dynamic controller (docs/theory.md section 8, issue 8): with k1, k2,
//! ε_ω fixed, the gains K1 = diag(K1_v, K1_ω) that keep the wheel torques of (34)
//! within `tau_max` along the run (t ≤ min(T*, t_end)), as an LP solved by Clarabel
//! and re-checked against its closed form in interval arithmetic.
//!
//! Derivation. (34): `τ = B̄⁻¹ u`, `u = −K1 ν_e − Φ Θ̂ − e`, `e = (x_e, θ_e)`, so per
//! wheel j (R, L) and component k (v, ω) — the bound of section 8 —
//! `|τ_j| ≤ Σ_k |B̄⁻¹|_jk (K1_k |ν_ek| + |(ΦΘ̂)_k| + |e_k|)`.
//! B bounds every term (V₂ (33) never increases, (36)): `|x_e|, |y_e| ≤ sqrt(2c₂)`,
//! `|θ_e| ≤ min(π, sqrt(2c₂))`, `|ν_ek| ≤ sqrt(2c₂ / M̄_kk)` with M̄_kk the smallest
//! *true* value in the parameter box (V₂ holds the true, diagonal M̄, so per
//! component), Θ̂ in the projection box widened by the layer (projection (a), which
//! needs Γ diagonal). Φ (section 4) needs α (30) = (12)/(18), ν = ν_e + α and α̇,
//! enclosed here by interval evaluation of the formulas of `dynamic_loop` — error
//! rates (8), ṡᵢ (22), s̈₀ = d/dt (20) (whose Q̇ couples the robots), path rates
//! v̄', ω̄' (third path derivatives) — with every state in its B box, s over s_range
//! in pieces and t over [0, t_end].
//!
//! None of these bounds depends on K1: c₂ = V₂(t₀) holds ν_e(t₀) = ν(0) − α(0) and
//! α, α̇, Φ involve k1, k2 only, and V₂ decreases for every K1 ≻ 0 (36). So for
//! every K1 in the box the torque condition is linear with fixed coefficients,
//! `A_j · (K1_v, K1_ω) ≤ tau_max − G_j`, `A_jk = |B̄⁻¹|_jk sup|ν_ek|`,
//! `G_j = Σ_k |B̄⁻¹|_jk (sup|(ΦΘ̂)_k| + sup|e_k|)`, and the LP
//! `max t s.t. t ≤ K1_v, t ≤ K1_ω, K1 in the box, both wheel rows` separates per robot
//! with the closed form `t* = min(hi, min_j (tau_max − G_j) / (A_jv + A_jω))`,
//! feasible iff `t* ≥ lo`, attained only at `K1_v = K1_ω = t*` (A > 0). The v and ω
//! limits do not involve K1: `|v| ≤ k1 sqrt(2c₂) + V̄W̄ + sup|ν_ev|`,
//! `|ω| ≤ max(k2|θ_e| + V̄W̄|y_e|) + Ω̄W̄ + sup|ν_eω|` (|α| + |ν_e|).

use formation_core::interval::Interval;

use super::bounds::linear_max_over_ball_box;
use super::gains::{Conflict, K_BOX};
use super::socp::{Affine, Cone, Socp, SolveError};
use super::Common;
use crate::context::Context;

/// The K1 box: docs/language.md's `tune` has none, so its default gain box (0.01, 100).
pub(crate) const K1_BOX: (f64, f64) = K_BOX;
/// Pieces of s_range for the path enclosures.
const S_PIECES: usize = 512;
/// Pieces of [0, t_end] for the enclosure of ω₀'.
const T_PIECES: usize = 256;
/// τ = (τ_R, τ_L).
pub(crate) const WHEELS: [&str; 2] = ["right", "left"];
/// Relative margin taken off the closed-form optimum before the re-check.
const MARGIN: f64 = 1e-9;

/// One robot's K1-independent bounds over B (all rigorous upper bounds).
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct RobotTorque {
    /// Name, for messages.
    pub name: String,
    /// `|B̄⁻¹|`, entrywise, rounded up.
    pub binv: [[f64; 2]; 2],
    /// `sup |ν_ev|, sup |ν_eω|`.
    pub nu_e: [f64; 2],
    /// `sup |(ΦΘ̂)_v|, sup |(ΦΘ̂)_ω|`.
    pub phi_theta: [f64; 2],
    /// `sup |x_e|, sup |θ_e|`.
    pub err: [f64; 2],
    /// tau_max, if set.
    pub tau_max: Option<f64>,
    /// The file's diag(K1).
    pub file_k1: [f64; 2],
}

impl RobotTorque {
    /// `A_j`: the K1 coefficients of wheel j, rounded up.
    pub fn coef(&self, j: usize) -> [f64; 2] {
        [0, 1].map(|k| (Interval::point(self.binv[j][k]) * self.nu_e[k]).hi())
    }
    fn weighted(&self, j: usize, x: [f64; 2]) -> f64 {
        (Interval::point(self.binv[j][0]) * x[0] + Interval::point(self.binv[j][1]) * x[1]).hi()
    }
    /// The feed-forward part `Σ_k |B̄⁻¹|_jk sup|(ΦΘ̂)_k|` of wheel j.
    pub fn feed_forward(&self, j: usize) -> f64 {
        self.weighted(j, self.phi_theta)
    }
    /// The error-feedback part `Σ_k |B̄⁻¹|_jk sup|e_k|` of wheel j.
    pub fn feedback(&self, j: usize) -> f64 {
        self.weighted(j, self.err)
    }
    /// `G_j`, rounded up.
    pub fn constant(&self, j: usize) -> f64 {
        (Interval::point(self.feed_forward(j)) + self.feedback(j)).hi()
    }
    /// A rigorous upper bound on |τ_j| along the run with K1 = diag(k1).
    pub fn torque_bound(&self, j: usize, k1: [f64; 2]) -> f64 {
        let a = self.coef(j);
        (Interval::point(a[0]) * k1[0] + Interval::point(a[1]) * k1[1] + self.constant(j)).hi()
    }
    /// Whether K1 = diag(k1) keeps both wheels within tau_max.
    pub fn holds(&self, k1: [f64; 2]) -> bool {
        self.tau_max.is_none_or(|t| (0..2).all(|j| self.torque_bound(j, k1) <= t))
    }
    /// The closed form `min_j (tau_max − G_j) / (A_jv + A_jω)`, rounded down (+∞ without
    /// tau_max).
    pub fn t_limit(&self) -> f64 {
        let Some(tau) = self.tau_max else { return f64::INFINITY };
        (0..2)
            .map(|j| {
                let a = self.coef(j);
                let room = Interval::point(tau) - self.constant(j);
                let sum = Interval::point(a[0]) + a[1];
                if sum.lo() > 0.0 {
                    (room / sum).lo()
                } else if room.lo() >= 0.0 {
                    f64::INFINITY
                } else {
                    f64::NEG_INFINITY
                }
            })
            .fold(f64::INFINITY, f64::min)
    }
    /// Wheel j's row names the same numbers as the other wheel's.
    fn wheels_alike(&self) -> bool {
        self.coef(0) == self.coef(1) && self.constant(0) == self.constant(1)
    }
}

/// The LP's inputs.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct TorqueProblem {
    /// Per robot.
    pub robots: Vec<RobotTorque>,
    /// The box of each diagonal entry of K1.
    pub k1_box: (f64, f64),
}

/// One robot's answer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct TorqueChoice {
    /// The closed-form largest min diag(K1) (rounded down; the box's hi without tau_max).
    pub t_star: f64,
    /// The solver's optimum t.
    pub lp: f64,
    /// The chosen K1 diagonal, re-checked.
    pub chosen: [f64; 2],
}

/// The LP's answer.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum TorqueAnswer {
    /// Feasible, re-checked, per robot.
    Feasible(Vec<TorqueChoice>),
    /// Infeasible: the limits named by Clarabel's certificate, re-checked.
    Infeasible(Vec<Conflict>),
}

/// `x` rounded down to 4 significant digits, not below `lo`.
pub(crate) fn round_down(x: f64, lo: f64) -> f64 {
    if !x.is_finite() || x <= 0.0 {
        return x;
    }
    let scale = 10f64.powi(3 - x.log10().floor() as i32);
    let r: f64 = format!("{}", (x * scale).floor() / scale).parse().unwrap_or(x);
    if r > x {
        return x;
    }
    r.max(lo)
}

impl TorqueProblem {
    /// The closed form per robot: `t* = min(hi, t_limit)`; `None` when `t* < lo`.
    pub fn closed_form(&self) -> Vec<Option<f64>> {
        self.robots
            .iter()
            .map(|r| {
                let t = r.t_limit().min(self.k1_box.1);
                (t >= self.k1_box.0).then_some(t)
            })
            .collect()
    }

    /// Builds and solves the LP, then re-checks it against the closed form.
    pub fn solve(&self) -> Result<TorqueAnswer, SolveError> {
        let (lo, hi) = self.k1_box;
        let n = self.robots.len();
        let mut s = Socp::new(3 * n);
        let ge = |var: usize, c: f64| {
            let mut e = Affine::var(var, 1.0);
            e.constant = -c;
            vec![e]
        };
        let le = |var: usize, c: f64| {
            let mut e = Affine::var(var, -1.0);
            e.constant = c;
            vec![e]
        };
        // (block, robot, wheel) of every torque row.
        let mut wheel_rows = Vec::new();
        for (i, rb) in self.robots.iter().enumerate() {
            let (a, b, t) = (3 * i, 3 * i + 1, 3 * i + 2);
            for v in [a, b] {
                s.constrain(Cone::Nonneg, ge(v, lo));
                s.constrain(Cone::Nonneg, le(v, hi));
                let mut e = Affine::var(v, 1.0);
                e.add_var(t, -1.0);
                s.constrain(Cone::Nonneg, vec![e]);
            }
            if let Some(tau) = rb.tau_max {
                for j in 0..2 {
                    let c = rb.coef(j);
                    let mut e = Affine::constant(tau - rb.constant(j));
                    e.add_var(a, -c[0]);
                    e.add_var(b, -c[1]);
                    wheel_rows.push((s.constrain(Cone::Nonneg, vec![e]), i, j));
                }
            }
            s.minimise_linear(t, -1.0 / hi);
        }
        let sol = s.solve()?;
        let cf = self.closed_form();
        if sol.solved() {
            let mut out = Vec::new();
            for (i, rb) in self.robots.iter().enumerate() {
                let Some(t_star) = cf[i] else {
                    return Err(SolveError::Setup {
                        message: format!("Clarabel found K1 for {}, but the closed form has none", rb.name),
                    });
                };
                let lp = sol.x[3 * i + 2];
                if (lp - t_star).abs() > 1e-5 * (1.0 + t_star) {
                    return Err(SolveError::Setup {
                        message: format!(
                            "the LP optimum {lp} of {} disagrees with the closed form {t_star}",
                            rb.name
                        ),
                    });
                }
                // The box's end when it binds; else the optimum less a margin, rounded down.
                let c = if t_star == hi && rb.holds([hi, hi]) {
                    hi
                } else {
                    round_down(lp.min(t_star) * (1.0 - MARGIN), lo)
                };
                if !(c >= lo && c <= hi && rb.holds([c, c])) {
                    return Err(SolveError::Setup {
                        message: format!("K1 = diag({c}, {c}) of {} failed the interval re-check", rb.name),
                    });
                }
                out.push(TorqueChoice { t_star, lp, chosen: [c, c] });
            }
            return Ok(TorqueAnswer::Feasible(out));
        }
        if sol.infeasible() {
            let zmax = sol.z.iter().fold(0.0f64, |m, z| m.max(z.abs()));
            let mut conflicts: Vec<Conflict> = Vec::new();
            for &(b, i, j) in &wheel_rows {
                let w = sol.block_duals(b).iter().fold(0.0f64, |m, z| m.max(z.abs()));
                if w <= 1e-6 * zmax {
                    continue;
                }
                if let Some(c) = self.explain(i, j) {
                    if !conflicts.iter().any(|x| x.message == c.message) {
                        conflicts.push(c);
                    }
                }
            }
            if conflicts.is_empty() || cf.iter().all(Option::is_some) {
                return Err(SolveError::Setup {
                    message: "Clarabel reports infeasibility, but no torque limit is violated at the smallest K1 (re-check failed)".into(),
                });
            }
            return Ok(TorqueAnswer::Infeasible(conflicts));
        }
        Err(SolveError::Stalled { status: format!("{:?}", sol.status), also: String::new() })
    }

    /// The conflict a certificate's nonzero wheel row names, re-checked at the smallest K1.
    pub fn explain(&self, i: usize, j: usize) -> Option<Conflict> {
        let rb = &self.robots[i];
        let tau = rb.tau_max?;
        let lo = self.k1_box.0;
        let needed = rb.torque_bound(j, [lo, lo]);
        if needed <= tau {
            return None;
        }
        let ff = rb.feed_forward(j);
        let fb = rb.feedback(j);
        let a = rb.coef(j);
        let kterm = (Interval::point(a[0]) * lo + Interval::point(a[1]) * lo).hi();
        let wheel =
            if rb.wheels_alike() { "each wheel".to_string() } else { format!("the {} wheel", WHEELS[j]) };
        let at = format!("{wheel} of {}", rb.name);
        let message = if ff > tau {
            format!(
                "tau_max = {tau} N·m on {at} is below the {ff:.4} N·m that the feed-forward Φ Θ̂ term of (34) needs along the run whatever K1, by {:.4} N·m (with the (x_e, θ_e) term {fb:.4} and K1 |ν_e| at the smallest K1 = diag({lo}, {lo}) {kterm:.4}, the bound needs {needed:.4} N·m)",
                ff - tau
            )
        } else if ff + fb > tau {
            format!(
                "tau_max = {tau} N·m on {at} is below the {:.4} N·m that the feed-forward Φ Θ̂ ({ff:.4}) and the (x_e, θ_e) feedback ({fb:.4}) terms of (34) need along the run whatever K1, by {:.4} N·m",
                ff + fb,
                ff + fb - tau
            )
        } else {
            format!(
                "tau_max = {tau} N·m on {at} is below the {needed:.4} N·m that (34) needs at the smallest K1 = diag({lo}, {lo}): Φ Θ̂ {ff:.4}, (x_e, θ_e) {fb:.4}, K1 |ν_e| {kterm:.4} (|ν_e| ≤ ({:.4}, {:.4}) from B), by {:.4} N·m",
                rb.nu_e[0],
                rb.nu_e[1],
                needed - tau
            )
        };
        Some(Conflict { limit: "tau_max", robot: Some(rb.name.clone()), value: tau, needed, message })
    }
}

/// Per robot, what the evidence shows besides [`RobotTorque`].
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct RobotExtras {
    /// `sup |α_v|, sup |α_ω|`.
    pub alpha: [f64; 2],
    /// `sup |α̇_v|, sup |α̇_ω|`.
    pub alpha_dot: [f64; 2],
    /// `|v| ≤ |α_v| + |ν_ev|` and `|ω|` likewise.
    pub v_bound: f64,
    /// See `v_bound`.
    pub omega_bound: f64,
    /// Limits, if set.
    pub v_max: Option<f64>,
    /// See `v_max`.
    pub omega_max: Option<f64>,
}

/// Everything the dynamic G computes before the LP.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct DynamicInputs {
    /// The LP.
    pub lp: TorqueProblem,
    /// Per robot extras.
    pub extras: Vec<RobotExtras>,
    /// Enclosure of s̈₀ along the run.
    pub s0_ddot: (f64, f64),
    /// Enclosure of ω₀' on [0, t_end].
    pub omega0_prime: (f64, f64),
    /// `sup |Q̇|`.
    pub q_dot: f64,
}

/// The state boxes of B for one robot.
struct Boxes {
    xe: Interval,
    ye: Interval,
    th: Interval,
    nu_e: [Interval; 2],
    theta_hat: [Interval; 6],
    k1: f64,
    k2: f64,
    /// ṡ₀ ∈ [W̲(1 − κ1)(1 − κ3), W̄].
    p0: Interval,
    /// ṡᵢ = ṡ₀ − ε_ω tanh φ.
    sdot: Interval,
    cos: Interval,
    sin: Interval,
    sinc: Interval,
    weights: [f64; 3],
}

/// One s-piece's enclosures: `[|q|, |α_v|, |α_ω|, |α̇_v|, |α̇_ω|, |(ΦΘ̂)_v|, |(ΦΘ̂)_ω|]`
/// (`q = gx x_e ẋ_e + gy y_e ẏ_e + gθ θ_e θ̇_e`, the robot's half of Q̇); the α̇ and ΦΘ̂
/// entries only with `s2`.
fn piece(b: &Boxes, d: &[[Interval; 2]; 4], s2: Option<Interval>) -> [f64; 7] {
    let (d1, d2, d3) = (d[1], d[2], d[3]);
    let sp2 = d1[0].sqr() + d1[1].sqr();
    let vb = sp2.sqrt();
    let cross = d1[0] * d2[1] - d2[0] * d1[1];
    let dot = d1[0] * d2[0] + d1[1] * d2[1];
    let wb = cross / sp2;
    let vbp = dot / vb; // v̄' (PathRates)
    let wbp = (d1[0] * d3[1] - d3[0] * d1[1]) / sp2 - cross * dot * 2.0 / sp2.sqr(); // ω̄'
    let (xe, ye, th, p0, sd) = (b.xe, b.ye, b.th, b.p0, b.sdot);
    // α (30) = (12), (18).
    let av = -(xe * b.k1) + vb * p0 * b.cos;
    let aw = -(th * b.k2) - ye * vb * p0 * b.sinc + wb * p0;
    let v = b.nu_e[0] + av;
    let w = b.nu_e[1] + aw;
    // (8) with the actual ν and ṡᵢ.
    let xed = v - vb * sd * b.cos + ye * w;
    let yed = vb * sd * b.sin - xe * w;
    let thd = w - wb * sd;
    let q = xe * xed * b.weights[0] + ye * yed * b.weights[1] + th * thd * b.weights[2];
    let mut out = [q.mag(), av.mag(), aw.mag(), f64::NAN, f64::NAN, f64::NAN, f64::NAN];
    if let Some(s2) = s2 {
        // |sinc'| ≤ ½: sinc' (θ) = −∫₀¹ u sin(uθ) du.
        let sincp = Interval::new(-0.5, 0.5);
        let avd = -(xed * b.k1) + vbp * sd * p0 * b.cos + vb * s2 * b.cos - vb * p0 * b.sin * thd;
        let awd = -(thd * b.k2)
            - yed * vb * p0 * b.sinc
            - ye * vbp * sd * p0 * b.sinc
            - ye * vb * s2 * b.sinc
            - ye * vb * p0 * sincp * thd
            + wbp * sd * p0
            + wb * s2;
        let t = &b.theta_hat;
        // Φ Θ̂ with Φ of section 4.
        let fv = w.sqr() * t[0] - avd * t[1] - av * t[3] - aw * t[4];
        let fw = -(w * v) * t[0] - awd * t[2] - av * t[4] - aw * t[5];
        out[3] = avd.mag();
        out[4] = awd.mag();
        out[5] = fv.mag();
        out[6] = fw.mag();
    }
    out
}

/// Bisections of an s-piece on which the path is not known to be smooth (an
/// enclosure of |ξ'| reaching 0 on a wide piece, say) before giving up.
const ROUGH_DEPTH: u32 = 12;

/// The maximum over s-pieces of each entry of [`piece`]; NaN/∞ propagate as ∞.
/// A piece on which the path is not known to be smooth is bisected (at most
/// [`ROUGH_DEPTH`] times); `Err` (where, and which primitive) if a part stays rough:
/// its derivative outputs there are not derivatives.
fn sup_over_s(
    b: &Boxes,
    path: &dyn crate::problem::IntervalPath,
    (lo, hi): (f64, f64),
    s2: Option<Interval>,
) -> Result<[f64; 7], String> {
    let mut best = [0.0f64; 7];
    let mut todo = Vec::new();
    for k in 0..S_PIECES {
        let a = lo + (hi - lo) * k as f64 / S_PIECES as f64;
        let z = if k + 1 == S_PIECES { hi } else { lo + (hi - lo) * (k + 1) as f64 / S_PIECES as f64 };
        todo.push((Interval::new(a.min(z), a.max(z)), 0));
    }
    while let Some((s, depth)) = todo.pop() {
        let mut d = [[Interval::ZERO; 2]; 4];
        if let Some(why) = crate::smooth::derivatives(path, s, &mut d).singularity() {
            let (l, r) = s.bisect();
            if depth < ROUGH_DEPTH && l.width() > 0.0 && r.width() > 0.0 {
                todo.extend([(l, depth + 1), (r, depth + 1)]);
                continue;
            }
            return Err(format!(
                "the path is not known to be C³ on {}, so α̇ and Φ Θ̂ are not bounded there",
                crate::smooth::describe(s, why)
            ));
        }
        let p = piece(b, &d, s2);
        for (x, y) in best.iter_mut().zip(p) {
            *x = if y.is_nan() && s2.is_some() { f64::INFINITY } else { x.max(y) };
        }
    }
    Ok(best)
}

/// An enclosure of ω₀' over `[0, t_end]`, from ω₀'s interval enclosure on
/// `T_PIECES` pieces (s̈₀ and ϖ̇ need it), or why there is none.
pub(crate) fn omega0_prime(p: &crate::problem::Problem, t_end: f64) -> Result<Interval, String> {
    let omega0 = p.interval_omega0.as_ref().ok_or("ω₀ has no interval enclosure")?;
    let mut om1: Option<Interval> = None;
    for k in 0..T_PIECES {
        let a = t_end * k as f64 / T_PIECES as f64;
        let z = if k + 1 == T_PIECES { t_end } else { t_end * (k + 1) as f64 / T_PIECES as f64 };
        let (e, smooth) = omega0
            .eval_derivative_interval(Interval::new(a, z), 1)
            .filter(|(e, _)| e.is_finite())
            .ok_or("ω₀' has no finite interval enclosure on [0, t_end] (s̈₀ and ϖ̇ need it)")?;
        if let Some(why) = smooth.singularity() {
            return Err(format!(
                "ω₀ is not known to be C¹ on t ∈ [{a}, {z}] ({why}), so ω₀' (s̈₀ and ϖ̇ need it) is not bounded there"
            ));
        }
        om1 = Some(om1.map_or(e, |h| h.hull(e)));
    }
    Ok(om1.unwrap_or(Interval::ZERO))
}

/// The inputs of the dynamic G, or why they are not certified.
pub(crate) fn inputs(cx: &Context<'_>, common: &Common) -> Result<DynamicInputs, String> {
    let p = cx.problem;
    let f = &p.formation;
    let Some(dynamics) = p.dynamics.as_ref() else { return Err("kinematic controller".into()) };
    if let Some(m) = &common.missing {
        return Err(m.clone());
    }
    let c2 = common.c2.ok_or("no level c₂ of V₂")?;
    if !c2.is_finite() {
        return Err("the level c₂ = V₂(t₀) is not finite".into());
    }
    let r = common.radius();
    let pi = Interval::PI.hi();
    let th_b = r.min(pi);
    let sync = &f.sync;
    let factor = (Interval::ONE - sync.kappa1) * (Interval::ONE - sync.kappa3);
    let w_lo = (Interval::point(common.w_lo) * factor).lo();
    let p0 = Interval::new(w_lo.min(common.w_hi), common.w_hi);
    let eps = sync.eps_omega;
    let sdot = p0 + Interval::new(-eps, eps);
    let th = Interval::new(-th_b, th_b);
    let sinc_lo = (Interval::point(th_b).sin() / th_b).lo();
    let w = &sync.weights;
    let om1 = omega0_prime(p, cx.t_range.1)?;
    let mut boxes = Vec::new();
    for (i, (robot, d)) in f.robots.iter().zip(dynamics).enumerate() {
        let off_diagonal = (0..6).any(|a| (0..6).any(|b| a != b && d.gain[(a, b)] != 0.0));
        if off_diagonal {
            return Err(format!(
                "the adaptation gain Γ of {} is not diagonal: projection (a) may fail, so Θ̂ has no certified bound",
                robot.name
            ));
        }
        let m = |j: usize| (Interval::point(d.bounds[j].centre) - d.bounds[j].radius).lo();
        let nu = |mkk: f64| {
            if mkk > 0.0 {
                Ok(((Interval::point(c2) * 2.0) / mkk).sqrt().hi())
            } else {
                Err(format!("the parameter box of {} allows M̄ᵢᵢ ≤ 0", robot.name))
            }
        };
        let nu_e = [nu(m(1))?, nu(m(2))?];
        let theta_hat: [Interval; 6] = std::array::from_fn(|j| {
            let b = &d.bounds[j];
            let wdt = Interval::point(b.radius) + b.layer;
            Interval::new((Interval::point(b.centre) - wdt).lo(), (Interval::point(b.centre) + wdt).hi())
        });
        if !common.paths.get(i).is_some_and(Option::is_some) {
            return Err(format!("robot {} has no certified path bounds", robot.name));
        }
        boxes.push(Boxes {
            xe: Interval::new(-r, r),
            ye: Interval::new(-r, r),
            th,
            nu_e: nu_e.map(|n| Interval::new(-n, n)),
            theta_hat,
            k1: robot.gains.k1,
            k2: robot.gains.k2,
            p0,
            sdot,
            cos: th.cos(),
            sin: th.sin(),
            sinc: Interval::new(sinc_lo.min(1.0), 1.0),
            weights: [w.gx, w.gy, w.gtheta],
        });
    }
    let path = |i: usize| p.interval_paths.get(i).and_then(|x| x.as_ref());
    // Q̇ = 2 Σ (gx x_e ẋ_e + gy y_e ẏ_e + gθ θ_e θ̇_e), then s̈₀ = d/dt (20):
    // ω₀' R T + ω₀ R' T − ω₀ R κ3 sech²(Q) Q̇, R ∈ [1 − κ1, 1], R' ∈ [0, κ1κ2], T ∈ [1 − κ3, 1].
    let mut q_sum = Interval::ZERO;
    let mut first = Vec::new();
    for (i, b) in boxes.iter().enumerate() {
        let ip = path(i).ok_or("a robot has no interval enclosure of its path")?;
        let s = sup_over_s(b, ip.as_ref(), cx.s_range, None)?;
        q_sum += s[0];
        first.push(s);
    }
    let q_dot = (q_sum * 2.0).hi();
    if !q_dot.is_finite() {
        return Err("Q̇ has no finite bound over B (third path derivatives not enclosed?)".into());
    }
    let ramp = Interval::new((Interval::ONE - sync.kappa1).lo(), 1.0);
    let ramp_dot = Interval::new(0.0, (Interval::point(sync.kappa1) * sync.kappa2).hi());
    let tq = Interval::new((Interval::ONE - sync.kappa3).lo(), 1.0);
    let om = Interval::new(common.w_lo.min(common.w_hi), common.w_hi);
    let s2 = om1 * ramp * tq + om * ramp_dot * tq
        - om * ramp * sync.kappa3 * Interval::new(0.0, 1.0) * Interval::new(-q_dot, q_dot);
    if !s2.is_finite() {
        return Err("s̈₀ has no finite bound over B".into());
    }
    let mut robots = Vec::new();
    let mut extras = Vec::new();
    for (i, (b, robot)) in boxes.iter().zip(&f.robots).enumerate() {
        let d = &dynamics[i];
        let ip = path(i).ok_or("a robot has no interval enclosure of its path")?;
        let s = sup_over_s(b, ip.as_ref(), cx.s_range, Some(s2))?;
        if s.iter().any(|x| !x.is_finite()) {
            return Err(format!(
                "the bounds on α̇ and Φ Θ̂ of {} over B are not finite (third path derivatives not enclosed?)",
                robot.name
            ));
        }
        // B̄⁻¹ = [[b₂₂, −b₁₂], [−b₂₁, b₁₁]] / det, enclosed.
        let bb = |a: usize, c: usize| Interval::point(d.b_bar[(a, c)]);
        let det = bb(0, 0) * bb(1, 1) - bb(0, 1) * bb(1, 0);
        if det.contains_zero() {
            return Err(format!("B̄ of {} is not invertible", robot.name));
        }
        let binv = [
            [(bb(1, 1) / det).mag(), (bb(0, 1) / det).mag()],
            [(bb(1, 0) / det).mag(), (bb(0, 0) / det).mag()],
        ];
        let nu_e = [b.nu_e[0].hi(), b.nu_e[1].hi()];
        robots.push(RobotTorque {
            name: robot.name.clone(),
            binv,
            nu_e,
            phi_theta: [s[5], s[6]],
            err: [r, th_b],
            tau_max: robot.limits.tau_max,
            file_k1: [d.k1[(0, 0)], d.k1[(1, 1)]],
        });
        let pr = common.paths[i].expect("checked above");
        let ffv = (Interval::point(pr.v_max()) * common.w_hi).hi();
        let ffw = (Interval::point(pr.w_abs_max()) * common.w_hi).hi();
        let v_bound = (Interval::point(r) * robot.gains.k1 + ffv + nu_e[0]).hi();
        let turn = linear_max_over_ball_box(robot.gains.k2, ffv, r).map(|m| m.upper).unwrap_or_else(|_| {
            (Interval::point(r) * (Interval::point(robot.gains.k2).sqr() + Interval::point(ffv).sqr()).sqrt())
                .hi()
        });
        let omega_bound = (Interval::point(turn) + ffw + nu_e[1]).hi();
        extras.push(RobotExtras {
            alpha: [first[i][1], first[i][2]],
            alpha_dot: [s[3], s[4]],
            v_bound,
            omega_bound,
            v_max: robot.limits.v_max,
            omega_max: robot.limits.omega_max,
        });
    }
    Ok(DynamicInputs {
        lp: TorqueProblem { robots, k1_box: K1_BOX },
        extras,
        s0_ddot: (s2.lo(), s2.hi()),
        omega0_prime: (om1.lo(), om1.hi()),
        q_dot,
    })
}

/// The v and ω limits, which K1 cannot change: conflicts when a bound exceeds its limit.
pub(crate) fn speed_conflicts(inp: &DynamicInputs) -> Vec<Conflict> {
    let mut out = Vec::new();
    for (rb, ex) in inp.lp.robots.iter().zip(&inp.extras) {
        if let Some(v) = ex.v_max.filter(|&v| ex.v_bound > v) {
            out.push(Conflict {
                limit: "v_max",
                robot: Some(rb.name.clone()),
                value: v,
                needed: ex.v_bound,
                message: format!(
                    "v_max = {v} is below the bound {:.4} = |α_v| + |ν_ev| (k1 sqrt(2c₂) + V̄W̄ + sqrt(2c₂/M̄11), |ν_ev| ≤ {:.4}) on the speed of {}, which K1 cannot change, by {:.4}",
                    ex.v_bound,
                    rb.nu_e[0],
                    rb.name,
                    ex.v_bound - v
                ),
            });
        }
        if let Some(w) = ex.omega_max.filter(|&w| ex.omega_bound > w) {
            out.push(Conflict {
                limit: "omega_max",
                robot: Some(rb.name.clone()),
                value: w,
                needed: ex.omega_bound,
                message: format!(
                    "omega_max = {w} is below the bound {:.4} = |α_ω| + |ν_eω| (|ν_eω| ≤ {:.4}) on the turn rate of {}, which K1 cannot change, by {:.4}",
                    ex.omega_bound,
                    rb.nu_e[1],
                    rb.name,
                    ex.omega_bound - w
                ),
            });
        }
    }
    out
}

/// Whether the file declares any limit G uses.
pub(crate) fn has_limits(cx: &Context<'_>) -> bool {
    cx.problem
        .formation
        .robots
        .iter()
        .any(|r| r.limits.tau_max.is_some() || r.limits.v_max.is_some() || r.limits.omega_max.is_some())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// EtsRo's B̄⁻¹ = (r/2)[[1, 1/b], [1, −1/b]] with r = 0.04, b = 0.1.
    fn one(tau: f64) -> TorqueProblem {
        TorqueProblem {
            robots: vec![RobotTorque {
                name: "r1".into(),
                binv: [[0.02, 0.2], [0.02, 0.2]],
                nu_e: [0.5, 2.0],
                phi_theta: [5.0, 1.0],
                err: [0.3, 0.2],
                tau_max: Some(tau),
                file_k1: [1.0, 1.0],
            }],
            k1_box: K1_BOX,
        }
    }

    #[test]
    fn the_lp_matches_its_closed_form_on_one_robot() {
        // A = (0.02·0.5, 0.2·2) = (0.01, 0.4); G = 0.02·5.3 + 0.2·1.2 = 0.346;
        // t* = (1 − 0.346) / 0.41 = 1.59512...
        let g = one(1.0);
        let want = (1.0 - 0.346) / 0.41;
        let TorqueAnswer::Feasible(c) = g.solve().unwrap() else { panic!() };
        assert!((c[0].t_star - want).abs() < 1e-12, "{c:?}");
        assert!((c[0].lp - want).abs() < 1e-6, "{c:?}");
        assert_eq!(c[0].chosen, [1.595, 1.595]);
        assert!(g.robots[0].holds(c[0].chosen));
        assert!(!g.robots[0].holds([want * 1.001, want * 1.001]));
        // A loose limit: the box's upper end.
        let TorqueAnswer::Feasible(c) = one(100.0).solve().unwrap() else { panic!() };
        assert_eq!(c[0].chosen, [K1_BOX.1, K1_BOX.1]);
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(48))]
        /// Random robots with different wheels: Clarabel's optimum is the closed form,
        /// and infeasibility is reported exactly when the closed form has no K1.
        #[test]
        fn the_lp_agrees_with_the_closed_form(
            b in proptest::array::uniform4(0.005f64..0.5),
            nu in proptest::array::uniform2(0.01f64..3.0),
            ff in proptest::array::uniform2(0.0f64..5.0),
            tau in 0.05f64..3.0,
        ) {
            let g = TorqueProblem {
                robots: vec![RobotTorque {
                    name: "r".into(),
                    binv: [[b[0], b[1]], [b[2], b[3]]],
                    nu_e: nu,
                    phi_theta: ff,
                    err: [0.1, 0.1],
                    tau_max: Some(tau),
                    file_k1: [1.0, 1.0],
                }],
                k1_box: K1_BOX,
            };
            let cf = g.closed_form()[0];
            // Away from the box's ends, where the answer is decided by a hair.
            let t = g.robots[0].t_limit();
            proptest::prop_assume!((t - K1_BOX.0).abs() > 1e-3 && (t - K1_BOX.1).abs() > 1e-3);
            match g.solve().unwrap() {
                TorqueAnswer::Feasible(c) => {
                    let t = cf.expect("feasible LP, feasible closed form");
                    proptest::prop_assert!((c[0].lp - t).abs() <= 1e-5 * (1.0 + t));
                    proptest::prop_assert!(g.robots[0].holds(c[0].chosen));
                }
                TorqueAnswer::Infeasible(cs) => {
                    proptest::prop_assert!(cf.is_none());
                    proptest::prop_assert!(cs.iter().all(|c| c.needed > tau));
                }
            }
        }
    }

    #[test]
    fn explains_an_infeasible_torque_limit() {
        // Feed-forward alone: 0.02·5 + 0.2·1 = 0.3 N·m > 0.25.
        let TorqueAnswer::Infeasible(cs) = one(0.25).solve().unwrap() else { panic!() };
        assert_eq!(cs.len(), 1, "{cs:?}");
        assert_eq!(cs[0].limit, "tau_max");
        assert!(
            cs[0].message.starts_with(
                "tau_max = 0.25 N·m on each wheel of r1 is below the 0.3000 N·m that the feed-forward Φ Θ̂ term of (34) needs along the run whatever K1, by 0.0500 N·m"
            ),
            "{}",
            cs[0].message
        );
        // Feed-forward and feedback: 0.3 + 0.046 = 0.346 > 0.34 > 0.3.
        let TorqueAnswer::Infeasible(cs) = one(0.34).solve().unwrap() else { panic!() };
        assert!(
            cs[0].message.contains(
                "the 0.3460 N·m that the feed-forward Φ Θ̂ (0.3000) and the (x_e, θ_e) feedback (0.0460)"
            ),
            "{}",
            cs[0].message
        );
        // Different wheels: only the left one conflicts.
        let mut g = one(0.3465);
        g.robots[0].binv = [[0.02, 0.1], [0.02, 0.2]];
        let TorqueAnswer::Infeasible(cs) = g.solve().unwrap() else { panic!() };
        assert_eq!(cs.len(), 1, "{cs:?}");
        assert!(cs[0].message.contains("on the left wheel of r1 is below the 0.3501 N·m that (34) needs at the smallest K1 = diag(0.01, 0.01)"), "{}", cs[0].message);
    }
}
