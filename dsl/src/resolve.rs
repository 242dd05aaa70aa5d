//! Names and meaning: resolves every name, checks every item and value, builds
//! the shared expression graph and assembles the [`Compiled`] formation.

use std::collections::HashMap;
use std::sync::Arc;

use formation_core::resolution::within_magnitude;
use formation_core::{
    ActuatorLimits, Formation, KinematicGains, Method, Pose, Robot, SimulationSettings, SyncLaw, Weights,
};

use crate::ast::{BinOp, Block, Entry, EntryKind, Expr, ExprKind, File, Ident, ItemKind, Span};
use crate::compile::{
    Compiled, Limits, RobotSpans, SampledData, SourceInfo, SymbolicPath, SymbolicScalar, TuneSettings,
    VerifySettings, OMEGA0_ORDER, PATH_ORDER,
};
use crate::errors::{Diagnostic, ErrorKind, Source};
use crate::graph::{Const, Func, Graph, NodeId, Var};
use crate::omega0::{Omega0Bounds, Positivity};
use crate::print::number;
use crate::program::{BodyFrame, Code, CompiledPath, CompiledScalar, PathNodes, Program};

mod dynamic;
mod limits;

/// Names that can never be defined.
const RESERVED: [&str; 4] = ["pi", "e", "s", "t"];

/// The edit distance between two names (Levenshtein).
pub fn edit_distance(a: &str, b: &str) -> usize {
    // Optimal string alignment: Levenshtein plus adjacent transpositions (`t_edn`).
    let a: Vec<char> = a.chars().collect();
    let b: Vec<char> = b.chars().collect();
    let w = b.len() + 1;
    let mut d = vec![0usize; (a.len() + 1) * w];
    for i in 0..=a.len() {
        d[i * w] = i;
    }
    for (j, x) in d.iter_mut().enumerate().take(w) {
        *x = j;
    }
    for i in 1..=a.len() {
        for j in 1..=b.len() {
            let cost = usize::from(a[i - 1] != b[j - 1]);
            let mut v = (d[(i - 1) * w + j - 1] + cost).min(d[(i - 1) * w + j] + 1).min(d[i * w + j - 1] + 1);
            if i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1] {
                v = v.min(d[(i - 2) * w + j - 2] + 1);
            }
            d[i * w + j] = v;
        }
    }
    d[a.len() * w + b.len()]
}

/// "did you mean `x`?" for the closest candidate, if close enough: a third of the
/// name's length in edits, and one edit for names of two to five characters
/// (`kl` → `k1`).
pub(crate) fn suggest<'a>(name: &str, candidates: impl IntoIterator<Item = &'a str>) -> Option<String> {
    closest(name, candidates).map(|c| format!("did you mean `{c}`?"))
}

/// The candidate [`suggest`] names.
fn closest<'a>(name: &str, candidates: impl IntoIterator<Item = &'a str>) -> Option<&'a str> {
    let len = name.chars().count();
    let limit = (len / 3).max(usize::from(len >= 2));
    candidates
        .into_iter()
        .filter(|c| *c != name)
        // Ties go to the candidate that differs only in case (`I_W` → `I_w`).
        .map(|c| (edit_distance(name, c), edit_distance(&name.to_lowercase(), &c.to_lowercase()), c))
        .filter(|(d, _, _)| *d <= limit && *d > 0)
        .min()
        .map(|(_, _, c)| c)
}

/// Why a familiar non-smooth function is missing, and what to write instead.
fn kinked_function_help(name: &str) -> Option<String> {
    const KINKED: [&str; 9] = ["abs", "min", "max", "floor", "ceil", "round", "sign", "sgn", "mod"];
    KINKED.contains(&name).then(|| {
        format!(
            "`{name}` is left out on purpose: it has a kink or a jump, and the controller needs paths \
             with derivatives up to order {PATH_ORDER} (docs/language.md, \"Functions: where they are \
             smooth\"); for |x| a smooth stand-in is `sqrt(x^2 + 1e-6)`"
        )
    })
}

#[derive(Clone, Copy)]
enum Scope<'a> {
    /// A `const` or a setting: no free variable.
    Constant,
    /// A `fn` body: its parameters and consts only.
    Function { name: &'a str, params: &'a [Ident] },
    /// A path or offset: free variable `s`.
    Path,
    /// `omega0(t)`: free variable `t`.
    Omega0,
}

enum Binding {
    Const { node: Option<NodeId>, span: Span },
    Fn { index: usize, span: Span },
    Path { xy: Option<(NodeId, NodeId)>, span: Span },
}

impl Binding {
    fn span(&self) -> Span {
        match self {
            Binding::Const { span, .. } | Binding::Fn { span, .. } | Binding::Path { span, .. } => *span,
        }
    }
}

/// The gains set in `controller kinematic`, by name, with their spans.
type Gains = HashMap<String, (f64, Span)>;

struct FnDef {
    params: usize,
    body: Option<NodeId>,
    order: Vec<NodeId>,
    param_nodes: Vec<NodeId>,
}

#[derive(Default)]
struct RobotDraft<'a> {
    name: Option<Ident>,
    item_span: Span,
    path: Option<(NodeId, NodeId)>,
    path_span: Option<Span>,
    path_failed: bool,
    start: Option<Pose>,
    start_span: Option<Span>,
    s: Option<f64>,
    s_span: Option<Span>,
    start_box: Option<[(f64, f64); 3]>,
    start_box_span: Option<Span>,
    k1: Option<f64>,
    k2: Option<f64>,
    gamma: Option<f64>,
    limits: ActuatorLimits,
    /// `nu0`, `K1`, `model`: resolved once the controller is known.
    dynamic_entries: Vec<&'a Entry>,
}

#[derive(Default)]
struct SyncDraft {
    span: Span,
    eps_omega: Option<(f64, Span)>,
    eps_failed: bool,
    omega0: Option<(NodeId, Span)>,
    omega0_failed: bool,
    kappa1: f64,
    kappa2: f64,
    kappa3: f64,
    weights: Option<Weights>,
    s_start: f64,
    s_start_span: Option<Span>,
}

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

    // ---- expressions -------------------------------------------------------

    fn expr(&mut self, e: &Expr, scope: Scope<'_>) -> Option<NodeId> {
        match &e.kind {
            ExprKind::Number { value, text } => {
                if !value.is_finite() {
                    return None;
                }
                Some(self.graph.constant(Const::literal(text, *value)))
            }
            ExprKind::Name(id) => self.name(id, scope),
            ExprKind::Neg(a) => {
                let a = self.expr(a, scope)?;
                Some(self.graph.neg(a))
            }
            ExprKind::Binary { op, lhs, rhs } => {
                let l = self.expr(lhs, scope);
                let r = self.expr(rhs, scope);
                let (l, r) = (l?, r?);
                Some(match op {
                    BinOp::Add => self.graph.add(l, r),
                    BinOp::Sub => self.graph.sub(l, r),
                    BinOp::Mul => self.graph.mul(l, r),
                    BinOp::Div => self.graph.div(l, r),
                    BinOp::Pow => self.graph.pow(l, r),
                })
            }
            ExprKind::Call { func, args } => self.call(func, args, e.span, scope),
            ExprKind::Tuple(items) => {
                self.invalid(
                    e.span,
                    format!("expected a number, found a tuple of {}", items.len()),
                    "a tuple",
                    None,
                );
                None
            }
        }
    }

    fn visible_names(&self, scope: Scope<'_>) -> Vec<String> {
        let mut names: Vec<String> = self
            .env
            .iter()
            .filter(|(_, b)| matches!(b, Binding::Const { .. }))
            .map(|(n, _)| n.clone())
            .collect();
        names.extend(["pi".to_string(), "e".to_string()]);
        match scope {
            Scope::Function { params, .. } => names.extend(params.iter().map(|p| p.name.clone())),
            Scope::Path => names.push("s".into()),
            Scope::Omega0 => names.push("t".into()),
            Scope::Constant => {}
        }
        names.sort();
        names
    }

    fn name(&mut self, id: &Ident, scope: Scope<'_>) -> Option<NodeId> {
        let n = id.name.as_str();
        if let Scope::Function { name, params } = scope {
            if let Some(i) = params.iter().position(|p| p.name == n) {
                return Some(self.graph.var(Var::Param(i as u16)));
            }
            if n == "s" || n == "t" {
                self.error(ErrorKind::Invalid {
                    message: format!("`fn {name}` can only use its parameters and consts, not `{n}`"),
                    span: id.span.into(),
                    label: "not a parameter".into(),
                    help: Some(format!("add `{n}` as a parameter of `{name}` and pass it in the call")),
                });
                return None;
            }
        }
        match (n, scope) {
            ("s", Scope::Path) => return Some(self.graph.var(Var::S)),
            ("t", Scope::Omega0) => return Some(self.graph.var(Var::T)),
            ("s", Scope::Omega0) => {
                self.invalid(
                    id.span,
                    "`s` cannot be used in `omega0(t)`",
                    "the path parameter",
                    Some("omega0 is a function of the time `t`".into()),
                );
                return None;
            }
            ("t", Scope::Path) => {
                self.invalid(
                    id.span,
                    "`t` cannot be used in a path",
                    "time",
                    Some("paths and offsets are functions of the path parameter `s`".into()),
                );
                return None;
            }
            ("s" | "t", _) => {
                self.invalid(
                    id.span,
                    format!("`{n}` cannot be used here: this value must be a constant"),
                    "not a constant",
                    None,
                );
                return None;
            }
            ("pi", _) => return Some(self.graph.constant(Const::pi())),
            ("e", _) => return Some(self.graph.constant(Const::e())),
            _ => {}
        }
        match self.env.get(n) {
            Some(Binding::Const { node, .. }) => *node,
            Some(Binding::Fn { .. }) => {
                self.invalid(
                    id.span,
                    format!("`{n}` is a function, not a number"),
                    "a function",
                    Some(format!("call it: `{n}(...)`")),
                );
                None
            }
            Some(Binding::Path { .. }) => {
                self.invalid(
                    id.span,
                    format!("`{n}` is a path, not a number"),
                    "a path",
                    Some("a path can only be a robot's `path = ...`".into()),
                );
                None
            }
            None => {
                if let Scope::Function { name, .. } = scope {
                    if self.env.contains_key(n) {
                        return None;
                    }
                    let names = self.visible_names(scope);
                    let help = suggest(n, names.iter().map(String::as_str)).or_else(|| {
                        Some(format!("`fn {name}` sees only its parameters and the consts defined before it"))
                    });
                    self.error(ErrorKind::Unknown {
                        what: "name".into(),
                        context: String::new(),
                        name: n.into(),
                        span: id.span.into(),
                        help,
                    });
                    return None;
                }
                let names = self.visible_names(scope);
                let help = suggest(n, names.iter().map(String::as_str))
                    .or_else(|| Some("names must be defined (with `const`) before they are used".into()));
                self.error(ErrorKind::Unknown {
                    what: "name".into(),
                    context: String::new(),
                    name: n.into(),
                    span: id.span.into(),
                    help,
                });
                None
            }
        }
    }

    fn call(&mut self, func: &Ident, args: &[Expr], span: Span, scope: Scope<'_>) -> Option<NodeId> {
        let n = func.name.as_str();
        enum Target {
            Builtin(Func),
            Atan2,
            User(usize),
        }
        let (target, arity) = if n == "atan2" {
            (Target::Atan2, 2)
        } else if let Some(f) = Func::from_name(n) {
            (Target::Builtin(f), 1)
        } else {
            match self.env.get(n) {
                Some(Binding::Fn { index, .. }) => (Target::User(*index), self.fns[*index].params),
                Some(_) => {
                    self.invalid(func.span, format!("`{n}` is not a function"), "not a function", None);
                    return None;
                }
                None if n == "world" || n == "body" => {
                    self.invalid(
                        span,
                        format!("`{n}(...)` is only allowed in a robot's path"),
                        "not here",
                        Some(format!("write `path = NAME + {n}(lx, ly)` in a robot")),
                    );
                    return None;
                }
                None => {
                    let mut names: Vec<&str> = Func::ALL.iter().map(|(n, _)| *n).collect();
                    names.push("atan2");
                    let user: Vec<String> = self
                        .env
                        .iter()
                        .filter(|(_, b)| matches!(b, Binding::Fn { .. }))
                        .map(|(n, _)| n.clone())
                        .collect();
                    names.extend(user.iter().map(String::as_str));
                    let help = kinked_function_help(n).or_else(|| suggest(n, names));
                    self.error(ErrorKind::Unknown {
                        what: "function".into(),
                        context: String::new(),
                        name: n.into(),
                        span: func.span.into(),
                        help,
                    });
                    return None;
                }
            }
        };
        let resolved: Vec<Option<NodeId>> = args.iter().map(|a| self.expr(a, scope)).collect();
        if args.len() != arity {
            self.error(ErrorKind::Arity {
                name: n.into(),
                expected: if arity == 1 { "1 argument".into() } else { format!("{arity} arguments") },
                got: args.len(),
                span: span.into(),
            });
            return None;
        }
        let args: Vec<NodeId> = resolved.into_iter().collect::<Option<_>>()?;
        Some(match target {
            Target::Builtin(f) => self.graph.call(f, args[0]),
            Target::Atan2 => self.graph.atan2(args[0], args[1]),
            Target::User(i) => {
                if let Some(&r) = self.call_memo.get(&(i, args.clone())) {
                    return Some(r);
                }
                let def = &self.fns[i];
                let body = def.body?;
                let map: HashMap<NodeId, NodeId> =
                    def.param_nodes.iter().copied().zip(args.iter().copied()).collect();
                let order = def.order.clone();
                let r = self.graph.substitute(&order, body, &map);
                self.call_memo.insert((i, args), r);
                r
            }
        })
    }

    /// Evaluates a node with no free variable.
    fn value_of(&self, node: NodeId) -> f64 {
        if let Some(c) = self.graph.as_const(node) {
            return c.value;
        }
        let code = Code::new(&self.graph, Var::S, &[vec![node]]);
        code.eval(0.0f64, 0)[0][0]
    }

    /// A constant number.
    fn number(&mut self, e: &Expr) -> Option<f64> {
        let node = self.expr(e, Scope::Constant)?;
        let v = self.value_of(node);
        if !v.is_finite() {
            self.invalid(e.span, "this value is not a finite number", format!("evaluates to {v}"), None);
            return None;
        }
        if !within_magnitude(v) {
            self.error(ErrorKind::OutOfRange { message: limits::magnitude_message(v), span: e.span.into() });
            return None;
        }
        Some(v)
    }

    fn check(&mut self, key: &str, v: f64, span: Span, ok: bool, range: &str) -> Option<f64> {
        if ok {
            Some(v)
        } else {
            self.error(ErrorKind::OutOfRange {
                message: format!("{key} must be {range}, got {}", number(v)),
                span: span.into(),
            });
            None
        }
    }

    fn positive(&mut self, key: &str, e: &Expr) -> Option<f64> {
        let v = self.number(e)?;
        let v = self.check(key, v, e.span, v > 0.0, "positive")?;
        self.scale(key, v, e.span)
    }

    fn non_negative(&mut self, key: &str, e: &Expr) -> Option<f64> {
        let v = self.number(e)?;
        let v = self.check(key, v, e.span, v >= 0.0, "non-negative")?;
        if v == 0.0 {
            return Some(v);
        }
        self.scale(key, v, e.span)
    }

    fn unit(&mut self, key: &str, e: &Expr) -> Option<f64> {
        let v = self.number(e)?;
        self.check(key, v, e.span, (0.0..1.0).contains(&v), "in [0, 1)")
    }

    fn integer(&mut self, key: &str, e: &Expr, min: u64) -> Option<u64> {
        let v = self.number(e)?;
        let ok = v.fract() == 0.0 && v >= min as f64;
        let what = if min == 0 { "a non-negative integer" } else { "a positive integer" };
        let v = self.check(key, v, e.span, ok, what)?;
        self.exact_integer(key, v, e.span).map(|v| v as u64)
    }

    fn tuple<'e>(&mut self, key: &str, e: &'e Expr, n: usize, form: &str) -> Option<&'e [Expr]> {
        match &e.kind {
            ExprKind::Tuple(items) if items.len() == n => Some(items),
            _ => {
                self.invalid(e.span, format!("`{key}` must be `{form}`"), "not of that form", None);
                None
            }
        }
    }

    fn numbers(&mut self, key: &str, e: &Expr, n: usize, form: &str) -> Option<Vec<f64>> {
        let items = self.tuple(key, e, n, form)?;
        let vals: Vec<Option<f64>> = items.iter().map(|x| self.number(x)).collect();
        vals.into_iter().collect()
    }

    /// `(lo, hi)` with lo < hi (or lo ≤ hi if `closed`).
    fn range(&mut self, key: &str, e: &Expr, closed: bool) -> Option<(f64, f64)> {
        let v = self.numbers(key, e, 2, "(lo, hi)")?;
        let ok = if closed { v[0] <= v[1] } else { v[0] < v[1] };
        if !ok {
            self.error(ErrorKind::OutOfRange {
                message: format!(
                    "`{key}` must have lo {} hi, got ({}, {})",
                    if closed { "≤" } else { "<" },
                    number(v[0]),
                    number(v[1])
                ),
                span: e.span.into(),
            });
            return None;
        }
        Some((v[0], v[1]))
    }

    // ---- blocks ------------------------------------------------------------

    /// The entries of a block by key, reporting unknown and repeated keys.
    fn entries<'b>(
        &mut self,
        entries: impl IntoIterator<Item = &'b Entry>,
        context: &str,
        allowed: &[&str],
    ) -> Vec<&'b Entry> {
        let mut seen: HashMap<&str, Span> = HashMap::new();
        let mut out = Vec::new();
        for entry in entries {
            let key = entry.key.name.as_str();
            if !allowed.contains(&key) {
                let near = closest(key, allowed.iter().copied());
                if let Some(k) = near {
                    self.suggested.push(k.to_string());
                }
                self.error(ErrorKind::Unknown {
                    what: "setting".into(),
                    context: format!(" in `{context}`"),
                    name: key.into(),
                    span: entry.key.span.into(),
                    help: near
                        .map(|k| format!("did you mean `{k}`?"))
                        .or_else(|| Some(format!("`{context}` takes {}", list(allowed)))),
                });
                continue;
            }
            if let Some(&first) = seen.get(key) {
                self.error(ErrorKind::Duplicate {
                    what: "setting".into(),
                    name: key.into(),
                    span: entry.key.span.into(),
                    first: first.into(),
                });
                continue;
            }
            seen.insert(key, entry.key.span);
            out.push(entry);
        }
        out
    }

    /// The value of `key = value`; other entry forms are errors.
    fn setting<'e>(&mut self, entry: &'e Entry) -> Option<&'e Expr> {
        match &entry.kind {
            EntryKind::Setting(e) => Some(e),
            EntryKind::Function { .. } => {
                let k = &entry.key.name;
                self.invalid(
                    entry.span,
                    format!("`{k}` is a value, not a function"),
                    "not a function",
                    Some(format!("write `{k} = ...`")),
                );
                None
            }
            EntryKind::Block(_) => {
                let k = &entry.key.name;
                self.invalid(
                    entry.span,
                    format!("`{k}` is a value, not a block"),
                    "not a block",
                    Some(format!("write `{k} = ...`")),
                );
                None
            }
        }
    }

    fn define_check(&mut self, name: &Ident) -> bool {
        let n = name.name.as_str();
        if RESERVED.contains(&n) || n == "atan2" || Func::from_name(n).is_some() {
            self.error(ErrorKind::Redefined { name: n.into(), span: name.span.into() });
            return false;
        }
        if let Some(b) = self.env.get(n) {
            let first = b.span();
            self.error(ErrorKind::Duplicate {
                what: "name".into(),
                name: n.into(),
                span: name.span.into(),
                first: first.into(),
            });
            return false;
        }
        true
    }

    // ---- the file ----------------------------------------------------------

    fn file(&mut self, file: &File, source: Source) -> Result<Compiled, Vec<ErrorKind>> {
        let mut formation_name: Option<(String, Span)> = None;
        let mut robots: Vec<RobotDraft> = Vec::new();
        let mut robot_names: HashMap<String, Span> = HashMap::new();
        let mut controller: Option<(Span, Gains)> = None;
        let mut controller_ok = false;
        let mut kinematic = false;
        let mut dynamic = None;
        let mut blocks: HashMap<String, Span> = HashMap::new();
        let mut sync: Option<SyncDraft> = None;
        let mut limits = Limits::default();
        let mut simulate = SimulationSettings::default();
        let mut sampled = SampledData::default();
        let mut verify = VerifySettings::default();
        let mut s_range_span = None;
        let mut tune = TuneSettings::default();

        match file.items.first() {
            None => {
                self.error(ErrorKind::Missing {
                    message: "the file is empty".into(),
                    span: Span::new(0, 0).into(),
                    label: "expected `formation \"name\"` here".into(),
                    help: Some("a file begins with `formation \"name\"`".into()),
                });
                return Err(std::mem::take(&mut self.errors));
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

        for (i, item) in file.items.iter().enumerate() {
            match &item.kind {
                ItemKind::Formation { name, name_span } => {
                    if let Some((_, first)) = &formation_name {
                        self.error(ErrorKind::Duplicate {
                            what: "item".into(),
                            name: "formation".into(),
                            span: item.span.into(),
                            first: (*first).into(),
                        });
                    } else if i > 0 {
                        self.invalid(
                            item.span,
                            "`formation \"name\"` must be the first item",
                            "not first",
                            None,
                        );
                    }
                    formation_name.get_or_insert((name.clone(), *name_span));
                    let _ = name_span;
                }
                ItemKind::Const { name, value } => {
                    let ok = self.define_check(name);
                    let node = self.expr(value, Scope::Constant);
                    if ok {
                        self.env.insert(name.name.clone(), Binding::Const { node, span: name.span });
                    }
                }
                ItemKind::Fn { name, params, body } => {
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
                    let body = if params_ok {
                        self.expr(body, Scope::Function { name: &name.name, params })
                    } else {
                        None
                    };
                    if ok {
                        let param_nodes: Vec<NodeId> =
                            (0..params.len()).map(|j| self.graph.var(Var::Param(j as u16))).collect();
                        let order = body.map(|b| self.graph.reachable(&[b])).unwrap_or_default();
                        self.fns.push(FnDef { params: params.len(), body, order, param_nodes });
                        self.env.insert(
                            name.name.clone(),
                            Binding::Fn { index: self.fns.len() - 1, span: name.span },
                        );
                    }
                }
                ItemKind::Path { name, param, body } => {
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
                ItemKind::Robot { name, block } => {
                    if let Some(&first) = robot_names.get(&name.name) {
                        self.error(ErrorKind::Duplicate {
                            what: "robot".into(),
                            name: name.name.clone(),
                            span: name.span.into(),
                            first: first.into(),
                        });
                    } else {
                        robot_names.insert(name.name.clone(), name.span);
                    }
                    let draft = self.robot(name, item.span, block);
                    robots.push(draft);
                }
                ItemKind::Controller { kind, block } => {
                    if let Some((first, _)) = &controller {
                        self.error(ErrorKind::Duplicate {
                            what: "block".into(),
                            name: "controller".into(),
                            span: kind.span.into(),
                            first: (*first).into(),
                        });
                        continue;
                    }
                    match kind.name.as_str() {
                        "kinematic" => {
                            let mut gains = HashMap::new();
                            let (dynamic_only, rest): (Vec<&Entry>, Vec<&Entry>) = block
                                .entries
                                .iter()
                                .partition(|e| dynamic::DYNAMIC_ONLY.contains(&e.key.name.as_str()));
                            for entry in dynamic_only {
                                let key = &entry.key.name;
                                self.invalid(
                                    entry.key.span,
                                    format!(
                                        "`{key}` is a setting of `controller dynamic`, not of `controller kinematic`"
                                    ),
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
                            controller = Some((kind.span, gains));
                            controller_ok = true;
                            kinematic = true;
                        }
                        "dynamic" => {
                            let mut gains = HashMap::new();
                            dynamic = Some(self.dynamic_controller(kind.span, block, &mut gains));
                            controller = Some((kind.span, gains));
                            controller_ok = true;
                        }
                        other => {
                            self.error(ErrorKind::Unknown {
                                what: "controller".into(),
                                context: String::new(),
                                name: other.into(),
                                span: kind.span.into(),
                                help: suggest(other, ["kinematic", "dynamic"])
                                    .or_else(|| Some("the controllers are `kinematic` and `dynamic`".into())),
                            });
                            controller = Some((kind.span, HashMap::new()));
                        }
                    }
                }
                ItemKind::Block { name, block } => {
                    const BLOCKS: [&str; 5] = ["sync", "limits", "simulate", "verify", "tune"];
                    let n = name.name.as_str();
                    if !BLOCKS.contains(&n) {
                        self.error(ErrorKind::Unknown {
                            what: "block".into(),
                            context: String::new(),
                            name: n.into(),
                            span: name.span.into(),
                            help: suggest(n, BLOCKS)
                                .or_else(|| Some(format!("the blocks are {}", list(&BLOCKS)))),
                        });
                        continue;
                    }
                    if let Some(&first) = blocks.get(n) {
                        self.error(ErrorKind::Duplicate {
                            what: "block".into(),
                            name: n.into(),
                            span: name.span.into(),
                            first: first.into(),
                        });
                        continue;
                    }
                    blocks.insert(n.into(), name.span);
                    match n {
                        "sync" => sync = Some(self.sync(name.span, block)),
                        "limits" => limits = self.limits(block),
                        "simulate" => (simulate, sampled) = self.simulate(block),
                        "verify" => (verify, s_range_span) = self.verify(block),
                        _ => tune = self.tune(block),
                    }
                }
            }
            if self.graph.overflowed() {
                self.error(ErrorKind::TooLarge { limit: self.graph.limit(), span: item.span.into() });
                return Err(std::mem::take(&mut self.errors));
            }
        }

        // ---- required items and per-robot settings ----
        let formation_span = formation_name.as_ref().map(|(_, s)| *s).unwrap_or_default();
        if robots.is_empty() {
            self.error(ErrorKind::Missing {
                message: "no robot: a formation needs at least one `robot NAME { ... }`".into(),
                span: formation_span.into(),
                label: "this formation has no robot".into(),
                help: Some("add `robot r1 { path = ...; start = (x, y, theta) }`".into()),
            });
        }
        let sync_span = sync.as_ref().map(|s| s.span);
        let Some(sync) = sync else {
            self.error(ErrorKind::Missing {
                message: "missing `sync { ... }` block".into(),
                span: formation_span.into(),
                label: "this formation has no `sync` block".into(),
                help: Some("add `sync { eps_omega = ...; omega0(t) = ... }`".into()),
            });
            return Err(std::mem::take(&mut self.errors));
        };
        let sync_span = sync_span.unwrap_or_default();
        if sync.eps_omega.is_none() && !sync.eps_failed {
            self.missing_in(sync_span, "sync", "eps_omega", "eps_omega = 0.1");
        }
        if sync.omega0.is_none() && !sync.omega0_failed {
            self.missing_in(sync_span, "sync", "omega0(t)", "omega0(t) = 1");
        }
        let global = controller.as_ref().map(|(_, g)| g.clone()).unwrap_or_default();
        let mut gains = Vec::new();
        let mut reported_no_controller = false;
        let mut reported_keys: Vec<&str> = Vec::new();
        for d in &robots {
            let name = d.name.clone().expect("robot name");
            if d.path.is_none() && !d.path_failed {
                self.error(ErrorKind::Missing {
                    message: format!("robot `{}` has no `path`", name.name),
                    span: name.span.into(),
                    label: "no `path = ...`".into(),
                    help: Some(
                        "add `path = NAME`, `NAME + world(lx, ly)`, `NAME + body(lx, ly)` or `(x, y)`".into(),
                    ),
                });
            }
            if d.start.is_none() && d.start_span.is_none() {
                self.error(ErrorKind::Missing {
                    message: format!("robot `{}` has no `start`", name.name),
                    span: name.span.into(),
                    label: "no `start = (x, y, theta)`".into(),
                    help: Some("add `start = (x, y, theta)`".into()),
                });
            }
            let mut g = [0.0; 3];
            for (j, (key, own)) in [("k1", d.k1), ("k2", d.k2), ("gamma", d.gamma)].into_iter().enumerate() {
                g[j] = match own.or_else(|| global.get(key).map(|v| v.0)) {
                    Some(v) => v,
                    None if key == "gamma" => 1.0,
                    None => {
                        match &controller {
                            None if !reported_no_controller => {
                                reported_no_controller = true;
                                self.error(ErrorKind::Missing {
                                    message: "missing `controller kinematic { ... }` block".into(),
                                    span: formation_span.into(),
                                    label: "this formation has no controller".into(),
                                    help: Some(
                                        "add `controller kinematic { k1 = ...; k2 = ...; gamma = 1 }`".into(),
                                    ),
                                });
                            }
                            Some((span, _))
                                if controller_ok
                                    && !reported_keys.contains(&key)
                                    && !self.suggested.iter().any(|k| k == key) =>
                            {
                                reported_keys.push(key);
                                self.error(ErrorKind::Missing {
                                    message: format!(
                                        "`controller {}` has no `{key}`",
                                        if kinematic { "kinematic" } else { "dynamic" }
                                    ),
                                    span: (*span).into(),
                                    label: format!("no `{key} = ...`"),
                                    help: Some(format!(
                                        "add `{key} = ...` (a positive gain), or set it in every robot"
                                    )),
                                });
                            }
                            _ => {}
                        }
                        1.0
                    }
                };
            }
            gains.push(KinematicGains { k1: g[0], k2: g[1], gamma: g[2] });
        }
        let dynamics = match &dynamic {
            Some(d) => {
                let r = self.robot_dynamics(d, &robots);
                if r.is_none() && self.errors.is_empty() {
                    // Every failure above reports itself; this keeps a dynamic file from
                    // ever compiling without its dynamics.
                    self.invalid(d.kind(), "the dynamic controller could not be resolved", "here", None);
                }
                r
            }
            None => {
                if kinematic {
                    self.dynamic_keys_in_kinematic(&robots);
                }
                None
            }
        };
        if formation_name.is_none() && !self.errors.iter().any(|e| matches!(e, ErrorKind::Missing { .. })) {
            self.error(ErrorKind::Missing {
                message: "the file must begin with `formation \"name\"`".into(),
                span: Span::new(0, 0).into(),
                label: "expected `formation \"name\"`".into(),
                help: None,
            });
        }
        if !self.errors.is_empty() {
            return Err(std::mem::take(&mut self.errors));
        }

        // ---- symbolic derivatives ----
        let mut robot_paths = Vec::new();
        for d in &robots {
            let (x0, y0) = d.path.expect("checked");
            let mut x = [x0; PATH_ORDER + 1];
            let mut y = [y0; PATH_ORDER + 1];
            for k in 1..=PATH_ORDER {
                x[k] = self.graph.derivative(x[k - 1], Var::S);
                y[k] = self.graph.derivative(y[k - 1], Var::S);
            }
            let x1sq = self.graph.powi(x[1], 2);
            let y1sq = self.graph.powi(y[1], 2);
            let speed_sq = self.graph.add(x1sq, y1sq);
            let a = self.graph.mul(x[1], y[2]);
            let b = self.graph.mul(x[2], y[1]);
            let num = self.graph.sub(a, b);
            let turn_rate = self.graph.div(num, speed_sq);
            if self.graph.overflowed() {
                self.error(ErrorKind::TooLarge { limit: self.graph.limit(), span: d.item_span.into() });
                return Err(std::mem::take(&mut self.errors));
            }
            robot_paths.push(SymbolicPath { x, y, speed_sq, turn_rate });
        }
        let (w0, omega0_span) = sync.omega0.expect("checked");
        let mut f = [w0; OMEGA0_ORDER + 1];
        for k in 1..=OMEGA0_ORDER {
            f[k] = self.graph.derivative(f[k - 1], Var::T);
        }
        if self.graph.overflowed() {
            self.error(ErrorKind::TooLarge { limit: self.graph.limit(), span: omega0_span.into() });
            return Err(std::mem::take(&mut self.errors));
        }

        let path_nodes: Vec<PathNodes> = robot_paths
            .iter()
            .map(|p| PathNodes {
                x: p.x.to_vec(),
                y: p.y.to_vec(),
                body: self.body_frames.get(&(p.x[0], p.y[0])).copied(),
            })
            .collect();
        let omega0_groups: Vec<Vec<NodeId>> = f.iter().map(|&n| vec![n]).collect();
        let omega0_code = Code::new(&self.graph, Var::T, &omega0_groups);

        // ---- omega0 > 0 on [0, t_end], and (21) ----
        // Proved by branch and bound on the interval enclosure (section 9), never by
        // sampling: a dip between sample points must not pass (issue 12).
        let t_end = simulate.t_end;
        let bounds = Omega0Bounds::of(&omega0_code, t_end);
        let inf = bounds.inf.upper;
        let mut omega0_warning = None;
        if let Some(t) = bounds.non_finite {
            let w = omega0_code.with_f64(t, 0, |r| r.get(0, 0));
            self.invalid(
                omega0_span,
                format!("omega0(t) must be finite on [0, t_end], but omega0({}) = {}", number(t), number(w)),
                "not finite everywhere",
                Some(format!("t_end = {}", number(t_end))),
            );
        }
        match bounds.positive {
            Positivity::Proved => {}
            Positivity::Refuted { t, upper } => self.invalid(
                omega0_span,
                format!(
                    "omega0(t) must be positive on [0, t_end], but omega0({}) ≤ {} (interval bound)",
                    number(t),
                    number(upper)
                ),
                "not positive everywhere",
                Some(format!("t_end = {}", number(t_end))),
            ),
            Positivity::Undecided { lower, upper, t } => {
                omega0_warning = Some(Diagnostic::new(
                    ErrorKind::Omega0Undecided { lower, upper, t, t_end, span: omega0_span.into() },
                    source.clone(),
                ))
            }
        }
        let (eps_omega, eps_span) = sync.eps_omega.expect("checked");
        let mut warnings: Vec<Diagnostic> = omega0_warning.into_iter().collect();
        let limit = inf * (1.0 - sync.kappa1) * (1.0 - sync.kappa3);
        if self.errors.is_empty() && eps_omega >= limit {
            warnings.push(Diagnostic::new(
                ErrorKind::GainCondition {
                    eps_omega,
                    inf_omega0: inf,
                    one_minus_k1: 1.0 - sync.kappa1,
                    one_minus_k3: 1.0 - sync.kappa3,
                    limit,
                    span: eps_span.into(),
                },
                source.clone(),
            ));
        }

        // ---- s_range ----
        let starts: Vec<f64> = robots.iter().map(|d| d.s.unwrap_or(sync.s_start)).collect();
        if let (Some((lo, hi)), Some(span)) = (verify.s_range, s_range_span) {
            for (d, &s) in robots.iter().zip(&starts) {
                if s < lo || s > hi {
                    self.error(ErrorKind::OutOfRange {
                        message: format!(
                            "s_range ({}, {}) does not contain robot `{}`'s start parameter {}",
                            number(lo),
                            number(hi),
                            d.name.as_ref().map(|n| n.name.as_str()).unwrap_or("?"),
                            number(s)
                        ),
                        span: span.into(),
                    });
                }
            }
        }
        if self.errors.is_empty() {
            self.sync_limits(&limits::SyncScales {
                sync: &sync,
                robots: &robots,
                starts: &starts,
                simulate: &simulate,
                // Values ω₀ surely reaches (enclosures at points found by branch and bound).
                omega0: (bounds.inf.upper, bounds.sup.lower),
                omega0_span,
                eps_span,
            });
        }
        if !self.errors.is_empty() {
            return Err(std::mem::take(&mut self.errors));
        }

        // ---- assemble ----
        let graph = std::mem::take(&mut self.graph);
        let program = Arc::new(Program::new(graph, &path_nodes, omega0_code));
        let omega0_fn = Arc::new(CompiledScalar::new(program.clone()));
        let mut formation_robots = Vec::new();
        let mut spans = Vec::new();
        let mut start_boxes = Vec::new();
        for (i, d) in robots.iter().enumerate() {
            let name = d.name.clone().expect("robot name");
            let own = d.limits;
            formation_robots.push(Robot {
                name: name.name.clone(),
                path: Arc::new(CompiledPath::new(program.clone(), i)),
                start: d.start.expect("checked"),
                s_start: starts[i],
                gains: gains[i],
                limits: ActuatorLimits {
                    v_max: own.v_max.or(limits.v_max),
                    omega_max: own.omega_max.or(limits.omega_max),
                    tau_max: own.tau_max.or(limits.tau_max),
                },
            });
            spans.push(RobotSpans {
                name: name.span,
                path: d.path_span.unwrap_or(name.span),
                start: d.start_span.unwrap_or(name.span),
            });
            start_boxes.push(d.start_box);
        }
        let (name, formation_span) = formation_name.expect("checked");
        Ok(Compiled {
            formation: Formation {
                name,
                robots: formation_robots,
                sync: SyncLaw {
                    eps_omega,
                    omega0: omega0_fn,
                    kappa1: sync.kappa1,
                    kappa2: sync.kappa2,
                    kappa3: sync.kappa3,
                    weights: sync.weights.unwrap_or(Weights::IDENTITY),
                    s0_start: sync.s_start,
                },
                safety_radius: limits.safety_radius,
            },
            simulate,
            sampled,
            limits,
            verify,
            tune,
            program,
            robot_paths,
            omega0: SymbolicScalar { f },
            dynamics,
            start_boxes,
            warnings,
            omega0_bounds: bounds,
            source: SourceInfo {
                file_name: source.name().to_string(),
                source: source.clone(),
                formation: formation_span,
                robots: spans,
                controller: controller.map(|(s, _)| s),
                sync: sync_span,
                eps_omega: eps_span,
                omega0: omega0_span,
                s_range: s_range_span,
            },
        })
    }

    fn missing_in(&mut self, span: Span, block: &str, key: &str, example: &str) {
        // `kl = 1` was already reported with "did you mean `k1`?".
        if self.suggested.iter().any(|k| k == key) {
            return;
        }
        self.error(ErrorKind::Missing {
            message: format!("`{block}` has no `{key}`"),
            span: span.into(),
            label: format!("no `{key}` here"),
            help: Some(format!("add `{example}`")),
        });
    }

    /// `(x, y)` in `s`.
    fn pair_expr(&mut self, e: &Expr) -> Option<(NodeId, NodeId)> {
        match &e.kind {
            ExprKind::Tuple(items) if items.len() == 2 => {
                let x = self.expr(&items[0], Scope::Path);
                let y = self.expr(&items[1], Scope::Path);
                Some((x?, y?))
            }
            _ => {
                self.invalid(
                    e.span,
                    "a path must be a pair `(x, y)` of expressions in `s`",
                    "not a pair",
                    None,
                );
                None
            }
        }
    }

    fn named_path(&mut self, id: &Ident) -> Option<(NodeId, NodeId)> {
        match self.env.get(&id.name) {
            Some(Binding::Path { xy, .. }) => *xy,
            Some(_) => {
                self.invalid(id.span, format!("`{}` is not a path", id.name), "not a path", None);
                None
            }
            None => {
                let paths: Vec<String> = self
                    .env
                    .iter()
                    .filter(|(_, b)| matches!(b, Binding::Path { .. }))
                    .map(|(n, _)| n.clone())
                    .collect();
                let help = suggest(&id.name, paths.iter().map(String::as_str)).or_else(|| {
                    Some("paths must be defined with `path NAME(s) = (x, y)` before the robot".into())
                });
                self.error(ErrorKind::Unknown {
                    what: "path".into(),
                    context: String::new(),
                    name: id.name.clone(),
                    span: id.span.into(),
                    help,
                });
                None
            }
        }
    }

    /// A robot's `path = ...`: a named path, `NAME + world(lx, ly)`,
    /// `NAME + body(lx, ly)` or an inline `(x, y)`.
    fn robot_path(&mut self, e: &Expr) -> Option<(NodeId, NodeId)> {
        match &e.kind {
            ExprKind::Tuple(_) => self.pair_expr(e),
            ExprKind::Name(id) => self.named_path(id),
            ExprKind::Binary { op: BinOp::Add, lhs, rhs } => {
                let (ExprKind::Name(id), ExprKind::Call { func, args }) = (&lhs.kind, &rhs.kind) else {
                    return self.bad_robot_path(e);
                };
                let frame = func.name.as_str();
                if frame != "world" && frame != "body" {
                    self.error(ErrorKind::Unknown {
                        what: "offset frame".into(),
                        context: String::new(),
                        name: frame.into(),
                        span: func.span.into(),
                        help: suggest(frame, ["world", "body"])
                            .or_else(|| Some("an offset is `world(lx, ly)` or `body(lx, ly)`".into())),
                    });
                    return None;
                }
                let centre = self.named_path(id);
                if args.len() != 2 {
                    self.error(ErrorKind::Arity {
                        name: frame.into(),
                        expected: "2 arguments".into(),
                        got: args.len(),
                        span: rhs.span.into(),
                    });
                    return None;
                }
                let lx = self.expr(&args[0], Scope::Path);
                let ly = self.expr(&args[1], Scope::Path);
                let ((x0, y0), lx, ly) = (centre?, lx?, ly?);
                let g = &mut self.graph;
                if frame == "world" {
                    Some((g.add(x0, lx), g.add(y0, ly)))
                } else {
                    // R(θ₀) l = (x₀' lx − y₀' ly, y₀' lx + x₀' ly) / |ξ₀'| (docs/theory.md section 1)
                    let dx = g.derivative(x0, Var::S);
                    let dy = g.derivative(y0, Var::S);
                    let dx2 = g.powi(dx, 2);
                    let dy2 = g.powi(dy, 2);
                    let r2 = g.add(dx2, dy2);
                    let norm = g.call(Func::Sqrt, r2);
                    let a = g.mul(dx, lx);
                    let b = g.mul(dy, ly);
                    let rx = g.sub(a, b);
                    let c = g.mul(dy, lx);
                    let d = g.mul(dx, ly);
                    let ry = g.add(c, d);
                    let ox = g.div(rx, norm);
                    let oy = g.div(ry, norm);
                    let xy = (g.add(x0, ox), g.add(y0, oy));
                    self.body_frames.insert(xy, ((x0, y0), (lx, ly)));
                    Some(xy)
                }
            }
            _ => self.bad_robot_path(e),
        }
    }

    fn bad_robot_path(&mut self, e: &Expr) -> Option<(NodeId, NodeId)> {
        self.invalid(
            e.span,
            "a robot's `path` must be a path name, `NAME + world(lx, ly)`, `NAME + body(lx, ly)` or `(x, y)`",
            "not a path",
            None,
        );
        None
    }

    fn robot<'a>(&mut self, name: &Ident, item_span: Span, block: &'a Block) -> RobotDraft<'a> {
        const KEYS: [&str; 13] = [
            "path",
            "start",
            "s",
            "start_box",
            "k1",
            "k2",
            "gamma",
            "v_max",
            "omega_max",
            "tau_max",
            "nu0",
            "K1",
            "model",
        ];
        let mut d = RobotDraft { name: Some(name.clone()), item_span, ..RobotDraft::default() };
        for entry in self.entries(&block.entries, "robot", &KEYS) {
            let key = entry.key.name.as_str();
            if dynamic::ROBOT_KEYS.contains(&key) {
                d.dynamic_entries.push(entry);
                continue;
            }
            let Some(e) = self.setting(entry) else {
                if key == "path" {
                    d.path_failed = true;
                }
                if key == "start" {
                    d.start_span = Some(entry.span);
                }
                continue;
            };
            match key {
                "path" => {
                    d.path_span = Some(e.span);
                    d.path = self.robot_path(e);
                    d.path_failed = d.path.is_none();
                }
                "start" => {
                    d.start_span = Some(e.span);
                    if let Some(v) = self.numbers("start", e, 3, "(x, y, theta)") {
                        d.start = Some(Pose { x: v[0], y: v[1], theta: v[2] });
                    }
                }
                "s" => {
                    d.s = self.number(e);
                    d.s_span = Some(e.span);
                }
                "start_box" => {
                    if let Some(items) =
                        self.tuple("start_box", e, 3, "((xlo, xhi), (ylo, yhi), (thlo, thhi))")
                    {
                        let r: Vec<Option<(f64, f64)>> =
                            items.iter().map(|x| self.range("start_box", x, true)).collect();
                        if let [Some(a), Some(b), Some(c)] = r[..] {
                            d.start_box = Some([a, b, c]);
                            d.start_box_span = Some(e.span);
                        }
                    }
                }
                "k1" => d.k1 = self.positive(key, e),
                "k2" => d.k2 = self.positive(key, e),
                "gamma" => d.gamma = self.positive(key, e),
                "v_max" => d.limits.v_max = self.positive(key, e),
                "omega_max" => d.limits.omega_max = self.positive(key, e),
                _ => d.limits.tau_max = self.positive(key, e),
            }
        }
        self.check_start_in_box(&d);
        d
    }

    /// The file's own start must lie in its `start_box` (issue 12): the certificates'
    /// level c is the largest V(t₀) over every declared initial state, and a start
    /// outside its box would make the box a wrong description of the run.
    fn check_start_in_box(&mut self, d: &RobotDraft<'_>) {
        let (Some(start), Some(b), Some(start_span), Some(box_span)) =
            (d.start, d.start_box, d.start_span, d.start_box_span)
        else {
            return;
        };
        let name = d.name.as_ref().map_or("?", |n| n.name.as_str());
        let coords = [("x", start.x), ("y", start.y), ("theta", start.theta)];
        if let Some(((what, v), (lo, hi))) =
            coords.into_iter().zip(b).find(|&((_, v), (lo, hi))| !(lo..=hi).contains(&v))
        {
            self.error(ErrorKind::OutsideBounds {
                message: format!(
                    "robot `{name}` starts outside its start_box: {what} = {v} is not in [{lo}, {hi}]"
                ),
                span: start_span.into(),
                label: "the start".into(),
                declared: box_span.into(),
                help: Some(
                    "the start must be one of the box's poses: widen the box or move the start".into(),
                ),
            });
        }
    }

    fn sync(&mut self, span: Span, block: &Block) -> SyncDraft {
        const KEYS: [&str; 7] = ["eps_omega", "omega0", "kappa1", "kappa2", "kappa3", "weights", "s_start"];
        let mut d = SyncDraft { span, ..SyncDraft::default() };
        for entry in self.entries(&block.entries, "sync", &KEYS) {
            let key = entry.key.name.as_str();
            if key == "omega0" {
                match &entry.kind {
                    EntryKind::Function { param, body } => {
                        if param.name != "t" {
                            self.invalid(
                                param.span,
                                format!("omega0's parameter must be `t`, not `{}`", param.name),
                                "write `t` here",
                                None,
                            );
                            d.omega0_failed = true;
                            continue;
                        }
                        match self.expr(body, Scope::Omega0) {
                            Some(n) => d.omega0 = Some((n, body.span)),
                            None => d.omega0_failed = true,
                        }
                    }
                    _ => {
                        self.invalid(
                            entry.span,
                            "omega0 is a function of time: write `omega0(t) = ...`",
                            "not a function",
                            None,
                        );
                        d.omega0_failed = true;
                    }
                }
                continue;
            }
            let Some(e) = self.setting(entry) else { continue };
            match key {
                "eps_omega" => match self.positive(key, e) {
                    Some(v) => d.eps_omega = Some((v, e.span)),
                    None => d.eps_failed = true,
                },
                "kappa1" => {
                    d.kappa1 = self.unit(key, e).and_then(|v| self.below_one(key, v, e.span)).unwrap_or(0.0)
                }
                "kappa2" => d.kappa2 = self.non_negative(key, e).unwrap_or(0.0),
                "kappa3" => {
                    d.kappa3 = self.unit(key, e).and_then(|v| self.below_one(key, v, e.span)).unwrap_or(0.0)
                }
                "weights" => d.weights = self.weights(e).and_then(|w| self.weight_ratio(w, e.span)),
                _ => {
                    d.s_start = self.number(e).unwrap_or(0.0);
                    d.s_start_span = Some(e.span);
                }
            }
        }
        d
    }

    fn weights(&mut self, e: &Expr) -> Option<Weights> {
        match &e.kind {
            ExprKind::Name(id) if id.name == "identity" => Some(Weights::IDENTITY),
            ExprKind::Call { func, args } if func.name == "diag" => {
                if args.len() != 3 {
                    self.error(ErrorKind::Arity {
                        name: "diag".into(),
                        expected: "3 arguments (gx, gy, gtheta)".into(),
                        got: args.len(),
                        span: e.span.into(),
                    });
                    return None;
                }
                let v: Vec<Option<f64>> = args.iter().map(|a| self.non_negative("weights", a)).collect();
                let v: Vec<f64> = v.into_iter().collect::<Option<_>>()?;
                Some(Weights { gx: v[0], gy: v[1], gtheta: v[2] })
            }
            _ => {
                self.invalid(
                    e.span,
                    "`weights` must be `identity` or `diag(gx, gy, gtheta)`",
                    "not a weight",
                    None,
                );
                None
            }
        }
    }

    fn limits(&mut self, block: &Block) -> Limits {
        let mut l = Limits::default();
        for entry in
            self.entries(&block.entries, "limits", &["v_max", "omega_max", "tau_max", "safety_radius"])
        {
            let Some(e) = self.setting(entry) else { continue };
            let key = entry.key.name.as_str();
            let v = self.positive(key, e);
            match key {
                "v_max" => l.v_max = v,
                "omega_max" => l.omega_max = v,
                "tau_max" => l.tau_max = v,
                _ => l.safety_radius = v,
            }
        }
        l
    }

    fn simulate(&mut self, block: &Block) -> (SimulationSettings, SampledData) {
        const KEYS: [&str; 9] =
            ["t_end", "output_step", "rtol", "atol", "method", "sample_period", "delay", "noise", "seed"];
        let mut s = SimulationSettings::default();
        let mut d = SampledData::default();
        let mut delay_span = None;
        let mut spans = limits::SimulateSpans::default();
        for entry in self.entries(&block.entries, "simulate", &KEYS) {
            let Some(e) = self.setting(entry) else { continue };
            let key = entry.key.name.as_str();
            spans.record(key, e.span);
            match key {
                "t_end" => s.t_end = self.positive(key, e).unwrap_or(s.t_end),
                "output_step" => s.output_step = self.positive_unscaled(key, e).unwrap_or(s.output_step),
                "rtol" => s.rtol = self.positive(key, e).unwrap_or(s.rtol),
                "atol" => s.atol = self.positive(key, e).unwrap_or(s.atol),
                "method" => {
                    let methods = ["auto", "explicit", "implicit"];
                    match &e.kind {
                        ExprKind::Name(id) if methods.contains(&id.name.as_str()) => {
                            s.method = match id.name.as_str() {
                                "auto" => Method::Auto,
                                "explicit" => Method::Explicit,
                                _ => Method::Implicit,
                            }
                        }
                        ExprKind::Name(id) => self.error(ErrorKind::Unknown {
                            what: "method".into(),
                            context: String::new(),
                            name: id.name.clone(),
                            span: id.span.into(),
                            help: suggest(&id.name, methods)
                                .or_else(|| Some("the methods are `auto`, `explicit` and `implicit`".into())),
                        }),
                        _ => self.invalid(
                            e.span,
                            "`method` must be `auto`, `explicit` or `implicit`",
                            "not a method",
                            None,
                        ),
                    }
                }
                "sample_period" => d.sample_period = self.positive(key, e),
                "delay" => {
                    delay_span = Some(entry.key.span);
                    d.delay = self.non_negative(key, e);
                }
                "noise" => {
                    if let Some(v) = self.numbers("noise", e, 2, "(sigma_xy, sigma_theta)") {
                        let a = self.check("noise", v[0], e.span, v[0] >= 0.0, "non-negative");
                        let b = self.check("noise", v[1], e.span, v[1] >= 0.0, "non-negative");
                        if let (Some(a), Some(b)) = (a, b) {
                            d.noise = Some((a, b));
                        }
                    }
                }
                _ => d.seed = self.integer(key, e, 0),
            }
        }
        self.simulate_limits(&mut s, &mut d, &spans);
        if let (Some(span), None) = (delay_span, d.sample_period) {
            if !self.errors.iter().any(|e| matches!(e, ErrorKind::OutOfRange { message, .. } if message.starts_with("sample_period"))) {
                self.invalid(
                    span,
                    "`delay` needs `sample_period`",
                    "delay without a sample period",
                    Some("add `sample_period = ...` to `simulate`".into()),
                );
            }
        }
        (s, d)
    }

    fn verify(&mut self, block: &Block) -> (VerifySettings, Option<Span>) {
        let mut v = VerifySettings::default();
        let mut span = None;
        let known = ["samples", "seed", "s_range"];
        let mut seen: HashMap<&str, Span> = HashMap::new();
        for entry in &block.entries {
            let key = entry.key.name.as_str();
            if !known.contains(&key) && !limits::TOLERANCE_NAMES.contains(&key) {
                // Any other key is a named tolerance, unless it looks like a typo.
                if let Some(help) = suggest(key, known) {
                    self.error(ErrorKind::Unknown {
                        what: "setting".into(),
                        context: " in `verify`".into(),
                        name: key.into(),
                        span: entry.key.span.into(),
                        help: Some(help),
                    });
                    continue;
                }
            }
            if let Some(&first) = seen.get(key) {
                self.error(ErrorKind::Duplicate {
                    what: "setting".into(),
                    name: key.into(),
                    span: entry.key.span.into(),
                    first: first.into(),
                });
                continue;
            }
            seen.insert(key, entry.key.span);
            let Some(e) = self.setting(entry) else { continue };
            match key {
                "samples" => {
                    v.samples =
                        self.integer(key, e, 1).and_then(|n| self.samples_cap(n, e.span)).unwrap_or(v.samples)
                }
                "seed" => v.seed = self.integer(key, e, 0).unwrap_or(v.seed),
                "s_range" => {
                    v.s_range = self.range(key, e, false).and_then(|r| self.range_resolution(key, r, e.span));
                    span = Some(e.span);
                }
                _ => {
                    if let Some(x) = self.positive(key, e).and_then(|x| self.tolerance(key, x, e.span)) {
                        v.tolerances.insert(key.to_string(), x);
                    }
                }
            }
        }
        (v, span)
    }

    fn tune(&mut self, block: &Block) -> TuneSettings {
        let mut t = TuneSettings::default();
        for entry in self.entries(&block.entries, "tune", &["k1", "k2", "eps_omega", "margin"]) {
            let Some(e) = self.setting(entry) else { continue };
            let key = entry.key.name.as_str();
            if key == "margin" {
                t.margin = self.positive(key, e);
                continue;
            }
            let r = self.range(key, e, false).and_then(|(lo, hi)| {
                let what = format!("the lower end of `{key}`");
                self.check(&what, lo, e.span, lo > 0.0, "positive")?;
                self.scale(&what, lo, e.span)?;
                self.range_resolution(key, (lo, hi), e.span)
            });
            match key {
                "k1" => t.k1 = r,
                "k2" => t.k2 = r,
                _ => t.eps_omega = r,
            }
        }
        t
    }
}

fn list(items: &[&str]) -> String {
    let quoted: Vec<String> = items.iter().map(|i| format!("`{i}`")).collect();
    match quoted.split_last() {
        None => String::new(),
        Some((last, [])) => last.clone(),
        Some((last, rest)) => format!("{} and {}", rest.join(", "), last),
    }
}
