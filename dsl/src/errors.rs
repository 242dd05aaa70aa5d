//! One error type for syntax errors, semantic errors and warnings, rendered alike
//! by miette with the source line and a caret under the offending span.

use std::fmt;
use std::sync::Arc;

use miette::{GraphicalReportHandler, GraphicalTheme, NamedSource, SourceSpan};

/// What went wrong, with the spans to point at. Every variant renders in the
/// user's terms; none mentions grammar rule names.
#[derive(Debug, Clone, thiserror::Error, miette::Diagnostic)]
#[non_exhaustive]
pub enum ErrorKind {
    /// The text does not follow the grammar.
    #[error("{message}")]
    #[diagnostic(code(formation::syntax))]
    Syntax {
        /// E.g. "expected `=` after `k1`".
        message: String,
        /// Where parsing stopped.
        #[label("{label}")]
        span: SourceSpan,
        /// What was found there.
        label: String,
        /// A hint, if any.
        #[help]
        help: Option<String>,
    },

    /// Parentheses and braces nested deeper than the parser allows.
    #[error("nesting is too deep: more than {limit} levels of parentheses and braces")]
    #[diagnostic(code(formation::too_deep), help("split the expression with `const` or `fn` definitions"))]
    TooDeep {
        /// The limit.
        limit: usize,
        /// The bracket past the limit.
        #[label("this one is too deep")]
        span: SourceSpan,
    },

    /// More robots than one file may declare.
    #[error("too many robots: a formation may have at most {limit}")]
    #[diagnostic(code(formation::too_large), help("split the formation into several files"))]
    TooManyRobots {
        /// The limit.
        limit: usize,
        /// The first robot past the limit.
        #[label("robot number {limit} + 1")]
        span: SourceSpan,
    },

    /// An expression nested deeper than the compiler allows.
    #[error("expression is too deeply nested: more than {limit} levels of operators")]
    #[diagnostic(code(formation::too_deep), help("split the expression with `const` or `fn` definitions"))]
    ExprTooDeep {
        /// The limit.
        limit: usize,
        /// The expression.
        #[label("too deep")]
        span: SourceSpan,
    },

    /// A `(` without its `)`, or a `{` without its `}`.
    #[error("this `{open}` is never closed")]
    #[diagnostic(code(formation::syntax), help("add the missing `{close}`"))]
    Unclosed {
        /// `(` or `{`.
        open: char,
        /// `)` or `}`.
        close: char,
        /// The open parenthesis or brace.
        #[label("opened here")]
        span: SourceSpan,
    },

    /// A literal that is not a finite f64.
    #[error("the number `{text}` is not finite")]
    #[diagnostic(code(formation::number), help("numbers must lie within ±1.8e308"))]
    NotFinite {
        /// The literal.
        text: String,
        /// Where.
        #[label("too large")]
        span: SourceSpan,
    },

    /// A name that is not defined (here).
    #[error("unknown {what} `{name}`{context}")]
    #[diagnostic(code(formation::unknown_name))]
    Unknown {
        /// "name", "function", "path", "setting", ...
        what: String,
        /// Where it was looked up, e.g. " in `sync`", or empty.
        context: String,
        /// The name as written.
        name: String,
        /// Where.
        #[label("not defined")]
        span: SourceSpan,
        /// Usually "did you mean `x`?".
        #[help]
        help: Option<String>,
    },

    /// A call with the wrong number of arguments.
    #[error("`{name}` takes {expected}, got {got}")]
    #[diagnostic(code(formation::arity))]
    Arity {
        /// The function.
        name: String,
        /// E.g. "2 arguments".
        expected: String,
        /// How many were given.
        got: usize,
        /// The call.
        #[label("called here")]
        span: SourceSpan,
    },

    /// Something defined twice.
    #[error("{what} `{name}` is defined twice")]
    #[diagnostic(code(formation::duplicate))]
    Duplicate {
        /// "robot", "path", "name", "setting", "block".
        what: String,
        /// The name.
        name: String,
        /// The second definition: the primary span (rustc's convention), so the
        /// header's line:column is the redefinition.
        #[label(primary, "defined again here")]
        span: SourceSpan,
        /// The first one.
        #[label("first defined here")]
        first: SourceSpan,
    },

    /// A required item is missing.
    #[error("{message}")]
    #[diagnostic(code(formation::missing))]
    Missing {
        /// E.g. "missing `sync { ... }` block".
        message: String,
        /// Where it was expected.
        #[label("{label}")]
        span: SourceSpan,
        /// Label text.
        label: String,
        /// How to fix it.
        #[help]
        help: Option<String>,
    },

    /// A value outside its allowed range.
    #[error("{message}")]
    #[diagnostic(code(formation::range))]
    OutOfRange {
        /// E.g. "kappa1 must be in [0, 1), got 1.2".
        message: String,
        /// The value.
        #[label("out of range")]
        span: SourceSpan,
    },

    /// A built-in name used as a new definition.
    #[error("`{name}` is built in and cannot be redefined")]
    #[diagnostic(code(formation::redefined), help("choose another name"))]
    Redefined {
        /// The name.
        name: String,
        /// Where.
        #[label("redefined here")]
        span: SourceSpan,
    },

    /// Any other semantic error.
    #[error("{message}")]
    #[diagnostic(code(formation::invalid))]
    Invalid {
        /// What is wrong.
        message: String,
        /// Where.
        #[label("{label}")]
        span: SourceSpan,
        /// Label text.
        label: String,
        /// How to fix it.
        #[help]
        help: Option<String>,
    },

    /// A value outside an interval the file declares elsewhere, e.g. a true model
    /// parameter outside `true_within`.
    #[error("{message}")]
    #[diagnostic(code(formation::bounds))]
    OutsideBounds {
        /// E.g. "robot `r2`'s true D̄11 = 70 is outside the declared interval 62.5 ± 3.1".
        message: String,
        /// The value.
        #[label("{label}")]
        span: SourceSpan,
        /// Label text.
        label: String,
        /// The declaration of the interval.
        #[label("declared here")]
        declared: SourceSpan,
        /// How to fix it.
        #[help]
        help: Option<String>,
    },

    /// A start outside the safety filter's safe set: too close to another robot's
    /// start or to an obstacle (the barrier h and the distances in the message).
    #[error("{message}")]
    #[diagnostic(code(formation::safety))]
    Unsafe {
        /// E.g. "the start of `r1` lies outside the safety filter's safe set: ...".
        message: String,
        /// The robot's `start` value.
        #[label(primary, "{label}")]
        span: SourceSpan,
        /// Label text.
        label: String,
        /// The other robot's start, or the obstacle.
        #[label("{other_label}")]
        other: SourceSpan,
        /// The second label's text.
        other_label: &'static str,
        /// How to fix it.
        #[help]
        help: Option<String>,
    },

    /// A language feature that is parsed but not implemented yet.
    #[error("{message}")]
    #[diagnostic(code(formation::unsupported))]
    Unsupported {
        /// E.g. "the dynamic controller is not supported yet".
        message: String,
        /// Where.
        #[label("not supported yet")]
        span: SourceSpan,
        /// What to do instead.
        #[help]
        help: Option<String>,
    },

    /// The expression graph grew past its size limit.
    #[error("the expressions are too large: more than {limit} graph nodes")]
    #[diagnostic(
        code(formation::too_large),
        help("simplify the expressions, or split them with `const` definitions")
    )]
    TooLarge {
        /// The limit.
        limit: usize,
        /// The item being compiled when the limit was reached.
        #[label("while compiling this")]
        span: SourceSpan,
    },

    /// The gain condition (21) fails: a warning, not an error.
    #[error(
        "gain condition (21) is violated: eps_omega = {eps_omega} is not below \
         inf omega0 (1 - kappa1)(1 - kappa3) = {inf_omega0} * {one_minus_k1} * {one_minus_k3} = {limit}"
    )]
    #[diagnostic(
        code(formation::gain_condition),
        severity(Warning),
        help("choose eps_omega < {limit}; `verify` reports claim (21) refuted")
    )]
    GainCondition {
        /// ε_ω.
        eps_omega: f64,
        /// inf ω₀ on [0, t_end] (the smallest enclosed value found by branch and bound).
        inf_omega0: f64,
        /// 1 − κ1.
        one_minus_k1: f64,
        /// 1 − κ3.
        one_minus_k3: f64,
        /// The product.
        limit: f64,
        /// `eps_omega = ...`.
        #[label("too large")]
        span: SourceSpan,
    },

    /// `ω₀ > 0` on `[0, t_end]` could be neither proved nor refuted by branch and bound:
    /// a warning (`verify` reports every claim that needs forward motion inconclusive).
    #[error(
        "omega0(t) > 0 on [0, {t_end}] is not proved: inf omega0 is in [{lower}, {upper}] \
         (the smallest value found at t = {t})"
    )]
    #[diagnostic(
        code(formation::omega0_undecided),
        severity(Warning),
        help("the interval bound could not decide the sign of omega0; `verify` treats (21) as inconclusive")
    )]
    Omega0Undecided {
        /// Certified lower bound of inf ω₀.
        lower: f64,
        /// Upper bound of inf ω₀.
        upper: f64,
        /// Where the upper bound was found.
        t: f64,
        /// The end of the time range.
        t_end: f64,
        /// `omega0(t) = ...`.
        #[label("sign not decided")]
        span: SourceSpan,
    },

    /// Something valid but probably not meant: a warning, not an error.
    #[error("{message}")]
    #[diagnostic(code(formation::suspicious), severity(Warning))]
    Suspicious {
        /// E.g. "robot `r1` starts at θ = 90 rad".
        message: String,
        /// Where.
        #[label(primary, "{label}")]
        span: SourceSpan,
        /// Label text.
        label: String,
        /// A second place involved: the other robot's start.
        #[label("the other robot starts here")]
        other: Option<SourceSpan>,
        /// What to do.
        #[help]
        help: Option<String>,
    },

    /// A diagnostic made by later stages (verify, tune) that point into the file.
    #[error("{message}")]
    #[diagnostic(code(formation::note))]
    Custom {
        /// The message.
        message: String,
        /// Where.
        #[label("{label}")]
        span: SourceSpan,
        /// Label text.
        label: String,
        /// A hint.
        #[help]
        help: Option<String>,
    },

    /// The file compiled, but core refused its scenario: the language let through a
    /// value it should have reported at its span (a bug of the language).
    #[error("internal error: the compiled scenario is not valid: {message}")]
    #[diagnostic(
        code(formation::internal),
        help("the language should have reported this value where it is written; please report this file")
    )]
    Internal {
        /// Core's [`formation_core::ValidationError`], as text.
        message: String,
        /// `formation "name"`.
        #[label("this formation")]
        span: SourceSpan,
    },
}

/// The source a diagnostic points into: file name and text.
pub type Source = Arc<NamedSource<Arc<str>>>;

/// One error or warning together with the file it points into.
#[derive(Clone)]
pub struct Diagnostic {
    /// What went wrong.
    pub kind: ErrorKind,
    source: Source,
}

impl Diagnostic {
    /// A diagnostic of `kind` in `source`.
    pub fn new(kind: ErrorKind, source: Source) -> Diagnostic {
        Diagnostic { kind, source }
    }

    /// Is this a warning rather than an error?
    pub fn is_warning(&self) -> bool {
        miette::Diagnostic::severity(&self.kind) == Some(miette::Severity::Warning)
    }

    /// Renders without colour, for tests and non-terminals.
    pub fn render_plain(&self) -> String {
        render_plain(self)
    }
}

impl fmt::Debug for Diagnostic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Debug::fmt(&self.kind, f)
    }
}

impl fmt::Display for Diagnostic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Display::fmt(&self.kind, f)
    }
}

impl std::error::Error for Diagnostic {}

impl miette::Diagnostic for Diagnostic {
    fn code<'a>(&'a self) -> Option<Box<dyn fmt::Display + 'a>> {
        self.kind.code()
    }
    fn severity(&self) -> Option<miette::Severity> {
        self.kind.severity()
    }
    fn help<'a>(&'a self) -> Option<Box<dyn fmt::Display + 'a>> {
        self.kind.help()
    }
    fn labels(&self) -> Option<Box<dyn Iterator<Item = miette::LabeledSpan> + '_>> {
        self.kind.labels()
    }
    fn source_code(&self) -> Option<&dyn miette::SourceCode> {
        Some(&self.source)
    }
}

/// One or more errors found in one file. Renders as the first error followed by
/// the others (miette's `related`).
#[derive(Clone, Debug)]
pub struct Diagnostics {
    errors: Vec<Diagnostic>,
}

impl Diagnostics {
    /// Wraps `errors`, which must not be empty.
    pub fn new(errors: Vec<Diagnostic>) -> Diagnostics {
        assert!(!errors.is_empty(), "Diagnostics needs at least one error");
        Diagnostics { errors }
    }

    /// All errors, in source order where possible.
    pub fn errors(&self) -> &[Diagnostic] {
        &self.errors
    }

    /// Renders all errors without colour.
    pub fn render_plain(&self) -> String {
        render_plain(self)
    }
}

impl fmt::Display for Diagnostics {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Display::fmt(&self.errors[0], f)
    }
}

impl std::error::Error for Diagnostics {}

impl miette::Diagnostic for Diagnostics {
    fn code<'a>(&'a self) -> Option<Box<dyn fmt::Display + 'a>> {
        self.errors[0].code()
    }
    fn severity(&self) -> Option<miette::Severity> {
        self.errors[0].severity()
    }
    fn help<'a>(&'a self) -> Option<Box<dyn fmt::Display + 'a>> {
        miette::Diagnostic::help(&self.errors[0])
    }
    fn labels(&self) -> Option<Box<dyn Iterator<Item = miette::LabeledSpan> + '_>> {
        self.errors[0].labels()
    }
    fn source_code(&self) -> Option<&dyn miette::SourceCode> {
        self.errors[0].source_code()
    }
    fn related<'a>(&'a self) -> Option<Box<dyn Iterator<Item = &'a dyn miette::Diagnostic> + 'a>> {
        if self.errors.len() < 2 {
            return None;
        }
        Some(Box::new(self.errors[1..].iter().map(|e| e as &dyn miette::Diagnostic)))
    }
}

fn render_plain(diagnostic: &dyn miette::Diagnostic) -> String {
    let handler = GraphicalReportHandler::new_themed(GraphicalTheme::unicode_nocolor())
        .with_links(false)
        .with_width(100);
    let mut out = String::new();
    if handler.render_report(&mut out, diagnostic).is_err() {
        out = diagnostic.to_string();
    }
    out
}
