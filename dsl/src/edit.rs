//! Writing gains back into a `.formation` source: only the values change, at the
//! spans the resolver recorded ([`crate::GainSpans`], less the comment that may
//! trail a value), so comments, layout and every other byte stay as they were. No text is scanned: a `{` or `k1 = 3` in a comment
//! cannot be mistaken for a block or a setting.

use thiserror::Error;

use crate::ast::Span;
use crate::compiled::Compiled;

/// The gains to write; `None` leaves that value as the file has it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GainEdit {
    /// `k1` of the `controller` block.
    pub k1: Option<f64>,
    /// `k2` of the `controller` block.
    pub k2: Option<f64>,
    /// `eps_omega` of `sync`.
    pub eps_omega: Option<f64>,
    /// `K1 = diag(a, b)` of the `controller` block and of every robot that sets its own.
    pub k1_diag: Option<[f64; 2]>,
}

/// Why the gains could not be written.
#[derive(Clone, Debug, Error, PartialEq, Eq)]
#[non_exhaustive]
pub enum EditError {
    /// The file has no `controller` block.
    #[error("cannot write the gains: no controller block")]
    NoController,
    /// The block does not set the key itself.
    #[error("cannot write the gains: no `{key} = ` in the {block} block")]
    MissingSetting {
        /// The setting (`k1`, `k2` or `K1`).
        key: &'static str,
        /// The block that should set it (`controller`).
        block: &'static str,
    },
    /// `source` is not the text `compiled` was compiled from.
    #[error("cannot write the gains: the source text is not the one that was compiled")]
    OtherSource,
}

/// A copy of `source` with only the asked gain values replaced: `k1`, `k2` in the
/// `controller` block, `eps_omega` at its span, and `K1 = diag(a, b)` in the
/// `controller` block and in every robot block that sets its own. A gain asked for
/// in the controller but set only in the robots is an error, as is a file without
/// a controller when a controller gain is asked for.
pub fn write_gains(compiled: &Compiled, source: &str, edit: &GainEdit) -> Result<String, EditError> {
    let info = &compiled.source;
    if **info.source.inner() != *source {
        return Err(EditError::OtherSource);
    }
    let mut edits = Vec::new();
    if let Some(eps) = edit.eps_omega {
        edits.push((info.eps_omega, fmt(eps)));
    }
    let controller = |span: Option<Span>, key: &'static str| {
        info.controller.ok_or(EditError::NoController)?;
        span.ok_or(EditError::MissingSetting { key, block: "controller" })
    };
    let gains = info.controller_gains;
    for (key, value, span) in [("k1", edit.k1, gains.k1), ("k2", edit.k2, gains.k2)] {
        if let Some(v) = value {
            edits.push((controller(span, key)?, fmt(v)));
        }
    }
    if let Some([a, b]) = edit.k1_diag {
        let value = format!("diag({}, {})", fmt(a), fmt(b));
        edits.push((controller(gains.k1_matrix, "K1")?, value.clone()));
        for r in &info.robots {
            if let Some(span) = r.gains.k1_matrix {
                edits.push((span, value.clone()));
            }
        }
    }
    Ok(apply(source, edits.into_iter().map(|(span, r)| (info.value_span(span), r)).collect()))
}

/// A gain printed exactly (`tune` has already rounded it).
fn fmt(x: f64) -> String {
    format!("{x}")
}

/// Applies `(span, replacement)` edits from the back, so earlier spans stay valid.
fn apply(source: &str, mut edits: Vec<(Span, String)>) -> String {
    edits.sort_by_key(|e| std::cmp::Reverse(e.0.start));
    let mut out = source.to_string();
    for (span, r) in edits {
        out.replace_range(span.start..span.end, &r);
    }
    out
}
