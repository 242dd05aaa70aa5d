//! [`Scenario::simulate`]: one entry point for the kinematic, dynamic, saturated and
//! sampled loops.

use super::{Controller, Scenario};
use crate::cancel::RunControl;
use crate::closed_loop::ClosedLoop;
use crate::dynamic_loop::DynamicLoop;
use crate::errors::CoreError;
use crate::plant::{simulate_plant_with, simulate_sampled_filtered_with, PlantOptions};
use crate::run_start::simulate_loop_from;
use crate::safety::{FilterStats, FilteredLoop};
use crate::simulate::{RunStats, Sample, SimulationError};

/// How to run a scenario.
#[derive(Clone, Debug, Default, PartialEq)]
#[non_exhaustive]
pub struct RunOptions {
    /// Run the ideal loop (continuous, unsaturated), the one the claims are about,
    /// whatever plant the scenario asks for; default `false`: the scenario's
    /// [`Scenario::plant`].
    pub ideal: bool,
    /// The time t₀ the run starts at (default 0). The run lasts the scenario's
    /// `t_end`: its samples are at t₀, t₀ + output_step, …, t₀ + t_end, and the loop
    /// (the ramp of (20), ω₀(t), the paths' time dependence) is evaluated at t.
    pub t0: f64,
    /// The state the run starts from, in the loop's layout (the kinematic loop's
    /// `(x, y, θ, s)` per robot then s₀, [`crate::closed_loop`]; the dynamic loop's
    /// `(x, y, θ, s, v, ω, Θ̂₁…Θ̂₆)` per robot then s₀, [`crate::dynamic_loop`]);
    /// default `None`: the formation's own initial state.
    pub y0: Option<Vec<f64>>,
    /// Run without the scenario's safety filter (`--no-safety`); default `false`.
    /// The ideal loop is always unfiltered.
    pub unfiltered: bool,
}

impl RunOptions {
    /// The ideal loop.
    pub fn ideal() -> Self {
        RunOptions { ideal: true, ..RunOptions::default() }
    }

    /// These options with the run starting at time `t0` from `y0` (the formation's
    /// own initial state if `None`). Only the ideal loop has a start: a run of a
    /// realistic plant from one is refused ([`CoreError::Unsupported`]).
    pub fn starting_at(mut self, t0: f64, y0: Option<Vec<f64>>) -> Self {
        self.t0 = t0;
        self.y0 = y0;
        self
    }

    /// These options without the safety filter.
    pub fn unfiltered(mut self) -> Self {
        self.unfiltered = true;
        self
    }

    /// Does the run start elsewhere than the formation's own start at t = 0?
    fn has_start(&self) -> bool {
        self.t0 != 0.0 || self.y0.is_some()
    }
}

/// Why a realistic plant cannot start at (t₀, y₀).
const PLANT_START: &str = "a run start (t₀, y₀) with actuator limits or sampled-data control (the plant's \
sampling instants and measurement history begin at t = 0); run the ideal loop (RunOptions::ideal)";

/// A finished run: the loop's statistics and, for a realistic plant, its own.
#[derive(Clone, Debug, PartialEq)]
pub struct RunResult {
    /// Steps, V, ṡᵢ, the last sample.
    pub stats: RunStats,
    /// Per robot, output samples with a saturated input (saturation active only).
    pub saturated: Option<Vec<u64>>,
    /// Controller updates of a sampled-data run.
    pub control_updates: Option<u64>,
    /// The plant that was simulated.
    pub plant: PlantOptions,
    /// What the safety filter did, for a filtered run.
    pub safety: Option<FilterStats>,
}

impl Scenario {
    /// Simulates the scenario — the dynamic loop (29)–(35) for a dynamic controller,
    /// else the kinematic one (1), (12), (18), (20), (22) — with its plant (or the
    /// ideal loop, see [`RunOptions::ideal`]), from the formation's start or from
    /// [`RunOptions::t0`] and [`RunOptions::y0`], handing every output sample to `sink`.
    pub fn simulate(
        &self,
        options: &RunOptions,
        sink: impl FnMut(&Sample) -> std::io::Result<()>,
    ) -> Result<RunResult, SimulationError> {
        self.simulate_with(options, RunControl::default(), sink)
    }

    /// [`Scenario::simulate`] watched and stoppable: `control`'s progress callback
    /// gets the time of every accepted step, and its [`crate::Cancel`] handle stops the
    /// run before the next step with [`SimulationError::Cancelled`]. With the
    /// default control the run is bit for bit the run of [`Scenario::simulate`].
    pub fn simulate_with(
        &self,
        options: &RunOptions,
        control: RunControl<'_>,
        sink: impl FnMut(&Sample) -> std::io::Result<()>,
    ) -> Result<RunResult, SimulationError> {
        let plant = if options.ideal { PlantOptions::default() } else { self.plant() };
        let (f, settings) = (self.formation(), self.simulation());
        let filter = self.safety().filter(|_| !options.ideal && !options.unfiltered);
        if let (Some(spec), Controller::Kinematic) = (filter, self.controller()) {
            return match plant.sampled {
                None => {
                    // The limits are constraints of the filter's QP: no clipping after it.
                    let plant = PlantOptions::default();
                    let mut lp = FilteredLoop::new(f, spec)?;
                    let (t0, y0) = (options.t0, options.y0.as_deref());
                    let stats = simulate_loop_from(&mut lp, settings, t0, y0, control, sink)?;
                    let safety = Some(lp.filter_stats().clone());
                    Ok(RunResult { stats, saturated: None, control_updates: None, plant, safety })
                }
                Some(_) => {
                    if options.has_start() {
                        return Err(CoreError::Unsupported { what: PLANT_START }.into());
                    }
                    let p = simulate_sampled_filtered_with(f, settings, &plant, spec, control, sink)?;
                    Ok(RunResult {
                        stats: p.run,
                        saturated: plant.saturate.then_some(p.saturated_samples),
                        control_updates: Some(p.control_updates),
                        plant,
                        safety: p.safety,
                    })
                }
            };
        }
        if !plant.is_ideal() {
            if options.has_start() {
                return Err(CoreError::Unsupported { what: PLANT_START }.into());
            }
            let p = simulate_plant_with(f, self.dynamics(), settings, &plant, control, sink)?;
            return Ok(RunResult {
                stats: p.run,
                saturated: plant.saturate.then_some(p.saturated_samples),
                control_updates: plant.sampled.is_some().then_some(p.control_updates),
                plant,
                safety: None,
            });
        }
        let (t0, y0) = (options.t0, options.y0.as_deref());
        let stats = match self.controller() {
            Controller::Dynamic(d) => {
                simulate_loop_from(DynamicLoop::new(f, d), settings, t0, y0, control, sink)
            }
            Controller::Kinematic => simulate_loop_from(ClosedLoop::new(f), settings, t0, y0, control, sink),
        }?;
        Ok(RunResult { stats, saturated: None, control_updates: None, plant, safety: None })
    }

    /// [`Scenario::simulate`] collecting the samples.
    pub fn simulate_to_vec(&self, options: &RunOptions) -> Result<(Vec<Sample>, RunResult), SimulationError> {
        let mut samples = Vec::new();
        let run = self.simulate(options, |s| {
            samples.push(s.clone());
            Ok(())
        })?;
        Ok((samples, run))
    }
}
