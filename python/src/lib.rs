//! `formation._formation`: the Rust half of the Python package `formation`.
//!
//! Every function here is a thin call into the program's own library
//! (`formation_cli`) and the toolkit's crates, so that Python gets the same
//! trajectories, reports and diagnostics as the `formation` program. The Python half
//! (`python/formation/`) turns the results into DataFrames and runs campaigns on Dask.
//!
//! Long work runs on a worker thread with the GIL released, while the calling thread
//! waits in slices of at most `detach::SLICE` and checks for signals: a Ctrl-C sets
//! the work's cancellation flag (`detach::run`).

#![warn(missing_docs)]

mod detach;
mod errors;
mod formation;
mod trajectory;

use pyo3::prelude::*;

/// The module `formation._formation`.
#[pymodule]
fn _formation(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add_class::<formation::Formation>()?;
    m.add_function(wrap_pyfunction!(formation::load, m)?)?;
    m.add_function(wrap_pyfunction!(formation::loads, m)?)?;
    m.add_function(wrap_pyfunction!(formation::parse_sweep, m)?)?;
    m.add_function(wrap_pyfunction!(formation::sweep_plan, m)?)?;
    m.add_function(wrap_pyfunction!(formation::run_points, m)?)?;
    m.add_function(wrap_pyfunction!(formation::verify_many, m)?)?;
    m.add("FormationError", py.get_type::<errors::FormationError>())?;
    m.add("NumericalFailure", py.get_type::<errors::NumericalFailure>())?;
    m.add("SETTINGS", formation_core::sweep::NAMES.iter().map(|(n, _)| *n).collect::<Vec<_>>())?;
    m.add("CLAIMS", formation_verify::CLAIMS.iter().map(|c| c.id.to_string()).collect::<Vec<_>>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
