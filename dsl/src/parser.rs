//! Text to syntax tree: a bracket pre-pass, the pest grammar, and a non-recursive
//! precedence pass for expressions. Syntax errors are translated into words here.

use pest::iterators::Pair;
use pest::Parser as _;

use crate::ast::{BinOp, Block, Entry, EntryKind, Expr, ExprKind, File, Ident, Item, ItemKind, Span};
use crate::errors::ErrorKind;

/// Deepest nesting of `(` and `{` accepted; pest recurses per level and test
/// threads have 2 MiB of stack.
pub const MAX_NESTING: usize = 256;

/// Deepest expression tree accepted (operators included); later stages recurse
/// over the syntax tree.
pub const MAX_EXPR_DEPTH: usize = 1000;

mod grammar {
    #![allow(missing_docs)]
    #[derive(pest_derive::Parser)]
    #[grammar = "grammar.pest"]
    pub(super) struct Grammar;
}
use grammar::{Grammar, Rule};

/// Parses `source`. A syntax error stops parsing (one error); errors found while
/// building the tree (non-finite numbers, too-deep expressions) are collected and
/// returned alongside the tree.
pub fn parse(source: &str) -> Result<(File, Vec<ErrorKind>), ErrorKind> {
    let prepared = prepare(source)?;
    let mut pairs = Grammar::parse(Rule::file, &prepared).map_err(|e| syntax_error(&prepared, e))?;
    let mut builder = Builder { errors: Vec::new() };
    let file = builder.file(pairs.next().expect("file rule"));
    Ok((file, builder.errors))
}

/// The bracket pre-pass: checks nesting depth and unclosed `(`, and returns the
/// source with comments and the newlines inside parentheses blanked to spaces
/// (same byte offsets, so spans stay valid for the original text).
fn prepare(source: &str) -> Result<String, ErrorKind> {
    let mut out = source.as_bytes().to_vec();
    let bytes = source.as_bytes();
    let mut stack: Vec<(u8, usize)> = Vec::new();
    let mut parens = 0usize;
    let mut i = 0;
    // A UTF-8 byte-order mark (editors on Windows write one) is blanked like a comment.
    if source.starts_with('\u{feff}') {
        out[..3].copy_from_slice(b"   ");
        i = 3;
    }
    while i < bytes.len() {
        match bytes[i] {
            b'"' => {
                i += 1;
                while i < bytes.len() && bytes[i] != b'"' && bytes[i] != b'\n' {
                    i += 1;
                }
                if i < bytes.len() && bytes[i] == b'\n' {
                    continue;
                }
            }
            b'/' if bytes.get(i + 1) == Some(&b'/') => {
                while i < bytes.len() && bytes[i] != b'\n' {
                    out[i] = b' ';
                    i += 1;
                }
                continue;
            }
            c @ (b'(' | b'{') => {
                if c == b'{' && parens > 0 {
                    return Err(unclosed(&stack));
                }
                if stack.len() >= MAX_NESTING {
                    return Err(ErrorKind::TooDeep { limit: MAX_NESTING, span: Span::new(i, i + 1).into() });
                }
                stack.push((c, i));
                if c == b'(' {
                    parens += 1;
                }
            }
            b')' => {
                if let Some((b'(', _)) = stack.last() {
                    stack.pop();
                    parens -= 1;
                }
            }
            b'}' => {
                if parens > 0 {
                    return Err(unclosed(&stack));
                }
                if let Some((b'{', _)) = stack.last() {
                    stack.pop();
                }
            }
            b'\n' if parens > 0 => out[i] = b' ',
            _ => {}
        }
        i += 1;
    }
    if parens > 0 {
        return Err(unclosed(&stack));
    }
    // A `{` still open at the end: name it rather than the place where the grammar
    // gives up, usually lines later (issue 13). The innermost one is never closed.
    if let Some(&(_, at)) = stack.iter().rev().find(|(c, _)| *c == b'{') {
        return Err(ErrorKind::Unclosed { open: '{', close: '}', span: Span::new(at, at + 1).into() });
    }
    // Only ASCII bytes were replaced by ASCII spaces (comment bytes included, whole
    // characters at a time), so the text is still UTF-8.
    Ok(String::from_utf8(out).unwrap_or_else(|_| source.to_string()))
}

fn unclosed(stack: &[(u8, usize)]) -> ErrorKind {
    let at = stack.iter().rev().find(|(c, _)| *c == b'(').map(|&(_, i)| i).unwrap_or(0);
    ErrorKind::Unclosed { open: '(', close: ')', span: Span::new(at, at + 1).into() }
}

/// Words for what a rule stands for; grammar rule names never reach the user.
fn describe(rule: Rule) -> &'static str {
    match rule {
        Rule::EQ => "`=`",
        Rule::COMMA => "`,`",
        Rule::LPAREN => "`(`",
        Rule::RPAREN => "`)`",
        Rule::LBRACE => "`{`",
        Rule::RBRACE => "`}`",
        Rule::sep => "the end of the line",
        Rule::EOI => "the end of the file",
        Rule::ident | Rule::name => "a name",
        Rule::number => "a number",
        Rule::string => "a quoted name like \"fig4\"",
        Rule::expr | Rule::operand | Rule::primary | Rule::call | Rule::paren | Rule::neg => "an expression",
        Rule::add | Rule::sub | Rule::mul | Rule::div | Rule::pow | Rule::infix => "an operator",
        Rule::block => "`{`",
        Rule::entry | Rule::setting | Rule::function | Rule::nested => "a setting `key = value`",
        Rule::file
        | Rule::item
        | Rule::formation_item
        | Rule::const_item
        | Rule::fn_item
        | Rule::path_item
        | Rule::robot_item
        | Rule::controller_item
        | Rule::block_item
        | Rule::keyword
        | Rule::kw_formation
        | Rule::kw_const
        | Rule::kw_fn
        | Rule::kw_path
        | Rule::kw_robot
        | Rule::kw_controller => "an item (`const`, `fn`, `path`, `robot`, `controller` or a block)",
        Rule::WHITESPACE | Rule::COMMENT | Rule::ident_char => "more text",
    }
}

fn syntax_error(text: &str, error: pest::error::Error<Rule>) -> ErrorKind {
    let pos = match error.location {
        pest::error::InputLocation::Pos(p) => p,
        pest::error::InputLocation::Span((p, _)) => p,
    };
    let mut expected: Vec<&'static str> = Vec::new();
    match &error.variant {
        pest::error::ErrorVariant::ParsingError { positives, .. } => {
            for &rule in positives {
                let word = describe(rule);
                if !expected.contains(&word) {
                    expected.push(word);
                }
            }
        }
        pest::error::ErrorVariant::CustomError { message } => {
            // pest's own limits ("call limit reached", "stack limit reached").
            return ErrorKind::Syntax {
                message: format!("the file could not be parsed: {message}"),
                span: Span::new(pos, pos).into(),
                label: "here".into(),
                help: None,
            };
        }
    }
    // After a key, `=` is what is almost always meant; `(` (omega0(t)) and `{`
    // (nested blocks) are the rare alternatives.
    if expected.contains(&"`=`") {
        expected.retain(|w| *w != "`(`" && *w != "`{`");
    }
    if expected.contains(&"the end of the line") {
        expected.retain(|w| *w != "the end of the file");
    }
    // A stable, readable order: what continues the current thing first.
    const ORDER: [&str; 6] =
        ["an operator", "`,`", "`)`", "the end of the line", "`}`", "the end of the file"];
    expected.sort_by_key(|w| ORDER.iter().position(|o| o == w).map_or(0, |p| p + 1));
    let (found, found_span) = token_at(text, pos);
    let expected_words = join_or(&expected);
    let message = match token_before(text, pos) {
        Some(prev) => format!("expected {expected_words} after `{prev}`"),
        None => format!("expected {expected_words}"),
    };
    let prev = token_before(text, pos);
    let help = if text[..pos].trim().is_empty() && !found.starts_with("`formation") {
        Some("a file begins with `formation \"name\"`".to_string())
    } else {
        hint(text, pos, &found, prev.as_deref())
    };
    ErrorKind::Syntax { message, span: found_span.into(), label: format!("found {found}"), help }
}

/// The words that begin an item.
const ITEM_WORDS: [&str; 12] = [
    "formation",
    "const",
    "fn",
    "path",
    "robot",
    "controller",
    "sync",
    "limits",
    "plot",
    "simulate",
    "verify",
    "tune",
];

/// Hints for habits from other languages (`**`, `#`) and for a misspelt item word
/// (`controler kinematic { ... }`: the grammar reads `controler` as a block's name).
fn hint(text: &str, pos: usize, found: &str, prev: Option<&str>) -> Option<String> {
    if found == "`*`" && prev == Some("*") {
        return Some("powers are written with `^`: `x^2`, not `x**2`".into());
    }
    if found.starts_with("`#") {
        return Some("comments begin with `//`, not `#`".into());
    }
    let prev = prev?;
    // The word before the error begins its line (an item's first word).
    let bytes = text.as_bytes();
    let mut end = pos.min(bytes.len());
    while end > 0 && bytes[end - 1].is_ascii_whitespace() {
        end -= 1;
    }
    let start = end.checked_sub(prev.len())?;
    let line_start = text[..start].rfind(['\n', ';']).map_or(0, |p| p + 1);
    if !text[line_start..start].trim().is_empty() || ITEM_WORDS.contains(&prev) {
        return None;
    }
    crate::resolve::suggest(prev, ITEM_WORDS)
}

fn join_or(words: &[&str]) -> String {
    match words {
        [] => "something else".to_string(),
        [one] => one.to_string(),
        [rest @ .., last] => format!("{} or {}", rest.join(", "), last),
    }
}

fn is_word(b: u8) -> bool {
    b.is_ascii_alphanumeric() || b == b'_' || b == b'.'
}

/// The token that ends right before `pos`, skipping blanks and newlines.
fn token_before(text: &str, pos: usize) -> Option<String> {
    let bytes = text.as_bytes();
    let mut end = pos.min(bytes.len());
    while end > 0 && bytes[end - 1].is_ascii_whitespace() {
        end -= 1;
    }
    if end == 0 {
        return None;
    }
    let mut start = end - 1;
    if is_word(bytes[start]) {
        while start > 0 && is_word(bytes[start - 1]) {
            start -= 1;
        }
    } else if bytes[start] == b'"' {
        // A quoted name: take it whole.
        let mut s = start;
        while s > 0 && bytes[s - 1] != b'"' && bytes[s - 1] != b'\n' {
            s -= 1;
        }
        start = s.saturating_sub(1);
    } else {
        while start > 0 && !text.is_char_boundary(start) {
            start -= 1;
        }
    }
    Some(text[start..end].to_string())
}

/// A description of the token at `pos` and its span.
fn token_at(text: &str, pos: usize) -> (String, Span) {
    let bytes = text.as_bytes();
    let mut p = pos.min(bytes.len());
    while p < bytes.len() && (bytes[p] == b' ' || bytes[p] == b'\t' || bytes[p] == b'\r') {
        p += 1;
    }
    if p >= bytes.len() {
        return ("the end of the file".into(), Span::new(p, p));
    }
    if bytes[p] == b'\n' {
        return ("the end of the line".into(), Span::new(p, p));
    }
    let mut end = p + 1;
    if is_word(bytes[p]) {
        while end < bytes.len() && is_word(bytes[end]) {
            end += 1;
        }
    } else {
        while end < bytes.len() && !text.is_char_boundary(end) {
            end += 1;
        }
    }
    (format!("`{}`", &text[p..end]), Span::new(p, end))
}

fn span_of(pair: &Pair<'_, Rule>) -> Span {
    let s = pair.as_span();
    Span::new(s.start(), s.end())
}

struct Builder {
    errors: Vec<ErrorKind>,
}

impl Builder {
    fn file(&mut self, pair: Pair<'_, Rule>) -> File {
        let mut items = Vec::new();
        for p in pair.into_inner() {
            match p.as_rule() {
                Rule::sep | Rule::EOI => {}
                _ => items.push(self.item(p)),
            }
        }
        File { items }
    }

    fn ident(&mut self, pair: Pair<'_, Rule>) -> Ident {
        Ident { name: pair.as_str().to_string(), span: span_of(&pair) }
    }

    fn item(&mut self, pair: Pair<'_, Rule>) -> Item {
        let span = span_of(&pair);
        let rule = pair.as_rule();
        let mut inner = pair
            .into_inner()
            .filter(|p| !matches!(p.as_rule(), Rule::EQ | Rule::LPAREN | Rule::RPAREN | Rule::COMMA));
        let mut next = || inner.next().expect("grammar guarantees the parts of an item");
        let kind = match rule {
            Rule::formation_item => {
                next();
                let s = next();
                let text = s.as_str();
                ItemKind::Formation { name: text[1..text.len() - 1].to_string(), name_span: span_of(&s) }
            }
            Rule::const_item => {
                next();
                let name = self.ident(next());
                let value = self.expr(next());
                ItemKind::Const { name, value }
            }
            Rule::fn_item => {
                next();
                let name = self.ident(next());
                let mut rest: Vec<Pair<'_, Rule>> = Vec::new();
                for p in inner.by_ref() {
                    rest.push(p);
                }
                let body = rest.pop().expect("fn body");
                let params = rest.into_iter().map(|p| self.ident(p)).collect();
                let body = self.expr(body);
                ItemKind::Fn { name, params, body }
            }
            Rule::path_item => {
                next();
                let name = self.ident(next());
                let param = self.ident(next());
                let body = self.expr(next());
                ItemKind::Path { name, param, body }
            }
            Rule::robot_item => {
                next();
                let name = self.ident(next());
                let block = self.block(next());
                ItemKind::Robot { name, block }
            }
            Rule::controller_item => {
                next();
                let kind = self.ident(next());
                let block = self.block(next());
                ItemKind::Controller { kind, block }
            }
            Rule::block_item => {
                let name = self.ident(next());
                let block = self.block(next());
                ItemKind::Block { name, block }
            }
            other => unreachable!("not an item: {other:?}"),
        };
        Item { kind, span }
    }

    fn block(&mut self, pair: Pair<'_, Rule>) -> Block {
        let span = span_of(&pair);
        let mut entries = Vec::new();
        for p in pair.into_inner() {
            match p.as_rule() {
                Rule::setting | Rule::function | Rule::nested => entries.push(self.entry(p)),
                _ => {}
            }
        }
        Block { entries, span }
    }

    fn entry(&mut self, pair: Pair<'_, Rule>) -> Entry {
        let span = span_of(&pair);
        let rule = pair.as_rule();
        let mut inner =
            pair.into_inner().filter(|p| !matches!(p.as_rule(), Rule::EQ | Rule::LPAREN | Rule::RPAREN));
        let key = self.ident(inner.next().expect("key"));
        let kind = match rule {
            Rule::setting => EntryKind::Setting(self.expr(inner.next().expect("value"))),
            Rule::function => {
                let param = self.ident(inner.next().expect("param"));
                let body = self.expr(inner.next().expect("body"));
                EntryKind::Function { param, body }
            }
            _ => EntryKind::Block(self.block(inner.next().expect("block"))),
        };
        Entry { key, kind, span }
    }

    /// Precedence and associativity by an operator stack, without recursion:
    /// `+ -` < `* /` < unary minus < `^` (right-associative).
    fn expr(&mut self, pair: Pair<'_, Rule>) -> Expr {
        self.expr_depth(pair).0
    }

    fn expr_depth(&mut self, pair: Pair<'_, Rule>) -> (Expr, usize) {
        #[derive(Clone, Copy)]
        enum Op {
            Neg(usize),
            Bin(BinOp),
        }
        fn prec(op: Op) -> u8 {
            match op {
                Op::Bin(BinOp::Add | BinOp::Sub) => 1,
                Op::Bin(BinOp::Mul | BinOp::Div) => 2,
                Op::Neg(_) => 3,
                Op::Bin(BinOp::Pow) => 4,
            }
        }
        let span = span_of(&pair);
        let mut out: Vec<(Expr, usize)> = Vec::new();
        let mut ops: Vec<Op> = Vec::new();
        let mut too_deep = false;
        let reduce = |out: &mut Vec<(Expr, usize)>, op: Op, too_deep: &mut bool| {
            let (rhs, dr) = out.pop().expect("operand");
            let (expr, depth) = match op {
                Op::Neg(start) => {
                    let span = Span::new(start, rhs.span.end);
                    (Expr { kind: ExprKind::Neg(Box::new(rhs)), span }, dr + 1)
                }
                Op::Bin(op) => {
                    let (lhs, dl) = out.pop().expect("operand");
                    let span = lhs.span.join(rhs.span);
                    (
                        Expr { kind: ExprKind::Binary { op, lhs: Box::new(lhs), rhs: Box::new(rhs) }, span },
                        dl.max(dr) + 1,
                    )
                }
            };
            if depth > MAX_EXPR_DEPTH {
                // Do not build (or later drop, recursively) a tree this deep.
                *too_deep = true;
                let span = expr.span;
                drop(expr);
                out.push((Expr { kind: ExprKind::Number { value: f64::NAN, text: "0".into() }, span }, 1));
                return;
            }
            out.push((expr, depth));
        };
        for p in pair.into_inner() {
            match p.as_rule() {
                Rule::operand => {
                    for q in p.into_inner() {
                        if q.as_rule() == Rule::neg {
                            ops.push(Op::Neg(q.as_span().start()));
                        } else {
                            let (e, d) = self.primary(q);
                            if d > MAX_EXPR_DEPTH {
                                too_deep = true;
                            }
                            out.push((e, d));
                        }
                    }
                }
                rule => {
                    let op = match rule {
                        Rule::add => BinOp::Add,
                        Rule::sub => BinOp::Sub,
                        Rule::mul => BinOp::Mul,
                        Rule::div => BinOp::Div,
                        _ => BinOp::Pow,
                    };
                    let incoming = prec(Op::Bin(op));
                    while let Some(&top) = ops.last() {
                        let p = prec(top);
                        let pops = if op == BinOp::Pow { p > incoming } else { p >= incoming };
                        if !pops {
                            break;
                        }
                        ops.pop();
                        reduce(&mut out, top, &mut too_deep);
                    }
                    ops.push(Op::Bin(op));
                }
            }
        }
        while let Some(top) = ops.pop() {
            reduce(&mut out, top, &mut too_deep);
        }
        let (mut e, mut depth) = out.pop().expect("expression");
        if too_deep {
            depth = 1;
            self.errors.push(ErrorKind::ExprTooDeep { limit: MAX_EXPR_DEPTH, span: span.into() });
            // Replace the tree by a leaf so later stages never recurse deeply.
            e = Expr { kind: ExprKind::Number { value: f64::NAN, text: "0".into() }, span };
        }
        e.span = span;
        (e, depth)
    }

    fn primary(&mut self, pair: Pair<'_, Rule>) -> (Expr, usize) {
        let span = span_of(&pair);
        let mut depth = 1;
        let e = match pair.as_rule() {
            Rule::number => {
                let text = pair.as_str().to_string();
                let value: f64 = text.parse().unwrap_or(f64::NAN);
                if !value.is_finite() {
                    self.errors.push(ErrorKind::NotFinite { text: text.clone(), span: span.into() });
                }
                Expr { kind: ExprKind::Number { value, text }, span }
            }
            Rule::name => {
                let id = self.ident(pair.into_inner().next().expect("ident"));
                Expr { kind: ExprKind::Name(id), span }
            }
            Rule::call => {
                let mut inner = pair.into_inner();
                let func = self.ident(inner.next().expect("function name"));
                let mut args = Vec::new();
                for p in inner.filter(|p| p.as_rule() == Rule::expr) {
                    let (a, d) = self.expr_depth(p);
                    depth = depth.max(d + 1);
                    args.push(a);
                }
                Expr { kind: ExprKind::Call { func, args }, span }
            }
            Rule::paren => {
                let mut elems = Vec::new();
                for p in pair.into_inner().filter(|p| p.as_rule() == Rule::expr) {
                    let (a, d) = self.expr_depth(p);
                    depth = depth.max(d + 1);
                    elems.push(a);
                }
                if elems.len() == 1 {
                    depth -= 1;
                    let mut e = elems.pop().expect("one element");
                    e.span = span;
                    e
                } else {
                    Expr { kind: ExprKind::Tuple(elems), span }
                }
            }
            other => unreachable!("not a primary: {other:?}"),
        };
        (e, depth)
    }
}
