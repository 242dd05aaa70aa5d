//! `formation tune` (issue 8): search the G-feasible gains (docs/theory.md section 8) for the
//! largest certified local rate α of U — not the paper's `min(k1, k2, ε_ω)`
//! (erratum 8). α is flat over large regions (capped by the slowest mode), so among
//! gains within 5 % of the best α the ones nearest the file's own are chosen. The
//! search ranks a grid by the vertex eigenvalue bound (cheap, an upper bound on α),
//! then certifies candidates with U. On a dynamic file: k1, k2, ε_ω by U on the
//! kinematic part, then K1 by the LP of the dynamic G (`torque`) with those gains
//! (c₂ and the Φ bound recomputed); the file's k1, k2, ε_ω if they leave no K1.
//!
//! On a sampled file that S can describe (docs/theory.md section 10) the rate is S's
//! α_S at the file's T and D instead (`Goal`): the grid is ranked by the frozen cap
//! `−ln ρ(M(p))/T` on a coarse p-grid, the candidates are rounded as they will be
//! written and proved by S, so the chosen gains are proved as printed. On a dynamic
//! file S uses the file's model and K1 (S does not describe a loop with `tau_max`, so
//! there U's α is used, and the limits say so).

use std::sync::{Arc, Mutex};

use serde_json::{json, Value};
use thiserror::Error;

use formation_core::interval::Interval;
use formation_core::parallel::{parallel_map, thread_count, with_threads};
use formation_core::Scenario;

use super::gains::{GainAnswer, GainProblem, Objective, EPS_LO, K_BOX, MARGIN};
use super::local_rate::{certify, Linearisation, RateFailure};
use super::sampled::{self, Plant, SampledFailure, SampledLoop, SampledRate};
use super::torque::{self, TorqueAnswer};
use super::Common;
use crate::context::Context;
use crate::control::Control;
use crate::options::{VerifyError, VerifyOptions};
use crate::problem::Problem;
use crate::rounding;

/// Grid points per gain axis of the search.
const GRID: usize = 14;
/// Candidates certified with U at most.
const MAX_CERTIFIED: usize = 4;
/// Gains within this fraction of the best α count as equally good.
const FLAT: f64 = 0.05;
/// Relative distance from the best cap, or from the flat threshold, within which S's
/// floating-point caps are computed again from the enclosed maps. A cap `−ln ρ/T`
/// carries the radius's relative error (about 1e-13) divided by `−ln ρ`: about 1e-8 at
/// etsro-sampled's ρ = 0.99998. Only the ranking reads the caps; every candidate it
/// picks is proved as before.
const CAP_TIE: f64 = 1e-6;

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
    /// Certified α with these gains (U, re-checked; or S's α_S, proved, when
    /// [`Self::sampled`] is set).
    pub alpha: f64,
    /// Certified α with the file's gains, if U certified one.
    pub alpha_file: Option<f64>,
    /// The best certified α seen (the chosen gains are within 5 % of it).
    pub alpha_best: f64,
    /// Ultimate bound per unit actuation error (x_e, y_e, θ_e, σ), worst robot (U's, or
    /// S's at the sampling instants).
    pub ultimate: Option<[f64; 4]>,
    /// `(T, D)` when α is S's α_S at the file's sample period and delay (a sampled
    /// file), `None` when it is U's α.
    pub sampled: Option<(f64, f64)>,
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
                // Which rate alpha is: U's, or S's α_S at the file's T and D.
                "rate": if g.sampled.is_some() { "S" } else { "U" },
                "sample_period": g.sampled.map(|s| s.0),
                "delay": g.sampled.map(|s| s.1),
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
                "rate": g.tuned.as_ref().map(|t| if t.sampled.is_some() { "S" } else { "U" }),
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
                s += &match g.sampled {
                    None => format!(
                        "// formation tune: certified local rate α = {} (U, docs/theory.md section 8; local, linearisation)\n",
                        rounding::down(g.alpha, 6)
                    ),
                    Some((t, d)) => format!(
                        "// formation tune: certified sampled rate α_S = {} at T = {t} s, D = {d} s (S, docs/theory.md section 10; local, linearisation)\n",
                        rounding::down(g.alpha, 6)
                    ),
                };
                if let Some(a) = g.alpha_file {
                    s += &format!("// with the file's gains α = {}\n", rounding::down(a, 6));
                }
                s += &format!(
                    "// best α found {:.6}; these gains are within 5 % of it and nearest the file's\n",
                    g.alpha_best
                );
                s += &format!(
                    "// bounds (B): V(t₀) ≤ c = {:.6}, so |x_e|, |y_e| ≤ {}, for t ≤ T* = {:.2}\n",
                    g.c,
                    rounding::up(g.radius, 4),
                    g.t_star
                );
                if let Some(u) = g.ultimate {
                    s += &format!(
                        "// ultimate bound per unit actuation error: |x_e| ≤ {}, |y_e| ≤ {}, |θ_e| ≤ {}, |s − s₀| ≤ {}\n",
                        rounding::up(u[0], 4),
                        rounding::up(u[1], 4),
                        rounding::up(u[2], 4),
                        rounding::up(u[3], 4)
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
                        s += &match t.sampled {
                            None => format!(
                                "// k1, k2, ε_ω: certified local rate α = {} of U on the kinematic part (local, linearisation, ν_e = 0)\n",
                                rounding::down(t.alpha, 6)
                            ),
                            Some((period, delay)) => format!(
                                "// k1, k2, ε_ω: certified sampled rate α_S = {} of S at T = {period} s, D = {delay} s (the dynamic loop with the file's model and K1, estimates held; local, linearisation)\n",
                                rounding::down(t.alpha, 6)
                            ),
                        };
                        if let Some(a) = t.alpha_file {
                            s += &format!("// with the file's gains α = {}\n", rounding::down(a, 6));
                        }
                    }
                    None => s += "// k1, k2, ε_ω are the file's\n",
                }
                s += &format!(
                    "// bounds (B): V₂(t₀) ≤ c₂ = {:.6}, so |x_e|, |y_e| ≤ {}, for t ≤ T* = {:.2}\n",
                    g.c2,
                    rounding::up(g.radius, 4),
                    g.t_star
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
                if let Some(status) = &fs.stalled {
                    limits.push(format!(
                        "G answered by its closed form: Clarabel stopped with status {status} (sqrt(2c) = {:.3e})",
                        g.r
                    ));
                }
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
    let goal = goal_of(cx, common, &mut limits);
    // Distinct robots (gamma, path ranges, and S's plant).
    let mut kinds: Vec<(f64, super::PathRanges, Plant)> = Vec::new();
    for (r, kind) in f.robots.iter().zip(&common.paths).zip(goal.plants()) {
        let kind = (r.0.gains.gamma, r.1.expect("checked by missing"), kind);
        if !kinds.contains(&kind) {
            kinds.push(kind);
        }
    }
    let lins = |k1: f64, k2: f64, e: f64| -> Vec<(Linearisation, Plant)> {
        kinds.iter().map(|(g, pr, pl)| (Linearisation::new(k1, k2, *g, e, pr, varpi), *pl)).collect()
    };
    let eig = |k: &(f64, f64, f64), exact: bool| {
        lins(k.0, k.1, k.2).iter().map(|(l, pl)| goal.cap(l, *pl, exact)).fold(f64::INFINITY, f64::min)
    };
    // Certified answers by gains (S proves each candidate once).
    let seen: std::cell::RefCell<Vec<(Gains, Certified)>> = Default::default();
    // A cancelled bisection is no answer: it stops the search (`Err(Err(..))`).
    // Failures of the proofs made ahead (without the ultimate bound), by gains.
    let failed: std::cell::RefCell<Vec<(Gains, String)>> = Default::default();
    let certified = |k: &(f64, f64, f64), ultimate: bool| -> Result<Result<Certified, String>, ()> {
        if let Some((_, c)) =
            seen.borrow().iter().find(|(g, c)| g == k && (c.ultimate.is_some() || !ultimate))
        {
            return Ok(Ok(*c));
        }
        if let Some((_, e)) = failed.borrow().iter().find(|(g, _)| g == k && !ultimate) {
            return Ok(Err(e.clone()));
        }
        let c = goal.certify(&lins(k.0, k.1, k.2), ultimate, cx.cancel())?;
        if let Ok(c) = &c {
            seen.borrow_mut().push((*k, *c));
        }
        Ok(c)
    };
    // S's candidates are rounded as they will be written, so the chosen one is proved.
    let written = |k: (f64, f64, f64)| match goal {
        Goal::Continuous => k,
        Goal::Sampled { .. } => {
            (round_down(k.0, k1_box.0), round_down(k.1, k2_box.0), round_down(k.2, eps_box.0))
        }
    };
    // The file's distinct loops (robots that share one are certified once).
    let mut file_lins: Vec<(Linearisation, Plant)> = Vec::new();
    for ((r, pr), pl) in f.robots.iter().zip(&common.paths).zip(goal.plants()) {
        let pr = pr.expect("checked");
        let lin =
            (Linearisation::new(r.gains.k1, r.gains.k2, r.gains.gamma, f.sync.eps_omega, &pr, varpi), pl);
        if !file_lins.contains(&lin) {
            file_lins.push(lin);
        }
    }
    // On a sampled file the proof of the file's own gains (seconds, like every S
    // proof) depends on nothing below: it starts now, beside the ranking, on a thread
    // of its own when there are two.
    let cancel = cx.cancel();
    let threads = thread_count(3);
    let early = (matches!(goal, Goal::Sampled { .. }) && threads >= 2).then(|| {
        let (goal, lins, cancel) = (goal.clone(), file_lins.clone(), cancel.cloned());
        Joined(Some(std::thread::spawn(move || {
            with_threads(threads, || goal.certify(&lins, false, cancel.as_ref()))
        })))
    });
    // Rank the grid by the eigenvalue bound.
    steps.begin("ranking the gain grid")?;
    let mut grid_k: Vec<Gains> = Vec::new();
    for &k1 in &grid(k1_box.0, k1_box.1, GRID) {
        for &k2 in &grid(k2_box.0, k2_box.1, GRID) {
            for &e in &grid(eps_box.0, eps_box.1, GRID / 2) {
                grid_k.push((k1, k2, e));
            }
        }
    }
    // Independent bounds, side by side (in grid order whatever the thread count).
    let mut caps =
        parallel_map(grid_k.len(), thread_count(grid_k.len()), || (), |_, j| eig(&grid_k[j], false));
    if matches!(goal, Goal::Sampled { .. }) {
        // S's caps come from floating-point maps, equal to the enclosed maps' midpoints
        // to rounding (see CAP_TIE). The ranking reads the
        // best cap and which caps reach the flat threshold; only caps within CAP_TIE
        // of either can order otherwise, so those are computed from the enclosed maps,
        // and the ranking is theirs.
        let best = caps.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let (edge, tie) = ((1.0 - FLAT) * best, CAP_TIE * best.abs());
        let near: Vec<usize> =
            (0..caps.len()).filter(|&j| caps[j] >= best - tie || (caps[j] - edge).abs() <= tie).collect();
        let exact =
            parallel_map(near.len(), thread_count(near.len()), || (), |_, i| eig(&grid_k[near[i]], true));
        for (j, c) in near.into_iter().zip(exact) {
            caps[j] = c;
        }
    }
    let mut cands: Vec<((f64, f64, f64), f64)> = grid_k.into_iter().zip(caps).collect();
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
    let best_k = written(cands[0].0);
    let mut last_err = String::new();
    let mut best: Option<((f64, f64, f64), f64)> = None;
    let mut flat: Vec<(f64, f64, f64)> =
        cands.iter().filter(|c| c.1 >= (1.0 - FLAT) * best_eig).map(|c| written(c.0)).collect();
    flat.sort_by(|a, b| dist(a).total_cmp(&dist(b)));
    let max_certified = goal.max_certified();
    let n = 1 + flat.len().min(max_certified);
    steps.skip(1 + MAX_CERTIFIED - n);
    let name = goal.name();
    steps.begin(format!("certifying candidate 1 of {n} ({name})"))?;
    // The search below always proves the best, the nearest flat candidate and the
    // file's gains; each proof is independent of the others, so they run side by side
    // (the answers are the serial ones).
    let mut ahead = vec![best_k];
    if let Some(k) = flat.first().filter(|k| **k != best_k && max_certified > 0) {
        ahead.push(*k);
    }
    let jobs = ahead.len() + usize::from(early.is_none());
    let mut answers = parallel_map(
        jobs,
        thread_count(jobs),
        || (),
        |_, j| match ahead.get(j) {
            Some(k) => goal.certify(&lins(k.0, k.1, k.2), false, cancel),
            None => goal.certify(&file_lins, false, cancel),
        },
    );
    let file_answer = match early {
        Some(mut h) => h.join(),
        None => answers.pop().expect("the file's gains were a job"),
    };
    for (k, answer) in ahead.iter().zip(answers) {
        match answer.map_err(|()| steps.stopped())? {
            Ok(c) => seen.borrow_mut().push((*k, c)),
            Err(e) => failed.borrow_mut().push((*k, e)),
        }
    }
    match certified(&best_k, false).map_err(|()| steps.stopped())? {
        Ok(c) => best = Some((best_k, c.alpha)),
        Err(e) => last_err = e,
    }
    steps.end();
    let mut chosen: Option<((f64, f64, f64), f64)> = None;
    for (i, k) in flat.iter().take(max_certified).enumerate() {
        steps.begin(format!("certifying candidate {} of {n} ({name})", i + 2))?;
        let answer = certified(k, false).map_err(|()| steps.stopped())?;
        steps.end();
        match answer {
            Ok(c) => {
                let a = c.alpha;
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
    let k = match goal {
        Goal::Continuous => {
            (round_down(k.0, k1_box.0), round_down(k.1, k2_box.0), round_down(k.2, eps_box.0))
        }
        // Already rounded, and proved as written.
        Goal::Sampled { .. } => k,
    };
    steps.begin(format!("certifying the chosen gains ({name})"))?;
    let chosen = certified(&k, true)
        .map_err(|()| steps.stopped())?
        .map_err(|what| TuneError::NoCertificate { what })?;
    steps.end();
    let (alpha, ultimate) = (chosen.alpha, chosen.ultimate);
    // The file's own α, for comparison.
    steps.begin(format!("certifying the file's gains ({name})"))?;
    let alpha_file = match file_answer {
        Err(()) => return Err(steps.stopped()),
        Ok(c) => c.ok().map(|c| c.alpha),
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
        sampled: match goal {
            Goal::Continuous => None,
            Goal::Sampled { period, delay, .. } => Some((period, delay)),
        },
        c: common.c(),
        radius: common.radius(),
        t_star: common.t_star,
        limits,
        boxes: [k1_box, k2_box, eps_box],
    }))
}

/// A proof running on a thread of its own, joined when it is taken or dropped (so
/// an early return never leaves it running).
struct Joined(Option<std::thread::JoinHandle<Result<Result<Certified, String>, ()>>>);

impl Joined {
    /// Its answer (a panic in it is resumed here).
    fn join(&mut self) -> Result<Result<Certified, String>, ()> {
        match self.0.take().map(|h| h.join()) {
            Some(Ok(r)) => r,
            Some(Err(panic)) => std::panic::resume_unwind(panic),
            None => Err(()),
        }
    }
}

impl Drop for Joined {
    fn drop(&mut self) {
        if let Some(h) = self.0.take() {
            let _ = h.join();
        }
    }
}

/// k1, k2, ε_ω.
type Gains = (f64, f64, f64);

/// A certified answer for one set of gains: the smallest rate over robots and the
/// worst ultimate bound per unit actuation error (if every robot has one).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Certified {
    alpha: f64,
    ultimate: Option<[f64; 4]>,
}

/// What `tune` maximises: U's α of the continuous loop, or, on a sampled file that S
/// can describe, S's α_S at the file's sample period and delay (docs/theory.md
/// section 10), each robot with its plant.
#[derive(Clone, Debug)]
enum Goal {
    /// U's α.
    Continuous,
    /// S's α_S.
    Sampled {
        /// The file's T.
        period: f64,
        /// The file's D.
        delay: f64,
        /// Per robot, its sampled plant (dynamic: the file's model and K1).
        plants: Vec<Plant>,
        /// S's answers by loop, shared by the threads: the chosen gains' ultimate bound
        /// refines the rate already proved instead of proving it again.
        proved: Arc<Mutex<Vec<(SampledLoop, SampledRate)>>>,
    },
}

/// Candidates S proves at most besides the best (each proof takes seconds).
const MAX_CERTIFIED_S: usize = 2;

impl Goal {
    /// The certificate's name.
    fn name(&self) -> &'static str {
        match self {
            Goal::Continuous => "U",
            Goal::Sampled { .. } => "S",
        }
    }

    /// Per robot, its plant (kinematic for U).
    fn plants(&self) -> impl Iterator<Item = Plant> + '_ {
        let given: &[Plant] = match self {
            Goal::Sampled { plants, .. } => plants,
            Goal::Continuous => &[],
        };
        given.iter().copied().chain(std::iter::repeat(Plant::Kinematic))
    }

    /// Candidates certified besides the best.
    fn max_certified(&self) -> usize {
        match self {
            Goal::Continuous => MAX_CERTIFIED,
            Goal::Sampled { .. } => MAX_CERTIFIED_S,
        }
    }

    /// An upper bound on the rate, cheap, for ranking: U's vertex eigenvalue bound, or
    /// S's frozen cap `−ln ρ(M(p))/T` at the points of a coarse grid (an upper bound on
    /// α_S, since any P must beat every frozen map), with the maps M(p) from their
    /// enclosures' midpoints (`exact`) or in plain floating point (an estimate several
    /// times faster, equal to rounding).
    fn cap(&self, lin: &Linearisation, plant: Plant, exact: bool) -> f64 {
        match self {
            Goal::Continuous => lin.vertex_bound(),
            Goal::Sampled { period, delay, .. } => SampledLoop::new(*lin, *period, *delay)
                .ok()
                .and_then(|sl| {
                    let sl = sl.with_plant(plant);
                    if exact {
                        sl.frozen_radius_on(plant.cap_grid())
                    } else {
                        sl.frozen_radius_float_on(plant.cap_grid())
                    }
                })
                .filter(|(r, _)| r.is_finite())
                .map_or(f64::NEG_INFINITY, |(r, _)| -r.ln() / period),
        }
    }

    /// The certified rate of every robot's loop: `Err(())` when cancelled, `Ok(Err(..))`
    /// with the first failure.
    fn certify(
        &self,
        lins: &[(Linearisation, Plant)],
        ultimate: bool,
        cancel: Option<&formation_core::Cancel>,
    ) -> Result<Result<Certified, String>, ()> {
        let mut out = Certified { alpha: f64::INFINITY, ultimate: Some([0.0; 4]) };
        let mut join = |alpha: f64, u: Option<[f64; 4]>| {
            out.alpha = out.alpha.min(alpha);
            out.ultimate = out.ultimate.zip(u).map(|(a, b)| std::array::from_fn(|i| a[i].max(b[i])));
        };
        for (lin, plant) in lins {
            match self {
                Goal::Continuous => match certify(lin, ultimate, cancel) {
                    Ok(r) => join(r.alpha, r.ultimate),
                    Err(RateFailure::Cancelled) => return Err(()),
                    Err(e) => return Ok(Err(e.to_string())),
                },
                Goal::Sampled { period, delay, proved, .. } => {
                    let sl = match SampledLoop::new(*lin, *period, *delay) {
                        Ok(sl) => sl.with_plant(*plant),
                        Err(e) => return Ok(Err(e.to_string())),
                    };
                    let known = proved
                        .lock()
                        .ok()
                        .and_then(|v| v.iter().find(|(l, _)| *l == sl).map(|(_, r)| r.clone()));
                    let rate = match known {
                        Some(r) => Ok(r),
                        None => sampled::certify(&sl, cancel).inspect(|r| {
                            if let Ok(mut v) = proved.lock() {
                                v.push((sl, r.clone()));
                            }
                        }),
                    };
                    // The ultimate bound with a P per component, as `verify` reports it
                    // (tune reports none for the dynamic loop).
                    let kinematic = matches!(plant, Plant::Kinematic);
                    let certified = rate.and_then(|mut r| {
                        if ultimate && kinematic {
                            sampled::refine_ultimate(&sl, &mut r, cancel)?;
                        }
                        Ok(r)
                    });
                    match certified {
                        Ok(r) => {
                            // Only the refined bound is reported (a cached answer without
                            // it is certified again when the bound is asked for).
                            let u = r
                                .ultimate
                                .as_ref()
                                .filter(|u| (ultimate || !kinematic) && u.len() >= 4)
                                .map(|u| [u[0], u[1], u[2], u[3]]);
                            join(r.alpha_s, u)
                        }
                        Err(SampledFailure::Cancelled) => return Err(()),
                        Err(e) => return Ok(Err(e.to_string())),
                    }
                }
            }
        }
        Ok(Ok(out))
    }
}

/// The goal of a file: S's on a sampled file whose every robot S can describe, else
/// U's, with a line in `limits` saying which and why.
fn goal_of(cx: &Context<'_>, common: &Common, limits: &mut Vec<String>) -> Goal {
    let p = cx.problem;
    let Some(sampled) = p.sampled else { return Goal::Continuous };
    let (period, delay) = (sampled.period, sampled.delay);
    let omega0 = p.dynamics.as_ref().map(|_| sampled::inputs::omega0_ranges(cx, common));
    let mut plants = Vec::new();
    for (i, robot) in p.formation.robots.iter().enumerate() {
        let plant = common.paths[i]
            .ok_or_else(|| "the path has no certified bounds".to_string())
            .and_then(|pr| sampled::inputs::unsaturated(robot, &pr, common))
            .and_then(|()| sampled::inputs::plant_of(cx, i, omega0.as_ref()).map(|(pl, _)| pl));
        match plant {
            Ok(pl) => plants.push(pl),
            Err(e) => {
                limits.push(format!(
                    "sampled file (T = {period} s, D = {delay} s), but S cannot describe robot {}'s loop ({e}): the gains maximise U's α of the continuous loop",
                    robot.name
                ));
                return Goal::Continuous;
            }
        }
    }
    limits.push(format!(
        "sampled file: the gains maximise S's certified α_S at T = {period} s, D = {delay} s (docs/theory.md section 10; linearised, p held within a sample{})",
        if p.dynamics.is_some() { ", estimates held at Θ̂ = Θ, the file's model and K1" } else { "" }
    ));
    Goal::Sampled { period, delay, plants, proved: Default::default() }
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
