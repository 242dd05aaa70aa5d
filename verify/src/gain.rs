//! The bounds on ω₀ over `[0, t_end]` (branch and bound on its interval enclosure)
//! and the margin `ε₂ = inf ω₀ (1 − κ1)(1 − κ3) − ε_ω` of (21), (22): read by every
//! claim through the context; the claim itself is `claims::gain_condition`.

use formation_core::interval::Interval;
use formation_core::Formation;

use crate::bounds::{maximise, minimise, Budget, Minimum};
use crate::problem::Problem;

/// Grid points of the fallback estimate when ω₀ has no enclosure.
const GRID: usize = 10_000;

/// Bounds on ω₀ over the time range.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Omega0Bounds {
    /// inf ω₀: `lower` certified only when `certified`.
    pub inf: Minimum,
    /// sup ω₀: `upper` certified only when `certified`.
    pub sup: Minimum,
    /// Whether both come from an interval enclosure.
    pub certified: bool,
}

/// Brackets inf and sup of ω₀ over `[t0, t1]`: by branch and bound on its enclosure,
/// or, without one, estimated on a grid (not certified).
pub(crate) fn omega0_bounds(p: &Problem, (t0, t1): (f64, f64)) -> Omega0Bounds {
    let budget = Budget { rel: 1e-9, abs: 1e-12, max_boxes: 20_000 };
    if let Some(w) = &p.interval_omega0 {
        let f = |t: Interval| w.eval_interval(t);
        return Omega0Bounds {
            inf: minimise(t0, t1, f, budget),
            sup: maximise(t0, t1, f, budget),
            certified: true,
        };
    }
    let omega0 = &p.formation.sync.omega0;
    let (mut lo, mut hi) = ((f64::INFINITY, t0), (f64::NEG_INFINITY, t0));
    for k in 0..=GRID {
        let t = t0 + (t1 - t0) * k as f64 / GRID as f64;
        let v = omega0.value(t);
        if v < lo.0 {
            lo = (v, t);
        }
        if v > hi.0 {
            hi = (v, t);
        }
    }
    let estimate =
        |lower, upper, arg| Minimum { lower, upper, arg, boxes: GRID as u64 + 1, converged: false };
    Omega0Bounds {
        inf: estimate(f64::NEG_INFINITY, lo.0, lo.1),
        sup: estimate(hi.0, f64::INFINITY, hi.1),
        certified: false,
    }
}

/// `(1 − κ1)(1 − κ3)`, enclosed.
pub(crate) fn factor(f: &Formation) -> Interval {
    (Interval::ONE - f.sync.kappa1) * (Interval::ONE - f.sync.kappa3)
}

/// The margin ε₂ of (21), (22), and what it rests on.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Margin {
    /// A certified lower bound on ε₂ (or an estimate when not `certified`).
    pub eps2: f64,
    /// Whether `eps2` is certified.
    pub certified: bool,
    /// An upper bound (or estimate) of sup ω₀.
    pub sup_omega0: f64,
}

impl Margin {
    /// ε₂ from the bounds on ω₀: `inf ω₀ (1 − κ1)(1 − κ3) − ε_ω`, rounded down.
    pub(crate) fn new(f: &Formation, b: &Omega0Bounds) -> Self {
        let eps = f.sync.eps_omega;
        let inf = if b.certified { b.inf.lower } else { b.inf.upper };
        let sup = if b.certified { b.sup.upper } else { b.sup.lower };
        let eps2 =
            if inf.is_finite() { (Interval::point(inf) * factor(f) - eps).lo() } else { f64::NEG_INFINITY };
        Margin { eps2, certified: b.certified && eps2.is_finite(), sup_omega0: sup }
    }
}
