//! The Python exceptions and the mapping of the toolkit's errors onto them: language
//! and file errors are `FormationError` (with the diagnostic's position), bad
//! arguments `ValueError`, numerical failures `NumericalFailure` (the program's exit
//! status 3).

use formation_cli::config::ConfigError;
use pyo3::exceptions::{PyException, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyList;
use serde_json::Value;

pyo3::create_exception!(
    formation,
    FormationError,
    PyException,
    "A .formation file that cannot be read or compiled. `str()` is the diagnostic the \
     `formation` program prints; `line`, `column`, `end_line`, `end_column`, `code`, \
     `message`, `help` and `file` are those of the first error, `errors` has every \
     error as a dict."
);
pyo3::create_exception!(
    formation,
    NumericalFailure,
    PyRuntimeError,
    "The computation failed numerically (the `formation` program's exit status 3)."
);

/// The Python exception for a file that cannot be loaded.
pub fn config_error(py: Python<'_>, e: &ConfigError) -> PyErr {
    match e {
        ConfigError::Compile(_) | ConfigError::NotUtf8 { .. } | ConfigError::TooLarge { .. } => {
            let (text, objects) = formation_cli::diagnostics::config_error(e);
            let err = formation_error(py, text, &objects);
            if let ConfigError::NotUtf8 { path, line, column } = e {
                // The program's message has the place; the attributes have it too.
                let value = err.value(py);
                let _ = value.setattr("line", *line);
                let _ = value.setattr("column", *column);
                let _ = value.setattr("file", path.display().to_string());
                let _ = value.setattr("code", "formation::not_utf8");
            }
            err
        }
        ConfigError::Read { source, .. } => {
            // FileNotFoundError, PermissionError, …: the OSError subclass of the errno,
            // with the program's message.
            let err = PyErr::from(std::io::Error::new(source.kind(), e.to_string()));
            if let Some(code) = source.raw_os_error() {
                let _ = err.value(py).setattr("errno", code);
            }
            err
        }
        ConfigError::BadOverride { .. }
        | ConfigError::TooManySamples { .. }
        | ConfigError::TooManyCases { .. }
        | ConfigError::Invalid(_) => PyValueError::new_err(e.to_string()),
    }
}

/// A `FormationError` with `text` as its message and the first object's fields as
/// attributes (every object in `errors`).
fn formation_error(py: Python<'_>, text: String, objects: &[Value]) -> PyErr {
    let err = FormationError::new_err(text.trim_end().to_string());
    let value = err.value(py);
    let first = objects.first().cloned().unwrap_or(Value::Null);
    for key in ["file", "line", "column", "end_line", "end_column", "code", "message", "help"] {
        let _ = value.setattr(key, json_to_py(py, first.get(key).unwrap_or(&Value::Null)));
    }
    let all: Vec<Py<PyAny>> = objects.iter().map(|o| json_to_py(py, o)).collect();
    if let Ok(list) = PyList::new(py, all) {
        let _ = value.setattr("errors", list);
    }
    err
}

/// A JSON value as the Python value `json.loads` would give.
pub fn json_to_py(py: Python<'_>, v: &Value) -> Py<PyAny> {
    let text = v.to_string();
    py.import("json")
        .and_then(|json| json.call_method1("loads", (text,)))
        .map(Bound::unbind)
        .unwrap_or_else(|_| py.None())
}

/// A run that could not start or failed: a numerical failure, or bad input.
pub fn simulation_error(e: &formation_core::simulate::SimulationError) -> PyErr {
    use formation_core::simulate::SimulationError;
    use formation_core::CoreError;
    match e {
        SimulationError::Core(CoreError::Numerical(n)) => {
            NumericalFailure::new_err(format!("numerical failure: {n}"))
        }
        other => PyValueError::new_err(other.to_string()),
    }
}

/// A verify error by the program's exit status for it: 3 numerical, else bad input.
pub fn verify_error(e: &formation_verify::VerifyError) -> PyErr {
    if formation_cli::exit::of_verify_error(e) == formation_cli::exit::NUMERICAL {
        NumericalFailure::new_err(e.to_string())
    } else {
        PyValueError::new_err(e.to_string())
    }
}

/// A tune error by the program's exit status for it.
pub fn tune_error(e: &formation_verify::TuneError) -> PyErr {
    if formation_cli::exit::of_tune_error(e) == formation_cli::exit::NUMERICAL {
        NumericalFailure::new_err(e.to_string())
    } else {
        PyValueError::new_err(e.to_string())
    }
}
