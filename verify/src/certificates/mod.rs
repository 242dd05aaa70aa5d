//! The machinery of the certificates of docs/theory.md section 8 (issue 8), computed
//! with Clarabel and then re-checked independently of the solver, shared by the
//! claims `cert.bounds`, `cert.input_bounds` (B, bounds along the run), `cert.gains`
//! (G, gain feasibility under actuator limits) and `cert.local_rate` (U, local
//! exponential rate and ultimate bound), whose runs are in [`crate::claims`], and by
//! the search of `formation tune`; for a dynamic controller G is the LP over diag(K1)
//! of `torque`.
//!
//! The common inputs of section 8 — `c = V(t₀)` (or V₂), the path bounds V̄ᵢ, Ω̄ᵢ,
//! the q-box of U and W̲, W̄ — are computed once per run (`cert_inputs::Common`) with interval
//! arithmetic (section 9).

pub(crate) mod bounds;
pub(crate) mod cholesky;
pub(crate) mod exact_rate;
pub(crate) mod gains;
pub(crate) mod lmi;
pub(crate) mod local_rate;
pub(crate) mod sampled;
pub(crate) mod socp;
pub(crate) mod torque;
pub mod tune;

// The common inputs are computed with the context, so they live apart (no cycle).
pub(crate) use crate::cert_inputs::{Common, PathRanges};
