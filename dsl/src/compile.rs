//! The public entry point: source text to a [`Compiled`] formation.

use std::sync::Arc;

use miette::NamedSource;

use crate::errors::{Diagnostic, Diagnostics, ErrorKind, Source};

// The compiled types' former home: `formation_dsl::compile::Compiled` keeps working.
pub use crate::compiled::{
    Compiled, GainSpans, Limits, RobotSpans, SourceInfo, SymbolicPath, SymbolicScalar, TuneSettings,
    VerifySettings, OMEGA0_ORDER, PATH_ORDER,
};

/// Compiles a `.formation` file. `file_name` is only used in diagnostics.
pub fn compile(file_name: &str, source: &str) -> Result<Compiled, Diagnostics> {
    let src: Source = Arc::new(NamedSource::new(file_name, Arc::<str>::from(source)));
    let wrap = |errors: Vec<ErrorKind>| {
        Diagnostics::new(errors.into_iter().map(|k| Diagnostic::new(k, src.clone())).collect())
    };
    let (file, parse_errors) = crate::parser::parse(source).map_err(|e| wrap(vec![e]))?;
    let mut compiled = crate::resolve::resolve(&file, parse_errors, src.clone()).map_err(wrap)?;
    let lints = crate::lint::warnings(&compiled);
    compiled.warnings.extend(lints);
    Ok(compiled)
}
