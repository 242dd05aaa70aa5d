//! The reference problems of [`formation_core::reference`] (the paper's Fig. 4 and
//! Fig. 5 scenarios, docs/theory.md section 6, a cusp `(s³, s²)` and an EtsRo dynamic
//! formation) as verify [`Problem`]s, with the enclosures their paths carry. For
//! tests, benchmarks and examples.

use formation_core::reference;

use crate::problem::Problem;

pub use formation_core::reference::{
    cusp, etsro, etsro_dynamics, fig4, fig4_paths, fig5, fig5_paths, paper_formation, paper_scenario,
    paper_sync, CuspPath, Trig, TrigPath,
};

/// The verify problem of [`paper_scenario`]: the given paths and gains.
pub fn paper_problem(name: &str, paths: [TrigPath; 3], k1: f64, k2: f64, eps_omega: f64) -> Problem {
    Problem::from_scenario(&paper_scenario(name, paths, k1, k2, eps_omega))
}

/// The Fig. 4 problem with the printed gains (150, 70, 0.12).
pub fn fig4_problem() -> Problem {
    Problem::from_scenario(&reference::fig4())
}

/// The Fig. 5 problem with the printed gains.
pub fn fig5_problem() -> Problem {
    Problem::from_scenario(&reference::fig5())
}

/// One robot on the cusp `(s³, s²)` ([`reference::cusp`]).
pub fn cusp_problem() -> Problem {
    Problem::from_scenario(&reference::cusp())
}

/// Three EtsRo robots under the dynamic controller ([`reference::etsro`]).
pub fn etsro_problem() -> Problem {
    Problem::from_scenario(&reference::etsro())
}
