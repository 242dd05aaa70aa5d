//! The first pass over the file: every item in file order, definitions (`const`,
//! `fn`, `path`) entering the scope as they come, robots, the controller and the
//! settings blocks read into an [`Items`].

use std::collections::HashMap;

use crate::ast::{Block, Entry, Expr, File, Ident, ItemKind, Span};
use crate::compiled::{Limits, TuneSettings, VerifySettings};
use crate::errors::ErrorKind;
use crate::graph::{NodeId, Var};

use super::blocks::{SimulateBlock, SyncDraft};
use super::dynamic::{self, DynamicDraft};
use super::names::{suggest, Binding, FnDef, Scope};
use super::robots::RobotDraft;
use super::safety::SafetyDraft;
use super::values::list;
use super::{Gains, Resolver};

/// What the pass over the items found, before the checks that need the whole file.
#[derive(Default)]
pub(super) struct Items<'a> {
    /// `formation "name"`: the name and its span.
    pub(super) formation: Option<(String, Span)>,
    /// Every robot, in file order.
    pub(super) robots: Vec<RobotDraft<'a>>,
    /// The robots' names, for duplicates.
    robot_names: HashMap<String, Span>,
    /// The first `controller` item.
    pub(super) controller: Option<ControllerDraft>,
    /// The settings blocks seen, for duplicates.
    blocks: HashMap<String, Span>,
    /// `sync { ... }`.
    pub(super) sync: Option<SyncDraft>,
    /// `limits { ... }`.
    pub(super) limits: Limits,
    /// `limits { safety_radius }` with its value's span.
    pub(super) safety_radius: Option<(f64, Span)>,
    /// `safety { ... }`.
    pub(super) safety: Option<SafetyDraft>,
    /// `simulate { ... }` with defaults.
    pub(super) simulate: SimulateBlock,
    /// `verify { ... }` with defaults.
    pub(super) verify: VerifySettings,
    /// `s_range`'s value, if given.
    pub(super) s_range_span: Option<Span>,
    /// `tune { ... }` as given.
    pub(super) tune: TuneSettings,
    /// `plot { ... }`, read once every robot is known.
    pub(super) plot: Option<&'a Block>,
}

/// The `controller` item as far as it resolved.
pub(super) struct ControllerDraft {
    /// Its kind (`kinematic`, `dynamic` or an unknown name).
    pub(super) span: Span,
    /// Its kinematic gains, by name, with their value spans.
    pub(super) gains: Gains,
    /// The kind is `kinematic` or `dynamic` (an unknown one was reported).
    pub(super) ok: bool,
    /// `controller kinematic`.
    pub(super) kinematic: bool,
    /// `controller dynamic`.
    pub(super) dynamic: Option<DynamicDraft>,
}

impl Resolver {
    /// The file must begin with `formation "name"`; an empty file ends resolution here.
    pub(super) fn first_item(&mut self, file: &File) -> Result<(), Vec<ErrorKind>> {
        match file.items.first() {
            None => {
                self.error(ErrorKind::Missing {
                    message: "the file is empty".into(),
                    span: Span::new(0, 0).into(),
                    label: "expected `formation \"name\"` here".into(),
                    help: Some("a file begins with `formation \"name\"`".into()),
                });
                return self.bail();
            }
            Some(first) if !matches!(first.kind, ItemKind::Formation { .. }) => {
                self.error(ErrorKind::Missing {
                    message: "the file must begin with `formation \"name\"`".into(),
                    span: Span::new(first.span.start, first.span.start).into(),
                    label: "expected `formation \"name\"` before this".into(),
                    help: None,
                });
            }
            Some(_) => {}
        }
        Ok(())
    }

    /// Every item in file order; a graph grown past its limit ends resolution.
    pub(super) fn items<'a>(&mut self, file: &'a File) -> Result<Items<'a>, Vec<ErrorKind>> {
        let mut items = Items::default();
        for (i, item) in file.items.iter().enumerate() {
            match &item.kind {
                ItemKind::Formation { name, name_span } => {
                    self.formation_item(&mut items, i, item.span, name, *name_span)
                }
                ItemKind::Const { name, value } => self.const_item(name, value),
                ItemKind::Fn { name, params, body } => self.fn_item(name, params, body),
                ItemKind::Path { name, param, body } => self.path_item(name, param, body),
                ItemKind::Robot { name, block } => self.robot_item(&mut items, name, item.span, block),
                ItemKind::Controller { kind, block } => self.controller_item(&mut items, kind, block),
                ItemKind::Block { name, block } => self.block_item(&mut items, name, block),
            }
            if self.graph.overflowed() {
                self.error(ErrorKind::TooLarge { limit: self.graph.limit(), span: item.span.into() });
                return self.bail();
            }
        }
        Ok(items)
    }

    fn formation_item(&mut self, items: &mut Items<'_>, i: usize, span: Span, name: &str, name_span: Span) {
        if let Some((_, first)) = &items.formation {
            self.error(ErrorKind::Duplicate {
                what: "item".into(),
                name: "formation".into(),
                span: span.into(),
                first: (*first).into(),
            });
        } else if i > 0 {
            self.invalid(span, "`formation \"name\"` must be the first item", "not first", None);
        }
        items.formation.get_or_insert((name.to_string(), name_span));
    }

    fn const_item(&mut self, name: &Ident, value: &Expr) {
        let ok = self.define_check(name);
        let node = self.expr(value, Scope::Constant);
        if ok {
            self.env.insert(name.name.clone(), Binding::Const { node, span: name.span });
        }
    }

    fn fn_item(&mut self, name: &Ident, params: &[Ident], body: &Expr) {
        let ok = self.define_check(name);
        let mut params_ok = true;
        for (j, p) in params.iter().enumerate() {
            // `fn lateral(s) = ...` is how the examples write it: only
            // the constants pi and e are off limits as parameters.
            if matches!(p.name.as_str(), "pi" | "e") {
                self.error(ErrorKind::Redefined { name: p.name.clone(), span: p.span.into() });
                params_ok = false;
            } else if let Some(q) = params[..j].iter().find(|q| q.name == p.name) {
                self.error(ErrorKind::Duplicate {
                    what: "parameter".into(),
                    name: p.name.clone(),
                    span: p.span.into(),
                    first: q.span.into(),
                });
                params_ok = false;
            }
        }
        let body =
            if params_ok { self.expr(body, Scope::Function { name: &name.name, params }) } else { None };
        if ok {
            let param_nodes: Vec<NodeId> =
                (0..params.len()).map(|j| self.graph.var(Var::Param(j as u16))).collect();
            let order = body.map(|b| self.graph.reachable(&[b])).unwrap_or_default();
            self.fns.push(FnDef { params: params.len(), body, order, param_nodes });
            self.env.insert(name.name.clone(), Binding::Fn { index: self.fns.len() - 1, span: name.span });
        }
    }

    fn path_item(&mut self, name: &Ident, param: &Ident, body: &Expr) {
        let ok = self.define_check(name);
        let xy = if param.name != "s" {
            self.invalid(
                param.span,
                format!("a path's parameter must be `s`, not `{}`", param.name),
                "write `s` here",
                None,
            );
            None
        } else {
            self.pair_expr(body)
        };
        if ok {
            self.env.insert(name.name.clone(), Binding::Path { xy, span: name.span });
        }
    }

    fn robot_item<'a>(&mut self, items: &mut Items<'a>, name: &Ident, item_span: Span, block: &'a Block) {
        if let Some(&first) = items.robot_names.get(&name.name) {
            self.error(ErrorKind::Duplicate {
                what: "robot".into(),
                name: name.name.clone(),
                span: name.span.into(),
                first: first.into(),
            });
        } else {
            items.robot_names.insert(name.name.clone(), name.span);
        }
        let draft = self.robot(name, item_span, block);
        items.robots.push(draft);
    }

    /// `controller kinematic { ... }` or `controller dynamic { ... }`; only the first counts.
    fn controller_item(&mut self, items: &mut Items<'_>, kind: &Ident, block: &Block) {
        if let Some(c) = &items.controller {
            self.error(ErrorKind::Duplicate {
                what: "block".into(),
                name: "controller".into(),
                span: kind.span.into(),
                first: c.span.into(),
            });
            return;
        }
        let mut c = ControllerDraft {
            span: kind.span,
            gains: HashMap::new(),
            ok: true,
            kinematic: false,
            dynamic: None,
        };
        match kind.name.as_str() {
            "kinematic" => {
                c.gains = self.kinematic_controller(block);
                c.kinematic = true;
            }
            "dynamic" => c.dynamic = Some(self.dynamic_controller(kind.span, block, &mut c.gains)),
            other => {
                self.error(ErrorKind::Unknown {
                    what: "controller".into(),
                    context: String::new(),
                    name: other.into(),
                    span: kind.span.into(),
                    help: suggest(other, ["kinematic", "dynamic"])
                        .or_else(|| Some("the controllers are `kinematic` and `dynamic`".into())),
                });
                c.ok = false;
            }
        }
        items.controller = Some(c);
    }

    /// The gains of `controller kinematic { ... }`; dynamic-only keys are errors.
    fn kinematic_controller(&mut self, block: &Block) -> Gains {
        let mut gains = HashMap::new();
        let (dynamic_only, rest): (Vec<&Entry>, Vec<&Entry>) =
            block.entries.iter().partition(|e| dynamic::DYNAMIC_ONLY.contains(&e.key.name.as_str()));
        for entry in dynamic_only {
            let key = &entry.key.name;
            self.invalid(
                entry.key.span,
                format!("`{key}` is a setting of `controller dynamic`, not of `controller kinematic`"),
                "dynamic controller only",
                Some(format!("remove `{key}`, or use `controller dynamic {{ ... }}`")),
            );
        }
        for entry in self.entries(rest, "controller kinematic", &["k1", "k2", "gamma"]) {
            let Some(e) = self.setting(entry) else { continue };
            // A present but invalid gain is reported once, not also as missing.
            let v = self.positive(&entry.key.name, e).unwrap_or(f64::NAN);
            gains.insert(entry.key.name.clone(), (v, e.span));
        }
        gains
    }

    /// A settings block: unknown and repeated blocks are errors.
    fn block_item<'a>(&mut self, items: &mut Items<'a>, name: &Ident, block: &'a Block) {
        const BLOCKS: [&str; 7] = ["sync", "limits", "plot", "simulate", "verify", "tune", "safety"];
        let n = name.name.as_str();
        if !BLOCKS.contains(&n) {
            self.error(ErrorKind::Unknown {
                what: "block".into(),
                context: String::new(),
                name: n.into(),
                span: name.span.into(),
                help: suggest(n, BLOCKS).or_else(|| Some(format!("the blocks are {}", list(&BLOCKS)))),
            });
            return;
        }
        if let Some(&first) = items.blocks.get(n) {
            self.error(ErrorKind::Duplicate {
                what: "block".into(),
                name: n.into(),
                span: name.span.into(),
                first: first.into(),
            });
            return;
        }
        items.blocks.insert(n.into(), name.span);
        match n {
            "sync" => items.sync = Some(self.sync(name.span, block)),
            "limits" => (items.limits, items.safety_radius) = self.limits(block),
            "simulate" => items.simulate = self.simulate(block),
            "verify" => (items.verify, items.s_range_span) = self.verify(block),
            "plot" => items.plot = Some(block),
            "safety" => items.safety = Some(self.safety(name.span, block)),
            _ => items.tune = self.tune(block),
        }
    }

    /// After the pass: at least one robot, and `sync` with `eps_omega` and `omega0(t)`;
    /// without `sync` resolution ends here.
    pub(super) fn required_items(&mut self, items: &mut Items<'_>) -> Result<SyncDraft, Vec<ErrorKind>> {
        let formation_span = items.formation_span();
        if items.robots.is_empty() {
            self.error(ErrorKind::Missing {
                message: "no robot: a formation needs at least one `robot NAME { ... }`".into(),
                span: formation_span.into(),
                label: "this formation has no robot".into(),
                help: Some("add `robot r1 { path = ...; start = (x, y, theta) }`".into()),
            });
        }
        let Some(sync) = items.sync.take() else {
            self.error(ErrorKind::Missing {
                message: "missing `sync { ... }` block".into(),
                span: formation_span.into(),
                label: "this formation has no `sync` block".into(),
                help: Some("add `sync { eps_omega = ...; omega0(t) = ... }`".into()),
            });
            return self.bail();
        };
        if sync.eps_omega.is_none() && !sync.eps_failed {
            self.missing_in(sync.span, "sync", "eps_omega", "eps_omega = 0.1");
        }
        if sync.omega0.is_none() && !sync.omega0_failed {
            self.missing_in(sync.span, "sync", "omega0(t)", "omega0(t) = 1");
        }
        Ok(sync)
    }

    /// A file without `formation "name"` (reported last, and only when nothing
    /// required is reported missing already).
    pub(super) fn missing_formation(&mut self, items: &Items<'_>) {
        if items.formation.is_none() && !self.errors.iter().any(|e| matches!(e, ErrorKind::Missing { .. })) {
            self.error(ErrorKind::Missing {
                message: "the file must begin with `formation \"name\"`".into(),
                span: Span::new(0, 0).into(),
                label: "expected `formation \"name\"`".into(),
                help: None,
            });
        }
    }
}

impl Items<'_> {
    /// Where "missing" errors about the whole file point: the formation's name.
    pub(super) fn formation_span(&self) -> Span {
        self.formation.as_ref().map(|(_, s)| *s).unwrap_or_default()
    }
}
