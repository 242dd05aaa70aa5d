//! `formation tune` (issue 8): search the G-feasible gains (docs/theory.md section 8) for the
//! largest certified local rate α of U — not the paper's `min(k1, k2, ε_ω)`
//! (erratum 8). α is flat over large regions (capped by the slowest mode), so among
//! gains within 5 % of the best α the ones nearest the file's own are chosen. The
//! search ranks a grid by the vertex eigenvalue bound (cheap, an upper bound on α),
//! then certifies candidates with U. On a dynamic file: k1, k2, ε_ω by U on the
//! kinematic part, then K1 by the LP of the dynamic G (`torque`) with those gains
//! (c₂ and the Φ bound recomputed); the file's k1, k2, ε_ω if they leave no K1.

use serde_json::{json, Value};
use thiserror::Error;

use formation_core::interval::Interval;
use formation_core::Scenario;

use super::gains::{GainAnswer, GainProblem, Objective, EPS_LO, K_BOX, MARGIN};
use super::local_rate::{certify, Linearisation, Rate, RateFailure};
use super::torque::{self, TorqueAnswer};
use super::Common;
use crate::context::Context;
use crate::control::Control;
use crate::options::{VerifyError, VerifyOptions};
use crate::problem::Problem;

/// Grid points per gain axis of the search.
const GRID: usize = 14;
/// Candidates certified with U at most.
const MAX_CERTIFIED: usize = 4;
/// Gains within this fraction of the best α count as equally good.
const FLAT: f64 = 0.05;

/// Why `tune` could not answer: the scenario's ranges or a missing certificate input
/// (input errors), or no candidate certified (a numerical failure).
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum TuneError {
    /// The file's ranges or ω₀ are unusable, as for `verify`.
    #[error(transparent)]
    Verify(#[from] VerifyError),
    /// A certificate input is missing (e.g. no interval enclosure).
    #[error("cannot certify: {what}")]
    Uncertified {
        /// What is missing.
        what: String,
    },
    /// No candidate could be certified by U.
    #[error("no candidate gains could be certified: {what}")]
    NoCertificate {
        /// The last failure.
        what: String,
    },
    /// The caller's cancel flag was set ([`crate::Control`]): no gains, since a
    /// search cut short certifies nothing.
    #[error("cancelled while {step}: no gains")]
    Cancelled {
        /// The step under way when the flag was seen (e.g. `certifying candidate 2 of 5 (U)`).
        step: String,
    },
}

/// Gains found by `tune`.
#[derive(Clone, Debug, PartialEq)]
pub struct TunedGains {
    /// k1 for every robot.
    pub k1: f64,
    /// k2 for every robot.
    pub k2: f64,
    /// ε_ω.
    pub eps_omega: f64,
    /// Certified α with these gains (U, re-checked).
    pub alpha: f64,
    /// Certified α with the file's gains, if U certified one.
    pub alpha_file: Option<f64>,
    /// The best certified α seen (the chosen gains are within 5 % of it).
    pub alpha_best: f64,
    /// Ultimate bound per unit actuation error (x_e, y_e, θ_e, σ), worst robot.
    pub ultimate: Option<[f64; 4]>,
    /// B: the level c and sqrt(2c), and the horizon T*.
    pub c: f64,
    /// `sqrt(2c)`.
    pub radius: f64,
    /// T*.
    pub t_star: f64,
    /// The limits that bound the search, in words.
    pub limits: Vec<String>,
    /// The search box used: k1, k2, ε_ω.
    pub boxes: [(f64, f64); 3],
}

/// K1 chosen by `tune` on a dynamic file (certificate G's LP, docs/theory.md section 8).
#[derive(Clone, Debug, PartialEq)]
pub struct TunedK1 {
    /// The chosen diag(K1), the same for every robot: the smallest of the robots'
    /// largest certified min diag(K1), rounded down (the feasible sets are down-closed).
    pub k1_diag: [f64; 2],
    /// Per robot: name, largest certified min diag(K1) (`None` without tau_max), file's diag(K1).
    pub robots: Vec<(String, Option<f64>, [f64; 2])>,
    /// The kept kinematic gains of the first robot: k1, k2, and ε_ω.
    pub kinematic: (f64, f64, f64),
    /// B: c₂ and sqrt(2c₂).
    pub c2: f64,
    /// `sqrt(2c₂)`.
    pub radius: f64,
    /// T*.
    pub t_star: f64,
    /// The limits that bound K1, in words.
    pub limits: Vec<String>,
    /// The K1 box.
    pub k1_box: (f64, f64),
    /// k1, k2, ε_ω chosen by U on the kinematic part (`None`: the file's are kept).
    pub tuned: Option<TunedGains>,
}

/// `tune`'s answer.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum TuneOutcome {
    /// Gains found.
    Found(TunedGains),
    /// Dynamic file: K1 found, k1, k2, ε_ω kept.
    Dynamic(TunedK1),
    /// The limits cannot be met (a result, not an error), with the explanations.
    Infeasible(Vec<String>),
}

impl TuneOutcome {
    /// The answer as JSON.
    pub fn to_json(&self) -> Value {
        match self {
            TuneOutcome::Found(g) => json!({
                "tool": "formation tune",
                "feasible": true,
                "k1": g.k1,
                "k2": g.k2,
                "eps_omega": g.eps_omega,
                "alpha": g.alpha,
                "alpha_file": g.alpha_file,
                "alpha_best": g.alpha_best,
                "ultimate_bound_per_unit_d": g.ultimate.map(|u| json!({"xe": u[0], "ye": u[1], "thetae": u[2], "s_minus_s0": u[3]})),
                "c": g.c,
                "radius": g.radius,
                "horizon_t_star": g.t_star,
                "limits": g.limits,
                "boxes": { "k1": [g.boxes[0].0, g.boxes[0].1], "k2": [g.boxes[1].0, g.boxes[1].1], "eps_omega": [g.boxes[2].0, g.boxes[2].1] },
            }),
            TuneOutcome::Dynamic(g) => json!({
                "tool": "formation tune",
                "controller": "dynamic",
                "feasible": true,
                "K1": g.k1_diag,
                "robots": g.robots.iter().map(|(n, t, f)| json!({ "robot": n, "largest_min_K1": t, "file_K1": f })).collect::<Vec<_>>(),
                "k1": g.kinematic.0,
                "k2": g.kinematic.1,
                "eps_omega": g.kinematic.2,
                "c2": g.c2,
                "radius": g.radius,
                "horizon_t_star": g.t_star,
                "limits": g.limits,
                "boxes": { "K1": [g.k1_box.0, g.k1_box.1] },
                "kinematic_tuned": g.tuned.is_some(),
                "alpha": g.tuned.as_ref().map(|t| t.alpha),
                "alpha_file": g.tuned.as_ref().and_then(|t| t.alpha_file),
            }),
            TuneOutcome::Infeasible(why) => {
                json!({ "tool": "formation tune", "feasible": false, "explanation": why })
            }
        }
    }

    /// The answer as a `.formation` fragment (comments carry the justification).
    pub fn fragment(&self, gamma: f64) -> String {
        match self {
            TuneOutcome::Found(g) => {
                let mut s = String::new();
                s += &format!(
                    "// formation tune: certified local rate α = {:.6} (U, docs/theory.md section 8; local, linearisation)\n",
                    g.alpha
                );
                if let Some(a) = g.alpha_file {
                    s += &format!("// with the file's gains α = {a:.6}\n");
                }
                s += &format!(
                    "// best α found {:.6}; these gains are within 5 % of it and nearest the file's\n",
                    g.alpha_best
                );
                s += &format!(
                    "// bounds (B): V(t₀) ≤ c = {:.6}, so |x_e|, |y_e| ≤ {:.4}, for t ≤ T* = {:.2}\n",
                    g.c, g.radius, g.t_star
                );
                if let Some(u) = g.ultimate {
                    s += &format!(
                        "// ultimate bound per unit actuation error: |x_e| ≤ {:.4}, |y_e| ≤ {:.4}, |θ_e| ≤ {:.4}, |s − s₀| ≤ {:.4}\n",
                        u[0], u[1], u[2], u[3]
                    );
                }
                for l in &g.limits {
                    s += &format!("// {l}\n");
                }
                s += &format!(
                    "controller kinematic {{ k1 = {}; k2 = {}; gamma = {gamma} }}\n",
                    fmt(g.k1),
                    fmt(g.k2)
                );
                s += &format!("// in sync {{ ... }}:\n//   eps_omega = {}\n", fmt(g.eps_omega));
                s
            }
            TuneOutcome::Dynamic(g) => {
                let mut s = "// formation tune (dynamic controller): K1 from the LP of certificate G (docs/theory.md section 8)\n".to_string();
                match &g.tuned {
                    Some(t) => {
                        s += &format!(
                            "// k1, k2, ε_ω: certified local rate α = {:.6} of U on the kinematic part (local, linearisation, ν_e = 0)\n",
                            t.alpha
                        );
                        if let Some(a) = t.alpha_file {
                            s += &format!("// with the file's gains α = {a:.6}\n");
                        }
                    }
                    None => s += "// k1, k2, ε_ω are the file's\n",
                }
                s += &format!(
                    "// bounds (B): V₂(t₀) ≤ c₂ = {:.6}, so |x_e|, |y_e| ≤ {:.4}, for t ≤ T* = {:.2}\n",
                    g.c2, g.radius, g.t_star
                );
                for l in &g.limits {
                    s += &format!("// {l}\n");
                }
                s += "// in controller dynamic { ... }:\n";
                s += &format!("k1 = {}; k2 = {}\n", fmt(g.kinematic.0), fmt(g.kinematic.1));
                s += &format!("K1 = diag({}, {})\n", fmt(g.k1_diag[0]), fmt(g.k1_diag[1]));
                s += &format!("// in sync {{ ... }}:\n//   eps_omega = {}\n", fmt(g.kinematic.2));
                s
            }
            TuneOutcome::Infeasible(why) => {
                let mut s = "// formation tune: no gains meet the limits\n".to_string();
                for w in why {
                    s += &format!("// {w}\n");
                }
                s
            }
        }
    }
}

/// A gain printed exactly (it is already rounded by [`round_down`]).
fn fmt(x: f64) -> String {
    format!("{x}")
}

/// `x` rounded down to 4 significant digits (smaller gains keep the input bounds and
/// (21)), but not below `lo`; the certificates are then computed for this value.
fn round_down(x: f64, lo: f64) -> f64 {
    if x.is_nan() || x <= 0.0 {
        return x;
    }
    let scale = 10f64.powi(3 - x.log10().floor() as i32);
    let r: f64 = format!("{}", (x * scale).floor() / scale).parse().unwrap_or(x);
    if r >= lo {
        r
    } else {
        lo
    }
}

/// A log-spaced grid on `[lo, hi]`.
fn grid(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    if hi.is_nan() || hi <= lo {
        return vec![lo];
    }
    (0..n).map(|k| lo * (hi / lo).powf(k as f64 / (n - 1) as f64)).collect()
}

/// The steps of a search, for progress and for naming where a cancel stopped it.
struct Steps<'c, 'a> {
    control: &'c mut Control<'a>,
    done: usize,
    total: usize,
    current: String,
}

impl<'c, 'a> Steps<'c, 'a> {
    fn new(control: &'c mut Control<'a>, total: usize) -> Self {
        Steps { control, done: 0, total, current: String::new() }
    }

    /// Starts step `what`, or stops the search if the caller's flag is set.
    fn begin(&mut self, what: impl Into<String>) -> Result<(), TuneError> {
        self.current = what.into();
        self.check()
    }

    /// `Err(Cancelled)` naming the current step if the flag is set (its loops may
    /// have been cut short: nothing computed in it may be used).
    fn check(&self) -> Result<(), TuneError> {
        if self.control.cancelled() {
            return Err(self.stopped());
        }
        Ok(())
    }

    /// The search stopped by the caller's flag in the current step.
    fn stopped(&self) -> TuneError {
        TuneError::Cancelled { step: self.current.clone() }
    }

    /// Ends the current step and reports it.
    fn end(&mut self) {
        self.done += 1;
        self.total = self.total.max(self.done);
        self.control.report(self.done, self.total, &self.current);
    }

    /// `n` planned steps will not run.
    fn skip(&mut self, n: usize) {
        self.total = self.total.saturating_sub(n).max(self.done);
    }
}

/// Steps of the kinematic search: bounds, gain set, grid, up to [`MAX_CERTIFIED`]
/// candidates and the best, the chosen gains, the file's.
const KINEMATIC_STEPS: usize = 3 + 1 + MAX_CERTIFIED + 2;

/// Runs `tune` on a scenario: returns the gains (writing them into a file is the
/// language's job).
pub fn tune(scenario: &Scenario) -> Result<TuneOutcome, TuneError> {
    tune_with(scenario, Control::default())
}

/// [`tune`] watched and stoppable: `control`'s progress gets `(done, total, step)`
/// after each step of the search (the bounds, the gain set, the grid, each candidate
/// certified by U, the torque LP), and its [`formation_core::Cancel`] flag stops the
/// search at its next box, bisection step or candidate with [`TuneError::Cancelled`]
/// and no gains. With the default control the answer is [`tune`]'s.
pub fn tune_with(scenario: &Scenario, mut control: Control<'_>) -> Result<TuneOutcome, TuneError> {
    let problem = Problem::from_scenario(scenario);
    let options = VerifyOptions::default();
    let dynamic = problem.dynamics.is_some();
    let cancel = control.cancel.clone();
    let mut steps = Steps::new(&mut control, KINEMATIC_STEPS + if dynamic { 2 } else { 0 });
    steps.begin("bounding the paths (B)")?;
    let (cx, _) = crate::context(&problem, &options, cancel.clone())?;
    let common = cx.common();
    steps.check()?;
    steps.end();
    if !dynamic {
        return tune_in(&cx, &mut steps);
    }
    // Dynamic: k1, k2, ε_ω by U on the kinematic part, then K1 by the LP of G with
    // those gains (c₂ and the Φ bound recomputed); the file's if they leave no K1.
    if let Some(m) = &common.missing {
        return Err(TuneError::Uncertified { what: m.clone() });
    }
    let mut note = None;
    let kinematic = tune_in(&cx, &mut steps);
    if matches!(kinematic, Err(TuneError::Cancelled { .. })) {
        return kinematic;
    }
    match &kinematic {
        Ok(TuneOutcome::Found(_)) => {}
        Ok(TuneOutcome::Infeasible(why)) => {
            note = Some(format!(
                "the kinematic search found no gains ({}): the file's k1, k2, ε_ω are kept",
                why.join("; ")
            ))
        }
        Ok(TuneOutcome::Dynamic(_)) => {}
        Err(e) => {
            note = Some(format!("the kinematic search found no gains ({e}): the file's k1, k2, ε_ω are kept"))
        }
    }
    if let Ok(TuneOutcome::Found(g)) = kinematic {
        let mut p2 = problem.clone();
        for r in &mut p2.formation.robots {
            r.gains.k1 = g.k1;
            r.gains.k2 = g.k2;
        }
        p2.formation.sync.eps_omega = g.eps_omega;
        steps.begin("the torque LP with the tuned gains (G)")?;
        let (cx2, _) = crate::context(&p2, &options, cancel.clone())?;
        let common2 = cx2.common();
        steps.check()?;
        let answer = tune_dynamic(&cx2, common2);
        steps.end();
        let why = match answer {
            Ok(TuneOutcome::Dynamic(mut k)) => {
                k.tuned = Some(g);
                return Ok(TuneOutcome::Dynamic(k));
            }
            Ok(TuneOutcome::Infeasible(why)) => why.join("; "),
            Ok(TuneOutcome::Found(_)) => String::new(),
            Err(e) => e.to_string(),
        };
        note = Some(format!(
            "with the kinematic gains of the best local rate (k1 = {}, k2 = {}, ε_ω = {}, α = {:.6}) there is no certified K1 either: {why}; the file's k1, k2, ε_ω are kept",
            g.k1, g.k2, g.eps_omega, g.alpha
        ));
    }
    steps.begin("the torque LP (G)")?;
    let mut out = tune_dynamic(&cx, common)?;
    steps.end();
    match (&mut out, note) {
        (TuneOutcome::Dynamic(k), Some(n)) => k.limits.push(n),
        (TuneOutcome::Infeasible(why), Some(n)) => why.push(n),
        _ => {}
    }
    Ok(out)
}

fn tune_in(cx: &Context<'_>, steps: &mut Steps<'_, '_>) -> Result<TuneOutcome, TuneError> {
    let p = cx.problem;
    let f = &p.formation;
    let common: &Common = cx.common();
    if let Some(m) = &common.missing {
        return Err(TuneError::Uncertified { what: m.clone() });
    }
    let factor = (Interval::ONE - f.sync.kappa1) * (Interval::ONE - f.sync.kappa3);
    let limit21 = (Interval::point(common.w_lo) * factor).lo();
    let margin = p.tune.margin.unwrap_or(MARGIN);
    let mut k1_box = p.tune.k1.unwrap_or(K_BOX);
    let mut k2_box = p.tune.k2.unwrap_or(K_BOX);
    let eps_hi = (Interval::point(limit21) - margin).lo();
    let mut eps_box = p.tune.eps_omega.unwrap_or((EPS_LO, eps_hi));
    eps_box.1 = eps_box.1.min(eps_hi);
    let mut limits = Vec::new();
    steps.begin("solving for the feasible gains (G)")?;
    // Dynamic: the v and ω limits need |α| + |ν_e| and c₂ of the new gains (`tune` re-checks).
    if let Some(g) = GainProblem::of(cx, common).filter(|_| p.dynamics.is_none()) {
        match g.solve(Objective::NearestFile) {
            Ok(GainAnswer::Infeasible(cs)) => {
                return Ok(TuneOutcome::Infeasible(cs.into_iter().map(|c| c.message).collect()))
            }
            Ok(GainAnswer::Feasible(fs)) => {
                // Uniform gains: the intersection of the robots' boxes.
                for ((a1, b1), (a2, b2)) in &fs.ranges {
                    k1_box = (k1_box.0.max(*a1), k1_box.1.min(*b1));
                    k2_box = (k2_box.0.max(*a2), k2_box.1.min(*b2));
                }
                eps_box = (eps_box.0.max(fs.eps.0), eps_box.1.min(fs.eps.1));
                for rb in &g.robots {
                    if let Some(v) = rb.v_max {
                        limits.push(format!(
                            "{}: v_max = {v}: |v| ≤ k1 sqrt(2c) + V̄W̄ with V̄ = {:.4}, W̄ = {:.4} caps k1 at {:.4} (G)",
                            rb.name, rb.v_bar, g.w_hi, k1_box.1
                        ));
                    }
                    if let Some(w) = rb.omega_max {
                        limits.push(format!(
                            "{}: omega_max = {w}: |ω| ≤ sqrt(2c)‖(k2, V̄W̄)‖ + Ω̄W̄ with Ω̄ = {:.4} caps k2 at {:.4} (G)",
                            rb.name, rb.w_bar, k2_box.1
                        ));
                    }
                }
            }
            Err(e) => return Err(TuneError::NoCertificate { what: e.to_string() }),
        }
    } else if p.dynamics.is_some() {
        limits.push("dynamic controller: k1, k2, ε_ω inside the tune boxes and (21); v, ω and τ checked by G with them".into());
    } else {
        limits.push(
            "no limits { v_max, omega_max } in the file: only the tune boxes and (21) bound the gains".into(),
        );
    }
    steps.end();
    limits.push(format!("(21): ε_ω ≤ W̲(1 − κ1)(1 − κ3) − margin = {eps_hi:.6}"));
    if !(k1_box.0 <= k1_box.1 && k2_box.0 <= k2_box.1 && eps_box.0 <= eps_box.1) {
        return Ok(TuneOutcome::Infeasible(vec![format!(
            "the robots' feasible gain boxes do not intersect (k1 in [{}, {}], k2 in [{}, {}], ε_ω in [{}, {}])",
            k1_box.0, k1_box.1, k2_box.0, k2_box.1, eps_box.0, eps_box.1
        )]));
    }
    let varpi = ((Interval::point(common.w_lo) * (Interval::ONE - f.sync.kappa1)).lo(), common.w_hi);
    // Distinct robots (gamma, path ranges).
    let mut kinds: Vec<(f64, super::PathRanges)> = Vec::new();
    for (r, pr) in f.robots.iter().zip(&common.paths) {
        let pr = pr.expect("checked by missing");
        if !kinds.contains(&(r.gains.gamma, pr)) {
            kinds.push((r.gains.gamma, pr));
        }
    }
    let lins = |k1: f64, k2: f64, e: f64| -> Vec<Linearisation> {
        kinds.iter().map(|(g, pr)| Linearisation::new(k1, k2, *g, e, pr, varpi)).collect()
    };
    let eig = |k: &(f64, f64, f64)| {
        lins(k.0, k.1, k.2).iter().map(Linearisation::vertex_bound).fold(f64::INFINITY, f64::min)
    };
    // A cancelled bisection is no answer: it stops the search (`Err(Err(..))`).
    let certified = |k: &(f64, f64, f64), ultimate: bool| -> Result<Result<Vec<Rate>, String>, ()> {
        let rates: Result<Vec<Rate>, RateFailure> =
            lins(k.0, k.1, k.2).iter().map(|l| certify(l, ultimate, cx.cancel())).collect();
        match rates {
            Err(RateFailure::Cancelled) => Err(()),
            r => Ok(r.map_err(|e| e.to_string())),
        }
    };
    let min_alpha = |rs: &[Rate]| rs.iter().map(|r| r.alpha).fold(f64::INFINITY, f64::min);
    // Rank the grid by the eigenvalue bound.
    steps.begin("ranking the gain grid")?;
    let mut cands: Vec<((f64, f64, f64), f64)> = Vec::new();
    for &k1 in &grid(k1_box.0, k1_box.1, GRID) {
        for &k2 in &grid(k2_box.0, k2_box.1, GRID) {
            for &e in &grid(eps_box.0, eps_box.1, GRID / 2) {
                let k = (k1, k2, e);
                cands.push((k, eig(&k)));
            }
        }
    }
    cands.sort_by(|a, b| b.1.total_cmp(&a.1));
    let best_eig = cands.first().map_or(f64::NEG_INFINITY, |c| c.1);
    steps.end();
    if best_eig.is_nan() || best_eig <= 0.0 {
        return Err(TuneError::NoCertificate {
            what: "no gains in the boxes have a positive eigenvalue bound".into(),
        });
    }
    let file = f.robots.first().map_or((1.0, 1.0), |r| (r.gains.k1, r.gains.k2));
    let dist = |k: &(f64, f64, f64)| {
        (k.0 / file.0).ln().powi(2) + (k.1 / file.1).ln().powi(2) + (k.2 / f.sync.eps_omega).ln().powi(2)
    };
    let best_k = cands[0].0;
    let mut last_err = String::new();
    let mut best: Option<((f64, f64, f64), f64)> = None;
    let mut flat: Vec<(f64, f64, f64)> =
        cands.iter().filter(|c| c.1 >= (1.0 - FLAT) * best_eig).map(|c| c.0).collect();
    flat.sort_by(|a, b| dist(a).total_cmp(&dist(b)));
    let n = 1 + flat.len().min(MAX_CERTIFIED);
    steps.skip(1 + MAX_CERTIFIED - n);
    steps.begin(format!("certifying candidate 1 of {n} (U)"))?;
    match certified(&best_k, false).map_err(|()| steps.stopped())? {
        Ok(rs) => best = Some((best_k, min_alpha(&rs))),
        Err(e) => last_err = e,
    }
    steps.end();
    let mut chosen: Option<((f64, f64, f64), f64)> = None;
    for (i, k) in flat.iter().take(MAX_CERTIFIED).enumerate() {
        steps.begin(format!("certifying candidate {} of {n} (U)", i + 2))?;
        let answer = certified(k, false).map_err(|()| steps.stopped())?;
        steps.end();
        match answer {
            Ok(rs) => {
                let a = min_alpha(&rs);
                if best.is_none_or(|b| a > b.1) {
                    best = Some((*k, a));
                }
                if best.is_some_and(|b| a >= (1.0 - FLAT) * b.1) {
                    chosen = Some((*k, a));
                    steps.skip(n - 2 - i);
                    break;
                }
            }
            Err(e) => last_err = e,
        }
    }
    let Some((best_k, best_a)) = best else {
        return Err(TuneError::NoCertificate { what: last_err });
    };
    let (k, _) = chosen.unwrap_or((best_k, best_a));
    let k = (round_down(k.0, k1_box.0), round_down(k.1, k2_box.0), round_down(k.2, eps_box.0));
    steps.begin("certifying the chosen gains (U)")?;
    let rates = certified(&k, true)
        .map_err(|()| steps.stopped())?
        .map_err(|what| TuneError::NoCertificate { what })?;
    steps.end();
    let alpha = min_alpha(&rates);
    let ultimate =
        rates.iter().filter_map(|r| r.ultimate).reduce(|a, b| std::array::from_fn(|i| a[i].max(b[i])));
    // The file's own α, for comparison.
    steps.begin("certifying the file's gains (U)")?;
    let alpha_file = {
        let rs: Result<Vec<Rate>, _> = f
            .robots
            .iter()
            .zip(&common.paths)
            .map(|(r, pr)| {
                let pr = pr.expect("checked");
                certify(
                    &Linearisation::new(r.gains.k1, r.gains.k2, r.gains.gamma, f.sync.eps_omega, &pr, varpi),
                    false,
                    cx.cancel(),
                )
            })
            .collect();
        rs.ok().map(|rs| min_alpha(&rs))
    };
    steps.check()?;
    steps.end();
    Ok(TuneOutcome::Found(TunedGains {
        k1: k.0,
        k2: k.1,
        eps_omega: k.2,
        alpha,
        alpha_file,
        alpha_best: best_a.max(alpha),
        ultimate,
        c: common.c(),
        radius: common.radius(),
        t_star: common.t_star,
        limits,
        boxes: [k1_box, k2_box, eps_box],
    }))
}

/// K1 for a dynamic file with its k1, k2, ε_ω as they are in `cx` (the dynamic G of
/// section 8 fixes them; c₂ and the bound on Φ depend on them): the LP's largest
/// min diag(K1) (`torque`); without tau_max nothing bounds K1 and the file's is kept.
fn tune_dynamic(cx: &Context<'_>, common: &Common) -> Result<TuneOutcome, TuneError> {
    let f = &cx.problem.formation;
    let inp = torque::inputs(cx, common).map_err(|what| TuneError::Uncertified { what })?;
    let speed = torque::speed_conflicts(&inp);
    let answer = inp.lp.solve().map_err(|e| TuneError::NoCertificate { what: e.to_string() })?;
    let choices = match answer {
        TorqueAnswer::Infeasible(cs) => {
            return Ok(TuneOutcome::Infeasible(speed.into_iter().chain(cs).map(|c| c.message).collect()))
        }
        TorqueAnswer::Feasible(c) if speed.is_empty() => c,
        TorqueAnswer::Feasible(_) => {
            return Ok(TuneOutcome::Infeasible(speed.into_iter().map(|c| c.message).collect()))
        }
    };
    let lp = &inp.lp;
    let mut limits = Vec::new();
    let mut robots = Vec::new();
    let mut k = f64::INFINITY;
    for ((rb, ex), c) in lp.robots.iter().zip(&inp.extras).zip(&choices) {
        robots.push((rb.name.clone(), rb.tau_max.map(|_| c.t_star), rb.file_k1));
        if let Some(t) = rb.tau_max {
            k = k.min(c.chosen[0]);
            let a = rb.coef(0);
            limits.push(format!(
                "{}: tau_max = {t} N·m: |τ| ≤ |B̄⁻¹|(K1|ν_e| + |ΦΘ̂| + |(x_e, θ_e)|) ≤ {:.6} K1_v + {:.6} K1_ω + {:.4} caps min diag(K1) at {:.4} (G)",
                rb.name, a[0], a[1], rb.constant(0), c.t_star
            ));
        }
        if let Some(v) = ex.v_max {
            limits.push(format!(
                "{}: v_max = {v}: |v| ≤ |α_v| + |ν_ev| ≤ {:.4}, whatever K1 (G)",
                rb.name, ex.v_bound
            ));
        }
        if let Some(w) = ex.omega_max {
            limits.push(format!(
                "{}: omega_max = {w}: |ω| ≤ |α_ω| + |ν_eω| ≤ {:.4}, whatever K1 (G)",
                rb.name, ex.omega_bound
            ));
        }
    }
    let k1_diag = if k.is_finite() {
        if !lp.robots.iter().all(|r| r.holds([k, k])) {
            return Err(TuneError::NoCertificate {
                what: format!("K1 = diag({k}, {k}) failed the re-check"),
            });
        }
        [k, k]
    } else {
        limits.push("no tau_max in the file: nothing bounds K1, the file's is kept".into());
        lp.robots.first().map_or([1.0, 1.0], |r| r.file_k1)
    };
    let first = f.robots.first().map_or((0.0, 0.0), |r| (r.gains.k1, r.gains.k2));
    Ok(TuneOutcome::Dynamic(TunedK1 {
        k1_diag,
        robots,
        kinematic: (first.0, first.1, f.sync.eps_omega),
        c2: common.c(),
        radius: common.radius(),
        t_star: common.t_star,
        limits,
        k1_box: lp.k1_box,
        tuned: None,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rounds_down_to_four_digits() {
        assert_eq!(round_down(2.345678, 0.01), 2.345);
        assert_eq!(round_down(0.0123456, 0.01), 0.01234);
        assert_eq!(round_down(0.0100001, 0.0100001), 0.0100001);
    }
}
