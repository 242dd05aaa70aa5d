//! A compiled file as core's validated [`Scenario`], the value every run takes.

use formation_core::plant::SampledControl;
use formation_core::scenario::{Controller, ScenarioSpec};
use formation_core::{Scenario, ValidationError};

use crate::compile::Compiled;

impl Compiled {
    /// The scenario of the file: its formation,
    /// controller, sampled-data plant and the settings of `simulate`, `verify` and
    /// `tune`, validated by [`Scenario::new`] (the language has checked every value
    /// against the same table already, with spans).
    pub fn scenario(&self) -> Result<Scenario, ValidationError> {
        let formation = self.formation.clone();
        let s = &self.sampled;
        let sampled = s.sample_period.map(|period| SampledControl {
            period,
            delay: s.delay.unwrap_or(0.0),
            noise: s.noise,
            seed: s.seed.unwrap_or(0),
        });
        Scenario::new(ScenarioSpec {
            formation,
            controller: match &self.dynamics {
                Some(d) => Controller::Dynamic(d.clone()),
                None => Controller::Kinematic,
            },
            sampled,
            simulation: self.simulate,
            verify: self.verify.clone(),
            tune: self.tune,
            start_boxes: self.start_boxes.clone(),
        })
    }
}
