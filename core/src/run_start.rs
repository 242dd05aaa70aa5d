//! A run that starts at a time t₀ > 0, or from a state of its own (a replayed
//! counterexample, the tail of an earlier run).
//!
//! Why a shift and not the integrators' own `t0`: the integrators see the run's
//! elapsed time τ = t − t₀ ∈ [0, t_end] and the loop is evaluated at t₀ + τ, so the
//! output grid is t₀ + (0, h, 2h, …, t_end) exactly as a run from 0 spells it, and
//! every setting that counts steps or samples (`t_end`, the caps, the stiffness test
//! of `auto`) means what it means for a run from 0. Both integrators run shifted
//! (Radau IIA's structured Newton solver is shifted with the loop).

use crate::cancel::RunControl;
use crate::closed_loop::ClosedLoop;
use crate::dynamic_loop::DynamicLoop;
use crate::dynamic_loop_jacobian::DynamicNewton;
use crate::errors::{CoreError, NumericalFailure};
use crate::formation::SimulationSettings;
use crate::integrator::newton::{BlockRankTwoJacobian, BlockRankTwoSystem};
use crate::integrator::{BlockAggregateSystem, BlockRankTwoNewton, NewtonSolver, OdeSystem};
use crate::simulate::{simulate_loop_with, RunStats, Sample, SimulatedLoop, SimulationError};

/// `lp` started at time `t0` from `y0` (its own initial state if `None`): the
/// integrators' time τ is t − t₀.
pub(crate) struct Shifted<L> {
    inner: L,
    t0: f64,
    y0: Option<Vec<f64>>,
}

impl<L: OdeSystem> OdeSystem for Shifted<L> {
    #[inline]
    fn rhs(&mut self, tau: f64, y: &[f64], dy: &mut [f64]) -> Result<(), NumericalFailure> {
        self.inner.rhs(tau + self.t0, y, dy)
    }
    #[inline]
    fn step_limit(&mut self, tau0: f64, y0: &[f64], tau1: f64, y1: &[f64]) -> Option<f64> {
        self.inner.step_limit(tau0 + self.t0, y0, tau1 + self.t0, y1)
    }
}

impl<L: BlockAggregateSystem<B, K>, const B: usize, const K: usize> BlockAggregateSystem<B, K>
    for Shifted<L>
{
    fn rhs_with_shared(
        &mut self,
        tau: f64,
        y: &[f64],
        frozen: Option<&[f64; K]>,
        dy: &mut [f64],
        parts: &mut [[f64; K]],
    ) -> Result<[f64; K], NumericalFailure> {
        self.inner.rhs_with_shared(tau + self.t0, y, frozen, dy, parts)
    }
}

impl<L: BlockRankTwoSystem> BlockRankTwoSystem for Shifted<L> {
    fn rank_two_factors(
        &mut self,
        tau: f64,
        y: &[f64],
        jac: &mut BlockRankTwoJacobian,
    ) -> Result<f64, NumericalFailure> {
        self.inner.rank_two_factors(tau + self.t0, y, jac)
    }

    fn rhs_with_coupling(
        &mut self,
        tau: f64,
        y: &[f64],
        coupling: f64,
        dy: &mut [f64],
    ) -> Result<(), NumericalFailure> {
        self.inner.rhs_with_coupling(tau + self.t0, y, coupling, dy)
    }
}

impl<L: SimulatedLoop> Shifted<L> {
    fn start(&self) -> Vec<f64> {
        self.y0.clone().unwrap_or_else(|| self.inner.initial_state())
    }
}

// One impl per loop (not one generic impl): a loop's Newton solver is a boxed
// `NewtonSolver<L>` with a `'static` bound the borrowed loops cannot meet, so each
// shifted loop names its solver (a test pins it to the unshifted run's, bit for bit).
impl SimulatedLoop for Shifted<ClosedLoop<'_>> {
    fn initial_state(&self) -> Vec<f64> {
        self.start()
    }
    fn sample(&mut self, tau: f64, y: &[f64], out: &mut Sample) -> Result<(), NumericalFailure> {
        self.inner.sample(tau + self.t0, y, out)
    }
    fn newton_solver(&self) -> Option<Box<dyn NewtonSolver<Self>>> {
        Some(Box::new(BlockRankTwoNewton::new(self.inner.robots().len())))
    }
}

impl SimulatedLoop for Shifted<DynamicLoop<'_>> {
    fn initial_state(&self) -> Vec<f64> {
        self.start()
    }
    fn sample(&mut self, tau: f64, y: &[f64], out: &mut Sample) -> Result<(), NumericalFailure> {
        self.inner.sample(tau + self.t0, y, out)
    }
    fn newton_solver(&self) -> Option<Box<dyn NewtonSolver<Self>>> {
        Some(Box::new(DynamicNewton::new(self.inner.robots().len())))
    }
}

/// The filtered loop runs explicitly (the filter couples the robots).
impl SimulatedLoop for Shifted<&mut crate::safety::FilteredLoop<'_>> {
    fn initial_state(&self) -> Vec<f64> {
        self.start()
    }
    fn sample(&mut self, tau: f64, y: &[f64], out: &mut Sample) -> Result<(), NumericalFailure> {
        self.inner.sample(tau + self.t0, y, out)
    }
}

/// Checks a run start against the loop's state: t₀ finite, y₀ finite and of the
/// loop's length.
fn check_start(t0: f64, y0: Option<&[f64]>, expected: usize) -> Result<(), CoreError> {
    if !t0.is_finite() {
        return Err(CoreError::InvalidStart { what: format!("t₀ = {t0} is not finite") });
    }
    let Some(y0) = y0 else { return Ok(()) };
    if y0.len() != expected {
        return Err(CoreError::InvalidStart {
            what: format!("y₀ has {} values; the loop's state has {expected}", y0.len()),
        });
    }
    if let Some(k) = y0.iter().position(|v| !v.is_finite()) {
        return Err(CoreError::InvalidStart { what: format!("y₀[{k}] = {} is not finite", y0[k]) });
    }
    Ok(())
}

/// `failure` with the integrator's elapsed time τ turned back into the run's time.
fn unshift(e: SimulationError, t0: f64) -> SimulationError {
    use NumericalFailure::{StepUnderflow, TooManySteps};
    match e {
        SimulationError::Cancelled { t } => SimulationError::Cancelled { t: t + t0 },
        SimulationError::Core(CoreError::Numerical(StepUnderflow { t, h })) => {
            StepUnderflow { t: t + t0, h }.into()
        }
        SimulationError::Core(CoreError::Numerical(TooManySteps { t, max_steps })) => {
            TooManySteps { t: t + t0, max_steps }.into()
        }
        // A failure of the loop itself carries the loop's (already shifted) time.
        other => other,
    }
}

/// Runs `lp` like [`simulate_loop_with`], but from time `t0` and state `y0` (the
/// loop's own initial state if `None`) for `settings.t_end`: the samples' `t` runs
/// `t0, t0 + h, …, t0 + t_end`. From `(0, None)` it is [`simulate_loop_with`] bit for
/// bit. Times in the statistics, the progress reports and the errors are the run's
/// (t, not t − t₀).
pub(crate) fn simulate_loop_from<L: SimulatedLoop>(
    lp: L,
    settings: &SimulationSettings,
    t0: f64,
    y0: Option<&[f64]>,
    control: RunControl<'_>,
    sink: impl FnMut(&Sample) -> std::io::Result<()>,
) -> Result<RunStats, SimulationError>
where
    Shifted<L>: SimulatedLoop,
{
    if t0 == 0.0 && y0.is_none() {
        return simulate_loop_with(lp, settings, control, sink);
    }
    check_start(t0, y0, lp.initial_state().len())?;
    let RunControl { cancel, mut progress } = control;
    let mut report = |tau: f64| {
        if let Some(p) = progress.as_mut() {
            p(tau + t0);
        }
    };
    let control = RunControl { cancel, progress: Some(&mut report) };
    let shifted = Shifted { inner: lp, t0, y0: y0.map(<[f64]>::to_vec) };
    let mut stats = simulate_loop_with(shifted, settings, control, sink).map_err(|e| unshift(e, t0))?;
    stats.switched_at = stats.switched_at.map(|tau| tau + t0);
    if let Some(p) = &mut stats.probe {
        p.t += t0;
    }
    Ok(stats)
}
