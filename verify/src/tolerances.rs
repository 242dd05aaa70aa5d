//! The named tolerances of the claims, settable in the file's `verify { ... }` block.

use std::collections::BTreeMap;

/// Named tolerances, settable in the file's `verify { ... }` block.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tolerances {
    /// `lyapunov`: relative tolerance of the identity (19); default 1e-10.
    pub lyapunov: f64,
    /// `regularity`: the absolute floor of Assumption 1 (4), in the squared units of
    /// ξ' (default 1e-12): `assumption1.regular` is proved when the certified
    /// `min |ξ'|²` exceeds it, and refuted only at a point where the path is smooth
    /// and the enclosure of `|ξ'|²` is at most it. (It was relative, τ = this ·
    /// max |ξ'|², which refuted regular paths whose |ξ'|² spans many decades.)
    pub regularity: f64,
    /// `coincidence`: start positions closer than this (m) coincide; default 1e-9.
    pub coincidence: f64,
    /// `s_rate`: relative slack of `ṡᵢ ≥ ε₂` (22); default 1e-12.
    pub s_rate: f64,
    /// `v_increase`: allowed increase of V between samples, in units of the
    /// integrator's own error scale; default 100.
    pub v_increase: f64,
    /// `converged`: errors above this at t_end are a warning of claim 5; default 1e-2.
    pub converged: f64,
}

impl Default for Tolerances {
    fn default() -> Self {
        Tolerances {
            lyapunov: 1e-10,
            regularity: 1e-12,
            coincidence: 1e-9,
            s_rate: 1e-12,
            v_increase: 100.0,
            converged: 1e-2,
        }
    }
}

impl Tolerances {
    /// The names accepted in `verify { ... }`.
    pub const NAMES: [&'static str; 6] =
        ["lyapunov", "regularity", "coincidence", "s_rate", "v_increase", "converged"];

    /// The defaults overridden by `named`; unknown names and invalid values give a warning each.
    pub fn from_named(named: &BTreeMap<String, f64>) -> (Self, Vec<String>) {
        let mut t = Tolerances::default();
        let mut warnings = Vec::new();
        for (name, &v) in named {
            let slot = match name.as_str() {
                "lyapunov" => &mut t.lyapunov,
                "regularity" => &mut t.regularity,
                "coincidence" => &mut t.coincidence,
                "s_rate" => &mut t.s_rate,
                "v_increase" => &mut t.v_increase,
                "converged" => &mut t.converged,
                _ => {
                    warnings.push(format!(
                        "unknown tolerance `{name}` ignored (known: {})",
                        Tolerances::NAMES.join(", ")
                    ));
                    continue;
                }
            };
            if v.is_finite() && v >= 0.0 {
                *slot = v;
            } else {
                warnings.push(format!("tolerance `{name}` = {v} ignored: it must be finite and ≥ 0"));
            }
        }
        (t, warnings)
    }
}
