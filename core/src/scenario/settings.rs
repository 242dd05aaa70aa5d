//! The settings of `verify` and `tune` that a scenario carries (the language's
//! `verify { ... }` and `tune { ... }` blocks), with the defaults of docs/language.md.

use std::collections::BTreeMap;

/// What `verify` samples and where: the `verify { ... }` block.
#[derive(Clone, Debug, PartialEq)]
pub struct VerifySettings {
    /// Cases per sampled claim (default 10000).
    pub samples: u64,
    /// Random seed (default 0).
    pub seed: u64,
    /// The s range of the path bounds, if given; see
    /// [`crate::scenario::Scenario::default_s_range`].
    pub s_range: Option<(f64, f64)>,
    /// Named tolerances (positive), every other `name = value` of the block.
    pub tolerances: BTreeMap<String, f64>,
    /// Random starts of `safety.convergence` (default 16).
    pub safety_samples: u64,
}

impl Default for VerifySettings {
    fn default() -> Self {
        VerifySettings {
            samples: 10_000,
            seed: 0,
            s_range: None,
            tolerances: BTreeMap::new(),
            safety_samples: 16,
        }
    }
}

/// The search boxes of `tune` (the `tune { ... }` block), as given; `tune` applies
/// its defaults where one is `None`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TuneSettings {
    /// Search box for k1.
    pub k1: Option<(f64, f64)>,
    /// Search box for k2.
    pub k2: Option<(f64, f64)>,
    /// Search box for ε_ω.
    pub eps_omega: Option<(f64, f64)>,
    /// Margin for (21).
    pub margin: Option<f64>,
}

/// A box of initial poses `((x_lo, x_hi), (y_lo, y_hi), (θ_lo, θ_hi))` for the
/// certificates (docs/theory.md section 8).
pub type StartBox = [(f64, f64); 3];
