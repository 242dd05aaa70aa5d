//! Validated configuration: the file read, compiled and checked, and the command-line
//! overrides applied, before any work starts.

use std::path::{Path, PathBuf};

use formation_core::resolution::{MAX_OUTPUT_SAMPLES, MIN_RELATIVE_TOLERANCE};
use formation_core::simulate::output_count;
use formation_core::{Scenario, SimulationSettings, ValidationError};
use formation_dsl::Compiled;
use thiserror::Error;

/// The largest input accepted: room for a 10,000-robot formation, not for a runaway file.
pub const MAX_FILE_BYTES: u64 = 16 * 1024 * 1024;

/// Why a run could not start.
#[derive(Debug, Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read `{path}`: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is too large.
    #[error("`{path}` is {size} bytes; the largest accepted .formation file is {max} bytes")]
    TooLarge {
        /// The file.
        path: PathBuf,
        /// Its size.
        size: u64,
        /// The limit.
        max: u64,
    },
    /// The file is not UTF-8.
    #[error("`{path}` is not valid UTF-8 text: invalid byte at line {line}, column {column}")]
    NotUtf8 {
        /// The file.
        path: PathBuf,
        /// Line of the first invalid byte (1-based).
        line: usize,
        /// Column (1-based, in bytes).
        column: usize,
    },
    /// The file does not compile.
    #[error("{0}")]
    Compile(Box<formation_dsl::Diagnostics>),
    /// The scenario (with the command-line overrides) is not valid.
    #[error("{0}")]
    Invalid(#[from] ValidationError),
    /// A command-line value is out of range.
    #[error("--{name} must be {expected}, got {value}")]
    BadOverride {
        /// The option's name.
        name: &'static str,
        /// What is allowed.
        expected: &'static str,
        /// The value given.
        value: f64,
    },
    /// Command-line overrides asking for more output samples than the cap.
    #[error(
        "{flags}: t_end / output_step = {} / {} asks for {count:.4e} output samples, above the cap \
         of {cap}; choose a larger --output-step or a smaller --t-end",
        shown(*t_end),
        shown(*step)
    )]
    TooManySamples {
        /// The flags that set it, e.g. `--output-step`.
        flags: String,
        /// The final time.
        t_end: f64,
        /// The output step.
        step: f64,
        /// The samples asked for (a float: it may exceed every integer type).
        count: f64,
        /// [`MAX_OUTPUT_SAMPLES`].
        cap: u64,
    },
    /// `--samples` above the cap.
    #[error(
        "--samples {samples} is above the cap of {cap} cases per sampled claim (at about a microsecond a \
         case, more would run for hours)"
    )]
    TooManyCases {
        /// The value given.
        samples: u64,
        /// The cap.
        cap: u64,
    },
}

/// `v` as written by a person: plain for moderate magnitudes, else scientific.
fn shown(v: f64) -> String {
    if v != 0.0 && !(1e-5..1e16).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// A file read and compiled: the one run configuration every command takes (its
/// scenario, validated as it compiled, is [`Compiled::scenario`]).
pub struct Loaded {
    /// The file's text.
    pub source: String,
    /// The compiled file: the scenario, spans, symbolic derivatives, warnings.
    pub compiled: Compiled,
}

/// Reads and compiles a `.formation` file.
pub fn load(path: &Path) -> Result<Loaded, ConfigError> {
    let read_err = |source| ConfigError::Read { path: path.to_path_buf(), source };
    let meta = std::fs::metadata(path).map_err(read_err)?;
    if meta.len() > MAX_FILE_BYTES {
        return Err(ConfigError::TooLarge {
            path: path.to_path_buf(),
            size: meta.len(),
            max: MAX_FILE_BYTES,
        });
    }
    let bytes = std::fs::read(path).map_err(read_err)?;
    let source = String::from_utf8(bytes).map_err(|e| {
        let bad = e.utf8_error().valid_up_to();
        let before = &e.as_bytes()[..bad];
        let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
        let column = bad - before.iter().rposition(|&b| b == b'\n').map_or(0, |p| p + 1) + 1;
        ConfigError::NotUtf8 { path: path.to_path_buf(), line, column }
    })?;
    load_source(&path.display().to_string(), source)
}

/// Compiles the text of a `.formation` file named `name` (the name diagnostics show).
pub fn load_source(name: &str, source: String) -> Result<Loaded, ConfigError> {
    // A UTF-8 byte-order mark is not part of the text (spans and columns start after it).
    let source = match source.strip_prefix('\u{feff}') {
        Some(rest) => rest.to_string(),
        None => source,
    };
    let compiled = formation_dsl::compile(name, &source).map_err(|d| ConfigError::Compile(Box::new(d)))?;
    Ok(Loaded { source, compiled })
}

/// Command-line overrides of `simulate { ... }`.
#[derive(Clone, Copy, Debug, Default)]
pub struct SimulationOverrides {
    /// `--t-end`.
    pub t_end: Option<f64>,
    /// `--output-step`.
    pub output_step: Option<f64>,
    /// `--rtol`.
    pub rtol: Option<f64>,
    /// `--atol`.
    pub atol: Option<f64>,
}

impl SimulationOverrides {
    /// `scenario` with the overrides applied, validated again.
    pub fn apply_to(&self, scenario: &Scenario) -> Result<Scenario, ConfigError> {
        let settings = self.apply(*scenario.simulation())?;
        if settings == *scenario.simulation() {
            return Ok(scenario.clone());
        }
        Ok(scenario.modify(|spec| spec.simulation = settings)?)
    }

    /// The file's settings with the overrides applied; every override must be positive and
    /// finite, `--rtol` in `[1e-14, 1)`, and `--t-end`/`--output-step` must ask for at
    /// most [`MAX_OUTPUT_SAMPLES`] samples (the file's own settings are checked by the
    /// language, at the setting).
    pub fn apply(&self, mut s: SimulationSettings) -> Result<SimulationSettings, ConfigError> {
        let fields: [(&'static str, Option<f64>, &mut f64); 4] = [
            ("t-end", self.t_end, &mut s.t_end),
            ("output-step", self.output_step, &mut s.output_step),
            ("rtol", self.rtol, &mut s.rtol),
            ("atol", self.atol, &mut s.atol),
        ];
        for (name, value, slot) in fields {
            if let Some(v) = value {
                if !(v.is_finite() && v > 0.0) {
                    return Err(ConfigError::BadOverride { name, expected: "positive and finite", value: v });
                }
                *slot = v;
            }
        }
        if let Some(v) = self.rtol {
            if !(MIN_RELATIVE_TOLERANCE..1.0).contains(&v) {
                return Err(ConfigError::BadOverride {
                    name: "rtol",
                    expected: "in [1e-14, 1) (an error estimate is rounded to about 1e-15 of the state)",
                    value: v,
                });
            }
        }
        let count = output_count(s.t_end, s.output_step);
        if count > MAX_OUTPUT_SAMPLES as f64 && (self.t_end.is_some() || self.output_step.is_some()) {
            let flags = match (self.t_end, self.output_step) {
                (Some(_), Some(_)) => "--t-end and --output-step",
                (Some(_), None) => "--t-end",
                _ => "--output-step",
            };
            return Err(ConfigError::TooManySamples {
                flags: flags.into(),
                t_end: s.t_end,
                step: s.output_step,
                count,
                cap: MAX_OUTPUT_SAMPLES,
            });
        }
        Ok(s)
    }
}
