//! [`Scenario::simulate`]: one entry point for the kinematic, dynamic, saturated and
//! sampled loops.

use super::{Controller, Scenario};
use crate::cancel::RunControl;
use crate::dynamic_loop::DynamicLoop;
use crate::plant::{simulate_plant_with, PlantOptions};
use crate::simulate::{simulate_loop_with, simulate_with, RunStats, Sample, SimulationError};

/// How to run a scenario.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[non_exhaustive]
pub struct RunOptions {
    /// Run the ideal loop (continuous, unsaturated), the one the claims are about,
    /// whatever plant the scenario asks for; default `false`: the scenario's
    /// [`Scenario::plant`].
    pub ideal: bool,
}

impl RunOptions {
    /// The ideal loop.
    pub fn ideal() -> Self {
        RunOptions { ideal: true }
    }
}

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
}

impl Scenario {
    /// Simulates the scenario — the dynamic loop (29)–(35) for a dynamic controller,
    /// else the kinematic one (1), (12), (18), (20), (22) — with its plant (or the
    /// ideal loop, see [`RunOptions::ideal`]), handing every output sample to `sink`.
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
        if !plant.is_ideal() {
            let p = simulate_plant_with(f, self.dynamics(), settings, &plant, control, sink)?;
            return Ok(RunResult {
                stats: p.run,
                saturated: plant.saturate.then_some(p.saturated_samples),
                control_updates: plant.sampled.is_some().then_some(p.control_updates),
                plant,
            });
        }
        let stats = match self.controller() {
            Controller::Dynamic(d) => simulate_loop_with(DynamicLoop::new(f, d), settings, control, sink),
            Controller::Kinematic => simulate_with(f, settings, control, sink),
        }?;
        Ok(RunResult { stats, saturated: None, control_updates: None, plant })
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
