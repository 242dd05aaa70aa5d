//! What a compiled file is: core's validated [`Scenario`] and what only the language
//! has — the symbolic nodes, the source spans, the warnings. Built by
//! [`crate::resolve`] and returned by [`crate::compile()`]; kept apart so neither of
//! those modules depends on the other. Each fact is stored once: the scenario's are
//! reached through [`Compiled::scenario`].

use std::sync::Arc;

use formation_core::Scenario;

use crate::ast::Span;
use crate::errors::{Diagnostic, ErrorKind, Source};
use crate::graph::NodeId;
use crate::program::Program;

/// The highest derivative order compiled for every robot path
/// ([`formation_core::path::MAX_ORDER`]).
pub const PATH_ORDER: usize = formation_core::path::MAX_ORDER;

/// The highest derivative order compiled for ω₀(t).
pub const OMEGA0_ORDER: usize = 2;

/// The global `limits { v_max; omega_max; tau_max }` as given: each robot's own
/// limits default to these (the resolved ones are in the scenario's robots, and
/// `safety_radius` is the formation's).
pub type Limits = formation_core::ActuatorLimits;

// The `verify { ... }` and `tune { ... }` blocks are core's settings types: one
// definition for the language and the library.
pub use formation_core::scenario::{TuneSettings, VerifySettings};

/// Node ids of a robot path's derivatives in [`Program::graph`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SymbolicPath {
    /// `x⁽ᵏ⁾` for `k = 0 ..= PATH_ORDER`.
    pub x: [NodeId; PATH_ORDER + 1],
    /// `y⁽ᵏ⁾` for `k = 0 ..= PATH_ORDER`.
    pub y: [NodeId; PATH_ORDER + 1],
    /// `x'² + y'²` = v̄_d².
    pub speed_sq: NodeId,
    /// `ω̄_d = (x' y'' − x'' y') / (x'² + y'²)`.
    pub turn_rate: NodeId,
}

/// Node ids of ω₀ and its derivatives.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SymbolicScalar {
    /// `ω₀⁽ᵏ⁾` for `k = 0 ..= OMEGA0_ORDER`.
    pub f: [NodeId; OMEGA0_ORDER + 1],
}

/// The value spans of the gains a block sets itself (`None`: not in that block), as
/// the parser gives them ([`SourceInfo::value_span`] drops what trails them), so
/// [`crate::edit`] can replace them without scanning the text.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct GainSpans {
    /// `k1 = ...`'s value.
    pub k1: Option<Span>,
    /// `k2 = ...`'s value.
    pub k2: Option<Span>,
    /// `K1 = diag(a, b)`'s value (the dynamic controller's torque-loop gain).
    pub k1_matrix: Option<Span>,
}

/// Where a robot's items are in the source.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RobotSpans {
    /// The robot's name.
    pub name: Span,
    /// Its `path = ...` value.
    pub path: Span,
    /// Its `start = ...` value.
    pub start: Span,
    /// The gains it sets itself.
    pub gains: GainSpans,
}

/// The source and the spans of its main items, so later stages can point at them.
#[derive(Clone, Debug)]
pub struct SourceInfo {
    /// The file name given to [`crate::compile()`].
    pub file_name: String,
    /// The file's text, shared with every diagnostic.
    pub source: Source,
    /// `formation "name"`.
    pub formation: Span,
    /// Each robot, in file order.
    pub robots: Vec<RobotSpans>,
    /// The `controller` item, if any.
    pub controller: Option<Span>,
    /// The gains the `controller` block sets.
    pub controller_gains: GainSpans,
    /// The `sync` block's name.
    pub sync: Span,
    /// `eps_omega`'s value.
    pub eps_omega: Span,
    /// `omega0(t)`'s body.
    pub omega0: Span,
    /// `s_range`'s value, if given.
    pub s_range: Option<Span>,
    /// `simulate { delay }`'s value, if given (the scenario's delay is then the
    /// file's, else 0).
    pub delay: Option<Span>,
    /// `simulate { seed }`'s value, if given (the scenario's seed is then the
    /// file's, else 0).
    pub seed: Option<Span>,
}

impl SourceInfo {
    /// A diagnostic pointing into this file.
    pub fn diagnostic(&self, kind: ErrorKind) -> Diagnostic {
        Diagnostic::new(kind, self.source.clone())
    }

    /// `span` without the blanks and `//` comment that trail a value: the parser's
    /// span of an expression ends after them (comments are blanked before parsing).
    /// An expression holds no string, so a `//` on its last line starts a comment.
    pub fn value_span(&self, span: Span) -> Span {
        let text: &str = self.source.inner();
        let mut end = span.end;
        loop {
            let t = text[span.start..end].trim_end();
            let line = t.rfind('\n').map_or(0, |i| i + 1);
            match t[line..].find("//") {
                Some(i) => end = span.start + line + i,
                None => return Span::new(span.start, span.start + t.len()),
            }
        }
    }

    /// A custom error or note at `span`.
    pub fn custom(&self, span: Span, message: &str, label: &str, help: Option<&str>) -> Diagnostic {
        self.diagnostic(ErrorKind::Custom {
            message: message.to_string(),
            span: span.into(),
            label: label.to_string(),
            help: help.map(str::to_string),
        })
    }
}

/// `plot { ... }`: how figures draw the formation.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct PlotSettings {
    /// `shape = (NAME, …)`: robot indices in the order the snapshots of panel (a)
    /// join them (the first repeated last closes the polygon); `None`: file order, open.
    pub shape: Option<Vec<usize>>,
}

/// A compiled `.formation` file: its validated [`Scenario`] and the language's own
/// data.
#[derive(Clone, Debug)]
pub struct Compiled {
    /// The formation, controller, plant and settings, validated once by
    /// [`Scenario::new`]: robot paths are [`crate::CompiledPath`], ω₀ a
    /// [`crate::CompiledScalar`].
    pub(crate) scenario: Scenario,
    /// The global `limits { ... }` as written (the robots' resolved limits are the
    /// scenario's).
    pub limits: Limits,
    /// The shared expression graph and instruction lists.
    pub program: Arc<Program>,
    /// Per robot, in file order: the nodes of its derivatives.
    pub robot_paths: Vec<SymbolicPath>,
    /// The nodes of ω₀, ω₀', ω₀''.
    pub omega0: SymbolicScalar,
    /// Warnings, e.g. a violated gain condition (21).
    pub warnings: Vec<Diagnostic>,
    /// `plot { ... }` (default when absent).
    pub plot: PlotSettings,
    /// The source and item spans.
    pub source: SourceInfo,
}

impl Compiled {
    /// Readable infix text of `x⁽ᵏ⁾` and `y⁽ᵏ⁾` of robot `robot`, `k = order`.
    pub fn derivatives_text(&self, robot: usize, order: usize) -> (String, String) {
        let p = &self.robot_paths[robot];
        let g = self.program.graph();
        (crate::print::infix(g, p.x[order]), crate::print::infix(g, p.y[order]))
    }

    /// Readable infix text of `ω₀⁽ᵏ⁾`, `k = order ≤ 2`.
    pub fn omega0_text(&self, order: usize) -> String {
        crate::print::infix(self.program.graph(), self.omega0.f[order])
    }
}
