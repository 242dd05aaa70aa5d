//! What `verify` checks: a formation with its settings, interval enclosures of its
//! paths and of ω₀, and the closed-loop vector field under test.

use std::fmt::Debug;
use std::sync::Arc;

use formation_core::closed_loop::ClosedLoop;
use formation_core::dynamic_loop::{DynamicLoop, RobotDynamics};
use formation_core::interval::Interval;
use formation_core::projection::ProjectionBounds;
use formation_core::{Formation, NumericalFailure, SimulationSettings};
use nalgebra::Vector2;

pub use formation_core::smoothness::{Singularity, Smoothness};

/// Encloses a robot path and its s-derivatives over an interval of s (docs/theory.md section 9).
pub trait IntervalPath: Send + Sync + Debug {
    /// Writes enclosures of `(x⁽ᵏ⁾, y⁽ᵏ⁾)` over every s in `s` into `out[k]`,
    /// `k = 0 .. out.len()` (at most 4 entries are asked for), and returns whether
    /// the path is smooth on `s`.
    ///
    /// **The flag.** [`Smoothness::Smooth`]: the path is C^∞ on `s`, so `out[k + 1]`
    /// encloses the derivative of `out[k]` there. [`Smoothness::NotSmooth`]: it may
    /// not be (a jump, a kink, a pole or a domain edge may lie in `s`, e.g. `atan2`
    /// across its branch cut); `out[0]` still encloses the path, but the higher
    /// entries enclose derivative *formulas* only, and callers must not use them as
    /// derivatives (no mean-value form, no bound on ξ' or ξ''). Implementations must
    /// never return `Smooth` on a box where the path is not C^∞; returning
    /// `NotSmooth` where it is smooth costs only precision (closed-form paths that
    /// are smooth everywhere return `Smooth`).
    fn eval_interval(&self, s: Interval, out: &mut [[Interval; 2]]) -> Smoothness;
}

/// Encloses a scalar function such as ω₀(t) over an interval of its argument.
pub trait IntervalFunction: Send + Sync + Debug {
    /// An enclosure of `f(t)` over every t in `t`.
    fn eval_interval(&self, t: Interval) -> Interval;

    /// An enclosure of the derivative `f⁽ᵏ⁾(t)` over `t` (`order` = k ≤ 2), if known
    /// (the dynamic G certificate needs ω₀' for s̈₀), with f's smoothness on `t`: as
    /// for [`IntervalPath::eval_interval`], the enclosure is a derivative only where
    /// the flag is [`Smoothness::Smooth`]. `None` by default.
    fn eval_derivative_interval(&self, _t: Interval, _order: usize) -> Option<(Interval, Smoothness)> {
        None
    }
}

/// The closed-loop vector field whose Lyapunov identity (19) and rate (22) the
/// sampled claims test. Pluggable so that a test can plant an error in a variant.
pub trait VectorField: Send + Sync + Debug {
    /// Writes `dy/dt` at `(t, y)` into `dy` (state layout of `closed_loop`). `lp` is a
    /// scratch closed loop over the same formation, free to use.
    fn rhs(&self, lp: &mut ClosedLoop<'_>, t: f64, y: &[f64], dy: &mut [f64])
        -> Result<(), NumericalFailure>;

    /// [`VectorField::rhs`] when the caller already has each robot's path derivatives
    /// `[ξᵢ, ξᵢ', ξᵢ'']` at its sᵢ in `y` (`paths[i]`); a field may use them instead of
    /// evaluating the paths again. The default ignores them.
    fn rhs_with_path_derivatives(
        &self,
        lp: &mut ClosedLoop<'_>,
        t: f64,
        y: &[f64],
        _paths: &[[Vector2<f64>; 3]],
        dy: &mut [f64],
    ) -> Result<(), NumericalFailure> {
        self.rhs(lp, t, y, dy)
    }
}

/// The toolkit's own closed loop, [`ClosedLoop::rhs`]: (1), (12), (18), (20), (22).
#[derive(Clone, Copy, Debug, Default)]
pub struct ImplementedField;

impl VectorField for ImplementedField {
    fn rhs(
        &self,
        lp: &mut ClosedLoop<'_>,
        t: f64,
        y: &[f64],
        dy: &mut [f64],
    ) -> Result<(), NumericalFailure> {
        lp.rhs(t, y, dy)
    }

    fn rhs_with_path_derivatives(
        &self,
        lp: &mut ClosedLoop<'_>,
        t: f64,
        y: &[f64],
        paths: &[[Vector2<f64>; 3]],
        dy: &mut [f64],
    ) -> Result<(), NumericalFailure> {
        lp.rhs_with_path_derivatives(t, y, paths, dy)
    }
}

/// The dynamic closed-loop vector field (docs/theory.md section 4) that the dynamic claims
/// `eq19.lyapunov`, `eq36.v2_decrease` and `eq37.*` test. Pluggable like [`VectorField`].
pub trait DynamicVectorField: Send + Sync + Debug {
    /// Writes `dy/dt` at `(t, y)` into `dy` (state layout of `dynamic_loop`: 12 entries
    /// per robot, then s₀). `lp` is a scratch dynamic loop over the same formation.
    fn rhs(
        &self,
        lp: &mut DynamicLoop<'_>,
        t: f64,
        y: &[f64],
        dy: &mut [f64],
    ) -> Result<(), NumericalFailure>;
}

/// The toolkit's own dynamic loop, [`DynamicLoop::rhs`]: (1), (22), (29), (34), (35).
#[derive(Clone, Copy, Debug, Default)]
pub struct ImplementedDynamicField;

impl DynamicVectorField for ImplementedDynamicField {
    fn rhs(
        &self,
        lp: &mut DynamicLoop<'_>,
        t: f64,
        y: &[f64],
        dy: &mut [f64],
    ) -> Result<(), NumericalFailure> {
        lp.rhs(t, y, dy)
    }
}

/// The scalar projection operator of docs/theory.md section 5 that the claims `projection.a`
/// … `projection.d` test. Pluggable so that a test can plant a wrong variant.
pub trait ProjectionOperator: Send + Sync + Debug {
    /// `proj(π, µ̂)` for one parameter with the given bounds.
    fn project(&self, bounds: &ProjectionBounds, pi: f64, estimate: f64) -> f64;
}

/// The toolkit's own operator, [`ProjectionBounds::project`].
#[derive(Clone, Copy, Debug, Default)]
pub struct ImplementedProjection;

impl ProjectionOperator for ImplementedProjection {
    fn project(&self, bounds: &ProjectionBounds, pi: f64, estimate: f64) -> f64 {
        bounds.project(pi, estimate)
    }
}

/// The file's `verify { ... }` block, with the defaults of `docs/language.md` (the language's own type).
pub use formation_dsl::VerifySettings;

/// A formation problem as `verify` sees it.
#[derive(Clone, Debug)]
pub struct Problem {
    /// The formation (robots, gains, synchronisation law, safety radius).
    pub formation: Formation,
    /// The file's `simulate { ... }` settings (t_end is also the time range of (21)).
    pub simulate: SimulationSettings,
    /// The file's `verify { ... }` settings.
    pub settings: VerifySettings,
    /// Interval enclosure of each robot's path, in robot order; `None` where there
    /// is none (then the rigorous claims on that path are inconclusive).
    pub interval_paths: Vec<Option<Arc<dyn IntervalPath>>>,
    /// Interval enclosure of ω₀(t), if any.
    pub interval_omega0: Option<Arc<dyn IntervalFunction>>,
    /// The vector field the sampled claims test; [`ImplementedField`] normally.
    pub field: Arc<dyn VectorField>,
    /// The dynamic model and adaptive controller of each robot (robot order), or
    /// `None` for a kinematic controller (then the dynamic claims are not applicable).
    pub dynamics: Option<Vec<RobotDynamics>>,
    /// The dynamic vector field the dynamic claims test; [`ImplementedDynamicField`] normally.
    pub dynamic_field: Arc<dyn DynamicVectorField>,
    /// The projection operator the projection claims test; [`ImplementedProjection`] normally.
    pub projection: Arc<dyn ProjectionOperator>,
    /// Per robot (robot order): a box of initial poses `((xlo, xhi), (ylo, yhi), (θlo, θhi))`
    /// for the certificates (issue 8), or `None`.
    pub start_boxes: Vec<Option<[(f64, f64); 3]>>,
    /// The file's `tune { ... }` search boxes, as given (certificate G and `tune`).
    pub tune: formation_dsl::TuneSettings,
}

impl Problem {
    /// A problem with default verify settings, the implemented vector field and no
    /// interval enclosures (add them with [`Problem::with_intervals`]).
    pub fn new(formation: Formation, simulate: SimulationSettings) -> Self {
        let n = formation.robots.len();
        Problem {
            formation,
            simulate,
            settings: VerifySettings::default(),
            interval_paths: vec![None; n],
            interval_omega0: None,
            field: Arc::new(ImplementedField),
            dynamics: None,
            dynamic_field: Arc::new(ImplementedDynamicField),
            projection: Arc::new(ImplementedProjection),
            start_boxes: vec![None; n],
            tune: formation_dsl::TuneSettings::default(),
        }
    }

    /// Makes the problem dynamic: one [`RobotDynamics`] per robot, in robot order.
    pub fn with_dynamics(mut self, dynamics: Vec<RobotDynamics>) -> Self {
        self.dynamics = Some(dynamics);
        self
    }

    /// Replaces the dynamic vector field under test.
    pub fn with_dynamic_field(mut self, field: Arc<dyn DynamicVectorField>) -> Self {
        self.dynamic_field = field;
        self
    }

    /// Replaces the projection operator under test.
    pub fn with_projection(mut self, projection: Arc<dyn ProjectionOperator>) -> Self {
        self.projection = projection;
        self
    }

    /// Sets the interval enclosures of the paths (robot order) and of ω₀.
    pub fn with_intervals(
        mut self,
        paths: Vec<Arc<dyn IntervalPath>>,
        omega0: Arc<dyn IntervalFunction>,
    ) -> Self {
        self.interval_paths = paths.into_iter().map(Some).collect();
        self.interval_omega0 = Some(omega0);
        self
    }

    /// Replaces the vector field under test.
    pub fn with_field(mut self, field: Arc<dyn VectorField>) -> Self {
        self.field = field;
        self
    }

    /// The smallest and largest start parameter, sᵢ(0) and s₀(0).
    pub fn start_parameters(&self) -> (f64, f64) {
        let f = &self.formation;
        f.robots
            .iter()
            .map(|r| r.s_start)
            .chain([f.sync.s0_start])
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), s| (lo.min(s), hi.max(s)))
    }
}
