//! Value readers: constant numbers with their range checks, tuples and ranges, and
//! the entries of a block (unknown and repeated keys reported once).

use std::collections::HashMap;

use formation_core::resolution::within_magnitude;
use formation_core::scenario::ranges::{range_of, Range};

use crate::ast::{Entry, EntryKind, Expr, ExprKind, Span};
use crate::code::Code;
use crate::errors::ErrorKind;
use crate::graph::{NodeId, Var};
use crate::print::number;

use super::names::{closest, Scope};
use super::{limits, Resolver};

impl Resolver {
    /// Evaluates a node with no free variable.
    pub(super) fn value_of(&self, node: NodeId) -> f64 {
        if let Some(c) = self.graph.as_const(node) {
            return c.value;
        }
        let code = Code::new(&self.graph, Var::S, &[vec![node]]);
        code.eval(0.0f64, 0)[0][0]
    }

    /// A constant number.
    pub(super) fn number(&mut self, e: &Expr) -> Option<f64> {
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

    pub(super) fn check(&mut self, key: &str, v: f64, span: Span, ok: bool, range: &str) -> Option<f64> {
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

    /// A setting of the scenario checked against its range in core's one table
    /// ([`formation_core::scenario::ranges::RANGES`]), at its span.
    ///
    /// # Panics
    /// If `key` is not in the table (a programming error, caught by the tests).
    pub(super) fn ranged(&mut self, key: &str, e: &Expr) -> Option<f64> {
        match range_of(key).unwrap_or_else(|| panic!("`{key}` is not in the table of ranges")) {
            Range::Positive => self.positive(key, e),
            Range::NonNegative => self.non_negative(key, e),
            Range::Unit => self.unit(key, e),
            Range::PositiveInteger => self.integer(key, e, 1).map(|n| n as f64),
            _ => self.integer(key, e, 0).map(|n| n as f64),
        }
    }

    /// A value in `range` (the table's wording), then within double precision's scales.
    fn in_range(&mut self, key: &str, v: f64, span: Span, range: Range) -> Option<f64> {
        self.check(key, v, span, range.contains(v), range.describe())
    }

    pub(super) fn positive(&mut self, key: &str, e: &Expr) -> Option<f64> {
        let v = self.number(e)?;
        let v = self.in_range(key, v, e.span, Range::Positive)?;
        self.scale(key, v, e.span)
    }

    pub(super) fn non_negative(&mut self, key: &str, e: &Expr) -> Option<f64> {
        let v = self.number(e)?;
        let v = self.in_range(key, v, e.span, Range::NonNegative)?;
        if v == 0.0 {
            return Some(v);
        }
        self.scale(key, v, e.span)
    }

    pub(super) fn unit(&mut self, key: &str, e: &Expr) -> Option<f64> {
        let v = self.number(e)?;
        self.in_range(key, v, e.span, Range::Unit)
    }

    pub(super) fn integer(&mut self, key: &str, e: &Expr, min: u64) -> Option<u64> {
        let v = self.number(e)?;
        let range = if min == 0 { Range::NonNegativeInteger } else { Range::PositiveInteger };
        let v = self.in_range(key, v, e.span, range)?;
        self.exact_integer(key, v, e.span).map(|v| v as u64)
    }

    pub(super) fn tuple<'e>(&mut self, key: &str, e: &'e Expr, n: usize, form: &str) -> Option<&'e [Expr]> {
        match &e.kind {
            ExprKind::Tuple(items) if items.len() == n => Some(items),
            _ => {
                self.invalid(e.span, format!("`{key}` must be `{form}`"), "not of that form", None);
                None
            }
        }
    }

    pub(super) fn numbers(&mut self, key: &str, e: &Expr, n: usize, form: &str) -> Option<Vec<f64>> {
        let items = self.tuple(key, e, n, form)?;
        let vals: Vec<Option<f64>> = items.iter().map(|x| self.number(x)).collect();
        vals.into_iter().collect()
    }

    /// `(lo, hi)` with lo < hi (or lo ≤ hi if `closed`).
    pub(super) fn range(&mut self, key: &str, e: &Expr, closed: bool) -> Option<(f64, f64)> {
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

    /// The entries of a block by key, reporting unknown and repeated keys.
    pub(super) fn entries<'b>(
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
    pub(super) fn setting<'e>(&mut self, entry: &'e Entry) -> Option<&'e Expr> {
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

    pub(super) fn missing_in(&mut self, span: Span, block: &str, key: &str, example: &str) {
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
}

pub(super) fn list(items: &[&str]) -> String {
    let quoted: Vec<String> = items.iter().map(|i| format!("`{i}`")).collect();
    match quoted.split_last() {
        None => String::new(),
        Some((last, [])) => last.clone(),
        Some((last, rest)) => format!("{} and {}", rest.join(", "), last),
    }
}
