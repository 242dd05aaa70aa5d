//! A formation problem as plain data: robots, their paths and gains, the
//! synchronisation law, actuator limits and simulation settings.

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::path::{ConstantFunction, Path, ScalarFunction};

/// A planar pose `(x, y, θ)` of a unicycle (1).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Position x (m).
    pub x: f64,
    /// Position y (m).
    pub y: f64,
    /// Heading θ (rad), not wrapped.
    pub theta: f64,
}

/// Per-robot gains of the kinematic controller (12), (18): `k1, k2, γ > 0`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct KinematicGains {
    /// Forward-error gain k1 of (12).
    pub k1: f64,
    /// Heading-error gain k2 of (18).
    pub k2: f64,
    /// Path-parameter coupling γ of (14), (18).
    pub gamma: f64,
}

impl KinematicGains {
    /// Gains `k1`, `k2` with `γ = 1` (the language's default).
    pub fn new(k1: f64, k2: f64) -> Self {
        KinematicGains { k1, k2, gamma: 1.0 }
    }
}

/// Actuator limits of one robot; `None` where the file sets none.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ActuatorLimits {
    /// Largest |v| (m/s).
    pub v_max: Option<f64>,
    /// Largest |ω| (rad/s).
    pub omega_max: Option<f64>,
    /// Largest wheel torque |τ| (N m), dynamic model only.
    pub tau_max: Option<f64>,
}

/// One robot of the formation.
#[derive(Clone, Debug)]
pub struct Robot {
    /// The robot's name, as in the file.
    pub name: String,
    /// Its desired path ξᵢ(sᵢ), with derivatives.
    pub path: Arc<dyn Path>,
    /// Initial pose.
    pub start: Pose,
    /// Initial path parameter sᵢ(0).
    pub s_start: f64,
    /// Kinematic gains.
    pub gains: KinematicGains,
    /// Actuator limits (the file's global ones unless overridden).
    pub limits: ActuatorLimits,
}

impl Robot {
    /// A robot on `path` starting at `start` with `gains`, `sᵢ(0) = 0` and no limits.
    pub fn new(
        name: impl Into<String>,
        path: impl Path + 'static,
        start: Pose,
        gains: KinematicGains,
    ) -> Self {
        Robot {
            name: name.into(),
            path: Arc::new(path),
            start,
            s_start: 0.0,
            gains,
            limits: ActuatorLimits::default(),
        }
    }

    /// The same robot with `sᵢ(0) = s`.
    pub fn with_s_start(mut self, s: f64) -> Self {
        self.s_start = s;
        self
    }

    /// The same robot with actuator limits.
    pub fn with_limits(mut self, limits: ActuatorLimits) -> Self {
        self.limits = limits;
        self
    }
}

/// Diagonal weights `Γx = gx I, Γy = gy I, Γθ = gθ I` of (20).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Weights {
    /// Weight on x_e².
    pub gx: f64,
    /// Weight on y_e².
    pub gy: f64,
    /// Weight on θ_e².
    pub gtheta: f64,
}

impl Weights {
    /// `Γx = Γy = Γθ = I`.
    pub const IDENTITY: Weights = Weights { gx: 1.0, gy: 1.0, gtheta: 1.0 };
}

/// The synchronisation law (20), (22) and its parameters.
#[derive(Clone, Debug)]
pub struct SyncLaw {
    /// ε_ω > 0, the authority of each robot over its own path rate (18).
    pub eps_omega: f64,
    /// ω₀(t) > 0, the desired formation speed, with derivatives in t.
    pub omega0: Arc<dyn ScalarFunction>,
    /// 0 ≤ κ1 < 1.
    pub kappa1: f64,
    /// κ2 ≥ 0.
    pub kappa2: f64,
    /// 0 ≤ κ3 < 1.
    pub kappa3: f64,
    /// Γx, Γy, Γθ.
    pub weights: Weights,
    /// Initial centre parameter s₀(0).
    pub s0_start: f64,
}

impl SyncLaw {
    /// The law with `ε_ω` and `ω₀(t)`, and the language's defaults: `κ1 = κ2 = κ3 = 0`,
    /// identity weights, `s₀(0) = 0`.
    pub fn new(eps_omega: f64, omega0: impl ScalarFunction + 'static) -> Self {
        SyncLaw {
            eps_omega,
            omega0: Arc::new(omega0),
            kappa1: 0.0,
            kappa2: 0.0,
            kappa3: 0.0,
            weights: Weights::IDENTITY,
            s0_start: 0.0,
        }
    }
}

impl Default for SyncLaw {
    /// `ε_ω` is NaN: it has no default, and validation says so unless it is set.
    fn default() -> Self {
        SyncLaw::new(f64::NAN, ConstantFunction(1.0))
    }
}

/// A formation problem: robots and the synchronisation law.
#[derive(Clone, Debug, Default)]
pub struct Formation {
    /// The name given by `formation "name"`.
    pub name: String,
    /// The robots, in file order.
    pub robots: Vec<Robot>,
    /// The synchronisation law.
    pub sync: SyncLaw,
    /// Minimum allowed distance between robots, if set.
    pub safety_radius: Option<f64>,
}

/// Integration method.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
#[non_exhaustive]
pub enum Method {
    /// Chosen by a stiffness estimate.
    #[default]
    Auto,
    /// Explicit Runge–Kutta (Dormand–Prince 5(4)).
    Explicit,
    /// Implicit method for stiff loops.
    Implicit,
}

impl Method {
    /// The name the language and the JSON outputs use: `auto`, `explicit`, `implicit`.
    pub fn as_str(self) -> &'static str {
        match self {
            Method::Auto => "auto",
            Method::Explicit => "explicit",
            Method::Implicit => "implicit",
        }
    }
}

/// Settings of `simulate { ... }`, with the defaults of `docs/language.md`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SimulationSettings {
    /// Final time (s); default 30.
    pub t_end: f64,
    /// Output step (s); default 0.01.
    pub output_step: f64,
    /// Relative tolerance; default 1e-8.
    pub rtol: f64,
    /// Absolute tolerance; default 1e-10.
    pub atol: f64,
    /// Integration method; default auto.
    pub method: Method,
}

impl Default for SimulationSettings {
    fn default() -> Self {
        SimulationSettings { t_end: 30.0, output_step: 0.01, rtol: 1e-8, atol: 1e-10, method: Method::Auto }
    }
}
