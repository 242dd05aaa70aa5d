//! One validated scenario at the centre: the formation (robots, paths, gains,
//! synchronisation), the controller (kinematic, or dynamic with model and
//! adaptation), the sampled-data plant, and the settings of simulation, `verify`
//! and `tune`.
//!
//! As a conic solver separates problem data from the solver, a [`ScenarioSpec`] is
//! plain data (public fields, [`Default`], or built with [`ScenarioBuilder`]) and
//! [`Scenario::new`] validates it against the one table of allowed ranges
//! ([`ranges::RANGES`]), the limits of double precision ([`crate::resolution`]) and
//! the facts the theory needs before any run (ω₀ > 0 on `[0, t_end]`, starts inside
//! their boxes, …). A [`Scenario`]'s fields are private: every run — simulate here,
//! `verify` and `tune` in formation-verify, sweeps in [`crate::sweep`] — takes a
//! `&Scenario`, so an unvalidated value cannot be run.
//!
//! ```
//! use formation_core::prelude::*;
//!
//! let circle = CirclePath::new(Vector2::new(0.0, 0.0), 5.0);
//! let scenario = Scenario::builder("two on a circle")
//!     .robot(Robot::new("r1", circle, Pose { x: 5.5, y: 0.0, theta: 1.6 }, KinematicGains::new(2.0, 1.0)))
//!     .robot(Robot::new(
//!         "r2",
//!         BodyOffsetPath { centre: circle, offset: LinePath::constant(Vector2::new(0.0, 1.0)) },
//!         Pose { x: 4.0, y: 0.0, theta: 1.5 },
//!         KinematicGains::new(2.0, 1.0),
//!     ))
//!     .sync(SyncLaw::new(0.05, ConstantFunction(0.2)))
//!     .build()
//!     .expect("a valid scenario");
//! assert!(scenario.omega0_bounds().positive.is_proved());
//!
//! // Ranges are checked: κ1 must be in [0, 1).
//! let bad = scenario.modify(|s| s.formation.sync.kappa1 = 2.0).unwrap_err();
//! assert_eq!(bad.to_string(), "kappa1 must be in [0, 1), got 2");
//! ```

pub mod omega0;
pub mod ranges;
mod run;
pub mod settings;
mod validate;

pub use omega0::Omega0Bounds;
pub use run::{RunOptions, RunResult};
pub use settings::{StartBox, TuneSettings, VerifySettings};
pub use validate::{ValidationError, MAX_SAFETY_SAMPLES};

use crate::dynamic_loop::RobotDynamics;
use crate::formation::{Formation, Robot, SimulationSettings, SyncLaw};
use crate::plant::{PlantOptions, SampledControl};
use crate::safety::SafetySpec;

/// The controller of every robot.
#[derive(Clone, Debug, Default, PartialEq)]
#[non_exhaustive]
pub enum Controller {
    /// The kinematic law (12), (18): velocities are the inputs.
    #[default]
    Kinematic,
    /// The adaptive torque controller (30)–(35) on the dynamic model (29): one
    /// [`RobotDynamics`] per robot, in robot order.
    Dynamic(Vec<RobotDynamics>),
}

/// A scenario as plain data; validate it with [`Scenario::new`].
#[derive(Clone, Debug, Default)]
pub struct ScenarioSpec {
    /// Robots, paths, gains, the synchronisation law and the safety radius.
    pub formation: Formation,
    /// Kinematic or dynamic.
    pub controller: Controller,
    /// Sampled-data control of the simulated plant (`None`: continuous).
    pub sampled: Option<SampledControl>,
    /// Final time, output step, tolerances, method.
    pub simulation: SimulationSettings,
    /// Samples, seed, s range and tolerances of `verify`.
    pub verify: VerifySettings,
    /// The search boxes of `tune`.
    pub tune: TuneSettings,
    /// Per robot (robot order), a box of initial poses for the certificates; empty
    /// for none.
    pub start_boxes: Vec<Option<StartBox>>,
    /// The collision-avoidance filter (kinematic controller only), if any.
    pub safety: Option<SafetySpec>,
}

/// A validated scenario. Build one with [`Scenario::new`] or [`Scenario::builder`];
/// change one with [`Scenario::modify`] (validated again).
#[derive(Clone, Debug)]
pub struct Scenario {
    spec: ScenarioSpec,
    omega0: Omega0Bounds,
}

impl Scenario {
    /// Validates `spec` (see the module documentation for what is checked).
    pub fn new(spec: ScenarioSpec) -> Result<Scenario, ValidationError> {
        let omega0 = validate::validate(&spec)?;
        Ok(Scenario { spec, omega0 })
    }

    /// A builder of a scenario named `name`.
    pub fn builder(name: impl Into<String>) -> ScenarioBuilder {
        ScenarioBuilder::new(name)
    }

    /// A modified copy, validated again: `scenario.modify(|s| s.simulation.t_end = 60.0)`.
    pub fn modify(&self, change: impl FnOnce(&mut ScenarioSpec)) -> Result<Scenario, ValidationError> {
        let mut spec = self.spec.clone();
        change(&mut spec);
        Scenario::new(spec)
    }

    /// The validated data.
    pub fn spec(&self) -> &ScenarioSpec {
        &self.spec
    }

    /// The data, to change and validate again.
    pub fn into_spec(self) -> ScenarioSpec {
        self.spec
    }

    /// The formation.
    pub fn formation(&self) -> &Formation {
        &self.spec.formation
    }

    /// The controller.
    pub fn controller(&self) -> &Controller {
        &self.spec.controller
    }

    /// The robots' dynamics for a dynamic controller, else `None`.
    pub fn dynamics(&self) -> Option<&[RobotDynamics]> {
        match &self.spec.controller {
            Controller::Dynamic(d) => Some(d),
            Controller::Kinematic => None,
        }
    }

    /// The sampled-data settings, if any.
    pub fn sampled(&self) -> Option<&SampledControl> {
        self.spec.sampled.as_ref()
    }

    /// The simulation settings.
    pub fn simulation(&self) -> &SimulationSettings {
        &self.spec.simulation
    }

    /// The settings of `verify`.
    pub fn verify_settings(&self) -> &VerifySettings {
        &self.spec.verify
    }

    /// The safety filter, if any.
    pub fn safety(&self) -> Option<&SafetySpec> {
        self.spec.safety.as_ref()
    }

    /// The settings of `tune`.
    pub fn tune_settings(&self) -> &TuneSettings {
        &self.spec.tune
    }

    /// Robot `i`'s box of initial poses, if any.
    pub fn start_box(&self, i: usize) -> Option<StartBox> {
        self.spec.start_boxes.get(i).copied().flatten()
    }

    /// Every robot's box of initial poses (robot order).
    pub fn start_boxes(&self) -> Vec<Option<StartBox>> {
        (0..self.spec.formation.robots.len()).map(|i| self.start_box(i)).collect()
    }

    /// inf and sup of ω₀ over `[0, t_end]`, bracketed rigorously (docs/theory.md section 9).
    pub fn omega0_bounds(&self) -> &Omega0Bounds {
        &self.omega0
    }

    /// The s range of the path bounds when `verify { s_range }` is not given: from
    /// the smallest robot start parameter sᵢ(0) to the largest plus
    /// `(sup ω₀ + ε_ω) · t_end`, the furthest any sᵢ can travel by `t_end` (22).
    pub fn default_s_range(&self) -> (f64, f64) {
        default_s_range(&self.spec.formation, self.omega0.sup.upper, self.spec.simulation.t_end)
    }

    /// The s range to use: the given one or [`Scenario::default_s_range`].
    pub fn s_range(&self) -> (f64, f64) {
        self.spec.verify.s_range.unwrap_or_else(|| self.default_s_range())
    }

    /// The smallest and largest robot start parameter sᵢ(0).
    pub fn start_parameters(&self) -> (f64, f64) {
        start_parameters(&self.spec.formation)
    }

    /// The plant the scenario asks for: saturation when a robot has limits,
    /// sampled-data control when [`ScenarioSpec::sampled`] is set. `verify` always
    /// analyses the ideal loop.
    pub fn plant(&self) -> PlantOptions {
        let saturate = self.spec.formation.robots.iter().any(|r| {
            let l = r.limits;
            l.v_max.is_some() || l.omega_max.is_some() || l.tau_max.is_some()
        });
        PlantOptions { saturate, sampled: self.spec.sampled }
    }

    /// Index of the robot with this name.
    pub fn robot_index(&self, name: &str) -> Option<usize> {
        self.spec.formation.robots.iter().position(|r| r.name == name)
    }
}

/// The smallest and largest robot start parameter sᵢ(0) (the paths are evaluated at
/// the sᵢ only; s₀ is the centre's parameter).
pub fn start_parameters(formation: &Formation) -> (f64, f64) {
    formation
        .robots
        .iter()
        .map(|r| r.s_start)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), s| (lo.min(s), hi.max(s)))
}

/// The one default s range (docs/language.md): from the smallest robot start
/// parameter to the largest plus `(sup ω₀ + ε_ω) · t_end` (22), with `sup_omega0` the
/// certified upper end of sup ω₀ (a travel below 0 counts as 0).
pub fn default_s_range(formation: &Formation, sup_omega0: f64, t_end: f64) -> (f64, f64) {
    let (lo, hi) = start_parameters(formation);
    let travel = (sup_omega0 + formation.sync.eps_omega) * t_end;
    (lo, hi + travel.max(0.0))
}

/// Builds a [`ScenarioSpec`] step by step; [`ScenarioBuilder::build`] validates it.
#[derive(Clone, Debug, Default)]
pub struct ScenarioBuilder {
    spec: ScenarioSpec,
}

impl ScenarioBuilder {
    /// An empty scenario named `name` (add robots and the synchronisation law).
    pub fn new(name: impl Into<String>) -> Self {
        let mut spec = ScenarioSpec::default();
        spec.formation.name = name.into();
        ScenarioBuilder { spec }
    }

    /// Adds a robot.
    pub fn robot(mut self, robot: Robot) -> Self {
        self.spec.formation.robots.push(robot);
        self
    }

    /// Sets the synchronisation law (20), (22).
    pub fn sync(mut self, sync: SyncLaw) -> Self {
        self.spec.formation.sync = sync;
        self
    }

    /// Sets the minimum distance between robots.
    pub fn safety_radius(mut self, radius: f64) -> Self {
        self.spec.formation.safety_radius = Some(radius);
        self
    }

    /// Makes the controller dynamic, one [`RobotDynamics`] per robot (robot order).
    pub fn dynamic(mut self, dynamics: Vec<RobotDynamics>) -> Self {
        self.spec.controller = Controller::Dynamic(dynamics);
        self
    }

    /// The collision-avoidance filter.
    pub fn safety(mut self, safety: SafetySpec) -> Self {
        self.spec.safety = Some(safety);
        self
    }

    /// Sampled-data control of the simulated plant.
    pub fn sampled(mut self, sampled: SampledControl) -> Self {
        self.spec.sampled = Some(sampled);
        self
    }

    /// The simulation settings.
    pub fn simulation(mut self, simulation: SimulationSettings) -> Self {
        self.spec.simulation = simulation;
        self
    }

    /// The settings of `verify`.
    pub fn verify(mut self, verify: VerifySettings) -> Self {
        self.spec.verify = verify;
        self
    }

    /// The settings of `tune`.
    pub fn tune(mut self, tune: TuneSettings) -> Self {
        self.spec.tune = tune;
        self
    }

    /// A box of initial poses for robot `robot` (by index).
    pub fn start_box(mut self, robot: usize, pose_box: StartBox) -> Self {
        let n = self.spec.formation.robots.len().max(robot + 1);
        self.spec.start_boxes.resize(n, None);
        self.spec.start_boxes[robot] = Some(pose_box);
        self
    }

    /// The data built so far.
    pub fn spec(self) -> ScenarioSpec {
        self.spec
    }

    /// Validates the scenario.
    pub fn build(self) -> Result<Scenario, ValidationError> {
        Scenario::new(self.spec)
    }
}
