//! Diagnostics on standard error: miette's graphical report (in colour as
//! `crate::ui` decides), or with `--message-format json` one JSON object per line
//! (schema: verify/schema/diagnostic.schema.json).

use miette::{GraphicalReportHandler, GraphicalTheme};
use serde_json::{json, Value};

use crate::ui;

/// Writes a diagnostic on standard error, in the chosen format.
pub fn emit(diagnostic: &dyn miette::Diagnostic) {
    if ui::json_messages() {
        eprintln!("{}", to_json(diagnostic));
    } else {
        eprint!("{}", render(diagnostic));
    }
}

/// Renders a diagnostic (file, line, column, the line, a caret, the message).
pub fn render(diagnostic: &dyn miette::Diagnostic) -> String {
    let theme = if ui::color() { GraphicalTheme::unicode() } else { GraphicalTheme::unicode_nocolor() };
    let mut out = String::new();
    let handler = GraphicalReportHandler::new_themed(theme).with_width(100);
    if handler.render_report(&mut out, &Windowed::new(diagnostic)).is_err() {
        out = diagnostic.to_string();
    }
    out
}

/// Prints a plain error line (a JSON object without a position, in JSON mode).
pub fn error(message: impl std::fmt::Display) {
    if ui::json_messages() {
        let v = json!({
            "file": null, "line": null, "column": null, "end_line": null, "end_column": null,
            "severity": "error", "code": null, "message": message.to_string(), "help": null, "labels": [],
        });
        eprintln!("{v}");
    } else {
        eprintln!("error: {message}");
    }
}

/// Prints a plain warning line (a JSON object without a position, in JSON mode).
pub fn warning(message: impl std::fmt::Display) {
    if ui::json_messages() {
        let v = json!({
            "file": null, "line": null, "column": null, "end_line": null, "end_column": null,
            "severity": "warning", "code": null, "message": message.to_string(), "help": null, "labels": [],
        });
        eprintln!("{v}");
    } else {
        eprintln!("warning: {message}");
    }
}

/// 1-based line and column (in characters) of byte `offset` in `text`.
fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let mut offset = offset.min(text.len());
    while !text.is_char_boundary(offset) {
        offset -= 1;
    }
    let before = &text[..offset];
    let line_start = before.rfind('\n').map_or(0, |p| p + 1);
    (before.matches('\n').count() + 1, before[line_start..].chars().count() + 1)
}

/// The diagnostic as one JSON object: `file, line, column, end_line, end_column,
/// severity, code, message, help, labels` (positions 1-based, columns in characters,
/// the end exclusive; those of the primary label, null without a position).
pub fn to_json(d: &dyn miette::Diagnostic) -> Value {
    let severity = match d.severity() {
        Some(miette::Severity::Warning) => "warning",
        Some(miette::Severity::Advice) => "advice",
        _ => "error",
    };
    let whole = d.source_code().and_then(|src| {
        let all = src.read_span(&miette::SourceSpan::new(0.into(), 0), 0, usize::MAX).ok()?;
        let name = all.name().map(str::to_string);
        Some((String::from_utf8_lossy(all.data()).into_owned(), name))
    });
    let labels: Vec<miette::LabeledSpan> = d.labels().map(Iterator::collect).unwrap_or_default();
    let mut file = Value::Null;
    let mut position = [Value::Null, Value::Null, Value::Null, Value::Null];
    let mut shown = Vec::new();
    if let Some((text, name)) = &whole {
        file = name.clone().map_or(Value::Null, Value::String);
        let place = |l: &miette::LabeledSpan| {
            let (line, column) = line_column(text, l.offset());
            let (end_line, end_column) = line_column(text, l.offset() + l.len());
            [line, column, end_line, end_column]
        };
        if let Some(primary) = labels.iter().find(|l| l.primary()).or(labels.first()) {
            position = place(primary).map(Value::from);
        }
        for l in &labels {
            let [line, column, end_line, end_column] = place(l);
            shown.push(json!({
                "line": line, "column": column, "end_line": end_line, "end_column": end_column,
                "message": l.label(),
            }));
        }
    }
    let [line, column, end_line, end_column] = position;
    json!({
        "file": file, "line": line, "column": column, "end_line": end_line, "end_column": end_column,
        "severity": severity,
        "code": d.code().map(|c| c.to_string()),
        "message": d.to_string(),
        "help": d.help().map(|h| h.to_string()),
        "labels": shown,
    })
}

/// What the program prints on standard error for a configuration error, without
/// colour (each diagnostic's report, then `N errors` when there are several), and
/// the error as JSON objects, one per diagnostic (those of `--message-format json`).
pub fn config_error(e: &crate::config::ConfigError) -> (String, Vec<Value>) {
    match e {
        crate::config::ConfigError::Compile(d) => {
            let mut text: String = d.errors().iter().map(|e| render(e)).collect();
            if d.errors().len() > 1 {
                text += &format!("{} errors\n", d.errors().len());
            }
            (text, d.errors().iter().map(|e| to_json(e)).collect())
        }
        other => {
            let v = json!({
                "file": null, "line": null, "column": null, "end_line": null, "end_column": null,
                "severity": "error", "code": null, "message": other.to_string(), "help": null, "labels": [],
            });
            (format!("error: {other}\n"), vec![v])
        }
    }
}

/// A compiled file's warnings (e.g. a violated (21)), rendered as the program prints them.
pub fn warnings(compiled: &formation_dsl::Compiled) -> Vec<String> {
    compiled.warnings.iter().map(|w| render(w)).collect()
}

/// Longest source line shown in full; longer ones are cut to a window around the span.
const MAX_LINE: usize = 160;

/// A diagnostic whose source excerpt is cut to a window when its lines are very long
/// (a 10 MB one-line expression must not be echoed whole).
pub struct Windowed<'a> {
    inner: &'a dyn miette::Diagnostic,
    source: Option<WindowedSource<'a>>,
}

impl<'a> Windowed<'a> {
    /// Wraps `inner`.
    pub fn new(inner: &'a dyn miette::Diagnostic) -> Self {
        Windowed { inner, source: inner.source_code().map(WindowedSource) }
    }
}

impl std::fmt::Debug for Windowed<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        std::fmt::Debug::fmt(self.inner, f)
    }
}

impl std::fmt::Display for Windowed<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        std::fmt::Display::fmt(self.inner, f)
    }
}

impl std::error::Error for Windowed<'_> {}

impl miette::Diagnostic for Windowed<'_> {
    fn code<'b>(&'b self) -> Option<Box<dyn std::fmt::Display + 'b>> {
        self.inner.code()
    }
    fn severity(&self) -> Option<miette::Severity> {
        self.inner.severity()
    }
    fn help<'b>(&'b self) -> Option<Box<dyn std::fmt::Display + 'b>> {
        self.inner.help()
    }
    fn labels(&self) -> Option<Box<dyn Iterator<Item = miette::LabeledSpan> + '_>> {
        let window = self.source.as_ref().and_then(|s| s.window_of_first_label(self.inner));
        let labels = self.inner.labels()?;
        match window {
            None => Some(labels),
            // Clip labels to the window, so none points past the excerpt.
            Some((lo, hi)) => Some(Box::new(labels.map(move |l| {
                let start = l.offset().clamp(lo, hi);
                let end = (l.offset() + l.len()).clamp(start, hi);
                miette::LabeledSpan::new(l.label().map(str::to_string), start, end - start)
            }))),
        }
    }
    fn source_code(&self) -> Option<&dyn miette::SourceCode> {
        self.source.as_ref().map(|s| s as &dyn miette::SourceCode)
    }
}

/// The source, read through a window when a line is longer than `MAX_LINE`.
pub struct WindowedSource<'a>(&'a dyn miette::SourceCode);

/// The byte window `[lo, hi)` of at most [`MAX_LINE`] bytes around `offset` within its
/// line of `text`, and the window's 0-based line and column.
fn window(text: &str, offset: usize) -> (usize, usize, usize, usize) {
    let offset = offset.min(text.len());
    let line_start = text[..offset].rfind('\n').map_or(0, |p| p + 1);
    let line_end = text[offset..].find('\n').map_or(text.len(), |p| offset + p);
    let mut lo = offset.saturating_sub(MAX_LINE / 2).max(line_start);
    while !text.is_char_boundary(lo) {
        lo -= 1;
    }
    let mut hi = (lo + MAX_LINE).min(line_end);
    while !text.is_char_boundary(hi) {
        hi -= 1;
    }
    let line = text[..line_start].bytes().filter(|&b| b == b'\n').count();
    let column = text[line_start..lo].chars().count();
    (lo, hi.max(lo), line, column)
}

impl WindowedSource<'_> {
    /// The whole text, if it is UTF-8.
    fn text(&self) -> Option<(&str, Option<String>)> {
        let all = self.0.read_span(&miette::SourceSpan::new(0.into(), 0), 0, usize::MAX).ok()?;
        let name = all.name().map(str::to_string);
        // `SpanContents<'a>::data` borrows from the source, not from `all`.
        Some((std::str::from_utf8(all.data()).ok()?, name))
    }

    /// The byte window around the first label, if its line is too long to show whole.
    fn window_of_first_label(&self, d: &dyn miette::Diagnostic) -> Option<(usize, usize)> {
        let first = d.labels()?.next()?;
        let (text, _) = self.text()?;
        let (lo, hi, _, _) = window(text, first.offset());
        let line_start = text[..first.offset().min(text.len())].rfind('\n').map_or(0, |p| p + 1);
        let line_end =
            text[first.offset().min(text.len())..].find('\n').map_or(text.len(), |p| first.offset() + p);
        (line_end - line_start > MAX_LINE).then_some((lo, hi))
    }
}

impl miette::SourceCode for WindowedSource<'_> {
    fn read_span<'b>(
        &'b self,
        span: &miette::SourceSpan,
        before: usize,
        after: usize,
    ) -> Result<Box<dyn miette::SpanContents<'b> + 'b>, miette::MietteError> {
        let full = self.0.read_span(span, before, after)?;
        if full.data().split(|&b| b == b'\n').all(|l| l.len() <= MAX_LINE) {
            return Ok(full);
        }
        // Only the span's own line, cut to a window around the span's start.
        let (text, name) = self.text().ok_or(miette::MietteError::OutOfBounds)?;
        let (lo, hi, line, column) = window(text, span.offset());
        let data = &text.as_bytes()[lo..hi];
        let window = miette::SourceSpan::new(lo.into(), hi - lo);
        Ok(Box::new(match name {
            Some(name) => miette::MietteSpanContents::new_named(name, data, window, line, column, 1),
            None => miette::MietteSpanContents::new(data, window, line, column, 1),
        }))
    }
}
