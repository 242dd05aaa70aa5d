//! A compiled file as core's validated [`Scenario`], the value every run takes.

use formation_core::plant::SampledControl;
use formation_core::scenario::{Controller, ScenarioSpec, TuneSettings, VerifySettings};
use formation_core::{Scenario, ValidationError};

use crate::compile::Compiled;

impl Compiled {
    /// The scenario of the file: its formation (with `limits { safety_radius }`),
    /// controller, sampled-data plant and the settings of `simulate`, `verify` and
    /// `tune`, validated by [`Scenario::new`] (the language has checked every value
    /// against the same table already, with spans).
    pub fn scenario(&self) -> Result<Scenario, ValidationError> {
        let mut formation = self.formation.clone();
        formation.safety_radius = formation.safety_radius.or(self.limits.safety_radius);
        let s = &self.sampled;
        let sampled = s.sample_period.map(|period| SampledControl {
            period,
            delay: s.delay.unwrap_or(0.0),
            noise: s.noise,
            seed: s.seed.unwrap_or(0),
        });
        let v = &self.verify;
        let t = &self.tune;
        Scenario::new(ScenarioSpec {
            formation,
            controller: match &self.dynamics {
                Some(d) => Controller::Dynamic(d.clone()),
                None => Controller::Kinematic,
            },
            sampled,
            simulation: self.simulate,
            verify: VerifySettings {
                samples: v.samples,
                seed: v.seed,
                s_range: v.s_range,
                tolerances: v.tolerances.clone(),
            },
            tune: TuneSettings { k1: t.k1, k2: t.k2, eps_omega: t.eps_omega, margin: t.margin },
            start_boxes: self.start_boxes.clone(),
        })
    }
}
