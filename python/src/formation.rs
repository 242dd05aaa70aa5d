//! `Formation`: a compiled `.formation` file (its validated scenario), and what can be
//! done with it — simulate, verify, tune, modified copies, sweeps — each the same
//! computation as the `formation` program's subcommand of that name.

use std::path::PathBuf;

use formation_cli::config::{self, SimulationOverrides};
use formation_cli::output::{Distances, Summary};
use formation_core::parallel::{parallel_map, thread_count};
use formation_core::scenario::RunOptions;
use formation_core::sweep::{run_point, Point, Setting, Sweep, SweepPlan, NAMES};
use formation_core::{Cancel, Method, RunControl, Scenario};
use formation_verify::{Control, VerifyOptions};
use pyo3::exceptions::{PyKeyboardInterrupt, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyList};

use crate::detach;
use crate::errors;
use crate::trajectory::{Column, Rows};

/// A compiled `.formation` file: its text and name, the settings changed since
/// (`with_settings`), and the validated scenario they give.
#[pyclass(frozen, module = "formation._formation", name = "Formation")]
pub struct Formation {
    name: String,
    source: String,
    settings: Vec<(String, f64)>,
    scenario: Scenario,
    warnings: Vec<String>,
}

/// Reads and compiles a `.formation` file.
#[pyfunction]
pub fn load(py: Python<'_>, path: PathBuf) -> PyResult<Formation> {
    let name = path.display().to_string();
    let loaded = config::load(&path).map_err(|e| errors::config_error(py, &e))?;
    Formation::compiled(name, loaded)
}

/// Compiles the text of a `.formation` file; `name` is the file name diagnostics
/// and reports show.
#[pyfunction]
#[pyo3(signature = (text, name = "<string>".to_string(), settings = Vec::new()))]
pub fn loads(
    py: Python<'_>,
    text: String,
    name: String,
    settings: Vec<(String, f64)>,
) -> PyResult<Formation> {
    if text.len() as u64 > config::MAX_FILE_BYTES {
        return Err(PyValueError::new_err(format!(
            "the text is {} bytes; the largest accepted .formation file is {} bytes",
            text.len(),
            config::MAX_FILE_BYTES
        )));
    }
    let loaded = config::load_source(&name, text).map_err(|e| errors::config_error(py, &e))?;
    let f = Formation::compiled(name, loaded)?;
    if settings.is_empty() {
        Ok(f)
    } else {
        f.modified(&settings)
    }
}

/// The setting called `name`, or a `ValueError` listing the names.
fn setting(name: &str) -> PyResult<Setting> {
    NAMES.iter().find(|(n, _)| *n == name).map(|(_, s)| *s).ok_or_else(|| {
        let known: Vec<&str> = NAMES.iter().map(|(n, _)| *n).collect();
        PyValueError::new_err(format!("cannot set `{name}`; settings that can be set: {}", known.join(", ")))
    })
}

impl Formation {
    fn compiled(name: String, loaded: config::Loaded) -> PyResult<Formation> {
        let warnings = formation_cli::diagnostics::warnings(&loaded.compiled);
        Ok(Formation {
            name,
            source: loaded.source,
            settings: Vec::new(),
            scenario: loaded.compiled.into_scenario(),
            warnings,
        })
    }

    /// A copy with `changes` applied in order, validated again.
    fn modified(&self, changes: &[(String, f64)]) -> PyResult<Formation> {
        let mut spec = self.scenario.spec().clone();
        for (name, value) in changes {
            setting(name)?
                .apply(&mut spec, *value)
                .map_err(|why| PyValueError::new_err(format!("{name}={value}: {why}")))?;
        }
        let scenario = Scenario::new(spec).map_err(|e| PyValueError::new_err(e.to_string()))?;
        let mut settings = self.settings.clone();
        settings.extend(changes.iter().cloned());
        Ok(Formation {
            name: self.name.clone(),
            source: self.source.clone(),
            settings,
            scenario,
            warnings: self.warnings.clone(),
        })
    }

    fn robot_names(&self) -> Vec<String> {
        self.scenario.formation().robots.iter().map(|r| r.name.clone()).collect()
    }

    fn verify_options(
        &self,
        samples: Option<u64>,
        seed: Option<u64>,
        only: Option<Vec<String>>,
        margins: bool,
    ) -> PyResult<VerifyOptions> {
        use formation_core::resolution::MAX_VERIFY_SAMPLES;
        if let Some(n) = samples.filter(|&n| n > MAX_VERIFY_SAMPLES) {
            let e = config::ConfigError::TooManyCases { samples: n, cap: MAX_VERIFY_SAMPLES };
            return Err(PyValueError::new_err(e.to_string().replace("--samples", "samples")));
        }
        if let Some(ids) = &only {
            for id in ids {
                id.parse::<formation_verify::ClaimId>().map_err(|e| PyValueError::new_err(e.to_string()))?;
            }
        }
        Ok(VerifyOptions { file: self.name.clone(), samples, seed, only, margins })
    }
}

/// The outcome of one verify: the JSON document, the readable report and the verdict.
struct Verified {
    json: String,
    text: String,
    passed: bool,
    verdict: &'static str,
    exit_status: u8,
}

fn verify_scenario(
    scenario: &Scenario,
    options: &VerifyOptions,
    cancel: &Cancel,
) -> Result<Verified, formation_verify::VerifyError> {
    let control = Control::new().with_cancel(cancel.clone());
    let report = formation_cli::commands::verify::report(scenario, options, control)?;
    let status = formation_cli::exit::of_report(&report);
    let style = formation_verify::render::Style {
        color: false,
        width: formation_cli::terminal::width(),
        exit_status: Some(status),
    };
    Ok(Verified {
        json: report.to_json(),
        text: report.render(&style),
        passed: status == formation_cli::exit::OK,
        verdict: match report.verdict() {
            formation_verify::Verdict::Passed => "passed",
            formation_verify::Verdict::Failed => "failed",
            _ => "numerical_failure",
        },
        exit_status: status,
    })
}

fn verified_dict<'py>(py: Python<'py>, v: &Verified) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("json", &v.json)?;
    d.set_item("text", &v.text)?;
    d.set_item("passed", v.passed)?;
    d.set_item("verdict", v.verdict)?;
    d.set_item("exit_status", v.exit_status)?;
    Ok(d)
}

/// The error for work stopped by its cancellation flag without a Python signal.
fn cancelled(what: impl std::fmt::Display) -> PyErr {
    PyKeyboardInterrupt::new_err(what.to_string())
}

#[pymethods]
impl Formation {
    /// The file name given to `load` (or the `name` given to `loads`).
    #[getter]
    fn name(&self) -> &str {
        &self.name
    }

    /// The file's text.
    #[getter]
    fn source(&self) -> &str {
        &self.source
    }

    /// The settings changed by `with_settings`, in order: `[(name, value), ...]`.
    #[getter]
    fn settings(&self) -> Vec<(String, f64)> {
        self.settings.clone()
    }

    /// The name of the formation (`formation NAME { ... }`).
    #[getter]
    fn formation_name(&self) -> &str {
        &self.scenario.formation().name
    }

    /// The robots' names, in file order.
    #[getter]
    fn robots(&self) -> Vec<String> {
        self.robot_names()
    }

    /// Does the file model the robots' dynamics (`dynamics { ... }`)?
    #[getter]
    fn dynamic(&self) -> bool {
        self.scenario.dynamics().is_some()
    }

    /// The file's warnings, rendered as the program prints them.
    #[getter]
    fn warnings(&self) -> Vec<String> {
        self.warnings.clone()
    }

    /// The simulation settings in force: `t_end, output_step, rtol, atol, method`.
    #[getter]
    fn simulation<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = self.scenario.simulation();
        let d = PyDict::new(py);
        d.set_item("t_end", s.t_end)?;
        d.set_item("output_step", s.output_step)?;
        d.set_item("rtol", s.rtol)?;
        d.set_item("atol", s.atol)?;
        d.set_item("method", s.method.as_str())?;
        Ok(d)
    }

    /// A copy with `settings` (`[(name, value), ...]`, names as `--sweep`'s) applied
    /// in order, validated again.
    fn with_settings(&self, settings: Vec<(String, f64)>) -> PyResult<Formation> {
        self.modified(&settings)
    }

    /// Simulates the closed loop; returns the columns of the CSV layout (`long` or
    /// wide), their units, and the run summary (JSON text and readable lines).
    #[pyo3(signature = (t_end=None, output_step=None, rtol=None, atol=None, method=None, long=true))]
    #[allow(clippy::too_many_arguments)]
    fn simulate<'py>(
        &self,
        py: Python<'py>,
        t_end: Option<f64>,
        output_step: Option<f64>,
        rtol: Option<f64>,
        atol: Option<f64>,
        method: Option<&str>,
        long: bool,
    ) -> PyResult<Bound<'py, PyDict>> {
        let overrides = SimulationOverrides { t_end, output_step, rtol, atol };
        let mut scenario = overrides.apply_to(&self.scenario).map_err(|e| {
            PyValueError::new_err(
                e.to_string()
                    .replace("--t-end", "t_end")
                    .replace("--output-step", "output_step")
                    .replace("--rtol", "rtol")
                    .replace("--atol", "atol"),
            )
        })?;
        if let Some(name) = method {
            let m = match name {
                "auto" => Method::Auto,
                "explicit" => Method::Explicit,
                "implicit" => Method::Implicit,
                other => {
                    return Err(PyValueError::new_err(format!(
                        "method must be `auto`, `explicit` or `implicit`, not `{other}`"
                    )))
                }
            };
            scenario = scenario
                .modify(|spec| spec.simulation.method = m)
                .map_err(|e| PyValueError::new_err(e.to_string()))?;
        }
        let names = self.robot_names();
        let plant = scenario.plant();
        let columns = formation_cli::layout::Columns {
            dynamic: scenario.dynamics().is_some(),
            commanded: plant.saturate,
            safety: scenario.safety().is_some(),
        };
        let radius = scenario.formation().safety_radius;
        let outcome = detach::run(py, |cancel| {
            let mut rows = Rows::new(columns);
            let mut distances = Distances::new(names.len(), radius);
            let control = RunControl::new().with_cancel(cancel.clone());
            let run = scenario.simulate_with(&RunOptions::default(), control, |s| {
                distances.record(s);
                rows.push(s);
                Ok(())
            })?;
            let summary = Summary::new(&names, &run, &distances);
            let json = serde_json::to_string(&summary).unwrap_or_default();
            let text = summary.render();
            let table = if long { rows.long(&names) } else { rows.wide(&names) };
            Ok::<_, formation_core::simulate::SimulationError>((table, json, text))
        })?;
        let (table, summary, text) = outcome.map_err(|e| match e {
            formation_core::simulate::SimulationError::Cancelled { .. } => cancelled(&e),
            e => errors::simulation_error(&e),
        })?;
        let out = PyDict::new(py);
        out.set_item("names", &table.names)?;
        out.set_item("units", &table.units)?;
        let list = PyList::empty(py);
        for c in &table.columns {
            match c {
                Column::Float(v) => {
                    let bytes: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
                    list.append(PyBytes::new(py, &bytes))?;
                }
                Column::Names(v) => list.append(v)?,
            }
        }
        out.set_item("columns", list)?;
        out.set_item("summary", summary)?;
        out.set_item("summary_text", text)?;
        out.set_item("robots", &names)?;
        Ok(out)
    }

    /// Checks every claim; returns the JSON document of `verify --json`, the readable
    /// report, and the verdict.
    #[pyo3(signature = (samples=None, seed=None, only=None, margins=false))]
    fn verify<'py>(
        &self,
        py: Python<'py>,
        samples: Option<u64>,
        seed: Option<u64>,
        only: Option<Vec<String>>,
        margins: bool,
    ) -> PyResult<Bound<'py, PyDict>> {
        let options = self.verify_options(samples, seed, only, margins)?;
        let v = detach::run(py, |cancel| verify_scenario(&self.scenario, &options, cancel))?;
        let v = v.map_err(|e| match e {
            e @ formation_verify::VerifyError::Cancelled { .. } => cancelled(e),
            e => errors::verify_error(&e),
        })?;
        verified_dict(py, &v)
    }

    /// Chooses the gains (certificates G and U; S on a sampled file); returns the JSON of `tune --json` and
    /// the `.formation` fragment `tune` prints.
    fn tune<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let outcome = detach::run(py, |cancel| {
            formation_verify::tune_with(&self.scenario, Control::new().with_cancel(cancel.clone()))
        })?;
        let outcome = outcome.map_err(|e| match e {
            e @ formation_verify::TuneError::Cancelled { .. } => cancelled(e),
            e => errors::tune_error(&e),
        })?;
        let gamma = self.scenario.formation().robots.first().map_or(1.0, |r| r.gains.gamma);
        let d = PyDict::new(py);
        d.set_item("json", serde_json::to_string_pretty(&outcome.to_json()).unwrap_or_default())?;
        d.set_item("fragment", outcome.fragment(gamma))?;
        Ok(d)
    }

    fn __repr__(&self) -> String {
        format!(
            "Formation({:?}, formation={:?}, robots={}{})",
            self.name,
            self.scenario.formation().name,
            self.scenario.formation().robots.len(),
            if self.settings.is_empty() {
                String::new()
            } else {
                let s: Vec<String> = self.settings.iter().map(|(n, v)| format!("{n}={v}")).collect();
                format!(", settings=[{}]", s.join(", "))
            }
        )
    }
}

/// The sweeps of `grid` (`[(name, values), ...]`) over `formation`.
fn sweeps(grid: &[(String, Vec<f64>)]) -> PyResult<Vec<Sweep>> {
    grid.iter()
        .map(|(name, values)| {
            Ok(Sweep { setting: setting(name)?, name: name.clone(), values: values.clone() })
        })
        .collect()
}

/// Parses `NAME=start:stop:step` or `NAME=a,b,c` as `--sweep` does: `(name, values)`.
#[pyfunction]
pub fn parse_sweep(text: &str) -> PyResult<(String, Vec<f64>)> {
    let sweep: Sweep = text.parse().map_err(|e: String| PyValueError::new_err(e))?;
    Ok((sweep.name, sweep.values))
}

/// Checks every point of the grid (`[(name, values), ...]`, the product in the order
/// given, the last name varying fastest) and returns the points' values in grid
/// order; an invalid point is a `ValueError` naming it, before anything runs.
#[pyfunction]
pub fn sweep_plan(
    py: Python<'_>,
    formation: &Formation,
    grid: Vec<(String, Vec<f64>)>,
) -> PyResult<Vec<Vec<f64>>> {
    let sweeps = sweeps(&grid)?;
    let plan = detach::run(py, |_| SweepPlan::new(&formation.scenario, &sweeps))?
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok(plan.points().iter().map(|(v, _)| v.clone()).collect())
}

/// Runs sweep points: each point sets `names` to its values (in order) on
/// `formation`, and runs as `simulate --sweep` does; `threads` (default: all cores,
/// or `FORMATION_THREADS`) run points side by side. Returns the points as JSON (the
/// `points` of `simulate --sweep --format json`), in the order given.
#[pyfunction]
#[pyo3(signature = (formation, names, points, converged_below=formation_core::sweep::CONVERGED, threads=None))]
pub fn run_points(
    py: Python<'_>,
    formation: &Formation,
    names: Vec<String>,
    points: Vec<Vec<f64>>,
    converged_below: f64,
    threads: Option<usize>,
) -> PyResult<String> {
    if !(converged_below.is_finite() && converged_below > 0.0) {
        return Err(PyValueError::new_err(format!(
            "converged_below must be positive and finite, got {converged_below}"
        )));
    }
    let settings: Vec<Setting> = names.iter().map(|n| setting(n)).collect::<PyResult<_>>()?;
    if let Some(p) = points.iter().find(|p| p.len() != names.len()) {
        return Err(PyValueError::new_err(format!(
            "a point has {} values for {} settings",
            p.len(),
            names.len()
        )));
    }
    // Every point validated before any runs.
    let scenarios = detach::run(py, |_| {
        points
            .iter()
            .map(|values| {
                let mut spec = formation.scenario.spec().clone();
                for ((s, name), &x) in settings.iter().zip(&names).zip(values) {
                    s.apply(&mut spec, x).map_err(|why| format!("{name}={x}: {why}"))?;
                }
                let label: Vec<String> = names.iter().zip(values).map(|(n, v)| format!("{n}={v}")).collect();
                Scenario::new(spec).map_err(|e| format!("{}: {e}", label.join(" ")))
            })
            .collect::<Result<Vec<Scenario>, String>>()
    })?
    .map_err(PyValueError::new_err)?;
    let threads = threads.unwrap_or_else(|| thread_count(points.len())).max(1);
    let results = detach::run(py, |cancel| {
        parallel_map(
            points.len(),
            threads,
            || (),
            |_, k| run_point(points[k].clone(), &scenarios[k], converged_below, Some(cancel)),
        )
        .into_iter()
        .collect::<Result<Vec<Point>, _>>()
    })?;
    let results = results.map_err(cancelled)?;
    serde_json::to_string(&results).map_err(|e| PyValueError::new_err(e.to_string()))
}

/// Verifies each formation (on `threads` threads, default all cores); returns per
/// formation a dict: `json`, `text`, `passed`, `verdict`, `exit_status`, or `error`
/// and `kind` (`input` or `numerical`) when verify could not run on it.
#[pyfunction]
#[pyo3(signature = (formations, samples=None, seed=None, only=None, threads=None))]
pub fn verify_many<'py>(
    py: Python<'py>,
    formations: Vec<PyRef<'py, Formation>>,
    samples: Option<u64>,
    seed: Option<u64>,
    only: Option<Vec<String>>,
    threads: Option<usize>,
) -> PyResult<Bound<'py, PyList>> {
    let jobs: Vec<(Scenario, VerifyOptions)> = formations
        .iter()
        .map(|f| Ok((f.scenario.clone(), f.verify_options(samples, seed, only.clone(), false)?)))
        .collect::<PyResult<_>>()?;
    let threads = threads.unwrap_or_else(|| thread_count(jobs.len())).max(1);
    let results = detach::run(py, |cancel| {
        parallel_map(jobs.len(), threads, || (), |_, k| verify_scenario(&jobs[k].0, &jobs[k].1, cancel))
    })?;
    let out = PyList::empty(py);
    for r in results {
        match r {
            Ok(v) => out.append(verified_dict(py, &v)?)?,
            Err(e @ formation_verify::VerifyError::Cancelled { .. }) => return Err(cancelled(e)),
            Err(e) => {
                let d = PyDict::new(py);
                let numerical = formation_cli::exit::of_verify_error(&e) == formation_cli::exit::NUMERICAL;
                d.set_item("error", e.to_string())?;
                d.set_item("kind", if numerical { "numerical" } else { "input" })?;
                out.append(d)?;
            }
        }
    }
    Ok(out)
}
