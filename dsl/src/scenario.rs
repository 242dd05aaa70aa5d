//! A compiled file as core's validated [`Scenario`], the value every run takes:
//! validated once, at the end of compilation. The language checks every value with
//! its span first, so [`Scenario::new`] refusing one is a bug of the language,
//! reported as an internal-error diagnostic rather than a panic.

use formation_core::scenario::ScenarioSpec;
use formation_core::{Scenario, ValidationError};

use crate::ast::Span;
use crate::compile::Compiled;
use crate::errors::ErrorKind;

impl Compiled {
    /// The scenario of the file: its formation, controller, sampled-data plant and
    /// the settings of `simulate`, `verify` and `tune`, validated by
    /// [`Scenario::new`] when the file was compiled.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// The scenario, without the language's data.
    pub fn into_scenario(self) -> Scenario {
        self.scenario
    }
}

/// `spec` validated, or the internal error at `formation` (the `formation "name"`
/// span) that says what core refused.
pub(crate) fn validated(spec: ScenarioSpec, formation: Span) -> Result<Scenario, ErrorKind> {
    Scenario::new(spec).map_err(|e| internal(&e, formation))
}

/// The diagnostic of a value the language let through and core refuses.
fn internal(error: &ValidationError, formation: Span) -> ErrorKind {
    ErrorKind::Internal { message: error.to_string(), span: formation.into() }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::errors::Diagnostic;

    /// No file is known to reach this (the language checks what core checks; the
    /// one case found, a zero weight, was core's table being stricter than the
    /// theory), so the mapping is tested on a spec core refuses: no robots.
    #[test]
    fn a_refused_scenario_is_an_internal_error_at_the_formation_name() {
        let err = validated(ScenarioSpec::default(), Span::new(10, 14)).unwrap_err();
        let ErrorKind::Internal { message, span } = &err else { panic!("{err:?}") };
        assert_eq!(message, "the formation has no robots");
        assert_eq!((span.offset(), span.len()), (10, 4));
        let source = std::sync::Arc::new(miette::NamedSource::new(
            "t.formation",
            std::sync::Arc::<str>::from("formation \"abc\"\n"),
        ));
        let d = Diagnostic::new(err, source);
        assert!(!d.is_warning());
        assert_eq!(
            d.to_string(),
            "internal error: the compiled scenario is not valid: the formation has no robots"
        );
        let text = d.render_plain();
        assert!(text.contains("formation::internal"), "{text}");
        assert!(text.contains("please report"), "{text}");
    }
}
