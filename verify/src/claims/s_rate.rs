//! Claim `eq22.s_rate`: `ṡᵢ ≥ ε₂ > 0` (22) at random states of the kinematic loop
//! ([`crate::sampled`]), with ε₂ the margin of (21) ([`crate::gain::Margin`]).

use serde_json::json;

use formation_core::closed_loop::ROBOT_STATES;
use formation_core::Formation;

use crate::cases::Scratch;
use crate::context::{finite, Context, Outcome};
use crate::report::Status;
use crate::sampled::{outcome, sample, Judge, Judged};

/// (22): `ṡᵢ ≥ threshold` for every robot, within `tol · (1 + |ṡ₀| + ε_ω)`.
pub(crate) struct RateJudge {
    pub threshold: f64,
    pub tol: f64,
}

impl Judge for RateJudge {
    fn judge(&self, f: &Formation, scratch: &Scratch) -> Judged {
        let dy = &scratch.dy;
        let min = (0..f.robots.len()).map(|i| dy[ROBOT_STATES * i + 3]).fold(f64::INFINITY, f64::min);
        let allowed = self.tol * (1.0 + dy[dy.len() - 1].abs() + f.sync.eps_omega);
        Judged { badness: (self.threshold - min) / allowed, metric: -min }
    }
}

/// Runs claim `eq22.s_rate`.
pub(crate) fn run(cx: &Context<'_>, id: &str) -> Outcome {
    let m = &cx.margin;
    let positive = m.eps2 > 0.0;
    let judge = RateJudge { threshold: if positive { m.eps2 } else { 0.0 }, tol: cx.tol.s_rate };
    let Some(run) = sample(cx, id, &judge) else {
        return Outcome::stopped();
    };
    let min_s_dot = run.worst.as_ref().map(|(m, _)| -m);
    let evidence = json!({
        "eps2": finite(m.eps2),
        "eps2_certified": m.certified,
        "threshold": judge.threshold,
        "min_s_dot": min_s_dot,
        "tolerance": cx.tol.s_rate,
    });
    let mut out = outcome(cx, id, &run, &judge, evidence);
    out.summary = format!(
        "min ṡᵢ = {:.6} ≥ {:.6} over {} cases",
        min_s_dot.unwrap_or(f64::NAN),
        judge.threshold,
        run.cases
    );
    if out.status == Status::Held {
        if !positive {
            out.status = Status::Inconclusive;
            out.reason = Some(format!(
                "(21) fails (ε₂ = {:.6} ≤ 0), so (22) gives no positive lower bound; the sampled ṡᵢ stayed positive",
                m.eps2
            ));
        } else if !m.certified {
            out.warnings.push("ε₂ is estimated, not certified: ω₀ has no interval enclosure".into());
        }
    } else if out.status == Status::Refuted {
        out.summary = format!("ṡᵢ < {:.6} in {} of {} cases", judge.threshold, run.failures, run.cases);
    }
    out
}
