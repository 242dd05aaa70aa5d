//! # formation-core
//!
//! The mathematics of formation path following for unicycle robots (Ghommam,
//! Mehrjerdi, Saad and Mnif, 2010), independent of any file format. Equation numbers
//! refer to the project's reference, `docs/theory.md`.
//!
//! - [`scenario`]: one validated [`Scenario`] (formation, controller, plant and the
//!   settings of simulation, `verify` and `tune`) that every run takes, with the one
//!   table of allowed ranges;
//! - [`path`], [`paths`], [`enclosure`]: planar paths ξ(s) with analytic derivatives
//!   and interval enclosures — lines, circles, sinusoids, trigonometric paths, and the
//!   world-frame, body-frame and explicit robot paths of section 1;
//! - [`reference`](mod@reference): reference problems with known properties — the paper's Fig. 4,
//!   Fig. 5 and EtsRo scenarios (docs/theory.md section 6) and a cusp;
//! - [`quantities`]: θ_d, v̄_d, ω̄_d and their s-derivatives (3)–(10);
//! - [`tracking`]: the tracking errors (7);
//! - [`controller`]: the kinematic law (12), (18);
//! - [`sync`]: the synchronisation law (20), (22);
//! - [`closed_loop`]: the formation's vector field, V (14) and the right-hand side of (19);
//! - [`integrator`], [`simulate`]: adaptive integration with dense output —
//!   Dormand–Prince, the stiffly stable Radau IIA method (chosen by
//!   `method = auto | implicit`) and its Newton solvers;
//! - [`closed_loop_jacobian`]: the kinematic loop's Jacobian in the
//!   block-diagonal-plus-rank-two form behind its O(N) Newton solves;
//! - [`cancel`]: cancelling and watching a run ([`cancel::RunControl`]);
//! - [`dynamics`], [`projection`], [`dynamic_loop`]: the dynamic model (29), the
//!   projection operator (section 5) and the adaptive torque controller (30)–(35);
//! - [`qp`]: an exact dense active-set solver (Goldfarb–Idnani) for the small
//!   quadratic programs of a safety filter;
//! - [`resolution`]: the scales double precision resolves, and the work caps;
//! - [`interval`]: outward-rounded interval arithmetic (section 9);
//! - [`smoothness`]: whether an expression is C^∞ on a box, primitive by primitive
//!   (the condition under which a derivative enclosure encloses the derivative);
//! - [`bounds`]: rigorous brackets of the minimum and maximum of a function of one
//!   variable by branch and bound on interval enclosures (section 9).
//!
//! ```
//! use formation_core::prelude::*;
//! use formation_core::reference;
//!
//! // The paper's Fig. 4 formation (docs/theory.md section 6), simulated for 5 s.
//! let scenario = reference::fig4().modify(|s| s.simulation.t_end = 5.0).expect("valid");
//! let (samples, run) = scenario.simulate_to_vec(&RunOptions::default()).expect("runs");
//! assert_eq!(samples.len(), 501);
//! assert!(run.stats.max_v_increase <= 1e-9, "V (14) never increases");
//! ```
#![warn(missing_docs)]

mod body_offset;
pub mod bounds;
pub mod cancel;
pub mod closed_loop;
pub mod closed_loop_jacobian;
pub mod controller;
pub mod dynamic_loop;
pub mod dynamic_loop_jacobian;
pub mod dynamics;
pub mod enclosure;
pub mod errors;
pub mod formation;
pub mod integrator;
pub mod interval;
pub mod interval_lanes;
pub mod jet;
mod order;
pub mod parallel;
pub mod path;
pub mod paths;
pub mod plant;
pub mod prelude;
pub mod projection;
pub mod qp;
pub mod quantities;
pub mod random;
pub mod reference;
pub mod resolution;
mod run_start;
pub mod safety;
pub mod scenario;
pub mod simulate;
pub mod smoothness;
pub mod sweep;
pub mod sync;
pub mod tracking;
pub mod wide;

pub use cancel::{Cancel, Cancelled, RunControl};
pub use enclosure::{IntervalFunction, IntervalPath, IntervalPaths};
pub use errors::{CoreError, NumericalFailure};
pub use formation::{
    ActuatorLimits, Formation, KinematicGains, Method, Pose, Robot, SimulationSettings, SyncLaw, Weights,
};
pub use path::{Path, ScalarFunction};
pub use scenario::{Controller, Scenario, ScenarioBuilder, ScenarioSpec, ValidationError};
