//! The bounds on ω₀ over `[0, t_end]` (branch and bound on its interval enclosure)
//! and the margin `ε₂ = inf ω₀ (1 − κ1)(1 − κ3) − ε_ω` of (21), (22): read by every
//! claim through the context; the claim itself is `claims::gain_condition`.

use formation_core::interval::Interval;
use formation_core::Formation;

use crate::bounds::Minimum;
use crate::problem::Problem;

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

/// inf and sup of ω₀ over `[0, t_end]`: the bracket the scenario computed as it was
/// validated ([`formation_core::Scenario::omega0_bounds`], by branch and bound on ω₀'s
/// enclosure or, without one, estimated on a grid and not certified), not computed
/// again.
pub(crate) fn omega0_bounds(p: &Problem) -> Omega0Bounds {
    let b = &p.omega0;
    Omega0Bounds { inf: b.inf, sup: b.sup, certified: b.certified }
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
