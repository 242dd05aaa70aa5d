//! The sweep engine: a scenario run once per value of a numeric setting — several
//! sweeps once per point of their grid — reporting for each whether the formation
//! converged (every |x_e|, |y_e|, |θ_e| below the tolerance, default [`CONVERGED`],
//! over the last 10 % of the run) and the final errors. `formation simulate
//! --sweep NAME=start:stop:step` (or `NAME=a,b,c`) and any binding call it.
//!
//! Every point is a validated [`Scenario`]: all are built (and refused with the
//! point named) before any runs. Points run on [`crate::parallel`] threads, and the
//! results do not depend on the thread count.

use std::str::FromStr;

use serde::Serialize;

use crate::cancel::{Cancel, Cancelled, RunControl};
use crate::parallel::{parallel_map, thread_count};
use crate::scenario::ranges::check;
use crate::scenario::{RunOptions, Scenario, ScenarioSpec, ValidationError};
use crate::simulate::{Sample, SimulationError};

/// The default error bound of "converged" (`--converged-below`).
pub const CONVERGED: f64 = 0.05;

/// Settings a sweep can vary.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum Setting {
    /// `simulate { delay }` (s).
    Delay,
    /// `simulate { sample_period }` (s).
    SamplePeriod,
    /// `k1` of every robot.
    K1,
    /// `k2` of every robot.
    K2,
    /// `gamma` of every robot.
    Gamma,
    /// `sync { eps_omega }`.
    EpsOmega,
    /// `sync { kappa1 }`.
    Kappa1,
    /// `sync { kappa2 }`.
    Kappa2,
    /// `sync { kappa3 }`.
    Kappa3,
    /// `limits { v_max }` of every robot.
    VMax,
    /// `limits { omega_max }` of every robot.
    OmegaMax,
    /// `limits { tau_max }` of every robot.
    TauMax,
    /// `simulate { t_end }`.
    TEnd,
    /// `simulate { seed }`: the seed of the measurement noise.
    Seed,
}

/// Every setting a sweep can vary, by name.
pub const NAMES: [(&str, Setting); 14] = [
    ("delay", Setting::Delay),
    ("sample_period", Setting::SamplePeriod),
    ("k1", Setting::K1),
    ("k2", Setting::K2),
    ("gamma", Setting::Gamma),
    ("eps_omega", Setting::EpsOmega),
    ("kappa1", Setting::Kappa1),
    ("kappa2", Setting::Kappa2),
    ("kappa3", Setting::Kappa3),
    ("v_max", Setting::VMax),
    ("omega_max", Setting::OmegaMax),
    ("tau_max", Setting::TauMax),
    ("t_end", Setting::TEnd),
    ("seed", Setting::Seed),
];

/// A parsed `--sweep NAME=start:stop:step` or `--sweep NAME=a,b,c`.
#[derive(Clone, Debug, PartialEq)]
pub struct Sweep {
    /// What varies.
    pub setting: Setting,
    /// Its name as given.
    pub name: String,
    /// The values: `start, start + step, …` up to `stop` (inclusive within rounding),
    /// or the list as given.
    pub values: Vec<f64>,
}

/// The most points one sweep may have.
pub const MAX_POINTS: usize = 10_000;

impl FromStr for Sweep {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (name, range) =
            s.split_once('=').ok_or_else(|| format!("expected NAME=start:stop:step, got `{s}`"))?;
        let setting = NAMES.iter().find(|(n, _)| *n == name).map(|(_, k)| *k).ok_or_else(|| {
            let known: Vec<&str> = NAMES.iter().map(|(n, _)| *n).collect();
            format!("cannot sweep `{name}`; settings that can be swept: {}", known.join(", "))
        })?;
        let num = |t: &str| {
            t.trim()
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| format!("`{t}` is not a finite number"))
        };
        if !range.contains(':') {
            let values = range.split(',').map(num).collect::<Result<Vec<f64>, String>>()?;
            if values.len() > MAX_POINTS {
                return Err(format!("{} points; a sweep may have at most {MAX_POINTS}", values.len()));
            }
            return Ok(Sweep { setting, name: name.to_string(), values });
        }
        let parts: Vec<&str> = range.split(':').collect();
        let [start, stop, step] = parts[..] else {
            return Err(format!("expected start:stop:step or a list a,b,c after `{name}=`, got `{range}`"));
        };
        let (start, stop, step) = (num(start)?, num(stop)?, num(step)?);
        if step <= 0.0 || stop < start {
            return Err(format!("need step > 0 and stop ≥ start, got {start}:{stop}:{step}"));
        }
        // Counted in floating point and compared before any conversion: a tiny step
        // makes the count exceed every integer type (it used to wrap to no points).
        let count = ((stop - start) / step * (1.0 + 1e-12)).floor() + 1.0;
        if count > MAX_POINTS as f64 {
            return Err(format!("{count:.4e} points; a sweep may have at most {MAX_POINTS}"));
        }
        let count = count as usize;
        // Values as the user would write them: no 0.30000000000000004.
        let decimals = |t: &str| t.trim().split_once('.').map_or(0, |(_, f)| f.len());
        let places = decimals(parts[0]).max(decimals(parts[2])).min(15);
        let scientific = [parts[0], parts[2]].iter().any(|t| t.contains(['e', 'E']));
        let values = (0..count)
            .map(|k| {
                let v = start + k as f64 * step;
                // Rounded to the decimals written, except in scientific notation
                // (`1e-9` has no decimals, and rounding it to 0 places gave 0).
                if scientific {
                    v
                } else {
                    format!("{v:.places$}").parse().unwrap_or(v)
                }
            })
            .collect();
        Ok(Sweep { setting, name: name.to_string(), values })
    }
}

/// The points of a grid of sweeps, in command-line order, the first varying slowest;
/// or why the grid is not valid (a setting twice, too many points).
pub fn grid(sweeps: &[Sweep]) -> Result<Vec<Vec<f64>>, String> {
    for (k, s) in sweeps.iter().enumerate() {
        if sweeps[..k].iter().any(|t| t.setting == s.setting) {
            return Err(format!("`{}` is swept twice; give each setting one --sweep", s.name));
        }
    }
    let count =
        sweeps.iter().try_fold(1usize, |n, s| n.checked_mul(s.values.len()).filter(|&n| n <= MAX_POINTS));
    let Some(count) = count else {
        return Err(format!("the grid has more than {MAX_POINTS} points"));
    };
    let mut points = Vec::with_capacity(count);
    for k in 0..count {
        // Mixed radix, the last sweep the fastest digit.
        let mut rest = k;
        let mut point = vec![0.0; sweeps.len()];
        for (slot, s) in point.iter_mut().zip(sweeps).rev() {
            *slot = s.values[rest % s.values.len()];
            rest /= s.values.len();
        }
        points.push(point);
    }
    Ok(points)
}

impl Setting {
    /// The name the language and `--sweep` use.
    pub fn name(self) -> &'static str {
        NAMES.iter().find(|(_, s)| *s == self).map_or("?", |(n, _)| n)
    }

    /// Sets this setting to `value` in `spec` (every robot for per-robot settings),
    /// checked against the table of ranges, or says why it cannot be set.
    pub fn apply(self, spec: &mut ScenarioSpec, value: f64) -> Result<(), String> {
        let name = self.name();
        match self {
            Setting::Delay if spec.sampled.is_none() => {
                return Err("`delay` needs `sample_period` in `simulate { ... }`".into())
            }
            Setting::Seed if spec.sampled.is_none_or(|s| s.noise.is_none()) => return Err(
                "`seed` is the seed of the measurement noise: the file has no `noise` in `simulate { ... }`"
                    .into(),
            ),
            Setting::Seed if value >= 2f64.powi(53) => {
                return Err(format!("seed must be a non-negative integer below 2^53, got {value}"))
            }
            _ => {}
        }
        let value = check(name, name, value).map_err(|e| e.to_string())?;
        let f = &mut spec.formation;
        match self {
            Setting::Delay => spec.sampled.iter_mut().for_each(|s| s.delay = value),
            Setting::SamplePeriod => match &mut spec.sampled {
                Some(s) => s.period = value,
                None => {
                    spec.sampled =
                        Some(crate::plant::SampledControl { period: value, delay: 0.0, noise: None, seed: 0 })
                }
            },
            Setting::K1 => f.robots.iter_mut().for_each(|r| r.gains.k1 = value),
            Setting::K2 => f.robots.iter_mut().for_each(|r| r.gains.k2 = value),
            Setting::Gamma => f.robots.iter_mut().for_each(|r| r.gains.gamma = value),
            Setting::EpsOmega => f.sync.eps_omega = value,
            Setting::Kappa1 => f.sync.kappa1 = value,
            Setting::Kappa2 => f.sync.kappa2 = value,
            Setting::Kappa3 => f.sync.kappa3 = value,
            Setting::VMax => f.robots.iter_mut().for_each(|r| r.limits.v_max = Some(value)),
            Setting::OmegaMax => f.robots.iter_mut().for_each(|r| r.limits.omega_max = Some(value)),
            Setting::TauMax => f.robots.iter_mut().for_each(|r| r.limits.tau_max = Some(value)),
            Setting::TEnd => spec.simulation.t_end = value,
            Setting::Seed => spec.sampled.iter_mut().for_each(|s| s.seed = value as u64),
        }
        Ok(())
    }
}

impl Sweep {
    /// `base` with this setting at `value`, or why it cannot be set.
    pub fn apply(&self, base: &mut ScenarioSpec, value: f64) -> Result<(), String> {
        self.setting.apply(base, value)
    }
}

/// Why a sweep could not run.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SweepError {
    /// The grid is not valid (a setting twice, too many points).
    #[error("{message}")]
    Grid {
        /// Why.
        message: String,
    },
    /// A value that cannot be set (e.g. `delay` without `sample_period`).
    #[error("{name}={value}: {message}")]
    Setting {
        /// The setting.
        name: String,
        /// The value.
        value: f64,
        /// Why.
        message: String,
    },
    /// A point that is not a valid scenario.
    #[error("{point}: {error}")]
    Invalid {
        /// The point, `name=value …`.
        point: String,
        /// Why.
        error: ValidationError,
    },
}

/// A grid of sweeps over a scenario, every point validated.
#[derive(Clone, Debug)]
pub struct SweepPlan {
    sweeps: Vec<Sweep>,
    points: Vec<(Vec<f64>, Scenario)>,
}

impl SweepPlan {
    /// The points of `sweeps`' grid over `base`, each a validated scenario.
    pub fn new(base: &Scenario, sweeps: &[Sweep]) -> Result<SweepPlan, SweepError> {
        let values = grid(sweeps).map_err(|message| SweepError::Grid { message })?;
        let mut points = Vec::with_capacity(values.len());
        for v in values {
            let mut spec = base.spec().clone();
            for (s, &x) in sweeps.iter().zip(&v) {
                s.apply(&mut spec, x).map_err(|message| SweepError::Setting {
                    name: s.name.clone(),
                    value: x,
                    message,
                })?;
            }
            let scenario = Scenario::new(spec)
                .map_err(|error| SweepError::Invalid { point: label(sweeps, &v), error })?;
            points.push((v, scenario));
        }
        Ok(SweepPlan { sweeps: sweeps.to_vec(), points })
    }

    /// The points: values (sweep order) and scenarios.
    pub fn points(&self) -> &[(Vec<f64>, Scenario)] {
        &self.points
    }

    /// `name=value …` of a point's values.
    pub fn label(&self, values: &[f64]) -> String {
        label(&self.sweeps, values)
    }

    /// Runs every point (on [`thread_count`] threads), calling `on_point` after each
    /// that finished (from the worker threads). A set `cancel` stops every run at
    /// its next integration step, points not yet begun do not start, and the sweep
    /// returns [`Cancelled`] (no partial result: a point cut short would read as "did
    /// not converge").
    pub fn run(
        &self,
        converged_below: f64,
        on_point: &(dyn Fn() + Sync),
        cancel: Option<&Cancel>,
    ) -> Result<SweepResult, Cancelled> {
        let n = self.points.len();
        let points = parallel_map(
            n,
            thread_count(n),
            || (),
            |_, k| {
                let (values, scenario) = &self.points[k];
                let point = run_point(values.clone(), scenario, converged_below, cancel);
                if point.is_ok() {
                    on_point();
                }
                point
            },
        );
        let points = points.into_iter().collect::<Result<Vec<Point>, Cancelled>>()?;
        let one_dimensional = self.sweeps.len() == 1;
        Ok(SweepResult {
            largest_converging: largest_converging(&points).filter(|_| one_dimensional),
            converged_is_interval: one_dimensional.then(|| converged_is_interval(&points)),
            converged_points: points.iter().filter(|p| p.converged).count(),
            points,
        })
    }
}

fn label(sweeps: &[Sweep], values: &[f64]) -> String {
    sweeps.iter().zip(values).map(|(s, v)| format!("{}={v}", s.name)).collect::<Vec<_>>().join(" ")
}

/// The results of a sweep.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SweepResult {
    /// One per grid point, in grid order.
    pub points: Vec<Point>,
    /// How many converged.
    pub converged_points: usize,
    /// One-dimensional sweeps: the largest value up to which every point converged.
    pub largest_converging: Option<f64>,
    /// One-dimensional sweeps: is the converged set an interval of the values?
    pub converged_is_interval: Option<bool>,
}

/// Whether (21) `ε_ω < inf ω₀ (1 − κ1)(1 − κ3)` is proved on `scenario` with the
/// certified bracket of inf ω₀ (`Some(true)`), surely violated (`Some(false)`: even
/// the upper end of the bracket fails), or undecided (`None`).
pub fn gain_condition(scenario: &Scenario) -> Option<bool> {
    let sync = &scenario.formation().sync;
    let inf = scenario.omega0_bounds().inf;
    if sync.forward_margin(inf.lower) > 0.0 {
        Some(true)
    } else if sync.forward_margin(inf.upper) <= 0.0 {
        Some(false)
    } else {
        None
    }
}

/// Simulates one point of a sweep (`Err` if `cancel` stopped it).
pub fn run_point(
    values: Vec<f64>,
    scenario: &Scenario,
    converged_below: f64,
    cancel: Option<&Cancel>,
) -> Result<Point, Cancelled> {
    let mut tail = Tail::new(scenario.simulation().t_end);
    let eq21 = gain_condition(scenario) == Some(true);
    let mut control = RunControl::new();
    if let Some(c) = cancel {
        if c.is_cancelled() {
            return Err(Cancelled { t: 0.0 });
        }
        control = control.with_cancel(c.clone());
    }
    let result = scenario.simulate_with(&RunOptions::default(), control, |s| {
        tail.record(s);
        Ok(())
    });
    Ok(match result {
        Ok(run) => {
            let converged = tail.max < converged_below;
            Point {
                values,
                converged,
                reason: if converged { Reason::Converged } else { Reason::AboveTolerance },
                eq21,
                tail_error: tail.max,
                final_errors: scenario
                    .formation()
                    .robots
                    .iter()
                    .zip(&run.stats.last.robots)
                    .map(|(n, r)| FinalError { robot: n.name.clone(), xe: r.xe, ye: r.ye, thetae: r.thetae })
                    .collect(),
                failure: None,
            }
        }
        Err(SimulationError::Cancelled { t }) => return Err(Cancelled { t }),
        Err(e) => Point {
            values,
            converged: false,
            reason: Reason::NumericalFailure,
            eq21,
            tail_error: f64::INFINITY,
            final_errors: Vec::new(),
            failure: Some(e.to_string()),
        },
    })
}

/// Why a point did or did not converge.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum Reason {
    /// Every error stayed below the tolerance over the last 10 % of the run.
    Converged,
    /// Some error was at or above the tolerance over the last 10 % of the run.
    AboveTolerance,
    /// The run stopped on a numerical failure (`failure` says which).
    NumericalFailure,
}

impl Reason {
    /// The name in CSV and JSON.
    pub fn as_str(self) -> &'static str {
        match self {
            Reason::Converged => "converged",
            Reason::AboveTolerance => "above_tolerance",
            Reason::NumericalFailure => "numerical_failure",
        }
    }
}

/// One robot's errors at t_end.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FinalError {
    /// Robot name.
    pub robot: String,
    /// x_e (m).
    pub xe: f64,
    /// y_e (m).
    pub ye: f64,
    /// θ_e (rad).
    pub thetae: f64,
}

/// One point of a sweep.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Point {
    /// The swept settings' values, in command-line order.
    pub values: Vec<f64>,
    /// Every error below the tolerance over the last 10 % of the run.
    pub converged: bool,
    /// Why (not) converged.
    pub reason: Reason,
    /// Does the gain condition (21) hold at this point (ε_ω < inf ω₀ (1 − κ1)(1 − κ3)
    /// with inf ω₀ sampled over [0, t_end])?
    pub eq21: bool,
    /// The largest |error| over the last 10 % of the run.
    pub tail_error: f64,
    /// Per robot (x_e, y_e, θ_e) at t_end.
    pub final_errors: Vec<FinalError>,
    /// Why the run failed, if it did (a numerical failure counts as not converged).
    pub failure: Option<String>,
}

/// Tracks the tail of a run for [`Point`].
pub struct Tail {
    from: f64,
    /// Largest |error| seen from `from` on.
    pub max: f64,
}

impl Tail {
    /// The last 10 % of a run ending at `t_end`.
    pub fn new(t_end: f64) -> Self {
        Tail { from: 0.9 * t_end, max: 0.0 }
    }
    /// Updates with one sample.
    pub fn record(&mut self, s: &Sample) {
        if s.t >= self.from {
            for r in &s.robots {
                self.max = self.max.max(r.xe.abs()).max(r.ye.abs()).max(r.thetae.abs());
            }
        }
    }
}

/// The largest value up to which every point converged (the first values converging,
/// contiguously from the start), if the first one did; for one-dimensional sweeps.
pub fn largest_converging(points: &[Point]) -> Option<f64> {
    points.iter().take_while(|p| p.converged).last().map(|p| p.values[0])
}

/// Is the converged set of a one-dimensional sweep an interval of its values (no
/// converged point after a gap)?
pub fn converged_is_interval(points: &[Point]) -> bool {
    let first = points.iter().position(|p| p.converged);
    let last = points.iter().rposition(|p| p.converged);
    match (first, last) {
        (Some(a), Some(b)) => points[a..=b].iter().all(|p| p.converged),
        _ => true,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_varies_the_first_sweep_slowest() {
        let a: Sweep = "k1=1,2".parse().unwrap();
        let b: Sweep = "k2=0.5:1.5:0.5".parse().unwrap();
        let g = grid(&[a.clone(), b]).unwrap();
        assert_eq!(g.len(), 6);
        assert_eq!(g[0], [1.0, 0.5]);
        assert_eq!(g[1], [1.0, 1.0]);
        assert_eq!(g[3], [2.0, 0.5]);
        assert_eq!(g[5], [2.0, 1.5]);
        assert!(grid(&[a.clone(), a]).unwrap_err().contains("swept twice"));
        let big: Sweep = "k1=1:5000:1".parse().unwrap();
        let two: Sweep = "k2=1,2,3".parse().unwrap();
        assert!(grid(&[big, two]).unwrap_err().contains("more than"));
    }

    fn point(converged: bool) -> Point {
        Point {
            values: vec![0.0],
            converged,
            reason: Reason::Converged,
            eq21: true,
            tail_error: 0.0,
            final_errors: Vec::new(),
            failure: None,
        }
    }

    #[test]
    fn converged_sets_that_are_not_intervals_are_noticed() {
        let p = |c: &[bool]| c.iter().map(|&b| point(b)).collect::<Vec<_>>();
        assert!(converged_is_interval(&p(&[true, true, false, false])));
        assert!(converged_is_interval(&p(&[false, true, true, false])));
        assert!(converged_is_interval(&p(&[false, false])));
        assert!(!converged_is_interval(&p(&[true, false, true])));
    }

    #[test]
    fn parses_ranges_and_rejects_nonsense() {
        let s: Sweep = "delay=0:0.3:0.1".parse().unwrap();
        assert_eq!(s.setting, Setting::Delay);
        assert_eq!(s.values.len(), 4);
        assert!((s.values[3] - 0.3).abs() < 1e-15);
        assert!("delay=0:0.3".parse::<Sweep>().unwrap_err().contains("start:stop:step"));
        let l: Sweep = "k1=1,2,5".parse().unwrap();
        assert_eq!(l.values, [1.0, 2.0, 5.0]);
        assert!("k1=1,x".parse::<Sweep>().unwrap_err().contains("`x` is not a finite number"));
        assert_eq!("seed=0:3:1".parse::<Sweep>().unwrap().setting, Setting::Seed);
        assert!("colour=0:1:1".parse::<Sweep>().unwrap_err().contains("cannot sweep `colour`"));
        assert!("k1=1:0:1".parse::<Sweep>().unwrap_err().contains("stop ≥ start"));
        assert!("k1=0:1e9:1".parse::<Sweep>().unwrap_err().contains("at most"));
        // Scientific notation is not rounded to its (absent) decimals.
        assert_eq!("sample_period=1e-9:2e-9:1e-9".parse::<Sweep>().unwrap().values, vec![1e-9, 2e-9]);
        // A step far below the range: counted without overflow, refused.
        assert_eq!(
            "k1=0:1:1e-300".parse::<Sweep>().unwrap_err(),
            "1.0000e300 points; a sweep may have at most 10000"
        );
        assert!("k1=a:1:1".parse::<Sweep>().unwrap_err().contains("not a finite number"));
    }
}
