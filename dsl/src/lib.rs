//! # formation-dsl
//!
//! The `.formation` language of `docs/language.md`: [`compile()`] turns a file into
//! a [`Compiled`] file that holds core's validated [`formation_core::Scenario`]
//! ([`Compiled::scenario`], the value every run takes), whose robot paths are
//! compiled expression programs with symbolic derivatives.
//!
//! ```
//! let source = r#"
//! formation "pair"
//! path line(s) = (s, 0)
//! controller kinematic { k1 = 1; k2 = 2 }
//! robot a { path = line + world(0, 1); start = (0, 0.5, 0) }
//! robot b { path = line + world(0, -1); start = (0.2, -1.5, 0) }
//! sync { eps_omega = 0.05; omega0(t) = 0.5 }
//! "#;
//! let compiled = formation_dsl::compile("pair.formation", source).expect("compiles");
//! let scenario = compiled.scenario();
//! assert_eq!(scenario.formation().robots.len(), 2);
//! // ξ_a'(s) = (1, 0), symbolically.
//! assert_eq!(compiled.derivatives_text(0, 1), ("1".to_string(), "0".to_string()));
//! ```
//!
//! Stages, one module each: [`parser`] (pest grammar → [`ast`], every node with
//! its span), [`resolve`] (names, checks, building the [`graph`]; one submodule per
//! role), [`graph`] (hash-consed expression DAG with simplifying constructors and
//! symbolic d/ds), [`code`] (flat instruction lists evaluated in one pass over any
//! [`Scalar`]), [`program`] (a file's graph with the codes of its paths and ω₀, as
//! [`CompiledPath`] and [`CompiledScalar`]), [`interval_eval`] (the same lists over
//! outward-rounded intervals, constants entering as enclosures), [`print`](mod@print) (readable
//! infix) and [`errors`] (one diagnostic type for syntax and semantic errors,
//! rendered by miette). [`compiled`] holds what a compiled file is ([`Compiled`]: the
//! scenario, validated once ([`scenario`](mod@scenario)), and the language's own
//! data), built by `resolve` and returned by [`compile()`] (module
//! [`compile`](mod@compile)), so neither of those two uses the other. [`edit`] writes gains back
//! into the source at the recorded spans, comments and layout kept.
//!
//! Defaults where the file says nothing (docs/language.md): `gamma = 1`, `kappa1 = kappa2 =
//! kappa3 = 0`, `weights = identity`, `s_start = 0` (and each robot's `s` defaults
//! to `s_start`), `simulate { t_end = 30; output_step = 0.01; rtol = 1e-8; atol =
//! 1e-10; method = auto }`, `verify { samples = 10000; seed = 0 }`, `s_range` from
//! [`formation_core::Scenario::default_s_range`]. `k1`, `k2` (in `controller
//! kinematic` or in every robot), `eps_omega` and `omega0(t)` have no default and
//! are required. In `verify { ... }` every key other than `samples`, `seed` and
//! `s_range` is a named tolerance (a positive number), unless it is one edit away
//! from those keys.
//!
//! `controller dynamic` (module `resolve::dynamic`) makes the scenario's controller
//! dynamic, one `RobotDynamics` per robot ([`formation_core::Scenario::dynamics`]).
//! Required: `model`, `adapt` with all of `gain`, `layer`, `true_within`,
//! `initial`, and `K1` (in the controller or in every robot). Defaults: `nu0 = (0,
//! 0)`. The nominal Θ (centres of `relative`, `initial = nominal`) is the
//! controller's `model`; a robot's `model { ... }`
//! overrides only the keys it gives (its own true robot), `model = etsro` replaces
//! it whole. The controller's B̄ is each robot's true B̄ (r and b are known).
//!
//! Robot paths are compiled to order [`PATH_ORDER`] (= `formation_core::path::MAX_ORDER`),
//! ω₀ to order 2. `ω₀ > 0` on `[0, t_end]` is proved by branch and bound on its
//! interval enclosure ([`omega0`]): a re-checked witness of `ω₀(t) ≤ 0` is an input
//! error, an undecided case a warning. The gain condition (21) is checked against
//! the bracket of inf ω₀ and reported as a warning, never an error.
#![warn(missing_docs)]

pub mod ast;
pub mod code;
pub mod compile;
pub mod compiled;
pub mod edit;
pub mod enclosure;
pub mod errors;
pub mod family;
pub mod graph;
pub mod interval_eval;
pub mod lint;
pub mod omega0;
pub mod parser;
pub mod print;
pub mod program;
pub mod resolve;
pub mod scalar;
pub mod scenario;

pub use code::{Code, Outputs};
pub use compile::compile;
pub use compiled::{
    Compiled, GainSpans, Limits, PlotSettings, RobotSpans, SourceInfo, SymbolicPath, SymbolicScalar,
    TuneSettings, VerifySettings, OMEGA0_ORDER, PATH_ORDER,
};
pub use errors::{Diagnostic, Diagnostics, ErrorKind};
pub use family::PathFamily;
pub use formation_core::interval::Interval;
pub use graph::{Graph, NodeId, Var};
pub use program::{CompiledPath, CompiledScalar, PathCode, PathNodes, Program};
pub use scalar::Scalar;
