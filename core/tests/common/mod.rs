//! Shared test formations: the reference problems of `formation_core::reference`.
#![allow(dead_code)]

use formation_core::reference::{fig4_paths, paper_scenario};
use formation_core::Formation;

/// The paper's Fig. 4 formation (docs/theory.md section 6) with the given gains, validated.
pub fn fig4(k1: f64, k2: f64, eps_omega: f64) -> Formation {
    paper_scenario("fig4", fig4_paths(), k1, k2, eps_omega).into_spec().formation
}
