//! The syntax tree of a `.formation` file. Every node keeps its span (byte
//! offsets into the source) so that later stages can point at it.

/// A byte range `start..end` of the source.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct Span {
    /// First byte.
    pub start: usize,
    /// One past the last byte.
    pub end: usize,
}

impl Span {
    /// The span `start..end`.
    pub fn new(start: usize, end: usize) -> Span {
        Span { start, end }
    }

    /// The smallest span covering both.
    pub fn join(self, other: Span) -> Span {
        Span::new(self.start.min(other.start), self.end.max(other.end))
    }
}

impl From<Span> for miette::SourceSpan {
    fn from(span: Span) -> Self {
        (span.start, span.end.saturating_sub(span.start)).into()
    }
}

/// A name with its span.
#[derive(Clone, Debug, PartialEq)]
pub struct Ident {
    /// The name as written.
    pub name: String,
    /// Where it is written.
    pub span: Span,
}

/// A binary operator.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum BinOp {
    /// `+`
    Add,
    /// `-`
    Sub,
    /// `*`
    Mul,
    /// `/`
    Div,
    /// `^` (right-associative)
    Pow,
}

impl BinOp {
    /// The operator as written.
    pub fn symbol(self) -> &'static str {
        match self {
            BinOp::Add => "+",
            BinOp::Sub => "-",
            BinOp::Mul => "*",
            BinOp::Div => "/",
            BinOp::Pow => "^",
        }
    }
}

/// An expression.
#[derive(Clone, Debug, PartialEq)]
pub struct Expr {
    /// What it is.
    pub kind: ExprKind,
    /// Where it is written (including parentheses around it).
    pub span: Span,
}

/// The kinds of expression.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum ExprKind {
    /// A number literal; `value` is not finite if the literal overflows.
    Number {
        /// The nearest f64.
        value: f64,
        /// The literal as written, for exact enclosures.
        text: String,
    },
    /// A name: a constant, a parameter, `s`, `t`, a path or a bare word like `identity`.
    Name(Ident),
    /// Unary minus.
    Neg(Box<Expr>),
    /// A binary operation.
    Binary {
        /// The operator.
        op: BinOp,
        /// Left operand.
        lhs: Box<Expr>,
        /// Right operand.
        rhs: Box<Expr>,
    },
    /// A call `f(a, b, ...)`.
    Call {
        /// The function's name.
        func: Ident,
        /// The arguments.
        args: Vec<Expr>,
    },
    /// A tuple `(a, b, ...)` of two or more elements, or `()`.
    Tuple(Vec<Expr>),
}

/// A `{ ... }` block.
#[derive(Clone, Debug, PartialEq)]
pub struct Block {
    /// Its entries, in order.
    pub entries: Vec<Entry>,
    /// From `{` to `}`.
    pub span: Span,
}

/// One entry of a block.
#[derive(Clone, Debug, PartialEq)]
pub struct Entry {
    /// The key (`k1`, `omega0`, `model`, ...).
    pub key: Ident,
    /// What follows the key.
    pub kind: EntryKind,
    /// The whole entry.
    pub span: Span,
}

/// The kinds of block entry.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum EntryKind {
    /// `key = value`.
    Setting(Expr),
    /// `key(param) = value`, e.g. `omega0(t) = 5`.
    Function {
        /// The parameter.
        param: Ident,
        /// The body.
        body: Expr,
    },
    /// `key { ... }`.
    Block(Block),
}

/// A top-level item.
#[derive(Clone, Debug, PartialEq)]
pub struct Item {
    /// What it is.
    pub kind: ItemKind,
    /// The whole item.
    pub span: Span,
}

/// The kinds of item.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum ItemKind {
    /// `formation "name"`.
    Formation {
        /// The name without quotes.
        name: String,
        /// Span of the quoted name.
        name_span: Span,
    },
    /// `const NAME = expr`.
    Const {
        /// The constant's name.
        name: Ident,
        /// Its value.
        value: Expr,
    },
    /// `fn NAME(x, ...) = expr`.
    Fn {
        /// The function's name.
        name: Ident,
        /// Its parameters.
        params: Vec<Ident>,
        /// Its body.
        body: Expr,
    },
    /// `path NAME(s) = (expr, expr)`.
    Path {
        /// The path's name.
        name: Ident,
        /// Its parameter (must be `s`).
        param: Ident,
        /// Its body (must be a pair).
        body: Expr,
    },
    /// `robot NAME { ... }`.
    Robot {
        /// The robot's name.
        name: Ident,
        /// Its settings.
        block: Block,
    },
    /// `controller KIND { ... }`.
    Controller {
        /// `kinematic` or `dynamic`.
        kind: Ident,
        /// Its settings.
        block: Block,
    },
    /// Any other `NAME { ... }`: `sync`, `limits`, `simulate`, `verify`, `tune`.
    Block {
        /// The block's name.
        name: Ident,
        /// Its settings.
        block: Block,
    },
}

/// A parsed file.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct File {
    /// The items in file order.
    pub items: Vec<Item>,
}
