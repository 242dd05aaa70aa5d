//! After the checks: the symbolic derivatives of the robot paths and of ω₀, the proof
//! of `ω₀ > 0` on `[0, t_end]`, and the gain condition (21).

use crate::code::Code;
use crate::compiled::{SymbolicPath, OMEGA0_ORDER, PATH_ORDER};
use crate::errors::{Diagnostic, ErrorKind, Source};
use crate::graph::{NodeId, Var};
use crate::omega0::{Omega0Bounds, Positivity};
use crate::print::number;

use super::blocks::SyncDraft;
use super::robots::RobotDraft;
use super::Resolver;

impl Resolver {
    /// `x⁽ᵏ⁾`, `y⁽ᵏ⁾` (`k ≤ PATH_ORDER`), v̄_d² and ω̄_d of every robot path.
    pub(super) fn path_derivatives(
        &mut self,
        robots: &[RobotDraft<'_>],
    ) -> Result<Vec<SymbolicPath>, Vec<ErrorKind>> {
        let mut robot_paths = Vec::new();
        for d in robots {
            let (x0, y0) = d.path.expect("checked");
            let mut x = [x0; PATH_ORDER + 1];
            let mut y = [y0; PATH_ORDER + 1];
            for k in 1..=PATH_ORDER {
                x[k] = self.graph.derivative(x[k - 1], Var::S);
                y[k] = self.graph.derivative(y[k - 1], Var::S);
            }
            let x1sq = self.graph.powi(x[1], 2);
            let y1sq = self.graph.powi(y[1], 2);
            let speed_sq = self.graph.add(x1sq, y1sq);
            let a = self.graph.mul(x[1], y[2]);
            let b = self.graph.mul(x[2], y[1]);
            let num = self.graph.sub(a, b);
            let turn_rate = self.graph.div(num, speed_sq);
            if self.graph.overflowed() {
                self.error(ErrorKind::TooLarge { limit: self.graph.limit(), span: d.item_span.into() });
                return self.bail();
            }
            robot_paths.push(SymbolicPath { x, y, speed_sq, turn_rate });
        }
        Ok(robot_paths)
    }

    /// `ω₀⁽ᵏ⁾` for `k ≤ OMEGA0_ORDER`.
    pub(super) fn omega0_derivatives(
        &mut self,
        sync: &SyncDraft,
    ) -> Result<[NodeId; OMEGA0_ORDER + 1], Vec<ErrorKind>> {
        let (w0, omega0_span) = sync.omega0.expect("checked");
        let mut f = [w0; OMEGA0_ORDER + 1];
        for k in 1..=OMEGA0_ORDER {
            f[k] = self.graph.derivative(f[k - 1], Var::T);
        }
        if self.graph.overflowed() {
            self.error(ErrorKind::TooLarge { limit: self.graph.limit(), span: omega0_span.into() });
            return self.bail();
        }
        Ok(f)
    }

    /// `ω₀ > 0` and finite on `[0, t_end]`: a refutation is an error, an undecided
    /// case the returned warning. Proved by branch and bound on the interval enclosure
    /// (section 9), never by sampling: a dip between sample points must not pass
    /// (issue 12).
    pub(super) fn omega0_positive(
        &mut self,
        omega0_code: &Code,
        t_end: f64,
        sync: &SyncDraft,
        source: &Source,
    ) -> (Omega0Bounds, Option<Diagnostic>) {
        let (_, omega0_span) = sync.omega0.expect("checked");
        let bounds = crate::omega0::bounds_of(omega0_code, t_end);
        let mut omega0_warning = None;
        if let Some(t) = bounds.non_finite {
            let w = omega0_code.with_f64(t, 0, |r| r.get(0, 0));
            self.invalid(
                omega0_span,
                format!("omega0(t) must be finite on [0, t_end], but omega0({}) = {}", number(t), number(w)),
                "not finite everywhere",
                Some(format!("t_end = {}", number(t_end))),
            );
        }
        match bounds.positive {
            Positivity::Proved => {}
            Positivity::Refuted { t, upper } => self.invalid(
                omega0_span,
                format!(
                    "omega0(t) must be positive on [0, t_end], but omega0({}) ≤ {} (interval bound)",
                    number(t),
                    number(upper)
                ),
                "not positive everywhere",
                Some(format!("t_end = {}", number(t_end))),
            ),
            Positivity::Undecided { lower, upper, t } => {
                omega0_warning = Some(Diagnostic::new(
                    ErrorKind::Omega0Undecided { lower, upper, t, t_end, span: omega0_span.into() },
                    source.clone(),
                ))
            }
        }
        (bounds, omega0_warning)
    }

    /// The gain condition (21) `ε_ω < inf ω₀ (1 − κ₁)(1 − κ₃)` against the bracket's
    /// upper end of inf ω₀: a warning, never an error (and none after an error).
    pub(super) fn gain_condition_21(
        &self,
        sync: &SyncDraft,
        inf: f64,
        source: &Source,
    ) -> Option<Diagnostic> {
        let (eps_omega, eps_span) = sync.eps_omega.expect("checked");
        let limit = inf * (1.0 - sync.kappa1) * (1.0 - sync.kappa3);
        (self.errors.is_empty() && eps_omega >= limit).then(|| {
            Diagnostic::new(
                ErrorKind::GainCondition {
                    eps_omega,
                    inf_omega0: inf,
                    one_minus_k1: 1.0 - sync.kappa1,
                    one_minus_k3: 1.0 - sync.kappa3,
                    limit,
                    span: eps_span.into(),
                },
                source.clone(),
            )
        })
    }
}
