//! Names, scopes and expressions: every name resolved against its scope, calls of
//! built-in and user functions (inlined by substitution), and the "did you mean"
//! suggestions of unknown names.

use std::collections::HashMap;

use crate::ast::{BinOp, Expr, ExprKind, Ident, Span};
use crate::compiled::PATH_ORDER;
use crate::errors::ErrorKind;
use crate::graph::{Const, Func, NodeId, Var};

use super::Resolver;

/// Names that can never be defined.
pub(super) const RESERVED: [&str; 4] = ["pi", "e", "s", "t"];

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
pub(super) fn closest<'a>(name: &str, candidates: impl IntoIterator<Item = &'a str>) -> Option<&'a str> {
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
pub(super) fn kinked_function_help(name: &str) -> Option<String> {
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
pub(super) enum Scope<'a> {
    /// A `const` or a setting: no free variable.
    Constant,
    /// A `fn` body: its parameters and consts only.
    Function { name: &'a str, params: &'a [Ident] },
    /// A path or offset: free variable `s`.
    Path,
    /// `omega0(t)`: free variable `t`.
    Omega0,
}

pub(super) enum Binding {
    Const { node: Option<NodeId>, span: Span },
    Fn { index: usize, span: Span },
    Path { xy: Option<(NodeId, NodeId)>, span: Span },
}

impl Binding {
    pub(super) fn span(&self) -> Span {
        match self {
            Binding::Const { span, .. } | Binding::Fn { span, .. } | Binding::Path { span, .. } => *span,
        }
    }
}

pub(super) struct FnDef {
    pub(super) params: usize,
    pub(super) body: Option<NodeId>,
    pub(super) order: Vec<NodeId>,
    pub(super) param_nodes: Vec<NodeId>,
}

impl Resolver {
    pub(super) fn expr(&mut self, e: &Expr, scope: Scope<'_>) -> Option<NodeId> {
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

    pub(super) fn visible_names(&self, scope: Scope<'_>) -> Vec<String> {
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

    pub(super) fn name(&mut self, id: &Ident, scope: Scope<'_>) -> Option<NodeId> {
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

    pub(super) fn call(
        &mut self,
        func: &Ident,
        args: &[Expr],
        span: Span,
        scope: Scope<'_>,
    ) -> Option<NodeId> {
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

    pub(super) fn define_check(&mut self, name: &Ident) -> bool {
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
}
