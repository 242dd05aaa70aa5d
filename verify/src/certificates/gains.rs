//! Certificate G (docs/theory.md section 8, kinematic): gains (k1ᵢ, k2ᵢ, ε_ω) inside the
//! `tune` boxes satisfying (21) with margin and the input bounds along the run
//! (t ≤ T*, given B with `r = sqrt(2c)`):
//! `k1ᵢ r + V̄ᵢW̄ ≤ v_max` (12) and `r ‖(k2ᵢ, V̄ᵢW̄)‖₂ + Ω̄ᵢW̄ ≤ ω_max` (18), an SOC.
//! Solved by Clarabel (the point nearest the file's gains); the answer is re-checked
//! in interval arithmetic, and an infeasibility certificate (dual ray) is translated
//! into the limit that cannot be met and by how much. Where Clarabel stalls, the
//! closed form of the (separable) feasible box answers, with the same re-checks.
//! Dynamic files: `torque`.

use formation_core::interval::Interval;

use super::socp::{Affine, Cone, Socp, SolveError};
use super::Common;
use crate::context::Context;

/// docs/language.md defaults of `tune { }`.
pub(crate) const K_BOX: (f64, f64) = (0.01, 100.0);
/// Lower end of the ε_ω box (the upper is the (21) limit).
pub(crate) const EPS_LO: f64 = 0.001;
/// Default margin of (21).
pub(crate) const MARGIN: f64 = 1e-3;

/// One robot's data for G.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct RobotLimits {
    /// Name, for messages.
    pub name: String,
    /// V̄ᵢ = max v̄_d.
    pub v_bar: f64,
    /// Ω̄ᵢ = max |ω̄_d|.
    pub w_bar: f64,
    /// v_max, if set.
    pub v_max: Option<f64>,
    /// ω_max, if set.
    pub omega_max: Option<f64>,
    /// The file's (k1, k2).
    pub file: (f64, f64),
}

/// The inputs of G.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct GainProblem {
    /// Per robot.
    pub robots: Vec<RobotLimits>,
    /// `r = sqrt(2c)`.
    pub r: f64,
    /// W̄ = sup ω₀.
    pub w_hi: f64,
    /// `W̲(1 − κ1)(1 − κ3)`, rounded down: the (21) limit.
    pub limit21: f64,
    /// Margin of (21).
    pub margin: f64,
    /// Box of k1.
    pub k1_box: (f64, f64),
    /// Box of k2.
    pub k2_box: (f64, f64),
    /// Box of ε_ω (the upper end capped by (21)).
    pub eps_box: (f64, f64),
    /// The file's ε_ω.
    pub eps_file: f64,
}

/// One robot's `(k1 range, k2 range)`.
pub(crate) type GainRanges = ((f64, f64), (f64, f64));

/// The feasible set (a box per robot, since the constraints separate) and a point.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Feasible {
    /// Per robot `(k1 range, k2 range)`, rigorous (rounded inward).
    pub ranges: Vec<GainRanges>,
    /// ε_ω range.
    pub eps: (f64, f64),
    /// The chosen point: per robot (k1, k2), and ε_ω.
    pub point: (Vec<(f64, f64)>, f64),
    /// `Some(Clarabel's status)` when Clarabel stalled and the point is the closed
    /// form's ([`GainProblem::closed_form_answer`]).
    pub stalled: Option<String>,
}

/// A limit that cannot be met.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Conflict {
    /// The limit's name: `v_max`, `omega_max`, or `(21)`.
    pub limit: &'static str,
    /// The robot, for v and ω.
    pub robot: Option<String>,
    /// The limit's value.
    pub value: f64,
    /// What the smallest gains need.
    pub needed: f64,
    /// The explanation in the user's terms.
    pub message: String,
}

/// G's answer.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum GainAnswer {
    /// Feasible, re-checked.
    Feasible(Feasible),
    /// Infeasible, with the conflicts named by the certificate (re-checked).
    Infeasible(Vec<Conflict>),
}

/// The objective of the chosen point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Objective {
    /// Nearest to the file's gains (relative squares).
    NearestFile,
    /// Largest gains (sum of k / box hi); the closed-form test uses it.
    #[allow(dead_code)]
    Largest,
}

impl GainProblem {
    /// G's inputs for `cx`; `None` without limits.
    pub(crate) fn of(cx: &Context<'_>, common: &Common) -> Option<GainProblem> {
        let p = cx.problem;
        let f = &p.formation;
        if f.robots.iter().all(|r| r.limits.v_max.is_none() && r.limits.omega_max.is_none()) {
            return None;
        }
        let t = &p.tune;
        let factor = (Interval::ONE - f.sync.kappa1) * (Interval::ONE - f.sync.kappa3);
        let limit21 = (Interval::point(common.w_lo) * factor).lo();
        let margin = t.margin.unwrap_or(MARGIN);
        let eps = t.eps_omega.unwrap_or((EPS_LO, limit21));
        let robots = f
            .robots
            .iter()
            .zip(&common.paths)
            .map(|(r, pr)| RobotLimits {
                name: r.name.clone(),
                v_bar: pr.map_or(f64::INFINITY, |p| p.v_max()),
                w_bar: pr.map_or(f64::INFINITY, |p| p.w_abs_max()),
                v_max: r.limits.v_max,
                omega_max: r.limits.omega_max,
                file: (r.gains.k1, r.gains.k2),
            })
            .collect();
        Some(GainProblem {
            robots,
            r: common.radius(),
            w_hi: common.w_hi,
            limit21,
            margin,
            k1_box: t.k1.unwrap_or(K_BOX),
            k2_box: t.k2.unwrap_or(K_BOX),
            eps_box: eps,
            eps_file: f.sync.eps_omega,
        })
    }

    /// The largest ε_ω allowed: the box's upper end and `(21) limit − margin`.
    fn eps_hi(&self) -> f64 {
        self.eps_box.1.min((Interval::point(self.limit21) - self.margin).lo())
    }

    /// The closed form of the feasible set (the constraints separate per robot):
    /// `k1 ≤ (v_max − V̄W̄)/r` from (12), `k2 ≤ sqrt(((ω_max − Ω̄W̄)/r)² − (V̄W̄)²)` from
    /// (18), rounded inward.
    pub(crate) fn closed_form(&self) -> (Vec<GainRanges>, (f64, f64)) {
        let r = Interval::point(self.r);
        // The largest gain `of((limit − feed-forward) / r)` allows, at most `hi`. With
        // r = 0 (every start on its path) the limit does not depend on the gain, and
        // x / [0, 0] would be ENTIRE.
        let cap = |room: Interval, hi: f64, of: &dyn Fn(Interval) -> f64| {
            if r.hi() != 0.0 {
                of(room / r).min(hi)
            } else if room.lo() >= 0.0 {
                hi
            } else {
                f64::NEG_INFINITY
            }
        };
        let ranges = self
            .robots
            .iter()
            .map(|rb| {
                let ffv = Interval::point(rb.v_bar) * self.w_hi;
                let ffw = Interval::point(rb.w_bar) * self.w_hi;
                let k1_hi = rb
                    .v_max
                    .map_or(self.k1_box.1, |v| cap(Interval::point(v) - ffv, self.k1_box.1, &|t| t.lo()));
                let k2_hi = rb.omega_max.map_or(self.k2_box.1, |w| {
                    cap(Interval::point(w) - ffw, self.k2_box.1, &|t| {
                        let s = t.sqr() - ffv.sqr();
                        if t.hi() < 0.0 || s.lo() < 0.0 {
                            f64::NEG_INFINITY
                        } else {
                            s.sqrt().lo()
                        }
                    })
                });
                ((self.k1_box.0, k1_hi), (self.k2_box.0, k2_hi))
            })
            .collect();
        (ranges, (self.eps_box.0, self.eps_hi()))
    }

    /// Builds and solves the SOCP; names the constraint of each block.
    pub(crate) fn solve(&self, objective: Objective) -> Result<GainAnswer, SolveError> {
        let n = self.robots.len();
        let eps = 2 * n;
        let mut s = Socp::new(2 * n + 1);
        // Blocks: (block, kind, robot).
        let mut named: Vec<(usize, &'static str, Option<usize>)> = Vec::new();
        let ge = |var: usize, lo: f64| {
            let mut e = Affine::var(var, 1.0);
            e.constant = -lo;
            vec![e]
        };
        let le = |var: usize, hi: f64| {
            let mut e = Affine::var(var, -1.0);
            e.constant = hi;
            vec![e]
        };
        for (i, rb) in self.robots.iter().enumerate() {
            let (k1, k2) = (2 * i, 2 * i + 1);
            named.push((s.constrain(Cone::Nonneg, ge(k1, self.k1_box.0)), "k1_lo", Some(i)));
            named.push((s.constrain(Cone::Nonneg, le(k1, self.k1_box.1)), "k1_hi", Some(i)));
            named.push((s.constrain(Cone::Nonneg, ge(k2, self.k2_box.0)), "k2_lo", Some(i)));
            named.push((s.constrain(Cone::Nonneg, le(k2, self.k2_box.1)), "k2_hi", Some(i)));
            let ffv = rb.v_bar * self.w_hi;
            if let Some(v) = rb.v_max {
                let mut e = Affine::var(k1, -self.r);
                e.constant = v - ffv;
                named.push((s.constrain(Cone::Nonneg, vec![e]), "v_max", Some(i)));
            }
            if let Some(w) = rb.omega_max {
                let t = Affine::constant((w - rb.w_bar * self.w_hi) / self.r);
                named.push((
                    s.constrain(Cone::Soc, vec![t, Affine::var(k2, 1.0), Affine::constant(ffv)]),
                    "omega_max",
                    Some(i),
                ));
            }
            match objective {
                Objective::NearestFile => {
                    s.add_square(k1, 1.0 / (rb.file.0 * rb.file.0), rb.file.0);
                    s.add_square(k2, 1.0 / (rb.file.1 * rb.file.1), rb.file.1);
                }
                Objective::Largest => {
                    s.minimise_linear(k1, -1.0 / self.k1_box.1);
                    s.minimise_linear(k2, -1.0 / self.k2_box.1);
                }
            }
        }
        named.push((s.constrain(Cone::Nonneg, ge(eps, self.eps_box.0)), "eps_lo", None));
        named.push((s.constrain(Cone::Nonneg, le(eps, self.eps_box.1)), "eps_hi", None));
        let mut e21 = Affine::var(eps, -1.0);
        e21.constant = self.limit21 - self.margin;
        named.push((s.constrain(Cone::Nonneg, vec![e21]), "(21)", None));
        match objective {
            Objective::NearestFile => s.add_square(eps, 1.0 / (self.eps_file * self.eps_file), self.eps_file),
            Objective::Largest => s.minimise_linear(eps, -1.0 / self.eps_box.1.max(1e-9)),
        }
        let sol = s.solve()?;
        let (ranges, eps_range) = self.closed_form();
        if sol.solved() {
            // Re-check: pull the point into the rigorous closed-form box, then test it.
            let point: Vec<(f64, f64)> = (0..n)
                .map(|i| {
                    let ((a1, b1), (a2, b2)) = ranges[i];
                    (sol.x[2 * i].clamp(a1, b1.max(a1)), sol.x[2 * i + 1].clamp(a2, b2.max(a2)))
                })
                .collect();
            let e = sol.x[eps].clamp(eps_range.0, eps_range.1.max(eps_range.0));
            if self.holds(&point, e) {
                return Ok(GainAnswer::Feasible(Feasible {
                    ranges,
                    eps: eps_range,
                    point: (point, e),
                    stalled: None,
                }));
            }
            return Err(SolveError::Setup {
                message: "the solver's point failed the interval re-check of G".into(),
            });
        }
        if sol.infeasible() {
            let zmax = sol.z.iter().fold(0.0f64, |m, z| m.max(z.abs()));
            let weighted = named.iter().filter(|&&(b, _, _)| {
                // f64::max drops NaN, so neither side is NaN and `>` is `not ≤`.
                sol.block_duals(b).iter().fold(0.0f64, |m, z| m.max(z.abs())) > 1e-6 * zmax
            });
            let conflicts = self.conflicts(weighted.map(|&(_, kind, robot)| (kind, robot)));
            if conflicts.is_empty() {
                return Err(SolveError::Setup {
                    message: "Clarabel reports infeasibility, but no limit is violated at the smallest gains (re-check failed)".into(),
                });
            }
            return Ok(GainAnswer::Infeasible(conflicts));
        }
        self.closed_form_answer(objective, format!("{:?}", sol.status))
    }

    /// G's answer from the closed form alone ((12), (18) and (21) as in
    /// [`GainProblem::closed_form`]), for when Clarabel neither solves nor finds an
    /// infeasibility certificate. It stalls when sqrt(2c) is tiny, e.g. 1.8e-15 on
    /// starts that lie on their paths: then the SOC's constant (ω_max − Ω̄W̄)/sqrt(2c)
    /// is 1e15. The constraints separate per robot and increase with the gains, so:
    /// - a limit that the smallest gains of the box already break is a conflict
    ///   ([`GainProblem::explain`], re-checked);
    /// - otherwise the feasible set is the box of [`GainProblem::closed_form`] (rounded
    ///   inward), and the objective's optimum on a box is the file's gains clamped into
    ///   it (`NearestFile`: the objective is separable) or its upper corner (`Largest`).
    ///   That point must pass [`GainProblem::holds`].
    ///
    /// An error only when neither decides (within rounding of a limit).
    pub(crate) fn closed_form_answer(
        &self,
        objective: Objective,
        status: String,
    ) -> Result<GainAnswer, SolveError> {
        let kinds = (0..self.robots.len()).flat_map(|i| [("v_max", Some(i)), ("omega_max", Some(i))]);
        let conflicts = self.conflicts(kinds.chain([("(21)", None)]));
        if !conflicts.is_empty() {
            return Ok(GainAnswer::Infeasible(conflicts));
        }
        let (ranges, eps) = self.closed_form();
        let pick = |(lo, hi): (f64, f64), file: f64| match objective {
            Objective::NearestFile => file.clamp(lo, hi.max(lo)),
            Objective::Largest => hi.max(lo),
        };
        let point: Vec<(f64, f64)> = self
            .robots
            .iter()
            .zip(&ranges)
            .map(|(rb, (k1, k2))| (pick(*k1, rb.file.0), pick(*k2, rb.file.1)))
            .collect();
        let e = pick(eps, self.eps_file);
        if self.holds(&point, e) {
            return Ok(GainAnswer::Feasible(Feasible {
                ranges,
                eps,
                point: (point, e),
                stalled: Some(status),
            }));
        }
        Err(SolveError::Stalled {
            status,
            also: ", and the closed form decides neither way (a limit within rounding of what the smallest gains need)"
                .into(),
        })
    }

    /// Whether (k1ᵢ, k2ᵢ, ε) satisfies every constraint, in interval arithmetic.
    pub(crate) fn holds(&self, point: &[(f64, f64)], e: f64) -> bool {
        let r = Interval::point(self.r);
        let eps_ok = e >= self.eps_box.0
            && e <= self.eps_box.1
            && (Interval::point(e) + self.margin).hi() <= self.limit21;
        eps_ok
            && self.robots.iter().zip(point).all(|(rb, &(k1, k2))| {
                let ffv = Interval::point(rb.v_bar) * self.w_hi;
                let ffw = Interval::point(rb.w_bar) * self.w_hi;
                let boxes = (self.k1_box.0..=self.k1_box.1).contains(&k1)
                    && (self.k2_box.0..=self.k2_box.1).contains(&k2);
                let v = rb.v_max.is_none_or(|v| (r * k1 + ffv).hi() <= v);
                let w = rb
                    .omega_max
                    .is_none_or(|w| (r * (Interval::point(k2).sqr() + ffv.sqr()).sqrt() + ffw).hi() <= w);
                boxes && v && w
            })
    }

    /// The conflicts [`GainProblem::explain`] finds among these constraints, each once,
    /// in their order.
    fn conflicts<'a>(&self, kinds: impl Iterator<Item = (&'a str, Option<usize>)>) -> Vec<Conflict> {
        let mut conflicts: Vec<Conflict> = Vec::new();
        for c in kinds.filter_map(|(kind, robot)| self.explain(kind, robot)) {
            if !conflicts.contains(&c) {
                conflicts.push(c);
            }
        }
        conflicts
    }

    /// The conflict a certificate's nonzero block names, re-checked at the smallest gains.
    fn explain(&self, kind: &str, robot: Option<usize>) -> Option<Conflict> {
        let r = Interval::point(self.r);
        let w0 = self.w_hi;
        match (kind, robot) {
            ("v_max", Some(i)) => {
                let rb = &self.robots[i];
                let v = rb.v_max?;
                let ffv_i = Interval::point(rb.v_bar) * w0;
                let ffv = ffv_i.hi();
                let needed = (r * self.k1_box.0 + ffv_i).lo();
                (needed > v).then(|| Conflict {
                    limit: "v_max",
                    robot: Some(rb.name.clone()),
                    value: v,
                    needed,
                    message: if ffv > v {
                        format!(
                            "v_max = {v} is below the feed-forward speed {ffv:.4} the path of {} needs at ω₀ = {w0:.4} (max v̄_d = {:.4}), by {:.4}",
                            rb.name, rb.v_bar, ffv - v
                        )
                    } else {
                        format!(
                            "v_max = {v} is below {needed:.4} = k1 sqrt(2c) + V̄W̄ for {} at the smallest k1 = {} (errors up to sqrt(2c) = {:.4}, feed-forward {ffv:.4}), by {:.4}",
                            rb.name, self.k1_box.0, self.r, needed - v
                        )
                    },
                })
            }
            ("omega_max", Some(i)) => {
                let rb = &self.robots[i];
                let w = rb.omega_max?;
                let ffv = Interval::point(rb.v_bar) * w0;
                let ffw_i = Interval::point(rb.w_bar) * w0;
                let ffw = ffw_i.hi();
                let needed = (r * (Interval::point(self.k2_box.0).sqr() + ffv.sqr()).sqrt() + ffw_i).lo();
                (needed > w).then(|| Conflict {
                    limit: "omega_max",
                    robot: Some(rb.name.clone()),
                    value: w,
                    needed,
                    message: if ffw > w {
                        format!(
                            "omega_max = {w} is below the feed-forward turn rate {ffw:.4} the path of {} needs at ω₀ = {w0:.4}, by {:.4}",
                            rb.name, ffw - w
                        )
                    } else {
                        format!(
                            "omega_max = {w} is below {needed:.4} = sqrt(2c) ‖(k2, V̄W̄)‖ + Ω̄W̄ for {} at the smallest k2 = {} (errors up to sqrt(2c) = {:.4}), by {:.4}",
                            rb.name, self.k2_box.0, self.r, needed - w
                        )
                    },
                })
            }
            ("(21)" | "eps_lo", _) => {
                let top = (Interval::point(self.limit21) - self.margin).lo().min(self.eps_box.1);
                (self.eps_box.0 > top).then(|| Conflict {
                    limit: "(21)",
                    robot: None,
                    value: top,
                    needed: self.eps_box.0,
                    message: format!(
                        "(21) with margin {} allows ε_ω ≤ {top:.6} = W̲(1 − κ1)(1 − κ3) − margin, below the smallest ε_ω = {} of the tune box",
                        self.margin, self.eps_box.0
                    ),
                })
            }
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    fn one(v_max: f64, w_max: f64) -> GainProblem {
        GainProblem {
            robots: vec![RobotLimits {
                name: "r1".into(),
                v_bar: 0.112,
                w_bar: 0.05,
                v_max: Some(v_max),
                omega_max: Some(w_max),
                file: (2.0, 1.0),
            }],
            r: 2.0,
            w_hi: 5.0,
            limit21: 1.125,
            margin: 1e-3,
            k1_box: K_BOX,
            k2_box: K_BOX,
            eps_box: (EPS_LO, 1.125),
            eps_file: 0.5,
        }
    }

    #[test]
    fn matches_the_closed_form_on_one_robot() {
        // k1 ≤ (1 − 0.56)/2 = 0.22; k2 ≤ sqrt(((3 − 0.25)/2)² − 0.56²) = 1.2559...
        let g = one(1.0, 3.0);
        let GainAnswer::Feasible(fs) = g.solve(Objective::Largest).unwrap() else { panic!() };
        let k2_max = ((2.75f64 / 2.0).powi(2) - 0.56f64.powi(2)).sqrt();
        assert!((fs.ranges[0].0 .1 - 0.22).abs() < 1e-12 && (fs.ranges[0].1 .1 - k2_max).abs() < 1e-12);
        let (k1, k2) = fs.point.0[0];
        assert!((k1 - 0.22).abs() < 1e-6 && (k2 - k2_max).abs() < 1e-6, "{fs:?}");
        assert!((fs.point.1 - 0.124).abs() < 1e-6 || (fs.point.1 - (1.125 - 1e-3)).abs() < 1e-6, "{fs:?}");
        assert!(g.holds(&fs.point.0, fs.point.1));
        assert!(!g.holds(&[(0.23, 1.0)], 0.5));
    }

    /// The swap example's G: two robots on straight lanes, starts on their paths, so
    /// sqrt(2c) is `r` (1.8e-15 there, from sin(π)'s rounding).
    fn on_their_paths(r: f64) -> GainProblem {
        let robot = |name: &str| RobotLimits {
            name: name.into(),
            v_bar: 0.25,
            w_bar: 0.0,
            v_max: Some(1.0),
            omega_max: Some(2.0),
            file: (1.0, 2.0),
        };
        GainProblem {
            robots: vec![robot("a"), robot("b")],
            r,
            w_hi: 1.0,
            limit21: 1.0,
            margin: 1e-3,
            k1_box: K_BOX,
            k2_box: K_BOX,
            eps_box: (EPS_LO, 1.0),
            eps_file: 0.2,
        }
    }

    #[test]
    fn the_closed_form_answers_as_clarabel_does() {
        // Feasible: the same point (Largest: the box's corner; NearestFile: the file's
        // gains clamped into it).
        for (g, objective) in [(one(1.0, 3.0), Objective::Largest), (one(1.0, 3.0), Objective::NearestFile)] {
            let GainAnswer::Feasible(by_socp) = g.solve(objective).unwrap() else { panic!() };
            let GainAnswer::Feasible(closed) = g.closed_form_answer(objective, "test".into()).unwrap() else {
                panic!()
            };
            assert_eq!(by_socp.stalled, None);
            assert_eq!(closed.stalled.as_deref(), Some("test"));
            assert_eq!((&closed.ranges, closed.eps), (&by_socp.ranges, by_socp.eps));
            let (a, b) = (&closed.point, &by_socp.point);
            assert_abs_diff_eq!(a.0[0].0, b.0[0].0, epsilon = 1e-6);
            assert_abs_diff_eq!(a.0[0].1, b.0[0].1, epsilon = 1e-6);
            assert_abs_diff_eq!(a.1, b.1, epsilon = 1e-6);
            assert!(g.holds(&a.0, a.1));
        }
        // Infeasible: the same conflicts, by the same re-check.
        for g in [one(0.3, 3.0), one(1.0, 0.5), one(0.3, 0.5)] {
            let GainAnswer::Infeasible(by_socp) = g.solve(Objective::NearestFile).unwrap() else { panic!() };
            let GainAnswer::Infeasible(closed) =
                g.closed_form_answer(Objective::NearestFile, "test".into()).unwrap()
            else {
                panic!()
            };
            let limits = |cs: &[Conflict]| cs.iter().map(|c| c.limit).collect::<Vec<_>>();
            assert_eq!(limits(&closed), limits(&by_socp), "{closed:?} {by_socp:?}");
        }
        // (21) below the ε_ω box.
        let mut g = one(1.0, 3.0);
        g.eps_box = (0.5, 1.125);
        g.limit21 = 0.4;
        let GainAnswer::Infeasible(cs) = g.closed_form_answer(Objective::NearestFile, "test".into()).unwrap()
        else {
            panic!()
        };
        assert_eq!(cs.iter().map(|c| c.limit).collect::<Vec<_>>(), ["(21)"]);
    }

    #[test]
    fn a_limit_within_rounding_is_an_error_not_an_answer() {
        // v_max at the lower end of the enclosure of what the smallest k1 needs: no
        // conflict can be shown, and no point passes the re-check.
        let mut g = one(1.0, 3.0);
        g.r = 0.1;
        let needed = Interval::point(g.r) * g.k1_box.0 + Interval::point(g.robots[0].v_bar) * g.w_hi;
        assert!(needed.lo() < needed.hi(), "{needed}");
        g.robots[0].v_max = Some(needed.lo());
        let e = g.closed_form_answer(Objective::NearestFile, "InsufficientProgress".into()).unwrap_err();
        assert_eq!(
            e.to_string(),
            "Clarabel stopped without an answer (status InsufficientProgress), and the closed form decides neither way (a limit within rounding of what the smallest gains need)"
        );
    }

    #[test]
    fn starts_on_their_paths_keep_the_file_gains() {
        // r ≈ 1.8e-15 made the SOC's constant 1e15 and Clarabel stall
        // (InsufficientProgress); r = 0 made the closed form divide by [0, 0].
        for r in [1.776356839400251e-15, 0.0] {
            let g = on_their_paths(r);
            let (ranges, eps) = g.closed_form();
            for (k1, k2) in &ranges {
                assert_eq!((*k1, *k2), (K_BOX, K_BOX), "r = {r}");
            }
            assert_eq!(eps, (EPS_LO, 1.0 - 1e-3));
            let GainAnswer::Feasible(fs) = g.solve(Objective::NearestFile).unwrap() else {
                panic!("r = {r}")
            };
            assert_eq!(fs.point, (vec![(1.0, 2.0), (1.0, 2.0)], 0.2), "r = {r}");
            assert!(g.holds(&fs.point.0, fs.point.1));
        }
        // The feed-forward alone over the limit: infeasible whatever r.
        let mut g = on_their_paths(0.0);
        g.robots[1].v_max = Some(0.2);
        let GainAnswer::Infeasible(cs) = g.solve(Objective::NearestFile).unwrap() else { panic!() };
        assert_eq!((cs[0].limit, cs[0].robot.as_deref()), ("v_max", Some("b")));
        assert!(cs[0].message.contains("below the feed-forward speed 0.2500"), "{}", cs[0].message);
    }

    #[test]
    fn explains_an_infeasible_speed_limit() {
        let g = one(0.3, 3.0);
        let GainAnswer::Infeasible(cs) = g.solve(Objective::NearestFile).unwrap() else { panic!() };
        assert_eq!(cs.len(), 1, "{cs:?}");
        assert_eq!(cs[0].limit, "v_max");
        assert!(
            cs[0].message.contains("v_max = 0.3 is below the feed-forward speed 0.56"),
            "{}",
            cs[0].message
        );
        // ω: 0.5 < 0.25 + 2 · ‖(0.01, 0.56)‖.
        let g = one(1.0, 0.5);
        let GainAnswer::Infeasible(cs) = g.solve(Objective::NearestFile).unwrap() else { panic!() };
        assert_eq!(cs[0].limit, "omega_max");
        assert!(cs[0].needed > 1.3 && cs[0].needed < 1.4, "{cs:?}");
    }
}
