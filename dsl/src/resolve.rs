//! Names and meaning: resolves every name, checks every item and value, builds
//! the shared expression graph and assembles the [`Compiled`] formation.
//!
//! One module per role: `names` (scopes, expressions, calls, suggestions),
//! `values` (constant numbers, tuples, ranges and block entries with their range
//! checks), `items` (the first pass over the file), `robots` (robot paths and
//! settings, per-robot gains), `blocks` (`sync`, `limits`, `simulate`, `verify`,
//! `tune`), `safety` (`safety { ... }` and its checks), `dynamic` (`controller
//! dynamic`), `limits` (the resolution limits of the settings), `derive` (symbolic
//! derivatives, `ω₀ > 0`, (21)) and `assemble` (the [`Compiled`] value), run in that
//! order.

use std::collections::HashMap;

use crate::ast::{File, ItemKind, Span};
use crate::code::Code;
use crate::compiled::{Compiled, SymbolicScalar};
use crate::errors::{ErrorKind, Source};
use crate::graph::{Graph, NodeId, Var};
use crate::program::BodyFrame;

mod assemble;
mod blocks;
mod derive;
mod dynamic;
mod items;
mod limits;
mod names;
mod robots;
mod safety;
mod values;

pub use names::edit_distance;
pub(crate) use names::suggest;

use assemble::Checked;
use names::{Binding, FnDef};

/// The gains set in `controller kinematic`, by name, with their spans.
type Gains = HashMap<String, (f64, Span)>;

struct Resolver {
    graph: Graph,
    errors: Vec<ErrorKind>,
    env: HashMap<String, Binding>,
    fns: Vec<FnDef>,
    call_memo: HashMap<(usize, Vec<NodeId>), NodeId>,
    /// Robot paths `centre + body(lx, ly)` by their `(x, y)` nodes: the centre and
    /// offset, so the hot path can evaluate them by jets.
    body_frames: HashMap<(NodeId, NodeId), BodyFrame>,
    /// Keys offered by "did you mean" for an unknown key: not reported missing too.
    suggested: Vec<String>,
}

/// The most robots one file may declare (the simulator is benchmarked to 10,000).
pub const MAX_ROBOTS: usize = 100_000;

/// Resolves a parsed file. `errors` are those already found by the parser.
pub fn resolve(file: &File, errors: Vec<ErrorKind>, source: Source) -> Result<Compiled, Vec<ErrorKind>> {
    // Refuse an oversized formation before building any of it.
    if let Some(item) = file.items.iter().filter(|i| matches!(i.kind, ItemKind::Robot { .. })).nth(MAX_ROBOTS)
    {
        let mut errors = errors;
        errors.push(ErrorKind::TooManyRobots { limit: MAX_ROBOTS, span: item.span.into() });
        return Err(errors);
    }
    let mut r = Resolver {
        graph: Graph::default(),
        errors,
        env: HashMap::new(),
        fns: Vec::new(),
        call_memo: HashMap::new(),
        body_frames: HashMap::new(),
        suggested: Vec::new(),
    };
    r.file(file, source)
}

impl Resolver {
    fn error(&mut self, e: ErrorKind) {
        self.errors.push(e);
    }

    fn invalid(
        &mut self,
        span: Span,
        message: impl Into<String>,
        label: impl Into<String>,
        help: Option<String>,
    ) {
        self.error(ErrorKind::Invalid {
            message: message.into(),
            span: span.into(),
            label: label.into(),
            help,
        });
    }

    /// Ends resolution with the errors found so far.
    fn bail<T>(&mut self) -> Result<T, Vec<ErrorKind>> {
        Err(std::mem::take(&mut self.errors))
    }

    /// Ends resolution if any error was found.
    fn stop_on_errors(&mut self) -> Result<(), Vec<ErrorKind>> {
        if self.errors.is_empty() {
            Ok(())
        } else {
            self.bail()
        }
    }

    /// The whole file, in steps: the items in file order, what is required, the
    /// robots' gains and dynamics, the symbolic derivatives, the checks of ω₀ and of
    /// the settings that need ω₀, and the assembly.
    fn file(&mut self, file: &File, source: Source) -> Result<Compiled, Vec<ErrorKind>> {
        self.first_item(file)?;
        let mut items = self.items(file)?;
        let sync = self.required_items(&mut items)?;
        let controller = items.controller.as_ref();
        let gains = self.robot_gains(&items.robots, controller, items.formation_span());
        let dynamics = self.dynamics(controller, &items.robots);
        let plot = self.plot(items.plot, &items.robots);
        let safety_warnings = self.safety_checks(&items);
        self.missing_formation(&items);
        self.stop_on_errors()?;

        let robot_paths = self.path_derivatives(&items.robots)?;
        let f = self.omega0_derivatives(&sync)?;
        let omega0_groups: Vec<Vec<NodeId>> = f.iter().map(|&n| vec![n]).collect();
        let omega0_code = Code::new(&self.graph, Var::T, &omega0_groups);
        let t_end = items.simulate.settings.t_end;
        let (bounds, omega0_warning) = self.omega0_positive(&omega0_code, t_end, &sync, &source);
        let mut warnings: Vec<_> = omega0_warning.into_iter().collect();
        warnings.extend(self.gain_condition_21(&sync, bounds.inf.upper, &source));
        warnings
            .extend(safety_warnings.into_iter().map(|w| crate::errors::Diagnostic::new(w, source.clone())));

        let starts: Vec<f64> = items.robots.iter().map(|d| d.s.unwrap_or(sync.s_start)).collect();
        self.s_range_contains_starts(&items.robots, &starts, items.verify.s_range, items.s_range_span);
        if self.errors.is_empty() {
            self.sync_limits(&limits::SyncScales {
                sync: &sync,
                robots: &items.robots,
                starts: &starts,
                simulate: &items.simulate.settings,
                // Values ω₀ surely reaches (enclosures at points found by branch and bound).
                omega0: (bounds.inf.upper, bounds.sup.lower),
                omega0_span: sync.omega0.expect("checked").1,
                eps_span: sync.eps_omega.expect("checked").1,
            });
        }
        self.stop_on_errors()?;

        let checked = Checked {
            gains,
            starts,
            dynamics,
            robot_paths,
            omega0: SymbolicScalar { f },
            omega0_code,
            warnings,
            plot,
        };
        self.assemble(items, sync, checked, &source).map_err(|e| vec![e])
    }
}
