//! The allowed range of every setting of a scenario: the one table of the code
//! base. [`crate::scenario::Scenario::new`] checks a [`crate::scenario::ScenarioSpec`]
//! against it, the language checks each value against it as it reads it (so its
//! diagnostics point at the value's span), and sweeps check each grid value.
//!
//! The ranges are those of the theory (docs/theory.md sections 2–5: `k1, k2, γ, ε_ω > 0`,
//! `0 ≤ κ1, κ3 < 1`, `κ2 ≥ 0`, `Γx, Γy, Γθ ⪰ 0`, …); the limits of double precision
//! come on top ([`crate::resolution`]).

use std::fmt;

/// A set of allowed values.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum Range {
    /// `v > 0` (and finite).
    Positive,
    /// `v ≥ 0` (and finite).
    NonNegative,
    /// `0 ≤ v < 1`.
    Unit,
    /// An integer `v ≥ 1`.
    PositiveInteger,
    /// An integer `v ≥ 0`.
    NonNegativeInteger,
}

impl Range {
    /// Whether `v` is allowed.
    pub fn contains(self, v: f64) -> bool {
        v.is_finite()
            && match self {
                Range::Positive => v > 0.0,
                Range::NonNegative => v >= 0.0,
                Range::Unit => (0.0..1.0).contains(&v),
                Range::PositiveInteger => v >= 1.0 && v.fract() == 0.0,
                Range::NonNegativeInteger => v >= 0.0 && v.fract() == 0.0,
            }
    }

    /// The range in words, as diagnostics say it ("k1 must be positive, got 0").
    pub fn describe(self) -> &'static str {
        match self {
            Range::Positive => "positive",
            Range::NonNegative => "non-negative",
            Range::Unit => "in [0, 1)",
            Range::PositiveInteger => "a positive integer",
            Range::NonNegativeInteger => "a non-negative integer",
        }
    }
}

impl fmt::Display for Range {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.describe())
    }
}

/// Every setting with its range, by the name the language and `--sweep` use.
pub const RANGES: &[(&str, Range)] = &[
    // The kinematic law (12), (18) and the synchronisation (20), (22).
    ("k1", Range::Positive),
    ("k2", Range::Positive),
    ("gamma", Range::Positive),
    ("eps_omega", Range::Positive),
    ("kappa1", Range::Unit),
    ("kappa2", Range::NonNegative),
    ("kappa3", Range::Unit),
    ("weights", Range::NonNegative),
    // Actuator limits and the safety radius.
    ("v_max", Range::Positive),
    ("omega_max", Range::Positive),
    ("tau_max", Range::Positive),
    ("safety_radius", Range::Positive),
    // The safety filter (`safety { ... }`; its `gain` and `radius` share the keys of
    // the adaptive gain and the projection radius, and the radius is checked positive
    // on its own).
    ("lookahead", Range::Positive),
    ("omega_weight", Range::Positive),
    ("sensing", Range::Positive),
    // Simulation and the sampled plant.
    ("t_end", Range::Positive),
    ("output_step", Range::Positive),
    ("rtol", Range::Positive),
    ("atol", Range::Positive),
    ("sample_period", Range::Positive),
    ("delay", Range::NonNegative),
    ("noise", Range::NonNegative),
    ("seed", Range::NonNegativeInteger),
    // verify and tune.
    ("samples", Range::PositiveInteger),
    ("tolerance", Range::Positive),
    ("margin", Range::Positive),
    ("search box", Range::Positive),
    // The dynamic model (29) and the adaptive controller (34), (35).
    ("model", Range::Positive),
    ("damping", Range::NonNegative),
    ("K1", Range::Positive),
    ("gain", Range::Positive),
    ("layer", Range::Positive),
    ("radius", Range::NonNegative),
];

/// The range of `key`, if the table has it.
pub fn range_of(key: &str) -> Option<Range> {
    RANGES.iter().find(|(k, _)| *k == key).map(|&(_, r)| r)
}

/// A value outside its range.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{key} must be {range}, got {value}")]
pub struct RangeViolation {
    /// The setting, as named in [`RANGES`] (or with its robot or parameter).
    pub key: String,
    /// The value given.
    pub value: f64,
    /// Its allowed range.
    pub range: Range,
}

/// Checks `value` against the range of `key` (a key of [`RANGES`]); `label` names
/// it in the error (e.g. `k1` or `the gain for θ1`).
///
/// # Panics
/// If `key` is not in the table (a programming error).
pub fn check(key: &str, label: &str, value: f64) -> Result<f64, RangeViolation> {
    let range = range_of(key).unwrap_or_else(|| panic!("`{key}` is not in the table of ranges"));
    if range.contains(value) {
        Ok(value)
    } else {
        Err(RangeViolation { key: label.to_string(), value, range })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_key_is_listed_once() {
        for (i, (k, _)) in RANGES.iter().enumerate() {
            assert!(RANGES[i + 1..].iter().all(|(j, _)| j != k), "`{k}` twice");
        }
    }

    #[test]
    fn ranges_have_their_edges() {
        let cases = [
            (Range::Positive, [(0.0, false), (1e-300, true), (f64::INFINITY, false)]),
            (Range::NonNegative, [(0.0, true), (-1e-300, false), (f64::NAN, false)]),
            (Range::Unit, [(0.0, true), (1.0, false), (0.999, true)]),
            (Range::PositiveInteger, [(1.0, true), (0.0, false), (1.5, false)]),
            (Range::NonNegativeInteger, [(0.0, true), (-1.0, false), (2.0, true)]),
        ];
        for (range, values) in cases {
            for (v, ok) in values {
                assert_eq!(range.contains(v), ok, "{v} in {range}");
            }
        }
    }

    #[test]
    fn violations_read_as_the_language_writes_them() {
        let e = check("kappa1", "kappa1", 2.0).unwrap_err();
        assert_eq!(e.to_string(), "kappa1 must be in [0, 1), got 2");
        assert_eq!(check("k1", "k1", 3.0), Ok(3.0));
    }
}
