//! The names a user building a scenario in code needs, with the nalgebra types
//! they take: `use formation_core::prelude::*;`.

pub use nalgebra::{Matrix2, Matrix6, Vector2, Vector6};

pub use crate::dynamic_loop::RobotDynamics;
pub use crate::enclosure::{IntervalFunction, IntervalPath, Singularity, Smoothness};
pub use crate::formation::{
    ActuatorLimits, Formation, KinematicGains, Method, Pose, Robot, SimulationSettings, SyncLaw, Weights,
};
pub use crate::interval::Interval;
pub use crate::path::{BodyOffsetPath, ConstantFunction, LinePath, Path, ScalarFunction, WorldOffsetPath};
pub use crate::paths::{CirclePath, SinusoidPath};
pub use crate::plant::SampledControl;
pub use crate::scenario::{
    Controller, RunOptions, RunResult, Scenario, ScenarioBuilder, ScenarioSpec, StartBox, TuneSettings,
    ValidationError, VerifySettings,
};
pub use crate::simulate::{Sample, SimulationError};
