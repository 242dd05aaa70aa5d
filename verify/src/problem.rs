//! What `verify` checks: a formation with its settings, interval enclosures of its
//! paths and of ω₀, and the closed-loop vector field under test.

use std::fmt::Debug;
use std::sync::atomic::AtomicUsize;
use std::sync::Arc;

use formation_core::closed_loop::ClosedLoop;
use formation_core::dynamic_loop::{DynamicLoop, RobotDynamics};
use formation_core::interval::Interval;
use formation_core::projection::ProjectionBounds;
use formation_core::{Formation, NumericalFailure, Path, ScalarFunction, Scenario, SimulationSettings};
use nalgebra::Vector2;

use crate::enclosure_cache::{FamilyBoxes, SharedEnclosure};

// The enclosure traits are core's: paths carry their own (docs/theory.md section 9).
pub use formation_core::enclosure::{IntervalFunction, IntervalPath, IntervalPaths, Singularity, Smoothness};
pub use formation_core::scenario::{TuneSettings, VerifySettings};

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

/// A formation problem as `verify` sees it: a validated [`Scenario`]'s data, the
/// interval enclosures its paths and ω₀ carry, and the vector fields and operator
/// under test. It is made only from a scenario ([`Problem::from_scenario`]), so its
/// data has passed [`Scenario::new`]'s checks; what a test may replace is the
/// implementation under test (`with_field`, `with_dynamic_field`,
/// `with_projection`), never the data the claims take as premises.
#[derive(Clone, Debug)]
pub struct Problem {
    /// The formation (robots, gains, synchronisation law, safety radius).
    pub(crate) formation: Formation,
    /// The `simulate { ... }` settings (t_end is also the time range of (21)).
    pub(crate) simulate: SimulationSettings,
    /// The `verify { ... }` settings.
    pub(crate) settings: VerifySettings,
    /// The sampled-data settings of `simulate { ... }`, if any (certificate S).
    pub(crate) sampled: Option<formation_core::plant::SampledControl>,
    /// Interval enclosure of each robot's path, in robot order; `None` where there
    /// is none (then the rigorous claims on that path are inconclusive).
    pub(crate) interval_paths: Vec<Option<Arc<dyn IntervalPath>>>,
    /// Interval enclosure of ω₀(t), if any.
    pub(crate) interval_omega0: Option<Arc<dyn IntervalFunction>>,
    /// The scenario's bracket of ω₀ over `[0, t_end]`, computed once as it was validated.
    pub(crate) omega0: formation_core::scenario::Omega0Bounds,
    /// The vector field the sampled claims test; [`ImplementedField`] normally.
    pub(crate) field: Arc<dyn VectorField>,
    /// The dynamic model and adaptive controller of each robot (robot order), or
    /// `None` for a kinematic controller (then the dynamic claims are not applicable).
    pub(crate) dynamics: Option<Vec<RobotDynamics>>,
    /// The dynamic vector field the dynamic claims test; [`ImplementedDynamicField`] normally.
    pub(crate) dynamic_field: Arc<dyn DynamicVectorField>,
    /// The projection operator the projection claims test; [`ImplementedProjection`] normally.
    pub(crate) projection: Arc<dyn ProjectionOperator>,
    /// Per robot (robot order): a box of initial poses `((xlo, xhi), (ylo, yhi), (θlo, θhi))`
    /// for the certificates, or `None`.
    pub(crate) start_boxes: Vec<Option<[(f64, f64); 3]>>,
    /// The `tune { ... }` search boxes, as given (certificate G and `tune`).
    pub(crate) tune: TuneSettings,
    /// The safety filter, if the file has one (docs/theory.md section 11).
    pub(crate) safety: Option<formation_core::safety::SafetySpec>,
}

impl Problem {
    /// The problem of a validated scenario: its formation, settings, dynamics and start
    /// boxes, the paths' and ω₀'s own enclosures, and the toolkit's vector fields.
    pub fn from_scenario(scenario: &Scenario) -> Problem {
        let formation = scenario.formation().clone();
        let n = formation.robots.len();
        // The claims share each box's evaluation (crate::enclosure_cache).
        let used: Arc<AtomicUsize> = Arc::default();
        // Robots whose paths are evaluated together share one memo: per family (by
        // its address), its boxes.
        let mut families: Vec<(*const (), Arc<FamilyBoxes>)> = Vec::new();
        let interval_paths = formation
            .robots
            .iter()
            .map(|r| {
                let e = enclosure_of(&r.path)?;
                let used = Arc::clone(&used);
                let shared = match e.family().filter(|(f, k)| *k < f.members()) {
                    Some((f, k)) => {
                        let at = Arc::as_ptr(&f) as *const ();
                        let boxes = match families.iter().find(|(p, _)| *p == at) {
                            Some((_, b)) => Arc::clone(b),
                            None => {
                                let b = FamilyBoxes::new(f);
                                families.push((at, Arc::clone(&b)));
                                b
                            }
                        };
                        SharedEnclosure::member(e, boxes, k, used)
                    }
                    None => SharedEnclosure::new(e, used),
                };
                Some(Arc::new(shared) as Arc<dyn IntervalPath>)
            })
            .collect();
        let interval_omega0 = formation
            .sync
            .omega0
            .enclosure()
            .is_some()
            .then(|| Arc::new(OwnEnclosure(formation.sync.omega0.clone())) as Arc<dyn IntervalFunction>);
        debug_assert_eq!(scenario.start_boxes().len(), n);
        Problem {
            formation,
            simulate: *scenario.simulation(),
            settings: scenario.verify_settings().clone(),
            sampled: scenario.plant().sampled,
            interval_paths,
            interval_omega0,
            omega0: *scenario.omega0_bounds(),
            field: Arc::new(ImplementedField),
            dynamics: scenario.dynamics().map(<[_]>::to_vec),
            dynamic_field: Arc::new(ImplementedDynamicField),
            projection: Arc::new(ImplementedProjection),
            start_boxes: scenario.start_boxes(),
            tune: *scenario.tune_settings(),
            safety: scenario.safety().cloned(),
        }
    }

    /// Replaces the vector field under test (a test plants a wrong one).
    pub fn with_field(mut self, field: Arc<dyn VectorField>) -> Self {
        self.field = field;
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

    /// The formation.
    pub fn formation(&self) -> &Formation {
        &self.formation
    }

    /// The `simulate { ... }` settings.
    pub fn simulation(&self) -> &SimulationSettings {
        &self.simulate
    }

    /// The `verify { ... }` settings.
    pub fn verify_settings(&self) -> &VerifySettings {
        &self.settings
    }

    /// The robots' dynamics, `None` for a kinematic controller.
    pub fn dynamics(&self) -> Option<&[RobotDynamics]> {
        self.dynamics.as_deref()
    }

    /// The safety filter, if the file has one.
    pub fn safety(&self) -> Option<&formation_core::safety::SafetySpec> {
        self.safety.as_ref()
    }

    /// The sampled-data settings, if any.
    pub fn sampled(&self) -> Option<formation_core::plant::SampledControl> {
        self.sampled
    }

    /// The start boxes, per robot.
    pub fn start_boxes(&self) -> &[Option<[(f64, f64); 3]>] {
        &self.start_boxes
    }

    /// The smallest and largest robot start parameter sᵢ(0) (the paths are evaluated
    /// at the sᵢ only; s₀ is the centre's parameter).
    pub fn start_parameters(&self) -> (f64, f64) {
        formation_core::scenario::start_parameters(&self.formation)
    }
}

/// A path's own enclosure, shared.
pub(crate) fn enclosure_of(path: &Arc<dyn Path>) -> Option<Arc<dyn IntervalPath>> {
    path.enclosure().is_some().then(|| Arc::new(OwnEnclosure(path.clone())) as Arc<dyn IntervalPath>)
}

/// A path or function whose [`Path::enclosure`] (or [`ScalarFunction::enclosure`]) is
/// `Some`, as the enclosure trait object the claims hold.
#[derive(Debug)]
struct OwnEnclosure<T: ?Sized>(Arc<T>);

impl IntervalPath for OwnEnclosure<dyn Path> {
    fn eval_interval(&self, s: Interval, out: &mut [[Interval; 2]]) -> Smoothness {
        match self.0.enclosure() {
            Some(e) => e.eval_interval(s, out),
            None => {
                out.fill([Interval::ENTIRE; 2]);
                Smoothness::NotSmooth(Singularity::Undefined)
            }
        }
    }
    fn orders_nest(&self) -> bool {
        self.0.enclosure().is_some_and(IntervalPath::orders_nest)
    }
    fn family(&self) -> Option<(Arc<dyn IntervalPaths>, usize)> {
        self.0.enclosure()?.family()
    }
}

impl IntervalFunction for OwnEnclosure<dyn ScalarFunction> {
    fn eval_interval(&self, t: Interval) -> Interval {
        self.0.enclosure().map_or(Interval::ENTIRE, |e| e.eval_interval(t))
    }
    fn eval_derivative_interval(&self, t: Interval, order: usize) -> Option<(Interval, Smoothness)> {
        self.0.enclosure()?.eval_derivative_interval(t, order)
    }
    fn cost(&self) -> usize {
        self.0.enclosure().map_or(1, |e| e.cost())
    }
}
